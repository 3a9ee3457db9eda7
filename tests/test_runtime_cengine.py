"""ImpedanceController(..., engine="c") against the pure-Python step (the reference), to 1e-9.

The streams are those of tests/test_runtime_cstep.py (a closed loop on the simulated arm
driven by the Python controller; the C-engine controller gets the same readings), through
retunes, blends, faults and resets, eq. 29 and the unified strategy. Here the C runs behind
the controller's own API: same constructor, step(), fields and faults.
"""
import math

import numpy as np
import pytest

from runtime import faults
from runtime.controller import ImpedanceController
from runtime.cstep import CONFIG_LAYOUT, STATUS_LAYOUT, UNIFIED_LAYOUT
from runtime.errors import ModelLoadError, RuntimeConfigError
from runtime.fake_hardware import SimulatedArm
from runtime.loop import EncoderReading, VirtualClock
from runtime.model import load_generated
from runtime.trajectory import MinimumJerk, Sine
from runtime_test_support import ensure_c_library

PY = load_generated("tachi_dd3", backend="python")
Q0 = [0.2, 0.6, -1.2]


@pytest.fixture(scope="module", autouse=True)
def lib():
    return ensure_c_library()


def pair(space="cartesian", method="pulse_interval", T=0.0035, **kw):
    if space == "cartesian":
        X = PY.fk_cartesian(Q0)
        traj = MinimumJerk(X, [X[0] - 0.05, X[1] + 0.08, X[2] + 0.04], 0.6, t0=0.1)
        M, K = [1.0, 0.8, 1.2], [300.0, 200.0, 400.0]
    else:
        X = PY.fk_cylindrical(Q0)
        traj = Sine(X, [0.03, 0.2, 0.02], [1.0, 0.7, 1.3])
        M, K = [1.0, 0.3, 1.0], [300.0, 600.0, 300.0]
    kw.setdefault("trajectory", traj)
    args = dict(space=space, M=M, K=K, period=T, estimator=method, **kw)
    py = ImpedanceController(PY, **args)
    c = ImpedanceController(PY, engine="c", **args)
    assert type(py) is ImpedanceController and c.engine == "c" and isinstance(c, ImpedanceController)
    return py, c


def run(py, c, steps=400, T=0.0035, inject_nan=None, retune_at=None, trip_at=None,
        push=-15.0):
    clk = VirtualClock()
    sim = SimulatedArm(PY, Q0, period=T, clock=clk,
                       contact=lambda t, X_, Xd: (0.0, 0.0, push) if t > 0.4 else (0.0, 0.0, 0.0))
    rd = EncoderReading(3)
    ev = {"sat": 0, "rl": 0, "faults": 0, "contact": 0, "worst": 0.0}
    for k in range(steps):
        clk.advance(T)
        sim.read(rd)
        t = rd.t
        if inject_nan is not None and k == inject_nan:
            t = float("nan")
        if retune_at is not None and k == retune_at:
            for ctrl in (py, c):
                ctrl.set_impedance(M=[0.7, 0.7, 0.7], K=[800.0, 500.0, 300.0])
        if trip_at is not None and k == trip_at:
            for ctrl in (py, c):
                ctrl.trip(faults.FAULT_EXTERNAL, detail="test")
        if (inject_nan is not None and k == inject_nan + 10) or \
                (trip_at is not None and k == trip_at + 7):
            py.reset()
            c.reset()
        tau, Fe = py.step(t, rd.now_ticks, rd.counts, rd.edge_ticks, rd.prev_edge_ticks)
        ctau, cFe = c.step(t, rd.now_ticks, rd.counts, rd.edge_ticks, rd.prev_edge_ticks)
        assert (ctau, cFe) == c._result and type(ctau) is list
        assert (c.fault, c.fault_joint) == (py.fault, py.fault_joint), k
        assert c.fault_message.split(":")[0] == py.fault_message.split(":")[0]
        assert c.saturated == py.saturated and c.rate_limited == py.rate_limited, k
        assert c.contact == [bool(x) for x in py.contact], k
        for name, a, b in (("tau", tau, ctau), ("Fe", Fe, cFe), ("q", py.estimator.q, c.estimator.q),
                           ("qd", py.estimator.qd, c.estimator.qd),
                           ("qdd", py.estimator.qdd, c.estimator.qdd),
                           ("X0", py.X0, c.X0)):
            np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-9, err_msg=f"{name} at step {k}")
            ev["worst"] = max(ev["worst"], max(abs(x - y) for x, y in zip(a, b)))
        if py.unified is not None:
            for i in range(3):
                th, sd, rt = c.object_estimate(i)
                np.testing.assert_allclose(th, py.unified.estimate[i], rtol=1e-9, atol=1e-9)
                assert rt == bool(py.unified.retuned[i])
            ev["retunes"] = py.unified.retunes
        ev["sat"] |= py.saturated
        ev["rl"] |= py.rate_limited
        ev["faults"] += py.fault != 0
        ev["contact"] += sum(py.contact)
        sim.write(tau)
    return ev


@pytest.mark.parametrize("space,method,fb", [("cartesian", "pulse_interval", True),
                                             ("cartesian", "difference", True),
                                             ("cartesian", "single_interval", True),
                                             ("cylindrical", "pulse_interval", True),
                                             ("cartesian", "pulse_interval", False)])
def test_c_engine_matches_python_with_retune_and_blend(space, method, fb):
    py, c = pair(space, method, accel_feedback=fb, blend_time=0.05, torque_rate_limit=2000.0)
    ev = run(py, c, retune_at=150)
    assert ev["rl"] and ev["worst"] < 1e-9


def test_c_engine_matches_python_through_faults_and_resets():
    py, c = pair()
    ev = run(py, c, inject_nan=120, steps=300)
    assert ev["faults"] == 10
    py, c = pair()
    ev = run(py, c, trip_at=80, steps=200)
    assert ev["faults"] == 7


def _faults_alike(py, c, steps=20):
    """Both on the same readings: the same fault and message at every step, the same torque."""
    clk = VirtualClock()
    sim = SimulatedArm(PY, Q0, period=0.0035, clock=clk)
    rd = EncoderReading(3)
    for k in range(steps):
        clk.advance(0.0035)
        sim.read(rd)
        out = [x.step(rd.t, rd.now_ticks, rd.counts, rd.edge_ticks) for x in (py, c)]
        assert (c.fault, c.fault_message) == (py.fault, py.fault_message), k
        np.testing.assert_allclose(out[1][0], out[0][0], rtol=1e-9, atol=1e-9)
        sim.write(out[0][0])


class Raises:
    """A trajectory that holds X, then raises from t_bad on."""

    def __init__(self, X, t_bad):
        self.X, self.t_bad = list(X), t_bad

    def evaluate(self, t, X0, Xd0, Xdd0):
        if t >= self.t_bad:
            raise ValueError("no reference " + "x" * 300)
        X0[:] = self.X
        Xd0[:] = Xdd0[:] = [0.0, 0.0, 0.0]


def test_c_engine_latches_the_pythons_fault_for_a_raising_trajectory():
    """A trajectory that raises is a fault with the Python step's code and message, never an
    exception out of step() (engine="c" let it through)."""
    py, c = pair(trajectory=Raises(PY.fk_cartesian(Q0), 0.05))
    _faults_alike(py, c)
    assert py.fault == faults.FAULT_REFERENCE_NONFINITE and c.tau == [0.0] * 3
    assert "raised ValueError" in c.fault_message


class HugeInt:
    """X0 holds an int no float holds from t_bad on (the Python step's eq. 8 overflows)."""

    def __init__(self, X, t_bad):
        self.X, self.t_bad = list(X), t_bad

    def evaluate(self, t, X0, Xd0, Xdd0):
        X0[:] = self.X if t < self.t_bad else [self.X[0], self.X[1], 10 ** 400]
        Xd0[:] = Xdd0[:] = [0.0, 0.0, 0.0]


def test_c_engine_latches_the_pythons_fault_for_a_huge_int_reference():
    py, c = pair(trajectory=HugeInt(PY.fk_cartesian(Q0), 0.05))
    _faults_alike(py, c)
    assert py.fault == faults.FAULT_TORQUE_NONFINITE and "OverflowError" in c.fault_message


@pytest.mark.parametrize("law", ["sign", "none", "deadband", "tanh", "hybrid"])
def test_c_engine_matches_python_with_every_friction_law(law):
    """Every friction law (runtime/friction.py, runtime/c/step_friction.c; tachi_dd3's Cr is
    0.6, 0.5, 0.3 N*m) to 1e-9 through a gain blend, a fault and a reset; the default band
    (4 counts per period) is crossed by the trajectory's rates."""
    py, c = pair(friction={"law": law, "ratio": 0.3}, blend_time=0.05)
    assert py.friction.active and c.friction.law == law
    ev = run(py, c, steps=200, retune_at=40, trip_at=150)
    assert ev["faults"] == 7 and ev["worst"] < 1e-9
    assert (law == "none") == (py.friction.comp == [0.0] * 3)


def test_c_engine_matches_python_in_eq29_mode_and_with_the_unified_strategy():
    X = PY.fk_cartesian(Q0)
    obj = ([0.2, 0.1, 0.3], [5.0, 2.0, 8.0], [200.0, 300.0, 400.0])
    py, c = pair(mode="error_zeroing", object_impedance=obj,
                 object_trajectory=[X[0], X[1], X[2] - 0.01])
    assert run(py, c, retune_at=150)["contact"] > 50
    py, c = pair(unified={"confidence": 0.5})
    ev = run(py, c, steps=500, inject_nan=300)
    assert ev["contact"] > 50 and ev["retunes"] >= 1


def test_c_engine_holds_the_first_pose_and_saturates_alike():
    py, c = pair(T=0.0002, trajectory=None, torque_rate_limit=None,
                 torque_limits=[80.0, 12.0, 30.0])
    ev = run(py, c, T=0.0002, steps=1500, push=-60.0)
    assert c.trajectory.X == py.trajectory.X
    assert ev["sat"]


BAD = [((0.0035, 3500, [1, 2, 3, 4], [-1, -1, -1]), faults.FAULT_INPUT_INVALID),
       ((0.0035, 3500, [1, 2 ** 63, 3], [-1, -1, -1]), faults.FAULT_INPUT_RANGE),
       ((math.nan, 3500, [1, 2, 3], [-1, -1, -1]), faults.FAULT_INPUT_NONFINITE),
       ((0.0035, 3500, [1, "2", 3], [-1, -1, -1]), faults.FAULT_INPUT_INVALID),
       # within a C long long but beyond +-INPUT_LIMIT: refused by the C check before the
       # step runs, named by the Python checks
       ((0.0035, 2 ** 62, [1, 2, 3], [-1, -1, -1]), faults.FAULT_INPUT_RANGE),
       ((0.0035, 3500, [1, 2, 3], [-1, -2 ** 62, -1]), faults.FAULT_INPUT_RANGE),
       ((0.0035, 3500, [1, True, 3], [-1, -1, -1]), faults.FAULT_INPUT_INVALID),
       ((0.0035, 3500, (c for c in [1, 2, 3]), [-1, -1, -1]), faults.FAULT_INPUT_INVALID)]


@pytest.mark.parametrize("args,code", BAD)
def test_c_engine_bad_input_latches_the_pythons_fault_and_message(args, code):
    py, c = pair(trajectory=None)
    for ctrl in (py, c):
        assert ctrl.step(0.0, 0, [1, 2, 3], [-1, -1, -1])[0] != [0.0] * 3
        tau, Fe = ctrl.step(*args)
        assert ctrl.fault == code and tau == [0.0] * 3 and Fe == [0.0] * 3
    assert c.fault_message == py.fault_message and c.fault_joint == py.fault_joint
    assert c.step(0.007, 7000, [1, 2, 3], [-1, -1, -1])[0] == [0.0] * 3    # latched


def test_c_engine_takes_integral_floats_and_numpy_ints_as_python_does():
    py, c = pair(trajectory=None)
    for args in ((0.0, 0, [1, 2, 3], [-1, -1, -1]), (0.0035, 3500.0, [1, 2.0, 3], [-1, -1, -1]),
                 (np.float64(0.007), np.int64(7000), np.array([2, 3, 4]), [6990, 6995, 6999])):
        want = py.step(*args)
        got = c.step(*args)
        assert py.fault == c.fault == 0, (py.fault_message, c.fault_message)
        np.testing.assert_allclose(got[0], want[0], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("obj", [False, True])
def test_c_engine_a_raising_trajectory_latches_the_pythons_fault(obj):
    class Boom:
        def evaluate(self, t, X0, Xd0, Xdd0):
            raise RuntimeError("generator crashed")
    kw = (dict(mode="error_zeroing", object_impedance=(1.0, 10.0, 100.0), trajectory=None,
               object_trajectory=Boom()) if obj else dict(trajectory=Boom()))
    py, c = (ImpedanceController(PY, engine=e, M=1.0, K=300.0, period=0.0035, **kw)
             for e in ("python", "c"))
    for ctrl in (py, c):
        tau, Fe = ctrl.step(0.0, 0, [1, 2, 3], [-1, -1, -1])      # never raises
        assert ctrl.fault == faults.FAULT_REFERENCE_NONFINITE and tau == [0.0] * 3
    assert c.fault_message == py.fault_message and "raised RuntimeError" in c.fault_message


def test_c_engine_refuses_what_python_refuses_and_needs_a_library(tmp_path):
    with pytest.raises(RuntimeConfigError, match="velocity_cutoff"):
        ImpedanceController(PY, engine="c", velocity_cutoff=1000.0)
    with pytest.raises(RuntimeConfigError, match="engine must be"):
        ImpedanceController(PY, engine="rust")
    import shutil
    d = tmp_path / "tachi_dd3"
    shutil.copytree(PY.__file__.rsplit("/", 1)[0], d, ignore=shutil.ignore_patterns(".*"))
    mod = load_generated(str(d), backend="python")
    with pytest.raises(ModelLoadError, match="no compiled C library") as ei:
        ImpedanceController(mod, engine="c")
    assert "\n" not in str(ei.value)
    assert type(ImpedanceController(mod, engine="auto")) is ImpedanceController
    assert ImpedanceController(PY, engine="auto").engine == "c"


def test_the_layouts_are_the_generators():
    from derive.backends.cstep import CONFIG_FIELDS, STATUS_FIELDS
    from derive.backends.cstep import _unified_defaults  # noqa: F401 (exists)
    assert [(n, t, p) for n, t, p, _ in CONFIG_FIELDS] == list(CONFIG_LAYOUT)
    assert [(n, t) for n, t, _, _ in STATUS_FIELDS] == list(STATUS_LAYOUT)
    assert [n for n, _ in UNIFIED_LAYOUT] == ["window", "forgetting", "confidence",
                                                "min_samples", "retune_change", "B_min",
                                                "compute_delay", "phase_margin", "prior_sd"]
