"""Fixed-rate loop runner, the hardware-interface protocol and timing statistics.

A real driver implements `HardwareInterface`:

    class MyDriver:
        def read(self, reading: EncoderReading) -> None:
            # fill reading.t (s), reading.now_ticks (edge-clock ticks at the sample),
            # reading.counts[i] and reading.edge_ticks[i] (ints, unwrapped, per joint)
            # and reading.prev_edge_ticks[i] (the edge before the latest; -1: none), which
            # the "single_interval" estimator (eq. A-2 literally) needs
        def write(self, tau) -> None:
            # send the joint torques (N*m) to the amplifiers

`LoopRunner(controller, hardware).run(steps)` releases a step every `period` seconds
(default: the controller's, 3.5 ms in the paper; 1e-4 s and below work, limited by the
machine), sleeping until shortly before the release time and spinning the rest. Each
step is read -> controller.step -> write. It records the step duration (read to write),
the actual release-to-release period, and the missed deadlines (a step that ends after
the next release time; the schedule then re-phases instead of bursting to catch up).

Every exit from `run()`, normal or not (an exception in the driver's read() or write(),
in step(), in on_step, or Ctrl-C), writes zero torque (the documented safe value) once and
latches a fault naming the cause (FAULT_LOOP_STOPPED, FAULT_LOOP_EXCEPTION); an exception
is then re-raised.

`VirtualClock` makes runs deterministic in tests: sleeping advances it.
"""
from __future__ import annotations

import math
import signal
import threading
import time
from array import array
from typing import Protocol

from .errors import RuntimeConfigError
from .faults import FAULT_LOOP_EXCEPTION, FAULT_LOOP_STOPPED


class EncoderReading:
    """Preallocated per-sample input of the controller: t (s), now_ticks, and per joint the
    count, the tick of the latest edge and of the edge before it (-1: none yet)."""
    __slots__ = ("t", "now_ticks", "counts", "edge_ticks", "prev_edge_ticks")

    def __init__(self, n):
        self.t = 0.0
        self.now_ticks = 0
        self.counts = [0] * n
        self.edge_ticks = [-1] * n
        self.prev_edge_ticks = [-1] * n


class HardwareInterface(Protocol):
    def read(self, reading: EncoderReading) -> None: ...

    def write(self, tau) -> None: ...


class VirtualClock:
    """A clock whose sleep() advances it (for deterministic simulated runs)."""

    def __init__(self, t0=0.0):
        self.t = float(t0)

    def __call__(self):
        return self.t

    def sleep(self, dt):
        if dt > 0:
            self.t += dt

    def advance(self, dt):
        self.t += dt


def _percentile(sorted_vals, p):
    if not sorted_vals:
        return math.nan
    k = (len(sorted_vals) - 1) * p / 100.0
    lo = math.floor(k)
    hi = min(lo + 1, len(sorted_vals) - 1)
    return sorted_vals[lo] + (sorted_vals[hi] - sorted_vals[lo]) * (k - lo)


class TimingStats:
    """Step durations, release periods and missed deadlines of a run (seconds)."""

    def __init__(self, period, durations, periods, missed, faults, steps):
        self.period = period
        self.durations = durations
        self.periods = periods
        self.missed = missed
        self.faults = faults
        self.steps = steps

    def duration_percentiles(self, ps=(50, 90, 99, 99.9, 100)):
        s = sorted(self.durations[:self.steps])
        return {p: _percentile(s, p) for p in ps}

    @property
    def jitter(self):
        """(rms, max |period - nominal|) of the release-to-release periods, s."""
        p = self.periods[:max(self.steps - 1, 0)]
        if not p:
            return (0.0, 0.0)
        dev = [x - self.period for x in p]
        return (math.sqrt(sum(d * d for d in dev) / len(dev)), max(abs(d) for d in dev))

    def summary(self) -> dict:
        pc = self.duration_percentiles()
        rms, mx = self.jitter
        return {"steps": self.steps, "period_s": self.period,
                "step_p50_s": pc[50], "step_p90_s": pc[90], "step_p99_s": pc[99],
                "step_p99.9_s": pc[99.9], "step_max_s": pc[100],
                "jitter_rms_s": rms, "jitter_max_s": mx, "missed_deadlines": self.missed,
                "faults": self.faults}

    def __str__(self):
        s = self.summary()
        return (f"{s['steps']} steps at {s['period_s'] * 1e3:.3f} ms: step p50 {s['step_p50_s'] * 1e6:.1f} us, "
                f"p99 {s['step_p99_s'] * 1e6:.1f} us, max {s['step_max_s'] * 1e6:.1f} us; jitter rms "
                f"{s['jitter_rms_s'] * 1e6:.1f} us, max {s['jitter_max_s'] * 1e6:.1f} us; "
                f"missed deadlines {s['missed_deadlines']}; fault steps {s['faults']}")


class LoopRunner:
    """Run controller.step at a fixed rate against a HardwareInterface."""

    def __init__(self, controller, hardware, period=None, clock=None, sleep=None, spin=2e-4,
                 on_step=None):
        self.controller = controller
        self.hardware = hardware
        p = getattr(controller, "period", None) if period is None else period
        if not (isinstance(p, (int, float)) and math.isfinite(p) and p > 0):
            raise RuntimeConfigError(f"loop period must be a positive number of seconds, got {p!r}")
        self.period = float(p)
        if clock is None:
            clock = time.perf_counter
        if sleep is None:
            sleep = getattr(clock, "sleep", time.sleep)
        if isinstance(clock, VirtualClock):
            spin = 0.0          # a virtual clock only moves when slept on
        self.clock = clock
        self.sleep = sleep
        self.spin = float(spin)
        self.on_step = on_step
        for name in ("read", "write"):
            if not callable(getattr(hardware, name, None)):
                raise RuntimeConfigError(f"hardware must implement {name}() (see runtime.loop.HardwareInterface)")
        self.reading = EncoderReading(controller.n)
        self.reading_n = controller.n
        self.stats = None

    def run(self, steps=None, duration=None) -> TimingStats:
        """Run `steps` steps (or `duration` seconds). Returns the TimingStats (also kept
        in `self.stats`, for a run that ended by an exception too).

        Every exit, normal or not, writes zero torque to the hardware exactly once and
        latches a fault in the controller naming the cause: FAULT_LOOP_STOPPED when the
        steps are done, FAULT_LOOP_EXCEPTION when the driver's read() or write(), step(),
        on_step, the clock or Ctrl-C (KeyboardInterrupt) raised; the exception is then
        re-raised. Ctrl-C during that final write is held back until it is done. Call
        controller.reset() before running again."""
        if steps is None:
            if duration is None:
                raise RuntimeConfigError("run() needs steps= or duration=")
            steps = int(math.ceil(duration / self.period))
        steps = int(steps)
        if steps <= 0:
            raise RuntimeConfigError(f"steps must be positive, got {steps}")
        durations = array("d", bytes(8 * steps))
        periods = array("d", bytes(8 * steps))
        clock, sleep, spin, period = self.clock, self.sleep, self.spin, self.period
        hw, ctrl, rd, on_step = self.hardware, self.controller, self.reading, self.on_step
        missed = 0
        faults = 0
        done = 0
        k = 0
        where = "clock()"
        self.stats = TimingStats(period, durations, periods, missed, faults, done)
        try:
            release = clock()
            last_start = None
            for k in range(steps):
                # wait for the release time: sleep coarse, spin fine
                where = "the wait for the release time"
                while True:
                    now = clock()
                    rem = release - now
                    if rem <= 0:
                        break
                    if rem > spin:
                        sleep(rem - spin)
                start = clock()
                if last_start is not None:
                    periods[k - 1] = start - last_start
                last_start = start
                where = "hardware.read()"
                hw.read(rd)
                where = "controller.step()"
                tau, Fe = ctrl.step(rd.t, rd.now_ticks, rd.counts, rd.edge_ticks, rd.prev_edge_ticks)
                where = "hardware.write()"
                hw.write(tau)
                end = clock()
                durations[k] = end - start
                if ctrl.fault:
                    faults += 1
                if on_step is not None:
                    where = "on_step()"
                    on_step(k, rd, tau, Fe)
                done = k + 1
                release += period
                if end > release:
                    missed += 1
                    release = end + (period - (end - release) % period)  # re-phase on the grid
        except BaseException as e:
            self.stats = TimingStats(period, durations, periods, missed, faults, done)
            cause = "Ctrl-C" if isinstance(e, KeyboardInterrupt) else "an exception"
            self._safe_stop(FAULT_LOOP_EXCEPTION,
                            f"{cause} in {where} at step {k}: {type(e).__name__}: {e}", e)
            raise
        self.stats = TimingStats(period, durations, periods, missed, faults, done)
        self._safe_stop(FAULT_LOOP_STOPPED, f"run() completed {done} steps", None)
        return self.stats

    def _safe_stop(self, code, detail, exc):
        """Latch `code` in the controller and write zero torque once. With `exc` (the
        exception ending the loop) a failure here is added to its notes; on a normal exit
        it is raised (after the zero write was attempted)."""
        ctrl = self.controller
        errors = []
        hold = _HeldSigint()
        with hold:
            try:
                prior = ""
                if getattr(ctrl, "fault", 0) and code == FAULT_LOOP_EXCEPTION:
                    prior = f"; the controller had latched: {getattr(ctrl, 'fault_message', ctrl.fault)}"
                trip = getattr(ctrl, "trip", None)
                if trip is not None:
                    try:
                        trip(code, -1, detail + prior)
                    except TypeError:           # a controller with a plain trip(code)
                        trip(code)
            except Exception as e:              # a broken controller
                errors.append(e)
            try:
                self.hardware.write([0.0] * self.reading_n)
            except Exception as e:
                errors.append(e)
        for e in errors:
            if exc is not None:
                exc.add_note(f"while stopping the loop safely: {type(e).__name__}: {e}")
        if hold.held and exc is not None:
            exc.add_note("a further Ctrl-C arrived while zero torque was written; it was held back")
        if errors and exc is None:
            raise errors[0]
        hold.redeliver(exc is None)


class _HeldSigint:
    """Hold back SIGINT (Ctrl-C) inside the block, in the main thread (elsewhere: no-op).
    redeliver(True) raises the held signal again through the previous handler."""

    def __init__(self):
        self.held = False
        self._old = None
        self._active = False

    def _hold(self, signum, frame):
        self.held = True

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            try:
                self._old = signal.signal(signal.SIGINT, self._hold)
                self._active = True
            except (ValueError, OSError, TypeError):
                self._active = False
        return self

    def __exit__(self, *exc_info):
        if self._active:
            signal.signal(signal.SIGINT, self._old if self._old is not None else signal.SIG_DFL)
            self._active = False
        return False

    def redeliver(self, now):
        if self.held and now:
            self.held = False
            signal.raise_signal(signal.SIGINT)
