"""Encoder estimators (paper Appendix) on synthetic encoder edges."""
import math

import numpy as np
import pytest
import scipy.signal

from runtime.errors import RuntimeConfigError
from runtime.estimation import JointEstimator, butter2_lowpass
from runtime.faults import (FAULT_CLOCK_BACKWARDS, FAULT_COUNT_WITHOUT_EDGE, FAULT_EDGE_BACKWARDS,
                            FAULT_EDGE_IN_FUTURE, FAULT_ENCODER_JUMP, FAULT_NONE)
from runtime.fake_hardware import edges_from_function

T = 0.0035
CPR = 163840
APC = 2 * math.pi / CPR
F_CLOCK = 1e6


def run(fn, duration, method="pulse_interval", period=T, cpr=CPR, sub=20, **kw):
    t, now, c, e, th = edges_from_function(fn, cpr, period, duration, F_CLOCK, sub=sub)
    est = JointEstimator([cpr], period, method=method, f_clock=F_CLOCK, **kw)
    raw, qd, qdd, q = [], [], [], []
    for k in range(len(t)):
        assert est.update(now[k], [c[k]], [e[k]]) == FAULT_NONE
        raw.append(est.v_raw[0])
        qd.append(est.qd[0])
        qdd.append(est.qdd[0])
        q.append(est.q[0])
    return np.array(t), np.array(raw), np.array(qd), np.array(qdd), np.array(q), np.array(th)


@pytest.mark.parametrize("fc,fs", [(40.0, 1 / 0.0035), (20.0, 1000.0), (1.0, 10000.0),
                                   (140.0, 1 / 0.0035), (3000.0, 10000.0)])
def test_butterworth_matches_scipy(fc, fs):
    b, a = scipy.signal.butter(2, fc, fs=fs)
    b0, b1, b2, a1, a2 = butter2_lowpass(fc, fs)
    np.testing.assert_allclose([b0, b1, b2], b, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose([1.0, a1, a2], a, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("fc", [0.0, -1.0, 150.0, float("nan"), "40"])
def test_butterworth_rejects_bad_cutoff(fc):
    with pytest.raises(RuntimeConfigError, match="cut-off"):
        butter2_lowpass(fc, 1 / 0.0035)


def test_filter_step_response_matches_scipy_lfilter():
    fs = 1 / T
    coeffs = butter2_lowpass(30.0, fs)
    est = JointEstimator([CPR], T, velocity_cutoff=30.0, method="difference")
    x = np.r_[np.zeros(3), np.ones(60)]
    # feed counts so that the difference estimate is a unit step of 1 count/T
    counts = np.cumsum(x).astype(int)
    est.update(0, [0], [0])
    got = []
    for k in range(1, len(counts)):
        est.update(k, [int(counts[k])], [0])
        got.append(est.qd[0])
    b, a = scipy.signal.butter(2, 30.0, fs=fs)
    want = scipy.signal.lfilter(b, a, x[1:] * APC / T)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    assert coeffs[1] == 2 * coeffs[0]


@pytest.mark.parametrize("w", [0.004, -0.004, 0.03, 0.3, -3.0])
def test_constant_speed_error_within_f_pulse_over_f_clock(w):
    """Steady state: relative error <= f_pulse / f_clock (1 clock tick per interval)."""
    t, raw, qd, qdd, q, th = run(lambda t: w * t + 0.37 * APC, 1.5)
    f_pulse = abs(w) / APC
    bound = f_pulse / F_CLOCK
    ss = t > 0.5
    # relative to the estimate: |v^ - v| / |v^| = |N - N_m| / N < 1 / N
    assert np.all(np.abs(raw[ss] - w) <= bound * np.abs(raw[ss]) * (1 + 1e-9))
    # relative to the truth: <= f_pulse / (f_clock - f_pulse)
    assert np.all(np.abs(raw[ss] - w) <= abs(w) * f_pulse / (F_CLOCK - f_pulse) * (1 + 1e-9))
    assert np.all(np.abs(qd[t > 1.0] - w) <= bound * abs(w) * 1.01)
    # difference estimator at the same speed is far worse at low speed (figure cancelling)
    if abs(w) < 0.05:
        _, raw_d, _, _, _, _ = run(lambda t: w * t + 0.37 * APC, 1.5, method="difference")
        assert np.max(np.abs(raw_d[ss] - w)) > 100 * np.max(np.abs(raw[ss] - w))


def test_ramp_tracks_velocity_and_acceleration():
    a = 2.0  # rad/s^2 from standstill
    t, raw, qd, qdd, q, th = run(lambda t: 0.5 * a * t * t, 1.0)
    # raw pulse-interval estimate is the mean speed between two edges: lags the truth by
    # about half an interval plus up to one sampling period, never leads it
    late = t > 0.2
    assert np.all(raw[late] <= a * t[late] + 1e-9)
    assert np.all(raw[late] >= a * (t[late] - T) - 1e-3)
    # filtered acceleration settles at a (within 1 %)
    assert np.all(np.abs(qdd[t > 0.4] - a) < 0.01 * a)
    # angle is the count times the angle per count: within one count
    assert np.all(np.abs(q - th) <= APC * (1 + 1e-9))


def test_reversal_never_reports_wrong_direction():
    A, f = 0.02, 0.7  # low-speed sinusoid through many reversals
    w = 2 * math.pi * f
    t, raw, qd, qdd, q, th = run(lambda t: A * math.sin(w * t), 3.0)
    v = A * w * np.cos(w * t)
    # away from the reversal (|v| > 5 counts per period) the sign is right and the error small
    fast = (np.abs(v) > 5 * APC / T) & (t > 2.5 * T)   # after the startup samples
    assert np.all(np.sign(raw[fast]) == np.sign(v[fast]))
    # never more than the peak speed
    assert np.max(np.abs(raw)) <= A * w * (1 + 1e-3)
    # close to reversals the estimate is small
    slow = np.abs(v) < APC / T
    assert np.max(np.abs(raw[slow])) < 3 * APC / T


def test_one_count_reversal_gives_exactly_zero():
    est = JointEstimator([CPR], T)
    est.update(0, [0], [-1])
    est.update(3500, [1], [1000])           # first edge: anchor, lower bound 0
    assert est.v_raw[0] == 0.0
    est.update(7000, [2], [5000])           # +1 count in 4000 ticks
    assert est.v_raw[0] == pytest.approx(APC * F_CLOCK / 4000, rel=1e-12)
    est.update(10500, [1], [9000])          # back across the same boundary
    assert est.v_raw[0] == 0.0
    est.update(14000, [0], [12000])         # one more count down in 3000 ticks
    assert est.v_raw[0] == pytest.approx(-APC * F_CLOCK / 3000, rel=1e-12)


def test_stop_decays_monotonically_without_sign_flip_to_exact_zero():
    w = -0.8

    def theta(t):
        return w * min(t, 0.5)

    t, raw, qd, qdd, q, th = run(theta, 1.5, decay_tau=0.01)
    after = np.where(t > 0.5 + T)[0]
    mag = np.abs(raw[after])
    assert np.all(np.diff(mag) <= 0)                    # monotone decay
    assert np.all(raw[after] <= 0)                      # never flips sign
    # never above the physical bound angle_per_count / elapsed
    t_last_edge = 0.5
    el = t[after] - t_last_edge
    assert np.all(mag <= APC / el * 1.01 + 1e-12)
    assert raw[-1] == 0.0 and qd[-1] == pytest.approx(0.0, abs=1e-9)
    # the documented rate: once overdue and below the bound, |v| shrinks by exp(-T/tau)
    ratios = mag[1:20] / mag[:19]
    assert np.all(ratios <= math.exp(-T / 0.01) * (1 + 1e-12))


def test_standstill_and_startup_without_pulses():
    est = JointEstimator([CPR, 1000, 4096], T)
    for k in range(50):
        assert est.update(3500 * k, [5, -3, 0], [-1, -1, -1]) == FAULT_NONE
    assert est.qd == [0.0, 0.0, 0.0] and est.qdd == [0.0, 0.0, 0.0]
    assert est.q == pytest.approx([5 * APC, -3 * 2 * math.pi / 1000, 0.0])
    # first pulse after startup gives a lower bound of 0 (one count), the second the interval
    assert est.update(3500 * 50, [6, -3, 0], [3500 * 50 - 100, -1, -1]) == FAULT_NONE
    assert est.v_raw[0] == 0.0
    assert est.update(3500 * 51, [7, -3, 0], [3500 * 51 - 100, -1, -1]) == FAULT_NONE
    assert est.v_raw[0] == pytest.approx(APC * F_CLOCK / 3500)


def test_startup_while_moving_gives_a_lower_bound_then_the_interval():
    w = 1.5
    t, raw, qd, qdd, q, th = run(lambda t: 0.2 + w * t, 0.1)
    assert raw[0] == 0.0
    assert 0 < raw[1] <= w and raw[1] > 0.9 * w        # (|dn| - 1) counts since startup
    assert raw[2] == pytest.approx(w, rel=1e-3)


def test_dither_gives_zero():
    est = JointEstimator([CPR], T)
    est.update(0, [10], [-1])
    est.update(3500, [11], [1000])
    est.update(7000, [12], [4000])
    assert est.v_raw[0] > 0
    est.update(10500, [12], [9000])   # edges seen, count unchanged: dither
    assert est.v_raw[0] == 0.0


@pytest.mark.parametrize("now,counts,edges,code", [
    (7000, [2], [500], FAULT_EDGE_BACKWARDS),
    (7000, [2], [8000], FAULT_EDGE_IN_FUTURE),
    (7000, [2], [1000], FAULT_COUNT_WITHOUT_EDGE),
    (7000, [5000], [6000], FAULT_ENCODER_JUMP),
    (1000, [1], [1000], FAULT_CLOCK_BACKWARDS),
])
def test_estimator_faults(now, counts, edges, code):
    est = JointEstimator([CPR], T, max_speed=10.0)
    est.update(0, [0], [-1])
    assert est.update(3500, [1], [1000]) == FAULT_NONE
    assert est.update(now, counts, edges) == code


def test_config_errors_are_clear():
    with pytest.raises(RuntimeConfigError, match="counts_per_rev"):
        JointEstimator([0], T)
    with pytest.raises(RuntimeConfigError, match="method"):
        JointEstimator([CPR], T, method="kalman")
    with pytest.raises(RuntimeConfigError, match="period"):
        JointEstimator([CPR], -1.0)
    with pytest.raises(RuntimeConfigError, match="cut-off"):
        JointEstimator([CPR], T, velocity_cutoff=200.0)


def rms_vs_lag(t, est, vfn, lags):
    return np.array([math.sqrt(np.mean((est - vfn(t - lag)) ** 2)) for lag in lags])


LAGS = np.arange(0.0, 0.04, 2.5e-4)


def estimator_comparison(A, f, fc, duration=3.0):
    """Sinusoid A sin(2 pi f t): both estimators with the same Butterworth (fc).

    Returns, per method, the lag (s) minimising the RMS error against v(t - lag), that
    RMS, and the RMS of each at the difference chain's lag (the "equal lag" figure)."""
    w = 2 * math.pi * f

    def vfn(t):
        return A * w * np.cos(w * t)

    curves = {}
    for m in ("pulse_interval", "difference"):
        t, raw, qd, qdd, q, th = run(lambda t: A * math.sin(w * t), duration, method=m,
                                     velocity_cutoff=fc, accel_cutoff=fc, sub=10)
        keep = t > 0.5
        curves[m] = rms_vs_lag(t[keep], qd[keep], vfn, LAGS)
    j = int(np.argmin(curves["difference"]))
    out = {"lag_diff": LAGS[j], "peak": A * w}
    for m, c in curves.items():
        out[m] = {"best_lag": LAGS[int(np.argmin(c))], "best_rms": float(c.min()),
                  "rms_at_diff_lag": float(c[j])}
    return out


@pytest.mark.parametrize("A,f,fc", [(0.004, 0.5, 20.0), (0.004, 0.5, 40.0), (0.02, 0.5, 40.0),
                                    (0.02, 0.5, 80.0), (0.1, 1.0, 80.0)])
def test_pulse_interval_beats_difference_at_equal_lag(A, f, fc):
    """Same low-pass, errors measured at the difference chain's best lag: PI lower RMS.

    This holds for the light filtering acceleration feedback needs (lags up to ~13 ms
    here). With heavy filtering (fc <= 20 Hz at larger amplitudes, lags >= 13-25 ms)
    differencing catches up: its quantisation noise averages out, while the pulse-interval
    estimate keeps a speed-dependent lag near reversals, where pulses are sparse (see
    bench/runtime_results.md for the table)."""
    r = estimator_comparison(A, f, fc)
    assert r["pulse_interval"]["rms_at_diff_lag"] < 0.8 * r["difference"]["rms_at_diff_lag"], r
