"""Task coordinates: which spaces exist and the cylindrical frame.

cartesian   : X = (x, y, z) of the end-effector point, m, base frame.
cylindrical : X = (r, phi, z) about the line of joint 1's axis through joint 1's
              origin: r (m) the distance from that line, phi (rad) the angle from
              e1 (the base x axis made orthogonal to the axis, or base y if x is
              nearly parallel to it) towards e2 = a x e1, z (m) along the axis a.
              This is the paper's surface-following frame (Fig. 5). phi is the
              angle of atan2, in (-pi, pi]; generated impedance errors in phi are
              wrapped with remainder(phi - phi0, 2 pi).

pose        : X = (x, y, z, R) of the tool frame (the URDF tip link's frame: ee_point and
              ee_rpy in the last link frame): position (m, base frame) and rotation matrix
              R = R_0,tool (row-major 3x3 after the position in fk_pose). Velocities and
              accelerations are (v, w) and (a, dw): the tool point's linear velocity and
              classical acceleration and the frame's angular velocity and acceleration, all
              in base axes (Pinocchio's LOCAL_WORLD_ALIGNED); the 6 x n Jacobian has the
              linear rows on top. The orientation error is the rotation vector
              e_R = log(R R0^T) = R0 log(R0^T R), in base axes (log3 below), so the task
              wrench [f; m] is a base-frame force on the tool point and a moment.

The cartesian L, J = dL/dq and Jdot are derived on the exact polynomial model;
the cylindrical ones are composed from them by the chain rule (expressions).
"""
from __future__ import annotations

import math

ANGULAR_COMPONENTS = {"cartesian": (), "cylindrical": (1,), "pose": ()}
#: task dimension per space
TASK_DIM = {"cartesian": 3, "cylindrical": 3, "pose": 6}
#: log3 switches to the symmetric-part formula when cos(theta) < this (theta > ~2.86 rad)
LOG3_NEAR_PI_COS = -0.96



def cylinder_frame(arm):
    """(e1, e2, a, o) as float triples: the cylindrical frame in base coordinates, from
    joint 1's axis and origin (constant: they precede the first joint angle)."""
    from .kinematics import rpy_matrix
    R = rpy_matrix(arm.joints[0].origin_rpy)
    a = [sum(R[r][k] * arm.joints[0].axis[k] for k in range(3)) for r in range(3)]
    o = [float(x) for x in arm.joints[0].origin_xyz]
    ref = [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0]
    d = sum(r * x for r, x in zip(ref, a))
    e1 = [r - x * d for r, x in zip(ref, a)]
    nrm = math.sqrt(sum(x * x for x in e1))
    e1 = [x / nrm for x in e1]
    e2 = [a[1] * e1[2] - a[2] * e1[1], a[2] * e1[0] - a[0] * e1[2], a[0] * e1[1] - a[1] * e1[0]]
    return e1, e2, a, o


def _select(a_lt_b, x, y):
    """x where the comparison pair (a, b) has a < b, else y: if_else_zero(a < b, x) +
    if_else_zero(b <= a, y); exact (adds 0.0), and printed as ternaries (the branch not
    taken is never used, so a non-finite value there does not leak)."""
    import casadi as ca
    a, b = a_lt_b
    def ez(cond, v):
        return ca.SX.binary(ca.OP_IF_ELSE_ZERO, cond, v if isinstance(v, ca.SX) else ca.SX(v))
    return ez(a < b, x) + ez(b <= a, y)


def log3_sx(E):
    """The rotation vector of a rotation matrix E (3x3 rows of CasADi SX): theta * u with
    theta in [0, pi], E = exp([theta u]x). Robust everywhere, as Pinocchio's log3:

    * theta = atan2(|w|, c) with w = vee(E - E^T) / 2 = sin(theta) u, c = (tr E - 1) / 2
      clamped to [-1, 1] (accurate also where acos is not, at 0 and at pi);
    * regular branch: (theta / sin theta) w; theta / sin theta is the ratio of two
      accurate numbers down to the smallest |w| (at E = 1 exactly, 0 / 1e-300 = 0);
    * near pi (c < LOG3_NEAR_PI_COS), where w is too small to carry the direction:
      |u_i| = sqrt((E_ii - c) / (1 - c)) from the symmetric part, signed as w_i. At theta
      = pi to rounding, the rotation vector is +-pi u and its signs are as arbitrary as
      Pinocchio's.
    Every division and sqrt is guarded, so no branch ever computes an inf or NaN (the
    generated straight-line code evaluates both); only C99 / math functions are used."""
    import casadi as ca
    c = ca.fmin(ca.fmax(0.5 * (E[0][0] + E[1][1] + E[2][2] - 1.0), -1.0), 1.0)
    w = [0.5 * (E[2][1] - E[1][2]), 0.5 * (E[0][2] - E[2][0]), 0.5 * (E[1][0] - E[0][1])]
    s = ca.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    th = ca.atan2(s, c)
    k = th / ca.fmax(s, 1e-300)
    d = th / ca.fmax(1.0 - c, 0.5)            # 1 - c in [1.96, 2] on the near-pi branch
    near = [ca.copysign(ca.sqrt(ca.fmax((E[i][i] - c) * d, 0.0) * th), w[i]) for i in range(3)]
    return [_select((c, LOG3_NEAR_PI_COS), near[i], k * w[i]) for i in range(3)]
