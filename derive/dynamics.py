"""Lagrangian rigid-body dynamics of the chain, in the form of the paper's eq. 1:

    I(q) qdd + Dv qd + C(q, qd) = Ta + J^T Fe,
    C(q, qd) = c(q, qd) + g(q) + Cr sgn(qd)      (Coriolis/centrifugal, gravity, Coulomb)

Units: I in kg*m^2 (n x n joint space, row-major nested lists), torques in N*m.
From the kinetic energy T = 1/2 qd^T I(q) qd and the potential energy V(q),
Lagrange's equations give c = dI/dt qd - dT/dq and g = dV/dq. All of these are
exact trigonometric polynomials (see trigpoly). Coulomb friction is
Cr*sgn(qd), or Cr*tanh(qd/v_t) with the arm file's `tanh_velocity` v_t.

With `symbolic=True` the inertial and friction parameters become ring
generators, 13 per link in the order PARAMS_PER_LINK, and the generated code
takes them as a runtime vector `p`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .armfile import Arm
from .inertia import LinkVector
from .kinematics import Kinematics, forward_kinematics
from .trigpoly import TrigRing

# Term budget of the closed form: the expansion of I(q) is abandoned (ClosedFormTooLarge)
# once its entries hold more monomials than this. The paper's arm needs 14, the UR5 537;
# general geometry grows combinatorially (thousands at 3 joints with skew axes). The
# check counts terms, not seconds, so the decision (and the generated code) is the same
# on every machine. At 1000, no random right-angle arm of 5 to 12 joints that passes the
# geometry gate spends more than 2.6 s in the closed form before it is kept or stopped.
MAX_INERTIA_TERMS = 1000


class ClosedFormTooLarge(Exception):
    """The closed-form expansion would exceed its term budget."""


# Geometry gate for `--formulation auto`: the expansion multiplies out every change of
# axis direction along the chain. Perpendicular changes keep the polynomials sparse
# (sin and cos of pi/2 are 0 and 1), changes by a general angle do not.
MAX_AXIS_CHANGES = 3          # consecutive joint axes that are not parallel
MAX_SKEW_CHANGES = 1          # ... of which neither parallel nor perpendicular
_PAR_TOL = 1e-9


def closed_form_outlook(arm: Arm) -> str | None:
    """None when the closed form is worth trying, else why not (one short sentence).
    Decided from the geometry alone, before any expansion starts."""
    from .kinematics import rpy_matrix
    changes = skew = 0
    for prev, j in zip(arm.joints, arm.joints[1:]):
        R = rpy_matrix(j.origin_rpy)
        a = [sum(R[r][k] * j.axis[k] for k in range(3)) for r in range(3)]   # parent frame
        cosang = abs(sum(x * y for x, y in zip(a, prev.axis)))
        if cosang < 1.0 - _PAR_TOL:
            changes += 1
            if cosang > _PAR_TOL:
                skew += 1
    if changes > MAX_AXIS_CHANGES:
        return (f"{changes} changes of axis direction along the chain (closed form tried "
                f"up to {MAX_AXIS_CHANGES})")
    if skew > MAX_SKEW_CHANGES:
        return (f"{skew} axis changes by a general (not right) angle (closed form tried "
                f"up to {MAX_SKEW_CHANGES})")
    return None


PARAMS_PER_LINK = LinkVector.COM_NAMES        # the runtime parameter vector, 13 per link


@dataclass
class Model:
    """Symbolic model of one arm. Polynomials live in `ring`; friction is kept apart."""
    arm: Arm
    ring: TrigRing
    kin: Kinematics
    I: list                 # n x n
    coriolis: list          # c(q, qd), n
    gravity: list           # g(q), n
    kinetic: object         # T (J)
    potential: object       # V (J), zero at base height z = 0
    Dv: list                # per joint, ring constants or parameter generators
    Cr: list
    coulomb_model: str      # "sign" or "tanh"
    tanh_velocity: float    # rad/s
    params: list = field(default_factory=list)        # parameter names (symbolic mode)
    param_values: list = field(default_factory=list)  # arm-file values for them

    @property
    def n(self) -> int:
        return self.ring.n

    def coriolis_matrix(self) -> list:
        """Christoffel matrix Cm with Cm qd = c; Idot - 2 Cm is skew-symmetric."""
        T, n, I = self.ring, self.n, self.I
        dI = [[[T.diff_q(I[a][b], k) for b in range(n)] for a in range(n)] for k in range(n)]
        half = T.R(1) / 2
        return [[T.reduce(sum(((dI[i][k][j] + dI[j][k][i] - dI[k][i][j]) * half * T.qd[i]
                               for i in range(n)), T.R(0))) for j in range(n)]
                for k in range(n)]


def derive_model(arm: Arm, symbolic: bool = False, max_terms: int | None = None) -> Model:
    """The closed-form model. With `max_terms`, raise ClosedFormTooLarge as soon as the
    inertia matrix holds more monomials than that (checked as it is accumulated)."""
    n = arm.n
    names, values = [], []
    if symbolic:
        for i, j in enumerate(arm.joints):
            lk = j.link
            names += [f"{p}_{i}" for p in PARAMS_PER_LINK]
            values += [lk.mass, *lk.com, *lk.inertia, j.viscous_friction, j.coulomb_friction,
                       j.rotor_inertia]
    T = TrigRing(n, names)
    kin = forward_kinematics(arm, T)
    gvec = [T.num(v) for v in arm.gravity]
    zero = T.R(0)

    I = [[zero] * n for _ in range(n)]
    V = zero
    Dv, Cr = [], []
    for i, j in enumerate(arm.joints):
        if symbolic:
            (m, cx, cy, cz, ixx, iyy, izz, ixy, ixz, iyz, dv, cr, ia) = \
                T.extra[LinkVector.block(i)]
        else:
            (m, cx, cy, cz, ixx, iyy, izz, ixy, ixz, iyz, dv, cr, ia) = [
                T.num(v) for v in j.parameters()]
        Dv.append(dv)
        Cr.append(cr)
        Ic = [[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]
        Ri = kin.R[i]
        pc = [T.reduce(a + b) for a, b in zip(kin.o[i], T.matvec(Ri, [cx, cy, cz]))]
        Jv = [[T.diff_q(pc[r], k) if k <= i else zero for k in range(n)] for r in range(3)]
        RiT = T.transpose(Ri)
        axis_i = [T.num(v) for v in j.axis]
        cols = [T.matvec(RiT, kin.z[k]) if k < i else axis_i for k in range(i + 1)]
        Jw = [[cols[k][r] if k <= i else zero for k in range(n)] for r in range(3)]
        IcJw = T.matmul(Ic, Jw)
        for a in range(i + 1):
            for b in range(a, i + 1):
                lin = T.dot([Jv[r][a] for r in range(3)], [Jv[r][b] for r in range(3)])
                rot = T.dot([Jw[r][a] for r in range(3)], [IcJw[r][b] for r in range(3)])
                I[a][b] = T.reduce(I[a][b] + m * lin + rot)
                if max_terms is not None:
                    size = sum(len(I[r][k]) for r in range(n) for k in range(r, n))
                    if size > max_terms:
                        raise ClosedFormTooLarge(
                            f"closed form of I(q) exceeds {max_terms} terms at joint {i}")
        I[i][i] = T.reduce(I[i][i] + ia)
        V = T.reduce(V - m * T.dot(gvec, pc))
    for a in range(n):
        for b in range(a):
            I[a][b] = I[b][a]

    qd = T.qd
    kinetic = T.reduce(sum((I[a][b] * qd[a] * qd[b] for a in range(n) for b in range(n)), zero)
                       / 2)
    dI = [[[T.diff_q(I[a][b], k) for b in range(n)] for a in range(n)] for k in range(n)]
    coriolis = []
    for k in range(n):
        idot_qd = sum((dI[l][k][b] * qd[l] * qd[b] for l in range(n) for b in range(n)), zero)
        dT_dq = sum((dI[k][a][b] * qd[a] * qd[b] for a in range(n) for b in range(n)), zero) / 2
        coriolis.append(T.reduce(idot_qd - dT_dq))
    gravity = [T.diff_q(V, k) for k in range(n)]
    return Model(arm=arm, ring=T, kin=kin, I=I, coriolis=coriolis, gravity=gravity,
                 kinetic=kinetic, potential=V, Dv=Dv, Cr=Cr, coulomb_model=arm.coulomb_model,
                 tanh_velocity=arm.tanh_velocity, params=names, param_values=values)
