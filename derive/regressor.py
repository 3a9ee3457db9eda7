"""The joint-torque regressor: tau = Y(q, qd, qdd) theta, from the recursive Newton-Euler
pass with the parameters symbolic.

theta has 13 entries per joint i, in REGRESSOR_PARAMS order:

    m, mx, my, mz, ixx, ixy, iyy, ixz, iyz, izz, Dv, Cr, Ia

* m (kg), (mx, my, mz) = m c (kg m), the first moments; the inertia entries (kg m^2) are
  about the joint frame's ORIGIN (not the COM): I_o = I_c + m (|c|^2 E - c c^T). All in the
  arm file's joint (link) frame, i.e. the URDF child-link frame. The first ten are
  Pinocchio's dynamic-parameter order (`Inertia.toDynamicParameters`), so the inertial
  columns of Y equal `pinocchio.computeJointTorqueRegressor` column for column.
* Dv (N m s/rad), Cr (N m), Ia (kg m^2): viscous and Coulomb friction (sign or tanh model,
  as the arm file says) and rotor inertia (armature) of the joint.

Y is the Jacobian of the RNEA's tau with respect to theta (tau is linear in theta, so Y
does not depend on theta): n x 13 n, row-major in the generated code.
"""
from __future__ import annotations

import casadi as ca

from .recursive import Link, Recursive
from .sxfold import mm, mv, transpose

REGRESSOR_PARAMS = ("m", "mx", "my", "mz", "ixx", "ixy", "iyy", "ixz", "iyz", "izz",
                    "Dv", "Cr", "Ia")
N_PER_JOINT = len(REGRESSOR_PARAMS)


def theta_names(arm) -> list[str]:
    """'<param>_<joint name>' for every entry of theta."""
    return [f"{p}_{j.name}" for j in arm.joints for p in REGRESSOR_PARAMS]


def theta_of(arm) -> list[float]:
    """The arm file's parameters as theta (REGRESSOR_PARAMS order per joint)."""
    out = []
    for j in arm.joints:
        lk = j.link
        m = lk.mass
        cx, cy, cz = lk.com
        ixx, iyy, izz, ixy, ixz, iyz = lk.inertia
        c2 = cx * cx + cy * cy + cz * cz
        out += [m, m * cx, m * cy, m * cz,
                ixx + m * (c2 - cx * cx), ixy - m * cx * cy, iyy + m * (c2 - cy * cy),
                ixz - m * cx * cz, iyz - m * cy * cz, izz + m * (c2 - cz * cz),
                j.viscous_friction, j.coulomb_friction, j.rotor_inertia]
    return out


def link_of_theta(th) -> tuple[float, tuple, tuple]:
    """(mass, com, inertia about the COM as (ixx, iyy, izz, ixy, ixz, iyz)) from one joint's
    first ten theta entries (the inverse of theta_of; m must be > 0)."""
    m, mx, my, mz, ixx, ixy, iyy, ixz, iyz, izz = (float(x) for x in th[:10])
    cx, cy, cz = mx / m, my / m, mz / m
    c2 = cx * cx + cy * cy + cz * cz
    return m, (cx, cy, cz), (ixx - m * (c2 - cx * cx), iyy - m * (c2 - cy * cy),
                             izz - m * (c2 - cz * cz), ixy + m * cx * cy, ixz + m * cx * cz,
                             iyz + m * cy * cz)


def regressor_sx(arm, q, qd, qdd, dh: bool = True):
    """(Y, theta): Y as an n x 13n SX in the joint symbols q, qd, qdd (lists of SX
    scalars), theta the SX symbol it multiplies."""
    n = arm.n
    th = ca.SX.sym("theta", N_PER_JOINT * n)
    rec = Recursive(arm, q, qd, qdd, None, dh=dh)
    links, Dv, Cr, Ia = [], [], [], []
    for i in range(n):
        t = [th[N_PER_JOINT * i + k] for k in range(N_PER_JOINT)]
        m, mx, my, mz, ixx, ixy, iyy, ixz, iyz, izz, dv, cr, ia = t
        A = rec.A[i]
        At = transpose(A)
        h = mv(At, [mx, my, mz])
        Io = mm(mm(At, [[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]), A)
        links.append(Link(m, h, Io))
        Dv.append(dv)
        Cr.append(cr)
        Ia.append(ia)
    rec.links, rec.Ia = links, Ia
    tau = rec.rnea(qd, qdd, gravity=True)
    out = []
    for i in range(n):
        if arm.coulomb_model == "tanh":
            coul = ca.tanh(qd[i] * (1.0 / arm.tanh_velocity))
        else:
            coul = ca.sign(qd[i])
        out.append(tau[i] + Dv[i] * qd[i] + Cr[i] * coul)
    Y = ca.jacobian(ca.vertcat(*out), th)
    if ca.depends_on(Y, th):      # pragma: no cover - tau is linear in theta
        raise AssertionError("regressor depends on theta: tau is not linear in it")
    return Y, th


def regressor_function(arm) -> ca.Function:
    """A CasADi Function Y(q, qd, qdd) -> n x 13n, for numeric use (identification); map
    it over samples with `.map(N)`."""
    n = arm.n
    q, qd, qdd = (ca.SX.sym(s, n) for s in ("q", "qd", "qdd"))
    Y, _ = regressor_sx(arm, [q[i] for i in range(n)], [qd[i] for i in range(n)],
                        [qdd[i] for i in range(n)])
    return ca.Function("regressor", [q, qd, qdd], [Y], ["q", "qd", "qdd"], ["Y"])
