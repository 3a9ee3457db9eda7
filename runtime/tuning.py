"""Target-impedance design and contact stability (paper, section II.B), pure Python.

Matrices are accepted as a scalar (1x1, or s*I when the size is known from M), n diagonal
values, n*n row-major values or nested rows; results are flat row-major lists (matrices)
or plain lists (vectors). The size n is taken from M.

Free motion (eqs. 10-14)
    critical_damping(M, K)       B with (M^-1 B)^2 = 4 M^-1 K                      eq. 13
    critical_roots(M, B)         the double roots s = -eig(M^-1 B)/2              eq. 14
    inertia_shaping_eigs(L, M)   eig(Lambda^-1 M), stable with accel feedback in (0, 2)
    characteristic_roots(M,B,K)  roots of det(M s^2 + B s + K) = 0 (any gains)    eq. 10
    is_critically_damped(M,B,K)
Contact with an object (M', B', K') moving as X1(t) (eqs. 15-22)
    combined(M,B,K,Mo,Bo,Ko)     M'' = M + M', B'' = B + B', K'' = K + K'          eq. 19
    unified_motion(...)          (Xe, Xde, Xdde)                                  eq. 18
    contact_stability(...)       roots of eq. 22 and whether all Re(s) < 0
    estimate_object_impedance    M'_i, B'_i, K'_i from the unified motion        eqs. 23-26
    retune_critical, retune_for_root: target impedance for a critically damped
                                 whole system                                    eqs. 27-28
    error_zeroing_force          F_a of eq. 29
Discrete time
    loop_delay(T, fc, tc)        filter group delay + compute delay + T
    delay_damping_limit(m,T,fc,..)  largest B through the loop delay (ref. 24)
    retune_sampled(...)          eq. 27* capped at delay_damping_limit
    passivity_check(K, B, T, b)  Colgate & Schenkel: b > K T/2 + |B|, as a warning

Interpretation of eq. 27. As printed, (M'^-1 B')^2 = 4 M'^-1 K' constrains only the
object's own impedance, which the controller cannot change, so read literally it cannot
be "satisfied" by optimising the target impedance, which is what the sentence before it
asks for. The paper's stated goal is that "the whole system converges to the motion
(Xe) under critical damping", and the whole system is (M'', B'', K'') of eqs. 19-22.
We therefore read the primes of eqs. 27-28 as the double primes of the whole system:
    (M''^-1 B'')^2 = 4 M''^-1 K''      (27*)      |s + M''^-1 B''/2| = 0   (28*)
i.e. eq. 13 applied to eq. 22, solved for the target impedance with the estimated object:
retune_critical keeps M and K and sets B = 2 sqrt(M'' K'') - B' per axis;
retune_for_root places the double root at a chosen s < 0 (eq. 28*: "real parts
sufficiently large and negative"), keeping M: K = s^2 M'' - K', B = -2 s M'' - B'.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

from . import linalg as la
from .errors import RuntimeConfigError


class PassivityWarning(UserWarning):
    """A requested impedance and control period violate the discrete-time passivity bound."""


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
    n, (Lf, Mf) = _mats(Lam, M, names=("Lambda", "M"))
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


def _mats(M, *others, names=None):
    Mf, n = la.as_matrix("M" if names is None else names[0], M)
    outs = [Mf]
    for i, X in enumerate(others):
        nm = names[i + 1] if names else f"argument {i + 2}"
        outs.append(la.as_matrix(nm, X, n)[0])
    return n, outs


def _vec(name, v, n):
    return la.as_vector(name, v, n, broadcast=True)


def _check_spd(name, A, n):
    w, _ = la.sym_eig(la.symmetric_part(A, n), n)
    if min(w) <= 0:
        raise RuntimeConfigError(f"{name} must be positive definite (eigenvalues {w})")


# ----------------------------------------------------------------------------- eqs. 10-14
def critical_damping(M, K):
    """B satisfying eq. 13, (M^-1 B)^2 = 4 M^-1 K, for symmetric M > 0 and K >= 0.

    Diagonal: B_i = 2 sqrt(M_i K_i). General: B = 2 M^(1/2) (M^(-1/2) K M^(-1/2))^(1/2) M^(1/2),
    the unique symmetric solution with M^-1 B similar to a non-negative diagonal."""
    n, (Mf, Kf) = _mats(M, K, names=("M", "K"))
    _check_spd("M", Mf, n)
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
    n, (Mf, Bf) = _mats(M, B, names=("M", "B"))
    A = la.matmul(la.inverse(Mf, n, "M"), Bf, n)
    if la.is_diagonal(A, n):
        ev = [complex(x) for x in la.diag(A, n)]
    elif la.is_symmetric(Mf, n) and la.is_symmetric(Bf, n):
        _check_spd("M", Mf, n)
        Mih = la.inverse(la.sqrt_spd(Mf, n, "M"), n, "M^(1/2)")
        ev = [complex(x) for x in la.sym_eig(la.matmul(la.matmul(Mih, Bf, n), Mih, n), n)[0]]
    else:
        ev = la.eigvals_general(A, n)
    return sorted((-0.5 * e for e in ev), key=lambda z: (z.real, z.imag))


def characteristic_roots(M, B, K):
    """The 2n roots of det(M s^2 + B s + K) = 0 (eq. 10 with any gains, eq. 22 with M'' ...).

    Diagonal gains give the closed form per axis, s = (-b +- sqrt(b^2 - 4 m k)) / 2m;
    otherwise the determinant polynomial is expanded and solved (Aberth iteration)."""
    n, (Mf, Bf, Kf) = _mats(M, B, K, names=("M", "B", "K"))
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
    n, (Mf, Bf, Kf) = _mats(M, B, K, names=("M", "B", "K"))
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
    n, (Mf, Bf, Kf, Mof, Bof, Kof) = _mats(M, B, K, Mo, Bo, Ko,
                                           names=("M", "B", "K", "M'", "B'", "K'"))
    return la.add(Mf, Mof), la.add(Bf, Bof), la.add(Kf, Kof)


def unified_motion(M, B, K, Mo, Bo, Ko, X0, Xd0, Xdd0, X1, Xd1, Xdd1):
    """Eq. 18: Xe = K''^-1 (K X0 + K' X1), Xde = B''^-1 (B Xd0 + B' Xd1),
    Xdde = M''^-1 (M Xdd0 + M' Xdd1). Returns (Xe, Xde, Xdde)."""
    n, (Mf, Bf, Kf, Mof, Bof, Kof) = _mats(M, B, K, Mo, Bo, Ko,
                                           names=("M", "B", "K", "M'", "B'", "K'"))
    v = [_vec(nm, x, n) for nm, x in (("X0", X0), ("Xd0", Xd0), ("Xdd0", Xdd0),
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
    n, (Mf,) = _mats(M)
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
    n, (Mf, Bf, Kf) = _mats(M, B, K, names=("M", "B", "K"))
    names = ("X0", "Xd0", "Xdd0", "Xe", "Xde", "Xdde", "X1", "Xd1", "Xdd1")
    vals = [_vec(nm, x, n) for nm, x in zip(names, (X0, Xd0, Xdd0, Xe, Xde, Xdde, X1, Xd1, Xdd1))]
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


def _diag_object(name, Mo, n):
    A, _ = la.as_matrix(name, Mo, n)
    if not la.is_diagonal(A, n):
        raise RuntimeConfigError(f"{name} must be diagonal (eq. 26 estimates diagonal objects)")
    return la.diag(A, n)


def retune_critical(M, K, Mo, Bo, Ko, B_min=0.0):
    """Eq. 27* (see module doc): keep the target M and K, choose the target B so the whole
    system (M'', B'', K'') is critically damped: B_i = 2 sqrt(M''_i K''_i) - B'_i.

    When the object alone already damps more than that (B_i < B_min) B_i is clamped to B_min
    and `feasible` is False (the whole system is then over-damped, still stable)."""
    n, (Mf, Kf) = _mats(M, K, names=("M", "K"))
    if not (la.is_diagonal(Mf, n) and la.is_diagonal(Kf, n)):
        raise RuntimeConfigError("retune_critical works per axis: M and K must be diagonal")
    mo, bo, ko = (_diag_object(nm, X, n) for nm, X in (("M'", Mo), ("B'", Bo), ("K'", Ko)))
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


# ----------------------------------------------------------------------------- loop delay
# rad (30 deg) kept in reserve by delay_damping_limit (the stability map); the online
# unified strategy keeps 60 deg (config_rules.UNIFIED_PHASE_MARGIN, runtime.unified says why)
DELAY_BOUND_PHASE_MARGIN = math.pi / 6.0


def butterworth2_group_delay(cutoff_hz):
    """Low-frequency group delay of a 2nd-order Butterworth low-pass, s: sqrt(2) / (2 pi fc).

    (H(s) = wc^2 / (s^2 + sqrt(2) wc s + wc^2): -d(phase)/dw at w = 0 is sqrt(2)/wc.)
    5.63 ms at 40 Hz. math.inf (no filter) gives 0."""
    fc = float(cutoff_hz)
    if not fc > 0:
        raise RuntimeConfigError(f"filter cut-off must be a positive number of Hz, got {cutoff_hz!r}")
    return 0.0 if math.isinf(fc) else math.sqrt(2.0) / (2.0 * math.pi * fc)


def loop_delay(period, velocity_cutoff, compute_delay=None):
    """Total delay of the damping path of a sampled impedance loop, s:

        tau = tau_filter + tau_compute + T

    tau_filter: the velocity filter's group delay (butterworth2_group_delay(velocity_cutoff);
    math.inf = unfiltered); tau_compute: sample-to-torque delay (default one period T, a
    one-sample actuation delay as on the paper's hardware; 0 if the torque is written at the
    sample instant); T: half a period because the pulse-interval velocity is the mean over
    the last period, plus half a period of zero-order hold."""
    T = float(period)
    if not (T > 0 and math.isfinite(T)):
        raise RuntimeConfigError(f"control period T must be a positive number of s, got {period!r}")
    tc = T if compute_delay is None else float(compute_delay)
    if not (tc >= 0 and math.isfinite(tc)):
        raise RuntimeConfigError(f"compute delay must be a number of s >= 0, got {compute_delay!r}")
    return butterworth2_group_delay(velocity_cutoff) + tc + T


def _delayed_damper_crossing(m, b, k, tau):
    """Smallest delayed damping B at which m s^2 + b s + B s e^{-s tau} + k = 0 has a root on
    the imaginary axis (see delay_damping_limit). At a crossing s = j w:
        B cos(w tau) = -b,   B sin(w tau) = (m w^2 - k) / w,
    so B(w) = sqrt(b^2 + (m w - k/w)^2) where w tau = phi(w) + 2 pi n, phi(w) the angle of
    (-b, m w - k/w) in (pi/2, 3 pi/2). Each branch n has one root (w tau rises, phi falls);
    found by bisection in log w."""
    def phi(w):
        a = math.atan2(m * w - k / w, -b)
        return a if a > 0 else a + 2.0 * math.pi

    best = math.inf
    for n in range(200):
        def g(w):
            return w * tau - phi(w) - 2.0 * math.pi * n
        lo = (2.0 * math.pi * n + 0.5 * math.pi) / tau * (1 - 1e-12)
        lo = max(lo, 1e-9)
        hi = (2.0 * math.pi * n + 1.5 * math.pi) / tau * (1 + 1e-12)
        if g(lo) > 0:
            lo = 1e-9
        for _ in range(60):
            mid = math.sqrt(lo * hi)
            if g(mid) > 0:
                hi = mid
            else:
                lo = mid
        w = math.sqrt(lo * hi)
        best = min(best, math.hypot(b, m * w - k / w))
        w_next = (2.0 * math.pi * (n + 1) + 0.5 * math.pi) / tau
        if m * w_next - k / w_next > best:      # every later branch needs more damping
            break
    return best


def delay_damping_limit(mass, period, velocity_cutoff, compute_delay=None, stiffness=0.0,
                        damping=0.0, phase_margin=DELAY_BOUND_PHASE_MARGIN):
    """Largest damping B (N*s/m, or N*m*s/rad for a rotational axis) a sampled impedance loop
    can render through its delayed velocity estimate before the contact goes unstable.

    Model (docs/runtime.md, "Damping through a delayed velocity estimate"): per axis, the
    inertia ``mass`` on the whole-system stiffness ``stiffness`` (K'' = K + K', N/m) with the
    undelayed physical damping ``damping`` (b, e.g. the object's B'), and the rendered damper
    B acting through the total loop delay tau = loop_delay(period, velocity_cutoff,
    compute_delay):

        m x'' + b x' + B x'(t - tau) + K'' x = 0

    It is stable at B = 0 and B_max is the smallest B at which a root reaches the imaginary
    axis (_delayed_damper_crossing). In free space (K'' = b = 0) this is the classical
    B tau / m = pi/2 (crossover B/m, phase -pi/2 - w tau); with b > 0 no B <= b destabilises;
    against a stiff object whose contact resonance w_n = sqrt(K''/m) has w_n tau > pi/2 the
    delayed damper is negative damping at w_n and B_max falls towards b. This is the paper's
    own caveat (ref. 24, Lawrence): unbounded damping cannot be realised through a delayed
    velocity estimate.

    phase_margin (rad): the limit holds for every delay from tau to tau (pi/2)/(pi/2 - phase_margin)
    (the minimum over 17 delays in that range: against a stiff object the crossing B is not
    monotonic in the delay, stability switches); in free space B tau / m = pi/2 - phase_margin
    (pi/3 at the default 30 deg).

    mass: the inertia the delayed damping force acts on at the crossing frequency: the arm's
    own apparent inertia along the axis (1 / (Lambda^-1)_ii, Lambda = (J I^-1 J^T)^-1) plus
    the object's M'. It is not the target M: above the acceleration filter's cut-off the qdd
    feedback of eq. 8 is attenuated and the arm shows its own inertia. A scalar, or a list
    (then stiffness and damping may be lists too, and a list is returned)."""
    if not (isinstance(phase_margin, (int, float)) and 0 <= phase_margin < math.pi / 2):
        raise RuntimeConfigError(f"phase_margin must be in [0, pi/2) rad, got {phase_margin!r}")
    tau = loop_delay(period, velocity_cutoff, compute_delay)
    tau_eff = tau * (math.pi / 2.0) / (math.pi / 2.0 - phase_margin)
    taus = [tau + (tau_eff - tau) * j / 16.0 for j in range(17)] if tau_eff > tau else [tau]

    def one(m, k, b):
        m, k, b = float(m), float(k), float(b)
        if not (m > 0 and math.isfinite(m)):
            raise RuntimeConfigError(f"mass must be a positive number (kg), got {m!r}")
        if not (k >= 0 and math.isfinite(k)):
            raise RuntimeConfigError(f"stiffness must be a number >= 0 (N/m), got {k!r}")
        if not (b >= 0 and math.isfinite(b)):
            raise RuntimeConfigError(f"damping must be a number >= 0 (N s/m), got {b!r}")
        return min(_delayed_damper_crossing(m, b, k, x) for x in taus)

    if isinstance(mass, (list, tuple)):
        n = len(mass)
        ks = stiffness if isinstance(stiffness, (list, tuple)) else [stiffness] * n
        bs = damping if isinstance(damping, (list, tuple)) else [damping] * n
        if len(ks) != n or len(bs) != n:
            raise RuntimeConfigError(f"stiffness and damping need {n} values (one per mass)")
        return [one(m, k, b) for m, k, b in zip(mass, ks, bs)]
    return one(mass, stiffness, damping)


def retune_sampled(M, K, Mo, Bo, Ko, T, arm_mass, velocity_cutoff, compute_delay=None,
                   phase_margin=DELAY_BOUND_PHASE_MARGIN, B_min=0.0, contact_resonance=True):
    """Eq. 27* bounded by the loop delay (our extension, see docs/runtime.md).

    Eq. 27* (retune_critical) critically damps the whole system with B = 2 sqrt(M'' K'') - B'.
    Against a stiff object that damping is large, and the loop renders it through a velocity
    estimate that is late by the filter group delay, the compute delay and about one period.
    This variant keeps M and K, takes B from eq. 27* and caps it per axis at
    delay_damping_limit(arm_mass_i + M'_i, T, velocity_cutoff, compute_delay, phase_margin=...)
    (the free-space form, B tau / m'' <= pi/2 - phase_margin: experiment 5 shows that it
    separates the damping-driven instabilities of eq. 27*; the stiffness-aware form of
    delay_damping_limit is more conservative than the simulation, see docs/runtime.md):
    critically damped where the loop delay allows it, as damped as it allows elsewhere
    (feasible=False and a note for the capped axes).

    arm_mass: the arm's own apparent inertia per axis (kg; scalar = every axis), see
    delay_damping_limit."""
    n, (Mf, Kf) = _mats(M, K, names=("M", "K"))
    rt = retune_critical(Mf, Kf, Mo, Bo, Ko, B_min=B_min)
    mo, bo, ko = (_diag_object(nm, X, n) for nm, X in (("M'", Mo), ("B'", Bo), ("K'", Ko)))
    am = _vec("arm_mass", arm_mass, n)
    k2 = [Kf[n * i + i] + ko[i] for i in range(n)] if contact_resonance else [0.0] * n
    b2 = [bo[i] for i in range(n)] if contact_resonance else [0.0] * n
    caps = delay_damping_limit([am[i] + mo[i] for i in range(n)], T, velocity_cutoff,
                               compute_delay, k2, b2, phase_margin)
    B = list(rt.B)
    notes = list(rt.notes)
    feasible = rt.feasible
    for i in range(n):
        if B[n * i + i] > caps[i]:
            notes.append(f"axis {i}: B = {B[n * i + i]:.6g} capped at the loop-delay limit "
                         f"{caps[i]:.6g} (period {T:g} s): under-damped, but stable with the delay")
            B[n * i + i] = max(caps[i], B_min)
            feasible = False
    roots = characteristic_roots(*combined(Mf, B, Kf, mo, bo, ko))
    return Retune(list(Mf), B, list(Kf), feasible, roots, notes)


def retune_for_root(M, Mo, Bo, Ko, s, K_min=0.0, B_min=0.0):
    """Eqs. 27*-28*: keep the target M, put the whole system's double root at s < 0 per axis
    (a scalar or n values): K_i = s_i^2 M''_i - K'_i, B_i = -2 s_i M''_i - B'_i.

    Gains below K_min / B_min are clamped and `feasible` is False (the object alone is
    stiffer or more damped than the requested root allows)."""
    n, (Mf,) = _mats(M)
    if not la.is_diagonal(Mf, n):
        raise RuntimeConfigError("retune_for_root works per axis: M must be diagonal")
    mo, bo, ko = (_diag_object(nm, X, n) for nm, X in (("M'", Mo), ("B'", Bo), ("K'", Ko)))
    sv = _vec("s", s, n)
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
    n, (Mf, Bf, Kf, Mof, Bof, Kof) = _mats(M, B, K, Mo, Bo, Ko,
                                           names=("M", "B", "K", "M'", "B'", "K'"))
    names = ("X", "Xd", "Xdd", "X0", "Xd0", "Xdd0", "X1", "Xd1", "Xdd1")
    X, Xd, Xdd, X0, Xd0, Xdd0, X1, Xd1, Xdd1 = (
        _vec(nm, v, n) for nm, v in zip(names, (X, Xd, Xdd, X0, Xd0, Xdd0, X1, Xd1, Xdd1)))
    F = [0.0] * n
    for A, a, b in ((Mf, Xdd, Xdd0), (Bf, Xd, Xd0), (Kf, X, X0),
                    (Mof, Xdd, Xdd1), (Bof, Xd, Xd1), (Kof, X, X1)):
        F = la.add(F, la.matvec(A, la.sub(a, b), n))
    return F


# ----------------------------------------------------------------------------- discrete time
@dataclass
class PassivityReport:
    passive: bool
    margins: list        # per axis: b_i - (K_i T/2 + |B_i|)  (or B_i - K_i T/2 without b)
    condition: str
    violations: list     # axis indices that fail

    def __str__(self):
        if self.passive:
            return f"passive ({self.condition}); margins {self.margins}"
        return (f"discrete-time passivity bound violated on axes {self.violations} "
                f"({self.condition}); margins {self.margins}")


def passivity_check(K, B, T, b=None, warn=True, stacklevel=2):
    """Colgate & Schenkel (1997): a sampled impedance with stiffness K and damping B, held
    by a zero-order hold at period T, is passive if the physical damping b satisfies
    b > K T / 2 + |B|. Checked per axis on the diagonals of K and B.

    With b=None (physical damping unknown) the check is the common rule of thumb
    B > K T / 2, which treats the rendered damping as the available dissipation; it is
    weaker than the theorem. Issues a PassivityWarning on a violation when warn=True."""
    n, (Kf, Bf) = _mats(K, B, names=("K", "B"))
    if not (isinstance(T, (int, float)) and T > 0 and math.isfinite(T)):
        raise RuntimeConfigError(f"control period T must be a positive number of s, got {T!r}")
    k, bb = la.diag(Kf, n), la.diag(Bf, n)
    if b is None:
        margins = [bb[i] - k[i] * T / 2.0 for i in range(n)]
        cond = "rule of thumb B > K T/2 (physical damping b not given)"
    else:
        bp = _vec("physical damping b", b, n)
        margins = [bp[i] - (k[i] * T / 2.0 + abs(bb[i])) for i in range(n)]
        cond = "b > K T/2 + |B|"
    viol = [i for i, m in enumerate(margins) if not m > 0]
    rep = PassivityReport(not viol, margins, cond, viol)
    if viol and warn:
        warnings.warn(f"{rep} with T = {T:g} s", PassivityWarning, stacklevel=stacklevel)
    return rep
