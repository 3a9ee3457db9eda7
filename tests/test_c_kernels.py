"""The generated C's own kernels: sincos and atan2 against libm, fmax/fmin as C99's, and the
FMA build against the plain one.

The sincos kernel is built with the plain flags and with the flags that break its
rounding trick (reassociation: -ffast-math, -Ofast, -fassociative-math; excess precision:
-mfpmath=387 on x86-64, FLT_EVAL_METHOD = 2); each build must match libm."""
import ctypes
import math
import platform
import random
import subprocess
from pathlib import Path

import pytest

from derive.backends.cflags import C_FLAGS  # the one definition of the warning flags

ROOT = Path(__file__).resolve().parent.parent
GEN = ROOT / "generated" / "tachi_dd3"

X86_64 = platform.machine() in ("x86_64", "AMD64")
KERNEL_FLAGS = {
    "O2": ["-O2"],
    "fast-math": ["-O2", "-ffast-math"],
    "Ofast": ["-Ofast"],
    "associative-math": ["-O2", "-fassociative-math", "-fno-signed-zeros", "-fno-trapping-math"],
    "x87": ["-O2", "-mfpmath=387"],
}


# The libraries are called in a child process: a shared object built with -ffast-math
# or -Ofast brings gcc's crtfastmath, which sets flush-to-zero for the whole process that
# loads it (and would break every later test that needs subnormal floats).
CHILD_SINCOS = """
import ctypes, sys
so = ctypes.CDLL(sys.argv[1])
so.wrap_sincos.argtypes = [ctypes.c_double, ctypes.POINTER(ctypes.c_double),
                           ctypes.POINTER(ctypes.c_double)]
s, c = ctypes.c_double(), ctypes.c_double()
out = []
for h in sys.stdin.read().split():
    so.wrap_sincos(float.fromhex(h), ctypes.byref(s), ctypes.byref(c))
    out.append(s.value.hex() + " " + c.value.hex())
print("\\n".join(out))
"""


def in_child(script, lib, stdin=""):
    import sys
    r = subprocess.run([sys.executable, "-c", script, str(lib)], input=stdin,
                       capture_output=True, text=True, check=True)
    return r.stdout


@pytest.fixture(scope="module", params=sorted(KERNEL_FLAGS))
def kernel(request, tmp_path_factory):
    """sincos of many x at once: kernel([x, ...]) -> [(s, c), ...], in a child process."""
    if request.param == "x87" and not X86_64:
        pytest.skip("-mfpmath=387 (excess precision) is an x86-64 option")
    d = tmp_path_factory.mktemp("sincos")
    src = d / "wrap.c"
    src.write_text('#include "tachi_dd3.c"\n'
                   "void wrap_sincos(double x, double *s, double *c)"
                   " { tachi_dd3_sincos(x, s, c); }\n"
                   "double wrap_atan2(double y, double x) { return tachi_dd3_atan2(y, x); }\n"
                   "double wrap_fmax(double a, double b) { return tachi_dd3_fmax(a, b); }\n"
                   "double wrap_fmin(double a, double b) { return tachi_dd3_fmin(a, b); }\n")
    lib = d / "libwrap.so"
    subprocess.run(["gcc", *C_FLAGS, *KERNEL_FLAGS[request.param], "-shared", "-fPIC",
                    f"-I{GEN}", str(src), "-o",
                    str(lib), "-lm"], check=True)

    def f(xs):
        out = in_child(CHILD_SINCOS, lib, " ".join(float(x).hex() for x in xs))
        return [tuple(float.fromhex(v) for v in ln.split()) for ln in out.splitlines()]
    f.lib, f.build = lib, request.param
    return f


CHILD_ATAN2 = """
import ctypes, sys
so = ctypes.CDLL(sys.argv[1])
so.wrap_atan2.argtypes = [ctypes.c_double, ctypes.c_double]
so.wrap_atan2.restype = ctypes.c_double
v = [float.fromhex(h) for h in sys.stdin.read().split()]
print("\\n".join(so.wrap_atan2(y, x).hex() for y, x in zip(v[::2], v[1::2])))
"""


def _atan2(kernel, pairs):
    out = in_child(CHILD_ATAN2, kernel.lib, " ".join(float(v).hex() for p in pairs for v in p))
    return [float.fromhex(ln) for ln in out.splitlines()]


def test_atan2_matches_libm_to_2ulp(kernel):
    """The file's atan2 (log3's angle, the cylindrical phi): every octant and magnitude,
    the reduction's boundary t = tan(pi/8), and small rotation errors as log3 sees them."""
    rng = random.Random(11)
    pairs = [(rng.uniform(-1, 1) * 10 ** rng.uniform(-9, 4),
              rng.uniform(-1, 1) * 10 ** rng.uniform(-9, 4)) for _ in range(20000)]
    pairs += [(math.sin(a), math.cos(a)) for a in (rng.uniform(0, 0.4) for _ in range(3000))]
    t8 = math.tan(math.pi / 8)
    pairs += [(t8 * (1 + k * 2.0 ** -52), 1.0) for k in range(-8, 9)]
    pairs += [(1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0), (1e-300, 1.0), (1.0, 1e-300)]
    worst = 0.0
    for (y, x), a in zip(pairs, _atan2(kernel, pairs)):
        e = math.atan2(y, x)
        worst = max(worst, abs(a - e) / math.ulp(e) if e else abs(a))
    assert worst <= 2.0, f"worst error {worst:.2f} ulp"


ATAN2_SPECIAL = [(0.0, 0.0), (-0.0, 0.0), (0.0, -0.0), (-0.0, -0.0), (0.0, -1.0), (-0.0, -1.0),
                 (math.inf, 1.0), (1.0, -math.inf), (math.inf, -math.inf), (math.nan, 1.0),
                 (1.0, math.nan)]


CHILD_FMAX = """
import ctypes, sys
so = ctypes.CDLL(sys.argv[1])
for f in (so.wrap_fmax, so.wrap_fmin):
    f.argtypes, f.restype = [ctypes.c_double, ctypes.c_double], ctypes.c_double
v = [float.fromhex(h) for h in sys.stdin.read().split()]
print("\\n".join(so.wrap_fmax(a, b).hex() + " " + so.wrap_fmin(a, b).hex()
                 for a, b in zip(v[::2], v[1::2])))
"""


def test_fmax_fmin_as_c99(kernel):
    """The file's fmax/fmin (compares, not libm calls): C99's values, a NaN argument giving
    the other one (the NaN pairs only in the builds that keep NaN semantics: -ffast-math and
    its relatives assume no NaN, so they are held to the finite and infinite pairs)."""
    nan = math.nan
    pairs = [(1.0, 2.0), (2.0, 1.0), (-1.0, 0.0), (0.0, -1.0), (1e-300, 0.0), (math.inf, 1.0),
             (-math.inf, 1.0), (3.0, 3.0), (-2.5, -7.0), (1e300, -1e300)]
    if kernel.build in ("O2", "x87"):
        pairs += [(nan, 1e-300), (1e-300, nan), (nan, -1.0), (-1.0, nan), (nan, nan)]
    out = in_child(CHILD_FMAX, kernel.lib, " ".join(float(v).hex() for p in pairs for v in p))
    for (a, b), ln in zip(pairs, out.splitlines()):
        got = [float.fromhex(x) for x in ln.split()]
        want = [a if math.isnan(b) else b if math.isnan(a) else f(a, b) for f in (max, min)]
        assert all((math.isnan(g) and math.isnan(w)) or g == w for g, w in zip(got, want)), \
            (a, b, got, want)


def test_atan2_special_values_as_libm(kernel):
    """Signed zeros, infinities and NaN: libm's results, bit for bit (one child process)."""
    for (y, x), a in zip(ATAN2_SPECIAL, _atan2(kernel, ATAN2_SPECIAL)):
        e = math.atan2(y, x)
        assert (math.isnan(a) and math.isnan(e)) or (
            a == e and math.copysign(1, a) == math.copysign(1, e)), (y, x, a, e)


def test_matches_libm_to_2ulp(kernel):
    rng = random.Random(7)
    xs = [rng.uniform(-7.0, 7.0) for _ in range(20000)]
    xs += [rng.uniform(-1e5, 1e5) for _ in range(5000)]
    xs += [k * math.pi / 4 for k in range(-40, 41)] + [0.0, -0.0, 1e-300, -1e-8]
    worst = 0.0
    for x, (s, c) in zip(xs, kernel(xs)):
        es, ec = math.sin(x), math.cos(x)
        # error in units of the last place of 1.0 (absolute), the scale of |sin|, |cos| <= 1
        worst = max(worst, abs(s - es) / 2.0 ** -52, abs(c - ec) / 2.0 ** -52)
    assert worst <= 2.0, f"worst error {worst:.2f} ulp(1)"


def test_tiny_arguments_are_exact(kernel):
    xs = (0.0, 1e-300, -1e-20, 1e-9)
    for x, (s, c) in zip(xs, kernel(xs)):
        assert s == x and c == 1.0


def test_out_of_range_defers_to_libm(kernel):
    xs = [math.nan, math.inf, -math.inf, 1e6, -3.5e7, 1e300]      # one child process
    for x, (s, c) in zip(xs, kernel(xs)):
        if math.isfinite(x):
            assert s == math.sin(x) and c == math.cos(x), x
        else:
            assert math.isnan(s) and math.isnan(c), x


def _build(tmp, flags):
    lib = tmp / ("lib_" + "_".join(f.strip("-").replace("=", "") for f in flags) + ".so")
    subprocess.run(["gcc", *C_FLAGS, "-shared",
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


CHILD_TORQUES = """
import ctypes, random, sys
lib = ctypes.CDLL(sys.argv[1])
D = ctypes.c_double
arr = lambda xs: (D * len(xs))(*xs)
rng = random.Random(5)
for _ in range(500):
    q = [rng.uniform(-50, 50) for _ in range(3)]       # many quadrants
    qd, qdd = ([rng.uniform(-3, 3) for _ in range(3)] for _ in range(2))
    X0, Xd0, Xdd0 = ([rng.uniform(-1, 1) for _ in range(3)] for _ in range(3))
    M, B, K = ([rng.uniform(-1, 1) * s for _ in range(9)] for s in (2, 50, 500))
    tau = (D * 3)()
    lib.tachi_dd3_impedance_torque_cartesian(arr(q), arr(qd), arr(qdd), arr(X0), arr(Xd0),
                                            arr(Xdd0), arr(M), arr(B), arr(K), tau)
    print(" ".join(x.hex() for x in tau))
"""


def _build_lib(tmp, flags):
    lib = tmp / ("lib_" + "_".join(f.strip("-").replace("=", "") for f in flags) + ".so")
    subprocess.run(["gcc", *C_FLAGS, "-shared",
                    "-fPIC", *flags, str(GEN / "tachi_dd3.c"), "-o", str(lib), "-lm"],
                   check=True)
    return lib


def _torques(lib):
    return [[float.fromhex(v) for v in ln.split()]
            for ln in in_child(CHILD_TORQUES, lib).splitlines()]


@pytest.mark.parametrize("flags", [["-Ofast"], ["-O2", "-ffast-math"]], ids=" ".join)
def test_fast_math_build_agrees_with_plain_build(tmp_path, flags):
    """The whole eq. 8 torque built with -Ofast / -ffast-math: the same torques as -O2
    (to the rounding reassociation allows), in every quadrant of the joint angles."""
    plain = _torques(_build_lib(tmp_path, ["-O2"]))
    fast = _torques(_build_lib(tmp_path, flags))
    assert len(plain) == len(fast) == 500
    worst = max(abs(a - b) / (1.0 + max(abs(x) for x in ta))
                for ta, tb in zip(plain, fast) for a, b in zip(ta, tb))
    assert worst < 1e-9, worst


def test_fast_math_library_does_not_leak_into_this_process():
    """Subnormals still work here (no test loaded a -ffast-math library in-process)."""
    tiny = 5e-324
    assert tiny > 0.0 and tiny / 2 == 0.0 and 2.2250738585072014e-308 / 2 > 0.0
