"""What every simulated experiment shares: the arm, the home pose, the control period, the
controller factory with the simulator's estimator defaults, and the reference trajectories.

Estimator cut-offs. By default they are tied to the sampling period, as a fraction of the
Nyquist frequency f_N = 1 / (2 T): velocity ``VELOCITY_CUTOFF_FRACTION`` f_N, acceleration
``ACCEL_CUTOFF_FRACTION`` f_N (71.4 Hz and 35.7 Hz at the paper's 3.5 ms; 500 Hz and 250 Hz
at 0.5 ms). The filter delay then shrinks with the period, as it would on a faster loop; a
fixed cut-off in Hz (``velocity_cutoff=40.0``) is still accepted by make_controller.
"""
from __future__ import annotations

import math

from .progress import quiet
from .simulator import load_arm_module, sim_backend

ARM_NAME = "tachi_dd3"
X_HOME = (0.55, 0.0, 0.30)        # m: tool point in front of the shoulder, at its height
Q_GUESS = (0.0, 0.6, -1.3)        # elbow-up branch
PERIOD = 0.0035                   # s, the paper's 3-DOF control period
VELOCITY_CUTOFF_FRACTION = 0.5    # of Nyquist, 1/(2T)
ACCEL_CUTOFF_FRACTION = 0.25      # of Nyquist


def log(msg):
    """An experiment's progress line (stdout); silent under --quiet (sim.progress.quiet)."""
    if not quiet():
        print(msg, flush=True)


def nyquist_cutoffs(period):
    """(velocity, acceleration) cut-offs in Hz for a control period T, s: the documented
    fractions of the Nyquist frequency 1/(2T)."""
    fn = 0.5 / float(period)
    return VELOCITY_CUTOFF_FRACTION * fn, ACCEL_CUTOFF_FRACTION * fn


def cutoff_kw(cutoffs):
    """make_controller keywords for cutoffs = None (the Nyquist fractions) or (fv, fa) in Hz."""
    if cutoffs is None:
        return {}
    fv, fa = cutoffs
    return {"velocity_cutoff": float(fv), "accel_cutoff": float(fa)}


def true_arm():
    return load_arm_module(ARM_NAME)


def controller_model(mismatch_pct=0.0):
    """The controller's arm model: the true one, or one with parameters off by pct %."""
    if not mismatch_pct:
        return true_arm()
    from .mismatch import perturbed_arm
    return perturbed_arm(mismatch_pct)


def make_controller(model, **kw):
    """runtime.controller.ImpedanceController with the experiments' defaults: period 3.5 ms,
    estimator cut-offs at the Nyquist fractions of that period (nyquist_cutoffs) unless given
    in Hz, passivity warning off (the stability map evaluates the bound explicitly), the
    runtime's torque-rate limit, and the C control step where the arm's library is built
    (engine="auto"; "python" when the simulator's backend is, see sim.simulator.sim_backend)."""
    from runtime.controller import ImpedanceController
    kw.setdefault("engine", "auto" if sim_backend() == "auto" else "python")
    kw.setdefault("period", PERIOD)
    fv, fa = nyquist_cutoffs(kw["period"])
    kw.setdefault("velocity_cutoff", fv)
    kw.setdefault("accel_cutoff", fa)
    kw.setdefault("warn_passivity", False)
    return ImpedanceController(model, **kw)


class Profile1D:
    """Reference trajectory: rest at `start`, smooth (raised-cosine) acceleration to speed
    V along unit vector `u`, cruise, smooth stop at distance `dist` from start.

    evaluate(t, X0, Xd0, Xdd0) as runtime.trajectory objects. s(t): distance along u."""

    def __init__(self, start, u, V, dist, t_start=0.1, t_ramp=0.1, t_ramp_down=None):
        self.start = [float(x) for x in start]
        nu = math.sqrt(sum(c * c for c in u))
        self.u = [c / nu for c in u]
        self.V, self.dist = float(V), float(dist)
        self.t0, self.ta = float(t_start), float(t_ramp)
        self.td = self.ta if t_ramp_down is None else float(t_ramp_down)
        cruise = self.dist - self.V * (self.ta + self.td) / 2.0
        if cruise < 0:
            raise ValueError("profile too short for its ramps")
        self.t1 = self.t0 + self.ta                 # end of acceleration
        self.t2 = self.t1 + cruise / self.V         # start of deceleration
        self.t3 = self.t2 + self.td

    def s(self, t):
        V, ta = self.V, self.ta
        if t <= self.t0:
            return 0.0, 0.0, 0.0
        if t < self.t1:
            x = t - self.t0
            w = math.pi / ta
            return (V / 2.0 * (x - math.sin(w * x) / w), V / 2.0 * (1 - math.cos(w * x)),
                    V / 2.0 * w * math.sin(w * x))
        d1 = V * ta / 2.0
        if t < self.t2:
            return d1 + V * (t - self.t1), V, 0.0
        d2 = d1 + V * (self.t2 - self.t1)
        if t < self.t3:
            x = t - self.t2
            w = math.pi / self.td
            return (d2 + V / 2.0 * (x + math.sin(w * x) / w), V / 2.0 * (1 + math.cos(w * x)),
                    -V / 2.0 * w * math.sin(w * x))
        return self.dist, 0.0, 0.0

    def evaluate(self, t, X0, Xd0, Xdd0):
        p, v, a = self.s(t)
        for i in range(3):
            X0[i] = self.start[i] + p * self.u[i]
            Xd0[i] = v * self.u[i]
            Xdd0[i] = a * self.u[i]


class CylSweep:
    """Cylindrical reference: r0, z0 fixed, phi0 from phi_a to phi_b at constant rate after a
    smooth start (raised-cosine ramp of t_ramp), smooth stop at phi_b."""

    def __init__(self, r0, z0, phi_a, phi_b, rate, t_start=0.3, t_ramp=0.3):
        sgn = 1.0 if phi_b >= phi_a else -1.0
        self.r0, self.z0, self.phi_a = r0, z0, phi_a
        self.p = Profile1D([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], abs(rate), abs(phi_b - phi_a),
                           t_start, t_ramp)
        self.sgn = sgn

    @property
    def t_end(self):
        return self.p.t3

    def evaluate(self, t, X0, Xd0, Xdd0):
        s, v, a = self.p.s(t)
        X0[0], Xd0[0], Xdd0[0] = self.r0, 0.0, 0.0
        X0[1], Xd0[1], Xdd0[1] = self.phi_a + self.sgn * s, self.sgn * v, self.sgn * a
        X0[2], Xd0[2], Xdd0[2] = self.z0, 0.0, 0.0
