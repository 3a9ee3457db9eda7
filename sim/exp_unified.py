"""Experiment 7: the paper's unified strategy online (section II.B, eqs. 18-28).

The arm starts with a target impedance that is safe for any object (eq. 22: small M,
relatively large B, within the loop-delay bound), moves its reference X0 along +x into an
unknown object and holds it 20 mm beyond the object's surface, then withdraws. Objects:
soft K' = 300 N/m, medium 3e3 N/m, stiff 3e4 N/m, each without and with a mass M' (a
block on a spring, touched through a stiff unilateral contact). Three controllers per object:

* ``unified`` -- runtime.unified: contact detection from the sensorless force estimate,
  recursive least-squares estimate of M', B', K', eq. 27* retune (critical damping of the
  whole system) bounded by runtime.tuning.delay_damping_limit, free-space target on release;
* ``safe`` -- the safe target, fixed;
* ``aggressive`` -- a fixed target critically damped for the stiffest object without regard
  to the loop delay (B = 2 sqrt(M (K + 3e4))): B far beyond the delay bound, it goes unstable.

Criteria (``unified``, reported per object in ``criterion_per_object``): K' within 10 % within
0.5 s of the first contact, staying there; transient overshoot <= 5 % of the commanded force;
no contact loss while X0 is held in the object; the free-space target after the release.
They are pass gates for the soft and medium objects (ATTAINABLE); on the stiff objects the
gate is that the retune stops at the loop-delay bound, and ``aggressive`` must diverge or
lose contact there.

``python -m sim.exp_unified --out DIR [--fast]``; also registered as experiment 7 of
``python -m sim.experiments``.
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from . import environments as envs
from .plots import pyplot as _plt, save as _save
from .registry import Experiment
from .runner import main_one
from .scenario import PERIOD, Q_GUESS, Profile1D, log as _log, make_controller, true_arm
from .simulator import Simulator, ik_cartesian

X_START = (0.55, 0.0, 0.30)       # m, tool at rest in free space
X_WALL = 0.58                     # m, the object's surface (x), normal -x
GAP = 0.003                       # m, the free-space approach stops this far before the surface
V_APPROACH = 0.03                 # m/s, free-space approach
T_PRESS = 2.0                     # s, X0 then moves into the object over this time
F_COMMAND = 10.0                  # N, the steady contact force asked for (sets the depth)
SAFE = dict(M=0.5, B=80.0, K=1000.0)         # kg, N*s/m, N/m per axis (eq. 22: small M, large B)
OBJECTS = {                        # name: (K' N/m, B' N*s/m, M' kg)
    "soft": (300.0, 2.0, 0.0),
    "medium": (3e3, 5.0, 0.0),
    "stiff": (3e4, 20.0, 0.0),
    "soft_mass": (300.0, 2.0, 0.5),
    "medium_mass": (3e3, 5.0, 0.5),
    "stiff_mass": (3e4, 20.0, 0.5),
}
K_CONTACT = 2e6                    # N/m, tool-block contact of the objects with mass
ATTAINABLE = ("soft", "medium", "medium_mass")   # objects whose criteria are pass gates
IMPACT_WINDOW = 0.05               # s after the first touch: the collision (see _analyse)
CONTACT_ON, CONTACT_OFF = 1.5, 0.75  # N, the contact detector (runtime default 2.5, 1.25)


class SpringMassObject:
    """A block of mass m on a spring k and damper b to ground along x, surface at x_wall
    (normal -x), touched by the tool through a stiff unilateral contact (k_c, b_c).
    State s = [y, yd]: the block's displacement from rest (m) and velocity (m/s)."""

    def __init__(self, x_wall, k, b, m, k_c=K_CONTACT, b_c=None):
        self.xw, self.k, self.b, self.m, self.kc = float(x_wall), float(k), float(b), float(m), float(k_c)
        self.bc = 2.0 * 0.5 * math.sqrt(k_c * m) if b_c is None else float(b_c)

    def initial_state(self):
        return [0.0, 0.0]

    def force(self, t, p, v, s):
        y, yd = s
        pen = p[0] - (self.xw + y)
        f = 0.0
        if pen > 0.0:
            f = self.kc * pen + self.bc * (v[0] - yd)
            if f < 0.0:
                f = 0.0
        ydd = (f - self.k * y - self.b * yd) / self.m
        return (-f, 0.0, 0.0), [yd, ydd]

    def energy(self, p, s):
        y, yd = s
        pen = p[0] - (self.xw + y)
        return 0.5 * self.k * y * y + 0.5 * self.m * yd * yd + (0.5 * self.kc * pen * pen if pen > 0 else 0.0)


def _environment(name):
    k, b, m = OBJECTS[name]
    if m > 0.0:
        return SpringMassObject(X_WALL, k, b, m)
    return envs.PlanarSurface((X_WALL, 0.0, 0.0), (-1.0, 0.0, 0.0), k=k, b=b)


def _aggressive():
    M, K = SAFE["M"], SAFE["K"]
    return dict(M=M, K=K, B=2.0 * math.sqrt(M * (K + OBJECTS["stiff"][0])))


def depth(obj, K=SAFE["K"]):
    """X0's depth beyond the surface for the steady force F_COMMAND: the target K and the
    object K' in series (eq. 18's Xe), m."""
    k = OBJECTS[obj][0]
    return F_COMMAND * (K + k) / (K * k)


class _Approach:
    """X0: free-space approach to GAP before the surface, then a press of T_PRESS s to the
    depth (smooth profiles, runtime.trajectory-like evaluate)."""

    def __init__(self, d):
        self.a = Profile1D(X_START, (1.0, 0.0, 0.0), V_APPROACH, X_WALL - GAP - X_START[0],
                           t_start=0.1, t_ramp=0.2)
        p1 = [X_WALL - GAP, X_START[1], X_START[2]]
        dist = GAP + d
        V = dist / (0.75 * T_PRESS)          # ramps of T_PRESS / 4 each: cruise T_PRESS / 2
        self.b = Profile1D(p1, (1.0, 0.0, 0.0), V, dist, t_start=self.a.t3 + 0.1,
                           t_ramp=0.25 * T_PRESS)
        self.start = list(X_START)
        self.dist = X_WALL + d - X_START[0]
        self.t3 = self.b.t3

    def evaluate(self, t, X0, Xd0, Xdd0):
        (self.b if t >= self.b.t0 else self.a).evaluate(t, X0, Xd0, Xdd0)


def _run(obj, strategy, fast=False):
    """One run: (SimResult, per-step log, approach, retreat, controller)."""
    arm = true_arm()
    q0 = ik_cartesian(arm, X_START, Q_GUESS)
    prof = _Approach(depth(obj))
    t_hold_end = prof.t3 + (0.6 if fast else 1.2)
    back = _Retreat(prof, t_hold_end, V_APPROACH)
    T_end = back.t_end + 0.3
    gains = _aggressive() if strategy == "aggressive" else SAFE
    kw = {}
    if strategy == "unified":
        kw["unified"] = {}
    # engine="python": the log below reads the strategy's estimate and the blended gains of
    # the Python step at every record (the C step keeps them in its own state)
    ctrl = make_controller(arm, space="cartesian", M=gains["M"], B=gains["B"], K=gains["K"],
                           contact_on=CONTACT_ON, contact_off=CONTACT_OFF,
                           trajectory=back, blend_time=0.02, engine="python", **kw)
    env = _environment(obj)
    dt = 1e-4 if OBJECTS[obj][2] > 0 else 3.5e-4
    sim = Simulator(arm, ctrl, env, q0=q0, dt=dt, record_every=max(1, int(round(3.5e-4 / dt))))
    log = {k: [] for k in ("t", "B", "M", "K_est", "B_est", "M_est", "sd", "contact")}
    u = ctrl.unified

    def progress(t):
        log["t"].append(t)
        log["B"].append(ctrl.B[0])
        log["M"].append(ctrl.M[0])
        log["contact"].append(bool(ctrl.contact[0]))
        if u is not None:
            th = u.estimate[0]
            log["M_est"].append(th[0])
            log["B_est"].append(th[1])
            log["K_est"].append(th[2])
            log["sd"].append(u.k_rel_sd[0])
    res = sim.run(T_end, progress=progress)
    return res, {k: np.asarray(v, float) for k, v in log.items() if v}, prof, back, ctrl


class _Retreat:
    """X0: the approach profile, held, then back to the start at speed V."""

    def __init__(self, prof, t_back, V):
        self.p, self.tb = prof, float(t_back)
        self.back = Profile1D([prof.start[0] + prof.dist, prof.start[1], prof.start[2]], (-1.0, 0.0, 0.0),
                              V, prof.dist, t_start=self.tb, t_ramp=0.2)
        self.t_end = self.back.t3

    def evaluate(self, t, X0, Xd0, Xdd0):
        (self.back if t >= self.tb else self.p).evaluate(t, X0, Xd0, Xdd0)


def _analyse(obj, strategy, res, log, prof, back, ctrl):
    k_obj, b_obj, m_obj = OBJECTS[obj]
    tc = res.tc
    Fc = -res.at_ctrl(res.F)[:, 0]                 # contact force on the object, N (>= 0)
    touching = Fc > 1e-9
    out = {"object": obj, "K_obj": k_obj, "B_obj": b_obj, "M_obj": m_obj, "strategy": strategy,
           "diverged": bool(res.diverged), "fault": res.fault}
    if not touching.any():
        out["touched"] = False
        return out
    i0 = int(np.argmax(touching))
    t_contact = float(tc[i0])
    hold = (tc >= prof.t3) & (tc < back.tb)
    # the first IMPACT_WINDOW s of contact are the collision (the tool meets the block's
    # mass through a stiff contact, a ~1 ms event well inside one control period): their
    # peak is reported apart; overshoot and contact loss are judged after it
    hold_all = (tc >= t_contact + IMPACT_WINDOW) & (tc < back.tb)
    imp = (tc >= t_contact) & (tc < t_contact + IMPACT_WINDOW)
    # commanded steady force: the target K against the object in series (eq. 18's Xe)
    K = ctrl.K[0]
    x0_end = prof.start[0] + prof.dist
    F_cmd = K * k_obj / (K + k_obj) * (x0_end - X_WALL)        # = F_COMMAND
    tail = hold & (tc > back.tb - 0.3)
    F_end = float(np.mean(Fc[tail])) if tail.any() else math.nan
    peak = float(np.max(Fc[hold_all])) if hold_all.any() else math.nan
    out.update({"touched": True, "t_contact_s": t_contact, "F_commanded_N": F_cmd,
                "impact_peak_N": float(np.max(Fc[imp])),
                "impact_contact_lost": bool(np.any(Fc[imp][np.argmax(Fc[imp] > 0):] <= 0.0)),
                "F_final_N": F_end, "F_peak_N": peak,
                # transient overshoot: above the force the contact settles at, in % of the
                # commanded force (the settled force itself is off by the friction band,
                # reported as F_final_error_pct)
                "overshoot_pct_of_commanded": 100.0 * (peak - F_end) / F_cmd,
                "contact_lost_while_held": bool(np.any(Fc[hold_all] <= 0.0)),
                "F_final_error_pct": 100.0 * (F_end / F_cmd - 1.0)})
    # settling of the contact force after X0 stops: within 2 % of the final value
    after = tc >= prof.t3
    dev = np.abs(Fc - F_end) > 0.02 * abs(F_end)
    idx = np.flatnonzero(after & (tc < back.tb) & dev)
    out["settle_time_after_stop_s"] = float(tc[idx[-1]] - prof.t3) if len(idx) else 0.0
    if strategy == "unified" and "K_est" in log:
        lt = log["t"]
        Ke = log["K_est"]
        sel = (lt >= t_contact) & (lt < back.tb)
        within = sel & (np.abs(Ke / k_obj - 1.0) <= 0.10)
        # first time from which the estimate stays within 10 % until the hold ends
        bad = np.flatnonzero(sel & ~within)
        good_from = float(lt[bad[-1] + 1]) if len(bad) and bad[-1] + 1 < len(lt) else (
            float(lt[np.argmax(sel)]) if not len(bad) else math.inf)
        j = np.flatnonzero(sel)[-1]
        out.update({"K_est_final": float(Ke[j]), "B_est_final": float(log["B_est"][j]),
                    "M_est_final": float(log["M_est"][j]),
                    "K_est_rel_error": float(Ke[j] / k_obj - 1.0),
                    "K_within_10pct_after_s": good_from - t_contact,
                    "k_rel_sd_final": float(log["sd"][j]),
                    "retunes": ctrl.unified.retunes})
        u = ctrl.unified
        out["B_max"] = float(u.B_max[0])
        out["M_retuned"] = float(log["M"][j])
        out["B_retuned"] = float(log["B"][j])
        out["released_to_free_target"] = bool(abs(ctrl.B[0] - SAFE["B"]) < 1e-9
                                               and abs(ctrl.M[0] - SAFE["M"]) < 1e-9)
    # damping ratio of the whole system (eq. 22) with the TRUE object and the gains in use
    # during the hold, and the arm's own inertia beside the target M (the rendered inertia
    # above the acceleration filter is the arm's, see docs/runtime.md)
    j = np.flatnonzero(log["t"] < back.tb)[-1]
    Mh, Bh = float(log["M"][j]), float(log["B"][j])
    out["zeta_whole_system_target"] = (Bh + b_obj) / (2.0 * math.sqrt((Mh + m_obj) * (K + k_obj)))
    return out


def _passes(r):
    if not r.get("touched"):
        return False
    return (r["K_within_10pct_after_s"] <= 0.5 and r["overshoot_pct_of_commanded"] <= 5.0
            and not r["contact_lost_while_held"] and not r["diverged"] and r["fault"] == 0
            and r["released_to_free_target"])


def exp_unified(out, fast=False, objects=None, strategies=("unified", "safe", "aggressive")):
    """Run the experiment; returns the results dict (figure written to `out`)."""
    _log("[7] unified strategy online (eqs. 18-28) ...")
    warnings.simplefilter("ignore", category=UserWarning)
    objects = list(OBJECTS) if objects is None else list(objects)
    runs, series = {}, {}
    for obj in objects:
        for st in strategies:
            if st == "aggressive" and not obj.startswith("stiff"):
                continue
            res, log, prof, back, ctrl = _run(obj, st, fast)
            r = _analyse(obj, st, res, log, prof, back, ctrl)
            runs[f"{obj}/{st}"] = r
            series[(obj, st)] = (res, log, prof, back)
            _log(f"    {obj:12s} {st:10s} " + ", ".join(
                f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in r.items()
                if k in ("F_commanded_N", "F_peak_N", "overshoot_pct_of_commanded", "K_est_final",
                         "K_within_10pct_after_s", "settle_time_after_stop_s", "B_retuned",
                         "M_retuned", "zeta_whole_system_target", "diverged",
                         "contact_lost_while_held")))
    res = {"safe_target": SAFE, "aggressive_target": _aggressive(), "objects": {
        k: {"K": v[0], "B": v[1], "M": v[2]} for k, v in OBJECTS.items() if k in objects},
        "approach_speed_m_s": V_APPROACH, "press_time_s": T_PRESS, "F_command_N": F_COMMAND,
        "depth_m": {o: depth(o) for o in objects}, "period_s": PERIOD, "runs": runs}
    uni = {k: v for k, v in runs.items() if k.endswith("/unified")}
    # the criterion per object, reported for every object; the run's pass gates are
    # the objects where it is physically attainable in this loop (docs/experiments.md: on
    # 3e4 N/m no damping the delayed velocity renders gives critical damping, and the soft
    # block bounces off the tool at the first touch whatever the target)
    res["criterion_per_object"] = {k.split("/")[0]: _passes(v) for k, v in uni.items()}
    res["pass"] = {f"unified_{o}": res["criterion_per_object"][o]
                   for o in ATTAINABLE if o in res["criterion_per_object"]}
    for k, v in runs.items():
        if k.endswith("/aggressive"):
            res["pass"][f"aggressive_unstable_{k.split('/')[0]}"] = bool(
                v["diverged"] or v.get("contact_lost_while_held", True))
        if k.endswith("/unified") and k.startswith("stiff"):
            # where critical damping is out of reach the retune stops at the delay bound
            res["pass"][f"bounded_retune_{k.split('/')[0]}"] = bool(
                abs(v["B_retuned"] - v["B_max"]) <= 0.02 * v["B_max"])
    res["figure"] = _figure(out, series, runs, objects)
    return res


SD_SHOWN = 0.5          # the K' panel shows the estimate once its relative sd is below this


def _figure(out, series, runs, objects):
    """One row per object: contact force, K' estimate (in contact only: before the first
    touch the RLS has no data), target B; one legend for the figure."""
    plt = _plt()
    rows = len(objects)
    fig, axs = plt.subplots(rows, 3, figsize=(12, 2.0 * rows + 0.9), squeeze=False,
                            sharex="row")
    colors = {"unified": "tab:blue", "safe": "tab:green", "aggressive": "tab:red"}
    for r_, obj in enumerate(objects):
        aF, aK, aB = axs[r_]
        for st in ("safe", "aggressive", "unified"):
            if (obj, st) not in series:
                continue
            res, log, prof, back = series[(obj, st)]
            aF.plot(res.tc, -res.at_ctrl(res.F)[:, 0], color=colors[st], lw=1,
                    label=f"{st}: true contact force")
            aB.plot(log["t"], log["B"], color=colors[st], lw=1, label=f"{st}: target B")
            if st == "unified":
                shown = np.asarray(log["contact"], bool) & (np.asarray(log["sd"]) < SD_SHOWN)
                K = np.where(shown, np.asarray(log["K_est"], float), np.nan)
                aK.plot(log["t"], K, color=colors[st], lw=1,
                        label=f"unified: K' estimate (in contact, rel. sd < {SD_SHOWN:g})")
                aF.plot(res.tc, -res.Fe_est[:, 0], color="tab:cyan", lw=0.6, ls="--",
                        label="unified: sensorless estimate")
        r = runs.get(f"{obj}/unified")
        if r and r.get("touched"):
            aF.axhline(r["F_commanded_N"], color="k", lw=0.6, ls=":", label="commanded force")
            aF.axhline(1.05 * r["F_commanded_N"], color="k", lw=0.4, ls="--",
                       label="commanded + 5 %")
        if r and "B_max" in r:
            aB.axhline(r["B_max"], color="tab:purple", lw=0.8, ls="-.",
                       label="delay bound B_max")
        k = OBJECTS[obj][0]
        aK.axhline(k, color="k", lw=0.6, ls=":", label="true K'")
        aK.fill_between([0, series[(obj, "unified")][0].tc[-1]], 0.9 * k, 1.1 * k, color="k",
                        alpha=0.08, label="true K' +- 10 %")
        aK.set_ylim(0, 1.6 * k)
        hi = 1.6 * (r["F_commanded_N"] if r and r.get("touched") else 10.0)
        aF.set_ylim(-0.1 * hi, hi)
        shown_peak = {st: np.nanmax(-series[(obj, st)][0].at_ctrl(series[(obj, st)][0].F)[:, 0])
                      for st in ("safe", "aggressive", "unified") if (obj, st) in series}
        peaks = [f"{st} {v:.0f} N" for st, v in shown_peak.items() if v > hi]
        if peaks:                   # the chatter's spikes leave the axis: say how far
            aF.text(0.99, 0.96, "off scale, peaks: " + ", ".join(peaks), transform=aF.transAxes,
                    ha="right", va="top", fontsize=7,
                    bbox=dict(facecolor="white", edgecolor="none", alpha=0.8, pad=1))
        aF.set_ylabel(f"{obj}\nK'={k:g}, M'={OBJECTS[obj][2]:g}\nforce [N]", fontsize=8)
        aK.set_ylabel("K' [N/m]", fontsize=8)
        aB.set_ylabel("B [N s/m]", fontsize=8)
    for a, title in zip(axs[0], ("contact force (x)", "object stiffness estimate K'",
                                 "target damping B")):
        a.set_title(title, fontsize=9)
    for a in axs[-1]:
        a.set_xlabel("time [s]")
    seen = {}
    for a in axs.flat:
        for h, lab in zip(*a.get_legend_handles_labels()):
            seen.setdefault(lab, h)
    fig.legend(list(seen.values()), list(seen), loc="lower center", ncol=4, fontsize=8,
               frameon=False, bbox_to_anchor=(0.5, 0.0))
    fig.suptitle("Experiment 7: unified strategy online: safe target, contact detection, "
                 "RLS estimate of the object, eq. 27* retune bounded by the loop delay",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0.07, 1, 0.98))
    return _save(fig, out, "fig_unified.png", dpi=80)


EXPERIMENT = Experiment("7", "unified_strategy", exp_unified)

if __name__ == "__main__":
    main_one(EXPERIMENT, __doc__)
