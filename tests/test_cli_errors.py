"""CLI failures other than arm-file validation: clear message, exit code, no traceback."""
import os
import subprocess
import sys

import pytest

from derive.generate import ROOT

ARM = str(ROOT / "arms" / "tachi_dd3.toml")


def _run(*args):
    return subprocess.run([sys.executable, "-m", "derive", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


def test_output_root_that_is_a_file(tmp_path):
    blocker = tmp_path / "out"
    blocker.write_text("not a directory")
    r = _run(ARM, "--out", str(blocker), "--force")
    assert r.returncode == 2, r.stderr
    assert "cannot write the generated files" in r.stderr and str(blocker) in r.stderr
    assert "Traceback" not in r.stderr
    assert blocker.read_text() == "not a directory"


def test_unknown_option_is_a_usage_error():
    r = _run(ARM, "--c-route", "fortran")
    assert r.returncode == 2 and "invalid choice" in r.stderr and "Traceback" not in r.stderr


def test_same_arm_name_from_another_file_is_refused(tmp_path):
    """A copy of the default arm that keeps [arm] name must not overwrite its code."""
    out = tmp_path / "gen"
    assert _run(ARM, "--out", str(out)).returncode == 0
    before = {p.name: p.read_bytes() for p in (out / "tachi_dd3").iterdir() if p.is_file()}
    copy = tmp_path / "my_arm.toml"
    copy.write_text((ROOT / "arms" / "tachi_dd3.toml").read_text().replace(
        "mass = 1.8", "mass = 2.2"))
    r = _run(str(copy), "--out", str(out))
    assert r.returncode == 2 and "[arm] name" in r.stderr and "--replace" in r.stderr
    assert "Traceback" not in r.stderr
    assert {p.name: p.read_bytes() for p in (out / "tachi_dd3").iterdir() if p.is_file()} == before
    r = _run(str(copy), "--out", str(out), "--replace")
    assert r.returncode == 0, r.stderr
    assert (out / "tachi_dd3" / "tachi_dd3.py").read_bytes() != before["tachi_dd3.py"]


def test_module_names_that_would_shadow_python_are_refused(tmp_path):
    for bad in ("math", "for", "json"):
        p = tmp_path / f"{bad}.toml"
        p.write_text((ROOT / "arms" / "tachi_dd3.toml").read_text().replace(
            'name = "tachi_dd3"', f'name = "{bad}"'))
        r = _run(str(p), "--out", str(tmp_path / "gen"))
        assert r.returncode == 2 and "arm.name" in r.stderr and "Traceback" not in r.stderr


def test_missing_encoder_counts_is_explained(tmp_path):
    text = (ROOT / "arms" / "tachi_dd3.toml").read_text()
    text = text.replace("encoder_counts_per_rev = 163840\n", "", 1)
    p = tmp_path / "no_enc.toml"
    p.write_text(text.replace('name = "tachi_dd3"', 'name = "no_enc"'))
    r = _run(str(p), "--out", str(tmp_path / "gen"))
    assert r.returncode == 0, r.stderr
    assert "no C control step" in r.stdout and "waist" in r.stdout
    assert not (tmp_path / "gen" / "no_enc" / "no_enc_step.c").exists()


def test_typo_hint_and_joint_name_in_messages(tmp_path):
    p = tmp_path / "typo.toml"
    p.write_text((ROOT / "arms" / "tachi_dd3.toml").read_text().replace(
        'name = "tachi_dd3"', 'name = "typo"').replace("mass = 1.8", "mas = 1.8"))
    r = _run(str(p), "--out", str(tmp_path / "gen"))
    assert r.returncode == 2
    assert "joint[2].link.mas: unknown key (did you mean 'mass'?" in r.stderr
    assert "(joint 'elbow')" in r.stderr and "Traceback" not in r.stderr


def test_unit_mistakes_are_warned_about(tmp_path):
    """Valid but implausible in SI units (mm for m, mm/s^2 for m/s^2): a warning, not an error."""
    p = tmp_path / "mm.toml"
    p.write_text((ROOT / "arms" / "tachi_dd3.toml").read_text()
                 .replace('name = "tachi_dd3"', 'name = "mm_arm"')
                 .replace("origin_xyz = [0.4, 0.0, 0.0]", "origin_xyz = [400.0, 0.0, 0.0]")
                 .replace("gravity = [0.0, 0.0, -9.81]", "gravity = [0.0, 0.0, -9810.0]"))
    r = _run(str(p), "--out", str(tmp_path / "gen"))
    assert r.returncode == 0, r.stderr
    assert "warning:" in r.stderr and "arm.gravity" in r.stderr and "9810" in r.stderr
    assert "joint[2].origin_xyz" in r.stderr and "not mm" in r.stderr
    r = _run(ARM, "--out", str(tmp_path / "gen2"))
    assert "warning" not in r.stderr            # the example arm is plausible


@pytest.mark.parametrize("module, missing", [("derive", "casadi"), ("derive", "numpy"),
                                             ("derive.identification", "numpy")])
def test_a_python_without_the_dependencies_gets_one_line(tmp_path, module, missing):
    """Run under an interpreter that lacks a core dependency (shadowed here by a package that
    fails to import), the CLIs say which interpreter to use in one line, exit 2."""
    fake = tmp_path / "site" / missing
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text(
        f"raise ModuleNotFoundError('No module named {missing}', name={missing!r})\n")
    env = dict(os.environ, PYTHONPATH=str(tmp_path / "site"))
    r = subprocess.run([sys.executable, "-m", module, "arms/tachi_dd3.toml", "--out",
                        str(tmp_path / "out")], cwd=ROOT, env=env, capture_output=True,
                       text=True)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert f"has no '{missing}'" in lines[0] and ".venv/bin/python -m" in lines[0]
    assert not (tmp_path / "out").exists()
