"""Every arm-file validation rule, through the CLI (`python -m derive BAD.toml --out DIR`).

Each bad file must give exit code 2, one `error: <file>: <key>: <message>` line
naming the file and the key, no traceback, and must leave an existing output
directory byte-for-byte untouched.
"""
from __future__ import annotations

import hashlib
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
GOOD = (ROOT / "arms" / "tachi_dd3.toml").read_text()


def sub(pattern, repl, count=1):
    """A mutation of the default arm file: regex replace (must match `count` times)."""
    def mutate(text):
        new, n = re.subn(pattern, repl, text, count=count, flags=re.M)
        assert n == count, f"mutation {pattern!r} matched {n} times"
        return new
    return mutate


def append(extra):
    return lambda text: text + "\n" + extra + "\n"


# name -> (mutation, key expected in the message, words expected in the message)
CASES = {
    "missing_top_table": (sub(r"^\[end_effector\]\npoint = .*$", ""), "end_effector",
                          "missing"),
    "missing_joint_key": (sub(r"^torque_limit = 60\.0\n", ""), "joint[1].torque_limit",
                          "missing"),
    "missing_link_key": (sub(r"^com = \[0\.18, 0\.0, 0\.0\]\n", ""), "joint[1].link.com",
                         "missing"),
    "missing_inertia_component": (sub(r"izz = 0\.02, ", "", 1), "joint[2].link.inertia.izz",
                                  "missing"),
    "missing_arm_name": (sub(r'^name = "tachi_dd3"\n', ""), "arm.name", "missing"),
    "unknown_top_key": (append("[extras]\nfoo = 1"), "extras", "unknown"),
    "unknown_joint_key": (sub(r"^(torque_limit = 30\.0)$", r"\1\nstiffness = 3.0"),
                          "joint[2].stiffness", "unknown"),
    "unknown_inertia_key": (sub(r"iyz = 0\.0 \}", "iyz = 0.0, izx = 0.0 }"),
                            "joint[0].link.inertia.izx", "unknown"),
    "wrong_type_string": (sub(r"^mass = 3\.5", 'mass = "3.5"'), "joint[1].link.mass",
                          "number"),
    "wrong_type_bool": (sub(r"^viscous_friction = 0\.9", "viscous_friction = true"),
                        "joint[1].viscous_friction", "number"),
    "wrong_type_vec_len": (sub(r"^origin_xyz = \[0\.4, 0\.0, 0\.0\]", "origin_xyz = [0.4, 0.0]"),
                           "joint[2].origin_xyz", "3"),
    "wrong_type_vec_item": (sub(r"^gravity = \[0\.0, 0\.0, -9\.81\]",
                                'gravity = [0.0, "down", -9.81]'), "arm.gravity[1]", "number"),
    "wrong_type_table": (sub(r"^inertia = \{ ixx = 0\.0015.*$", "inertia = 0.02"),
                         "joint[2].link.inertia", "table"),
    "wrong_type_name": (sub(r'^name = "elbow"', 'name = "elbow joint"'), "joint[2].name",
                        "identifier"),
    "wrong_type_encoder": (sub(r"^encoder_counts_per_rev = 163840", "encoder_counts_per_rev = 1.5"),
                           "joint[0].encoder_counts_per_rev", "integer"),
    "mass_zero": (sub(r"^mass = 1\.8", "mass = 0.0"), "joint[2].link.mass", "> 0"),
    "mass_negative": (sub(r"^mass = 6\.0", "mass = -6.0"), "joint[0].link.mass", "> 0"),
    "friction_negative": (sub(r"^coulomb_friction = 0\.3", "coulomb_friction = -0.3"),
                          "joint[2].coulomb_friction", ">= 0"),
    "torque_limit_zero": (sub(r"^torque_limit = 80\.0", "torque_limit = 0"),
                          "joint[0].torque_limit", "> 0"),
    "inertia_not_pd": (sub(r"ixx = 0\.004, iyy = 0\.05, izz = 0\.05, ixy = 0\.0",
                           "ixx = 0.004, iyy = 0.05, izz = 0.05, ixy = 0.02"),
                       "joint[1].link.inertia", "positive definite"),
    "inertia_negative_moment": (sub(r"ixx = 0\.0015", "ixx = -0.0015"),
                                "joint[2].link.inertia", "positive definite"),
    "inertia_triangle": (sub(r"ixx = 0\.004, iyy = 0\.05, izz = 0\.05",
                             "ixx = 0.004, iyy = 0.05, izz = 0.2"),
                         "joint[1].link.inertia", "triangle"),
    "axis_zero": (sub(r"^axis = \[0\.0, -1\.0, 0\.0\]", "axis = [0.0, 0.0, 0.0]"),
                  "joint[1].axis", "non-zero"),
    "nan_value": (sub(r"^mass = 3\.5", "mass = nan"), "joint[1].link.mass", "finite"),
    "nan_in_vector": (sub(r"^point = \[0\.35, 0\.0, 0\.0\]", "point = [0.35, nan, 0.0]"),
                      "end_effector.point[1]", "finite"),
    "inf_value": (sub(r"^torque_limit = 30\.0", "torque_limit = inf"),
                  "joint[2].torque_limit", "finite"),
    "neg_inf_in_inertia": (sub(r"iyy = 0\.09", "iyy = -inf"), "joint[0].link.inertia.iyy",
                           "finite"),
    "bad_task_space": (sub(r'^spaces = \["cartesian", "cylindrical"\]',
                           'spaces = ["cartesian", "spherical"]'), "task.spaces", "spherical"),
    "empty_task_spaces": (sub(r'^spaces = \["cartesian", "cylindrical"\]', "spaces = []"),
                          "task.spaces", "at least one"),
    "duplicate_task_space": (sub(r'^spaces = \["cartesian", "cylindrical"\]',
                                 'spaces = ["cartesian", "cartesian"]'), "task.spaces", "twice"),
    "bad_coulomb_model": (sub(r'^coulomb_model = "sign"', 'coulomb_model = "stribeck"'),
                          "friction.coulomb_model", "stribeck"),
    "duplicate_joint_name": (sub(r'^name = "elbow"', 'name = "shoulder"'), "joint[2].name",
                             "duplicate"),
    "no_joints": (lambda t: t.replace("[[joint]]", "[[limb]]").replace("[joint.link]",
                                                                        "[limb.link]"),
                  "joint", "missing"),
}


def make_existing_output(root: Path) -> Path:
    """An output root that already holds generated code for the default arm."""
    shutil.copytree(ROOT / "generated" / "tachi_dd3", root / "tachi_dd3")
    return root


@pytest.fixture
def gen_existing_output(tmp_path):
    return make_existing_output(tmp_path / "existing_out")


@pytest.fixture(scope="module")
def gen_bad_runs(tmp_path_factory):
    """Run the CLI on every bad file of CASES (in parallel: each run is a fresh
    interpreter). case -> (bad file, out root, snapshot before, CompletedProcess)."""
    from concurrent.futures import ThreadPoolExecutor
    base = tmp_path_factory.mktemp("bad_arms")
    jobs = {}
    for case, (mutate, _, _) in CASES.items():
        bad = base / f"{case}.toml"
        bad.write_text(mutate(GOOD))
        out = make_existing_output(base / f"out_{case}")
        jobs[case] = (bad, out, snapshot(out))
    with ThreadPoolExecutor(max_workers=4) as ex:
        futs = {case: ex.submit(run_cli, bad, out) for case, (bad, out, _) in jobs.items()}
        return {case: (*jobs[case], futs[case].result()) for case in jobs}


def snapshot(root: Path) -> dict:
    return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()} | \
        {p.relative_to(root).as_posix() + "/": "dir" for p in root.rglob("*") if p.is_dir()}


def run_cli(arm_path, out_root):
    return subprocess.run([sys.executable, "-m", "derive", str(arm_path), "--out", str(out_root)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)


def check_rejected(r, arm_path, key=None, words=None):
    assert r.returncode == 2, f"exit {r.returncode}\nstdout:{r.stdout}\nstderr:{r.stderr}"
    assert "Traceback" not in r.stderr + r.stdout
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert lines and all(ln.startswith(f"error: {arm_path}: ") for ln in lines), r.stderr
    if key is not None:
        hit = [ln for ln in lines if ln.startswith(f"error: {arm_path}: {key}: ")]
        assert hit, f"no message for key {key!r}:\n{r.stderr}"
        assert any(words in ln for ln in hit), f"{words!r} not in {hit}"
    return lines


def test_default_arm_is_valid():
    """The mutations below start from a valid file (else the tests prove nothing)."""
    from derive.armload import load_arm
    arm = load_arm(ROOT / "arms" / "tachi_dd3.toml")
    assert arm.n == 3 and arm.task_spaces == ("cartesian", "cylindrical")


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_arm_file_rejected(case, gen_bad_runs):
    _, key, words = CASES[case]
    bad, out, before, r = gen_bad_runs[case]
    lines = check_rejected(r, bad, key, words)
    assert len(lines) == len(set(lines)), "duplicate messages"
    assert snapshot(out) == before, "a failed run touched the output dir"


def test_every_problem_is_reported_once(tmp_path):
    """Several problems in one file: one line each, all reported in one run."""
    text = GOOD
    for case in ("mass_zero", "axis_zero", "nan_value", "bad_task_space", "unknown_joint_key"):
        text = CASES[case][0](text)
    bad = tmp_path / "many.toml"
    bad.write_text(text)
    r = run_cli(bad, tmp_path / "out")
    lines = check_rejected(r, bad)
    for case in ("mass_zero", "axis_zero", "nan_value", "bad_task_space", "unknown_joint_key"):
        assert sum(f": {CASES[case][1]}: " in ln for ln in lines) == 1, (case, lines)
    assert len(lines) == 5, lines
    assert not (tmp_path / "out").exists()


def test_toml_syntax_error(tmp_path, gen_existing_output):
    bad = tmp_path / "syntax.toml"
    bad.write_text(GOOD.replace('name = "waist"', 'name = "waist'))
    before = snapshot(gen_existing_output)
    r = run_cli(bad, gen_existing_output)
    lines = check_rejected(r, bad)
    assert len(lines) == 1 and "TOML syntax error" in lines[0] and "line" in lines[0], lines
    assert snapshot(gen_existing_output) == before


def test_not_utf8(tmp_path, gen_existing_output):
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(GOOD.replace("representative", "repr\xe9sentative").encode("latin-1"))
    r = run_cli(bad, gen_existing_output)
    lines = check_rejected(r, bad)
    assert "UTF-8" in lines[0]


def test_missing_file(tmp_path, gen_existing_output):
    missing = tmp_path / "does_not_exist.toml"
    before = snapshot(gen_existing_output)
    r = run_cli(missing, gen_existing_output)
    lines = check_rejected(r, missing)
    assert "cannot read" in lines[0]
    assert snapshot(gen_existing_output) == before


def test_directory_instead_of_file(tmp_path, gen_existing_output):
    r = run_cli(tmp_path, gen_existing_output)
    check_rejected(r, tmp_path)
