"""Hostile callers of ImpedanceController.step() (the second safety review, "Runtime").

* The returned (tau, Fe) lists are output only: a caller that changes them in place
  changes neither the next torque nor the zero torque of a latched fault.
* A trajectory (or eq. 29 object trajectory) whose evaluate() raises latches
  FAULT_REFERENCE_NONFINITE with zero torque; step() does not raise.
* The range fault names the input that was out of range (t, a count or a tick).
"""
from __future__ import annotations

import pytest

from runtime import faults
from runtime.controller import ImpedanceController
from runtime.fake_hardware import SimulatedArm
from runtime.loop import EncoderReading, LoopRunner, VirtualClock
from runtime.model import load_generated

ARM = load_generated("tachi_dd3")
Q0 = [0.2, 0.6, -1.2]
T = 0.0035


def _run(ctrl, sim, steps, mutate=None, t0=0):
    """Step the controller on the simulated arm; `mutate(tau, Fe)` changes the returned
    lists in place after each step (the hostile driver). Returns the torques as commanded
    (copied before the mutation)."""
    rd = EncoderReading(ctrl.n)
    seen = []
    for _ in range(steps):
        sim.clock.advance(ctrl.period)       # one period of (virtual) time per step
        sim.read(rd)
        tau, Fe = ctrl.step(rd.t, rd.now_ticks, rd.counts, rd.edge_ticks)
        seen.append((list(tau), list(Fe), ctrl.fault))
        if mutate is not None:
            mutate(tau, Fe)
        sim.write(seen[-1][0])
    return seen


def _pair(**kw):
    ctrl = ImpedanceController(ARM, M=1.0, K=300.0, period=T, **kw)
    sim = SimulatedArm(ARM, Q0, period=T, clock=VirtualClock())
    return ctrl, sim


def friction_feed_forward(tau, Fe):
    for i in range(len(tau)):
        tau[i] += 0.5
    Fe[0] += 100.0


@pytest.mark.parametrize("mutate", [friction_feed_forward,
                                    lambda tau, Fe: (tau.clear(), Fe.clear()),
                                    lambda tau, Fe: (tau.append(7.0), Fe.extend([1.0]))],
                         ids=["add", "clear", "append"])
def test_mutating_the_returned_lists_does_not_change_the_next_result(mutate):
    ref, sim_a = _pair()
    hostile, sim_b = _pair()
    a = _run(ref, sim_a, 120)
    b = _run(hostile, sim_b, 120, mutate=mutate)
    assert a == b          # bit-identical: the returned lists are output only


def test_zero_torque_of_a_fault_cannot_be_undone_by_the_caller():
    ctrl, sim = _pair()
    _run(ctrl, sim, 50)
    ctrl.trip()
    rd = EncoderReading(ctrl.n)
    for k in range(20):
        sim.read(rd)
        tau, Fe = ctrl.step(rd.t, rd.now_ticks, rd.counts, rd.edge_ticks)
        assert tau == [0.0] * 3 and Fe == [0.0] * 3, (k, tau, Fe)
        friction_feed_forward(tau, Fe)          # +0.5 N*m per step used to accumulate
        tau.append(1.0)
    # a fault latched by bad input, with the caller's list emptied in between
    ctrl.reset()
    tau, Fe = ctrl.step(1.0, float("nan"), [0, 0, 0], [-1, -1, -1])
    assert ctrl.fault == faults.FAULT_INPUT_NONFINITE
    tau.clear()
    tau2, _ = ctrl.step(1.0, 10, [0, 0, 0], [-1, -1, -1])
    assert tau2 is tau and tau2 == [0.0, 0.0, 0.0]


class _Boom:
    """Raises from its `after`-th call on."""

    def __init__(self, after):
        self.after = after
        self.calls = 0

    def evaluate(self, t, X0, Xd0, Xdd0):
        self.calls += 1
        if self.calls > self.after:
            raise RuntimeError("trajectory generator crashed")
        X0[:] = ARM.fk_cartesian(Q0)
        Xd0[:] = Xdd0[:] = [0.0, 0.0, 0.0]


def test_a_raising_trajectory_latches_a_reference_fault_with_zero_torque():
    ctrl, sim = _pair(trajectory=_Boom(30))
    seen = _run(ctrl, sim, 60)           # step() never raises
    k = next(i for i, s in enumerate(seen) if s[2])
    assert k == 30
    assert any(abs(x) > 1.0 for x in seen[k - 1][0])          # torque before
    assert all(s[0] == [0.0] * 3 for s in seen[k:])           # zero after, every step
    assert ctrl.fault == faults.FAULT_REFERENCE_NONFINITE
    msg = ctrl.fault_message
    assert "trajectory.evaluate() raised RuntimeError" in msg and "crashed" in msg, msg
    assert "non-finite" not in msg, msg


def test_a_raising_object_trajectory_latches_a_reference_fault():
    class BadObject:
        def evaluate(self, t, X1, Xd1, Xdd1):
            raise KeyError("no such object")

    ctrl, sim = _pair(mode="error_zeroing", object_impedance=(1.0, 10.0, 100.0),
                      object_trajectory=BadObject())
    seen = _run(ctrl, sim, 20)
    assert ctrl.fault == faults.FAULT_REFERENCE_NONFINITE, ctrl.fault_message
    assert seen[-1][0] == [0.0] * 3
    assert "object_trajectory.evaluate() raised KeyError" in ctrl.fault_message


def test_a_raising_trajectory_in_the_loop_ends_at_zero_torque():
    clk = VirtualClock()
    sim = SimulatedArm(ARM, Q0, period=T, clock=clk)
    writes = []

    class Drv:
        def read(self, rd):
            sim.read(rd)

        def write(self, tau):
            writes.append(list(tau))
            sim.write(tau)

    ctrl = ImpedanceController(ARM, M=1.0, K=300.0, period=T, trajectory=_Boom(30))
    stats = LoopRunner(ctrl, Drv(), clock=clk).run(steps=100)
    assert stats.faults > 0 and writes[-1] == [0.0] * 3
    first = next(i for i, w in enumerate(writes) if i > 5 and w == [0.0] * 3)
    assert all(w == [0.0] * 3 for w in writes[first:])


@pytest.mark.parametrize("args, names, not_names", [
    ((2 ** 1100, 3500, [1, 2, 3], [-1, -1, -1]), ["t = ", "beyond a double"],
     ["count", "tick"]),
    ((T, 3500, [1, 2 ** 1100, 3], [-1, -1, -1]), ["counts[1] = "], ["t = ", "time"]),
    ((T, 2 ** 62, [1, 2, 3], [-1, -1, -1]), ["now_ticks = "], ["t = ", "time"]),
    ((T, 3500, [1, 2, 3], [-1, -1, -(2 ** 63)]), ["edge_ticks[2] = "], ["t = ", "time"]),
])
def test_the_range_fault_names_the_bad_input(args, names, not_names):
    ctrl = ImpedanceController(ARM, M=1.0, K=300.0, period=T)
    ctrl.step(*args)
    assert ctrl.fault == faults.FAULT_INPUT_RANGE
    msg = ctrl.fault_message
    assert msg.startswith("input out of range"), msg
    for s in names:
        assert s in msg, msg
    for s in not_names:
        assert s not in msg, msg
