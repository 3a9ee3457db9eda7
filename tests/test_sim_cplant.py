"""The simulator's C plant (sim/cplant.py, sim/c/plant.c) against the Python plant it mirrors.

Every C environment gives its Python twin's force, state derivative and energy bit for bit
at random states; CPython's math.hypot / math.dist are reproduced exactly; closed-loop runs
on the C backend give the Python plant's SimResult exactly (the same generated C functions
underneath, so == and not a tolerance), through the compute delay split inside a period,
recording every k-th step, the start-up brakes and time-sampled environments; and the one
fallback rule sends what has no C version to the Python plant. Short horizons: each test
well under a second once the library is built.
"""
from __future__ import annotations

import ctypes
import math
import random

import numpy as np
import pytest

from runtime.model import load_generated
from runtime_test_support import ensure_c_library
from sim import cplant
from sim import environments as envs
from sim.brakes import Brakes
from sim.simulator import Simulator, ik_cartesian

X_HOME = [0.55, 0.0, 0.30]


@pytest.fixture(scope="module")
def arm():
    ensure_c_library()
    a = load_generated("tachi_dd3", backend="c")
    cplant.library(a)                     # builds lib<arm>_plant.so once
    return a


class Sine:
    """A controller of fixed sinusoidal joint torques (the plant is what is tested)."""

    def __init__(self, n, period=0.0035, amp=(3.0, 8.0, 2.0)):
        self.period, self.n, self.amp, self.c0 = period, n, amp, None

    def step(self, t, now_ticks, counts, edge_ticks):
        """Sines plus a spring on the encoder counts (so the encoders close the loop)."""
        if self.c0 is None:
            self.c0 = list(counts)
        return [self.amp[i % 3] * math.sin(7.0 * t + i) - 1e-3 * (counts[i] - self.c0[i])
                for i in range(self.n)], [0.0, 0.0, 0.0]


def hand_path(t):
    s = 0.004 * math.sin(9.0 * t)
    return [0.56 + s, 0.0, 0.30], [0.036 * math.cos(9.0 * t), 0.0, 0.0]


def environments():
    """One of each C environment, in contact near X_HOME, and Combined ones."""
    plane = envs.PlanarSurface([0.556, 0.0, 0.0], [-1.0, 0.0, 0.0], k=2e4, b=30.0)
    plane_hc = envs.PlanarSurface([0.55, 0.0, 0.298], [0.1, 0.0, -1.0], k=3e4, b=20.0,
                                  hunt_crossley=True, exponent=1.5)
    cyl = envs.CylinderWall(0.553, 1e4, 10.0, tip_radius=0.001)
    cyl_hc = envs.CylinderWall(0.552, 1e4, 50.0, tip_radius=0.002, hunt_crossley=True)
    ball = envs.Ball([0.58, 0.0, 0.30], 0.027, k=5e4, b=40.0)
    ball_hc = envs.Ball([0.55, 0.03, 0.31], 0.031, k=5e4, b=400.0, hunt_crossley=True)
    pend = envs.Pendulum([0.60, 0.0, 0.80], length=0.5, mass=0.4, ball_radius=0.04, k=4e3,
                         b=4.0, angle0=-0.05, pivot_damping=0.01, bob_inertia=1e-3)
    strike = envs.Striker([0.55, 0.0, 0.30], [1.0, 0.2, 0.0], mass=0.5, V=0.3, gap=0.002)
    push = envs.Push([3.0, -2.0, 1.0], t_on=0.01, t_off=0.08, ramp=0.02)
    step = envs.Push([0.0, 0.0, -4.0], t_on=0.02)
    hand = envs.Hand(hand_path, k=2000.0, b=5.0, direction=[1.0, 0.0, 0.0])
    grip = envs.Hand(hand_path, k=500.0, b=2.0, bilateral=True)
    sig = envs.ForceSignal(lambda t: 2.0 * math.sin(40.0 * t), (0.0, 0.6, 0.8))
    push_in = envs.Hand(envs.RaisedCosinePath([0.553, 0.0, 0.30], (1.0, 0.0, 0.0), 0.005, 0.05,
                                              0.006, 0.002), k=3000.0, b=5.0, direction=(1, 0, 0))
    single = [envs.Free(), plane, plane_hc, cyl, cyl_hc, ball, ball_hc, pend, strike, push,
              step, hand, grip, sig, push_in]
    return single + [envs.Combined(cyl, ball), envs.Combined(plane, pend, strike, hand),
                     envs.Combined(push, sig, grip)]


def model_for(arm, env):
    lib, Model, Args = cplant.library(arm)
    sim = Simulator(arm, Sine(arm.N_JOINTS), env, q0=ik_cartesian(arm, X_HOME))
    return lib, cplant.model_struct(sim, Model, cplant.env_program(env))


@pytest.mark.parametrize("k", range(18))
def test_every_c_environment_is_its_python_twin(arm, k):
    env = environments()[k]
    lib, M = model_for(arm, env)
    prog = cplant.env_program(env)
    rng = random.Random(k)
    dbl = lambda m: (ctypes.c_double * max(1, m))()
    p, v, s, x, F, sd = dbl(3), dbl(3), dbl(16), dbl(64), dbl(3), dbl(16)
    s0 = env.initial_state()
    touched = 0
    for _ in range(300):
        t = rng.uniform(0.0, 0.1)
        pp = [X_HOME[i] + rng.gauss(0.0, 0.01) for i in range(3)]
        vv = [rng.gauss(0.0, 0.3) for _ in range(3)]
        ss = [c + rng.gauss(0.0, 0.05) for c in s0]
        p[0:3], v[0:3] = pp, vv
        if s0:
            s[0:len(ss)] = ss
        vals = [y for f in prog["samplers"] for y in f(t)]
        x[0:len(vals)] = vals
        lib.plant_force(ctypes.byref(M), t, p, v, s, x, F, sd)
        Fp, sdp = env.force(t, pp, vv, ss)
        assert list(F) == [float(c) for c in Fp], (type(env).__name__, t, pp, vv, ss)
        assert sd[0:len(sdp)] == list(sdp)
        assert lib.plant_energy_env(ctypes.byref(M), p, s) == env.energy(pp, ss)
        touched += any(Fp)
    assert touched or type(env) is envs.Free       # the contacts were exercised


def test_the_c_hypot_is_cpython_math_hypot_and_dist(arm):
    lib = cplant.library(arm)[0]
    rng = random.Random(1)
    v = (ctypes.c_double * 3)()
    for i in range(20000):
        e = rng.choice((0, -3, 3, -300, 300, -1070))
        a = [rng.gauss(0.0, 1.0) * 10.0 ** e for _ in range(3)]
        if i % 7 == 0:
            a[1] = 0.0
        v[0:3] = a
        assert lib.plant_hypot(2, v) == math.hypot(a[0], a[1]), a
        assert lib.plant_hypot(3, v) == math.dist(a, [0.0, 0.0, 0.0]), a


def run_pair(arm, env=None, T=0.06, **kw):
    ctrl = kw.pop("ctrl", None)
    outs = []
    for plant in ("python", "auto"):
        c = ctrl() if ctrl else Sine(arm.N_JOINTS)
        sim = Simulator(arm, c, env, q0=ik_cartesian(arm, X_HOME), plant=plant, **kw)
        outs.append(sim.run(T, progress=False))
    py, c = outs
    assert py.info["plant"] == "python" and c.info["plant"] == "c", c.info["plant_why"]
    for name in ("t", "q", "qd", "qdd", "x", "v", "F", "s", "energy", "tau_applied", "tc",
                 "tau", "Fe_est"):
        a, b = getattr(py, name), getattr(c, name)
        assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True), name
    assert py.diverged == c.diverged
    return py, c


@pytest.mark.parametrize("k", [0, 2, 4, 7, 8, 11, 14, 15, 16, 17])
def test_a_closed_loop_run_in_c_is_the_python_plant_exactly(arm, k):
    run_pair(arm, environments()[k])


def test_delay_inside_a_period_record_every_sign_coulomb(arm):
    """A compute delay of 0.4 periods splits every period into two C calls."""
    run_pair(arm, environments()[16], compute_delay=0.0014, record_every=3, coulomb="sign")


def test_the_impedance_controller_in_the_loop_with_brakes(arm):
    from sim.scenario import make_controller
    ctrl = lambda: make_controller(arm, space="cartesian", M=(1.0, 1.0, 1.0),
                                   K=(500.0, 500.0, 500.0), X_hold=list(X_HOME))
    py, c = run_pair(arm, environments()[7], T=0.08, ctrl=ctrl,
                     brakes=Brakes(settle_steps=2, min_time=0.01))
    assert py.info["brake_release_s"] == c.info["brake_release_s"] is not None
    assert abs(py.tau).max() > 1.0              # the controller did something


class MyWall(envs.PlanarSurface):
    pass


def test_the_fallback_rule(arm):
    """Whatever has no C version runs the Python plant, and says why; plant='c' refuses."""
    q0 = ik_cartesian(arm, X_HOME)
    wall = MyWall([0.556, 0.0, 0.0], [-1.0, 0.0, 0.0], k=2e4)
    cases = [({"coulomb": "stick_slip"}, "stick"),
             ({"disturbances": [envs.Twist([0.0, 0.0, 1.0])]} if hasattr(arm, "jacobian_pose")
              else {"environment": envs.Combined(envs.Combined(envs.Free()))}, "Combined"),
             ({"environment": wall}, "MyWall")]
    for kw, why in cases:
        r = Simulator(arm, Sine(3), q0=q0, **kw).run(0.007, progress=False)
        assert r.info["plant"] == "python" and why in r.info["plant_why"], r.info
        with pytest.raises(ValueError, match="plant='c'"):
            Simulator(arm, Sine(3), q0=q0, plant="c", **kw).run(0.007, progress=False)
    sim = Simulator(arm, Sine(3), q0=q0)
    sim.external_torque = lambda t, q, qd: [0.0, 0.0, 0.0]
    assert "external_torque" in sim.run(0.007, progress=False).info["plant_why"]
    py = Simulator(load_generated("tachi_dd3", backend="python"), Sine(3), q0=q0)
    assert "generated Python" in py.run(0.007, progress=False).info["plant_why"]
    assert Simulator(arm, Sine(3), q0=q0).run(0.007, progress=False).info["plant"] == "c"
