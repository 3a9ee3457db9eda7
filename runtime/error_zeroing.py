"""Eq. 29, the paper's error zeroing against a known object, and the tool's task-space motion
it (and the unified strategy) reads.

`ErrorZeroing` is a mixin of runtime.controller.ImpedanceController: with
mode="error_zeroing" and a known object M', B', K' at X1(t), on the axes where the contact
detector reports contact and the measured reaction agrees with the object's model,
J^T [M' (Xdd - Xdd1) + B' (Xd - Xd1) + K' (X - X1)] is added to eq. 8's torque: it cancels
the object's reaction of eq. 15, so e = X - X0 obeys eq. 10 and converges to 0 in contact.
"""
from __future__ import annotations

from .config_rules import CONFIG_CODES
from .errors import RuntimeConfigError
from .gains import finite_matrix3
from .trajectory import Constant


class ObjectReferenceFault(ArithmeticError):
    """The object trajectory X1(t) of eq. 29 raised (args[0]: the exception) or returned a
    non-finite value (args[0]: the message); the step latches FAULT_REFERENCE_NONFINITE."""


class ErrorZeroing:
    """set_object() and the eq. 29 term; the task-space motion X, Xd, Xd_raw, Xdd."""

    def set_object(self, impedance, trajectory):
        """The known object of eq. 29: impedance = (M', B', K') (each a scalar, 3 diagonal
        values, 9 row-major or 3x3; M', K' positive semidefinite... any finite values are
        accepted, the object is the user's model), trajectory: evaluate(t, X1, Xd1, Xdd1)
        or a constant position X1 (m, in the controller's task space)."""
        code = CONFIG_CODES["mode"]
        if impedance is None or trajectory is None:
            raise RuntimeConfigError("mode='error_zeroing' (eq. 29) needs object_impedance="
                                     "(M', B', K') and object_trajectory= (or a position X1)", code)
        try:
            Mo, Bo, Ko = impedance
        except (TypeError, ValueError):
            raise RuntimeConfigError(f"object_impedance must be (M', B', K'), got {impedance!r}",
                                     code) from None
        mats = [finite_matrix3(name, v, code, f"object {name}")
                for name, v in (("M'", Mo), ("B'", Bo), ("K'", Ko))]
        if not hasattr(trajectory, "evaluate"):
            trajectory = Constant(trajectory)
        self.object_M, self.object_B, self.object_K = mats
        self.object_trajectory = trajectory

    def _task_motion(self, q, qd, qdd):
        """X = fk(q), Xd = J qd, Xd_raw = J v_raw, Xdd = J qdd + Jdot qd (in place)."""
        n = self.n
        J = self._J
        self._fk(q, self.X)
        self._jac(q, J)
        self._jdot_qd(q, qd, self._jdqd)
        v = self.estimator.v_raw
        for r in range(3):
            a = b = c = 0.0
            for k in range(n):
                j = J[n * r + k]
                a += j * qd[k]
                b += j * v[k]
                c += j * qdd[k]
            self.Xd[r] = a
            self.Xd_raw[r] = b
            self.Xdd[r] = c + self._jdqd[r]

    def _error_zeroing(self, t, cmd):
        """Eq. 29: add F_o = J^T [M' (Xdd - Xdd1) + B' (Xd - Xd1) + K' (X - X1)] on the axes
        in contact where the measured reaction agrees with the object's model (eq. 15:
        Fe = -F_o): |Fe_i + F_o,i| <= 0.5 |F_o,i| + contact_on. Elsewhere the tool is not in
        that object, and the term would be a negative spring pulling the arm away from a
        surface it does not touch (a false contact at start-up runs away otherwise)."""
        X1, Xd1, Xdd1 = self.X1, self.Xd1, self.Xdd1
        try:
            self.object_trajectory.evaluate(t, X1, Xd1, Xdd1)
        except Exception as e:
            raise ObjectReferenceFault(e) from None
        for i in range(3):
            if X1[i] - X1[i] != 0.0 or Xd1[i] - Xd1[i] != 0.0 or Xdd1[i] - Xdd1[i] != 0.0:
                raise ObjectReferenceFault("the object trajectory X1(t) returned a non-finite value")
        Mo, Bo, Ko, Fo, X, Xd, Xdd = (self.object_M, self.object_B, self.object_K, self._Fo,
                                      self.X, self.Xd, self.Xdd)
        contact = self.detector.contact
        on = self.detector.on
        Fe = self._Fe
        for r in range(3):
            f = 0.0
            if contact[r]:
                for k in range(3):
                    f += (Mo[3 * r + k] * (Xdd[k] - Xdd1[k]) + Bo[3 * r + k] * (Xd[k] - Xd1[k])
                          + Ko[3 * r + k] * (X[k] - X1[k]))
                d = Fe[r] + f
                af = f if f >= 0.0 else -f
                if not (d if d >= 0.0 else -d) <= 0.5 * af + on:
                    f = 0.0       # the measured reaction is not this object's: not in it
            Fo[r] = f
        n = self.n
        J = self._J
        for k in range(n):
            cmd[k] += J[k] * Fo[0] + J[n + k] * Fo[1] + J[2 * n + k] * Fo[2]
