"""An independent numpy evaluation of an `Arm` (no code generation), for the tests.

Straight from the arm-file conventions: joint frame i = frame i-1 * Trans(origin_xyz)
* RPY(origin_rpy) * Rot(axis, q_i); link i's COM and inertia (about the COM) in
that frame; rotor_inertia added to I[i][i]. Everything is computed in the base
frame. I(q) comes from the link Jacobians (sum m Jv^T Jv + Jw^T I Jw), the
torques from a recursive Newton-Euler pass, so the two are independent too.
Friction is not included (compare it separately).
"""
from __future__ import annotations

import math

import numpy as np


def rpy(r, p, y):
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def axis_angle(a, q):
    a = np.asarray(a, dtype=float)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(q) * K + (1 - math.cos(q)) * (K @ K)


class NumpyArm:
    def __init__(self, arm):
        self.arm = arm
        self.n = arm.n
        self.g = np.asarray(arm.gravity, dtype=float)
        self.ee = np.asarray(arm.ee_point, dtype=float)
        self.R0 = [rpy(*j.origin_rpy) for j in arm.joints]
        self.p0 = [np.asarray(j.origin_xyz, dtype=float) for j in arm.joints]
        self.ax = [np.asarray(j.axis, dtype=float) for j in arm.joints]
        self.m = [j.link.mass for j in arm.joints]
        self.c = [np.asarray(j.link.com, dtype=float) for j in arm.joints]
        self.I = [np.asarray(j.link.inertia_matrix(), dtype=float) for j in arm.joints]
        self.Ia = np.array([j.rotor_inertia for j in arm.joints])

    def frames(self, q):
        """Per joint: rotation R_i, origin p_i, axis z_i, COM c_i, all in the base frame."""
        R, p = np.eye(3), np.zeros(3)
        out = []
        for i in range(self.n):
            p = p + R @ self.p0[i]
            R = R @ self.R0[i] @ axis_angle(self.ax[i], q[i])
            out.append((R, p, R @ self.ax[i], p + R @ self.c[i]))
        return out

    def fk(self, q):
        R, p, _, _ = self.frames(q)[-1]
        return p + R @ self.ee

    def jacobian(self, q, point=None, upto=None):
        fr = self.frames(q)
        upto = self.n if upto is None else upto
        if point is None:
            R, p, _, _ = fr[-1]
            point = p + R @ self.ee
        J = np.zeros((6, self.n))
        for i in range(upto):
            _, p, z, _ = fr[i]
            J[:3, i] = np.cross(z, point - p)
            J[3:, i] = z
        return J

    def inertia(self, q):
        fr = self.frames(q)
        M = np.diag(self.Ia).astype(float)
        for k in range(self.n):
            Rk, _, _, ck = fr[k]
            J = self.jacobian(q, point=ck, upto=k + 1)
            Iw = Rk @ self.I[k] @ Rk.T
            M += self.m[k] * J[:3].T @ J[:3] + J[3:].T @ Iw @ J[3:]
        return M

    def rnea(self, q, qd, qdd, gravity=True, tip=False):
        """I qdd + c + g (no friction); with tip=True also the tip's classical acceleration."""
        fr = self.frames(q)
        w, wd = np.zeros(3), np.zeros(3)
        a = -self.g if gravity else np.zeros(3)        # base acceleration: the gravity trick
        p_prev = np.zeros(3)
        F, N, acc = [], [], []
        for i in range(self.n):
            R, p, z, c = fr[i]
            d = p - p_prev
            a = a + np.cross(wd, d) + np.cross(w, np.cross(w, d))
            w_new = w + z * qd[i]
            wd = wd + z * qdd[i] + np.cross(w_new, z * qd[i])
            w = w_new
            r = c - p
            ac = a + np.cross(wd, r) + np.cross(w, np.cross(w, r))
            Iw = R @ self.I[i] @ R.T
            F.append(self.m[i] * ac)
            N.append(Iw @ wd + np.cross(w, Iw @ w))
            acc.append((p, w, wd, a))
            p_prev = p
        tau = np.zeros(self.n)
        f, nmom = np.zeros(3), np.zeros(3)
        for i in reversed(range(self.n)):
            R, p, z, c = fr[i]
            p_next = fr[i + 1][1] if i + 1 < self.n else p
            nmom = N[i] + nmom + np.cross(c - p, F[i]) + np.cross(p_next - p, f)
            f = F[i] + f
            tau[i] = z @ nmom + self.Ia[i] * qdd[i]
        if not tip:
            return tau
        R, p, _, _ = fr[-1]
        _, w, wd, a = acc[-1]
        r = R @ self.ee
        return tau, a + np.cross(wd, r) + np.cross(w, np.cross(w, r))

    def gravity(self, q):
        return self.rnea(q, np.zeros(self.n), np.zeros(self.n))

    def jdot_qd(self, q, qd):
        """The tip point's classical acceleration at qdd = 0 without gravity (Jdot qd)."""
        return self.rnea(q, qd, np.zeros(self.n), gravity=False, tip=True)[1]

    def energy(self, q, qd):
        """[T, V]: kinetic energy and potential energy -sum m g.c (zero at the base origin)."""
        T = 0.5 * qd @ self.inertia(q) @ qd
        V = -sum(m * (self.g @ fr[3]) for m, fr in zip(self.m, self.frames(q)))
        return np.array([T, V])
