"""Bad logs and bad metadata: one clear line per problem naming the file, exit 2, no output."""
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from derive.identification.synthetic_logs import SwingSpec, generate, write_csv
from derive.identification.pendulum import PENDULUM_TOML

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable


def run_process(*args):
    return subprocess.run([PY, "-m", "derive.identification", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


def run_cli(*args):
    """In-process run of the CLI entry point (an exception escaping main fails the test)."""
    import contextlib
    import io
    import types
    from derive.identification.cli import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main([str(a) for a in args] + ["--jobs", "1"])
        except SystemExit as e:
            rc = e.code
    return types.SimpleNamespace(returncode=rc, stdout=out.getvalue(), stderr=err.getvalue())


def pendulum_file(tmp_path, dv=0.0497, cr=0.02485):
    p = tmp_path / "pendulum.toml"
    p.write_text(PENDULUM_TOML.format(dv=dv, cr=cr))
    return p


def manifest(tmp_path, entries, name="campaign.toml"):
    from derive.armwrite import _val
    lines = ["[campaign]", 'name = "t"', ""]
    for e in entries:
        lines.append("[[log]]")
        lines += [f"{k} = {_val(v)}" for k, v in e.items()]
        lines.append("")
    p = tmp_path / name
    p.write_text("\n".join(lines))
    return p


def good_log(tmp_path, name="good", **kw):
    from derive.identification.pendulum import pendulum_arm
    spec = SwingSpec("j", {}, **{**dict(duration=8, rate=200, counts_per_rev=4096, seed=1), **kw})
    cols, meta, truth = generate(pendulum_arm(), spec)
    write_csv(tmp_path / f"{name}.csv", cols)
    meta["file"] = f"{name}.csv"
    meta["name"] = name
    return meta, cols, truth


SCALE = {"method": "static_torque", "torque": 4.905, "angle": 0.0, "sigma": 0.02}


def expect_fail(tmp_path, entries, *needles, out_exists=False):
    arm = pendulum_file(tmp_path)
    man = manifest(tmp_path, entries)
    out = tmp_path / "out.toml"
    if out_exists:
        out.write_text("# previous\n")
    r = run_cli("--logs", man, "--arm", arm, "--out", out)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert lines and all(ln.startswith("error: ") for ln in lines), r.stderr
    for nd in needles:
        assert nd in r.stderr, r.stderr
    if out_exists:
        assert out.read_text() == "# previous\n"
    else:
        assert not out.exists()
    assert not list(tmp_path.glob(".out.toml*"))
    return r.stderr


def test_good_log_passes(tmp_path):
    meta, _, _ = good_log(tmp_path)
    meta["scale"] = SCALE
    arm = pendulum_file(tmp_path)
    man = manifest(tmp_path, [meta])
    out = tmp_path / "out.toml"
    r = run_cli("--logs", man, "--arm", arm, "--out", out, "--no-suggest", "--boot", "20")
    assert r.returncode == 0, r.stderr
    assert out.exists() and "j.viscous_friction" in r.stdout


def _rewrite(tmp_path, name, cols, header=None):
    write_csv(tmp_path / f"{name}.csv", cols, header)


def test_nan_value(tmp_path):
    meta, cols, _ = good_log(tmp_path)
    q = cols["counts"].astype(float)
    q[300] = np.nan
    cols["counts"] = q
    (tmp_path / "good.csv").write_text(
        "t,counts\n" + "\n".join(f"{t},{'nan' if np.isnan(c) else int(c)}"
                                 for t, c in zip(cols["t"], q)) + "\n")
    meta["scale"] = SCALE
    expect_fail(tmp_path, [meta], "good.csv", "NaN")


def test_time_not_monotonic(tmp_path):
    meta, cols, _ = good_log(tmp_path)
    cols["t"] = cols["t"].copy()
    cols["t"][100], cols["t"][101] = cols["t"][101], cols["t"][100]
    _rewrite(tmp_path, "good", cols)
    meta["scale"] = SCALE
    expect_fail(tmp_path, [meta], "good.csv", "time does not increase")


def test_missing_column(tmp_path):
    meta, cols, _ = good_log(tmp_path)
    _rewrite(tmp_path, "good", {"time_ms": cols["t"] * 1000, "counts": cols["counts"]})
    meta["scale"] = SCALE
    expect_fail(tmp_path, [meta], "good.csv", "missing column 't'", out_exists=True)


def test_too_few_half_cycles(tmp_path):
    meta, _, _ = good_log(tmp_path, duration=1.2)
    meta["scale"] = SCALE
    expect_fail(tmp_path, [meta], "good.csv", "too few half-cycles", "need >= 3")


def test_overdamped(tmp_path):
    from derive.identification.pendulum import pendulum_arm
    arm = pendulum_arm(8.0, 0.0)        # zeta = 8 / (2 * 3.14) > 1
    spec = SwingSpec("j", {}, duration=8, rate=200, counts_per_rev=4096, seed=1)
    cols, meta, _ = generate(arm, spec)
    write_csv(tmp_path / "od.csv", cols)
    meta.update(file="od.csv", scale=SCALE)
    expect_fail(tmp_path, [meta], "od.csv", "overdamped")


def test_no_oscillation(tmp_path):
    meta, cols, _ = good_log(tmp_path)
    cols["counts"] = np.full_like(cols["counts"], cols["counts"][0])
    _rewrite(tmp_path, "good", cols)
    meta["scale"] = SCALE
    expect_fail(tmp_path, [meta], "good.csv", "no oscillation")


def test_encoder_wraps(tmp_path):
    meta, _, _ = good_log(tmp_path, wrap=True, zero_counts=0, amplitude=0.3)
    meta["scale"] = SCALE
    # the pendulum hangs at -pi/2: counts from 0 wrap to 4095 around -pi/2? shift the zero
    # so the swing crosses the counter's zero
    from derive.identification.pendulum import pendulum_arm
    spec = SwingSpec("j", {}, duration=8, rate=200, counts_per_rev=4096, seed=1, wrap=True,
                     zero_counts=1024)     # q = -pi/2 -> counts 0
    cols, m2, _ = generate(pendulum_arm(), spec)
    write_csv(tmp_path / "good.csv", cols)
    meta.update(zero_counts=1024)
    expect_fail(tmp_path, [meta], "good.csv", "saturated log", "wraps")


def test_clipped_angle(tmp_path):
    meta, cols, _ = good_log(tmp_path)
    c = cols["counts"].copy()
    lim = np.percentile(c, 90)
    cols["counts"] = np.minimum(c, int(lim))
    _rewrite(tmp_path, "good", cols)
    meta["scale"] = SCALE
    expect_fail(tmp_path, [meta], "good.csv", "saturated log", "clipped")


def test_scale_missing_refuses_absolute(tmp_path):
    meta, _, _ = good_log(tmp_path)
    err = expect_fail(tmp_path, [meta], "scale is missing", "refused")
    assert "campaign.toml" in err


def test_scale_incomplete(tmp_path):
    meta, _, _ = good_log(tmp_path)
    meta["scale"] = {"method": "static_torque", "angle": 0.0}
    expect_fail(tmp_path, [meta], "good.csv", "scale is missing", "scale.torque")


def test_metadata_contradicts_header(tmp_path):
    meta, cols, _ = good_log(tmp_path)
    write_csv(tmp_path / "good.csv", cols, {"counts_per_rev": 8192})
    meta["scale"] = SCALE
    expect_fail(tmp_path, [meta], "good.csv", "contradicts itself", "counts_per_rev")


def test_metadata_units_without_column(tmp_path):
    meta, cols, _ = good_log(tmp_path)
    _rewrite(tmp_path, "good", {"t": cols["t"], "q": cols["counts"] * (2 * math.pi / 4096)})
    meta["scale"] = SCALE
    expect_fail(tmp_path, [meta], "good.csv", "units = 'counts' but no 'counts' column")


def test_metadata_sample_rate_and_spring_contradiction(tmp_path):
    meta, _, _ = good_log(tmp_path)
    meta["sample_rate"] = 500.0
    meta["scale"] = {"method": "virtual_spring", "stiffness": 10.0}
    err = expect_fail(tmp_path, [meta], "good.csv", "sample_rate = 500.0 Hz",
                      "scale.method = 'virtual_spring' but kind = 'free'")
    assert len(err.strip().splitlines()) >= 2


def test_bad_prior_arm_file(tmp_path):
    meta, _, _ = good_log(tmp_path)
    man = manifest(tmp_path, [meta])
    bad = tmp_path / "bad.toml"
    bad.write_text("[arm]\nname = 'x'\n")
    r = run_cli("--logs", man, "--arm", bad, "--out", tmp_path / "o.toml")
    assert r.returncode == 2 and "Traceback" not in r.stderr and "bad.toml" in r.stderr
    assert not (tmp_path / "o.toml").exists()


def test_real_process_bad_log_exit_2(tmp_path):
    meta, cols, _ = good_log(tmp_path)
    cols["t"] = cols["t"][::-1].copy()
    _rewrite(tmp_path, "good", cols)
    meta["scale"] = SCALE
    man = manifest(tmp_path, [meta])
    r = run_process("--logs", man, "--arm", pendulum_file(tmp_path), "--out", tmp_path / "o.toml")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "good.csv: column t, row " in r.stderr and "time does not increase" in r.stderr
    assert not (tmp_path / "o.toml").exists()


def test_usage_error_exit_2(tmp_path):
    r = run_process("--logs", "x.toml")
    assert r.returncode == 2 and "Traceback" not in r.stderr and "--arm" in r.stderr


def test_truncated_last_row(tmp_path):
    """A log cut off mid-row (no final newline) is refused, not fitted."""
    meta, _, _ = good_log(tmp_path)
    meta["scale"] = SCALE
    p = tmp_path / "good.csv"
    text = p.read_text()
    p.write_text(text[:len(text) - 4])          # drop the end of the last row and the newline
    expect_fail(tmp_path, [meta], "good.csv", "truncated")


def test_output_file_mode_name_and_folder(tmp_path):
    import os
    import stat
    meta, _, _ = good_log(tmp_path)
    meta["scale"] = SCALE
    arm = pendulum_file(tmp_path)
    man = manifest(tmp_path, [meta])
    out = tmp_path / "my_pendulum.toml"
    r = run_cli("--logs", man, "--arm", arm, "--out", out, "--boot", "20", "--no-suggest")
    assert r.returncode == 0, r.stderr
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(out.stat().st_mode) == 0o666 & ~umask
    from derive.armload import load_arm
    assert load_arm(out).name == "my_pendulum"      # its own module, not the prior's
    r = run_cli("--logs", man, "--arm", arm, "--out", tmp_path / "nope" / "x.toml")
    assert r.returncode == 2 and "does not exist" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "nope").exists()
