"""The pose space end to end: arm files, the Python runtime's 6-D controller and null-space
posture, and short closed-loop simulations (qualitative; the figures are in
docs/runtime.md, from `python -m sim.pose_runs`).

The generated pose functions themselves are checked against Pinocchio in
tests/test_formulations.py (UR5, Panda, random general 6- and 7-joint arms).
"""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin   # no importorskip: these tests must fail without it
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from derive.armfile import ArmFileError, parse_arm
from derive.armload import load_arm
from derive.generate import ROOT
from derive.random_arm import random_arm_data
from runtime.controller import ImpedanceController
from runtime.config_rules import CONFIG_CODES
from runtime.errors import RuntimeConfigError
from runtime.pose import PoseController
from sim import pose_runs

ROBOTS = ROOT / "tests" / "data" / "robots"


@pytest.fixture(scope="module")
def arms(gen_urdf_robots):
    from runtime.model import load_generated
    return {k: load_generated(gen_urdf_robots(k).out_dir) for k in ("ur5", "panda")}


# ---------------------------------------------------------------- arm files
def test_pose_is_refused_below_six_joints():
    data = random_arm_data(np.random.default_rng(3), 5)
    data["task"]["spaces"] = ["cartesian", "pose"]
    with pytest.raises(ArmFileError) as e:
        parse_arm(data, source="five.toml")
    (line,) = e.value.problems
    assert line.startswith("five.toml: task.spaces: 'pose' needs at least 6 joints")
    assert "has 5" in line and "'cartesian'" in line


@pytest.mark.parametrize("key, tip", [("ur5", "tool0"), ("panda", "panda_hand_tcp")])
def test_urdf_import_keeps_the_tip_frame_and_adds_pose(key, tip):
    urdf = ROBOTS / ("ur5_robot.urdf" if key == "ur5" else "panda.urdf")
    arm = load_arm(urdf, tip=tip)
    assert arm.task_spaces == ("cartesian", "cylindrical", "pose")
    model = pin.buildModelFromUrdf(str(urdf))
    f = model.frames[model.getFrameId(tip)]
    # the tip frame in the last moving joint's frame, as Pinocchio places it
    assert model.names[f.parentJoint] == list(
        arm.raw["provenance"]["urdf_import"]["joint_names"].values())[-1]
    from derive.armfile import rpy_matrix
    np.testing.assert_allclose(rpy_matrix(arm.ee_rpy), f.placement.rotation, atol=1e-12)
    np.testing.assert_allclose(arm.ee_point, f.placement.translation, atol=1e-12)
    assert any(abs(x) > 0.1 for x in arm.ee_rpy)      # a real orientation, not identity


# ---------------------------------------------------------------- configuration
def _ctrl(mod, **kw):
    kw.setdefault("M", [3, 3, 3, 0.05, 0.05, 0.05])
    kw.setdefault("K", [500, 500, 500, 20, 20, 20])
    return ImpedanceController(mod, space="pose", period=0.002,
                               counts_per_rev=[131072] * mod.N_JOINTS, **kw)


@pytest.mark.parametrize("kw, code, words", [
    ({"M": [3, 3, -3, 1, 1, 1]}, "M", "M must be finite, with a positive definite"),
    ({"K": [500] * 5}, "K", "K must be 6 diagonal values"),
    ({"K": np.diag([1, 1, 1, 1, 1, 0.0]).tolist()}, "K", "K must be finite"),
    ({"B": [10, 10, 10, -1, 1, 1]}, "B", "B must be finite, with a positive semidefinite"),
    ({"M": [3, 3, 3, 1, 1, math.nan]}, "M", "M must be finite"),
])
def test_bad_6d_gains_are_refused_with_the_rule_code(arms, kw, code, words):
    with pytest.raises(RuntimeConfigError) as e:
        _ctrl(arms["ur5"], **kw)
    assert e.value.code == CONFIG_CODES[code]
    assert str(e.value).startswith(words) and "\n" not in str(e.value)


def test_bad_pose_references_and_posture_are_refused(arms):
    R = np.eye(3)
    R[0, 1] = 0.1                                      # not orthonormal
    with pytest.raises(RuntimeConfigError, match=r"X_hold: the orientation R is not orthonormal"):
        _ctrl(arms["ur5"], X_hold=([0.3, 0.1, 0.4], R.tolist()))
    with pytest.raises(RuntimeConfigError, match=r"det = -1.*reflection"):
        _ctrl(arms["ur5"], X_hold=([0.3, 0.1, 0.4], np.diag([1.0, 1.0, -1.0]).tolist()))
    with pytest.raises(RuntimeConfigError, match=r"q_null must be 7 finite angles"):
        _ctrl(arms["panda"], nullspace={"q_null": [0.0] * 6})
    with pytest.raises(RuntimeConfigError, match=r"unified strategy is not available"):
        _ctrl(arms["ur5"], unified=True)
    with pytest.raises(RuntimeConfigError) as e:       # 3 joints: no pose generated
        ImpedanceController("tachi_dd3", space="pose")
    assert e.value.code == CONFIG_CODES["space"]


def test_the_posture_task_allows_acceleration_feedback(arms):
    assert isinstance(_ctrl(arms["panda"]), PoseController)       # posture on by default
    with pytest.raises(RuntimeConfigError) as e:
        _ctrl(arms["panda"], nullspace=False)
    assert e.value.code == CONFIG_CODES["accel_feedback"]
    assert _ctrl(arms["panda"], nullspace=False, accel_feedback=False).posture is None
    assert _ctrl(arms["ur5"]).posture is None                    # 6 joints: no self-motion


# ---------------------------------------------------------------- the null-space law
def test_the_posture_torque_produces_no_task_force_and_qdd_splits(arms):
    """N^T tau_0 leaves J I^-1 (N^T tau_0) = 0 (no task acceleration, so no task force
    through Jbar^T), and qdd_t = Jbar J qdd has J qdd_t = J qdd and (1 - Jbar J) qdd_t = 0."""
    from runtime.nullspace import Posture
    mod = arms["panda"]
    n = mod.N_JOINTS
    rng = np.random.default_rng(11)
    p = Posture(mod, n, 6, stiffness=rng.uniform(1, 20, n), damping=rng.uniform(0, 3, n))
    worst = 0.0
    for _ in range(200):
        q, qd, qn, qdd = (rng.uniform(-2, 2, n) for _ in range(4))
        p.set_q_null(qn)
        J = mod.jacobian_pose(q.tolist())
        Jm = np.reshape(J, (6, n))
        I = np.reshape(mod.inertia(q.tolist()), (n, n))
        if np.linalg.cond(Jm @ np.linalg.solve(I, Jm.T)) > 1e6:
            continue                                   # near a singularity
        assert p.update(q.tolist(), J)
        tau = p.add_torque(q.tolist(), qd.tolist(), [0.0] * n)
        tau0 = -np.asarray(p.K) * (q - qn) - np.asarray(p.B) * qd
        acc = Jm @ np.linalg.solve(I, tau)
        scale = np.abs(Jm @ np.linalg.solve(I, tau0)).max() + 1e-300
        worst = max(worst, np.abs(acc).max() / scale)
        qt = np.array(p.task_qdd(qdd.tolist(), [0.0] * n))
        np.testing.assert_allclose(Jm @ qt, Jm @ qdd, rtol=1e-8, atol=1e-8)
        Lam = np.linalg.inv(Jm @ np.linalg.solve(I, Jm.T))
        Jbar = np.linalg.solve(I, Jm.T) @ Lam
        np.testing.assert_allclose(qt, Jbar @ Jm @ qdd, rtol=1e-8, atol=1e-8)
    assert worst < 1e-9, f"the posture torque accelerates the task: {worst:.3g}"


# ---------------------------------------------------------------- the step never raises
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_the_pose_step_never_raises_and_stays_within_limits(arms, data):
    key = data.draw(st.sampled_from(["ur5", "panda"]))
    mod = arms[key]
    n = mod.N_JOINTS
    c = _ctrl(mod, torque_rate_limit=None)
    big = st.integers(-(2 ** 40), 2 ** 40)
    odd = st.one_of(big, st.floats(allow_nan=True, allow_infinity=True), st.none(),
                    st.text(max_size=2))
    t = 0.0
    for k in range(data.draw(st.integers(1, 6))):
        counts = data.draw(st.lists(st.one_of(big, odd) if k % 3 == 2 else big,
                                    min_size=n, max_size=n))
        edges = data.draw(st.lists(st.integers(-1, 10 ** 6), min_size=n, max_size=n))
        t += 0.002
        tau, Fe = c.step(t, int(t * 1e6), counts, edges)
        assert len(tau) == n and len(Fe) == 6
        assert all(math.isfinite(x) and abs(x) <= lim * (1 + 1e-12)
                   for x, lim in zip(tau, mod.TORQUE_LIMITS))
        assert all(math.isfinite(x) for x in Fe)
        if c.fault:
            assert all(x == 0.0 for x in tau) and c.fault_message


def test_the_returned_lists_are_output_only_in_the_pose_space(arms):
    """A caller that changes (tau, Fe) in place changes nothing of the next result, and a
    latched fault hands out zeros whatever was done to the lists (as in 3-D)."""
    from runtime.fake_hardware import SimulatedArm
    from runtime.loop import EncoderReading, VirtualClock
    mod = arms["ur5"]
    q0 = list(pose_runs.UR5_Q0)
    runs = []
    for hostile in (False, True):
        c = _ctrl(mod)
        sim = SimulatedArm(mod, q0, period=0.002, clock=VirtualClock(),
                           counts_per_rev=[131072] * mod.N_JOINTS)
        rd, seen = EncoderReading(mod.N_JOINTS), []
        for _ in range(60):
            sim.clock.advance(0.002)
            sim.read(rd)
            tau, Fe = c.step(rd.t, rd.now_ticks, rd.counts, rd.edge_ticks)
            seen.append((list(tau), list(Fe)))
            sim.write(seen[-1][0])
            if hostile:
                tau[0] += 5.0
                Fe[3] = 1e3
        runs.append(seen)
        c.trip()
        for _ in range(3):
            tau, Fe = c.step(rd.t, rd.now_ticks, rd.counts, rd.edge_ticks)
            assert tau == [0.0] * mod.N_JOINTS and Fe == [0.0] * 6
            tau[1] = 7.0
    assert runs[0] == runs[1]


# ---------------------------------------------------------------- short simulations
def test_ur5_push_and_twist_give_f_over_k(arms):
    r = pose_runs.ur5_compliance(arms["ur5"], t_push=(0.2, 0.9), t_twist=(1.1, 1.8), t_end=2.6,
                                dt=1e-3)
    assert r["fault"] == 0
    assert abs(r["x_ratio"] - 1.0) < 0.05, r
    assert abs(r["rz_ratio"] - 1.0) < 0.05, r
    assert abs(r["Fe_push"][0] - 10.0) < 1.0 and max(abs(x) for x in r["Fe_push"][3:]) < 0.5, r
    assert r["return_mm"] < 0.3 and r["return_deg"] < 0.1, r


def test_panda_elbow_moves_in_the_null_space_and_the_tool_does_not(arms):
    r = pose_runs.panda_nullspace(arms["panda"], t_push=(0.2, 0.7), t_end=0.8, dt=1e-3)
    assert r["fault"] == 0
    assert r["elbow_deg"] > 2.0, r
    assert r["tool_mm"] < 1.0 and r["tool_deg"] < 0.3, r


def test_a_posture_target_moves_the_tool_only_without_the_projector(arms):
    """The projector is what keeps the posture task out of the tool's impedance."""
    q_null = [a + (0.3 if i == 2 else 0.0) for i, a in enumerate(pose_runs.PANDA_Q0)]
    kw = dict(q_null=q_null, t_push=(0.2, 0.6), t_end=0.6, dt=1e-3)
    good = pose_runs.panda_nullspace(arms["panda"], **kw)
    bad = pose_runs.panda_nullspace(arms["panda"], project=False, **kw)
    assert good["fault"] == 0 and good["joint_motion_deg"] > 1.0, good
    assert good["tool_mm"] < 1.0, good
    assert bad["tool_mm"] > 3 * max(good["tool_mm"], 0.3), (good, bad)


def test_cartesian_on_a_redundant_arm_gets_the_posture_task(arms):
    """n = 7, 3 task axes: with nullspace=True accel feedback is allowed and the hold is
    stable (without it, it is refused; see test_the_posture_task_allows_...)."""
    from runtime.fake_hardware import EncoderModel
    from sim.simulator import Simulator
    mod = arms["panda"]
    with pytest.raises(RuntimeConfigError):
        ImpedanceController(mod, space="cartesian", counts_per_rev=[131072] * 7)
    c = ImpedanceController(mod, space="cartesian", M=2.0, K=500.0, period=0.002,
                            counts_per_rev=[131072] * 7, velocity_cutoff=100.0,
                            accel_cutoff=50.0, nullspace={"stiffness": 5.0, "damping": 1.0})
    assert c.posture is not None and c.posture.m == 3
    r = Simulator(mod, c, encoder=EncoderModel([131072] * 7), dt=1e-3,
                  q0=list(pose_runs.PANDA_Q0)).run(0.5)
    assert r.fault == 0 and np.degrees(np.abs(r.q - r.q[0]).max()) < 2.0


def test_target_inertia_outside_twice_lambda_warns_at_the_first_posture(arms):
    # eq. 14 in 6-D: with accel feedback, eig(Lambda^-1 M) must lie in (0, 2)
    import warnings
    from runtime.pose import apparent_inertia
    from runtime.tuning import InertiaShapingWarning, inertia_shaping_eigs
    m = arms["ur5"]
    q0 = list(pose_runs.UR5_Q0)
    L = np.array(apparent_inertia(m, q0))
    w = inertia_shaping_eigs(L.tolist(), (0.5 * L).tolist(), warn=False)
    assert np.allclose(w, 0.5, atol=1e-9)
    bad = [2.0, 2.0, 2.0, 0.05, 0.05, 0.05]     # a hand-picked diagonal M (docs/runtime.md)
    wb = inertia_shaping_eigs(L.tolist(), np.diag(bad).tolist(), warn=False)
    assert max(wb) > 2.0
    cpr = [pose_runs.COUNTS] * 6

    def first_step(M):
        c = ImpedanceController(m, space="pose", M=M, K=pose_runs.UR5_K, period=0.002,
                                counts_per_rev=cpr)
        with warnings.catch_warnings(record=True) as rec:
            warnings.simplefilter("always")
            c.step(0.0, 0, [round(x / (2 * math.pi) * pose_runs.COUNTS) for x in q0], [-1] * 6)
        return c, [r for r in rec if issubclass(r.category, InertiaShapingWarning)]
    c, rec = first_step(np.diag(bad).tolist())
    assert len(rec) == 1 and "outside (0, 2)" in str(rec[0].message)
    assert max(c.inertia_eigenvalues) == pytest.approx(max(wb), rel=1e-3)
    c, rec = first_step((0.5 * L).tolist())
    assert rec == [] and max(c.inertia_eigenvalues) < 2.0
    with warnings.catch_warnings(record=True) as rec2:     # and after set_impedance
        warnings.simplefilter("always")
        c.set_impedance(M=np.diag(bad).tolist())
    assert any(issubclass(r.category, InertiaShapingWarning) for r in rec2)
