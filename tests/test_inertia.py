"""derive.inertia against Pinocchio's Inertia (an independent implementation) and itself."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from derive import inertia as In


def _random_body(rng):
    """A random physically consistent body in com form (principal moments with the triangle
    inequality, a random orientation, a random COM)."""
    a, b = rng.uniform(0.01, 1.0, 2)
    moments = (a, b, rng.uniform(abs(a - b) + 1e-3, a + b - 1e-3))
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    Ic = Q @ np.diag(moments) @ Q.T
    return float(rng.uniform(0.1, 10.0)), rng.normal(scale=0.3, size=3), In.six(Ic)


@pytest.mark.parametrize("seed", range(20))
def test_conversions_agree_with_pinocchio(seed):
    rng = np.random.default_rng(seed)
    m, c, ic6 = _random_body(rng)
    P = pin.Inertia(m, c, In.matrix(ic6))
    _, h, io6 = In.com_to_origin(m, c, ic6)
    pi = In.to_dynamic(m, h, io6)
    np.testing.assert_allclose(pi, P.toDynamicParameters(), rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(In.pseudo_inertia(m, h, io6), P.toPseudoInertia().toMatrix(),
                               rtol=1e-13, atol=1e-14)
    lc = In.to_log_cholesky(m, h, io6)
    Q = pin.Inertia.FromLogCholeskyParameters(pin.LogCholeskyParameters(lc))
    np.testing.assert_allclose(Q.toDynamicParameters(), pi, rtol=1e-10, atol=1e-12)
    # and back: every form round-trips to the com form
    for back in (In.from_dynamic(pi), In.from_pseudo_inertia(In.pseudo_inertia(m, h, io6)),
                 In.from_log_cholesky(lc)):
        m2, c2, ic2 = In.origin_to_com(*back)
        assert m2 == pytest.approx(m, rel=1e-12)
        np.testing.assert_allclose(c2, c, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(ic2, ic6, rtol=1e-9, atol=1e-12)


def test_any_log_cholesky_parameters_are_consistent():
    rng = np.random.default_rng(1)
    for _ in range(50):
        m, h, io6 = In.from_log_cholesky(rng.normal(size=10))
        _, _, ic6 = In.origin_to_com(m, h, io6)
        w = np.linalg.eigvalsh(In.matrix(ic6))
        assert m > 0 and w[0] > 0 and w[0] + w[1] >= w[2] * (1 - 1e-9)
        assert np.linalg.eigvalsh(In.pseudo_inertia(m, h, io6))[0] > 0


def test_inconsistent_body_has_no_log_cholesky_form():
    with pytest.raises(ValueError, match="not positive definite"):
        In.to_log_cholesky(1.0, (0, 0, 0), (1.0, 1.0, 3.0, 0, 0, 0))   # 1 + 1 < 3


def test_parallel_axis_and_rotation_against_pinocchio():
    rng = np.random.default_rng(7)
    m, c, ic6 = _random_body(rng)
    R = pin.rpy.rpyToMatrix(*rng.uniform(-3, 3, 3))
    p = rng.normal(size=3)
    # Pinocchio: the same body seen from a frame at p with axes R
    P = pin.SE3(R, p).actInv(pin.Inertia(m, c, In.matrix(ic6)))
    np.testing.assert_allclose(In.rotated(ic6, R.T), In.six(P.inertia), rtol=1e-12, atol=1e-14)
    _, h, io6 = In.com_to_origin(m, R.T @ (c - p), In.rotated(ic6, R.T))
    np.testing.assert_allclose(In.to_dynamic(m, h, io6), P.toDynamicParameters(), rtol=1e-12,
                               atol=1e-13)


def test_rpy_matrix_is_pinocchios():
    rng = np.random.default_rng(3)
    for _ in range(20):
        rpy = rng.uniform(-3.2, 3.2, 3)
        np.testing.assert_allclose(In.rpy_matrix(rpy), pin.rpy.rpyToMatrix(*rpy), atol=1e-15)


def test_link_vector_views():
    v = np.arange(2 * In.LinkVector.SIZE, dtype=float)
    b = v[In.LinkVector.block(1)]
    assert b[In.LinkVector.MASS] == 13 and list(b[In.LinkVector.FIRST]) == [14, 15, 16]
    assert v[In.LinkVector.index(1, In.LinkVector.IA)] == 25
    assert len(In.LinkVector.COM_NAMES) == len(In.LinkVector.ORIGIN_NAMES) == In.LinkVector.SIZE
