"""Regressors of identification.model against derive.dynamics, and the swing integrators."""
import math
from pathlib import Path

import numpy as np
import pytest

from derive.armload import load_arm
from derive.dynamics import derive_model
from derive.identification.model import (arm_theta, regressors, theta_links, joint_has_gravity,
                                         pendulum_constants)
from derive.identification.swing_model import simulate_fast, simulate_reference

ROOT = Path(__file__).resolve().parents[1]
ARMS = [ROOT / "arms/tachi_dd3.toml", ROOT / "arms/offset_dd3.toml"]


def _eval(p, q, n):
    vals = []
    for i in range(n):
        vals += [math.sin(q[i]), math.cos(q[i])]
    vals += [0.0] * (2 * n)
    return sum(float(c) * np.prod([v ** e for v, e in zip(vals, mon)]) for mon, c in p.terms())


@pytest.mark.parametrize("path", ARMS, ids=lambda p: p.stem)
def test_regressors_match_symbolic_model(path):
    arm = load_arm(path)
    model = derive_model(arm)
    th = arm_theta(arm)
    rng = np.random.default_rng(3)
    for _ in range(4):
        q = rng.uniform(-math.pi, math.pi, arm.n)
        for j in range(arm.n):
            pI, pG = regressors(arm, j, q)
            assert pI @ th == pytest.approx(_eval(model.I[j][j], q, arm.n), rel=1e-12, abs=1e-12)
            assert pG @ th == pytest.approx(_eval(model.gravity[j], q, arm.n), rel=1e-12, abs=1e-12)


def test_theta_round_trip_and_gravity_flags():
    arm = load_arm(ARMS[1])
    links = theta_links(arm_theta(arm))
    for (m, c, ic, dv, cr, ia), j in zip(links, arm.joints):
        assert m == pytest.approx(j.link.mass)
        assert c == pytest.approx(j.link.com)
        assert ic == pytest.approx(j.link.inertia, abs=1e-15)
        assert (dv, cr, ia) == pytest.approx((j.viscous_friction, j.coulomb_friction, j.rotor_inertia))
    tachi = load_arm(ARMS[0])
    assert not joint_has_gravity(tachi, 0)
    assert joint_has_gravity(tachi, 1) and joint_has_gravity(tachi, 2)
    # elbow hanging from a horizontal upper arm: equilibrium straight down
    I, Gm, qe = pendulum_constants(tachi, 2, {0: 0.0, 1: 0.0})
    assert qe == pytest.approx(-math.pi / 2)
    assert Gm == pytest.approx(1.8 * 0.16 * 9.81)
    assert I == pytest.approx(0.02 + 1.8 * 0.16 ** 2 + 0.004)


@pytest.mark.parametrize("p,stuck", [((9.87, 0, 0.05, 0.02, 0.01, 0), False),
                                     ((9.87, 0, 0.3, 0.5, 0.0, 0), True),
                                     ((0.0, 40.0, 0.1, 0.3, 0.0, 0.05), None)])
def test_fast_integrator_matches_reference(p, stuck):
    ts = np.arange(0, 12, 0.002)
    dense, t_stop = simulate_reference(p, 0.31, 0.0, 0.0, 12.0)
    qr, _ = dense(ts)
    w = math.sqrt(p[0] + p[1])
    q = simulate_fast(p, 0.31, 0.0, 0.0, ts, 2 * math.pi / w / 64)
    assert np.max(np.abs(q - qr)) < 2e-5
    if stuck is not None:
        assert (t_stop is not None) == stuck
