"""Exact trigonometric polynomials in the joint angles (SymPy polynomial rings).

Every kinematic and dynamic quantity of a revolute chain is a polynomial in
s_i = sin(q_i), c_i = cos(q_i), the joint rates and accelerations (and, in
symbolic-parameter mode, the inertial parameters). We compute in the ring
QQ[s_0, c_0, ..., qd_.., qdd_.., params] and reduce modulo s_i^2 + c_i^2 - 1
after every product. The reduced form is canonical (degree <= 1 in each s_i),
so identities such as sin^2 + cos^2 = 1 are applied exactly, without any call
to `simplify`, and quantities that do not depend on an angle (I[0][0] does not
depend on q0) come out free of it. Arm-file floats enter as exact rationals,
so the result does not depend on evaluation order: regeneration is
deterministic.
"""
from __future__ import annotations

from fractions import Fraction

import sympy as sp
from sympy.polys.domains import QQ
from sympy.polys.orderings import lex
from sympy.polys.rings import ring

_ZERO_TOL = 1e-14


def exact(x: float):
    """A float from the arm file as an exact rational; |x| < 1e-14 becomes 0, near-integers exact.

    The rational is the shortest decimal that round-trips to x (Fraction(repr(x))), i.e. the
    number as the arm file writes it: 0.4 * 0.576 is then exactly 0.2304, where the binary
    value of each factor would print as 0.23040000000000002."""
    if abs(x) < _ZERO_TOL:
        return QQ(0)
    r = round(x)
    if abs(x - r) <= _ZERO_TOL * max(1.0, abs(x)):
        return QQ(int(r))
    f = Fraction(repr(float(x)))
    return QQ(f.numerator, f.denominator)


class TrigRing:
    """The polynomial ring for an n-joint chain, with optional extra generators."""

    def __init__(self, n: int, extra: list[str] = ()):
        self.n = n
        names = []
        for i in range(n):
            names += [f"s{i}", f"c{i}"]
        names += [f"qd{i}" for i in range(n)] + [f"qdd{i}" for i in range(n)] + list(extra)
        self.names = names
        self.R, *gens = ring(",".join(names), QQ, lex)
        self.s = gens[0:2 * n:2]
        self.c = gens[1:2 * n:2]
        self.qd = gens[2 * n:3 * n]
        self.qdd = gens[3 * n:4 * n]
        self.extra = gens[4 * n:]
        self._G = [self.s[i] ** 2 + self.c[i] ** 2 - 1 for i in range(n)]

    # -- arithmetic helpers --------------------------------------------------------

    def num(self, x: float):
        return self.R(exact(x))

    def reduce(self, p):
        """Canonical form modulo s_i^2 + c_i^2 = 1."""
        if not hasattr(p, "rem"):
            return self.R(p)
        return p.rem(self._G)

    def dot(self, u, v):
        return self.reduce(sum((a * b for a, b in zip(u, v)), self.R(0)))

    def matvec(self, M, v):
        return [self.dot(row, v) for row in M]

    def matmul(self, A, B):
        cols = list(zip(*B))
        return [[self.dot(row, col) for col in cols] for row in A]

    @staticmethod
    def transpose(A):
        return [list(r) for r in zip(*A)]

    def diff_q(self, p, i: int):
        """Partial derivative by the joint angle q_i: d/dq s_i = c_i, d/dq c_i = -s_i."""
        s, c = self.s[i], self.c[i]
        return self.reduce(p.diff(s) * c - p.diff(c) * s)



    @staticmethod
    def constant_value(p) -> float:
        """The float value of a constant polynomial (raises if it is not constant)."""
        if not p.is_ground:
            raise ValueError(f"not a constant: {p}")
        return float(p.LC) if p else 0.0

    # -- conversion --------------------------------------------------------------
    def sympy_symbols(self, q, qd, qdd, extra=()):
        """Map generator index -> SymPy expression (sin(q_i), cos(q_i), qd_i, ...)."""
        m = []
        for i in range(self.n):
            m += [sp.sin(q[i]), sp.cos(q[i])]
        return m + list(qd) + list(qdd) + list(extra)

    def to_sympy(self, p, symbols) -> sp.Expr:
        """Sum of monomials as a SymPy expression (floats for the coefficients)."""
        terms = []
        for monom, coeff in sorted(p.terms()):
            t = sp.Float(float(coeff), 17) if coeff.denominator != 1 else sp.Integer(int(coeff))
            for e, sym in zip(monom, symbols):
                if e:
                    t = t * sym ** e
            terms.append(t)
        return sp.Add(*terms)
