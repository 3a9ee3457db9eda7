"""The pose space in the generated C step (runtime/c/step_pose.c) against the Python
reference (runtime/pose.py PoseController): ImpedanceController(arm, space="pose",
engine="c") on the UR5 and the Panda, with and without the null-space posture, held to
1e-9 through a gain blend, a fault, a reset and a reference that is not a rotation; the
C-side rule codes of the 6-D gains, the posture and the reference; a property test that
the C torque stays finite and within its limits whatever the encoders and the reference.
"""
from __future__ import annotations

import ctypes
import math
import random

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from runtime.controller import ImpedanceController
from runtime.cstep_pose import CPoseController
from runtime.config_rules import CONFIG_CODES
from runtime.errors import RuntimeConfigError
from runtime.faults import FAULT_ENCODER_JUMP, FAULT_REFERENCE_NONFINITE, FAULT_TORQUE_NONFINITE
from runtime.pose import PoseController
import gencache
from runtime_test_support import require_gcc

T = 0.002
GAINS = {"M": [3, 3, 3, 0.05, 0.05, 0.05], "K": [500, 500, 500, 20, 20, 20]}


_ARM_DIRS: list = []     # the generated folders of the `arms` fixture


@pytest.fixture(scope="module")
def arms(gen_urdf_robots):
    """The UR5 and the Panda (with encoders) and their C libraries, built at -O0 (the
    library's speed does not matter here, its build time does)."""
    require_gcc()
    from derive import cbuild
    from runtime.model import load_generated
    out, flags = {}, cbuild.OPT_FLAGS
    cbuild.OPT_FLAGS = ["-O0", "-fPIC", "-shared"]
    try:
        for key in ("ur5", "panda"):
            res = gen_urdf_robots(key)
            _ARM_DIRS.append(res.out_dir)
            gencache.cbuild(res.out_dir)     # built once per run (tests/gencache.py)
            out[key] = load_generated(str(res.out_dir))
    finally:
        cbuild.OPT_FLAGS = flags
    return out


def _pair(mod, **kw):
    kw = {**GAINS, "space": "pose", "period": T, "blend_time": 0.04, **kw}
    py = ImpedanceController(mod, **kw)
    c = ImpedanceController(mod, engine="c", **kw)
    assert type(py) is PoseController and type(c) is CPoseController
    return py, c


class NotARotation:
    """Holds X, then (from t_bad on) a reference whose R is scaled by 1.01."""

    def __init__(self, X, t_bad):
        self.X, self.t_bad = list(X), t_bad

    def evaluate(self, t, X0, Xd0, Xdd0):
        X0[:] = self.X
        if t >= self.t_bad:
            for k in range(3, 12):
                X0[k] *= 1.01
        for i in range(6):
            Xd0[i] = Xdd0[i] = 0.0


def _compare(py, c, k):
    a, b = (py.tau + py.Fe), (c.tau + c.Fe)
    scale = max(1.0, max(abs(x) for x in a))
    assert max(abs(x - y) for x, y in zip(a, b)) <= 1e-9 * scale, (k, a, b)
    assert (py.fault, py.fault_joint) == (c.fault, c.fault_joint), k
    assert (py.fault_detail, py.fault_message) == (c.fault_detail, c.fault_message), k
    assert (py.saturated, py.rate_limited, py.steps) == (c.saturated, c.rate_limited, c.steps), k
    if not py.fault:
        assert max(abs(x - y) for x, y in zip(py.estimator.q, c.estimator.q)) <= 1e-12


def _run(py, c, n, steps, seed, events):
    """Random encoder motion; events: step -> callable(py, c, counts)."""
    rng = random.Random(seed)
    counts = [rng.randint(-30000, 30000) for _ in range(n)]
    edges = [0] * n
    faults = set()
    for k in range(steps):
        t = k * T
        now = int(round(t * 1e6)) + 1
        for i in range(n):
            d = rng.choice((-3, -1, 0, 0, 0, 1, 3))
            if d:
                counts[i] += d
                edges[i] = now - rng.randint(0, 1500)
        if k in events:
            events[k](py, c, counts)
        for x in (py, c):
            x.step(t, now, counts, edges)
        _compare(py, c, k)
        faults.add(py.fault)
    return faults


def _jump(py, c, counts):
    counts[1] += 10 ** 7               # an encoder jump: FAULT_ENCODER_JUMP on joint 1


def _reset(py, c, counts):
    counts[1] -= 10 ** 7
    for x in (py, c):
        x.reset()


def _blend(py, c, counts):
    for x in (py, c):
        x.set_impedance(K=[900, 700, 800, 30, 25, 22])


@pytest.mark.parametrize("key, kw", [
    ("ur5", {}),                                             # 6 joints: no self-motion
    ("panda", {}),                                           # the posture task, accel feedback
    ("panda", {"nullspace": {"stiffness": 5.0, "damping": [1, 2, 1, 2, 1, 2, 1]}}),
    ("panda", {"nullspace": False, "accel_feedback": False}),  # no null space
])
def test_c_pose_step_matches_python_through_blend_fault_reset(arms, key, kw):
    mod = arms[key]
    py, c = _pair(mod, **kw)
    assert (py.posture is None) == (key == "ur5" or kw.get("nullspace") is False)
    faults = _run(py, c, mod.N_JOINTS, 130, 7, {30: _blend, 70: _jump, 75: _reset})
    assert FAULT_ENCODER_JUMP in faults and py.fault == 0 and py.fault_joint == -1
    assert max(abs(x) for x in py.tau) > 0.01 and max(abs(x) for x in py.Fe) > 0.0


@pytest.fixture(scope="module")
def z1(gen_urdf_robots):
    """The Z1 (6 joints) with its URDF's Coulomb friction (1-2 N*m), C library at -O0."""
    require_gcc()
    from derive import cbuild
    from runtime.model import load_generated
    flags, cbuild.OPT_FLAGS = cbuild.OPT_FLAGS, ["-O0", "-fPIC", "-shared"]
    try:
        res = gen_urdf_robots("z1")
        gencache.cbuild(res.out_dir)
        mod = load_generated(str(res.out_dir))
    finally:
        cbuild.OPT_FLAGS = flags
    assert min(mod.COULOMB_FRICTION) > 0.0
    return mod


@pytest.mark.parametrize("law", ["sign", "none", "deadband", "tanh", "hybrid"])
def test_c_pose_step_matches_python_with_every_friction_law(z1, law):
    """Every friction law (runtime/friction.py, runtime/c/step_friction.c) in the pose step:
    to 1e-9 through a gain blend, a fault and a reset; velocity 0.01 rad/s, so that the random
    encoder rates fall on both sides of the band."""
    py, c = _pair(z1, friction={"law": law, "velocity": 0.01, "ratio": 0.5},
                  M=[3, 3, 3, 0.2, 0.2, 0.2])
    assert py.friction.active and c.friction.law == law
    seen = []
    events = {k: lambda p, c_, n: seen.append(any(p.friction.comp)) for k in range(1, 70)}
    events.update({20: _blend, 40: _jump, 43: _reset})
    faults = _run(py, c, 6, 70, 11, events)
    assert FAULT_ENCODER_JUMP in faults and py.fault == 0
    assert (law == "none") == (not any(seen))


class Reference:
    """X0(t) = X, with X0[k:k + len(values)] = values from t_bad on."""

    def __init__(self, X, k, values, t_bad):
        self.X, self.k, self.values, self.t_bad = list(X), k, list(values), t_bad

    def evaluate(self, t, X0, Xd0, Xdd0):
        X0[:] = self.X
        if t >= self.t_bad:
            X0[self.k:self.k + len(self.values)] = self.values
        for i in range(6):
            Xd0[i] = Xdd0[i] = 0.0


@pytest.mark.parametrize("k, values, fault", [
    (3, [1, 0, 0, 0, 1, 0, 0, 0, 1], FAULT_REFERENCE_NONFINITE),   # an int rotation: refused
    (0, [0, 0, 1], 0),                                  # int positions: taken
    (0, [10 ** 400], FAULT_TORQUE_NONFINITE),           # taken, but no float: the arithmetic
    (5, ["0"], FAULT_TORQUE_NONFINITE),                 # not a number
    (1, [math.nan], FAULT_REFERENCE_NONFINITE),         # latched in C
    (8, [math.inf], FAULT_REFERENCE_NONFINITE)])
def test_c_pose_engine_takes_a_reference_as_the_python_step_does(arms, k, values, fault):
    """The C engine latches the Python step's fault, joint and fault_detail whatever the
    reference holds (ints, an int no float holds, a string, nan, inf; C-latched faults too)."""
    mod = arms["ur5"]
    X = mod.fk_pose([0.1, -1.2, 1.4, -0.6, 1.2, 0.3])
    py, c = _pair(mod, trajectory=Reference(X, k, values, 5 * T))
    _run(py, c, 6, 8, 3, {})
    assert py.fault == fault
    assert (c.fault, c.fault_joint, c.fault_detail) == (py.fault, py.fault_joint,
                                                        py.fault_detail)


def test_c_pose_step_faults_on_a_reference_that_is_not_a_rotation(arms):
    mod = arms["panda"]
    X = mod.fk_pose([0.0, -0.5, 0.0, -2.0, 0.0, 1.6, 0.8])
    py, c = _pair(mod, trajectory=NotARotation(X, 20 * T))
    _run(py, c, 7, 25, 3, {})
    assert py.fault == c.fault == FAULT_REFERENCE_NONFINITE
    assert c.tau == [0.0] * 7 and c.Fe == [0.0] * 6


# ---------------------------------------------------------------- configuration
def _D(R, v):
    return (R * len(v))(*v)


def test_c_refuses_bad_6d_gains_with_the_rule_codes_and_changes_nothing(arms):
    mod = arms["ur5"]
    py, c = _pair(mod, blend_time=0.0)
    R = c._R
    good = {k: list(getattr(c, k)) for k in "MBK"}
    bad_psd = [1.0 if i == j else 0.0 for i in range(6) for j in range(6)]
    bad_psd[35] = -1e-3
    indefinite = [0.0] * 36
    for i in range(6):
        indefinite[7 * i] = 1.0
    indefinite[1] = indefinite[6] = 2.0                      # symmetric, indefinite
    for M, B, K, rule in ((indefinite, good["B"], good["K"], "M"),
                          (good["M"], good["B"], bad_psd, "K"),
                          (good["M"], bad_psd, good["K"], "B"),
                          (good["M"], good["B"], [math.nan] * 36, "K")):
        rc = c._c_set(c._state, _D(R, M), _D(R, B), _D(R, K))
        assert rc == CONFIG_CODES[rule], rule
        with pytest.raises(RuntimeConfigError) as e:
            py.set_impedance(M=M, B=B, K=K)
        assert e.value.code == rc
    # nothing changed in C: still the Python step's torque
    _run(py, c, 6, 5, 1, {})


def test_c_pose_init_refuses_posture_and_reference_with_the_rule_codes(arms):
    mod = arms["panda"]
    py, c = _pair(mod)
    R, n = c._R, 7
    st = ctypes.create_string_buffer(len(c._state))
    gains = [_D(R, getattr(c, k)) for k in "MBK"]
    kn, bn = _D(R, [10.0] * n), _D(R, [2.0] * n)

    cfg = type(c._cfg).from_buffer_copy(c._cfg)
    cfg.allow_self_motion = 0              # as the C default: the posture task allows it

    def init(stiff, damp, qn, length):
        return c._c_init(st, ctypes.byref(cfg), *gains, stiff, damp, qn, length)
    assert init(kn, bn, None, 0) == 0
    assert init(kn, bn, _D(R, [0.1] * 6), 6) == CONFIG_CODES["q_null"]       # wrong length
    assert init(kn, bn, _D(R, [0.1] * 6 + [math.inf]), 7) == CONFIG_CODES["q_null"]
    assert init(_D(R, [10.0] * 6 + [-1.0]), bn, None, 0) == CONFIG_CODES["nullspace"]
    assert init(kn, None, None, 0) == CONFIG_CODES["nullspace"]
    # accel feedback without a posture task on 7 joints: the self-motion rule
    assert init(None, None, None, 0) == CONFIG_CODES["accel_feedback"]
    for bad, code in (({"q_null": [0.1] * 6}, "q_null"), ({"stiffness": -1.0}, "nullspace")):
        with pytest.raises(RuntimeConfigError) as e:
            ImpedanceController(mod, space="pose", engine="c", nullspace=bad, **GAINS)
        assert e.value.code == CONFIG_CODES[code]
    # the reference: C and Python alike
    X = list(mod.fk_pose([0.0] * 7))
    assert c._c_check_reference(_D(R, X)) == 0
    for k, v in ((3, X[3] * 1.01), (0, math.nan), (4, -X[4])):
        Y = list(X)
        Y[k] = v
        if k == 4:                         # a reflection: a column negated
            Y[4], Y[7], Y[10] = -X[4], -X[7], -X[10]
        assert c._c_check_reference(_D(R, Y)) == CONFIG_CODES["X_hold"], k
        with pytest.raises(RuntimeConfigError) as e:
            ImpedanceController(mod, space="pose", engine="c", X_hold=Y, **GAINS)
        assert e.value.code == CONFIG_CODES["X_hold"]
    # the 3-D init refuses the pose space; the unified strategy is refused in pose
    with pytest.raises(RuntimeConfigError) as e:
        ImpedanceController(mod, space="pose", engine="c", unified=True, **GAINS)
    assert e.value.code == CONFIG_CODES["space"] and "unified" in str(e.value)


def test_the_3d_c_init_refuses_the_pose_space(arms):
    from runtime.cstep import library_of
    mod = arms["ur5"]
    c = ImpedanceController(mod, engine="c", counts_per_rev=[131072] * 6, accel_feedback=False,
                            period=T)
    lib, module, R = library_of(mod)
    init = getattr(lib, f"{module}_step_init")
    init.restype = ctypes.c_int
    cfg = type(c._cfg).from_buffer_copy(c._cfg)
    cfg.space = list(mod.TASK_SPACES).index("pose")
    st = ctypes.create_string_buffer(len(c._state))
    D9 = R * 9
    eye = D9(*[1.0 if i % 4 == 0 else 0.0 for i in range(9)])
    assert init(st, ctypes.byref(cfg), eye, eye, eye) == CONFIG_CODES["space"]


# ---------------------------------------------------------------- property
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2 ** 31), scale=st.sampled_from([1, 50, 5000]),
       ref=st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), min_size=12,
                    max_size=12), gain=st.sampled_from([1.0, 1e3, 1e6]))
def test_c_pose_torque_stays_finite_and_within_limits(arms, seed, scale, ref, gain):
    mod = arms["panda"]
    lim = list(mod.TORQUE_LIMITS)
    c = ImpedanceController(mod, engine="c", space="pose", period=T, M=[3] * 3 + [0.05] * 3,
                            K=[500 * gain] * 3 + [20 * gain] * 3, blend_time=0.0)
    rng = random.Random(seed)
    counts, edges = [0] * 7, [0] * 7
    X = mod.fk_pose([0.0] * 7)

    class Ref:
        def evaluate(self, t, X0, Xd0, Xdd0):
            X0[:] = ref if t > 5 * T else X
            Xd0[:] = ref[:6]
            Xdd0[:] = ref[6:]
    c.trajectory = Ref()
    c._hold_from_first = False
    for k in range(12):
        now = k * 2000 + 1
        for i in range(7):
            d = rng.randint(-scale, scale)
            if d:
                counts[i] += d
                edges[i] = now - rng.randint(0, 1999)
        tau, Fe = c.step(k * T, now, counts, edges)
        assert all(math.isfinite(x) and abs(x) <= lim[i] for i, x in enumerate(tau))
        assert all(math.isfinite(x) for x in Fe)
        if c.fault:
            assert tau == [0.0] * 7


@pytest.mark.parametrize("bad", [
    ("now", 2 ** 62),                      # a C long long beyond +-INPUT_LIMIT: the C check
    ("count", -2 ** 62), ("count", 2 ** 63), ("count", True), ("count", "7"), ("t", math.inf)])
def test_c_pose_step_bad_input_latches_the_pythons_fault_and_message(arms, bad):
    """The C pose step's input path (runtime.cstep_call): the same fault, joint and message
    as the Python pose step for inputs its fast path refuses or the C range check stops."""
    from runtime import faults
    mod = arms["ur5"]
    py, c = _pair(mod)
    n = mod.N_JOINTS
    what, v = bad
    t, now, counts, edges = 0.0035, 3500, [1] * n, [-1] * n
    if what == "now":
        now = v
    elif what == "count":
        counts = [1] * n
        counts[2] = v
    else:
        t = v
    for ctrl in (py, c):
        assert ctrl.step(0.0, 0, [1] * n, [-1] * n)[0] != [0.0] * n
        tau, Fe = ctrl.step(t, now, counts, edges)
        assert ctrl.fault != 0 and tau == [0.0] * n
    assert (c.fault, c.fault_joint, c.fault_message) == (py.fault, py.fault_joint, py.fault_message)
    assert c.fault in (faults.FAULT_INPUT_RANGE, faults.FAULT_INPUT_INVALID,
                       faults.FAULT_INPUT_NONFINITE)


@pytest.mark.parametrize("key", ["ur5", "panda"])
def test_every_model_function_in_c_matches_the_generated_python(arms, key):
    """The C library the pose step links against, function by function, against the
    generated Python (1e-9): on 6- and 7-joint arms the double build composes the pose
    force estimate and forward dynamics of the trig kernels (jacobian_pose_k,
    inverse_dynamics_k, forward_dynamics_k) and the 6-D damped least squares
    (derive/backends/ccompose.py), which the default arm's C tests cannot reach."""
    import json
    from runtime.model import load_generated
    mod = arms[key]
    out_dir = next(p for p in _ARM_DIRS if p.name == key)
    py = load_generated(str(out_dir), backend="python")
    fns = json.loads((out_dir / "manifest.json").read_text())["functions"]
    rng = random.Random(key)
    for name, fn in sorted(fns.items()):
        args = []
        for port in fn["inputs"]:
            m = int(round(port["size"] ** 0.5))
            args.append([rng.uniform(0.5, 3.0) if k % (m + 1) == 0 else 0.0
                         for k in range(port["size"])] if port["name"] in ("M", "B", "K")
                        else [rng.uniform(-2.0, 2.0) for _ in range(port["size"])])
        a, b = getattr(py, name)(*args), getattr(mod, name)(*args)
        a, b = (a if isinstance(a, tuple) else (a,)), (b if isinstance(b, tuple) else (b,))
        for x, y in zip(a, b):
            x, y = (x if isinstance(x, list) else [x]), (y if isinstance(y, list) else [y])
            assert len(x) == len(y)
            for u, v in zip(x, y):
                assert abs(u - v) <= 1e-9 * (1.0 + abs(u)), (key, name, u, v)
