"""Null-space posture impedance and the task-space split of the acceleration feedback.

For an arm with more joints n than task axes m (m = 3 in cartesian/cylindrical, 6 in
pose), eq. 8 with the paper's acceleration feedback cancels the arm's inertia in the
null space of J as well: the self-motion keeps no inertia, stiffness or damping, and
the lagged acceleration estimate makes it diverge. This module gives it a physical
behaviour instead, with Khatib's dynamically consistent formulation (Khatib 1987; Ott,
"Cartesian Impedance Control of Redundant and Flexible-Joint Robots", 2008, ch. 3):

  I(q) the joint inertia, Lambda = (J I^-1 J^T)^-1 the task-space inertia,
  Jbar = I^-1 J^T Lambda  the dynamically consistent generalised inverse (J Jbar = 1),
  N^T = 1 - J^T Jbar^T = 1 - J^T Lambda J I^-1   the torque projector.

* Acceleration feedback in the task space only: eq. 8 gets qdd_t = Jbar J qdd instead of
  qdd (J qdd_t = J qdd, so the task's inertia shaping is unchanged), and the self-motion
  keeps the arm's own inertia, I N qdd (no lagged estimate feeds it back).
* Posture impedance: tau_ns = N^T tau_0, tau_0 = -K_n (q - q_null) - B_n qd (N*m), with
  K_n (N*m/rad) and B_n (N*m*s/rad) per joint. Since Jbar^T N^T = 0, it produces no task
  force: premultiplying the closed loop by Jbar^T leaves eq. 10 of the task untouched.

Both use one Cholesky factorisation of I(q) (generated `inertia`) and one of
J I^-1 J^T per step, in preallocated buffers. Near a singularity J I^-1 J^T loses rank,
but both products stay bounded (Jbar J and N^T are I-orthogonal projectors, of norm at
most sqrt(cond I)), so it is not regularised (a regularisation would bias the projector
by its size times cond(J I^-1 J^T)); where the factorisation fails the step uses
qdd_t = 0 and tau_ns = 0 (no exception: `ok` is False for that step).
"""
from __future__ import annotations

import math

from .config_rules import CONFIG_CODES
from .errors import RuntimeConfigError
from .linalg import cholesky_in_place, cholesky_solve


def per_joint(name, value, n, *, positive):
    """A per-joint gain: a scalar or n values, finite and > 0 (positive) or >= 0."""
    try:
        vals = [float(value)] * n if isinstance(value, (int, float)) and \
            not isinstance(value, bool) else [float(x) for x in value]
    except (TypeError, ValueError):
        raise RuntimeConfigError(f"nullspace {name} must be a scalar or {n} values, got "
                                 f"{value!r}", CONFIG_CODES["nullspace"]) from None
    if len(vals) != n or not all(math.isfinite(x) and (x > 0 if positive else x >= 0)
                                 for x in vals):
        raise RuntimeConfigError(f"nullspace {name} must be {n} finite values "
                                 f"{'> 0' if positive else '>= 0'}, got {value!r}",
                                 CONFIG_CODES["nullspace"])
    return vals


class Posture:
    """The null-space posture task and the task-space acceleration split of one
    controller (n joints, m task axes). `update(q, J)` factorises once per step; then
    `task_qdd(qdd, out)` and `add_torque(q, qd, tau)` use the factors."""

    def __init__(self, model, n, m, stiffness=10.0, damping=2.0, q_null=None):
        self.model, self.n, self.m = model, n, m
        self.K = per_joint("stiffness", stiffness, n, positive=False)
        self.B = per_joint("damping", damping, n, positive=False)
        self.q_null = None
        if q_null is not None:
            self.set_q_null(q_null)
        self._I = [0.0] * (n * n)
        self._Y = [0.0] * (n * m)          # I^-1 J^T, column k at [k*n : (k+1)*n]
        self._G = [0.0] * (m * m)          # J I^-1 J^T, then its factor
        self._a = [0.0] * m
        self._v = [0.0] * n
        self._tau0 = [0.0] * n
        self._J = None
        self.ok = False

    def set_q_null(self, q_null):
        """The posture (rad, n values, finite)."""
        try:
            v = [float(x) for x in q_null]
        except (TypeError, ValueError):
            raise RuntimeConfigError(f"q_null must be {self.n} finite angles in rad, got "
                                     f"{q_null!r}", CONFIG_CODES["q_null"]) from None
        if len(v) != self.n or not all(math.isfinite(x) for x in v):
            raise RuntimeConfigError(f"q_null must be {self.n} finite angles in rad (one per "
                                     f"joint), got {q_null!r}", CONFIG_CODES["q_null"])
        self.q_null = v

    def update(self, q, J):
        """Factorise I(q) and J I^-1 J^T for this step (J: flat row-major m x n)."""
        n, m = self.n, self.m
        I, Y, G, v = self._I, self._Y, self._G, self._v
        self._J = J
        self.model.inertia(q, I)
        self.ok = False
        if not cholesky_in_place(I, n):
            return False
        for k in range(m):
            for c in range(n):
                v[c] = J[n * k + c]
            cholesky_solve(I, n, v, v)
            for c in range(n):
                Y[n * k + c] = v[c]
        tr = 0.0
        for r in range(m):
            for k in range(r + 1):
                x = 0.0
                for c in range(n):
                    x += J[n * r + c] * Y[n * k + c]
                G[m * r + k] = G[m * k + r] = x
            tr += G[m * r + r]
        if not tr > 0.0 or tr - tr != 0.0:
            return False
        self.ok = cholesky_in_place(G, m)
        return self.ok

    def _project(self, A, B, v, out):
        """out = B^T (J I^-1 J^T)^-1 A v for the m x n A and B (flat row-major), the product
        task_qdd and add_torque share (runtime/c/step_posture.c posture_project)."""
        n, m, a = self.n, self.m, self._a
        for r in range(m):
            x = 0.0
            for c in range(n):
                x += A[n * r + c] * v[c]
            a[r] = x
        cholesky_solve(self._G, m, a, a)
        for c in range(n):
            x = 0.0
            for k in range(m):
                x += B[n * k + c] * a[k]
            out[c] = x
        return out

    def task_qdd(self, qdd, out):
        """out = Jbar J qdd = I^-1 J^T Lambda J qdd (0 if the factorisation failed)."""
        if not self.ok:
            for i in range(self.n):
                out[i] = 0.0
            return out
        return self._project(self._J, self._Y, qdd, out)

    def add_torque(self, q, qd, tau, project=True):
        """tau += N^T tau_0 with tau_0 = -K_n (q - q_null) - B_n qd (nothing if the
        factorisation failed). N^T tau_0 = tau_0 - J^T Lambda (I^-1 J^T)^T tau_0."""
        if not self.ok or self.q_null is None:
            return tau
        n, t0 = self.n, self._tau0
        qn, K, B = self.q_null, self.K, self.B
        for i in range(n):
            t0[i] = -K[i] * (q[i] - qn[i]) - B[i] * qd[i]
        if project:
            p = self._project(self._Y, self._J, t0, self._v)
            for i in range(n):
                tau[i] += t0[i] - p[i]
        else:
            for i in range(n):
                tau[i] += t0[i]
        return tau
