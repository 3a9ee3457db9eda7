"""Whole-arm identification: URDF limits, base parameters, excitation design, excitation
logs and the fit (derive/identification/base_params, excitation, arm_logs, arm_fit)."""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from derive.armfile import ArmFileError, parse_arm
from derive.armload import load_arm
from derive.armwrite import resolved_arm_text

ROOT = Path(__file__).resolve().parent.parent
ROBOTS = ROOT / "tests" / "data" / "robots"


# ---------------------------------------------------------------- limits
def test_urdf_limits_are_imported_and_round_trip(tmp_path):
    arm = load_arm(ROBOTS / "panda.urdf", tip="panda_hand_tcp")
    assert arm.joints[0].position_limits == (-2.8973, 2.8973)
    assert arm.joints[3].position_limits == (-3.0718, -0.0698)
    assert arm.joints[0].velocity_limit == 2.175
    p = tmp_path / "panda.toml"
    p.write_text(resolved_arm_text(arm))
    back = load_arm(p)
    assert [j.position_limits for j in back.joints] == [j.position_limits for j in arm.joints]
    assert [j.velocity_limit for j in back.joints] == [j.velocity_limit for j in arm.joints]


def test_bad_limits_are_refused():
    import tomllib
    data = tomllib.loads((ROOT / "arms" / "tachi_dd3.toml").read_text())
    data["joint"][1]["position_limits"] = [1.0, -1.0]
    with pytest.raises(ArmFileError, match=r"joint\[1\]\.position_limits: lower must be < upper"):
        parse_arm(data, "x.toml")
    data["joint"][1]["position_limits"] = [-1.0, 1.0]
    data["joint"][1]["velocity_limit"] = -2.0
    with pytest.raises(ArmFileError, match=r"joint\[1\]\.velocity_limit: must be > 0"):
        parse_arm(data, "x.toml")


# ---------------------------------------------------------------- base parameters
from derive.identification.base_params import (arm_base_parameters, base_parameters,  # noqa: E402
                                               random_states, stacked)
from derive.random_arm import random_arm  # noqa: E402
from derive.regressor import regressor_function, theta_names, theta_of  # noqa: E402


@pytest.fixture(scope="module")
def tachi():
    return load_arm(ROOT / "arms" / "tachi_dd3.toml")


@pytest.mark.parametrize("which", ["tachi", "random5"])
def test_base_parameters_reproduce_every_torque(which, tachi):
    """W theta = W_1 (K theta) at states the QR never saw, for any theta."""
    arm = tachi if which == "tachi" else random_arm(np.random.default_rng(4), 5)
    Yf = regressor_function(arm)
    bp = arm_base_parameters(arm, Yf, count=200, seed=1)
    W = stacked(Yf, *random_states(arm, 50, seed=9))
    rng = np.random.default_rng(0)
    for th in (np.array(theta_of(arm)), rng.normal(size=W.shape[1])):
        np.testing.assert_allclose(bp.columns(W) @ bp.base_of(th), W @ th,
                                   rtol=1e-8, atol=1e-8 * np.abs(W @ th).max())
    assert np.linalg.matrix_rank(bp.columns(W)) == bp.rank


def test_base_parameters_of_the_default_arm(tachi):
    bp = arm_base_parameters(tachi)
    assert bp.rank == 22
    text = "\n".join(bp.report())
    assert "theta_b4  = mx_shoulder + 0.4*m_elbow" in text
    assert "m_waist" in text.split("no effect on any torque")[1]
    # a dependent column the QR was not told about is found as such
    W = stacked(regressor_function(tachi), *random_states(tachi, 100))
    W2 = np.hstack([W, W[:, [3]] * 2.0])
    assert base_parameters(theta_names(tachi) + ["twice_mx"], W2).rank == 22


def test_cli_base_prints_combinations():
    r = subprocess.run([sys.executable, "-m", "derive.identification", "base", "--arm",
                        str(ROBOTS / "ur5_robot.urdf"), "--tip", "tool0", "--states", "120"],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert "52 base parameters of 78" in r.stdout
    assert "0.425^2*m_elbow_joint + 0.425^2*m_wrist_1_joint" in r.stdout     # a2 = 0.425 m


# ---------------------------------------------------------------- excitation
from derive.identification.excitation import Limits, Status, design, predicted_torque  # noqa: E402,E501


@pytest.fixture(scope="module")
def tachi_excitation(tachi):
    return design(tachi, period=6.0, harmonics=4, maxiter=30, time_budget=30)


def test_excitation_is_rest_to_rest_within_limits_and_better_conditioned(tachi, tachi_excitation):
    ex = tachi_excitation
    assert ex.status is Status.OK
    tr = ex.trajectory
    q, qd, qdd = tr.at(np.array([0.0, tr.period, 2 * tr.period]))
    np.testing.assert_allclose(qd, 0.0, atol=1e-12)
    np.testing.assert_allclose(qdd, 0.0, atol=1e-12)
    np.testing.assert_allclose(q[0], q[1], atol=1e-12)
    lim = Limits.of_arm(tachi)
    t = np.linspace(0, tr.period, 3000)
    q, qd, qdd = tr.at(t)
    tau = predicted_torque(regressor_function(tachi), np.array(theta_of(tachi)), q, qd, qdd)
    assert np.all(q >= lim.q_lo - 1e-9) and np.all(q <= lim.q_hi + 1e-9)
    assert np.all(np.abs(qd) <= lim.qd + 1e-9) and np.all(np.abs(qdd) <= lim.qdd + 1e-9)
    assert np.all(np.abs(tau) <= lim.tau + 1e-9)
    # better than an unoptimised feasible trajectory of the same form
    from derive.identification.arm_synth import random_trajectory
    from derive.identification.base_params import stacked as st
    rt = random_trajectory(tachi, tr.period, tr.harmonics, seed=3)
    tg = np.linspace(0, tr.period, 50, endpoint=False)
    Yf = regressor_function(tachi)
    conds = [np.linalg.cond(ex.base.columns(st(Yf, *x.at(tg)))) for x in (tr, rt)]
    assert conds[0] < 0.5 * conds[1], conds


def test_excite_cli_writes_csv_or_names_the_binding_limit(tmp_path):
    out = tmp_path / "traj.csv"
    args = [sys.executable, "-m", "derive.identification", "excite", "--arm",
            str(ROOT / "arms" / "tachi_dd3.toml"), "--out", str(out), "--period", "4",
            "--harmonics", "2", "--periods", "1", "--rate", "500"]
    r = subprocess.run(args, capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in out.read_text().splitlines() if not ln.startswith("#")]
    assert lines[0] == "t,q_waist,q_shoulder,q_elbow,tau_pred_waist,tau_pred_shoulder,tau_pred_elbow"
    assert len(lines) == 1 + 2001
    weak = tmp_path / "weak.toml"
    import re
    weak.write_text(re.sub(r"torque_limit = [0-9.]+", "torque_limit = 0.5",
                           (ROOT / "arms" / "tachi_dd3.toml").read_text()))
    out2 = tmp_path / "weak.csv"
    args[5], args[7] = str(weak), str(out2)
    r = subprocess.run(args, capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "binding: torque limit of shoulder" in r.stderr
    assert not out2.exists()


# ---------------------------------------------------------------- logs and fit
from derive.identification.arm_synth import perturbed_truth, random_trajectory, write_campaign  # noqa: E402,E501


@pytest.fixture(scope="module")
def campaign(tmp_path_factory, tachi, tachi_excitation):
    d = tmp_path_factory.mktemp("camp")
    truth = perturbed_truth(tachi, seed=2)
    val = random_trajectory(tachi, 6.0, 4, seed=5)
    man = write_campaign(tachi, truth, tachi_excitation.trajectory, val, d, duration=6.0,
                         rate=500.0, counts_per_rev=65536, noise=0.005, seed=1)
    return man, truth


def _fit_cli(man, prior, out):
    return subprocess.run([sys.executable, "-m", "derive.identification", "fit-arm", "--logs",
                           str(man), "--arm", str(prior), "--out", str(out)],
                          capture_output=True, text=True, cwd=ROOT)


def test_fit_recovers_the_true_arm(campaign, tachi, tmp_path):
    from derive.armfile import inertia_problem
    from derive.identification.arm_fit import fit
    from derive.identification.arm_logs import load_campaign
    man, truth = campaign
    logs = load_campaign(man, tachi)
    Yf = regressor_function(tachi)
    W = stacked(Yf, *random_states(tachi, 500, seed=3))
    tt = W @ np.array(theta_of(truth))
    rel = lambda th: np.sqrt(np.mean((W @ th - tt) ** 2) / np.mean(tt ** 2))
    ours = fit(tachi, logs)
    textbook_like = fit(tachi, logs, parallel=False, physical=False)
    e_prior, e_ours = rel(np.array(theta_of(tachi))), rel(ours.theta)
    assert e_ours < 0.05 * e_prior, (e_prior, e_ours)
    # parallel filtering removes the Coulomb bias of filtering tau alone
    e_plain = np.sqrt(np.mean((ours.base.columns(W) @ textbook_like.theta_b - tt) ** 2)
                      / np.mean(tt ** 2))
    assert e_ours < 0.7 * e_plain, (e_ours, e_plain)
    # physical: every link, friction and rotor inertia
    from derive.regressor import link_of_theta
    for i in range(tachi.n):
        m, c, ic = link_of_theta(ours.theta[13 * i:13 * i + 10])
        assert m > 0
        I = np.array([[ic[0], ic[3], ic[4]], [ic[3], ic[1], ic[5]], [ic[4], ic[5], ic[2]]])
        assert inertia_problem(I) is None
        assert np.all(ours.theta[13 * i + 10:13 * i + 13] >= 0)
    assert ours.reproduction < 1.0
    v = ours.validation["validate"]
    assert np.all(v["identified"] < 0.2 * v["prior"])


def test_fit_cli_writes_an_arm_file_with_provenance(campaign, tachi, tmp_path):
    man, _ = campaign
    out = tmp_path / "id.toml"
    r = _fit_cli(man, ROOT / "arms" / "tachi_dd3.toml", out)
    assert r.returncode == 0, r.stderr
    assert "theta_b4 = " in r.stdout and "validation validate" in r.stdout
    arm = load_arm(out)
    prov = arm.raw["provenance"]["identification"]
    assert prov["status"] == "ok" and len(prov["base"]) == 22 and "+-" in prov["base"][0]


def _corrupt(man, tmp, edit):
    import shutil
    d = tmp / "bad"
    shutil.copytree(man.parent, d)
    f = d / "train1.csv"
    lines = f.read_text().splitlines()
    edit(lines)
    f.write_text("\n".join(lines) + "\n")
    return d / "campaign.toml", f


def _swap_rows(lines):
    lines[20], lines[21] = lines[21], lines[20]


def _nan(lines):
    p = lines[30].split(",")
    p[2] = "nan"
    lines[30] = ",".join(p)


def _saturate(lines):
    head = lines[0].split(",")
    k = head.index("tau_shoulder")
    for r in range(40, 50):
        p = lines[r].split(",")
        p[k] = "99.0"
        lines[r] = ",".join(p)


def _drop_column(lines):
    head = lines[0].split(",")
    k = head.index("tau_elbow")
    for r in range(len(lines)):
        p = lines[r].split(",")
        del p[k]
        lines[r] = ",".join(p)


@pytest.mark.parametrize("edit,want", [
    (_drop_column, r"train1\.csv: column tau_elbow: missing"),
    (_swap_rows, r"train1\.csv: column t, row 21: time does not increase"),
    (_nan, r"train1\.csv: column counts_shoulder, row 30: not a finite number"),
    (_saturate, r"train1\.csv: column tau_shoulder, row 40: torque flat at 99"),
])
def test_bad_logs_are_refused_in_one_line(campaign, tmp_path, edit, want):
    import re
    man, _ = campaign
    bad_man, _ = _corrupt(man, tmp_path, edit)
    out = tmp_path / "id.toml"
    r = _fit_cli(bad_man, ROOT / "arms" / "tachi_dd3.toml", out)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and re.search(want, lines[0]), r.stderr
    assert not out.exists()


def test_a_log_leaving_the_position_limits_is_refused(campaign, tmp_path):
    import tomllib

    from derive.armwrite import arm_toml
    man, _ = campaign
    tachi = load_arm(ROOT / "arms" / "tachi_dd3.toml")
    from dataclasses import replace
    tight = replace(tachi, joints=(tachi.joints[0], replace(tachi.joints[1],
                                                            position_limits=(-0.01, 0.01)),
                                   tachi.joints[2]))
    links = [(j.link.mass, j.link.com, j.link.inertia, j.viscous_friction, j.coulomb_friction,
              j.rotor_inertia) for j in tight.joints]
    p = tmp_path / "tight.toml"
    p.write_text(arm_toml(tight, links))
    assert tomllib.loads(p.read_text())["joint"][1]["position_limits"] == [-0.01, 0.01]
    r = _fit_cli(man, p, tmp_path / "id.toml")
    assert r.returncode == 2
    assert "column counts_shoulder, row" in r.stderr and "outside the position limits" in r.stderr
