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
wrapped to [-pi, pi]. The pose space (6-D: tool position and orientation) has its own
conventions and functions, in derive/pose.py.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca

from .dynamics import PARAMS_PER_LINK
from .impedance_terms import impedance_force, target_inputs
from .ports import function_space, port_unit
from .sxmath import det, mtv, mv, solve_spd, vec
from .taskspace import ANGULAR_COMPONENTS, cylinder_frame


@dataclass
class Port:
    name: str
    size: int
    doc: str
    unit: str = ""        # SI unit(s) of its entries (derive/ports.py)


@dataclass
class GenFunction:
    name: str
    doc: str
    inputs: list
    outputs: list
    sx_in: list = field(repr=False)
    sx_out: list = field(repr=False)
    #: lower() emits the program latency-first (derive/schedule.py) from
    #: program.LATENCY_FIRST_MIN_OPS operations on: same values, new order
    latency_first: bool = False


def parameter_table(arm, symbolic: bool):
    """(names, values) of the runtime parameter vector p: 13 per link (PARAMS_PER_LINK)."""
    if not symbolic:
        return [], []
    names, values = [], []
    for i, j in enumerate(arm.joints):
        names += [f"{p}_{i}" for p in PARAMS_PER_LINK]
        values += list(j.parameters())
    return names, values


FORMULATIONS = ("closed", "recursive")


class ExpressionSet:
    """Builds the generated functions of one arm with one formulation.

    A formulation (closedform.ClosedForm or recursive.Recursive) supplies, as SX in the
    joint symbols: inertia() (n x n), bias(use_qd, use_qdd, gravity, tool_force) =
    I qdd + c + g - J^T F with F a base-frame force on the tool point, energy() = (T, V),
    tool_motion(use_qdd) = base-frame tool position, velocity and classical acceleration,
    jacobian() and jdot() (3 x n, base frame), and the friction parameters Dv, Cr.
    Everything else (task spaces, eq. 8, force estimate, forward dynamics) is built here,
    identically for both.
    """

    def __init__(self, arm, formulation: str = "closed", symbolic: bool = False, model=None,
                 dh: bool = True, aba: bool = False):
        if formulation not in FORMULATIONS:
            raise ValueError(f"formulation must be one of {FORMULATIONS}, got {formulation!r}")
        self.arm = arm
        self.formulation = formulation
        # forward dynamics by the articulated-body algorithm (recursive formulation only)
        # instead of the LDL^T solve of I(q)
        self.aba = aba and formulation == "recursive"
        n = self.n = arm.n
        self.param_names, self.param_values = parameter_table(arm, symbolic)
        self.q = ca.SX.sym("q", n)
        self.qd = ca.SX.sym("qd", n)
        self.qdd = ca.SX.sym("qdd", n)
        self.p = ca.SX.sym("p", len(self.param_names)) if symbolic else None
        q, qd, qdd = ([self.q[i] for i in range(n)], [self.qd[i] for i in range(n)],
                      [self.qdd[i] for i in range(n)])
        pl = [self.p[i] for i in range(self.p.numel())] if symbolic else None
        if formulation == "closed":
            from .closedform import ClosedForm
            from .dynamics import derive_model
            model = model if model is not None else derive_model(arm, symbolic=symbolic)
            self.f = ClosedForm(model, q, qd, qdd, pl)
        else:
            from .recursive import Recursive
            self.f = Recursive(arm, q, qd, qdd, pl, dh=dh)
        f = self.f
        self.Dv = [ca.SX(x) if isinstance(x, (int, float)) else x for x in f.Dv]
        self.Cr = [ca.SX(x) if isinstance(x, (int, float)) else x for x in f.Cr]
        if arm.coulomb_model == "tanh":
            vt = arm.tanh_velocity
            self.coulomb = [self.Cr[i] * ca.tanh(qd[i] * (1.0 / vt)) for i in range(n)]
        else:
            self.coulomb = [self.Cr[i] * ca.sign(qd[i]) for i in range(n)]
        self.viscous = [self.Dv[i] * qd[i] for i in range(n)]
        self._spaces = {}

    # ------------------------------------------------------------ task spaces
    def space(self, name: str):
        """Task map of a space: (X(P), D(P), Ddot(P, V)) as callables on base-frame point
        P and velocity V (lists of SX), with D = dX/dP and Ddot its time derivative; or None
        for cartesian (the identity)."""
        if name == "cartesian":
            return None
        if name != "cylindrical":
            raise ValueError(name)
        if name in self._spaces:
            return self._spaces[name]
        e1, e2, a, o = cylinder_frame(self.arm)
        P = ca.SX.sym("P", 3)
        V = ca.SX.sym("V", 3)
        d = [P[i] - o[i] for i in range(3)]
        u = sum(e1[i] * d[i] for i in range(3))
        v = sum(e2[i] * d[i] for i in range(3))
        w = sum(a[i] * d[i] for i in range(3))
        phi = ca.vertcat(ca.sqrt(u * u + v * v), ca.atan2(v, u), w)
        DPhi = ca.jacobian(phi, P)                      # 3x3
        Y = ca.SX.sym("Y", 3)
        dDPhi_Y = ca.mtimes(ca.jacobian(ca.mtimes(DPhi, Y), P), V)   # (d/dt DPhi) Y

        def at(expr, Pv, Vv=None, Yv=None):
            e = ca.substitute(expr, P, ca.vertcat(*Pv))
            if Vv is not None:
                e = ca.substitute(e, V, ca.vertcat(*Vv))
            if Yv is not None:
                e = ca.substitute(e, Y, ca.vertcat(*Yv))
            return e
        out = (lambda Pv: [at(phi, Pv)[i] for i in range(3)],
               lambda Pv: [[at(DPhi, Pv)[r, c] for c in range(3)] for r in range(3)],
               lambda Pv, Vv, Yv: [at(dDPhi_Y, Pv, Vv, Yv)[i] for i in range(3)])
        self._spaces[name] = out
        return out

    def task(self, name: str, use_qdd: bool = True, gravity_pass: bool = False):
        """(X, Xd, Xdd, D) of the tool in a task space; D (3x3, None for cartesian) maps a
        task force f to the base-frame tool force D^T f. `gravity_pass`: share the forward
        pass of the inverse dynamics (for eq. 8)."""
        L, v, acc = self.f.tool_motion(use_qdd, gravity_pass)
        tm = self.space(name)
        if tm is None:
            return L, v, acc, None
        X, D, Ddot = tm
        Dm = D(L)
        return X(L), mv(Dm, v), [x + y for x, y in zip(mv(Dm, acc), Ddot(L, v, v))], Dm

    def task_jacobian(self, name: str):
        """J_S = D J_p (3 x n rows)."""
        J = self.f.jacobian()
        tm = self.space(name)
        if tm is None:
            return J
        Dm = tm[1](self.f.tool_motion(False)[0])
        return [[sum((Dm[r][k] * J[k][c] for k in range(3)), ca.SX(0)) for c in range(self.n)]
                for r in range(3)]

    def task_jdot(self, name: str):
        """d/dt J_S = D Jdot_p + Ddot J_p (3 x n rows)."""
        Jd = self.f.jdot()
        tm = self.space(name)
        if tm is None:
            return Jd
        J = self.f.jacobian()
        L, v, _ = self.f.tool_motion(False)
        Dm = tm[1](L)
        cols = [tm[2](L, v, [J[r][c] for r in range(3)]) for c in range(self.n)]
        return [[sum((Dm[r][k] * Jd[k][c] for k in range(3)), ca.SX(0)) + cols[c][r]
                 for c in range(self.n)] for r in range(3)]

    # ------------------------------------------------------------ functions
    def _ports_in(self, names, params=True):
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
        if self.p is not None and params:
            sx.append(self.p)
            ports.append(Port("p", self.p.numel(), "link parameters, 13 per link"))
        return sx, ports

    def functions(self) -> list[GenFunction]:
        m, n, F = self.arm, self.n, self.f
        qd = [self.qd[i] for i in range(n)]
        qdd = [self.qdd[i] for i in range(n)]
        self._extra = {}
        fns = []

        def add(name, doc, ins, outs, params=True, latency_first=False):
            sx_in, ports = self._ports_in(ins, params)
            space = function_space(name)
            ports = [Port(p.name, p.size, p.doc, port_unit(p.name, space)) for p in ports]
            fns.append(GenFunction(name, doc, ports,
                                   [Port(o[0], len(o[1]), o[2], port_unit(o[0], space))
                                    for o in outs],
                                   sx_in, [vec(o[1]) for o in outs], latency_first))

        def extra(name, size, doc):
            self._extra[name] = (ca.SX.sym(name, size), size, doc)
            v = self._extra[name][0]
            return [v[i] for i in range(size)]

        fric = [self.viscous[i] + self.coulomb[i] for i in range(n)]
        nonlin = F.bias(True, False, True)
        C = [nonlin[i] + self.coulomb[i] for i in range(n)]
        tau_id = [x + y for x, y in zip(F.bias(True, True, True), fric)]
        Imat = F.inertia()
        add("inertia", "Joint-space inertia matrix I(q), n x n row-major, kg*m^2.",
            ["q"], [("I", [x for row in Imat for x in row], "inertia matrix, row-major")])
        add("coriolis", "Coriolis/centrifugal torques c(q, qd), N*m.", ["q", "qd"],
            [("c", F.bias(True, False, False), "Coriolis/centrifugal torques")])
        add("gravity", "Gravity torques g(q) = dV/dq, N*m.", ["q"],
            [("g", F.bias(False, False, True), "gravity torques")])
        add("friction", "Joint friction Dv qd + Cr sgn(qd) (or tanh model), N*m.", ["qd"],
            [("f", fric, "friction torques")])
        add("nonlinear", "The paper's C(q, qd) = c + g + Cr sgn(qd), N*m (Dv qd not included).",
            ["q", "qd"], [("C", C, "nonlinear torques")])
        add("inverse_dynamics", "Eq. 1 left side: I qdd + Dv qd + C(q, qd), N*m.",
            ["q", "qd", "qdd"], [("tau", tau_id, "joint torques")])
        tau = extra("tau", n, "joint torques (actuator + external), N*m")
        add("forward_dynamics", "qdd = I^-1 (tau - Dv qd - C), rad/s^2.", ["q", "qd", "tau"],
            [("qdd", self._forward(Imat, tau, C, fric), "joint accelerations")])
        add("energy", "Kinetic and potential energy [T, V], J (V = 0 at base height).",
            ["q", "qd"], [("E", list(F.energy()), "[T, V]")])
        if self.formulation == "recursive":
            self._add_regressor(add)

        for sname in m.task_spaces:
            if sname == "pose":
                # 6-D, from the recursive forward pass (derive/pose.py); the closed form
                # declines it (the generator takes these functions from the recursive one)
                if self.formulation == "recursive":
                    from .pose import pose_functions
                    pose_functions(self, add, extra, Imat, C, fric, tau_id)
                continue
            angular = ANGULAR_COMPONENTS[sname]
            L, Xd, Xdd, D = self.task(sname, gravity_pass=True)
            J = self.task_jacobian(sname)
            add(f"fk_{sname}", f"Task coordinates X = L(q), {sname}.", ["q"], [("X", L, "X")])
            add(f"jacobian_{sname}", f"Jacobian J = dL/dq, {sname}, 3 x n row-major.", ["q"],
                [("J", [x for row in J for x in row], "J")])
            add(f"jdot_{sname}", f"Time derivative of J, {sname}, 3 x n row-major.",
                ["q", "qd"], [("Jdot", [x for row in self.task_jdot(sname) for x in row],
                               "Jdot")])
            add(f"jdot_qd_{sname}", f"Jdot*qd, {sname} (Xdd = J qdd + Jdot qd).", ["q", "qd"],
                [("a", self.task(sname, use_qdd=False)[2], "Jdot qd")])
            X0, Xd0, Xdd0, Mm, Bm, Km = target_inputs(
                extra, 3, 3, "reference X0", "reference velocity", "reference acceleration")
            e = [L[i] - X0[i] for i in range(3)]
            for i in angular:
                e[i] = ca.remainder(e[i], 2 * math.pi)
            f = impedance_force(Mm, Bm, Km, e, Xd, Xdd, Xd0, Xdd0)
            # J_S^T f = J_p^T (D^T f): the task force acts on the tool point (eq. 8's
            # J^T term enters the backward pass of the recursive formulation)
            Fb = f if D is None else mtv(D, f)
            tau_imp = [x + y for x, y in zip(F.bias(True, True, True, tool_force=Fb), fric)]
            add(f"impedance_torque_{sname}",
                f"Eq. 8 actuator torque Ta, N*m, for the target impedance in {sname} coordinates.",
                ["q", "qd", "qdd", "X0", "Xd0", "Xdd0", "M", "B", "K"],
                [("tau", tau_imp, "actuator torques")], latency_first=True)
            # force estimate: tau_ext = I qdd + Dv qd + C - Ta = J^T Fe
            Fe_in, tau_t = self.add_force_estimate(
                add, extra, f"force_estimate_{sname}",
                f"External force from eq. 1, Fe = J^-T (I qdd + Dv qd + C - Ta), {sname}; "
                "damped least squares (J J^T + lambda^2 I) Fe = J tau_ext (n >= 3; for n < 3 "
                "Fe = J (J^T J + lambda^2 I)^-1 tau_ext), lambda^2 = lmax^2 (1 - w/w0)^2 when "
                "the manipulability w = sqrt(det J J^T) is below w0, else 0.",
                J, tau_id, "external force in task coordinates", "external task force")
            add(f"forward_dynamics_{sname}",
                f"qdd = I^-1 (Ta + J^T Fe - Dv qd - C), {sname} Fe, rad/s^2.",
                ["q", "qd", "tau", "Fe"],
                [("qdd", self._forward(Imat, tau_t, C, fric, J=J, Fe=Fe_in, D=D),
                  "accelerations")])
        return fns

    def add_force_estimate(self, add, extra, name, doc, J, tau_id, fe_doc, fe_in_doc):
        """The sensorless force estimate `name` (ports q, qd, qdd, tau -> Fe, status) of a
        d x n task Jacobian J: J^T Fe = tau_ext = I qdd + Dv qd + C - Ta (eq. 1), damped
        (_damped_lsq). Returns the inputs (Fe, tau) of the forward dynamics after it."""
        tau_a = extra("tau", self.n, "actuator torques Ta, N*m")
        text = [tau_id[i] - tau_a[i] for i in range(self.n)]
        Fe, flag, w = self._damped_lsq(J, text)
        add(name, doc, ["q", "qd", "qdd", "tau"],
            [("Fe", Fe, fe_doc),
             ("status", [flag, w], "[damped flag (1.0 or 0.0), manipulability w]")])
        return extra("Fe", len(J), fe_in_doc), extra("tau", self.n, "actuator torques Ta, N*m")

    def _damped_lsq(self, J, text):
        """(Fe, flag, w) with J^T Fe = text for a d x n J, damped near a singularity: n >= d
        least squares (J J^T + lambda^2 I) Fe = J text (exact for n == d), n < d minimum
        norm Fe = J (J^T J + lambda^2 I)^-1 text; lambda^2 = lmax^2 (1 - w/w0)^2 below the
        manipulability w0, w = sqrt(det G) (G: J J^T or J^T J)."""
        m, n, d = self.arm, self.n, len(J)
        if n >= d:
            G = [[sum((J[r][k] * J[c][k] for k in range(n)), ca.SX(0)) for c in range(d)]
                 for r in range(d)]
        else:
            G = [[sum((J[r][a] * J[r][b] for r in range(d)), ca.SX(0)) for b in range(n)]
                 for a in range(n)]
        w = ca.sqrt(ca.fmax(det(G), 0.0))
        w0 = m.manipulability_threshold
        lam2 = (m.damping_max ** 2) * (ca.fmax(0.0, 1.0 - w / w0) ** 2) if w0 > 0 \
            else ca.SX(0.0)
        Gd = [[G[r][c] + (lam2 if r == c else 0) for c in range(len(G))] for r in range(len(G))]
        Fe = solve_spd(Gd, mv(J, text)) if n >= d else mv(J, solve_spd(Gd, text))
        return Fe, ((w < w0) if w0 > 0 else ca.SX(0.0)), w

    def _add_regressor(self, add):
        """regressor(q, qd, qdd): tau = Y theta, n x 13n row-major, from the recursive
        pass with theta symbolic (derive/regressor.py: theta order and frames). Built
        only by the recursive formulation (generate.build_programs adds it to a closed-
        form build); it does not take the parameter vector p."""
        from .regressor import regressor_sx
        n = self.n
        Y, _ = regressor_sx(self.arm, [self.q[i] for i in range(n)],
                            [self.qd[i] for i in range(n)], [self.qdd[i] for i in range(n)])
        add("regressor", "Joint-torque regressor: tau = Y theta, n x 13n row-major; theta "
            "per joint = m, m*c (3), inertia about the joint origin (ixx, ixy, iyy, ixz, iyz, "
            "izz; Pinocchio's dynamic-parameter order), Dv, Cr, Ia (derive/regressor.py).",
            ["q", "qd", "qdd"], [("Y", [Y[r, c] for r in range(n) for c in range(Y.shape[1])],
                                  "regressor, row-major")], params=False)

    def _forward(self, Imat, tau, C, fric, J=None, Fe=None, D=None):
        """qdd = I^-1 (tau + J^T Fe - Dv qd - C): the articulated-body algorithm with the
        task force on the tool point (D^T Fe in the base frame), or LDL^T of I(q)."""
        n = self.n
        if self.aba:
            F = None if Fe is None else (Fe if D is None else mtv(D, Fe))
            return self.f.forward_dynamics([tau[i] - fric[i] for i in range(n)], F)
        JtF = mtv(J, Fe) if Fe is not None else [0.0] * n
        rhs = [tau[i] + JtF[i] - self.viscous[i] - C[i] for i in range(n)]
        return solve_spd(Imat, rhs)
