"""Target-impedance design and contact stability in continuous time (paper, section II.B,
eqs. 10-29), pure Python; the index of the functions and the reading of eq. 27 are in
runtime/tuning.py's docstring (runtime.tuning re-exports everything here).

Matrices are accepted as a scalar (1x1, or s*I when the size is known from M), n diagonal
values, n*n row-major values or nested rows; results are flat row-major lists (matrices)
or plain lists (vectors). The size n is taken from M.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

from . import linalg as la
from .errors import RuntimeConfigError


class InertiaShapingWarning(UserWarning):
    """A target inertia M the lagged acceleration feedback cannot render stably."""


def inertia_shaping_eigs(Lam, M, warn=True, stacklevel=2):
    """The eigenvalues of Lambda^-1 M (real: both symmetric, Lambda positive definite), for
    the arm's own task inertia Lambda (e.g. runtime.pose.apparent_inertia) and a target M
    (n x n, the symmetric part is used). Eq. 8 with acceleration feedback leaves
    J^T (Lambda - M) J qdd fed back through the lagged acceleration estimate; the
    paper's eq. 14 condition in n-D is that every eigenvalue lies in (0, 2) (M = Lambda:
    all 1, nothing fed back). Outside it the loop diverges; a warning
    (InertiaShapingWarning) names the eigenvalues when warn=True."""
    n, (Lf, Mf) = as_matrices(Lam, M, names=("Lambda", "M"))
    Li = la.sym_func(la.symmetric_part(Lf, n), n, lambda x: x ** -0.5, name="Lambda")
    S = la.matmul(la.matmul(Li, la.symmetric_part(Mf, n), n), Li, n)
    w = sorted(la.sym_eig(la.symmetric_part(S, n), n)[0])
    if warn and not (w[0] > 0.0 and w[-1] < 2.0):
        warnings.warn(f"the target inertia M gives eig(Lambda^-1 M) = "
                      f"[{', '.join(f'{x:.3g}' for x in w)}], outside (0, 2): with the "
                      f"acceleration feedback this loop is unstable (take M between 0 and "
                      f"2 Lambda, e.g. 0.5 * runtime.pose.apparent_inertia(model, q))",
                      InertiaShapingWarning, stacklevel=stacklevel)
    return w


def as_matrices(M, *others, names=None):
    """(n, [M and the others as flat n x n lists]); the size n is M's."""
    Mf, n = la.as_matrix("M" if names is None else names[0], M)
    outs = [Mf]
    for i, X in enumerate(others):
        nm = names[i + 1] if names else f"argument {i + 2}"
        outs.append(la.as_matrix(nm, X, n)[0])
    return n, outs


def as_vector(name, v, n):
    """v as n floats (a scalar is broadcast)."""
    return la.as_vector(name, v, n, broadcast=True)


def check_spd(name, A, n):
    """RuntimeConfigError unless the symmetric part of A (n x n) is positive definite."""
    w, _ = la.sym_eig(la.symmetric_part(A, n), n)
    if min(w) <= 0:
        raise RuntimeConfigError(f"{name} must be positive definite (eigenvalues {w})")


# ----------------------------------------------------------------------------- eqs. 10-14
def critical_damping(M, K):
    """B satisfying eq. 13, (M^-1 B)^2 = 4 M^-1 K, for symmetric M > 0 and K >= 0.

    Diagonal: B_i = 2 sqrt(M_i K_i). General: B = 2 M^(1/2) (M^(-1/2) K M^(-1/2))^(1/2) M^(1/2),
    the unique symmetric solution with M^-1 B similar to a non-negative diagonal."""
    n, (Mf, Kf) = as_matrices(M, K, names=("M", "K"))
    check_spd("M", Mf, n)
    if la.is_diagonal(Mf, n) and la.is_diagonal(Kf, n):
        out = [0.0] * (n * n)
        for i in range(n):
            m, k = Mf[n * i + i], Kf[n * i + i]
            if k < 0:
                raise RuntimeConfigError(f"K[{i}] = {k} < 0: no real critically damped B")
            out[n * i + i] = 2.0 * math.sqrt(m * k)
        return out
    if not (la.is_symmetric(Mf, n) and la.is_symmetric(Kf, n)):
        raise RuntimeConfigError("critical_damping needs symmetric M and K")
    Mh = la.sqrt_spd(Mf, n, "M")
    Mih = la.inverse(Mh, n, "M^(1/2)")
    S = la.sqrt_spd(la.matmul(la.matmul(Mih, Kf, n), Mih, n), n, "M^(-1/2) K M^(-1/2)")
    return la.scale(la.matmul(la.matmul(Mh, S, n), Mh, n), 2.0)


def critical_roots(M, B):
    """Eq. 14: the roots of |s I + M^-1 B / 2| = 0, i.e. s = -eig(M^-1 B)/2, each a
    double root of the critically damped eq. 10. Returns a sorted list (complex when
    M^-1 B has complex eigenvalues)."""
    n, (Mf, Bf) = as_matrices(M, B, names=("M", "B"))
    A = la.matmul(la.inverse(Mf, n, "M"), Bf, n)
    if la.is_diagonal(A, n):
        ev = [complex(x) for x in la.diag(A, n)]
    elif la.is_symmetric(Mf, n) and la.is_symmetric(Bf, n):
        check_spd("M", Mf, n)
        Mih = la.inverse(la.sqrt_spd(Mf, n, "M"), n, "M^(1/2)")
        ev = [complex(x) for x in la.sym_eig(la.matmul(la.matmul(Mih, Bf, n), Mih, n), n)[0]]
    else:
        ev = la.eigvals_general(A, n)
    return sorted((-0.5 * e for e in ev), key=lambda z: (z.real, z.imag))


def characteristic_roots(M, B, K):
    """The 2n roots of det(M s^2 + B s + K) = 0 (eq. 10 with any gains, eq. 22 with M'' ...).

    Diagonal gains give the closed form per axis, s = (-b +- sqrt(b^2 - 4 m k)) / 2m;
    otherwise the determinant polynomial is expanded and solved (Aberth iteration)."""
    n, (Mf, Bf, Kf) = as_matrices(M, B, K, names=("M", "B", "K"))
    if all(la.is_diagonal(X, n) for X in (Mf, Bf, Kf)):
        roots = []
        for i in range(n):
            m, b, k = Mf[n * i + i], Bf[n * i + i], Kf[n * i + i]
            roots.extend(la.poly_roots([k, b, m]))
    else:
        P = [[Kf[i], Bf[i], Mf[i]] for i in range(n * n)]
        roots = la.poly_roots(la.det_poly_matrix(P, n))
    return sorted((complex(z) for z in roots), key=lambda z: (z.real, z.imag))


def is_critically_damped(M, B, K, rtol=1e-9):
    """Whether eq. 13 holds: |(M^-1 B)^2 - 4 M^-1 K| <= rtol * max(|4 M^-1 K|, |(M^-1 B)^2|)."""
    n, (Mf, Bf, Kf) = as_matrices(M, B, K, names=("M", "B", "K"))
    Mi = la.inverse(Mf, n, "M")
    A = la.matmul(Mi, Bf, n)
    lhs = la.matmul(A, A, n)
    rhs = la.scale(la.matmul(Mi, Kf, n), 4.0)
    err = max(abs(a - b) for a, b in zip(lhs, rhs))
    ref = max(max(abs(x) for x in lhs), max(abs(x) for x in rhs), 1e-300)
    return err <= rtol * ref


# ----------------------------------------------------------------------------- eqs. 15-22
def combined(M, B, K, Mo, Bo, Ko):
    """Eq. 19: (M'', B'', K'') = (M + M', B + B', K + K')."""
    n, (Mf, Bf, Kf, Mof, Bof, Kof) = as_matrices(M, B, K, Mo, Bo, Ko,
                                           names=("M", "B", "K", "M'", "B'", "K'"))
    return la.add(Mf, Mof), la.add(Bf, Bof), la.add(Kf, Kof)


def unified_motion(M, B, K, Mo, Bo, Ko, X0, Xd0, Xdd0, X1, Xd1, Xdd1):
    """Eq. 18: Xe = K''^-1 (K X0 + K' X1), Xde = B''^-1 (B Xd0 + B' Xd1),
    Xdde = M''^-1 (M Xdd0 + M' Xdd1). Returns (Xe, Xde, Xdde)."""
    n, (Mf, Bf, Kf, Mof, Bof, Kof) = as_matrices(M, B, K, Mo, Bo, Ko,
                                           names=("M", "B", "K", "M'", "B'", "K'"))
    v = [as_vector(nm, x, n) for nm, x in (("X0", X0), ("Xd0", Xd0), ("Xdd0", Xdd0),
                                      ("X1", X1), ("Xd1", Xd1), ("Xdd1", Xdd1))]
    X0, Xd0, Xdd0, X1, Xd1, Xdd1 = v

    def mix(A, Ao, a, b, name):
        rhs = la.add(la.matvec(A, a, n), la.matvec(Ao, b, n))
        return la.solve(la.add(A, Ao), rhs, n, name)

    return (mix(Kf, Kof, X0, X1, "K + K'"), mix(Bf, Bof, Xd0, Xd1, "B + B'"),
            mix(Mf, Mof, Xdd0, Xdd1, "M + M'"))


@dataclass
class ContactStability:
    stable: bool                     # all roots of eq. 22 in the open left half plane
    roots: list                      # 2n complex roots of det(M'' s^2 + B'' s + K'') = 0
    max_real_part: float
    damping_ratio: list | None       # per axis, for diagonal whole-system gains
    M2: list = field(repr=False, default=None)
    B2: list = field(repr=False, default=None)
    K2: list = field(repr=False, default=None)

    def __str__(self):
        s = "stable" if self.stable else "UNSTABLE"
        return f"contact {s}: max Re(s) = {self.max_real_part:.6g}, roots = {self.roots}"


def contact_stability(M, B, K, Mo, Bo, Ko):
    """Whether the arm with target (M, B, K) in contact with an object (M', B', K') is
    asymptotically stable (eq. 22: all roots of det(M'' s^2 + B'' s + K'') = 0 have Re < 0).

    A whole-system inertia M'' that is not positive definite is reported unstable (the
    contact dynamics are then not a proper second-order system)."""
    n, (Mf,) = as_matrices(M)
    M2, B2, K2 = combined(M, B, K, Mo, Bo, Ko)
    w, _ = la.sym_eig(la.symmetric_part(M2, n), n)
    roots = characteristic_roots(M2, B2, K2)
    if min(w) <= 0:
        return ContactStability(False, roots, math.inf, None, M2, B2, K2)
    mr = max(z.real for z in roots)
    scale = max(abs(z) for z in roots) or 1.0
    zeta = None
    if all(la.is_diagonal(X, n) for X in (M2, B2, K2)):
        zeta = [(B2[n * i + i] / (2.0 * math.sqrt(M2[n * i + i] * K2[n * i + i]))
                 if K2[n * i + i] > 0 else math.inf) for i in range(n)]
    return ContactStability(mr < -1e-12 * scale, roots, mr, zeta, M2, B2, K2)


@dataclass
class ObjectImpedance:
    M: list            # M'_i per axis (None where not observable)
    B: list
    K: list
    observable: dict   # {"M": [bool]*n, "B": [...], "K": [...]}


def estimate_object_impedance(M, B, K, X0, Xd0, Xdd0, Xe, Xde, Xdde, X1, Xd1, Xdd1, eps=1e-9):
    """Eqs. 23-26: diagonal object impedance from the measured unified motion.

    M_i = [M (Xdde - Xdd0)]_i, and M'_i = M_i / (xdd1_i - xdde_i) (likewise B', K').
    Where |x1_i - xe_i| <= eps * max(1, |x1_i|) the axis is not observable (the object's
    motion does not differ from the unified motion) and the estimate is None."""
    n, (Mf, Bf, Kf) = as_matrices(M, B, K, names=("M", "B", "K"))
    names = ("X0", "Xd0", "Xdd0", "Xe", "Xde", "Xdde", "X1", "Xd1", "Xdd1")
    vals = [as_vector(nm, x, n) for nm, x in zip(names, (X0, Xd0, Xdd0, Xe, Xde, Xdde, X1, Xd1, Xdd1))]
    X0, Xd0, Xdd0, Xe, Xde, Xdde, X1, Xd1, Xdd1 = vals
    out = {}
    obs = {}
    for key, A, e, r, o in (("M", Mf, Xdde, Xdd0, Xdd1), ("B", Bf, Xde, Xd0, Xd1),
                            ("K", Kf, Xe, X0, X1)):
        num = la.matvec(A, la.sub(e, r), n)               # eq. 25
        est, ok = [], []
        for i in range(n):
            den = o[i] - e[i]
            if abs(den) <= eps * max(1.0, abs(o[i])):
                est.append(None)
                ok.append(False)
            else:
                est.append(num[i] / den)                   # eq. 26
                ok.append(True)
        out[key], obs[key] = est, ok
    return ObjectImpedance(out["M"], out["B"], out["K"], obs)


@dataclass
class Retune:
    M: list            # flat n x n target inertia
    B: list
    K: list
    feasible: bool     # False when a gain had to be clamped at 0 (target not reachable)
    roots: list        # roots of the resulting whole system (eq. 22)
    notes: list


def object_diagonal(name, Mo, n):
    """The diagonal of an object gain (eq. 26 estimates diagonal objects only)."""
    A, _ = la.as_matrix(name, Mo, n)
    if not la.is_diagonal(A, n):
        raise RuntimeConfigError(f"{name} must be diagonal (eq. 26 estimates diagonal objects)")
    return la.diag(A, n)


def retune_critical(M, K, Mo, Bo, Ko, B_min=0.0):
    """Eq. 27* (see module doc): keep the target M and K, choose the target B so the whole
    system (M'', B'', K'') is critically damped: B_i = 2 sqrt(M''_i K''_i) - B'_i.

    When the object alone already damps more than that (B_i < B_min) B_i is clamped to B_min
    and `feasible` is False (the whole system is then over-damped, still stable)."""
    n, (Mf, Kf) = as_matrices(M, K, names=("M", "K"))
    if not (la.is_diagonal(Mf, n) and la.is_diagonal(Kf, n)):
        raise RuntimeConfigError("retune_critical works per axis: M and K must be diagonal")
    mo, bo, ko = (object_diagonal(nm, X, n) for nm, X in (("M'", Mo), ("B'", Bo), ("K'", Ko)))
    B = [0.0] * (n * n)
    feasible = True
    notes = []
    for i in range(n):
        m2 = Mf[n * i + i] + mo[i]
        k2 = Kf[n * i + i] + ko[i]
        if m2 <= 0 or k2 < 0:
            raise RuntimeConfigError(f"axis {i}: M'' = {m2}, K'' = {k2}; no critical damping exists")
        b = 2.0 * math.sqrt(m2 * k2) - bo[i]
        if b < B_min:
            notes.append(f"axis {i}: B = {b:.6g} < B_min = {B_min}; clamped (over-damped contact)")
            b = B_min
            feasible = False
        B[n * i + i] = b
    roots = characteristic_roots(*combined(Mf, B, Kf, mo, bo, ko))
    return Retune(list(Mf), B, list(Kf), feasible, roots, notes)



def retune_for_root(M, Mo, Bo, Ko, s, K_min=0.0, B_min=0.0):
    """Eqs. 27*-28*: keep the target M, put the whole system's double root at s < 0 per axis
    (a scalar or n values): K_i = s_i^2 M''_i - K'_i, B_i = -2 s_i M''_i - B'_i.

    Gains below K_min / B_min are clamped and `feasible` is False (the object alone is
    stiffer or more damped than the requested root allows)."""
    n, (Mf,) = as_matrices(M)
    if not la.is_diagonal(Mf, n):
        raise RuntimeConfigError("retune_for_root works per axis: M must be diagonal")
    mo, bo, ko = (object_diagonal(nm, X, n) for nm, X in (("M'", Mo), ("B'", Bo), ("K'", Ko)))
    sv = as_vector("s", s, n)
    if any(x >= 0 for x in sv):
        raise RuntimeConfigError(f"the requested root s must be negative (eq. 28), got {s!r}")
    B = [0.0] * (n * n)
    K = [0.0] * (n * n)
    feasible = True
    notes = []
    for i in range(n):
        m2 = Mf[n * i + i] + mo[i]
        k = sv[i] * sv[i] * m2 - ko[i]
        b = -2.0 * sv[i] * m2 - bo[i]
        if k < K_min:
            notes.append(f"axis {i}: K = {k:.6g} < K_min; clamped")
            k, feasible = K_min, False
        if b < B_min:
            notes.append(f"axis {i}: B = {b:.6g} < B_min; clamped")
            b, feasible = B_min, False
        K[n * i + i] = k
        B[n * i + i] = b
    roots = characteristic_roots(*combined(Mf, B, K, mo, bo, ko))
    return Retune(list(Mf), B, K, feasible, roots, notes)


def error_zeroing_force(M, B, K, Mo, Bo, Ko, X, Xd, Xdd, X0, Xd0, Xdd0, X1, Xd1, Xdd1):
    """Eq. 29: F_a = M (Xdd - Xdd0) + B (Xd - Xd0) + K (X - X0)
                     + M' (Xdd - Xdd1) + B' (Xd - Xd1) + K' (X - X1).

    The target-impedance force plus the object's reaction (minus eq. 15's Fe), so that the
    error e = X - X0 obeys eq. 10 (and converges to 0) while in contact."""
    n, (Mf, Bf, Kf, Mof, Bof, Kof) = as_matrices(M, B, K, Mo, Bo, Ko,
                                           names=("M", "B", "K", "M'", "B'", "K'"))
    names = ("X", "Xd", "Xdd", "X0", "Xd0", "Xdd0", "X1", "Xd1", "Xdd1")
    X, Xd, Xdd, X0, Xd0, Xdd0, X1, Xd1, Xdd1 = (
        as_vector(nm, v, n) for nm, v in zip(names, (X, Xd, Xdd, X0, Xd0, Xdd0, X1, Xd1, Xdd1)))
    F = [0.0] * n
    for A, a, b in ((Mf, Xdd, Xdd0), (Bf, Xd, Xd0), (Kf, X, X0),
                    (Mof, Xdd, Xdd1), (Bof, Xd, Xd1), (Kof, X, X1)):
        F = la.add(F, la.matvec(A, la.sub(a, b), n))
    return F


