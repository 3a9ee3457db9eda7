"""Tuning and stability (paper II.B) against closed forms, numpy and scipy."""
import math
import warnings

import numpy as np
import pytest
import scipy.linalg

from runtime import tuning
from runtime.errors import RuntimeConfigError

RNG = np.random.default_rng(7)


def spd(n, lo=0.5):
    A = RNG.normal(size=(n, n))
    return A @ A.T + lo * np.eye(n)


def flat(A):
    return [float(x) for x in np.asarray(A).ravel()]


def test_critical_damping_diagonal_closed_form():
    B = tuning.critical_damping([2.0, 0.5, 1.0], [200.0, 50.0, 0.0])
    assert B == pytest.approx([2 * math.sqrt(400), 0, 0, 0, 2 * math.sqrt(25), 0, 0, 0, 0.0])
    assert tuning.is_critically_damped([2.0, 0.5, 1.0], B, [200.0, 50.0, 0.0])


def test_critical_damping_full_matrices_satisfies_eq13():
    M, K = spd(3), spd(3) * 100
    B = np.array(tuning.critical_damping(flat(M), flat(K))).reshape(3, 3)
    A = np.linalg.solve(M, B)
    np.testing.assert_allclose(A @ A, 4 * np.linalg.solve(M, K), rtol=1e-9, atol=1e-9)
    # closed form with scipy: B = 2 M^1/2 sqrtm(M^-1/2 K M^-1/2) M^1/2
    Mh = scipy.linalg.sqrtm(M).real
    Mih = np.linalg.inv(Mh)
    want = 2 * Mh @ scipy.linalg.sqrtm(Mih @ K @ Mih).real @ Mh
    np.testing.assert_allclose(B, want, rtol=1e-9, atol=1e-9)
    assert tuning.is_critically_damped(flat(M), flat(B), flat(K))
    assert not tuning.is_critically_damped(flat(M), flat(1.1 * B), flat(K))


def test_critical_roots_eq14_are_double_roots_of_eq10():
    M, K = [1.5, 2.0, 0.8], [150.0, 60.0, 300.0]
    B = tuning.critical_damping(M, K)
    roots = tuning.critical_roots(M, B)
    want = sorted(-math.sqrt(k / m) for m, k in zip(M, K))
    assert [r.real for r in roots] == pytest.approx(want)
    char = tuning.characteristic_roots(M, B, K)
    for r in roots:   # each eq. 14 root appears twice in det(M s^2 + B s + K)
        assert sum(abs(c - r) < 1e-6 for c in char) == 2


def test_critical_roots_full_matrix_vs_scipy_eig():
    M, K = spd(3), spd(3) * 50
    B = tuning.critical_damping(flat(M), flat(K))
    roots = np.sort(np.array(tuning.critical_roots(flat(M), B)).real)
    ev = np.sort(-0.5 * scipy.linalg.eigvals(np.linalg.solve(M, np.array(B).reshape(3, 3))).real)
    np.testing.assert_allclose(roots, ev, rtol=1e-9)


@pytest.mark.parametrize("trial", range(4))
def test_characteristic_roots_vs_numpy(trial):
    M, B, K = spd(3), spd(3) * 10, spd(3) * 100
    got = np.array(tuning.characteristic_roots(flat(M), flat(B), flat(K)))
    n = 3
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-np.linalg.solve(M, K), -np.linalg.solve(M, B)]])
    want = np.linalg.eigvals(A)
    key = lambda z: (round(z.real, 6), round(z.imag, 6))
    np.testing.assert_allclose(sorted(got, key=key), sorted(want, key=key), rtol=1e-7, atol=1e-7)


def test_characteristic_roots_diagonal_vs_numpy_roots():
    M, B, K = [1.0, 2.0, 3.0], [1.0, 40.0, 0.5], [100.0, 10.0, 0.0]
    got = tuning.characteristic_roots(M, B, K)
    want = np.concatenate([np.roots([m, b, k]) for m, b, k in zip(M, B, K)])
    key = lambda z: (round(z.real, 9), round(z.imag, 9))
    np.testing.assert_allclose(sorted(got, key=key), sorted(want, key=key), atol=1e-12)


def test_combined_and_unified_motion_eq18():
    M, B, K = spd(3), spd(3), spd(3)
    Mo, Bo, Ko = np.diag([1.0, 2, 3]), np.diag([5.0, 6, 7]), np.diag([100.0, 200, 300])
    X0, Xd0, Xdd0 = RNG.normal(size=(3, 3))
    X1, Xd1, Xdd1 = RNG.normal(size=(3, 3))
    M2, B2, K2 = tuning.combined(flat(M), flat(B), flat(K), flat(Mo), flat(Bo), flat(Ko))
    np.testing.assert_allclose(M2, (M + Mo).ravel())
    Xe, Xde, Xdde = tuning.unified_motion(flat(M), flat(B), flat(K), flat(Mo), flat(Bo), flat(Ko),
                                          X0, Xd0, Xdd0, X1, Xd1, Xdd1)
    np.testing.assert_allclose(Xe, np.linalg.solve(K + Ko, K @ X0 + Ko @ X1), rtol=1e-10)
    np.testing.assert_allclose(Xde, np.linalg.solve(B + Bo, B @ Xd0 + Bo @ Xd1), rtol=1e-10)
    np.testing.assert_allclose(Xdde, np.linalg.solve(M + Mo, M @ Xdd0 + Mo @ Xdd1), rtol=1e-10)
    # eq. 17 == eq. 16: the whole-system residual vanishes at (Xe, Xde, Xdde) for any X
    X, Xd, Xdd = RNG.normal(size=(3, 3))
    eq16 = (M @ (Xdd - Xdd0) + B @ (Xd - Xd0) + K @ (X - X0)
            + Mo @ (Xdd - Xdd1) + Bo @ (Xd - Xd1) + Ko @ (X - X1))
    eq20 = (M + Mo) @ (Xdd - Xdde) + (B + Bo) @ (Xd - Xde) + (K + Ko) @ (X - Xe)
    np.testing.assert_allclose(eq16, eq20, rtol=1e-10, atol=1e-10)


def test_contact_stability():
    ok = tuning.contact_stability([1.0] * 3, [40.0] * 3, [400.0] * 3, [0.5] * 3, [2.0] * 3, [1e4] * 3)
    assert ok.stable and ok.max_real_part < 0
    want = np.roots([1.5, 42.0, 10400.0])
    assert min(abs(ok.roots[0] - w) for w in want) < 1e-9
    # an object with negative damping (an active environment) destabilises a lightly damped arm
    bad = tuning.contact_stability([1.0] * 3, [5.0] * 3, [400.0] * 3, [0.5] * 3, [-8.0] * 3, [1e4] * 3)
    assert not bad.stable and bad.max_real_part > 0
    assert "UNSTABLE" in str(bad)
    # non-positive whole-system inertia is reported unstable
    assert not tuning.contact_stability([1.0], [1.0], [1.0], [-2.0], [0.0], [0.0]).stable


def test_object_impedance_estimation_recovers_diagonal_object():
    M, B, K = np.diag([2.0, 1.0, 3.0]), np.diag([30.0, 20.0, 50.0]), np.diag([300.0, 200.0, 500.0])
    Mo, Bo, Ko = [0.7, 1.3, 0.2], [4.0, 9.0, 1.0], [2e3, 5e3, 800.0]
    X0, Xd0, Xdd0 = [0.5, 0.1, 0.3], [0.1, 0.0, -0.2], [1.0, 0.5, 0.0]
    X1, Xd1, Xdd1 = [0.45, 0.12, 0.28], [0.0, 0.05, 0.0], [0.0, 0.0, 2.0]
    Xe, Xde, Xdde = tuning.unified_motion(flat(M), flat(B), flat(K), Mo, Bo, Ko,
                                          X0, Xd0, Xdd0, X1, Xd1, Xdd1)
    est = tuning.estimate_object_impedance(flat(M), flat(B), flat(K), X0, Xd0, Xdd0,
                                           Xe, Xde, Xdde, X1, Xd1, Xdd1)
    assert est.M == pytest.approx(Mo, rel=1e-9)
    assert est.B == pytest.approx(Bo, rel=1e-9)
    assert est.K == pytest.approx(Ko, rel=1e-9)
    # an axis where the object moves exactly like the unified motion is not observable
    est2 = tuning.estimate_object_impedance(flat(M), flat(B), flat(K), X0, Xd0, Xdd0,
                                            Xe, Xde, Xdde, X1, Xd1, [Xdde[0], 0.0, 2.0])
    assert est2.M[0] is None and est2.observable["M"] == [False, True, True]


def test_retune_critical_whole_system_eq27():
    M, K = [1.0, 2.0, 0.5], [100.0, 400.0, 50.0]
    Mo, Bo, Ko = [0.5, 0.0, 2.0], [3.0, 1.0, 0.0], [1e3, 0.0, 200.0]
    r = tuning.retune_critical(M, K, Mo, Bo, Ko)
    assert r.feasible
    M2, B2, K2 = tuning.combined(r.M, r.B, r.K, Mo, Bo, Ko)
    assert tuning.is_critically_damped(M2, B2, K2)          # eq. 27*: whole system
    n = 3
    for i in range(n):   # eq. 28*: double root at -B''/(2 M'') = -sqrt(K''/M'')
        m2, b2, k2 = M2[4 * i], B2[4 * i], K2[4 * i]
        rr = np.roots([m2, b2, k2])
        np.testing.assert_allclose(rr.real, [-math.sqrt(k2 / m2)] * 2, rtol=1e-6)
    # an over-damped object: B clamps at 0, flagged infeasible, still stable
    r2 = tuning.retune_critical([1.0], [1.0], [0.0], [100.0], [0.0])
    assert not r2.feasible and r2.B == [0.0] and all(z.real < 0 for z in r2.roots)


def test_retune_for_root_eq28():
    r = tuning.retune_for_root([1.0, 2.0, 3.0], [0.5, 0.0, 1.0], [2.0, 0.0, 1.0], [100.0, 0.0, 10.0], -30.0)
    assert r.feasible
    assert all(abs(z - (-30.0)) < 1e-4 for z in r.roots)
    r2 = tuning.retune_for_root([1.0], [0.0], [0.0], [1e5], -10.0)   # object too stiff
    assert not r2.feasible and r2.K == [0.0]
    with pytest.raises(RuntimeConfigError, match="negative"):
        tuning.retune_for_root([1.0], [0.0], [0.0], [0.0], 5.0)


def test_passivity_bound_colgate_schenkel():
    T = 0.0035
    rep = tuning.passivity_check([1000.0] * 3, [2.0] * 3, T, b=[4.0, 3.0, 1.0], warn=False)
    # b > K T / 2 + |B|: 1000*0.0035/2 + 2 = 3.75
    assert rep.margins == pytest.approx([0.25, -0.75, -2.75])
    assert rep.violations == [1, 2] and not rep.passive
    with pytest.warns(tuning.PassivityWarning, match="violated"):
        tuning.passivity_check([1000.0] * 3, [2.0] * 3, T, b=[4.0, 3.0, 1.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert tuning.passivity_check([100.0] * 3, [40.0] * 3, T).passive   # B > K T/2
    assert not tuning.passivity_check([1e5] * 3, [40.0] * 3, T, warn=False).passive


def test_bad_input_messages():
    with pytest.raises(RuntimeConfigError, match="positive definite"):
        tuning.critical_damping([-1.0, 1.0, 1.0], [1.0, 1.0, 1.0])
    with pytest.raises(RuntimeConfigError, match="must be"):
        tuning.critical_damping([1.0, 1.0, 1.0], "stiff")
    with pytest.raises(RuntimeConfigError, match="period"):
        tuning.passivity_check([1.0], [1.0], 0.0)


def test_butterworth_group_delay_against_scipy():
    """The filter delay of loop_delay is the DC group delay of scipy's analog Butterworth."""
    from scipy import signal
    for fc in (20.0, 40.0, 142.9):
        b, a = signal.butter(2, 2 * math.pi * fc, analog=True)
        w = np.array([1e-3 * 2 * math.pi * fc, 2e-3 * 2 * math.pi * fc])
        _, h = signal.freqs(b, a, worN=w)
        gd = -(np.unwrap(np.angle(h))[1] - np.unwrap(np.angle(h))[0]) / (w[1] - w[0])
        assert tuning.butterworth2_group_delay(fc) == pytest.approx(gd, rel=1e-4)
    assert tuning.butterworth2_group_delay(40.0) == pytest.approx(5.627e-3, rel=1e-3)
    assert tuning.loop_delay(3.5e-3, math.inf) == pytest.approx(7e-3)      # default tc = T
    assert tuning.loop_delay(3.5e-3, math.inf, 0.0) == pytest.approx(3.5e-3)


def _delayed_damper_grows(a_tau, tau=1.0, steps_per_tau=100, n_tau=150):
    """Euler simulation of v' = -a v(t - tau) (a = B/m), independent of tuning: True if the
    envelope grows."""
    h = tau / steps_per_tau
    d = steps_per_tau
    a = a_tau / tau
    v = np.zeros(d * n_tau + d + 1)
    v[: d + 1] = 1.0
    for k in range(d, len(v) - 1):
        v[k + 1] = v[k] - h * a * v[k - d]
    third = len(v) // 3
    return np.abs(v[-third:]).max() > np.abs(v[third:2 * third]).max()


def test_delay_damping_limit_is_the_delayed_damper_boundary():
    """With no phase margin the limit is the exact stability boundary B tau / m = pi/2 of
    m v' = -B v(t - tau), checked by simulating the delay equation; the default margin
    (30 deg) leaves B tau / m = pi/3."""
    m, T, fc, tc = 0.93, 3.5e-3, 40.0, 3.5e-3
    tau = tuning.loop_delay(T, fc, tc)
    b0 = tuning.delay_damping_limit(m, T, fc, tc, phase_margin=0.0)
    assert b0 * tau / m == pytest.approx(math.pi / 2)
    assert not _delayed_damper_grows(0.97 * b0 * tau / m)
    assert _delayed_damper_grows(1.03 * b0 * tau / m)
    assert tuning.delay_damping_limit(m, T, fc, tc) * tau / m == pytest.approx(math.pi / 3)
    assert tuning.delay_damping_limit([m, 2 * m], T, fc, tc) == pytest.approx(
        [math.pi / 3 * m / tau, 2 * math.pi / 3 * m / tau])
    with pytest.raises(RuntimeConfigError, match="mass"):
        tuning.delay_damping_limit(-1.0, T, fc)
    with pytest.raises(RuntimeConfigError, match="period"):
        tuning.delay_damping_limit(m, 0.0, fc)
    with pytest.raises(RuntimeConfigError, match="cut-off"):
        tuning.delay_damping_limit(m, T, 0.0)


def _spring_damper_delay_grows(m, k, b, B, tau, h=5e-5, t_end=2.0):
    """Semi-implicit Euler of m x'' + b x' + B x'(t - tau) + k x = 0 (numpy, independent of
    tuning): True if the oscillation envelope grows."""
    d = int(round(tau / h))
    n = int(t_end / h)
    x = np.zeros(n + 1)
    v = np.zeros(n + 1)
    x[: d + 1] = 1e-3
    for i in range(d, n):
        a = (-b * v[i] - B * v[i - d] - k * x[i]) / m
        v[i + 1] = v[i] + h * a
        x[i + 1] = x[i] + h * v[i + 1]
    third = n // 3
    return np.abs(x[-third:]).max() > np.abs(x[third:2 * third]).max()


def test_delay_damping_limit_with_stiffness_is_the_crossing_of_the_delay_equation():
    """Against a spring (K'' = 1e4 N/m) with physical damping b = 10 N s/m, the limit without
    margin is where m x'' + b x' + B x'(t - tau) + K'' x = 0 loses stability: 5 % below it the
    simulated delay equation decays, 5 % above it grows. No B <= b destabilises, and a very
    stiff contact whose resonance has w_n tau > pi/2 leaves little more than b."""
    m, k, b = 0.93, 1e4, 10.0
    T, fc, tc = 3.5e-3, math.inf, 3.0e-3              # tau = 0 + 3 ms + 3.5 ms = 6.5 ms
    tau = tuning.loop_delay(T, fc, tc)
    lim = tuning.delay_damping_limit(m, T, fc, tc, stiffness=k, damping=b, phase_margin=0.0)
    assert b < lim < tuning.delay_damping_limit(m, T, fc, tc, phase_margin=0.0)
    assert not _spring_damper_delay_grows(m, k, b, 0.95 * lim, tau)
    assert _spring_damper_delay_grows(m, k, b, 1.05 * lim, tau)
    stiff = tuning.delay_damping_limit(m, 3.5e-3, 71.4, 3.5e-3, stiffness=1e5, damping=b)
    assert b <= stiff < 1.5 * b
    # the default margin never allows more than no margin, at any stiffness
    for kk in (0.0, 1e3, 1e4, 3e4, 1e5):
        assert tuning.delay_damping_limit(m, T, 40.0, None, kk, b) <= \
            tuning.delay_damping_limit(m, T, 40.0, None, kk, b, phase_margin=0.0) * (1 + 1e-9)
    with pytest.raises(RuntimeConfigError, match="stiffness"):
        tuning.delay_damping_limit(m, T, fc, stiffness=-1.0)
    with pytest.raises(RuntimeConfigError, match="need 2 values"):
        tuning.delay_damping_limit([m, m], T, fc, stiffness=[1.0])


def test_retune_sampled_caps_damping_at_the_delay_limit():
    """retune_sampled equals eq. 27* where the loop-delay limit allows it, and caps B there
    elsewhere (hand numbers: 2 sqrt(0.3 * 1100) - 10 = 26.33 N s/m is below the 0.5 ms limit;
    against 1e5 N/m eq. 27* asks 2 sqrt(0.3 * 101000) - 10 = 338.1 N s/m)."""
    M, K, Bo, m_arm = 0.3, 1000.0, 10.0, 0.93
    a = tuning.retune_sampled(M, K, 0.0, Bo, 100.0, 0.5e-3, m_arm, 0.25 / 0.5e-3)
    assert a.B[0] == pytest.approx(2 * math.sqrt(0.3 * 1100.0) - 10.0)
    assert a.feasible and not a.notes
    T, fc = 3.5e-3, 40.0
    free = tuning.retune_sampled(M, K, 0.0, Bo, 1e5, T, m_arm, fc, contact_resonance=False)
    tau = math.sqrt(2) / (2 * math.pi * fc) + 2 * T
    assert free.B[0] == pytest.approx((math.pi / 3) * m_arm / tau)
    c = tuning.retune_sampled(M, K, 0.0, Bo, 1e5, T, m_arm, fc)
    assert c.B[0] == pytest.approx(tuning.delay_damping_limit(m_arm, T, fc, None, K + 1e5, Bo))
    assert c.B[0] < free.B[0] < 2 * math.sqrt(0.3 * 101000.0) - 10.0
    assert not c.feasible and "capped" in c.notes[0]
    assert all(r.real < 0 for r in c.roots)
    with pytest.raises(RuntimeConfigError, match="period"):
        tuning.retune_sampled(M, K, 0.0, Bo, 1e5, 0.0, m_arm, fc)
