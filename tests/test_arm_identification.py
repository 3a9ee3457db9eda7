"""Whole-arm identification: URDF limits, base parameters, excitation design, excitation
logs and the fit (derive/identification/base_params, excitation, arm_logs, arm_fit)."""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from derive.armfile import ArmFileError, load_arm, parse_arm
from derive.urdf_import import resolved_arm_text

ROOT = Path(__file__).resolve().parent.parent
ROBOTS = ROOT / "tests" / "data" / "robots"


# ---------------------------------------------------------------- limits
def test_urdf_limits_are_imported_and_round_trip(tmp_path):
    arm = load_arm(ROBOTS / "panda.urdf", tip="panda_hand_tcp")
    assert arm.joints[0].position_limits == (-2.8973, 2.8973)
    assert arm.joints[3].position_limits == (-3.0718, -0.0698)
    assert arm.joints[0].velocity_limit == 2.175
    p = tmp_path / "panda.toml"
    p.write_text(resolved_arm_text(arm))
    back = load_arm(p)
    assert [j.position_limits for j in back.joints] == [j.position_limits for j in arm.joints]
    assert [j.velocity_limit for j in back.joints] == [j.velocity_limit for j in arm.joints]


def test_bad_limits_are_refused():
    import tomllib
    data = tomllib.loads((ROOT / "arms" / "tachi_dd3.toml").read_text())
    data["joint"][1]["position_limits"] = [1.0, -1.0]
    with pytest.raises(ArmFileError, match=r"joint\[1\]\.position_limits: lower must be < upper"):
        parse_arm(data, "x.toml")
    data["joint"][1]["position_limits"] = [-1.0, 1.0]
    data["joint"][1]["velocity_limit"] = -2.0
    with pytest.raises(ArmFileError, match=r"joint\[1\]\.velocity_limit: must be > 0"):
        parse_arm(data, "x.toml")
