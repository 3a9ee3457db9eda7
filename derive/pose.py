"""The pose task space's generated functions (position + orientation of the tool frame).

Built on the recursive formulation's forward pass (recursive.Recursive.tool_frame); the
closed form declines the pose space (the generator takes these functions from the
recursive formulation). Conventions (derive/taskspace.py, "pose"):

  X   = [p (3, m), R (9, row-major R_0,tool)]          fk_pose, reference X0
  Xd  = [v (m/s), w (rad/s)], Xdd = [a (m/s^2), dw (rad/s^2)]   base axes
  J   = 6 x n row-major, linear rows on top, LOCAL_WORLD_ALIGNED (Xd = J qd)
  e   = [p - p0, log(R R0^T)]  (rotation vector in base axes: R0 log(R0^T R))
  M, B, K : 6 x 6 row-major, [[N/m .. N*m/rad]] blocks (translation first)
  Fe  = [f (N), m (N*m)]: a base-frame force on the tool point and a moment

Eq. 8 in 6-D (factored as in 3-D):
  Ta = I qdd + Dv qd + C - J^T [M (Xdd - Xdd0) + B (Xd - Xd0) + K e],
with the task wrench entering the recursive backward pass at the tool (no J^T product).
"""
from __future__ import annotations

import casadi as ca

from .impedance_terms import impedance_force, target_inputs
from .sxmath import mat, mtv, solve_spd
from .taskspace import log3_sx


def orientation_error(R, R0):
    """log(R R0^T) for 3x3 rows R (SX) and R0 (SX): the rotation from the reference to the
    tool frame as a rotation vector in base axes, rad."""
    E = [[sum((R[r][k] * R0[c][k] for k in range(3)), ca.SX(0)) for c in range(3)]
         for r in range(3)]
    return log3_sx(E)


def pose_functions(es, add, extra, Imat, C, fric, tau_id):
    """Add fk_pose, error_pose, jacobian_pose, jdot_qd_pose, impedance_torque_pose,
    force_estimate_pose and forward_dynamics_pose to the expression set `es`
    (expressions.ExpressionSet) through its add/extra callbacks."""
    F, n = es.f, es.n
    if not hasattr(F, "tool_frame"):
        raise ValueError("the pose space needs the recursive formulation")
    L, R, _, _, _, _ = F.tool_frame(False)
    add("fk_pose", "Tool frame X = [p (m, base frame), R_0,tool row-major 3x3].", ["q"],
        [("X", L + [x for row in R for x in row], "tool position and rotation matrix")])
    X0 = extra("X0", 12, "reference pose [p0 (m), R0 row-major 3x3]")
    R0 = mat(X0[3:], 3, 3)
    e = [L[i] - X0[i] for i in range(3)] + orientation_error(R, R0)
    add("error_pose", "Pose error e = [p - p0, log(R R0^T)] (m, rad; rotation vector in "
        "base axes).", ["q", "X0"], [("e", e, "pose error")])
    Jl = F.jacobian()
    Ja = F.jacobian_angular()
    J = Jl + Ja
    add("jacobian_pose", "Jacobian of the tool frame, 6 x n row-major, LOCAL_WORLD_ALIGNED: "
        "[v; w] = J qd (linear rows on top).", ["q"],
        [("J", [x for row in J for x in row], "J")])
    _, _, _, _, a0, dw0 = F.tool_frame(False)
    add("jdot_qd_pose", "Jdot*qd of the tool frame: [a; dw] at qdd = 0, the classical "
        "acceleration (m/s^2, rad/s^2, base axes).", ["q", "qd"], [("a", a0 + dw0, "Jdot qd")])
    # eq. 8 in 6-D
    X0, Xd0, Xdd0, Mm, Bm, Km = target_inputs(
        extra, 6, 12, "reference pose [p0 (m), R0 row-major 3x3]",
        "reference velocity [v0 (m/s), w0 (rad/s)]",
        "reference acceleration [a0 (m/s^2), dw0 (rad/s^2)]")
    L, R, v, w, a, dw = F.tool_frame(True, gravity_pass=True)
    e = [L[i] - X0[i] for i in range(3)] + orientation_error(R, mat(X0[3:], 3, 3))
    f = impedance_force(Mm, Bm, Km, e, v + w, a + dw, Xd0, Xdd0)
    Rn = F.last_rotation()
    wrench = (mtv(Rn, f[:3]), mtv(Rn, f[3:]))         # in last-link coordinates
    tau_imp = [x + y for x, y in zip(F.rnea(F.qd, F.qdd, True, tool_wrench=wrench), fric)]
    add("impedance_torque_pose", "Eq. 8 actuator torque Ta, N*m, for the 6-D target impedance "
        "of the tool frame (pose space; orientation error log(R R0^T) in base axes).",
        ["q", "qd", "qdd", "X0", "Xd0", "Xdd0", "M", "B", "K"],
        [("tau", tau_imp, "actuator torques")], latency_first=True)
    # sensorless wrench: J^T Fe = tau_ext, damped least squares as in 3-D
    Fe_in, tau_t = es.add_force_estimate(
        add, extra, "force_estimate_pose",
        "External wrench from eq. 1, J^T Fe = I qdd + Dv qd + C - Ta, pose space: Fe = [f (N), "
        "m (N*m)], base axes, the force on the tool point; damped least squares "
        "(J J^T + lambda^2 I) Fe = J tau_ext, lambda^2 = lmax^2 (1 - w/w0)^2 when the "
        "manipulability w = sqrt(det J J^T) (6 x 6) is below w0, else 0.",
        J, tau_id, "external wrench [f, m]",
        "external wrench [f (N), m (N*m)] on the tool frame, base axes")
    JtF = [sum((J[r][c] * Fe_in[r] for r in range(6)), ca.SX(0)) for c in range(n)]
    rhs = [tau_t[i] + JtF[i] - es.viscous[i] - C[i] for i in range(n)]
    add("forward_dynamics_pose", "qdd = I^-1 (Ta + J^T Fe - Dv qd - C), pose Fe (6), rad/s^2.",
        ["q", "qd", "tau", "Fe"], [("qdd", solve_spd(Imat, rhs), "accelerations")])
