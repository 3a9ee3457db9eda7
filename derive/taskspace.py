"""Task coordinates: which spaces exist and the cylindrical frame.

cartesian   : X = (x, y, z) of the end-effector point, m, base frame.
cylindrical : X = (r, phi, z) about the line of joint 1's axis through joint 1's
              origin: r (m) the distance from that line, phi (rad) the angle from
              e1 (the base x axis made orthogonal to the axis, or base y if x is
              nearly parallel to it) towards e2 = a x e1, z (m) along the axis a.
              This is the paper's surface-following frame (Fig. 5). phi is the
              angle of atan2, in (-pi, pi]; generated impedance errors in phi are
              wrapped with remainder(phi - phi0, 2 pi).

The cartesian L, J = dL/dq and Jdot are derived on the exact polynomial model;
the cylindrical ones are composed from them by the chain rule (expressions).
"""
from __future__ import annotations

import math

ANGULAR_COMPONENTS = {"cartesian": (), "cylindrical": (1,)}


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
