"""The expression set: every function that gets generated, as CasADi SX graphs.

Conventions for all generated functions (n joints, task dimension 3):
  q, qd, qdd : joint angles (rad), rates (rad/s), accelerations (rad/s^2), length n
  tau        : joint torques (N*m), length n
  X0, Xd0, Xdd0 : task reference and its first two time derivatives, length 3
  M, B, K    : full 3x3 target impedance, row-major (M[3*r + c]); task-space units
  J, Jdot    : 3 x n, row-major (J[n*r + c])
  I          : n x n, row-major
  Fe         : task-space external force (the generalised force conjugate to X)
  p          : (symbolic-parameter mode only) 13 parameters per link, see dynamics.

Eq. 8 is generated in the factored form
  Ta = I qdd + Dv qd + C - J^T [M (J qdd + Jdot qd - Xdd0) + B (J qd - Xd0) + K (L - X0)],
which is algebraically the paper's eq. 8 and much cheaper than forming J^T M J.
Angular task components (cylindrical phi) use the error remainder(phi - phi0, 2 pi),
wrapped to [-pi, pi].
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca

from .dynamics import Model
from .sxconvert import PolyToSX
from .taskspace import ANGULAR_COMPONENTS, cylinder_frame


@dataclass
class Port:
    name: str
    size: int
    doc: str


@dataclass
class GenFunction:
    name: str
    doc: str
    inputs: list
    outputs: list
    sx_in: list = field(repr=False)
    sx_out: list = field(repr=False)


def _vec(xs) -> ca.SX:
    return ca.vertcat(*xs) if xs else ca.SX(0, 1)


def _mat(flat, rows, cols):
    """Row-major flat list of SX -> list of rows."""
    return [[flat[r * cols + c] for c in range(cols)] for r in range(rows)]


def _mv(A, x):
    return [sum((a * b for a, b in zip(row, x)), ca.SX(0)) for row in A]


def _mtv(A, x):
    """A^T x for A given as rows."""
    cols = len(A[0])
    return [sum((A[r][c] * x[r] for r in range(len(A))), ca.SX(0)) for c in range(cols)]


def _solve_spd(A, b):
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


def _det_spd(A):
    """Determinant of a small symmetric matrix by cofactors (exact for any sign)."""
    n = len(A)
    if n == 1:
        return A[0][0]
    if n == 2:
        return A[0][0] * A[1][1] - A[0][1] * A[1][0]
    if n == 3:
        return (A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1])
                - A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0])
                + A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]))
    return sum(((-1) ** c) * A[0][c] * _det_spd([row[:c] + row[c + 1:] for row in A[1:]])
               for c in range(n))


class ExpressionSet:
    """Builds the generated functions of one model."""

    def __init__(self, model: Model):
        self.model = model
        n = self.n = model.n
        R = model.ring
        self.q = ca.SX.sym("q", n)
        self.qd = ca.SX.sym("qd", n)
        self.qdd = ca.SX.sym("qdd", n)
        self.p = ca.SX.sym("p", len(model.params)) if model.params else None
        q, qd, qdd = ([self.q[i] for i in range(n)], [self.qd[i] for i in range(n)],
                      [self.qdd[i] for i in range(n)])
        s = [ca.sin(x) for x in q]
        c = [ca.cos(x) for x in q]
        gens = []
        for i in range(n):
            gens += [s[i], c[i]]
        gens += qd + qdd + ([self.p[i] for i in range(self.p.numel())] if self.p is not None else [])
        self.conv = PolyToSX(gens, n_angles=n)
        cv = self.conv
        self.I = [[cv(model.I[a][b]) for b in range(n)] for a in range(n)]
        self.coriolis = [cv(x) for x in model.coriolis]
        self.gravity = [cv(x) for x in model.gravity]
        self.Dv = [cv(x) for x in model.Dv]
        self.Cr = [cv(x) for x in model.Cr]
        if model.coulomb_model == "tanh":
            vt = model.tanh_velocity
            self.coulomb = [self.Cr[i] * ca.tanh(qd[i] * (1.0 / vt)) for i in range(n)]
        else:
            self.coulomb = [self.Cr[i] * ca.sign(qd[i]) for i in range(n)]
        self.viscous = [self.Dv[i] * qd[i] for i in range(n)]
        self.kinetic = cv(model.kinetic)
        self.potential = cv(model.potential)
        # inverse dynamics I qdd + c + g as one polynomial: one Horner pass
        self.id_poly = [cv(R.reduce(sum((model.I[k][j] * R.qdd[j] for j in range(n)), R.R(0))
                                    + model.coriolis[k] + model.gravity[k])) for k in range(n)]
        self._spaces = {}

    # ------------------------------------------------------------ task spaces
    def space(self, name: str):
        """(L, J rows, Jdot rows, Jdot*qd) as SX for a task space."""
        if name in self._spaces:
            return self._spaces[name]
        m, n, cv = self.model, self.n, self.conv
        R = m.ring
        pe = m.kin.ee
        Jp = [[R.diff_q(pe[r], k) for k in range(n)] for r in range(3)]
        Jdp = [[R.reduce(sum((R.diff_q(Jp[r][k], l) * R.qd[l] for l in range(n)), R.R(0)))
                for k in range(n)] for r in range(3)]
        Jdqd_p = [R.reduce(sum((Jdp[r][k] * R.qd[k] for k in range(n)), R.R(0))) for r in range(3)]
        Lc = [cv(x) for x in pe]
        Jc = [[cv(x) for x in row] for row in Jp]
        Jdc = [[cv(x) for x in row] for row in Jdp]
        adc = [cv(x) for x in Jdqd_p]
        if name == "cartesian":
            out = (Lc, Jc, Jdc, adc, ANGULAR_COMPONENTS[name])
        elif name == "cylindrical":
            out = self._cylindrical(Lc, Jc, Jdc, adc)
        else:
            raise ValueError(name)
        self._spaces[name] = out
        return out

    def _cylindrical(self, Lc, Jc, Jdc, adc):
        """Compose X = Phi(p) with p the cartesian point: J = DPhi J_p,
        Jdot = DPhi Jdot_p + (d/dt DPhi) J_p, Jdot qd likewise."""
        n = self.n
        e1, e2, a, o = cylinder_frame(self.model)
        P = ca.SX.sym("P", 3)
        Pd = ca.SX.sym("Pd", 3)
        d = [P[i] - o[i] for i in range(3)]
        u = sum(e1[i] * d[i] for i in range(3))
        v = sum(e2[i] * d[i] for i in range(3))
        w = sum(a[i] * d[i] for i in range(3))
        phi = ca.vertcat(ca.sqrt(u * u + v * v), ca.atan2(v, u), w)
        DPhi = ca.jacobian(phi, P)                      # 3x3
        # d/dt(DPhi) Y = jacobian(DPhi Y, P) Pd for any fixed vector Y
        Y = ca.SX.sym("Y", 3)
        dDPhi_Y = ca.mtimes(ca.jacobian(ca.mtimes(DPhi, Y), P), Pd)   # (d/dt DPhi) Y
        qd = [self.qd[i] for i in range(n)]
        Pv = _vec(Lc)
        Pdv = _vec(_mv(Jc, qd))
        L = [ca.substitute(phi[i], P, Pv) for i in range(3)]
        DPhi_s = ca.substitute(DPhi, P, Pv)
        Jcm = ca.vertcat(*[ca.horzcat(*row) for row in Jc])
        Jdm = ca.vertcat(*[ca.horzcat(*row) for row in Jdc])
        J = ca.mtimes(DPhi_s, Jcm)
        # (d/dt DPhi) J_p column by column
        cols = []
        for k in range(n):
            cols.append(ca.substitute(ca.substitute(dDPhi_Y, Y, Jcm[:, k]), ca.vertcat(P, Pd),
                                      ca.vertcat(Pv, Pdv)))
        Jdot = ca.mtimes(DPhi_s, Jdm) + ca.horzcat(*cols)
        ad = ca.mtimes(DPhi_s, _vec(adc)) + ca.substitute(
            ca.substitute(dDPhi_Y, Y, Pdv), ca.vertcat(P, Pd), ca.vertcat(Pv, Pdv))
        Jr = [[J[r, k] for k in range(n)] for r in range(3)]
        Jdr = [[Jdot[r, k] for k in range(n)] for r in range(3)]
        return (L, Jr, Jdr, [ad[i] for i in range(3)], ANGULAR_COMPONENTS["cylindrical"])

    # ------------------------------------------------------------ functions
    def _ports_in(self, names):
        n = self.n
        table = {
            "q": (self.q, n, "joint angles, rad"),
            "qd": (self.qd, n, "joint rates, rad/s"),
            "qdd": (self.qdd, n, "joint accelerations, rad/s^2"),
        }
        sx, ports = [], []
        for nm in names:
            if nm in table:
                v, size, doc = table[nm]
            else:
                v, size, doc = self._extra[nm]
            sx.append(v)
            ports.append(Port(nm, size, doc))
        if self.p is not None:
            sx.append(self.p)
            ports.append(Port("p", self.p.numel(), "link parameters, 13 per link"))
        return sx, ports

    def functions(self) -> list[GenFunction]:
        m, n = self.model, self.n
        q, qd = [self.q[i] for i in range(n)], [self.qd[i] for i in range(n)]
        qdd = [self.qdd[i] for i in range(n)]
        self._extra = {}
        fns = []

        def add(name, doc, ins, outs):
            sx_in, ports = self._ports_in(ins)
            fns.append(GenFunction(name, doc, ports, [Port(o[0], len(o[1]), o[2]) for o in outs],
                                   sx_in, [_vec(o[1]) for o in outs]))

        def extra(name, size, doc):
            self._extra[name] = (ca.SX.sym(name, size), size, doc)
            v = self._extra[name][0]
            return [v[i] for i in range(size)]

        C = [self.coriolis[i] + self.gravity[i] + self.coulomb[i] for i in range(n)]
        tau_id = [self.id_poly[i] + self.viscous[i] + self.coulomb[i] for i in range(n)]
        add("inertia", "Joint-space inertia matrix I(q), n x n row-major, kg*m^2.",
            ["q"], [("I", [x for row in self.I for x in row], "inertia matrix, row-major")])
        add("coriolis", "Coriolis/centrifugal torques c(q, qd), N*m.", ["q", "qd"],
            [("c", self.coriolis, "Coriolis/centrifugal torques")])
        add("gravity", "Gravity torques g(q) = dV/dq, N*m.", ["q"],
            [("g", self.gravity, "gravity torques")])
        add("friction", "Joint friction Dv qd + Cr sgn(qd) (or tanh model), N*m.", ["qd"],
            [("f", [self.viscous[i] + self.coulomb[i] for i in range(n)], "friction torques")])
        add("nonlinear", "The paper's C(q, qd) = c + g + Cr sgn(qd), N*m (Dv qd not included).",
            ["q", "qd"], [("C", C, "nonlinear torques")])
        add("inverse_dynamics", "Eq. 1 left side: I qdd + Dv qd + C(q, qd), N*m.",
            ["q", "qd", "qdd"], [("tau", tau_id, "joint torques")])
        tau = extra("tau", n, "joint torques (actuator + external), N*m")
        rhs = [tau[i] - self.viscous[i] - C[i] for i in range(n)]
        add("forward_dynamics", "qdd = I^-1 (tau - Dv qd - C), rad/s^2.", ["q", "qd", "tau"],
            [("qdd", _solve_spd(self.I, rhs), "joint accelerations")])
        add("energy", "Kinetic and potential energy [T, V], J (V = 0 at base height).",
            ["q", "qd"], [("E", [self.kinetic, self.potential], "[T, V]")])

        for sname in m.arm.task_spaces:
            L, J, Jd, ad, angular = self.space(sname)
            add(f"fk_{sname}", f"Task coordinates X = L(q), {sname}.", ["q"], [("X", L, "X")])
            add(f"jacobian_{sname}", f"Jacobian J = dL/dq, {sname}, 3 x n row-major.", ["q"],
                [("J", [x for row in J for x in row], "J")])
            add(f"jdot_{sname}", f"Time derivative of J, {sname}, 3 x n row-major.",
                ["q", "qd"], [("Jdot", [x for row in Jd for x in row], "Jdot")])
            add(f"jdot_qd_{sname}", f"Jdot*qd, {sname} (Xdd = J qdd + Jdot qd).", ["q", "qd"],
                [("a", ad, "Jdot qd")])
            X0 = extra("X0", 3, "reference X0")
            Xd0 = extra("Xd0", 3, "reference velocity")
            Xdd0 = extra("Xdd0", 3, "reference acceleration")
            Mm = _mat(extra("M", 9, "target inertia, row-major 3x3"), 3, 3)
            Bm = _mat(extra("B", 9, "target damping, row-major 3x3"), 3, 3)
            Km = _mat(extra("K", 9, "target stiffness, row-major 3x3"), 3, 3)
            Xdd = [a + b for a, b in zip(_mv(J, qdd), ad)]
            Xd = _mv(J, qd)
            e = [L[i] - X0[i] for i in range(3)]
            for i in angular:
                e[i] = ca.remainder(e[i], 2 * math.pi)
            f = [a + b + c for a, b, c in zip(_mv(Mm, [Xdd[i] - Xdd0[i] for i in range(3)]),
                                              _mv(Bm, [Xd[i] - Xd0[i] for i in range(3)]),
                                              _mv(Km, e))]
            Jtf = _mtv(J, f)
            add(f"impedance_torque_{sname}",
                f"Eq. 8 actuator torque Ta, N*m, for the target impedance in {sname} coordinates.",
                ["q", "qd", "qdd", "X0", "Xd0", "Xdd0", "M", "B", "K"],
                [("tau", [tau_id[i] - Jtf[i] for i in range(n)], "actuator torques")])
            # force estimate: tau_ext = I qdd + Dv qd + C - Ta = J^T Fe
            tau_a = extra("tau", n, "actuator torques Ta, N*m")
            text = [tau_id[i] - tau_a[i] for i in range(n)]
            # J^T Fe = tau_ext. n >= 3: least squares Fe = (J J^T)^-1 J tau_ext (exact for
            # n == 3); n < 3: minimum norm Fe = J (J^T J)^-1 tau_ext. Damped near singularity.
            if n >= 3:
                G = [[sum((J[r][k] * J[c][k] for k in range(n)), ca.SX(0)) for c in range(3)]
                     for r in range(3)]
            else:
                G = [[sum((J[r][a] * J[r][b] for r in range(3)), ca.SX(0)) for b in range(n)]
                     for a in range(n)]
            detG = _det_spd(G)
            w = ca.sqrt(ca.fmax(detG, 0.0))
            w0 = m.arm.manipulability_threshold
            lam2 = (m.arm.damping_max ** 2) * (ca.fmax(0.0, 1.0 - w / w0) ** 2) if w0 > 0 \
                else ca.SX(0.0)
            Gd = [[G[r][c] + (lam2 if r == c else 0) for c in range(len(G))]
                  for r in range(len(G))]
            if n >= 3:
                Fe = _solve_spd(Gd, _mv(J, text))
            else:
                Fe = _mv(J, _solve_spd(Gd, text))
            flag = (w < w0) if w0 > 0 else ca.SX(0.0)
            add(f"force_estimate_{sname}",
                f"External force from eq. 1, Fe = J^-T (I qdd + Dv qd + C - Ta), {sname}; "
                "damped least squares (J J^T + lambda^2 I) Fe = J tau_ext (n >= 3; for n < 3 "
                "Fe = J (J^T J + lambda^2 I)^-1 tau_ext), lambda^2 = lmax^2 (1 - w/w0)^2 when "
                "the manipulability w = sqrt(det J J^T) is below w0, else 0.",
                ["q", "qd", "qdd", "tau"],
                [("Fe", Fe, "external force in task coordinates"),
                 ("status", [flag, w], "[damped flag (1.0 or 0.0), manipulability w]")])
            Fe_in = extra("Fe", 3, "external task force")
            JtF = _mtv(J, Fe_in)
            tau_t = extra("tau", n, "actuator torques Ta, N*m")
            rhs2 = [tau_t[i] + JtF[i] - self.viscous[i] - C[i] for i in range(n)]
            add(f"forward_dynamics_{sname}",
                f"qdd = I^-1 (Ta + J^T Fe - Dv qd - C), {sname} Fe, rad/s^2.",
                ["q", "qd", "tau", "Fe"], [("qdd", _solve_spd(self.I, rhs2), "accelerations")])
        return fns
