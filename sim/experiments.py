"""The paper's experiments in simulation (Tachi, Sakaki & Arai 1990, section IV), plus a
stability map.  ``python -m sim.experiments --out DIR [--fast] [--only 1,4,...]``
writes one PNG per experiment and ``results.json`` (all numbers and pass/fail checks).

1. compliance (Fig. 4)          a hand pushes the tool horizontally, then vertically
4. estimation (Fig. A-1)        pulse-interval vs differencing on a sinusoidal joint
3. collision (Figs. 7-8)        strike a pendulum with a tennis ball, accel. feedback on/off
2. surface following (Figs. 5-6) cylindrical coordinates, a steel ball on the wall
5. stability map                 environment stiffness x control period, default vs retuned

The controller in the loop is the runtime's ``runtime.controller.ImpedanceController``
(estimators of runtime.estimation, the generated eq. 8 torque, the generated force
estimate); the tuning is ``runtime.tuning``.  ``--mismatch PCT`` gives every controller a
model whose dynamic parameters are off by PCT % (sim.mismatch).  ``--fast`` is the short
version that ``tests/test_sim_experiments.py`` runs and checks.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from . import environments as envs
from .encoder import EncoderModel
from .simulator import (Simulator, cart_to_cyl, force_cart_to_cyl, ik_cartesian,
                        load_arm_module, task_space_inertia)

ARM_NAME = "tachi_dd3"
X_HOME = (0.55, 0.0, 0.30)        # m: tool point in front of the shoulder, at its height
Q_GUESS = (0.0, 0.6, -1.3)        # elbow-up branch
PERIOD = 0.0035                   # s, the paper's 3-DOF control period


# ============================================================================ plumbing
def _log(msg):
    print(msg, flush=True)


def true_arm():
    return load_arm_module(ARM_NAME)


def controller_model(mismatch_pct=0.0):
    """The controller's arm model: the true one, or one with parameters off by pct %."""
    if not mismatch_pct:
        return true_arm()
    from .mismatch import perturbed_arm
    return perturbed_arm(mismatch_pct)


def make_controller(model, **kw):
    """runtime.controller.ImpedanceController with the experiments' defaults.

    The passivity warning is off here (experiment 5 evaluates the bound explicitly);
    the torque-rate limit is the runtime default."""
    from runtime.controller import ImpedanceController
    kw.setdefault("period", PERIOD)
    kw.setdefault("warn_passivity", False)
    return ImpedanceController(model, **kw)


class Profile1D:
    """Reference trajectory: rest at `start`, smooth (raised-cosine) acceleration to speed
    V along unit vector `u`, cruise, smooth stop at distance `dist` from start.

    evaluate(t, X0, Xd0, Xdd0) as runtime.trajectory objects. s(t): distance along u."""

    def __init__(self, start, u, V, dist, t_start=0.1, t_ramp=0.1, t_ramp_down=None):
        self.start = [float(x) for x in start]
        nu = math.sqrt(sum(c * c for c in u))
        self.u = [c / nu for c in u]
        self.V, self.dist = float(V), float(dist)
        self.t0, self.ta = float(t_start), float(t_ramp)
        self.td = self.ta if t_ramp_down is None else float(t_ramp_down)
        cruise = self.dist - self.V * (self.ta + self.td) / 2.0
        if cruise < 0:
            raise ValueError("profile too short for its ramps")
        self.t1 = self.t0 + self.ta                 # end of acceleration
        self.t2 = self.t1 + cruise / self.V         # start of deceleration
        self.t3 = self.t2 + self.td

    def s(self, t):
        V, ta = self.V, self.ta
        if t <= self.t0:
            return 0.0, 0.0, 0.0
        if t < self.t1:
            x = t - self.t0
            w = math.pi / ta
            return (V / 2.0 * (x - math.sin(w * x) / w), V / 2.0 * (1 - math.cos(w * x)),
                    V / 2.0 * w * math.sin(w * x))
        d1 = V * ta / 2.0
        if t < self.t2:
            return d1 + V * (t - self.t1), V, 0.0
        d2 = d1 + V * (self.t2 - self.t1)
        if t < self.t3:
            x = t - self.t2
            w = math.pi / self.td
            return (d2 + V / 2.0 * (x + math.sin(w * x) / w), V / 2.0 * (1 + math.cos(w * x)),
                    -V / 2.0 * w * math.sin(w * x))
        return self.dist, 0.0, 0.0

    def evaluate(self, t, X0, Xd0, Xdd0):
        p, v, a = self.s(t)
        for i in range(3):
            X0[i] = self.start[i] + p * self.u[i]
            Xd0[i] = v * self.u[i]
            Xdd0[i] = a * self.u[i]


class CylSweep:
    """Cylindrical reference: r0, z0 fixed, phi0 from phi_a to phi_b at constant rate after a
    smooth start (raised-cosine ramp of t_ramp), smooth stop at phi_b."""

    def __init__(self, r0, z0, phi_a, phi_b, rate, t_start=0.3, t_ramp=0.3):
        sgn = 1.0 if phi_b >= phi_a else -1.0
        self.r0, self.z0, self.phi_a = r0, z0, phi_a
        self.p = Profile1D([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], abs(rate), abs(phi_b - phi_a),
                           t_start, t_ramp)
        self.sgn = sgn

    @property
    def t_end(self):
        return self.p.t3

    def evaluate(self, t, X0, Xd0, Xdd0):
        s, v, a = self.p.s(t)
        X0[0], Xd0[0], Xdd0[0] = self.r0, 0.0, 0.0
        X0[1], Xd0[1], Xdd0[1] = self.phi_a + self.sgn * s, self.sgn * v, self.sgn * a
        X0[2], Xd0[2], Xdd0[2] = self.z0, 0.0, 0.0


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plt.rcParams.update({"figure.dpi": 100, "font.size": 9, "axes.grid": True,
                         "grid.alpha": 0.3, "legend.fontsize": 8})
    return plt


def _save(fig, out, name, dpi=100):
    path = os.path.join(out, name)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    import matplotlib.pyplot as plt
    plt.close(fig)
    return path


def _rms(a):
    a = np.asarray(a, dtype=float)
    return float(np.sqrt(np.mean(a * a))) if a.size else float("nan")


def _runs_of_true(mask):
    """(start, stop) index pairs of runs of True in a boolean array."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(int))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


# ============================================================================ 1 compliance
def exp_compliance(out, fast=False, mismatch_pct=0.0, coulomb="smooth", Tp=None, dt=3.5e-4,
                   K=(600.0, 600.0, 1000.0), k_hand=3000.0):
    """Fig. 4: compliance control; a soft hand pushes the tool along x, then along z."""
    _log("[1] compliance (Fig. 4) ...")
    arm = true_arm()
    model = controller_model(mismatch_pct)
    M = (1.0, 1.0, 1.0)                           # kg
    X0 = list(X_HOME)
    q0 = ik_cartesian(arm, X0, Q_GUESS)
    if Tp is None:
        Tp = 3.5 if fast else 8.0                 # s per push (load + unload)
    b_hand, gap = 5.0, 0.003
    d_max = 0.03                                  # m, aimed displacement
    pushes = [("horizontal", 0, (-1.0, 0.0, 0.0), 0.3),
              ("vertical", 2, (0.0, 0.0, -1.0), 0.3 + Tp + 0.3)]

    def hand_path(u, t_on, Kax):
        amp = gap + d_max * (Kax + k_hand) / k_hand

        def path(t):
            x = t - t_on
            if 0.0 < x < Tp:
                w = 2.0 * math.pi / Tp
                s = -gap + amp * 0.5 * (1.0 - math.cos(w * x))
                sd = amp * 0.5 * w * math.sin(w * x)
            else:
                s, sd = -gap, 0.0
            return [X0[i] + s * u[i] for i in range(3)], [sd * u[i] for i in range(3)]
        return path

    hands = [envs.Hand(hand_path(u, t_on, K[ax]), k=k_hand, b=b_hand, direction=u)
             for _, ax, u, t_on in pushes]
    env = envs.Combined(*hands)
    ctrl = make_controller(model, space="cartesian", M=M, K=K, X_hold=X0)
    sim = Simulator(arm, ctrl, env, q0=q0, dt=dt, coulomb=coulomb)
    T_end = pushes[-1][3] + Tp + 0.3
    res = sim.run(T_end)
    Fc = res.at_ctrl(res.F)                       # true force at control instants
    xc = res.at_ctrl(res.x)
    vc = res.at_ctrl(res.v)
    disp = xc - np.asarray(X0)
    out_r = {"K_commanded": K, "M": M, "hand_stiffness": k_hand, "push_duration_s": Tp,
             "mismatch_pct": mismatch_pct, "axes": {}}
    tc = res.tc
    for name, ax, u, t_on in pushes:
        uu = np.asarray(u)
        sel = (tc > t_on) & (tc < t_on + Tp)
        f_true = Fc[sel] @ uu                     # force along the push, N
        f_est = res.Fe_est[sel] @ uu
        d = disp[sel] @ uu                        # displacement along the push, m
        dv = vc[sel] @ uu
        contact = f_true > 0.3
        load = (tc[sel] - t_on) < Tp / 2.0         # the hand moves in during the first half
        A = np.column_stack([d[contact], np.ones(contact.sum())])
        slope, icpt = np.linalg.lstsq(A, f_true[contact], rcond=None)[0]
        # hysteresis-loop fit: one slope, separate offsets for the loading and unloading
        # branches (Coulomb friction shifts them by +-f_c), plus the damping term B*v
        A2 = np.column_stack([d, dv, load, ~load]).astype(float)[contact]
        slope2, bfit, c_load, c_unload = np.linalg.lstsq(A2, f_true[contact], rcond=None)[0]
        slope_est = np.linalg.lstsq(A, f_est[contact], rcond=None)[0][0]
        # branch slopes: loading and unloading separately, over 10..90 % of the maximum
        # displacement (Coulomb friction offsets each branch by a constant; the turnaround,
        # where friction reverses at constant displacement, is left out)
        dm = d.max()
        mid = contact & (d > 0.1 * dm) & (d < 0.9 * dm)
        br = []
        for m in (mid & load, mid & ~load):
            Ab = np.column_stack([d[m], np.ones(m.sum())])
            br.append(float(np.linalg.lstsq(Ab, f_true[m], rcond=None)[0][0]))
        slope_br = 0.5 * (br[0] + br[1])
        other = [i for i in range(3) if i != ax]
        out_r["axes"][name] = {
            "axis": "xyz"[ax], "K": K[ax],
            "slope_N_per_m": slope_br, "slope_rel_error": slope_br / K[ax] - 1.0,
            "slope_loading_N_per_m": br[0], "slope_unloading_N_per_m": br[1],
            "slope_all_points_N_per_m": float(slope),
            "slope_all_points_rel_error": float(slope / K[ax] - 1.0),
            "loop_fit_slope_N_per_m": float(slope2), "loop_fit_rel_error": float(slope2 / K[ax] - 1.0),
            "loop_fit_damping_Ns_per_m": float(bfit),
            "loop_fit_friction_band_N": float(c_load - c_unload),
            "slope_of_estimated_force_N_per_m": float(slope_est),
            "max_displacement_m": float(d.max()), "max_force_N": float(f_true.max()),
            "cross_axis_displacement_max_m": float(np.abs(disp[sel][:, other]).max()),
            "estimate_rms_error_N": _rms(res.Fe_est[sel][contact] - Fc[sel][contact]),
            "_plot": (d, f_true, f_est)}
    err = (res.Fe_est - Fc)[tc > 0.2]             # after the start-up transient
    busy = np.linalg.norm(Fc[tc > 0.2], axis=1) > 0.3
    out_r["estimate_rms_error_N"] = {"per_axis_xyz": [_rms(err[:, i]) for i in range(3)],
                                     "norm_all": _rms(np.linalg.norm(err, axis=1)),
                                     "norm_in_contact": _rms(np.linalg.norm(err[busy], axis=1)),
                                     "peak_true_force_N": float(np.abs(Fc).max())}
    out_r["slope_definition"] = (
        "mean of the least-squares slopes of the loading and the unloading branch of the "
        "force/displacement loop, each over 10-90 % of the maximum displacement (damping and "
        "Coulomb friction shift the two branches in opposite directions; the mean cancels it); "
        "slope_all_points is one line through every in-contact sample")
    out_r["pass"] = {"slope_within_2pct": all(abs(a["slope_rel_error"]) < 0.02
                                              for a in out_r["axes"].values()),
                     "stable": not res.diverged and res.fault == 0}
    # ---- figure
    plt = _plt()
    fig, axs = plt.subplots(1, 3, figsize=(13, 3.9))
    for k, (name, ax, u, t_on) in enumerate(pushes):
        a = out_r["axes"][name]
        d, f_true, f_est = a.pop("_plot")
        dd = np.linspace(0, d.max(), 10)
        axs[k].plot(d * 1e3, f_est, ".", ms=2, color="tab:orange", alpha=0.5,
                    label="sensorless estimate $F_e$ (eq. 1)")
        axs[k].plot(d * 1e3, f_true, "-", color="tab:blue", lw=1.2, label="true contact force")
        axs[k].plot(dd * 1e3, K[ax] * dd, "k--", lw=1, label=f"commanded K = {K[ax]:.0f} N/m")
        axs[k].set_xlabel(f"displacement from equilibrium along push ({name}, {'-x' if ax == 0 else '-z'}) [mm]")
        axs[k].set_ylabel("reaction force along push [N]")
        axs[k].set_title(f"{name}: fitted slope {a['slope_N_per_m']:.1f} N/m "
                         f"({100 * a['slope_rel_error']:+.2f} %)")
        axs[k].legend(loc="upper left")
    axs[2].plot(tc, Fc[:, 0], color="tab:blue", lw=1, label="true $F_x$")
    axs[2].plot(tc, res.Fe_est[:, 0], color="tab:cyan", lw=0.8, ls="--", label="estimated $F_x$")
    axs[2].plot(tc, Fc[:, 2], color="tab:red", lw=1, label="true $F_z$")
    axs[2].plot(tc, res.Fe_est[:, 2], color="tab:pink", lw=0.8, ls="--", label="estimated $F_z$")
    axs[2].set_xlabel("time [s]")
    axs[2].set_ylabel("force on the tool [N]")
    axs[2].set_title(f"force estimate, RMS error {out_r['estimate_rms_error_N']['norm_in_contact']:.2f} N in contact")
    axs[2].legend(loc="lower left")
    fig.suptitle("Experiment 1 (paper Fig. 4): compliance control, a hand pushes the end-effector; "
                 f"M = {M[0]:g} kg, critical damping, T = {PERIOD * 1e3:g} ms", fontsize=10)
    fig.tight_layout()
    out_r["figure"] = _save(fig, out, "fig4_compliance.png")
    for name, a in out_r["axes"].items():
        _log(f"    {name}: slope {a['slope_N_per_m']:.2f} N/m vs K {a['K']:.0f} "
             f"({100 * a['slope_rel_error']:+.2f} %), estimate RMS {a['estimate_rms_error_N']:.3f} N")
    return out_r


# ============================================================================ 4 estimation
def _estimate_sine(method, cpr, period, A, f, duration, theta_c=0.3, sub=35, seed=0,
                   jitter_s=0.0, velocity_cutoff=40.0, accel_cutoff=20.0):
    """Feed a sinusoidally rotating joint through the encoder model into the runtime's
    JointEstimator. Returns t, truth (theta, omega, alpha), estimates (q, qd, qdd)."""
    from runtime.estimation import JointEstimator
    enc = EncoderModel([cpr], jitter_s=jitter_s, seed=seed)
    est = JointEstimator([cpr], period, method=method, velocity_cutoff=velocity_cutoff,
                         accel_cutoff=accel_cutoff)
    w = 2.0 * math.pi * f
    th = lambda t: theta_c - A * math.cos(w * t)          # starts at rest
    enc.reset([th(0.0)])
    n = int(round(duration / period))
    h = period / sub
    T, tru, out = [], [], []
    for k in range(n):
        t = k * period
        r = enc.read(t)[0]
        code = est.update(r.sample_tick, [r.count],
                          [r.last_edge_tick if r.last_edge_tick is not None else -1])
        if code:
            raise RuntimeError(f"estimator fault {code} at t = {t}")
        T.append(t)
        tru.append((th(t), A * w * math.sin(w * t), A * w * w * math.cos(w * t)))
        out.append((est.q[0], est.qd[0], est.qdd[0]))
        for j in range(sub):
            ta, tb = t + j * h, t + (j + 1) * h
            enc.advance(ta, [th(ta)], tb, [th(tb)])
    return np.asarray(T), np.asarray(tru), np.asarray(out)


def _best_lag(t, truth, est, period, max_lag=0.05):
    """Delay (s) that best aligns the estimate with the truth, and the RMS error after it."""
    best = (0.0, _rms(est - truth))
    for k in range(1, int(max_lag / period)):
        e = _rms(est[k:] - truth[:-k])
        if e < best[1]:
            best = (k * period, e)
    return best


def exp_estimation(out, fast=False):
    """Fig. A-1: angle, velocity and acceleration of a sinusoidally rotating joint, estimated
    by the pulse-interval method (eq. A-2) and by differencing (eq. A-1), same filters."""
    _log("[4] estimation (Fig. A-1) ...")
    A, f = 0.5, 0.5                               # rad, Hz: peak 1.57 rad/s, 4.9 rad/s^2
    duration = 2.5 if fast else 6.0
    skip = 0.5                                    # s of filter start-up left out of the RMS
    arm = true_arm()
    cprs = [int(arm.ENCODER_COUNTS_PER_REV[0]), 8192]
    res = {"motion": "theta(t) = 0.3 - A cos(2 pi f t) rad", "amplitude_rad": A, "frequency_Hz": f, "period_s": PERIOD, "clock_Hz": 1e6,
           "velocity_cutoff_Hz": 40.0, "accel_cutoff_Hz": 20.0, "cases": {}}
    series = {}
    for cpr in cprs:
        for method in ("pulse_interval", "difference"):
            t, tru, est = _estimate_sine(method, cpr, PERIOD, A, f, duration)
            m = t >= skip
            e = est - tru
            lag_v, rms_v_lag = _best_lag(t[m], tru[m, 1], est[m, 1], PERIOD)
            lag_a, rms_a_lag = _best_lag(t[m], tru[m, 2], est[m, 2], PERIOD)
            # the estimator noise alone: RMS of the first difference of the error
            res["cases"][f"{method}_{cpr}cpr"] = {
                "method": method, "counts_per_rev": cpr,
                "rms_angle_rad": _rms(e[m, 0]), "rms_velocity_rad_s": _rms(e[m, 1]),
                "rms_accel_rad_s2": _rms(e[m, 2]),
                "velocity_lag_s": lag_v, "rms_velocity_after_lag_rad_s": rms_v_lag,
                "accel_lag_s": lag_a, "rms_accel_after_lag_rad_s2": rms_a_lag,
                "peak_velocity_rad_s": A * 2 * math.pi * f,
                "peak_accel_rad_s2": A * (2 * math.pi * f) ** 2}
            series[(cpr, method)] = (t, tru, est)
            c = res["cases"][f"{method}_{cpr}cpr"]
            _log(f"    {method:14s} {cpr:6d} cpr: RMS angle {c['rms_angle_rad']:.2e} rad, "
                 f"velocity {c['rms_velocity_rad_s']:.4f} rad/s "
                 f"({c['rms_velocity_after_lag_rad_s']:.4f} after {1e3 * lag_v:.1f} ms lag), "
                 f"accel {c['rms_accel_rad_s2']:.3f} rad/s^2 "
                 f"({c['rms_accel_after_lag_rad_s2']:.3f} after {1e3 * lag_a:.1f} ms lag)")
    # the encoder-noise option: 2 us (1 sigma) jitter on every edge time stamp
    for method in ("pulse_interval", "difference"):
        t, tru, est = _estimate_sine(method, cprs[1], PERIOD, A, f, duration, jitter_s=2e-6, seed=1)
        m = t >= skip
        res["cases"][f"{method}_{cprs[1]}cpr_jitter2us"] = {
            "method": method, "counts_per_rev": cprs[1], "edge_jitter_s": 2e-6,
            "rms_velocity_after_lag_rad_s": _best_lag(t[m], tru[m, 1], est[m, 1], PERIOD)[1],
            "rms_accel_after_lag_rad_s2": _best_lag(t[m], tru[m, 2], est[m, 2], PERIOD)[1]}
    cs = res["cases"]
    res["pass"] = {
        f"pulse_interval_better_velocity_{cpr}cpr":
            cs[f"pulse_interval_{cpr}cpr"]["rms_velocity_after_lag_rad_s"]
            < cs[f"difference_{cpr}cpr"]["rms_velocity_after_lag_rad_s"] for cpr in cprs}
    res["pass"].update({
        f"pulse_interval_better_accel_{cpr}cpr":
            cs[f"pulse_interval_{cpr}cpr"]["rms_accel_after_lag_rad_s2"]
            < cs[f"difference_{cpr}cpr"]["rms_accel_after_lag_rad_s2"] for cpr in cprs})
    # ---- figure: the coarse encoder (differences visible), zoomed and full
    plt = _plt()
    cpr = cprs[1]
    fig, axs = plt.subplots(3, 2, figsize=(12, 8), gridspec_kw={"width_ratios": [2, 1]})
    labels = ("angle [rad]", "angular velocity [rad/s]", "angular acceleration [rad/s$^2$]")
    names = ("(a) rotational angle", "(b) angular velocity", "(c) angular acceleration")
    t, tru, _ = series[(cpr, "pulse_interval")]
    for row in range(3):
        for col in range(2):
            ax = axs[row, col]
            ax.plot(t, tru[:, row], "k-", lw=1.2, label="truth")
            for method, color in (("difference", "tab:red"), ("pulse_interval", "tab:blue")):
                _, _, est = series[(cpr, method)]
                key = ("rms_angle_rad", "rms_velocity_rad_s", "rms_accel_rad_s2")[row]
                lab = (f"{'pulse interval (A-2)' if method == 'pulse_interval' else 'differencing (A-1)'}"
                       f", RMS err {cs[f'{method}_{cpr}cpr'][key]:.3g}")
                ax.plot(t, est[:, row], color=color, lw=0.9, label=lab,
                        drawstyle="steps-post" if row == 0 else "default")
            if col == 1:                           # zoom on a zero-velocity turnaround
                t_turn = 2.0 / (2 * f)                 # velocity zero, acceleration extreme
                ax.set_xlim(t_turn - 0.12, t_turn + 0.12)
                sel = (t > t_turn - 0.12) & (t < t_turn + 0.12)
                lo = min(min(series[(cpr, m)][2][sel, row].min() for m in ("difference", "pulse_interval")),
                         tru[sel, row].min())
                hi = max(max(series[(cpr, m)][2][sel, row].max() for m in ("difference", "pulse_interval")),
                         tru[sel, row].max())
                pad = 0.1 * (hi - lo + 1e-9)
                ax.set_ylim(lo - pad, hi + pad)
                ax.set_title(f"{names[row]}: zoom at a turnaround (zero speed)")
            else:
                ax.set_title(f"{names[row]}")
                ax.legend(loc="lower left", ncol=3)
            ax.set_ylabel(labels[row])
            ax.set_xlabel("time [s]")
    fig.suptitle(f"Experiment 4 (paper Fig. A-1): estimation on a sinusoidal joint rotation "
                 f"({A} rad, {f} Hz), {cpr} counts/rev, 1 MHz edge clock, T = {PERIOD * 1e3:g} ms, "
                 f"2nd-order low-pass 40 Hz (velocity) / 20 Hz (acceleration)", fontsize=10)
    fig.tight_layout()
    res["figure"] = _save(fig, out, "figA1_estimation.png", dpi=80)
    res["figure_counts_per_rev"] = cpr
    return res


# ============================================================================ 3 collision
COLLISION = dict(V=0.3, x_start=0.30, z=0.30, ball_x=0.60, ball_radius=0.033, tip=0.01,
                 length=0.5, mass=1.0, k_ball=1e3, b_ball=2.0, K=200.0, overtravel=0.03,
                 t_ramp=0.2, t_ramp_down=0.1, accel_cutoff=60.0, velocity_cutoff=80.0)


def _strike(M, accel_feedback, fast=False, cfg=COLLISION, mismatch_pct=0.0, T_end=None,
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
    sim = Simulator(arm, ctrl, pend, q0=q0, dt=1e-4)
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
    runs = _runs_of_true(incontact)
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


def exp_collision(out, fast=False, mismatch_pct=0.0):
    """Figs. 7-8: strike a pendulum (tennis ball on it) at constant V, low apparent
    inertia (acceleration feedback on, M small) vs the arm's own inertia (feedback off)."""
    _log("[3] collision with a pendulum (Figs. 7-8) ...")
    c = COLLISION
    M_low = 0.3
    res = {"config": dict(c), "M_low_kg": M_low, "cases": {}, "sweep": []}
    traces = {}
    for name, M, fb in (("low_impedance_feedback_on", M_low, True),
                        ("actual_inertia_feedback_off", M_low, False)):
        o, r, pend = _strike(M, fb, fast, mismatch_pct=mismatch_pct)
        res["cases"][name] = o
        traces[name] = r
        _log(f"    {name}: peak force {o['peak_force_N']:.1f} N, swing {o['swing_deg']:.2f} deg, "
             f"momentum {o['momentum_after_first_contact']:.3f} kg m/s (M V = {o['M_times_V']:.3f}, "
             f"apparent mass {o['arm_apparent_mass_x_kg']:.2f} kg)")
    Ms = [0.2, 0.4, 0.8] if fast else [0.2, 0.3, 0.4, 0.6, 0.8, 1.2]
    for M in Ms:
        o, _, _ = _strike(M, True, fast, mismatch_pct=mismatch_pct)
        res["sweep"].append(o)
        _log(f"    sweep M = {M:g} kg: peak force {o['peak_force_N']:.1f} N, swing {o['swing_deg']:.2f} deg, "
             f"momentum {o['momentum_after_first_contact']:.3f} kg m/s")
    if not fast:      # the same strike on a 5x stiffer ball: faster than the controller
        for name, fb in (("stiff_ball_feedback_on", True), ("stiff_ball_feedback_off", False)):
            o, _, _ = _strike(M_low, fb, cfg=dict(c, k_ball=5e3), mismatch_pct=mismatch_pct)
            res["cases"][name] = o
            _log(f"    {name} (k = 5e3 N/m): peak force {o['peak_force_N']:.1f} N, "
                 f"swing {o['swing_deg']:.2f} deg, contact {o['first_contact_ms']:.0f} ms")
    lo, hi = res["cases"]["low_impedance_feedback_on"], res["cases"]["actual_inertia_feedback_off"]
    pk = [o["peak_force_N"] for o in res["sweep"]]
    res["pass"] = {"low_impedance_smaller_swing": lo["swing_deg"] < hi["swing_deg"],
                   "low_impedance_smaller_peak_force": lo["peak_force_N"] < hi["peak_force_N"],
                   "peak_force_increases_with_M": bool(np.all(np.diff(pk) > 0)),
                   "stable": all(not o["diverged"] and o["fault"] == 0
                                 for o in list(res["cases"].values()) + res["sweep"])}
    # ---- figure
    plt = _plt()
    fig, axs = plt.subplots(1, 3, figsize=(14, 4))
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
    axs[0].legend(loc="upper right")
    axs[1].set_xlim(left=-0.1)
    axs[1].set_xlabel("time from first contact [s]")
    axs[1].set_ylabel("pendulum angle [deg]")
    axs[1].set_title("(b) pendulum swing")
    axs[1].legend(loc="upper left")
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
    h1, l1 = axs[2].get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    axs[2].legend(h1 + h2, l1 + l2, loc="upper left")
    axs[2].set_title("(c) sweep of the target inertia M")
    fig.suptitle(f"Experiment 3 (paper Figs. 7-8): collision with a pendulum "
                 f"({c['mass']} kg bob, soft tennis-like ball {c['k_ball']:.0f} N/m) at V = {c['V']} m/s, "
                 f"K = {c['K']:g} N/m, critical damping, T = {PERIOD * 1e3:g} ms", fontsize=10)
    fig.tight_layout()
    res["figure"] = _save(fig, out, "fig8_collision.png")
    return res


# ============================================================================ 2 surface following
SURFACE = dict(R=0.60, tip=0.03, z=0.30, ball_radius=0.0075, ball_phi=0.0, k_wall=5e4, b_wall=50.0,
               k_ball=2e5, b_ball=100.0, K=(1000.0, None, 1000.0), Kt=1000.0, M=1.0, d0=0.02)


def exp_surface(out, fast=False, mismatch_pct=0.0, cfg=SURFACE):
    """Figs. 5-6: the tool slides along a cylinder wall about axis 1 (cylindrical
    coordinates r, phi, z) and passes over a steel ball lying in its path."""
    _log("[2] surface following with a ball obstacle (Figs. 5-6) ...")
    c = cfg
    arm = true_arm()
    model = controller_model(mismatch_pct)
    r_touch = c["R"] - c["tip"]                    # tool-point radius at first touch
    r0 = r_touch + c["d0"]                         # commanded: d0 beyond the wall surface
    Kr, Kz, M = c["K"][0], c["K"][2], c["M"]
    Kphi = c["Kt"] * r0 * r0                       # N*m/rad: tangential stiffness Kt at r0
    Mphi = M * r0 * r0                             # kg*m^2
    phi_a, phi_b, rate = (-0.12, 0.12, 0.12) if fast else (-0.25, 0.25, 0.1)
    traj = CylSweep(r0, c["z"], phi_a, phi_b, rate, t_start=0.3, t_ramp=0.3)
    wall = envs.CylinderWall(c["R"], c["k_wall"], c["b_wall"], tip_radius=c["tip"])
    ball = envs.Ball.on_cylinder(c["R"], c["ball_phi"], c["z"], c["ball_radius"], k=c["k_ball"],
                                 b=c["b_ball"], tip_radius=c["tip"])
    env = envs.Combined(wall, ball)
    F0 = Kr * c["d0"]                              # expected normal force, N
    r_start = r_touch + F0 / c["k_wall"]           # static equilibrium on the wall
    x_start = [r_start * math.cos(phi_a), r_start * math.sin(phi_a), c["z"]]
    q0 = ik_cartesian(arm, x_start, Q_GUESS)
    ctrl = make_controller(model, space="cylindrical", M=(M, Mphi, M), K=(Kr, Kphi, Kz),
                           trajectory=traj)
    sim = Simulator(arm, ctrl, env, q0=q0, dt=1e-4)
    T_end = traj.t_end + 0.4
    r = sim.run(T_end)
    t = r.t
    Fw = np.array([wall.force(0.0, r.x[i], r.v[i], [])[0] for i in range(len(t))])
    Fb = np.array([ball.force(0.0, r.x[i], r.v[i], [])[0] for i in range(len(t))])
    cyl = cart_to_cyl(r.x)
    Fn = np.linalg.norm(Fw, axis=1)                # wall normal force, N
    Fball = np.linalg.norm(Fb, axis=1)
    on_ball = Fball > 0
    settle = 0.25                                  # s after the last ball contact: landing
    ball_idx = np.flatnonzero(on_ball)
    ball_region = np.zeros_like(on_ball)
    if ball_idx.size:
        tb0, tb1 = t[ball_idx[0]], t[ball_idx[-1]]
        ball_region = (t >= tb0) & (t <= tb1 + settle)
    else:
        tb0 = tb1 = float("nan")
    t_move_end = traj.t_end                        # the reference stops here
    away = (t > 0.3) & (t <= t_move_end) & ~ball_region
    dev = np.abs(Fn[away] - F0) / F0
    rest = t > t_move_end + 0.1
    dev_rest = np.abs(Fn[rest] - F0) / F0
    # contact losses away from the ball
    losses = [(t[a], t[b - 1]) for a, b in _runs_of_true((Fn == 0) & away)]
    longest = max((b - a for a, b in losses), default=0.0)
    # generalized (r, tau_phi, z) true force vs the controller's estimate
    Ftrue_cyl = force_cart_to_cyl(r.x, r.F)
    Fe = r.Fe_est
    Ftc = r.at_ctrl(Ftrue_cyl)
    after = r.tc > 0.3
    res = {"config": dict(c, K=(Kr, Kphi, Kz)), "M": (M, Mphi, M), "r0": r0,
           "reference": {"phi_from": phi_a, "phi_to": phi_b, "rate_rad_s": rate},
           "expected_normal_force_N": F0,
           "normal_force_max_rel_deviation_away_from_ball": float(dev.max()),
           "normal_force_mean_away_N": float(Fn[away].mean()),
           "normal_force_rms_rel_deviation_away": _rms(dev),
           "normal_force_max_deviation_at_s": float(t[away][np.argmax(dev)]) if away.any() else None,
           "criterion_window": "0.3 s .. end of the reference sweep, minus [first ball contact, "
                               "last ball contact + 0.25 s]",
           "at_rest_after_sweep": {
               "normal_force_mean_N": float(Fn[rest].mean()) if rest.any() else None,
               "max_rel_deviation": float(dev_rest.max()) if rest.any() else None,
               "note": "at rest the joints stick in their Coulomb friction band (the "
                       "controller compensates Cr sgn(qd_est), which is 0 at rest), so the "
                       "static force can differ from K x penetration by up to J^-T Cr"},
           "contact_losses_away_from_ball": len(losses),
           "longest_contact_loss_away_s": float(longest),
           "ball_contact_s": [float(tb0), float(tb1)],
           "peak_force_on_ball_N": float(Fball.max()),
           "peak_normal_force_wall_N": float(Fn.max()),
           "max_lift_over_ball_m": float(r_start - cyl[:, 0].min()),
           "final_phi_error_rad": float(abs(cyl[-1, 1] - phi_b)),
           "estimate_rms_error": {"F_r_N": _rms((Fe - Ftc)[after, 0]),
                                  "tau_phi_Nm": _rms((Fe - Ftc)[after, 1]),
                                  "F_z_N": _rms((Fe - Ftc)[after, 2])},
           "diverged": r.diverged, "fault": r.fault}
    res["pass"] = {"normal_force_within_15pct": bool(dev.max() <= 0.15),
                   "no_contact_loss_over_20ms": bool(longest <= 0.020),
                   "ball_touched": bool(ball_idx.size > 0),
                   "ball_passed_stably": bool(not r.diverged and r.fault == 0
                                              and cyl[-1, 1] > c["ball_phi"] + 0.05
                                              and abs(cyl[-1, 1] - phi_b) < 0.01
                                              and np.abs(r.qd[-1]).max() < 0.05)}
    _log(f"    normal force {F0:.2f} N expected: max deviation away from the ball "
         f"{100 * dev.max():.1f} %, longest contact loss {1e3 * longest:.1f} ms, "
         f"peak force on the ball {Fball.max():.1f} N, lift {1e3 * res['max_lift_over_ball_m']:.1f} mm")
    # ---- figure
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(14, 4.4), gridspec_kw={"width_ratios": [1, 1.5]})
    ax = axs[0]
    arc = cyl[:, 1] * c["R"]
    ax.plot(1e3 * arc, 1e3 * (cyl[:, 0] - r_touch), color="tab:blue", lw=1.5,
            label="tool point (centre of the tip sphere)")
    ax.axhline(0.0, color="k", lw=1, label=f"wall (k = {c['k_wall']:.0e} N/m) touch radius")
    ax.axhline(1e3 * c["d0"], color="tab:gray", ls="--", lw=1, label=f"reference r0 (d0 = {1e3 * c['d0']:.0f} mm into wall)")
    ang = np.linspace(0, 2 * np.pi, 200)
    rc = c["R"] - c["ball_radius"]
    rr = c["ball_radius"] + c["tip"]
    ax.plot(1e3 * (c["ball_phi"] * c["R"] + rr * np.cos(ang)), 1e3 * (rc - r_touch + rr * np.sin(ang)),
            color="tab:red", lw=1, ls=":", label="ball, inflated by the tip radius")
    ax.set_aspect("equal")
    ax.set_ylim(1e3 * 0.6 * rr, -1e3 * 1.6 * rr)
    ax.set_xlim(-60, 60)
    ax.set_xlabel("arc length along the wall, R*phi [mm]")
    ax.set_ylabel("radial position from touch radius (+ = into the wall) [mm]")
    ax.set_title("(a) tool path over the ball (axes equal)")
    ax.legend(loc="lower left", fontsize=7)
    ax = axs[1]
    rt = cyl[:, 0]
    tc = r.tc
    rc_t = r.at_ctrl(rt)
    ax.plot(t, Fn, color="tab:blue", lw=1.2, label="normal force from the wall (true)")
    ax.plot(t, Fball, color="tab:red", lw=1.2, label="force from the ball (true)")
    ax.plot(tc, -Fe[:, 0], color="tab:cyan", lw=0.8, ls="--", label="estimated normal force $-F_r$")
    ax.plot(tc, Fe[:, 1] / rc_t, color="tab:green", lw=0.8, ls="--",
            label="estimated tangential force $\\tau_\\phi / r$")
    ax.plot(tc, Fe[:, 2], color="tab:purple", lw=0.8, ls="--", label="estimated vertical force $F_z$")
    ax.axhline(F0, color="k", ls=":", lw=1, label=f"K_r x d0 = {F0:.1f} N (band +-15 %)")
    ax.axhspan(0.85 * F0, 1.15 * F0, color="k", alpha=0.06)
    if ball_idx.size:
        ax.axvspan(tb0, tb1 + settle, color="tab:red", alpha=0.08, label="over the ball (excluded)")
    ax.axvline(t_move_end, color="k", lw=0.8, ls="-.", label="reference stops")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("force [N]")
    ax.set_title(f"(b) forces; peak on the ball {Fball.max():.1f} N, "
                 f"normal force within {100 * dev.max():.1f} % away from it")
    ax.legend(loc="upper left", fontsize=7, ncol=2)
    fig.suptitle(f"Experiment 2 (paper Figs. 5-6): surface following on a cylinder wall (R = {c['R']} m) "
                 f"in cylindrical coordinates, steel ball (radius {1e3 * c['ball_radius']:g} mm) in the path; "
                 f"K_r = {Kr:g} N/m, K_t = {c['Kt']:g} N/m, T = {PERIOD * 1e3:g} ms", fontsize=10)
    fig.tight_layout()
    res["figure"] = _save(fig, out, "fig6_surface.png")
    return res


# ============================================================================ 5 stability map
STAB = dict(M=0.3, K=1000.0, b_env=10.0, d0=0.02, settle_window=0.3)


VARIANTS = ("default", "retuned", "sampled")
ARM_MASS_X = 0.929     # kg: the arm's apparent inertia along x at X_HOME, 1/(Lambda^-1)_xx


def _target_for(variant, k_env, period=None, cfg=STAB):
    """(M, B, K) on the contact axis for the default, the eq. 27* retuned, or the
    period-aware retuned (runtime.tuning.retune_sampled) target impedance."""
    from runtime import tuning
    M, K = cfg["M"], cfg["K"]
    if variant == "default":
        B = tuning.critical_damping(M, K)[0]
    elif variant == "retuned":   # eq. 27* (runtime.tuning.retune_critical)
        rt = tuning.retune_critical(M, K, 0.0, cfg["b_env"], k_env)
        B = rt.B[0]
    else:                        # eq. 27* with B capped by the sampling rate
        rt = tuning.retune_sampled(M, K, 0.0, cfg["b_env"], k_env, period, ARM_MASS_X, 40.0, 0.0)
        B = rt.B[0]
    return M, B, K


def _stab_run(args):
    """One cell of the map: press into a planar spring-damper surface along +x."""
    variant, k_env, period, duration = args
    from runtime.trajectory import MinimumJerk
    c = STAB
    arm = true_arm()
    M, B, K = _target_for(variant, k_env, period)
    x_s = X_HOME[0]
    start = list(X_HOME)
    end = [x_s + c["d0"], X_HOME[1], X_HOME[2]]
    traj = MinimumJerk(start, end, 0.1, t0=0.05)
    surf = envs.PlanarSurface([x_s, 0.0, 0.0], [-1.0, 0.0, 0.0], k=k_env, b=c["b_env"])
    Kd = (K, 300.0, 300.0)
    Md = (M, 1.0, 1.0)
    from runtime import tuning
    Bo = tuning.critical_damping(Md, Kd)
    Bd = [B if i == 0 else Bo[4 * i] for i in range(3)]
    ctrl = make_controller(arm, space="cartesian", M=Md, K=Kd, B=Bd, trajectory=traj, period=period)
    q0 = ik_cartesian(arm, start, Q_GUESS)
    sim = Simulator(arm, ctrl, surf, q0=q0, dt=min(1e-4, period / 5))
    r = sim.run(duration)
    out = {"variant": variant, "k_env": k_env, "period": period, "B": B,
           "diverged": bool(r.diverged), "fault": int(r.fault)}
    if r.diverged or r.fault or len(r.t) < 10:
        out.update(stable=False, reason="diverged" if r.diverged else f"fault {r.fault}")
        return out
    t = r.t
    Fx = -r.F[:, 0]                               # contact force (push), N
    W = c["settle_window"]
    late = t > duration - W
    mid = (t > duration - 2 * W) & ~late
    F_ss = K * k_env / (K + k_env) * c["d0"]
    amp = float(np.ptp(Fx[late]))
    loss = float(np.mean(Fx[late] <= 0.0))
    ke = np.array([ARM_KE(arm, q, qd) for q, qd in zip(r.q[::10], r.qd[::10])])
    tt = t[::10]
    ke_late = float(ke[tt > duration - W].mean())
    ke_mid = float(ke[(tt > duration - 2 * W) & (tt <= duration - W)].mean())
    grow = ke_late > 2.0 * ke_mid and ke_late > 1e-5
    # sustained oscillation: repeated swings of the force (peaks of both signs with a
    # prominence above 2 % of the static force) or repeated loss of contact; isolated
    # stick-slip steps of Coulomb friction are neither
    from scipy.signal import find_peaks
    prom = 0.02 * F_ss + 0.05
    n_up = len(find_peaks(Fx[late], prominence=prom)[0])
    n_dn = len(find_peaks(-Fx[late], prominence=prom)[0])
    touch = Fx[late] > 0.0
    n_loss = int(np.sum(np.diff(touch.astype(int)) == -1))
    osc = min(n_up, n_dn) >= 4 or n_loss >= 2
    # contact must be held: a tool that bounced off and stays away is not a stable contact
    lost = float(np.mean(touch)) < 0.9 or not (0.7 * F_ss < float(Fx[late].mean()) < 1.3 * F_ss)
    out.update(stable=not (grow or osc or lost), F_ss=F_ss, F_mean_late=float(Fx[late].mean()),
               force_ptp_late=amp, contact_loss_fraction_late=loss, ke_late=ke_late,
               force_peaks_late=[n_up, n_dn], contact_losses_late=n_loss,
               ke_mid=ke_mid, reason=" ".join(w for w, f in (("energy growth", grow),
                                                              ("sustained oscillation", osc),
                                                              ("contact not held", lost)) if f))
    return out


def ARM_KE(arm, q, qd):
    return arm.energy(list(q), list(qd))[0]


def _passive_whole_system(k_env, period, variant):
    """runtime.tuning.passivity_check applied to the whole-system gains of eq. 19
    (K'' = K + K', B'' = B + B'), with the rule of thumb B'' > K'' T/2 (b unknown)."""
    from runtime import tuning
    M, B, K = _target_for(variant, k_env, period)
    return tuning.passivity_check(K + k_env, B + STAB["b_env"], period, None, warn=False).passive


def exp_stability(out, fast=False, workers=2):
    """Stability map: environment stiffness x control period, default vs retuned target."""
    _log("[5] stability map ...")
    ks = [1e2, 1e4, 1e5] if fast else list(np.logspace(2, 5, 7))
    Ts = [1.0e-3, 3.5e-3] if fast else [0.5e-3, 1.0e-3, 2.0e-3, 3.5e-3]
    duration = 0.6 if fast else 1.0
    jobs = [(v, float(k), T, duration) for v in VARIANTS for k in ks for T in Ts]
    cells = []
    t0 = time.time()
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as ex:
            for i, o in enumerate(ex.map(_stab_run, jobs)):
                cells.append(o)
                _log(f"    [{i + 1}/{len(jobs)}] {o['variant']:8s} k = {o['k_env']:8.0f} N/m, "
                     f"T = {1e3 * o['period']:.1f} ms: {'stable' if o['stable'] else 'UNSTABLE'} "
                     f"{o.get('reason', '')} ({time.time() - t0:.0f} s)")
    else:
        for i, j in enumerate(jobs):
            o = _stab_run(j)
            cells.append(o)
            _log(f"    [{i + 1}/{len(jobs)}] {o['variant']} k = {o['k_env']:.0f}, T = {1e3 * o['period']:.1f} ms: "
                 f"{'stable' if o['stable'] else 'UNSTABLE'} {o.get('reason', '')}")
    res = {"config": dict(STAB), "k_env": ks, "periods": Ts, "duration_s": duration, "cells": cells,
           "retuning": "runtime.tuning.retune_critical: keep M, K; B = 2 sqrt((M)(K + K')) - B' "
                       "(eq. 27*, whole system critically damped), with the true object (K', B')",
           "criterion": "unstable if the simulation diverged / the controller faulted; or "
                        "sustained oscillation: in the last 0.3 s the contact force has >= 4 "
                        "peaks and >= 4 troughs of prominence > 2 % of its static value + 0.05 N, "
                        "or loses contact >= 2 times; or energy growth: the kinetic energy in the "
                        "last 0.3 s is more than twice that of the 0.3 s before; or contact not "
                        "held: in contact < 90 % of the last 0.3 s or mean force outside 70-130 % "
                        "of K K'/(K + K') d0"}
    # strict Colgate-Schenkel with the arm's own physical damping along x
    arm = true_arm()
    q = ik_cartesian(arm, X_HOME, Q_GUESS)
    J = np.asarray(arm.jacobian_cartesian(q)).reshape(3, 3)
    f1, f2 = np.asarray(arm.friction([1.0] * 3)), np.asarray(arm.friction([2.0] * 3))
    Dv = np.diag(f2 - f1)                         # Dv qd + Cr sgn(qd): Dv = f(2) - f(1)
    Jinv = np.linalg.inv(J)
    b_phys = float((Jinv.T @ Dv @ Jinv)[0, 0])
    from runtime import tuning
    M0, B0, K0 = _target_for("default", 0.0)
    res["strict_colgate_schenkel"] = {
        "physical_damping_x_Ns_per_m": b_phys,
        "default_target_passive": {f"{1e3 * T:g} ms": tuning.passivity_check(K0, B0, T, b_phys, warn=False).passive
                                   for T in Ts},
        "note": "b > K T/2 + |B| with b the arm's viscous friction mapped to x: the target's own "
                "damping B exceeds b, so the strict bound fails at every period; the overlay uses "
                "the rule-of-thumb form on the whole-system gains instead"}
    # the paper's claim: retuning keeps stiff contact stable
    def count(v, kmin):
        sel = [c for c in cells if c["variant"] == v and c["k_env"] >= kmin]
        return sum(c["stable"] for c in sel), len(sel)
    res["summary"] = {v: {"stable_cells": count(v, 0)[0], "cells": count(v, 0)[1],
                          "stable_stiff_cells_k_ge_1e4": count(v, 1e4)[0],
                          "stiff_cells_k_ge_1e4": count(v, 1e4)[1]} for v in VARIANTS}
    sd, sr = res["summary"]["default"], res["summary"]["retuned"]
    res["claim_retuning_keeps_stiff_contact_stable"] = {
        "holds_everywhere": sr["stable_stiff_cells_k_ge_1e4"] == sr["stiff_cells_k_ge_1e4"],
        "retuned_at_least_as_stable_as_default": sr["stable_stiff_cells_k_ge_1e4"] >= sd["stable_stiff_cells_k_ge_1e4"]}
    ss = res["summary"]["sampled"]
    res["claim_period_aware_retuning_keeps_stiff_contact_stable"] = {
        "holds_everywhere": ss["stable_stiff_cells_k_ge_1e4"] == ss["stiff_cells_k_ge_1e4"],
        "at_least_as_stable_as_default": ss["stable_stiff_cells_k_ge_1e4"] >= sd["stable_stiff_cells_k_ge_1e4"]}
    # passivity agreement
    agree = [c["stable"] == _passive_whole_system(c["k_env"], c["period"], c["variant"]) for c in cells]
    res["passivity_rule_agrees_with_simulation_fraction"] = float(np.mean(agree))
    res["pass"] = {"map_complete": len(cells) == len(jobs),
                   "soft_contact_stable": all(c["stable"] for c in cells if c["k_env"] <= 1e2)}
    # ---- figure
    plt = _plt()
    fig, axs = plt.subplots(1, 3, figsize=(16, 5.0), sharey=True)
    kk = np.logspace(1.8, 5.2, 200)
    TT = np.linspace(0.3e-3, 3.8e-3, 120)
    for ax, v in zip(axs, VARIANTS):
        P = np.array([[_passive_whole_system(k, T, v) for k in kk] for T in TT], dtype=float)
        ax.contourf(kk, 1e3 * TT, P, levels=[-0.5, 0.5, 1.5], colors=["#f4d6d6", "#dcefdc"], alpha=0.6)
        cs = ax.contour(kk, 1e3 * TT, P, levels=[0.5], colors="k", linewidths=1.2)
        for c in cells:
            if c["variant"] != v:
                continue
            ax.plot(c["k_env"], 1e3 * c["period"], "o" if c["stable"] else "x",
                    color="tab:green" if c["stable"] else "tab:red", ms=9, mew=2.5)
        ax.set_xscale("log")
        ax.set_xlabel("environment stiffness K' [N/m]")
        M, B, K = _target_for(v, 1e4, 3.5e-3)
        ttl = {"default": "default target: M = %g kg, K = %g N/m, B = %.1f N s/m (eq. 13)" % (M, K, B),
               "retuned": "retuned (eq. 27*, retune_critical):\nB = 2 sqrt(M(K+K')) - B'",
               "sampled": "period-aware retune (retune_sampled):\nB = min(2 sqrt(M(K+K')) - B', 0.25 M/T)"}[v]
        ax.set_title(ttl, fontsize=9)
        ax.plot([], [], "o", color="tab:green", label="simulated: stable")
        ax.plot([], [], "x", color="tab:red", mew=2.5, label="simulated: unstable")
        ax.plot([], [], "k-", label="passivity bound B'' = K'' T/2 (whole system)")
        ax.fill_between([], [], color="#dcefdc", label="bound satisfied")
        ax.fill_between([], [], color="#f4d6d6", label="bound violated")
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=2, fontsize=8)
        ax.set_ylim(0.3, 3.8)
    axs[0].set_ylabel("control period T [ms]")
    fig.suptitle(f"Experiment 5: stability of stiff contact vs control period (press {1e3 * STAB['d0']:g} mm into a "
                 f"spring-damper surface, B' = {STAB['b_env']:g} N s/m)", fontsize=10)
    fig.tight_layout()
    res["figure"] = _save(fig, out, "fig_stability_map.png")
    _log(f"    summary: {res['summary']}")
    return res


# ============================================================================ driver
EXPERIMENTS = {
    "1": ("compliance", exp_compliance),
    "4": ("estimation", exp_estimation),
    "3": ("collision", exp_collision),
    "2": ("surface_following", exp_surface),
    "5": ("stability_map", exp_stability),
}
ORDER = ("1", "4", "3", "2", "5")


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items() if not str(k).startswith("_")}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    return x


def run_all(out, fast=False, only=None, mismatch_pct=0.0, workers=2):
    """Run the experiments (all, or the ids in `only`); write results.json; return it."""
    os.makedirs(out, exist_ok=True)
    warnings.simplefilter("ignore", category=UserWarning)     # passivity warnings etc.
    ids = [i for i in ORDER if only is None or i in only]
    results = {"fast": fast, "mismatch_pct": mismatch_pct, "period_s": PERIOD, "arm": ARM_NAME,
               "experiments": {}}
    t_all = time.time()
    for i in ids:
        name, fn = EXPERIMENTS[i]
        t0 = time.time()
        kw = {"fast": fast}
        if i in ("1", "2", "3"):
            kw["mismatch_pct"] = mismatch_pct
        if i == "5":
            kw["workers"] = workers
        r = fn(out, **kw)
        r["wall_time_s"] = time.time() - t0
        results["experiments"][f"{i}_{name}"] = r
        _log(f"    -> {name}: {time.time() - t0:.1f} s, pass: "
             + ", ".join(f"{k}={v}" for k, v in r.get("pass", {}).items()))
    if not fast and only is None and not mismatch_pct:
        _log("[1m] compliance again with the controller's model off by +10 % (robustness) ...")
        sub = os.path.join(out, "mismatch10")
        os.makedirs(sub, exist_ok=True)
        results["experiments"]["1m_compliance_mismatch_10pct"] = exp_compliance(
            sub, fast=False, mismatch_pct=10.0)
    results["wall_time_s"] = time.time() - t_all
    results["all_pass"] = all(all(v for v in r.get("pass", {}).values())
                              for k, r in results["experiments"].items() if not k.startswith("1m"))
    path = os.path.join(out, "results.json")
    with open(path, "w") as f:
        json.dump(_jsonable(results), f, indent=1)
    _log(f"wrote {path} ({results['wall_time_s']:.0f} s); all pass criteria met: {results['all_pass']}")
    return results


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m sim.experiments", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, help="output directory (figures + results.json)")
    ap.add_argument("--fast", action="store_true", help="short horizons, coarse sweeps (tests)")
    ap.add_argument("--only", default=None, help="comma-separated experiment ids, e.g. 1,4")
    ap.add_argument("--mismatch", type=float, default=0.0, metavar="PCT",
                    help="controller model parameters off by PCT %% (experiments 1-3)")
    ap.add_argument("--workers", type=int, default=2, help="processes for the stability map")
    a = ap.parse_args(argv)
    only = None if a.only is None else set(s.strip() for s in a.only.split(","))
    if only is not None and not only <= set(EXPERIMENTS):
        ap.error(f"--only takes ids from {sorted(EXPERIMENTS)}")
    res = run_all(a.out, fast=a.fast, only=only, mismatch_pct=a.mismatch, workers=a.workers)
    return 0 if res["all_pass"] else 1


if __name__ == "__main__":
    sys.exit(main())
