"""Experiment 4 (paper Fig. A-1): pulse-interval (eq. A-2) vs differencing (eq. A-1)
estimation of angle, velocity and acceleration on a sinusoidally rotating joint."""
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
from .encoder import EncoderModel
from .simulator import (Simulator, cart_to_cyl, force_cart_to_cyl, ik_cartesian,  # noqa: F401
                        task_space_inertia)

def _estimate_sine(method, cpr, period, A, f, duration, theta_c=0.3, sub=35, seed=0,
                   jitter_s=0.0, velocity_cutoff=40.0, accel_cutoff=20.0, return_raw=False):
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
    raw = []
    for k in range(n):
        t = k * period
        r = enc.read(t)[0]
        code = est.update(r.sample_tick, [r.count],
                          [r.last_edge_tick if r.last_edge_tick is not None else -1],
                          [r.prev_edge_tick if r.prev_edge_tick is not None else -1])
        if code:
            raise RuntimeError(f"estimator fault {code} at t = {t}")
        T.append(t)
        tru.append((th(t), A * w * math.sin(w * t), A * w * w * math.cos(w * t)))
        out.append((est.q[0], est.qd[0], est.qdd[0]))
        raw.append(est.v_raw[0])
        for j in range(sub):
            ta, tb = t + j * h, t + (j + 1) * h
            enc.advance(ta, [th(ta)], tb, [th(tb)])
    if return_raw:
        return np.asarray(T), np.asarray(tru), np.asarray(out), np.asarray(raw)
    return np.asarray(T), np.asarray(tru), np.asarray(out)


def _fine_lag(t, est, omega, max_lag=0.03, step=1e-5):
    """The delay tau (s, resolution `step`) minimising the RMS of est(t) - omega(t - tau),
    omega the analytic velocity; and that RMS."""
    best = (0.0, math.inf)
    for tau in np.arange(0.0, max_lag, step):
        e = rms(est - omega(t - tau))
        if e < best[1]:
            best = (float(tau), e)
    return best


def single_interval_comparison(fast=False, cprs=(8192,), A=0.5, f=0.5):
    """Issue 11 item 2: eq. A-2 literally (the latest pulse interval, "single_interval")
    against the sample average ("pulse_interval"): lag of the raw and of the filtered
    velocity estimate, fitted against the analytic velocity at 10 us resolution."""
    duration, skip = (2.5 if fast else 6.0), 0.5
    w = 2.0 * math.pi * f
    omega = lambda t: A * w * np.sin(w * t)      # noqa: E731
    out = {}
    for cpr in cprs:
        for method in ("pulse_interval", "single_interval"):
            t, tru, est, raw = _estimate_sine(method, cpr, PERIOD, A, f, duration, return_raw=True)
            m = t >= skip
            lr, er = _fine_lag(t[m], raw[m], omega)
            lf, ef = _fine_lag(t[m], est[m, 1], omega)
            out[f"{method}_{cpr}cpr"] = {"raw_velocity_lag_s": lr, "raw_velocity_rms_after_lag": er,
                                         "velocity_lag_s": lf, "velocity_rms_after_lag": ef}
        a, b = out[f"pulse_interval_{cpr}cpr"], out[f"single_interval_{cpr}cpr"]
        out[f"lag_difference_{cpr}cpr"] = {
            "raw_s": a["raw_velocity_lag_s"] - b["raw_velocity_lag_s"],
            "filtered_s": a["velocity_lag_s"] - b["velocity_lag_s"]}
    return out



def exp_estimation(out, fast=False):
    """Fig. A-1: angle, velocity and acceleration of a sinusoidally rotating joint, estimated
    by the pulse-interval method (eq. A-2) and by differencing (eq. A-1), same filters."""
    log("[4] estimation (Fig. A-1) ...")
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
            lag_v, rms_v_lag = best_lag(t[m], tru[m, 1], est[m, 1], PERIOD)
            lag_a, rms_a_lag = best_lag(t[m], tru[m, 2], est[m, 2], PERIOD)
            # the estimator noise alone: RMS of the first difference of the error
            res["cases"][f"{method}_{cpr}cpr"] = {
                "method": method, "counts_per_rev": cpr,
                "rms_angle_rad": rms(e[m, 0]), "rms_velocity_rad_s": rms(e[m, 1]),
                "rms_accel_rad_s2": rms(e[m, 2]),
                "velocity_lag_s": lag_v, "rms_velocity_after_lag_rad_s": rms_v_lag,
                "accel_lag_s": lag_a, "rms_accel_after_lag_rad_s2": rms_a_lag,
                "peak_velocity_rad_s": A * 2 * math.pi * f,
                "peak_accel_rad_s2": A * (2 * math.pi * f) ** 2}
            series[(cpr, method)] = (t, tru, est)
            c = res["cases"][f"{method}_{cpr}cpr"]
            log(f"    {method:14s} {cpr:6d} cpr: RMS angle {c['rms_angle_rad']:.2e} rad, "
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
            "rms_velocity_after_lag_rad_s": best_lag(t[m], tru[m, 1], est[m, 1], PERIOD)[1],
            "rms_accel_after_lag_rad_s2": best_lag(t[m], tru[m, 2], est[m, 2], PERIOD)[1]}
    # eq. A-2 literally (latest pulse interval) vs the sample average: the lag difference
    res["single_interval_vs_average"] = single_interval_comparison(fast, cprs=tuple(cprs))
    for cpr in cprs:
        d = res["single_interval_vs_average"][f"lag_difference_{cpr}cpr"]
        log(f"    single_interval vs pulse_interval, {cpr} cpr: lag shorter by "
            f"{1e3 * d['raw_s']:.2f} ms raw, {1e3 * d['filtered_s']:.2f} ms filtered")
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
    plt = plots.pyplot()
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
    res["figure"] = plots.save(fig, out, "figA1_estimation.png", dpi=80)
    res["figure_counts_per_rev"] = cpr
    return res


EXPERIMENT = Experiment("4", "estimation", exp_estimation, options=())

if __name__ == "__main__":
    main_one(EXPERIMENT, __doc__)
