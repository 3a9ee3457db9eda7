"""MuJoCo as the plant (sim.mujoco_plant): the model it builds, the encoders it emulates, and the
runtime controller holding pushes and contacts on it through runtime.loop.LoopRunner.

* The MJCF of an arm file is checked against Pinocchio built here, joint by joint, from the
  same arm (an independent model: no MJCF, no URDF backend): mass matrix with the rotor
  inertias, bias forces, viscous damping and the tool point, on the default arm, the UR5 and a
  random 5-joint arm with general geometry.
* The UR5 (no joint friction in its URDF) holds a 10 N push at F / K within 2 % and reads it.
* The default arm with MuJoCo's dry friction (stiction) settles inside the band the static
  friction allows, and the estimate reads the spring force (push + stiction), as it must.
* MuJoCo's own contact with a plane and a pendulum's impact are read by the estimate.
"""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

import mujoco  # installed by make venv (the `mujoco` extra): a missing MuJoCo fails, never skips

from derive.armload import load_arm  # noqa: E402
from derive.frames import joint_frames  # noqa: E402
from derive.inertia import rpy_matrix  # noqa: E402
from derive.random_arm import random_arm  # noqa: E402
from runtime.controller import ImpedanceController  # noqa: E402
from runtime.loop import EncoderReading, VirtualClock  # noqa: E402
from runtime.model import load_generated  # noqa: E402
from runtime.pose import apparent_inertia  # noqa: E402
from sim.mujoco_plant import MujocoPlant, mass_matrix, run_loop  # noqa: E402
from sim.mujoco_scene import Pendulum, Plane, mjcf  # noqa: E402
from sim.scenario import Q_GUESS, X_HOME, make_controller  # noqa: E402
from sim.simulator import ik_cartesian  # noqa: E402

from derive.generate import ROOT  # noqa: E402

DEFAULT = ROOT / "arms" / "tachi_dd3.toml"
UR5 = ROOT / "tests" / "data" / "robots" / "ur5_robot.urdf"
K3 = (600.0, 600.0, 1000.0)


def pin_model(arm):
    """Pinocchio model of an Arm, joint by joint (revolute about `axis` after origin_xyz,
    origin_rpy), armature = rotor inertia, and the tool frame at ee_point."""
    model = pin.Model()
    parent = 0
    for j in arm.joints:
        M = pin.SE3(np.asarray(rpy_matrix(j.origin_rpy)), np.asarray(j.origin_xyz, float))
        parent = model.addJoint(parent, pin.JointModelRevoluteUnaligned(np.asarray(j.axis, float)),
                                M, j.name)
        ixx, iyy, izz, ixy, ixz, iyz = j.link.inertia
        Ic = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        model.appendBodyToJoint(parent, pin.Inertia(j.link.mass, np.asarray(j.link.com, float), Ic),
                                pin.SE3.Identity())
    model.armature = np.array([j.rotor_inertia for j in arm.joints])
    model.gravity.linear = np.asarray(arm.gravity, float)
    return model


def _arms():
    return {"tachi_dd3": load_arm(DEFAULT), "ur5": load_arm(UR5, tip="tool0"),
            "random5": random_arm(np.random.default_rng(7), 5)}


@pytest.mark.parametrize("key", ["tachi_dd3", "ur5", "random5"])
def test_the_mujoco_model_is_the_arm_file(key):
    arm = _arms()[key]
    n = len(arm.joints)
    m = mujoco.MjModel.from_xml_string(mjcf(arm))
    d = mujoco.MjData(m)
    pm = pin_model(arm)
    pd = pm.createData()
    rng = np.random.default_rng(3)
    Dv = np.array([j.viscous_friction for j in arm.joints])
    for i, j in enumerate(arm.joints):                       # the position limits as ranges
        assert bool(m.jnt_limited[i]) == (j.position_limits is not None)
        if j.position_limits is not None:
            np.testing.assert_array_equal(m.jnt_range[i], j.position_limits)
    for _ in range(5):
        q, qd = rng.uniform(-2, 2, n), rng.uniform(-1, 1, n)
        d.qpos[:], d.qvel[:] = q, qd
        mujoco.mj_forward(m, d)
        Mm = mass_matrix(m, d)
        np.testing.assert_allclose(Mm, pin.crba(pm, pd, q), atol=1e-9)
        np.testing.assert_allclose(d.qfrc_bias, pin.nonLinearEffects(pm, pd, q, qd), atol=1e-8)
        np.testing.assert_allclose(d.qfrc_passive, -Dv * qd, atol=1e-12)
        pin.forwardKinematics(pm, pd, q)
        R, o = pd.oMi[n].rotation, pd.oMi[n].translation
        np.testing.assert_allclose(d.site_xpos[m.site("tool").id],
                                   o + R @ np.asarray(arm.ee_point), atol=1e-12)
        # and the numeric frames of derive.frames (the drawing's) agree too
        np.testing.assert_allclose(joint_frames(arm, q)[-1][1], o, atol=1e-12)


def test_the_mujoco_model_is_the_arm_file_fails_on_a_wrong_model():
    """The check above can fail: a rotor inertia left out shows in the mass matrix."""
    arm = _arms()["tachi_dd3"]
    xml = mjcf(arm).replace('armature="0.012"', 'armature="0.0"')
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    Mm = mass_matrix(m, d)
    pm = pin_model(arm)
    ref = pin.crba(pm, pm.createData(), np.zeros(3))      # with model.armature
    assert abs(Mm[0, 0] - ref[0, 0]) > 0.01


def test_the_encoders_follow_mujoco():
    """Counts are floor(q / delta) of MuJoCo's angle at each read; edge stamps are in the
    past, on the 1 MHz clock, and move with the counts."""
    arm = load_arm(DEFAULT)
    clk = VirtualClock()
    plant = MujocoPlant(arm, [0.0, 0.3, -0.6], period=0.0035, clock=clk)
    rd = EncoderReading(3)
    plant.write([0.0, 0.0, 0.0])                  # no torque: the arm falls under gravity
    delta = [2 * math.pi / j.encoder_counts_per_rev for j in arm.joints]
    edges_moved = 0
    last = None
    for k in range(40):
        clk.advance(0.0035)
        plant.read(rd)
        assert rd.now_ticks == math.floor(rd.t * 1e6 + 1e-9)
        for i in range(3):
            assert rd.counts[i] == math.floor(plant.q[i] / delta[i] + 1e-9) or \
                abs(plant.q[i] / delta[i] - round(plant.q[i] / delta[i])) < 1e-6
            assert rd.edge_ticks[i] <= rd.now_ticks
            assert rd.prev_edge_ticks[i] <= rd.edge_ticks[i]
        if last is not None and rd.edge_ticks[1] != last:
            edges_moved += 1
        last = rd.edge_ticks[1]
    assert edges_moved > 30 and abs(plant.q[1] - 0.3) > 0.01


@pytest.fixture(scope="module")
def ur5(gen_urdf_robots):
    return load_generated(str(gen_urdf_robots("ur5").out_dir))


def test_ur5_on_mujoco_holds_a_push_at_f_over_k(ur5):
    q0 = [0.3, -1.2, 1.5, -1.9, -1.57, 0.2]
    K = [500.0, 500.0, 500.0, 20.0, 20.0, 20.0]
    M = 0.5 * np.array(apparent_inertia(ur5, q0))
    T = 0.002
    ctrl = ImpedanceController(ur5, space="pose", M=M.tolist(), K=K, period=T,
                               counts_per_rev=[131072] * 6, velocity_cutoff=100, accel_cutoff=50)
    clk = VirtualClock()
    plant = MujocoPlant(UR5, q0, tip="tool0", period=T, clock=clk, timestep=5e-4,
                        counts_per_rev=[131072] * 6)
    x0 = plant.tool()
    F = np.array([10.0, 0.0, 0.0])
    plant.push(F, t_on=0.2)
    r, stats = run_loop(ctrl, plant, clk, duration=1.4)
    assert stats.faults == 0 and stats.steps == 700
    after = r["t"] > 1.1
    disp = r["x"][after].mean(axis=0) - x0
    assert abs(disp[0] / (F[0] / K[0]) - 1.0) < 0.02, f"{disp[0] * 1e3:.3f} mm, F/K = 20 mm"
    assert np.abs(disp[1:]).max() < 0.02 * 0.02
    Fe = r["Fe"][after].mean(axis=0)
    assert abs(Fe[0] - 10.0) < 0.2 and np.abs(Fe[1:3]).max() < 0.2
    # every LoopRunner exit writes zero torque: the motors are off at the end
    assert np.all(plant.data.ctrl == 0.0)


def _default_arm_run(scene=(), X_hold=X_HOME, push=None, coulomb="mujoco", duration=1.5):
    arm = load_generated("tachi_dd3")
    q0 = ik_cartesian(arm, X_HOME, Q_GUESS)
    ctrl = make_controller(arm, space="cartesian", M=(1.0, 1.0, 1.0), K=K3, X_hold=list(X_hold),
                           engine="python")
    clk = VirtualClock()
    plant = MujocoPlant(DEFAULT, q0, period=ctrl.period, clock=clk, scene=scene, coulomb=coulomb)
    if push is not None:
        plant.push(push, t_on=0.2)
    r, _ = run_loop(ctrl, plant, clk, duration=duration)
    return arm, plant, r


def test_default_arm_with_stiction_settles_inside_the_friction_band():
    """MuJoCo's dry friction holds each joint anywhere within +-Cr: the push settles where
    K dx = F + J^-T tau_f, |tau_f,i| <= Cr_i; the estimate (whose model cancels no friction
    at rest) reads the spring K dx, push plus stiction."""
    F = np.array([6.0, 3.0, -5.0])
    arm, plant, r = _default_arm_run(push=F)
    after = r["t"] > 1.2
    Kdx = np.asarray(K3) * (r["x"][after].mean(axis=0) - np.asarray(X_HOME))
    J = np.reshape(arm.jacobian_cartesian(plant.q), (3, 3))
    band = np.abs(np.linalg.inv(J.T)) @ np.array([j.coulomb_friction for j in plant.arm.joints])
    assert np.all(np.abs(Kdx - F) <= band * 1.02 + 0.05), (Kdx - F, band)
    np.testing.assert_allclose(r["Fe"][after].mean(axis=0), Kdx, atol=0.15)
    assert np.abs(r["x"][after].std(axis=0)).max() < 2e-4        # at rest, no limit cycle


def test_mujoco_contact_with_a_plane_is_read_by_the_estimate():
    """The target 3 cm behind a plane: MuJoCo's contact force holds the tool at the surface,
    and the sensorless estimate reads it within the stiction band."""
    scene = [Plane((0.60, 0.0, 0.3), (-1.0, 0.0, 0.0))]
    arm, plant, r = _default_arm_run(scene, X_hold=(0.61, 0.0, 0.3), duration=1.0)
    after = r["t"] > 0.8
    F, Fe = r["F"][after].mean(axis=0), r["Fe"][after].mean(axis=0)
    x = r["x"][after].mean(axis=0)
    assert abs(x[0] + 0.02 - 0.60) < 1e-3                   # the tool sphere on the surface
    assert F[0] < -15.0 and abs(F[1]) < 1e-9 and abs(F[2]) < 1e-6     # along the normal
    assert abs(Fe[0] - F[0]) < 1.2                           # stiction: under ~1 N here
    assert abs(F[0] + K3[0] * (0.61 - x[0])) < 1.2           # the spring of the target


def test_a_pendulum_hits_the_tool_and_the_estimate_sees_the_impact():
    scene = [Pendulum(pivot=(0.55, 0.0, 0.62), length=0.3, radius=0.03, mass=1.0,
                      q0=-0.9, axis=(0.0, 1.0, 0.0))]
    arm, plant, r = _default_arm_run(scene, duration=0.6)
    Fn = np.linalg.norm(r["F"], axis=1)
    Fen = np.linalg.norm(r["Fe"], axis=1)
    hit = int(np.argmax(Fn))
    assert Fn[hit] > 20.0, "the bob must hit the tool"
    assert r["t"][hit] > 0.1
    win = slice(max(hit - 10, 0), hit + 20)
    assert Fen[win].max() > 0.3 * Fn[hit]                   # the estimate sees it (filtered)
    assert Fen[:max(hit - 15, 1)].max() < 2.0                # and nothing before


def test_the_comparison_figures_in_the_docs_are_the_results_file():
    """docs/mujoco.md quotes docs/mujoco_results.json (written by python -m sim.mujoco_runs)."""
    import json
    res = json.loads((ROOT / "docs" / "mujoco_results.json").read_text())
    doc = (ROOT / "docs" / "mujoco.md").read_text()
    p, u, pl, pe = res["push_default"], res["push_ur5"], res["plane"], res["pendulum"]
    quoted = [f"{u['simulator']['disp_x_over_FK']:.4f}", f"{u['mujoco']['disp_x_over_FK']:.4f}",
              f"{u['simulator']['Fe_x_N']:.2f} N", f"{u['mujoco']['Fe_x_N']:.2f} N",
              f"{pl['simulator']['F_x_N']:.1f} / {pl['simulator']['Fe_x_N']:.1f} N",
              f"{pl['mujoco']['F_x_N']:.1f} / {pl['mujoco']['Fe_x_N']:.1f} N",
              f"{pl['simulator']['penetration_mm']:.2f} mm", f"{pl['mujoco']['penetration_mm']:.2f} mm",
              f"{pe['peak_contact_N']:.1f} / {pe['peak_estimate_N']:.1f} N",
              f"{pe['estimate_lag_ms']:.1f} ms", f"MuJoCo {res['mujoco_version']}",
              f"{u['simulator']['wall_s_per_sim_s']:.2f} s; {p['simulator']['wall_s_per_sim_s']:.2f} s",
              f"{u['mujoco']['wall_s_per_sim_s']:.2f} s; {p['mujoco_mujoco']['wall_s_per_sim_s']:.2f} s"]
    for key in ("simulator", "mujoco"):
        sf = res["surface"][key]
        quoted += [f"{sf['normal_force_mean_N']:.1f} / {sf['normal_force_rms_dev_N']:.1f} N",
                   f"{sf['peak_force_at_ball_N']:.1f} N / {sf['tool_lift_over_ball_mm']:.1f} mm",
                   f"| {sf['estimate_rms_error_N']:.1f} N |" if key == "simulator" else
                   f" {sf['estimate_rms_error_N']:.1f} N |"]
        for case in res["collision"].values():
            quoted.append(f"{case[key]['peak_force_N']:.1f} N, {case[key]['swing_deg']:.2f} deg")
    col = res["collision"]
    for key in ("simulator", "mujoco"):       # the paper's order holds on both plants
        on, off = col["feedback_on_M_0.3"][key], col["feedback_off"][key]
        assert on["peak_force_N"] < off["peak_force_N"] and on["swing_deg"] < off["swing_deg"]
    for key in ("simulator", "mujoco_mujoco", "mujoco_tanh"):
        quoted.append(", ".join(f"{v:.3f}" for v in p[key]["disp_over_FK"]))
        quoted.append(", ".join(f"{v:.2f}" for v in p[key]["Fe_N"]) + " N")
    missing = [q for q in quoted if q not in doc]
    assert not missing, f"docs/mujoco.md does not quote {missing}"
    # the claims the text makes of them
    assert abs(u["mujoco"]["disp_x_over_FK"] - 1) < 0.02 and abs(u["simulator"]["disp_x_over_FK"] - 1) < 0.02
    assert max(abs(a - b) for a, b in zip(p["mujoco_tanh"]["disp_over_FK"], p["simulator"]["disp_over_FK"])) < 0.02


def test_an_arm_mujoco_refuses_is_one_clear_error():
    import dataclasses
    arm = load_arm(DEFAULT)
    j = arm.joints[1]
    bad = dataclasses.replace(j, link=dataclasses.replace(j.link, inertia=(1.0, 0.01, 0.01, 0, 0, 0)))
    arm = dataclasses.replace(arm, joints=(arm.joints[0], bad, arm.joints[2]))
    with pytest.raises(ValueError, match=r"tachi_dd3\.toml: MuJoCo refuses the arm's model: .*inertia"):
        MujocoPlant(arm, [0.0, 0.3, -0.6])
