"""Excitation logs from the closed-loop simulator (sim/excitation_logs.py) and the committed
UR5 example campaign they made."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from derive.armload import load_arm

ROOT = Path(__file__).resolve().parent.parent


def test_the_simulator_log_tracks_with_an_error_and_records_the_applied_torque():
    """The default arm as the truth (its generated module), a prior 20 % off: the arm
    does not follow the trajectory exactly (tracking error), the counts are the encoder's
    and the logged torque, less its noise, is the torque that moved the arm: the true
    inverse dynamics at the simulated motion."""
    from derive.identification.arm_synth import random_trajectory
    from derive.regressor import regressor_function, theta_of
    from sim.excitation_logs import simulated_log
    from sim.simulator import load_arm_module
    truth = load_arm(ROOT / "arms" / "tachi_dd3.toml")
    prior = replace(truth, joints=tuple(
        replace(j, link=replace(j.link, mass=0.8 * j.link.mass)) for j in truth.joints))
    traj = random_trajectory(truth, 1.0, 3, seed=4)
    cols, info = simulated_log(prior, truth, traj, duration=0.4, rate=1000.0,
                               counts_per_rev=1 << 20, noise=0.0, seed=0,
                               model=load_arm_module("tachi_dd3"))
    assert len(cols["t"]) == 401 and cols["counts_waist"].dtype.kind == "i"
    err = info["tracking_rms"]
    assert np.all(err > 1e-6) and np.all(err < 0.05), err      # tracks, not exactly
    q = np.column_stack([cols[f"counts_{j.name}"] for j in truth.joints]) * (2 * np.pi / (1 << 20))
    q_d, _, _ = traj.at(cols["t"])
    assert np.abs(q - q_d).max() > 1e-5                          # the log is the real motion
    tau = np.column_stack([cols[f"tau_{j.name}"] for j in truth.joints])
    res = info["sim"]                      # true state at every control instant
    K = len(cols["t"])
    lsb = 2 * np.pi / (1 << 20)
    assert np.abs(q - res.q[:K]).max() <= lsb                     # the encoder's counts
    np.testing.assert_allclose(tau, res.tau_applied[:K], atol=1e-9)   # the applied torque
    # ... which is what moved the true arm: its inverse dynamics at the simulated state
    # (where the simulator's smooth Coulomb model equals the sign: |qd| > 0.05 rad/s)
    from derive.identification.excitation import predicted_torque
    Yf = regressor_function(truth)
    ok = np.all(np.abs(res.qd[:K]) > 0.05, axis=1)
    assert ok.sum() > 100
    pred = predicted_torque(Yf, np.array(theta_of(truth)), res.q[:K][ok], res.qd[:K][ok],
                            res.qdd[:K][ok])
    wrong = predicted_torque(Yf, np.array(theta_of(prior)), res.q[:K][ok], res.qd[:K][ok],
                             res.qdd[:K][ok])
    e = np.abs(pred - tau[ok]).max()
    assert e < 1e-3 * np.abs(tau).max() < np.abs(wrong - tau[ok]).max(), e


def test_the_committed_ur5_example_comes_from_the_simulator_and_identifies():
    from derive.identification.arm_fit import fit
    from derive.identification.arm_logs import load_campaign
    d = ROOT / "logs" / "examples" / "ur5_excitation"
    assert "sim.excitation_logs" in (d / "campaign.toml").read_text().splitlines()[0]
    assert sum(f.stat().st_size for f in d.iterdir()) < 400_000
    prior = load_arm(d / "prior.toml")
    logs = load_campaign(d / "campaign.toml", prior)
    res = fit(prior, logs, physical=False)           # the base parameters suffice here
    assert res.status.value == "ok"
    from derive.identification.arm_fit import coulomb_column, process
    from derive.regressor import regressor_function
    p = process(logs[-1], regressor_function(prior), res.cutoff, coulomb=coulomb_column(prior))
    rms = lambda tau: np.sqrt(np.mean((tau - p.tau) ** 2, axis=0))
    e_prior = rms(p.Y @ res.theta_prior)
    e_id = rms(p.Y[..., res.base.independent] @ res.theta_b)
    assert logs[-1].validate and np.all(e_id < 0.2 * e_prior), (e_id, e_prior)


@pytest.mark.parametrize("rate", [300.0])
def test_a_rate_that_does_not_divide_the_control_rate_is_refused(rate):
    from sim.excitation_logs import simulated_log
    tachi = load_arm(ROOT / "arms" / "tachi_dd3.toml")
    with pytest.raises(ValueError, match="rate must divide"):
        simulated_log(tachi, tachi, None, 1.0, rate=rate, model=object())
