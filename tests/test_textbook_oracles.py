"""Both formulations against closed-form textbook models, written here from the formulas
and not from anything in derive/:

* the planar 2R arm in a vertical plane (Spong, Hutchinson & Vidyasagar, Robot Modeling
  and Control, sec. 7.4): I(q), c(q, qd), g(q) and the tip point;
* an n-link planar pendulum of point masses (plus a small rotational inertia each) on
  parallel axes: I(q) = sum_k m_k Jk^T Jk + I_k S_k, V = sum_k m_k g y_k, the tip point;
  its Coriolis vector by central differences of that I(q) (c = Idot qd - dT/dq).
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from derive.armfile import parse_arm
from derive.expressions import ExpressionSet

G = 9.81


def _joint(name, origin, mass, com, izz, ixx=1e-4):
    return {"name": name, "origin_xyz": list(origin), "axis": [0.0, 0.0, 1.0],
            "viscous_friction": 0.0, "coulomb_friction": 0.0, "torque_limit": 100.0,
            "link": {"mass": mass, "com": list(com),
                     "inertia": {"ixx": ixx, "iyy": izz, "izz": izz, "ixy": 0.0, "ixz": 0.0,
                                 "iyz": 0.0}}}


def _functions(arm, formulation):
    fns = ExpressionSet(arm, formulation).functions()
    return {f.name: ca.Function(f.name, f.sx_in, f.sx_out) for f in fns}


def _np(x):
    return np.array(x, dtype=float).ravel()


FORMULATIONS = ["closed", "recursive"]

# ------------------------------------------------------------------ planar 2R
M1, M2, L1, L2, LC1, LC2, I1, I2 = 3.2, 1.7, 0.55, 0.45, 0.27, 0.21, 0.09, 0.04


def two_r_arm():
    data = {"arm": {"name": "two_r", "gravity": [0.0, -G, 0.0]},
            "joint": [_joint("j1", (0, 0, 0), M1, (LC1, 0, 0), I1),
                      _joint("j2", (L1, 0, 0), M2, (LC2, 0, 0), I2)],
            "end_effector": {"point": [L2, 0.0, 0.0]}, "task": {"spaces": ["cartesian"]}}
    return parse_arm(data, source="<2R>")


def two_r_textbook(q, qd):
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    d11 = M1 * LC1 ** 2 + M2 * (L1 ** 2 + LC2 ** 2 + 2 * L1 * LC2 * c2) + I1 + I2
    d12 = M2 * (LC2 ** 2 + L1 * LC2 * c2) + I2
    d22 = M2 * LC2 ** 2 + I2
    h = -M2 * L1 * LC2 * s2
    c = [h * (2 * qd[0] * qd[1] + qd[1] ** 2), -h * qd[0] ** 2]
    g = [(M1 * LC1 + M2 * L1) * G * math.cos(q[0]) + M2 * LC2 * G * math.cos(q[0] + q[1]),
         M2 * LC2 * G * math.cos(q[0] + q[1])]
    tip = [L1 * math.cos(q[0]) + L2 * math.cos(q[0] + q[1]),
           L1 * math.sin(q[0]) + L2 * math.sin(q[0] + q[1]), 0.0]
    return np.array([[d11, d12], [d12, d22]]), np.array(c), np.array(g), np.array(tip)


@pytest.mark.parametrize("formulation", FORMULATIONS)
def test_planar_2r_arm_matches_the_textbook(formulation):
    F = _functions(two_r_arm(), formulation)
    rng = np.random.default_rng(11)
    for _ in range(200):
        q, qd = rng.uniform(-math.pi, math.pi, 2), rng.uniform(-3, 3, 2)
        I, c, g, tip = two_r_textbook(q, qd)
        np.testing.assert_allclose(_np(F["inertia"](q)), I.ravel(), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(_np(F["coriolis"](q, qd)), c, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(_np(F["gravity"](q)), g, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(_np(F["fk_cartesian"](q)), tip, rtol=1e-12, atol=1e-12)


# ------------------------------------------------------------------ n-link pendulum
def pendulum(n):
    rng = np.random.default_rng(100 + n)
    lengths = rng.uniform(0.2, 0.6, n)
    masses = rng.uniform(0.5, 3.0, n)
    inertia = rng.uniform(1e-3, 1e-2, n)
    joints = [_joint(f"j{k}", (lengths[k - 1] if k else 0.0, 0, 0), masses[k],
                     (lengths[k], 0, 0), inertia[k]) for k in range(n)]
    data = {"arm": {"name": f"pend{n}", "gravity": [0.0, -G, 0.0]}, "joint": joints,
            "end_effector": {"point": [0.1, 0.0, 0.0]}, "task": {"spaces": ["cartesian"]}}
    return parse_arm(data, source=f"<pendulum {n}>"), lengths, masses, inertia


def pendulum_textbook(q, lengths, masses, inertia):
    """I(q), V(q), tip point of the point-mass chain (absolute angles theta = cumsum q)."""
    n = len(q)
    th = np.cumsum(q)
    I = np.zeros((n, n))
    V = 0.0
    for k in range(n):
        # mass k at p_k = sum_{i<=k} l_i (cos th_i, sin th_i)
        Jk = np.zeros((2, n))
        for j in range(k + 1):
            for i in range(j, k + 1):
                Jk[:, j] += lengths[i] * np.array([-math.sin(th[i]), math.cos(th[i])])
        Sk = np.zeros(n)
        Sk[:k + 1] = 1.0                                  # omega_k = sum_{j<=k} qd_j
        I += masses[k] * Jk.T @ Jk + inertia[k] * np.outer(Sk, Sk)
        y = sum(lengths[i] * math.sin(th[i]) for i in range(k + 1))
        V += masses[k] * G * y
    # the tool point is 0.1 m along the last link from the last joint
    tip = sum((lengths[i] * np.array([math.cos(th[i]), math.sin(th[i]), 0.0])
               for i in range(n - 1)), np.zeros(3)) \
        + 0.1 * np.array([math.cos(th[-1]), math.sin(th[-1]), 0.0])
    return I, V, tip


@pytest.mark.parametrize("formulation", FORMULATIONS)
@pytest.mark.parametrize("n", [3, 5])
def test_n_link_pendulum_matches_the_textbook(formulation, n):
    arm, lengths, masses, inertia = pendulum(n)
    F = _functions(arm, formulation)
    rng = np.random.default_rng(n)
    h = 1e-6
    for _ in range(60):
        q, qd = rng.uniform(-math.pi, math.pi, n), rng.uniform(-2, 2, n)
        I, V, tip = pendulum_textbook(q, lengths, masses, inertia)
        np.testing.assert_allclose(_np(F["inertia"](q)), I.ravel(), rtol=1e-11, atol=1e-11)
        np.testing.assert_allclose(_np(F["energy"](q, qd)), [0.5 * qd @ I @ qd, V],
                                   rtol=1e-11, atol=1e-11)
        np.testing.assert_allclose(_np(F["fk_cartesian"](q)), tip, rtol=1e-12, atol=1e-12)
        # g = dV/dq and c = Idot qd - dT/dq, by central differences of the formulas
        dV = np.zeros(n)
        dI = np.zeros((n, n, n))
        for k in range(n):
            e = np.zeros(n)
            e[k] = h
            Ip, Vp, _ = pendulum_textbook(q + e, lengths, masses, inertia)
            Im, Vm, _ = pendulum_textbook(q - e, lengths, masses, inertia)
            dV[k] = (Vp - Vm) / (2 * h)
            dI[k] = (Ip - Im) / (2 * h)
        Idot = np.einsum("kab,k->ab", dI, qd)
        c = Idot @ qd - 0.5 * np.einsum("kab,a,b->k", dI, qd, qd)
        np.testing.assert_allclose(_np(F["gravity"](q)), dV, rtol=1e-7, atol=1e-7)
        np.testing.assert_allclose(_np(F["coriolis"](q, qd)), c, rtol=1e-7, atol=1e-7)
