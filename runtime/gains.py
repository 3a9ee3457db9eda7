"""The target impedance in use and its blending: set_impedance() moves M, B and K linearly
from their current to their new values over `blend_time` seconds, from the next step on.

`GainBlend` is a mixin of runtime.controller.ImpedanceController and runtime.pose's
PoseController (9 or 36 row-major entries per gain, the same code): the class supplies
`_check_gains(M, B, K) -> (M, B, K)` (its space's rules) and `blend_time`, and may override
`_gains_changed()` (the pose space re-checks eq. 14's inertia shaping there).
"""
from __future__ import annotations

import math

from .config import gain_matrix
from .config_rules import CONFIG_CODES
from .errors import RuntimeConfigError


def as_matrix3(name, value):
    """A 3x3 gain as a flat row-major list: a scalar, 3 diagonal values, 9 values or 3x3."""
    return finite_matrix3(name, value, CONFIG_CODES.get(name, 0))


def finite_matrix3(name, value, code, label=None):
    """gain_matrix(name, value, code), refused (RuntimeConfigError(code)) unless every entry
    is finite; `label` names it in that message (default: name)."""
    out = gain_matrix(name, value, code)
    if not all(math.isfinite(x) for x in out):
        raise RuntimeConfigError(f"{label or name} must be finite, got {value!r}", code)
    return out


class GainBlend:
    """M, B, K in use; the blend from _M_from.. to _M_to.. (the targets) after set_impedance."""

    def _init_gains(self, Mf, Bf, Kf):
        """Start with the checked gains in use, nothing to blend."""
        self.M, self.B, self.K = list(Mf), list(Bf), list(Kf)        # gains in use
        self._M_from, self._B_from, self._K_from = list(Mf), list(Bf), list(Kf)
        self._M_to, self._B_to, self._K_to = list(Mf), list(Bf), list(Kf)
        self._blend_pending = self._blending = False
        self._blend_t0 = 0.0

    def _gains_changed(self):
        """Called by set_impedance once the new targets are in place (a hook)."""

    def set_impedance(self, M=None, B=None, K=None):
        """Change the target impedance; blended over blend_time from the next step.

        Arguments left None keep their target value; B=None with a new M or K recomputes
        critical damping only if B was not given at all, so pass B explicitly to keep a
        specific damping. Raises RuntimeConfigError (code: the M, K or B rule of
        runtime.config_rules.CONFIG_RULES, as the C step's set_impedance returns) for invalid
        gains; nothing changes then."""
        Mn = self._M_to if M is None else M
        Kn = self._K_to if K is None else K
        Bn = B if B is not None else (None if (M is not None or K is not None) else self._B_to)
        Mf, Bf, Kf = self._check_gains(Mn, Bn, Kn)
        self._M_from[:], self._B_from[:], self._K_from[:] = self.M, self.B, self.K
        self._M_to[:], self._B_to[:], self._K_to[:] = Mf, Bf, Kf
        self._gains_changed()
        if self.blend_time == 0.0:
            self.M[:], self.B[:], self.K[:] = Mf, Bf, Kf
            self._blending = self._blend_pending = False
        else:
            self._blend_pending = True

    def _blend(self, t):
        """One step of the blend at time t (s): it starts at the first step after
        set_impedance and ends blend_time later with the targets exactly."""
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
            for k in range(len(M)):
                M[k] = Mf[k] + a * (Mt[k] - Mf[k])
                B[k] = Bf[k] + a * (Bt[k] - Bf[k])
                K[k] = Kf[k] + a * (Kt[k] - Kf[k])
