"""Dry friction: the simulator's stick-slip plant (sim/stickslip.py) and the controller's
Coulomb compensation laws (runtime/friction.py). Short horizons only; the long runs are
experiment 10 (sim/exp_friction.py, docs/results.json)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from runtime.errors import RuntimeConfigError
from runtime.friction import FrictionCompensation
from sim.simulator import Simulator, load_arm_module

ARM = load_arm_module("tachi_dd3")          # Cr = 0.6, 0.5, 0.3 N*m
Q0 = [0.0, 0.6, -1.2]


class GravityHold:
    """Holds gravity exactly (model = plant) plus a constant extra joint torque."""

    def __init__(self, extra, period=0.002):
        self.extra, self.period = list(extra), period

    def step(self, t, now_ticks, counts, edge_ticks):
        return [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]


def _run(extra, t_end=0.04, stiction_ratio=1.0):
    sim = Simulator(ARM, GravityHold(extra), q0=Q0, dt=5e-4, coulomb="stick_slip",
                    stiction_ratio=stiction_ratio, torque_limits=None)
    sim.external_torque = lambda t, q, qd: [g + e for g, e in zip(ARM.gravity(list(q)), extra)]
    return sim, sim.run(t_end)


def test_stick_below_the_static_limit_is_exact_rest():
    # 0.55 N*m on the waist (Cr 0.6) and 0.45 on the shoulder (0.5): all stay stuck, exactly
    sim, r = _run([0.55, 0.45, 0.0])
    assert np.abs(r.qd).max() == 0.0 and np.abs(r.q - r.q[0]).max() == 0.0
    assert sim.stick.breaks == 0


def test_slip_above_the_limit_has_the_kinetic_friction():
    # 1.0 N*m on the waist: it slips; its acceleration is (1.0 - Cr) through the coupled
    # inertia while the other joints stay stuck (their holding torque is below their limit)
    sim, r = _run([1.0, 0.0, 0.0], t_end=0.02)
    assert r.qd[-1, 0] > 0.0 and np.abs(r.qd[:, 1:]).max() == 0.0
    I = np.asarray(ARM.inertia(Q0)).reshape(3, 3)
    a = (1.0 - 0.6) / I[0, 0] - ARM.VISCOUS_FRICTION[0] * 0.0     # at the start (qd = 0)
    assert r.qdd[0, 0] == pytest.approx(a, rel=1e-9)
    # the static limit above the kinetic friction holds a load between the two
    sim2, r2 = _run([0.7, 0.0, 0.0], t_end=0.02, stiction_ratio=1.25)
    assert np.abs(r2.qd).max() == 0.0


def test_a_slipping_joint_stops_and_sticks():
    # a waist turning at 0.02 rad/s with no load decelerates by friction and sticks (rate
    # exactly 0 afterwards, no chatter), not a smoothed sign that creeps
    sim = Simulator(ARM, GravityHold([0, 0, 0]), q0=Q0, qd0=[0.02, 0.0, 0.0], dt=5e-4,
                    coulomb="stick_slip", torque_limits=None)
    sim.external_torque = lambda t, q, qd: list(ARM.gravity(list(q)))
    r = sim.run(0.06)
    stop = int(np.argmax(r.qd[:, 0] == 0.0))
    assert 0 < stop and np.all(r.qd[stop:, 0] == 0.0)
    assert np.all(np.diff(r.qd[:stop, 0]) < 0.0)          # monotonic deceleration


def test_compensation_laws_replace_the_model_term():
    cmd0 = [1.0, -2.0, 0.5]
    q, qd = Q0, [0.3, -1e-5, 0.0]
    m = [c * ((v > 0) - (v < 0)) for c, v in zip(ARM.COULOMB_FRICTION, qd)]
    for law, want in (("model", cmd0), ("sign", cmd0),
                      ("none", [a - b for a, b in zip(cmd0, m)])):
        fc = FrictionCompensation(ARM, law, velocity=1e-3)
        cmd = list(cmd0)
        if fc.active:
            fc.apply(q, qd, cmd)
        assert cmd == pytest.approx(want, abs=1e-12), law
    # deadband: joint 1 (1e-5 rad/s, inside 1e-3) gets no compensation, joint 0 gets its own
    fc = FrictionCompensation(ARM, "deadband", velocity=1e-3)
    cmd = list(cmd0)
    fc.apply(q, qd, cmd)
    assert cmd == pytest.approx([1.0, -2.0 + 0.5, 0.5], abs=1e-12)
    assert fc.comp == pytest.approx([0.6, 0.0, 0.0])


def test_the_estimate_torque_takes_the_applied_compensation_out():
    fc = FrictionCompensation(ARM, "sign", velocity=1e-3)
    cmd = [1.0, 1.0, 1.0]
    fc.apply(Q0, [0.1, -0.1, 0.0], cmd)              # comp = (+0.6, -0.5, 0)
    out = [0.0] * 3
    # the rate has since reversed on joint 0: the model term the generated estimate will
    # subtract is -0.6; the torque handed to it must carry -0.6 + (tau - comp)
    fc.estimate_torque([2.0, 2.0, 2.0], [-0.1, -0.1, 0.0], None, False, out)
    assert out == pytest.approx([2.0 - 0.6 - 0.6, 2.0 + 0.5 - 0.5, 2.0])


@pytest.mark.parametrize("bad", ["coulomb", {"law": "sign", "speed": 1}, {"ratio": 0.0},
                                 {"velocity": -1.0}, 3])
def test_bad_friction_settings_are_one_line_errors(bad):
    from runtime.controller import ImpedanceController
    with pytest.raises(RuntimeConfigError) as e:
        ImpedanceController("tachi_dd3", friction=bad)
    assert "friction" in str(e.value) and "\n" not in str(e.value)


def test_bad_friction_settings_carry_the_rule_codes():
    """The rules of runtime.config_rules.FRICTION_RULES, the codes the C step returns."""
    from runtime.config_rules import CONFIG_CODES
    from runtime.controller import ImpedanceController
    for bad, name in (("coulomb", "friction"), ({"velocity": -1.0}, "friction_velocity"),
                      ({"velocity": [1.0, math.nan, 1.0]}, "friction_velocity"),
                      ({"ratio": 0.0}, "friction_ratio"), ({"ratio": 1.5}, "friction_ratio")):
        with pytest.raises(RuntimeConfigError) as e:
            ImpedanceController("tachi_dd3", friction=bad)
        assert e.value.code == CONFIG_CODES[name], (bad, e.value)
    # 0 is the default band (4 counts per period), per joint as in the C configuration
    fc = ImpedanceController("tachi_dd3", period=0.002,
                             friction={"law": "tanh", "velocity": [0.0, 0.5, 0]}).friction
    default = 4.0 * 2.0 * math.pi / 163840 / 0.002
    assert fc.velocity == pytest.approx([default, 0.5, default], rel=1e-12)



def test_hybrid_is_the_commanded_direction_within_the_band():
    # within the velocity band the compensation is Cr clip(u / (ratio Cr)), u the torque of
    # eq. 8 without c, g and friction; above it the kinetic Cr sgn(qd)
    q, qd = Q0, [0.0, 2e-4, 0.5]
    nl = ARM.nonlinear(q, qd)
    u = [0.01, -1.0, 0.3]
    cmd0 = [nl[i] + ARM.VISCOUS_FRICTION[i] * qd[i] + u[i] for i in range(3)]
    fc = FrictionCompensation(ARM, "hybrid", velocity=1e-3, ratio=0.1)
    cmd = list(cmd0)
    fc.apply(q, qd, cmd)
    want = [0.01 / 0.1, -0.5, 0.3]                  # 0.1 N*m; clipped at -Cr; sgn(qd) Cr
    assert fc.comp == pytest.approx(want, abs=1e-12)
    m = [c * ((v > 0) - (v < 0)) for c, v in zip(ARM.COULOMB_FRICTION, qd)]
    assert cmd == pytest.approx([cmd0[i] - m[i] + want[i] for i in range(3)], abs=1e-12)
    fc = FrictionCompensation(ARM, "tanh", velocity=1e-3)
    cmd = list(cmd0)
    fc.apply(q, qd, cmd)
    assert fc.comp == pytest.approx([c * math.tanh(v / 1e-3) for c, v in
                                     zip(ARM.COULOMB_FRICTION, qd)], abs=1e-12)
