"""Joint angle, velocity and acceleration from encoder readings (paper, Appendix).

Three velocity estimators feed the same filter chain:

* ``"difference"`` -- eq. A-1, the conventional baseline:
  ``v = (theta_n - theta_{n-1}) / T``.
* ``"pulse_interval"`` -- eq. A-2: the angle per pulse divided by the time between
  pulses, measured by time-stamping encoder edges with a free-running clock
  (``f_clock``, 1 MHz by default, as in the paper). The displacement between the latest
  edge and the previous reference edge over their time difference: with several edges in
  one sample, their average speed (the default).
* ``"single_interval"`` -- eq. A-2 literally: ``v = angle_per_count / (T_n - T_{n-1})``
  with ``T_n`` the latest edge and ``T_{n-1}`` the edge before it, both from the driver
  (``prev_edge_ticks``). Only the latest pulse interval counts, so at speed it lags less
  than the sample average (half an interval instead of about half a sample), at the price
  of the full edge-timing noise of one interval.

Input, per sample: the sample time in clock ticks ``now_ticks`` and, per joint, the
signed cumulative ``count`` and the clock tick ``edge_ticks`` of the most recent encoder
edge (any direction); for ``"single_interval"`` also ``prev_edge_ticks``, the tick of the
edge before that one (-1 or any negative value: none yet). Ticks and counts are integers;
the driver unwraps hardware counters so that they never go backwards.

Single-interval rules (identical in the generated C step): on a new edge with count change
``dn``, ``d = sign(dn)``; ``dn == 0`` (dither) gives 0; a direction different from the last
edge's (a reversal: the interval spans the turn) gives 0; no previous edge (negative) gives
0; otherwise ``v = d * angle_per_count * f_clock / max(T_n - T_{n-1}, 1 tick)``. A previous
edge later than the latest one is FAULT_EDGE_BACKWARDS. With ``|dn| >= 2`` both edges are
taken to be in direction ``d``. Between edges the hold/decay rule below applies with the
interval ``T_n - T_{n-1}``.

Pulse-interval rules (identical in the generated C step):

* Edge position. An edge that enters count ``c`` moving in direction ``d`` (+1/-1)
  lies on the boundary ``c - d/2`` (in counts). Velocity is the displacement between
  the latest edge and the previous reference edge divided by their time difference.
  With one edge per sample this is exactly eq. A-2 (``angle_per_count / interval``);
  with several edges per sample it is their average (no figure cancelling either way).
* Direction reversal. The first edge after a reversal re-crosses the boundary of the
  previous edge, so its displacement is ``|dn| - 1`` counts: a one-count reversal
  gives exactly 0, never a spurious full-speed value of the wrong sign.
* Dither (edges seen but the count is unchanged): the direction of the last edge is
  unknown, so the estimate is 0 and the reference is re-anchored.
* Startup / after a re-anchor: the estimate is 0 until the first edge. On that
  edge the guaranteed displacement is ``|dn| - 1`` counts since the anchor time
  (the shaft started somewhere inside a count), which gives a lower-bound speed
  (0 for a single edge); from the next edge on, full eq. A-2.
* No pulse in a sampling period. While the next edge is not yet due
  (elapsed time since the last edge <= the last interval) the estimate is held:
  at a constant low speed with fewer pulses than samples it is still exact. Once
  the edge is overdue, the estimate decays exponentially, ``|v| <- |v| exp(-T/decay_tau)``
  per sample, and is never larger than the physical bound ``angle_per_count / elapsed``
  (had the shaft kept up that speed, another edge would have arrived). Both factors
  are positive, so the decay never flips the sign. Below 1e-12 rad/s it flushes to 0.

Filters: a 2nd-order Butterworth low-pass (bilinear transform, pre-warped; its
coefficients equal ``scipy.signal.butter(2, fc, fs=fs)``) filters the raw velocity;
the joint acceleration is the difference of successive raw velocities over ``T``,
filtered by its own Butterworth low-pass (``accel_cutoff``; with equal cut-offs this
equals the difference of the filtered velocity). ``T`` is the nominal period.

Faults (codes in runtime.faults) are returned, not raised: the controller latches them.
"""
from __future__ import annotations

import math

from .config import check_config
from .config_rules import CONFIG_RULES
from .errors import RuntimeConfigError
from .faults import (FAULT_CLOCK_BACKWARDS, FAULT_CLOCK_STALE, FAULT_COUNT_WITHOUT_EDGE,
                     FAULT_EDGE_BACKWARDS,
                     FAULT_EDGE_IN_FUTURE, FAULT_ENCODER_JUMP, FAULT_NONE)

V_FLUSH = 1e-12  # rad/s: decayed estimates below this become exactly 0


def butter2_lowpass(fc: float, fs: float) -> tuple:
    """2nd-order Butterworth low-pass (b0, b1, b2, a1, a2) with a0 = 1, pure Python.

    Analog prototype wc^2 / (s^2 + sqrt(2) wc s + wc^2), pre-warped so the -3 dB point is
    exactly fc, mapped with the bilinear transform s = 2 fs (z - 1) / (z + 1). With
    k = tan(pi fc / fs): b0 = k^2 / n, b1 = 2 b0, b2 = b0, a1 = 2 (k^2 - 1) / n,
    a2 = (1 - sqrt(2) k + k^2) / n, n = 1 + sqrt(2) k + k^2.
    """
    if not (isinstance(fs, (int, float)) and math.isfinite(fs) and fs > 0):
        raise RuntimeConfigError(f"sample rate fs must be a positive number, got {fs!r}")
    if not (isinstance(fc, (int, float)) and math.isfinite(fc) and 0 < fc < fs / 2):
        raise RuntimeConfigError(
            f"low-pass cut-off must satisfy 0 < fc < fs/2 = {fs / 2:g} Hz, got {fc!r}")
    k = math.tan(math.pi * fc / fs)
    r2 = math.sqrt(2.0)
    n = 1.0 + r2 * k + k * k
    b0 = k * k / n
    return (b0, 2.0 * b0, b0, 2.0 * (k * k - 1.0) / n, (1.0 - r2 * k + k * k) / n)


class Biquad:
    """Direct form II transposed biquad, zero initial state."""
    __slots__ = ("b0", "b1", "b2", "a1", "a2", "z1", "z2")

    def __init__(self, coeffs):
        self.b0, self.b1, self.b2, self.a1, self.a2 = coeffs
        self.z1 = 0.0
        self.z2 = 0.0

    def reset(self):
        self.z1 = 0.0
        self.z2 = 0.0

    def prime(self, x: float):
        """The steady state for a constant input x (a unity-DC-gain filter then outputs x)."""
        self.z1 = x * (1.0 - self.b0)
        self.z2 = x * (self.b2 - self.a2)

    def __call__(self, x: float) -> float:
        y = self.b0 * x + self.z1
        self.z1 = self.b1 * x - self.a1 * y + self.z2
        self.z2 = self.b2 * x - self.a2 * y
        return y


_ESTIMATOR_RULES = tuple(r for r in CONFIG_RULES if r[1] in (
    "period", "f_clock", "velocity_cutoff", "accel_cutoff", "decay_tau", "counts_per_rev",
    "max_speed", "offsets", "method", "clock_min_advance", "clock_max_advance"))


def _length(values):
    try:
        return len(values)
    except TypeError:
        return 0


class JointEstimator:
    """Angle, velocity and acceleration of n joints from encoder readings.

    Parameters
    ----------
    counts_per_rev : sequence of int, one per joint (e.g. the generated module's
        ENCODER_COUNTS_PER_REV, which comes from the arm file).
    period : nominal sampling period T, s.
    method : "pulse_interval" (eq. A-2 averaged over the sample, default),
        "single_interval" (eq. A-2, the latest pulse interval alone; needs prev_edge_ticks)
        or "difference" (eq. A-1).
    f_clock : edge time-stamp clock, Hz (1 MHz default).
    velocity_cutoff, accel_cutoff : Butterworth cut-offs, Hz (< 1/(2T)).
    decay_tau : time constant of the decay when a pulse is overdue, s.
    max_speed : rad/s; a larger count change in one period is an encoder fault.
    offsets : rad added to count * angle_per_count (joint zero), per joint.

    After `update()` the lists `q`, `qd`, `qdd` (and `v_raw`) hold the estimates;
    they are preallocated and updated in place.
    """

    #: the names of a checked controller configuration (runtime.config.check_config) the
    #: estimator takes, as its keyword arguments (method: the configuration's "method")
    CONFIG_KEYS = ("f_clock", "velocity_cutoff", "accel_cutoff", "decay_tau", "max_speed",
                   "offsets", "clock_min_advance", "clock_max_advance")

    @classmethod
    def from_config(cls, cfg):
        """The estimator of a checked controller configuration (check_config's dict)."""
        return cls(cfg["counts_per_rev"], cfg["period"], method=cfg["method"],
                   **{k: cfg[k] for k in cls.CONFIG_KEYS})

    def __init__(self, counts_per_rev, period, method="pulse_interval", f_clock=1e6,
                 velocity_cutoff=40.0, accel_cutoff=20.0, decay_tau=0.01, max_speed=50.0,
                 offsets=None, clock_min_advance=0.0, clock_max_advance=math.inf):
        # the configuration rules of runtime.config_rules.CONFIG_RULES that concern the estimator
        cfg = check_config({"period": period, "f_clock": f_clock, "velocity_cutoff": velocity_cutoff,
                            "accel_cutoff": accel_cutoff, "decay_tau": decay_tau,
                            "counts_per_rev": counts_per_rev, "max_speed": max_speed,
                            "offsets": offsets, "method": method,
                            "clock_min_advance": clock_min_advance,
                            "clock_max_advance": clock_max_advance},
                           n=_length(counts_per_rev), spaces=(), rules=_ESTIMATOR_RULES)
        if not cfg["counts_per_rev"]:
            raise RuntimeConfigError("counts_per_rev must be a non-empty sequence, one per joint",
                                     CONFIG_RULES[5][0])
        self.method = method
        cpr = cfg["counts_per_rev"]
        self.n = n = len(cpr)
        self.counts_per_rev = tuple(cpr)
        self.period = T = cfg["period"]
        self.f_clock = cfg["f_clock"]
        self.decay_tau = cfg["decay_tau"]
        self.max_speed = cfg["max_speed"]
        fs = 1.0 / T
        self.velocity_coeffs = butter2_lowpass(cfg["velocity_cutoff"], fs)
        self.accel_coeffs = butter2_lowpass(cfg["accel_cutoff"], fs)
        self.velocity_cutoff = cfg["velocity_cutoff"]
        self.accel_cutoff = cfg["accel_cutoff"]
        self.offsets = cfg["offsets"]
        self.angle_per_count = [2.0 * math.pi / c for c in cpr]
        # derived constants (the C step computes the same expressions)
        self.decay = math.exp(-T / self.decay_tau)
        self.apc_fclock = [a * self.f_clock for a in self.angle_per_count]
        self.half_apc_fclock = [0.5 * a * self.f_clock for a in self.angle_per_count]
        self.apc_over_T = [a / T for a in self.angle_per_count]
        self.max_counts = [int(math.ceil(self.max_speed * T / a)) + 1 for a in self.angle_per_count]
        self.inv_T = 1.0 / T
        # the stale-sensor watchdog (runtime.config_rules, rules 20-21): the bounds of a step's
        # tick advance (ticks; inf: none). Off by default for the estimator on its own (a
        # filter fed any clock); the controller and the C step default to CONFIG_DEFAULTS.
        self.tick_min = cfg["clock_min_advance"] * T * self.f_clock
        self.tick_max = cfg["clock_max_advance"] * T * self.f_clock
        # state
        self.q = [0.0] * n
        self.qd = [0.0] * n
        self.qdd = [0.0] * n
        self.v_raw = [0.0] * n
        self._vfilt = [Biquad(self.velocity_coeffs) for _ in range(n)]
        self._afilt = [Biquad(self.accel_coeffs) for _ in range(n)]
        self._count_prev = [0] * n
        self._edge_prev = [0] * n
        self._ref_valid = [False] * n
        self._ref_e2 = [0] * n
        self._ref_ticks = [0] * n
        self._anchor_count = [0] * n
        self._anchor_ticks = [0] * n
        self._interval = [0.0] * n
        self._v_prev = [0.0] * n
        self._dir = [0] * n               # direction of the last edge (single_interval)
        self.fault_joint = -1
        self.reset()

    def reset(self):
        """Back to the startup state: the next update() only records the readings."""
        self.started = False
        self._now_prev = 0
        self.fault_joint = -1
        for i in range(self.n):
            self.q[i] = self.qd[i] = self.qdd[i] = self.v_raw[i] = self._v_prev[i] = 0.0
            self._vfilt[i].reset()
            self._afilt[i].reset()
            self._ref_valid[i] = False
            self._interval[i] = 0.0
            self._dir[i] = 0

    def update(self, now_ticks, counts, edge_ticks, prev_edge_ticks=None) -> int:
        """Process one sample. Returns a fault code (0 = ok); on a fault the state is stale.

        prev_edge_ticks (per joint, the edge before the latest) is read only by the
        "single_interval" method, which needs it."""
        n = self.n
        if not self.started:
            for i in range(n):
                c = counts[i]
                self._count_prev[i] = c
                self._edge_prev[i] = edge_ticks[i]
                self._ref_valid[i] = False
                self._anchor_count[i] = c
                self._anchor_ticks[i] = now_ticks
                self._interval[i] = 0.0
                self.q[i] = c * self.angle_per_count[i] + self.offsets[i]
            self._now_prev = now_ticks
            self.started = True
            return FAULT_NONE
        if now_ticks < self._now_prev:
            self.fault_joint = -1
            return FAULT_CLOCK_BACKWARDS
        d = float(now_ticks - self._now_prev)
        if d < self.tick_min or d > self.tick_max:
            self.fault_joint = -1
            return FAULT_CLOCK_STALE
        self._now_prev = now_ticks
        method = self.method
        pulse = method != "difference"
        single = method == "single_interval"
        decay = self.decay
        for i in range(n):
            c = counts[i]
            e = edge_ticks[i]
            dn = c - self._count_prev[i]
            if dn > self.max_counts[i] or dn < -self.max_counts[i]:
                self.fault_joint = i
                return FAULT_ENCODER_JUMP
            if not pulse:
                v = dn * self.apc_over_T[i]
                self._count_prev[i] = c
            elif e != self._edge_prev[i]:
                if e < self._edge_prev[i]:
                    self.fault_joint = i
                    return FAULT_EDGE_BACKWARDS
                if e > now_ticks:
                    self.fault_joint = i
                    return FAULT_EDGE_IN_FUTURE
                if dn == 0:
                    # dither: edges came and went, direction of the last one unknown
                    v = 0.0
                    self._ref_valid[i] = False
                    self._anchor_count[i] = c
                    self._anchor_ticks[i] = e
                    self._interval[i] = 0.0
                    self._dir[i] = 0
                elif single:
                    d = 1 if dn > 0 else -1
                    ep = prev_edge_ticks[i]
                    if ep > e:
                        self.fault_joint = i
                        return FAULT_EDGE_BACKWARDS
                    if ep < 0 or d != self._dir[i]:
                        v = 0.0                   # no previous edge, or a reversal
                        self._interval[i] = 0.0
                    else:
                        dt = e - ep
                        if dt < 1:
                            dt = 1
                        v = d * self.apc_fclock[i] / dt
                        self._interval[i] = float(dt)
                    self._dir[i] = d
                    self._ref_valid[i] = True
                    self._ref_ticks[i] = e
                else:
                    d = 1 if dn > 0 else -1
                    e2 = 2 * c - d
                    if self._ref_valid[i]:
                        dt = e - self._ref_ticks[i]
                        de2 = e2 - self._ref_e2[i]
                        v = de2 * self.half_apc_fclock[i] / dt
                        self._interval[i] = (2.0 * dt / (de2 if de2 > 0 else -de2)) if de2 != 0 \
                            else float(dt)
                    else:
                        am = (dn if dn > 0 else -dn) - 1
                        dta = e - self._anchor_ticks[i]
                        if am > 0 and dta > 0:
                            v = d * am * self.apc_fclock[i] / dta
                            self._interval[i] = float(dta) / am     # as in C
                        else:
                            v = 0.0
                            self._interval[i] = 0.0
                    self._ref_valid[i] = True
                    self._ref_e2[i] = e2
                    self._ref_ticks[i] = e
                self._count_prev[i] = c
                self._edge_prev[i] = e
            else:
                if dn != 0:
                    self.fault_joint = i
                    return FAULT_COUNT_WITHOUT_EDGE
                v = self.v_raw[i]
                if v != 0.0 and self._ref_valid[i]:
                    elapsed = now_ticks - self._ref_ticks[i]
                    if float(elapsed) > self._interval[i]:     # compared as a double, as in C
                        bound = self.apc_fclock[i] / elapsed
                        m = (v if v > 0.0 else -v) * decay
                        if m > bound:
                            m = bound
                        if m < V_FLUSH:
                            m = 0.0
                        v = m if v > 0.0 else -m
            self.v_raw[i] = v
            self.q[i] = c * self.angle_per_count[i] + self.offsets[i]
            self.qd[i] = self._vfilt[i](v)
            self.qdd[i] = self._afilt[i]((v - self._v_prev[i]) * self.inv_T)
            self._v_prev[i] = v
        return FAULT_NONE
