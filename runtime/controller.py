"""Sensorless impedance controller: estimators + eq. 8 + safety + force estimate.

One `step()` does, in this order (the generated C step does the same):

1. input check: a NaN/inf time, count or edge time stamp latches FAULT_INPUT_NONFINITE, a
   count or tick beyond +-(2^62 - 1) (or a time beyond a double) FAULT_INPUT_RANGE, and a
   wrong number of values, a fractional count or a non-number FAULT_INPUT_INVALID (step()
   never raises for its inputs; fault_message names the value);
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
8. a non-finite torque or force latches FAULT_TORQUE_NONFINITE (also a division by zero
   or a math domain error inside the generated functions, where C gets inf or NaN).

The configuration is checked against the rule table runtime.errors.CONFIG_RULES
(runtime/config.py) in the C step's order; a broken rule raises RuntimeConfigError whose
`code` is the value the C step's `_step_init` returns for the same configuration.

While a fault is latched the output torque is 0 on every joint (the documented safe value
for a direct-drive arm: free, no stored energy in the controller) and the force estimate
is 0; `reset()` clears it and restarts the estimators (the torque then ramps up from 0 at
the rate limit).

All buffers are preallocated; `step()` returns the same `(tau, Fe)` tuple of lists every
call, updated in place. Copy them if you keep them.
"""
from __future__ import annotations

import math
import numbers

from . import tuning
from .config import check_config, check_gains, gain_matrix, real
from .errors import CONFIG_CODES, CONFIG_DEFAULTS as _D, RuntimeConfigError
from .estimation import JointEstimator
from .faults import (FAULT_EXTERNAL, FAULT_INPUT_INVALID, FAULT_INPUT_NONFINITE, FAULT_INPUT_RANGE,
                     FAULT_NONE, FAULT_REFERENCE_NONFINITE, FAULT_TORQUE_NONFINITE, INPUT_LIMIT,
                     fault_message)
from .model import load_generated, space_functions
from .trajectory import Constant

DEFAULT_PERIOD = _D["period"]                  # s, the paper's 3-DOF control period
DEFAULT_RATE_LIMIT = _D["torque_rate_limit"]   # N*m/s (17.5 N*m per 3.5 ms period)
DEFAULT_BLEND_TIME = _D["blend_time"]          # s


def as_matrix3(name, value):
    """A 3x3 gain as a flat row-major list: a scalar, 3 diagonal values, 9 values or 3x3."""
    out = gain_matrix(name, value, CONFIG_CODES.get(name, 0))
    if not all(math.isfinite(x) for x in out):
        raise RuntimeConfigError(f"{name} must be finite, got {value!r}", CONFIG_CODES.get(name, 0))
    return out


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
        torque_rate_limit: N*m/s, > 0 (None or math.inf: no rate limit).
        blend_time: s over which set_impedance() changes are blended (0: immediate).
        physical_damping: per-axis physical damping b for the discrete-time passivity
            warning (see tuning.passivity_check); None checks the rule of thumb
            B > K T / 2 documented there.
    """

    def __init__(self, arm="tachi_dd3", *, space="cartesian", M=1.0, B=None, K=100.0,
                 trajectory=None, X_hold=None, period=DEFAULT_PERIOD,
                 estimator=_D["method"], f_clock=_D["f_clock"],
                 velocity_cutoff=_D["velocity_cutoff"], accel_cutoff=_D["accel_cutoff"],
                 decay_tau=_D["decay_tau"], max_speed=_D["max_speed"], offsets=None,
                 counts_per_rev=None, accel_feedback=_D["accel_feedback"], torque_limits=None,
                 torque_rate_limit=DEFAULT_RATE_LIMIT, blend_time=DEFAULT_BLEND_TIME,
                 physical_damping=None, warn_passivity=True,
                 allow_self_motion=_D["allow_self_motion"]):
        self.model = load_generated(arm) if isinstance(arm, (str, bytes)) or hasattr(arm, "__fspath__") \
            else arm
        mod = self.model
        self.n = n = mod.N_JOINTS
        # every configuration rule (runtime.errors.CONFIG_RULES), in the C step's order
        cfg = check_config(
            {"period": period, "f_clock": f_clock, "velocity_cutoff": velocity_cutoff,
             "accel_cutoff": accel_cutoff, "decay_tau": decay_tau,
             "counts_per_rev": mod.ENCODER_COUNTS_PER_REV if counts_per_rev is None else counts_per_rev,
             "max_speed": max_speed, "torque_rate_limit": torque_rate_limit,
             "blend_time": blend_time,
             "torque_limits": mod.TORQUE_LIMITS if torque_limits is None else torque_limits,
             "offsets": offsets, "method": estimator, "space": space,
             "accel_feedback": accel_feedback, "allow_self_motion": allow_self_motion,
             "M": M, "K": K, "B": B},
            n=n, spaces=mod.TASK_SPACES, arm_name=mod.ARM_NAME)
        self.config = cfg
        self.space = space
        self._imp, self._fe, self._fk, self._jac = space_functions(mod, space)
        self.period = cfg["period"]
        self.estimator = JointEstimator(cfg["counts_per_rev"], cfg["period"], method=estimator,
                                        f_clock=cfg["f_clock"],
                                        velocity_cutoff=cfg["velocity_cutoff"],
                                        accel_cutoff=cfg["accel_cutoff"],
                                        decay_tau=cfg["decay_tau"], max_speed=cfg["max_speed"],
                                        offsets=cfg["offsets"])
        self.torque_limits = cfg["torque_limits"]
        self.torque_rate_limit = cfg["torque_rate_limit"]       # inf: no rate limit
        self._dmax = self.torque_rate_limit * self.period
        self.blend_time = cfg["blend_time"]
        self.accel_feedback = cfg["accel_feedback"]
        self.warn_passivity = warn_passivity
        self.physical_damping = physical_damping
        # gains (checked above; the passivity warning is advisory)
        Mf, Bf, Kf = cfg["M"], cfg["B"], cfg["K"]
        self._passivity(Kf, Bf)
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
        self._counts = [0] * n            # the validated inputs of this step
        self._edges = [0] * n
        self.tau = [0.0] * n
        self.Fe = [0.0] * 3
        self.fe_status = [0.0, 0.0]
        self._result = (self.tau, self.Fe)
        self.fault = FAULT_NONE
        self.fault_joint = -1
        self.fault_detail = ""
        self.saturated = 0        # bit i: joint i hit its torque limit this step
        self.rate_limited = 0     # bit i: joint i was rate limited this step
        self.steps = 0
        self._applied = False      # Fe is meaningful once a torque has been applied

    # ----------------------------------------------------------------- configuration
    def _passivity(self, Kf, Bf):
        if self.warn_passivity:
            tuning.passivity_check(Kf, Bf, self.period, self.physical_damping, warn=True,
                                   stacklevel=4)

    def _check_gains(self, M, B, K):
        Mf, Bf, Kf = check_gains(M, B, K)
        self._passivity(Kf, Bf)
        return Mf, Bf, Kf

    def set_impedance(self, M=None, B=None, K=None):
        """Change the target impedance; blended over blend_time from the next step.

        Arguments left None keep their target value; B=None with a new M or K recomputes
        critical damping only if B was not given at all, so pass B explicitly to keep a
        specific damping. Raises RuntimeConfigError (code: the M, K or B rule of
        runtime.errors.CONFIG_RULES, as the C step's set_impedance returns) for invalid
        gains; nothing changes then."""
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
        if self.fault_detail:
            msg += f": {self.fault_detail}"
        return msg

    def trip(self, code=FAULT_EXTERNAL, joint=-1, detail=None):
        """Latch a fault: zero torque until reset(). A code that is not a positive int
        (0 in particular) latches FAULT_EXTERNAL: trip() never clears a fault. `detail`
        (a string) is appended to fault_message."""
        if type(code) is not int or code <= 0:
            code = FAULT_EXTERNAL
        self.fault = code
        self._applied = False
        self.saturated = 0
        self.rate_limited = 0
        self.fault_joint = joint
        self.fault_detail = "" if detail is None else str(detail)
        for i in range(self.n):
            self.tau[i] = 0.0
            self._tau_cmd[i] = 0.0
        for i in range(3):
            self.Fe[i] = 0.0

    def reset(self):
        """Clear a latched fault and restart the estimators (next step re-initialises)."""
        self.fault = FAULT_NONE
        self.fault_joint = -1
        self.fault_detail = ""
        self._applied = False
        self.estimator.reset()
        for i in range(self.n):
            self.tau[i] = 0.0

    # ----------------------------------------------------------------- inputs
    def _check_inputs(self, t, now_ticks, counts, edge_ticks):
        """The slow path of the input check: (code, joint, detail, t, now). Fills the
        validated counts and edge ticks on success. Never raises."""
        n = self.n
        if isinstance(t, bool) or not isinstance(t, numbers.Real):
            return FAULT_INPUT_INVALID, -1, f"t = {_short(t)} is not a real number", 0.0, 0
        try:
            x = float(t)
        except OverflowError:
            return FAULT_INPUT_RANGE, -1, f"t = {_short(t)} is beyond a double", 0.0, 0
        except (TypeError, ValueError):
            return FAULT_INPUT_INVALID, -1, f"t = {_short(t)} is not a real number", 0.0, 0
        if x - x != 0.0:
            return FAULT_INPUT_NONFINITE, -1, f"t = {x!r}", 0.0, 0
        code, now, why = _tick(now_ticks)
        if code:
            return code, -1, f"now_ticks = {_short(now_ticks)} {why}", 0.0, 0
        for name, seq in (("counts", counts), ("edge_ticks", edge_ticks)):
            try:
                m = len(seq)
            except Exception:
                return FAULT_INPUT_INVALID, -1, f"{name} = {_short(seq)} is not a sequence", 0.0, 0
            if m != n:
                return (FAULT_INPUT_INVALID, -1,
                        f"{name} has {m} values for {n} joints", 0.0, 0)
        cb, eb = self._counts, self._edges
        for i in range(n):
            for name, seq, buf in (("counts", counts, cb), ("edge_ticks", edge_ticks, eb)):
                try:
                    v = seq[i]
                except Exception as e:
                    return (FAULT_INPUT_INVALID, i,
                            f"{name}[{i}] cannot be read ({type(e).__name__})", 0.0, 0)
                code, c, why = _tick(v)
                if code:
                    return code, i, f"{name}[{i}] = {_short(v)} {why}", 0.0, 0
                buf[i] = c
        return FAULT_NONE, -1, "", x, now

    # ----------------------------------------------------------------- the step
    def step(self, t, now_ticks, counts, edge_ticks):
        """One control step. Returns (tau, Fe): preallocated lists, updated in place.

        t: time, s (for the reference and the gain blending); now_ticks: the sample time in
        edge-clock ticks; counts, edge_ticks: per joint, the signed encoder count and the
        tick of its latest edge. Ticks and counts are integers (or integral floats) within
        +-faults.INPUT_LIMIT. Invalid input never raises: it latches a fault (zero torque)
        whose fault_message names the value."""
        if self.fault:
            return self._result
        n = self.n
        self.steps += 1
        # 1. inputs: the fast path takes a float t and int ticks and counts in range
        lim = INPUT_LIMIT
        cb, eb = self._counts, self._edges
        ok = type(t) is float and t - t == 0.0 and type(now_ticks) is int and -lim <= now_ticks <= lim
        if ok:
            try:
                if len(counts) != n or len(edge_ticks) != n:
                    ok = False
                else:
                    for i in range(n):
                        c = counts[i]
                        e = edge_ticks[i]
                        if type(c) is int and type(e) is int and -lim <= c <= lim and -lim <= e <= lim:
                            cb[i] = c
                            eb[i] = e
                        else:
                            ok = False
                            break
            except Exception:
                ok = False
        if not ok:
            code, joint, detail, t, now_ticks = self._check_inputs(t, now_ticks, counts, edge_ticks)
            if code:
                self.trip(code, joint, detail)
                return self._result
        # 2. estimation
        est = self.estimator
        first = not est.started
        code = est.update(now_ticks, cb, eb)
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
        # 5. eq. 8 and 6. the force estimate from the torque applied during the last period
        # (Python raises where C returns inf/nan: a division by zero at a singular pose)
        tau = self.tau
        try:
            cmd = self._imp(q, qd, qdd if self.accel_feedback else self._zeros,
                            X0, Xd0, Xdd0, self.M, self.B, self.K, self._tau_cmd)
            self._fe(q, qd, qdd, tau, self.Fe, self.fe_status)
        except (ArithmeticError, ValueError) as e:
            self.trip(FAULT_TORQUE_NONFINITE, -1, f"{type(e).__name__}: {e}")
            return self._result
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


def _short(x, limit=40):
    """repr(x) cut to `limit` characters (a count of 2**1100 has 332 digits)."""
    try:
        r = repr(x)
    except Exception:
        r = f"<{type(x).__name__}>"
    return r if len(r) <= limit else r[:limit - 3] + "..."


def _tick(x):
    """(code, int value, reason) for a count or clock tick: an integer (or a float with an
    integral value) within +-INPUT_LIMIT."""
    if type(x) is int or (isinstance(x, numbers.Integral) and not isinstance(x, bool)):
        v = int(x)
    else:
        f = real(x)
        if f is None:
            return FAULT_INPUT_INVALID, 0, "is not an integer"
        if f - f != 0.0:
            return FAULT_INPUT_NONFINITE, 0, "is not finite"
        if not f.is_integer():
            return FAULT_INPUT_INVALID, 0, "is not an integer"
        v = int(f)
    if -INPUT_LIMIT <= v <= INPUT_LIMIT:
        return FAULT_NONE, v, ""
    return FAULT_INPUT_RANGE, 0, "is outside +-(2^62 - 1)"
