"""Alternative C route: CasADi's own C code generator, behind the same friendly API.

`python -m derive --c-route casadi ARM` writes <module>.c from casadi.CodeGenerator
(one CasADi function per generated function, inputs and outputs densified) and wraps
each in the same `void <module>_<fn>(const double in[...], ..., double out[...])`
signature as the default printer route, with its work arrays on the stack. The
header is the default route's. The benchmark (bench/run.py) measures both routes;
the printer route is the default because it is faster (see bench/results.md), and
this one stays as a documented option and a cross-check. CasADi's code has unused
parameters, so this file turns that one warning off with a GCC pragma.
"""
from __future__ import annotations

import casadi as ca

from ..program import Program


class CasadiCBackend:
    name = "casadi-c"

    def __init__(self, prefix: str):
        self.prefix = prefix

    def source(self, progs: list[Program], env, ctx: dict,
               template: str = "c/casadi_source.c.j2") -> str:
        cg = ca.CodeGenerator(f"{self.prefix}_cs", {"with_header": False})
        wrappers = []
        for p in progs:
            fn = p.fn
            cname = f"{self.prefix}_cs_{fn.name}"
            outs = [ca.densify(ca.cse(o)) for o in fn.sx_out]
            F = ca.Function(cname, fn.sx_in, outs)
            cg.add(F)
            wrappers.append({"name": fn.name, "cname": cname, "inputs": fn.inputs,
                             "outputs": fn.outputs, "sz_w": max(1, F.sz_w()),
                             "sz_iw": max(1, F.sz_iw()), "n_ops": p.n_ops, "ops": p.ops,
                             "returns_code": fn.name.startswith("forward_dynamics")})
        return env.get_template(template).render(
            casadi_code=cg.dump(), wrappers=wrappers, **ctx)
