"""Swing-log signal tools: Savitzky-Golay smoothing, the white-noise level a log shows, the
residual a perfect model would leave, and the removal of isolated encoder glitches.

An outlier is an isolated sample far (OUTLIER_THRESHOLD robust sigmas) off the cubic through
its four neighbours; at most MAX_OUTLIER_FRACTION of a log's samples are removed as such.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.signal import savgol_filter as _scipy_savgol

def savgol_filter(x, window, order, deriv=0, delta=1.0):
    """Savitzky-Golay smoothing/derivative (scipy.signal.savgol_filter, mode "interp":
    polynomial fits at the edges), with the window made odd and clamped to the data."""
    x = np.asarray(x, float)
    w = int(window) | 1
    if w > len(x):
        w = len(x) if len(x) % 2 else len(x) - 1
    return _scipy_savgol(x, w, order, deriv=deriv, delta=delta, mode="interp")



OUTLIER_THRESHOLD = 10.0      # |sample - cubic through its neighbours| / robust scale
MAX_OUTLIER_FRACTION = 0.01   # more outliers than this: not glitches, nothing is removed
_NEIGHBOUR_GAIN = math.sqrt(1 + (1 + 16 + 16 + 1) / 36)   # noise gain of that difference



def _neighbour_residual(x):
    """x_i minus the cubic through x_{i-2}, x_{i-1}, x_{i+1}, x_{i+2} (uniform sampling);
    the two samples at each end against the cubic extrapolated from the next four."""
    e = np.zeros(len(x))
    if len(x) < 9:
        return e
    e[2:-2] = x[2:-2] - (-x[:-4] + 4 * x[1:-3] + 4 * x[3:-1] - x[4:]) / 6
    for i, (a, b, c, d) in ((0, (1, 2, 3, 4)), (1, (2, 3, 4, 5)), (-1, (-2, -3, -4, -5)),
                            (-2, (-3, -4, -5, -6))):
        e[i] = (x[i] - (4 * x[a] - 6 * x[b] + 4 * x[c] - x[d])) / 6   # gain ~ that of the rest
    return e


def noise_level(q) -> float:
    """White-noise std (rad) seen in q: robust scale of the neighbour residual."""
    e = _neighbour_residual(np.asarray(q, float))[2:-2]
    if e.size == 0:
        return 0.0
    return float(1.4826 * np.median(np.abs(e - np.median(e))) / _NEIGHBOUR_GAIN)


def expected_rms(q, lsb) -> float:
    """The residual RMS (rad) a perfect model would leave on q: the quantisation floor
    LSB/sqrt(12) of an encoder, or the white noise of the log if that is larger."""
    return max(lsb / math.sqrt(12) if lsb else 0.0, noise_level(q),
               1e-7 * float(np.ptp(q)) if len(q) else 0.0, 1e-12)


def find_outliers(t, q, lsb):
    """Indices of isolated glitch samples (a sample far off the cubic through its four
    neighbours, the largest such within +-2 samples), found iteratively. Returns
    (indices, deviations in rad); empty when there are more than MAX_OUTLIER_FRACTION of
    them (then they are not glitches: the fit and its RMS check see them)."""
    x = np.asarray(q, float).copy()
    n = len(x)
    found = {}
    if n < 9:
        return np.zeros(0, int), np.zeros(0)
    scale0 = max((lsb / math.sqrt(12)) * _NEIGHBOUR_GAIN if lsb else 0.0,
                 1e-6 * float(np.ptp(x)), 1e-12)
    for _ in range(8):
        e = _neighbour_residual(x)
        core = e[2:-2]
        sig = 1.4826 * float(np.median(np.abs(core - np.median(core))))
        thr = OUTLIER_THRESHOLD * max(sig, scale0)
        a = np.abs(e)
        big = np.where(a > thr)[0]
        new = [i for i in big if a[i] >= a[max(0, i - 2):i + 3].max()]
        if not new:
            break
        for i in new:
            found.setdefault(int(i), float(e[i]))
            x[i] -= e[i] * (6.0 if i in (0, 1, n - 1, n - 2) else 1.0)
        if len(found) > MAX_OUTLIER_FRACTION * n:
            return np.zeros(0, int), np.zeros(0)
    idx = np.array(sorted(found), int)
    return idx, np.array([found[i] for i in idx])
