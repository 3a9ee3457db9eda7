"""Sensorless impedance controller: estimators + eq. 8 + safety + force estimate.

One `step()` does, in this order (the generated C step does the same):

1. input check (runtime.step_inputs): step() never raises for its inputs, a bad one latches
   a fault whose fault_message names the value;
2. estimation (runtime.estimation.JointEstimator): q, qd, qdd; an estimator fault latches;
3. the reference X0(t), Xd0(t), Xdd0(t) from the trajectory (non-finite latches);
4. gain blending: after `set_impedance()`, M, B and K move linearly from their current to
   their new values over `blend_time` seconds, starting at the next step;
5. the sensorless external-force estimate ("reaction force"): the generated
   ``force_estimate_<space>(q, qd, qdd, tau_a)``, where tau_a is the torque applied during
   the period that just ended (it caused the measured motion). With ``force_alignment``
   (default) tau_a first passes the acceleration filter, so that it carries the same lag
   as the filtered qdd it is balanced against (without it the
   estimate compares this period's torque with an acceleration about 14 ms old);
6. contact detection from the force estimate (runtime.contact.ContactDetector: threshold
   and hysteresis per task axis); with ``unified`` the online strategy of the paper
   (runtime.unified.UnifiedStrategy: object impedance estimate, bounded eq. 27*
   retune through set_impedance, free-space target on release);
7. the torque: eq. 8, the generated
   ``impedance_torque_<space>(q, qd, qdd, X0, Xd0, Xdd0, M, B, K)``; with
   ``accel_feedback=False`` it gets qdd = 0, i.e. the (I - J^T M J) qdd term is omitted
   and the arm keeps its own inertia (the paper's collision comparison). With
   ``mode="error_zeroing"`` (eq. 29, a known object M', B', K' at X1(t)), on the axes where
   the detector reports contact and the measured reaction agrees with the object's model
   (|Fe_i + term_i| <= 0.5 |term_i| + contact_on),
   J^T [M' (Xdd - Xdd1) + B' (Xd - Xd1) + K' (X - X1)] is added
   (X = fk(q), Xd = J qd, Xdd = J qdd + Jdot qd): it cancels the object's reaction of
   eq. 15, so e = X - X0 obeys eq. 10 and converges to 0 in contact;
8. saturation at the arm's torque limits, then the torque-rate limit
   |tau_k - tau_{k-1}| <= torque_rate_limit * T;
9. a non-finite torque or force latches FAULT_TORQUE_NONFINITE (also a division by zero
   or a math domain error inside the generated functions, where C gets inf or NaN); a
   non-finite object estimate FAULT_ESTIMATE_NONFINITE.

The configuration is checked against the rule table runtime.config_rules.CONFIG_RULES
(runtime/config.py) in the C step's order; a broken rule raises RuntimeConfigError whose
`code` is the value the C step's `_step_init` returns for the same configuration.

While a fault is latched (runtime.safety) the torque and the force estimate are 0;
`reset()` clears it and restarts the estimators (the torque then ramps up from 0 at the
rate limit).

All buffers are preallocated; `step()` returns the same `(tau, Fe)` tuple of lists every
call, updated in place. Copy them if you keep them. They are output only: every step,
faulted or not, overwrites them whole (zeros while a fault is latched) from the
controller's own state, so a caller that changes them in place (a friction feed-forward
added to tau, say) changes neither the next torque nor the zero torque of a fault.
"""
from __future__ import annotations

import math

from .config import check_config, check_gains, warn_counts_mismatch
from .config_rules import CONFIG_CODES, CONFIG_DEFAULTS as _D
from .errors import RuntimeConfigError
from .estimation import Biquad, JointEstimator
from .friction import FrictionCompensation, friction_setting
from .error_zeroing import ErrorZeroing, ObjectReferenceFault
from .faults import (FAULT_ESTIMATE_NONFINITE, FAULT_NONE, FAULT_REFERENCE_NONFINITE,
                     FAULT_TORQUE_NONFINITE)
from .gains import GainBlend, as_matrix3  # noqa: F401  (as_matrix3: public here since 0.1)
from .linalg import cholesky_in_place, forward_solve
from .contact import ContactDetector
from .model import load_generated, space_functions
from .safety import FaultLatch, limit_torque
from .sampled_design import passivity_check
from .step_inputs import InputChecks, short_repr
from .unified import EstimateNonFinite, UnifiedStrategy, unified_config
from .trajectory import Constant

DEFAULT_PERIOD = _D["period"]                  # s, the paper's 3-DOF control period
DEFAULT_RATE_LIMIT = _D["torque_rate_limit"]   # N*m/s (17.5 N*m per 3.5 ms period)
DEFAULT_BLEND_TIME = _D["blend_time"]          # s



class ImpedanceController(InputChecks, GainBlend, ErrorZeroing, FaultLatch):
    """Target impedance M, B, K per task axis, reference X0(t), eq. 8 torque, safety.

    Parameters (all keyword except `arm`):
        arm: arm name, generated directory or an already loaded generated module.
        space: "cartesian" or "cylindrical" (must be in the module's TASK_SPACES); "pose"
            (6-D tool frame, n >= 6) gives a runtime.pose.PoseController.
        M, K: target inertia and stiffness (scalar, 3 diagonal values, 9 or 3x3).
        B: target damping; None gives critical damping from M and K (eq. 13).
        trajectory: object with evaluate(t, X0, Xd0, Xdd0); default holds `X_hold` (or the
            first measured pose when X_hold is None).
        period: control period T, s (0.0035 default; 1e-4 and below are fine).
        estimator: "pulse_interval" (eq. A-2 over the sample), "single_interval" (eq. A-2,
            the latest pulse interval; step() then needs prev_edge_ticks) or "difference"
            (eq. A-1); f_clock, cutoffs, decay_tau, max_speed, offsets, counts_per_rev: see
            runtime.estimation.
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
            warning (see runtime.sampled_design.passivity_check); None checks the rule of thumb
            B > K T / 2 documented there.
        force_alignment: filter the applied torque with the acceleration filter before the
            force estimate (True, default) or use it raw (False, the former behaviour).
        contact_on, contact_off, onset_time, release_time: the contact detector (N, N, s,
            s): contact on an axis starts when |Fe_i| > contact_on held for onset_time and
            ends when |Fe_i| < contact_off held for release_time. `contact` (per axis) is its
            state.
        clock_min_advance, clock_max_advance: the stale-sensor watchdog, in periods: from
            one step to the next now_ticks must advance by at least the one (0.5; 0: no
            check) and at most the other (100; inf: no check), else FAULT_CLOCK_STALE.
        mode: "impedance" (eq. 8) or "error_zeroing" (eq. 29 with the known object
            object_impedance = (M', B', K') (each a scalar, 3 diagonal values, 9 or 3x3) at
            object_trajectory (an object with evaluate(t, X1, Xd1, Xdd1), or a constant
            position X1), applied on the axes in contact).
        nullspace: None/False, True or a dict (stiffness N*m/rad, damping N*m*s/rad, per
            joint or scalar; q_null rad, default the first measured posture): on an arm with
            n > 3 joints, the dynamically consistent null-space posture impedance of
            runtime/nullspace.py (acceleration feedback then acts in the task space only and
            is allowed without allow_self_motion). The pose space has it on by default.
        friction: the Coulomb-friction compensation (runtime/friction.py): "model" (None,
            default: the arm file's Cr sgn(qd) as generated), "none", "deadband", "tanh",
            "hybrid" (recommended for arms with dry friction), or a dict (law, velocity
            rad/s, ratio).
        unified: None, True or a dict of runtime.unified settings: run the paper's unified
            strategy online (the free-space target M, B, K must be diagonal; `unified` is
            then the runtime.unified.UnifiedStrategy).
        engine: "python" (this class, the reference), "c" (the generated C step of the
            arm's library: runtime.cstep.CStepController, same API) or "auto" (C where the
            library exists, else Python).
    """

    #: space name -> subclass that implements it (registered by its module, e.g. runtime.pose
    #: for "pose"; runtime/__init__ imports them), so this module imports none of them
    SPACE_CLASSES: dict = {}
    #: engine="c" / "auto": (arm, engine) -> the class to instantiate, set by runtime.cstep
    ENGINE_CLASS = None

    def __new__(cls, *args, space="cartesian", engine="python", **kw):
        if cls is ImpedanceController:
            arm = args[0] if args else kw.get("arm", "tachi_dd3")
            if space in cls.SPACE_CLASSES:
                sub = cls.SPACE_CLASSES[space]
                if engine != "python":
                    sub = cls.ENGINE_CLASS(arm, engine, space=space)
                return super().__new__(sub)
            if engine != "python":
                return super().__new__(cls.ENGINE_CLASS(arm, engine))
        return super().__new__(cls)

    def __init__(self, arm="tachi_dd3", *, space="cartesian", M=1.0, B=None, K=100.0,
                 trajectory=None, X_hold=None, period=DEFAULT_PERIOD,
                 estimator=_D["method"], f_clock=_D["f_clock"],
                 velocity_cutoff=_D["velocity_cutoff"], accel_cutoff=_D["accel_cutoff"],
                 decay_tau=_D["decay_tau"], max_speed=_D["max_speed"], offsets=None,
                 counts_per_rev=None, accel_feedback=_D["accel_feedback"], torque_limits=None,
                 torque_rate_limit=DEFAULT_RATE_LIMIT, blend_time=DEFAULT_BLEND_TIME,
                 physical_damping=None, warn_passivity=True,
                 allow_self_motion=_D["allow_self_motion"],
                 force_alignment=_D["force_alignment"], contact_on=_D["contact_on"],
                 contact_off=_D["contact_off"], onset_time=_D["onset_time"],
                 release_time=_D["release_time"],
                 clock_min_advance=_D["clock_min_advance"],
                 clock_max_advance=_D["clock_max_advance"],
                 mode="impedance", object_impedance=None, object_trajectory=None,
                 unified=None, nullspace=None, friction=None, engine="python"):
        self.model = load_generated(arm) if isinstance(arm, (str, bytes)) or hasattr(arm, "__fspath__") \
            else arm
        mod = self.model
        self.n = n = mod.N_JOINTS
        # every configuration rule (runtime.config_rules.CONFIG_RULES), in the C step's order
        cfg = check_config(
            {"period": period, "f_clock": f_clock, "velocity_cutoff": velocity_cutoff,
             "accel_cutoff": accel_cutoff, "decay_tau": decay_tau,
             "counts_per_rev": mod.ENCODER_COUNTS_PER_REV if counts_per_rev is None else counts_per_rev,
             "max_speed": max_speed, "torque_rate_limit": torque_rate_limit,
             "blend_time": blend_time,
             "torque_limits": mod.TORQUE_LIMITS if torque_limits is None else torque_limits,
             "offsets": offsets, "method": estimator, "space": space,
             "accel_feedback": accel_feedback,
             "allow_self_motion": allow_self_motion or (nullspace not in (None, False)
                                                       and n > 3),
             "force_alignment": force_alignment, "contact_on": contact_on,
             "contact_off": contact_off, "onset_time": onset_time,
             "release_time": release_time, "mode": mode,
             "clock_min_advance": clock_min_advance, "clock_max_advance": clock_max_advance,
             "M": M, "K": K, "B": B},
            n=n, spaces=mod.TASK_SPACES, arm_name=mod.ARM_NAME)
        warn_counts_mismatch(mod, counts_per_rev)
        self.config = cfg
        self.space = space
        self._imp, self._fe, self._fk, self._jac = space_functions(mod, space)
        self.period = cfg["period"]
        self.estimator = JointEstimator.from_config(cfg)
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
        self._init_gains(Mf, Bf, Kf)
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
        self.tau = [0.0] * n             # returned (output only, rewritten every step)
        self.Fe = [0.0] * 3
        self._tau = [0.0] * n            # the torque applied (rate limit, force estimate)
        self._Fe = [0.0] * 3
        self._zero_n = [0.0] * n         # never handed out
        self._zero_3 = [0.0] * 3
        self._fault_text = None          # fault_message's first part when more specific
        self.fe_status = [0.0, 0.0]
        self._result = (self.tau, self.Fe)
        self.fault = FAULT_NONE
        self.fault_joint = -1
        self.fault_detail = ""
        self.saturated = 0        # bit i: joint i hit its torque limit this step
        self.rate_limited = 0     # bit i: joint i was rate limited this step
        self.steps = 0
        self._applied = False      # Fe is meaningful once a torque has been applied
        self._prev_edges = [-1] * n
        self.needs_prev_edges = cfg["method"] == "single_interval"
        # force-estimate alignment: the applied torque through the acceleration filter
        self.force_alignment = cfg["force_alignment"]
        self._tau_filters = [Biquad(self.estimator.accel_coeffs) for _ in range(n)]
        self._tau_f = [0.0] * n
        self._tau_primed = False
        # contact detection (both modes, and the unified strategy)
        self.detector = ContactDetector(self.period, cfg["contact_on"], cfg["contact_off"],
                                        cfg["onset_time"], cfg["release_time"])
        self.contact = self.detector.contact
        # task-space motion of the tool (eq. 29 and the unified strategy)
        self.X = [0.0] * 3
        self.Xd = [0.0] * 3
        self.Xd_raw = [0.0] * 3
        self.Xdd = [0.0] * 3
        self._J = [0.0] * (3 * n)
        self._jdqd = [0.0] * 3
        self._Fo = [0.0] * 3
        self._jdot_qd = getattr(mod, "jdot_qd_" + space)
        # eq. 29
        self.mode = cfg["mode"]
        self.object_M = self.object_B = self.object_K = None
        self.X1 = [0.0] * 3
        self.Xd1 = [0.0] * 3
        self.Xdd1 = [0.0] * 3
        self.object_trajectory = None
        if self.mode == "error_zeroing":
            self.set_object(object_impedance, object_trajectory)
        elif object_impedance is not None or object_trajectory is not None:
            raise RuntimeConfigError("object_impedance / object_trajectory are used only with "
                                     "mode='error_zeroing'", CONFIG_CODES["mode"])
        # the null-space posture task (runtime/nullspace.py), n > 3 only
        self.posture = None
        if nullspace not in (None, False) and n > 3:
            from .nullspace import Posture
            self.posture = Posture(mod, n, 3, **({} if nullspace is True else dict(nullspace)))
            self._qdd_t = [0.0] * n
        # the Coulomb-friction compensation (runtime/friction.py; "model": as generated)
        law, fv, fr = friction_setting(friction)
        self.friction = FrictionCompensation(mod, law, fv, fr, self.period,
                                             cfg["counts_per_rev"])
        # the unified strategy
        self.unified = None
        self._mass_buf = None
        if unified is not None and unified is not False:
            self.unified = UnifiedStrategy(self, unified_config(unified, self.period),
                                           self.estimator.accel_coeffs)
            self._I = [0.0] * (n * n)
            self._Y = [0.0] * (3 * n)

    # ----------------------------------------------------------------- configuration
    def _passivity(self, Kf, Bf):
        if self.warn_passivity:
            passivity_check(Kf, Bf, self.period, self.physical_damping, warn=True,
                                   stacklevel=4)

    def _check_gains(self, M, B, K):
        Mf, Bf, Kf = check_gains(M, B, K)
        self._passivity(Kf, Bf)
        return Mf, Bf, Kf


    def _arm_mass(self, i):
        """The arm's apparent inertia along task axis i at the current pose, kg:
        1 / (J I^-1 J^T)_ii (in-place Cholesky of I into preallocated buffers)."""
        n = self.n
        I, Y, J = self._I, self._Y, self._J
        self.model.inertia(self.estimator.q, I)
        if not cholesky_in_place(I, n):
            return math.inf
        # y = L^-1 J_i^T; (J I^-1 J^T)_ii = |y|^2
        forward_solve(I, n, J, Y, n * i)
        acc = 0.0
        for r in range(n):
            acc += Y[r] * Y[r]
        return 1.0 / acc if acc > 0.0 else math.inf

    def _aligned_torque(self, tau, qd):
        """The torque the force estimate reads: tau itself, less the friction compensation
        where its law says so (runtime/friction.py), and with force_alignment through the
        acceleration filter (into a preallocated buffer; the first applied torque starts
        the filters in its steady state: before it the estimate was 0 and the arm held,
        there is no step to filter)."""
        fc = self.friction
        if fc.active:           # the compensation taken out of the estimate's torque
            prime = self.force_alignment and self._applied and not self._tau_primed
            self._tau_primed = self._tau_primed or prime
            return fc.estimate_torque(tau, qd, self._tau_filters if self.force_alignment
                                      else None, prime, self._tau_f)
        if not self.force_alignment:
            return tau
        ta, tf = self._tau_f, self._tau_filters
        if self._applied and not self._tau_primed:
            for i in range(self.n):
                tf[i].prime(tau[i])
            self._tau_primed = True
        for i in range(self.n):
            ta[i] = tf[i](tau[i])
        return ta


    def reset(self):
        """Clear a latched fault and restart the estimators (next step re-initialises)."""
        self.fault = FAULT_NONE
        self.fault_joint = -1
        self.fault_detail = ""
        self._fault_text = None
        self._applied = False
        self._tau_primed = False
        self.estimator.reset()
        self.friction.reset()
        for i in range(self.n):
            self._tau[i] = 0.0
            self._tau_filters[i].reset()
        for i in range(3):
            self._Fe[i] = 0.0
        self._zero_out()
        self.detector.reset()
        if self.unified is not None:
            self.unified.reset()
            M, B, K = self.unified.gains()          # the free-space target, at once
            for k in range(9):
                self.M[k] = self._M_to[k] = M[k]
                self.B[k] = self._B_to[k] = B[k]
                self.K[k] = self._K_to[k] = K[k]
            self._blending = self._blend_pending = False


    # ----------------------------------------------------------------- the step
    def step(self, t, now_ticks, counts, edge_ticks, prev_edge_ticks=None):
        """One control step. Returns (tau, Fe): preallocated lists, updated in place.

        t: time, s (for the reference and the gain blending); now_ticks: the sample time in
        edge-clock ticks; counts, edge_ticks: per joint, the signed encoder count and the
        tick of its latest edge; prev_edge_ticks: the tick of the edge before that (read
        only by the "single_interval" estimator, which needs it). Ticks and counts are
        integers (or integral floats) within +-faults.INPUT_LIMIT. Invalid input never raises: it latches a fault (zero torque)
        whose fault_message names the value."""
        if self.fault:
            self._zero_out()
            return self._result
        n = self.n
        self.steps += 1
        # 1. inputs, into self._counts / _edges / _prev_edges
        taken = self._take_inputs(t, now_ticks, counts, edge_ticks, prev_edge_ticks)
        if taken is None:
            return self._result
        t, now_ticks = taken
        cb, eb = self._counts, self._edges
        # 2. estimation
        est = self.estimator
        first = not est.started
        code = est.update(now_ticks, cb, eb, self._prev_edges)
        if code:
            self.trip(code, est.fault_joint)
            return self._result
        q, qd, qdd = est.q, est.qd, est.qdd
        if first and self._hold_from_first:
            self.trajectory = Constant(self._fk(q))
            self._hold_from_first = False
        # 3. reference
        X0, Xd0, Xdd0 = self.X0, self.Xd0, self.Xdd0
        try:
            self.trajectory.evaluate(t, X0, Xd0, Xdd0)
        except Exception as e:                # a broken trajectory: zero torque, not a raise
            self._trip_text(FAULT_REFERENCE_NONFINITE, "reference trajectory failed",
                            f"trajectory.evaluate() raised {type(e).__name__}: {short_repr(str(e), 200)}")
            return self._result
        for i in range(3):
            if X0[i] - X0[i] != 0.0 or Xd0[i] - Xd0[i] != 0.0 or Xdd0[i] - Xdd0[i] != 0.0:
                self.trip(FAULT_REFERENCE_NONFINITE)
                return self._result
        # 4. gain blending
        if self._blend_pending or self._blending:
            self._blend(t)
        # 5. the force estimate from the torque applied during the last period (aligned:
        # through the acceleration filter). Python raises where C returns inf/nan: a
        # division by zero at a singular pose.
        tau = self._tau
        Fe = self._Fe
        ta = self._aligned_torque(tau, qd)
        unified = self.unified
        ez = self.mode == "error_zeroing"
        try:
            self._fe(q, qd, qdd, ta, Fe, self.fe_status)
            if not self._applied:
                # no torque applied yet (start, reset): gravity would read as an external force
                Fe[0] = Fe[1] = Fe[2] = 0.0
            # 6. contact detection and the unified strategy
            self.detector.update(Fe)
            if unified is not None or ez:
                self._task_motion(q, qd, qdd)
            if unified is not None:
                if unified.update(self.X, self.Xd_raw, self.Xdd, Fe, self._arm_mass):
                    self.set_impedance(*unified.gains())
            # 7. eq. 8 (+ eq. 29's object term on the axes in contact; + the posture task)
            a = qdd if self.accel_feedback else self._zeros
            post = self.posture
            if post is not None:
                if post.q_null is None:
                    post.set_q_null(q)
                self._jac(q, self._J)
                if post.update(q, self._J) and self.accel_feedback:
                    a = post.task_qdd(qdd, self._qdd_t)
            cmd = self._imp(q, qd, a, X0, Xd0, Xdd0, self.M, self.B, self.K, self._tau_cmd)
            if post is not None:
                post.add_torque(q, qd, cmd)
            if ez:
                self._error_zeroing(t, cmd)
            if self.friction.active:
                self.friction.apply(q, qd, cmd)
        except EstimateNonFinite as e:
            self.trip(FAULT_ESTIMATE_NONFINITE, -1, str(e))
            return self._result
        except ObjectReferenceFault as e:
            if e.args and isinstance(e.args[0], BaseException):
                x = e.args[0]
                self._trip_text(FAULT_REFERENCE_NONFINITE, "object trajectory failed",
                                f"object_trajectory.evaluate() raised {type(x).__name__}: "
                                f"{short_repr(str(x), 200)}")
            else:
                self.trip(FAULT_REFERENCE_NONFINITE, -1, str(e))
            return self._result
        except (ArithmeticError, ValueError) as e:
            self.trip(FAULT_TORQUE_NONFINITE, -1, f"{type(e).__name__}: {e}")
            return self._result
        # 8. saturation and rate limit
        sat, rl, bad = limit_torque(cmd, tau, self.torque_limits, self._dmax, n)
        if bad >= 0 or Fe[0] - Fe[0] != 0.0 or Fe[1] - Fe[1] != 0.0 or Fe[2] - Fe[2] != 0.0:
            self.trip(FAULT_TORQUE_NONFINITE)
            return self._result
        self.saturated = sat
        self.rate_limited = rl
        self._applied = True
        self.tau[:] = tau
        self.Fe[:] = Fe
        return self._result
