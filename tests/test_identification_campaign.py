"""Campaign: example logs -> arm file (round trip through load_arm), scale, rank analysis."""
import filecmp
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from derive.armload import load_arm
from derive.identification.campaign import build_rows
from derive.identification.estimates import Status, arm_table
from derive.identification.solve import solve
from derive.identification.suggest import candidate_rows, suggest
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


def _rot(axis, q):
    """Rodrigues' rotation about a unit axis (written here, independent of the package)."""
    x, y, z = axis
    K = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]], float)
    return np.eye(3) + math.sin(q) * K + (1 - math.cos(q)) * K @ K


def textbook_ieff(arm, joint, q, added=None):
    """Inertia about joint `joint`'s axis at the joint angles q, by the parallel-axis
    theorem: sum over the links beyond it of u^T R Ic R^T u + m |r_perp|^2, plus the
    joint's rotor inertia. `added` = (link index, mass, position in its frame): a point
    mass. Kinematics from the arm file's origins and axes (origin_rpy must be zero)."""
    R, p, frames = np.eye(3), np.zeros(3), []
    for j, qj in zip(arm.joints, q):
        assert tuple(j.origin_rpy) == (0.0, 0.0, 0.0)
        p = p + R @ np.asarray(j.origin_xyz, float)
        u = R @ np.asarray(j.axis, float)
        R = R @ _rot(j.axis, qj)
        frames.append((R.copy(), p.copy(), u))
    _, o, u = frames[joint]
    total = arm.joints[joint].rotor_inertia
    for i in range(joint, arm.n):
        Ri, oi, _ = frames[i]
        lk = arm.joints[i].link
        ixx, iyy, izz, ixy, ixz, iyz = lk.inertia
        Ic = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        r = oi + Ri @ np.asarray(lk.com, float) - o
        total += u @ Ri @ Ic @ Ri.T @ u + lk.mass * (r @ r - (r @ u) ** 2)
        if added and added[0] == i:
            r = oi + Ri @ np.asarray(added[2], float) - o
            total += added[1] * (r @ r - (r @ u) ** 2)
    return float(total)


def test_per_swing_absolute_inertia(identified):
    """Per-swing absolute Ieff against the truth arm by the textbook parallel-axis formula
    (not the package's own pendulum_constants, which made truth_swings.toml)."""
    _, stdout, _ = identified
    truth = load_arm(EX / "truth_arm.toml")
    camp = tomllib.loads((EX / "campaign.toml").read_text())
    names = [j.name for j in truth.joints]
    from derive.identification.synthetic_logs import example_specs
    specs = {n: sp for n, sp, _ in example_specs()}
    lines = [ln for ln in stdout.splitlines() if "Ieff " in ln]
    seen = 0
    for ln in lines:
        name = ln.split()[0]
        entry = next(e for e in camp["log"] if e["name"] == name)
        q = [entry["locked"].get(n, 0.0) for n in names]
        am = specs[name].added_mass            # the generator's true mass, not the manifest's
        added = (names.index(am["link"]), am["mass"], am["position"]) if am else None
        It = textbook_ieff(truth, names.index(entry["joint"]), q, added)
        I = float(ln.split("Ieff ")[1].split()[0])
        assert I == pytest.approx(It, rel=0.02), ln
        seen += 1
    assert seen >= 7
    assert "shoulder_e90       no scale" in stdout


def test_textbook_ieff_agrees_with_truth_swings():
    """The generator's truth_swings.toml Ieff (pendulum_constants) against the textbook
    formula: an independent check of the identification model's Ieff."""
    truth = load_arm(EX / "truth_arm.toml")
    tsw = tomllib.loads((EX / "truth_swings.toml").read_text())
    camp = tomllib.loads((EX / "campaign.toml").read_text())
    names = [j.name for j in truth.joints]
    from derive.identification.synthetic_logs import example_specs
    specs = {n: sp for n, sp, _ in example_specs()}
    for e in camp["log"]:
        am = specs[e["name"]].added_mass
        added = (names.index(am["link"]), am["mass"], am["position"]) if am else None
        q = [e["locked"].get(n, 0.0) for n in names]
        It = textbook_ieff(truth, names.index(e["joint"]), q, added)
        assert tsw[e["name"]]["Ieff"] == pytest.approx(It, rel=1e-12), e["name"]


def test_rank_analysis_elbow_only(identified):
    prior = load_arm(PRIOR)
    camp = load_campaign(EX / "campaign.toml", prior)
    from derive.identification.campaign import fit_all
    camp.logs = [lg for lg in camp.logs if lg.joint_name == "elbow"]
    fits = fit_all(camp, n_boot=0, jobs=1)
    th0 = arm_theta(prior)
    rows = build_rows(prior, camp, fits, th0)
    sol = solve(prior, rows, th0)
    st = {e.name: e.status for e in arm_table(prior, sol)}
    assert st["elbow.viscous_friction"] == "identified"
    assert st["elbow.coulomb_friction"] == "identified"
    assert st["shoulder.viscous_friction"] == "prior"
    assert st["waist.inertia.izz"] == "prior"
    assert st["elbow.mass"] != "identified"      # only m*c and inertia combinations
    # undetermined parameters keep the prior value exactly
    tab = arm_table(prior, sol)
    for e in tab:
        assert isinstance(e.status, Status)
        if e.name.startswith("shoulder.") or e.name.startswith("waist."):
            assert e.value == pytest.approx(e.prior, rel=1e-9, abs=1e-12)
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
    st = {e.name: e.status for e in arm_table(prior, sol)}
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


def test_make_examples_refuses_another_arm_and_writes_nothing(tmp_path, capsys):
    """The example campaign is the 3-joint waist/shoulder/elbow arm's: a 7-joint prior gets
    one line and exit 2, and no partial file is left behind."""
    from derive.identification.cli import main
    arm = tmp_path / "seven.toml"
    from derive.armwrite import arm_toml
    from derive.random_arm import random_arm
    import numpy as np
    a = random_arm(np.random.default_rng(3), 7)
    arm.write_text(arm_toml(a, [(j.link.mass, j.link.com, j.link.inertia, j.viscous_friction,
                                 j.coulomb_friction, j.rotor_inertia) for j in a.joints]))
    out = tmp_path / "ex"
    rc = main(["make-examples", "--out", str(out), "--prior", str(arm)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "waist, shoulder, elbow" in err[0], err
    assert not out.exists() and [p.name for p in tmp_path.iterdir()] == ["seven.toml"]
