"""Whole-arm campaigns: swing and excitation logs in one manifest (arm_swings, arm_fit),
the one entry point (python -m derive.identification / make identify), the weak-excitation
warning and the bad-input refusals not covered in test_arm_identification.py."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from derive.armload import load_arm
from derive.identification.arm_fit import COND_MAX, FitStatus, fit
from derive.identification.arm_logs import load_campaign
from derive.identification.arm_synth import random_trajectory, write_campaign
from derive.identification.base_params import random_states, stacked
from derive.regressor import regressor_function, theta_of

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "logs" / "examples"
#: swing logs of the example campaign used here (an absolute scale and both joints with
#: gravity; the full campaign fits in the docs' example)
SWINGS = ("elbow_s0", "elbow_s90", "shoulder_e0", "shoulder_e90")


@pytest.fixture(scope="module")
def tachi():
    return load_arm(ROOT / "arms" / "tachi_dd3.toml")


@pytest.fixture(scope="module")
def truth():
    """The true arm behind the example swing logs: the excitation logs play on it too."""
    return load_arm(EXAMPLES / "truth_arm.toml")


def _swing_entries(names):
    import tomllib
    man = tomllib.loads((EXAMPLES / "campaign.toml").read_text())
    text = (EXAMPLES / "campaign.toml").read_text()
    blocks = text[text.index("[[log]]"):].split("[[log]]")[1:]
    keep = [b for b, e in zip(blocks, man["log"]) if e["name"] in names]
    return "".join("[[log]]" + b for b in keep), [e["file"] for e in man["log"]
                                                  if e["name"] in names]


@pytest.fixture(scope="module")
def mixed(tmp_path_factory, tachi, truth):
    """A campaign with two short excitation logs (+ a validation log) of the true arm and
    four swing logs of the same arm, in one manifest."""
    d = tmp_path_factory.mktemp("mixed")
    train = random_trajectory(tachi, 4.0, 4, seed=11)
    val = random_trajectory(tachi, 4.0, 4, seed=5)
    man = write_campaign(tachi, truth, train, val, d, duration=4.0, rate=400.0,
                         counts_per_rev=65536, noise=0.005, seed=1)
    exc = man.read_text()
    body, files = _swing_entries(SWINGS)
    for f in files:
        shutil.copy(EXAMPLES / f, d / f)
    mixed = d / "mixed.toml"
    mixed.write_text(exc + "\n" + body)
    return man, mixed


@pytest.fixture(scope="module")
def swings(mixed, tachi):
    from derive.identification.arm_swings import swing_part
    return swing_part(tachi, mixed[1], jobs=1)


def _run(argv, capsys):
    """python -m derive.identification ARGV in-process (what make identify runs):
    (exit code, stdout, stderr)."""
    from derive.identification.cli import main
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


PRIOR = ROOT / "arms" / "tachi_dd3.toml"


def _z(rows, theta):
    Phi = np.array([r.phi for r in rows])
    return (Phi @ theta - np.array([r.b for r in rows])) / np.array([r.sigma for r in rows])


def test_model_order_maps_onto_the_regressor_order():
    from derive.identification.arm_swings import to_regressor_order
    from derive.identification.model import arm_theta
    from derive.random_arm import random_arm
    arm = random_arm(np.random.default_rng(3), 4)
    np.testing.assert_allclose(to_regressor_order(arm_theta(arm)), theta_of(arm), atol=1e-15)


def test_swing_rows_constrain_the_same_parameters(mixed, swings, tachi, truth):
    """The swings' equations hold for the true arm in the regressor's theta (within their
    sigma), and a joint campaign satisfies them and lands nearer the truth than the
    excitation logs alone (short, noisy, unoptimised logs: the swings add information)."""
    _, man = mixed
    logs = load_campaign(man, tachi, swings=True)
    assert [lg.name for lg in logs] == ["train1", "train2", "validate"]
    sp = swings
    assert sorted(sp.fits) == sorted(SWINGS) and len(sp.rows) >= 4 * len(SWINGS)
    th_true = np.array(theta_of(truth))
    assert np.sqrt(np.mean(_z(sp.rows, th_true) ** 2)) < 3.0
    # on the base parameters (the physically consistent step after them is tested elsewhere)
    alone = fit(tachi, logs, physical=False)
    both = fit(tachi, logs, rows=sp.rows, physical=False)
    assert both.swing_rows == len(sp.rows) and both.rows > alone.rows
    from derive.identification.arm_swings import base_rows
    Pb, b, s = base_rows(sp.rows, both.base)
    z = lambda tb: float(np.sqrt(np.mean(((Pb @ tb - b) / s) ** 2)))
    assert z(both.theta_b) < 3.0 < z(alone.theta_b), (z(both.theta_b), z(alone.theta_b))
    W = stacked(regressor_function(tachi), *random_states(tachi, 300, seed=3))
    tt = W @ th_true
    Wb = both.base.columns(W)
    rel = lambda tb: float(np.sqrt(np.mean((Wb @ tb - tt) ** 2) / np.mean(tt ** 2)))
    assert rel(both.theta_b) < 0.8 * rel(alone.theta_b), (rel(both.theta_b), rel(alone.theta_b))


def test_one_entry_point_for_a_mixed_campaign(mixed, tmp_path, capsys):
    """python -m derive.identification (what make identify runs) sends a manifest with
    excitation logs to the whole-arm fit, swings included; provenance names both."""
    _, man = mixed
    out = tmp_path / "id.toml"
    argv = ["--logs", man, "--arm", PRIOR, "--out", out, "--jobs", 1]
    code, so, se = _run(argv, capsys)
    assert code == 0, se
    assert "swing logs: 4 fitted" in so and "validation validate" in so
    prov = load_arm(out).raw["provenance"]["identification"]
    assert sorted(prov["swing_logs"]) == sorted(SWINGS)
    assert sorted(prov["logs"]) == ["train1", "train2", "validate"]
    assert any("elbow_s0: static torque" in s for s in prov["swing_rows"])
    code, _, se = _run(argv, capsys)
    assert code == 2 and "--out exists; pass --force" in se


def test_an_excitation_manifest_runs_through_the_swing_entry_point(mixed, tmp_path, capsys):
    man, _ = mixed
    out = tmp_path / "id.toml"
    code, so, se = _run(["--logs", man, "--arm", PRIOR, "--out", out], capsys)
    assert code == 0, se
    assert "theta_b1 = " in so and out.exists()


def test_a_bad_swing_log_in_a_mixed_campaign_is_refused_in_one_line(mixed, tmp_path, capsys):
    _, man = mixed
    d = tmp_path / "bad"
    shutil.copytree(man.parent, d)
    f = d / "elbow_s90.csv"
    lines = f.read_text().splitlines()
    k = next(i for i, ln in enumerate(lines) if ln and ln[0].isdigit()) + 10
    lines[k], lines[k + 1] = lines[k + 1], lines[k]
    f.write_text("\n".join(lines) + "\n")
    out = tmp_path / "id.toml"
    code, _, se = _run(["--logs", d / "mixed.toml", "--arm", PRIOR, "--out", out], capsys)
    assert code == 2 and "Traceback" not in se, se
    err = se.strip().splitlines()
    assert len(err) == 1 and "elbow_s90.csv" in err[0], se
    assert not out.exists()


def test_a_weakly_exciting_log_keeps_prior_values_marked_and_named(mixed, tachi):
    """Hold the waist still: its rotor inertia, friction and the inertia about its axis are
    not excited. The fit warns, naming them, keeps their prior values and marks them."""
    man, _ = mixed
    logs = load_campaign(man, tachi)
    for lg in logs:
        lg.q[:, 0] = 0.3
    res = fit(tachi, logs, physical=False)
    assert res.status is FitStatus.POORLY_EXCITED and res.condition > COND_MAX
    assert res.kept_prior
    kept_names = [res.base.combination(k) for k in res.kept_prior]
    assert any("Dv_waist" in s or "Ia_waist" in s or "izz_waist" in s for s in kept_names)
    w = [x for x in res.warnings if "do not excite" in x]
    assert len(w) == 1 and all(s in w[0] for s in kept_names)
    np.testing.assert_array_equal(res.theta_b[res.kept_prior], res.theta_b_prior[res.kept_prior])
    assert np.all(res.sigma_b[res.kept_prior] >= 1e3 * 1e-6)
    # the full fit on the same logs is not flagged
    good = fit(tachi, load_campaign(man, tachi), physical=False)
    assert good.status is FitStatus.OK and not good.kept_prior


def test_a_weak_campaign_marks_the_kept_parameters_in_the_output(mixed, tmp_path, capsys):
    """The printed table marks them; the arm file's provenance lists them."""
    man, _ = mixed
    d = tmp_path / "weak"
    shutil.copytree(man.parent, d)
    for name in ("train1", "train2"):
        f = d / f"{name}.csv"
        lines = f.read_text().splitlines()
        head = lines[0].split(",")
        k = head.index("counts_waist")
        for i in range(1, len(lines)):
            p = lines[i].split(",")
            p[k] = "5000"
            lines[i] = ",".join(p)
        f.write_text("\n".join(lines) + "\n")
    out = tmp_path / "id.toml"
    code, so, se = _run(["fit-arm", "--logs", d / "campaign.toml", "--arm", PRIOR, "--out", out],
                        capsys)
    assert code == 0, se
    assert "warning: condition number" in so and "(prior: not excited)" in so
    prov = load_arm(out).raw["provenance"]["identification"]
    assert prov["status"] == "poorly excited" and prov["kept_prior"]


def test_a_torque_clipped_below_the_limit_is_refused(mixed, tmp_path, capsys):
    """A torque column whose extreme value repeats (clipped by a drive at an unknown level,
    far below the arm file's torque_limit): one line naming the file, column and row."""
    man, _ = mixed
    d = tmp_path / "clip"
    shutil.copytree(man.parent, d)
    f = d / "train2.csv"
    lines = f.read_text().splitlines()
    head = lines[0].split(",")
    k = head.index("tau_elbow")
    vals = np.array([float(ln.split(",")[k]) for ln in lines[1:]])
    cap = 0.8 * np.abs(vals).max()
    for i in range(1, len(lines)):
        p = lines[i].split(",")
        p[k] = f"{float(np.clip(float(p[k]), -cap, cap)):.7g}"
        lines[i] = ",".join(p)
    f.write_text("\n".join(lines) + "\n")
    out = tmp_path / "id.toml"
    code, _, se = _run(["fit-arm", "--logs", d / "campaign.toml", "--arm", PRIOR, "--out", out],
                       capsys)
    assert code == 2 and "Traceback" not in se
    err = se.strip().splitlines()
    assert len(err) == 1 and "train2.csv: column tau_elbow, row " in err[0] and \
        "saturated" in err[0], se
    assert not out.exists()
