"""The arm's frames at a numeric configuration (numpy): joint frames, axes and the tool point.

The same conventions as the symbolic kinematics (derive.kinematics): each joint frame is its
parent's moved by origin_xyz, rotated by origin_rpy (derive.inertia.rpy_matrix) and then by
q[i] about `axis`. Used where a plain number is wanted (identification, drawing the arm), not
by the generated code.
"""
from __future__ import annotations

import math

import numpy as np

from .inertia import rpy_matrix


def axis_rotation(axis, q) -> np.ndarray:
    """Rodrigues: the rotation by q (rad) about the unit vector `axis`."""
    a = np.asarray(axis, float)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(q) * K + (1 - math.cos(q)) * (K @ K)


def joint_frames(arm, q) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per joint: (R_i, o_i, z_i), base frame: link i's axes (3x3, columns), its origin (m)
    and the joint axis (unit), at joint angles q (rad)."""
    R = np.eye(3)
    p = np.zeros(3)
    out = []
    for i, j in enumerate(arm.joints):
        p = p + R @ np.asarray(j.origin_xyz, float)
        Rj = R @ np.asarray(rpy_matrix(j.origin_rpy), float)
        z = Rj @ np.asarray(j.axis, float)
        R = Rj @ axis_rotation(j.axis, q[i])
        out.append((R, p.copy(), z))
    return out


def tool_point(arm, q) -> np.ndarray:
    """The end-effector point (m, base frame)."""
    R, p, _ = joint_frames(arm, q)[-1]
    return p + R @ np.asarray(arm.ee_point, float)
