"""Nothing hard-codes 3 joints: a 2-joint and a 4-joint arm go through the whole pipeline."""
import importlib.util
import re
from pathlib import Path

import numpy as np
import pytest

from derive.generate import generate

ROOT = Path(__file__).resolve().parent.parent


def _variant(tmp, n):
    base = (ROOT / "arms" / "tachi_dd3.toml").read_text()
    i = base.index('[[joint]]\nname = "elbow"')
    j = base.index("[end_effector]")
    elbow = base[i:j]
    if n == 2:
        text = base[:i] + base[j:]
        text = text.replace('point = [0.35, 0.0, 0.0]', 'point = [0.4, 0.0, 0.0]')
    else:
        wrist = (elbow.replace('name = "elbow"', 'name = "wrist"')
                 .replace("origin_xyz = [0.4, 0.0, 0.0]", "origin_xyz = [0.35, 0.0, 0.0]")
                 .replace("axis = [0.0, -1.0, 0.0]", "axis = [1.0, 0.0, 0.0]"))
        text = base[:j] + wrist + base[j:]
        text = text.replace('point = [0.35, 0.0, 0.0]', 'point = [0.1, 0.0, 0.05]')
    text = re.sub(r'name = "tachi_dd3"', f'name = "chain{n}"', text)
    p = tmp / f"chain{n}.toml"
    p.write_text(text)
    res = generate(p, out_root=tmp / "gen", force=True)
    spec = importlib.util.spec_from_file_location(f"chain{n}", res.out_dir / f"chain{n}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod, res


@pytest.fixture(scope="module", params=[2, 4])
def chain(request, tmp_path_factory):
    return request.param, *_variant(tmp_path_factory.mktemp(f"chain{request.param}"),
                                    request.param)


def test_generated_sizes(chain):
    n, mod, _ = chain
    assert mod.N_JOINTS == n
    q = [0.3] * n
    assert len(mod.inertia(q)) == n * n
    assert len(mod.jacobian_cartesian(q)) == 3 * n


def test_inverse_and_forward_dynamics_agree(chain):
    n, mod, _ = chain
    rng = np.random.default_rng(n)
    for _ in range(200):
        q, qd, qdd = (list(rng.uniform(-2, 2, n)) for _ in range(3))
        tau = mod.inverse_dynamics(q, qd, qdd)
        back = mod.forward_dynamics(q, qd, tau)
        assert np.allclose(back, qdd, rtol=1e-9, atol=1e-9)


def test_force_estimate_recovers_external_force(chain):
    n, mod, _ = chain
    rng = np.random.default_rng(10 + n)
    undamped = 0
    for _ in range(200):
        q, qd, qdd = (list(rng.uniform(-1.2, 1.2, n)) for _ in range(3))
        J = np.array(mod.jacobian_cartesian(q)).reshape(3, n)
        Fe = rng.uniform(-5, 5, 3)
        if n < 3:                       # only forces in the range of J are observable
            Fe = J @ np.linalg.solve(J.T @ J, J.T @ Fe)
        Ta = np.array(mod.inverse_dynamics(q, qd, qdd)) - J.T @ Fe
        est, status = mod.force_estimate_cartesian(q, qd, qdd, list(Ta))
        assert np.all(np.isfinite(est))
        if status[0] == 0.0:
            undamped += 1
            assert np.allclose(est, Fe, rtol=1e-8, atol=1e-8)
    # the check above must have run: most random states are far from a singularity
    assert undamped >= 150, f"only {undamped} of 200 states were undamped"


def test_inertia_matches_pinocchio(chain):
    import pinocchio as pin     # dev extra: a missing Pinocchio fails, never skips
    n, mod, res = chain
    model = pin.buildModelFromUrdf(str(res.out_dir / f"chain{n}.urdf"))
    from derive.armload import load_arm
    arm = load_arm(res.out_dir.parent.parent / f"chain{n}.toml")
    model.armature = np.array([j.rotor_inertia for j in arm.joints])
    data = model.createData()
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = rng.uniform(-3, 3, n)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        ours = np.array(mod.inertia(list(q))).reshape(n, n)
        assert np.allclose(ours, M, rtol=1e-10, atol=1e-10)


def test_runtime_and_c_step_on_other_chain_lengths(chain, tmp_path):
    """The Python controller closes the loop on a simulated n-joint arm; the generated C
    step, fed the same readings and references, returns the same torques (1e-9)."""
    from runtime.controller import ImpedanceController
    from cstep_binding import CStep, compile_shared
    from runtime.loop import EncoderReading, VirtualClock
    from runtime.fake_hardware import SimulatedArm
    from runtime.trajectory import Sine
    n, mod, res = chain
    so = compile_shared(str(res.out_dir), str(tmp_path), opt="-O0")  # conftest.TEST_OPT
    q0 = [0.2, 0.6, -1.0, 0.3][:n]
    X = mod.fk_cartesian(q0)
    T = 0.0035
    fb = n <= 3            # redundant arms: acceleration feedback is refused (self-motion)
    py = ImpedanceController(mod, M=[1.0, 1.0, 1.0], K=[300.0, 300.0, 300.0],
                             trajectory=Sine(X, [0.02, 0.02, 0.02], [1.0, 0.7, 1.3]), period=T,
                             accel_feedback=fb)
    c = CStep(so, mod.ARM_NAME, n=n)
    c.configure(py.M, py.B, py.K, space="cartesian", method="pulse_interval", period=T,
                torque_rate_limit=py.torque_rate_limit or 0.0, torque_limits=py.torque_limits,
                accel_feedback=int(fb))
    clk = VirtualClock()
    sim = SimulatedArm(mod, q0, period=T, clock=clk)
    rd = EncoderReading(n)
    moved = 0.0
    for k in range(300):
        clk.advance(T)
        sim.read(rd)
        tau, Fe = py.step(rd.t, rd.now_ticks, rd.counts, rd.edge_ticks)
        code, ctau, cFe = c.step(rd.t, rd.now_ticks, rd.counts, rd.edge_ticks,
                                 py.X0, py.Xd0, py.Xdd0)
        assert code == py.fault == 0
        np.testing.assert_allclose(ctau, tau, rtol=1e-9, atol=1e-9, err_msg=f"step {k}")
        np.testing.assert_allclose(cFe, Fe, rtol=1e-9, atol=1e-9, err_msg=f"step {k}")
        moved = max(moved, max(abs(x) for x in tau))
        sim.write(tau)
    assert moved > 0.1          # the loop really commanded torque


@pytest.fixture(scope="module")
def chain4(tmp_path_factory):
    return 4, *_variant(tmp_path_factory.mktemp("chain4r"), 4)


def test_redundant_arm_refuses_acceleration_feedback(chain4, tmp_path):
    """n > 3: eq. 8 with acceleration feedback leaves the self-motion without inertia."""
    n, mod, res = chain4
    from runtime.controller import ImpedanceController
    from cstep_binding import CStep, compile_shared
    from runtime.errors import RuntimeConfigError
    with pytest.raises(RuntimeConfigError, match="null space"):
        ImpedanceController(mod, M=1.0, K=300.0, X_hold=mod.fk_cartesian([0.1] * n))
    ok = ImpedanceController(mod, M=1.0, K=300.0, X_hold=mod.fk_cartesian([0.1] * n),
                             allow_self_motion=True)
    assert ok.accel_feedback
    so = compile_shared(str(res.out_dir), str(tmp_path), opt="-O0")  # conftest.TEST_OPT
    c = CStep(so, mod.ARM_NAME, n=n)
    with pytest.raises(RuntimeConfigError):
        c.configure(ok.M, ok.B, ok.K, accel_feedback=1, torque_limits=ok.torque_limits)
    c.configure(ok.M, ok.B, ok.K, accel_feedback=0, torque_limits=ok.torque_limits)
