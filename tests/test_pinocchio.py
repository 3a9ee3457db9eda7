"""Cross-check against an independent library: the generated URDF loaded into Pinocchio.

Compared with the SymPy reference model at random states, for both arms, to 1e-9:
I(q) (crba), gravity, the Coriolis/centrifugal vector, the end-effector point L,
the cartesian Jacobian J (LOCAL_WORLD_ALIGNED, linear part) and Jdot*qd (the
frame's classical acceleration at qdd = 0).
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin  # dev extra: a missing Pinocchio fails the suite, never skips it
import pytest

from derive.armload import load_arm

ARMS = ["tachi_dd3", "offset_dd3"]
N = 200
TOL = 1e-9


@pytest.fixture(scope="module")
def gen_pin_models(gen_builds):
    out = {}
    for arm in ARMS:
        b = gen_builds.get(arm)
        spec = load_arm(b.arm_path)
        model = pin.buildModelFromXML((b.out_dir / f"{b.module}.urdf").read_text())
        assert model.nq == model.nv == spec.n, "URDF joints must be 1-DOF revolute"
        assert [model.names[i] for i in range(1, model.njoints)] == [j.name for j in spec.joints]
        model.armature = np.array([j.rotor_inertia for j in spec.joints])
        model.gravity.linear = np.array(spec.gravity)
        out[arm] = (model, model.createData(), model.getFrameId("end_effector"))
    return out


def _close(a, b, what):
    a, b = np.asarray(a), np.asarray(b)
    err = np.abs(a - b) / (1 + np.abs(b))
    assert err.max() <= TOL, f"{what}: max scaled difference {err.max():.3g}"


@pytest.mark.parametrize("arm", ARMS)
def test_pinocchio_agrees_with_reference(gen_pin_models, gen_reference, arm):
    model, data, fid = gen_pin_models[arm]
    assert fid < model.nframes, "URDF has no frame 'end_effector'"
    ref = gen_reference(arm)
    rng = np.random.default_rng(21)
    q = rng.uniform(-np.pi, np.pi, (N, ref.n))
    qd = rng.uniform(-3, 3, (N, ref.n))
    I_ref, c_ref, g_ref = ref.inertia(q), ref.coriolis(q, qd), ref.gravity(q)
    L_ref, J_ref = ref.fk("cartesian", q), ref.jacobian("cartesian", q)
    a_ref = ref.jdot_qd("cartesian", q, qd)
    zero = np.zeros(ref.n)
    LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for i in range(N):
        qi, vi = q[i], qd[i]
        M = pin.crba(model, data, qi).copy()
        M = np.triu(M) + np.triu(M, 1).T
        _close(M, I_ref[i], f"I(q) at state {i}")
        g = pin.computeGeneralizedGravity(model, data, qi).copy()
        _close(g, g_ref[i], f"gravity at state {i}")
        c = pin.rnea(model, data, qi, vi, zero) - g
        _close(c, c_ref[i], f"Coriolis vector at state {i}")
        Cm = pin.computeCoriolisMatrix(model, data, qi, vi)
        _close(Cm @ vi, c_ref[i], f"Coriolis matrix @ qd at state {i}")
        pin.forwardKinematics(model, data, qi, vi, zero)
        pin.updateFramePlacements(model, data)
        _close(data.oMf[fid].translation, L_ref[i], f"L(q) at state {i}")
        pin.computeJointJacobians(model, data, qi)
        J = pin.getFrameJacobian(model, data, fid, LWA)[:3, :]
        _close(J, J_ref[i], f"J(q) at state {i}")
        acc = pin.getFrameClassicalAcceleration(model, data, fid, LWA).linear
        _close(acc, a_ref[i], f"Jdot*qd at state {i}")


@pytest.mark.parametrize("arm", ARMS)
def test_pinocchio_eq8_torque_matches_generated(gen_pin_models, gen_builds, arm):
    """The eq. 8 torque composed from Pinocchio (rnea, frame acceleration, Jacobian)
    equals the generated cartesian impedance torque (friction added from the arm file)."""
    model, data, fid = gen_pin_models[arm]
    b = gen_builds.get(arm)
    rng = np.random.default_rng(22)
    LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for _ in range(50):
        q, qd, qdd = (rng.uniform(-a, a, 3) for a in (np.pi, 3, 10))
        X0, Xd0, Xdd0 = rng.normal(0, 0.5, 3), rng.normal(0, 1, 3), rng.normal(0, 3, 3)
        M, B, K = (np.diag(rng.uniform(lo, hi, 3)) + rng.normal(0, 0.1 * lo, (3, 3))
                   for lo, hi in ((1, 5), (5, 50), (50, 500)))
        pin.forwardKinematics(model, data, q, qd, np.zeros(3))
        pin.updateFramePlacements(model, data)
        pin.computeJointJacobians(model, data, q)
        J = pin.getFrameJacobian(model, data, fid, LWA)[:3, :]
        a = pin.getFrameClassicalAcceleration(model, data, fid, LWA).linear
        X = data.oMf[fid].translation
        f = M @ (J @ qdd + a - Xdd0) + B @ (J @ qd - Xd0) + K @ (X - X0)
        tau = pin.rnea(model, data, q, qd, qdd) + b.py.friction(qd.tolist()) - J.T @ f
        got = b.py.impedance_torque_cartesian(q.tolist(), qd.tolist(), qdd.tolist(),
                                              X0.tolist(), Xd0.tolist(), Xdd0.tolist(),
                                              M.ravel().tolist(), B.ravel().tolist(),
                                              K.ravel().tolist())
        _close(got, tau, "eq. 8 torque")
