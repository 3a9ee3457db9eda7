"""Shared printing machinery: turns a `Program` into statements and output expressions.

A value used exactly once is inlined into its user (unless its text would get
long), everything else becomes a local temporary. Operators whose printed form
repeats an argument (square, sign) count that argument twice, so inlining never
duplicates work. Each language backend supplies the operator templates.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..program import Program

MAX_INLINE = 96   # characters


class NonFiniteConstant(ValueError):
    """A constant of the program is inf or NaN: the arm's values overflow double precision."""


@dataclass
class Body:
    unpack: list          # (port name, [element names or None for unused])
    statements: list      # (temp name, expression text)
    outputs: list         # per output port, list of expression texts
    prelude: list         # backend-specific lines after unpacking (e.g. sincos calls)
    checks: list = None   # with check_divisors: the text of every non-constant divisor


class Printer:
    """Base printer. Subclasses define `templates` (op -> format) and `literal`."""

    templates: dict = {}
    twice_args: frozenset = frozenset({"sq", "sign"})
    zero = "0.0"

    def literal(self, v: float) -> str:
        r = repr(float(v))
        if r in ("inf", "-inf", "nan"):
            raise NonFiniteConstant(f"non-finite constant {r}")
        return r

    @staticmethod
    def input_name(port: str, i: int) -> str:
        return f"{port}_{i}"

    def pretreat(self, prog: Program, input_text) -> tuple[dict, list]:
        """Hook: node id -> variable name for values the backend computes itself, and the
        lines that compute them. The base printer computes everything inline."""
        return {}, []

    def format_op(self, op: str, args: list) -> str:
        """Hook: the text of one operation from its arguments' texts."""
        return self.templates[op].format(*args)

    def fuse(self, nd, nodes, text, inlined) -> str | None:
        """Hook: a fused form of `nd` (e.g. fused multiply-add), or None."""
        return None

    def body(self, prog: Program, check_divisors: bool = False) -> Body:
        """check_divisors: also list the non-constant divisors (each one a named value, not
        inlined) so that the caller can report a non-positive one (a failed factorisation)."""
        nodes = prog.nodes
        divisors = set()
        if check_divisors:
            for nd in nodes:
                if nd.kind == "op" and nd.op in ("div", "inv"):
                    d = nd.args[1] if nd.op == "div" else nd.args[0]
                    if nodes[d].kind != "const":
                        divisors.add(d)
        inlined: set = set()
        uses = [0] * len(nodes)
        text: dict[int, str] = {}
        statements = []
        used_inputs = {}
        tcount = 0

        def input_text(nid):
            nd = nodes[nid]
            if nd.kind != "input":
                return None
            used_inputs.setdefault(nd.arg, set()).add(nd.index)
            return self.input_name(prog.fn.inputs[nd.arg].name, nd.index)

        pre, prelude = self.pretreat(prog, input_text)
        for nd in nodes:
            if nd.kind == "op" and nd.id not in pre:   # a pretreated value's args: its own
                k = 2 if nd.op in self.twice_args else 1
                for a in nd.args:
                    uses[a] += k
        for port in prog.outputs:
            for nid in port:
                if nid is not None:
                    uses[nid] += 1
        for nd in nodes:
            if nd.id in pre:
                text[nd.id] = pre[nd.id]
            elif nd.kind == "input":
                port = prog.fn.inputs[nd.arg].name
                name = self.input_name(port, nd.index)
                if uses[nd.id]:
                    used_inputs.setdefault(nd.arg, set()).add(nd.index)
                text[nd.id] = name
            elif nd.kind == "const":
                text[nd.id] = self.literal(nd.value)
            else:
                expr = (self.fuse(nd, nodes, text, inlined)
                        or self.format_op(nd.op, [text[a] for a in nd.args]))
                if uses[nd.id] == 1 and len(expr) <= MAX_INLINE and nd.id not in divisors:
                    text[nd.id] = expr
                    inlined.add(nd.id)
                elif uses[nd.id] == 0:
                    continue
                else:
                    name = f"t{tcount}"
                    tcount += 1
                    statements.append((name, expr))
                    text[nd.id] = name
        unpack = []
        for ai, port in enumerate(prog.fn.inputs):
            idx = used_inputs.get(ai, set())
            unpack.append((port.name, [self.input_name(port.name, i) if i in idx else None
                                       for i in range(port.size)]))
        outputs = [[text[nid] if nid is not None else self.zero for nid in port]
                   for port in prog.outputs]
        checks = [text[d] for d in sorted(divisors)]
        return Body(unpack=unpack, statements=statements, outputs=outputs, prelude=prelude,
                    checks=checks)
