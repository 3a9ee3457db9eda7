"""Campaign: example logs -> arm file (round trip through load_arm), scale, rank analysis."""
import filecmp
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from derive.armfile import load_arm
from derive.identification.campaign import (arm_table, build_rows, candidate_rows, solve,
                                            suggest)
from derive.identification.logs import load_campaign
from derive.identification.model import arm_theta, pendulum_constants

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "logs/examples"
PRIOR = ROOT / "arms/tachi_dd3.toml"


@pytest.fixture(scope="module")
def identified(tmp_path_factory):
    d = tmp_path_factory.mktemp("ident")
    out = d / "identified.toml"
    import contextlib
    import io
    from derive.identification.cli import main
    so, se = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(so), contextlib.redirect_stderr(se):
        rc = main(["--logs", str(EX / "campaign.toml"), "--arm", str(PRIOR), "--out", str(out),
                   "--plots", str(d / "plots"), "--boot", "50"])
    assert rc == 0, se.getvalue()
    return out, so.getvalue(), d


def test_round_trip_loads_and_matches_truth(identified):
    out, stdout, _ = identified
    arm = load_arm(out)                       # the identified file is a valid arm file
    truth = load_arm(EX / "truth_arm.toml")
    prov = arm.raw["provenance"]
    assert len(prov["log"]) == 9 and prov["date"] and prov["uncertainty"]
    for a, t in zip(arm.joints, truth.joints):
        assert a.viscous_friction == pytest.approx(t.viscous_friction, rel=0.02)
        assert a.coulomb_friction == pytest.approx(t.coulomb_friction, rel=0.02)
    # the inertia and gravity the swings see are the true ones (absolute, via the scales)
    th, tt = arm_theta(arm), arm_theta(truth)
    for j, locked in ((2, {0: 0.0, 1: 0.0}), (1, {0: 0.0, 2: 0.0}), (1, {0: 0.0, 2: 1.0}),
                      (0, {1: 0.0, 2: 0.0})):
        I, Gm, qe = pendulum_constants(arm, j, locked, th)
        It, Gt, qt = pendulum_constants(truth, j, locked, tt)
        assert I == pytest.approx(It, rel=0.02)
        assert Gm == pytest.approx(Gt, rel=0.02, abs=1e-9)
    for v in prov["log"]:
        assert v["validation_rms_rad"] < 0.02
    assert "± " in stdout and "kept from the prior" in stdout
    # plots: one PNG per log
    assert len(list((identified[2] / "plots").glob("*.png"))) == 9


def test_per_swing_absolute_inertia(identified):
    _, stdout, _ = identified
    truth = tomllib.loads((EX / "truth_swings.toml").read_text())
    lines = [ln for ln in stdout.splitlines() if "Ieff " in ln]
    seen = 0
    for ln in lines:
        name = ln.split()[0]
        I = float(ln.split("Ieff ")[1].split()[0])
        assert I == pytest.approx(truth[name]["Ieff"], rel=0.02), ln
        seen += 1
    assert seen >= 7
    assert "shoulder_e90       no scale" in stdout


def test_rank_analysis_elbow_only(identified):
    prior = load_arm(PRIOR)
    camp = load_campaign(EX / "campaign.toml", prior)
    from derive.identification.campaign import fit_all
    camp.logs = [lg for lg in camp.logs if lg.joint_name == "elbow"]
    fits = fit_all(camp, n_boot=0, jobs=1)
    th0 = arm_theta(prior)
    rows = build_rows(prior, camp, fits, th0)
    sol = solve(prior, rows, th0)
    st = {n: s for n, _, _, s, _ in arm_table(prior, sol)}
    assert st["elbow.viscous_friction"] == "identified"
    assert st["elbow.coulomb_friction"] == "identified"
    assert st["shoulder.viscous_friction"] == "prior"
    assert st["waist.inertia.izz"] == "prior"
    assert st["elbow.mass"] != "identified"      # only m*c and inertia combinations
    # undetermined parameters keep the prior value exactly
    tab = arm_table(prior, sol)
    for n, v, s, status, v0 in tab:
        if n.startswith("shoulder.") or n.startswith("waist."):
            assert v == pytest.approx(v0, rel=1e-9, abs=1e-12)
    sug, never = suggest(prior, rows, th0, sol)
    assert sug, "expected suggestions for shoulder/waist swings"
    got = {s_["joint"] for s_ in sug}
    assert got & {"shoulder", "waist"}
    assert any("shoulder.viscous_friction" in s_["determines"] or
               "waist.viscous_friction" in s_["determines"] for s_ in sug)
    assert "waist.mass" in never        # the waist link's mass is invisible to any swing


def test_no_scale_rows_leave_scale_undetermined():
    prior = load_arm(PRIOR)
    th0 = arm_theta(prior)
    rows = []
    for q2 in (0.0, 1.0, -1.0):
        rows += [r for r in candidate_rows(prior, th0, 2, {0: 0.0, 1: q2}) if r.what != "spring"]
    sol = solve(prior, rows, th0)
    st = {n: s for n, _, _, s, _ in arm_table(prior, sol)}
    # ratios only: no absolute elbow inertia or friction is identified
    assert st["elbow.viscous_friction"] != "identified"
    assert st["elbow.inertia.iyy"] != "identified"


def test_examples_regenerate_deterministically(tmp_path):
    from derive.identification.synthetic_logs import make_examples
    make_examples(tmp_path, PRIOR)
    names = sorted(p.name for p in EX.iterdir() if p.suffix in (".csv", ".toml"))
    assert names == sorted(p.name for p in tmp_path.iterdir())
    for n in names:
        assert filecmp.cmp(EX / n, tmp_path / n, shallow=False), n
    total = sum((EX / n).stat().st_size for n in names)
    assert total < 1_000_000
