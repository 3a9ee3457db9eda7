"""Whole-arm fit: excitation logs -> base parameters with sigma -> physically consistent arm.

1. Filtering. The cut-off is chosen from the logs: the frequency below which 99.9 % of the
   power of the joint angles lies (the trajectory's bandwidth), times CUTOFF_FACTOR (at
   least MIN_CUTOFF Hz). q is filtered by a zero-phase Butterworth of order 4 (scipy
   sosfiltfilt) and differentiated twice (central differences).
2. Parallel filtering. The regressor is evaluated at the filtered states; then every one of
   its columns AND the measured torque go through the same zero-phase filter, so the
   sign(qd) column is smeared exactly as the Coulomb step in the measured torque
   (filtering tau alone, the textbook recipe, biases Dv up and Cr down). The filter's edge
   transients are trimmed and the rows decimated to 10 x the cut-off (see `process` for
   the rates at which each part is evaluated).
3. Weighted least squares on the base parameters (Gautier): per-joint sigma_j from the
   residual of an ordinary fit, rows weighted by 1/sigma_j; the covariance is scaled by the
   decimated rate / (2 x cut-off) for the correlation the filter leaves in the residual.
   Base parameters in directions with cond(W_b) above COND_MAX (columns scaled by their
   RMS under typical motion) keep their prior values.
4. Physical consistency: the full parameter set closest to the prior (scaled distance)
   whose base parameters reproduce the identified ones (weighted by 1/sigma), with every
   link's pseudo-inertia positive definite by construction (log-Cholesky parameters,
   Rucker & Wensing 2022) and Dv, Cr, Ia >= 0 (bounds), by scipy least_squares.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize
import scipy.signal

from ..regressor import N_PER_JOINT, regressor_function, theta_names, theta_of
from .base_params import BaseParameters, arm_base_parameters

CUTOFF_FACTOR = 5.0
MIN_CUTOFF = 1.0            # Hz
FILTER_ORDER = 4
#: condition number (column-scaled base regressor) above which directions count as not
#: excited: the parameters mostly in them keep their prior values and are marked
COND_MAX = 1e4
CONSISTENCY_WEIGHT = 100.0


class FitStatus(enum.Enum):
    OK = "ok"
    POORLY_EXCITED = "poorly excited"     # some base parameters kept their prior values


@dataclass
class Processed:
    """One log after filtering: regressor rows (M x n x p, all theta columns) and torque
    (M x n), decimated."""
    name: str
    Y: np.ndarray
    tau: np.ndarray
    rate: float             # of the decimated rows, Hz


@dataclass
class ArmFit:
    status: FitStatus
    base: BaseParameters
    theta_b: np.ndarray             # identified base parameters
    sigma_b: np.ndarray             # their standard deviations
    theta_b_prior: np.ndarray
    kept_prior: list                # base-parameter indices kept at the prior (poorly excited)
    theta: np.ndarray               # physically consistent full set (13 n)
    theta_prior: np.ndarray
    sigma_joint: np.ndarray         # per-joint torque residual sigma (N*m)
    cutoff: float                   # Hz
    bandwidth: float                # Hz
    condition: float                # of the column-scaled weighted base regressor
    reproduction: float             # max |K theta - theta_b| / sigma_b
    rows: int
    warnings: list = field(default_factory=list)
    swing_rows: int = 0                              # rows from swing logs (arm_swings)
    validation: dict = field(default_factory=dict)   # log -> {"prior": rms, "identified": rms}


def bandwidth(t, q) -> float:
    """Frequency (Hz) below which 99.9 % of the power of the detrended, Hann-windowed
    angles lies."""
    q = scipy.signal.detrend(q, axis=0) * np.hanning(len(t))[:, None]   # Hann: no leakage
    rate = (len(t) - 1) / (t[-1] - t[0])
    P = (np.abs(np.fft.rfft(q, axis=0)) ** 2).sum(axis=1)
    f = np.fft.rfftfreq(len(t), 1.0 / rate)
    c = np.cumsum(P[1:]) / max(P[1:].sum(), 1e-300)
    return float(f[1:][np.searchsorted(c, 0.999)])


def cutoff_for(logs) -> tuple[float, float]:
    """(cut-off, bandwidth) in Hz for a set of logs (ExcitationLog)."""
    bw = max(bandwidth(lg.t, lg.q) for lg in logs)
    rate = min(lg.rate for lg in logs)
    return float(min(max(CUTOFF_FACTOR * bw, MIN_CUTOFF), 0.2 * rate)), bw


def _regressor_rows(Yfun, q, qd, qdd, chunk=2000):
    N, n = q.shape
    out = None
    for s in range(0, N, chunk):
        e = min(N, s + chunk)
        F = Yfun.map(e - s)
        Y = F(q[s:e].T, qd[s:e].T, qdd[s:e].T).full().reshape(n, e - s, -1)
        if out is None:
            out = np.empty((N, n, Y.shape[2]))
        out[s:e] = Y.transpose(1, 0, 2)
    return out


#: the regressor is evaluated (and filtered) at this many samples per cut-off period
MID_RATE_FACTOR = 40


def process(log, Yfun, cutoff: float, parallel: bool = True, coulomb=None) -> Processed:
    """Filter, differentiate, evaluate the regressor, parallel-filter, trim, decimate.

    The regressor's smooth columns are evaluated at MID_RATE_FACTOR x the cut-off (a
    band-limited signal needs no more) and filtered there by the same Butterworth designed
    for that rate; the Coulomb columns (sign(qd), or tanh(qd/v) for the tanh model:
    `coulomb`), whose steps need the full time resolution, and the torque are filtered at
    the log's own rate and then sampled at the same rows. Without `parallel`, only the
    torque is filtered (the textbook recipe)."""
    rate = log.rate
    N, n = log.q.shape
    sos = scipy.signal.butter(FILTER_ORDER, cutoff, fs=rate, output="sos")
    qf = scipy.signal.sosfiltfilt(sos, log.q, axis=0)
    qd = np.gradient(qf, log.t, axis=0)
    qdd = np.gradient(qd, log.t, axis=0)
    m = max(1, int(rate / (MID_RATE_FACTOR * cutoff)))
    mid = np.arange(0, N, m)
    Y = _regressor_rows(Yfun, qf[mid], qd[mid], qdd[mid])
    tau = scipy.signal.sosfiltfilt(sos, log.tau, axis=0)[mid]
    if parallel:
        sos_mid = scipy.signal.butter(FILTER_ORDER, cutoff, fs=rate / m, output="sos")
        Y = scipy.signal.sosfiltfilt(sos_mid, Y, axis=0)
        col = np.sign(qd) if coulomb is None else coulomb(qd)
        colf = scipy.signal.sosfiltfilt(sos, col, axis=0)[mid]
        for i in range(n):
            Y[:, i, N_PER_JOINT * i + 11] = colf[:, i]
    edge = int(math.ceil(2.0 * rate / cutoff / m))
    step = max(1, int(rate / m / (10.0 * cutoff)))
    keep = slice(edge, len(mid) - edge, step)
    return Processed(log.name, Y[keep], tau[keep], rate / m / step)


#: rad/s: below this the filtered speed is rounding noise of a still joint, not motion
STILL_SPEED = 1e-6


def coulomb_column(arm):
    """The Coulomb column's shape of the arm's friction model, as a function of qd (the
    sign model is 0 below STILL_SPEED: the sign of rounding noise is no friction force)."""
    if arm.coulomb_model == "tanh":
        v = arm.tanh_velocity
        return lambda qd: np.tanh(qd / v)
    return lambda qd: np.sign(qd) * (np.abs(qd) > STILL_SPEED)


def _wls(W, tau, n):
    """Gautier's weighted least squares. W: M x n x r, tau: M x n. Returns (theta, cov,
    sigma per joint)."""
    M, _, r = W.shape
    A, b = W.reshape(M * n, r), tau.reshape(M * n)
    th, *_ = np.linalg.lstsq(A, b, rcond=None)
    res = (tau - W @ th)
    dof = max(M - r / n, 1.0)
    sig = np.sqrt((res ** 2).sum(axis=0) / dof)
    sig = np.maximum(sig, 1e-12 * (np.abs(tau).max() + 1e-300))
    Aw = (W / sig[None, :, None]).reshape(M * n, r)
    bw = (tau / sig[None, :]).reshape(M * n)
    th, *_ = np.linalg.lstsq(Aw, bw, rcond=None)
    res = (tau - W @ th) / sig[None, :]
    s2 = (res ** 2).sum() / max(M * n - r, 1)
    cov = s2 * np.linalg.pinv(Aw.T @ Aw)
    return th, cov, sig, Aw


def _weak_directions(M, base, M_ex=None):
    """(cond, kept, warnings) of a weighted base regressor M (rows x rank): the condition
    number with every column scaled by its RMS under typical motion (base.column_rms: the
    random states within the limits), so that a column the logs barely move (a joint held
    still) counts as weak however small it is, and above COND_MAX the base parameters that
    lead the directions the logs do not excite (they keep their prior values). With swing
    rows in M, the yardstick is the largest singular value of the excitation rows M_ex
    alone: precise swing rows fill weak directions, they do not make others look weak."""
    M_ex = M if M_ex is None else M_ex
    if base.column_rms is not None:          # against typical motion within the limits
        cs = base.column_rms * math.sqrt(M_ex.shape[0])
    else:
        cs = np.linalg.norm(M_ex, axis=0)
    cs = np.where(cs > 0, cs, 1.0)
    _, sv, Vt = np.linalg.svd(M / cs, full_matrices=False)
    top = sv[0] if M_ex is M else np.linalg.svd(M_ex / cs, compute_uv=False)[0]
    cond = float(top / max(sv[-1], 1e-300))
    if cond <= COND_MAX:
        return cond, [], []
    kept = sorted({int(np.argmax(np.abs(v))) for v in Vt[sv < top / COND_MAX]})
    return cond, kept, [f"condition number {cond:.3g} > {COND_MAX:g}: the logs do not excite "
                        f"{len(kept)} base parameter(s), kept at their prior values: "
                        + "; ".join(base.combination(k) for k in kept)]


def _solve_with_swings(W, tau, n, kappa, rows, base, tb_prior):
    """The excitation rows (Gautier-weighted, in units of their sigma, the filter's
    correlation kappa included) stacked with the swing rows (each over its sigma): one
    weighted least squares on the base parameters. Returns (theta_b free, sigma, free,
    kept, cond, warnings, sigma per joint)."""
    from .arm_swings import base_rows
    Pb, rb, rs = base_rows(rows, base)
    M = W.shape[0]
    th_ex, _, sig_j, Aw = _wls(W, tau, n)
    res = (tau - W @ th_ex) / sig_j[None, :]
    unit = math.sqrt(max((res ** 2).sum() / max(M * n - base.rank, 1), 1e-300) * kappa)
    A = np.vstack([Aw / unit, Pb / rs[:, None]])
    b = np.concatenate([(tau / sig_j[None, :]).reshape(M * n) / unit, rb / rs])
    cond, kept, warnings = _weak_directions(A, base, Aw / unit)
    free = [k for k in range(base.rank) if k not in kept]
    bf = b - A[:, kept] @ tb_prior[kept] if kept else b
    th = np.linalg.lstsq(A[:, free], bf, rcond=None)[0]
    sig = np.sqrt(np.maximum(np.diag(np.linalg.pinv(A[:, free].T @ A[:, free])), 0.0))
    return th, sig, free, kept, cond, warnings, sig_j


# ---------------------------------------------------------------- log-Cholesky
def _pseudo(th10):
    m, mx, my, mz, ixx, ixy, iyy, ixz, iyz, izz = th10
    I = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    J = np.zeros((4, 4))
    J[:3, :3] = 0.5 * np.trace(I) * np.eye(3) - I
    J[:3, 3] = J[3, :3] = (mx, my, mz)
    J[3, 3] = m
    return J


def _logchol_of(th10):
    """The 10 log-Cholesky parameters of a link (its pseudo-inertia must be > 0)."""
    J = _pseudo(th10)
    P = np.eye(4)[::-1]
    L = np.linalg.cholesky(P @ J @ P)
    U = P @ L @ P                                   # J = U U^T, U upper triangular
    a = math.log(U[3, 3])
    V = U / U[3, 3]
    return np.array([a, math.log(V[0, 0]), math.log(V[1, 1]), math.log(V[2, 2]),
                     V[0, 1], V[1, 2], V[0, 2], V[0, 3], V[1, 3], V[2, 3]])


def _theta_of_logchol(x):
    """theta (10 per link) of log-Cholesky parameters, vectorised: x is (..., 10)."""
    x = np.asarray(x, float)
    a, d1, d2, d3, s12, s23, s13, t1, t2, t3 = np.moveaxis(x, -1, 0)
    e = np.exp(a)
    z = np.zeros_like(a)
    U = e[..., None, None] * np.stack([
        np.stack([np.exp(d1), s12, s13, t1], -1), np.stack([z, np.exp(d2), s23, t2], -1),
        np.stack([z, z, np.exp(d3), t3], -1), np.stack([z, z, z, z + 1.0], -1)], -2)
    J = U @ np.swapaxes(U, -1, -2)
    tr = J[..., 0, 0] + J[..., 1, 1] + J[..., 2, 2]
    S = J[..., :3, :3]
    return np.stack([J[..., 3, 3], J[..., 0, 3], J[..., 1, 3], J[..., 2, 3],
                     tr - S[..., 0, 0], -S[..., 0, 1], tr - S[..., 1, 1], -S[..., 0, 2],
                     -S[..., 1, 2], tr - S[..., 2, 2]], -1)


def _scales(theta_prior, n):
    """The prior-distance scale per theta entry: 30 % of the value plus a floor by kind."""
    floor = np.array([0.05, 0.005, 0.005, 0.005, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3,
                      0.05, 0.05, 0.005])
    return 0.3 * np.abs(theta_prior) + np.tile(floor, n)


def consistent(base: BaseParameters, theta_b, sigma_b, theta_prior, n):
    """The physically consistent theta closest to the prior reproducing theta_b / sigma_b."""
    s = _scales(theta_prior, n)
    x0 = []
    for i in range(n):
        x0 += list(_logchol_of(theta_prior[N_PER_JOINT * i:N_PER_JOINT * i + 10]))
        x0 += list(np.maximum(theta_prior[N_PER_JOINT * i + 10:N_PER_JOINT * (i + 1)], 0.0))
    x0 = np.array(x0)
    lo = np.full(x0.size, -np.inf)
    for i in range(n):
        lo[N_PER_JOINT * i + 10:N_PER_JOINT * (i + 1)] = 0.0

    def theta_of_x(x):
        X = x.reshape(n, N_PER_JOINT)
        return np.concatenate([_theta_of_logchol(X[:, :10]), X[:, 10:]], axis=1).ravel()

    A = np.vstack([CONSISTENCY_WEIGHT * base.K / sigma_b[:, None], np.diag(1.0 / s)])
    tgt = np.concatenate([CONSISTENCY_WEIGHT * theta_b / sigma_b, theta_prior / s])

    def resid(x):
        return A @ theta_of_x(x) - tgt

    def jac(x):
        """A dtheta/dx; dtheta/dx is block diagonal (13 x 13 per link), by central
        differences of the vectorised map, one parameter of every link at a time."""
        X = x.reshape(n, N_PER_JOINT)
        D = np.zeros((N_PER_JOINT * n, N_PER_JOINT * n))
        for k in range(10):
            h = 1e-6 * max(1.0, float(np.abs(X[:, k]).max()))
            Xp, Xm = X[:, :10].copy(), X[:, :10].copy()
            Xp[:, k] += h
            Xm[:, k] -= h
            d = (_theta_of_logchol(Xp) - _theta_of_logchol(Xm)) / (2 * h)   # n x 10
            for i in range(n):
                D[N_PER_JOINT * i:N_PER_JOINT * i + 10, N_PER_JOINT * i + k] = d[i]
        for i in range(n):
            for k in range(10, N_PER_JOINT):
                D[N_PER_JOINT * i + k, N_PER_JOINT * i + k] = 1.0
        return A @ D

    with np.errstate(over="ignore", invalid="ignore"):    # trial steps may overflow exp
        res = scipy.optimize.least_squares(resid, x0, jac=jac,
                                           bounds=(lo, np.full(x0.size, np.inf)),
                                           method="trf", x_scale="jac", max_nfev=200)
    th = theta_of_x(res.x)
    return th, float(np.max(np.abs(base.K @ th - theta_b) / sigma_b))


def fit(arm, logs, cutoff: float | None = None, parallel: bool = True,
        physical: bool = True, Yfun=None, base: BaseParameters | None = None,
        rows=None) -> ArmFit:
    """Identify the arm from excitation logs (ExcitationLog; validate = true ones only
    for the validation RMS) and, optionally, swing equations on the same theta
    (identification.arm_swings.SwingRow)."""
    Yfun = Yfun or regressor_function(arm)
    base = base or arm_base_parameters(arm, Yfun)
    n = arm.n
    train = [lg for lg in logs if not lg.validate]
    fc, bw = cutoff_for(train)
    fc = cutoff or fc
    coul = coulomb_column(arm)
    procs = [process(lg, Yfun, fc, parallel, coul) for lg in train]
    Y = np.concatenate([p.Y for p in procs])
    tau = np.concatenate([p.tau for p in procs])
    W = Y[..., base.independent]
    theta_prior = np.array(theta_of(arm))
    tb_prior = base.base_of(theta_prior)
    kappa = max(1.0, procs[0].rate / (2.0 * fc))
    if rows:
        th_free, sig_free, free, kept, cond, warnings, sig_j = _solve_with_swings(
            W, tau, n, kappa, rows, base, tb_prior)
    else:
        cond, kept, warnings = _weak_directions(W.reshape(-1, base.rank), base)
        free = [k for k in range(base.rank) if k not in kept]
        tau_free = tau - W[..., kept] @ tb_prior[kept] if kept else tau
        th_free, cov, sig_j, _ = _wls(W[..., free], tau_free, n)
        sig_free = np.sqrt(np.maximum(np.diag(cov) * kappa, 0.0))
    tb = tb_prior.copy()
    sig_b = np.full(base.rank, np.inf)
    tb[free] = th_free
    sig_b[free] = sig_free
    sig_b[kept] = np.maximum(np.abs(tb_prior[kept]), 1e-6) * 1e3
    sig_use = np.maximum(sig_b, 1e-9 * (np.abs(tb) + 1e-9))
    if physical:
        theta, repro = consistent(base, tb, sig_use, theta_prior, n)
    else:
        theta, repro = theta_prior.copy(), math.nan
    if physical and repro > 1.0:
        warnings.append(f"the physically consistent set reproduces the base parameters only "
                        f"within {repro:.2g} sigma (the data ask for a non-physical link)")
    out = ArmFit(FitStatus.POORLY_EXCITED if kept else FitStatus.OK, base, tb, sig_b, tb_prior,
                 kept, theta, theta_prior, sig_j, fc, bw, cond, repro,
                 int(W.shape[0] * n) + len(rows or ()), warnings, swing_rows=len(rows or ()))
    for lg in logs:
        if lg.validate:
            p = process(lg, Yfun, fc, parallel, coul)
            out.validation[lg.name] = {
                "prior": np.sqrt(np.mean((p.Y @ theta_prior - p.tau) ** 2, axis=0)),
                "identified": np.sqrt(np.mean((p.Y @ theta - p.tau) ** 2, axis=0))}
    return out


def identified_links(theta, n):
    """Per joint (mass, com, inertia about the COM, Dv, Cr, Ia) for derive.armwrite."""
    from ..regressor import link_of_theta
    out = []
    for i in range(n):
        k = N_PER_JOINT * i
        m, c, ic = link_of_theta(theta[k:k + 10])
        out.append((m, c, ic, float(theta[k + 10]), float(theta[k + 11]), float(theta[k + 12])))
    return out


__all__ = ["ArmFit", "FitStatus", "fit", "identified_links", "theta_names"]
