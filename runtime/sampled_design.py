"""Target-impedance design through the sampled loop: the loop delay (filters, computation,
one period), the largest damping it allows (ref. 24), eq. 27* capped at it, and the
discrete-time passivity bound (Colgate & Schenkel); pure Python, re-exported by
runtime.tuning.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

from . import linalg as la
from .errors import RuntimeConfigError
from .impedance_design import (Retune, as_matrices, as_vector, characteristic_roots, combined,
                               object_diagonal, retune_critical)


class PassivityWarning(UserWarning):
    """A requested impedance and control period violate the discrete-time passivity bound."""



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
    n, (Mf, Kf) = as_matrices(M, K, names=("M", "K"))
    rt = retune_critical(Mf, Kf, Mo, Bo, Ko, B_min=B_min)
    mo, bo, ko = (object_diagonal(nm, X, n) for nm, X in (("M'", Mo), ("B'", Bo), ("K'", Ko)))
    am = as_vector("arm_mass", arm_mass, n)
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
    n, (Kf, Bf) = as_matrices(K, B, names=("K", "B"))
    if not (isinstance(T, (int, float)) and T > 0 and math.isfinite(T)):
        raise RuntimeConfigError(f"control period T must be a positive number of s, got {T!r}")
    k, bb = la.diag(Kf, n), la.diag(Bf, n)
    if b is None:
        margins = [bb[i] - k[i] * T / 2.0 for i in range(n)]
        cond = "rule of thumb B > K T/2 (physical damping b not given)"
    else:
        bp = as_vector("physical damping b", b, n)
        margins = [bp[i] - (k[i] * T / 2.0 + abs(bb[i])) for i in range(n)]
        cond = "b > K T/2 + |B|"
    viol = [i for i, m in enumerate(margins) if not m > 0]
    rep = PassivityReport(not viol, margins, cond, viol)
    if viol and warn:
        warnings.warn(f"{rep} with T = {T:g} s", PassivityWarning, stacklevel=stacklevel)
    return rep
