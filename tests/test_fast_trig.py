"""The generated C's own sincos kernel against libm (through Python's math)."""
import ctypes
import math
import random
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
GEN = ROOT / "generated" / "tachi_dd3"


@pytest.fixture(scope="module")
def kernel(tmp_path_factory):
    d = tmp_path_factory.mktemp("sincos")
    src = d / "wrap.c"
    src.write_text('#include "tachi_dd3.c"\n'
                   "void wrap_sincos(double x, double *s, double *c)"
                   " { tachi_dd3_sincos(x, s, c); }\n")
    lib = d / "libwrap.so"
    subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror",
                    "-shared", "-fPIC", f"-I{GEN}", str(src), "-o", str(lib), "-lm"], check=True)
    so = ctypes.CDLL(str(lib))
    so.wrap_sincos.argtypes = [ctypes.c_double, ctypes.POINTER(ctypes.c_double),
                               ctypes.POINTER(ctypes.c_double)]
    s, c = ctypes.c_double(), ctypes.c_double()

    def f(x):
        so.wrap_sincos(x, ctypes.byref(s), ctypes.byref(c))
        return s.value, c.value
    return f


def test_matches_libm_to_2ulp(kernel):
    rng = random.Random(7)
    xs = [rng.uniform(-7.0, 7.0) for _ in range(20000)]
    xs += [rng.uniform(-1e5, 1e5) for _ in range(5000)]
    xs += [k * math.pi / 4 for k in range(-40, 41)] + [0.0, -0.0, 1e-300, -1e-8]
    worst = 0.0
    for x in xs:
        s, c = kernel(x)
        es, ec = math.sin(x), math.cos(x)
        # error in units of the last place of 1.0 (absolute), the scale of |sin|, |cos| <= 1
        worst = max(worst, abs(s - es) / 2.0 ** -52, abs(c - ec) / 2.0 ** -52)
    assert worst <= 2.0, f"worst error {worst:.2f} ulp(1)"


def test_tiny_arguments_are_exact(kernel):
    for x in (0.0, 1e-300, -1e-20, 1e-9):
        s, c = kernel(x)
        assert s == x and c == 1.0


@pytest.mark.parametrize("x", [math.nan, math.inf, -math.inf, 1e6, -3.5e7, 1e300])
def test_out_of_range_defers_to_libm(kernel, x):
    s, c = kernel(x)
    if math.isfinite(x):
        assert s == math.sin(x) and c == math.cos(x)
    else:
        assert math.isnan(s) and math.isnan(c)
