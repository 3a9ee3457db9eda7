"""Experiment 5: stability map of stiff contact (environment stiffness K' x control period T)
for three target impedances, under a loop-delay model:

* ``default``: the free-space target, B = 2 sqrt(M K) (eq. 13);
* ``retuned``: eq. 27* with the true object, B = 2 sqrt(M (K + K')) - B' (retune_critical);
* ``bounded``: eq. 27* capped at the loop-delay limit (runtime.tuning.retune_sampled /
  delay_damping_limit, with the arm's own apparent mass along x).

Loop settings (LOOP_SETTINGS): the simulator default ``nyquist_one_sample`` (estimator cut-offs
at 0.5 / 0.25 of Nyquist, one-sample actuation delay), and the project's former settings
``fixed40_no_delay`` (40 / 20 Hz, torque written at the sample instant), which the map also
runs for the retuned and bounded targets. Each cell: the tool presses d0 = 20 mm into a
spring-damper surface along +x; sim.criteria.classify_contact decides.
"""
from __future__ import annotations

import math
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from . import environments as envs
from . import plots
from .registry import Experiment
from .runner import main_one
from .criteria import classify_contact
from .scenario import Q_GUESS, X_HOME, log, make_controller, nyquist_cutoffs, true_arm
from .simulator import Simulator, ik_cartesian, task_space_inertia

STAB = dict(M=0.3, K=1000.0, b_env=10.0, d0=0.02, settle_window=0.3)
VARIANTS = ("default", "retuned", "bounded")
LOOP_SETTINGS = {
    "nyquist_one_sample": {"cutoffs": "nyquist", "compute_delay": "one_sample",
                           "label": "cut-offs 0.5 / 0.25 Nyquist, one-sample actuation delay"},
    "fixed40_no_delay": {"cutoffs": (40.0, 20.0), "compute_delay": 0.0,
                         "label": "cut-offs 40 / 20 Hz, no compute delay (former settings)"},
}
DEFAULT_SETTING = "nyquist_one_sample"
#: loop settings other runs use (sim.exp_claims), not part of this map
OTHER_SETTINGS = {
    "nyquist_no_delay": {"cutoffs": "nyquist", "compute_delay": 0.0,
                         "label": "cut-offs 0.5 / 0.25 Nyquist, no compute delay"},
}


def arm_mass_x(arm=None):
    """The arm's own apparent inertia for a force along x at X_HOME, 1 / (Lambda^-1)_xx, kg."""
    arm = arm or true_arm()
    q = ik_cartesian(arm, X_HOME, Q_GUESS)
    return float(1.0 / np.linalg.inv(task_space_inertia(arm, q))[0, 0])


def loop_of(setting, period):
    """(velocity cut-off Hz, accel cut-off Hz, compute delay s) of a loop setting at period T."""
    st = LOOP_SETTINGS[setting] if setting in LOOP_SETTINGS else OTHER_SETTINGS[setting]
    fv, fa = nyquist_cutoffs(period) if st["cutoffs"] == "nyquist" else st["cutoffs"]
    cd = period if st["compute_delay"] == "one_sample" else float(st["compute_delay"])
    return fv, fa, cd


def _target_for(variant, k_env, period, setting=DEFAULT_SETTING, m_arm=None, cfg=STAB):
    """(M, B, K) on the contact axis of a variant (see the module doc)."""
    from runtime import tuning
    M, K = cfg["M"], cfg["K"]
    if variant == "default":
        B = tuning.critical_damping(M, K)[0]
    elif variant == "retuned":
        B = tuning.retune_critical(M, K, 0.0, cfg["b_env"], k_env).B[0]
    elif variant == "bounded":
        fv, _, cd = loop_of(setting, period)
        m_arm = arm_mass_x() if m_arm is None else m_arm
        B = tuning.retune_sampled(M, K, 0.0, cfg["b_env"], k_env, period, m_arm, fv, cd).B[0]
    else:
        raise ValueError(f"unknown variant {variant!r}")
    return M, B, K


def _stab_run(args):
    """One cell of the map: press into a planar spring-damper surface along +x.
    args: (variant, setting, k_env N/m, period s, duration s[, extra controller keywords])."""
    variant, setting, k_env, period, duration = args[:5]
    extra = args[5] if len(args) > 5 else {}
    from runtime import tuning
    from runtime.trajectory import MinimumJerk
    c = STAB
    arm = true_arm()
    m_arm = arm_mass_x(arm)
    M, B, K = _target_for(variant, k_env, period, setting, m_arm)
    fv, fa, cd = loop_of(setting, period)
    x_s = X_HOME[0]
    start = list(X_HOME)
    traj = MinimumJerk(start, [x_s + c["d0"], X_HOME[1], X_HOME[2]], 0.1, t0=0.05)
    surf = envs.PlanarSurface([x_s, 0.0, 0.0], [-1.0, 0.0, 0.0], k=k_env, b=c["b_env"])
    Kd, Md = (K, 300.0, 300.0), (M, 1.0, 1.0)
    Bo = tuning.critical_damping(Md, Kd)
    Bd = [B if i == 0 else Bo[4 * i] for i in range(3)]
    kw = dict(velocity_cutoff=fv, accel_cutoff=fa)
    kw.update({k: v for k, v in extra.items() if k != "compute_delay"})
    ctrl = make_controller(arm, space="cartesian", M=Md, K=Kd, B=Bd, trajectory=traj,
                           period=period, **kw)
    q0 = ik_cartesian(arm, start, Q_GUESS)
    sim = Simulator(arm, ctrl, surf, q0=q0, dt=min(1e-4, period / 5),
                    compute_delay=extra.get("compute_delay", cd))
    r = sim.run(duration)
    tau = tuning.loop_delay(period, fv, sim.compute_delay)
    limit = tuning.delay_damping_limit(m_arm, period, fv, sim.compute_delay, K + k_env, c["b_env"])
    out = {"variant": variant, "setting": setting, "k_env": k_env, "period": period, "B": B,
           "velocity_cutoff_Hz": fv, "accel_cutoff_Hz": fa, "compute_delay_s": sim.compute_delay,
           "loop_delay_s": tau, "B_tau_over_m": B * tau / m_arm, "delay_limit_B": limit,
           "within_delay_limit": bool(B <= limit * (1 + 1e-9)),
           "diverged": bool(r.diverged), "fault": int(r.fault)}
    if r.diverged or r.fault or len(r.t) < 10:
        out.update(stable=False, reason="diverged" if r.diverged else f"fault {r.fault}")
        return out
    ke = np.array([arm.energy(list(q), list(qd))[0] for q, qd in zip(r.q[::10], r.qd[::10])])
    out.update(classify_contact(r.t, -r.F[:, 0], ke, r.t[::10],
                                K * k_env / (K + k_env) * c["d0"], duration, c["settle_window"]))
    return out


stab_cell = _stab_run      # the public name (sim.exp_claims)


def _run_cells(jobs, workers):
    cells = []
    t0 = time.time()

    def note(i, o):
        log(f"    [{i + 1}/{len(jobs)}] {o['variant']:8s} {o['setting']:18s} k = {o['k_env']:8.0f} N/m, "
            f"T = {1e3 * o['period']:.1f} ms, B tau/m = {o['B_tau_over_m']:.2f}: "
            f"{'stable' if o['stable'] else 'UNSTABLE ' + o.get('reason', '')} ({time.time() - t0:.0f} s)")
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as ex:
            for i, o in enumerate(ex.map(_stab_run, jobs)):
                cells.append(o)
                note(i, o)
    else:
        for i, j in enumerate(jobs):
            cells.append(_stab_run(j))
            note(i, cells[-1])
    return cells


def separation(cells):
    """How well ``B <= delay_damping_limit`` separates stable from unstable cells."""
    inside = [c for c in cells if c["within_delay_limit"]]
    outside = [c for c in cells if not c["within_delay_limit"]]
    st = [c["B_tau_over_m"] for c in cells if c["stable"]]
    un = [c["B_tau_over_m"] for c in cells if not c["stable"]]
    return {"cells": len(cells),
            "within_limit": len(inside), "within_limit_stable": sum(c["stable"] for c in inside),
            "beyond_limit": len(outside), "beyond_limit_unstable": sum(not c["stable"] for c in outside),
            "largest_stable_B_tau_over_m": max(st) if st else None,
            "smallest_unstable_B_tau_over_m": min(un) if un else None}


def exp_stability(out, fast=False, workers=2):
    """Stability map: environment stiffness x control period, three targets, two loop settings."""
    from runtime import tuning
    log("[5] stability map ...")
    ks = [1e2, float(10 ** 4.5), 1e5] if fast else [float(k) for k in np.logspace(2, 5, 7)]
    Ts = [3.5e-3] if fast else [0.5e-3, 1.0e-3, 2.0e-3, 3.5e-3]
    duration = 0.6 if fast else 1.0
    combos = [(v, DEFAULT_SETTING) for v in VARIANTS] + \
             [("retuned", "fixed40_no_delay"), ("bounded", "fixed40_no_delay")]
    jobs = [(v, s, k, T, duration) for v, s in combos for k in ks for T in Ts]
    cells = _run_cells(jobs, workers)
    m_arm = arm_mass_x()
    res = {"config": dict(STAB), "k_env": ks, "periods": Ts, "duration_s": duration,
           "arm_mass_x_kg": m_arm, "loop_settings": {k: dict(v) for k, v in LOOP_SETTINGS.items()},
           "phase_margin_rad": tuning.DELAY_BOUND_PHASE_MARGIN, "cells": cells,
           "delay_limit": "runtime.tuning.delay_damping_limit(m, T, f_v, t_c, K + K', B'): the smallest "
                          "delayed damping B at which m x'' + B' x' + B x'(t - tau) + (K + K') x = 0 "
                          "loses stability, for every delay from tau = tau_filter + t_c + T to 1.5 tau; "
                          "m = the arm's own apparent inertia along x",
           "criterion": classify_contact.__doc__.split("Unstable if", 1)[1].strip()}
    res["summary"] = {}
    for v, s in combos:
        sel = [c for c in cells if c["variant"] == v and c["setting"] == s]
        stiff = [c for c in sel if c["k_env"] >= 1e4]
        res["summary"][f"{v}/{s}"] = {"stable_cells": sum(c["stable"] for c in sel), "cells": len(sel),
                                      "stable_stiff_cells_k_ge_1e4": sum(c["stable"] for c in stiff),
                                      "stiff_cells_k_ge_1e4": len(stiff)}
    res["separation"] = {"all": separation(cells),
                         "damping_variants": separation([c for c in cells if c["variant"] != "default"])}
    # where the damping bound is not the whole story: unstable cells within the limit
    res["unstable_within_limit"] = [{k: c[k] for k in ("variant", "setting", "k_env", "period", "B",
                                                       "B_tau_over_m", "reason")}
                                    for c in cells if c["within_delay_limit"] and not c["stable"]]
    res["pass"] = {"map_complete": len(cells) == len(jobs),
                   "soft_contact_stable": all(c["stable"] for c in cells if c["k_env"] <= 1e2),
                   "bounded_at_least_as_stable_as_retuned": all(
                       res["summary"][f"bounded/{s}"]["stable_cells"] >= res["summary"][f"retuned/{s}"]["stable_cells"]
                       for s in LOOP_SETTINGS)}
    res["figure"] = _figure(out, res, combos, ks, Ts, m_arm, grid=(15, 10) if fast else (45, 30))
    log(f"    summary: {res['summary']}")
    log(f"    separation: {res['separation']}")
    return res


def _figure(out, res, combos, ks, Ts, m_arm, grid=(45, 30)):
    from runtime import tuning
    plt = plots.pyplot()
    cells = res["cells"]
    fig, axs = plt.subplots(2, 3, figsize=(16, 9.5))
    kk = np.logspace(1.8, 5.2, grid[0])
    TT = np.linspace(0.3e-3, 3.8e-3, grid[1])
    panels = list(combos)
    for ax, (v, s) in zip(axs.flat, panels):
        P = np.array([[float(_target_for(v, k, T, s, m_arm)[1]
                             <= tuning.delay_damping_limit(m_arm, T, loop_of(s, T)[0], loop_of(s, T)[2],
                                                           STAB["K"] + k, STAB["b_env"]) * (1 + 1e-9))
                       for k in kk] for T in TT])
        ax.contourf(kk, 1e3 * TT, P, levels=[-0.5, 0.5, 1.5], colors=["#f4d6d6", "#dcefdc"], alpha=0.6)
        if 0 < P.mean() < 1:
            ax.contour(kk, 1e3 * TT, P, levels=[0.5], colors="k", linewidths=1.2)
        for c in cells:
            if c["variant"] == v and c["setting"] == s:
                ax.plot(c["k_env"], 1e3 * c["period"], "o" if c["stable"] else "x",
                        color="tab:green" if c["stable"] else "tab:red", ms=9, mew=2.5)
        ax.set_xscale("log")
        ax.set_ylim(0.3, 3.8)
        ax.set_xlabel("environment stiffness K' [N/m]")
        ax.set_ylabel("control period T [ms]")
        name = {"default": "default target, B = 2 sqrt(MK)", "retuned": "eq. 27* retuned, B = 2 sqrt(M(K+K')) - B'",
                "bounded": "eq. 27* capped at the loop-delay limit"}[v]
        ax.set_title(f"{name}\n{LOOP_SETTINGS[s]['label']}", fontsize=8.5)
    ax = axs.flat[5]
    markers = {"default": "s", "retuned": "o", "bounded": "^"}
    for c in cells:
        ax.plot(c["B_tau_over_m"], c["k_env"], markers[c["variant"]], ms=7, mfc="none" if c["stable"] else None,
                color="tab:green" if c["stable"] else "tab:red")
    lim = math.pi / 2 - tuning.DELAY_BOUND_PHASE_MARGIN
    ax.axvline(lim, color="k", lw=1.2, label=f"limit: B tau/m = pi/2 - 30 deg = {lim:.2f}")
    ax.axvline(math.pi / 2, color="k", lw=1, ls="--", label="pi/2 (no margin)")
    for v, mk in markers.items():
        ax.plot([], [], mk, color="gray", label=f"(f) {v} target")
    ax.plot([], [], "o", color="tab:green", mfc="none", label="(f) stable")
    ax.plot([], [], "o", color="tab:red", label="(f) unstable")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("B tau / m  (tau = filter group delay + compute delay + T; m = arm mass along x)")
    ax.set_ylabel("environment stiffness K' [N/m]")
    ax.set_title("every cell against the loop-delay limit", fontsize=9)
    a = axs.flat[0]
    a.plot([], [], "o", color="tab:green", label="simulated: stable")
    a.plot([], [], "x", color="tab:red", mew=2.5, label="simulated: unstable")
    a.fill_between([], [], color="#dcefdc", label="B within the loop-delay limit")
    a.fill_between([], [], color="#f4d6d6", label="B beyond it")
    h0, l0 = a.get_legend_handles_labels()
    h5, l5 = ax.get_legend_handles_labels()
    fig.legend(h0 + h5, l0 + l5, loc="lower center", ncol=5, fontsize=8, frameon=False)
    fig.suptitle(f"Experiment 5: stiff contact vs control period (press {1e3 * STAB['d0']:g} mm into a spring-damper "
                 f"surface, B' = {STAB['b_env']:g} N s/m; M = {STAB['M']} kg, K = {STAB['K']:g} N/m; "
                 f"arm mass along x {m_arm:.2f} kg)", fontsize=10)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    return plots.save(fig, out, "fig_stability_map.png")


EXPERIMENT = Experiment("5", "stability_map", exp_stability, options=("workers",))

if __name__ == "__main__":
    main_one(EXPERIMENT, __doc__)
