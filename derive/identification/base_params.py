"""Base (identifiable) parameters of the whole-arm regressor, found numerically.

The columns of the stacked regressor W (tau = Y theta at many random states) are linearly
dependent: some parameters never act (the base link's masses about a vertical axis), others
act only in fixed combinations. QR with column pivoting of W gives the rank r, an
independent set of r columns (theta_1) and the combinations

    theta_b = theta_1 + beta theta_2,    W theta = W_1 theta_b,

with beta = R_11^-1 R_12. Entries of beta below BETA_TOL are exactly zero in theory (they
come out at rounding level) and are dropped, as are columns that are zero at every state
(parameters with no effect). Everything is numeric; `combination(k)` writes one base
parameter as text, e.g. "izz_shoulder + 0.180625*m_elbow + ...".
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from ..regressor import theta_names

#: relative tolerance on |R_kk| / |R_00| for the numerical rank
RANK_TOL = 1e-9
#: |beta| below this is a rounding-level zero
BETA_TOL = 1e-9


@dataclass
class BaseParameters:
    """theta_b = K theta (K: r x p). `independent`: indices of theta_1 (in base order),
    `dependent`: of theta_2, `beta`: r x len(dependent), `unidentifiable`: indices whose
    column is zero at every state (no effect on any torque)."""
    names: list                  # theta names (p)
    independent: list
    dependent: list
    beta: np.ndarray
    unidentifiable: list
    rank: int
    condition: float             # condition number of the column-scaled W_1 on the states
    K: np.ndarray = field(repr=False, default=None)
    #: RMS of every base column over those states: the scale of a column under typical
    #: motion within the limits (arm_fit's weak-excitation test scales by it)
    column_rms: np.ndarray = field(repr=False, default=None)

    def __post_init__(self):
        p, r = len(self.names), self.rank
        K = np.zeros((r, p))
        K[np.arange(r), self.independent] = 1.0
        if self.dependent:
            K[:, self.dependent] = self.beta
        self.K = K

    def base_of(self, theta) -> np.ndarray:
        """theta_b of a full parameter vector."""
        return self.K @ np.asarray(theta, float)

    def columns(self, Y) -> np.ndarray:
        """The base regressor: the independent columns of Y (rows: joints x samples)."""
        return np.asarray(Y)[..., self.independent]

    def base_names(self) -> list[str]:
        return [f"theta_b{k + 1}" for k in range(self.rank)]

    def combination(self, k: int, digits: int = 6) -> str:
        """Base parameter k as text: its leading parameter plus the dependent ones."""
        terms = [self.names[self.independent[k]]]
        for c, j in sorted(zip(self.beta[k], self.dependent), key=lambda t: t[1]):
            if c == 0.0:
                continue
            sign = "-" if c < 0 else "+"
            terms.append(f" {sign} " + (self.names[j] if math.isclose(abs(c), 1.0, rel_tol=1e-9)
                                         else f"{_coefficient(abs(c), digits)}*{self.names[j]}"))
        return terms[0] + "".join(terms[1:])

    def report(self) -> list[str]:
        """One line per base parameter, then the parameters that cannot be identified."""
        out = [f"{self.rank} base parameters of {len(self.names)} "
               f"(condition number {self.condition:.3g} on random states)"]
        w = len(str(self.rank))
        for k in range(self.rank):
            out.append(f"  theta_b{k + 1:<{w}} = {self.combination(k)}")
        if self.unidentifiable:
            out.append("no effect on any torque (not identifiable, keep their prior values): "
                       + ", ".join(self.names[j] for j in self.unidentifiable))
        only = [self.names[j] for j in self.dependent if j not in self.unidentifiable]
        if only:
            out.append("identifiable only in the combinations above: " + ", ".join(only))
        return out


def _coefficient(a: float, digits: int) -> str:
    """a as text; a square of a short length (0.180625 = 0.425^2) is written as one."""
    r = math.sqrt(a)
    short = round(r, 5)
    if short > 0 and abs(short - r) <= 1e-9 * r and len(f"{short:g}") < len(f"{a:.{digits}g}"):
        return f"{short:g}^2"
    return f"{a:.{digits}g}"


def random_states(arm, count: int, seed: int = 0, limits=None):
    """(q, qd, qdd), each count x n: q uniform within the position limits (default
    [-pi, pi]), qd in +-3 rad/s, qdd in +-10 rad/s^2."""
    rng = np.random.default_rng(seed)
    n = arm.n
    lo, hi = (np.full(n, -math.pi), np.full(n, math.pi)) if limits is None else limits
    q = rng.uniform(lo, hi, (count, n))
    return q, rng.uniform(-3, 3, (count, n)), rng.uniform(-10, 10, (count, n))


def stacked(Yfun, q, qd, qdd) -> np.ndarray:
    """Y at every sample, stacked: (samples * n) x p, sample-major (rows n*s .. n*s+n-1)."""
    N, n = q.shape
    F = Yfun.map(N)
    Y = F(q.T, qd.T, qdd.T).full()          # n x (p * N), blocks of p columns
    p = Y.shape[1] // N
    return Y.reshape(n, N, p).transpose(1, 0, 2).reshape(N * n, p)


def base_parameters(names, W) -> BaseParameters:
    """Base parameters of a stacked regressor W (rows: samples x joints, columns: theta)."""
    W = np.asarray(W, float)
    norms = np.linalg.norm(W, axis=0)
    scale = norms.max() if norms.size else 1.0
    zero = [j for j in range(W.shape[1]) if norms[j] <= 1e-12 * scale]
    live = [j for j in range(W.shape[1]) if j not in zero]
    Wl = W[:, live]
    _, R, piv = scipy.linalg.qr(Wl, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    r = int(np.sum(d > RANK_TOL * d[0]))
    beta = scipy.linalg.solve_triangular(R[:r, :r], R[:r, r:])
    beta[np.abs(beta) < BETA_TOL] = 0.0
    ind = [live[k] for k in piv[:r]]
    dep = [live[k] for k in piv[r:]]
    # keep the independent set in theta order (easier to read), permuting beta's rows
    order = np.argsort(ind)
    ind = [ind[k] for k in order]
    beta = beta[order]
    dep_all = dep + zero
    beta_all = np.hstack([beta, np.zeros((r, len(zero)))]) if zero else beta
    Wb = W[:, ind]
    cs = np.linalg.norm(Wb, axis=0)
    sv = np.linalg.svd(Wb / cs, compute_uv=False)
    return BaseParameters(list(names), ind, dep_all, beta_all, zero, r,
                          float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf,
                          column_rms=cs / math.sqrt(max(Wb.shape[0], 1)))


def arm_base_parameters(arm, Yfun=None, count: int = 400, seed: int = 0,
                        limits=None) -> BaseParameters:
    """The arm's base parameters from `count` random states (see random_states)."""
    from ..regressor import regressor_function
    Yfun = Yfun or regressor_function(arm)
    W = stacked(Yfun, *random_states(arm, count, seed, limits))
    return base_parameters(theta_names(arm), W)
