"""A link's inertial parameters and the rotation convention: the one owner of every conversion.

Forms of one link's rigid-body parameters (SI; link-frame axes, the link frame being the
joint frame of the arm file):

  com form (the arm file):     mass m (kg), centre of mass c (3, m), inertia about the COM
                               I_c as a 6-tuple (ixx, iyy, izz, ixy, ixz, iyz) (kg m^2)
  origin form (linear in the   m, first moments h = m c (kg m), inertia about the link-frame
  dynamics):                   origin I_o (6-tuple, the same order)
  dynamic (Pinocchio's order): [m, hx, hy, hz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz] about the origin
                               (pinocchio.Inertia.toDynamicParameters)
  pseudo-inertia J (4x4):      [[Sigma, h], [h^T, m]], Sigma = tr(I_o)/2 1 - I_o; J > 0 exactly
                               when m > 0 and I_c is positive definite with the triangle
                               inequality (Wensing, Kim & Slotine 2017)
  log-Cholesky (10 numbers):   (alpha, d1, d2, d3, s12, s23, s13, t1, t2, t3), J = U U^T with
                               U = e^alpha [[e^d1, s12, s13, t1], [0, e^d2, s23, t2],
                               [0, 0, e^d3, t3], [0, 0, 0, 1]] (Rucker & Wensing 2022): any
                               10 real numbers are a physically consistent body

The per-link parameter vectors of the model (13: com form, then Dv, Cr, Ia) and of
identification (13: origin form, then Dv, Cr, Ia) share one layout, `LinkVector`, with named
views instead of raw offsets. Rotations are row-major 3x3 lists or arrays; `rpy_matrix` is
the URDF fixed-axis roll-pitch-yaw convention used everywhere.
"""
from __future__ import annotations

import math

import numpy as np

INERTIA_ORDER = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")


class LinkVector:
    """Layout of the 13 parameters per link: [m, 3 first (c or h), 6 inertia (INERTIA_ORDER),
    Dv, Cr, Ia]. `LinkVector.block(i)` is link i's slice of an arm's vector."""
    SIZE = 13
    MASS = 0
    FIRST = slice(1, 4)          # c (com form) or h = m c (origin form)
    INERTIA = slice(4, 10)       # I_c or I_o, INERTIA_ORDER
    RIGID = slice(0, 10)         # the 10 rigid-body parameters
    DV, CR, IA = 10, 11, 12      # viscous, Coulomb friction, rotor inertia
    COM_NAMES = ("m", "cx", "cy", "cz", "ixx", "iyy", "izz", "ixy", "ixz", "iyz", "Dv", "Cr", "Ia")
    ORIGIN_NAMES = ("m", "hx", "hy", "hz", "Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz",
                    "Dv", "Cr", "Ia")

    @staticmethod
    def block(i: int) -> slice:
        return slice(LinkVector.SIZE * i, LinkVector.SIZE * (i + 1))

    @staticmethod
    def index(i: int, offset: int) -> int:
        """Index of link i's parameter `offset` (e.g. LinkVector.DV) in an arm's vector."""
        return LinkVector.SIZE * i + offset


def matrix(i6) -> np.ndarray:
    """The symmetric 3x3 of a 6-tuple in INERTIA_ORDER."""
    xx, yy, zz, xy, xz, yz = (float(v) for v in i6)
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def six(I3) -> tuple:
    """The 6-tuple (INERTIA_ORDER) of a symmetric 3x3 (its upper triangle)."""
    I3 = np.asarray(I3, float)
    return (float(I3[0, 0]), float(I3[1, 1]), float(I3[2, 2]),
            float(I3[0, 1]), float(I3[0, 2]), float(I3[1, 2]))


def parallel_axis(i6, m, d) -> tuple:
    """Inertia about a point at offset -d from the COM: I + m (|d|^2 1 - d d^T) (Steiner),
    with d the COM's position relative to that point."""
    d = np.asarray(d, float)
    return six(matrix(i6) + m * (d @ d * np.eye(3) - np.outer(d, d)))


def rotated(i6, R) -> tuple:
    """The inertia expressed in another frame: R I R^T (R: this frame's axes in that one)."""
    R = np.asarray(R, float)
    return six(R @ matrix(i6) @ R.T)


def com_to_origin(m, c, ic6):
    """(m, h, I_o) from the com form (m, c, I_c)."""
    c = np.asarray(c, float)
    return float(m), tuple(float(m) * c), parallel_axis(ic6, m, c)


def origin_to_com(m, h, io6):
    """(m, c, I_c) from the origin form; a massless link has c = 0 and I_c = I_o."""
    m = float(m)
    c = np.asarray(h, float) / m if m > 0 else np.zeros(3)
    return m, tuple(float(x) for x in c), six(matrix(io6) - m * (c @ c * np.eye(3) - np.outer(c, c)))


def to_dynamic(m, h, io6) -> np.ndarray:
    """Pinocchio's dynamic-parameter order [m, hx, hy, hz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]."""
    xx, yy, zz, xy, xz, yz = io6
    return np.array([m, *h, xx, xy, yy, xz, yz, zz], float)


def from_dynamic(pi10):
    """(m, h, I_o) from Pinocchio's dynamic parameters."""
    m, hx, hy, hz, xx, xy, yy, xz, yz, zz = (float(v) for v in pi10)
    return m, (hx, hy, hz), (xx, yy, zz, xy, xz, yz)


def pseudo_inertia(m, h, io6) -> np.ndarray:
    """The 4x4 pseudo-inertia of the origin form."""
    Io = matrix(io6)
    J = np.zeros((4, 4))
    J[:3, :3] = 0.5 * np.trace(Io) * np.eye(3) - Io
    J[:3, 3] = J[3, :3] = h
    J[3, 3] = m
    return J


def from_pseudo_inertia(J):
    """(m, h, I_o) of a 4x4 pseudo-inertia."""
    J = np.asarray(J, float)
    S = J[:3, :3]
    return float(J[3, 3]), tuple(float(x) for x in J[:3, 3]), six(np.trace(S) * np.eye(3) - S)


def log_cholesky_factor(theta10) -> np.ndarray:
    """U (4x4 upper triangular) of the log-Cholesky parameters; J = U U^T."""
    a, d1, d2, d3, s12, s23, s13, t1, t2, t3 = (float(v) for v in theta10)
    U = np.array([[math.exp(d1), s12, s13, t1], [0.0, math.exp(d2), s23, t2],
                  [0.0, 0.0, math.exp(d3), t3], [0.0, 0.0, 0.0, 1.0]])
    return math.exp(a) * U


def from_log_cholesky(theta10):
    """(m, h, I_o) of log-Cholesky parameters (always physically consistent)."""
    U = log_cholesky_factor(theta10)
    return from_pseudo_inertia(U @ U.T)


def to_log_cholesky(m, h, io6) -> np.ndarray:
    """Log-Cholesky parameters of a consistent body (ValueError unless J > 0)."""
    J = pseudo_inertia(m, h, io6)
    # J = U U^T with U upper triangular: the Cholesky factor of J with rows and columns reversed
    P = np.eye(4)[::-1]
    try:
        L = np.linalg.cholesky(P @ J @ P)
    except np.linalg.LinAlgError:
        raise ValueError("the pseudo-inertia is not positive definite (mass <= 0, or the "
                         "inertia about the COM breaks positive definiteness or the triangle "
                         "inequality)") from None
    U = P @ L @ P
    a = math.log(U[3, 3])
    U = U / U[3, 3]
    return np.array([a, math.log(U[0, 0]), math.log(U[1, 1]), math.log(U[2, 2]),
                     U[0, 1], U[1, 2], U[0, 2], U[0, 3], U[1, 3], U[2, 3]])


def rpy_matrix(rpy) -> list[list[float]]:
    """Rotation Rz(yaw) Ry(pitch) Rx(roll) of (roll, pitch, yaw) in rad (URDF fixed axes),
    row-major floats."""
    r, p, y = rpy
    cr, sr, cp, sp_, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                               math.cos(y), math.sin(y))
    return [[cy * cp, cy * sp_ * sr - sy * cr, cy * sp_ * cr + sy * sr],
            [sy * cp, sy * sp_ * sr + cy * cr, sy * sp_ * cr - cy * sr],
            [-sp_, cp * sr, cp * cr]]


def matrix_rpy(R) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of a rotation matrix: the inverse of rpy_matrix, accurate to rounding also at and near pitch = +-pi/2.

    Yaw from the first column, then roll and pitch from Rz(-y) R = Ry(p) Rx(r), whose
    entries used here have magnitude ~1 (at gimbal lock yaw = 0 and roll takes all)."""
    R = np.asarray(R, float)
    y = math.atan2(R[1, 0], R[0, 0]) if math.hypot(R[1, 0], R[0, 0]) > 1e-12 else 0.0
    cy, sy = math.cos(y), math.sin(y)
    Rp = np.array([[cy, sy, 0.0], [-sy, cy, 0.0], [0.0, 0.0, 1.0]]) @ R
    p = math.atan2(-Rp[2, 0], Rp[0, 0])
    r = math.atan2(-Rp[1, 2], Rp[1, 1])
    return (r + 0.0, p + 0.0, y + 0.0)        # + 0.0: no negative zeros
