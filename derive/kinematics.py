"""Forward kinematics of a serial revolute chain, as exact trigonometric polynomials.

Conventions: R[i] is the 3x3 rotation (row-major nested lists) taking link i's
frame to the base frame; o[i] is joint i's origin and z[i] its unit axis, both
in the base frame (m). The base frame is the arm file's world frame (z up for
the example arms). Joint i's frame is its parent's frame moved by
origin_xyz / origin_rpy (URDF fixed-axis roll-pitch-yaw) and then rotated by
q[i] about `axis`; link i lives in that frame.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .armfile import Arm, rpy_matrix  # noqa: F401 (rpy_matrix: re-exported)
from .trigpoly import TrigRing


def axis_rotation(T: TrigRing, axis, i: int):
    """Rodrigues rotation about a unit axis (floats) by q_i: I + s K + (1 - c) K^2."""
    a = [T.num(v) for v in axis]
    s, c = T.s[i], T.c[i]
    K = [[T.R(0), -a[2], a[1]], [a[2], T.R(0), -a[0]], [-a[1], a[0], T.R(0)]]
    K2 = T.matmul(K, K)
    return [[T.reduce((1 if r == k else 0) + s * K[r][k] + (1 - c) * K2[r][k]) for k in range(3)]
            for r in range(3)]


@dataclass
class Kinematics:
    R: list      # per link, 3x3 rotation link -> base
    o: list      # per joint, origin in the base frame
    z: list      # per joint, unit axis in the base frame
    ee: list     # end-effector point in the base frame


def forward_kinematics(arm: Arm, T: TrigRing) -> Kinematics:
    R = [[T.R(1 if r == k else 0) for k in range(3)] for r in range(3)]
    p = [T.R(0)] * 3
    Rs, os_, zs = [], [], []
    for i, j in enumerate(arm.joints):
        p = [T.reduce(a + b) for a, b in zip(p, T.matvec(R, [T.num(v) for v in j.origin_xyz]))]
        Rj = T.matmul(R, [[T.num(v) for v in row] for row in rpy_matrix(j.origin_rpy)])
        zs.append(T.matvec(Rj, [T.num(v) for v in j.axis]))
        R = T.matmul(Rj, axis_rotation(T, j.axis, i))
        Rs.append(R)
        os_.append(p)
    ee = [T.reduce(a + b) for a, b in zip(p, T.matvec(R, [T.num(v) for v in arm.ee_point]))]
    return Kinematics(R=Rs, o=os_, z=zs, ee=ee)
