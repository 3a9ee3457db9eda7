"""Fixed-rate loop runner, hardware protocol and timing statistics."""
import math

import numpy as np
import pytest

from runtime.controller import ImpedanceController
from runtime.errors import RuntimeConfigError
from runtime.faults import FAULT_LOOP_STOPPED
from runtime.loop import LoopRunner, TimingStats, VirtualClock
from runtime.model import load_generated
from runtime.fake_hardware import SimulatedArm

ARM = load_generated("tachi_dd3")
Q0 = [0.2, 0.6, -1.2]


def make(T, clock=None):
    sim = SimulatedArm(ARM, Q0, period=T, clock=clock)
    ctrl = ImpedanceController(ARM, M=1.0, K=300.0, period=T, velocity_cutoff=min(40.0, 0.2 / T),
                               accel_cutoff=min(20.0, 0.1 / T))
    return sim, ctrl


def test_virtual_clock_run_is_exactly_periodic():
    clk = VirtualClock()
    sim, ctrl = make(0.0035, clk)
    stats = LoopRunner(ctrl, sim, clock=clk).run(steps=100)
    assert stats.steps == 100 and sim.writes == 101      # 100 steps + the final zero torque
    assert stats.missed == 0 and stats.faults == 0
    rms, mx = stats.jitter
    assert mx < 1e-12
    assert sim.t == pytest.approx(99 * 0.0035)
    assert ctrl.fault == FAULT_LOOP_STOPPED and "completed 100 steps" in ctrl.fault_message
    assert sim.tau == [0.0, 0.0, 0.0]


class SlowHardware:
    """Every 10th read takes 1.5 periods (virtual time)."""

    def __init__(self, sim, clk, T):
        self.sim, self.clk, self.T, self.k = sim, clk, T, 0

    def read(self, rd):
        self.k += 1
        if self.k % 10 == 0:
            self.clk.advance(1.5 * self.T)
        self.sim.read(rd)

    def write(self, tau):
        self.sim.write(tau)


def test_missed_deadlines_are_counted_and_the_schedule_rephases():
    T = 0.001
    clk = VirtualClock()
    sim, ctrl = make(T, clk)
    stats = LoopRunner(ctrl, SlowHardware(sim, clk, T), clock=clk).run(steps=100)
    assert stats.missed == 10
    pc = stats.duration_percentiles()
    assert pc[100] == pytest.approx(1.5 * T) and pc[50] == 0.0
    # after an overrun the next release is the next grid point: a 2 T gap, never a burst
    assert min(stats.periods[:99]) == pytest.approx(T)
    assert max(stats.periods[:99]) == pytest.approx(2 * T)
    assert "missed deadlines 10" in str(stats)


@pytest.mark.parametrize("T,steps", [(0.0035, 60), (0.001, 200), (0.0001, 500)])
def test_real_clock_run_records_statistics(T, steps):
    sim, ctrl = make(T)
    sim.clock = None               # advance the simulation per step instead of by wall time
    orig_read = sim.read

    def read(rd):
        sim.advance_to(sim.t + T)
        orig_read(rd)

    sim.read = read
    stats = LoopRunner(ctrl, sim, period=T).run(steps=steps)
    s = stats.summary()
    assert s["steps"] == steps and sim.writes == steps + 1
    assert 0 < s["step_p50_s"] <= s["step_p99_s"] <= s["step_max_s"]
    # the statistics recomputed independently (numpy) from the recorded samples
    d = np.asarray(stats.durations[:steps])
    p = np.asarray(stats.periods[:steps - 1])
    assert len(p) == steps - 1 and np.all(p > 0)
    assert s["step_max_s"] == d.max()
    assert d.min() <= s["step_p50_s"] <= d.max()
    assert s["jitter_rms_s"] == pytest.approx(np.sqrt(np.mean((p - T) ** 2)), rel=1e-12)
    assert s["jitter_max_s"] == pytest.approx(np.abs(p - T).max(), rel=1e-12)
    # a step longer than a period always misses its deadline, and every miss but the last
    # step's delays the next release (a period longer than T)
    assert int(np.sum(d > T)) <= s["missed_deadlines"] <= int(np.sum(p > T)) + 1
    assert isinstance(stats, TimingStats) and s["period_s"] == T


def test_loop_configuration_errors():
    sim, ctrl = make(0.0035)
    with pytest.raises(RuntimeConfigError, match="read"):
        LoopRunner(ctrl, object())
    with pytest.raises(RuntimeConfigError, match="period"):
        LoopRunner(ctrl, sim, period=-1)
    with pytest.raises(RuntimeConfigError, match="steps"):
        LoopRunner(ctrl, sim).run()
    # the period defaults to the controller's, and an explicit one wins
    assert LoopRunner(ctrl, sim, clock=VirtualClock()).period == ctrl.period == 0.0035
    assert LoopRunner(ctrl, sim, period=0.001, clock=VirtualClock()).period == 0.001
