"""Lower a generated function's SX graph to a straight-line program.

One CSE (casadi.cse) runs across all outputs of the function, then CasADi's
SX algorithm is read instruction by instruction (with `live_variables`
off, so every instruction writes its own value); functions declared
`latency_first` (every space's eq. 8) of at least LATENCY_FIRST_MIN_OPS operations are then
reordered by derive/schedule.py. The result is a list of
`Node`s in SSA form that the language backends print, plus operation counts.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import casadi as ca

from .expressions import GenFunction
from .schedule import latency_order

#: `latency_first` functions are reordered only from this many operations on: a body much
#: longer than an out-of-order core's window (a few hundred instructions), where the text's
#: order decides what overlaps. Measured (gcc -O2, interleaved, docs/performance.md): the 3-D
#: eq. 8 of the UR5 (735 ops) -9 %, of the Panda (1,109) -7 %; the default arm's (259 ops,
#: ~600 instructions) gained nothing (+3 % instructions), so it keeps CasADi's order.
LATENCY_FIRST_MIN_OPS = 400

# op -> (name, arity, category) ; categories: add, mul, div, trig, sqrt, other
OPS = {
    ca.OP_ADD: ("add", 2, "add"), ca.OP_SUB: ("sub", 2, "add"), ca.OP_NEG: ("neg", 1, "add"),
    ca.OP_MUL: ("mul", 2, "mul"), ca.OP_DIV: ("div", 2, "div"), ca.OP_SQ: ("sq", 1, "mul"),
    ca.OP_TWICE: ("twice", 1, "add"), ca.OP_INV: ("inv", 1, "div"),
    ca.OP_SIN: ("sin", 1, "trig"), ca.OP_COS: ("cos", 1, "trig"), ca.OP_TAN: ("tan", 1, "trig"),
    ca.OP_ATAN2: ("atan2", 2, "trig"), ca.OP_ATAN: ("atan", 1, "trig"),
    ca.OP_ASIN: ("asin", 1, "trig"), ca.OP_ACOS: ("acos", 1, "trig"),
    ca.OP_TANH: ("tanh", 1, "other"), ca.OP_EXP: ("exp", 1, "other"),
    ca.OP_LOG: ("log", 1, "other"), ca.OP_SQRT: ("sqrt", 1, "sqrt"),
    ca.OP_FABS: ("fabs", 1, "other"), ca.OP_SIGN: ("sign", 1, "other"),
    ca.OP_FMAX: ("fmax", 2, "other"), ca.OP_FMIN: ("fmin", 2, "other"),
    ca.OP_LT: ("lt", 2, "other"), ca.OP_LE: ("le", 2, "other"),
    ca.OP_IF_ELSE_ZERO: ("if_else_zero", 2, "other"),
    ca.OP_REMAINDER: ("remainder", 2, "other"), ca.OP_FLOOR: ("floor", 1, "other"),
    ca.OP_POW: ("pow", 2, "other"), ca.OP_CONSTPOW: ("pow", 2, "other"),
    ca.OP_COPYSIGN: ("copysign", 2, "other"), ca.OP_HYPOT: ("hypot", 2, "sqrt"),
}


@dataclass
class Node:
    """One SSA value. kind: 'input' (arg, index), 'const' (value), 'op' (name, args)."""
    id: int
    kind: str
    op: str = ""
    args: tuple = ()
    value: float = 0.0
    arg: int = 0
    index: int = 0


@dataclass
class Program:
    fn: GenFunction
    nodes: list             # every value, in evaluation order
    outputs: list           # per output port: list of node ids (None = structural zero)
    ops: Counter            # category -> count
    formulation: str = ""   # "closed" or "recursive": which model the graph came from
    alternatives: dict = field(default_factory=dict)   # formulation -> op count

    @property
    def n_ops(self) -> int:
        return sum(self.ops.values())


def lower(fn: GenFunction) -> Program:
    outs = ca.cse(ca.vertcat(*fn.sx_out)) if fn.sx_out else ca.SX(0, 1)
    declared = {str(v) for x in fn.sx_in for v in ca.symvar(x)}
    free = sorted({str(v) for v in ca.symvar(outs)} - declared)
    if free:   # PyDy-style up-front check: every symbol must be a declared input
        raise ValueError(f"{fn.name}: outputs depend on undeclared symbols {free}")
    f = ca.Function(fn.name, fn.sx_in, [outs], {"live_variables": False})
    nodes: list[Node] = []
    reg: dict[int, int] = {}
    flat_out: dict[int, int] = {}
    const_ids: dict[float, int] = {}
    ops = Counter()
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        ins = f.instruction_input(k)
        res = f.instruction_output(k)
        if op == ca.OP_INPUT:
            nid = len(nodes)
            nodes.append(Node(nid, "input", arg=ins[0], index=ins[1]))
            reg[res[0]] = nid
        elif op == ca.OP_OUTPUT:
            flat_out[res[1]] = reg[ins[0]]
        elif op == ca.OP_CONST:
            v = float(f.instruction_constant(k))
            key = v if v != 0 else 0.0
            if key not in const_ids:
                const_ids[key] = len(nodes)
                nodes.append(Node(len(nodes), "const", value=key))
            reg[res[0]] = const_ids[key]
        elif op == ca.OP_ASSIGN:
            reg[res[0]] = reg[ins[0]]
        else:
            if op not in OPS:
                raise NotImplementedError(f"{fn.name}: CasADi op {op} has no printer")
            name, arity, cat = OPS[op]
            args = tuple(reg[i] for i in ins[:arity])
            nid = len(nodes)
            nodes.append(Node(nid, "op", op=name, args=args))
            reg[res[0]] = nid
            ops[cat] += 1
    # map flat output nonzeros back to (port, element)
    sp = f.sparsity_out(0)
    rows = sp.row()
    outputs = []
    for port in fn.outputs:
        outputs.append([None] * port.size)
    port_of = []
    for pi, port in enumerate(fn.outputs):
        port_of += [(pi, e) for e in range(port.size)]
    for nz, row in enumerate(rows):
        pi, e = port_of[row]
        outputs[pi][e] = flat_out.get(nz)
    prog = Program(fn=fn, nodes=nodes, outputs=outputs, ops=ops)
    if fn.latency_first and prog.n_ops >= LATENCY_FIRST_MIN_OPS:
        prog = latency_order(prog)
    return prog


def op_summary(prog: Program) -> str:
    o = prog.ops
    return (f"{prog.n_ops} ops ({o['add']} add/sub, {o['mul']} mul, {o['div']} div, "
            f"{o['trig']} trig, {o['sqrt']} sqrt, {o['other']} other)")
