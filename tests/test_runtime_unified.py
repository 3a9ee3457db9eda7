"""Issue 11 items 2, 3, 6, 7 in the runtime: the literal eq. A-2 estimator, the unified strategy
online (detector, recursive object estimate, bounded retune, release), eq. 29 as a control
mode and the time alignment of the force estimate. Checked against independent references
(numpy least squares, runtime.tuning's offline equations, the analytic velocity, the true
contact force of the simulated arm)."""
import math

import numpy as np
import pytest

from runtime import faults, tuning
from runtime.controller import ImpedanceController
from runtime.errors import RuntimeConfigError
from runtime.estimation import JointEstimator
from runtime.fake_hardware import SimulatedArm
from runtime.loop import EncoderReading, VirtualClock
from runtime.model import load_generated
from runtime.trajectory import MinimumJerk
from runtime.contact import ContactDetector
from runtime.unified import ObjectEstimator, retune_axis, unified_config

ARM = load_generated("tachi_dd3")
Q0 = [0.0, 0.6, -1.3]
T = 0.0035


# ----------------------------------------------------------------------------- item 2
def test_single_interval_is_the_latest_pulse_interval():
    """v = d * angle_per_count * f_clock / (T_n - T_{n-1}) from the driver's two edge times,
    0 without a previous edge, 0 on a reversal, held while the next edge is not due."""
    cpr = 1000
    apc = 2 * math.pi / cpr
    est = JointEstimator([cpr], T, method="single_interval", velocity_cutoff=140.0)
    assert est.update(0, [0], [-1], [-1]) == 0
    # an edge at 1000 ticks, no previous edge known: 0
    assert est.update(3500, [1], [1000], [-1]) == 0 and est.v_raw[0] == 0.0
    # next edge 2500 ticks later (prev = 1000): the direction is known now
    assert est.update(7000, [2], [3500], [1000]) == 0
    assert est.v_raw[0] == pytest.approx(apc * 1e6 / 2500, rel=1e-15)
    # two edges in one sample: only the latest interval counts (800 ticks), not their mean
    assert est.update(10500, [4], [10000], [9200]) == 0
    assert est.v_raw[0] == pytest.approx(apc * 1e6 / 800, rel=1e-15)
    # no edge, next edge not yet due (elapsed 700 < interval 800): held
    assert est.update(10700, [4], [10000], [9200]) == 0
    assert est.v_raw[0] == pytest.approx(apc * 1e6 / 800, rel=1e-15)
    # a reversal: the interval spans the turn, so 0
    assert est.update(14000, [3], [13000], [10000]) == 0 and est.v_raw[0] == 0.0
    # moving down now: negative
    assert est.update(17500, [2], [16000], [13000]) == 0
    assert est.v_raw[0] == pytest.approx(-apc * 1e6 / 3000, rel=1e-15)
    # a previous edge later than the latest one is a fault
    assert est.update(21000, [1], [20000], [20500]) == faults.FAULT_EDGE_BACKWARDS


def test_single_interval_lags_half_a_sample_less_than_the_average():
    """Fig. A-1 comparison at a fine encoder (many edges per sample): the sample average
    lags the analytic velocity by about T/2 more than the latest interval."""
    from sim.exp_estimation import single_interval_comparison
    r = single_interval_comparison(fast=True, cprs=(163840,))
    d = r["lag_difference_163840cpr"]
    assert d["raw_s"] == pytest.approx(T / 2, abs=3e-4)
    assert d["filtered_s"] == pytest.approx(T / 2, abs=3e-4)
    # ... and pays with the timing noise of a single interval
    assert (r["single_interval_163840cpr"]["raw_velocity_rms_after_lag"]
            > 3 * r["pulse_interval_163840cpr"]["raw_velocity_rms_after_lag"])


def test_single_interval_needs_prev_edges():
    c = ImpedanceController(ARM, estimator="single_interval", K=300.0)
    c.step(0.0, 0, [0, 0, 0], [-1] * 3)
    assert c.fault == faults.FAULT_INPUT_INVALID and "prev_edge_ticks" in c.fault_message
    assert c.tau == [0.0, 0.0, 0.0]


# ----------------------------------------------------------------------------- helpers
def run(ctrl, steps, contact, q0=Q0, record=None):
    clk = VirtualClock()
    sim = SimulatedArm(ARM, q0, period=ctrl.period, clock=clk, contact=contact)
    rd = EncoderReading(3)
    for k in range(steps):
        clk.advance(ctrl.period)
        sim.read(rd)
        tau, Fe = ctrl.step(rd.t, rd.now_ticks, rd.counts, rd.edge_ticks, rd.prev_edge_ticks)
        if record is not None:
            record(k, sim, ctrl)
        sim.write(tau)
    return sim


def wall(x_wall, k, b=0.0):
    """A spring-damper wall at x = x_wall (material at x > x_wall), normal -x."""
    def f(t, X, Xd):
        d = X[0] - x_wall
        if d <= 0.0:
            return (0.0, 0.0, 0.0)
        return (-max(0.0, k * d + b * Xd[0]), 0.0, 0.0)
    return f


# ----------------------------------------------------------------------------- item 7
def test_force_alignment_reduces_the_force_estimate_error():
    """A 3 Hz sinusoidal push along x: the estimate with the torque through the same filter
    as qdd is closer to the true force than with this period's raw torque."""
    X = ARM.fk_cartesian(Q0)
    push = lambda t, X_, Xd: (8.0 * math.sin(2 * math.pi * 3.0 * t) + 8.0, 0.0, 0.0)  # noqa: E731
    err = {}
    for fa in (False, True):
        c = ImpedanceController(ARM, M=1.0, K=400.0, X_hold=X, force_alignment=fa)
        e = []
        run(c, 600, push, record=lambda k, sim, ctrl: e.append(ctrl.Fe[0] - sim.Fe[0]) if k > 100 else None)
        err[fa] = float(np.sqrt(np.mean(np.square(e))))
    assert err[True] < 0.7 * err[False], err


# ----------------------------------------------------------------------------- item 6
def test_eq29_error_zeroing_converges_where_eq8_settles_at_the_unified_motion():
    """Pressing 10 mm into a known 2000 N/m wall: eq. 8 settles at eq. 18's Xe
    (e = X - X0 = -K'/(K + K') * 10 mm); eq. 29 with the known object drives e to 0."""
    X = ARM.fk_cartesian(Q0)
    xw = X[0] + 0.005
    X0 = [X[0] + 0.015, X[1], X[2]]
    kw_, bw = 2000.0, 20.0
    K = 300.0
    traj = MinimumJerk(X, X0, 0.5, t0=0.3)
    errs = {}
    for mode in ("impedance", "error_zeroing"):
        kw = {}
        if mode == "error_zeroing":
            kw = dict(object_impedance=(0.0, [bw, 0.0, 0.0], [kw_, 0.0, 0.0]),
                      object_trajectory=[xw, X[1], X[2]])
        c = ImpedanceController(ARM, M=1.0, K=K, trajectory=traj, mode=mode, **kw)
        e = []
        sim = run(c, 800, wall(xw, kw_, bw),
                  record=lambda k, sim, ctrl: e.append(ARM.fk_cartesian(sim.q)[0] - X0[0]))
        assert c.fault == 0
        errs[mode] = np.asarray(e)
    e_xe = -kw_ / (K + kw_) * (X0[0] - xw)                  # eq. 18: Xe - X0
    # (within the Coulomb-friction band: ~1 N at the tool, 0.4 mm against 2300 N/m)
    assert errs["impedance"][-50:].mean() == pytest.approx(e_xe, rel=0.1)
    ez = np.abs(errs["error_zeroing"])
    assert ez[-200:].max() < 0.06 * abs(e_xe)              # converged to (almost) 0 and stays
    assert ez[200:250].max() > 0.2 * abs(e_xe)             # from an error it had in contact


def test_eq29_mode_needs_the_object():
    with pytest.raises(RuntimeConfigError, match="object_impedance") as e:
        ImpedanceController(ARM, mode="error_zeroing")
    assert e.value.rule == "mode"
    with pytest.raises(RuntimeConfigError, match="mode"):
        ImpedanceController(ARM, mode="hybrid")
    with pytest.raises(RuntimeConfigError, match="only with"):
        ImpedanceController(ARM, object_impedance=(1.0, 1.0, 1.0))


# ----------------------------------------------------------------------------- item 3 parts
def test_contact_detector_threshold_hysteresis_onset_release():
    d = ContactDetector(T, contact_on=2.0, contact_off=1.0, onset_time=2 * T, release_time=3 * T)
    seq = [0.5, 2.5, 0.5, 2.5, 2.5, 1.5, 0.5, 0.5, 1.2, 0.5, 0.5, 0.5, 3.0]
    states = []
    for f in seq:
        d.update([0.0, -f, 0.0])                  # the sign does not matter
        states.append(d.contact[1])
    assert states == [False, False, False, False, True, True, True, True, True, True, True,
                      False, False]
    assert d.contact[0] is False and d.contact[2] is False


def test_object_estimator_matches_batch_least_squares():
    """Noise-free synthetic contact (eq. 15): the two RLS stages recover K', c, and with
    excitation M', B'; K' and c agree with numpy's batch least squares on the same model."""
    rng = np.random.default_rng(1)
    Mo, Bo, Ko, X1 = 0.4, 12.0, 3000.0, 0.6
    t = np.arange(0, 1.0, T)
    X = 0.6 + 0.004 * (1 - np.cos(2 * np.pi * 1.3 * t)) + 0.0005 * np.sin(2 * np.pi * 7 * t)
    Xd = np.gradient(X, T)
    Xdd = np.gradient(Xd, T)
    Fe = -Mo * Xdd - Bo * Xd - Ko * (X - X1)
    est = ObjectEstimator(forgetting=1.0, prior_sd=(5.0, 300.0, 1e6, 100.0), n=1)
    Xc = X[0]
    est.start(0, Xc)
    for x, v, a, f in zip(X, Xd, Xdd, Fe):
        est.update(0, x, v, a, f)
    th = est.theta[0]
    A = np.column_stack([-Xdd, -Xd, -(X - Xc), np.ones_like(X)])
    ref = np.linalg.lstsq(A, Fe, rcond=None)[0]
    assert ref[2] == pytest.approx(Ko, rel=1e-6)           # the reference itself is exact
    assert th[2] == pytest.approx(Ko, rel=0.02)
    assert est.contact_position(0) == pytest.approx(X1, abs=2e-4)
    # stage 2 fits M', B' to what stage 1 leaves: M' close, B' biased low (stage 1 took the
    # part of B' Xd that correlates with X - Xc); the retune uses their lower bounds
    assert th[0] == pytest.approx(Mo, abs=0.1) and 0.3 * Bo < th[1] < 1.2 * Bo
    assert est.k_rel_sd(0) < 0.01
    del rng


def test_retune_axis_is_eq27_until_the_delay_bound():
    """Below the bound retune_axis equals runtime.tuning.retune_critical (eq. 27*); above it
    B stops at B_max with M kept, flagged not critical."""
    M, K, mo, bo, ko = 0.5, 1000.0, 0.2, 5.0, 3000.0
    ref = tuning.retune_critical([M], [K], [mo], [bo], [ko])
    Mn, Bn, crit = retune_axis(M, K, mo, bo, ko, B_max=1e9, B_min=0.0)
    assert (Mn, crit) == (M, True) and Bn == pytest.approx(ref.B[0], rel=1e-14)
    ref = tuning.retune_critical([M], [K], [mo], [bo], [3e4])
    assert ref.B[0] > 80.0
    assert retune_axis(M, K, mo, bo, 3e4, B_max=80.0, B_min=0.0) == (M, 80.0, False)
    # an object that damps more than critical: B_min
    assert retune_axis(M, K, 0.0, 1e4, 10.0, B_max=80.0, B_min=3.0) == (M, 3.0, True)


def test_unified_settings_are_checked():
    with pytest.raises(RuntimeConfigError, match="forgetting"):
        unified_config({"forgetting": 1.5}, T)
    with pytest.raises(RuntimeConfigError, match="unknown"):
        unified_config({"windw": 1.0}, T)
    with pytest.raises(RuntimeConfigError, match="diagonal"):
        ImpedanceController(ARM, M=[1, 0.1, 0, 0.1, 1, 0, 0, 0, 1], K=300.0, unified=True)
    assert unified_config(True, T)["compute_delay"] == T


def test_unified_strategy_estimates_retunes_and_releases_in_the_runtime():
    """SimulatedArm pressing into a 3000 N/m wall and back out: contact detected, K' within
    10 %, the retuned B equals eq. 27* with the estimate (bounded), and the free-space
    target returns after the release."""
    X = ARM.fk_cartesian(Q0)
    xw = X[0] + 0.004
    d = 10.0 * (1000.0 + 3000.0) / (1000.0 * 3000.0)
    X0 = [xw + d, X[1], X[2]]

    class Traj:
        a = MinimumJerk(X, X0, 1.5, t0=0.1)
        b = MinimumJerk(X0, X, 1.0, t0=2.6)

        def evaluate(self, t, X0_, Xd0, Xdd0):
            (self.a if t < 2.6 else self.b).evaluate(t, X0_, Xd0, Xdd0)
    c = ImpedanceController(ARM, M=0.5, B=80.0, K=1000.0, trajectory=Traj(), unified={},
                            blend_time=0.02, contact_on=1.5, contact_off=0.75)
    seen = {"contact": False, "B": []}

    def rec(k, sim, ctrl):
        if ctrl.contact[0]:
            seen["contact"] = True
            seen["B"].append(ctrl.B[0])
        if k == int(2.5 / T):
            seen["K"] = ctrl.unified.estimate[0][2]
            seen["used"] = list(ctrl.unified.object_used[0])
            seen["Bmax"] = ctrl.unified.B_max[0]
            seen["B_target"] = ctrl.unified.B_use[0]
    run(c, int(4.0 / T), wall(xw, 3000.0, 5.0), record=rec)
    assert c.fault == 0 and seen["contact"]
    assert seen["K"] == pytest.approx(3000.0, rel=0.10)
    m, b, k = seen["used"]
    M, B, _ = retune_axis(0.5, 1000.0, m, b, k, seen["Bmax"], 0.0)
    assert seen["B_target"] == pytest.approx(B, rel=1e-12) and B != 80.0
    assert c.unified.retunes >= 1
    assert not c.contact[0] and c.B[0] == 80.0 and c.M[0] == 0.5      # released


# ----------------------------------------------------------------------------- experiment 7
@pytest.fixture(scope="module")
def exp7(tmp_path_factory):
    from sim.exp_unified import exp_unified
    return exp_unified(str(tmp_path_factory.mktemp("exp7")), fast=True,
                       objects=["soft", "medium", "stiff"])


def test_experiment7_unified_meets_the_criteria_where_the_delay_allows(exp7):
    """K' within 10 % within 0.5 s of contact, transient overshoot <= 5 % of the commanded
    force, no contact loss, free-space target after the release (sim.exp_unified._passes)."""
    p = exp7["pass"]
    assert p["unified_soft"] and p["unified_medium"], exp7["runs"]
    for obj in ("soft", "medium"):
        r = exp7["runs"][f"{obj}/unified"]
        assert r["K_within_10pct_after_s"] <= 0.5 and r["overshoot_pct_of_commanded"] <= 5.0
        assert not r["contact_lost_while_held"] and r["released_to_free_target"]


def test_experiment7_stiff_object_hits_the_delay_bound_and_fixed_aggressive_goes_unstable(exp7):
    """Against 3e4 N/m critical damping needs more damping than the loop delay allows: the
    retune stops at B_max (runtime.tuning.delay_damping_limit); the fixed target critically
    damped without regard to the delay loses contact / diverges."""
    r = exp7["runs"]["stiff/unified"]
    assert r["B_retuned"] == pytest.approx(r["B_max"], rel=0.02)
    assert exp7["pass"]["bounded_retune_stiff"] and exp7["pass"]["aggressive_unstable_stiff"]
    assert exp7["criterion_per_object"]["stiff"] is False       # as documented
    assert set(exp7["pass"]) == {"unified_soft", "unified_medium", "bounded_retune_stiff",
                                 "aggressive_unstable_stiff"}
    a = exp7["runs"]["stiff/aggressive"]
    assert a["diverged"] or a["contact_lost_while_held"]
