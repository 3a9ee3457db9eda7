"""sim.view (the arm drawn in 3-D) and derive.frames (the numeric frames it draws)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from derive.armload import load_arm
from derive.frames import tool_point
from derive.inertia import six
from runtime.model import load_generated
from sim import view

ROOT = Path(__file__).resolve().parent.parent
TACHI = ROOT / "arms" / "tachi_dd3.toml"
UR5 = ROOT / "tests" / "data" / "robots" / "ur5_robot.urdf"


def test_tool_point_is_the_generated_forward_kinematics():
    arm, gen = load_arm(TACHI), load_generated("tachi_dd3")
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(-3, 3, 3)
        np.testing.assert_allclose(tool_point(arm, q), gen.fk_cartesian(list(q)), atol=1e-12)


def test_inertia_box_recovers_a_box():
    m, (a, b, c) = 2.0, (0.1, 0.4, 0.25)          # full edge lengths, m
    I = np.diag([m / 12 * (b * b + c * c), m / 12 * (a * a + c * c), m / 12 * (a * a + b * b)])
    Q, _ = np.linalg.qr(np.random.default_rng(1).normal(size=(3, 3)))
    R, half = view.inertia_box(m, six(Q @ I @ Q.T))
    got = sorted(2 * half)
    np.testing.assert_allclose(got, sorted((a, b, c)), rtol=1e-9)


@pytest.mark.parametrize("arm_path, tip, q", [(TACHI, None, [0.3, 0.6, -1.3]),
                                              (UR5, "tool0", [0, -1.2, 1.5, -1.9, -1.57, 0])])
def test_render_writes_a_picture(tmp_path, arm_path, tip, q):
    arm = load_arm(arm_path, tip=tip)
    out = view.render(arm, q, tmp_path / "pose.png", scene=[view.Ball((0.5, 0, 0.3), 0.03)])
    im = Image.open(out)
    assert im.size[0] > 200 and im.size[1] > 200
    px = np.asarray(im.convert("RGB"), float)
    assert px.std() > 10                            # not a blank canvas


def test_animate_writes_one_frame_per_step(tmp_path):
    arm = load_arm(TACHI)
    t = np.linspace(0.0, 0.5, 51)
    Q = np.column_stack([t, 0.6 + 0 * t, -1.3 + t])
    out = view.animate(arm, t, Q, tmp_path / "a.gif", fps=10,
                       scene=lambda k: [view.Arrow((0.5, 0, 0.3), (10.0, 0, 0))])
    assert Image.open(out).n_frames == 5


def test_cli_pose_and_errors(tmp_path):
    def run(*args):
        return subprocess.run([sys.executable, "-m", "sim.view", *map(str, args)], cwd=ROOT,
                              capture_output=True, text=True)
    ok = run(TACHI, "--q", 0.1, 0.5, -1.0, "--out", tmp_path / "p.png")
    assert ok.returncode == 0 and (tmp_path / "p.png").is_file()
    bad = run(TACHI, "--q", 0.1, "--out", tmp_path / "q.png")
    assert bad.returncode == 2 and "has 3 joints, got 1" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1 and "Traceback" not in bad.stderr
    missing = run(tmp_path / "nope.toml")
    assert missing.returncode == 2 and "nope.toml" in missing.stderr
    assert "Traceback" not in missing.stderr
