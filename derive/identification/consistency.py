"""Physical consistency of the identified parameters (pseudo-inertia, log-Cholesky).

A link's 10 inertial base parameters are consistent when its 4x4 pseudo-inertia is
positive definite (mass > 0, inertia about the COM positive definite with the triangle
inequality; Wensing, Kim & Slotine 2017); friction and rotor inertia must be >= 0.
`make_consistent` moves an inconsistent solution to the nearest consistent one in the
campaign's own information metric.
"""
from __future__ import annotations

import numpy as np

from .. import inertia
from ..inertia import LinkVector
from .model import NP
from .solve import Solution, weighted_system

# ---------------------------------------------------------------- physical consistency
CONSISTENCY_MARGIN = 1e-3   # J(theta) >= this x J(prior): a strict, printable margin

def pseudo_inertia(th13):
    """4x4 pseudo-inertia (derive.inertia) of one link's base parameters (origin form)."""
    return inertia.pseudo_inertia(th13[LinkVector.MASS], th13[LinkVector.FIRST],
                                  th13[LinkVector.INERTIA])

def inconsistent_links(arm, theta, J0=None):
    """Indices of links whose parameters are not physically consistent: pseudo-inertia not
    positive definite (mass, inertia, triangle inequality), or Dv, Cr, Ia < 0."""
    bad = []
    for i in range(arm.n):
        t = theta[NP * i:NP * (i + 1)]
        J = pseudo_inertia(t)
        if J0 is not None:
            J = J - CONSISTENCY_MARGIN * J0[i]
        if np.linalg.eigvalsh(J)[0] <= 0 or min(t[10], t[11], t[12]) < 0:
            bad.append(i)
    return bad

def _pseudo_basis():
    """E_k (4x4) with J = sum_k theta_k E_k over the 10 inertial base parameters."""
    E = []
    for k in range(10):
        t = np.zeros(10)
        t[k] = 1.0
        E.append(pseudo_inertia(t))
    return np.array(E)

def make_consistent(arm, rows, sol: Solution, eps=1e-4) -> tuple[Solution, list]:
    """The nearest physically consistent parameters to the campaign's solution, in the
    campaign's own information metric.

    Minimises |R (x - x_sol)|^2 with R^T R = A^T A + eps 1, in the scaled coordinates
    x = theta / scale (A: the weighted, scaled equations of the swings), so that the
    combinations the swings determine stay where they put them and the directions no swing
    determines move only as far as consistency needs. Each inconsistent link is
    parametrised so that it cannot be anything but consistent: the log-Cholesky factor L of
    its pseudo-inertia, J = L L^T + CONSISTENCY_MARGIN J_prior (mass > 0, inertia positive
    definite with the triangle inequality, for any L), and Dv, Cr, Ia = s^2 >= 0; scipy
    least_squares (trf) with the analytic Jacobian. The other links are not touched.
    Returns (solution, indices of links moved); the solution is unchanged when it is
    consistent already."""
    from scipy.optimize import least_squares
    J0 = [pseudo_inertia(sol.prior[NP * i:NP * (i + 1)]) for i in range(arm.n)]
    bad = inconsistent_links(arm, sol.theta, J0)
    if not bad:
        return sol, []
    S = sol.scale
    P = len(S)
    A = weighted_system(rows, S)[0] if rows else np.zeros((0, P))
    _, sv, Vt = np.linalg.svd(A, full_matrices=True) if rows else (None, np.zeros(0), np.eye(P))
    lam = np.zeros(P)
    lam[:len(sv)] = sv ** 2
    R = np.sqrt(lam + eps)[:, None] * Vt        # R^T R = A^T A + eps 1
    xu = sol.theta / S
    tril = np.tril_indices(4)
    E = _pseudo_basis().reshape(10, 16)          # J = theta_10 . E
    Einv = np.linalg.pinv(E)                     # theta_10 = vec(J) . Einv

    def unpack(phi):
        th = sol.theta.copy()
        dth = np.zeros((P, len(phi)))
        for n, i in enumerate(bad):
            p = phi[NP * n:NP * (n + 1)]
            b = NP * i
            L = np.zeros((4, 4))
            L[tril] = p[:10]
            dl = np.diag(L).copy()
            L[np.diag_indices(4)] = np.exp(dl)
            J = L @ L.T + CONSISTENCY_MARGIN * J0[i]
            th[b:b + 10] = J.reshape(16) @ Einv
            for k, (r_, c_) in enumerate(zip(*tril)):
                Ek = np.zeros((4, 4))
                Ek[r_, c_] = L[r_, c_] if r_ == c_ else 1.0     # d L / d p_k
                dJ = Ek @ L.T + L @ Ek.T
                dth[b:b + 10, NP * n + k] = dJ.reshape(16) @ Einv
            th[b + 10:b + 13] = p[10:13] ** 2
            for m in range(3):
                dth[b + 10 + m, NP * n + 10 + m] = 2 * p[10 + m]
        return th, dth

    def pack():
        phi = np.zeros(NP * len(bad))
        for n, i in enumerate(bad):
            b = NP * i
            J = pseudo_inertia(sol.theta[b:b + NP]) - CONSISTENCY_MARGIN * J0[i]
            w, V = np.linalg.eigh(0.5 * (J + J.T))
            J = (V * np.maximum(w, 1e-6 * max(w[-1], 1e-300))) @ V.T
            L = np.linalg.cholesky(J)
            L[np.diag_indices(4)] = np.log(np.diag(L))
            phi[NP * n:NP * n + 10] = L[tril]
            phi[NP * n + 10:NP * n + 13] = np.sqrt(np.maximum(sol.theta[b + 10:b + 13], 0.0))
        return phi

    def fun(phi):
        th, _ = unpack(phi)
        return R @ (th / S - xu)

    def jac(phi):
        _, dth = unpack(phi)
        return R @ (dth / S[:, None])
    res = least_squares(fun, pack(), jac=jac, method="trf", xtol=1e-12, ftol=1e-12,
                        gtol=1e-12, max_nfev=300)
    theta, _ = unpack(res.x)
    moved = [i for i in range(arm.n)
             if np.any(np.abs(theta[NP * i:NP * (i + 1)] - sol.theta[NP * i:NP * (i + 1)])
                       > 1e-9 * S[NP * i:NP * (i + 1)])]
    out = Solution(theta, sol.cov, sol.prior, sol.scale, sol.status, sol.sigma, sol.rank,
                   sol.n_rows, sol.names, sol.sv, sol.basis, theta_free=sol.theta.copy())
    dx = theta / S - xu
    out.consistency = {"links": [arm.joints[i].name for i in bad],
                       "moved": [arm.joints[i].name for i in moved],
                       "data_chi2": float(np.sum((A @ dx) ** 2)), "nfev": int(res.nfev)}
    return out, moved
