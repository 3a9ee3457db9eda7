"""Fitting one swing: release/stop detection, closed-form decrement seed, output-error fit.

Model (ratio form, per Ieff; identification.swing_model):
    qdd + d qd + c sgn(qd) + a sin(q - qe) + k (q - qs) = 0
free swing: a, d, c, qe; virtual-spring swing: k, d, c, qs (plus a, qe pinned to a
reference free swing when the joint has gravity); coast-down: d, c. The initial state
(q0, v0) at the first fitted sample is always fitted.

Steps: (0) outliers = isolated samples far off the cubic through their four neighbours
(encoder glitches), removed before anything else (at most 1% of the samples);
(1) release = first departure from the held angle, the fit starts `skip` s later;
(2) stop = start of the final rest (the link stays within a few counts of its last
angle), the resting tail is trimmed; (3) half-cycle extrema -> seed: the decrement
regression p_{k+1} = -r p_k + (1+r) qe +- (1+r) theta_c (the issue's
|A_{k+1}| = r|A_k| - (1+r) theta_c, written on the signed extrema) gives r, theta_c and
qe; the half-periods, corrected for amplitude (T/T0 = 1 + A^2/16 + 11 A^4/3072), give the
natural frequency; (4) scipy least_squares on the measured angle against the simulated
one; (5) uncertainties: covariance s^2 (J^T J)^-1 and a moving-block residual bootstrap
(each replicate refit by chord-Newton steps with the final Jacobian); (6) reliability:
the fit RMS against the RMS a perfect model would leave (the quantisation floor
LSB/sqrt(12), or the log's own white-noise level if larger); above POOR_FIT_RATIO times
that the fit is `reliable = False`.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import savgol_filter as _scipy_savgol

from .logs import LogError, SwingLog
from .swing_model import simulate_fast


def savgol_filter(x, window, order, deriv=0, delta=1.0):
    """Savitzky-Golay smoothing/derivative (scipy.signal.savgol_filter, mode "interp":
    polynomial fits at the edges), with the window made odd and clamped to the data."""
    x = np.asarray(x, float)
    w = int(window) | 1
    if w > len(x):
        w = len(x) if len(x) % 2 else len(x) - 1
    return _scipy_savgol(x, w, order, deriv=deriv, delta=delta, mode="interp")


ALL = ("a", "k", "d", "c", "qe", "qs", "q0", "v0")
STEPS_PER_CYCLE = 64
MIN_EXTREMA = 3               # half-cycle extrema (incl. the held release) for a fit
MAX_REL_SIGMA_STIFFNESS = 0.05   # an informative fit: sigma(G/I or K/I) / value below this,
MAX_REL_SIGMA_DAMPING = 0.5      # ... and Dv/I or Cr/I determined to this
WARN_FIT_RATIO = 5.0          # fit RMS / expected RMS above which a fit is flagged (warning)
POOR_FIT_RATIO = 50.0         # ... above which it is unreliable (refused unless accepted)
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


@dataclass
class FitResult:
    name: str
    kind: str
    joint: int
    free: tuple                      # names of fitted parameters
    values: dict                     # every model parameter (ALL)
    sigma: dict                      # covariance 1-sigma, fitted parameters
    sigma_boot: dict                 # bootstrap 1-sigma, fitted parameters
    cov: np.ndarray                  # covariance of `free` (honest: honest_covariance)
    rms: float                       # rad, fit residual RMS
    n_half: int                      # half-cycles (extrema) in the fitted span
    t_release: float
    t_start: float
    t_stop: float | None             # start of the final rest, None if still moving
    t_end: float                     # last fitted sample
    seed: dict                       # decrement (closed-form) estimates
    extrema: tuple                   # (times, values) of the half-cycle extrema
    t: np.ndarray = field(repr=False, default=None)       # fitted times
    q: np.ndarray = field(repr=False, default=None)       # measured angle there
    q_fit: np.ndarray = field(repr=False, default=None)   # fitted model angle
    h: float = 0.0                   # integrator step used
    fit_seconds: float = 0.0
    boot_seconds: float = 0.0
    nfev: int = 0
    expected_rms: float = 0.0        # rad, what a perfect model would leave (expected_rms)
    outliers: tuple = ()             # ((t, deviation rad), ...) samples removed before the fit
    sigma_white: dict = field(default_factory=dict)   # s^2 (J^T J)^-1 alone (white residual)
    n_eff: float = 0.0               # effective sample size (residual autocorrelation)
    mismatch: dict = field(default_factory=dict)      # 1-sigma model-mismatch term (split halves)

    @property
    def rms_ratio(self) -> float:
        return self.rms / self.expected_rms if self.expected_rms > 0 else float("inf")

    @property
    def reliable(self) -> bool:
        return self.rms_ratio <= POOR_FIT_RATIO

    def ratio(self, key):
        return self.values[key], self.sigma.get(key, 0.0)


def _noise_band(q, lsb):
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


def _local_state(t, q, i, width):
    lo, hi = i, min(len(q), i + max(width, 4))
    tt = t[lo:hi] - t[i]
    c2, c1, c0 = np.polyfit(tt, q[lo:hi], 2)
    return float(c0), float(c1)


SPLIT_TIE = 0.02
# relative 1-sigma floor of a (and k): the RK4 frequency error 2 (w h)^4 / 120 (1.5e-6 at 64
# steps per period) plus the cubic-Hermite output, 1.5e-6 in all (the coverage bench)
INTEGRATOR_REL = max(2 * (2 * math.pi / STEPS_PER_CYCLE) ** 4 / 120, 1.5e-6)


def _inv(M):
    try:
        return np.linalg.inv(M)
    except np.linalg.LinAlgError:
        return np.linalg.pinv(M)


def _hac_meat(S, L):
    """Newey-West (Bartlett) long-run covariance of the score rows S (N x P), lags < L."""
    G = S.T @ S
    for l in range(1, L):
        w = 1.0 - l / L
        C = S[l:].T @ S[:-l]
        G += w * (C + C.T)
    return G


def bandwidth(resid, n_half):
    """Lag window (samples) of the residual: where its autocorrelation first falls below
    0.05, at least a few samples and at most a quarter period (a N / n_half / 2 samples)."""
    N = len(resid)
    r = resid - resid.mean()
    f = np.fft.rfft(r, 2 * N)
    ac = np.fft.irfft(f * np.conj(f))[:N]
    ac = ac / ac[0] if ac[0] > 0 else ac
    cap = max(10, int(N / max(n_half, 1) / 2))
    below = np.where(ac[:cap] < 0.05)[0]
    first = int(below[0]) if below.size else cap
    return max(4, min(cap, 3 * first)), float(1 + 2 * np.sum(np.clip(ac[1:first + 1], 0, None)))


def honest_covariance(J, Jp, resid, s2, cov_white, n_half, free, vals, h, kind):
    """Covariance of the fitted parameters that covers what the residual really holds.

    1. Autocorrelation (quantisation with a slowly sweeping grid, timing jitter, friction
       that the model lacks all leave correlated residuals): a Newey-West sandwich
       (J'J)^-1 J' Omega J (J'J)^-1 with a Bartlett window as long as the residual stays
       correlated (`bandwidth`); never below the white-noise covariance.
    2. Model mismatch (soft or Stribeck friction, creep): the fit is repeated on the first
       and on the second half of the information (early, large swings against late, small
       ones) by one Gauss-Newton step from the solution,
       with the final Jacobian. A correct model gives two estimates that agree within their
       own noise; the excess e of their difference d over that noise is a systematic term,
       added as the rank-one covariance e e^T (the whole disagreement, not half of it: the
       truth of an amplitude-dependent friction can lie beyond both halves).
    3. The fitter's fixed-step RK4 (STEPS_PER_CYCLE per period) and its Hermite output
       bias the frequency slightly: INTEGRATOR_REL x a is added to the sigma of a (and k).
    Returns {"cov", "n_eff", "mismatch" (1-sigma per parameter)}.
    """
    N, P = J.shape
    A = J.T @ J + s2 * (Jp.T @ Jp)
    Ainv = _inv(A)
    L, n_eff_factor = bandwidth(resid, n_half)
    S = J * resid[:, None]
    meat = _hac_meat(S, L) + s2 * (Jp.T @ Jp) * s2
    cov_hac = Ainv @ meat @ Ainv
    cov = cov_white.copy()
    dvar = np.diag(cov_hac) > np.diag(cov_white)
    if np.any(dvar):
        cov = np.where(np.outer(dvar, dvar), cov_hac, cov)
        cov = 0.5 * (cov + cov.T)
        w, V = np.linalg.eigh(cov)
        cov = (V * np.maximum(w, 0)) @ V.T
        for i in range(P):
            cov[i, i] = max(cov[i, i], cov_white[i, i])
    mm = {k: 0.0 for k in free}
    if N >= 40 and n_half >= 2:
        # split where each half holds half of the information (the late, small-amplitude
        # part of a swing carries little), so that both halves determine the parameters
        Jn = J / np.maximum(np.sqrt(np.sum(J * J, axis=0)), 1e-300)
        cum = np.cumsum(np.sum(Jn * Jn, axis=1))
        half = int(np.clip(np.searchsorted(cum, 0.5 * cum[-1]), 20, N - 20))
        est, var = [], []
        for sl in (slice(0, half), slice(half, N)):
            Jh, rh = J[sl], resid[sl]
            # a light tie (SPLIT_TIE x the other half's information) keeps a half that
            # alone leaves a direction undetermined from inventing a difference there
            Ah = Jh.T @ Jh + SPLIT_TIE * (J.T @ J) + s2 * (Jp.T @ Jp)
            Ahi = _inv(Ah)
            est.append(-Ahi @ (Jh.T @ rh))
            Lh = max(4, min(L, len(rh) // 4))
            var.append(np.diag(Ahi @ (_hac_meat(Jh * rh[:, None], Lh)
                                      + s2 * s2 * (Jp.T @ Jp)) @ Ahi))
        d = est[0] - est[1]
        noise = var[0] + var[1]
        excess = np.maximum(d * d - noise, 0.0)
        delta = np.sign(d) * np.sqrt(excess)
        ok = np.isfinite(delta)
        delta = np.where(ok, delta, 0.0)
        cov = cov + np.outer(delta, delta)
        mm = {k: float(abs(delta[i])) for i, k in enumerate(free)}
    for k in ("a", "k"):
        if k in free and kind != "coast_down":
            i = free.index(k)
            cov[i, i] += (INTEGRATOR_REL * vals[k]) ** 2
    return {"cov": cov, "n_eff": N / max(n_eff_factor, 1.0), "mismatch": mm}


def fit_swing(lg: SwingLog, ref: FitResult | None = None, n_boot: int = 200,
              seed: int = 0) -> FitResult:
    """Fit one validated log. Raises LogError for logs that cannot be fitted."""
    t0clock = time.perf_counter()
    t, q = lg.t, lg.q
    oi, od = find_outliers(t, q, lg.lsb)
    outliers = tuple((float(t[i]), float(d)) for i, d in zip(oi, od))
    if oi.size:
        keep = np.ones(len(t), bool)
        keep[oi] = False
        t, q = t[keep], q[keep]
    res = _fit_swing(lg, t, q, ref, n_boot, seed, t0clock)
    res.outliers = outliers
    return res


def _fit_swing(lg, t, q, ref, n_boot, seed, t0clock):
    src = lg.source
    band = _noise_band(q, lg.lsb)
    if np.ptp(q) <= 4 * band:
        raise LogError([f"{src}: no oscillation: the angle moves only {np.ptp(q):.3g} rad "
                        f"(noise band {band:.3g} rad)"])
    i_rel = detect_release(t, q, band)
    if i_rel is None:
        raise LogError([f"{src}: no oscillation: the link never leaves its initial angle"])
    i_rel = max(i_rel - 1, 0)
    t_rel = float(t[i_rel])
    i_stop = detect_stop(t, q, band)
    t_stop = float(t[i_stop]) if i_stop is not None else None
    dt = float(np.median(np.diff(t)))
    if lg.kind == "coast_down":
        return _fit_coast(lg, t, q, band, i_rel, i_stop, dt, n_boot, seed, t0clock)
    i0 = int(np.searchsorted(t, t_rel + lg.skip))
    i1 = i_stop if i_stop is not None else len(t)
    if i1 - i0 < 20:
        raise LogError([f"{src}: no oscillation: only {max(i1 - i0, 0)} samples between "
                        f"the release (t = {t_rel:g} s) and the stop"])
    ts, qs_ = t[i0:i1], q[i0:i1]
    # first pass for the period: crossings with a light smoothing
    et, eq, center, ncross = half_cycle_extrema(ts, qs_, band, 5)
    if ncross == 0:
        raise LogError([f"{src}: overdamped log: the angle goes to rest without crossing "
                        "its equilibrium (no oscillation to fit)"])
    if len(et) >= 2:
        halfp = float(np.median(np.diff(et)))
        et, eq, center, ncross = half_cycle_extrema(ts, qs_, band, max(5, int(halfp / dt / 8)))
    else:
        halfp = float(ts[-1] - ts[0]) / 2
    held = i_rel >= 5            # the log shows the link held: the release is an extremum
    if held:
        et_all = np.concatenate([[t_rel], et])
        eq_all = np.concatenate([[float(np.median(q[:i_rel]))], eq])
    else:
        et_all, eq_all = et, eq
    if len(eq_all) < MIN_EXTREMA:
        raise LogError([f"{src}: too few half-cycles: found {len(eq_all)} extrema (the held "
                        f"release angle counts as one) between the release and the stop "
                        f"(heavily damped or too short a log); need >= {MIN_EXTREMA}"])
    grav = lg.has_gravity
    sd = decrement_seed(et_all, eq_all, gravity=grav and lg.kind == "free",
                        period_from=1 if held and len(et) >= 2 and len(eq_all) >= 4 else 0,
                        center=center)
    et, eq = et_all, eq_all
    if sd["r"] < 0.05:
        raise LogError([f"{src}: overdamped log: successive amplitudes shrink by a factor "
                        f"{sd['r']:.3g} per half-cycle"])
    vals = dict(a=0.0, k=0.0, d=sd["d"], c=sd["c"], qe=sd["qe"], qs=sd["qe"], q0=0.0, v0=0.0)
    prior = {}
    if lg.kind == "free":
        vals["a"] = sd["stiffness"]
        free = ["a", "d", "c", "qe"]
    else:
        if grav:
            if ref is None:
                raise LogError([f"{src}: scale is missing: spring swing needs the fit of its "
                                "reference free swing"])
            vals["a"], vals["qe"] = ref.values["a"], ref.values["qe"]
            qeq = sd["qe"]
            vals["k"] = max(sd["stiffness"] - vals["a"] * math.cos(qeq - vals["qe"]), 1e-6)
            sp = lg.scale.get("setpoint")
            # equilibrium: a sin(qeq - qe) + k (qeq - qs) = 0
            vals["qs"] = qeq + vals["a"] * math.sin(qeq - vals["qe"]) / vals["k"]
            if sp is not None and abs(sp - vals["qs"]) < 0.2:
                vals["qs"] = sp
            free = ["a", "k", "d", "c", "qe", "qs"]
            prior = {"a": (ref.values["a"], ref.sigma.get("a", 1e-6)),
                     "qe": (ref.values["qe"], ref.sigma.get("qe", 1e-6))}
        else:
            vals["k"] = sd["stiffness"]
            vals["qs"] = sd["qe"]
            free = ["k", "d", "c", "qs"]
    free += ["q0", "v0"]
    vals["q0"], vals["v0"] = _local_state(ts, qs_, 0, max(4, int(halfp / dt / 10)))
    wtot = math.sqrt(sd["stiffness"])
    h = 2 * math.pi / wtot / STEPS_PER_CYCLE
    prob = _Problem(lg, ts, qs_, vals, free, prior, h)
    fit = _finish(prob, _solve(prob, band), _Window(sd, (et, eq), len(et), t_rel, t_stop),
                  n_boot, seed, t0clock)
    _check_informative(lg, fit)
    return fit


def _check_informative(lg, fit):
    """Refuse a fit that leaves the stiffness or both friction ratios undetermined (a
    heavily damped swing with 2-3 half-cycles passes when its information suffices; its
    sigmas are correspondingly larger)."""
    stiff = "a" if lg.kind == "free" else "k"
    rel = {k: fit.sigma[k] / max(abs(fit.values[k]), 1e-300) for k in (stiff, "d", "c")}
    if rel[stiff] > MAX_REL_SIGMA_STIFFNESS or min(rel["d"], rel["c"]) > MAX_REL_SIGMA_DAMPING:
        label = {"a": "G/I", "k": "K/I"}[stiff]
        raise LogError([f"{lg.source}: not informative: {fit.n_half} extrema leave {label} "
                        f"to {100 * rel[stiff]:.3g} % and Dv/I, Cr/I to {100 * rel['d']:.3g} %, "
                        f"{100 * rel['c']:.3g} % (1 sigma; need {label} within "
                        f"{100 * MAX_REL_SIGMA_STIFFNESS:g} % and Dv/I or Cr/I within "
                        f"{100 * MAX_REL_SIGMA_DAMPING:g} %): log a longer or less damped swing"])


@dataclass
class _Problem:
    """One output-error fit: the log, its samples (ts s, qm rad), the start values of every
    swing parameter, the names of the free ones (in x order), Gaussian priors {name: (mean,
    sigma)} on some of them, and the integrator step h (s)."""
    lg: SwingLog
    ts: np.ndarray
    qm: np.ndarray
    vals: dict
    free: list
    prior: dict
    h: float


@dataclass
class _Window:
    """What the segmentation found: the decrement seed, the extrema (t, q), the number of
    half-cycles, the release and stop times (s; no stop: None)."""
    seed: dict
    extrema: tuple
    n_half: int
    t_release: float
    t_stop: float | None


def _model(pb: _Problem, x):
    v = dict(pb.vals)
    v.update(zip(pb.free, x))
    p = (v["a"], v["k"], v["d"], v["c"], v["qe"], v["qs"])
    return simulate_fast(p, v["q0"], v["v0"], float(pb.ts[0]), pb.ts, pb.h)


def _solve(pb: _Problem, band):
    lg, qm, vals, free, prior = pb.lg, pb.qm, pb.vals, pb.free, pb.prior
    sig0 = max(lg.lsb / math.sqrt(12) if lg.lsb else 0.0, band / 6)
    x0 = np.array([vals[k] for k in free], float)
    lb = np.array([0.0 if k in ("a", "k", "d", "c") else -np.inf for k in free])
    x0 = np.maximum(x0, lb + 1e-12 * (lb == 0))

    def fun(x):
        r = (_model(pb, x) - qm) / sig0
        if prior:
            r = np.concatenate([r, [(x[free.index(k)] - m) / s for k, (m, s) in prior.items()]])
        return r
    scale = np.array([max(abs(vals[k]), 1e-3) if k in ("a", "k", "d", "c") else 0.01
                      for k in free])
    res = least_squares(fun, x0, bounds=(lb, np.full(len(free), np.inf)), x_scale=scale,
                        method="trf", xtol=1e-8, ftol=1e-9, gtol=1e-8, max_nfev=100)
    res.sig0 = sig0
    return res


def _finish(pb: _Problem, res, win: _Window, n_boot, seed, t0clock):
    """The FitResult of a solved problem: honest and white covariances, block bootstrap."""
    lg, ts, qm, vals, free, h = pb.lg, pb.ts, pb.qm, pb.vals, pb.free, pb.h
    n_half = win.n_half
    x = res.x
    out = dict(vals)
    out.update(zip(free, (float(v) for v in x)))
    qf = _model(pb, x)
    resid = qf - qm
    N = len(qm)
    J = res.jac[:N] * res.sig0          # d q / d x (rad per unit x)
    Jp = res.jac[N:]                    # prior rows (already per sigma)
    dof = max(N - len(free), 1)
    s2 = float(resid @ resid) / dof
    # information: data rows weighted by 1/s2, prior rows in sigma units
    info = J.T @ J / s2 + Jp.T @ Jp
    cov_white = _inv(info)
    unc = honest_covariance(J, Jp, resid, s2, cov_white, n_half, free, out, h, lg.kind)
    cov = unc["cov"]
    sig = {k: float(math.sqrt(max(cov[i, i], 0.0))) for i, k in enumerate(free)}
    sig_white = {k: float(math.sqrt(max(cov_white[i, i], 0.0))) for i, k in enumerate(free)}
    if lg.lsb:   # the encoder grid's offset from the joint zero is unknown within a count
        for k in ("qe", "qs", "q0"):
            if k in sig:
                sig[k] = math.hypot(sig[k], lg.lsb / math.sqrt(12))
                sig_white[k] = math.hypot(sig_white[k], lg.lsb / math.sqrt(12))
    t_fit = time.perf_counter() - t0clock
    tb = time.perf_counter()
    boot = {}
    if n_boot and n_boot > 1:
        rng = np.random.default_rng(seed)
        L = max(10, int(N / max(n_half, 1) / 2))       # block ~ a quarter period
        nb = int(math.ceil(N / L))
        Wd = np.vstack([J / math.sqrt(s2), Jp])
        pinv = np.linalg.pinv(Wd)
        reps = []
        for _ in range(n_boot):
            starts = rng.integers(0, max(N - L, 1), nb)
            rstar = np.concatenate([resid[s:s + L] for s in starts])[:N]
            # replicate data qf + rstar; chord-Newton step with the final Jacobian
            # (the problem is linear to within the noise at the solution)
            rr = np.concatenate([rstar / math.sqrt(s2), np.zeros(Jp.shape[0])])
            reps.append(x + pinv @ rr)
        reps = np.array(reps)
        boot = {k: float(np.std(reps[:, i], ddof=1)) for i, k in enumerate(free)}
        if lg.lsb:
            for k in ("qe", "qs", "q0"):
                if k in boot:
                    boot[k] = math.hypot(boot[k], lg.lsb / math.sqrt(12))
    return FitResult(name=lg.name, kind=lg.kind, joint=lg.joint, free=tuple(free), values=out,
                     sigma=sig, sigma_boot=boot, cov=cov, sigma_white=sig_white,
                     n_eff=unc["n_eff"], mismatch=unc["mismatch"], rms=float(np.sqrt(np.mean(resid**2))),
                     n_half=n_half, t_release=win.t_release, t_start=float(ts[0]),
                     t_stop=win.t_stop, t_end=float(ts[-1]), seed=win.seed, extrema=win.extrema,
                     t=ts, q=qm, q_fit=qf, h=h,
                     fit_seconds=t_fit, boot_seconds=time.perf_counter() - tb, nfev=res.nfev,
                     expected_rms=expected_rms(qm, lg.lsb))


def _fit_coast(lg, t, q, band, i_rel, i_stop, dt, n_boot, seed, t0clock):
    """Coast-down: push, then free deceleration qdd = -d qd - c sgn(qd) to a stop."""
    src = lg.source
    i1 = i_stop if i_stop is not None else len(t)
    seg_t, seg_q = t[i_rel:i1], q[i_rel:i1]
    if len(seg_t) < 30:
        raise LogError([f"{src}: no oscillation: coast-down too short ({len(seg_t)} samples)"])
    w = max(7, int(0.1 / dt) | 1)
    if w >= len(seg_q):
        w = (len(seg_q) - 1) | 1
        w = w if w < len(seg_q) else w - 2
    v = savgol_filter(seg_q, w, 2, deriv=1, delta=dt)
    acc = savgol_filter(seg_q, w, 2, deriv=2, delta=dt)
    # the push ends near the peak speed; start `skip` s after it
    j = int(np.argmax(np.abs(v)))
    s = np.sign(v[j])
    if np.any(s * v[j:] < -3 * band / dt / 10):
        raise LogError([f"{src}: metadata contradicts itself: kind = 'coast_down' but the "
                        "joint reverses (it oscillates): use kind = 'free' or 'spring'"])
    i0 = j + int(round(lg.skip / dt))
    if i1 - (i_rel + i0) < 20:
        raise LogError([f"{src}: no oscillation: too little coast-down after the push"])
    vv, aa = v[i0:], acc[i0:]
    m = np.abs(vv) > 0.05 * abs(v[j])
    A = np.column_stack([-vv[m], -s * np.ones(m.sum())])
    (d0, c0), *_ = np.linalg.lstsq(A, aa[m], rcond=None)
    d0, c0 = max(d0, 1e-4), max(c0, 1e-4)
    ts, qm = seg_t[i0:], seg_q[i0:]
    vals = dict(a=0.0, k=0.0, d=d0, c=c0, qe=0.0, qs=0.0, q0=float(seg_q[i0]), v0=float(v[i0]))
    free = ["d", "c", "q0", "v0"]
    h = min(0.05, max(dt, (ts[-1] - ts[0]) / 400))
    sd = {"d": d0, "c": c0, "stiffness": 0.0, "qe": 0.0, "r": float("nan"),
          "theta_c": float("nan"), "wn": 0.0}
    prob = _Problem(lg, ts, qm, vals, free, {}, h)
    win = _Window(sd, (np.array([]), np.array([])), 0, float(t[i_rel]),
                  float(t[i_stop]) if i_stop is not None else None)
    return _finish(prob, _solve(prob, band), win, n_boot, seed, t0clock)
