"""The generated C's own kernels: sincos against libm, and the FMA build against the plain one."""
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


def _build(tmp, flags):
    lib = tmp / ("lib_" + "_".join(f.strip("-").replace("=", "") for f in flags) + ".so")
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-shared",
                    "-fPIC", *flags, str(GEN / "tachi_dd3.c"), "-o", str(lib), "-lm"],
                   check=True)
    return ctypes.CDLL(str(lib))


def test_fma_build_agrees_with_plain_build(tmp_path):
    """-march=native defines FP_FAST_FMA on FMA hardware: TACHI_DD3_FMA becomes fma()."""
    probe = subprocess.run(["gcc", "-march=native", "-dM", "-E", "-x", "c", "-include",
                            "math.h", "-"], input="", capture_output=True, text=True)
    if "FP_FAST_FMA " not in probe.stdout:
        pytest.skip("this CPU has no fast FMA: the FMA path cannot be built here")
    plain = _build(tmp_path, ["-O2"])
    fused = _build(tmp_path, ["-O3", "-march=native"])
    D = ctypes.c_double
    arr = lambda xs: (D * len(xs))(*xs)   # noqa: E731
    rng = random.Random(3)
    worst = 0.0
    for _ in range(2000):
        q, qd, qdd = ([rng.uniform(-3, 3) for _ in range(3)] for _ in range(3))
        X0, Xd0, Xdd0 = ([rng.uniform(-1, 1) for _ in range(3)] for _ in range(3))
        M, B, K = ([rng.uniform(-1, 1) * s for _ in range(9)] for s in (2, 50, 500))
        outs = []
        for lib in (plain, fused):
            tau = (D * 3)()
            lib.tachi_dd3_impedance_torque_cartesian(arr(q), arr(qd), arr(qdd), arr(X0),
                                                    arr(Xd0), arr(Xdd0), arr(M), arr(B),
                                                    arr(K), tau)
            outs.append(list(tau))
        scale = 1.0 + max(abs(x) for x in outs[0])
        worst = max(worst, max(abs(a - b) for a, b in zip(*outs)) / scale)
    assert worst > 0.0, "the -march=native build gave identical bits: fma() was not used"
    assert worst < 1e-12, worst
