"""derive/schedule.py: the latency-first order keeps every value and starts the long chain
first. The generated pose eq. 8 that uses it is checked against Pinocchio in
tests/test_formulations.py and tests/test_bench_pose.py; here the pass itself, on a small
program evaluated node by node (bit for bit: only the order may change)."""
from __future__ import annotations

import math
import random

import casadi as ca

from derive.expressions import GenFunction, Port
from derive import program as program_mod
from derive.program import lower
from derive.schedule import latency_order

OPS = {"add": lambda a, b: a + b, "sub": lambda a, b: a - b, "mul": lambda a, b: a * b,
       "div": lambda a, b: a / b, "sqrt": math.sqrt, "atan2": math.atan2, "neg": lambda a: -a,
       "sq": lambda a: a * a, "twice": lambda a: 2 * a, "sin": math.sin, "cos": math.cos}


def run(prog, args):
    """Evaluate a Program in its node order; a node read before it is computed raises."""
    val = {}
    for nd in prog.nodes:
        if nd.kind == "input":
            val[nd.id] = args[nd.arg][nd.index]
        elif nd.kind == "const":
            val[nd.id] = nd.value
        else:
            val[nd.id] = OPS[nd.op](*[val[a] for a in nd.args])     # KeyError: out of order
    return [[val[i] for i in port] for port in prog.outputs]


def program(latency_first, min_ops=0):
    """Cheap chains (x) beside a long one (a sqrt, an atan2, a division on y): the
    pose eq. 8's shape, where the orientation error waits behind the forward pass.
    min_ops: program.LATENCY_FIRST_MIN_OPS for this lowering (0: any size is reordered)."""
    x, y = ca.SX.sym("x", 3), ca.SX.sym("y", 3)
    chains = [x[0] * (k + 2.0) for k in range(8)]     # more ready values than WIDTH
    for _ in range(4):
        chains = [c * x[1] + x[2] for c in chains]
    cheap = sum(chains[1:], chains[0])
    s = ca.sqrt(y[0] * y[0] + y[1] * y[1])
    long_ = ca.atan2(s, y[2]) / (s + 1.0)
    outs = [cheap + long_, cheap * long_]
    fn = GenFunction("f", "test", [Port("x", 3, ""), Port("y", 3, "")],
                     [Port("o", 2, "")], [x, y], [ca.vertcat(*outs)], latency_first)
    saved = program_mod.LATENCY_FIRST_MIN_OPS
    program_mod.LATENCY_FIRST_MIN_OPS = min_ops
    try:
        return lower(fn)
    finally:
        program_mod.LATENCY_FIRST_MIN_OPS = saved


def test_same_values_bit_for_bit_and_a_valid_order():
    plain, sched = program(False), program(True)
    assert sorted(n.op for n in plain.nodes) == sorted(n.op for n in sched.nodes)
    assert sched.ops == plain.ops and sched.n_ops == plain.n_ops
    assert all(a < nd.id for nd in sched.nodes for a in nd.args)     # topological, renumbered
    assert [nd.id for nd in sched.nodes] == list(range(len(sched.nodes)))
    rng = random.Random(7)
    for _ in range(50):
        args = [[rng.uniform(-2, 2) for _ in range(3)] for _ in range(2)]
        assert run(sched, args) == run(plain, args)


def test_the_long_chain_starts_first():
    """CasADi's depth-first order emits the cheap chain (the first operand) first; the
    schedule issues the sqrt before most of it (and the cheap chain during the sqrt)."""
    for prog, long_first in ((program(False), False), (program(True), True)):
        ops = [nd.op for nd in prog.nodes if nd.kind == "op"]
        assert (ops.index("sqrt") < len(ops) // 4) == long_first, ops


def test_pure_function_of_the_program():
    a, b = latency_order(program(False)), latency_order(program(False))
    assert [(n.op, n.args) for n in a.nodes] == [(n.op, n.args) for n in b.nodes]


def test_short_bodies_keep_casadis_order():
    """Below LATENCY_FIRST_MIN_OPS a latency_first function is not reordered (the default
    arm's 3-D eq. 8, 259 ops, keeps its order and its embedded flash); the 3-D and 6-D eq. 8
    of the 6- and 7-joint arms (735 ops and up) are."""
    small = program(True, min_ops=10 ** 6)
    assert [(n.op, n.args) for n in small.nodes] == [(n.op, n.args) for n in program(False).nodes]
    assert program_mod.LATENCY_FIRST_MIN_OPS <= 735
