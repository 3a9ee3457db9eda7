"""Issue 13: campaigns that hold up on logs the project did not make.

Physically consistent results from a +-30 % prior on a thin link, a log that cannot be fit
left out (with its consequences) while the campaign goes on, heavily damped swings,
creeping friction, and a coverage check of the stated sigmas (a few seeded campaigns of
bench/identification_coverage.py)."""
import contextlib
import io
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from derive.armload import load_arm
from derive.armwrite import arm_toml, check_arm_text
from derive.identification.campaign import build_rows, fit_all
from derive.identification.consistency import inconsistent_links, make_consistent, pseudo_inertia
from derive.identification.solve import solve
from derive.identification.fit import fit_swing
from derive.identification.logs import load_campaign, load_log
from derive.identification.model import NP, arm_theta
from derive.identification.pendulum import pendulum_arm
from derive.identification.synthetic_logs import (SwingSpec, example_truth_arm, generate,
                                                  target_specs, write_campaign, write_csv)

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args):
    from derive.identification.cli import main
    so, se = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(so), contextlib.redirect_stderr(se):
        rc = main([str(a) for a in args])
    return rc, so.getvalue(), se.getvalue()


def _links(arm, edit=None):
    out = []
    for i, j in enumerate(arm.joints):
        lk = j.link
        row = [lk.mass, tuple(lk.com), tuple(lk.inertia), j.viscous_friction,
               j.coulomb_friction, j.rotor_inertia]
        if edit:
            edit(i, row)
        out.append(tuple(row))
    return out


def thin_elbow_truth_and_prior():
    """Truth: the example arm with a thin forearm (triangle-inequality margin 4 %). Prior:
    its inertias +30 % and rotor inertias -30 %, friction +-30 % (a valid arm file)."""
    base, _ = example_truth_arm(load_arm(ROOT / "arms/tachi_dd3.toml"))

    def thin(i, row):
        if i == 2:
            ixx, iyy, izz = row[2][:3]
            row[2] = (0.08 * izz, 0.96 * izz, izz, 0.0, 0.0, 0.0)
    truth = check_arm_text(arm_toml(base, _links(base, thin), name="thin"), "<truth>")

    def prior_edit(i, row):
        row[2] = tuple(1.3 * x for x in row[2])
        row[3], row[4], row[5] = 0.7 * row[3], 1.3 * row[4], 0.7 * row[5]
    prior_text = arm_toml(truth, _links(truth, prior_edit), name="thin")
    return truth, check_arm_text(prior_text, "<prior>"), prior_text


@pytest.fixture(scope="module")
def thin_campaign(tmp_path_factory):
    d = tmp_path_factory.mktemp("thin")
    truth, prior, prior_text = thin_elbow_truth_and_prior()
    (d / "prior.toml").write_text(prior_text)
    specs = [s for s in target_specs(cpr=65536, seed=5) if s[0].startswith("elbow")]
    man, truths = write_campaign(truth, specs, d, seed=5)
    return d, truth, prior, man, truths


def test_unconstrained_split_breaks_the_triangle_inequality(thin_campaign):
    """The issue's failure: the minimum-norm split of the identified Ieff between link and
    rotor inertia gives an elbow inertia that is no arm file; the consistent solve fixes it
    without moving what the swings determine."""
    d, truth, prior, man, _ = thin_campaign
    camp = load_campaign(man, prior)
    fits = fit_all(camp, n_boot=0, jobs=1)
    th0 = arm_theta(prior)
    rows = build_rows(prior, camp, fits, th0)
    sol = solve(prior, rows, th0)
    assert inconsistent_links(prior, sol.theta) == [2]
    fixed, moved = make_consistent(prior, rows, sol)
    assert moved == [2] and not inconsistent_links(prior, fixed.theta)
    ev = np.linalg.eigvalsh(pseudo_inertia(fixed.theta[2 * NP:3 * NP]))
    assert ev[0] > 0
    # every equation of the campaign is met as well as before, to within its own sigma
    A = np.array([r.phi / r.sigma for r in rows])
    b = np.array([r.b / r.sigma for r in rows])
    r0, r1 = A @ sol.theta - b, A @ fixed.theta - b
    assert np.max(np.abs(r1 - r0)) < 0.5, np.max(np.abs(r1 - r0))
    # the determined elbow Ieff and friction are where the swings put them
    from derive.identification.model import swing_regressors
    pI, _, _ = swing_regressors(prior, 2, {0: 0.0, 1: 0.0})
    assert pI @ fixed.theta == pytest.approx(pI @ sol.theta, rel=2e-4)
    assert fixed.theta[2 * NP + 10] == pytest.approx(sol.theta[2 * NP + 10], rel=1e-3)


def test_thin_link_prior_30_percent_off_writes_the_arm_file(thin_campaign):
    d, truth, prior, man, truths = thin_campaign
    out = d / "identified.toml"
    rc, so, se = run_cli("--logs", man, "--arm", d / "prior.toml", "--out", out, "--boot", "0",
                         "--jobs", "1", "--no-suggest")
    assert rc == 0, se
    arm = load_arm(out)                       # valid: the triangle inequality holds
    prov = tomllib.loads(out.read_text())["provenance"]
    assert prov["adjusted_for_consistency"]
    assert "adjusted for physical consistency" in so
    for ent in prov["log"]:                   # the Ieff the swings see: truth within 3 sigma
        tr = truths[ent["name"]]["Ieff"]
        assert abs(ent["Ieff_arm"] - tr) < 3 * ent["sigma_Ieff_arm"], ent
        assert abs(ent["Ieff_arm"] / tr - 1) < 0.01
    assert arm.joints[2].viscous_friction == pytest.approx(truth.joints[2].viscous_friction,
                                                           rel=0.01)


def test_unfittable_log_is_left_out_and_the_campaign_goes_on(tmp_path):
    """A log that cannot be fit (a link that never moves) is reported with what becomes
    undetermined; the others still give the arm file."""
    truth, _ = example_truth_arm(load_arm(ROOT / "arms/tachi_dd3.toml"))
    specs = [s for s in target_specs(cpr=4096, seed=1, duration=8)
             if s[0] in ("elbow_s0", "elbow_s90", "waist_spring_ext")]
    man, _ = write_campaign(truth, specs, tmp_path, seed=1)
    f = tmp_path / "elbow_s90.csv"
    lines = f.read_text().splitlines()
    first = lines[1].split(",")[1]
    f.write_text("\n".join([lines[0]] + [ln.split(",")[0] + "," + first for ln in lines[1:]])
                 + "\n")
    out = tmp_path / "o.toml"
    rc, so, se = run_cli("--logs", man, "--arm", ROOT / "arms/tachi_dd3.toml", "--out", out,
                         "--boot", "0", "--jobs", "1", "--no-suggest")
    assert rc == 0, se
    assert "warning: left out of the campaign: " in se and "elbow_s90.csv: no oscillation" in se
    summary = [ln for ln in se.splitlines() if "log(s) left out" in ln]
    assert len(summary) == 1 and "no longer determined without them" in summary[0]
    prov = tomllib.loads(out.read_text())["provenance"]
    assert [e.split(":")[0] for e in prov["left_out"]] == ["elbow_s90"]
    assert prov["undetermined_after_left_out"]
    assert {e["name"] for e in prov["log"]} == {"elbow_s0", "waist_spring_ext"}
    load_arm(out)


def _fit(tmp_path, arm, spec):
    cols, meta, truth = generate(arm, spec)
    write_csv(tmp_path / "s.csv", cols)
    lg = load_log(arm, tmp_path / "s.csv", meta, problems=[])
    return fit_swing(lg, n_boot=0), truth


def test_heavily_damped_swing_with_3_extrema_is_accepted(tmp_path):
    arm = pendulum_arm(0.6, 0.3)
    fit, tr = _fit(tmp_path, arm, SwingSpec("j", {}, amplitude=0.4, duration=20, rate=500,
                                            counts_per_rev=4096, seed=2))
    light, _ = _fit(tmp_path, pendulum_arm(), SwingSpec("j", {}, amplitude=0.4, duration=20,
                                                        rate=500, counts_per_rev=4096, seed=2))
    assert fit.n_half == 3
    for k in ("a", "d", "c"):
        assert abs(fit.values[k] - tr[k]) < 3 * fit.sigma[k], k
        # fewer half-cycles: a correspondingly larger relative sigma
        assert fit.sigma[k] / tr[k] > light.sigma[k] / light.values[k], k


def test_creeping_friction_no_fake_stop(tmp_path):
    """Soft (tanh) friction: the link creeps near rest instead of sticking. The stop is the
    start of the creep, not a point inside the swing; the period seed stays right; the fit
    stays at the quantisation floor; and the truth is inside the stated sigmas."""
    arm = pendulum_arm(0.1, 0.5)
    spec = SwingSpec("j", {}, amplitude=1.2, duration=20, rate=500, counts_per_rev=65536,
                     seed=3, friction="tanh", creep_velocity=5e-3)
    fit, tr = _fit(tmp_path, arm, spec)
    assert fit.t_stop is not None and fit.t_stop > fit.extrema[0][-1]
    assert abs(fit.seed["stiffness"] / tr["a"] - 1) < 0.05
    assert fit.rms_ratio < 20          # the issue: 770 x (230 counts against 0.3)
    assert abs(fit.values["a"] / tr["a"] - 1) < 5e-4
    for k in ("a", "d", "c"):
        assert abs(fit.values[k] - tr[k]) < 3 * fit.sigma[k], (k, fit.values[k], tr[k])


def test_coverage_does_not_regress(tmp_path):
    """Three seeded target campaigns (+-30 % prior, 7 swings) incl. creeping friction and
    a 12-bit encoder: the arm file is always written, and the truths fall within the stated
    2 sigma for most per-swing ratios and absolute values (the bench, 24 campaigns, gives
    ~95 %; this catches a gross regression such as the issue's 0 of 21)."""
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        import identification_coverage as B
    finally:
        sys.path.pop(0)
    recs = []
    for cpr, case, seed in ((65536, "standard", 0), (4096, "creep", 1), (65536, "creep", 2)):
        r, info = B.run_campaign(tmp_path, cpr, case, seed, jobs=1)
        assert info["rc"] == 0 and info["written"], info["stderr"]
        recs += r
    z = {}
    for q, _, zz in recs:
        z.setdefault(q.split()[0], []).append(abs(zz))
    for group, zs in z.items():
        assert np.mean(np.array(zs) <= 2) >= 0.8, (group, sorted(zs)[-5:])
    assert np.mean([abs(zz) <= 2 for _, _, zz in recs]) >= 0.9


def test_make_identify_requires_arm():
    r = subprocess.run(["make", "-s", "identify", "LOGS=x.toml", "OUT=/tmp/x.toml"], cwd=ROOT,
                       capture_output=True, text=True, timeout=60,
                       env={k: v for k, v in __import__("os").environ.items() if k != "ARM"})
    assert r.returncode != 0
    assert "usage: make identify LOGS=<manifest.toml> ARM=<prior.toml> OUT=<arm.toml>" in r.stderr
