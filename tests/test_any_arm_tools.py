"""Tools for any arm (cheap checks): `make derive NAME=`, the counts_per_rev warning,
`embedded/run.py --arm` and `make-examples --prior` on arms they cannot serve (the UR5 and a
2-joint arm: one line, exit 2, nothing written), the simulator's Push and Twist, and the
progress lines of long simulations."""
from __future__ import annotations

import io
import math
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
UR5_ARM = ROOT / "tests" / "data" / "ur5_arm.toml"


@pytest.fixture
def two_joint_arm(tmp_path):
    from derive.armwrite import arm_toml
    from derive.random_arm import random_arm
    a = random_arm(np.random.default_rng(5), 2)
    p = tmp_path / "two.toml"
    p.write_text(arm_toml(a, [(j.link.mass, j.link.com, j.link.inertia, j.viscous_friction,
                               j.coulomb_friction, j.rotor_inertia) for j in a.joints]))
    return p


# ------------------------------------------------------------------ make derive NAME=
def test_make_derive_passes_name_and_tip():
    r = subprocess.run(["make", "-n", "derive", "ARM=tests/data/robots/ur5_robot.urdf",
                        "TIP=tool0", "NAME=my_ur5"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    line = [x for x in r.stdout.splitlines() if "-m derive" in x][-1]
    assert '--tip "$TIP"' in line and '--name "$NAME"' in line, line
    r = subprocess.run(["make", "-n", "derive"], cwd=ROOT, capture_output=True, text=True)
    assert "--name" not in r.stdout


# ------------------------------------------------------------------ counts_per_rev
def test_counts_per_rev_that_disagree_with_the_arm_file_warn():
    from runtime.config import EncoderMismatchWarning
    from runtime.controller import ImpedanceController
    from runtime.model import load_generated
    arm = load_generated("tachi_dd3", backend="python")
    with pytest.warns(EncoderMismatchWarning, match=r"joint 3: 8192 instead of 163840"):
        ImpedanceController(arm, counts_per_rev=[163840, 163840, 8192])
    with pytest.warns(EncoderMismatchWarning, match="joint 1: 4096"):
        ImpedanceController(arm, counts_per_rev=[4096] * 3)
    with warnings.catch_warnings():
        warnings.simplefilter("error", EncoderMismatchWarning)
        ImpedanceController(arm, counts_per_rev=list(arm.ENCODER_COUNTS_PER_REV))
        ImpedanceController(arm)


def test_the_pose_controller_warns_too(gen_urdf_robots, monkeypatch):
    from runtime.config import EncoderMismatchWarning
    from runtime.controller import ImpedanceController
    from runtime.model import load_generated
    ur5 = load_generated(gen_urdf_robots("ur5").out_dir, backend="python")
    monkeypatch.setattr(ur5, "ENCODER_COUNTS_PER_REV", (65536,) * 6)   # as an arm file would
    with pytest.warns(EncoderMismatchWarning, match="joint 1: 131072 instead of 65536"):
        ImpedanceController(ur5, space="pose", counts_per_rev=[131072] * 6, period=0.002,
                            velocity_cutoff=100, accel_cutoff=50)


def test_counts_mismatch_ignores_joints_the_arm_file_leaves_open():
    from runtime.config import counts_mismatch
    assert counts_mismatch((None, None), [131072, 131072]) is None     # a URDF: no counts
    assert counts_mismatch((65536,) * 7, [131072] * 7, "panda_dd").count("instead of") == 4
    assert "and 3 more" in counts_mismatch((65536,) * 7, [131072] * 7, "panda_dd")


# ------------------------------------------------------------------ [joint_defaults]
def test_joint_defaults_in_a_plain_arm_file(tmp_path):
    """[joint_defaults] sets a key for every joint of an arm file too; a [[joint]] entry wins;
    bad entries are named under joint_defaults."""
    from derive.armfile import ArmFileError
    from derive.armload import load_arm
    src = (ROOT / "arms" / "tachi_dd3.toml").read_text()
    lines = [x for x in src.splitlines() if not x.strip().startswith("encoder_counts_per_rev")]
    body = "\n".join(lines)
    body = body.replace('name = "elbow"', 'name = "elbow"\nencoder_counts_per_rev = 8192', 1)
    p = tmp_path / "defaults.toml"
    p.write_text(body + "\n\n[joint_defaults]\nencoder_counts_per_rev = 4096\n")
    arm = load_arm(p)
    assert [j.encoder_counts_per_rev for j in arm.joints] == [4096, 4096, 8192]
    p.write_text(body + "\n\n[joint_defaults]\ntorque_limt = 3\nviscous_friction = -1\n")
    with pytest.raises(ArmFileError) as e:
        load_arm(p)
    msg = "\n".join(e.value.problems)
    assert "joint_defaults.torque_limt: unknown key (did you mean 'torque_limit'?" in msg
    assert "joint_defaults.viscous_friction: must be >= 0" in msg
    assert "joint[" not in msg                 # reported once, under its own key


# ------------------------------------------------------------------ embedded --arm
def _embedded_main():
    sys.path.insert(0, str(ROOT / "embedded"))
    try:
        import run as embedded_run      # embedded/run.py
    finally:
        sys.path.pop(0)
    return embedded_run


@pytest.mark.parametrize("which", ["ur5", "two"])
def test_embedded_refuses_an_arm_the_golden_trace_cannot_drive(which, two_joint_arm, tmp_path,
                                                               capsys):
    er = _embedded_main()
    arm = UR5_ARM if which == "ur5" else two_joint_arm
    build, out = tmp_path / "build", tmp_path / "res" / "results.md"
    before = sorted(p.name for p in tmp_path.iterdir())
    rc = er.main(["--arm", str(arm), "--build", str(build), "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert f"this arm has {6 if which == 'ur5' else 2} joints" in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == before      # nothing written


def test_embedded_names_the_overlay_fix_for_missing_encoder_counts(tmp_path):
    er = _embedded_main()
    src = (ROOT / "arms" / "tachi_dd3.toml").read_text()
    arm = tmp_path / "nocounts.toml"
    arm.write_text("\n".join(x for x in src.splitlines()
                             if not x.strip().startswith("encoder_counts_per_rev")) + "\n")
    why = er.check_arm(str(arm))
    assert "[joint_defaults] encoder_counts_per_rev" in why and "waist" in why, why
    assert er.check_arm(str(ROOT / "arms" / "offset_dd3.toml")) is None


def test_make_embedded_leaves_the_committed_results_alone():
    """`make embedded` writes embedded/build/; only `make embedded-results` the committed
    files (checked on the Makefile and the script's default, not by running QEMU)."""
    er = _embedded_main()
    mk = (ROOT / "Makefile").read_text()
    body = mk.split("\nembedded:", 1)[1].split("\n\n", 1)[0]
    assert "--out" not in body and "results" not in body.replace("embedded-results", "")
    res = mk.split("\nembedded-results:", 1)[1].split("\n\n", 1)[0]
    assert "--out embedded/results.md" in res
    import inspect
    assert 'os.path.join(HERE, "build", "results.md")' in inspect.getsource(er.main)


# ------------------------------------------------------------------ make-examples
@pytest.mark.parametrize("which", ["ur5", "two"])
def test_make_examples_refuses_other_arms_in_one_line(which, two_joint_arm, tmp_path, capsys):
    from derive.identification.cli import main
    arm = UR5_ARM if which == "ur5" else two_joint_arm
    out = tmp_path / "ex"
    rc = main(["make-examples", "--out", str(out), "--prior", str(arm)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "waist, shoulder, elbow" in err[0], err
    assert not out.exists()


# ------------------------------------------------------------------ Push, Twist, Wall
def test_push_window_and_ramp():
    from sim.environments import Push
    p = Push([10.0, 0.0, -2.0], t_on=1.0, t_off=2.0, ramp=0.5)
    f = lambda t: p.force(t, (0, 0, 0), (0, 0, 0), [])[0]
    assert f(0.99) == (0.0, 0.0, 0.0) and f(2.0) == (0.0, 0.0, 0.0)
    assert f(1.25) == pytest.approx((5.0, 0.0, -1.0)) and f(1.5) == pytest.approx((10, 0, -2))
    assert f(1.75) == pytest.approx((5.0, 0.0, -1.0))
    with pytest.raises(ValueError, match="3 values"):
        Push([1.0, 2.0])


def test_twist_does_the_work_of_a_moment_on_the_tool(gen_urdf_robots):
    """Virtual work: tau . qd equals m . omega, omega from finite differences of the tool's
    rotation (fk_pose), not from the Jacobian Twist uses."""
    from runtime.model import load_generated
    from sim.environments import Twist
    arm = load_generated(gen_urdf_robots("ur5").out_dir, backend="python")
    rng = np.random.default_rng(2)
    q, qd = rng.uniform(-2, 2, 6), rng.uniform(-1, 1, 6)
    m = np.array([0.3, -1.1, 0.7])
    tau = Twist(m, t_on=0.5).joint_torque(arm, 0.6, q, qd)
    h = 1e-6
    R = lambda x: np.reshape(arm.fk_pose(list(x))[3:], (3, 3))
    W = (R(q + h * qd) - R(q - h * qd)) / (2 * h) @ R(q).T
    omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
    assert np.dot(tau, qd) == pytest.approx(np.dot(m, omega), rel=1e-6)
    assert Twist(m, t_on=0.5).joint_torque(arm, 0.4, q, qd) == [0.0] * 6


def test_twist_needs_the_pose_space():
    from runtime.model import load_generated
    from sim.environments import Twist
    arm = load_generated("tachi_dd3", backend="python")
    with pytest.raises(ValueError, match="no pose space"):
        Twist([0, 0, 1]).check(arm)


def test_wall_is_a_plane():
    from sim.environments import PlanarSurface, Wall
    w = Wall(point=[0, 0, 0.3], normal=[0, 0, 1], k=1000.0)
    assert isinstance(w, PlanarSurface)
    assert w.force(0, (0, 0, 0.29), (0, 0, 0), [])[0] == pytest.approx((0, 0, 10.0))


# ------------------------------------------------------------------ progress lines
def test_progress_prints_every_few_seconds_and_is_quiet_on_request(monkeypatch):
    from sim import progress
    monkeypatch.setenv(progress.EVERY_ENV, "0.05")
    monkeypatch.delenv(progress.QUIET_ENV, raising=False)
    buf = io.StringIO()
    p = progress.Progress("sim: arm", 3.0, stream=buf)
    p(0.1)
    assert buf.getvalue() == ""                  # nothing before the first interval
    time.sleep(0.06)
    p(1.5)
    assert buf.getvalue().startswith("sim: arm 1.50 / 3.00 s simulated (50 %)"), buf.getvalue()
    assert buf.getvalue().count("\n") == 1
    monkeypatch.setenv(progress.QUIET_ENV, "1")
    buf2 = io.StringIO()
    q = progress.Progress("sim: arm", 3.0, stream=buf2)
    time.sleep(0.06)
    q(2.0)
    assert buf2.getvalue() == ""


def test_experiment_log_is_quiet_under_quiet(monkeypatch, capsys):
    from sim import progress, scenario
    monkeypatch.setenv(progress.QUIET_ENV, "1")
    scenario.log("[1] compliance ...")
    monkeypatch.delenv(progress.QUIET_ENV)
    scenario.log("[2] shown")
    assert capsys.readouterr().out == "[2] shown\n"


# ------------------------------------------------------------------ animations as video
def _tiny_animation(path):
    from sim.view import animate
    from derive.armload import load_arm
    arm = load_arm(ROOT / "arms" / "tachi_dd3.toml")
    t = np.array([0.0, 0.1, 0.2])
    Q = np.array([[0.0, 0.6, -1.2], [0.1, 0.6, -1.1], [0.2, 0.5, -1.0]])
    return animate(arm, t, Q, str(path), fps=10, size=2.0, dpi=40)


def test_animation_as_mp4(tmp_path):
    """An .mp4 path gives an H.264 video through imageio-ffmpeg's ffmpeg (the dev extra
    installs it: a missing one fails here, never skips)."""
    import imageio_ffmpeg
    p = _tiny_animation(tmp_path / "a.mp4")
    assert Path(p).read_bytes()[4:8] == b"ftyp"                  # an MP4 container
    frames, _ = imageio_ffmpeg.count_frames_and_secs(p)
    assert frames == 2                                           # 0.2 s at 10 frames/s


def test_animation_refuses_other_suffixes(tmp_path):
    with pytest.raises(ValueError, match=r"\.gif or an \.mp4"):
        _tiny_animation(tmp_path / "a.avi")
    assert not (tmp_path / "a.avi").exists()
