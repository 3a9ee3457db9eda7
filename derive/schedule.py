"""Latency-first order of a lowered program (derive/program.py): the same values, emitted in
an order in which the longest dependency chains start first.

CasADi's depth-first sort emits an operand's whole tree before its user, so in the pose
space's eq. 8 the orientation error (a sqrt, the atan2 kernel and two divisions, about a
third of the call's latency) is emitted after the whole forward pass and right before the
backward pass that waits for it: the chain runs alone. A C compiler at -O2 keeps the
source order of a long straight-line body (x86-64 GCC schedules only after register
allocation, within basic blocks), and an out-of-order core sees only a window of some
hundred instructions, so the order of the text decides what overlaps.

The 3-D eq. 8 of a 6- or 7-joint arm gains too (the bias's backward pass waits for the
task force there as well): -9 % (UR5) and -7 % (Panda) per call at gcc -O2; bodies below
program.LATENCY_FIRST_MIN_OPS keep CasADi's order.

`latency_order` is list scheduling on a simple machine model: every value has a height (its
latency plus the longest path from it to an output), and in each cycle up to WIDTH ready
values are emitted, tallest first. Only the order changes: every node keeps its operation
and operands (the printers' inlining may name a value that was inlined before, which only a
build with fused multiply-adds can round differently).
"""
from __future__ import annotations

import heapq
from dataclasses import replace

WIDTH = 4                     # values issued per cycle of the model
#: cycles per operation (a recent x86-64 core; the kernels' calls as measured chains)
LATENCY = {"add": 3, "sub": 3, "neg": 1, "twice": 3, "mul": 3, "sq": 3, "div": 13,
           "inv": 13, "sqrt": 18, "sin": 40, "cos": 40, "atan2": 60, "fabs": 1,
           "fmax": 2, "fmin": 2, "copysign": 2, "lt": 2, "le": 2, "if_else_zero": 2}
DEFAULT_LATENCY = 20


def latency_order(prog):
    """`prog` (a program.Program) with its operation nodes reordered latency-first (inputs and constants stay
    in front, in their order); node ids are renumbered to the new positions."""
    nodes = prog.nodes
    N = len(nodes)
    users = [[] for _ in range(N)]
    for nd in nodes:
        if nd.kind == "op":
            for a in set(nd.args):
                users[a].append(nd.id)
    lat = [LATENCY.get(nd.op, DEFAULT_LATENCY) if nd.kind == "op" else 0 for nd in nodes]
    height = [0] * N
    for nd in reversed(nodes):                      # nodes are in topological order
        height[nd.id] = lat[nd.id] + max((height[u] for u in users[nd.id]), default=0)
    order = [nd.id for nd in nodes if nd.kind != "op"]
    waiting = [0] * N                               # operands not yet issued
    ready_at = [0] * N                              # cycle at which all operands are done
    for nd in nodes:
        if nd.kind == "op":
            waiting[nd.id] = sum(1 for a in set(nd.args) if nodes[a].kind == "op")
    pending = []                                    # (ready cycle, -height, id)
    for nd in nodes:
        if nd.kind == "op" and waiting[nd.id] == 0:
            heapq.heappush(pending, (0, -height[nd.id], nd.id))
    avail, cycle = [], 0                            # avail: (-height, id)
    while pending or avail:
        while pending and pending[0][0] <= cycle:
            _, h, i = heapq.heappop(pending)
            heapq.heappush(avail, (h, i))
        if not avail:
            cycle = pending[0][0]
            continue
        for _ in range(min(WIDTH, len(avail))):
            _, i = heapq.heappop(avail)
            order.append(i)
            done = cycle + lat[i]
            for u in users[i]:
                ready_at[u] = max(ready_at[u], done)
                waiting[u] -= 1
                if waiting[u] == 0:
                    heapq.heappush(pending, (ready_at[u], -height[u], u))
        cycle += 1
    if len(order) != N:
        raise AssertionError(f"{prog.fn.name}: the schedule lost {N - len(order)} nodes")
    new_id = {old: k for k, old in enumerate(order)}
    out_nodes = [replace(nodes[old], id=k, args=tuple(new_id[a] for a in nodes[old].args))
                 for k, old in enumerate(order)]
    outputs = [[None if nid is None else new_id[nid] for nid in port] for port in prog.outputs]
    return replace(prog, nodes=out_nodes, outputs=outputs)

