"""Small linear algebra on CasADi SX scalars, for the expression set (lists of rows).

Vectors are lists of SX scalars (or floats); matrices are lists of rows; flat matrices are
row-major. Nothing here forms a product with a structural zero beyond what CasADi folds.
"""
from __future__ import annotations

import casadi as ca


def vec(xs) -> ca.SX:
    """A column SX of scalars (SX or float constants)."""
    return ca.vertcat(*[x if isinstance(x, ca.SX) else ca.SX(x) for x in xs]) if xs \
        else ca.SX(0, 1)

def mat(flat, rows, cols):
    """Row-major flat list of SX -> list of rows."""
    return [[flat[r * cols + c] for c in range(cols)] for r in range(rows)]

def mv(A, x):
    """A x for A given as rows."""
    return [sum((a * b for a, b in zip(row, x)), ca.SX(0)) for row in A]

def mtv(A, x):
    """A^T x for A given as rows."""
    cols = len(A[0])
    return [sum((A[r][c] * x[r] for r in range(len(A))), ca.SX(0)) for c in range(cols)]

def solve_spd(A, b):
    """Solve A x = b for symmetric positive definite A (unrolled LDL^T, no pivoting)."""
    n = len(b)
    L = [[None] * n for _ in range(n)]
    D = [None] * n
    for j in range(n):
        d = A[j][j] - sum((L[j][k] * L[j][k] * D[k] for k in range(j)), ca.SX(0))
        D[j] = d
        for i in range(j + 1, n):
            L[i][j] = (A[i][j] - sum((L[i][k] * L[j][k] * D[k] for k in range(j)),
                                     ca.SX(0))) / d
    y = [None] * n
    for i in range(n):
        y[i] = b[i] - sum((L[i][k] * y[k] for k in range(i)), ca.SX(0))
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = y[i] / D[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)), ca.SX(0))
    return x

def det(A):
    """Determinant of a small square matrix (list of rows) by cofactor expansion; used on
    the Gram matrix J J^T, which is only semi-definite (singular at a singularity)."""
    n = len(A)
    if n == 1:
        return A[0][0]
    if n == 2:
        return A[0][0] * A[1][1] - A[0][1] * A[1][0]
    if n == 3:
        return (A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1])
                - A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0])
                + A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]))
    return sum(((-1) ** c) * A[0][c] * det([row[:c] + row[c + 1:] for row in A[1:]])
               for c in range(n))
