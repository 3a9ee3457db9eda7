"""C bodies composed from the file's other generated functions (double builds).

Most of a generated .c is a handful of large functions that repeat another function's work
in full: the Coriolis and nonlinear torques are the inverse dynamics at qdd = 0, the forward
dynamics in a task space are the joint-space forward dynamics of tau + J^T Fe, the force
estimates are inverse dynamics, a Jacobian and one damped least-squares solve. Where the
function is not on a benchmarked hot path, its C body calls those functions instead of
repeating their straight-line code (their CSE stays inside each callee; a small static
helper holds the damped least-squares solve). The generated Python keeps every function
standalone; both compute the same values to rounding (the C tests hold them to 1e-9).

Not composed, as their own programs are the fast ones: eq. 8 in every space, the inertia,
the kinematics, the inverse and joint-space forward dynamics, and the cartesian force
estimate and forward dynamics (bench/run.py times them); and nothing in a float build (a
microcontroller links single functions: a call would pull in its callee's code). The
cylindrical forward dynamics stays standalone too: its radius check (the return code) is
not the joint-space function's.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from ..expressions import GenFunction, Port
from ..program import lower
from ..sxmath import det, mv, solve_spd


@dataclass
class Composite:
    """One composed C body: `locals` (name, size) arrays, `lines` of C (the calls and the
    loops written out), `helper` a static function (Program) it calls, or None."""
    locals: list
    lines: list
    helper: object = None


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


def composites(job, prefix: str, real: str) -> dict:
    """{function name: Composite} for the functions of `job` composed in C."""
    if job.c_scalar != "double":
        return {}
    progs = {p.fn.name: p for p in job.programs}
    n = job.arm.n
    p_arg = ", p" if job.symbolic else ""
    out = {}

    def has(*names):
        return all(x in progs for x in names)

    if has("inverse_dynamics", "nonlinear"):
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
    for space, d in (("cylindrical", 3), ("pose", 6)):
        fd, jac = f"forward_dynamics_{space}", f"jacobian_{space}"
        if has(fd, jac, "forward_dynamics", f"fk_{space}"):
            lines = [f"{prefix}_{jac}(q{p_arg}, J);"]
            for i in range(n):
                terms = " + ".join(f"J[{r * n + i}] * Fe[{r}]" for r in range(d))
                lines.append(f"t[{i}] = tau[{i}] + ({terms});")
            call = f"{prefix}_forward_dynamics(q, qd, t{p_arg}, qdd_out)"
            if space == "cylindrical":     # J divides by the radius r: its check as well
                lines += [f"{prefix}_fk_cylindrical(q{p_arg}, X);",
                          f"return (X[0] > 0.0) ? {call} : {prefix.upper()}_FD_NOT_POSITIVE;"]
                out[fd] = Composite([("J", d * n), ("t", n), ("X", 3)], lines)
            else:
                out[fd] = Composite([("J", d * n), ("t", n)], lines + [f"return {call};"])
    # the pose estimate stays standalone: its 6 x 6 determinant (by cofactors) is most of
    # it, and the C pose step calls it every period
    for space, d in (("cylindrical", 3),):
        fe, jac = f"force_estimate_{space}", f"jacobian_{space}"
        if has(fe, jac, "inverse_dynamics") and n >= d:
            helper = damped_lsq_program(job.arm, n, d, f"damped_lsq_{space}")
            lines = [f"{prefix}_{jac}(q{p_arg}, J);",
                     f"{prefix}_inverse_dynamics(q, qd, qdd{p_arg}, text);"]
            lines += [f"text[{i}] -= tau[{i}];" for i in range(n)]
            lines.append(f"{prefix}_damped_lsq_{space}(J, text, Fe_out, status_out);")
            out[fe] = Composite([("J", d * n), ("text", n)], lines, helper)
    return out
