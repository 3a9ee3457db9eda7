"""Trigonometric polynomials -> CasADi SX, evaluated by a greedy multivariate Horner scheme.

The Horner form factors out, at each level, the generator that occurs in the
most terms, so shared monomial prefixes (c1*c2, s1*s2, ...) are multiplied
once. Identical sub-polynomials are memoised, and CasADi's `cse` later merges
structurally equal nodes across all outputs of a generated function.
"""
from __future__ import annotations

import casadi as ca


class PolyToSX:
    """Converter bound to one ring and one list of generator values (SX scalars)."""

    def __init__(self, gens: list):
        self.gens = gens
        self._memo: dict = {}

    def __call__(self, poly) -> ca.SX:
        terms = tuple(sorted(poly.terms())) if hasattr(poly, "terms") else ()
        if not terms:
            return ca.SX(float(poly) if not hasattr(poly, "terms") else 0.0)
        return self._horner(terms)

    def _horner(self, terms) -> ca.SX:
        key = terms
        hit = self._memo.get(key)
        if hit is not None:
            return hit
        nvar = len(terms[0][0])
        counts = [0] * nvar
        for monom, _ in terms:
            for v, e in enumerate(monom):
                if e:
                    counts[v] += 1
        best = max(range(nvar), key=lambda v: (counts[v], -v))
        content = self._content(terms) if len(terms) > 1 else None
        if content is not None:
            k, scaled = content
            out = self._horner(scaled)
            out = -out if k == -1 else ca.SX(float(k)) * out
        elif counts[best] == 0:           # a constant
            assert len(terms) == 1
            out = ca.SX(float(terms[0][1]))
        elif len(terms) == 1 and sum(1 for e in terms[0][0] if e) == 1 \
                and terms[0][0][best] == 1 and terms[0][1] == 1:
            out = self.gens[best]
        else:
            with_v, rest = [], []
            for monom, coeff in terms:
                if monom[best]:
                    m = list(monom)
                    m[best] -= 1
                    with_v.append((tuple(m), coeff))
                else:
                    rest.append((monom, coeff))
            inner = self._horner(tuple(sorted(with_v)))
            out = self.gens[best] * inner
            if rest:
                out = self._horner(tuple(sorted(rest))) + out
        self._memo[key] = out
        return out

    @staticmethod
    def _content(terms):
        """Factor a common coefficient k out of a sum when the cofactors become small
        integers (|c/k| <= 16), e.g. 0.35 a - 0.35 b + 0.7 c = 0.35 (a - b + 2 c)."""
        coeffs = [c for _, c in terms]
        k = min(coeffs, key=lambda c: (abs(c), c))
        if all(c < 0 for c in coeffs):
            k = -abs(k)
        else:
            k = abs(k)
        if k == 1:
            return None
        ratios = [c / k for c in coeffs]
        if not all(r.denominator == 1 and abs(r) <= 16 for r in ratios):
            if all(c < 0 for c in coeffs):
                return -1, tuple((m, -c) for m, c in terms)
            return None
        return k, tuple((m, r) for (m, _), r in zip(terms, ratios))
