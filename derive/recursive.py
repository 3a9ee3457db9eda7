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

SNAP = 1e-14


# ------------------------------------------------------------ scalar algebra with folding
def _is_num(x) -> bool:
    return isinstance(x, (int, float))


def _add(a, b):
    if _is_num(a) and _is_num(b):
        return float(a + b)
    if _is_num(a) and a == 0:
        return b
    if _is_num(b) and b == 0:
        return a
    return a + b


def _sub(a, b):
    if _is_num(a) and _is_num(b):
        return float(a - b)
    if _is_num(b) and b == 0:
        return a
    if _is_num(a) and a == 0:
        return -b
    return a - b


def _mul(a, b):
    if _is_num(a) and _is_num(b):
        return float(a * b)
    if _is_num(a):
        a, b = b, a
    if _is_num(b):
        if b == 0:
            return 0.0
        if b == 1:
            return a
        if b == -1:
            return -a
    return a * b


def _sum(xs):
    out = 0.0
    for x in xs:
        out = _add(out, x)
    return out


def _dot(u, v):
    return _sum(_mul(a, b) for a, b in zip(u, v))


def _vadd(u, v):
    return [_add(a, b) for a, b in zip(u, v)]


def _vsub(u, v):
    return [_sub(a, b) for a, b in zip(u, v)]


def _vscale(k, u):
    return [_mul(k, a) for a in u]


def _cross(a, b):
    return [_sub(_mul(a[1], b[2]), _mul(a[2], b[1])),
            _sub(_mul(a[2], b[0]), _mul(a[0], b[2])),
            _sub(_mul(a[0], b[1]), _mul(a[1], b[0]))]


def _mv(A, x):
    return [_dot(row, x) for row in A]


def _mtv(A, x):
    return [_dot([A[r][c] for r in range(3)], x) for c in range(3)]


def _mm(A, B):
    return [[_dot(A[r], [B[k][c] for k in range(3)]) for c in range(3)] for r in range(3)]


def _transpose(A):
    return [[A[c][r] for c in range(3)] for r in range(3)]


def _snap(x: float) -> float:
    for t in (0.0, 1.0, -1.0):
        if abs(x - t) < SNAP:
            return t
    return x


def _axis_frame(axis) -> list:
    """A constant rotation A with A e_z = axis (unit). Signed permutations for axes along
    a coordinate axis; otherwise the rotation about e_z x axis by the angle between them."""
    a = [float(v) for v in axis]
    for k in range(3):
        # a coordinate axis only when the two OTHER components are rounding: |a[k]| is
        # within eps^2/2 of 1 for a tilt eps, so testing it would snap a 4e-8 rad tilt
        if all(abs(a[m]) < SNAP for m in range(3) if m != k):
            s = 1.0 if a[k] > 0 else -1.0
            if k == 2:
                return [[1.0, 0.0, 0.0], [0.0, s, 0.0], [0.0, 0.0, s]]
            if k == 0:    # x' = -s z... columns: A e_x, A e_y, A e_z = s e_x
                return [[0.0, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, 0.0]]
            return [[1.0, 0.0, 0.0], [0.0, 0.0, s], [0.0, -s, 0.0]]
    # Rodrigues: rotate e_z onto a about k = e_z x a / |e_z x a|
    kx, ky = -a[1], a[0]
    sn = math.hypot(kx, ky)
    cs = a[2]
    kx, ky = kx / sn, ky / sn
    K = [[0.0, 0.0, ky], [0.0, 0.0, -kx], [-ky, kx, 0.0]]
    K2 = [[sum(K[r][m] * K[m][c] for m in range(3)) for c in range(3)] for r in range(3)]
    return [[(1.0 if r == c else 0.0) + sn * K[r][c] + (1.0 - cs) * K2[r][c] for c in range(3)]
            for r in range(3)]


def _fmm(A, B):
    return [[sum(A[r][k] * B[k][c] for k in range(3)) for c in range(3)] for r in range(3)]


def _fmtv(A, x):
    return [sum(A[r][c] * x[r] for r in range(3)) for c in range(3)]


def _rz(t: float) -> list:
    c, s = math.cos(t), math.sin(t)
    return [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]


def _is_signed_permutation(R) -> bool:
    return all(abs(x) < SNAP or abs(abs(x) - 1.0) < SNAP for row in R for x in row)


# The articulated-body algorithm is generated (and compared with LDL^T of the CRBA result)
# from this many joints: below it, CRBA + LDL^T cost fewer operations on every arm measured
# (tachi_dd3 193 vs 221, UR5 904 vs 1121, Panda 1563 vs 1722, random 7 joints 2717 vs 3351,
# random 10 joints 4916 vs 5150; random 12 joints 6737 vs 6360).
ABA_MIN_JOINTS = 8


def dh_folding_applies(arm) -> bool:
    """Whether the DH-like folding changes anything: some constant rotation between joint
    frames (after the axis folding) is not a signed permutation."""
    A = [_axis_frame(j.axis) for j in arm.joints]
    return any(not _is_signed_permutation(R)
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
        if _is_signed_permutation(R):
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
        A = [_axis_frame(j.axis) for j in arm.joints]
        # DH-like folding (dh=True): turn each link frame about its own z (A_i <- A_i
        # Rz(beta_i)) and offset the joint angle (q_i + gamma_i) so that every constant
        # rotation that is not a signed permutation becomes Rx(alpha): 4 products per vector
        # instead of 9. The turned frames can spread a link's sparse inertia over more
        # entries, so the generator keeps whichever folding costs fewer operations.
        beta, gamma = (_dh_offsets(self._constant_rotations(arm, A)) if dh
                       else ([0.0] * n, [0.0] * n))
        A = [_fmm(A[i], _rz(beta[i])) for i in range(n)]
        self.A = A                    # arm-file joint frame -> folded frame (regressor.py)
        Rc = self._constant_rotations(arm, A)
        self.Rc = [[[_snap(x) for x in row] for row in _fmm(Rc[i], _rz(-gamma[i]))]
                   for i in range(n)]
        self.p = []
        prevT = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]     # A_{i-1}^T
        for i, j in enumerate(arm.joints):
            self.p.append([_snap(sum(prevT[r][k] * j.origin_xyz[k] for k in range(3)))
                           for r in range(3)])
            prevT = _transpose(A[i])
        self.gamma = gamma
        self.s, self.c = [], []
        for x, g in zip(q, gamma):
            s, c = ca.sin(x), ca.cos(x)
            if g:          # sin, cos of q + gamma from those of q (the C kernel's sincos)
                cg, sg = _snap(math.cos(g)), _snap(math.sin(g))
                s, c = _add(_mul(cg, s), _mul(sg, c)), _sub(_mul(cg, c), _mul(sg, s))
            self.s.append(s)
            self.c.append(c)
        self.ee = [_snap(x) for x in _fmtv(A[-1], arm.ee_point)]
        # the tool frame's axes in the last folded frame: A_{n-1}^T Rpy(ee_rpy) (the pose space)
        self.ee_R = [[_snap(x) for x in row]
                     for row in _fmm(_transpose(A[-1]), rpy_matrix(getattr(arm, "ee_rpy",
                                                                           (0.0, 0.0, 0.0))))]
        self.gravity = [float(x) for x in arm.gravity]
        self.links, self.Dv, self.Cr, self.Ia = [], [], [], []
        for i, j in enumerate(arm.joints):
            (m, cx, cy, cz, ixx, iyy, izz, ixy, ixz, iyz, dv, cr, ia) = \
                j.parameters() if params is None else params[LinkVector.block(i)]
            self.Dv.append(dv)
            self.Cr.append(cr)
            self.Ia.append(ia)
            At = _transpose(A[i])
            c = _mv(At, [cx, cy, cz])                            # COM in the folded frame
            Ic = _mm(_mm(At, [[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]), A[i])
            Ic = [[_snap(x) if _is_num(x) else x for x in row] for row in Ic]
            c = [_snap(x) if _is_num(x) else x for x in c]
            h = _vscale(m, c)
            # Io = Ic + m (|c|^2 E - c c^T)
            Io = [[_add(Ic[r][k], _mul(m, _sub(_dot(c, c) if r == k else 0.0,
                                                 _mul(c[r], c[k]))))
                   for k in range(3)] for r in range(3)]
            self.links.append(Link(m, h, Io))

    @staticmethod
    def _constant_rotations(arm, A):
        """Rc_i = A_{i-1}^T Rpy_i A_i (A_{-1} = identity), floats, unsnapped."""
        out, prevT = [], [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
        for i, j in enumerate(arm.joints):
            out.append(_fmm(_fmm(prevT, rpy_matrix(j.origin_rpy)), A[i]))
            prevT = _transpose(A[i])
        return out

    # ------------------------------------------------------------ rotations
    def rot_up(self, i, x):
        """E_i x: a vector of frame i in frame i-1 coordinates."""
        s, c = self.s[i], self.c[i]
        y = [_sub(_mul(c, x[0]), _mul(s, x[1])), _add(_mul(s, x[0]), _mul(c, x[1])), x[2]]
        return _mv(self.Rc[i], y)

    def rot_down(self, i, x):
        """E_i^T x: a vector of frame i-1 in frame i coordinates."""
        s, c = self.s[i], self.c[i]
        y = _mtv(self.Rc[i], x)
        return [_add(_mul(c, y[0]), _mul(s, y[1])), _sub(_mul(c, y[1]), _mul(s, y[0])), y[2]]

    def base_rotations(self):
        """R_0i (3x3, folded frame i -> base) for every link."""
        if not hasattr(self, "_R0"):
            R, out = None, []
            for i in range(self.n):
                s, c = self.s[i], self.c[i]
                Rc = self.Rc[i] if R is None else _mm(R, self.Rc[i])
                # Rc Rz(q): columns c*Rc[:,0] + s*Rc[:,1], -s*Rc[:,0] + c*Rc[:,1], Rc[:,2]
                R = [[_add(_mul(c, row[0]), _mul(s, row[1])),
                      _sub(_mul(c, row[1]), _mul(s, row[0])), row[2]] for row in Rc]
                out.append(R)
            self._R0 = out
        return self._R0

    def origins(self):
        """Joint origins o_i in the base frame, and the tool point."""
        R0 = self.base_rotations()
        o = [list(self.p[0])]
        for i in range(1, self.n):
            o.append(_vadd(o[-1], _mv(R0[i - 1], self.p[i])))
        tool = _vadd(o[-1], _mv(R0[-1], self.ee))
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
            v_in = _vadd(v, _cross(w, pi))
            a_in = _vadd(a, _vadd(_cross(dw, pi), _cross(w, _cross(w, pi))))
            wr = self.rot_down(i, w)
            qdi = 0.0 if qd is None else qd[i]
            qddi = 0.0 if qdd is None else qdd[i]
            w = [wr[0], wr[1], _add(wr[2], qdi)]
            dwr = self.rot_down(i, dw)
            # dw_i = E^T dw + (E^T w) x (qd e_z) + qdd e_z
            dw = [_add(dwr[0], _mul(wr[1], qdi)), _sub(dwr[1], _mul(wr[0], qdi)),
                  _add(dwr[2], qddi)]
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
        vl = _vadd(v, _cross(w, e))
        al = _vadd(a, _vadd(_cross(dw, e), _cross(w, _cross(w, e))))
        if self.vector_chain:
            L, vt, at = self.to_base(self.ee, True), self.to_base(vl), self.to_base(al)
        else:
            R = self.base_rotations()[-1]
            _, L = self.origins()
            vt, at = _mv(R, vl), _mv(R, al)
        if gravity_pass:
            at = _vadd(at, self.gravity)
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
        vl = _vadd(v, _cross(w, e))
        al = _vadd(a, _vadd(_cross(dw, e), _cross(w, _cross(w, e))))
        Rn = self.last_rotation()
        R = _mm(Rn, self.ee_R)
        L = self.to_base(self.ee, True)
        at = _mv(Rn, al)
        if gravity_pass:
            at = _vadd(at, self.gravity)
        return L, R, _mv(Rn, vl), _mv(Rn, w), at, _mv(Rn, dw)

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
                x = _vadd(x, self.p[i])
        return x

    def to_tool(self, F):
        """A base-frame vector in last-link coordinates (E_{n-1}^T ... E_0^T F)."""
        if not self.vector_chain:
            return _mtv(self.base_rotations()[-1], F)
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
            F = _vadd(_vscale(lk.m, a), _vadd(_cross(dw, lk.h), _cross(w, _cross(w, lk.h))))
            # moment about the origin: Io dw + w x Io w + h x a
            N = _vadd(_vadd(_mv(lk.Io, dw), _cross(w, _mv(lk.Io, w))), _cross(lk.h, a))
            if i == n - 1 and tool_force is not None:
                Fl = self.to_tool(tool_force)
                F = _vsub(F, Fl)
                N = _vsub(N, _cross(self.ee, Fl))
            if i == n - 1 and tool_wrench is not None:
                Fl, Nl = tool_wrench
                F = _vsub(F, Fl)
                N = _vsub(N, _vadd(_cross(self.ee, Fl), Nl))
            if f is not None:
                fu = self.rot_up(i + 1, f)
                F = _vadd(F, fu)
                N = _vadd(N, _vadd(self.rot_up(i + 1, n_), _cross(self.p[i + 1], fu)))
            f, n_ = F, N
            qddi = 0.0 if qdd is None else qdd[i]
            tau[i] = _add(N[2], _mul(self.Ia[i], qddi))
        return tau

    # ------------------------------------------------------------ articulated body
    def _inertia_up(self, i, S):
        """A symmetric spatial (6x6, angular-linear blocks) inertia of frame i in frame i-1:
        Tf R S R^T Tf^T with R = diag(E_i, E_i) and Tf = [[1, [p_i]], [0, 1]]."""
        blk = [[[S[3 * r + a][3 * c + b] for b in range(3)] for a in range(3)]
               for r in range(2) for c in range(2)]
        A, B, C = blk[0], blk[1], blk[3]                      # S = [[A, B], [B^T, C]]
        A = self._rot_sym_up(i, A)
        C = self._rot_sym_up(i, C)
        EB = [self.rot_up(i, [B[0][k], B[1][k], B[2][k]]) for k in range(3)]   # cols of E B
        B = [[None] * 3 for _ in range(3)]
        for r in range(3):
            row = self.rot_up(i, [EB[k][r] for k in range(3)])                # (E B E^T)[r]
            for k in range(3):
                B[r][k] = row[k]
        p = self.p[i]
        # [[1, P], [0, 1]] [[A, B], [B^T, C]] [[1, 0], [P^T, 1]], P = [p]x, P^T = -P
        PC = [_cross(p, [C[0][k], C[1][k], C[2][k]]) for k in range(3)]     # cols of P C
        PBt = [_cross(p, [B[k][0], B[k][1], B[k][2]]) for k in range(3)]    # cols of P B^T
        B2 = [[_add(B[r][k], PC[k][r]) for k in range(3)] for r in range(3)]   # B + P C
        # A2 = A + P B^T + B2 P^T with B2 = B + P C; row r of B2 P^T is p x B2[r, :]
        B2Pt = [[None] * 3 for _ in range(3)]
        for r in range(3):
            v = _cross(p, B2[r])
            for k in range(3):
                B2Pt[r][k] = v[k]
        A2 = [[None] * 3 for _ in range(3)]
        for r in range(3):
            for k in range(r, 3):
                A2[r][k] = A2[k][r] = _add(A[r][k], _add(PBt[k][r], B2Pt[r][k]))
        out = [[0.0] * 6 for _ in range(6)]
        for r in range(3):
            for k in range(3):
                out[r][k] = A2[r][k]
                out[r][3 + k] = B2[r][k]
                out[3 + k][r] = B2[r][k]
                out[3 + r][3 + k] = C[r][k]
        return out

    def forward_dynamics(self, tau, tool_force=None):
        """qdd = I^-1 (tau - c - g + J^T F) by the articulated-body algorithm (Featherstone),
        rad/s^2. tau: joint torques after friction (N*m); F: base-frame force on the tool
        point. Spatial vectors (angular; linear) at each link frame's origin, link frame."""
        n = self.n
        fw = self.forward(self.qd, None, gravity=False)
        IA, pA, cc = [None] * n, [None] * n, [None] * n
        for i in range(n):
            lk = self.links[i]
            w, _, v, _ = fw[i]
            Io, h, m = lk.Io, lk.h, lk.m
            # rigid-body spatial inertia [[Io, [h]x], [[h]x^T, m 1]]
            H = [[0.0, _mul(-1.0, h[2]), h[1]], [h[2], 0.0, _mul(-1.0, h[0])],
                 [_mul(-1.0, h[1]), h[0], 0.0]]
            IA[i] = [[Io[r][0], Io[r][1], Io[r][2], H[r][0], H[r][1], H[r][2]]
                     for r in range(3)] + \
                    [[H[0][r], H[1][r], H[2][r]] + [m if k == r else 0.0 for k in range(3)]
                     for r in range(3)]
            # bias force v x* (I v): I v = (Io w + h x v, m v - h x w)
            Iw = _vadd(_mv(Io, w), _cross(h, v))
            Iv = _vsub(_vscale(m, v), _cross(h, w))
            pA[i] = _vadd(_cross(w, Iw), _cross(v, Iv)) + _cross(w, Iv)
            if i == n - 1 and tool_force is not None:
                Fl = self.to_tool(tool_force)
                nl = _cross(self.ee, Fl)
                pA[i] = _vsub(pA[i][:3], nl) + _vsub(pA[i][3:], Fl)
            qdi = self.qd[i]
            # velocity-product acceleration c = v x (e_z qd): (w x e_z qd, v x e_z qd)
            cc[i] = [_mul(w[1], qdi), _mul(-1.0, _mul(w[0], qdi)), 0.0,
                     _mul(v[1], qdi), _mul(-1.0, _mul(v[0], qdi)), 0.0]
        U, D, u = [None] * n, [None] * n, [None] * n
        for i in reversed(range(n)):
            I6 = IA[i]
            U[i] = [I6[r][2] for r in range(6)]
            D[i] = _add(I6[2][2], self.Ia[i])
            u[i] = _sub(tau[i], pA[i][2])
            if i == 0:
                break
            invD = 1.0 / D[i]
            Ud = [_mul(x, invD) for x in U[i]]
            Ia = [[_sub(I6[r][k], _mul(Ud[r], U[i][k])) for k in range(6)] for r in range(6)]
            for r in range(6):
                for k in range(r):
                    Ia[r][k] = Ia[k][r]
            pa = [_add(pA[i][r], _add(_dot(Ia[r], cc[i]), _mul(Ud[r], u[i])))
                  for r in range(6)]
            up = self._inertia_up(i, Ia)
            IA[i - 1] = [[_add(IA[i - 1][r][k], up[r][k]) for k in range(6)]
                         for r in range(6)]
            fu = self.rot_up(i, pa[3:])
            nu = _vadd(self.rot_up(i, pa[:3]), _cross(self.p[i], fu))
            pA[i - 1] = _vadd(pA[i - 1][:3], nu) + _vadd(pA[i - 1][3:], fu)
        qdd = [None] * n
        a = [0.0, 0.0, 0.0] + [-g for g in self.gravity]
        for i in range(n):
            w_in, v_in = a[:3], a[3:]
            ai = self.rot_down(i, w_in) + self.rot_down(i, _vadd(v_in, _cross(w_in, self.p[i])))
            ai = [_add(x, y) for x, y in zip(ai, cc[i])]
            qdd[i] = _mul(_sub(u[i], _dot(U[i], ai)), 1.0 / D[i])
            ai[2] = _add(ai[2], qdd[i])
            a = ai
        return qdd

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
                Ir = self._rot_sym_up(i + 1, cI)
                pp = self.p[i + 1]
                m = _add(m, cm)
                h = _vadd(h, _vadd(hr, _vscale(cm, pp)))
                # Io += Ir + cm (|p|^2 E - p p^T) + 2 (p . hr) E - p hr^T - hr p^T
                p2 = _dot(pp, pp)
                ph = _dot(pp, hr)
                for r in range(3):
                    for k in range(r, 3):
                        t = _sub(_mul(cm, _sub(p2 if r == k else 0.0, _mul(pp[r], pp[k]))),
                                 _add(_mul(pp[r], hr[k]), _mul(hr[r], pp[k])))
                        if r == k:
                            t = _add(t, _mul(2.0, ph))
                        Io[r][k] = _add(Io[r][k], _add(Ir[r][k], t))
                        Io[k][r] = Io[r][k]
            comp[i] = (m, h, Io)
        H = [[0.0] * n for _ in range(n)]
        for j in range(n):
            m, h, Io = comp[j]
            f = [_mul(-1.0, h[1]), h[0], 0.0]           # e_z x h
            nn = [Io[0][2], Io[1][2], Io[2][2]]
            H[j][j] = _add(nn[2], self.Ia[j])
            for i in range(j - 1, -1, -1):
                fu = self.rot_up(i + 1, f)
                nn = _vadd(self.rot_up(i + 1, nn), _cross(self.p[i + 1], fu))
                f = fu
                H[i][j] = H[j][i] = nn[2]
        return H

    def _rot_sym_up(self, i, S):
        """E_i S E_i^T for a symmetric S (nested lists): Rz(q) S Rz(q)^T by the double
        angle (xx, xy, yy turn by 2q: 6 products instead of 16), then the constant Rc."""
        s, c = self.s[i], self.c[i]
        s2 = _mul(2.0, _mul(s, c))
        c2 = _sub(_mul(c, c), _mul(s, s))
        a = _mul(0.5, _add(S[0][0], S[1][1]))
        d = _mul(0.5, _sub(S[0][0], S[1][1]))
        b = S[0][1]
        xx = _add(a, _sub(_mul(d, c2), _mul(b, s2)))
        yy = _sub(_add(S[0][0], S[1][1]), xx)
        xy = _add(_mul(d, s2), _mul(b, c2))
        xz = _sub(_mul(c, S[0][2]), _mul(s, S[1][2]))
        yz = _add(_mul(s, S[0][2]), _mul(c, S[1][2]))
        T = [[xx, xy, xz], [xy, yy, yz], [xz, yz, S[2][2]]]
        Rc = self.Rc[i]
        RT = [_mv(Rc, [T[0][k], T[1][k], T[2][k]]) for k in range(3)]     # columns of Rc T
        out = [[None] * 3 for _ in range(3)]
        for r in range(3):
            for k in range(r, 3):
                out[r][k] = out[k][r] = _dot(Rc[k], [RT[m][r] for m in range(3)])
        return out

    # ------------------------------------------------------------ energy
    def energy(self):
        """(T, V) in J; V = -sum m g . p_com (zero at base height for g along -z)."""
        qd = self.qd
        fw = self.forward(qd, None, gravity=False)
        T = 0.0
        for i, (w, _, v, _) in enumerate(fw):
            lk = self.links[i]
            t = _add(_add(_mul(lk.m, _dot(v, v)), _mul(2.0, _dot(v, _cross(w, lk.h)))),
                     _dot(w, _mv(lk.Io, w)))
            t = _add(t, _mul(self.Ia[i], _mul(qd[i], qd[i])))
            T = _add(T, t)
        T = _mul(0.5, T)
        R0 = self.base_rotations()
        o, _ = self.origins()
        V = 0.0
        for i, lk in enumerate(self.links):
            moment = _vadd(_vscale(lk.m, o[i]), _mv(R0[i], lk.h))
            V = _sub(V, _dot(self.gravity, moment))
        return T, V

    # ------------------------------------------------------------ tool Jacobian
    def jacobian(self):
        """Positional Jacobian of the tool point, base frame, 3 x n nested lists."""
        R0 = self.base_rotations()
        o, L = self.origins()
        cols = [_cross([R0[k][r][2] for r in range(3)], _vsub(L, o[k])) for k in range(self.n)]
        return [[cols[k][r] for k in range(self.n)] for r in range(3)]

    def jdot(self):
        """d/dt J (3 x n nested lists) by forward-mode AD of J along qd."""
        J = self.jacobian()
        flat = ca.vertcat(*[ca.SX(x) if _is_num(x) else x for row in J for x in row])
        d = ca.jtimes(flat, ca.vertcat(*self.q), ca.vertcat(*self.qd))
        return [[d[r * self.n + k] for k in range(self.n)] for r in range(3)]
