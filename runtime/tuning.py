"""Target-impedance design and contact stability (paper, section II.B), pure Python: the
index of runtime/impedance_design.py (continuous time, eqs. 10-29) and
runtime/sampled_design.py (the sampled loop), whose names this module re-exports.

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

from .impedance_design import (ContactStability, InertiaShapingWarning,  # noqa: F401
                               ObjectImpedance, Retune, characteristic_roots, combined,
                               contact_stability, critical_damping, critical_roots,
                               error_zeroing_force, estimate_object_impedance,
                               inertia_shaping_eigs, is_critically_damped, retune_critical,
                               retune_for_root, unified_motion)
from .sampled_design import (DELAY_BOUND_PHASE_MARGIN, PassivityReport,  # noqa: F401
                             PassivityWarning, butterworth2_group_delay, delay_damping_limit,
                             loop_delay, passivity_check, retune_sampled)
