"""C backend: a C99 header and source, every symbol prefixed by the arm name.

Functions take `const double` arrays and write caller-owned output arrays.
No malloc, no static mutable state: reentrant and safe in a real-time thread.
Only <math.h> is used (link with -lm).

By default sin/cos of the joint angles go through the file's own `static`
sincos kernel (Cody-Waite reduction by pi/2 and minimax polynomials; about
1 ulp, falls back to libm for |x| > 1e5 or NaN); `fast_trig=False` calls libm.
Products feeding a sum are written PREFIX_FMA(a, b, c), which is fma() when
<math.h> defines FP_FAST_FMA (a target with hardware FMA, e.g. -march=native)
and exactly a*b + c otherwise, so a plain -O2 build is unchanged. Double builds
write it through the file-local short names FMA(a, b, c) and FMS(a, b, c, d) =
PREFIX_FMA(a, b, -(c*d)) (#undef at the end of the file).
"""
from __future__ import annotations

import math
import re
import struct

import hashlib
import json

from ..program import Program
from .base import NonFiniteConstant, Printer
from ..expressions import Port
from .ccompose import INLINE_KERNELS, composites
from .job import Backend, RenderJob
from .ops import c_suffix, c_templates
from .preamble import preamble


FLT_MAX = 3.4028234663852886e38


def _f32(v: float) -> float:
    """v rounded to the nearest IEEE single (inf beyond FLT_MAX's rounding range)."""
    try:
        return struct.unpack("<f", struct.pack("<f", v))[0]
    except OverflowError:
        return math.copysign(math.inf, v)


def c_literal(v: float, scalar: str = "double") -> str:
    """A C literal of v: repr (shortest round trip) for double; for float the shortest
    decimal that reads back as the float nearest to v, with an `f` suffix."""
    v = float(v)
    if not math.isfinite(v):
        raise NonFiniteConstant(f"non-finite constant {v!r}")
    if c_suffix(scalar) == "":
        r = repr(v)
        return r if any(ch in r for ch in ".e") else r + ".0"
    f = _f32(v)
    if not math.isfinite(f):
        raise NonFiniteConstant(f"constant {v!r} overflows single precision")
    for digits in range(1, 10):
        r = f"{f:.{digits}g}"
        if _f32(float(r)) == f:
            break
    if not any(ch in r for ch in ".en"):
        r += ".0"
    elif "e" in r and "." not in r.split("e")[0]:
        m, e = r.split("e")
        r = f"{m}.0e{e}"
    return r + "f"


def strip_outer(t: str) -> str:
    """t without one pair of parentheses around all of it ("(a + (b))" -> "a + (b)", "(a) +
    (b)" unchanged): where t stands alone (an initializer, an output, a function argument),
    the pair is redundant, as every generated expression is below C's comma and assignment
    operators."""
    if not (t.startswith("(") and t.endswith(")")):
        return t
    depth = 0
    for i, ch in enumerate(t):
        depth += ch == "("
        depth -= ch == ")"
        if depth == 0:
            return t[1:-1] if i == len(t) - 1 else t
    return t


#: binary operators printed without spaces (the tree is fixed by the parentheses kept around
#: every operation, so evaluation order and rounding are those of the spaced form)
_BINARY = {"add": "+", "sub": "-", "mul": "*", "div": "/"}


def _is_literal(t: str) -> bool:
    try:
        float(strip_outer(t).rstrip("f"))
    except ValueError:
        return False
    return True


def _neg(t: str) -> str:
    """The text of -t: a negative literal loses its sign ("--0.5" is not C), else (-t)."""
    if t.startswith("-"):
        try:
            float(t.rstrip("f"))
            return t[1:]
        except ValueError:
            pass
    return f"(-{t})"


class CPrinter(Printer):
    """Prints for one C scalar type (`double` or `float`): float uses the `f` functions of
    <math.h>, `f`-suffixed literals and `float` locals, so nothing promotes to double."""

    def __init__(self, prefix: str = "", fast_trig: bool = True, fma: bool = True,
                 scalar: str = "double"):
        self.prefix = prefix
        self.fast_trig = fast_trig
        self.fma = fma
        self.scalar = scalar
        self.templates = c_templates(scalar)
        if fast_trig and scalar == "double":      # the file's own kernels (source.c.j2)
            self.templates["atan2"] = f"{prefix}_atan2({{}}, {{}})"
            self.templates["fmax"] = f"{prefix}_fmax({{}}, {{}})"     # compares, not calls
            self.templates["fmin"] = f"{prefix}_fmin({{}}, {{}})"
        self.zero = c_literal(0.0, scalar)
        # compact text (double builds): fewer bytes, and, as shorter texts inline more
        # single-use values (MAX_INLINE), a different but equivalent straight-line program;
        # float builds keep the spaced form, whose code for the Cortex-M4F is a few bytes
        # smaller (make embedded's flash budget)
        self.compact = scalar == "double"
        self.kernel_mode = False

    def fuse(self, nd, nodes, text, inlined):
        """a*b + c and a*b - c as PREFIX_FMA(a, b, c): fma() where the target has a fast
        one (FP_FAST_FMA, e.g. -march=native on x86-64), else the plain expression."""
        if not self.fma or nd.op not in ("add", "sub"):
            return None
        x, y = nd.args

        def mul(i):
            n = nodes[i]
            return n.args if (n.kind == "op" and n.op == "mul" and i in inlined) else None
        macro = "FMA" if self.compact else f"{self.prefix.upper()}_FMA"   # FMA: file-local

        def fma(a, b, c):
            if not self.compact:
                return f"{macro}({a}, {b}, {c})"
            return f"{macro}({strip_outer(a)},{strip_outer(b)},{strip_outer(c)})"
        if nd.op == "add":
            if mul(y):
                a, b = mul(y)
                return fma(text[a], text[b], text[x])
            if mul(x):
                a, b = mul(x)
                return fma(text[a], text[b], text[y])
        else:
            if mul(x):
                a, b = mul(x)
                if self.compact and mul(y):    # a*b - c*d: FMS(a, b, c, d)
                    c, d = mul(y)
                    return (f"FMS({strip_outer(text[a])},"
                            f"{strip_outer(text[b])},{strip_outer(text[c])},"
                            f"{strip_outer(text[d])})")
                return fma(text[a], text[b], _neg(text[y]))
            if mul(y):
                a, b = mul(y)
                return fma(_neg(text[a]), text[b], text[x])
        return None

    def literal(self, v: float) -> str:
        return c_literal(v, self.scalar)

    def format_op(self, op: str, args: list) -> str:
        """Compact C: `(a*b)` for the four binary operators (a space only where `--` or `++`
        would form), and function arguments without redundant outer parentheses."""
        if (op in ("fmax", "fmin") and self.templates[op].startswith(f"{self.prefix}_")
                and _is_literal(args[0]) and not _is_literal(args[1])):
            args = [args[1], args[0]]         # the file's fmax/fmin: a constant second
        if not self.compact:
            return super().format_op(op, args)
        if op in _BINARY:
            a, b = args
            sym = _BINARY[op]
            return f"({a}{sym}{' ' if b[:1] == sym else ''}{b})"
        form = self.templates[op]
        if form[:1].isalpha():                 # a call: sqrt(...), fmax(..., ...), ...
            name = form[:form.index("(")]
            return f"{name}({','.join(strip_outer(x) for x in args)})"
        return form.format(*args)

    def pretreat(self, prog: Program, input_text):
        """sin/cos of an input become one call of the file's own sincos kernel (in a trig
        kernel, `kernel_mode`: read from sc[2i], sc[2i + 1]; ccompose.py)."""
        if self.kernel_mode:
            pre, names = {}, {}
            for nd in prog.nodes:
                x = prog.nodes[nd.args[0]] if nd.kind == "op" and nd.args else None
                if nd.op in ("sin", "cos") and x is not None and x.kind == "input":
                    i = 2 * x.index + (nd.op == "cos")
                    pre[nd.id] = names[i] = f"{nd.op[0]}q_{x.index}"
            return pre, [f"const {self.prefix.upper()}_REAL " + ", ".join(
                f"{names[i]} = sc[{i}]" for i in sorted(names)) + ";"] if names else []
        if not self.fast_trig:
            return {}, []
        by_arg: dict = {}
        for nd in prog.nodes:
            if nd.kind == "op" and nd.op in ("sin", "cos") and input_text(nd.args[0]) is not None:
                by_arg.setdefault(nd.args[0], {})[nd.op] = nd.id
        pre, lines = {}, []
        for arg in sorted(by_arg):
            x = input_text(arg)
            sn, cs = (f"s{x}", f"c{x}") if self.compact else (f"sin_{x}", f"cos_{x}")
            for op, nid in by_arg[arg].items():
                pre[nid] = sn if op == "sin" else cs
            lines.append(f"{self.prefix.upper()}_REAL {sn}, {cs};")
            lines.append(f"{self.prefix}_sincos({x}, &{sn}, &{cs});")
        return pre, lines


_LITERAL = re.compile(r"(?<![\w.])\d+\.\d+(?:e-?\d+)?(?![\w.])")


def name_constants(contexts: list, min_uses: int = 2, min_len: int = 6) -> list:
    """Every literal of at least `min_len` characters that the bodies use `min_uses` times
    or more becomes a file-local macro k1, k2, ... (numbered by first use; the template
    #undefs them at the end of the file), and the bodies' texts use the name: fewer bytes,
    the same tokens after preprocessing. Returns [(name, literal), ...]."""
    def texts(f):
        b = f["body"]
        yield from (e for _, e in b.statements)
        yield from (e for port in b.outputs for e in port)
        yield from b.checks
    count: dict = {}
    for f in contexts:
        for t in texts(f):
            for lit in _LITERAL.findall(t):
                count[lit] = count.get(lit, 0) + 1
    names = {}
    for lit, k in count.items():               # dicts keep the order of first use
        if k >= min_uses and len(lit) >= min_len:
            names[lit] = f"k{len(names) + 1}"
    if not names:
        return []

    def sub(t):
        return _LITERAL.sub(lambda m: names.get(m.group(0), m.group(0)), t)
    for f in contexts:
        b = f["body"]
        b.statements = [(nm, sub(e)) for nm, e in b.statements]
        b.outputs = [[sub(e) for e in port] for port in b.outputs]
        b.checks = [sub(e) for e in b.checks]
    return [(nm, lit) for lit, nm in names.items()]


def output_lines(name: str, exprs: list, zero: str, compact: bool) -> list:
    """The assignments of one output port; in compact text a run of four or more zeros
    is one loop."""
    lines, i = [], 0
    while i < len(exprs):
        j = i
        while compact and j < len(exprs) and exprs[j] == zero:
            j += 1
        if j - i >= 4:
            lines.append(f"for (int i = {i}; i < {j}; ++i) {name}_out[i] = {zero};")
            i = j
        else:
            lines.append(f"{name}_out[{i}] = {exprs[i]};")
            i += 1
    return lines


class CBackend(Backend):
    """Config and rendering for the C target: <module>.h and <module>.c (the printer route,
    or CasADi's code generator behind the same header: backends/casadi_c.py)."""
    name = "c"

    def __init__(self, prefix: str, fast_trig: bool = True, scalar: str = "double",
                 abi_options: dict | None = None):
        self.printer = CPrinter(prefix, fast_trig, scalar=scalar)
        self.prefix = prefix
        self.fast_trig = fast_trig
        self.scalar = scalar
        self.abi_options = abi_options or {}

    def literal(self, v: float) -> str:
        """A constant of the file's scalar type (the `c_lit` template filter)."""
        return c_literal(v, self.scalar)

    def templates_to_render(self, job: RenderJob) -> list[tuple[str, str]]:
        source = "c/casadi_source.c.j2" if job.c_route == "casadi" else "c/source.c.j2"
        return [("c/header.h.j2", f"{job.module}.h"), (source, f"{job.module}.c")]

    def context(self, job: RenderJob, files: dict) -> dict:
        m = job.module
        comps = (composites(job, m, f"{m.upper()}_REAL", self.fast_trig)
                 if job.c_route != "casadi" else {})
        helpers, seen = [], set()
        for c in comps.values():
            for prog, is_kernel in c.helpers:
                if (prog.fn.name, is_kernel) not in seen:
                    seen.add((prog.fn.name, is_kernel))
                    helpers.append(self.kernel_context(prog) if is_kernel else
                                   dict(self.function_context(prog), static=True,
                                        inline=True))   # the damped least squares
        functions = [self.function_context(p, comps.get(p.fn.name)) for p in job.programs]
        constants = name_constants(helpers + functions) if self.printer.compact else []
        return dict(job.common(), helpers=helpers, functions=functions, constants=constants,
                    prefix=m, PREFIX=m.upper(), fast_trig=self.fast_trig,
                    scalar=self.scalar, c_route=job.c_route, guard=f"{m.upper()}_H",
                    preamble=preamble(job, "c", table=True, name_prefix=m + "_"),
                    source_preamble=preamble(
                        job, "c", see=f"{m}.h",
                        extra=("Route: CasADi C code generator (--c-route casadi), wrapped "
                               f"in the API of {m}.h.",) if job.c_route == "casadi" else ()))

    def abi(self, job: RenderJob, header: str) -> str:
        """The generation identity: the first 32 bits of the sha256 of the generator version,
        the arm file's sha256, the options and the header below its provenance comment (with
        the placeholder; the C route is left out: both give the same header), so the arm
        file's path (which depends on where it lies) is not part of it."""
        src = " ".join([job.version, job.arm.sha256,
                        json.dumps(self.abi_options, sort_keys=True),
                        header[header.index("*/") + 2:]])
        return "0x" + hashlib.sha256(src.encode()).hexdigest()[:8] + "UL"

    def render(self, env, job: RenderJob, files: dict) -> dict:
        cenv = env.overlay()
        cenv.filters["c_lit"] = self.literal
        cenv.globals["output_lines"] = output_lines
        ctx = self.context(job, files)
        (ht, hname), (st, sname) = self.templates_to_render(job)
        header = cenv.get_template(ht).render(**ctx)
        ctx["abi"] = self.abi(job, header)
        if job.c_route == "casadi":
            from .casadi_c import CasadiCBackend
            source = CasadiCBackend(job.module).source(job.programs, cenv, ctx, st)
        else:
            source = cenv.get_template(st).render(**ctx)
        return {hname: header.replace("@ABI@", ctx["abi"]), sname: source}

    def kernel_context(self, prog: Program) -> dict:
        """The static trig kernel <name>_k of a program (ccompose.py): its inputs, then sc
        (sin and cos of q[i] at 2i, 2i + 1), then its outputs; INLINE_KERNELS are forced
        inline where the compiler allows it."""
        self.printer.kernel_mode = True
        try:
            ctx = self.function_context(prog)
        finally:
            self.printer.kernel_mode = False
        sc = Port("sc", 2 * next(p.size for p in prog.fn.inputs if p.name == "q"),
                  "sin and cos of q")
        trig = sum(nd.kind == "op" and nd.op in ("sin", "cos")
                   and prog.nodes[nd.args[0]].kind == "input" for nd in prog.nodes)
        return dict(ctx, name=prog.fn.name + "_k", inputs=list(prog.fn.inputs) + [sc],
                    static=True, kernel=True, inline=prog.fn.name in INLINE_KERNELS,
                    n_ops=prog.n_ops - trig)      # the sines and cosines are the caller's

    def function_context(self, prog: Program, composite=None) -> dict:
        """Template context of one function. The forward dynamics return an error code:
        <PREFIX>_FD_NOT_POSITIVE when a divisor (a pivot of the LDL^T factorisation of I(q)
        or of the articulated-body recursion, or the cylindrical radius) is not > 0."""
        fn = prog.fn
        checked = fn.name.startswith("forward_dynamics")
        body = self.printer.body(prog, check_divisors=checked)
        if self.printer.compact:
            body.statements = [(nm, strip_outer(e)) for nm, e in body.statements]
            body.outputs = [[strip_outer(e) for e in port] for port in body.outputs]
        # the used input elements, six to a line (float builds: one, their text unchanged):
        # (port, [(name, index), ...] lines) or (port, None) for an unused port
        per = 6 if self.scalar == "double" else 1
        body.unpack = [(port, [used[i:i + per] for i in range(0, len(used), per)] or None)
                       for port, names in body.unpack
                       for used in [[(nm, k) for k, nm in enumerate(names) if nm]]]
        return {"name": fn.name, "doc": fn.doc, "inputs": fn.inputs, "outputs": fn.outputs,
                "static": False, "composite": composite, "kernel": False, "inline": False,
                "returns_code": checked, "checks": body.checks or [],
                "body": body, "ops": prog.ops, "n_ops": prog.n_ops,
                "formulation": prog.formulation, "alternatives": prog.alternatives}
