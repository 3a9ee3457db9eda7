"""Excitation logs from the closed-loop simulator: the true arm tracks a trajectory.

The true arm (an Arm, e.g. identification.arm_synth.perturbed_truth of the prior) is
generated like any arm (derive.generate into a cache folder, its C library built when a
compiler is there: the simulator's fastest backend) and integrated by sim.simulator
(RK4, the encoders of runtime.fake_hardware, the amplifier's torque limits, the smooth
Coulomb model Cr tanh(qd / 5 mrad/s) the simulator uses). A position controller of the
kind a robot's drive runs tracks the trajectory at CONTROL_RATE:

    tau = tau_ff(t) + Kp (q_d - q_enc) + Kd (qd_d - v_enc)

with the feedforward tau_ff = Y(q_d, qd_d, qdd_d) theta_prior from the PRIOR (the user's
model, 20-30 % off), q_enc the quantised encoder angle, v_enc its backward difference
through a first-order low-pass (VELOCITY_CUTOFF), and per joint Kp = M_ii w^2,
Kd = 2 zeta w M_ii for the prior's inertia at the start pose plus ROTOR_GUESS
(w = 2 pi TRACKING_HZ, zeta = 0.7). The arm therefore does not follow the trajectory exactly: the tracking error
and the controller's jitter are in the motion. The log records, every 1/rate s, the
encoder counts and the torque the amplifier applied (after its limits) plus Gaussian
measurement noise of `noise` x each joint's peak |tau|.

    python -m sim.excitation_logs [--out logs/examples/ur5_excitation]

regenerates the example campaign (the UR5, fixed seeds).
"""
from __future__ import annotations

import hashlib
import math
import tempfile
from pathlib import Path

import numpy as np

CONTROL_RATE = 1000.0          # Hz, the tracking controller and the log's source samples
TRACKING_HZ = 5.0              # position-loop bandwidth
VELOCITY_CUTOFF = 30.0         # Hz, the encoder velocity's low-pass
SUBSTEPS = 2                   # RK4 steps per control period
#: kg*m^2 added to the prior's M_ii for the gains: a URDF has no rotor inertia, and a drive
#: is tuned on its motor's (the true arms carry 0.01-0.1)
ROTOR_GUESS = 0.05

_models: dict = {}


def truth_model(truth, cache_dir=None):
    """The generated model of `truth` (an Arm), cached by its resolved text; C when built."""
    from derive.armwrite import resolved_arm_text
    from derive.generate import generate

    from .simulator import load_arm_module
    text = resolved_arm_text(truth)
    tag = hashlib.sha256(text.encode()).hexdigest()[:12]
    if tag in _models:
        return _models[tag]
    base = Path(cache_dir) if cache_dir else Path(tempfile.gettempdir()) / "excitation_truth"
    base.mkdir(parents=True, exist_ok=True)
    name = f"truth_{tag}"
    toml = base / f"{name}.toml"
    toml.write_text(text.replace(f'name = "{truth.name}"', f'name = "{name}"', 1))
    res = generate(toml, out_root=base, force=False)
    from derive.cbuild import BuildError, build, find_compiler
    if find_compiler():
        try:
            build(res.out_dir)
        except BuildError:
            pass                      # the simulator then runs the generated Python
    mod = load_arm_module(str(Path(res.out_dir) / f"{res.module}.py"))
    _models[tag] = mod
    return mod


class TrackingController:
    """PD + prior feedforward on encoder counts (see the module doc); records what it
    reads and what the amplifier applies, at every control instant."""

    def __init__(self, q_d, qd_d, tau_ff, kp, kd, counts_per_rev, limits):
        self.period = 1.0 / CONTROL_RATE
        self.q_d, self.qd_d, self.tau_ff = q_d, qd_d, tau_ff
        self.kp, self.kd = np.asarray(kp), np.asarray(kd)
        self.lsb = 2 * math.pi / np.asarray(counts_per_rev, float)
        self.lim = np.asarray(limits, float)
        a = 2 * math.pi * VELOCITY_CUTOFF * self.period
        self.alpha = a / (1 + a)
        self.k = 0
        self.q_prev = None
        self.v = np.zeros(len(kp))
        self.counts, self.tau = [], []

    def step(self, t, now_ticks, counts, edge_ticks):
        k = min(self.k, len(self.q_d) - 1)
        c = np.asarray(counts, np.int64)
        q = c * self.lsb
        if self.q_prev is not None:
            self.v += self.alpha * ((q - self.q_prev) / self.period - self.v)
        self.q_prev = q
        u = self.tau_ff[k] + self.kp * (self.q_d[k] - q) + self.kd * (self.qd_d[k] - self.v)
        u = np.clip(u, -self.lim, self.lim)
        self.counts.append(c)
        self.tau.append(u)
        self.k += 1
        return list(u), (0.0, 0.0, 0.0)


def _gains(prior, q0):
    """Kp, Kd per joint from the prior's inertia M_ii at q0 (regressor: M e_j = Y(q0, 0,
    e_j) theta - Y(q0, 0, 0) theta)."""
    from derive.identification.excitation import predicted_torque
    from derive.regressor import regressor_function, theta_of
    n = prior.n
    Yf, th = regressor_function(prior), np.array(theta_of(prior))
    Q = np.tile(q0, (n + 1, 1))
    A = np.vstack([np.zeros(n), np.eye(n)])
    tau = predicted_torque(Yf, th, Q, np.zeros_like(Q), A)
    Mii = np.array([tau[1 + j, j] - tau[0, j] for j in range(n)]) + ROTOR_GUESS
    w = 2 * math.pi * TRACKING_HZ
    return Mii * w * w, 2 * 0.7 * w * Mii


def simulated_log(prior, truth, traj, duration, rate=1000.0, counts_per_rev=131072,
                  noise=0.005, seed=0, model=None) -> tuple[dict, dict]:
    """(columns t, counts_<joint>, tau_<joint>; info) of `truth` tracking `traj` under the
    tracking controller built on `prior`. info: the tracking error RMS per joint (rad),
    the CPU seconds of the simulation, the backend, the SimResult ("sim": its records are
    at the control instants) and the control steps per log sample."""
    import time

    from derive.identification.excitation import predicted_torque
    from derive.regressor import regressor_function, theta_of
    from runtime.fake_hardware import EncoderModel

    from .simulator import Simulator
    model = model or truth_model(truth)
    step = int(round(CONTROL_RATE / rate))
    if abs(step * rate - CONTROL_RATE) > 1e-6 * CONTROL_RATE:
        raise ValueError(f"rate must divide {CONTROL_RATE:g} Hz, got {rate:g}")
    K = int(round(duration * CONTROL_RATE)) + 1
    tc = np.arange(K) / CONTROL_RATE
    q_d, qd_d, qdd_d = traj.at(tc)
    tau_ff = predicted_torque(regressor_function(prior), np.array(theta_of(prior)), q_d, qd_d,
                              qdd_d)
    kp, kd = _gains(prior, q_d[0])
    n = prior.n
    cpr = [int(counts_per_rev)] * n
    ctrl = TrackingController(q_d, qd_d, tau_ff, kp, kd, cpr, model.TORQUE_LIMITS)
    enc = EncoderModel(cpr, offset_counts=0.5)          # counts = round(q / lsb)
    sim = Simulator(model, ctrl, encoder=enc, dt=1.0 / CONTROL_RATE / SUBSTEPS,
                    q0=list(q_d[0]), compute_delay=0.0, record_every=SUBSTEPS)
    c0 = time.process_time()
    res = sim.run(K / CONTROL_RATE)               # K control instants: t = 0 .. duration
    cpu = time.process_time() - c0
    if res.diverged:
        raise RuntimeError("the tracking simulation diverged")
    counts = np.array(ctrl.counts)[:K:step]
    tau = np.array(ctrl.tau)[:K:step]
    rng = np.random.default_rng(seed)
    tau = tau + rng.normal(size=tau.shape) * (noise * np.abs(tau).max(axis=0))
    m = min(len(res.q), K)                 # res.q: the true angle at every control instant
    err = np.sqrt(np.mean((res.q[:m] - q_d[:m]) ** 2, axis=0))
    cols = {"t": tc[:K:step]}
    for i, j in enumerate(prior.joints):
        cols[f"counts_{j.name}"] = counts[:, i]
    for i, j in enumerate(prior.joints):
        cols[f"tau_{j.name}"] = tau[:, i]
    from runtime.model import backend_of
    return cols, {"tracking_rms": err, "cpu_s": cpu, "backend": backend_of(model),
                  "sim": res, "control_step": step}


def log_maker(prior, truth, model=None, info=None):
    """A `make_log` for identification.arm_synth.write_campaign: logs from the simulator.
    `info` (a list) collects each log's simulated_log info."""
    model = model or truth_model(truth)

    def make(traj, duration, rate, counts_per_rev, noise, seed):
        cols, inf = simulated_log(prior, truth, traj, duration, rate, counts_per_rev, noise,
                                  seed, model=model)
        if info is not None:
            info.append(inf)
        return cols
    return make


def make_ur5_example(out_dir, duration: float = 5.0, rate: float = 200.0) -> Path:
    """logs/examples/ur5_excitation: prior.toml (the URDF with limits), two training logs
    of a designed trajectory and one validation log of another, played by the simulator on
    a perturbed true arm, campaign.toml and truth_arm.toml. Deterministic (fixed seeds)."""
    from derive.armload import load_arm
    from derive.armwrite import resolved_arm_text
    from derive.identification.arm_synth import (EXAMPLE_URDF, perturbed_truth,
                                                 random_trajectory, write_campaign)
    from derive.identification.excitation import design
    root = Path(__file__).resolve().parents[1]
    prior = load_arm(root / EXAMPLE_URDF, tip="tool0")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "prior.toml").write_text(resolved_arm_text(
        prior, header="UR5 prior: tests/data/robots/ur5_robot.urdf, chain to tool0"))
    ex = design(prior, period=duration, harmonics=4, seed=0, maxiter=40, time_budget=30)
    val = random_trajectory(prior, duration, 4, seed=7)
    truth = perturbed_truth(prior, seed=3)
    return write_campaign(prior, truth, ex.trajectory, val, out, duration=duration, rate=rate,
                          seed=3, prior_file="prior.toml",
                          make_log=log_maker(prior, truth),
                          note="played by sim.excitation_logs (closed-loop simulator: "
                               "tracking controller on the prior, encoder quantisation, "
                               "torque noise)")


def main(argv=None) -> int:
    import argparse
    p = argparse.ArgumentParser(prog="python -m sim.excitation_logs",
                                description="Regenerate the UR5 excitation example campaign "
                                            "from the closed-loop simulator (fixed seeds).")
    p.add_argument("--out", default="logs/examples/ur5_excitation")
    a = p.parse_args(argv)
    path = make_ur5_example(a.out)
    print(f"wrote {path.parent}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
