"""C bodies composed from the file's other generated functions (double builds).

Most of a generated .c is a handful of large functions that repeat another function's work
in full: the Coriolis and nonlinear torques are the inverse dynamics at qdd = 0, the forward
dynamics in a task space are the joint-space forward dynamics of tau + J^T Fe, the force
estimates are inverse dynamics, a Jacobian and one damped least-squares solve. Their C
bodies call those functions instead of repeating their straight-line code (each callee keeps
its own CSE; the generated Python keeps every function standalone; both compute the same
values to rounding, which the C tests hold to 1e-9).

Kernels keep the shared trigonometry: a function whose body another one reuses on a timed
path (the cartesian and pose Jacobians, the inverse and the forward dynamics) is printed
once as a static kernel `PREFIX_<name>_k(inputs..., sc, outputs)` that reads sin and cos of
the joint angles from sc[2i], sc[2i + 1] instead of computing them; the public function
computes the sines and cosines its kernel reads and calls it, and a composed function
computes the union of its kernels' once (the forward dynamics and force estimates in the
cartesian and pose spaces). The Jacobian kernels are always inlined (GCC/Clang), so the
public Jacobians' code is what it was; the damped least-squares solve of each task
dimension (3, 6) is one static helper, inlined too (called out of line it cost the Panda's
cartesian estimate 2 % more instructions). Op counts stay the programs' (the header's count of
a composed function is that of its standalone program).

Not composed, as their own programs are the fast ones: eq. 8 in every space (the inertia,
J, J-dot q-dot and the bias share their rotations there), the inertia, the kinematics and
J-dot q-dot; and nothing in a float build (a microcontroller links single functions: a call
would pull in its callee's code). The cylindrical functions call the public functions
(its forward dynamics checks the radius, the return code of the cylindrical J).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca

from ..expressions import GenFunction, Port
from ..program import Program, lower
from ..sxmath import det, mv, solve_spd

#: functions printed as trig-taking kernels; INLINE_KERNELS are small enough to inline
KERNELS = ("jacobian_cartesian", "jacobian_pose", "inverse_dynamics", "forward_dynamics")
INLINE_KERNELS = ("jacobian_cartesian", "jacobian_pose")


@dataclass
class Composite:
    """One composed C body: `locals` (name, size) arrays, `lines` of C (the calls and the
    loops written out), `helpers` the static functions (Program, kernel?) it calls."""
    locals: list
    lines: list
    helpers: list = field(default_factory=list)


def trig_joints(prog: Program) -> list:
    """Sorted indices i of the joint angles q[i] whose sin or cos the program takes
    (the trigonometry a kernel reads from sc); raises ValueError for sin/cos of an input
    other than q (no kernel then)."""
    nodes, out = prog.nodes, set()
    for nd in nodes:
        if nd.kind == "op" and nd.op in ("sin", "cos") and nodes[nd.args[0]].kind == "input":
            x = nodes[nd.args[0]]
            if prog.fn.inputs[x.arg].name != "q":
                raise ValueError(f"{prog.fn.name}: sin/cos of {prog.fn.inputs[x.arg].name}")
            out.add(x.index)
    return sorted(out)


def damped_lsq_program(arm, n: int, d: int, name: str):
    """The damped least-squares solve of the force estimates, (J J^T + lambda^2 I) Fe = J
    tau_ext for a d x n J (n >= d), as a program of its own with inputs J, tau_ext and the
    outputs Fe and status [flag, w] (the same expressions as ExpressionSet._damped_lsq)."""
    Js, ts = ca.SX.sym("J", d * n), ca.SX.sym("text", n)
    J = [[Js[r * n + c] for c in range(n)] for r in range(d)]
    text = [ts[i] for i in range(n)]
    G = [[sum((J[r][k] * J[c][k] for k in range(n)), ca.SX(0)) for c in range(d)]
         for r in range(d)]
    w = ca.sqrt(ca.fmax(det(G), 0.0))
    w0 = arm.manipulability_threshold
    lam2 = (arm.damping_max ** 2) * (ca.fmax(0.0, 1.0 - w / w0) ** 2) if w0 > 0 else ca.SX(0.0)
    Gd = [[G[r][c] + (lam2 if r == c else 0) for c in range(d)] for r in range(d)]
    Fe = solve_spd(Gd, mv(J, text))
    flag = (w < w0) if w0 > 0 else ca.SX(0.0)
    fn = GenFunction(name, "damped least squares of the force estimates",
                     [Port("J", d * n, "J"), Port("text", n, "tau_ext")],
                     [Port("Fe", d, "Fe"), Port("status", 2, "status")],
                     [Js, ts], [ca.vertcat(*Fe), ca.vertcat(flag, w)])
    return lower(fn)


def composites(job, prefix: str, real: str, fast_trig: bool = True) -> dict:
    """{function name: Composite} for the functions of `job` composed in C."""
    if job.c_scalar != "double":
        return {}
    progs = {p.fn.name: p for p in job.programs}
    n = job.arm.n
    p_arg = ", p" if job.symbolic else ""
    out = {}

    def has(*names):
        return all(x in progs for x in names)

    trig = {}
    for k in KERNELS:
        if k in progs:
            try:
                joints = trig_joints(progs[k])
            except ValueError:
                continue
            if joints:          # no kernel for a program without trigonometry (sc unused)
                trig[k] = joints

    def sincos(joints):
        if fast_trig:
            return [f"{prefix}_sincos(q[{i}], &sc[{2 * i}], &sc[{2 * i + 1}]);" for i in joints]
        return [f"sc[{2 * i}] = sin(q[{i}]); sc[{2 * i + 1}] = cos(q[{i}]);" for i in joints]

    def kcall(name, args: dict, outs: list) -> str:
        """The call of kernel `name`: its inputs by port name (default: the same name)."""
        ins = [args.get(p.name, p.name) for p in progs[name].fn.inputs]
        return f"{prefix}_{name}_k({', '.join(ins + ['sc'] + outs)})"

    def kernel(name):
        return (progs[name], True)

    for name, joints in trig.items():          # the public functions of the kernels
        prog = progs[name]
        call = kcall(name, {}, [f"{o.name}_out" for o in prog.fn.outputs])
        ret = "return " if name.startswith("forward_dynamics") else ""
        out[name] = Composite([("sc", 2 * n)], sincos(joints) + [f"{ret}{call};"],
                              [kernel(name)])
    # nonlinear = inverse dynamics at qdd = 0 minus Dv qd: Dv is the file's constant, so not
    # where the parameters are runtime inputs (symbolic builds: Dv lives in p)
    if has("inverse_dynamics", "nonlinear") and not job.symbolic:
        out["nonlinear"] = Composite(
            [("zero", n), ("tid", n)],
            [f"zero[{i}] = 0.0;" for i in range(n)]
            + [f"{prefix}_inverse_dynamics(q, qd, zero{p_arg}, tid);"]
            + [f"C_out[{i}] = tid[{i}] - {prefix}_viscous_friction[{i}] * qd[{i}];"
               for i in range(n)])
    if has("inverse_dynamics", "friction", "gravity", "coriolis"):
        out["coriolis"] = Composite(
            [("zero", n), ("tid", n), ("fr", n), ("g", n)],
            [f"zero[{i}] = 0.0;" for i in range(n)]
            + [f"{prefix}_inverse_dynamics(q, qd, zero{p_arg}, tid);",
               f"{prefix}_friction(qd{p_arg}, fr);", f"{prefix}_gravity(q{p_arg}, g);"]
            + [f"c_out[{i}] = (tid[{i}] - fr[{i}]) - g[{i}];" for i in range(n)])

    def jt_fe(d):
        lines = []
        for i in range(n):
            terms = " + ".join(f"J[{r * n + i}] * Fe[{r}]" for r in range(d))
            lines.append(f"t[{i}] = tau[{i}] + ({terms});")
        return lines

    for space, d in (("cartesian", 3), ("cylindrical", 3), ("pose", 6)):
        fd, jac = f"forward_dynamics_{space}", f"jacobian_{space}"
        if fd not in progs:
            continue
        if jac in trig and "forward_dynamics" in trig:      # one sincos for both kernels
            joints = sorted(set(trig[jac]) | set(trig["forward_dynamics"]))
            out[fd] = Composite(
                [("sc", 2 * n), ("J", d * n), ("t", n)],
                sincos(joints) + [f"{kcall(jac, {}, ['J'])};"] + jt_fe(d)
                + [f"return {kcall('forward_dynamics', {'tau': 't'}, ['qdd_out'])};"],
                [kernel(jac), kernel("forward_dynamics")])
        elif space == "cylindrical" and has(jac, "forward_dynamics", "fk_cylindrical"):
            # J divides by the radius r: its check as well
            call = f"{prefix}_forward_dynamics(q, qd, t{p_arg}, qdd_out)"
            out[fd] = Composite(
                [("J", d * n), ("t", n), ("X", 3)],
                [f"{prefix}_{jac}(q{p_arg}, J);"] + jt_fe(d)
                + [f"{prefix}_fk_cylindrical(q{p_arg}, X);",
                   f"return (X[0] > 0.0) ? {call} : {prefix.upper()}_FD_NOT_POSITIVE;"])
    # the force estimates: one damped least-squares helper per task dimension
    dls = {}
    for space, d in (("cartesian", 3), ("cylindrical", 3), ("pose", 6)):
        fe, jac = f"force_estimate_{space}", f"jacobian_{space}"
        if not has(fe, jac, "inverse_dynamics") or n < d:
            continue
        if d not in dls:
            dls[d] = damped_lsq_program(job.arm, n, d, f"damped_lsq_{d}")
        tail = [f"text[{i}] -= tau[{i}];" for i in range(n)] + [
            f"{prefix}_damped_lsq_{d}(J, text, Fe_out, status_out);"]
        if jac in trig and "inverse_dynamics" in trig:
            joints = sorted(set(trig[jac]) | set(trig["inverse_dynamics"]))
            out[fe] = Composite(
                [("sc", 2 * n), ("J", d * n), ("text", n)],
                sincos(joints) + [f"{kcall(jac, {}, ['J'])};",
                                  f"{kcall('inverse_dynamics', {}, ['text'])};"] + tail,
                [kernel(jac), kernel("inverse_dynamics"), (dls[d], False)])
        else:
            out[fe] = Composite(
                [("J", d * n), ("text", n)],
                [f"{prefix}_{jac}(q{p_arg}, J);",
                 f"{prefix}_inverse_dynamics(q, qd, qdd{p_arg}, text);"] + tail,
                [(dls[d], False)])
    return out
