"""Experiment 8 (paper Fig. 4 in 6-D) and experiment 10 (the Panda's null-space push): the
pose space (space="pose", 6-D eq. 8 with acceleration feedback) on the UR5 and the Panda.

The project's simulator (RK4 on the generated forward dynamics at 0.5 ms, 131,072
counts/rev on a 1 MHz edge clock, one-sample compute delay), T = 2 ms, controller model =
true model, K = diag(500, 500, 500 N/m, 20, 20, 20 N*m/rad), B critical (eq. 13),
M = 0.5 Lambda(q0) (sim.pose_runs.target_inertia), acceleration feedback on. Every run
starts as a real arm does (sim.brakes): the joints held by their brakes until the
controller's torque has settled at the holding torque (~25 ms), then released.

8. compliance: a 10 N push along x, y, z and a 1 N*m twist about x, y, z in turn (a wrench
   on the tool frame, base axes), each held then released; the 6 x 6 stiffness recovered
   from the six steady responses, K_rec = W D^-1 (W = diag of the six loads, column k of D
   the steady 6-D displacement [dp, log(R R0^T)] under load k), against the commanded K;
   the return after each release (1 s later); a hold with no load (10 s from the brake
   release; 2 s with --fast): the largest joint drift over the whole hold, and beside it
   the first 1 s of the same loop started on a free arm (no brakes: gravity pulls while the
   rate-limited torque ramps up from 0). Loads are held 1.5 s (0.6 s with --fast, which
   does not settle to 2 %).
10. null space: the Panda's elbow (joint 3) pushed with 2 N*m projected on the null space
   (N^T tau: the part of an elbow push that does not reach the tool) for 1 s: the elbow
   moves, the tool does not; a posture target +0.3 rad away on joint 3, with and without
   the controller's null-space projector.
"""
from __future__ import annotations

import tempfile

import numpy as np

from . import plots
from . import pose_runs as pr
from .registry import Experiment
from .runner import main_one
from .scenario import log

Q0 = {"ur5": pr.UR5_Q0, "panda": pr.PANDA_Q0}
K6 = pr.UR5_K
F_PUSH, TAU_TWIST = 10.0, 1.0          # N, N*m
AXES = ("x", "y", "z", "rx", "ry", "rz")


def six_axes(model, q0, load=0.8, rest=0.4, dt=5e-4):
    """The six loads in turn; (result dict, time, 6-D displacement D(t), load schedule)."""
    ctrl = pr._controller(model, q0, K6)
    t0, period = 0.3, load + rest

    def wrench(t):
        k = int((t - t0) // period)
        w = [0.0] * 6
        if t >= t0 and k < 6 and (t - t0) - k * period < load:
            w[k] = F_PUSH if k < 3 else TAU_TWIST
        return w
    r = pr._sim(model, ctrl, q0, wrench=wrench, dt=dt).run(t0 + 6 * period)
    X0 = model.fk_pose(list(q0))
    P, W = pr.pose_log(model, r.q, np.reshape(X0[3:], (3, 3)))
    D = np.hstack([P - np.asarray(X0[:3]), W])
    Dss = np.zeros((6, 6))
    ret_mm, ret_deg = [], []
    for k in range(6):
        t1 = t0 + k * period + load
        sel = (r.t > t1 - 0.2) & (r.t <= t1)
        Dss[:, k] = D[sel].mean(axis=0)
        end = (r.t > t1 + rest - 0.05) & (r.t <= t1 + rest)       # just before the next load
        ret_mm.append(float(1e3 * np.abs(D[end, :3]).max()))
        ret_deg.append(float(np.degrees(np.abs(D[end, 3:]).max())))
    loads = np.array([F_PUSH] * 3 + [TAU_TWIST] * 3)
    Krec = np.diag(loads) @ np.linalg.inv(Dss)
    want = loads / np.asarray(K6)
    ratio = [float(Dss[k, k] / want[k]) for k in range(6)]
    Ks = np.sqrt(np.outer(K6, K6))          # off-diagonal scale: sqrt(K_ii K_jj)
    off = np.abs(Krec - np.diag(np.diag(Krec))) / Ks
    out = {"fault": r.fault, "diverged": r.diverged, "compliance_ratio": dict(zip(AXES, ratio)),
           "K_commanded_diag": list(K6), "K_recovered": Krec.tolist(),
           "K_recovered_diag_rel_error": dict(zip(AXES, (np.diag(Krec) / K6 - 1.0).tolist())),
           "K_recovered_offdiag_max_rel": float(off.max()),
           "return_mm": dict(zip(AXES, ret_mm)), "return_deg": dict(zip(AXES, ret_deg))}
    return out, r.t, D, wrench


def hold(model, q0, t_end, dt=5e-4):
    """No load, t_end s from the brake release: the largest joint drift (deg) over the whole
    hold; the free start's (no brakes) first 1 s beside it."""
    return pr.hold(model, q0, t_end, dt=dt)


def exp_pose_compliance(out, fast=False):
    log("[8] pose compliance (Fig. 4 in 6-D: UR5, Panda) ...")
    res = {"K_commanded": list(K6), "push_N": F_PUSH, "twist_Nm": TAU_TWIST,
           "M": "0.5 Lambda(q0)", "period_s": pr.PERIOD, "counts_per_rev": pr.COUNTS,
           "hold_s": 2.0 if fast else 10.0, "arms": {}}
    traces = {}
    with tempfile.TemporaryDirectory() as d:
        for key in ("ur5", "panda"):
            model = pr.generated(key, d)
            q0 = Q0[key]
            a, t, D, wrench = six_axes(model, q0, load=0.6 if fast else 1.5,
                                       rest=0.4 if fast else 1.0)
            a["hold"] = hold(model, q0, res["hold_s"])
            a["q0"] = list(q0)
            res["arms"][key] = a
            traces[key] = (t, D)
            log(f"    {key}: compliance " + ", ".join(f"{x}" f" {v:.4f}" for x, v in
                                                     a["compliance_ratio"].items())
                + f"; hold drift {a['hold']['joint_drift_deg']:.3f} deg from the brake release "
                f"({a['hold']['brake_release_s']:.3f} s; free start "
                f"{a['hold']['free_start_joint_drift_deg']:.3f} deg)")
    arms = res["arms"].values()
    res["pass"] = {
        "compliance_within_2pct": all(abs(v - 1.0) < 0.02 for a in arms
                                      for v in a["compliance_ratio"].values()),
        "return_within_0.1mm_0.05deg": all(max(a["return_mm"].values()) < 0.1 and
                                          max(a["return_deg"].values()) < 0.05 for a in arms),
        # the whole hold, from the brake release (the torque settled at the holding torque)
        "hold_within_0.5deg": all(a["hold"]["joint_drift_deg"] < 0.5 for a in arms),
        "brakes_released_settled": all(a["hold"]["brakes_settled"] for a in arms),
        "stable": all(a["fault"] == 0 and not a["diverged"] and a["hold"]["fault"] == 0
                      for a in arms)}
    # ---- figure: the responses over time, and the recovered stiffness against K
    plt = plots.pyplot()
    fig, axs = plt.subplots(2, 2, figsize=(13, 7))
    for row, key in enumerate(("ur5", "panda")):
        t, D = traces[key]
        ax = axs[row, 0]
        for k in range(3):
            ax.plot(t, 1e3 * D[:, k], lw=1, label=f"{AXES[k]} [mm]")
        for k in range(3, 6):
            ax.plot(t, 1e3 * D[:, k], lw=1, ls="--", label=f"{AXES[k]} [mrad]")
        ax.axhline(1e3 * F_PUSH / K6[0], color="k", lw=0.6, ls=":")
        ax.axhline(1e3 * TAU_TWIST / K6[3], color="k", lw=0.6, ls=":")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("tool displacement [mm], rotation [mrad]")
        ax.set_title(f"{key.upper()}: 10 N along x, y, z, then 1 N m about x, y, z "
                     f"(dotted: F/K, tau/K)", fontsize=9)
        ax.legend(loc="upper right", ncol=2)
        ax = axs[row, 1]
        a = res["arms"][key]
        Kr = np.diag(np.asarray(a["K_recovered"]))
        xs = np.arange(6)
        ax.bar(xs - 0.2, K6, 0.4, label="commanded K", color="0.7")
        ax.bar(xs + 0.2, Kr, 0.4, label="recovered K (diagonal)", color="tab:blue")
        ax.set_yscale("log")
        ax.set_xticks(xs, [f"{x}\n{'N/m' if i < 3 else 'N m/rad'}" for i, x in enumerate(AXES)])
        ax.set_ylabel("stiffness")
        ax.set_title(f"{key.upper()}: recovered K, diagonal within "
                     f"{100 * max(abs(v) for v in a['K_recovered_diag_rel_error'].values()):.1f} %, "
                     f"off-diag. <= {100 * a['K_recovered_offdiag_max_rel']:.1f} % "
                     f"of sqrt(Kii Kjj)", fontsize=9)
        ax.legend(loc="upper right")
    fig.suptitle("Experiment 8 (paper Fig. 4 in 6-D): pose-space compliance, M = 0.5 Lambda(q0), "
                 "critical damping, accel feedback on, T = 2 ms", fontsize=10)
    fig.tight_layout()
    res["figure"] = plots.save(fig, out, "fig4_pose_compliance.png")
    return res


def exp_pose_nullspace(out, fast=False):
    log("[10] Panda null-space push ...")
    with tempfile.TemporaryDirectory() as d:
        model = pr.generated("panda", d)
        push = pr.panda_nullspace(model, t_end=1.6 if fast else 2.0)
        off = [a + (0.3 if i == 2 else 0.0) for i, a in enumerate(pr.PANDA_Q0)]
        post = pr.panda_nullspace(model, q_null=off, t_end=1.6 if fast else 2.0)
        nop = pr.panda_nullspace(model, q_null=off, project=False, t_end=1.6 if fast else 2.0)
    res = {"push_Nm": 2.0, "joint": 3, "elbow_push": push, "posture_target": post,
           "posture_target_without_projector": nop,
           "pass": {"elbow_moves": push["elbow_deg"] > 2.0,
                    "tool_stays_within_1mm_0.5deg": push["tool_mm"] < 1.0 and push["tool_deg"] < 0.5,
                    "posture_task_undisturbed": post["tool_mm"] < 1.0,
                    "projector_matters": nop["tool_mm"] > 3.0 * post["tool_mm"],
                    "stable": push["fault"] == 0 and post["fault"] == 0}}
    plt = plots.pyplot()
    fig, ax = plt.subplots(1, 1, figsize=(7, 3.6))
    cases = [("elbow push (N^T tau)", push), ("posture target +0.3 rad", post),
             ("posture target, no projector", nop)]
    xs = np.arange(len(cases))
    ax.bar(xs - 0.2, [c["joint_motion_deg"] for _, c in cases], 0.4, label="largest joint motion [deg]")
    ax.bar(xs + 0.2, [c["tool_mm"] for _, c in cases], 0.4, label="tool motion [mm]")
    ax.set_xticks(xs, [n for n, _ in cases])
    ax.set_title("Experiment 10: Panda null space: the joints move, the tool does not")
    ax.legend()
    fig.tight_layout()
    res["figure"] = plots.save(fig, out, "fig_pose_nullspace.png")
    log(f"    elbow {push['elbow_deg']:.1f} deg, tool {push['tool_mm']:.2f} mm; posture target: "
        f"tool {post['tool_mm']:.2f} mm (no projector {nop['tool_mm']:.2f} mm)")
    return res


EXPERIMENT = Experiment("8", "pose_compliance", exp_pose_compliance,
                        title="pose space: Fig. 4 in 6-D on the UR5 and the Panda")
NULLSPACE = Experiment("10", "pose_nullspace", exp_pose_nullspace,
                       title="pose space: the Panda's elbow pushed in the null space")

if __name__ == "__main__":
    main_one(EXPERIMENT, __doc__)
