"""ImpedanceController: closed loop on the simulated arm, safety, blending, allocation."""
import math
import os
import subprocess
import sys
import tracemalloc

import numpy as np
import pytest

from runtime import faults
from runtime.controller import ImpedanceController
from runtime.errors import ModelLoadError, RuntimeConfigError
from runtime.loop import LoopRunner, VirtualClock
from runtime.model import load_generated
from runtime.fake_hardware import SimulatedArm
from runtime.trajectory import Constant, MinimumJerk

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ARM = load_generated("tachi_dd3")
Q0 = [0.2, 0.6, -1.2]
X_0 = ARM.fk_cartesian(Q0)


def closed_loop(T=0.0035, duration=1.0, force=(0.0, 0.0, 0.0), t_force=0.3, X0=None, space="cartesian",
                **ctrl_kw):
    clk = VirtualClock()
    F = tuple(force)
    sim = SimulatedArm(ARM, Q0, period=T, clock=clk,
                       contact=lambda t, X, Xd: F if t >= t_force else (0.0, 0.0, 0.0))
    ref = Constant(X_0 if X0 is None else X0) if space == "cartesian" else None
    c = ImpedanceController(ARM, space=space, period=T, trajectory=ref, **ctrl_kw)
    log = {"t": [], "X": [], "Fe": [], "tau": [], "Xd": []}

    def on_step(k, rd, tau, Fe):
        log["t"].append(sim.t)
        log["X"].append(ARM.fk_cartesian(sim.q))
        J = ARM.jacobian_cartesian(sim.q)
        log["Xd"].append([sum(J[3 * r + i] * sim.qd[i] for i in range(3)) for r in range(3)])
        log["Fe"].append(list(Fe))
        log["tau"].append(list(tau))

    stats = LoopRunner(c, sim, clock=clk, on_step=on_step).run(duration=duration)
    # the loop ends by writing zero torque once and latching FAULT_LOOP_STOPPED
    assert c.fault == faults.FAULT_LOOP_STOPPED and sim.tau == [0.0] * 3
    c.fault_steps = stats.faults            # steps that ran faulted (0 for a clean run)
    return c, {k: np.array(v) for k, v in log.items()}


def test_compliance_static_displacement_and_sensorless_force():
    """Eq. 3 at rest: K (X - X0) = Fe, and the force estimate recovers the applied force.

    (The simulated arm has Coulomb friction that the controller cannot compensate at rest,
    sgn(0) = 0: a dead band of a few mm / ~1 N, hence forces of tens of N.)"""
    F = np.array([30.0, 0.0, -20.0])
    K = 400.0
    c, log = closed_loop(force=F, duration=1.2, M=1.0, K=K)
    assert c.fault_steps == 0
    tail = log["t"] > 1.0
    dX = log["X"][tail].mean(axis=0) - X_0
    np.testing.assert_allclose(dX, F / K, atol=0.004)
    np.testing.assert_allclose(log["Fe"][tail].mean(axis=0), F, atol=1.5)
    # before contact, the estimate is about zero
    pre = (log["t"] > 0.15) & (log["t"] < 0.29)
    assert np.abs(log["Fe"][pre]).max() < 1.5


def test_regulation_critically_damped_no_overshoot():
    X0 = np.array(X_0) + [0.02, -0.01, 0.015]
    c, log = closed_loop(X0=X0, duration=1.0, M=1.0, K=300.0, T=0.002)
    err = log["X"] - X0
    assert np.abs(err[-20:]).max() < 5e-4
    # step of 2 cm: critical damping -> no significant overshoot on any axis
    step = np.array(X_0) - X0
    over = -(err * np.sign(step))           # positive = past the target
    assert over.max() < 0.05 * np.abs(step).max()


def test_acceleration_feedback_sets_apparent_inertia():
    """Paper's collision comparison: with qdd feedback the arm responds to a force step with
    the target inertia M; without, with its own task-space inertia (J I^-1 J^T)^-1."""
    F = np.array([0.0, 0.0, -10.0])
    I = np.array(ARM.inertia(Q0)).reshape(3, 3)
    J = np.array(ARM.jacobian_cartesian(Q0)).reshape(3, 3)
    Lam = np.linalg.inv(J @ np.linalg.solve(I, J.T))
    a_arm = np.linalg.solve(Lam, F)[2]
    res = {}
    M = 0.3
    for fb in (True, False):
        c, log = closed_loop(T=0.001, force=F, t_force=0.2, duration=0.26, M=M, K=1.0, B=0.5,
                             accel_feedback=fb, velocity_cutoff=100.0, accel_cutoff=60.0)
        assert c.fault_steps == 0
        k0 = np.searchsorted(log["t"], 0.22)   # after the estimator's ~20 ms transient
        k1 = np.searchsorted(log["t"], 0.25)
        res[fb] = (log["Xd"][k1, 2] - log["Xd"][k0, 2]) / (log["t"][k1] - log["t"][k0])
    a_target = F[2] / M
    assert abs(res[False] - a_arm) < 0.15 * abs(a_arm)
    assert abs(res[True] - a_target) < 0.3 * abs(a_target)
    assert abs(res[True]) > 1.8 * abs(res[False])


def test_cylindrical_space_compliance():
    Xc = ARM.fk_cylindrical(Q0)
    clk = VirtualClock()
    sim = SimulatedArm(ARM, Q0, period=0.0035, clock=clk)
    c = ImpedanceController(ARM, space="cylindrical", M=[1.0, 0.3, 1.0], K=[300.0, 600.0, 300.0],
                            trajectory=Constant([Xc[0] + 0.01, Xc[1] - 0.02, Xc[2]]))
    stats = LoopRunner(c, sim, clock=clk).run(duration=1.5)
    X = ARM.fk_cylindrical(sim.q)
    assert stats.faults == 0 and c.fault == faults.FAULT_LOOP_STOPPED
    assert X == pytest.approx([Xc[0] + 0.01, Xc[1] - 0.02, Xc[2]], abs=2e-3)


def feed(c, steps, t0=0.0, T=0.0035, w=(0.3, -0.2, 0.1)):
    """Drive a controller with synthetic constant-speed encoder readings (no simulation)."""
    apc = [2 * math.pi / n for n in ARM.ENCODER_COUNTS_PER_REV]
    base = [int(Q0[i] / apc[i]) for i in range(3)]
    for k in range(steps):
        t = t0 + k * T
        now = int(t * 1e6)
        counts = [base[i] + int(w[i] * t / apc[i]) for i in range(3)]
        edges = [now - 7 for i in range(3)]
        yield t, now, counts, edges


def test_saturation_and_rate_limit():
    c = ImpedanceController(ARM, M=1.0, K=5e4, B=500.0, trajectory=Constant([0.2, -0.5, 0.9]),
                            torque_rate_limit=2000.0, warn_passivity=False)
    prev = [0.0, 0.0, 0.0]
    seen_sat = 0
    for args in feed(c, 60):
        tau, _ = c.step(*args)
        assert c.fault == 0
        for i in range(3):
            assert abs(tau[i]) <= ARM.TORQUE_LIMITS[i] + 1e-12
            assert abs(tau[i] - prev[i]) <= 2000.0 * 0.0035 + 1e-9
        prev = list(tau)
        seen_sat |= c.saturated
    assert seen_sat == 0b111 and c.rate_limited == 0
    assert [abs(x) for x in prev] == pytest.approx(list(ARM.TORQUE_LIMITS))


@pytest.mark.parametrize("where", ["t", "count", "edge"])
def test_nonfinite_input_latches_zero_torque_until_reset(where):
    c = ImpedanceController(ARM, M=1.0, K=300.0)
    it = feed(c, 40)
    for _ in range(20):
        tau, _ = c.step(*next(it))
    assert any(abs(x) > 0 for x in tau)
    t, now, counts, edges = next(it)
    if where == "t":
        t = float("nan")
    elif where == "count":
        counts = [counts[0], float("inf"), counts[2]]
    else:
        edges = [edges[0], edges[1], float("nan")]
    tau, Fe = c.step(t, now, counts, edges)
    assert c.fault == faults.FAULT_INPUT_NONFINITE and "non-finite" in c.fault_message
    assert tau == [0.0, 0.0, 0.0] and Fe == [0.0, 0.0, 0.0]
    for args in it:     # good inputs again: still latched
        tau, _ = c.step(*args)
        assert tau == [0.0, 0.0, 0.0]
    c.reset()
    for args in feed(c, 5, t0=1.0):
        tau, _ = c.step(*args)
    assert c.fault == 0 and any(abs(x) > 0 for x in tau)


def test_estimator_fault_and_reference_fault_latch():
    c = ImpedanceController(ARM, M=1.0, K=300.0)
    it = feed(c, 10)
    for _ in range(5):
        c.step(*next(it))
    t, now, counts, edges = next(it)
    c.step(t, now, counts, [edges[0], edges[1], now + 100])   # edge in the future
    assert c.fault == faults.FAULT_EDGE_IN_FUTURE and "elbow" in c.fault_message

    class BadReference:
        def evaluate(self, t, X0, Xd0, Xdd0):
            X0[0], X0[1], X0[2] = math.nan, 0.0, 0.0

    c2 = ImpedanceController(ARM, M=1.0, K=300.0, trajectory=BadReference())
    c2.step(0.0, 0, [1, 2, 3], [-1, -1, -1])
    assert c2.fault == faults.FAULT_REFERENCE_NONFINITE
    c2.reset()
    c2.trip()
    assert c2.fault == faults.FAULT_EXTERNAL


def test_gain_change_is_blended():
    c = ImpedanceController(ARM, M=1.0, K=100.0, B=20.0, blend_time=0.1)
    it = feed(c, 200)
    for _ in range(3):
        c.step(*next(it))
    c.set_impedance(K=[400.0, 100.0, 200.0], B=20.0)
    t0, *_ = args = next(it)
    c.step(*args)
    assert c.K[0] == pytest.approx(100.0)              # blending starts at this step
    for args in it:
        c.step(*args)
        frac = min((args[0] - t0) / 0.1, 1.0)
        assert c.K[0] == pytest.approx(100.0 + 300.0 * frac)
        assert c.K[8] == pytest.approx(100.0 + 100.0 * frac)
        if frac >= 1.0:
            break
    assert c.K[0] == 400.0 and c.K[4] == 100.0 and c.K[8] == 200.0
    with pytest.raises(RuntimeConfigError, match="positive definite"):
        c.set_impedance(M=[-1.0, 1.0, 1.0])
    assert c.K[0] == 400.0                             # unchanged after a rejected change


def test_passivity_warning_on_requested_impedance():
    from runtime.tuning import PassivityWarning
    with pytest.warns(PassivityWarning):
        ImpedanceController(ARM, M=1.0, K=1e5, B=10.0)          # B < K T / 2
    with pytest.warns(PassivityWarning, match="b > K T/2"):
        ImpedanceController(ARM, M=1.0, K=100.0, B=10.0, physical_damping=5.0)


def test_step_does_not_grow_memory_over_many_steps():
    """No allocation retained per step: 20k steps under tracemalloc in make test (a leak of
    one 8-byte float per step would be 160 kB), 100k in make test-all."""
    from sweeps import TEST_ALL
    steps = 100000 if TEST_ALL else 20000
    c = ImpedanceController(ARM, M=1.0, K=300.0, trajectory=MinimumJerk(X_0, [0.5, 0.1, 0.4], 200.0))
    T = 0.0035
    apc = 2 * math.pi / ARM.ENCODER_COUNTS_PER_REV[0]
    base = int(Q0[1] / apc)
    counts = [base, base, base]
    edges = [-1, -1, -1]

    def run(k0, k1):
        for k in range(k0, k1):
            now = k * 3500
            if k % 3 == 0:           # a pulse every third period on joint 0 and 2
                counts[0] += 1
                counts[2] -= 1
                edges[0] = now - 100
                edges[2] = now - 50
            c.step(k * T, now, counts, edges)

    run(0, 2000)
    tracemalloc.start()
    run(2000, 4000)
    before, _ = tracemalloc.get_traced_memory()
    run(4000, 4000 + steps)
    after, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert c.fault == 0 and c.steps == 4000 + steps
    assert after - before < 2048, f"memory grew by {after - before} bytes over {steps} steps"


def test_config_errors_are_clear():
    with pytest.raises(RuntimeConfigError, match="task space 'polar'"):
        ImpedanceController(ARM, space="polar")
    with pytest.raises(RuntimeConfigError, match="M must be"):
        ImpedanceController(ARM, M="heavy")
    with pytest.raises(RuntimeConfigError, match="period"):
        ImpedanceController(ARM, period=0.0)
    with pytest.raises(RuntimeConfigError, match="torque_rate_limit"):
        ImpedanceController(ARM, torque_rate_limit=-1)
    with pytest.raises(ModelLoadError, match="not found"):
        ImpedanceController("no_such_arm")


def test_control_path_runs_without_site_packages():
    """runtime imports only the standard library and the generated module (python -S)."""
    code = (
        "import sys; sys.path.insert(0, %r)\n"
        "from runtime.controller import ImpedanceController\n"
        "from runtime import loop, tuning, estimation, fake_hardware, trajectory, mit_protocol\n"
        "c = ImpedanceController('tachi_dd3', M=1.0, K=300.0)\n"
        "c.step(0.0, 0, [100, 200, 300], [-1, -1, -1])\n"
        "tau, Fe = c.step(0.0035, 3500, [101, 200, 300], [3000, -1, -1])\n"
        "bad = [m for m in ('numpy', 'scipy', 'sympy', 'jinja2', 'casadi', 'can', 'mujoco')\n"
        "       if m in sys.modules]\n"
        "assert not bad, bad\n"
        "print('ok', c.fault, len(tau))\n" % ROOT)
    r = subprocess.run([sys.executable, "-S", "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "ok 0 3"


def test_force_estimate_is_zero_until_a_torque_was_applied():
    """At start (and after reset) no torque has acted yet: gravity must not read as a force."""
    from runtime.controller import ImpedanceController
    c = ImpedanceController("tachi_dd3", K=300.0)
    tau, Fe = c.step(0.0, 0, [0, 0, 0], [-1] * 3)
    assert max(abs(x) for x in tau) > 1.0          # it does command gravity compensation
    assert Fe == [0.0, 0.0, 0.0]
    tau, Fe = c.step(0.0035, 3500, [0, 0, 0], [-1] * 3)
    assert max(abs(x) for x in Fe) < 1e-6          # at rest, compensated: no external force
    c.trip()
    assert c.saturated == 0 and c.rate_limited == 0
    c.reset()
    tau, Fe = c.step(0.007, 7000, [0, 0, 0], [-1] * 3)
    assert Fe == [0.0, 0.0, 0.0]


def test_non_finite_count_names_the_joint():
    from runtime.controller import ImpedanceController
    c = ImpedanceController("tachi_dd3", K=300.0)
    tau, Fe = c.step(0.0, 0, [0, float("nan"), 0], [-1] * 3)
    assert c.fault and tau == [0.0, 0.0, 0.0]
    assert "joint 1: shoulder" in c.fault_message
