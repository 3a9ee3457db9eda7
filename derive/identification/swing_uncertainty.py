"""Honest uncertainties of a swing's output-error fit: a Newey-West sandwich for the
correlated residual, a split-halves model-mismatch term and the integrator's frequency bias
(identification.fit)."""
from __future__ import annotations

import math

import numpy as np

#: RK4 steps per natural period of the fitter's integrator (identification.fit)
STEPS_PER_CYCLE = 64
SPLIT_TIE = 0.02
# relative 1-sigma floor of a (and k): the RK4 frequency error 2 (w h)^4 / 120 (1.5e-6 at 64
# steps per period) plus the cubic-Hermite output, 1.5e-6 in all (the coverage bench)
INTEGRATOR_REL = max(2 * (2 * math.pi / STEPS_PER_CYCLE) ** 4 / 120, 1.5e-6)


def inv_or_pinv(M):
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
    Ainv = inv_or_pinv(A)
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
            Ahi = inv_or_pinv(Ah)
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
