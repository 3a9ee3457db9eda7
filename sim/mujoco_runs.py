"""The same runs on both plants: the project's simulator (sim.simulator) and MuJoCo
(sim.mujoco_plant), the figures of docs/mujoco.md.

    .venv/bin/python -m sim.mujoco_runs --out docs/mujoco_results.json     # about 1 min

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
* wall time per simulated second of each plant (Python controller, one core).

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


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m sim.mujoco_runs", description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="mujoco_results.json", help="JSON results file")
    a = ap.parse_args(argv)
    res = {"command": "python -m sim.mujoco_runs --out " + a.out}
    for name, fn in (("push_default", push_default), ("push_ur5", push_ur5), ("plane", plane),
                     ("pendulum", pendulum)):
        print(f"[mujoco_runs] {name} ...", file=sys.stderr, flush=True)
        res[name] = fn()
    import mujoco
    res["mujoco_version"] = mujoco.__version__
    write_json(a.out, res)
    print(f"[mujoco_runs] wrote {a.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
