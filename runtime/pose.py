"""The pose task space in the Python runtime: 6-D eq. 8 of the tool frame + null-space posture.

`ImpedanceController(arm, space="pose", ...)` returns a `PoseController` (a subclass; the
3-D controller's input checks, estimators, faults and torque safety are shared). The
conventions are the generated pose functions' (derive/pose.py, docs/runtime.md "The pose
space"):

  X0 = [p0 (m, base frame), R0 (row-major 3x3 rotation)]; Xd0 = [v0, w0]; Xdd0 = [a0, dw0]
  e  = [p - p0, log(R R0^T)] (rotation vector in base axes, rad)
  M, B, K: 6 x 6 (6 diagonal values, 36 row-major or 6x6 nested), translation first:
      kg / N*s/m / N/m on the first three axes, kg*m^2 / N*m*s/rad / N*m/rad on the last
  Fe = [f (N), m (N*m)]: the sensorless wrench on the tool frame, base axes.

On an arm with n > 6 joints the null-space posture task (runtime/nullspace.py) is on by
default (`nullspace=None`: stiffness 10 N*m/rad, damping 2 N*m*s/rad per joint, toward
the first measured posture); the acceleration feedback then acts in the task space only,
so it is allowed. With acceleration feedback the target M must keep eig(Lambda^-1 M) in
(0, 2) (the paper's eq. 14 condition in 6-D, Lambda = apparent_inertia(model, q)): an
InertiaShapingWarning at the first measured posture and after set_impedance names the
eigenvalues otherwise (`warn_inertia=False` silences it; `inertia_eigs(q, M)` checks a
posture beforehand). `nullspace=False` switches the posture off (then accel_feedback needs
allow_self_motion, as in 3-D). The unified strategy and eq. 29 are refused in this space.
"""
from __future__ import annotations

import math

from .config import check_config, real, warn_counts_mismatch
from .controller import ImpedanceController
from .config_rules import CONFIG_CODES, CONFIG_RULES, GAIN_RULES
from .errors import RuntimeConfigError
from .estimation import Biquad, JointEstimator
from .friction import FrictionCompensation, friction_setting
from .linalg import cholesky_in_place, cholesky_solve
from .impedance_design import critical_damping, inertia_shaping_eigs
from .faults import (FAULT_NONE, FAULT_REFERENCE_NONFINITE, FAULT_TORQUE_NONFINITE)
from .nullspace import Posture
from .safety import limit_torque

ROTATION_TOLERANCE = 1e-6      # |R^T R - 1| entries and |det R - 1| of a reference rotation
_NO_GAINS = tuple(r for r in CONFIG_RULES if r not in GAIN_RULES)


def gain6(name, value, strict):
    """A 6x6 gain as 36 row-major floats, its symmetric part positive definite (strict) or
    semidefinite; one-line RuntimeConfigError with the M/K/B rule's code otherwise."""
    code = CONFIG_CODES[name]
    rule = next(r for c, nm, _, r in CONFIG_RULES if nm == name)
    try:
        if isinstance(value, (str, bytes)):
            raise ValueError
        v = real(value)
        if v is not None:
            vals = [v] * 6
        else:
            vals = list(value)
        if len(vals) == 6 and all(hasattr(r, "__len__") for r in vals):
            A = [real(x) for r in vals for x in r]
        elif len(vals) == 6:
            d = [real(x) for x in vals]
            A = [d[r] if r == c else 0.0 for r in range(6) for c in range(6)] \
                if None not in d else [None]
        elif len(vals) == 36:
            A = [real(x) for x in vals]
        else:
            raise ValueError
        if len(A) != 36 or None in A:
            raise ValueError
    except (TypeError, ValueError):
        raise RuntimeConfigError(f"{name} must be 6 diagonal values, 36 row-major values or a "
                                 f"6x6 nested list (pose space); got {value!r}", code) from None
    if not all(math.isfinite(x) for x in A) or not _definite6(A, strict):
        raise RuntimeConfigError(f"{name} must be {rule} (6x6, pose space), got {value!r}", code)
    return A


def _definite6(A, strict):
    """Cholesky of the symmetric part, scaled by its largest entry (semidefinite: with
    PSD_TOLERANCE added to the diagonal)."""
    from .config_rules import PSD_TOLERANCE
    S = [0.5 * (A[6 * r + c] + A[6 * c + r]) for r in range(6) for c in range(6)]
    scale = max(abs(x) for x in S)
    if scale == 0.0:
        return not strict
    S = [x / scale for x in S]
    if not strict:
        for i in range(6):
            S[7 * i] += 6 * PSD_TOLERANCE
    return cholesky_in_place(S, 6)


def rotation_problem(R):
    """'' if the 9 row-major values R are a rotation (orthonormal, det +1, to
    ROTATION_TOLERANCE), else what is wrong."""
    if len(R) != 9 or not all(isinstance(x, float) and math.isfinite(x) for x in R):
        return "must be 9 finite numbers (row-major 3x3)"
    for r in range(3):
        for c in range(3):
            d = sum(R[3 * k + r] * R[3 * k + c] for k in range(3)) - (1.0 if r == c else 0.0)
            if abs(d) > ROTATION_TOLERANCE:
                return f"is not orthonormal (R^T R - 1 has {d:.3g} at [{r}][{c}])"
    det = (R[0] * (R[4] * R[8] - R[5] * R[7]) - R[1] * (R[3] * R[8] - R[5] * R[6])
           + R[2] * (R[3] * R[7] - R[4] * R[6]))
    if abs(det - 1.0) > ROTATION_TOLERANCE:
        return f"is not a rotation (det = {det:.6g}, a reflection?)"
    return ""


def pose_vector(name, X):
    """[p (3), R (9)] from (p, R) with R 3x3 nested or 9 values, or 12 values; checked."""
    try:
        if len(X) == 2:
            p, R = X
            R = [float(x) for r in R for x in r] if len(R) == 3 else [float(x) for x in R]
            out = [float(x) for x in p] + R
        else:
            out = [float(x) for x in X]
    except (TypeError, ValueError):
        raise RuntimeConfigError(f"{name} must be (p, R) or 12 values [p, R row-major], got "
                                 f"{X!r}", CONFIG_CODES["X_hold"]) from None
    if len(out) != 12 or not all(math.isfinite(x) for x in out[:3]):
        raise RuntimeConfigError(f"{name} must be (p, R) or 12 values [p (m), R row-major], "
                                 f"got {X!r}", CONFIG_CODES["X_hold"])
    why = rotation_problem(out[3:])
    if why:
        raise RuntimeConfigError(f"{name}: the orientation R {why}", CONFIG_CODES["X_hold"])
    return out


class ConstantPose:
    """X0(t) = (p, R) held, zero velocity and acceleration (6-D)."""

    def __init__(self, X):
        self.X = pose_vector("X_hold", X)

    def evaluate(self, t, X0, Xd0, Xdd0):
        X0[:] = self.X
        for i in range(6):
            Xd0[i] = Xdd0[i] = 0.0


class PoseController(ImpedanceController):
    """Eq. 8 of the tool frame in 6-D (see the module docstring). Same step() contract as
    ImpedanceController: returns (tau, Fe) preallocated, Fe with 6 entries; never raises."""

    def __init__(self, arm="tachi_dd3", *, space="pose", M=1.0, B=None, K=100.0,
                 trajectory=None, X_hold=None, nullspace=None, unified=None,
                 mode="impedance", object_impedance=None, object_trajectory=None,
                 allow_self_motion=False, accel_feedback=True, warn_passivity=True,
                 physical_damping=None, friction=None, warn_inertia=True,
                 engine="python", **kw):
        from .model import load_generated
        mod = load_generated(arm) if isinstance(arm, (str, bytes)) or hasattr(arm, "__fspath__") \
            else arm
        n = mod.N_JOINTS
        if unified is not None and unified is not False:
            raise RuntimeConfigError("the unified strategy is not available in the pose space "
                                     "(use space='cartesian' for it)", CONFIG_CODES["space"])
        if mode != "impedance" or object_impedance is not None or object_trajectory is not None:
            raise RuntimeConfigError("mode='error_zeroing' (eq. 29) is not available in the "
                                     "pose space (use space='cartesian')", CONFIG_CODES["mode"])
        posture = nullspace
        if posture is None:
            posture = n > 6
        if posture is True:
            posture = {}
        if posture is not False and not isinstance(posture, dict):
            raise RuntimeConfigError(f"nullspace must be None, True, False or a dict "
                                     f"(stiffness, damping, q_null), got {nullspace!r}")
        if isinstance(posture, dict) and n <= 6:
            posture = False       # a 6-joint arm has no self-motion to hold
        D = {k: kw.pop(k) for k in list(kw) if k in _CFG_KEYS}
        if kw:
            raise TypeError(f"unexpected keyword argument(s) for the pose controller: "
                            f"{', '.join(sorted(kw))}")
        ctl = ImpedanceController.__init__.__kwdefaults__
        vals = {k: D.get(k, ctl[k]) for k in _CFG_KEYS}
        cfg = check_config(
            {"period": vals["period"], "f_clock": vals["f_clock"],
             "velocity_cutoff": vals["velocity_cutoff"], "accel_cutoff": vals["accel_cutoff"],
             "decay_tau": vals["decay_tau"],
             "counts_per_rev": mod.ENCODER_COUNTS_PER_REV if vals["counts_per_rev"] is None
             else vals["counts_per_rev"],
             "max_speed": vals["max_speed"], "torque_rate_limit": vals["torque_rate_limit"],
             "blend_time": vals["blend_time"],
             "torque_limits": mod.TORQUE_LIMITS if vals["torque_limits"] is None
             else vals["torque_limits"],
             "offsets": vals["offsets"], "method": vals["estimator"], "space": space,
             "accel_feedback": accel_feedback,
             # 6 task axes: self-motion only for n > 6, and the posture task handles it
             "allow_self_motion": allow_self_motion or n <= 6 or posture is not False,
             "force_alignment": vals["force_alignment"], "contact_on": vals["contact_on"],
             "contact_off": vals["contact_off"], "onset_time": vals["onset_time"],
             "release_time": vals["release_time"], "mode": mode,
             "clock_min_advance": vals["clock_min_advance"],
             "clock_max_advance": vals["clock_max_advance"]},
            n=n, spaces=mod.TASK_SPACES, arm_name=mod.ARM_NAME, rules=_NO_GAINS)
        warn_counts_mismatch(mod, vals["counts_per_rev"])
        if n < 6:     # pragma: no cover - the generator refuses pose for n < 6
            raise RuntimeConfigError("the pose space needs at least 6 joints", CONFIG_CODES["space"])
        self.model, self.n, self.config, self.space = mod, n, cfg, space
        self._imp, self._fe = mod.impedance_torque_pose, mod.force_estimate_pose
        self._fk, self._jac, self._jdot_qd = mod.fk_pose, mod.jacobian_pose, mod.jdot_qd_pose
        self.period = cfg["period"]
        self.estimator = JointEstimator.from_config(cfg)
        self.torque_limits = cfg["torque_limits"]
        self.torque_rate_limit = cfg["torque_rate_limit"]
        self._dmax = self.torque_rate_limit * self.period
        self.blend_time = cfg["blend_time"]
        self.accel_feedback = cfg["accel_feedback"]
        self.warn_passivity, self.physical_damping = warn_passivity, physical_damping
        # eq. 14 in 6-D: eig(Lambda^-1 M) in (0, 2), checked at the first measured posture
        self.warn_inertia, self._last_q, self.inertia_eigenvalues = warn_inertia, None, None
        self._init_gains(*self._check_gains(M, B, K))
        self._hold_from_first = trajectory is None and X_hold is None
        if trajectory is None:
            trajectory = ConstantPose(X_hold) if X_hold is not None else None
        elif not hasattr(trajectory, "evaluate"):
            raise RuntimeConfigError("trajectory must have evaluate(t, X0, Xd0, Xdd0) "
                                     "(X0: 12 values [p, R row-major])")
        self.trajectory = trajectory
        self.posture = None
        if posture is not False:
            self.posture = Posture(mod, n, 6, **posture)
        self.X0, self.Xd0, self.Xdd0 = [0.0] * 12, [0.0] * 6, [0.0] * 6
        self._zeros = [0.0] * n
        self._qdd_t = [0.0] * n
        self._J = [0.0] * (6 * n)
        self._tau_cmd = [0.0] * n
        self._counts, self._edges, self._prev_edges = [0] * n, [0] * n, [-1] * n
        self.tau = [0.0] * n             # returned (output only: see step())
        self.Fe = [0.0] * 6
        self._tau = [0.0] * n            # the step's own copies of tau and Fe
        self._Fe = [0.0] * 6
        self._zero_n, self._zero_3 = [0.0] * n, [0.0] * 6     # (_zero_3: Fe's zeros)
        self._fault_text = None
        self.fe_status = [0.0, 0.0]
        self._result = (self.tau, self.Fe)
        self.fault, self.fault_joint, self.fault_detail = FAULT_NONE, -1, ""
        self.saturated = self.rate_limited = self.steps = 0
        self._applied = False
        self.needs_prev_edges = cfg["method"] == "single_interval"
        self.force_alignment = cfg["force_alignment"]
        self._tau_filters = [Biquad(self.estimator.accel_coeffs) for _ in range(n)]
        self._tau_f = [0.0] * n
        self._tau_primed = False
        self.unified, self.mode, self.detector = None, "impedance", None
        law, fv, fr = friction_setting(friction)
        self.friction = FrictionCompensation(mod, law, fv, fr, cfg["period"],
                                             cfg["counts_per_rev"])

    # ----------------------------------------------------------------- configuration
    def _check_gains(self, M, B, K):
        Mf = gain6("M", M, True)
        Kf = gain6("K", K, True)
        if B is None:
            try:
                B = critical_damping(Mf, Kf)
            except (ArithmeticError, ValueError) as e:
                raise RuntimeConfigError(f"B=None (critical damping from M and K) failed: {e}",
                                         CONFIG_CODES["B"]) from None
        Bf = gain6("B", B, False)
        return Mf, Bf, Kf

    def _gains_changed(self):
        """set_impedance (runtime.gains, with 6x6 gains here) re-checks eq. 14 in 6-D."""
        if self.accel_feedback and self.warn_inertia and self._last_q is not None:
            self._inertia_warning(self._last_q)

    def inertia_eigs(self, q, M=None, warn=False):
        """eig(Lambda(q)^-1 M) for the target M (default: the one being blended to): with
        acceleration feedback each must lie in (0, 2) (runtime.impedance_design)."""
        L = apparent_inertia(self.model, list(q))
        Mt = self._M_to if M is None else gain6("M", M, True)
        return inertia_shaping_eigs(L, [Mt[6 * r:6 * r + 6] for r in range(6)],
                                           warn=warn, stacklevel=4)

    def _inertia_warning(self, q):
        """At the first measured posture (and after set_impedance): an
        InertiaShapingWarning when eig(Lambda^-1 M) leaves (0, 2)."""
        self._last_q = list(q)
        try:
            self.inertia_eigenvalues = self.inertia_eigs(q, warn=True)
        except (ArithmeticError, ValueError, RuntimeConfigError):
            self.inertia_eigenvalues = None      # singular here: no verdict

    def set_object(self, impedance, trajectory):
        raise RuntimeConfigError("eq. 29 is not available in the pose space", CONFIG_CODES["mode"])

    def trip(self, code=None, joint=-1, detail=None):
        from .faults import FAULT_EXTERNAL
        super().trip(FAULT_EXTERNAL if code is None else code, joint, detail)
        for i in range(6):
            self.Fe[i] = 0.0

    def reset(self):
        self.fault, self.fault_joint, self.fault_detail = FAULT_NONE, -1, ""
        self._applied = self._tau_primed = False
        self.estimator.reset()
        for i in range(self.n):
            self.tau[i] = self._tau[i] = 0.0
            self._tau_filters[i].reset()
        self.friction.reset()

    # ----------------------------------------------------------------- the step
    def step(self, t, now_ticks, counts, edge_ticks, prev_edge_ticks=None):
        """One control step; (tau, Fe) updated in place. Never raises."""
        if self.fault:
            self._zero_out()            # zeros, whatever the caller did to the lists
            return self._result
        # the returned lists are output only: the step works on its own copies, so a caller
        # that changes them in place changes nothing of the next result
        self.tau[:] = self._tau
        self.Fe[:] = self._Fe
        try:
            self._step(t, now_ticks, counts, edge_ticks, prev_edge_ticks)
        except Exception as e:          # a fault, never an exception out of step()
            self.trip(FAULT_TORQUE_NONFINITE, -1, f"{type(e).__name__}: {e}")
            return self._result
        if self.fault:
            self._zero_out()
        self._tau[:] = self.tau
        self._Fe[:] = self.Fe
        return self._result

    def _step(self, t, now_ticks, counts, edge_ticks, prev_edge_ticks):
        self.steps += 1
        code, joint, detail, t, now = self._check_inputs(t, now_ticks, counts, edge_ticks,
                                                         prev_edge_ticks)
        if code:
            self.trip(code, joint, detail)
            return self._result
        est = self.estimator
        first = not est.started
        code = est.update(now, self._counts, self._edges, self._prev_edges)
        if code:
            self.trip(code, est.fault_joint)
            return self._result
        q, qd, qdd = est.q, est.qd, est.qdd
        if first:
            if self.accel_feedback and self.warn_inertia:
                self._inertia_warning(q)
            if self._hold_from_first:
                self.trajectory = ConstantPose(self._fk(q))
                self._hold_from_first = False
            if self.posture is not None and self.posture.q_null is None:
                self.posture.set_q_null(q)
        X0, Xd0, Xdd0 = self.X0, self.Xd0, self.Xdd0
        self.trajectory.evaluate(t, X0, Xd0, Xdd0)
        if not all(x - x == 0.0 for x in X0 + Xd0 + Xdd0) or rotation_problem(X0[3:]):
            why = rotation_problem(X0[3:]) or "a non-finite value"
            self.trip(FAULT_REFERENCE_NONFINITE, -1, f"pose reference: the orientation {why}")
            return self._result
        self._blend(t)
        tau, Fe = self.tau, self.Fe
        ta = self._aligned_torque(tau, qd)
        self._fe(q, qd, qdd, ta, Fe, self.fe_status)
        if not self._applied:
            for i in range(6):
                Fe[i] = 0.0
        post = self.posture
        a = qdd if self.accel_feedback else self._zeros
        if post is not None:
            self._jac(q, self._J)
            post.update(q, self._J)
            if self.accel_feedback:
                a = post.task_qdd(qdd, self._qdd_t)
        cmd = self._imp(q, qd, a, X0, Xd0, Xdd0, self.M, self.B, self.K, self._tau_cmd)
        if post is not None:
            post.add_torque(q, qd, cmd)
        if self.friction.active:
            self.friction.apply(q, qd, cmd)
        return self._finish(cmd)

    def _finish(self, cmd):
        """Saturation, rate limit and the finiteness check (as the 3-D step's 8.-9.)."""
        sat, rl, bad = limit_torque(cmd, self.tau, self.torque_limits, self._dmax, self.n)
        if bad >= 0:
            self.trip(FAULT_TORQUE_NONFINITE, bad, "non-finite torque")
            return self._result
        if not all(f - f == 0.0 for f in self.Fe):
            self.trip(FAULT_TORQUE_NONFINITE, -1, "non-finite wrench estimate")
            return self._result
        self.saturated, self.rate_limited, self._applied = sat, rl, True
        return self._result


_CFG_KEYS = ("period", "estimator", "f_clock", "velocity_cutoff", "accel_cutoff", "decay_tau",
             "max_speed", "offsets", "counts_per_rev", "torque_limits", "torque_rate_limit",
             "blend_time", "force_alignment", "contact_on", "contact_off", "onset_time",
             "release_time", "clock_min_advance", "clock_max_advance")


def apparent_inertia(model, q):
    """The arm's own task-space inertia of the tool frame at q, Lambda = (J I^-1 J^T)^-1
    (6 x 6 nested lists; kg, kg*m, kg*m^2 blocks). With acceleration feedback a target M
    between 0 and 2 Lambda in every direction keeps the lagged acceleration loop stable
    (M = Lambda leaves the inertia as it is); the rotational inertia of a wrist is small
    (UR5: 0.02 - 0.3 kg*m^2), so M's rotational block is best taken from here."""
    from .nullspace import Posture
    n = model.N_JOINTS
    J = [0.0] * (6 * n)
    model.jacobian_pose(q, J)
    p = Posture(model, n, 6, 0.0, 0.0)
    if not p.update(q, J):
        raise ArithmeticError("J I^-1 J^T is singular at this pose")
    out = []
    for k in range(6):
        e = [1.0 if i == k else 0.0 for i in range(6)]
        cholesky_solve(p._G, 6, e, e)
        out.append(e)
    return out


ImpedanceController.SPACE_CLASSES["pose"] = PoseController
