"""Extend wrapping hardware counters to the unbounded integers `ControllerStep.step` takes.

Encoder position counters and the edge time-stamp clock of most interface boards are 16- or
32-bit registers that wrap. The controller needs the signed cumulative count and a monotonic
tick count (both within +-(2^62 - 1)), so the driver unwraps every register once per sample:

    >>> pos = PositionUnwrapper(bits=16)       # up/down counter, wraps both ways
    >>> clk = ClockUnwrapper(bits=32)          # free-running edge clock, counts up only
    >>> counts[i] = pos.update(raw_count)      # signed cumulative count
    >>> now_ticks = clk.update(raw_clock)      # monotonic ticks

Read every register at least once per half wrap: a 16-bit position counter must not move
more than 32767 counts between two reads, and a 32-bit clock at 1 MHz wraps every 71.6 min
(a 16-bit one every 65.5 ms, still 18 samples at 3.5 ms). The edge time stamp of joint i is
unwrapped against the clock: `edge_ticks[i] = clk.unwrap_past(raw_edge_stamp)`, the latest
tick not after now with those low bits. Before the first edge a driver passes -1 (and keeps
passing the same value until an edge arrives): the estimator only looks at edge_ticks when
it changes. Pure Python integers; no allocation per call.
"""
from __future__ import annotations

__all__ = ["PositionUnwrapper", "ClockUnwrapper"]


class PositionUnwrapper:
    """Signed cumulative count from a wrapping `bits`-bit up/down counter."""

    __slots__ = ("bits", "_mod", "_half", "_raw", "value")

    def __init__(self, bits=32, start=0):
        if not (isinstance(bits, int) and 2 <= bits <= 64):
            raise ValueError(f"bits must be an integer in 2..64, got {bits!r}")
        self.bits, self._mod, self._half = bits, 1 << bits, 1 << (bits - 1)
        self._raw = None
        self.value = int(start)

    def update(self, raw):
        """The cumulative count after reading the register value `raw` (0 .. 2^bits - 1):
        the step since the last read is taken as the one in [-2^(bits-1), 2^(bits-1)). The
        first read is taken as a signed value added to `start`."""
        raw = int(raw) & (self._mod - 1)
        if self._raw is not None:
            self.value += ((raw - self._raw + self._half) & (self._mod - 1)) - self._half
        else:
            self.value += raw if raw < self._half else raw - self._mod
        self._raw = raw
        return self.value


class ClockUnwrapper:
    """Monotonic tick count from a wrapping `bits`-bit free-running clock."""

    __slots__ = ("bits", "_mod", "_raw", "value")

    def __init__(self, bits=32):
        if not (isinstance(bits, int) and 2 <= bits <= 64):
            raise ValueError(f"bits must be an integer in 2..64, got {bits!r}")
        self.bits, self._mod = bits, 1 << bits
        self._raw = None
        self.value = 0

    def update(self, raw):
        """The tick count after reading the clock register value `raw`."""
        raw = int(raw) & (self._mod - 1)
        self.value += raw if self._raw is None else (raw - self._raw) & (self._mod - 1)
        self._raw = raw
        return self.value

    def unwrap_past(self, raw_stamp):
        """The latest unwrapped tick <= the current value whose low `bits` bits are
        `raw_stamp` (an edge time stamp latched by the same clock, less than one wrap old)."""
        return self.value - ((self.value - int(raw_stamp)) & (self._mod - 1))
