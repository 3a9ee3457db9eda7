"""The campaign's linear system: weighted rows, the scaled SVD solve, the Solution.

Each row is one linear equation phi . theta = b in the 13-per-link base parameters
(identification.model) with its own 1-sigma and the shared measurements it depends on
(an added mass and its position enter all rows of their log). Parameters are scaled by
characteristic sizes from the prior; the SVD of the whitened, scaled matrix gives the
directions the campaign determines (posterior std below DETERMINED_STD of the scale), and
the solution moves the prior only along them (minimum-norm update).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .estimates import Status, classify
from .model import NP, THETA_NAMES

DETERMINED_STD = 0.05       # a direction is determined when its std < 5% of the parameter scale
PRIOR_REL_SIGMA = 0.3       # the prior's (CAD) 1-sigma, relative to the parameter scale

@dataclass
class Row:
    phi: np.ndarray
    b: float
    sigma: float            # independent (per-row) 1-sigma of b
    what: str
    sens: dict = field(default_factory=dict)   # shared measurement -> change of b at +1 sigma

@dataclass
class Solution:
    theta: np.ndarray
    cov: np.ndarray
    prior: np.ndarray
    scale: np.ndarray
    status: list            # per parameter: Status.IDENTIFIED, COMBINATION or PRIOR
    sigma: np.ndarray       # per parameter, nan unless identified
    rank: int
    n_rows: int
    names: list             # "joint.param"
    sv: np.ndarray
    basis: np.ndarray       # determined directions (scaled coordinates), columns
    consistency: dict | None = None   # set by make_consistent when it moved links
    theta_free: np.ndarray | None = None   # the solution before make_consistent

    def cov_with_prior(self, rel=None):
        """Covariance that also holds the prior's uncertainty (rel x the parameter scale,
        PRIOR_REL_SIGMA by default) along the directions no swing determines."""
        rel = PRIOR_REL_SIGMA if rel is None else rel
        P = len(self.theta)
        B = self.basis if self.rank else np.zeros((P, 0))
        Pn = np.eye(P) - B @ B.T
        return self.cov + rel ** 2 * Pn * np.outer(self.scale, self.scale)

def param_names(arm):
    """ "joint.parameter" of every base parameter (identification.model.THETA_NAMES)."""
    return [f"{j.name}.{p}" for j in arm.joints for p in THETA_NAMES]

def param_scale(arm, theta0):
    """Characteristic size of each base parameter, from the prior (the solve's scaling)."""
    s = np.zeros_like(theta0)
    for i, j in enumerate(arm.joints):
        b = NP * i
        m = max(theta0[b], 0.1)
        s[b] = m
        s[b + 1:b + 4] = np.maximum(np.abs(theta0[b + 1:b + 4]), m * 0.02)
        Iscale = max(float(np.max(np.abs(theta0[b + 4:b + 7]))), 1e-4)
        s[b + 4:b + 7] = np.maximum(np.abs(theta0[b + 4:b + 7]), 0.05 * Iscale)
        s[b + 7:b + 10] = 0.05 * Iscale
        s[b + 10] = max(theta0[b + 10], 0.01)
        s[b + 11] = max(theta0[b + 11], 0.01)
        s[b + 12] = max(theta0[b + 12], 1e-3)
    return s

def weighted_system(rows, S):
    """(A, b) of the equations whitened by their full covariance: each row's own sigma plus
    the shared measurements (an added mass and its position enter all rows of its log:
    C_b = diag(sigma^2) + sum_n s_n s_n^T, s_n = the change of b at +1 sigma of n);
    A = L^-1 Phi diag(S), b = L^-1 b with C_b = L L^T (generalised least squares)."""
    Phi = np.array([r.phi for r in rows]) * S
    bb = np.array([r.b for r in rows])
    sig = np.array([r.sigma for r in rows])
    keys = sorted({k for r in rows for k in r.sens})
    if not keys:
        return Phi / sig[:, None], bb / sig
    from scipy.linalg import cholesky, solve_triangular
    Sn = np.array([[r.sens.get(k, 0.0) for k in keys] for r in rows])
    C = np.diag(sig ** 2) + Sn @ Sn.T
    L = cholesky(C, lower=True)
    return solve_triangular(L, Phi, lower=True), solve_triangular(L, bb, lower=True)

def solve(arm, rows, theta0) -> Solution:
    """Minimum-norm update of the prior theta0 along the directions the rows determine."""
    S = param_scale(arm, theta0)
    names = param_names(arm)
    P = len(theta0)
    if not rows:
        return Solution(theta0.copy(), np.zeros((P, P)), theta0, S, [Status.PRIOR] * P,
                        np.full(P, np.nan), 0, 0, names, np.zeros(0), np.zeros((P, 0)))
    A, b = weighted_system(rows, S)
    U, sv, Vt = np.linalg.svd(A, full_matrices=False)
    r = int(np.sum(sv > 1.0 / DETERMINED_STD))
    Ur, sr, Vr = U[:, :r], sv[:r], Vt[:r].T
    x0 = theta0 / S
    dx = Vr @ ((Ur.T @ (b - A @ x0)) / sr)
    theta = (x0 + dx) * S
    Cx = (Vr / sr ** 2) @ Vr.T
    cov = Cx * np.outer(S, S)
    status, sig = [], np.full(P, np.nan)
    for k in range(P):
        st = classify(np.eye(P)[k], Vr, r)
        status.append(st)
        if st is Status.IDENTIFIED:
            sig[k] = math.sqrt(max(cov[k, k], 0.0))
    return Solution(theta, cov, theta0, S, status, sig, r, len(rows), names, sv, Vr)
