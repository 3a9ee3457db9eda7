"""The same runs on both plants: the project's simulator (sim.simulator) and MuJoCo
(sim.mujoco_plant), the figures of docs/mujoco.md.

    .venv/bin/python -m sim.mujoco_runs --out docs/mujoco_results.json     # about 2 min

* `push_default`: the default arm holds X_HOME (K = 600, 600, 1000 N/m, M = 1 kg, T = 3.5 ms);
  a constant push F = (6, 3, -5) N from 0.3 s; the displacement over 2.5..3 s against F / K
  and the force estimate, on the project's simulator (smooth Coulomb friction) and on MuJoCo
  with its dry friction ("mujoco", stiction) and with the simulator's smooth model ("tanh");
* `push_ur5`: the UR5 (no joint friction) holds its pose in the pose space (K = 500 N/m,
  20 N*m/rad, T = 2 ms), a 10 N push along x from 0.2 s; displacement over 1.1..1.4 s;
* `plane`: the default arm's target 1 cm behind a plane (MuJoCo's contact, the simulator's
  spring-damper PlanarSurface at 1e5 N/m): contact force, estimate, penetration;
* `pendulum`: a 1 kg bob swung into the held tool on MuJoCo: peak contact force and the
  estimate's peak;
* `surface`: experiment 2's fast sweep (sim.exp_surface.SURFACE): along the cylinder wall
  (MuJoCo: a ring of 72 boxes) over a 7.5 mm steel ball; normal force against F0 = 20 N, the
  peak over the ball, the estimate's error;
* `collision`: experiment 3's strike (sim.exp_collision.COLLISION) into the resting pendulum,
  M = 0.3 kg with and without acceleration feedback; peak force and the pendulum's swing
  (MuJoCo's bob contact at its default softness, solref 0.02 s, 1);
* wall time per simulated second of each plant (Python controller, one core);
* `z1_hold` (not in the --out run; `python -m sim.mujoco_runs --z1-hold`): experiment 11's Z1
  hold (sim.exp_friction: Z1_Q0, the pose space, M = 0.5 Lambda, K = 500 N/m, 20 N*m/rad,
  T = 2 ms, 131,072 counts/rev) on MuJoCo with the URDF's friction (frictionloss = Cr, damping
  = Dv), a free start (MuJoCo has no brakes here), for the `sign` and `model` laws.

Both plants write the torque at the sample instant here (compute_delay = 0: LoopRunner's
read -> step -> write, which MuJoCo follows).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time

import numpy as np

from derive.generate import ROOT

from . import environments as envs
from .mujoco_plant import MujocoPlant, run_loop
from .mujoco_scene import Pendulum, Plane
from .results_io import write_json
from .scenario import Q_GUESS, X_HOME, make_controller
from .simulator import Simulator, ik_cartesian, load_arm_module

DEFAULT = ROOT / "arms" / "tachi_dd3.toml"
UR5 = ROOT / "tests" / "data" / "robots" / "ur5_robot.urdf"
K3 = (600.0, 600.0, 1000.0)


class _Push:
    """A constant tool force from t_on (a sim.simulator environment)."""

    def __init__(self, F, t_on):
        self.F, self.t_on = tuple(float(x) for x in F), t_on

    def initial_state(self):
        return []

    def force(self, t, p, v, s):
        return (self.F if t >= self.t_on else (0.0, 0.0, 0.0)), []


def _ctrl(arm, X):
    return make_controller(arm, space="cartesian", M=(1.0, 1.0, 1.0), K=K3, X_hold=list(X),
                           engine="python")


def _vclock():
    from runtime.loop import VirtualClock
    return VirtualClock()


def push_default(T_end=3.0, F=(6.0, 3.0, -5.0)):
    arm = load_arm_module("tachi_dd3")
    q0 = ik_cartesian(arm, X_HOME, Q_GUESS)
    F = np.asarray(F)
    FK = F / np.asarray(K3)
    out = {"F_N": F, "F_over_K_m": FK, "window_s": [T_end - 0.5, T_end]}
    w = time.perf_counter()
    r = Simulator(arm, _ctrl(arm, X_HOME), _Push(F, 0.3), q0=q0, compute_delay=0.0).run(T_end)
    wall = time.perf_counter() - w
    sel = r.t > T_end - 0.5
    out["simulator"] = {"disp_over_FK": (r.x[sel].mean(0) - X_HOME) / FK,
                        "Fe_N": r.Fe_est[r.tc > T_end - 0.5].mean(0),
                        "wall_s_per_sim_s": wall / T_end}
    for coul in ("mujoco", "tanh"):
        clk = _vclock()
        ctrl = _ctrl(arm, X_HOME)
        plant = MujocoPlant(DEFAULT, q0, period=ctrl.period, clock=clk, coulomb=coul)
        plant.push(F, t_on=0.3)
        w = time.perf_counter()
        m, _ = run_loop(ctrl, plant, clk, duration=T_end)
        wall = time.perf_counter() - w
        sel = m["t"] > T_end - 0.5
        out[f"mujoco_{coul}"] = {"disp_over_FK": (m["x"][sel].mean(0) - X_HOME) / FK,
                                 "Fe_N": m["Fe"][sel].mean(0),
                                 "wall_s_per_sim_s": wall / T_end}
    return out


def push_ur5():
    from derive.generate import generate
    from runtime.controller import ImpedanceController
    from runtime.fake_hardware import EncoderModel
    from runtime.pose import apparent_inertia
    q0 = [0.3, -1.2, 1.5, -1.9, -1.57, 0.2]
    K = [500.0] * 3 + [20.0] * 3
    T, cpr = 0.002, [131072] * 6
    with tempfile.TemporaryDirectory() as tmp:
        res = generate(UR5, tip="tool0", out_root=tmp, force=True)
        ur5 = load_arm_module(str(res.out_dir))
        M = (0.5 * np.array(apparent_inertia(ur5, q0))).tolist()

        def ctrl():
            return ImpedanceController(ur5, space="pose", M=M, K=K, period=T, counts_per_rev=cpr,
                                       velocity_cutoff=100, accel_cutoff=50)
        out = {"F_N": 10.0, "F_over_K_m": 0.02}
        sim = Simulator(ur5, ctrl(), encoder=EncoderModel(cpr), dt=5e-4, q0=q0, compute_delay=0.0)

        def push(t, q, qd):
            J = np.reshape(ur5.jacobian_pose(list(q)), (6, 6))
            return [float(x) for x in J.T @ [10.0 if t >= 0.2 else 0.0, 0, 0, 0, 0, 0]]
        sim.external_torque = push
        w = time.perf_counter()
        r = sim.run(1.4)
        wall = time.perf_counter() - w
        x0 = np.asarray(ur5.fk_pose(q0)[:3])
        sel = r.t > 1.1
        out["simulator"] = {"disp_x_over_FK": (r.x[sel].mean(0) - x0)[0] / 0.02,
                            "Fe_x_N": r.Fe_est[r.tc > 1.1].mean(0)[0], "wall_s_per_sim_s": wall / 1.4}
        clk = _vclock()
        plant = MujocoPlant(UR5, q0, tip="tool0", period=T, clock=clk, timestep=5e-4, counts_per_rev=cpr)
        plant.push((10.0, 0.0, 0.0), t_on=0.2)
        w = time.perf_counter()
        m, _ = run_loop(ctrl(), plant, clk, duration=1.4)
        wall = time.perf_counter() - w
        sel = m["t"] > 1.1
        out["mujoco"] = {"disp_x_over_FK": (m["x"][sel].mean(0) - x0)[0] / 0.02,
                         "Fe_x_N": m["Fe"][sel].mean(0)[0], "wall_s_per_sim_s": wall / 1.4}
    return out


def plane(T_end=1.5):
    arm = load_arm_module("tachi_dd3")
    q0 = ik_cartesian(arm, X_HOME, Q_GUESS)
    X = (0.61, 0.0, 0.3)                       # 1 cm behind the surface (the tool is a 2 cm ball)
    out = {"surface_x_m": 0.60, "tool_radius_m": 0.02, "target_x_m": X[0]}
    env = envs.PlanarSurface((0.58, 0.0, 0.3), (-1.0, 0.0, 0.0), k=1e5, b=200.0)
    r = Simulator(arm, _ctrl(arm, X), env, q0=q0, compute_delay=0.0).run(T_end)
    sel = r.t > T_end - 0.3
    out["simulator"] = {"F_x_N": r.F[sel].mean(0)[0], "Fe_x_N": r.Fe_est[r.tc > T_end - 0.3].mean(0)[0],
                        "penetration_mm": (r.x[sel].mean(0)[0] - 0.58) * 1e3}
    clk = _vclock()
    ctrl = _ctrl(arm, X)
    plant = MujocoPlant(DEFAULT, q0, period=ctrl.period, clock=clk,
                        scene=[Plane((0.60, 0.0, 0.3), (-1.0, 0.0, 0.0))])
    m, _ = run_loop(ctrl, plant, clk, duration=T_end)
    sel = m["t"] > T_end - 0.3
    out["mujoco"] = {"F_x_N": m["F"][sel].mean(0)[0], "Fe_x_N": m["Fe"][sel].mean(0)[0],
                     "penetration_mm": (m["x"][sel].mean(0)[0] - 0.58) * 1e3}
    return out


def pendulum(T_end=0.8):
    arm = load_arm_module("tachi_dd3")
    q0 = ik_cartesian(arm, X_HOME, Q_GUESS)
    clk = _vclock()
    ctrl = _ctrl(arm, X_HOME)
    plant = MujocoPlant(DEFAULT, q0, period=ctrl.period, clock=clk,
                        scene=[Pendulum((0.55, 0.0, 0.62), 0.3, 0.03, 1.0, q0=-0.9)])
    m, _ = run_loop(ctrl, plant, clk, duration=T_end)
    Fn, Fen = np.linalg.norm(m["F"], axis=1), np.linalg.norm(m["Fe"], axis=1)
    k = int(np.argmax(Fn))
    ke = int(np.argmax(Fen))
    return {"peak_contact_N": Fn[k], "t_peak_s": m["t"][k], "peak_estimate_N": Fen[ke],
            "estimate_lag_ms": (m["t"][ke] - m["t"][k]) * 1e3,
            "tool_excursion_mm": np.linalg.norm(m["x"] - np.asarray(X_HOME), axis=1).max() * 1e3}


def _cyl_force(x, F):
    from .simulator import force_cart_to_cyl
    return force_cart_to_cyl(np.asarray(x), np.asarray(F))


def surface():
    """Experiment 2 (fast sweep) on both plants: the tool (a 3 cm ball) slides along the
    cylinder wall (R = 0.6 m) commanded 2 cm into it (F0 = Kr d0 = 20 N) and passes over a
    7.5 mm steel ball lying on the wall."""
    import math

    from .exp_surface import SURFACE as c
    from .mujoco_scene import Ball, CylinderWall
    from .scenario import CylSweep
    arm = load_arm_module("tachi_dd3")
    r0 = c["R"] - c["tip"] + c["d0"]
    Kr, Kz, M = c["K"][0], c["K"][2], c["M"]
    F0 = Kr * c["d0"]
    phi_a = -0.12

    def ctrl():
        traj = CylSweep(r0, c["z"], phi_a, 0.12, 0.12, t_start=0.3, t_ramp=0.3)
        return traj, make_controller(arm, space="cylindrical", M=(M, M * r0 * r0, M),
                                     K=(Kr, c["Kt"] * r0 * r0, Kz), trajectory=traj, engine="python")
    traj, ct = ctrl()
    T_end = traj.t_end + 0.4
    r_start = c["R"] - c["tip"] + F0 / c["k_wall"]
    q0 = ik_cartesian(arm, [r_start * math.cos(phi_a), r_start * math.sin(phi_a), c["z"]], Q_GUESS)
    wall = envs.CylinderWall(c["R"], c["k_wall"], c["b_wall"], tip_radius=c["tip"])
    ball = envs.Ball.on_cylinder(c["R"], c["ball_phi"], c["z"], c["ball_radius"], k=c["k_ball"],
                                 b=c["b_ball"], tip_radius=c["tip"])
    r = Simulator(arm, ct, envs.Combined(wall, ball), q0=q0, compute_delay=0.0).run(T_end)
    out = {"F0_N": F0, "T_end_s": T_end}

    def stats(t, x, F, tc, Fe):
        Fc = _cyl_force(x, F)
        Fr = -Fc[:, 0]                         # the wall pushes inwards: -F_r is the normal force
        phi = np.arctan2(x[:, 1], x[:, 0])
        away = (t > 0.6) & (t < traj.t_end) & (np.abs(phi - c["ball_phi"]) > 0.05)
        near = np.abs(phi - c["ball_phi"]) < 0.05
        idx = np.searchsorted(t, tc - 1e-12).clip(0, len(t) - 1)
        sel = (tc > 0.6) & (tc < traj.t_end)
        est_err = (-np.asarray(Fe)[:, 0] - Fr[idx])[sel]
        return {"normal_force_mean_N": Fr[away].mean(), "normal_force_rms_dev_N":
                np.sqrt(np.mean((Fr[away] - F0) ** 2)), "peak_force_at_ball_N":
                np.linalg.norm(F, axis=1)[near].max() if near.any() else 0.0,
                "estimate_rms_error_N": np.sqrt(np.mean(est_err ** 2)),
                "tool_lift_over_ball_mm": ((c["R"] - c["tip"]) - np.hypot(x[near, 0], x[near, 1]).min()) * 1e3
                if near.any() else None}
    out["simulator"] = stats(r.t, r.x, r.F, r.tc, r.Fe_est)
    ball_c = ball.c
    clk = _vclock()
    traj, ct = ctrl()
    plant = MujocoPlant(DEFAULT, q0, period=ct.period, clock=clk, tool_radius=c["tip"],
                        scene=[CylinderWall(c["R"], 0.0, 0.6), Ball(tuple(ball_c), c["ball_radius"])])
    m, _ = run_loop(ct, plant, clk, duration=T_end)
    out["mujoco"] = stats(m["t"], m["x"], m["F"], m["t"], m["Fe"])
    return out


def collision():
    """Experiment 3 on both plants: the tool strikes the resting pendulum at 0.3 m/s, low
    target inertia (M = 0.3 kg, acceleration feedback) and the arm's own (feedback off)."""
    from .exp_collision import COLLISION as c
    from .exp_collision import strike
    from .scenario import Profile1D
    arm = load_arm_module("tachi_dd3")
    out = {}
    for name, M, fb in (("feedback_on_M_0.3", 0.3, True), ("feedback_off", 0.3, False)):
        o, r, _ = strike(M, fb)
        row = {"simulator": {"peak_force_N": o["peak_force_N"], "swing_deg": o["swing_deg"],
                             "t_hit_s": o["t_hit_s"]}}
        x_contact = c["ball_x"] - c["ball_radius"] - c["tip"]
        start = [c["x_start"], 0.0, c["z"]]
        traj = Profile1D(start, (1.0, 0.0, 0.0), c["V"], x_contact + c["overtravel"] - c["x_start"],
                         t_start=0.05, t_ramp=c["t_ramp"], t_ramp_down=c["t_ramp_down"])
        ct = make_controller(arm, space="cartesian", M=(M, 1.0, 1.0), K=c["K"], trajectory=traj,
                             accel_feedback=fb, accel_cutoff=c["accel_cutoff"],
                             velocity_cutoff=c["velocity_cutoff"], engine="python")
        clk = _vclock()
        pend = Pendulum((c["ball_x"], 0.0, c["z"] + c["length"]), c["length"], c["ball_radius"],
                        c["mass"], axis=(0.0, 1.0, 0.0), timeconst=0.02, dampratio=1.0)
        plant = MujocoPlant(DEFAULT, ik_cartesian(arm, start, Q_GUESS), period=ct.period, clock=clk,
                            tool_radius=c["tip"], scene=[pend])
        jq = plant.model.jnt_qposadr[plant.model.joint("pendulum0").id]
        swing = [0.0]

        def progress(k, t):
            swing[0] = max(swing[0], abs(float(plant.data.qpos[jq])))
        m, _ = run_loop(ct, plant, clk, duration=float(r.t[-1]), progress=progress)
        Fn = np.linalg.norm(m["F"], axis=1)
        row["mujoco"] = {"peak_force_N": Fn.max(), "swing_deg": np.degrees(swing[0]),
                         "t_hit_s": m["t"][np.flatnonzero(Fn > 0)[0]] if (Fn > 0).any() else None}
        out[name] = row
    return out


def z1_hold(t_end=10.0, laws=("sign", "model")):
    """The Z1 holding Z1_Q0 on MuJoCo with its URDF friction, per law: the tool's largest
    distance from its start (mm) over the whole hold and over the last half, the largest
    joint motion (deg), the controller's fault before the loop's stop."""
    import warnings

    from runtime.faults import FAULT_LOOP_STOPPED

    from . import pose_runs as pr
    from .exp_friction import Z1_Q0
    out = {"t_end_s": t_end, "q0": list(Z1_Q0), "start": "free (no brakes)", "laws": {}}
    with tempfile.TemporaryDirectory() as tmp:
        z1 = pr.generated("z1", tmp)
        x0 = np.asarray(z1.fk_pose(list(Z1_Q0))[:3])
        for law in laws:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ctrl = pr._controller(z1, Z1_Q0, pr.UR5_K, friction=law)
            clk = _vclock()
            plant = MujocoPlant(ROOT / "tests" / "data" / pr.ARMS["z1"][0], Z1_Q0, tip=pr.ARMS["z1"][1],
                                period=pr.PERIOD, clock=clk, timestep=5e-4,
                                counts_per_rev=[pr.COUNTS] * 6)
            m, _ = run_loop(ctrl, plant, clk, duration=t_end)
            d = 1e3 * np.linalg.norm(m["x"] - x0, axis=1)
            late = m["t"] >= t_end / 2
            out["laws"][law] = {"tool_max_mm": float(d.max()),
                                "tool_max_second_half_mm": float(d[late].max()),
                                "joint_max_deg": float(np.degrees(np.abs(m["q"] - np.asarray(Z1_Q0)).max())),
                                "fault": 0 if ctrl.fault == FAULT_LOOP_STOPPED else int(ctrl.fault)}
    import mujoco
    out["mujoco_version"] = mujoco.__version__
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m sim.mujoco_runs", description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="mujoco_results.json", help="JSON results file")
    ap.add_argument("--z1-hold", action="store_true",
                    help="only the Z1 hold with its URDF friction (printed as JSON, nothing written)")
    a = ap.parse_args(argv)
    if a.z1_hold:
        import json
        print(json.dumps(z1_hold(), indent=1))
        return
    res = {"command": "python -m sim.mujoco_runs --out " + a.out}
    for name, fn in (("push_default", push_default), ("push_ur5", push_ur5), ("plane", plane),
                     ("pendulum", pendulum), ("surface", surface), ("collision", collision)):
        print(f"[mujoco_runs] {name} ...", file=sys.stderr, flush=True)
        res[name] = fn()
    import mujoco
    res["mujoco_version"] = mujoco.__version__
    write_json(a.out, res)
    print(f"[mujoco_runs] wrote {a.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
