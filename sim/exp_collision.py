"""Experiment 3 (paper Figs. 7-8): strike a pendulum (tennis ball on it) at constant speed,
low target inertia with acceleration feedback vs the arm's own inertia."""
from __future__ import annotations

import math

import numpy as np

from . import environments as envs
from . import plots
from .registry import Experiment
from .runner import main_one
from .criteria import best_lag, rms, runs_of_true  # noqa: F401
from .scenario import (PERIOD, Q_GUESS, X_HOME, CylSweep, Profile1D, controller_model,  # noqa: F401
                       log, make_controller, true_arm)
from .simulator import (Simulator, cart_to_cyl, force_cart_to_cyl, ik_cartesian,  # noqa: F401
                        task_space_inertia)

COLLISION = dict(V=0.3, x_start=0.30, z=0.30, ball_x=0.60, ball_radius=0.033, tip=0.01,
                 length=0.5, mass=1.0, k_ball=1e3, b_ball=2.0, K=200.0, overtravel=0.03,
                 t_ramp=0.2, t_ramp_down=0.1, accel_cutoff=60.0, velocity_cutoff=80.0)


def strike(M, accel_feedback, fast=False, cfg=COLLISION, mismatch_pct=0.0, T_end=None,
            period=PERIOD):
    """One strike: the reference moves the tool along +x at V into the resting pendulum."""
    arm = true_arm()
    model = controller_model(mismatch_pct)
    c = cfg
    x_contact = c["ball_x"] - c["ball_radius"] - c["tip"]
    start = [c["x_start"], 0.0, c["z"]]
    dist = x_contact + c["overtravel"] - c["x_start"]
    ta = c.get("t_ramp", 0.2)
    traj = Profile1D(start, (1.0, 0.0, 0.0), c["V"], dist, t_start=0.05, t_ramp=ta,
                     t_ramp_down=c["t_ramp_down"])
    t_hit = traj.t1 + (x_contact - c["x_start"] - c["V"] * ta / 2) / c["V"]
    pend = envs.Pendulum(pivot=[c["ball_x"], 0.0, c["z"] + c["length"]], length=c["length"],
                         mass=c["mass"], ball_radius=c["ball_radius"], tip_radius=c["tip"],
                         k=c["k_ball"], b=c["b_ball"])
    Mx = M if np.ndim(M) == 0 else M[0]
    ctrl = make_controller(model, space="cartesian", M=(Mx, 1.0, 1.0), K=c["K"],
                           trajectory=traj, accel_feedback=accel_feedback, period=period,
                           accel_cutoff=c["accel_cutoff"], velocity_cutoff=c["velocity_cutoff"])
    q0 = ik_cartesian(arm, start, Q_GUESS)
    sim = Simulator(arm, ctrl, pend, q0=q0, dt=1e-4, compute_delay=c.get("compute_delay", 0.0))
    # until the pendulum's first swing peaks (quarter period after the hit), plus margin
    Tq = 0.5 * math.pi * math.sqrt(c["length"] / 9.81)
    if T_end is None:
        T_end = t_hit + Tq + 0.15
    r = sim.run(T_end)
    Fmag = np.linalg.norm(r.F, axis=1)
    th, om = r.s[:, 0], r.s[:, 1]
    incontact = Fmag > 0
    first = np.flatnonzero(incontact)
    out = {"M": Mx, "accel_feedback": accel_feedback, "diverged": r.diverged, "fault": r.fault}
    if first.size == 0:
        out.update(peak_force_N=0.0, swing_deg=0.0, momentum=0.0)
        return out, r, pend
    i0 = first[0]
    runs = runs_of_true(incontact)
    i1 = runs[0][1]                               # end of the first contact
    p_bob = pend.Ip * om / pend.L                 # bob momentum along its path, kg m/s
    q_hit = r.q[i0]
    Lam = task_space_inertia(arm, q_hit)
    m_eff = 1.0 / np.linalg.inv(Lam)[0, 0]        # apparent mass for an x impulse
    impulse = float(np.trapezoid(-r.F[:, 0], r.t))    # total impulse given to the pendulum
    mom_first = float(p_bob[min(i1, len(p_bob) - 1)])
    out.update({
        "t_hit_s": float(r.t[i0]), "speed_at_hit_m_s": float(r.v[i0, 0]),
        "peak_force_N": float(Fmag.max()), "first_contact_ms": float(1e3 * (r.t[i1 - 1] - r.t[i0])),
        "contacts": len(runs),
        "swing_deg": float(np.degrees(th.max())),
        "momentum_after_first_contact": mom_first,
        "momentum_max": float(p_bob.max()),
        "impulse_total_Ns": impulse,
        "arm_apparent_mass_x_kg": float(m_eff),
        "M_times_V": float(Mx * c["V"]),
        "momentum_over_MV": mom_first / (Mx * c["V"]),
        "momentum_over_apparent_mass_V": mom_first / (m_eff * c["V"]),
    })
    return out, r, pend


def fig8_pass(lo, hi, margin=0.0):
    """Figs. 7-8's claim, low impedance (`lo`: M low, acceleration feedback on) against the
    arm's own inertia (`hi`: feedback off), two strikes of strike: the swing and the peak
    force lower by more than `margin` (a fraction; 0: just lower)."""
    return {"low_impedance_smaller_swing": lo["swing_deg"] < (1.0 - margin) * hi["swing_deg"],
            "low_impedance_smaller_peak_force": lo["peak_force_N"] < (1.0 - margin) * hi["peak_force_N"]}


def strike_pair(M_low=0.3, cfg=COLLISION, period=PERIOD):
    """The two strikes Fig. 8 compares (outcome dicts of strike): M_low with acceleration
    feedback on, and the same gains with it off (the arm's own inertia)."""
    return tuple(strike(M_low, fb, cfg=cfg, period=period)[0] for fb in (True, False))


def exp_collision(out, fast=False, mismatch_pct=0.0, animate=False):
    """Figs. 7-8: strike a pendulum (tennis ball on it) at constant V, low apparent
    inertia (acceleration feedback on, M small) vs the arm's own inertia (feedback off)."""
    log("[3] collision with a pendulum (Figs. 7-8) ...")
    c = COLLISION
    M_low = 0.3
    res = {"config": dict(c), "M_low_kg": M_low, "cases": {}, "sweep": []}
    traces = {}
    for name, M, fb in (("low_impedance_feedback_on", M_low, True),
                        ("actual_inertia_feedback_off", M_low, False)):
        o, r, pend = strike(M, fb, fast, mismatch_pct=mismatch_pct)
        res["cases"][name] = o
        traces[name] = r
        if animate and fb:
            from . import animations
            res["animation"] = animations.collision(r, pend, c, f"{out}/anim_collision.gif",
                                                       o["t_hit_s"], video=animate == "video")
        log(f"    {name}: peak force {o['peak_force_N']:.1f} N, swing {o['swing_deg']:.2f} deg, "
             f"momentum {o['momentum_after_first_contact']:.3f} kg m/s (M V = {o['M_times_V']:.3f}, "
             f"apparent mass {o['arm_apparent_mass_x_kg']:.2f} kg)")
    Ms = [0.2, 0.4, 0.8] if fast else [0.2, 0.3, 0.4, 0.6, 0.8, 1.2]
    for M in Ms:
        o, _, _ = strike(M, True, fast, mismatch_pct=mismatch_pct)
        res["sweep"].append(o)
        log(f"    sweep M = {M:g} kg: peak force {o['peak_force_N']:.1f} N, swing {o['swing_deg']:.2f} deg, "
             f"momentum {o['momentum_after_first_contact']:.3f} kg m/s")
    if not fast:      # the same strike on a 5x stiffer ball: faster than the controller
        for name, fb in (("stiff_ball_feedback_on", True), ("stiff_ball_feedback_off", False)):
            o, _, _ = strike(M_low, fb, cfg=dict(c, k_ball=5e3), mismatch_pct=mismatch_pct)
            res["cases"][name] = o
            log(f"    {name} (k = 5e3 N/m): peak force {o['peak_force_N']:.1f} N, "
                 f"swing {o['swing_deg']:.2f} deg, contact {o['first_contact_ms']:.0f} ms")
    lo, hi = res["cases"]["low_impedance_feedback_on"], res["cases"]["actual_inertia_feedback_off"]
    pk = [o["peak_force_N"] for o in res["sweep"]]
    res["pass"] = {**fig8_pass(lo, hi),
                   "peak_force_increases_with_M": bool(np.all(np.diff(pk) > 0)),
                   "stable": all(not o["diverged"] and o["fault"] == 0
                                 for o in list(res["cases"].values()) + res["sweep"])}
    # ---- figure
    plt = plots.pyplot()
    fig, axs = plt.subplots(1, 3, figsize=(14, 4.8))
    for name, color, lab in (("low_impedance_feedback_on", "tab:blue",
                              f"low impedance: M = {M_low} kg, accel. feedback on"),
                             ("actual_inertia_feedback_off", "tab:red",
                              "actual arm inertia: accel. feedback off")):
        r = traces[name]
        o = res["cases"][name]
        t0 = o["t_hit_s"]
        axs[0].plot(1e3 * (r.t - t0), np.linalg.norm(r.F, axis=1), color=color, label=lab)
        axs[1].plot(r.t - t0, np.degrees(r.s[:, 0]), color=color, label=lab)
    axs[0].set_xlim(-10, 110)
    axs[0].set_xlabel("time from first contact [ms]")
    axs[0].set_ylabel("contact force on the tennis ball [N]")
    axs[0].set_title("(a) impact force")

    axs[1].set_xlim(left=-0.1)
    axs[1].set_xlabel("time from first contact [s]")
    axs[1].set_ylabel("pendulum angle [deg]")
    axs[1].set_title("(b) pendulum swing")

    Mv = [o["M"] for o in res["sweep"]]
    axs[2].plot(Mv, pk, "o-", color="tab:blue", label="peak force (accel. feedback on)")
    axs[2].axhline(hi["peak_force_N"], color="tab:red", ls="--",
                   label=f"feedback off (apparent mass {hi['arm_apparent_mass_x_kg']:.2f} kg)")
    axs[2].set_xscale("log")
    axs[2].set_xticks(Mv)
    axs[2].set_xticklabels([f"{m:g}" for m in Mv])
    axs[2].minorticks_off()
    axs[2].set_xlabel("target inertia M along the strike [kg]")
    axs[2].set_ylabel("peak contact force [N]")
    ax2 = axs[2].twinx()
    ax2.plot(Mv, [o["momentum_after_first_contact"] for o in res["sweep"]], "s:", color="tab:green",
             label="momentum given to the pendulum")
    ax2.plot(Mv, [o["M_times_V"] for o in res["sweep"]], "k:", lw=1, label="M x V")
    ax2.set_ylabel("momentum [kg m/s]")
    ax2.grid(False)
    h0, l0 = axs[0].get_legend_handles_labels()
    h1, l1 = axs[2].get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    fig.legend(h0 + h1 + h2, l0 + l1 + l2, loc="lower center", ncol=3, fontsize=8,
               frameon=False)
    axs[2].set_title("(c) sweep of the target inertia M")
    fig.suptitle(f"Experiment 3 (paper Figs. 7-8): collision with a pendulum "
                 f"({c['mass']} kg bob, soft tennis-like ball {c['k_ball']:.0f} N/m) at V = {c['V']} m/s, "
                 f"K = {c['K']:g} N/m, critical damping, T = {PERIOD * 1e3:g} ms", fontsize=10)
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    res["figure"] = plots.save(fig, out, "fig8_collision.png")
    return res


EXPERIMENT = Experiment("3", "collision", exp_collision, options=("mismatch_pct", "animate"))

if __name__ == "__main__":
    main_one(EXPERIMENT, __doc__)
