"""The pieces of eq. 8 that every task space writes alike (derive/expressions.py for the 3-D
spaces, derive/pose.py for the 6-D pose space): the target-impedance inputs in port order
and the task force of the target impedance, as CasADi SX.
"""
from __future__ import annotations

from .sxmath import mat, mv


def target_inputs(extra, d, x0_size, x0_doc, xd0_doc, xdd0_doc):
    """The inputs of eq. 8 in a d-axis task space, declared through `extra` in port order:
    X0 (x0_size values), Xd0, Xdd0 (d each) and the targets M, B, K (d x d matrices)."""
    X0 = extra("X0", x0_size, x0_doc)
    Xd0 = extra("Xd0", d, xd0_doc)
    Xdd0 = extra("Xdd0", d, xdd0_doc)
    return (X0, Xd0, Xdd0) + tuple(
        mat(extra(k, d * d, f"target {what}, row-major {d}x{d}"), d, d)
        for k, what in (("M", "inertia"), ("B", "damping"), ("K", "stiffness")))


def impedance_force(M, B, K, e, xd, xdd, Xd0, Xdd0):
    """Eq. 8's task force f = M (xdd - Xdd0) + B (xd - Xd0) + K e (d axes)."""
    d = len(e)
    return [a + b + c for a, b, c in zip(mv(M, [xdd[i] - Xdd0[i] for i in range(d)]),
                                         mv(B, [xd[i] - Xd0[i] for i in range(d)]),
                                         mv(K, e))]
