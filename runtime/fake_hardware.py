"""Fake hardware for tests and the simulator (pure Python): one encoder model, one RK4 step,
and a simulated arm behind the runtime.loop hardware interface.

`EncoderModel` turns true joint angles into what an encoder board with an edge time-stamp
clock reports at a sample instant, per joint:

* ``count``: the up/down counter (signed integer), floor(theta / angle_per_count + offset);
* the time stamps of the edges since the last read and of the most recent edge, latched on a
  free-running clock (1 MHz by default, as the paper's pulse-width circuit), in integer
  ticks, with each edge's direction (+1 counting up, -1 counting down).

:meth:`EncoderModel.advance` registers the motion over one integration sub-step (true angles
at both ends, linear in between); edges lie where the angle crosses a quantization level,
floored onto the clock. :meth:`EncoderModel.read` returns one :class:`EncoderSnapshot` per
joint. Optional noise (off by default, reproducible through ``seed``): ``jitter_s`` Gaussian
jitter of each edge stamp (s, 1 sigma, kept monotonic); ``angle_noise_rad`` Gaussian noise on
the angle before quantization, one draw per sub-step; ``offset_counts`` the fractional offset
of the quantization grid (0..1) per joint (by default a golden-ratio fraction, so that rest
poses do not sit exactly on an edge; SimulatedArm and edges_from_function use 0, i.e.
count = floor(theta / delta)).

`rk4_step` is the classical fixed-step RK4 both simulators use (this module's SimulatedArm and
sim.simulator.Simulator, which adds environment states).

`SimulatedArm` integrates the generated forward dynamics (torque held over each control
period, `substeps` per period) with an optional external task-space force
`contact(t, X, Xd) -> Fe`, and implements runtime.loop's hardware interface (read / write)
on a virtual or real clock.

`edges_from_function` samples an analytic joint angle through the encoder model (estimator
tests and benches).
"""
from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

from .errors import RuntimeConfigError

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
                raise RuntimeConfigError("n is required with a scalar counts_per_rev")
            counts_per_rev = [int(counts_per_rev)] * n
        self.cpr = [int(c) for c in counts_per_rev]
        if any(c <= 0 for c in self.cpr):
            raise RuntimeConfigError(f"counts_per_rev must be > 0, got {self.cpr}")
        self.n = len(self.cpr)
        if clock_hz <= 0:
            raise RuntimeConfigError(f"clock_hz must be > 0, got {clock_hz}")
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


def rk4_step(deriv, t, q, qd, s, h):
    """One classical RK4 step of q' = qd, qd' = qdd, s' = sd over h, s.

    deriv(t, q, qd, s) -> (qdd, sd): accelerations (n) and the derivative of the extra states
    s (any length, e.g. an environment's). Lists in, lists out: (q, qd, s) at t + h."""
    n = len(q)
    ns = len(s)
    a1, s1 = deriv(t, q, qd, s)
    qa = [q[i] + 0.5 * h * qd[i] for i in range(n)]
    va = [qd[i] + 0.5 * h * a1[i] for i in range(n)]
    sa = [s[j] + 0.5 * h * s1[j] for j in range(ns)]
    a2, s2 = deriv(t + 0.5 * h, qa, va, sa)
    qb = [q[i] + 0.5 * h * va[i] for i in range(n)]
    vb = [qd[i] + 0.5 * h * a2[i] for i in range(n)]
    sb = [s[j] + 0.5 * h * s2[j] for j in range(ns)]
    a3, s3 = deriv(t + 0.5 * h, qb, vb, sb)
    qc = [q[i] + h * vb[i] for i in range(n)]
    vc = [qd[i] + h * a3[i] for i in range(n)]
    sc = [s[j] + h * s3[j] for j in range(ns)]
    a4, s4 = deriv(t + h, qc, vc, sc)
    h6 = h / 6.0
    qn = [q[i] + h6 * (qd[i] + 2.0 * va[i] + 2.0 * vb[i] + vc[i]) for i in range(n)]
    vn = [qd[i] + h6 * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i]) for i in range(n)]
    sn = [s[j] + h6 * (s1[j] + 2.0 * s2[j] + 2.0 * s3[j] + s4[j]) for j in range(ns)]
    return qn, vn, sn


def edges_from_function(theta_fn, counts_per_rev, period, duration, f_clock=1e6, sub=20, t0=0.0):
    """Sample an analytic joint angle theta_fn(t): returns lists (t, now_ticks, count,
    edge_ticks, theta) at each sampling instant k*period, with `sub` encoder sub-steps per
    period (the edge times are interpolated within a sub-step); edge_ticks is -1 before the
    first edge."""
    enc = EncoderModel([counts_per_rev], clock_hz=f_clock, offset_counts=0.0)
    enc.reset([theta_fn(t0)], t0)
    out_t, out_now, out_c, out_e, out_th = [], [], [], [], []
    nsteps = int(round(duration / period))
    h = period / sub
    for k in range(nsteps + 1):
        tk = t0 + k * period
        if k > 0:
            for j in range(1, sub + 1):
                ta = t0 + (k - 1) * period + (j - 1) * h
                tj = t0 + (k - 1) * period + j * h
                enc.advance(ta, [theta_fn(ta)], tj, [theta_fn(tj)])
        r = enc.read(tk)[0]
        out_t.append(tk)
        out_now.append(r.sample_tick)
        out_c.append(r.count)
        out_e.append(-1 if r.last_edge_tick is None else r.last_edge_tick)
        out_th.append(theta_fn(tk))
    return out_t, out_now, out_c, out_e, out_th


class SimulatedArm:
    """A rigid-body simulation of the generated arm with encoders (fake hardware).

    read(reading) and write(tau) follow runtime.loop.HardwareInterface. The simulation
    starts at `clock()` (0 without a clock) and is advanced to `clock()` on every read (or
    explicitly with advance_to)."""

    def __init__(self, model, q0, qd0=None, period=0.0035, substeps=8, f_clock=1e6, space="cartesian",
                 contact=None, clock=None, counts_per_rev=None):
        self.model = model
        n = self.n = model.N_JOINTS
        self.q = [float(x) for x in q0]
        self.qd = [0.0] * n if qd0 is None else [float(x) for x in qd0]
        self.tau = [0.0] * n
        # the simulation starts at the clock's current time (a real clock such as
        # time.perf_counter reads hours, not 0), else at 0
        self.t = 0.0 if clock is None else float(clock())
        self.h = period / substeps
        self.f_clock = f_clock
        self.fd = getattr(model, "forward_dynamics_" + space)
        self.fk = getattr(model, "fk_" + space)
        self.jac = getattr(model, "jacobian_" + space)
        self.contact = contact
        self._clock = clock
        self._advanced = False
        cpr = model.ENCODER_COUNTS_PER_REV if counts_per_rev is None else counts_per_rev
        self.encoder = EncoderModel(list(cpr), clock_hz=f_clock, offset_counts=0.0)
        self.encoder.reset(self.q, self.t)
        self.Fe = [0.0, 0.0, 0.0]
        self.writes = 0

    @property
    def clock(self):
        return self._clock

    @clock.setter
    def clock(self, clock):
        """Setting a clock on a simulation that has not advanced yet starts it at the
        clock's current time (as passing it to the constructor does)."""
        self._clock = clock
        if clock is not None and not self._advanced:
            self._rebase(float(clock()))

    def _rebase(self, t0):
        self.t = t0

    def _force(self, t, q, qd):
        if self.contact is None:
            return (0.0, 0.0, 0.0)
        X = self.fk(q)
        J = self.jac(q)
        Xd = [sum(J[3 * r + c] * qd[c] for c in range(self.n)) for r in range(3)]
        return self.contact(t, X, Xd)

    def _acc(self, t, q, qd):
        Fe = self._force(t, q, qd)
        return self.fd(q, qd, self.tau, Fe)

    def _deriv(self, t, q, qd, s):
        return self._acc(t, q, qd), ()

    def advance_to(self, t_end):
        self._advanced = True
        while self.t < t_end - 1e-15:
            h = min(self.h, t_end - self.t)
            t, q = self.t, self.q
            self.q, self.qd, _ = rk4_step(self._deriv, t, q, self.qd, (), h)
            self.t = t + h
            self.encoder.advance(t, q, self.t, self.q)
        self.Fe = list(self._force(self.t, self.q, self.qd))

    # hardware interface -----------------------------------------------------------
    def read(self, reading):
        if self.clock is not None:
            self.advance_to(self.clock())
        reading.t = self.t
        snaps = self.encoder.read(self.t)
        reading.now_ticks = snaps[0].sample_tick
        for i in range(self.n):
            reading.counts[i] = snaps[i].count
            e = snaps[i].last_edge_tick
            reading.edge_ticks[i] = -1 if e is None else e
            if hasattr(reading, "prev_edge_ticks"):
                p = snaps[i].prev_edge_tick
                reading.prev_edge_ticks[i] = -1 if p is None else p

    def write(self, tau):
        for i in range(self.n):
            self.tau[i] = tau[i]
        self.writes += 1
