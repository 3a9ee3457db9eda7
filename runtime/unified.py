"""The paper's "unified but compact" strategy online (section II.B, eqs. 18-28), per task axis.

Its parts, each an object with explicit, preallocated state (nothing is allocated per step;
the generated C step has the same state in its struct and does the same operations):

* ``ContactDetector`` (runtime/contact.py) -- contact per axis from the force estimate;
  the controller owns it (also used by the eq. 29 mode) and updates it before this strategy.
* ``ObjectEstimator`` -- a recursive least-squares estimate of the object's diagonal impedance
  M'_i, B'_i, K'_i (eq. 15 per axis) from the estimated motion of the tool, which in contact
  is the unified motion (Xe, Xde, Xdde) of eq. 18, and the force estimate Fe_i:

      Fe_i = -M'_i Xdd_i - B'_i Xd_i - K'_i (X_i - Xc_i) + c_i,

  Xc_i the (filtered) position where contact was detected and c_i = K'_i (X1_i - Xc_i) the
  offset of the object's rest position X1_i (so X1_i = Xc_i + c_i / K'_i). This is eqs.
  23-26 in least-squares form: eq. 26 divides the target's force by the distance from X1,
  which needs X1; the regression finds X1 with the rest, over the samples of a window of
  ``window`` seconds from the contact's detection (then the estimate is held until the
  release: at rest the sensorless force estimate drifts within the Coulomb-friction band
  while the position does not move, and further samples would only bias K').
  Two RLS stages per step (one joint 4-parameter regression confuses B' Xd with the offset
  c: while the tool presses in at a nearly constant speed, Xd and 1 are collinear, and the
  estimate of K' collapses): stage 1 fits K'_i and c_i to Fe_i (the quasi-static contact),
  stage 2 fits M'_i and B'_i to what stage 1 leaves; P is block diagonal (2x2 + 2x2).
  Regressor alignment: the force estimate carries the acceleration filter's lag (the
  qdd of eq. 1 is filtered, and so is tau with ``force_alignment``), so X and Xd (the raw
  velocity estimate, J v_raw) pass the same filter before they enter the regression; Xdd
  is J qdd + Jdot qd from the filtered qdd. Exponential forgetting ``forgetting`` per step
  (memory ~ T / (1 - forgetting)); while a diagonal entry of P exceeds its prior (no
  excitation along it) the step does not forget, so P cannot wind up at rest.
  Confidence: ``k_rel_sd`` = sqrt(P_KK s^2) / |K'|, the relative standard deviation of
  K', with s^2 an exponentially weighted mean of the squared prediction errors; the retune
  waits for ``b_rel_sd`` = k_rel_sd K' / (2 (K + K')) < ``confidence``, the relative
  standard deviation of the damping it would set (B ~ sqrt(K + K')): a soft object is
  retuned on a rough K' (it changes B little), a stiff one only on a good K'.
* ``retune_axis`` -- eqs. 27*-28* (runtime.tuning: the whole system critically damped)
  bounded by the loop-delay limit ``runtime.tuning.delay_damping_limit``: keep K (so the
  commanded contact force does not change) and M, set B = 2 sqrt(M'' K'') - B'; where that
  B exceeds B_max, B = B_max and the axis is flagged not critical (the most damping the
  delayed velocity estimate can render; ref. 24).

``UnifiedStrategy`` ties them to an ImpedanceController (runtime.controller): the controller
calls ``update()`` once per step after the force estimate; a confident estimate that differs
from the gains applied by more than ``retune_change`` (relative, M or B) retunes the axis through
the controller's gain blending (set_impedance); the release of an axis returns it to the
free-space target. The free-space target must be diagonal (the strategy is per axis).
Standard library only (control path).
"""
from __future__ import annotations

import math

from .config_rules import UNIFIED_DEFAULTS as _UNIFIED_DEFAULTS, UNIFIED_PHASE_MARGIN
from .errors import RuntimeConfigError

NP = 4                       # parameters per axis: M', B', K', c
# prior standard deviations of (M' kg, B' N*s/m, K' N/m, c N): P0 = diag(sd^2)
DEFAULT_PRIOR_SD = _UNIFIED_DEFAULTS["prior_sd"]

UNIFIED_DEFAULTS = _UNIFIED_DEFAULTS     # the data lives in runtime.config_rules (shared with the C step)


class EstimateNonFinite(ArithmeticError):
    """The object estimate became NaN or inf (the controller latches FAULT_ESTIMATE_NONFINITE)."""


# The strategy's phase margin for the delay bound (config_rules.UNIFIED_PHASE_MARGIN) is 60 deg,
# not the 30 deg of tuning.DELAY_BOUND_PHASE_MARGIN (the stability map's offline bound).
# Experiment 7 on the 3e4 N/m object: at the 30 deg bound (B = 104 N*s/m) the held contact
# force limit-cycles with 39 % overshoot, at 45 deg (78) 27 %, at 60 deg (52) 17 %, the fixed
# safe target (80) 19 %; the soft and medium objects meet every criterion at 60 deg.
assert UNIFIED_PHASE_MARGIN == math.pi / 3.0


def unified_config(values, period):
    """Check and normalise the unified-strategy settings (a dict; missing keys default to
    UNIFIED_DEFAULTS). compute_delay None -> one period (a one-sample actuation delay);
    phase_margin None -> config_rules.UNIFIED_PHASE_MARGIN (60 deg). Raises RuntimeConfigError
    naming the key."""
    if values is True:
        values = {}
    if not isinstance(values, dict):
        raise RuntimeConfigError(f"unified must be True or a dict of settings, got {values!r}")
    unknown = set(values) - set(UNIFIED_DEFAULTS)
    if unknown:
        raise RuntimeConfigError(f"unified: unknown setting(s) {sorted(unknown)} "
                                 f"(known: {sorted(UNIFIED_DEFAULTS)})")
    cfg = dict(UNIFIED_DEFAULTS, **values)

    def num(key, lo, lo_open=False, hi=math.inf, hi_open=False):
        v = cfg[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or (v <= lo if lo_open else v < lo) or (v >= hi if hi_open else v > hi):
            raise RuntimeConfigError(f"unified: {key} must be a finite number in "
                                     f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}, "
                                     f"got {v!r}")
        cfg[key] = float(v)

    num("window", 0.0, lo_open=True, hi=math.inf)
    num("forgetting", 0.0, lo_open=True, hi=1.0)
    num("confidence", 0.0, lo_open=True)
    num("retune_change", 0.0)
    num("B_min", 0.0)
    ms = cfg["min_samples"]
    if isinstance(ms, bool) or not isinstance(ms, int) or ms < NP:
        raise RuntimeConfigError(f"unified: min_samples must be an integer >= {NP}, got {ms!r}")
    if cfg["compute_delay"] is None:
        cfg["compute_delay"] = float(period)
    num("compute_delay", 0.0)
    if cfg["phase_margin"] is None:
        cfg["phase_margin"] = UNIFIED_PHASE_MARGIN
    num("phase_margin", 0.0, hi=math.pi / 2, hi_open=True)
    sd = cfg["prior_sd"]
    try:
        sd = [float(x) for x in sd]
    except (TypeError, ValueError):
        sd = []
    if len(sd) != NP or not all(math.isfinite(x) and x > 0 for x in sd):
        raise RuntimeConfigError(f"unified: prior_sd must be {NP} positive numbers "
                                 f"(M' kg, B' N*s/m, K' N/m, c N), got {cfg['prior_sd']!r}")
    cfg["prior_sd"] = tuple(sd)
    return cfg


class ObjectEstimator:
    """Recursive least squares of (M'_i, B'_i, K'_i, c_i) per axis (see module doc).

    Inputs per step (``update``): the filtered regressors X_f (m), Xd_f (m/s), Xdd (m/s^2)
    and the force estimate Fe (N) for one axis. ``theta[i]`` = [M', B', K', c], ``P[i]`` the
    flat row-major 4x4 covariance (block diagonal: (M', B') and (K', c)), ``s2[i]`` the mean squared prediction error (N^2),
    ``samples[i]`` the count since the last ``start(i, Xc)``."""

    def __init__(self, forgetting, prior_sd, n=3):
        self.n = n
        self.lam = float(forgetting)
        self.P0 = [float(s) * float(s) for s in prior_sd]
        self.theta = [[0.0] * NP for _ in range(n)]
        self.P = [[0.0] * (NP * NP) for _ in range(n)]
        self.s2 = [0.0] * n
        self.samples = [0] * n
        self.Xc = [0.0] * n
        self._phi = [0.0] * NP
        for i in range(n):
            self.start(i, 0.0)
            self.samples[i] = 0

    def start(self, i, Xc):
        """Restart axis i at contact position Xc (m): prior mean 0, covariance P0."""
        th, P = self.theta[i], self.P[i]
        for j in range(NP):
            th[j] = 0.0
            for k in range(NP):
                P[NP * j + k] = self.P0[j] if j == k else 0.0
        self.s2[i] = 0.0
        self.samples[i] = 0
        self.Xc[i] = Xc

    def update(self, i, Xf, Xdf, Xdd, Fe):
        """One step on axis i: two RLS stages (see class doc). Returns the a-priori
        prediction error of the full model (N)."""
        phi, th, P = self._phi, self.theta[i], self.P[i]
        phi[0] = -Xdd
        phi[1] = -Xdf
        phi[2] = -(Xf - self.Xc[i])
        phi[3] = 1.0
        e = Fe - (phi[0] * th[0] + phi[1] * th[1] + phi[2] * th[2] + phi[3] * th[3])
        # stage 1: K', c on Fe (quasi-static); stage 2: M', B' on the stage-1 residual
        e1 = Fe - (phi[2] * th[2] + phi[3] * th[3])
        self._rls2(P, th, phi, 2, e1)
        e2 = Fe - (phi[2] * th[2] + phi[3] * th[3]) - (phi[0] * th[0] + phi[1] * th[1])
        self._rls2(P, th, phi, 0, e2)
        if self.samples[i] == 0:
            self.s2[i] = e * e
        else:
            self.s2[i] = self.lam * self.s2[i] + (1.0 - self.lam) * e * e
        self.samples[i] += 1
        return e

    def _rls2(self, P, th, phi, a, e):
        """RLS on the 2x2 block (a, a+1) of P with regressors phi[a], phi[a+1] and a-priori
        error e; forgetting self.lam unless a diagonal entry exceeds its prior."""
        b = a + 1
        lam = self.lam
        if P[NP * a + a] > self.P0[a] or P[NP * b + b] > self.P0[b]:
            lam = 1.0                       # no excitation: do not forget (no wind-up)
        paa, pab, pbb = P[NP * a + a], P[NP * a + b], P[NP * b + b]
        ua = paa * phi[a] + pab * phi[b]
        ub = pab * phi[a] + pbb * phi[b]
        den = lam + phi[a] * ua + phi[b] * ub
        th[a] += ua * e / den
        th[b] += ub * e / den
        inv_lam = 1.0 / lam
        P[NP * a + a] = (paa - ua * ua / den) * inv_lam
        v = (pab - ua * ub / den) * inv_lam
        P[NP * a + b] = v
        P[NP * b + a] = v
        P[NP * b + b] = (pbb - ub * ub / den) * inv_lam

    def k_rel_sd(self, i):
        """Relative standard deviation of K'_i (inf while K'_i <= 0)."""
        k = self.theta[i][2]
        if not k > 0.0:
            return math.inf
        return math.sqrt(self.P[i][NP * 2 + 2] * self.s2[i]) / k

    def contact_position(self, i):
        """X1_i = Xc_i + c_i / K'_i, the object's rest position (m; nan while K'_i <= 0)."""
        k = self.theta[i][2]
        return self.Xc[i] + self.theta[i][3] / k if k > 0.0 else math.nan


def retune_axis(M_free, K_free, m_obj, b_obj, k_obj, B_max, B_min):
    """(M, B, critical) for one axis: eq. 27* bounded by B_max (see module doc).
    The object's M', B' are taken >= 0; K' must be > 0. Above the bound B = B_max and M is
    kept: lowering the target M to make (M + M', B_max, K + K') critical on paper raises the
    acceleration-feedback gain 1 - M / Lambda towards 1, and through the lagged qdd estimate
    the contact rings more, not less (experiment 7 measured it: 37 % overshoot at M = 0.11 kg
    against 19 % for the unchanged safe target on the 3e4 N/m object)."""
    m_obj = m_obj if m_obj > 0.0 else 0.0
    b_obj = b_obj if b_obj > 0.0 else 0.0
    k2 = K_free + k_obj
    b = 2.0 * math.sqrt((M_free + m_obj) * k2) - b_obj
    if b <= B_max:
        return M_free, (b if b > B_min else B_min), True
    return M_free, (B_max if B_max > B_min else B_min), False


class UnifiedStrategy:
    """Contact detection, object estimate and bounded retune for an ImpedanceController.

    Created by the controller (``unified=`` argument); state per axis in preallocated lists.
    After each ``update()``: ``contact`` (per axis), ``estimate`` (the estimator's theta),
    ``k_rel_sd`` (per axis), ``retuned`` (per axis: the gains in use come from a retune),
    ``B_max`` (per axis, the delay bound at the last retune) and ``retunes`` (count)."""

    def __init__(self, ctrl, cfg, accel_coeffs):
        from . import estimation, linalg as la
        from .sampled_design import loop_delay
        self.cfg = cfg
        self.ctrl = ctrl
        T = ctrl.period
        for name, A in (("M", ctrl.M), ("B", ctrl.B), ("K", ctrl.K)):
            if not la.is_diagonal(A, 3):
                raise RuntimeConfigError(f"unified strategy: the free-space target {name} must be "
                                         f"diagonal (the strategy works per task axis), got {A}")
        self.M_free = [ctrl.M[0], ctrl.M[4], ctrl.M[8]]
        self.B_free = [ctrl.B[0], ctrl.B[4], ctrl.B[8]]
        self.K_free = [ctrl.K[0], ctrl.K[4], ctrl.K[8]]
        self.detector = ctrl.detector          # the controller's (updated by the controller)
        self.estimator = ObjectEstimator(cfg["forgetting"], cfg["prior_sd"])
        self._fx = [estimation.Biquad(accel_coeffs) for _ in range(3)]
        self._fv = [estimation.Biquad(accel_coeffs) for _ in range(3)]
        self.Xf = [0.0] * 3
        self.Xdf = [0.0] * 3
        self.k_rel_sd = [math.inf] * 3
        self.b_rel_sd = [math.inf] * 3
        self.object_used = [[0.0, 0.0, 0.0] for _ in range(3)]   # (M', B', K') of the last retune
        self.retuned = [False] * 3
        self.critical = [False] * 3
        self.k_applied = [0.0] * 3
        self.B_max = [math.inf] * 3
        self.M_use = list(self.M_free)
        self.B_use = list(self.B_free)
        self._M9 = [0.0] * 9
        self._B9 = [0.0] * 9
        self._K9 = [0.0] * 9
        # the delay bound: budget / loop delay (tuning.delay_damping_limit = budget m / tau)
        self.loop_delay = loop_delay(T, ctrl.estimator.velocity_cutoff, cfg["compute_delay"])
        self.budget = math.pi / 2.0 - cfg["phase_margin"]
        self.retunes = 0
        self.window_steps = int(math.ceil(cfg["window"] / T - 1e-9))
        self._primed = False

    @property
    def contact(self):
        return self.detector.contact

    @property
    def estimate(self):
        return self.estimator.theta

    def reset(self):
        for i in range(3):
            self._fx[i].reset()
            self._fv[i].reset()
            self.estimator.start(i, 0.0)
            self.k_rel_sd[i] = self.b_rel_sd[i] = math.inf
            self.retuned[i] = self.critical[i] = False
            self.k_applied[i] = 0.0
            self.M_use[i] = self.M_free[i]
            self.B_use[i] = self.B_free[i]
        self._primed = False

    def update(self, X, Xd_raw, Xdd, Fe, arm_mass):
        """One step. X, Xd_raw, Xdd: task-space position, raw velocity, acceleration of the
        tool; Fe the force estimate; arm_mass(i) -> the arm's apparent inertia along axis i
        (called only when an axis is retuned). Returns True when the gains must change
        (then the new targets are in gains())."""
        est, det = self.estimator, self.detector
        if not self._primed:
            for i in range(3):   # start the filters at the current pose (no step transient)
                self._fx[i].prime(X[i])
            self._primed = True
        for i in range(3):
            self.Xf[i] = self._fx[i](X[i])
            self.Xdf[i] = self._fv[i](Xd_raw[i])
        change = False
        cfg = self.cfg
        for i in range(3):
            bit = 1 << i
            if det.started & bit:
                est.start(i, self.Xf[i])
            if det.released & bit:
                if self.retuned[i]:
                    self.M_use[i], self.B_use[i] = self.M_free[i], self.B_free[i]
                    change = True
                self.retuned[i] = self.critical[i] = False
                self.k_applied[i] = 0.0
                self.k_rel_sd[i] = self.b_rel_sd[i] = math.inf
            if not det.contact[i] or est.samples[i] >= self.window_steps:
                continue                  # no contact, or the window since contact is closed
            est.update(i, self.Xf[i], self.Xdf[i], Xdd[i], Fe[i])
            sd = est.k_rel_sd(i)
            self.k_rel_sd[i] = sd
            th = est.theta[i]
            k = th[2]
            # confidence of the gains a retune would set: B ~ sqrt(K + K'), so
            # sd(B) / B = sd(K') / (2 (K + K'))
            bsd = 0.5 * sd * k / (self.K_free[i] + k) if k > 0.0 else math.inf
            self.b_rel_sd[i] = bsd
            if est.samples[i] < cfg["min_samples"] or not bsd < cfg["confidence"]:
                continue
            # M' and B' enter at their lower 2-sigma bounds (>= 0): the regression sees
            # little of them (quasi-static contact) and an overestimated B' would take
            # damping away; the delay bound uses the same M'
            P = est.P[i]
            m_obj = th[0] - 2.0 * math.sqrt(P[0] * est.s2[i])
            b_obj = th[1] - 2.0 * math.sqrt(P[NP + 1] * est.s2[i])
            m_obj = m_obj if m_obj > 0.0 else 0.0
            b_obj = b_obj if b_obj > 0.0 else 0.0
            Bmax = self.budget * (arm_mass(i) + m_obj) / self.loop_delay
            M, B, crit = retune_axis(self.M_free[i], self.K_free[i], m_obj, b_obj, k, Bmax,
                                     cfg["B_min"])
            if self.retuned[i]:
                tol = cfg["retune_change"]
                if abs(B - self.B_use[i]) <= tol * self.B_use[i] and \
                        abs(M - self.M_use[i]) <= tol * self.M_use[i]:
                    continue
            self.B_max[i] = Bmax
            self.object_used[i][0], self.object_used[i][1], self.object_used[i][2] = m_obj, b_obj, k
            self.M_use[i], self.B_use[i], self.critical[i] = M, B, crit
            self.retuned[i] = True
            self.k_applied[i] = k
            self.retunes += 1
            change = True
        for i in range(3):
            if not (est.theta[i][0] - est.theta[i][0] == 0.0 and est.s2[i] - est.s2[i] == 0.0
                    and est.theta[i][2] - est.theta[i][2] == 0.0):
                raise EstimateNonFinite(f"object estimate of axis {i} is not finite")
        return change

    def gains(self):
        """(M, B, K) flat 3x3 of the gains the strategy asks for (preallocated lists)."""
        M9, B9, K9 = self._M9, self._B9, self._K9
        for i in range(3):
            M9[4 * i] = self.M_use[i]
            B9[4 * i] = self.B_use[i]
            K9[4 * i] = self.K_free[i]
        return M9, B9, K9
