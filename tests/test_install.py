"""A plain (non-editable) `pip install .` gives a working tool outside the checkout.

The package is installed with `pip install --no-deps --target DIR .` (the dependencies
are the test venv's own), and every command then runs from a scratch folder with the
editable finder of the test venv removed, so nothing can fall back to the source tree:
templates must come from the wheel's package data, the output folder from --out or the
working directory, and the entry points must exist.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

# run a module or an entry point with the installed copy only
BOOT = ("import sys, runpy\n"
        "sys.meta_path[:] = [f for f in sys.meta_path if 'Editable' not in repr(f)]\n"
        "sys.path[:] = [p for p in sys.path if p.rstrip('/') != {root!r}]\n"
        "import derive\n"
        "assert derive.__file__.startswith({target!r}), derive.__file__\n"
        "sys.argv = {argv!r}\n"
        "{run}\n")


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    target = tmp_path_factory.mktemp("site")
    build = tmp_path_factory.mktemp("src")
    # build from a copy so no build/ or egg-info lands in the checkout
    src = build / "tachi"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        ".venv", ".git", "generated", "bench", "logs", "tests", "docs", "__pycache__",
        "*.egg-info", "build", ".hypothesis", ".pytest_cache"), symlinks=True)
    r = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                        "--disable-pip-version-check", "--target", str(target), str(src)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    return target


def run(installed, cwd, argv, run="runpy.run_module(sys.argv[0], run_name='__main__')"):
    code = BOOT.format(root=str(ROOT), target=str(installed), argv=argv, run=run)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(installed)
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


def test_wheel_carries_templates_and_entry_points(installed):
    tpl = installed / "derive" / "templates"
    assert sorted(p.name for p in tpl.iterdir()) == ["c", "pyext", "python", "runtime", "urdf"]
    assert (tpl / "runtime" / "step.c.j2").is_file() and not tpl.is_symlink()
    assert (tpl / "pyext" / "module.c.j2").is_file()     # the CPython extension's wrapper
    for script in ("tachi-derive", "tachi-identify"):
        assert (installed / "bin" / script).is_file(), script


def test_derive_from_any_directory_after_install(installed, tmp_path):
    shutil.copy(ROOT / "arms" / "tachi_dd3.toml", tmp_path / "my_arm.toml")
    r = run(installed, tmp_path, ["derive", "my_arm.toml", "--out", "out"])
    assert r.returncode == 0, r.stderr
    out = tmp_path / "out" / "tachi_dd3"
    man = json.loads((out / "manifest.json").read_text())
    committed = json.loads((ROOT / "generated" / "tachi_dd3" / "manifest.json").read_text())
    assert man["ops"] == committed["ops"] and man["functions"] == committed["functions"]
    # the same code as the checkout's, apart from the arm file's path in the headers,
    # which is relative to the output folder outside the checkout (no absolute path)
    for name in ("tachi_dd3.py", "tachi_dd3.c", "tachi_dd3_step.c"):
        text = (out / name).read_text()
        assert str(tmp_path) not in text, name
        a = text.replace("../../my_arm.toml", "@")
        b = (ROOT / "generated" / "tachi_dd3" / name).read_text().replace(
            "arms/tachi_dd3.toml", "@")
        assert a == b, name
    # --check through the console script's entry point, and the default output folder
    r = run(installed, tmp_path, ["tachi-derive", "my_arm.toml", "--check", "--out", "out"],
            run="from derive.__main__ import main; sys.exit(main())")
    assert r.returncode == 0 and "matches a fresh regeneration" in r.stderr + r.stdout, r.stderr
    r = run(installed, tmp_path, ["derive", "my_arm.toml", "--quiet"])
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "generated" / "tachi_dd3" / "tachi_dd3.py").is_file()


def test_runtime_runs_the_installed_output(installed, tmp_path):
    shutil.copy(ROOT / "arms" / "tachi_dd3.toml", tmp_path / "a.toml")
    assert run(installed, tmp_path, ["derive", "a.toml", "--quiet"]).returncode == 0
    code = ("from runtime.model import load_generated\n"
            "import runtime; assert runtime.__file__.startswith(%r)\n"
            "arm = load_generated('tachi_dd3')\n"
            "tau = arm.impedance_torque_cartesian([0.1, 0.6, -1.2], [0]*3, [0]*3,"
            " arm.fk_cartesian([0.1, 0.6, -1.2]), [0]*3, [0]*3, [2,0,0,0,2,0,0,0,2],"
            " [30,0,0,0,30,0,0,0,30], [300,0,0,0,300,0,0,0,300])\n"
            "g = arm.gravity([0.1, 0.6, -1.2])\n"
            "assert max(abs(t - x) for t, x in zip(tau, g)) < 1e-9, (tau, g)\n"
            "print('ok')" % str(installed))
    r = run(installed, tmp_path, ["x"], run=code)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


def test_identify_entry_point_after_install(installed, tmp_path):
    r = run(installed, tmp_path, ["tachi-identify", "--help"],
            run="from derive.identification.cli import main; sys.exit(main())")
    assert r.returncode == 0 and "--logs" in r.stdout, r.stderr
