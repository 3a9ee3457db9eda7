"""Experiment 6: the rendered (closed-loop apparent) impedance Z(jw) of eq. 2 along x.

The arm holds X_HOME under a target (M, B, K); a multisine external force along x (one tone
per measured frequency, 0.1-50 Hz, each an integer number of cycles in the window, Schroeder
phases, amplitude |Z_target| x 0.5 mm within 1.5-6 N, well above the arm's Coulomb band
of about 0.3 N along x) acts on the tool. After a settling time the
displacement x(t) and the force are Fourier-analysed at each tone: Z(jw) = F(jw) / X(jw), to
compare with the target M (jw)^2 + B jw + K, i.e. K - M w^2 + j B w.

A least-squares fit of Re Z = K_r - M_r w^2 and Im Z = B_r w over a band gives the rendered
inertia, damping and stiffness. The band 3-20 Hz holds most of the content of the collision
experiment's 70 ms impact (sim.exp_collision), so M_r there is the inertia the pendulum felt.

Settings compared (SETTINGS): the collision experiment's controller (3.5 ms, 80/60 Hz filters,
no compute delay), the same with the one-sample actuation delay, filters at the Nyquist
fractions with the one-sample delay at 3.5, 1 and 0.5 ms, and acceleration feedback off (the
arm's own inertia).
"""
from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from . import environments as envs
from . import plots
from .registry import Experiment
from .runner import main_one
from .scenario import PERIOD, Q_GUESS, X_HOME, log, make_controller, nyquist_cutoffs, true_arm
from .simulator import Simulator, ik_cartesian, task_space_inertia

TARGET = dict(M=0.3, K=200.0)          # the collision experiment's target along x
D_TONE = 5e-4                          # m: displacement per tone at the target impedance ...
F_TONE = (1.5, 6.0)                    # N: ... within these bounds (above the Coulomb band)
BAND_COLLISION = (3.0, 20.0)           # Hz
SETTINGS = {
    "collision_3.5ms": dict(period=PERIOD, velocity_cutoff=80.0, accel_cutoff=60.0,
                            compute_delay=0.0, accel_feedback=True,
                            label="3.5 ms, 80/60 Hz filters, no compute delay (collision exp.)"),
    "collision_3.5ms_one_sample": dict(period=PERIOD, velocity_cutoff=80.0, accel_cutoff=60.0,
                                       compute_delay="one_sample", accel_feedback=True,
                                       label="3.5 ms, 80/60 Hz, one-sample delay"),
    "nyquist_3.5ms": dict(period=PERIOD, velocity_cutoff=None, accel_cutoff=None,
                          compute_delay="one_sample", accel_feedback=True,
                          label="3.5 ms, 0.5/0.25 Nyquist (71/36 Hz), one-sample delay"),
    "nyquist_1ms": dict(period=1e-3, velocity_cutoff=None, accel_cutoff=None,
                        compute_delay="one_sample", accel_feedback=True,
                        label="1 ms, 0.5/0.25 Nyquist (250/125 Hz), one-sample delay"),
    "nyquist_0.5ms": dict(period=5e-4, velocity_cutoff=None, accel_cutoff=None,
                          compute_delay="one_sample", accel_feedback=True,
                          label="0.5 ms, 0.5/0.25 Nyquist (500/250 Hz), one-sample delay"),
    "feedback_off_3.5ms": dict(period=PERIOD, velocity_cutoff=80.0, accel_cutoff=60.0,
                               compute_delay=0.0, accel_feedback=False,
                               label="3.5 ms, acceleration feedback off (arm's own inertia)"),
}


def tones(window, f_lo=0.1, f_hi=50.0, n=24):
    """Log-spaced tone frequencies (Hz), each a multiple of 1/window, unique."""
    f = np.unique(np.maximum(1, np.round(np.logspace(np.log10(f_lo), np.log10(f_hi), n) * window)))
    return f / window


def target_Z(w, M, B, K):
    """Eq. 2's target impedance at s = jw: K - M w^2 + j B w."""
    return K - M * w * w + 1j * B * w


def fit_mbk(f, Z, band):
    """(M_r, B_r, K_r) from Re Z = K - M w^2 and Im Z = B w over the band (Hz)."""
    sel = (f >= band[0]) & (f <= band[1])
    w = 2 * np.pi * f[sel]
    A = np.column_stack([np.ones(sel.sum()), -w * w])
    K, M = np.linalg.lstsq(A, Z[sel].real, rcond=None)[0]
    B = float(np.linalg.lstsq(w[:, None], Z[sel].imag, rcond=None)[0][0])
    return float(M), B, float(K)


def _measure(args):
    """One setting: args (name, fast) of SETTINGS, or (name, fast, setting dict) with the
    keys of a SETTINGS entry (sim.exp_claims measures other periods)."""
    name, fast = args[:2]
    st = dict(args[2]) if len(args) > 2 else dict(SETTINGS[name])
    from runtime import tuning
    arm = true_arm()
    M, K = TARGET["M"], TARGET["K"]
    B = tuning.critical_damping(M, K)[0]
    window = 2.0 if fast else 10.0
    settle = 0.6 if fast else 1.0
    f = tones(window, f_lo=0.5 if fast else 0.1, n=10 if fast else 24)
    w = 2 * np.pi * f
    amp = np.clip(D_TONE * np.abs(target_Z(w, M, B, K)), *F_TONE)
    N = len(f)
    ph = -np.pi * np.arange(N) * (np.arange(N) - 1) / N          # Schroeder phases

    def force(t):
        if t < 0.2:
            return 0.0
        x = t - settle
        return float(np.dot(amp, np.sin(w * x + ph))) * min(1.0, (t - 0.2) / 0.3)

    env = envs.ForceSignal(force, (1.0, 0.0, 0.0))
    T = st["period"]
    fv, fa = nyquist_cutoffs(T)
    ctrl = make_controller(arm, space="cartesian", M=(M, 1.0, 1.0), K=(K, 300.0, 300.0),
                           X_hold=list(X_HOME), period=T,
                           velocity_cutoff=st["velocity_cutoff"] or fv, accel_cutoff=st["accel_cutoff"] or fa,
                           accel_feedback=st["accel_feedback"])
    q0 = ik_cartesian(arm, X_HOME, Q_GUESS)
    sim = Simulator(arm, ctrl, env, q0=q0, dt=min(1e-4, T / 5), compute_delay=st["compute_delay"])
    r = sim.run(settle + window)
    out = {"setting": name, "label": st["label"], "period": T, "diverged": bool(r.diverged),
           "fault": int(r.fault), "compute_delay_s": sim.compute_delay,
           "velocity_cutoff_Hz": st["velocity_cutoff"] or fv, "accel_cutoff_Hz": st["accel_cutoff"] or fa,
           "accel_feedback": st["accel_feedback"]}
    if r.diverged or r.fault:
        return out
    sel = r.t >= settle - 1e-12
    t = r.t[sel][:-1]                        # the window [settle, settle + window)
    x = r.x[sel][:-1, 0] - X_HOME[0]
    F = r.F[sel][:-1, 0]
    tt = t - settle
    E = np.exp(-1j * np.outer(w, tt))        # one DFT bin per tone (integer cycles)
    Xw = E @ (x - x.mean())
    Fw = E @ F
    Z = Fw / Xw
    out.update(f_Hz=f.tolist(), Z_re=Z.real.tolist(), Z_im=Z.imag.tolist(),
               M_B_K_target=[M, B, K])
    band = BAND_COLLISION
    Mr, Br, Kr = fit_mbk(f, Z, band)
    Ml, Bl, Kl = fit_mbk(f, Z, (f[0], 2.0))
    out.update(rendered_band_Hz=list(band), M_rendered=Mr, B_rendered=Br, K_rendered=Kr,
               low_band_Hz=[float(f[0]), 2.0], K_rendered_low=Kl, B_rendered_low=Bl,
               max_displacement_m=float(np.abs(x).max()))
    return out


measure = _measure         # the public name (sim.exp_claims)


def exp_impedance(out, fast=False, workers=2):
    """Rendered impedance Z(jw) along x for the SETTINGS; figure and fitted M, B, K."""
    log("[6] rendered impedance Z(jw) ...")
    arm = true_arm()
    q0 = ik_cartesian(arm, X_HOME, Q_GUESS)
    m_arm = float(1.0 / np.linalg.inv(task_space_inertia(arm, q0))[0, 0])
    names = list(SETTINGS) if not fast else ["collision_3.5ms", "feedback_off_3.5ms"]
    jobs = [(n, fast) for n in names]
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as ex:
            runs = list(ex.map(_measure, jobs))
    else:
        runs = [_measure(j) for j in jobs]
    res = {"target": dict(TARGET), "arm_mass_x_kg": m_arm, "tone_displacement_m": D_TONE,
           "band_collision_Hz": list(BAND_COLLISION), "settings": {r["setting"]: r for r in runs},
           "method": "multisine external force along x, one DFT bin per tone over an integer "
                     "number of cycles after 1 s of settling; Z = F/X; M_r, B_r, K_r by least "
                     "squares of Re Z = K - M w^2, Im Z = B w over the band"}
    for r in runs:
        if "M_rendered" in r:
            log(f"    {r['setting']:26s} M_r {r['M_rendered']:.3f} kg (target {TARGET['M']}, arm {m_arm:.2f}), "
                f"B_r {r['B_rendered']:.1f}, K_r {r['K_rendered']:.0f} over {BAND_COLLISION} Hz; "
                f"K at low f {r['K_rendered_low']:.0f}")
        else:
            log(f"    {r['setting']}: diverged/fault")
    ok = [r for r in runs if "M_rendered" in r]
    res["pass"] = {"all_runs_stable": len(ok) == len(runs),
                   "low_frequency_stiffness_within_10pct": all(abs(r["K_rendered_low"] / TARGET["K"] - 1) < 0.1
                                                               for r in ok)}
    res["figure"] = _figure(out, res, runs, m_arm)
    return res


F_MIN_INERTIA = 0.5      # Hz: the lowest frequency panel (c) shows


def _figure(out, res, runs, m_arm):
    plt = plots.pyplot()
    fig, axs = plt.subplots(1, 3, figsize=(16, 5.6))
    M, K = TARGET["M"], TARGET["K"]
    ff = np.logspace(-1, np.log10(50), 300)
    ww = 2 * np.pi * ff
    r0 = next((r for r in runs if "M_B_K_target" in r), None)
    B = r0["M_B_K_target"][1] if r0 else 2 * math.sqrt(M * K)
    Zt = target_Z(ww, M, B, K)
    Za = target_Z(ww, m_arm, B, K)
    axs[0].loglog(ff, np.abs(Zt), "k-", lw=2, label=f"target M s^2 + B s + K (M = {M} kg)")
    axs[0].loglog(ff, np.abs(Za), "k:", lw=1.2, label=f"same with the arm's mass {m_arm:.2f} kg")
    axs[1].semilogx(ff, np.degrees(np.unwrap(np.angle(Zt))), "k-", lw=2)
    axs[1].semilogx(ff, np.degrees(np.unwrap(np.angle(Za))), "k:", lw=1.2)
    top = 2.0
    for r in runs:
        if "Z_re" not in r:
            continue
        f = np.asarray(r["f_Hz"])
        Z = np.asarray(r["Z_re"]) + 1j * np.asarray(r["Z_im"])
        lab = f"{r['label']}: M_r = {r['M_rendered']:.2f} kg"
        axs[0].loglog(f, np.abs(Z), "o-", ms=3.5, lw=0.9, label=lab)
        axs[1].semilogx(f, np.degrees(np.unwrap(np.angle(Z))), "o-", ms=3.5, lw=0.9)
        w = 2 * np.pi * f
        keep = f >= F_MIN_INERTIA                  # below: (K - Re Z) / w^2 divides noise by w^2
        m_r = (K - Z.real[keep]) / (w[keep] ** 2)
        axs[2].semilogx(f[keep], m_r, "o-", ms=3.5, lw=0.9)
        top = max(top, 1.1 * float(np.max(m_r)))
    for a in axs:
        a.axvspan(*BAND_COLLISION, color="tab:orange", alpha=0.08)
    axs[2].axhline(M, color="k", lw=2, label="target M")
    axs[2].axhline(m_arm, color="k", ls=":", label="arm's own apparent mass")
    axs[2].set_ylim(-0.5, top)
    axs[0].set_ylabel("|Z| = |F / X| [N/m]")
    axs[1].set_ylabel("phase of Z [deg]")
    axs[2].set_ylabel("apparent inertia (K - Re Z) / w^2 [kg]")
    for a in axs:
        a.set_xlabel("frequency [Hz]")
    h0, l0 = axs[0].get_legend_handles_labels()
    h2, l2 = axs[2].get_legend_handles_labels()
    fig.legend(h0 + h2, l0 + l2, loc="lower center", ncol=3, fontsize=7.5, frameon=False)
    axs[0].set_title("(a) magnitude (shaded: the collision's impact band)")
    axs[1].set_title("(b) phase (unwrapped)")
    axs[2].set_title(f"(c) inertia the tool renders per frequency (f >= {F_MIN_INERTIA:g} Hz)")
    fig.suptitle(f"Experiment 6: rendered impedance along x, target M = {M} kg, K = {K:g} N/m, "
                 f"critical damping; multisine force, {1e3 * D_TONE:g} mm per tone within {F_TONE[0]:g}-{F_TONE[1]:g} N", fontsize=10)
    fig.tight_layout(rect=(0, 0.16, 1, 1))
    return plots.save(fig, out, "fig_impedance.png", dpi=90)


EXPERIMENT = Experiment("6", "rendered_impedance", exp_impedance, options=("workers",))

if __name__ == "__main__":
    main_one(EXPERIMENT, __doc__)
