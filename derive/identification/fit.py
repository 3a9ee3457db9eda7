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

from .logs import LogError, SwingLog
from .swing_model import simulate_fast
from .swing_segment import (decrement_seed, detect_release, detect_stop,  # noqa: F401
                            half_cycle_extrema, local_state, noise_band)
from .swing_signal import expected_rms, find_outliers, noise_level, savgol_filter  # noqa: F401
from .swing_uncertainty import STEPS_PER_CYCLE, honest_covariance, inv_or_pinv

ALL = ("a", "k", "d", "c", "qe", "qs", "q0", "v0")
MIN_EXTREMA = 3               # half-cycle extrema (incl. the held release) for a fit
MAX_REL_SIGMA_STIFFNESS = 0.05   # an informative fit: sigma(G/I or K/I) / value below this,
MAX_REL_SIGMA_DAMPING = 0.5      # ... and Dv/I or Cr/I determined to this
WARN_FIT_RATIO = 5.0          # fit RMS / expected RMS above which a fit is flagged (warning)
POOR_FIT_RATIO = 50.0         # ... above which it is unreliable (refused unless accepted)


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
    band = noise_band(q, lg.lsb)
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
    vals["q0"], vals["v0"] = local_state(ts, qs_, 0, max(4, int(halfp / dt / 10)))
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
    cov_white = inv_or_pinv(info)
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
