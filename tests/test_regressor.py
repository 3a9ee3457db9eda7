"""The joint-torque regressor (derive/regressor.py, the generated `regressor`).

* Its ten inertial columns per joint equal Pinocchio's `computeJointTorqueRegressor`
  (an independent implementation) on the UR5 and Panda URDFs and on random general arms
  (exported URDF), at random states, to 1e-9 scaled.
* Y(q, qd, qdd) theta(arm) equals Pinocchio's RNEA (with armature) plus friction, and the
  generated Python and C `regressor` times theta equals the generated `inverse_dynamics`.
* theta_of / link_of_theta are inverse; a column permutation is caught.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin  # dev extra: a missing Pinocchio fails the suite, never skips it
import pytest

from derive.random_arm import random_arm
from derive.regressor import (N_PER_JOINT, REGRESSOR_PARAMS, link_of_theta,
                              regressor_function, theta_names, theta_of)
from test_urdf_import import imported, reference

TOL = 1e-9
N_STATES = 25


def _close(a, b, what):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape, f"{what}: shapes {a.shape} vs {b.shape}"
    err = np.abs(a - b).max() / (1.0 + np.abs(b).max())
    assert err <= TOL, f"{what}: max scaled difference {err:.3g}"


def _states(n, seed):
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), rng.uniform(-10, 10, n))
            for _ in range(N_STATES)]


def _inertial(Y, n):
    return np.hstack([Y[:, N_PER_JOINT * i:N_PER_JOINT * i + 10] for i in range(n)])


def _friction(arm, qd):
    Dv = np.array([j.viscous_friction for j in arm.joints])
    Cr = np.array([j.coulomb_friction for j in arm.joints])
    s = np.tanh(qd / arm.tanh_velocity) if arm.coulomb_model == "tanh" else np.sign(qd)
    return Dv * qd + Cr * s


def _check_against_pinocchio(arm, model, data, qconf, what):
    f = regressor_function(arm)
    theta = np.array(theta_of(arm))
    for k, (q, qd, qdd) in enumerate(_states(arm.n, 7)):
        Y = np.asarray(f(q, qd, qdd))
        assert Y.shape == (arm.n, N_PER_JOINT * arm.n)
        Yp = np.asarray(pin.computeJointTorqueRegressor(model, data, qconf(q), qd,
                                                         qdd)).reshape(arm.n, -1)
        _close(_inertial(Y, arm.n), Yp, f"{what}: regressor vs Pinocchio at state {k}")
        # Pinocchio's rnea includes model.armature * qdd
        tau = pin.rnea(model, data, qconf(q), qd, qdd) + _friction(arm, qd)
        _close(Y @ theta, tau, f"{what}: Y theta vs Pinocchio rnea (armature) + friction {k}")


@pytest.mark.parametrize("key", ["ur5", "panda"])
def test_regressor_matches_pinocchio_on_urdf_arms(key):
    arm = imported(key)
    ref = reference(key, arm)
    ref.model.armature = np.zeros(arm.n)
    _check_against_pinocchio(arm, ref.model, ref.data, ref.q, key)


def pin_model_of(arm):
    """Pinocchio model transliterated from the arm's fields (joint placement from xyz/rpy,
    revolute joint about the axis, the link inertia at its COM), no derivation involved."""
    from derive.armfile import rpy_matrix
    model = pin.Model()
    parent = 0
    for j in arm.joints:
        place = pin.SE3(np.array(rpy_matrix(j.origin_rpy)), np.array(j.origin_xyz))
        jid = model.addJoint(parent, pin.JointModelRevoluteUnaligned(np.array(j.axis)),
                             place, j.name)
        I = np.array(j.link.inertia_matrix())
        model.appendBodyToJoint(jid, pin.Inertia(j.link.mass, np.array(j.link.com), I),
                                pin.SE3.Identity())
        parent = jid
    model.gravity.linear = np.array(arm.gravity)
    model.armature = np.array([j.rotor_inertia for j in arm.joints])
    return model


@pytest.mark.parametrize("n,seed", [(1, 3), (4, 11), (7, 5)])
def test_regressor_matches_pinocchio_on_random_arms(n, seed):
    arm = random_arm(np.random.default_rng(seed), n)
    model = pin_model_of(arm)
    _check_against_pinocchio(arm, model, model.createData(), lambda q: np.asarray(q),
                             f"random {n}-joint arm")


def test_generated_regressor_times_theta_is_inverse_dynamics(gen_builds):
    """The generated Python and C regressor of the default arm: Y theta = inverse_dynamics,
    and the C equals the Python."""
    b = gen_builds.get("tachi_dd3")
    from derive.armload import load_arm
    arm = load_arm(b.arm_path)
    theta = np.array(theta_of(arm))
    rng = np.random.default_rng(2)
    ins = {"q": rng.uniform(-3, 3, (40, arm.n)), "qd": rng.uniform(-3, 3, (40, arm.n)),
           "qdd": rng.uniform(-10, 10, (40, arm.n))}
    (Ypy,) = b.py_batch("regressor", ins)
    (Yc,) = b.c_batch("regressor", ins)
    (tau,) = b.py_batch("inverse_dynamics", ins)
    n, p = arm.n, len(theta)
    for k in range(40):
        _close(Ypy[k].reshape(n, p) @ theta, tau[k], f"generated Y theta vs inverse_dynamics {k}")
        _close(Yc[k], Ypy[k], f"generated C vs Python regressor {k}")
    man = b.result.files["manifest.json"]
    assert '"regressor"' in man


def test_theta_round_trip_and_names():
    arm = random_arm(np.random.default_rng(1), 3)
    th = theta_of(arm)
    assert len(th) == len(theta_names(arm)) == N_PER_JOINT * arm.n
    assert theta_names(arm)[:3] == ["m_j0", "mx_j0", "my_j0"]
    assert REGRESSOR_PARAMS[:10] == ("m", "mx", "my", "mz", "ixx", "ixy", "iyy", "ixz",
                                     "iyz", "izz")
    for i, j in enumerate(arm.joints):
        m, c, ic = link_of_theta(th[N_PER_JOINT * i:N_PER_JOINT * i + 10])
        np.testing.assert_allclose([m, *c, *ic], [j.link.mass, *j.link.com, *j.link.inertia],
                                   rtol=1e-12, atol=1e-12)


def test_a_swapped_column_is_caught():
    """The comparison can fail: Ixy and Iyy swapped (a plausible ordering bug) differ."""
    arm = imported("ur5")
    ref = reference("ur5", arm)
    f = regressor_function(arm)
    q, qd, qdd = _states(arm.n, 1)[0]
    Y = _inertial(np.asarray(f(q, qd, qdd)), arm.n)
    Y[:, [35, 36]] = Y[:, [36, 35]]          # ixy and iyy of the fourth link
    Yp = np.asarray(pin.computeJointTorqueRegressor(ref.model, ref.data, ref.q(q), qd, qdd))
    with pytest.raises(AssertionError):
        _close(Y, Yp, "swapped")
