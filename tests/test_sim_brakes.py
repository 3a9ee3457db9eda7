"""Start-up holding brakes of the simulator (sim/brakes.py, Simulator(brakes=)): the joints are
locked until the controller's torque has settled, then released with the torque they carried
handed over; a loop that holds gravity starts without a bump."""
from __future__ import annotations

import numpy as np
import pytest

from sim.brakes import Brakes
from sim.simulator import Simulator, load_arm_module

ARM = load_arm_module("tachi_dd3")
Q0 = [0.3, 0.7, -1.1]


class GravityRamp:
    """A test controller: gravity at the measured start pose, reached at a rate limit
    (`step` N*m per period), then held; `jitter` adds +-jitter N*m every other period (a
    torque that never settles)."""

    def __init__(self, arm, q0, step=1.0, jitter=0.0, period=0.002):
        self.g = list(arm.gravity(list(q0)))
        self.tau = [0.0] * arm.N_JOINTS
        self.step_max, self.jitter, self.period, self.k = step, jitter, period, 0

    def step(self, t, now_ticks, counts, edge_ticks):
        self.k += 1
        s = self.jitter if self.k % 2 else -self.jitter
        self.tau = [a + max(-self.step_max, min(self.step_max, g - a)) for a, g in zip(self.tau, self.g)]
        return [a + s for a in self.tau], [0.0, 0.0, 0.0]


def _run(brakes, t_end=0.3, **kw):
    ctrl = GravityRamp(ARM, Q0, **kw)
    assert max(abs(g) for g in ctrl.g) > 5.0          # the ramp takes several periods
    return Simulator(ARM, ctrl, dt=5e-4, q0=Q0, brakes=brakes).run(t_end, progress=False)


def test_locked_until_the_torque_settles_then_released_without_a_bump():
    r = _run(Brakes(settle_steps=5, tol=1e-6, min_time=0.01, max_time=0.2))
    t_rel = r.info["brake_release_s"]
    ramp = max(abs(g) for g in ARM.gravity(Q0))       # periods of 1 N*m up to gravity
    assert r.info["brakes_settled"] and 0.01 <= t_rel <= 0.002 * (ramp + 5 + 2)
    locked = r.t < t_rel
    assert np.all(r.q[locked] == np.asarray(Q0)) and np.all(r.qd[locked] == 0.0)
    assert np.all(r.qdd[locked] == 0.0)
    # the applied torque reached gravity under the brakes: nothing left to hand over
    assert max(abs(x) for x in r.info["brake_residual_Nm"]) < 1e-9
    # released: the arm is free (it integrates) and, held at gravity, stays put
    assert np.abs(r.q - np.asarray(Q0)).max() < 1e-9


def test_a_free_start_falls_while_the_torque_ramps():
    """The same loop without brakes: gravity pulls before the torque is there (the transient
    the brakes remove). A simulator whose brakes do not lock fails the test above the same way."""
    r = _run(None)
    assert np.abs(r.q - np.asarray(Q0)).max() > 1e-4
    assert "brake_release_s" not in r.info


def test_released_at_max_time_when_the_torque_never_settles_and_the_residual_is_reported():
    r = _run(Brakes(settle_steps=5, tol=1e-3, min_time=0.01, max_time=0.05), t_end=0.1, jitter=0.5)
    assert not r.info["brakes_settled"] and r.info["brake_release_s"] == pytest.approx(0.05, abs=1e-9)
    # the brakes carried the jitter step (+-0.5 N*m about gravity) at the release
    assert 0.1 < max(abs(x) for x in r.info["brake_residual_Nm"]) < 2.0
    assert np.abs(r.q[r.t > 0.06] - np.asarray(Q0)).max() > 0.0


def test_brakes_bad_input():
    with pytest.raises(ValueError, match="qd0 must be 0"):
        Simulator(ARM, GravityRamp(ARM, Q0), q0=Q0, qd0=[0.1, 0.0, 0.0], brakes=Brakes())
    with pytest.raises(ValueError, match="settle_steps"):
        Brakes(settle_steps=0)
    with pytest.raises(ValueError, match="max_time"):
        Brakes(min_time=0.5, max_time=0.1)


def test_the_environment_moves_on_while_the_arm_is_locked():
    """A pendulum swinging beside the locked arm keeps swinging (its state is integrated)."""
    from sim import environments as envs
    env = envs.Pendulum(pivot=(2.0, 0.0, 1.0), length=0.5, mass=1.0, angle0=0.5)
    ctrl = GravityRamp(ARM, Q0)
    brakes = Brakes(settle_steps=5, tol=1e-6, min_time=0.04, max_time=0.2)
    r = Simulator(ARM, ctrl, env, dt=5e-4, q0=Q0, brakes=brakes).run(0.1, progress=False)
    locked = r.t < r.info["brake_release_s"]
    assert np.ptp(r.s[locked, 0]) > 1e-3 and np.all(r.q[locked] == np.asarray(Q0))
