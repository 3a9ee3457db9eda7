"""SX arithmetic that folds constants, for the recursive formulation (derive/recursive.py).

Constants are Python floats; every sum and product of the recursive pass goes through
`fadd`/`fmul` (and the vector and 3x3 helpers built on them), which fold float constants,
drop additions of 0 and never multiply by 0 or +-1 (SYMORO/ROBOTRAN-style), so a constant
transform costs only what its non-trivial entries cost. Vectors are 3-lists, matrices
nested 3x3 lists (row-major), entries SX or float.
"""
from __future__ import annotations

import math

#: entries within this of 0 or +-1 in a constant rotation are snapped (cos(pi/2) = 6e-17)
SNAP = 1e-14


# ------------------------------------------------------------ scalar algebra with folding
def is_num(x) -> bool:
    return isinstance(x, (int, float))


def fadd(a, b):
    if is_num(a) and is_num(b):
        return float(a + b)
    if is_num(a) and a == 0:
        return b
    if is_num(b) and b == 0:
        return a
    return a + b


def fsub(a, b):
    if is_num(a) and is_num(b):
        return float(a - b)
    if is_num(b) and b == 0:
        return a
    if is_num(a) and a == 0:
        return -b
    return a - b


def fmul(a, b):
    if is_num(a) and is_num(b):
        return float(a * b)
    if is_num(a):
        a, b = b, a
    if is_num(b):
        if b == 0:
            return 0.0
        if b == 1:
            return a
        if b == -1:
            return -a
    return a * b


def fsum(xs):
    out = 0.0
    for x in xs:
        out = fadd(out, x)
    return out


def fdot(u, v):
    return fsum(fmul(a, b) for a, b in zip(u, v))


def vadd(u, v):
    return [fadd(a, b) for a, b in zip(u, v)]


def vsub(u, v):
    return [fsub(a, b) for a, b in zip(u, v)]


def vscale(k, u):
    return [fmul(k, a) for a in u]


def cross(a, b):
    return [fsub(fmul(a[1], b[2]), fmul(a[2], b[1])),
            fsub(fmul(a[2], b[0]), fmul(a[0], b[2])),
            fsub(fmul(a[0], b[1]), fmul(a[1], b[0]))]


def mv(A, x):
    return [fdot(row, x) for row in A]


def mtv(A, x):
    return [fdot([A[r][c] for r in range(3)], x) for c in range(3)]


def mm(A, B):
    return [[fdot(A[r], [B[k][c] for k in range(3)]) for c in range(3)] for r in range(3)]


def transpose(A):
    return [[A[c][r] for c in range(3)] for r in range(3)]


def snap(x: float) -> float:
    for t in (0.0, 1.0, -1.0):
        if abs(x - t) < SNAP:
            return t
    return x


def axis_frame(axis) -> list:
    """A constant rotation A with A e_z = axis (unit). Signed permutations for axes along
    a coordinate axis; otherwise the rotation about e_z x axis by the angle between them."""
    a = [float(v) for v in axis]
    for k in range(3):
        # a coordinate axis only when the two OTHER components are rounding: |a[k]| is
        # within eps^2/2 of 1 for a tilt eps, so testing it would snap a 4e-8 rad tilt
        if all(abs(a[m]) < SNAP for m in range(3) if m != k):
            s = 1.0 if a[k] > 0 else -1.0
            if k == 2:
                return [[1.0, 0.0, 0.0], [0.0, s, 0.0], [0.0, 0.0, s]]
            if k == 0:    # x' = -s z... columns: A e_x, A e_y, A e_z = s e_x
                return [[0.0, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, 0.0]]
            return [[1.0, 0.0, 0.0], [0.0, 0.0, s], [0.0, -s, 0.0]]
    # Rodrigues: rotate e_z onto a about k = e_z x a / |e_z x a|
    kx, ky = -a[1], a[0]
    sn = math.hypot(kx, ky)
    cs = a[2]
    kx, ky = kx / sn, ky / sn
    K = [[0.0, 0.0, ky], [0.0, 0.0, -kx], [-ky, kx, 0.0]]
    K2 = [[sum(K[r][m] * K[m][c] for m in range(3)) for c in range(3)] for r in range(3)]
    return [[(1.0 if r == c else 0.0) + sn * K[r][c] + (1.0 - cs) * K2[r][c] for c in range(3)]
            for r in range(3)]


def fmm(A, B):
    return [[sum(A[r][k] * B[k][c] for k in range(3)) for c in range(3)] for r in range(3)]


def fmtv(A, x):
    return [sum(A[r][c] * x[r] for r in range(3)) for c in range(3)]


def rz(t: float) -> list:
    c, s = math.cos(t), math.sin(t)
    return [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]


def is_signed_permutation(R) -> bool:
    return all(abs(x) < SNAP or abs(abs(x) - 1.0) < SNAP for row in R for x in row)


# The articulated-body algorithm is generated (and compared with LDL^T of the CRBA result)
# from this many joints: below it, CRBA + LDL^T cost fewer operations on every arm measured
# (tachi_dd3 193 vs 221, UR5 904 vs 1121, Panda 1563 vs 1722, random 7 joints 2717 vs 3351,
# random 10 joints 4916 vs 5150; random 12 joints 6737 vs 6360).
