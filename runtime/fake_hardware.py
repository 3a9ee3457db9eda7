"""Simulation helpers (pure Python): an encoder model and a simulated arm.

`Encoder` turns a sampled joint angle into what an encoder interface with an edge
time-stamp clock reports: the signed count floor(theta / angle_per_count) and the
clock tick of the latest edge (edge times interpolated linearly inside a sub-step,
then truncated to the clock: floor(t_edge * f_clock)).

`SimulatedArm` integrates the generated forward dynamics (RK4, torque held over each
control period, `substeps` per period) with an optional external task-space force
`contact(t, X, Xd) -> Fe`, and implements the runtime.loop hardware interface
(read / write) on a virtual or real clock. It is the "fake hardware" of the tests.
"""
from __future__ import annotations

import math

from .errors import RuntimeConfigError


class Encoder:
    __slots__ = ("apc", "f_clock", "count", "edge_ticks", "theta", "t")

    def __init__(self, counts_per_rev, f_clock=1e6, theta0=0.0, t0=0.0):
        if int(counts_per_rev) <= 0:
            raise RuntimeConfigError(f"counts_per_rev must be positive, got {counts_per_rev!r}")
        self.apc = 2.0 * math.pi / int(counts_per_rev)
        self.f_clock = float(f_clock)
        self.theta = float(theta0)
        self.t = float(t0)
        self.count = math.floor(self.theta / self.apc)
        self.edge_ticks = -1            # no edge yet

    def advance(self, theta, t):
        """Move the shaft linearly from the last (theta, t) to (theta, t)."""
        c_new = math.floor(theta / self.apc)
        if c_new != self.count:
            if c_new > self.count:
                boundary = c_new * self.apc          # entered c_new moving +
            else:
                boundary = (c_new + 1) * self.apc    # entered c_new moving -
            dth = theta - self.theta
            frac = (boundary - self.theta) / dth if dth != 0.0 else 1.0
            frac = min(max(frac, 0.0), 1.0)
            te = self.t + frac * (t - self.t)
            self.edge_ticks = max(self.edge_ticks, int(math.floor(te * self.f_clock)))
            self.count = c_new
        self.theta = theta
        self.t = t

    def ticks(self, t):
        return int(math.floor(t * self.f_clock))


def edges_from_function(theta_fn, counts_per_rev, period, duration, f_clock=1e6, sub=20, t0=0.0):
    """Sample an analytic joint angle theta_fn(t): returns lists (t, now_ticks, count,
    edge_ticks, theta) at each sampling instant k*period, with `sub` encoder sub-steps per
    period (the edge times are interpolated within a sub-step)."""
    enc = Encoder(counts_per_rev, f_clock, theta_fn(t0), t0)
    out_t, out_now, out_c, out_e, out_th = [], [], [], [], []
    nsteps = int(round(duration / period))
    h = period / sub
    for k in range(nsteps + 1):
        tk = t0 + k * period
        if k > 0:
            for j in range(1, sub + 1):
                tj = t0 + (k - 1) * period + j * h
                enc.advance(theta_fn(tj), tj)
        out_t.append(tk)
        out_now.append(enc.ticks(tk))
        out_c.append(enc.count)
        out_e.append(enc.edge_ticks)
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
        self.encoders = [Encoder(c, f_clock, self.q[i], self.t) for i, c in enumerate(cpr)]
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
        for e in self.encoders:
            e.t = t0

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

    def advance_to(self, t_end):
        n = self.n
        self._advanced = True
        while self.t < t_end - 1e-15:
            h = min(self.h, t_end - self.t)
            t, q, v = self.t, self.q, self.qd
            a1 = self._acc(t, q, v)
            q2 = [q[i] + 0.5 * h * v[i] for i in range(n)]
            v2 = [v[i] + 0.5 * h * a1[i] for i in range(n)]
            a2 = self._acc(t + 0.5 * h, q2, v2)
            q3 = [q[i] + 0.5 * h * v2[i] for i in range(n)]
            v3 = [v[i] + 0.5 * h * a2[i] for i in range(n)]
            a3 = self._acc(t + 0.5 * h, q3, v3)
            q4 = [q[i] + h * v3[i] for i in range(n)]
            v4 = [v[i] + h * a3[i] for i in range(n)]
            a4 = self._acc(t + h, q4, v4)
            self.q = [q[i] + h / 6.0 * (v[i] + 2 * v2[i] + 2 * v3[i] + v4[i]) for i in range(n)]
            self.qd = [v[i] + h / 6.0 * (a1[i] + 2 * a2[i] + 2 * a3[i] + a4[i]) for i in range(n)]
            self.t = t + h
            for i in range(n):
                self.encoders[i].advance(self.q[i], self.t)
        self.Fe = list(self._force(self.t, self.q, self.qd))

    # hardware interface -----------------------------------------------------------
    def read(self, reading):
        if self.clock is not None:
            self.advance_to(self.clock())
        reading.t = self.t
        reading.now_ticks = int(math.floor(self.t * self.f_clock))
        for i in range(self.n):
            reading.counts[i] = self.encoders[i].count
            reading.edge_ticks[i] = self.encoders[i].edge_ticks

    def write(self, tau):
        for i in range(self.n):
            self.tau[i] = tau[i]
        self.writes += 1
