"""Numeric rigid-body quantities of one locked-configuration swing, linear in the link parameters.

For a swing of joint j with every other joint locked, the equation of motion is

    Ieff qdd + Dv qd + Cr sgn(qd) + G(q) [+ K (q - q_s)] = 0,

with Ieff = I[j][j](q) of the arm's inertia matrix (it does not depend on q_j) and
G(q) = g_j(q) = dV/dq_j, which has the exact form Gs sin(q_j) + Gc cos(q_j).
Ieff, Gs and Gc are linear in the *base* link parameters

    theta_i = (m, hx, hy, hz, Ixx, Iyy, Izz, Ixy, Ixz, Iyz, Dv, Cr, Ia)    (13 per link)

where h = m c is the first moment (kg m) and I.. the inertia tensor about the link
frame origin (kg m^2), all in the link (joint) frame; Dv, Cr, Ia are the joint's
viscous friction, Coulomb friction and rotor inertia. The arm file stores the COM c and
the inertia about the COM; `arm_theta` / `theta_links` convert. The formulas are
checked against derive.dynamics.derive_model in tests/test_identification_model.py.
"""
from __future__ import annotations

import math

import numpy as np

from ..armfile import Arm
from ..frames import joint_frames
from ..inertia import LinkVector, com_to_origin, origin_to_com

THETA_NAMES = LinkVector.ORIGIN_NAMES      # the base parameters: origin form, 13 per link
NP = LinkVector.SIZE
GRAVITY_EPS = 1e-9   # N*m per kg*m: below this a joint has no gravity moment (vertical axis)


def forward(arm: Arm, q):
    """Per joint: (R_i link->base, o_i origin, z_i axis), numerically (derive.frames)."""
    return joint_frames(arm, q)


def arm_theta(arm: Arm) -> np.ndarray:
    """The arm file's parameters as the base-parameter vector (13 per link)."""
    th = []
    for j in arm.joints:
        m, h, io6 = com_to_origin(j.link.mass, j.link.com, j.link.inertia)
        th += [m, *h, *io6, j.viscous_friction, j.coulomb_friction, j.rotor_inertia]
    return np.array(th, float)


def theta_links(theta: np.ndarray):
    """Inverse of arm_theta: per link (mass, com, inertia about COM as 6-tuple, Dv, Cr, Ia)."""
    out = []
    for i in range(len(theta) // NP):
        t = theta[LinkVector.block(i)]
        m, c, ic6 = origin_to_com(t[LinkVector.MASS], t[LinkVector.FIRST], t[LinkVector.INERTIA])
        out.append((m, c, ic6, float(t[LinkVector.DV]), float(t[LinkVector.CR]),
                    float(t[LinkVector.IA])))
    return out


def _inertia_row(u):
    ux, uy, uz = u
    return np.array([ux * ux, uy * uy, uz * uz, 2 * ux * uy, 2 * ux * uz, 2 * uy * uz])


def regressors(arm: Arm, joint: int, q) -> tuple[np.ndarray, np.ndarray]:
    """Rows phi_I and phi_G with Ieff = phi_I . theta and G(q) = phi_G . theta at the full config q."""
    n = arm.n
    fk = forward(arm, q)
    g = np.asarray(arm.gravity, float)
    _, oj, zj = fk[joint]
    pI = np.zeros(NP * n)
    pG = np.zeros(NP * n)
    for i in range(joint, n):
        R, oi, _ = fk[i]
        u = R.T @ zj
        e = R.T @ (oi - oj)
        b = NP * i
        ue = u @ e
        pI[b] = e @ e - ue * ue
        pI[b + 1:b + 4] = 2 * (e - ue * u)
        pI[b + 4:b + 10] = _inertia_row(u)
        # V_i = -g . (m o_i + R_i h);  d/dq_j: o_i - o_j and R_i h rotate about z_j
        pG[b] = -g @ np.cross(zj, oi - oj)
        pG[b + 1:b + 4] = -(R.T @ np.cross(g, zj))   # -g.(z x R h) = -(R^T (g x z)) . h
    pI[NP * joint + 12] = 1.0
    return pI, pG


def swing_regressors(arm: Arm, joint: int, locked: dict[int, float]):
    """(phi_I, phi_Gs, phi_Gc): G(q_j) = Gs sin q_j + Gc cos q_j at the locked angles."""
    q = np.zeros(arm.n)
    for k, v in locked.items():
        q[k] = v
    q[joint] = 0.0
    pI, pGc = regressors(arm, joint, q)
    q[joint] = math.pi / 2
    _, pGs = regressors(arm, joint, q)
    return pI, pGs, pGc


def joint_has_gravity(arm: Arm, joint: int, locked: dict[int, float] | None = None) -> bool:
    """False when the gravity moment about the joint axis vanishes identically (vertical axis)."""
    rng = np.random.default_rng(0)
    for _ in range(3):
        q = rng.uniform(-math.pi, math.pi, arm.n)
        if locked:
            for k, v in locked.items():
                q[k] = v
        _, pG = regressors(arm, joint, q)
        if np.max(np.abs(pG)) > GRAVITY_EPS:
            return True
    return False


def pendulum_constants(arm: Arm, joint: int, locked: dict[int, float], theta=None):
    """(Ieff, Gm, q_eq): G(q) = Gm sin(q - q_eq), Gm >= 0, for the arm's (or theta's) parameters."""
    th = arm_theta(arm) if theta is None else theta
    pI, pGs, pGc = swing_regressors(arm, joint, locked)
    Ieff, Gs, Gc = pI @ th, pGs @ th, pGc @ th
    Gm = math.hypot(Gs, Gc)
    qe = math.atan2(-Gc, Gs) if Gm > 0 else 0.0
    return float(Ieff), float(Gm), float(qe)
