"""CLI failures other than arm-file validation: clear message, exit code, no traceback."""
import subprocess
import sys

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
