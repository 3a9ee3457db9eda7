"""Sensorless impedance controller: estimators + eq. 8 + safety + force estimate.

One `step()` does, in this order (the generated C step does the same):

1. input check: a NaN/inf time, count or edge time stamp latches FAULT_INPUT_NONFINITE;
2. estimation (runtime.estimation.JointEstimator): q, qd, qdd; an estimator fault latches;
3. the reference X0(t), Xd0(t), Xdd0(t) from the trajectory (non-finite latches);
4. gain blending: after `set_impedance()`, M, B and K move linearly from their current to
   their new values over `blend_time` seconds, starting at the next step;
5. eq. 8: the generated ``impedance_torque_<space>(q, qd, qdd, X0, Xd0, Xdd0, M, B, K)``;
   with ``accel_feedback=False`` it gets qdd = 0, i.e. the (I - J^T M J) qdd term is
   omitted and the arm keeps its own inertia (the paper's collision comparison);
6. the sensorless external-force estimate ("reaction force"): the generated
   ``force_estimate_<space>(q, qd, qdd, tau_applied)``, where tau_applied is the torque
   applied during the period that just ended (it caused the measured motion);
7. saturation at the arm's torque limits, then the torque-rate limit
   |tau_k - tau_{k-1}| <= torque_rate_limit * T;
8. a non-finite torque or force latches FAULT_TORQUE_NONFINITE.

While a fault is latched the output torque is 0 on every joint (the documented safe value
for a direct-drive arm: free, no stored energy in the controller) and the force estimate
is 0; `reset()` clears it and restarts the estimators (the torque then ramps up from 0 at
the rate limit).

All buffers are preallocated; `step()` returns the same `(tau, Fe)` tuple of lists every
call, updated in place. Copy them if you keep them.
"""
from __future__ import annotations

import math

from . import tuning
from .errors import RuntimeConfigError
from .estimation import JointEstimator
from .faults import (FAULT_INPUT_NONFINITE, FAULT_NONE, FAULT_REFERENCE_NONFINITE,
                     FAULT_TORQUE_NONFINITE, FAULT_EXTERNAL, fault_message)
from .model import load_generated, space_functions
from .trajectory import Constant

DEFAULT_PERIOD = 0.0035        # s, the paper's 3-DOF control period
DEFAULT_RATE_LIMIT = 5000.0    # N*m/s (17.5 N*m per 3.5 ms period)
DEFAULT_BLEND_TIME = 0.1       # s


def as_matrix3(name, value):
    """A 3x3 gain as a flat row-major list: a scalar, 3 diagonal entries, 9 values or 3x3."""
    try:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            v = float(value)
            out = [v, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0, v]
        else:
            rows = list(value)
            if len(rows) == 3 and all(hasattr(r, "__len__") for r in rows):
                out = [float(x) for r in rows for x in r]
                if len(out) != 9:
                    raise ValueError
            elif len(rows) == 3:
                d = [float(x) for x in rows]
                out = [d[0], 0.0, 0.0, 0.0, d[1], 0.0, 0.0, 0.0, d[2]]
            elif len(rows) == 9:
                out = [float(x) for x in rows]
            else:
                raise ValueError
    except (TypeError, ValueError):
        raise RuntimeConfigError(
            f"{name} must be a scalar, 3 diagonal values, 9 row-major values or a 3x3 nested list; "
            f"got {value!r}") from None
    if not all(math.isfinite(x) for x in out):
        raise RuntimeConfigError(f"{name} must be finite, got {value!r}")
    return out


def _sym_minors_positive(A):
    """Leading principal minors of the symmetric part of a flat 3x3 are all > 0."""
    s = [0.5 * (A[3 * r + c] + A[3 * c + r]) for r in range(3) for c in range(3)]
    m1 = s[0]
    m2 = s[0] * s[4] - s[1] * s[3]
    m3 = (s[0] * (s[4] * s[8] - s[5] * s[7]) - s[1] * (s[3] * s[8] - s[5] * s[6])
          + s[2] * (s[3] * s[7] - s[4] * s[6]))
    return m1 > 0 and m2 > 0 and m3 > 0


class ImpedanceController:
    """Target impedance M, B, K per task axis, reference X0(t), eq. 8 torque, safety.

    Parameters (all keyword except `arm`):
        arm: arm name, generated directory or an already loaded generated module.
        space: "cartesian" or "cylindrical" (must be in the module's TASK_SPACES).
        M, K: target inertia and stiffness (scalar, 3 diagonal values, 9 or 3x3).
        B: target damping; None gives critical damping from M and K (eq. 13).
        trajectory: object with evaluate(t, X0, Xd0, Xdd0); default holds `X_hold` (or the
            first measured pose when X_hold is None).
        period: control period T, s (0.0035 default; 1e-4 and below are fine).
        estimator: "pulse_interval" (eq. A-2) or "difference" (eq. A-1); f_clock, cutoffs,
            decay_tau, max_speed, offsets, counts_per_rev: see runtime.estimation.
        accel_feedback: False omits the qdd term of eq. 8.
        allow_self_motion: with more joints than task axes (n > 3), eq. 8 with acceleration
            feedback cancels the arm's own inertia in the null space of J: the self-motion
            keeps no inertia, stiffness or damping and the lagged acceleration estimate makes
            it diverge. Such a controller is refused unless accel_feedback=False or this is
            True (for a user who adds a null-space task of their own).
        torque_limits: per joint, N*m (default: the arm file's limits).
        torque_rate_limit: N*m/s (None: no rate limit).
        blend_time: s over which set_impedance() changes are blended (0: immediate).
        physical_damping: per-axis physical damping b for the discrete-time passivity
            warning (see tuning.passivity_check); None checks the rule of thumb
            B > K T / 2 documented there.
    """

    def __init__(self, arm="tachi_dd3", *, space="cartesian", M=1.0, B=None, K=100.0,
                 trajectory=None, X_hold=None, period=DEFAULT_PERIOD, estimator="pulse_interval",
                 f_clock=1e6, velocity_cutoff=40.0, accel_cutoff=20.0, decay_tau=0.01,
                 max_speed=50.0, offsets=None, counts_per_rev=None, accel_feedback=True,
                 torque_limits=None, torque_rate_limit=DEFAULT_RATE_LIMIT,
                 blend_time=DEFAULT_BLEND_TIME, physical_damping=None, warn_passivity=True,
                 allow_self_motion=False):
        self.model = load_generated(arm) if isinstance(arm, (str, bytes)) or hasattr(arm, "__fspath__") \
            else arm
        mod = self.model
        self.n = n = mod.N_JOINTS
        self.space = space
        self._imp, self._fe, self._fk, self._jac = space_functions(mod, space)
        if counts_per_rev is None:
            counts_per_rev = mod.ENCODER_COUNTS_PER_REV
            if any(c is None for c in counts_per_rev):
                raise RuntimeConfigError(
                    f"arm {mod.ARM_NAME} has no encoder_counts_per_rev for every joint; set it in "
                    "the arm file or pass counts_per_rev=")
        self.period = float(period) if isinstance(period, (int, float)) else period
        self.estimator = JointEstimator(counts_per_rev, period, method=estimator, f_clock=f_clock,
                                        velocity_cutoff=velocity_cutoff, accel_cutoff=accel_cutoff,
                                        decay_tau=decay_tau, max_speed=max_speed, offsets=offsets)
        if len(self.estimator.counts_per_rev) != n:
            raise RuntimeConfigError(f"counts_per_rev needs {n} values")
        lim = mod.TORQUE_LIMITS if torque_limits is None else torque_limits
        try:
            self.torque_limits = [float(x) for x in lim]
        except (TypeError, ValueError):
            raise RuntimeConfigError(f"torque_limits must be {n} numbers, got {lim!r}") from None
        if len(self.torque_limits) != n or not all(x > 0 and math.isfinite(x) for x in self.torque_limits):
            raise RuntimeConfigError(f"torque_limits must be {n} positive finite values, got {lim!r}")
        if torque_rate_limit is None:
            self.torque_rate_limit = math.inf
        else:
            if not (isinstance(torque_rate_limit, (int, float)) and torque_rate_limit > 0):
                raise RuntimeConfigError(
                    f"torque_rate_limit must be a positive number of N*m/s or None, got {torque_rate_limit!r}")
            self.torque_rate_limit = float(torque_rate_limit)
        self._dmax = self.torque_rate_limit * self.period
        if not (isinstance(blend_time, (int, float)) and blend_time >= 0 and math.isfinite(blend_time)):
            raise RuntimeConfigError(f"blend_time must be >= 0 s, got {blend_time!r}")
        self.blend_time = float(blend_time)
        self.accel_feedback = bool(accel_feedback)
        if n > 3 and self.accel_feedback and not allow_self_motion:
            raise RuntimeConfigError(
                f"{mod.ARM_NAME} has {n} joints for 3 task axes: with acceleration feedback "
                "eq. 8 cancels the arm's inertia in the null space of J, and the self-motion "
                "diverges through the lagged acceleration estimate. Use accel_feedback=False, "
                "or allow_self_motion=True if you add a null-space task yourself")
        self.warn_passivity = warn_passivity
        self.physical_damping = physical_damping
        # gains
        Mf, Bf, Kf = self._check_gains(M, B, K)
        self.M, self.B, self.K = list(Mf), list(Bf), list(Kf)        # gains in use
        self._M_from, self._B_from, self._K_from = list(Mf), list(Bf), list(Kf)
        self._M_to, self._B_to, self._K_to = list(Mf), list(Bf), list(Kf)
        self._blend_pending = False
        self._blending = False
        self._blend_t0 = 0.0
        # trajectory
        self._hold_from_first = trajectory is None and X_hold is None
        if trajectory is None:
            trajectory = Constant(X_hold if X_hold is not None else (0.0, 0.0, 0.0))
        if not hasattr(trajectory, "evaluate"):
            raise RuntimeConfigError("trajectory must have evaluate(t, X0, Xd0, Xdd0)")
        self.trajectory = trajectory
        # buffers
        self.X0 = [0.0] * 3
        self.Xd0 = [0.0] * 3
        self.Xdd0 = [0.0] * 3
        self._zeros = [0.0] * n
        self._tau_cmd = [0.0] * n
        self.tau = [0.0] * n
        self.Fe = [0.0] * 3
        self.fe_status = [0.0, 0.0]
        self._result = (self.tau, self.Fe)
        self.fault = FAULT_NONE
        self.fault_joint = -1
        self.saturated = 0        # bit i: joint i hit its torque limit this step
        self.rate_limited = 0     # bit i: joint i was rate limited this step
        self.steps = 0
        self._applied = False      # Fe is meaningful once a torque has been applied

    # ----------------------------------------------------------------- configuration
    def _check_gains(self, M, B, K):
        Mf = as_matrix3("M", M)
        Kf = as_matrix3("K", K)
        if not _sym_minors_positive(Mf):
            raise RuntimeConfigError(f"target inertia M must be positive definite, got {Mf}")
        if B is None:
            Bf = tuning.critical_damping(Mf, Kf)
        else:
            Bf = as_matrix3("B", B)
        if self.warn_passivity:
            tuning.passivity_check(Kf, Bf, self.period, self.physical_damping, warn=True,
                                   stacklevel=4)
        return Mf, Bf, Kf

    def set_impedance(self, M=None, B=None, K=None):
        """Change the target impedance; blended over blend_time from the next step.

        Arguments left None keep their target value; B=None with a new M or K recomputes
        critical damping only if B was not given at all, so pass B explicitly to keep a
        specific damping. Raises RuntimeConfigError for invalid gains (nothing changes)."""
        Mn = self._M_to if M is None else M
        Kn = self._K_to if K is None else K
        Bn = B if B is not None else (None if (M is not None or K is not None) else self._B_to)
        Mf, Bf, Kf = self._check_gains(Mn, Bn, Kn)
        for k in range(9):
            self._M_from[k], self._B_from[k], self._K_from[k] = self.M[k], self.B[k], self.K[k]
            self._M_to[k], self._B_to[k], self._K_to[k] = Mf[k], Bf[k], Kf[k]
        if self.blend_time == 0.0:
            self.M[:], self.B[:], self.K[:] = Mf, Bf, Kf
            self._blending = self._blend_pending = False
        else:
            self._blend_pending = True

    @property
    def fault_message(self) -> str:
        msg = fault_message(self.fault)
        if self.fault_joint >= 0:
            msg += f" (joint {self.fault_joint}: {self.model.JOINT_NAMES[self.fault_joint]})"
        return msg

    def trip(self, code=FAULT_EXTERNAL, joint=-1):
        """Latch a fault: zero torque until reset()."""
        self.fault = code
        self._applied = False
        self.saturated = 0
        self.rate_limited = 0
        self.fault_joint = joint
        for i in range(self.n):
            self.tau[i] = 0.0
            self._tau_cmd[i] = 0.0
        for i in range(3):
            self.Fe[i] = 0.0

    def reset(self):
        """Clear a latched fault and restart the estimators (next step re-initialises)."""
        self.fault = FAULT_NONE
        self.fault_joint = -1
        self._applied = False
        self.estimator.reset()
        for i in range(self.n):
            self.tau[i] = 0.0

    # ----------------------------------------------------------------- the step
    def step(self, t, now_ticks, counts, edge_ticks):
        """One control step. Returns (tau, Fe): preallocated lists, updated in place.

        t: time, s (for the reference and the gain blending); now_ticks: the sample time in
        edge-clock ticks; counts, edge_ticks: per joint, the signed encoder count and the
        tick of its latest edge."""
        if self.fault:
            return self._result
        n = self.n
        self.steps += 1
        # 1. inputs: x - x is nan for nan and inf, 0 for finite numbers (ints included)
        bad = t - t != 0.0 or now_ticks - now_ticks != 0
        bad_joint = -1
        if not bad:
            for i in range(n):
                if counts[i] - counts[i] != 0 or edge_ticks[i] - edge_ticks[i] != 0:
                    bad = True
                    bad_joint = i       # (in C counts are integers: only t can be bad)
                    break
        if bad:
            self.trip(FAULT_INPUT_NONFINITE, bad_joint)
            return self._result
        # 2. estimation
        est = self.estimator
        first = not est.started
        code = est.update(now_ticks, counts, edge_ticks)
        if code:
            self.trip(code, est.fault_joint)
            return self._result
        q, qd, qdd = est.q, est.qd, est.qdd
        if first and self._hold_from_first:
            self.trajectory = Constant(self._fk(q))
            self._hold_from_first = False
        # 3. reference
        X0, Xd0, Xdd0 = self.X0, self.Xd0, self.Xdd0
        self.trajectory.evaluate(t, X0, Xd0, Xdd0)
        for i in range(3):
            if X0[i] - X0[i] != 0.0 or Xd0[i] - Xd0[i] != 0.0 or Xdd0[i] - Xdd0[i] != 0.0:
                self.trip(FAULT_REFERENCE_NONFINITE)
                return self._result
        # 4. gain blending
        if self._blend_pending:
            self._blend_pending = False
            self._blending = True
            self._blend_t0 = t
        if self._blending:
            a = (t - self._blend_t0) / self.blend_time
            if a >= 1.0:
                a = 1.0
                self._blending = False
            elif a < 0.0:
                a = 0.0
            M, B, K = self.M, self.B, self.K
            Mf, Bf, Kf, Mt, Bt, Kt = (self._M_from, self._B_from, self._K_from,
                                      self._M_to, self._B_to, self._K_to)
            for k in range(9):
                M[k] = Mf[k] + a * (Mt[k] - Mf[k])
                B[k] = Bf[k] + a * (Bt[k] - Bf[k])
                K[k] = Kf[k] + a * (Kt[k] - Kf[k])
        # 5. eq. 8
        cmd = self._imp(q, qd, qdd if self.accel_feedback else self._zeros,
                        X0, Xd0, Xdd0, self.M, self.B, self.K, self._tau_cmd)
        # 6. force estimate from the torque applied during the last period
        tau = self.tau
        self._fe(q, qd, qdd, tau, self.Fe, self.fe_status)
        if not self._applied:
            # no torque applied yet (start, reset): gravity would read as an external force
            Fe0 = self.Fe
            Fe0[0] = Fe0[1] = Fe0[2] = 0.0
        # 7. saturation and rate limit
        dmax = self._dmax
        lims = self.torque_limits
        sat = 0
        rl = 0
        bad = False
        for i in range(n):
            x = cmd[i]
            if x - x != 0.0:
                bad = True
                break
            lim = lims[i]
            if x > lim:
                x = lim
                sat |= 1 << i
            elif x < -lim:
                x = -lim
                sat |= 1 << i
            p = tau[i]
            d = x - p
            if d > dmax:
                x = p + dmax
                rl |= 1 << i
            elif d < -dmax:
                x = p - dmax
                rl |= 1 << i
            tau[i] = x
        Fe = self.Fe
        if bad or Fe[0] - Fe[0] != 0.0 or Fe[1] - Fe[1] != 0.0 or Fe[2] - Fe[2] != 0.0:
            self.trip(FAULT_TORQUE_NONFINITE)
            return self._result
        self.saturated = sat
        self.rate_limited = rl
        self._applied = True
        return self._result
