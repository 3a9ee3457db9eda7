"""Pinocchio as the independent oracle for every generated function.

`PinOracle(model, frame_id, arm)` evaluates, for one state, what each generated function
must return, composed from Pinocchio's own algorithms (crba with `model.armature`, rnea,
nonLinearEffects, computeGeneralizedGravity, aba, frame placement, frame Jacobian,
classical acceleration, Jacobian time variation, log3 for the pose space). Only friction
(Pinocchio has none) and the cylindrical task map are written here in numpy, from their
textbook formulas.

The model is either Pinocchio on the original URDF (imports) or on the URDF that the
generator exports from an arm file: a transliteration of the arm file's fields, which
does not touch the derivation.
"""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from derive.taskspace import cylinder_frame

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def model_from_arm_urdf(urdf_text: str, arm):
    """Pinocchio model of an exported arm URDF: armature = rotor inertia, arm gravity."""
    model = pin.buildModelFromXML(urdf_text)
    assert model.nq == model.nv == arm.n
    model.armature = np.array([j.rotor_inertia for j in arm.joints])
    model.gravity.linear = np.array(arm.gravity)
    return model, model.getFrameId("end_effector")


class PinOracle:
    def __init__(self, model, fid: int, arm):
        self.model, self.data, self.fid, self.arm = model, model.createData(), fid, arm
        self.n = arm.n
        self.Dv = np.array([j.viscous_friction for j in arm.joints])
        self.Cr = np.array([j.coulomb_friction for j in arm.joints])
        self.cyl = [np.array(v, dtype=float) for v in cylinder_frame(arm)]

    # ---------------------------------------------------------------- pieces
    def friction(self, qd):
        qd = np.asarray(qd)
        if self.arm.coulomb_model == "tanh":
            coul = self.Cr * np.tanh(qd / self.arm.tanh_velocity)
        else:
            coul = self.Cr * np.sign(qd)
        return self.Dv * qd + coul, coul

    def inertia(self, q):
        M = np.asarray(pin.crba(self.model, self.data, q)).reshape(self.n, self.n).copy()
        return np.triu(M) + np.triu(M, 1).T

    def tool(self, q, qd, qdd):
        """Base-frame tool point, velocity, classical acceleration, J, Jdot."""
        m, d, f = self.model, self.data, self.fid
        pin.forwardKinematics(m, d, q, qd, qdd)
        pin.updateFramePlacements(m, d)
        L = d.oMf[f].translation.copy()
        v = pin.getFrameVelocity(m, d, f, LWA).linear.copy()
        a = pin.getFrameClassicalAcceleration(m, d, f, LWA).linear.copy()
        J = np.asarray(pin.computeFrameJacobian(m, d, q, f, LWA)).reshape(6, self.n)[:3].copy()
        pin.computeJointJacobiansTimeVariation(m, d, q, qd)
        pin.updateFramePlacements(m, d)
        Jd = np.asarray(pin.getFrameJacobianTimeVariation(m, d, f, LWA)).reshape(
            6, self.n)[:3].copy()                                     # d/dt J_LWA
        return L, v, a, J, Jd

    def cyl_map(self, P, V):
        """X, D = dX/dP and (d/dt D) for the cylindrical coordinates about joint 1."""
        e1, e2, ax, o = self.cyl
        dP = P - o
        u, v, w = e1 @ dP, e2 @ dP, ax @ dP
        du, dv = e1 @ V, e2 @ V
        r = math.hypot(u, v)
        rd = (u * du + v * dv) / r
        X = np.array([r, math.atan2(v, u), w])
        row0 = (u * e1 + v * e2) / r
        row1 = (u * e2 - v * e1) / r ** 2
        D = np.vstack([row0, row1, ax])
        d0 = (du * e1 + dv * e2) / r - (u * e1 + v * e2) * rd / r ** 2
        d1 = (du * e2 - dv * e1) / r ** 2 - 2.0 * (u * e2 - v * e1) * rd / r ** 3
        Dd = np.vstack([d0, d1, np.zeros(3)])
        return X, D, Dd

    def task(self, space, q, qd, qdd):
        L, v, a, J, Jd = self.tool(q, qd, qdd)
        if space == "cartesian":
            return L, J @ qd, a, J, Jd
        X, D, Dd = self.cyl_map(L, v)
        return X, D @ v, D @ a + Dd @ v, D @ J, D @ Jd + Dd @ J

    # ---------------------------------------------------------------- by function name
    def call(self, name, args: dict):
        """What generated function `name` returns for one state (dict of input arrays),
        as a list of output arrays."""
        m, d = self.model, self.data
        q = args.get("q")
        qd = args.get("qd", np.zeros(self.n))
        fr, coul = self.friction(qd)
        if name == "inertia":
            return [self.inertia(q).ravel()]
        if name == "regressor":          # Pinocchio's 10 inertial columns, then Dv, Cr, Ia
            qdd = args["qdd"]
            Yp = np.asarray(pin.computeJointTorqueRegressor(m, d, q, qd, qdd)).reshape(
                self.n, 10 * self.n)
            Y = np.zeros((self.n, 13 * self.n))
            for i in range(self.n):
                Y[:, 13 * i:13 * i + 10] = Yp[:, 10 * i:10 * i + 10]
                Y[i, 13 * i + 10] = qd[i]
                Y[i, 13 * i + 11] = coul[i] / self.Cr[i] if self.Cr[i] else (
                    np.tanh(qd[i] / self.arm.tanh_velocity)
                    if self.arm.coulomb_model == "tanh" else np.sign(qd[i]))
                Y[i, 13 * i + 12] = qdd[i]
            return [Y.ravel()]
        if name == "gravity":
            return [pin.computeGeneralizedGravity(m, d, q).copy()]
        if name == "coriolis":
            return [pin.nonLinearEffects(m, d, q, qd) - pin.computeGeneralizedGravity(m, d, q)]
        if name == "friction":
            return [fr]
        if name == "nonlinear":
            return [pin.nonLinearEffects(m, d, q, qd) + coul]
        if name == "inverse_dynamics":
            return [pin.rnea(m, d, q, qd, args["qdd"]) + fr]
        if name == "forward_dynamics":
            return [pin.aba(m, d, q, qd, args["tau"] - fr)]
        if name == "energy":
            M = self.inertia(q)
            pin.computePotentialEnergy(m, d, q)
            return [np.array([0.5 * qd @ M @ qd, d.potential_energy])]
        if name.endswith("_pose"):
            return self.call_pose(name[:-5], args)
        space = "cylindrical" if name.endswith("_cylindrical") else "cartesian"
        base = name[: -len(space) - 1]
        zero = np.zeros(self.n)
        qdd = args.get("qdd", zero)
        X, Xd, Xdd, J, Jd = self.task(space, q, qd, qdd)
        if base == "fk":
            return [X]
        if base == "jacobian":
            return [J.ravel()]
        if base == "jdot":
            return [Jd.ravel()]
        if base == "jdot_qd":
            return [self.task(space, q, qd, zero)[2]]
        if base == "impedance_torque":
            M, B, K = (args[k].reshape(3, 3) for k in ("M", "B", "K"))
            e = X - args["X0"]
            if space == "cylindrical":
                e[1] = math.remainder(e[1], 2 * math.pi)
            f = M @ (Xdd - args["Xdd0"]) + B @ (Xd - args["Xd0"]) + K @ e
            return [pin.rnea(m, d, q, qd, qdd) + fr - J.T @ f]
        if base == "force_estimate":
            Gd, rhs, J, w = self._force_system(space, args, J, fr)
            sol = np.linalg.solve(Gd, rhs)
            Fe = sol if self.n >= 3 else J @ sol
            return [Fe, np.array([1.0 if w < self.arm.manipulability_threshold else 0.0, w])]
        if base == "forward_dynamics":
            return [pin.aba(m, d, q, qd, args["tau"] + J.T @ args["Fe"] - fr)]
        raise KeyError(name)

    # ---------------------------------------------------------------- the pose space
    def frame(self, q, qd, qdd):
        """Tool frame: (p, R, [v; w], [a; dw] classical, J 6 x n), LOCAL_WORLD_ALIGNED."""
        m, d, f = self.model, self.data, self.fid
        pin.forwardKinematics(m, d, q, qd, qdd)
        pin.updateFramePlacements(m, d)
        M = d.oMf[f]
        vel = pin.getFrameVelocity(m, d, f, LWA)
        acc = pin.getFrameClassicalAcceleration(m, d, f, LWA)
        J = np.asarray(pin.computeFrameJacobian(m, d, q, f, LWA)).reshape(6, self.n).copy()
        return (M.translation.copy(), M.rotation.copy(), np.r_[vel.linear, vel.angular],
                np.r_[acc.linear, acc.angular], J)

    @staticmethod
    def pose_error(p, R, X0):
        """[p - p0, log3(R R0^T)] (the rotation vector in base axes)."""
        R0 = np.asarray(X0[3:]).reshape(3, 3)
        return np.r_[p - X0[:3], pin.log3(R @ R0.T)]

    def call_pose(self, base, args):
        m, d = self.model, self.data
        q = args["q"]
        zero = np.zeros(self.n)
        qd = args.get("qd", zero)
        fr, _ = self.friction(qd)
        p, R, xd, xdd, J = self.frame(q, qd, args.get("qdd", zero))
        if base == "fk":
            return [np.r_[p, R.ravel()]]
        if base == "error":
            return [self.pose_error(p, R, args["X0"])]
        if base == "jacobian":
            return [J.ravel()]
        if base == "jdot_qd":
            return [xdd]
        if base == "impedance_torque":
            M, B, K = (args[k].reshape(6, 6) for k in ("M", "B", "K"))
            e = self.pose_error(p, R, args["X0"])
            f = M @ (xdd - args["Xdd0"]) + B @ (xd - args["Xd0"]) + K @ e
            return [pin.rnea(m, d, q, qd, args["qdd"]) + fr - J.T @ f]
        if base == "force_estimate":
            Gd, rhs, J, w = self._force_system("pose", args, J, fr)
            return [np.linalg.solve(Gd, rhs),
                    np.array([1.0 if w < self.arm.manipulability_threshold else 0.0, w])]
        if base == "forward_dynamics":
            return [pin.aba(m, d, q, qd, args["tau"] + J.T @ args["Fe"] - fr)]
        raise KeyError(base)

    def _force_system(self, space, args, J, fr):
        """The damped normal equations of the force estimate: (Gd, rhs, J, w)."""
        m, d = self.model, self.data
        text = pin.rnea(m, d, args["q"], args["qd"], args["qdd"]) + fr - args["tau"]
        G = J @ J.T if self.n >= len(J) else J.T @ J
        w = math.sqrt(max(np.linalg.det(G), 0.0))
        w0, lmax = self.arm.manipulability_threshold, self.arm.damping_max
        lam2 = lmax ** 2 * max(0.0, 1.0 - w / w0) ** 2 if w0 > 0 else 0.0
        Gd = G + lam2 * np.eye(len(G))
        return Gd, (J @ text if self.n >= len(J) else text), J, w

    def _force_inputs(self, name, args):
        if name.endswith("_pose"):
            J = self.frame(args["q"], args["qd"], args["qdd"])[4]
            return self._force_system("pose", args, J, self.friction(args["qd"])[0])
        space = "cylindrical" if name.endswith("_cylindrical") else "cartesian"
        J = self.task(space, args["q"], args["qd"], args["qdd"])[3]
        return self._force_system(space, args, J, self.friction(args["qd"])[0])

    def force_conditioning(self, name, args) -> float:
        """Condition number of the damped normal matrix of a force estimate."""
        return float(np.linalg.cond(self._force_inputs(name, args)[0]))

    def force_residual(self, name, args, Fe) -> float:
        """Scaled residual of a force estimate `Fe` in the damped normal equations
        (n >= 3: Gd Fe = J tau_ext); for n < 3, Fe must lie in range(J) with
        Gd x = tau_ext for Fe = J x (checked through the least-squares x)."""
        Gd, rhs, J, _ = self._force_inputs(name, args)
        if self.n >= len(J):
            r = Gd @ Fe - rhs
        else:
            x = np.linalg.lstsq(J, Fe, rcond=None)[0]
            r = Gd @ x - rhs
        return float(np.max(np.abs(r)) / (1.0 + np.max(np.abs(rhs))))