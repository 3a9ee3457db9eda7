"""A 7-joint arm through the whole toolchain: the Franka Panda from its URDF
(tests/data/panda_arm.toml adds encoders and friction), generated (recursive formulation),
run by the runtime controller in the simulator, and by the generated C control step.

* The simulator (sim.simulator, RK4 on the generated forward dynamics, quantized encoders
  on a 1 MHz edge clock) holds the tool at a Cartesian stiffness target: it settles on the
  target, a 12 N push moves it by F / K, and the sensorless force estimate reads the push.
* The generated C step of the 7-joint arm matches the Python controller step for step.
* The bare URDF (no encoder resolution in it) runs in the runtime and the simulator once
  they are given the counts per revolution.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from derive.generate import ROOT, generate
from runtime.controller import ImpedanceController
from cstep_binding import CStep, compile_shared
import gencache
from runtime.loop import EncoderReading, VirtualClock
from runtime.model import load_generated
from runtime.fake_hardware import SimulatedArm
from runtime.trajectory import MinimumJerk
from sim.environments import Push
from sim.simulator import Simulator

ARM_FILE = ROOT / "tests" / "data" / "panda_arm.toml"
Q_READY = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]      # the Panda's "ready" pose
K_TASK = [600.0, 600.0, 800.0]                                  # N/m
PUSH = np.array([12.0, -6.0, 0.0])                              # N, from t = 1.5 s


@pytest.fixture(scope="module")
def panda(tmp_path_factory):
    out = tmp_path_factory.mktemp("panda")
    res = gencache.generate(ARM_FILE, out_root=out, force=True)     # shared with the docs' Panda
    assert f"{res.module}_step.c" in res.files, "the 7-joint arm must get a C control step"
    return load_generated(str(res.out_dir)), res


def test_panda_holds_a_cartesian_stiffness_target(panda):
    mod, _ = panda
    assert mod.N_JOINTS == 7
    X0 = [x + d for x, d in zip(mod.fk_cartesian(Q_READY), (0.02, -0.01, 0.015))]
    # 7 joints for 3 task axes: no acceleration feedback (see ImpedanceController)
    with pytest.raises(Exception, match="null space"):
        ImpedanceController(mod, M=2.0, K=K_TASK, X_hold=X0)
    ctrl = ImpedanceController(mod, space="cartesian", M=2.0, K=K_TASK, X_hold=X0,
                               accel_feedback=False, period=0.002)
    sim = Simulator(mod, ctrl, environment=Push(PUSH, 1.5), q0=Q_READY, record_every=10)
    r = sim.run(3.0)
    assert not r.diverged and r.fault == 0
    t = r.t
    before = (t > 1.2) & (t < 1.5)
    after = t > 2.7
    # settles on the target (gravity, friction and Coriolis compensated by the model)
    err = np.abs(r.x[before] - np.array(X0)).max()
    assert err < 1e-3, f"tool {err * 1e3:.2f} mm from its target"
    # the push moves it by F / K along each axis (the static stiffness of eq. 3)
    disp = r.x[after].mean(axis=0) - np.array(X0)
    np.testing.assert_allclose(disp, PUSH / np.array(K_TASK), atol=1.5e-3)
    # and the sensorless estimate reads the push (within 1 N)
    tc = r.tc
    Fe = r.Fe_est[tc > 2.7].mean(axis=0)
    np.testing.assert_allclose(Fe, PUSH, atol=1.0)
    # the tool is at rest while the arm may drift in its null space (4 degrees of freedom
    # with no stiffness: the model cancels the joints' friction); that self-motion must
    # not grow
    assert np.abs(r.v[after]).max() < 1e-3
    drift_before, drift_after = np.abs(r.qd[before]).max(), np.abs(r.qd[after]).max()
    assert drift_after < 0.2 and drift_after < 2.0 * drift_before + 0.02


def test_c_step_of_the_7_joint_arm_matches_python(panda, tmp_path):
    mod, res = panda
    so = compile_shared(str(res.out_dir), str(tmp_path), opt="-O0")  # conftest.TEST_OPT
    T = 0.002
    X = mod.fk_cartesian(Q_READY)
    traj = MinimumJerk(X, [X[0] - 0.04, X[1] + 0.05, X[2] + 0.03], 0.5, t0=0.05)
    py = ImpedanceController(mod, space="cartesian", M=[1.5, 1.5, 2.0], K=K_TASK,
                             trajectory=traj, period=T, accel_feedback=False,
                             torque_rate_limit=3000.0)
    c = CStep(so, res.module, spaces=mod.TASK_SPACES, n=7)
    c.configure(py.M, py.B, py.K, space="cartesian", period=T, accel_feedback=0,
                torque_rate_limit=3000.0, torque_limits=py.torque_limits)
    clk = VirtualClock()
    sim = SimulatedArm(mod, Q_READY, period=T, clock=clk,
                       contact=lambda t, X_, Xd: (0.0, 5.0, -8.0) if t > 0.3 else (0.0, 0.0, 0.0))
    rd = EncoderReading(7)
    worst = 0.0
    for k in range(400):
        clk.advance(T)
        sim.read(rd)
        tau, Fe = py.step(rd.t, rd.now_ticks, rd.counts, rd.edge_ticks)
        code, ctau, cFe = c.step(rd.t, rd.now_ticks, rd.counts, rd.edge_ticks, py.X0, py.Xd0,
                                 py.Xdd0)
        assert code == py.fault == 0
        q, qd, qdd, _ = c.estimates()
        for name, a, b in (("tau", tau, ctau), ("Fe", Fe, cFe), ("q", py.estimator.q, q),
                           ("qd", py.estimator.qd, qd)):
            np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-9, err_msg=f"{name} at step {k}")
            worst = max(worst, max(abs(x - y) for x, y in zip(a, b)))
        sim.write(tau)
    assert math.isfinite(worst) and max(abs(x) for x in py.tau) > 0.1


def test_the_bare_panda_urdf_runs_in_the_runtime_and_simulator(tmp_path):
    """`make derive ARM=tests/data/robots/panda.urdf TIP=panda_hand_tcp`: the URDF has no
    encoder resolution, so the runtime and the simulator are told it; then they run."""
    from sim.encoder import EncoderModel
    res = generate(ROOT / "tests" / "data" / "robots" / "panda.urdf", out_root=tmp_path,
                   tip="panda_hand_tcp", force=True)
    mod = load_generated(str(res.out_dir))
    assert mod.ENCODER_COUNTS_PER_REV == (None,) * 7
    with pytest.raises(Exception, match="encoder_counts_per_rev"):
        ImpedanceController(mod, accel_feedback=False)
    cpr = [131072] * 7
    X0 = mod.fk_cartesian(Q_READY)
    ctrl = ImpedanceController(mod, M=2.0, K=K_TASK, X_hold=X0, accel_feedback=False,
                               counts_per_rev=cpr, period=0.002)
    r = Simulator(mod, ctrl, encoder=EncoderModel(cpr), q0=Q_READY, record_every=20).run(0.6)
    assert not r.diverged and r.fault == 0
    assert np.abs(r.x[-1] - np.array(X0)).max() < 1e-3
