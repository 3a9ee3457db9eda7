"""Inverse kinematics of the end-effector point from the generated model (standard library).

    >>> from runtime.ik import solve_ik
    >>> q0 = solve_ik(arm, [0.6, 0.1, 0.33], q_guess=[0.0, 0.6, -1.2])     # cartesian, m
    >>> q0 = solve_ik(arm, [0.6, 0.16, 0.33], space="cylindrical")         # r m, phi rad, z m

Damped least-squares Newton on the generated `fk_<space>` and `jacobian_<space>`
(3 x n, row-major): dq = J^T (J J^T + mu^2 I)^-1 e, with mu raised when a step does not
reduce the error (Levenberg-Marquardt) and lowered when it does. For n > 3 joints this is the
minimum-norm step, so q stays near q_guess; for n < 3 the target must be reachable in the
directions the arm can move. Angles are not wrapped. Used to start a run at a trajectory's
first point; not part of the control step.
"""
from __future__ import annotations

import math

from .errors import RuntimeConfigError
from .linalg import solve

__all__ = ["solve_ik"]


def _err(fk, q, X):
    return [a - b for a, b in zip(X, fk(q))]


def _norm(e):
    return math.sqrt(sum(x * x for x in e))


def solve_ik(model, X, q_guess=None, space="cartesian", tol=1e-12, max_iter=100):
    """Joint angles (rad, list of n) that put the end-effector at X in `space`.

    model: a generated arm module (runtime.model.load_generated). q_guess: start (default
    all zeros; pick the elbow/branch you want). tol: on |X - fk(q)| (task units). Raises
    RuntimeConfigError when it does not converge (X out of reach, or a singular branch)."""
    n = model.N_JOINTS
    fk = getattr(model, "fk_" + space, None)
    jac = getattr(model, "jacobian_" + space, None)
    if fk is None or jac is None:
        raise RuntimeConfigError(f"solve_ik: the model has no {space!r} task space "
                                 f"(has {', '.join(model.TASK_SPACES)})")
    if len(X) != 3 or not all(math.isfinite(float(x)) for x in X):
        raise RuntimeConfigError(f"solve_ik: X must be 3 finite numbers, got {list(X)!r}")
    q = [0.0] * n if q_guess is None else [float(v) for v in q_guess]
    if len(q) != n:
        raise RuntimeConfigError(f"solve_ik: q_guess needs {n} values, got {len(q)}")
    X = [float(x) for x in X]
    e = _err(fk, q, X)
    mu = 1e-6
    for _ in range(max_iter):
        if _norm(e) <= tol:
            return q
        J = jac(q)
        JJt = [sum(J[r * n + k] * J[c * n + k] for k in range(n)) + (mu * mu if r == c else 0.0)
               for r in range(3) for c in range(3)]
        try:
            y = solve(JJt, e, 3, "J J^T + mu^2 I")
        except RuntimeConfigError:
            mu = max(10.0 * mu, 1e-3)
            continue
        dq = [sum(J[r * n + k] * y[r] for r in range(3)) for k in range(n)]
        trial = [a + b for a, b in zip(q, dq)]
        e_trial = _err(fk, trial, X)
        if _norm(e_trial) < _norm(e):
            q, e, mu = trial, e_trial, max(mu / 10.0, 1e-12)
        else:
            mu *= 10.0
            if mu > 1e3:
                break
    if _norm(e) <= tol:
        return q
    raise RuntimeConfigError(f"solve_ik: no joint angles reach X = {X} in {space} from "
                             f"q_guess (residual {_norm(e):.3g}); the point may be out of "
                             "reach, or try another q_guess")
