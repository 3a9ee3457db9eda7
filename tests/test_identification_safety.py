"""Identification against bad data and contradictory metadata (items 10-13 of the safety review).

* a one-sample encoder glitch is found and removed (and reported), and a fit whose RMS
  stays far above what a perfect model leaves is refused unless --accept-poor-fits,
  which writes it marked as unreliable;
* --out equal to --arm (or the manifest) is refused; a bad --plots folder is refused
  before any work; --boot must be 0 or >= 2, and 0 writes no NaN sigmas;
* a UTF-8 byte-order mark (Excel "CSV UTF-8", CRLF lines) is accepted in logs and
  manifests;
* a zero_counts, direction or axis sign that contradicts the prior's equilibrium, a
  static torque of the wrong sign and an absolute Ieff far from the prior's are errors
  naming the likely cause (--accept-prior-mismatch goes on, with warnings).
"""
from __future__ import annotations

import contextlib
import io
import math
import os
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from derive.armwrite import _val
from derive.identification.synthetic_logs import SwingSpec, generate, write_csv
from derive.identification.pendulum import PENDULUM_TOML, pendulum_arm
from test_identification_badlogs import run_cli    # in-process CLI run, one helper

SCALE = {"method": "static_torque", "torque": 4.905, "angle": 0.0, "sigma": 0.02}
CPR = 65536


def setup(tmp_path, edit=None, meta_edit=None, axis="[0.0, -1.0, 0.0]", scale=SCALE,
          name="swing", cpr=CPR):
    """(prior arm file, manifest) for one free pendulum swing; edit(cols) changes the
    log, meta_edit(meta) its manifest entry."""
    arm = tmp_path / "pendulum.toml"
    arm.write_text(PENDULUM_TOML.format(dv=0.0497, cr=0.02485).replace(
        "axis = [0.0, -1.0, 0.0]", f"axis = {axis}"))
    spec = SwingSpec("j", {}, duration=8, rate=200, counts_per_rev=cpr, seed=1)
    cols, meta, _ = generate(pendulum_arm(), spec)
    if edit:
        edit(cols)
    write_csv(tmp_path / f"{name}.csv", cols)
    meta.update(file=f"{name}.csv", name=name, scale=scale)
    if meta_edit:
        meta_edit(meta)
    lines = ["[campaign]", 'name = "t"', "", "[[log]]"] + [f"{k} = {_val(v)}"
                                                            for k, v in meta.items()]
    man = tmp_path / "campaign.toml"
    man.write_text("\n".join(lines) + "\n")
    return arm, man


def provenance(path):
    return tomllib.loads(Path(path).read_text())["provenance"]


def assert_refused(r, out, *needles):
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert lines and all(ln.startswith("error: ") for ln in lines), r.stderr
    for nd in needles:
        assert nd in r.stderr, r.stderr
    assert not Path(out).exists()


# ---------------------------------------------------------------- item 10

def glitch(cols, k=800, size=20000):
    c = cols["counts"].copy()
    c[k] += size
    cols["counts"] = c


def test_one_sample_glitch_is_removed_and_reported(tmp_path):
    """A +20000-count sample raised the fit RMS 1000-fold and was written as identified."""
    arm, man = setup(tmp_path, edit=glitch)
    out = tmp_path / "out.toml"
    r = run_cli("--logs", man, "--arm", arm, "--out", out, "--boot", "20", "--no-suggest")
    assert r.returncode == 0, r.stderr
    assert "outliers removed" in r.stdout and "t = 4 s" in r.stdout, r.stdout
    ent = provenance(out)["log"][0]
    assert ent["reliable"] is True and len(ent["outliers_removed"]) == 1
    t_glitch, dev = ent["outliers_removed"][0]
    assert t_glitch == pytest.approx(4.0) and dev == pytest.approx(20000 * 2 * math.pi / CPR,
                                                                    rel=1e-3)
    assert ent["fit_rms_rad"] < 2 * ent["expected_rms_rad"] < 2 * 2 * math.pi / CPR


def disturbance(cols, size=40, freq=7.3):
    """A vibration the model lacks: size counts at freq Hz."""
    t = cols["t"]
    cols["counts"] = cols["counts"] + np.round(size * np.sin(2 * np.pi * freq * t)).astype(int)


def test_fit_above_quantisation_floor_is_flagged(tmp_path):
    """A 10-count disturbance (RMS ~25 x the floor): written, with a warning naming the log,
    the RMS ratio, and sigmas that grow with the residual (not refused)."""
    arm, man = setup(tmp_path, edit=lambda c: disturbance(c, 10, 0.37))
    out = tmp_path / "out.toml"
    r = run_cli("--logs", man, "--arm", arm, "--out", out, "--boot", "0", "--no-suggest")
    assert r.returncode == 0, r.stderr
    warn = [ln for ln in r.stderr.splitlines() if "a perfect model leaves" in ln]
    assert len(warn) == 1 and warn[0].startswith("warning: ") and "swing.csv" in warn[0]
    prov = provenance(out)
    assert prov["flagged_fits"] == ["swing"] and prov["log"][0]["reliable"] is True
    ent = prov["log"][0]
    assert ent["fit_rms_rad"] > 5 * ent["expected_rms_rad"]
    # the honest sigma follows the residual: far above the white-residual covariance
    (tmp_path / "clean").mkdir()
    arm2, man2 = setup(tmp_path / "clean")
    r2 = run_cli("--logs", man2, "--arm", arm2, "--out", tmp_path / "clean.toml", "--boot", "0",
                 "--no-suggest")
    assert r2.returncode == 0 and "a perfect model leaves" not in r2.stderr, r2.stderr
    clean = provenance(tmp_path / "clean.toml")["log"][0]
    assert ent["sigma_a"] > 5 * clean["sigma_a"]


def test_poor_fit_refused_unless_accepted_then_marked(tmp_path):
    arm, man = setup(tmp_path, edit=disturbance)
    out = tmp_path / "out.toml"
    r = run_cli("--logs", man, "--arm", arm, "--out", out, "--boot", "0", "--no-suggest")
    assert_refused(r, out, "swing.csv: the fit is unreliable", "--accept-poor-fits")
    r = run_cli("--logs", man, "--arm", arm, "--out", out, "--boot", "0", "--no-suggest",
                "--accept-poor-fits")
    assert r.returncode == 0, r.stderr
    assert "UNRELIABLE" in r.stdout
    prov = provenance(out)
    assert prov["unreliable_fits"] == ["swing"] and prov["log"][0]["reliable"] is False
    # the disturbance widens the honest friction sigma beyond "determined": the inertia
    # (fixed by the static torque and G/I) is what depends on the unreliable fit here
    assert "j.inertia.iyy" in prov["poor_fit"] and "j.inertia.iyy" not in prov["identified"]
    assert prov["log"][0]["fit_rms_rad"] > 5 * prov["log"][0]["expected_rms_rad"]
    assert "UNRELIABLE" in out.read_text().split("[arm]")[0]          # in the header


# ---------------------------------------------------------------- item 11

def test_out_equal_to_arm_or_manifest_is_refused(tmp_path):
    arm, man = setup(tmp_path)
    before = arm.read_bytes()
    for out in (arm, tmp_path / "." / arm.name, man):
        r = run_cli("--logs", man, "--arm", arm, "--out", out, "--boot", "0")
        assert r.returncode == 2 and "same file as" in r.stderr, r.stderr
    link = tmp_path / "link.toml"
    link.symlink_to(arm)
    r = run_cli("--logs", man, "--arm", arm, "--out", link, "--boot", "0")
    assert r.returncode == 2 and "same file as --arm" in r.stderr, r.stderr
    r = run_cli("--logs", man, "--arm", arm, "--out", tmp_path / "swing.csv", "--boot", "0")
    assert r.returncode == 2 and "log file of 'swing'" in r.stderr, r.stderr
    assert arm.read_bytes() == before


@pytest.mark.parametrize("where", ["under_a_file", "is_a_file", "unwritable"])
def test_bad_plots_folder_is_refused_before_any_work(tmp_path, where):
    arm, man = setup(tmp_path)
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    plots = {"under_a_file": blocker / "plots", "is_a_file": blocker,
             "unwritable": Path("/proc/self/plots")}[where]
    out = tmp_path / "out.toml"
    t0 = time.perf_counter()
    r = run_cli("--logs", man, "--arm", arm, "--out", out, "--plots", plots)
    assert_refused(r, out, "--plots")
    assert time.perf_counter() - t0 < 2.0           # refused before fitting (200 boots)
    assert blocker.read_text() == "x"


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write into a read-only folder")
def test_read_only_plots_folder_is_refused(tmp_path):
    arm, man = setup(tmp_path)
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        r = run_cli("--logs", man, "--arm", arm, "--out", tmp_path / "o.toml", "--plots",
                    ro / "plots")
        assert_refused(r, tmp_path / "o.toml", "--plots", "cannot write")
    finally:
        ro.chmod(0o700)


@pytest.mark.parametrize("boot", ["-5", "1", "x"])
def test_bad_boot_counts_are_usage_errors(tmp_path, boot):
    arm, man = setup(tmp_path)
    r = run_cli("--logs", man, "--arm", arm, "--out", tmp_path / "o.toml", "--boot", boot)
    assert_refused(r, tmp_path / "o.toml", "--boot")


def test_boot_zero_writes_no_nan(tmp_path):
    arm, man = setup(tmp_path)
    out = tmp_path / "o.toml"
    r = run_cli("--logs", man, "--arm", arm, "--out", out, "--boot", "0", "--no-suggest")
    assert r.returncode == 0, r.stderr
    import re
    assert not re.search(r"\bnan\b", out.read_text().split("[arm]", 1)[1])
    assert not re.search(r"\bnan\b", r.stdout)
    assert not any(k.startswith("sigma_boot") for k in provenance(out)["log"][0])
    r = run_cli("--logs", man, "--arm", arm, "--out", out, "--boot", "2", "--no-suggest",
                "--force")                    # replacing an existing --out needs --force
    assert r.returncode == 0, r.stderr
    assert "sigma_boot_a" in provenance(out)["log"][0]


def test_jobs_must_be_positive(tmp_path):
    arm, man = setup(tmp_path)
    from derive.identification.cli import main
    err = io.StringIO()
    with contextlib.redirect_stderr(err), pytest.raises(SystemExit) as e:
        main(["--logs", str(man), "--arm", str(arm), "--out", str(tmp_path / "o.toml"),
              "--jobs", "0"])
    assert e.value.code == 2 and "--jobs" in err.getvalue()


# ---------------------------------------------------------------- item 12

def test_byte_order_mark_and_crlf_in_log_and_manifest(tmp_path):
    arm, man = setup(tmp_path)
    log = tmp_path / "swing.csv"
    text = log.read_text()
    log.write_bytes(b"\xef\xbb\xbf" + text.replace("\n", "\r\n").encode())
    man.write_bytes(b"\xef\xbb\xbf" + man.read_bytes())
    arm.write_bytes(b"\xef\xbb\xbf" + arm.read_bytes())
    out = tmp_path / "o.toml"
    r = run_cli("--logs", man, "--arm", arm, "--out", out, "--boot", "0", "--no-suggest")
    assert r.returncode == 0, r.stderr
    # a header line first (`# key = value`), with the BOM before it
    write_csv(log, {"t": np.arange(3.0)}, {"joint": "j"})
    log.write_bytes(b"\xef\xbb\xbf" + log.read_bytes())
    from derive.identification.logs import read_csv
    meta, cols, data, probs = read_csv(log)
    assert meta == {"joint": "j"} and cols == ["t"] and not probs


# ---------------------------------------------------------------- item 13

def shift_zero(meta):
    meta["zero_counts"] += CPR // 16          # 22.5 deg


def flip_direction(meta):
    meta["direction"] = -1


def test_zero_counts_off_by_22_5_deg(tmp_path):
    arm, man = setup(tmp_path, meta_edit=shift_zero)
    out = tmp_path / "o.toml"
    r = run_cli("--logs", man, "--arm", arm, "--out", out, "--boot", "0", "--no-suggest")
    assert_refused(r, out, "swing.csv: q_eq = ", "-22.5 deg", "zero_counts = 20480 looks 409")
    import re
    z = int(re.search(r"\(zero_counts = (\d+) would agree", r.stderr).group(1))
    assert abs(z - CPR // 4) <= 1, z           # the original zero, to within the grid phase
    # --accept-prior-mismatch: a warning instead; the rotated centre of mass would give an
    # inertia that is not positive definite: the consistent solve keeps the arm file valid
    # by moving what the swing does not determine, and says so
    r = run_cli("--logs", man, "--arm", arm, "--out", out, "--boot", "0", "--no-suggest",
                "--accept-prior-mismatch")
    warn = [ln for ln in r.stderr.splitlines() if "q_eq" in ln]
    assert len(warn) == 1 and warn[0].startswith("warning: ") and "zero_counts" in warn[0]
    assert r.returncode == 0, r.stderr
    from derive.armload import load_arm
    load_arm(out)                                   # a valid arm file
    prov = provenance(out)
    assert prov["adjusted_for_consistency"], prov
    assert "adjusted for physical consistency" in r.stdout


def test_accept_prior_mismatch_records_it(tmp_path):
    """A small offset (12 deg) on a link whose COM sits on the axis line of symmetry."""
    def small_shift(meta):
        meta["zero_counts"] += round(CPR * 12 / 360)
    arm, man = setup(tmp_path, meta_edit=small_shift)
    arm.write_text(arm.read_text().replace("ixx = 0.01,", "ixx = 0.2,"))
    out = tmp_path / "o.toml"
    r = run_cli("--logs", man, "--arm", arm, "--out", out, "--boot", "0", "--no-suggest")
    assert_refused(r, out, "off by -12.0 deg")
    r = run_cli("--logs", man, "--arm", arm, "--out", out, "--boot", "0", "--no-suggest",
                "--accept-prior-mismatch")
    assert r.returncode == 0, r.stderr
    assert "warning: " in r.stderr and len(provenance(out)["prior_mismatch"]) == 1


def test_direction_reversed(tmp_path):
    arm, man = setup(tmp_path, meta_edit=flip_direction)
    r = run_cli("--logs", man, "--arm", arm, "--out", tmp_path / "o.toml", "--boot", "0")
    assert_refused(r, tmp_path / "o.toml", "mirror image", "direction", "axis")


def test_axis_sign_of_the_prior_reversed(tmp_path):
    arm, man = setup(tmp_path, axis="[0.0, 1.0, 0.0]")
    r = run_cli("--logs", man, "--arm", arm, "--out", tmp_path / "o.toml", "--boot", "0")
    assert_refused(r, tmp_path / "o.toml", "mirror image", "sign of joint 'j''s axis")


def test_static_torque_of_the_wrong_sign(tmp_path):
    arm, man = setup(tmp_path, scale=dict(SCALE, torque=-4.905))
    r = run_cli("--logs", man, "--arm", arm, "--out", tmp_path / "o.toml", "--boot", "0")
    assert_refused(r, tmp_path / "o.toml", "scale.torque = -4.905", "opposite sign")


def test_ieff_far_from_the_prior(tmp_path):
    arm, man = setup(tmp_path, scale=dict(SCALE, torque=4.905 * 33))
    r = run_cli("--logs", man, "--arm", arm, "--out", tmp_path / "o.toml", "--boot", "0")
    assert_refused(r, tmp_path / "o.toml", "Ieff = ", "x the prior's", "likely cause")


def test_consistent_campaign_has_no_mismatch():
    """The example campaign (perturbed masses, same geometry) agrees with its prior."""
    from derive.armload import load_arm
    from derive.identification.campaign import fit_all
    from derive.identification.diagnostics import prior_mismatches
    from derive.identification.logs import load_campaign
    root = Path(__file__).resolve().parents[1]
    prior = load_arm(root / "arms/tachi_dd3.toml")
    camp = load_campaign(root / "logs/examples/campaign.toml", prior)
    camp.logs = [lg for lg in camp.logs if lg.kind == "free"][:3]
    fits = fit_all(camp, n_boot=0, jobs=1)
    assert prior_mismatches(prior, camp, fits) == []
    assert all(f.reliable and not f.outliers for f in fits.values())
