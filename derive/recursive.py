"""Recursive (Newton-Euler) formulation of the chain's model, built directly as CasADi SX.

The closed form (dynamics.py) expands every quantity into trigonometric polynomials; its
size grows combinatorially with the number of non-parallel axes. This formulation grows
linearly with the number of joints, as customised symbolic Newton-Euler generators do
(Khalil's SYMORO, ROBOTRAN):

* Constant transforms are folded. Each joint's axis is rotated onto the local z axis by a
  constant rotation A_i (A_i e_z = axis); the link's COM and inertia, the next joint's
  origin and the tool point are re-expressed in that "folded" frame once, at generation
  time. The joint rotation is then Rz(q_i): 4 products per vector, and the constant
  parent->joint rotation Rc_i = A_{i-1}^T Rpy_i A_i is a plain float matrix in which
  entries within 1e-14 of 0 or +-1 (the rounding of cos(pi/2) = 6e-17 and its products)
  are snapped, so that signed permutations cost nothing. Nothing larger is snapped: a
  URDF that writes pi/2 as 1.57079632679 (cos = 5e-12) keeps that geometry exactly.
* Constants are Python floats and every product or sum goes through `_mul`/`_add`, which
  fold constants and never multiply by 0 or +-1.
* sin/cos of each joint angle appear once (CasADi's CSE merges them; the C printer then
  calls its sincos kernel once per joint).

Frames and conventions: link i's folded frame has its origin at joint i's origin and z
along joint i's axis. E_i = Rc_i Rz(q_i) takes folded-frame-i coordinates to folded-frame-
(i-1) coordinates (frame -1 is the base). p_i (m) is joint i's origin in frame i-1. Per
link: mass m (kg), first moment h = m c (kg m, about the frame origin), rotational inertia
Io about the frame origin (kg m^2, 3x3 nested lists), all in the folded frame.
Forward pass quantities are in each link's own frame; the tool's position, velocity and
classical acceleration are returned in the base frame.

Functions provided (see `Recursive`): inertia (composite rigid body), RNEA with an optional
external force at the tool (eq. 8's J^T f term enters in the backward pass), energy, and
the tool's kinematics, Jacobian (from axes and origins) and Jdot (forward-mode AD).
"""
from __future__ import annotations

import math

import casadi as ca

from .inertia import LinkVector
from .kinematics import rpy_matrix
from .sxfold import (SNAP, axis_frame, cross, fadd, fdot, fmm, fmtv, fmul, fsub, is_num,
                     is_signed_permutation, mm, mtv, mv, rz, snap, transpose, vadd, vscale,
                     vsub)



ABA_MIN_JOINTS = 8


def dh_folding_applies(arm) -> bool:
    """Whether the DH-like folding changes anything: some constant rotation between joint
    frames (after the axis folding) is not a signed permutation."""
    A = [axis_frame(j.axis) for j in arm.joints]
    return any(not is_signed_permutation(R)
               for R in Recursive._constant_rotations(arm, A)[1:])


def _dh_offsets(Rc) -> tuple[list, list]:
    """(beta, gamma) per joint: with A_i <- A_i Rz(beta_i) and the joint angle q_i + gamma_i,
    Rz(-beta_{i-1}) Rc_i Rz(beta_i - gamma_i) = Rx(alpha_i) for every joint i >= 1 whose
    Rc_i = Rz(theta1) Rx(alpha) Rz(theta2) (ZXZ angles) is not a signed permutation;
    signed permutations and the base joint's rotation are kept (they cost nothing, or
    touch only base-frame outputs)."""
    n = len(Rc)
    beta, theta2 = [0.0] * n, [0.0] * n
    for i in range(1, n):
        R = Rc[i]
        if is_signed_permutation(R):
            continue
        sa = math.hypot(R[0][2], R[1][2])
        if sa < 1e-12:             # parallel axes: Rz(theta1) or Rz(theta1) Rx(pi)
            beta[i - 1] = math.atan2(R[1][0], R[0][0])
        else:
            beta[i - 1] = math.atan2(R[0][2], -R[1][2])
            theta2[i] = math.atan2(R[2][0], R[2][1])
    gamma = [beta[i] + theta2[i] for i in range(n)]
    return beta, [0.0 if abs(math.remainder(g, 2 * math.pi)) < SNAP else g for g in gamma]


class Link:
    """Inertial parameters of one link in its folded frame (floats or SX)."""

    def __init__(self, m, h, Io):
        self.m, self.h, self.Io = m, h, Io


class Recursive:
    """The recursive model of one arm, as SX in the given joint symbols.

    `q`, `qd`, `qdd` are lists of SX scalars; `params` is None (values from the arm file,
    folded as floats) or a list of SX scalars, 13 per link in dynamics.PARAMS_PER_LINK order.
    Same interface as closedform.ClosedForm (see expressions.Formulation).
    """

    name = "recursive"
    vector_chain = True     # tool quantities rotated joint by joint, not by R_0n

    def __init__(self, arm, q, qd, qdd, params=None, dh: bool = True):
        self.arm = arm
        n = self.n = arm.n
        self.q, self.qd, self.qdd = list(q), list(qd), list(qdd)
        A = [axis_frame(j.axis) for j in arm.joints]
        # DH-like folding (dh=True): turn each link frame about its own z (A_i <- A_i
        # Rz(beta_i)) and offset the joint angle (q_i + gamma_i) so that every constant
        # rotation that is not a signed permutation becomes Rx(alpha): 4 products per vector
        # instead of 9. The turned frames can spread a link's sparse inertia over more
        # entries, so the generator keeps whichever folding costs fewer operations.
        beta, gamma = (_dh_offsets(self._constant_rotations(arm, A)) if dh
                       else ([0.0] * n, [0.0] * n))
        A = [fmm(A[i], rz(beta[i])) for i in range(n)]
        self.A = A                    # arm-file joint frame -> folded frame (regressor.py)
        Rc = self._constant_rotations(arm, A)
        self.Rc = [[[snap(x) for x in row] for row in fmm(Rc[i], rz(-gamma[i]))]
                   for i in range(n)]
        self.p = []
        prevT = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]     # A_{i-1}^T
        for i, j in enumerate(arm.joints):
            self.p.append([snap(sum(prevT[r][k] * j.origin_xyz[k] for k in range(3)))
                           for r in range(3)])
            prevT = transpose(A[i])
        self.gamma = gamma
        self.s, self.c = [], []
        for x, g in zip(q, gamma):
            s, c = ca.sin(x), ca.cos(x)
            if g:          # sin, cos of q + gamma from those of q (the C kernel's sincos)
                cg, sg = snap(math.cos(g)), snap(math.sin(g))
                s, c = fadd(fmul(cg, s), fmul(sg, c)), fsub(fmul(cg, c), fmul(sg, s))
            self.s.append(s)
            self.c.append(c)
        self.ee = [snap(x) for x in fmtv(A[-1], arm.ee_point)]
        # the tool frame's axes in the last folded frame: A_{n-1}^T Rpy(ee_rpy) (the pose space)
        self.ee_R = [[snap(x) for x in row]
                     for row in fmm(transpose(A[-1]), rpy_matrix(getattr(arm, "ee_rpy",
                                                                           (0.0, 0.0, 0.0))))]
        self.gravity = [float(x) for x in arm.gravity]
        self.links, self.Dv, self.Cr, self.Ia = [], [], [], []
        for i, j in enumerate(arm.joints):
            (m, cx, cy, cz, ixx, iyy, izz, ixy, ixz, iyz, dv, cr, ia) = \
                j.parameters() if params is None else params[LinkVector.block(i)]
            self.Dv.append(dv)
            self.Cr.append(cr)
            self.Ia.append(ia)
            At = transpose(A[i])
            c = mv(At, [cx, cy, cz])                            # COM in the folded frame
            Ic = mm(mm(At, [[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]), A[i])
            Ic = [[snap(x) if is_num(x) else x for x in row] for row in Ic]
            c = [snap(x) if is_num(x) else x for x in c]
            h = vscale(m, c)
            # Io = Ic + m (|c|^2 E - c c^T)
            Io = [[fadd(Ic[r][k], fmul(m, fsub(fdot(c, c) if r == k else 0.0,
                                                 fmul(c[r], c[k]))))
                   for k in range(3)] for r in range(3)]
            self.links.append(Link(m, h, Io))

    @staticmethod
    def _constant_rotations(arm, A):
        """Rc_i = A_{i-1}^T Rpy_i A_i (A_{-1} = identity), floats, unsnapped."""
        out, prevT = [], [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
        for i, j in enumerate(arm.joints):
            out.append(fmm(fmm(prevT, rpy_matrix(j.origin_rpy)), A[i]))
            prevT = transpose(A[i])
        return out

    # ------------------------------------------------------------ rotations
    def rot_up(self, i, x):
        """E_i x: a vector of frame i in frame i-1 coordinates."""
        s, c = self.s[i], self.c[i]
        y = [fsub(fmul(c, x[0]), fmul(s, x[1])), fadd(fmul(s, x[0]), fmul(c, x[1])), x[2]]
        return mv(self.Rc[i], y)

    def rot_down(self, i, x):
        """E_i^T x: a vector of frame i-1 in frame i coordinates."""
        s, c = self.s[i], self.c[i]
        y = mtv(self.Rc[i], x)
        return [fadd(fmul(c, y[0]), fmul(s, y[1])), fsub(fmul(c, y[1]), fmul(s, y[0])), y[2]]

    def base_rotations(self):
        """R_0i (3x3, folded frame i -> base) for every link."""
        if not hasattr(self, "_R0"):
            R, out = None, []
            for i in range(self.n):
                s, c = self.s[i], self.c[i]
                Rc = self.Rc[i] if R is None else mm(R, self.Rc[i])
                # Rc Rz(q): columns c*Rc[:,0] + s*Rc[:,1], -s*Rc[:,0] + c*Rc[:,1], Rc[:,2]
                R = [[fadd(fmul(c, row[0]), fmul(s, row[1])),
                      fsub(fmul(c, row[1]), fmul(s, row[0])), row[2]] for row in Rc]
                out.append(R)
            self._R0 = out
        return self._R0

    def origins(self):
        """Joint origins o_i in the base frame, and the tool point."""
        R0 = self.base_rotations()
        o = [list(self.p[0])]
        for i in range(1, self.n):
            o.append(vadd(o[-1], mv(R0[i - 1], self.p[i])))
        tool = vadd(o[-1], mv(R0[-1], self.ee))
        return o, tool

    # ------------------------------------------------------------ forward pass
    def forward(self, qd, qdd, gravity: bool):
        """Per link (w, dw, v, a): angular velocity/acceleration and the linear velocity and
        classical acceleration of the frame origin, in the link frame. With `gravity`,
        a includes the fictitious base acceleration -g. qd or qdd may be None (zero)."""
        n = self.n
        z = [0.0, 0.0, 0.0]
        w, dw, v = z, z, z
        a = [-g for g in self.gravity] if gravity else z
        out = []
        for i in range(n):
            pi = self.p[i]
            v_in = vadd(v, cross(w, pi))
            a_in = vadd(a, vadd(cross(dw, pi), cross(w, cross(w, pi))))
            wr = self.rot_down(i, w)
            qdi = 0.0 if qd is None else qd[i]
            qddi = 0.0 if qdd is None else qdd[i]
            w = [wr[0], wr[1], fadd(wr[2], qdi)]
            dwr = self.rot_down(i, dw)
            # dw_i = E^T dw + (E^T w) x (qd e_z) + qdd e_z
            dw = [fadd(dwr[0], fmul(wr[1], qdi)), fsub(dwr[1], fmul(wr[0], qdi)),
                  fadd(dwr[2], qddi)]
            v = self.rot_down(i, v_in)
            a = self.rot_down(i, a_in)
            out.append((w, dw, v, a))
        return out

    def tool_motion(self, use_qdd: bool, gravity_pass: bool = False):
        """Tool point position, velocity and classical acceleration (J qdd + Jdot qd, or
        Jdot qd without use_qdd), base frame. With `gravity_pass` the acceleration is
        taken from the forward pass that includes -g (the one RNEA uses) and g is added
        back in the base frame, so eq. 8 runs one forward pass, not two."""
        fw = self.forward(self.qd, self.qdd if use_qdd else None, gravity=gravity_pass)
        w, dw, v, a = fw[-1]
        e = self.ee
        vl = vadd(v, cross(w, e))
        al = vadd(a, vadd(cross(dw, e), cross(w, cross(w, e))))
        if self.vector_chain:
            L, vt, at = self.to_base(self.ee, True), self.to_base(vl), self.to_base(al)
        else:
            R = self.base_rotations()[-1]
            _, L = self.origins()
            vt, at = mv(R, vl), mv(R, al)
        if gravity_pass:
            at = vadd(at, self.gravity)
        return L, vt, at

    def last_rotation(self):
        """R_{0,n-1}: the last folded frame's axes in the base frame (3x3 rows), each column
        rotated up joint by joint (the first steps act on constants and cost little)."""
        if not hasattr(self, "_Rn"):
            cols = [self.to_base([1.0 if k == c else 0.0 for k in range(3)]) for c in range(3)]
            self._Rn = [[cols[c][r] for c in range(3)] for r in range(3)]
        return self._Rn

    def tool_frame(self, use_qdd: bool, gravity_pass: bool = False):
        """The tool frame (pose space), base frame: (L, R, v, w, a, dw) = tool point (m),
        its rotation R_0,tool (3x3 rows), the point's velocity and classical acceleration and
        the frame's angular velocity and acceleration (Pinocchio's LOCAL_WORLD_ALIGNED
        classical acceleration). Without use_qdd, (a, dw) = Jdot qd. `gravity_pass`: as in
        tool_motion (the forward pass RNEA uses, g added back)."""
        fw = self.forward(self.qd, self.qdd if use_qdd else None, gravity=gravity_pass)
        w, dw, v, a = fw[-1]
        e = self.ee
        vl = vadd(v, cross(w, e))
        al = vadd(a, vadd(cross(dw, e), cross(w, cross(w, e))))
        Rn = self.last_rotation()
        R = mm(Rn, self.ee_R)
        L = self.to_base(self.ee, True)
        at = mv(Rn, al)
        if gravity_pass:
            at = vadd(at, self.gravity)
        return L, R, mv(Rn, vl), mv(Rn, w), at, mv(Rn, dw)

    def jacobian_angular(self):
        """Angular Jacobian (the joint axes z_k), base frame, 3 x n nested lists."""
        R0 = self.base_rotations()
        return [[R0[k][r][2] for k in range(self.n)] for r in range(3)]

    def to_base(self, x, point: bool = False):
        """A vector (or, with `point`, a point) of the last link frame in base coordinates,
        rotated up joint by joint: x <- p_i + E_i x (points) or E_i x (vectors)."""
        for i in reversed(range(self.n)):
            x = self.rot_up(i, x)
            if point:
                x = vadd(x, self.p[i])
        return x

    def to_tool(self, F):
        """A base-frame vector in last-link coordinates (E_{n-1}^T ... E_0^T F)."""
        if not self.vector_chain:
            return mtv(self.base_rotations()[-1], F)
        for i in range(self.n):
            F = self.rot_down(i, F)
        return F

    # ------------------------------------------------------------ backward pass
    def bias(self, use_qd: bool, use_qdd: bool, gravity: bool, tool_force=None):
        """I qdd + c + g - J^T F (terms switched by the flags), N*m."""
        return self.rnea(self.qd if use_qd else None, self.qdd if use_qdd else None,
                         gravity, tool_force)

    def rnea(self, qd, qdd, gravity=True, tool_force=None, tool_wrench=None):
        """I qdd + c + g (gravity=True) - J^T F for a base-frame force F on the tool point,
        N*m. Rotor inertia enters as Ia qdd. qd, qdd: lists or None (zero).
        tool_wrench: (F, N), a force on the tool point and a moment, both in last-link
        (folded) coordinates: - J_6^T [F; N] (the pose space)."""
        fw = self.forward(qd, qdd, gravity)
        n = self.n
        f = n_ = None
        tau = [None] * n
        for i in reversed(range(n)):
            lk = self.links[i]
            w, dw, v, a = fw[i]
            # force on the link: m a_c = m a + dw x h + w x (w x h)
            F = vadd(vscale(lk.m, a), vadd(cross(dw, lk.h), cross(w, cross(w, lk.h))))
            # moment about the origin: Io dw + w x Io w + h x a
            N = vadd(vadd(mv(lk.Io, dw), cross(w, mv(lk.Io, w))), cross(lk.h, a))
            if i == n - 1 and tool_force is not None:
                Fl = self.to_tool(tool_force)
                F = vsub(F, Fl)
                N = vsub(N, cross(self.ee, Fl))
            if i == n - 1 and tool_wrench is not None:
                Fl, Nl = tool_wrench
                F = vsub(F, Fl)
                N = vsub(N, vadd(cross(self.ee, Fl), Nl))
            if f is not None:
                fu = self.rot_up(i + 1, f)
                F = vadd(F, fu)
                N = vadd(N, vadd(self.rot_up(i + 1, n_), cross(self.p[i + 1], fu)))
            f, n_ = F, N
            qddi = 0.0 if qdd is None else qdd[i]
            tau[i] = fadd(N[2], fmul(self.Ia[i], qddi))
        return tau

    # ------------------------------------------------------------ articulated body
    def forward_dynamics(self, tau, tool_force=None):
        """qdd = I^-1 (tau - c - g + J^T F) by the articulated-body algorithm (derive/aba.py),
        rad/s^2. tau: joint torques after friction (N*m); F: base-frame force on the tool
        point."""
        from .aba import articulated_body
        return articulated_body(self, tau, tool_force)

    # ------------------------------------------------------------ composite rigid body
    def inertia(self):
        """I(q), n x n nested lists (rotor inertia on the diagonal), kg*m^2."""
        n = self.n
        comp = [None] * n
        for i in reversed(range(n)):
            lk = self.links[i]
            m, h, Io = lk.m, list(lk.h), [list(r) for r in lk.Io]
            if i + 1 < n:
                cm, ch, cI = comp[i + 1]
                hr = self.rot_up(i + 1, ch)
                Ir = self.rot_sym_up(i + 1, cI)
                pp = self.p[i + 1]
                m = fadd(m, cm)
                h = vadd(h, vadd(hr, vscale(cm, pp)))
                # Io += Ir + cm (|p|^2 E - p p^T) + 2 (p . hr) E - p hr^T - hr p^T
                p2 = fdot(pp, pp)
                ph = fdot(pp, hr)
                for r in range(3):
                    for k in range(r, 3):
                        t = fsub(fmul(cm, fsub(p2 if r == k else 0.0, fmul(pp[r], pp[k]))),
                                 fadd(fmul(pp[r], hr[k]), fmul(hr[r], pp[k])))
                        if r == k:
                            t = fadd(t, fmul(2.0, ph))
                        Io[r][k] = fadd(Io[r][k], fadd(Ir[r][k], t))
                        Io[k][r] = Io[r][k]
            comp[i] = (m, h, Io)
        H = [[0.0] * n for _ in range(n)]
        for j in range(n):
            m, h, Io = comp[j]
            f = [fmul(-1.0, h[1]), h[0], 0.0]           # e_z x h
            nn = [Io[0][2], Io[1][2], Io[2][2]]
            H[j][j] = fadd(nn[2], self.Ia[j])
            for i in range(j - 1, -1, -1):
                fu = self.rot_up(i + 1, f)
                nn = vadd(self.rot_up(i + 1, nn), cross(self.p[i + 1], fu))
                f = fu
                H[i][j] = H[j][i] = nn[2]
        return H

    def rot_sym_up(self, i, S):
        """E_i S E_i^T for a symmetric S (nested lists): Rz(q) S Rz(q)^T by the double
        angle (xx, xy, yy turn by 2q: 6 products instead of 16), then the constant Rc."""
        s, c = self.s[i], self.c[i]
        s2 = fmul(2.0, fmul(s, c))
        c2 = fsub(fmul(c, c), fmul(s, s))
        a = fmul(0.5, fadd(S[0][0], S[1][1]))
        d = fmul(0.5, fsub(S[0][0], S[1][1]))
        b = S[0][1]
        xx = fadd(a, fsub(fmul(d, c2), fmul(b, s2)))
        yy = fsub(fadd(S[0][0], S[1][1]), xx)
        xy = fadd(fmul(d, s2), fmul(b, c2))
        xz = fsub(fmul(c, S[0][2]), fmul(s, S[1][2]))
        yz = fadd(fmul(s, S[0][2]), fmul(c, S[1][2]))
        T = [[xx, xy, xz], [xy, yy, yz], [xz, yz, S[2][2]]]
        Rc = self.Rc[i]
        RT = [mv(Rc, [T[0][k], T[1][k], T[2][k]]) for k in range(3)]     # columns of Rc T
        out = [[None] * 3 for _ in range(3)]
        for r in range(3):
            for k in range(r, 3):
                out[r][k] = out[k][r] = fdot(Rc[k], [RT[m][r] for m in range(3)])
        return out

    # ------------------------------------------------------------ energy
    def energy(self):
        """(T, V) in J; V = -sum m g . p_com (zero at base height for g along -z)."""
        qd = self.qd
        fw = self.forward(qd, None, gravity=False)
        T = 0.0
        for i, (w, _, v, _) in enumerate(fw):
            lk = self.links[i]
            t = fadd(fadd(fmul(lk.m, fdot(v, v)), fmul(2.0, fdot(v, cross(w, lk.h)))),
                     fdot(w, mv(lk.Io, w)))
            t = fadd(t, fmul(self.Ia[i], fmul(qd[i], qd[i])))
            T = fadd(T, t)
        T = fmul(0.5, T)
        R0 = self.base_rotations()
        o, _ = self.origins()
        V = 0.0
        for i, lk in enumerate(self.links):
            moment = vadd(vscale(lk.m, o[i]), mv(R0[i], lk.h))
            V = fsub(V, fdot(self.gravity, moment))
        return T, V

    # ------------------------------------------------------------ tool Jacobian
    def jacobian(self):
        """Positional Jacobian of the tool point, base frame, 3 x n nested lists."""
        R0 = self.base_rotations()
        o, L = self.origins()
        cols = [cross([R0[k][r][2] for r in range(3)], vsub(L, o[k])) for k in range(self.n)]
        return [[cols[k][r] for k in range(self.n)] for r in range(3)]

    def jdot(self):
        """d/dt J (3 x n nested lists) by forward-mode AD of J along qd."""
        J = self.jacobian()
        flat = ca.vertcat(*[ca.SX(x) if is_num(x) else x for row in J for x in row])
        d = ca.jtimes(flat, ca.vertcat(*self.q), ca.vertcat(*self.qd))
        return [[d[r * self.n + k] for k in range(self.n)] for r in range(3)]
