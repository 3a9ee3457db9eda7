"""Excitation trajectories for whole-arm identification (Swevers et al. 1997).

Each joint follows a finite Fourier series of period T = 2 pi / w with L harmonics,

    q_i(t)   = q0_i + sum_l a_il / (w l) sin(w l t) - b_il / (w l) cos(w l t)
    qd_i(t)  = sum_l a_il cos(w l t) + b_il sin(w l t)
    qdd_i(t) = sum_l w l (b_il cos(w l t) - a_il sin(w l t)),

periodic, and at rest at t = 0 (and so at every multiple of T): sum_l a_il = 0 and
sum_l l b_il = 0, imposed by solving for a_i1 and b_i1. The free coefficients (and q0)
minimise log cond of the base regressor W_b stacked over one period (scipy SLSQP,
finite-difference gradients), subject to the joint position, velocity, acceleration and
torque limits (the torque predicted by the prior, Y theta_prior), each shrunk by `margin`.
Self-collision and the workspace are not modelled: check the trajectory before playing it.
"""
from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize

from ..regressor import regressor_function, theta_of
from .base_params import BaseParameters, arm_base_parameters, stacked

#: defaults where the arm file gives no limit
DEFAULT_POSITION_RANGE = (-math.pi, math.pi)   # rad
DEFAULT_VELOCITY_LIMIT = 2.0                     # rad/s
DEFAULT_ACCELERATION_LIMIT = 8.0                 # rad/s^2 (URDF has none)


class Status(enum.Enum):
    OK = "ok"                     # every limit met
    INFEASIBLE = "infeasible"     # a limit is broken; `binding` says which


@dataclass
class Limits:
    """Per-joint limits (arrays of n): positions (rad), |qd| (rad/s), |qdd| (rad/s^2),
    |tau| (N*m)."""
    q_lo: np.ndarray
    q_hi: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray

    @classmethod
    def of_arm(cls, arm, acceleration: float | None = None, margin: float = 0.05):
        lo, hi, qd = [], [], []
        for j in arm.joints:
            a, b = j.position_limits or DEFAULT_POSITION_RANGE
            mid, half = 0.5 * (a + b), 0.5 * (b - a) * (1.0 - margin)
            lo.append(mid - half)
            hi.append(mid + half)
            qd.append((j.velocity_limit or DEFAULT_VELOCITY_LIMIT) * (1.0 - margin))
        acc = DEFAULT_ACCELERATION_LIMIT if acceleration is None else acceleration
        return cls(np.array(lo), np.array(hi), np.array(qd),
                   np.full(arm.n, acc * (1.0 - margin)),
                   np.array([j.torque_limit * (1.0 - margin) for j in arm.joints]))


@dataclass
class Trajectory:
    """The Fourier coefficients (n x L each) and offsets; evaluate with `at(t)`."""
    q0: np.ndarray
    a: np.ndarray
    b: np.ndarray
    period: float

    @property
    def harmonics(self) -> int:
        return self.a.shape[1]

    def at(self, t):
        """(q, qd, qdd), each len(t) x n."""
        t = np.asarray(t, float)[:, None, None]
        w = 2 * math.pi / self.period
        wl = w * np.arange(1, self.harmonics + 1)[None, None, :]
        s, c = np.sin(wl * t), np.cos(wl * t)
        a, b = self.a[None], self.b[None]
        q = self.q0[None, :] + np.sum(a / wl * s - b / wl * c, axis=2)
        qd = np.sum(a * c + b * s, axis=2)
        qdd = np.sum(wl * (b * c - a * s), axis=2)
        return q, qd, qdd


@dataclass
class Excitation:
    trajectory: Trajectory
    status: Status
    condition: float                 # cond(W_b) over one period (the objective)
    binding: list                    # limits within 1 % of their bound, or broken: text
    names: list                      # joint names
    seconds: float
    iterations: int
    base: BaseParameters = field(repr=False, default=None)


def trajectory_of(x, n, L, period):
    """The Trajectory of the free coefficients x (n joints x [q0, a_2..a_L, b_2..b_L],
    flat): a_1 and b_1 follow from zero velocity and acceleration at t = 0."""
    x = x.reshape(n, 2 * L - 1)
    q0 = x[:, 0]
    a = np.empty((n, L))
    b = np.empty((n, L))
    a[:, 1:] = x[:, 1:L]
    b[:, 1:] = x[:, L:]
    a[:, 0] = -a[:, 1:].sum(axis=1)
    b[:, 0] = -(b[:, 1:] * np.arange(2, L + 1)).sum(axis=1)
    return Trajectory(q0, a, b, period)


def _basis(t, L, period):
    """(Bq, Bqd, Bqdd), each len(t) x (2L - 1): q_i(t) = Bq @ x_i for the free
    coefficients x_i = [q0, a_2..a_L, b_2..b_L] of one joint (a_1, b_1 eliminated)."""
    w = 2 * math.pi / period
    ls = np.arange(1, L + 1)
    wl = w * ls
    s, c = np.sin(np.outer(t, wl)), np.cos(np.outer(t, wl))
    N = len(t)
    Bq, Bqd, Bqdd = (np.zeros((N, 2 * L - 1)) for _ in range(3))
    Bq[:, 0] = 1.0
    S, C = s / wl, c / wl
    for k, l in enumerate(ls[1:], start=1):
        i = l - 1
        Bq[:, k] = S[:, i] - S[:, 0]
        Bq[:, L - 1 + k] = -C[:, i] + l * C[:, 0]
        Bqd[:, k] = c[:, i] - c[:, 0]
        Bqd[:, L - 1 + k] = s[:, i] - l * s[:, 0]
        Bqdd[:, k] = -wl[i] * s[:, i] + w * s[:, 0]
        Bqdd[:, L - 1 + k] = wl[i] * c[:, i] - l * w * c[:, 0]
    return Bq, Bqd, Bqdd


def _sensitivities(arm, base, theta):
    """CasADi Functions on one sample: Y_b; d/d(q, qd, qdd) of sum_k c_k u_k^T Y_b v_k
    (the derivative of log cond by the singular vectors); tau = Y theta and its
    Jacobians in q, qd, qdd."""
    import casadi as ca

    from ..regressor import regressor_sx
    n, r = arm.n, base.rank
    q, qd, qdd = (ca.SX.sym(s, n) for s in ("q", "qd", "qdd"))
    Y, _ = regressor_sx(arm, [q[i] for i in range(n)], [qd[i] for i in range(n)],
                        [qdd[i] for i in range(n)])
    Yb = Y[:, base.independent]
    U, V, c = ca.SX.sym("U", n, 2), ca.SX.sym("V", r, 2), ca.SX.sym("c", 2)
    h = sum(c[k] * ca.mtimes(ca.mtimes(U[:, k].T, Yb), V[:, k]) for k in range(2))
    z = ca.vertcat(q, qd, qdd)
    dh = ca.gradient(h, z)
    tau = ca.mtimes(Y, ca.DM(theta))
    jt = ca.jacobian(tau, z)
    fY = ca.Function("Yb", [q, qd, qdd], [Yb])
    fdh = ca.Function("dh", [q, qd, qdd, U, V, c], [dh])
    ftau = ca.Function("tau", [q, qd, qdd], [tau, jt])
    return fY, fdh, ftau


def limit_report(arm, lim: Limits, q, qd, qdd, tau, slack: float = 0.0) -> list[str]:
    """Limits broken (or, with slack > 0, within slack of their bound), one line each."""
    out = []
    for i, j in enumerate(arm.joints):
        rows = [("position", "rad", q[:, i].min(), lim.q_lo[i], "below"),
                ("position", "rad", q[:, i].max(), lim.q_hi[i], "above")]
        for what, unit, v, bound, side in rows:
            span = lim.q_hi[i] - lim.q_lo[i]
            gap = (v - bound) if side == "below" else (bound - v)
            if gap < slack * span:
                out.append(f"{what} limit of {j.name} ({side} {bound:.4g} {unit}): "
                           f"reaches {v:.4g} {unit}")
        for what, unit, v, bound in (("velocity", "rad/s", np.abs(qd[:, i]).max(), lim.qd[i]),
                                     ("acceleration", "rad/s^2", np.abs(qdd[:, i]).max(),
                                      lim.qdd[i]),
                                     ("torque", "N*m", np.abs(tau[:, i]).max(), lim.tau[i])):
            if v > bound * (1.0 - slack):
                out.append(f"{what} limit of {j.name} ({bound:.4g} {unit}): reaches {v:.4g} {unit}")
    return out


def design(arm, period: float = 10.0, harmonics: int = 5, limits: Limits | None = None,
           seed: int = 0, samples: int = 0, maxiter: int = 100, time_budget: float = 45.0,
           base: BaseParameters | None = None) -> Excitation:
    """Optimise an excitation trajectory for `arm` (see the module docstring).

    samples: points per period for the objective and the limits (default 10 per harmonic
    + 10); the result is checked on 8x as many. Gradients are exact: the derivative of
    log cond(W_b) from its extreme singular vectors, and of the torque by CasADi's AD of
    the regressor. Stops after maxiter SLSQP iterations or time_budget seconds, keeping
    the best feasible point found."""
    t_start = time.perf_counter()
    n, L = arm.n, harmonics
    nx = 2 * L - 1
    lim = limits or Limits.of_arm(arm)
    Yfun = regressor_function(arm)
    base = base or arm_base_parameters(arm, Yfun)
    theta = np.array(theta_of(arm))
    ns = samples or 10 * L + 10
    tg = np.linspace(0.0, period, ns, endpoint=False)
    Bq, Bqd, Bqdd = _basis(tg, L, period)
    fY, fdh, ftau = _sensitivities(arm, base, theta)
    mY, mdh, mtau = fY.map(ns), fdh.map(ns), ftau.map(ns)
    span = lim.q_hi - lim.q_lo
    cache = {}

    def states(x):
        X = x.reshape(n, nx)
        return X @ Bq.T, X @ Bqd.T, X @ Bqdd.T          # n x ns each

    def evaluate(x):
        k = x.tobytes()
        if k in cache:
            return cache[k]
        q, qd, qdd = states(x)
        Yb = mY(q, qd, qdd).full().reshape(n, ns, -1)        # n x ns x r
        W = Yb.transpose(1, 0, 2).reshape(ns * n, -1)
        # extreme singular pairs from the Gram matrix (r x r: far cheaper than an SVD of W)
        ev, Vg = np.linalg.eigh(W.T @ W)
        sv = np.sqrt(np.maximum(ev[[-1, 0]], 1e-300))
        Vt = Vg[:, [-1, 0]].T
        Us = (W @ Vt.T) / sv
        f = math.log(sv[0] / sv[-1])
        # d log cond = u1^T dW v1 / s1 - ur^T dW vr / sr, per sample through (q, qd, qdd)
        U2 = Us.reshape(ns, n, 2)
        Ucols = np.concatenate([U2[s] for s in range(ns)], axis=1)   # n x (2 ns)
        V2 = np.tile(Vt.T, (1, ns))
        cc = np.tile([[1.0 / sv[0]], [-1.0 / sv[-1]]], (1, ns))
        dz = mdh(q, qd, qdd, Ucols, V2, cc).full()                # 3n x ns
        G = dz[:n] @ Bq + dz[n:2 * n] @ Bqd + dz[2 * n:] @ Bqdd     # n x nx
        tau, jt = mtau(q, qd, qdd)
        tau = tau.full()                                          # n x ns
        jt = jt.full().reshape(n, ns, 3 * n)                      # per sample n x 3n
        g = np.concatenate([((q - lim.q_lo[:, None]) / span[:, None]).ravel(),
                            ((lim.q_hi[:, None] - q) / span[:, None]).ravel(),
                            (1.0 - qd / lim.qd[:, None]).ravel(),
                            (1.0 + qd / lim.qd[:, None]).ravel(),
                            (1.0 - qdd / lim.qdd[:, None]).ravel(),
                            (1.0 + qdd / lim.qdd[:, None]).ravel(),
                            (1.0 - tau / lim.tau[:, None]).ravel(),
                            (1.0 + tau / lim.tau[:, None]).ravel()])
        # Jacobians: joint i's rows depend on x_i only (block diagonal), torque on all
        def block(B, scale):
            J = np.zeros((n, ns, n, nx))
            for i in range(n):
                J[i, :, i, :] = B * scale[i]
            return J.reshape(n * ns, n * nx)
        Jq = block(Bq, 1.0 / span)
        Jqd = block(Bqd, 1.0 / lim.qd)
        Jqdd = block(Bqdd, 1.0 / lim.qdd)
        Jt = np.zeros((n, ns, n, nx))
        for j in range(n):
            Jt[:, :, j, :] = (jt[:, :, j, None] * Bq[None] + jt[:, :, n + j, None] * Bqd[None]
                              + jt[:, :, 2 * n + j, None] * Bqdd[None])
        Jt = (Jt / lim.tau[:, None, None, None]).reshape(n * ns, n * nx)
        Jg = np.vstack([Jq, -Jq, -Jqd, Jqd, -Jqdd, Jqdd, -Jt, Jt])
        if len(cache) > 64:
            cache.clear()
        cache[k] = (f, G.ravel(), g, Jg)
        return cache[k]

    # start: the middle of the range with small random harmonics, scaled into the limits
    rng = np.random.default_rng(seed)
    x0 = np.zeros((n, nx))
    x0[:, 0] = 0.5 * (lim.q_lo + lim.q_hi)
    x0[:, 1:] = rng.normal(size=(n, nx - 1)) * (lim.qd[:, None] / (2 * L))
    x0 = x0.ravel()
    for _ in range(30):
        if evaluate(x0)[2].min() >= 0:
            break
        x0 = x0.reshape(n, nx)
        x0[:, 1:] *= 0.7
        x0 = x0.ravel()
    best = [x0.copy() if evaluate(x0)[2].min() >= 0 else None]
    if best[0] is None:         # not even a small motion fits: a short search, then report
        maxiter = min(maxiter, 15)
    iters = [0]

    def note(x):
        iters[0] += 1
        f, _, g, _ = evaluate(x)
        if g.min() >= -1e-9 and (best[0] is None or f < evaluate(best[0])[0]):
            best[0] = x.copy()
        if time.perf_counter() - t_start > time_budget:
            raise StopIteration

    try:
        res = scipy.optimize.minimize(
            lambda x: evaluate(x)[0], x0, jac=lambda x: evaluate(x)[1], method="SLSQP",
            constraints=[{"type": "ineq", "fun": lambda x: evaluate(x)[2],
                          "jac": lambda x: evaluate(x)[3]}],
            options={"maxiter": maxiter, "ftol": 1e-6}, callback=note)
        note(res.x)
    except StopIteration:
        pass
    x = best[0] if best[0] is not None else x0
    # final check of every limit on a fine grid (the torque too); limits broken between
    # the optimiser's points are met by shrinking the harmonics a little
    tt = np.linspace(0.0, period, 8 * ns, endpoint=False)
    for _ in range(25):
        tr = trajectory_of(x, n, L, period)
        q, qd, qdd = tr.at(tt)
        tau = predicted_torque(Yfun, theta, q, qd, qdd)
        broken = limit_report(arm, lim, q, qd, qdd, tau)
        if not broken:
            break
        x = x.reshape(n, nx).copy()
        x[:, 1:] *= 0.98
        x = x.ravel()
    cond = math.exp(evaluate(x)[0])
    status = Status.INFEASIBLE if broken else Status.OK
    binding = broken or limit_report(arm, lim, q, qd, qdd, tau, slack=0.01)
    return Excitation(tr, status, cond, binding, [j.name for j in arm.joints],
                      time.perf_counter() - t_start, iters[0], base)


def predicted_torque(Yfun, theta, q, qd, qdd) -> np.ndarray:
    """Y theta at every sample (N x n), N*m."""
    N, n = q.shape
    W = stacked(Yfun, q, qd, qdd)
    return (W @ theta).reshape(N, n)


def trajectory_csv(arm, ex: Excitation, rate: float = 1000.0, periods: int = 2) -> str:
    """The CSV text: `# key = value` header (period, harmonics, coefficients), then t (s),
    q_<joint> (rad) and the prior's predicted torque tau_pred_<joint> (N*m)."""
    from ..armwrite import toml_value
    tr = ex.trajectory
    N = int(round(periods * tr.period * rate)) + 1
    t = np.arange(N) / rate
    q, qd, qdd = tr.at(t)
    tau = predicted_torque(regressor_function(arm), np.array(theta_of(arm)), q, qd, qdd)
    head = {"kind": "excitation trajectory", "arm": arm.name, "period": tr.period,
            "harmonics": tr.harmonics, "periods": periods, "sample_rate": rate,
            "condition": round(ex.condition, 6), "q0": tr.q0.tolist(),
            "a": tr.a.tolist(), "b": tr.b.tolist()}
    lines = [f"# {k} = {toml_value(v)}" for k, v in head.items()]
    lines.append(",".join(["t"] + [f"q_{j.name}" for j in arm.joints]
                          + [f"tau_pred_{j.name}" for j in arm.joints]))
    data = np.column_stack([t, q, tau])
    lines += [",".join(f"{x:.10g}" for x in row) for row in data]
    return "\n".join(lines) + "\n"
