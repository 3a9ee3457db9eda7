"""Code-generation check: the model re-composed in SymPy, for the test suite.

This is NOT an independent model. It takes I(q), V(q) and the kinematics from
the model under test (`derive.dynamics`), so it proves that the CasADi lowering,
the CSE and the printers reproduce that model, not that the model is right.
What checks the model against physics is elsewhere: tests/pin_oracle.py
(Pinocchio), tests/test_textbook_oracles.py (planar 2R and n-link pendulum
from textbook formulas) and the energy/finite-difference tests.

Everything the generated code computes is recomposed here by a different route:

* I(q) and V(q) are taken from the exact polynomial model (`Model.I`,
  `Model.potential`) and turned into SymPy expressions of sin/cos(q_i);
* the Coriolis/centrifugal vector is re-derived from I(q) by SymPy
  differentiation (Lagrange: c = Idot qd - dT/dq), and gravity as g = dV/dq;
* L(q) is the cartesian end-effector point (`Model.kin.ee`) or, for
  cylindrical coordinates, that point composed with SymPy sqrt/atan2 in the
  frame of `taskspace.cylinder_frame`; J = L.jacobian(q), Jdot = sum_k dJ/dq_k
  qd_k and Jdot*qd are obtained by SymPy differentiation (the generator uses
  exact polynomial derivatives and a CasADi chain rule instead);
* the paper's eq. 8 is evaluated in its ORIGINAL, unfactored form
      Ta = (I - J^T M J) qdd + (Dv - J^T M Jdot - J^T B J) qd + J^T M Xdd0
           + J^T B Xd0 + J^T K (X0 - L) + C
  (angular components of X0 - L wrapped to [-pi, pi]), the eq. 1 force estimate
  Fe = J^-T (I qdd + Dv qd + C - Ta) by numpy.linalg.solve (plus the documented
  damped least-squares variant), and the forward dynamics by numpy.linalg.solve
  (the generator uses an unrolled LDL^T).

The SymPy blocks are lambdified to vectorised numpy functions once per model
(lazily, block by block, with CSE); every evaluator takes batches: each input
is an array of shape (N, size) and each output comes back as (N, size).

Entry points: `Reference(model)`, `reference_for_arm(path, symbolic)` (cached),
and `Reference.call(function_name, inputs)` which evaluates the reference of a
generated function by name, with the generated function's input names.
"""
from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import sympy as sp

from derive.dynamics import Model, derive_model
from derive.taskspace import ANGULAR_COMPONENTS, cylinder_frame

TWO_PI = 2.0 * math.pi


def wrap_angle(x):
    """IEEE remainder(x, 2 pi): x - 2 pi * round_half_even(x / 2 pi), in [-pi, pi]."""
    return x - TWO_PI * np.round(x / TWO_PI)


class Reference:
    """SymPy reference of one Model, with vectorised numpy evaluators."""

    def __init__(self, model: Model):
        self.model = model
        n = self.n = model.n
        R = model.ring
        self.q = sp.symbols(f"q0:{n}", real=True)
        self.qd = sp.symbols(f"qd0:{n}", real=True)
        self.qdd = sp.symbols(f"qdd0:{n}", real=True)
        self.p = sp.symbols(f"p0:{len(model.params)}", real=True) if model.params else ()
        self.symbolic = bool(model.params)
        syms = R.sympy_symbols(self.q, self.qd, self.qdd, self.p)
        self._syms = syms
        conv = functools.partial(R.to_sympy, symbols=syms)
        self._conv = conv

        def ringval(x):
            return conv(x if hasattr(x, "terms") else R.R(x))

        q, qd = sp.Matrix(self.q), sp.Matrix(self.qd)
        self.I = sp.Matrix(n, n, lambda a, b: conv(model.I[a][b]))
        self.V = conv(model.potential)
        self.T = (qd.T * self.I * qd)[0, 0] / 2
        # Lagrange by SymPy differentiation: c = Idot qd - dT/dq, g = dV/dq
        self.Idot = sp.zeros(n, n)
        for k in range(n):
            self.Idot += self.I.diff(self.q[k]) * self.qd[k]
        dTdq = sp.Matrix([sp.diff(self.T, self.q[k]) for k in range(n)])
        self.c = self.Idot * qd - dTdq
        self.g = sp.Matrix([sp.diff(self.V, self.q[k]) for k in range(n)])
        self.Dv = [ringval(x) for x in model.Dv]
        self.Cr = [ringval(x) for x in model.Cr]
        self.viscous_expr = sp.Matrix([self.Dv[i] * self.qd[i] for i in range(n)])
        if model.coulomb_model == "tanh":
            vt = model.tanh_velocity
            self.coulomb_expr = sp.Matrix([self.Cr[i] * sp.tanh(self.qd[i] / vt) for i in range(n)])
        elif model.coulomb_model == "sign":
            self.coulomb_expr = sp.Matrix([self.Cr[i] * sp.sign(self.qd[i]) for i in range(n)])
        else:  # pragma: no cover - the arm file validation rejects others
            raise ValueError(model.coulomb_model)
        # the Christoffel matrix of the model (for the skew-symmetry check)
        self.Cm = sp.Matrix([[conv(x) for x in row] for row in model.coriolis_matrix()])
        # task spaces
        self.spaces = {}
        pe = sp.Matrix([conv(x) for x in model.kin.ee])
        for name in model.arm.task_spaces:
            if name == "cartesian":
                L = pe
            elif name == "cylindrical":
                e1, e2, a, o = cylinder_frame(model.arm)
                d = [pe[i] - o[i] for i in range(3)]
                u = sum(e1[i] * d[i] for i in range(3))
                v = sum(e2[i] * d[i] for i in range(3))
                w = sum(a[i] * d[i] for i in range(3))
                L = sp.Matrix([sp.sqrt(u ** 2 + v ** 2), sp.atan2(v, u), w])
            elif name == "pose":    # 6-D: checked against Pinocchio (tests/test_pose*.py)
                continue
            else:  # pragma: no cover
                raise ValueError(name)
            J = L.jacobian(q)
            Jdot = sp.zeros(*J.shape)
            for k in range(n):
                Jdot += J.diff(self.q[k]) * self.qd[k]
            self.spaces[name] = {"L": L, "J": J, "Jdot": Jdot, "Jdqd": Jdot * qd,
                                 "angular": ANGULAR_COMPONENTS[name]}
        self._blocks = {}

    # ------------------------------------------------------------ lambdify
    def _expr(self, key):
        if key in ("I", "Idot", "Cm", "c", "g"):
            return getattr(self, key)
        if key in ("viscous", "coulomb"):
            return getattr(self, key + "_expr")
        if key == "T":
            return sp.Matrix([self.T])
        if key == "V":
            return sp.Matrix([self.V])
        space, what = key.split(":")
        return self.spaces[space][what]

    def block(self, key):
        """Vectorised evaluator of a SymPy block: f(q, qd, p) -> (N, rows, cols)."""
        if key not in self._blocks:
            expr = sp.Matrix(self._expr(key))
            rows, cols = expr.shape
            args = list(self.q) + list(self.qd) + list(self.p)
            f = sp.lambdify(args, list(expr), modules="numpy", cse=True)

            def ev(q, qd=None, p=None, _f=f, _rows=rows, _cols=cols):
                q = np.atleast_2d(np.asarray(q, dtype=float))
                N = q.shape[0]
                qd = np.zeros((N, self.n)) if qd is None else np.atleast_2d(qd)
                cols_in = [q[:, i] for i in range(self.n)] + [qd[:, i] for i in range(self.n)]
                if self.p:
                    if p is None:
                        p = np.asarray(self.model.param_values, dtype=float)
                    p = np.broadcast_to(np.asarray(p, dtype=float), (N, len(self.p)))
                    cols_in += [p[:, i] for i in range(len(self.p))]
                vals = _f(*cols_in)
                out = np.empty((N, _rows * _cols))
                for k, v in enumerate(vals):
                    out[:, k] = np.broadcast_to(np.asarray(v, dtype=float), (N,))
                return out.reshape(N, _rows, _cols)

            self._blocks[key] = ev
        return self._blocks[key]

    def ev(self, key, q, qd=None, p=None):
        return self.block(key)(q, qd, p)

    # ------------------------------------------------------------ composed quantities
    def inertia(self, q, p=None):
        return self.ev("I", q, None, p)

    def idot(self, q, qd, p=None):
        return self.ev("Idot", q, qd, p)

    def coriolis_matrix(self, q, qd, p=None):
        return self.ev("Cm", q, qd, p)

    def coriolis(self, q, qd, p=None):
        return self.ev("c", q, qd, p)[:, :, 0]

    def gravity(self, q, p=None):
        return self.ev("g", q, None, p)[:, :, 0]

    def friction(self, q, qd, p=None, include=True):
        f = self.ev("viscous", q, qd, p)[:, :, 0] + self.ev("coulomb", q, qd, p)[:, :, 0]
        return f if include else np.zeros_like(f)

    def nonlinear(self, q, qd, p=None, friction=True):
        """The paper's C = c + g + Cr sgn(qd) (without Dv qd)."""
        C = self.coriolis(q, qd, p) + self.gravity(q, p)
        if friction:
            C = C + self.ev("coulomb", q, qd, p)[:, :, 0]
        return C

    def viscous(self, q, qd, p=None, friction=True):
        v = self.ev("viscous", q, qd, p)[:, :, 0]
        return v if friction else np.zeros_like(v)

    def energy(self, q, qd, p=None):
        return np.concatenate([self.ev("T", q, qd, p)[:, :, 0], self.ev("V", q, None, p)[:, :, 0]],
                              axis=1)

    def fk(self, space, q, p=None):
        return self.ev(f"{space}:L", q, None, p)[:, :, 0]

    def jacobian(self, space, q, p=None):
        return self.ev(f"{space}:J", q, None, p)

    def jdot(self, space, q, qd, p=None):
        return self.ev(f"{space}:Jdot", q, qd, p)

    def jdot_qd(self, space, q, qd, p=None):
        return self.ev(f"{space}:Jdqd", q, qd, p)[:, :, 0]

    def inverse_dynamics(self, q, qd, qdd, p=None, friction=True):
        return (_mv(self.inertia(q, p), qdd) + self.viscous(q, qd, p, friction)
                + self.nonlinear(q, qd, p, friction))

    def forward_dynamics(self, q, qd, tau, p=None, friction=True):
        """qdd = I^-1 (tau - Dv qd - C), by numpy.linalg.solve."""
        rhs = tau - self.viscous(q, qd, p, friction) - self.nonlinear(q, qd, p, friction)
        return np.linalg.solve(self.inertia(q, p), rhs[..., None])[..., 0]

    def task_error(self, space, L, X0):
        """X0 - L with the angular components wrapped (eq. 8's K term)."""
        e = np.asarray(X0, dtype=float) - L
        for i in self.spaces[space]["angular"]:
            e[:, i] = wrap_angle(e[:, i])
        return e

    def impedance_torque(self, space, q, qd, qdd, X0, Xd0, Xdd0, M, B, K, p=None):
        """The paper's eq. 8, unfactored. M, B, K: (N, 3, 3) or flat row-major (N, 9)."""
        N = q.shape[0]
        M, B, K = (np.asarray(x, dtype=float).reshape(N, 3, 3) for x in (M, B, K))
        I = self.inertia(q, p)
        J = self.jacobian(space, q, p)
        Jd = self.jdot(space, q, qd, p)
        Jt = np.swapaxes(J, 1, 2)
        # Dv as a diagonal matrix: the viscous torque is linear in qd, so its
        # coefficients are the viscous torques at qd = (1, ..., 1).
        Dv = np.zeros((N, self.n, self.n))
        Dv[:, range(self.n), range(self.n)] = self.viscous(q, np.ones_like(qd), p)
        L = self.fk(space, q, p)
        C = self.nonlinear(q, qd, p)
        A1 = I - Jt @ M @ J
        A2 = Dv - Jt @ M @ Jd - Jt @ B @ J
        return (_mv(A1, qdd) + _mv(A2, qd) + _mv(Jt @ M, Xdd0) + _mv(Jt @ B, Xd0)
                + _mv(Jt @ K, self.task_error(space, L, X0)) + C)

    def external_torque(self, q, qd, qdd, tau, p=None):
        """tau_ext = I qdd + Dv qd + C - Ta (= J^T Fe by eq. 1)."""
        return self.inverse_dynamics(q, qd, qdd, p) - tau

    def force_estimate_eq1(self, space, q, qd, qdd, tau, p=None):
        """Eq. 1 solved for Fe, undamped: J^T Fe = tau_ext (square J: numpy.linalg.solve)."""
        J = self.jacobian(space, q, p)
        text = self.external_torque(q, qd, qdd, tau, p)
        Jt = np.swapaxes(J, 1, 2)
        if J.shape[1] == J.shape[2]:
            return np.linalg.solve(Jt, text[..., None])[..., 0]
        return _mv(np.linalg.pinv(Jt), text)  # pragma: no cover - non-3-joint arms

    def force_estimate(self, space, q, qd, qdd, tau, p=None):
        """The documented estimator: (J J^T + lam^2 1) Fe = J tau_ext with
        w = sqrt(det J J^T), lam^2 = lmax^2 (1 - w/w0)^2 when w < w0 (else 0).
        Returns (Fe, status) with status = [damped flag, w]."""
        arm = self.model.arm
        w0, lmax = arm.manipulability_threshold, arm.damping_max
        J = self.jacobian(space, q, p)
        A = J @ np.swapaxes(J, 1, 2)
        w = np.sqrt(np.maximum(np.linalg.det(A), 0.0))
        if w0 > 0:
            lam2 = lmax ** 2 * np.maximum(0.0, 1.0 - w / w0) ** 2
            flag = (w < w0).astype(float)
        else:
            lam2 = np.zeros_like(w)
            flag = np.zeros_like(w)
        Ad = A + lam2[:, None, None] * np.eye(3)
        text = self.external_torque(q, qd, qdd, tau, p)
        Fe = np.linalg.solve(Ad, _mv(J, text)[..., None])[..., 0]
        return Fe, np.stack([flag, w], axis=1)

    def forward_dynamics_task(self, space, q, qd, tau, Fe, p=None):
        """Eq. 1 solved for qdd: I^-1 (Ta + J^T Fe - Dv qd - C)."""
        J = self.jacobian(space, q, p)
        return self.forward_dynamics(q, qd, tau + _mv(np.swapaxes(J, 1, 2), Fe), p)

    def impedance_force(self, space, q, qd, qdd, X0, Xd0, Xdd0, M, B, K, p=None):
        """Eq. 3: Fe = M (Xdd - Xdd0) + B (Xd - Xd0) + K (X - X0), X = L(q),
        Xd = J qd, Xdd = J qdd + Jdot qd (angular errors wrapped)."""
        N = q.shape[0]
        M, B, K = (np.asarray(x, dtype=float).reshape(N, 3, 3) for x in (M, B, K))
        J = self.jacobian(space, q, p)
        Xd = _mv(J, qd)
        Xdd = _mv(J, qdd) + self.jdot_qd(space, q, qd, p)
        e = -self.task_error(space, self.fk(space, q, p), X0)
        return _mv(M, Xdd - Xdd0) + _mv(B, Xd - Xd0) + _mv(K, e)

    # ------------------------------------------------------------ by generated name
    def function_names(self):
        names = ["inertia", "coriolis", "gravity", "friction", "nonlinear", "inverse_dynamics",
                 "forward_dynamics", "energy", "regressor"]
        for s in self.model.arm.task_spaces:
            names += [f"{f}_{s}" for f in ("fk", "jacobian", "jdot", "jdot_qd", "impedance_torque",
                                           "force_estimate", "forward_dynamics")]
        return names

    def call(self, name: str, inputs: dict):
        """Reference of the generated function `name`; inputs by the generated port
        names, each (N, size). Returns a list of (N, size) arrays, one per output.
        A `p` input is used only by a symbolic-parameter reference."""
        x = {k: np.atleast_2d(np.asarray(v, dtype=float)) for k, v in inputs.items()}
        p = x.get("p") if self.symbolic else None
        q, qd = x.get("q"), x.get("qd")
        N = q.shape[0] if q is not None else qd.shape[0]
        flat = (lambda A: A.reshape(N, -1))
        if name == "inertia":
            return [flat(self.inertia(q, p))]
        if name == "coriolis":
            return [self.coriolis(q, qd, p)]
        if name == "gravity":
            return [self.gravity(q, p)]
        if name == "friction":
            return [self.friction(np.zeros_like(qd), qd, p)]
        if name == "nonlinear":
            return [self.nonlinear(q, qd, p)]
        if name == "inverse_dynamics":
            return [self.inverse_dynamics(q, qd, x["qdd"], p)]
        if name == "forward_dynamics":
            return [self.forward_dynamics(q, qd, x["tau"], p)]
        if name == "energy":
            return [self.energy(q, qd, p)]
        if name == "regressor":
            # the CasADi graph the generator printed (a code-generation check; the
            # regressor's independent check is Pinocchio, tests/test_regressor.py)
            from derive.regressor import regressor_function
            if not hasattr(self, "_regressor"):
                self._regressor = regressor_function(self.model.arm)
            Q, Qd, Qdd = (np.atleast_2d(np.asarray(v, float)) for v in (q, qd, x["qdd"]))
            N, n = Q.shape
            Y = self._regressor.map(N)(Q.T, Qd.T, Qdd.T).full().reshape(n, N, -1)
            out = Y.transpose(1, 0, 2).reshape(N, -1)
            return [out if np.ndim(q) == 2 else out[0]]
        fn, _, space = name.rpartition("_")
        if space not in self.spaces:
            raise KeyError(f"no reference for generated function {name!r}")
        if fn == "fk":
            return [self.fk(space, q, p)]
        if fn == "jacobian":
            return [flat(self.jacobian(space, q, p))]
        if fn == "jdot":
            return [flat(self.jdot(space, q, qd, p))]
        if fn == "jdot_qd":
            return [self.jdot_qd(space, q, qd, p)]
        if fn == "impedance_torque":
            return [self.impedance_torque(space, q, qd, x["qdd"], x["X0"], x["Xd0"], x["Xdd0"],
                                          x["M"], x["B"], x["K"], p)]
        if fn == "force_estimate":
            return list(self.force_estimate(space, q, qd, x["qdd"], x["tau"], p))
        if fn == "forward_dynamics":
            return [self.forward_dynamics_task(space, q, qd, x["tau"], x["Fe"], p)]
        raise KeyError(f"no reference for generated function {name!r}")


def _mv(A, x):
    """Batched matrix-vector product: (N, r, c) @ (N, c) -> (N, r)."""
    return np.einsum("nrc,nc->nr", A, np.asarray(x, dtype=float))


@functools.lru_cache(maxsize=None)
def _reference_cached(path: str, sha256: str, symbolic: bool) -> Reference:
    from derive.armload import load_arm
    return Reference(derive_model(load_arm(path), symbolic=symbolic))


def reference_for_arm(path, symbolic: bool = False) -> Reference:
    """The Reference of an arm file, cached per (file, content hash, symbolic)."""
    import hashlib
    path = str(Path(path).resolve())
    sha = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    return _reference_cached(path, sha, symbolic)


def reference_for(arm, symbolic: bool = False) -> Reference:
    """The Reference of an already-loaded (possibly modified) Arm, not cached."""
    return Reference(derive_model(arm, symbolic=symbolic))


# ---------------------------------------------------------------- random test inputs
_UNIFORM = {"q": math.pi, "qd": 3.0, "qdd": 10.0, "tau": 30.0, "Fe": 20.0,
            "X0": math.pi, "Xd0": 1.0, "Xdd0": 5.0}
_IMPEDANCE = {"M": (1.0, 5.0), "B": (5.0, 50.0), "K": (50.0, 500.0)}


def random_inputs(ports, N: int, rng: np.random.Generator, p=None) -> dict:
    """Random batches for generated-function inputs, by port name: (N, size) arrays.

    q uniform in [-pi, pi]; qd, qdd, tau, Fe, X0, Xd0, Xdd0 uniform in symmetric
    ranges; M, B, K full (non-symmetric) 3x3 matrices, row-major, with a
    dominant random diagonal; p the given parameter vector (required if a port
    is named p)."""
    out = {}
    for name, size in ports:
        if name in _UNIFORM:
            out[name] = rng.uniform(-_UNIFORM[name], _UNIFORM[name], (N, size))
        elif name in _IMPEDANCE:
            lo, hi = _IMPEDANCE[name]
            k = int(round(math.sqrt(size)))
            A = rng.uniform(-0.2 * lo, 0.2 * lo, (N, k, k))
            A[:, range(k), range(k)] += rng.uniform(lo, hi, (N, k))
            out[name] = A.reshape(N, size)
        elif name == "p":
            if p is None:
                raise ValueError("a parameter vector p is needed for this function")
            out[name] = np.broadcast_to(np.asarray(p, dtype=float), (N, size)).copy()
        else:
            raise KeyError(f"no random generator for input {name!r}")
    return out
