"""Tiny dense linear algebra on flat row-major lists (pure Python, for n <= 6).

Used by tuning and configuration code; the Cholesky functions (allocation-free, in place)
also inside the control step (the null-space posture, the apparent inertia).
"""
from __future__ import annotations

import math

from .errors import RuntimeConfigError


def cholesky_in_place(A, n) -> bool:
    """In-place Cholesky A = L L^T (L in the lower triangle) of a flat row-major n x n,
    allocation-free (used in the control step); False, A partly overwritten, if A is not
    positive definite (or not finite)."""
    for j in range(n):
        d = A[n * j + j]
        for k in range(j):
            d -= A[n * j + k] * A[n * j + k]
        if not d > 0.0 or d - d != 0.0:
            return False
        d = math.sqrt(d)
        A[n * j + j] = d
        for r in range(j + 1, n):
            x = A[n * r + j]
            for k in range(j):
                x -= A[n * r + k] * A[n * j + k]
            A[n * r + j] = x / d
    return True


def cholesky_solve(L, n, b, out):
    """out = (L L^T)^-1 b for a factor from cholesky_in_place (b and out may be the same list)."""
    for r in range(n):
        x = b[r]
        for k in range(r):
            x -= L[n * r + k] * out[k]
        out[r] = x / L[n * r + r]
    for r in reversed(range(n)):
        x = out[r]
        for k in range(r + 1, n):
            x -= L[n * k + r] * out[k]
        out[r] = x / L[n * r + r]


def forward_solve(L, n, b, out, b0=0):
    """out = L^-1 b[b0:b0 + n] (forward substitution, no slice made) for a factor from
    cholesky_in_place."""
    for r in range(n):
        x = b[b0 + r]
        for k in range(r):
            x -= L[n * r + k] * out[k]
        out[r] = x / L[n * r + r]


def as_matrix(name, value, n=None):
    """(flat row-major list, n) from a scalar, n diagonal values, n*n values or nested rows.

    A scalar gives a 1x1 matrix, or s*I when n is given."""
    try:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            m = 1 if n is None else n
            out = [float(value) if r == c else 0.0 for r in range(m) for c in range(m)]
            return _finite(name, out, value), m
        rows = list(value)
        if rows and all(hasattr(r, "__len__") for r in rows):
            m = len(rows)
            out = [float(x) for r in rows for x in r]
            if len(out) != m * m or any(len(r) != m for r in rows):
                raise ValueError
        else:
            vals = [float(x) for x in rows]
            k = len(vals)
            r = int(round(math.sqrt(k)))
            if n is not None and k == n:
                m = n
                out = [vals[i] if i == j else 0.0 for i in range(m) for j in range(m)]
            elif n is not None and k == n * n:
                m = n
                out = vals
            elif n is None and r * r == k and k > 1 and k != 3:
                m = r
                out = vals
            elif n is None and k >= 1:
                m = k
                out = [vals[i] if i == j else 0.0 for i in range(m) for j in range(m)]
            else:
                raise ValueError
    except (TypeError, ValueError):
        shape = f"{n} diagonal values or {n * n} row-major values" if n else "a matrix"
        raise RuntimeConfigError(f"{name} must be a scalar, {shape} or nested rows; got {value!r}") from None
    if n is not None and m != n:
        raise RuntimeConfigError(f"{name} must be {n}x{n}, got {m}x{m}")
    return _finite(name, out, value), m


def as_vector(name, v, n, broadcast=False):
    """n finite floats from a sequence (or, with broadcast, a scalar repeated n times)."""
    if broadcast and isinstance(v, (int, float)) and not isinstance(v, bool):
        v = [v] * n
    try:
        out = [float(x) for x in v]
    except (TypeError, ValueError):
        raise RuntimeConfigError(f"{name} must be {n} numbers, got {v!r}") from None
    if len(out) != n or not all(math.isfinite(x) for x in out):
        raise RuntimeConfigError(f"{name} must be {n} finite numbers, got {v!r}")
    return out


def _finite(name, out, value):
    if not all(math.isfinite(x) for x in out):
        raise RuntimeConfigError(f"{name} must be finite, got {value!r}")
    return out


def is_diagonal(A, n):
    return all(A[n * r + c] == 0.0 for r in range(n) for c in range(n) if r != c)


def diag(A, n):
    return [A[n * i + i] for i in range(n)]


def matmul(A, B, n):
    return [sum(A[n * r + k] * B[n * k + c] for k in range(n)) for r in range(n) for c in range(n)]


def matvec(A, x, n):
    return [sum(A[n * r + k] * x[k] for k in range(n)) for r in range(n)]


def add(A, B):
    return [a + b for a, b in zip(A, B)]


def sub(A, B):
    return [a - b for a, b in zip(A, B)]


def scale(A, s):
    return [s * a for a in A]


def transpose(A, n):
    return [A[n * c + r] for r in range(n) for c in range(n)]


def identity(n):
    return [1.0 if r == c else 0.0 for r in range(n) for c in range(n)]


def inverse(A, n, name="matrix"):
    """Gauss-Jordan with partial pivoting. Raises RuntimeConfigError when singular."""
    a = [list(A[n * r:n * r + n]) + [1.0 if r == c else 0.0 for c in range(n)] for r in range(n)]
    scale_ = max(abs(x) for x in A) or 1.0
    for col in range(n):
        piv = max(range(col, n), key=lambda r: abs(a[r][col]))
        if abs(a[piv][col]) <= 1e-14 * scale_:
            raise RuntimeConfigError(f"{name} is singular")
        a[col], a[piv] = a[piv], a[col]
        p = a[col][col]
        a[col] = [x / p for x in a[col]]
        for r in range(n):
            if r != col and a[r][col] != 0.0:
                f = a[r][col]
                a[r] = [x - f * y for x, y in zip(a[r], a[col])]
    return [a[r][n + c] for r in range(n) for c in range(n)]


def solve(A, b, n, name="matrix"):
    return matvec(inverse(A, n, name), b, n)


def symmetric_part(A, n):
    return [0.5 * (A[n * r + c] + A[n * c + r]) for r in range(n) for c in range(n)]


def is_symmetric(A, n, tol=1e-12):
    s = max((abs(x) for x in A), default=0.0) or 1.0
    return all(abs(A[n * r + c] - A[n * c + r]) <= tol * s for r in range(n) for c in range(n))


def sym_eig(A, n, tol=1e-15, max_sweeps=100):
    """Eigen-decomposition of a symmetric matrix (cyclic Jacobi): (eigenvalues, V) with
    A = V diag(w) V^T and V's columns the eigenvectors (flat row-major)."""
    a = [list(A[n * r:n * r + n]) for r in range(n)]
    v = [[1.0 if r == c else 0.0 for c in range(n)] for r in range(n)]
    for _ in range(max_sweeps):
        off = sum(a[r][c] ** 2 for r in range(n) for c in range(n) if r != c)
        diag_ = sum(a[r][r] ** 2 for r in range(n)) or 1.0
        if off <= tol * tol * diag_:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                if a[p][q] == 0.0:
                    continue
                theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q])
                t = math.copysign(1.0, theta) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):
                    akp, akq = a[k][p], a[k][q]
                    a[k][p] = c * akp - s * akq
                    a[k][q] = s * akp + c * akq
                for k in range(n):
                    apk, aqk = a[p][k], a[q][k]
                    a[p][k] = c * apk - s * aqk
                    a[q][k] = s * apk + c * aqk
                for k in range(n):
                    vkp, vkq = v[k][p], v[k][q]
                    v[k][p] = c * vkp - s * vkq
                    v[k][q] = s * vkp + c * vkq
    return [a[i][i] for i in range(n)], [v[r][c] for r in range(n) for c in range(n)]


def sym_func(A, n, f, name="matrix"):
    """f(A) for symmetric A through its eigen-decomposition."""
    w, V = sym_eig(symmetric_part(A, n), n)
    fw = [f(x) for x in w]
    return [sum(V[n * r + k] * fw[k] * V[n * c + k] for k in range(n)) for r in range(n) for c in range(n)]


def sqrt_spd(A, n, name="matrix"):
    w, _ = sym_eig(symmetric_part(A, n), n)
    if min(w) < -1e-12 * max(1.0, max(abs(x) for x in w)):
        raise RuntimeConfigError(f"{name} must be positive semi-definite (eigenvalues {w})")
    return sym_func(A, n, lambda x: math.sqrt(max(x, 0.0)), name)


def eigvals_general(A, n):
    """Eigenvalues of a general real matrix as complex numbers (roots of det(sI - A))."""
    return poly_roots(charpoly(A, n))


def det_poly_matrix(P, n):
    """det of an n x n matrix whose entries are polynomials (coefficient lists, lowest first)."""
    from itertools import permutations
    deg = max(len(p) for p in P) * n
    total = [0.0] * deg
    for perm in permutations(range(n)):
        sign = _perm_sign(perm)
        term = [1.0]
        for r, c in enumerate(perm):
            term = poly_mul(term, P[n * r + c])
        for i, x in enumerate(term):
            total[i] += sign * x
    while len(total) > 1 and total[-1] == 0.0:
        total.pop()
    return total


def charpoly(A, n):
    P = [[-A[n * r + c], 1.0] if r == c else [-A[n * r + c]] for r in range(n) for c in range(n)]
    return det_poly_matrix(P, n)


def _perm_sign(perm):
    perm = list(perm)
    sign = 1
    for i in range(len(perm)):
        while perm[i] != i:
            j = perm[i]
            perm[i], perm[j] = perm[j], perm[i]
            sign = -sign
    return sign


def poly_mul(a, b):
    out = [0.0] * (len(a) + len(b) - 1)
    for i, x in enumerate(a):
        if x != 0.0:
            for j, y in enumerate(b):
                out[i + j] += x * y
    return out


def poly_eval(c, z):
    """c lowest-order first."""
    acc = 0j
    for x in reversed(c):
        acc = acc * z + x
    return acc


def poly_roots(c, iters=500):
    """Roots of a polynomial (coefficients lowest order first), Aberth-Ehrlich iteration
    followed by Newton polishing. Returns a list of complex numbers."""
    c = list(c)
    while len(c) > 1 and abs(c[-1]) == 0.0:
        c.pop()
    deg = len(c) - 1
    if deg < 1:
        return []
    if deg == 1:
        return [complex(-c[0] / c[1])]
    if deg == 2:
        a, b, cc = c[2], c[1], c[0]
        disc = complex(b * b - 4 * a * cc) ** 0.5
        q = -0.5 * (b + (disc if b >= 0 else -disc))
        if q == 0:
            return [0j, 0j]
        return [q / a, cc / q]
    lead = c[-1]
    mon = [x / lead for x in c]
    dmon = [i * mon[i] for i in range(1, deg + 1)]
    radius = 1.0 + max(abs(x) for x in mon[:-1])
    z = [radius * 0.5 * complex(math.cos(2 * math.pi * k / deg + 0.4), math.sin(2 * math.pi * k / deg + 0.4))
         for k in range(deg)]
    for _ in range(iters):
        delta = 0.0
        for k in range(deg):
            zk = z[k]
            p = poly_eval(mon, zk)
            dp = poly_eval(dmon, zk)
            if p == 0:
                continue
            ratio = p / dp if dp != 0 else p
            s = sum(1.0 / (zk - z[j]) for j in range(deg) if j != k and zk != z[j])
            w = ratio / (1.0 - ratio * s)
            z[k] = zk - w
            delta = max(delta, abs(w) / max(1.0, abs(z[k])))
        if delta < 1e-15:
            break
    return z
