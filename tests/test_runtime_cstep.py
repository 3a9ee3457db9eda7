"""The generated C control step: compiles warning-free and matches the Python step to 1e-9."""
import math

import numpy as np
import pytest

from runtime import faults
from runtime.controller import ImpedanceController
from cstep_binding import CStep, compile_shared, step_sources
from runtime.loop import EncoderReading, VirtualClock
from runtime.model import load_generated
from runtime.fake_hardware import SimulatedArm
from runtime.trajectory import MinimumJerk, Sine

from runtime_test_support import require_gcc

ARM = load_generated("tachi_dd3")
Q0 = [0.2, 0.6, -1.2]


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    require_gcc()
    d = tmp_path_factory.mktemp("cstep")
    return compile_shared("tachi_dd3", str(d), opt="-O2")


def test_step_names_the_arm_and_allocates_nothing():
    h1, c1 = step_sources("tachi_dd3")
    h2, c2 = step_sources("generated/tachi_dd3")      # by name or by directory
    assert (h1, c1) == (h2, c2)
    assert "tachi_dd3_impedance_torque_cylindrical" in c1 and "malloc" not in c1
    assert "#define TACHI_DD3_FAULT_ENCODER_JUMP 6" in h1


def flat3(v):
    return [v[0], 0.0, 0.0, 0.0, v[1], 0.0, 0.0, 0.0, v[2]]


def compare(lib, space, method, T=0.0035, accel_feedback=True, steps=400, inject_nan=None,
            retune_at=None, rate=2000.0, limits=None, mode="impedance", obj=None,
            force_alignment=True, unified=None):
    """Close the loop with the Python controller on the simulated arm; replay the same
    readings and references into the C step; return the max differences."""
    if space == "cartesian":
        X = ARM.fk_cartesian(Q0)
        traj = MinimumJerk(X, [X[0] - 0.05, X[1] + 0.08, X[2] + 0.04], 0.6, t0=0.1)
    else:
        X = ARM.fk_cylindrical(Q0)
        traj = Sine(X, [0.03, 0.2, 0.02], [1.0, 0.7, 1.3])
    M, K = [1.0, 0.8, 1.2], [300.0, 200.0, 400.0]
    if space == "cylindrical":
        M, K = [1.0, 0.3, 1.0], [300.0, 600.0, 300.0]
    kw = {}
    if mode == "error_zeroing":
        kw = dict(object_impedance=obj[:3], object_trajectory=obj[3])
    py = ImpedanceController(ARM, space=space, M=M, K=K, trajectory=traj, period=T,
                             estimator=method, accel_feedback=accel_feedback, torque_rate_limit=rate,
                             torque_limits=limits, mode=mode, force_alignment=force_alignment,
                             unified=unified, **kw)
    c = CStep(lib, "tachi_dd3")
    c.configure(py.M, py.B, py.K, space=space, method=method, period=T, accel_feedback=int(accel_feedback),
                torque_rate_limit=rate, torque_limits=py.torque_limits, mode=mode,
                force_alignment=int(force_alignment))
    if mode == "error_zeroing":
        c.set_object(py.object_M, py.object_B, py.object_K, list(obj[3]))
    if unified is not None:
        assert c.set_unified(**unified) == 0
    clk = VirtualClock()
    sim = SimulatedArm(ARM, Q0, period=T, clock=clk,
                       contact=lambda t, X_, Xd: (0.0, 0.0, -15.0) if t > 0.4 else (0.0, 0.0, 0.0))
    rd = EncoderReading(3)
    worst = {"tau": 0.0, "Fe": 0.0, "q": 0.0, "qd": 0.0, "qdd": 0.0}
    events = {"sat": 0, "rl": 0, "faults": 0, "contact": 0}
    for k in range(steps):
        clk.advance(T)
        sim.read(rd)
        t = rd.t
        if inject_nan is not None and k == inject_nan:
            t = float("nan")
        if retune_at is not None and k == retune_at:
            py.set_impedance(M=[0.7, 0.7, 0.7], K=[800.0, 500.0, 300.0])
            c.set_impedance(py._M_to, py._B_to, py._K_to)
        if inject_nan is not None and k == inject_nan + 10:
            py.reset()
            c.reset()
        tau, Fe = py.step(t, rd.now_ticks, rd.counts, rd.edge_ticks, rd.prev_edge_ticks)
        code, ctau, cFe = c.step(t, rd.now_ticks, rd.counts, rd.edge_ticks, py.X0, py.Xd0, py.Xdd0,
                                 rd.prev_edge_ticks)
        assert code == py.fault
        assert c.contact() == [int(x) for x in py.contact]
        events["contact"] += sum(py.contact)
        if unified is not None:
            for i in range(3):
                th, sd, rt = c.object_estimate(i)
                np.testing.assert_allclose(th, py.unified.estimate[i], rtol=1e-9, atol=1e-9,
                                           err_msg=f"object estimate {i} at step {k}")
                assert rt == py.unified.retuned[i]
            events["retunes"] = py.unified.retunes
        q, qd, qdd, status = c.estimates()
        for name, a, b in (("tau", tau, ctau), ("Fe", Fe, cFe), ("q", py.estimator.q, q),
                           ("qd", py.estimator.qd, qd), ("qdd", py.estimator.qdd, qdd)):
            np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-9, err_msg=f"{name} at step {k}")
            worst[name] = max(worst[name], max(abs(x - y) for x, y in zip(a, b)))
        assert status.saturated == py.saturated and status.rate_limited == py.rate_limited
        assert status.fault == py.fault and status.fault_joint == py.fault_joint
        events["sat"] |= py.saturated
        events["rl"] |= py.rate_limited
        events["faults"] += py.fault != 0
        sim.write(tau)
    return worst, events


@pytest.mark.parametrize("space,method,fb", [("cartesian", "pulse_interval", True),
                                             ("cartesian", "difference", True),
                                             ("cartesian", "single_interval", True),
                                             ("cylindrical", "pulse_interval", True),
                                             ("cartesian", "pulse_interval", False)])
def test_c_step_matches_python(lib, space, method, fb):
    worst, events = compare(lib, space, method, accel_feedback=fb, retune_at=150)
    assert events["rl"]          # the start-up ramp exercises the rate limiter
    assert max(worst.values()) < 1e-9


def test_c_step_matches_python_in_eq29_mode_and_without_alignment(lib):
    """Eq. 29 (error zeroing) with an object on z: the contact detector switches the object
    term on when the -15 N push arrives; C and Python agree step by step."""
    X = ARM.fk_cartesian(Q0)
    obj = ([0.2, 0.1, 0.3], [5.0, 2.0, 8.0], [200.0, 300.0, 400.0], [X[0], X[1], X[2] - 0.01])
    worst, events = compare(lib, "cartesian", "pulse_interval", mode="error_zeroing", obj=obj,
                            retune_at=150)
    assert events["contact"] > 50       # the object term was active
    assert max(worst.values()) < 1e-9
    worst, events = compare(lib, "cartesian", "single_interval", force_alignment=False)
    assert max(worst.values()) < 1e-9


def test_c_step_matches_python_with_the_unified_strategy(lib):
    """The unified strategy in C (runtime/unified.py operation for operation): the -15 N push
    on z is detected, estimated and retuned alike; the fault/reset path restores the
    free-space target in both."""
    worst, events = compare(lib, "cartesian", "pulse_interval", unified={"confidence": 0.5},
                            steps=500)
    assert events["contact"] > 50 and events["retunes"] >= 1
    assert max(worst.values()) < 1e-9
    worst, events = compare(lib, "cartesian", "pulse_interval", unified={"confidence": 0.5},
                            steps=500, inject_nan=300)
    assert max(worst.values()) < 1e-9


def test_c_step_matches_python_through_fault_and_reset(lib):
    worst, events = compare(lib, "cartesian", "pulse_interval", inject_nan=120, steps=300)
    assert events["faults"] == 10
    assert max(worst.values()) < 1e-9


def test_c_step_matches_python_at_fast_period_with_saturation(lib):
    worst, events = compare(lib, "cartesian", "pulse_interval", T=0.0002, steps=1500, rate=None,
                            limits=[80.0, 12.0, 30.0])
    assert events["sat"] == 0b010
    assert max(worst.values()) < 1e-9


def test_c_step_faults_and_config_validation(lib):
    c = CStep(lib, "tachi_dd3")
    eye = flat3([1.0, 1.0, 1.0])
    with pytest.raises(Exception, match="velocity_cutoff"):
        c.configure(eye, eye, eye, velocity_cutoff=1000.0)    # above Nyquist at 3.5 ms
    c.configure(eye, flat3([20.0] * 3), flat3([100.0] * 3))
    X = ARM.fk_cartesian(Q0)
    z = [0.0, 0.0, 0.0]
    assert c.step(0.0, 0, [1, 2, 3], [-1, -1, -1], X, z, z)[0] == 0
    code, tau, Fe = c.step(0.0035, 3500, [1, 2, 3], [-1, -1, 9000], X, z, z)
    assert code == faults.FAULT_EDGE_IN_FUTURE and tau == [0.0, 0.0, 0.0]
    assert c.estimates()[3].fault_joint == 2                     # the elbow
    assert c.step(0.007, 7000, [1, 2, 3], [-1, -1, -1], X, z, z)[0] == faults.FAULT_EDGE_IN_FUTURE
    c.reset()
    assert c.step(0.0105, 10500, [1, 2, 3], [-1, -1, -1], [math.nan, 0, 0], z, z)[0] == \
        faults.FAULT_REFERENCE_NONFINITE
