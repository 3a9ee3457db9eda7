"""Simulator core: encoder model, RK4 convergence, environments, model mismatch (issue 4)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from sim import environments as envs
from sim.encoder import EncoderModel
from sim.simulator import Simulator, ik_cartesian, load_arm_module

ARM = load_arm_module("tachi_dd3")
X_HOME = [0.55, 0.0, 0.30]


class ConstantTorque:
    """A trivial test controller: fixed joint torques (not an impedance controller)."""

    def __init__(self, tau, period=0.0035):
        self.tau = list(tau)
        self.period = period

    def step(self, t, now_ticks, counts, edge_ticks):
        return self.tau, [0.0, 0.0, 0.0]


# ----------------------------------------------------------------------------- encoder
def test_encoder_quantizes_and_timestamps_linear_motion():
    cpr = 1000
    enc = EncoderModel([cpr], clock_hz=1e6, offset_counts=0.0)
    w = 0.37                          # rad/s
    enc.reset([0.0])
    h = 1e-4
    t = 0.0
    ticks = []
    for k in range(20000):            # 2 s
        enc.advance(t, [w * t], t + h, [w * (t + h)])
        t += h
        ticks += enc.read(t)[0].edge_ticks
    d = 2 * math.pi / cpr
    # count = floor(theta / delta)
    assert enc.read(t)[0].count == math.floor(w * t / d)
    # edge k (k = 1, 2, ...) is at theta = k delta -> t = k delta / w, floored on the 1 MHz clock
    expect = [math.floor(k * d / w * 1e6 + 1e-9) for k in range(1, len(ticks) + 1)]
    assert len(ticks) == math.floor(w * t / d)
    assert max(abs(a - b) for a, b in zip(ticks, expect)) <= 1


def test_encoder_reversal_counts_back_and_directions():
    enc = EncoderModel([4096], offset_counts=0.5)
    enc.reset([0.0])
    t, h = 0.0, 1e-3
    dirs = []
    for k in range(4000):             # one full period of a 0.25 Hz sine
        a = 0.01 * math.sin(2 * math.pi * 0.25 * t)
        b = 0.01 * math.sin(2 * math.pi * 0.25 * (t + h))
        enc.advance(t, [a], t + h, [b])
        t += h
        dirs += enc.read(t)[0].edge_dirs
    r = enc.read(t)[0]
    assert abs(r.count - math.floor(0.01 * math.sin(2 * math.pi * 0.25 * t) / r.rad_per_count + 0.5)) == 0
    assert sum(dirs) == r.count       # up minus down edges = net count
    assert dirs.count(-1) > 10 and dirs.count(1) > 10


def test_encoder_jitter_keeps_timestamps_monotonic_and_noise_is_seeded():
    def run(seed):
        enc = EncoderModel([163840], jitter_s=3e-6, angle_noise_rad=1e-5, seed=seed)
        enc.reset([0.0])
        out = []
        for k in range(2000):
            t = k * 1e-4
            enc.advance(t, [0.2 * t], t + 1e-4, [0.2 * (t + 1e-4)])
            out += enc.read(t + 1e-4)[0].edge_ticks
        return out
    a, b, c = run(1), run(1), run(2)
    assert a == b and a != c
    assert all(y >= x for x, y in zip(a, a[1:]))


# ----------------------------------------------------------------------------- integrator
def _swing(dt, T=0.6):
    q0 = ik_cartesian(ARM, X_HOME)
    sim = Simulator(ARM, ConstantTorque([0.0, 0.0, 0.0]), dt=dt, q0=q0, qd0=[0.5, 0.0, 0.0])
    return sim.run(T)


def test_rk4_step_has_converged_free_swing_and_energy_decays():
    a, b, c = _swing(2e-4), _swing(1e-4), _swing(5e-5)
    # the arm falls and swings under gravity (large motion) ...
    assert np.ptp(b.q[:, 1]) > 0.5
    # ... and halving the 0.1 ms step changes the final angles by < 1e-6 rad, 10x less
    # than halving 0.2 ms does (4th order)
    e1 = np.max(np.abs(b.q[-1] - c.q[-1]))
    e2 = np.max(np.abs(a.q[-1] - c.q[-1]))
    assert e1 < 1e-6 and e2 > 5.0 * e1
    # friction only dissipates: total energy never grows (beyond round-off)
    assert np.max(np.diff(b.energy)) < 1e-6


def test_rk4_step_has_converged_stiff_contact():
    """A constant torque throws the tool into a 1e5 N/m wall: the contact force trace at
    dt = 0.1 ms matches dt = 0.05 ms (at common instants) to 1 % of its peak, the peak to
    0.2 %, and the error shrinks with the step (dt = 0.175 ms is worse)."""
    q0 = ik_cartesian(ARM, X_HOME)
    g = ARM.gravity(q0)
    J = np.asarray(ARM.jacobian_cartesian(q0)).reshape(3, 3)
    tau = (np.asarray(g) + J.T @ np.array([20.0, 0.0, 0.0])).tolist()   # push 20 N along +x
    wall = envs.PlanarSurface([X_HOME[0] + 0.002, 0, 0], [-1.0, 0, 0], k=1e5, b=20.0)
    F = {}
    for nsub in (20, 35, 70):             # dt = 0.175, 0.1 and 0.05 ms
        r = Simulator(ARM, ConstantTorque(tau), wall, dt=0.0035 / nsub, q0=q0,
                      compute_delay=0.0).run(0.14)
        F[nsub] = r.F[:, 0]
    peak = np.max(np.abs(F[70]))
    assert peak > 40.0                    # it did hit the wall hard (and bounced)
    e1 = np.max(np.abs(F[35] - F[70][::2]))
    e2 = np.max(np.abs(F[20][::4] - F[70][::14]))
    assert e1 < 1e-2 * peak
    assert abs(np.max(np.abs(F[35])) - peak) < 2e-3 * peak
    assert e2 > e1                        # (low order: the contact onset is a kink)


def test_compute_delay_holds_each_torque_from_sample_plus_delay():
    """The torque computed at sample t_k acts on [t_k + delay, t_{k+1} + delay): with the
    default one-sample delay the first period sees zero torque; 0.5 T shifts it half a period;
    3 T three periods. A controller that outputs the step number shows which one acts."""
    class Counter:
        period = 0.0035

        def __init__(self):
            self.k = 0

        def step(self, t, now, counts, edges):
            self.k += 1
            return [float(self.k), 0.0, 0.0], [0.0, 0.0, 0.0]

    q0 = ik_cartesian(ARM, X_HOME)
    for delay, expect in (("one_sample", [0, 0, 1, 1, 2, 2]), (0.0, [1, 1, 2, 2, 3, 3]),
                          (0.00175, [0, 1, 1, 2, 2, 3]), (3 * 0.0035, [0, 0, 0, 0, 0, 0])):
        r = Simulator(ARM, Counter(), q0=q0, dt=0.0035 / 2, compute_delay=delay,
                      torque_limits=None).run(3 * 0.0035)
        assert r.tau_applied[:6, 0].tolist() == expect, delay
        assert r.info["compute_delay"] == pytest.approx(0.0035 if delay == "one_sample" else delay)
    with pytest.raises(ValueError, match="compute_delay"):
        Simulator(ARM, Counter(), q0=q0, compute_delay=5 * 0.0035)


def test_contact_force_enters_as_J_transpose_Fe():
    """Zero torque except gravity compensation; a bilateral hand spring pulling the tool
    with a known force accelerates it as J^T Fe predicts (checked through forward dynamics
    at t = 0)."""
    q0 = ik_cartesian(ARM, X_HOME)
    F = np.array([3.0, -2.0, 5.0])
    hand = envs.Hand(lambda t: ([X_HOME[i] + F[i] / 1000.0 for i in range(3)], [0, 0, 0]),
                     k=1000.0, b=0.0, bilateral=True)
    tau = ARM.gravity(q0)
    r = Simulator(ARM, ConstantTorque(tau), hand, q0=q0, compute_delay=0.0).run(0.0035)
    J = np.asarray(ARM.jacobian_cartesian(q0)).reshape(3, 3)
    I = np.asarray(ARM.inertia(q0)).reshape(3, 3)
    np.testing.assert_allclose(r.F[0], F, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(r.qdd[0], np.linalg.solve(I, J.T @ F), rtol=1e-6, atol=1e-9)


# ----------------------------------------------------------------------------- environments
def test_pendulum_conserves_energy_without_contact_and_contact_is_unilateral():
    p = envs.Pendulum(pivot=[1.0, 0, 1.0], length=0.5, mass=0.5, angle0=0.3)
    s = p.initial_state()
    far = [0.0, 0.0, 0.0]
    E0 = p.energy(far, s)
    h = 1e-4
    for k in range(5000):                       # RK4 by hand, 0.5 s
        f = lambda s: p.force(0.0, far, [0, 0, 0], s)[1]
        k1 = f(s); k2 = f([s[i] + h / 2 * k1[i] for i in range(2)])
        k3 = f([s[i] + h / 2 * k2[i] for i in range(2)]); k4 = f([s[i] + h * k3[i] for i in range(2)])
        s = [s[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(2)]
    assert abs(p.energy(far, s) - E0) < 1e-9 * max(E0, 1.0)
    bob, _ = p.bob([0.0, 0.0])
    touching = [bob[0] - 0.02, bob[1], bob[2]]
    F, _ = p.force(0.0, touching, [0, 0, 0], [0.0, 0.0])
    assert F[0] < 0                              # pushes the end-effector away (-x)
    F, _ = p.force(0.0, touching, [-20.0, 0, 0], [0.0, 0.0])  # separating fast: no pull
    assert F == (0.0, 0.0, 0.0) or all(abs(c) < 1e-12 for c in F)


def test_cylinder_wall_and_ball_push_along_normals():
    wall = envs.CylinderWall(R=0.6, k=1e4, tip_radius=0.01)
    F, _ = wall.force(0, [0.595 * math.cos(0.3), 0.595 * math.sin(0.3), 0.3], [0, 0, 0], [])
    Fr = F[0] * math.cos(0.3) + F[1] * math.sin(0.3)
    assert Fr == pytest.approx(-1e4 * 0.005, rel=1e-9) and F[2] == 0.0
    F, _ = wall.force(0, [0.5, 0, 0.3], [0, 0, 0], [])
    assert F == (0.0, 0.0, 0.0)
    ball = envs.Ball.on_cylinder(0.6, 0.0, 0.3, 0.02, k=1e5, tip_radius=0.0)
    F, _ = ball.force(0, [0.58, -0.015, 0.3], [0, 0, 0], [])
    assert F[1] < 0 and abs(math.hypot(*F) - 1e5 * 0.005) < 1e-6
    hc = envs.PlanarSurface([0, 0, 0], [0, 0, 1], k=1e4, b=100.0, hunt_crossley=True)
    F, _ = hc.force(0, [0, 0, -1e-9], [0, 0, -1.0], [])      # first touch: ~0 force
    assert F[2] < 1e-6


# ----------------------------------------------------------------------------- mismatch
def test_mismatch_scales_dynamic_parameters(tmp_path):
    from sim.mismatch import perturbed_arm, perturbed_toml
    from sim.mismatch import DEFAULT_ARM
    import tomllib
    src = DEFAULT_ARM.read_text()
    text = perturbed_toml(src, 10.0)
    a, b = tomllib.loads(src), tomllib.loads(text)
    for ja, jb in zip(a["joint"], b["joint"]):
        for k in ("viscous_friction", "coulomb_friction", "rotor_inertia"):
            assert jb[k] == pytest.approx(1.1 * ja[k], rel=1e-15)
        assert jb["link"]["mass"] == pytest.approx(1.1 * ja["link"]["mass"], rel=1e-15)
        assert jb["link"]["com"] == ja["link"]["com"] and jb["origin_xyz"] == ja["origin_xyz"]
        for k, v in ja["link"]["inertia"].items():
            assert jb["link"]["inertia"][k] == pytest.approx(1.1 * v, rel=1e-15, abs=0.0)
        assert jb["torque_limit"] == ja["torque_limit"]
    alt = tomllib.loads(perturbed_toml(src, 10.0, "alternating"))
    assert alt["joint"][1]["link"]["mass"] == pytest.approx(0.9 * a["joint"][1]["link"]["mass"])
    from derive.armfile import ArmFileError
    with pytest.raises(ArmFileError):
        perturbed_toml(src.replace("mass = 6.0", "mass = -6.0"), 10.0, filename="bad.toml")
    with pytest.raises(ValueError, match="pattern"):
        perturbed_toml(src, 10.0, "random")
    mod = perturbed_arm(10.0, cache_dir=tmp_path)
    q = [0.1, 0.6, -1.3]
    np.testing.assert_allclose(mod.inertia(q), np.asarray(ARM.inertia(q)) * 1.1, rtol=1e-12)
    np.testing.assert_allclose(mod.gravity(q), np.asarray(ARM.gravity(q)) * 1.1, rtol=1e-12)
    np.testing.assert_allclose(mod.fk_cartesian(q), ARM.fk_cartesian(q), rtol=1e-12)


def test_encoder_jitter_never_stamps_an_edge_after_the_sample():
    enc = EncoderModel([163840], jitter_s=20e-6, seed=3)
    enc.reset([0.0])
    h = 1e-4
    for k in range(3000):
        t = k * h
        enc.advance(t, [1.0 * t], t + h, [1.0 * (t + h)])
        r = enc.read(t + h)[0]
        assert all(e <= r.sample_tick for e in r.edge_ticks)
