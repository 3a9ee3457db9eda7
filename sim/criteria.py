"""Measures and pass criteria shared by the experiments (numpy)."""
from __future__ import annotations

import numpy as np


def rms(a):
    """Root mean square of an array (nan when empty)."""
    a = np.asarray(a, dtype=float)
    return float(np.sqrt(np.mean(a * a))) if a.size else float("nan")


def runs_of_true(mask):
    """(start, stop) index pairs of runs of True in a boolean array."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(int))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def best_lag(t, truth, est, period, max_lag=0.05):
    """Delay (s) that best aligns the estimate with the truth, and the RMS error after it."""
    best = (0.0, rms(est - truth))
    for k in range(1, int(max_lag / period)):
        e = rms(est[k:] - truth[:-k])
        if e < best[1]:
            best = (k * period, e)
    return best


def classify_contact(t, Fx, ke, t_ke, F_ss, duration, window):
    """Whether a pressed contact settled (the stability map's criterion). Returns a dict with
    ``stable`` and the measures behind it.

    t, Fx: fine time (s) and the contact force pushing into the surface (N); ke, t_ke: the
    arm's kinetic energy (J) at times t_ke; F_ss: the static force K K'/(K + K') d0, N;
    window: s. Unstable if any of: energy growth (mean kinetic energy in the last window more
    than twice that of the window before, and above 1e-5 J); sustained oscillation (in the
    last window >= 4 force peaks and >= 4 troughs of prominence > 2 % of F_ss + 0.05 N, or
    >= 2 losses of contact; isolated stick-slip steps of Coulomb friction are neither);
    contact not held (in contact < 90 % of the last window, or mean force outside
    70-130 % of F_ss)."""
    from scipy.signal import find_peaks
    late = t > duration - window
    ke_late = float(ke[t_ke > duration - window].mean())
    ke_mid = float(ke[(t_ke > duration - 2 * window) & (t_ke <= duration - window)].mean())
    grow = ke_late > 2.0 * ke_mid and ke_late > 1e-5
    prom = 0.02 * F_ss + 0.05
    n_up = len(find_peaks(Fx[late], prominence=prom)[0])
    n_dn = len(find_peaks(-Fx[late], prominence=prom)[0])
    touch = Fx[late] > 0.0
    n_loss = int(np.sum(np.diff(touch.astype(int)) == -1))
    osc = min(n_up, n_dn) >= 4 or n_loss >= 2
    mean = float(Fx[late].mean())
    lost = float(np.mean(touch)) < 0.9 or not (0.7 * F_ss < mean < 1.3 * F_ss)
    return {"stable": not (grow or osc or lost), "F_ss": float(F_ss), "F_mean_late": mean,
            "force_ptp_late": float(np.ptp(Fx[late])),
            "contact_loss_fraction_late": float(np.mean(~touch)),
            "ke_late": ke_late, "ke_mid": ke_mid, "force_peaks_late": [n_up, n_dn],
            "contact_losses_late": n_loss,
            "reason": " ".join(w for w, f in (("energy growth", grow), ("sustained oscillation", osc),
                                              ("contact not held", lost)) if f)}
