"""Simulated excitation logs for tests, examples and the bench.

A "true" arm (the prior with every link's mass, COM and inertia perturbed and random
friction and rotor inertia, `perturbed_truth`) plays a trajectory exactly, as under an
ideal position controller (the fast generator of the unit tests; sim.excitation_logs plays
it through the closed-loop simulator instead, with a tracking controller): q, qd, qdd are the trajectory's own (analytic), the torque is
the true arm's inverse dynamics (Y theta_true, or any `torque` function given, e.g.
Pinocchio's RNEA in the bench) plus Gaussian noise of `noise` x each joint's peak |tau|,
and the angle is recorded as encoder counts (rounded: quantisation). Tracking error of a
real controller is not modelled: the log records the motion that happened either way.
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..armfile import Arm, Link, inertia_problem
from ..regressor import regressor_function, theta_of
from .excitation import Trajectory, predicted_torque


def perturbed_truth(prior: Arm, rel: float = 0.25, seed: int = 0,
                    friction=((0.05, 0.5), (0.2, 1.5)), rotor=(0.01, 0.1)) -> Arm:
    """The prior with mass, COM (per component) and principal inertias (about the COM,
    principal axes kept) each scaled by 1 + U(-rel, rel), resampled until physical; Dv, Cr
    and Ia uniform in the given ranges (N*m*s/rad, N*m, kg*m^2)."""
    rng = np.random.default_rng(seed)
    joints = []
    for j in prior.joints:
        lk = j.link
        I = np.array(lk.inertia_matrix())
        ev, R = np.linalg.eigh(I)
        for _ in range(100):
            evn = ev * (1 + rng.uniform(-rel, rel, 3))
            In = R @ np.diag(evn) @ R.T
            if inertia_problem(In) is None:
                break
        else:                                  # pragma: no cover - ranges allow it
            In = I
        In = 0.5 * (In + In.T)
        link = Link(lk.mass * (1 + rng.uniform(-rel, rel)),
                    tuple(float(c * (1 + rng.uniform(-rel, rel))) for c in lk.com),
                    (In[0, 0], In[1, 1], In[2, 2], In[0, 1], In[0, 2], In[1, 2]))
        joints.append(replace(j, link=link,
                              viscous_friction=float(rng.uniform(*friction[0])),
                              coulomb_friction=float(rng.uniform(*friction[1])),
                              rotor_inertia=float(rng.uniform(*rotor))))
    return replace(prior, joints=tuple(joints), coulomb_model="sign")


def excitation_log(truth: Arm, traj: Trajectory, duration: float, rate: float = 1000.0,
                   counts_per_rev: int = 131072, noise: float = 0.005, seed: int = 0,
                   torque=None) -> dict:
    """Columns of one log: t, counts_<joint> (int), tau_<joint> (N*m). `torque(q, qd, qdd)`
    (N x n arrays) defaults to the true arm's Y theta."""
    rng = np.random.default_rng(seed)
    N = int(round(duration * rate)) + 1
    t = np.arange(N) / rate
    q, qd, qdd = traj.at(t)
    if torque is None:
        tau = predicted_torque(regressor_function(truth), np.array(theta_of(truth)), q, qd, qdd)
    else:
        tau = np.asarray(torque(q, qd, qdd))
    peak = np.abs(tau).max(axis=0)
    tau = tau + rng.normal(size=tau.shape) * (noise * peak)
    counts = np.round(q * (counts_per_rev / (2 * math.pi))).astype(np.int64)
    cols = {"t": t}
    for i, j in enumerate(truth.joints):
        cols[f"counts_{j.name}"] = counts[:, i]
    for i, j in enumerate(truth.joints):
        cols[f"tau_{j.name}"] = tau[:, i]
    return cols


def csv_text(cols: dict, header: dict | None = None) -> str:
    """A log's text: `# key = value` lines, the column row, one row per sample."""
    from ..armwrite import toml_value
    lines = [f"# {k} = {toml_value(v)}" for k, v in (header or {}).items()]
    names = list(cols)
    lines.append(",".join(names))
    fmts = []
    for k in names:
        a = np.asarray(cols[k])
        fmts.append("{:d}" if np.issubdtype(a.dtype, np.integer)
                    else ("{:.6f}" if k == "t" else "{:.7g}"))
    arrs = [np.asarray(cols[k]) for k in names]
    for i in range(len(arrs[0])):
        lines.append(",".join(f.format(a[i].item()) for f, a in zip(fmts, arrs)))
    return "\n".join(lines) + "\n"


def random_trajectory(arm: Arm, period: float, harmonics: int, seed: int,
                      limits=None) -> Trajectory:
    """A feasible but unoptimised rest-to-rest trajectory (for validation logs)."""
    from .excitation import Limits, trajectory_of, limit_report
    lim = limits or Limits.of_arm(arm)
    n, L = arm.n, harmonics
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 2 * L - 1))
    x[:, 0] = 0.5 * (lim.q_lo + lim.q_hi)
    x[:, 1:] = rng.normal(size=(n, 2 * L - 2)) * (lim.qd[:, None] / (2 * L))
    Yfun, theta = regressor_function(arm), np.array(theta_of(arm))
    t = np.linspace(0, period, 400, endpoint=False)
    for _ in range(60):
        tr = trajectory_of(x.ravel(), n, L, period)
        q, qd, qdd = tr.at(t)
        if not limit_report(arm, lim, q, qd, qdd, predicted_torque(Yfun, theta, q, qd, qdd)):
            return tr
        x[:, 1:] *= 0.85
    return tr


def write_campaign(prior: Arm, truth: Arm, train: Trajectory, validate: Trajectory,
                   out_dir, duration: float = 20.0, rate: float = 1000.0,
                   counts_per_rev: int = 131072, noise: float = 0.005, seed: int = 0,
                   n_train: int = 2, prior_file: str = "", make_log=None,
                   note: str = "") -> Path:
    """n_train training logs of `train` and one validation log of `validate`, plus
    campaign.toml and truth_arm.toml, into out_dir. Returns the manifest's path.
    make_log(traj, duration, rate, counts_per_rev, noise, seed) -> columns: the log
    generator (default: excitation_log, the ideal tracking of this module; the closed-loop
    simulator's is sim.excitation_logs.log_maker)."""
    from ..armwrite import arm_toml
    if make_log is None:
        def make_log(traj, duration, rate, cpr, noise, seed):
            return excitation_log(truth, traj, duration, rate, cpr, noise, seed=seed)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    entries = []
    for k in range(n_train + 1):
        val = k == n_train
        name = "validate" if val else f"train{k + 1}"
        cols = make_log(validate if val else train, duration, rate, counts_per_rev, noise,
                        seed * 100 + k)
        (out / f"{name}.csv").write_text(csv_text(cols))
        entries.append(name)
    lines = ([f"# {note}"] if note else []) + [
        "[campaign]", f'name = "excitation {truth.name}"', f'arm = "{prior.name}"', ""]
    for name in entries:
        lines += ["[[log]]", f'name = "{name}"', f'file = "{name}.csv"', 'kind = "excitation"',
                  'units = "counts"', f"counts_per_rev = {counts_per_rev}", "zero_counts = 0",
                  f"sample_rate = {rate:g}"]
        if name == "validate":
            lines.append("validate = true")
        lines.append("")
    (out / "campaign.toml").write_text("\n".join(lines))
    links = [(j.link.mass, j.link.com, j.link.inertia, j.viscous_friction, j.coulomb_friction,
              j.rotor_inertia) for j in truth.joints]
    (out / "truth_arm.toml").write_text(arm_toml(
        truth, links, name=f"{prior.name}_truth",
        header=f"The true arm behind the simulated logs (seed {seed}); prior: {prior_file}"))
    return out / "campaign.toml"


#: the UR5 prior of the example campaign (sim.excitation_logs.make_ur5_example writes it)
EXAMPLE_URDF = "tests/data/robots/ur5_robot.urdf"
