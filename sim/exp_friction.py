"""Experiment 11: friction on real arms. The simulator's stick-slip plant (sim/stickslip.py:
true stiction, static limit = the kinetic Cr) under the pose-space controller (controller
model = true model, T = 2 ms, 131,072 counts/rev, M = 0.5 Lambda(q0), K = diag(500 N/m,
20 N*m/rad), critical B, acceleration feedback on), for the compensation laws of
runtime/friction.py. Every run starts as a real arm does (sim.brakes, as in sim.pose_runs):
the joints held by their brakes until the controller's torque has settled, then released.

* Z1 (its URDF's 1-2 N*m of Coulomb friction and 1-2 N*m*s/rad of viscous friction per
  joint) holding a pose for 10 s from the brake release (2 s with --fast): the tool's
  largest distance from its start over the whole hold; beside it the first 1 s of the
  same loop started on a free arm (no brakes: gravity pulls while the rate-limited torque
  ramps up from 0);
* UR5 with 0.2-1.5 N*m of dry friction per joint (tests/data/ur5_friction.toml) pushed
  with 10 N along x for 2.5 s: the compliance (steady displacement over F/K), the force
  estimate under the push, the estimate at rest before it and over the last 0.5 s after
  the release (largest |Fe| over x, y, z), and the return after release. The friction
  band, the largest tool force the joints' static friction can hold, |J^+T Fs| along x,
  bounds what any law can reach at rest.
"""
from __future__ import annotations

import tempfile

import numpy as np

from . import plots
from . import pose_runs as pr
from .registry import Experiment
from .runner import main_one
from .scenario import log

Z1_Q0 = (0.2, 1.2, -1.0, -0.3, 0.2, 0.1)
LAWS = ("model", "sign", "none", "hybrid")
PUSH = dict(F=10.0, t_on=0.5, t_off=3.0, t_end=4.0)


def _sim(model, ctrl, q0, ext=None, dt=5e-4, brakes=True):
    from runtime.fake_hardware import EncoderModel
    from sim.simulator import Simulator
    sim = Simulator(model, ctrl, encoder=EncoderModel([pr.COUNTS] * model.N_JOINTS), dt=dt,
                    q0=list(q0), coulomb="stick_slip", brakes=pr.start_brakes() if brakes else None)
    sim.external_torque = ext
    return sim


def z1_hold(model, law, t_end, free_start_s=1.0):
    """The Z1 holds Z1_Q0 for t_end s from the brake release (the tool's largest distance
    from its start, mm); the free start's (no brakes) first free_start_s s beside it."""
    X0 = model.fk_pose(list(Z1_Q0))

    def tool_mm(r, sel):
        P, W = pr.pose_log(model, r.q[sel], np.reshape(X0[3:], (3, 3)))
        return 1e3 * np.linalg.norm(P - np.asarray(X0[:3]), axis=1), W
    sim = _sim(model, pr._controller(model, Z1_Q0, pr.UR5_K, friction=law), Z1_Q0)
    r = sim.run(t_end + pr.start_brakes().max_time)
    t_rel, sel = pr.released(r)
    sel &= r.t <= t_rel + t_end + 1e-9
    d, W = tool_mm(r, sel)
    out = {"fault": r.fault, "tool_max_mm": float(d.max()), **pr.brake_info(r),
           "rotation_max_deg": float(np.degrees(np.abs(W).max())),
           "joint_max_deg": float(np.degrees(np.abs(r.q[sel] - np.asarray(Z1_Q0)).max())),
           "stick_breaks": sim.stick.breaks, "_trace": (r.t[sel] - t_rel, d)}
    if free_start_s:
        f = _sim(model, pr._controller(model, Z1_Q0, pr.UR5_K, friction=law), Z1_Q0,
                 brakes=False).run(free_start_s)
        out["free_start_tool_max_mm"] = float(tool_mm(f, slice(None))[0].max())
        out["free_start_s"] = free_start_s
    return out


def friction_band_x(model, q0):
    """The largest tool force along x that static friction alone can hold at q0:
    max |f| with J^T [f e_x, 0] within +-Fs per joint, i.e. min_i Fs_i / |J_xi|."""
    n = model.N_JOINTS
    J = np.asarray(model.jacobian_pose(list(q0))).reshape(6, n)
    Fs = np.asarray(model.COULOMB_FRICTION)
    col = np.abs(J[0])
    return float(min(Fs[i] / col[i] for i in range(n) if col[i] > 1e-9))


def mismatch_probe(pct=25.0, laws=("model", "sign")):
    """Not in the registered run: the UR5 push with the controller's model off by +-pct %
    (sim.mismatch, "alternating": every link's mass, inertia, Dv, Cr and rotor inertia
    scaled by 1 + pct/100, 1 - pct/100, ... joint by joint) on the true stick-slip plant.

        python -c "from sim.exp_friction import mismatch_probe; print(mismatch_probe())"
    """
    from derive.armload import load_arm
    from derive.armwrite import resolved_arm_text, write_atomic
    from derive.generate import ROOT
    from sim.mismatch import perturbed_arm
    out = {}
    with tempfile.TemporaryDirectory() as d:
        true = pr.generated("ur5_friction", d)
        src = f"{d}/ur5_friction_resolved.toml"
        write_atomic(src, resolved_arm_text(load_arm(ROOT / "tests" / "data" / "ur5_friction.toml")))
        ctl = perturbed_arm(pct, "alternating", arm_file=src, cache_dir=d)
        for law in laws:
            out[law] = _push(true, ctl, law)
            out[law].pop("_trace")
    return out


def ur5_push(model, law):
    return _push(model, model, law)


def _push(model, ctl_model, law):
    n, F, q0 = model.N_JOINTS, PUSH["F"], pr.UR5_Q0
    ctrl = pr._controller(ctl_model, q0, pr.UR5_K, friction=law) if ctl_model is model else \
        _mismatched_controller(model, ctl_model, q0, law)

    def ext(t, q, qd):
        if not PUSH["t_on"] <= t < PUSH["t_off"]:
            return [0.0] * n
        J = model.jacobian_pose(list(q))
        return [J[c] * F for c in range(n)]
    r = _sim(model, ctrl, q0, ext).run(PUSH["t_end"])
    X0 = model.fk_pose(list(q0))
    d = np.asarray([model.fk_pose(list(q))[:3] for q in r.q]) - np.asarray(X0[:3])
    t1 = PUSH["t_off"]
    sel = (r.t > t1 - 0.3) & (r.t <= t1)
    cs = (r.tc > t1 - 0.3) & (r.tc <= t1)
    rest = (r.tc > 0.2) & (r.tc <= PUSH["t_on"])
    after = r.tc > PUSH["t_end"] - 0.5          # back at rest after the release
    end = r.t > PUSH["t_end"] - 0.2
    return {"fault": r.fault, "compliance_ratio": float(d[sel, 0].mean() / (F / pr.UR5_K[0])),
            "estimate_N": float(r.Fe_est[cs, 0].mean()),
            "estimate_at_rest_max_N": float(np.abs(r.Fe_est[rest, :3]).max()),
            "estimate_at_rest_mean_x_N": float(r.Fe_est[rest, 0].mean()),
            "estimate_after_release_max_N": float(np.abs(r.Fe_est[after, :3]).max()),
            "return_mm": float(1e3 * np.abs(d[end]).max()),
            "_trace": (r.tc, r.Fe_est[:, 0], r.t, d[:, 0])}


def _mismatched_controller(true, ctl_model, q0, law):
    from runtime.controller import ImpedanceController
    return ImpedanceController(ctl_model, space="pose", M=pr.target_inertia(true, q0),
                               K=pr.UR5_K, period=pr.PERIOD,
                               counts_per_rev=[pr.COUNTS] * true.N_JOINTS,
                               velocity_cutoff=100.0, accel_cutoff=50.0, friction=law)


def exp_friction(out, fast=False):
    log("[11] friction on real arms (stick-slip plant; Z1 hold, UR5 push) ...")
    t_hold = 2.0 if fast else 10.0
    res = {"laws": list(LAWS), "hold_s": t_hold, "z1_q0": list(Z1_Q0), "push": dict(PUSH),
           "z1_hold": {}, "ur5_push": {}}
    tr = {}
    with tempfile.TemporaryDirectory() as d:
        z1 = pr.generated("z1", d)
        ur5 = pr.generated("ur5_friction", d)
        res["ur5_friction_band_x_N"] = friction_band_x(ur5, pr.UR5_Q0)
        for law in LAWS:
            h = z1_hold(z1, law, t_hold)
            p = ur5_push(ur5, law)
            tr[law] = (h.pop("_trace"), p.pop("_trace"))
            res["z1_hold"][law], res["ur5_push"][law] = h, p
            log(f"    {law}: Z1 hold {h['tool_max_mm']:.3f} mm "
                f"(free start {h['free_start_tool_max_mm']:.3f}); "
                f"UR5 push {p['compliance_ratio']:.3f} F/K, reads {p['estimate_N']:.2f} N, "
                f"at rest {p['estimate_at_rest_max_N']:.2f} N")
    s, ps = res["z1_hold"]["sign"], res["ur5_push"]["sign"]
    res["recommended"] = "sign"
    res["pass"] = {"z1_hold_within_0.5mm": s["tool_max_mm"] < 0.5,
                   "brakes_released_settled": all(h["brakes_settled"] for h in res["z1_hold"].values()),
                   "ur5_compliance_within_5pct": abs(ps["compliance_ratio"] - 1.0) < 0.05,
                   "ur5_estimate_within_0.5N": abs(ps["estimate_N"] - PUSH["F"]) < 0.5,
                   # at rest after the push (the joints stuck again): the consistent estimate
                   # does not read the compensation's sign flips (before the push, after the
                   # bumpless start, no law reads anything)
                   "sign_estimate_at_rest_below_model":
                       ps["estimate_after_release_max_N"]
                       < res["ur5_push"]["model"]["estimate_after_release_max_N"],
                   "stable": all(c["fault"] == 0 for g in ("z1_hold", "ur5_push")
                                 for c in res[g].values())}
    plt = plots.pyplot()
    fig, axs = plt.subplots(1, 3, figsize=(14, 3.8))
    for law in LAWS:
        (th, dh), (tc, fe, t, dx) = tr[law]
        axs[0].plot(th, dh, lw=1, label=law)
        axs[1].plot(t, 1e3 * dx, lw=1, label=law)
        axs[2].plot(tc, fe, lw=0.8, label=law)
    axs[0].set_xlabel("time from the brake release [s]")
    axs[0].set_ylabel("Z1 tool distance from start [mm]")
    axs[0].set_title(f"Z1 hold, URDF friction (1-2 N m), {t_hold:g} s")
    axs[1].axhline(1e3 * PUSH["F"] / pr.UR5_K[0], color="k", ls=":", lw=0.8)
    axs[1].set_ylabel("UR5 tool displacement along x [mm]")
    axs[1].set_title("UR5 (0.2-1.5 N m dry friction), 10 N along x; dotted F/K")
    axs[2].axhline(PUSH["F"], color="k", ls=":", lw=0.8)
    axs[2].set_ylabel("sensorless estimate Fe_x [N]")
    axs[2].set_title("the force estimate (true push 10 N)")
    for a in axs[1:]:
        a.set_xlabel("time [s]")
        a.legend(loc="upper right", fontsize=7)
    fig.suptitle("Experiment 11: Coulomb compensation on a stick-slip plant (runtime/friction.py "
                 "laws), pose space, controller model = true model", fontsize=10)
    fig.tight_layout()
    res["figure"] = plots.save(fig, out, "fig_friction.png")
    return res


EXPERIMENT = Experiment("11", "friction", exp_friction,
                        title="friction on real arms: stick-slip plant, Z1 hold, UR5 push")

if __name__ == "__main__":
    main_one(EXPERIMENT, __doc__)
