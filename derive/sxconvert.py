"""Trigonometric polynomials -> CasADi SX, evaluated by a greedy multivariate Horner scheme.

Before evaluation, pairs of monomials that form an angle-sum identity are merged:
r*(c_a c_b - s_a s_b) -> r*c_(a+b) and r*(s_a c_b + c_a s_b) -> r*s_(a+b), where a, b
are joint angles or sums of them. For a vertically articulated arm this brings
back the familiar c23 = cos(q2 + q3) terms; each new angle costs 6 operations
(c_a c_b - s_a s_b, s_a c_b + c_a s_b), computed once per function.

The Horner form factors out, at each level, the generator that occurs in the
most terms, so shared monomial prefixes (c1*c2, s1*s2, ...) are multiplied
once. Identical sub-polynomials are memoised, and CasADi's `cse` later merges
structurally equal nodes across all outputs of a generated function.
"""
from __future__ import annotations

import casadi as ca


class PolyToSX:
    """Converter bound to one ring and one list of generator values (SX scalars).

    The first 2*n_angles generators must be s_0, c_0, s_1, c_1, ... (see TrigRing).
    """

    def __init__(self, gens: list, n_angles: int = 0, angle_sums: bool = True):
        self.gens = list(gens)
        self._memo: dict = {}
        self.angle_sums = angle_sums
        # angle (sorted tuple of joint indices) -> (index of its sin, index of its cos)
        self.angles = {(i,): (2 * i, 2 * i + 1) for i in range(n_angles)}

    def __call__(self, poly) -> ca.SX:
        if not hasattr(poly, "terms"):
            return ca.SX(float(poly))
        d = dict(poly.terms())
        if not d:
            return ca.SX(0.0)
        if self.angle_sums and len(self.angles) > 1:
            d = self._rewrite(d)
        nv = len(self.gens)
        terms = tuple(sorted((m + (0,) * (nv - len(m)), c) for m, c in d.items()))
        return self._horner(terms)

    # ------------------------------------------------------------ angle sums
    def _angle_var(self, a, b):
        key = tuple(sorted(a + b))
        if key not in self.angles:
            sa, ca_ = self.angles[a]
            sb, cb = self.angles[b]
            S, C, Sb, Cb = self.gens[sa], self.gens[ca_], self.gens[sb], self.gens[cb]
            self.gens += [S * Cb + C * Sb, C * Cb - S * Sb]
            self.angles[key] = (len(self.gens) - 2, len(self.gens) - 1)
        return self.angles[key]

    @staticmethod
    def _shift(m, *moves):
        m = list(m)
        for idx, by in moves:
            while idx >= len(m):
                m.append(0)
            m[idx] += by
        while m and m[-1] == 0:
            m.pop()
        return tuple(m)

    def _rewrite(self, d: dict) -> dict:
        d = {self._shift(m): c for m, c in d.items()}   # canonical: no trailing zeros
        changed = True
        while changed:
            changed = False
            names = sorted(self.angles)
            for ia, a in enumerate(names):
                for b in names[ia + 1:]:
                    if set(a) & set(b):
                        continue
                    sa, ca_ = self.angles[a]
                    sb, cb = self.angles[b]
                    for m in sorted(d):
                        if m not in d:
                            continue
                        e = lambda k: m[k] if k < len(m) else 0   # noqa: E731
                        c = d[m]
                        if e(ca_) and e(cb):       # c_a c_b r  with  -s_a s_b r
                            partner = self._shift(m, (ca_, -1), (cb, -1), (sa, 1), (sb, 1))
                            if d.get(partner) == -c:
                                snew, cnew = self._angle_var(a, b)
                                del d[m], d[partner]
                                nm = self._shift(m, (ca_, -1), (cb, -1), (cnew, 1))
                                d[nm] = d.get(nm, 0) + c
                                changed = True
                                continue
                        if e(sa) and e(cb):        # s_a c_b r  with  c_a s_b r
                            partner = self._shift(m, (sa, -1), (cb, -1), (ca_, 1), (sb, 1))
                            if d.get(partner) == c:
                                snew, cnew = self._angle_var(a, b)
                                del d[m], d[partner]
                                nm = self._shift(m, (sa, -1), (cb, -1), (snew, 1))
                                d[nm] = d.get(nm, 0) + c
                                changed = True
        return {m: c for m, c in d.items() if c != 0}

    def _horner(self, terms) -> ca.SX:
        key = terms
        hit = self._memo.get(key)
        if hit is not None:
            return hit
        if all(c < 0 for _, c in terms):
            # sign-canonical: -P is built as NEG(P), so 0.35*t and -0.35*t share one
            # product and CasADi folds the NEG into the enclosing add/sub or product
            out = -self._horner(tuple((m, -c) for m, c in terms))
            self._memo[key] = out
            return out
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
