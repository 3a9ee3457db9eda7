"""Coulomb-friction compensation of the control step (the `friction=` setting).

The generated eq. 8 and force estimate carry the arm file's Coulomb model Cr sgn(qd) (or
Cr tanh(qd / v_t)) evaluated at the *estimated* rate. On a direct-drive arm (the paper's,
Cr ~ 0) that is harmless. On the arms people own (0.2 - 2 N*m per joint) it is not: at
rest the estimated rate of a quantised encoder is noise about 0, so Cr sgn(qd_est) is a
+-Cr torque of random sign. On real dry friction (stiction: a joint sticks while the
torque on it stays below the static limit) each flip either kicks a stuck joint loose
(+Cr on top of the holding torque exceeds the limit) or releases a joint the friction
was holding; the joint then stops wherever the random kicks leave it, anywhere in the
friction band |K e| < J^-T Cr around the target -- the hold does a random walk inside
that band (docs/runtime.md "Friction on real arms": the measured creep).

This module replaces the model's term by a law chosen by `friction=`:

* "model" (default): the arm file's Cr sgn(qd_est) as generated (unchanged behaviour);
* "sign": the same torque Cr sgn(qd_est), with the force estimate made consistent with it
  (below): the compensation applied during a period is what the estimate takes out, so a
  sign flip between the period's torque and the estimate's rate no longer reads as a
  2 Cr force spike at rest;
* "none": no Coulomb compensation (the joint friction is left to the plant);
* "deadband": Cr sgn(qd_est) only where |qd_est| > `velocity` (rad/s), else 0;
* "tanh": Cr tanh(qd_est / `velocity`);
* "hybrid" (the recommended law for arms with dry friction): Cr sgn(qd_est) where
  |qd_est| > `velocity` (the joint is truly moving: compensate the kinetic friction), and
  within the band the commanded direction Cr clip(u_i / (`ratio` Cr_i), -1, 1), where
  u = tau_cmd - c(q, qd) - g(q) - Dv qd is the impedance's own joint torque (eq. 8
  without the model's friction): near rest the compensation helps the torque the
  impedance asks for break the stiction, in proportion, and is 0 where it asks for none,
  so it never kicks a joint at random.

`velocity` defaults to 4 counts per period (the rate below which the estimate of a
quantised encoder is mostly noise); `ratio` (0 < ratio <= 1, default 0.1) sets how much
of the band is left: a stuck joint stays stuck while |u_i| < Cr_i ratio / (1 + ratio).

The force estimate assumes the friction cancels the compensation exactly (the torque
that entered the estimate has the compensation taken out, and the model's Cr sgn(qd) is
undone): at rest the unknown stiction torque (within +-Fs) remains the estimate's
friction band, J^-T Fs, which no sensorless estimate can remove.
"""
from __future__ import annotations

import math

from .config import check_friction
from .config_rules import FRICTION_DEFAULTS, FRICTION_LAW_CODES, FRICTION_RULES
from .errors import RuntimeConfigError

FRICTION_LAWS = tuple(FRICTION_LAW_CODES)      # model, sign, none, deadband, tanh, hybrid
DEFAULT_RATIO = FRICTION_DEFAULTS["friction_ratio"]


class FrictionCompensation:
    """The law `law` for a generated model `mod` (its COULOMB_FRICTION, VISCOUS_FRICTION and
    nonlinear(q, qd)); `velocity` rad/s (per joint or scalar; None: 4 counts per period),
    `ratio` for "hybrid"."""

    def __init__(self, mod, law="model", velocity=None, ratio=DEFAULT_RATIO, period=None,
                 counts_per_rev=None):
        n = mod.N_JOINTS
        # the rules of runtime.config_rules.FRICTION_RULES (the C step's codes)
        law, velocity, ratio = check_friction(law, velocity, ratio, n)
        self.law, self.n, self.ratio = law, n, ratio
        self.velocity = [0.0] * n      # the C step's friction_velocity (0: its default)
        self.comp = [0.0] * n          # the compensation in this step's torque (N*m)
        self.active = False
        if law == "model":             # the generated term as it is: nothing to set up
            return
        self.Cr = [float(c) for c in mod.COULOMB_FRICTION]
        self.Dv = [float(c) for c in mod.VISCOUS_FRICTION]
        # the default rate band: 4 counts per period (as the C step's friction_velocity 0)
        cpr = counts_per_rev or [None] * n
        v = [4.0 * 2.0 * math.pi / (c or 131072) / (period or 0.002)
             if velocity is None or velocity[i] is None else velocity[i]
             for i, c in enumerate(cpr)]
        self.velocity = v
        self._nl, self._fric = mod.nonlinear, mod.friction
        self._buf, self._mbuf = [0.0] * n, [0.0] * n
        self.active = any(c > 0.0 for c in self.Cr)

    def _model(self, qd):
        """The generated model's Coulomb terms at the rates qd (friction(qd) - Dv qd: the
        arm file's sign or tanh model, whichever was generated)."""
        fr = self._fric(qd, self._mbuf)
        m = self._mbuf
        for i in range(self.n):
            m[i] = fr[i] - self.Dv[i] * qd[i]
        return m

    def apply(self, q, qd, cmd):
        """Replace the model's Coulomb term in the eq. 8 torque `cmd` (in place) by the law."""
        law, Cr, comp = self.law, self.Cr, self.comp
        m = self._model(qd)
        u = self._nl(q, qd, self._buf) if law == "hybrid" else None
        for i in range(self.n):
            c = Cr[i]
            if c == 0.0:
                comp[i] = 0.0
                continue
            v = qd[i]
            vb = self.velocity[i]
            if law == "sign":
                f = c * ((v > 0.0) - (v < 0.0))
            elif law == "none":
                f = 0.0
            elif law == "tanh":
                f = c * math.tanh(v / vb)
            elif law == "deadband" or (law == "hybrid" and abs(v) > vb):
                f = c * ((v > vb) - (v < -vb))
            else:                   # hybrid, within the band: the commanded direction
                ui = cmd[i] - u[i] - self.Dv[i] * v     # eq. 8 without c, g and friction
                f = ui / self.ratio
                f = c if f > c else (-c if f < -c else f)
            cmd[i] += f - m[i]
            comp[i] = f

    def estimate_torque(self, tau, qd, filters, prime, out):
        """The torque for the force estimate, into `out`: the applied torque `tau` minus the
        compensation it contained (through the alignment `filters`, or raw when None;
        `prime`: start the filters at this input), plus the model's Coulomb term at qd that
        the generated estimate subtracts again. Returns out."""
        comp = self.comp
        if filters is None:
            for i in range(self.n):
                out[i] = tau[i] - comp[i]
        else:
            for i in range(self.n):
                x = tau[i] - comp[i]
                if prime:
                    filters[i].prime(x)
                out[i] = filters[i](x)
        m = self._model(qd)
        for i in range(self.n):
            out[i] += m[i]
        return out

    def reset(self):
        for i in range(self.n):
            self.comp[i] = 0.0


def friction_setting(value):
    """(law, velocity, ratio) from the `friction=` argument: a law name or a dict."""
    if value is None:
        return "model", None, DEFAULT_RATIO
    if isinstance(value, str):
        return value, None, DEFAULT_RATIO
    if isinstance(value, dict):
        extra = set(value) - {"law", "velocity", "ratio"}
        if extra:
            raise RuntimeConfigError(f"friction: unknown key(s) {', '.join(sorted(extra))} "
                                     f"(allowed: law, velocity, ratio)", FRICTION_RULES[0][0])
        return value.get("law", "hybrid"), value.get("velocity"), value.get("ratio", DEFAULT_RATIO)
    raise RuntimeConfigError(f"friction must be one of {', '.join(FRICTION_LAWS)} or a dict, "
                             f"got {value!r}", FRICTION_RULES[0][0])
