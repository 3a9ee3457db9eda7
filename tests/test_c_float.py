"""The --c-scalar float build: no double anywhere, the float sincos kernel's error bound,
agreement with the double Python step over the golden trace (contact, fault latch, reset,
retune), the integer tick path over long runs, the generation (ABI) check and the task
spaces compiled out. The same trace runs on an emulated Cortex-M4F in `make embedded`."""
from __future__ import annotations

import json
import math
import re
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from cstep_binding import CStep, compile_shared
from derive.backends.cflags import C_FLAGS, C_FLOAT_FLAGS
from runtime import faults
from runtime_test_support import require_gcc

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "embedded"))
import golden_trace  # noqa: E402

TOLERANCE = 1e-4          # of the torque limit (embedded/run.py TORQUE_TOLERANCE)


@pytest.fixture(scope="module")
def float_build(tmp_path_factory):
    from derive.generate import generate
    require_gcc()
    out = tmp_path_factory.mktemp("float")
    res = generate(ROOT / "arms" / "tachi_dd3.toml", out_root=out, c_scalar="float")
    return res.out_dir


@pytest.fixture(scope="module")
def float_lib(float_build, tmp_path_factory):
    return compile_shared(str(float_build), str(tmp_path_factory.mktemp("flib")), opt="-O2")


@pytest.fixture(scope="module")
def trace():
    return golden_trace.make_trace()


def _code_lines(text):
    """The C text without comments and string literals."""
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    return re.sub(r'"(\\.|[^"\\])*"', '""', text)


def test_float_build_has_no_double(float_build):
    man = json.loads((float_build / "manifest.json").read_text())
    assert man["options"]["c_scalar"] == "float"
    h = (float_build / "tachi_dd3.h").read_text()
    assert "typedef float TACHI_DD3_REAL;" in h and "#define TACHI_DD3_REAL_IS_FLOAT 1" in h
    for name in ("tachi_dd3.c", "tachi_dd3.h", "tachi_dd3_step.c", "tachi_dd3_step.h"):
        code = _code_lines((float_build / name).read_text())
        assert not re.search(r"\bdouble\b", code), name
        assert not re.search(r"\b(sin|cos|sqrt|tan|exp|fabs|atan2|fmax)\(", code), name
        # every floating literal carries the f suffix (nothing promotes to double)
        bare = re.findall(r"(?<![\w.])\d+\.\d*(?:[eE][-+]?\d+)?(?![\w.])", code)
        assert not bare, (name, bare[:5])
    # -Wdouble-promotion (and -Wfloat-conversion) clean
    for src in ("tachi_dd3.c", "tachi_dd3_step.c"):
        r = subprocess.run(["gcc", *C_FLAGS, *C_FLOAT_FLAGS, "-Wfloat-conversion", "-O2",
                            "-fsyntax-only", src], cwd=float_build, capture_output=True,
                           text=True)
        assert r.returncode == 0, r.stderr


def replay(lib, tr, tick_offset=0, scalar="float"):
    """The trace's inputs through a compiled C step; per step (code, tau, Fe)."""
    c = CStep(lib, tr["arm"], scalar=scalar)
    M, B, K = tr["gains0"]
    c.configure(M, B, K, space="cartesian", method="pulse_interval", period=tr["period"])
    out = []
    for r in tr["rows"]:
        if r["event"] == golden_trace.EVENT_RESET:
            c.reset()
        elif r["event"] == golden_trace.EVENT_GAINS:
            c.set_impedance(*tr["gains1"])
        edges = [e + tick_offset if e >= 0 else e for e in r["edges"]]
        out.append(c.step(r["t"], r["now"] + tick_offset, r["counts"], edges, r["X0"],
                          r["Xd0"], r["Xdd0"]))
    return out


def test_float_step_agrees_with_double_python_over_the_golden_trace(float_lib, trace):
    c = golden_trace.compare(trace, replay(float_lib, trace))
    assert c["contact_steps"] > 500 and c["fault_steps"] >= 30
    assert c["fault_mismatch"] == 0
    assert c["tau_rel_limit"] <= TOLERANCE, c
    assert c["Fe_abs"] < 0.05, c                  # N, of forces up to ~90 N
    # not vacuous: the float step is not bit-identical to the double one
    assert c["tau_rel_limit"] > 0.0


@pytest.mark.parametrize("offset", [2 ** 32 + 1, 2 ** 40, 2 ** 53 + 1, 2 ** 61])
def test_integer_tick_path_over_long_runs(float_lib, trace, offset):
    """Ticks far from 0 (2^32 + 1: past a 32-bit counter; 2^40 ticks of 1 MHz: 12.7 days;
    2^53 + 1: past a double's integers; 2^61: 73,000 years) give bit-identical outputs:
    only integer tick differences ever reach floating point. Converting absolute ticks to
    float instead would lose the period (checked below)."""
    base = replay(float_lib, trace)
    shifted = replay(float_lib, trace, tick_offset=offset)
    assert shifted == base
    f32 = lambda x: struct.unpack("<f", struct.pack("<f", float(x)))[0]  # noqa: E731
    assert f32(offset + 3500) - f32(offset) != 3500     # the hazard the integer path avoids


def test_float_sincos_kernel_error_bound(float_build, tmp_path):
    exe = tmp_path / "chk"
    r = subprocess.run(["gcc", *C_FLAGS, "-O2", '-DMODEL_C="tachi_dd3.c"',
                        "-DSINCOS=tachi_dd3_sincos", "-I", str(float_build),
                        str(ROOT / "embedded" / "sincosf_check.c"), "-o", str(exe), "-lm"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    near = json.loads(subprocess.run([str(exe), "9.5367431640625e-07", "3.14159265", "61"],
                                     capture_output=True, text=True, check=True).stdout)
    far = json.loads(subprocess.run([str(exe), "3.14159265", "8192", "61"],
                                    capture_output=True, text=True, check=True).stdout)
    assert near["count"] > 2_000_000 and far["count"] > 1_000_000
    assert near["sin_ulp"] <= 1.6 and near["cos_ulp"] <= 1.6, near     # |x| <= pi
    assert max(far["sin_abs"], far["cos_abs"]) <= 1e-7, far             # |x| <= 8192


def test_generation_check_refuses_mixed_files(float_build, tmp_path):
    """<arm>_step.c of the float generation against the double generation's header."""
    d = tmp_path / "mix"
    d.mkdir()
    (d / "tachi_dd3.h").write_text((ROOT / "generated" / "tachi_dd3" / "tachi_dd3.h").read_text())
    for name in ("tachi_dd3_step.h", "tachi_dd3_step.c"):
        (d / name).write_text((float_build / name).read_text())
    r = subprocess.run(["gcc", *C_FLAGS, "-fsyntax-only", "tachi_dd3_step.c"], cwd=d,
                       capture_output=True, text=True)
    assert r.returncode != 0 and "different generations" in r.stderr
    r = subprocess.run(["gcc", *C_FLAGS, "-fsyntax-only", "tachi_dd3_step.c"],
                       cwd=float_build, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_task_space_compiled_out(float_build, tmp_path):
    """-DTACHI_DD3_STEP_NO_CYLINDRICAL: the default config picks cartesian, a config naming
    the cylindrical space is refused with CONFIG_SPACE, and the object is smaller."""
    so = tmp_path / "libone.so"
    r = subprocess.run(["gcc", *C_FLAGS, *C_FLOAT_FLAGS, "-O2", "-fPIC", "-shared",
                        "-DTACHI_DD3_STEP_NO_CYLINDRICAL", "-o", str(so),
                        "tachi_dd3_step.c", "tachi_dd3.c", "-lm"], cwd=float_build,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    c = CStep(str(so), "tachi_dd3", scalar="float")
    assert c.default_config().space == 0
    eye = [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]
    from runtime.config_rules import CONFIG_CODES
    from runtime.errors import RuntimeConfigError
    with pytest.raises(RuntimeConfigError) as e:
        c.configure(eye, eye, eye, space="cylindrical")
    assert e.value.code == CONFIG_CODES["space"]
    c.configure(eye, eye, eye, space="cartesian")
    assert c.step(0.0, 0, [0, 0, 0], [-1, -1, -1], [0.6, 0.1, 0.3], [0] * 3, [0] * 3)[0] == \
        faults.FAULT_NONE
    assert math.isfinite(c.step(0.0035, 3500, [0, 0, 0], [-1, -1, -1], [0.6, 0.1, 0.3],
                                [0] * 3, [0] * 3)[1][0])


def _fd(lib, prefix, name):
    import ctypes
    f = getattr(lib, f"{prefix}_{name}")
    f.restype = ctypes.c_int
    return f


def _arr(vals):
    import ctypes
    return (ctypes.c_double * len(vals))(*vals)


def test_forward_dynamics_returns_an_error_code_for_a_failed_factorisation(gen_builds):
    """0 over physical states; FD_NOT_POSITIVE when I(q) is not positive definite (the
    inertial parameters of a --symbolic-params build negated) and for the cylindrical
    form on the axis (r = 0) by construction (not exercised here)."""
    import numpy as np
    b = gen_builds.get("tachi_dd3_sym")
    fd = _fd(b.lib, b.module, "forward_dynamics")
    p = list(b.default_parameters)
    h = (b.out_dir / f"{b.module}.h").read_text()
    assert f"#define {b.module.upper()}_FD_NOT_POSITIVE 1" in h
    assert f"int {b.module}_forward_dynamics(" in h
    rng = np.random.default_rng(3)
    qdd = _arr([0.0] * 3)
    for _ in range(50):
        q, qd, tau = (rng.uniform(-3, 3, 3).tolist() for _ in range(3))
        assert fd(_arr(q), _arr(qd), _arr(tau), _arr(p), qdd) == 0
        ref = b.py.forward_dynamics(q, qd, tau, p)
        np.testing.assert_allclose(list(qdd), ref, rtol=1e-12, atol=1e-12)
    names = list(b.py.PARAMETER_NAMES)
    bad = [-x if not n.startswith(("Dv", "Cr", "fv", "fc")) else x for n, x in zip(names, p)]
    codes = {fd(_arr(rng.uniform(-3, 3, 3).tolist()), _arr([0.0] * 3), _arr([1.0] * 3),
                _arr(bad), qdd) for _ in range(20)}
    assert 1 in codes, (names, codes)


def test_outputs_may_alias_inputs(gen_builds):
    """The documented in-place guarantee: forward_dynamics(q, qd, tau, qdd_out = tau) and
    inverse_dynamics(q, qd, qdd, tau_out = q) give the results of separate arrays."""
    import numpy as np
    b = gen_builds.get("tachi_dd3")
    fd = _fd(b.lib, b.module, "forward_dynamics")
    inv = getattr(b.lib, f"{b.module}_inverse_dynamics")
    rng = np.random.default_rng(5)
    for _ in range(20):
        q, qd, tau = (rng.uniform(-2, 2, 3).tolist() for _ in range(3))
        sep = _arr([0.0] * 3)
        assert fd(_arr(q), _arr(qd), _arr(tau), sep) == 0
        t = _arr(tau)
        assert fd(_arr(q), _arr(qd), t, t) == 0
        assert list(t) == list(sep)
        out = _arr([0.0] * 3)
        inv(_arr(q), _arr(qd), _arr(tau), out)
        qa = _arr(q)
        inv(qa, _arr(qd), _arr(tau), qa)
        assert list(qa) == list(out)


def test_float_angle_beyond_its_resolution_latches_zero_torque(float_lib):
    """|q| > 8192 rad: the float kernel gives NaN (documented), the step latches
    FAULT_TORQUE_NONFINITE and outputs zero torque."""
    c = CStep(float_lib, "tachi_dd3", scalar="float")
    eye = [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]
    c.configure(eye, [20.0, 0, 0, 0, 20.0, 0, 0, 0, 20.0], [100.0, 0, 0, 0, 100.0, 0, 0, 0,
                                                            100.0])
    far = int(8200 * 163840 / (2 * math.pi))          # counts of joint 1 beyond 8192 rad
    z = [0.0] * 3
    code, tau, _ = c.step(0.0, 0, [0, far, 0], [-1, -1, -1], [0.6, 0.1, 0.3], z, z)
    assert code == faults.FAULT_TORQUE_NONFINITE and tau == [0.0, 0.0, 0.0]


def test_papers_step_with_the_unified_strategy_and_eq29_compiled_out(float_build, float_lib,
                                                                     trace, tmp_path):
    """-D<ARM>_STEP_NO_UNIFIED -D<ARM>_STEP_NO_ERROR_ZEROING (the flash/RAM build of
    `make embedded`): warning-free, a smaller state, the same outputs as the full build over
    the golden trace, _step_set_unified returns 3 and the eq. 29 mode is refused."""
    so = tmp_path / "libpaper.so"
    r = subprocess.run(["gcc", *C_FLAGS, *C_FLOAT_FLAGS, "-O2", "-fPIC", "-shared",
                        "-DTACHI_DD3_STEP_NO_UNIFIED", "-DTACHI_DD3_STEP_NO_ERROR_ZEROING",
                        "-o", str(so), "tachi_dd3_step.c", "tachi_dd3.c", "-lm"],
                       cwd=float_build, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    full, paper = CStep(float_lib, "tachi_dd3", scalar="float"), CStep(str(so), "tachi_dd3",
                                                                        scalar="float")
    size = lambda c: getattr(c.lib, "tachi_dd3_step_state_size")()   # noqa: E731
    assert size(paper) < size(full) - 700
    assert replay(str(so), trace) == replay(float_lib, trace)
    eye = [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]
    paper.configure(eye, eye, eye)
    full.configure(eye, eye, eye)
    assert paper.set_unified() == 3 and full.set_unified() == 0
    from runtime.config_rules import CONFIG_CODES
    from runtime.errors import RuntimeConfigError
    with pytest.raises(RuntimeConfigError) as e:
        paper.configure(eye, eye, eye, mode="error_zeroing")
    assert e.value.code == CONFIG_CODES["mode"]


def test_the_c_extension_of_a_float_build(float_build, tmp_path):
    """The CPython extension of a float arm (derive.cextbuild adds -Wdouble-promotion): the
    float C runs (every output a float32 value) and agrees with the double Python to float
    precision; the identity says float."""
    import shutil
    from derive import cextbuild
    from runtime.model import c_path_of, load_generated
    d = tmp_path / "tachi_dd3"
    shutil.copytree(float_build, d, ignore=shutil.ignore_patterns(".*"))
    if cextbuild.build_extension(d) is None:
        pytest.fail("no Python.h for this interpreter: the extension cannot be tested")
    m, py = load_generated(str(d), backend="c"), load_generated(str(d), backend="python")
    assert c_path_of(m) == "extension" and m._ext.REAL_SIZE == 4 and m._ext.REAL_IS_FLOAT == 1
    q, qd = [0.3, -0.5, 0.8], [0.2, 0.1, -0.3]
    for name, args in (("inertia", (q,)), ("coriolis", (q, qd)), ("fk_cartesian", (q,)),
                       ("jacobian_cartesian", (q,)), ("jdot_qd_cartesian", (q, qd))):
        want, got = getattr(py, name)(*args), getattr(m, name)(*args)
        assert all(abs(a - b) <= 1e-5 * (1.0 + abs(a)) for a, b in zip(want, got)), name
        assert all(struct.unpack("f", struct.pack("f", v))[0] == v for v in got), name
