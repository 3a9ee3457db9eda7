"""Segmenting a swing log: the rest band, the release, the final rest (or creep), the
half-cycle extrema, and the closed-form decrement seed from them (identification.fit
uses these before its output-error fit).
"""
from __future__ import annotations

import math

import numpy as np

from .swing_signal import savgol_filter



def noise_band(q, lsb):
    """Rest-detection band (rad): a few counts, or a few noise sigmas for rad logs."""
    n = min(len(q), 200)
    head = q[:max(n, 10)]
    hf = np.diff(head, 2)
    sig = 1.4826 * np.median(np.abs(hf - np.median(hf))) / math.sqrt(6) if hf.size else 0.0
    band = 6 * sig
    if lsb:
        band = max(band, 3 * lsb)
    return max(band, 1e-9, 1e-4 * np.ptp(q))


def detect_release(t, q, band):
    q_h = np.median(q[:max(5, min(20, len(q) // 50))])
    idx = np.where(np.abs(q - q_h) > band)[0]
    return int(idx[0]) if idx.size else None


def detect_stop(t, q, band, min_rest=0.2):
    """Index of the first sample of the final rest, or None if the log ends moving.

    The rest is the final stretch within `band` of the last angle, or, when the joint
    creeps instead of sticking (soft friction: it keeps drifting slowly toward its
    equilibrium), the final stretch without a reversal in which the smoothed speed stays
    below CREEP_FRACTION of the peak speed, whichever starts first. A stretch shorter than
    `min_rest` is not a rest (the speed is small at every turning point too)."""
    q_f = np.median(q[-max(5, min(50, len(q) // 50)):])
    moving = np.where(np.abs(q - q_f) > band)[0]
    if not moving.size:
        return 0
    i = int(moving[-1]) + 1
    if i >= len(q) or t[-1] - t[i] < min_rest:
        i = None
    j = _creep_start(t, q, band, min_rest)
    if j is not None and (i is None or j < i):
        return j
    return i


CREEP_FRACTION = 0.01


def _creep_start(t, q, band, min_rest):
    """Start of a final slow, reversal-free creep (see detect_stop), or None."""
    if len(q) < 50:
        return None
    dt = float(np.median(np.diff(t)))
    w = max(5, int(0.05 / dt) | 1)
    if w >= len(q):
        return None
    v = savgol_filter(q, w, 2, deriv=1, delta=dt)
    vmax = float(np.max(np.abs(v)))
    if vmax <= 0:
        return None
    slow = np.abs(v) < max(CREEP_FRACTION * vmax, 2 * band / max(t[-1] - t[0], dt))
    if not slow[-1]:
        return None
    fast = np.where(~slow)[0]
    k = int(fast[-1]) + 1 if fast.size else 0
    # no reversal in the stretch (a real swing reverses; creep goes one way), beyond noise
    seg = q[k:]
    if seg.size < 2 or t[-1] - t[k] < min_rest:
        return None
    dq = seg - seg[0]
    if np.max(dq) > 2 * band and np.min(dq) < -2 * band:
        return None
    return k


def half_cycle_extrema(t, q, band, smooth_n):
    """Extrema between hysteretic crossings of the mid level: (times, values), center."""
    if smooth_n >= 5 and len(q) > smooth_n:
        w = smooth_n | 1
        qs = savgol_filter(q, w, 2)
    else:
        qs = q
    center = 0.5 * (np.max(qs[-max(len(qs) // 5, 3):]) + np.min(qs[-max(len(qs) // 5, 3):]))
    center = np.median(qs) if not np.isfinite(center) else center
    hyst = max(2 * band, 0.02 * np.ptp(qs[-max(len(qs) // 3, 3):]))
    side = 0
    cross = []
    for i, x in enumerate(qs - center):
        if x > hyst and side <= 0:
            if side < 0:
                cross.append(i)
            side = 1
        elif x < -hyst and side >= 0:
            if side > 0:
                cross.append(i)
            side = -1
    ext_t, ext_q = [], []
    bounds = [0] + cross + [len(q) - 1]
    for s, e in zip(bounds[:-1], bounds[1:]):
        seg = qs[s:e + 1] - center
        if seg.size < 3:
            continue
        j = int(np.argmax(np.abs(seg)))
        if j == 0 or j == seg.size - 1:
            continue               # partial half-cycle at the start or the end
        k = s + j
        # refine on the raw samples with a parabola
        m = max(2, smooth_n)
        lo, hi = max(0, k - m), min(len(q), k + m + 1)
        tt, qq = t[lo:hi] - t[k], q[lo:hi]
        try:
            c2, c1, c0 = np.polyfit(tt, qq, 2)
            if c2 != 0 and abs(-c1 / (2 * c2)) < (tt[-1] - tt[0]):
                tp = -c1 / (2 * c2)
                ext_t.append(t[k] + tp)
                ext_q.append(c0 + c1 * tp + c2 * tp * tp)
                continue
        except (np.linalg.LinAlgError, ValueError):
            pass
        ext_t.append(t[k])
        ext_q.append(q[k])
    return np.array(ext_t), np.array(ext_q), center, len(cross)


def decrement_seed(ext_t, ext_q, gravity=True, period_from=0, center=None):
    """Closed-form estimate from successive half-cycle extrema.

    Regress p_{k+1} = -r p_k + beta + gamma (-1)^k: r = viscous amplitude ratio per
    half-cycle, theta_c = |gamma|/(1+r) (Coulomb band), qe = beta/(1+r).
    """
    p = ext_q
    n = len(p) - 1
    if n >= 3:
        sgn = (-1.0) ** np.arange(n)
        A = np.column_stack([-p[:-1], np.ones(n), sgn])
        coef, *_ = np.linalg.lstsq(A, p[1:], rcond=None)
        r, beta, gamma = coef
        r = float(min(max(r, 1e-3), 0.999999))
        qe = beta / (1 + r)
        theta_c = abs(gamma) / (1 + r)
    else:
        # 2-3 extrema (heavily damped): too few for the three-term regression; take the
        # equilibrium from the crossings' mid level and put all the decay in viscous
        # friction (the output-error fit then splits it)
        qe = float(center if center is not None else np.mean(p))
        amp = np.abs(p - qe)
        r = float(min(max((amp[-1] / amp[0]) ** (1.0 / n), 1e-3), 0.999999))
        theta_c = 0.0
    amp = np.abs(p - qe)
    halfp = np.diff(ext_t)[period_from:]
    amid = (0.5 * (amp[:-1] + amp[1:]))[period_from:]
    corr = 1 + amid**2 / 16 + 11 * amid**4 / 3072 if gravity else np.ones_like(amid)
    wd = math.pi / float(np.mean(halfp / corr))
    delta = -math.log(r)
    zeta = delta / math.sqrt(math.pi**2 + delta**2)
    wn = wd / math.sqrt(1 - zeta**2)
    return {"stiffness": wn * wn, "d": 2 * zeta * wn, "c": theta_c * wn * wn, "qe": float(qe),
            "r": r, "theta_c": float(theta_c), "wn": wn}


def local_state(t, q, i, width):
    lo, hi = i, min(len(q), i + max(width, 4))
    tt = t[lo:hi] - t[i]
    c2, c1, c0 = np.polyfit(tt, q[lo:hi], 2)
    return float(c0), float(c1)
