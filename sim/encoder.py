"""Incremental-encoder model: quantized angles and edge timestamps on a counter clock.

What a real encoder board hands the control computer at a sample instant, per joint:

* ``count``: the up/down counter (signed integer), angle = count * 2 pi / counts_per_rev;
* the time stamps of the most recent edges, latched on a free-running clock
  (1 MHz by default, as the paper's pulse-width measurement circuit), in integer ticks;
* the direction of each edge (+1 counting up, -1 counting down).

The simulator calls :meth:`EncoderModel.advance` once per integration sub-step with the
true angles at both ends; edges are placed where the (linearly interpolated) angle
crosses a quantization level, then floored onto the clock.  A sample (:meth:`read`)
returns an :class:`EncoderSnapshot` per joint.

Optional noise (all off by default, reproducible through ``seed``):

* ``jitter_s``: Gaussian jitter of each edge time stamp (s, 1 sigma), kept monotonic;
* ``angle_noise_rad``: Gaussian noise added to the angle before quantization, drawn
  once per sub-step (makes the counter chatter between neighbouring levels at rest, like
  vibration or electrical noise on a real arm);
* ``offset_counts``: a fractional offset of the quantization grid (0..1), per joint;
  by default a fixed irrational-ish value so rest poses do not sit exactly on an edge.
"""
from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

TWO_PI = 2.0 * math.pi


@dataclass
class EncoderSnapshot:
    """One joint's encoder data at a sample instant (all times in clock ticks)."""
    count: int                    # signed counter value
    sample_tick: int              # clock value when the sample was taken
    edge_ticks: list              # time stamps of the edges since the previous read (oldest first)
    edge_dirs: list               # +1 / -1 per edge in edge_ticks
    last_edge_tick: int | None    # most recent edge ever seen (None before the first edge)
    prev_edge_tick: int | None    # the edge before it
    last_dir: int                 # direction of the most recent edge (0 before the first)
    rad_per_count: float          # angle per count, rad
    clock_hz: float               # counter clock, Hz

    @property
    def angle(self) -> float:
        """Quantized angle, rad."""
        return self.count * self.rad_per_count


@dataclass
class _JointState:
    level: int                    # floor((theta + noise) / delta + offset): quantization index
    count: int
    last_tick: int | None = None
    prev_tick: int | None = None
    last_dir: int = 0
    pending_ticks: list = field(default_factory=list)
    pending_dirs: list = field(default_factory=list)


class EncoderModel:
    """Quantizing incremental encoders on ``n`` joints.

    counts_per_rev: int or one per joint (the arm file's ``encoder_counts_per_rev``).
    clock_hz: edge time-stamp clock (1 MHz default).
    max_edges_kept: edges per joint kept between two reads (older ones are dropped;
        the count is always exact).
    """

    def __init__(self, counts_per_rev, n: int | None = None, clock_hz: float = 1e6,
                 jitter_s: float = 0.0, angle_noise_rad: float = 0.0, offset_counts=None,
                 seed: int = 0, max_edges_kept: int = 256):
        if isinstance(counts_per_rev, (int, float)):
            if n is None:
                raise ValueError("n is required with a scalar counts_per_rev")
            counts_per_rev = [int(counts_per_rev)] * n
        self.cpr = [int(c) for c in counts_per_rev]
        if any(c <= 0 for c in self.cpr):
            raise ValueError(f"counts_per_rev must be > 0, got {self.cpr}")
        self.n = len(self.cpr)
        if clock_hz <= 0:
            raise ValueError(f"clock_hz must be > 0, got {clock_hz}")
        self.clock_hz = float(clock_hz)
        self.delta = [TWO_PI / c for c in self.cpr]
        self.jitter_s = float(jitter_s)
        self.angle_noise = float(angle_noise_rad)
        if offset_counts is None:
            offset_counts = [0.3819660112501051] * self.n      # golden-ratio fraction
        elif isinstance(offset_counts, (int, float)):
            offset_counts = [float(offset_counts)] * self.n
        self.offset = [float(o) for o in offset_counts]
        self.rng = random.Random(seed)
        self.max_edges_kept = int(max_edges_kept)
        self.joints: list[_JointState] = []
        self._noise = [0.0] * self.n
        self._last_tick_any = [-(1 << 62)] * self.n

    # -- helpers -------------------------------------------------------------------------
    def _level(self, i: int, theta: float) -> int:
        return math.floor(theta / self.delta[i] + self.offset[i])

    def reset(self, q, t: float = 0.0) -> None:
        """Start at the true angles q: counters read the quantized angle, no edges yet."""
        self._noise = [self.rng.gauss(0.0, self.angle_noise) if self.angle_noise else 0.0
                       for _ in range(self.n)]
        self.joints = []
        for i in range(self.n):
            lv = self._level(i, q[i] + self._noise[i])
            self.joints.append(_JointState(level=lv, count=lv))
        self._last_tick_any = [-(1 << 62)] * self.n

    def tick_of(self, t: float) -> int:
        """Clock value at time t (floor)."""
        return math.floor(t * self.clock_hz + 1e-9)

    # -- integration hook ----------------------------------------------------------------
    def advance(self, t0: float, q0, t1: float, q1) -> None:
        """Register the motion from (t0, q0) to (t1, q1) (linear in between)."""
        h = t1 - t0
        for i in range(self.n):
            js = self.joints[i]
            a = q0[i] + self._noise[i]
            nz = self.rng.gauss(0.0, self.angle_noise) if self.angle_noise else 0.0
            b = q1[i] + nz
            self._noise[i] = nz
            lb = self._level(i, b)
            la = js.level
            if lb == la:
                continue
            d = self.delta[i]
            off = self.offset[i]
            step = 1 if lb > la else -1
            span = b - a
            # crossing levels: going up, level k is entered at theta = (k - off) * d;
            # going down, level k-1 is entered at theta = (k - off) * d as well
            ks = range(la + 1, lb + 1) if step > 0 else range(la, lb, -1)
            t1_tick = self.tick_of(t1)
            for k in ks:
                th = (k - off) * d
                frac = (th - a) / span if span != 0.0 else 1.0
                frac = min(1.0, max(0.0, frac))
                te = t0 + frac * h
                if self.jitter_s:
                    te += self.rng.gauss(0.0, self.jitter_s)
                tick = self.tick_of(te)
                if tick > t1_tick:
                    tick = t1_tick                           # jitter never reaches the future
                if tick < self._last_tick_any[i]:
                    tick = self._last_tick_any[i]            # stamps stay monotonic
                self._last_tick_any[i] = tick
                js.prev_tick, js.last_tick, js.last_dir = js.last_tick, tick, step
                js.count += step
                js.pending_ticks.append(tick)
                js.pending_dirs.append(step)
            js.level = lb
            if len(js.pending_ticks) > self.max_edges_kept:
                del js.pending_ticks[:-self.max_edges_kept]
                del js.pending_dirs[:-self.max_edges_kept]

    # -- sampling ------------------------------------------------------------------------
    def read(self, t: float) -> list:
        """Sample all joints at time t; clears the per-read edge lists."""
        tick = self.tick_of(t)
        out = []
        for i, js in enumerate(self.joints):
            out.append(EncoderSnapshot(js.count, tick, js.pending_ticks, js.pending_dirs,
                                      js.last_tick, js.prev_tick, js.last_dir,
                                      self.delta[i], self.clock_hz))
            js.pending_ticks, js.pending_dirs = [], []
        return out

    def quantized(self, q) -> list:
        """The angle a noise-free counter shows for true angles q (for tests and plots)."""
        return [(self._level(i, q[i])) * self.delta[i] for i in range(self.n)]
