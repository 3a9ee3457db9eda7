"""Closed-form formulation: the exact trigonometric-polynomial Lagrange model as CasADi SX.

The polynomials of dynamics.Model (I(q), c, g, T, V, the tool point) are evaluated in the
greedy Horner form of sxconvert, with angle sums folded. This is the cheapest form for
arms with parallel axes (the paper's arm); its size grows combinatorially with the number
of non-parallel axes, so `derive_model` is stopped by a term budget (dynamics.TermBudget)
before it blows up, and the recursive formulation takes over.

Same interface as recursive.Recursive (see expressions.Formulation).
"""
from __future__ import annotations

import casadi as ca

from .dynamics import Model
from .sxconvert import PolyToSX
from .sxmath import mtv, mv


class ClosedForm:
    """SX views of one polynomial Model in the joint symbols q, qd, qdd (lists of SX) and
    the parameter vector p (list of SX, symbolic-parameter mode) or None."""

    name = "closed"

    def __init__(self, model: Model, q, qd, qdd, p=None):
        self.model = model
        n = self.n = model.n
        R = model.ring
        self.qd, self.qdd = qd, qdd
        gens = []
        for i in range(n):
            gens += [ca.sin(q[i]), ca.cos(q[i])]
        gens += list(qd) + list(qdd) + (list(p) if p is not None else [])
        self.conv = cv = PolyToSX(gens, n_angles=n)
        self.I = [[cv(model.I[a][b]) for b in range(n)] for a in range(n)]
        self.coriolis = [cv(x) for x in model.coriolis]
        self.gravity = [cv(x) for x in model.gravity]
        self.Dv = [cv(x) for x in model.Dv]
        self.Cr = [cv(x) for x in model.Cr]
        # I qdd + c + g as one polynomial: one Horner pass
        self.id_poly = [cv(R.reduce(sum((model.I[k][j] * R.qdd[j] for j in range(n)), R.R(0))
                                    + model.coriolis[k] + model.gravity[k])) for k in range(n)]
        pe = model.kin.ee
        Jp = [[R.diff_q(pe[r], k) for k in range(n)] for r in range(3)]
        Jdp = [[R.reduce(sum((R.diff_q(Jp[r][k], l) * R.qd[l] for l in range(n)), R.R(0)))
                for k in range(n)] for r in range(3)]
        Jdqd = [R.reduce(sum((Jdp[r][k] * R.qd[k] for k in range(n)), R.R(0))) for r in range(3)]
        self._L = [cv(x) for x in pe]
        self._J = [[cv(x) for x in row] for row in Jp]
        self._Jd = [[cv(x) for x in row] for row in Jdp]
        self._Jdqd = [cv(x) for x in Jdqd]

    def inertia(self):
        return self.I

    def bias(self, use_qd: bool, use_qdd: bool, gravity: bool, tool_force=None):
        """I qdd + c + g - J^T F (terms switched by the flags), N*m."""
        n = self.n
        if use_qd and use_qdd and gravity:
            out = list(self.id_poly)
        else:
            out = [ca.SX(0)] * n
            if use_qdd:
                out = [o + x for o, x in zip(out, mv(self.I, self.qdd))]
            if use_qd:
                out = [o + x for o, x in zip(out, self.coriolis)]
            if gravity:
                out = [o + x for o, x in zip(out, self.gravity)]
        if tool_force is not None:
            out = [o - x for o, x in zip(out, mtv(self._J, tool_force))]
        return out

    def energy(self):
        return self.conv(self.model.kinetic), self.conv(self.model.potential)

    def tool_motion(self, use_qdd: bool, gravity_pass: bool = False):
        v = mv(self._J, self.qd)
        a = list(self._Jdqd)
        if use_qdd:
            a = [x + y for x, y in zip(mv(self._J, self.qdd), a)]
        return self._L, v, a

    def jacobian(self):
        return self._J

    def jdot(self):
        return self._Jd
