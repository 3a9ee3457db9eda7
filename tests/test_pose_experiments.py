"""The pose-space and friction experiments (8-11, sim/exp_pose.py, exp_pose_collision.py,
exp_friction.py) against their committed results (docs/results.json, written by `make
experiments`): the qualitative claims, recomputed from the numbers (not the runs' own pass
flags). The runs themselves are too long for the unit tests."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
EXP = json.loads((ROOT / "docs" / "results.json").read_text())["experiments"]


@pytest.mark.parametrize("arm", ["ur5", "panda"])
def test_fig4_in_6d_compliance_stiffness_return_and_hold(arm):
    a = EXP["8_pose_compliance"]["arms"][arm]
    assert a["fault"] == 0 and not a["diverged"]
    assert set(a["compliance_ratio"]) == {"x", "y", "z", "rx", "ry", "rz"}
    for ax, v in a["compliance_ratio"].items():
        assert abs(v - 1.0) < 0.02, (arm, ax, v)            # F/K and tau/K within 2 %
    K = np.asarray(a["K_recovered"])
    Kc = np.asarray(a["K_commanded_diag"])
    assert K.shape == (6, 6)
    assert np.abs(np.diag(K) / Kc - 1.0).max() < 0.03      # the recovered diagonal
    off = np.abs(K - np.diag(np.diag(K))) / np.sqrt(np.outer(Kc, Kc))
    assert off.max() < 0.1 and off.max() == pytest.approx(a["K_recovered_offdiag_max_rel"])
    assert max(a["return_mm"].values()) < 0.1 and max(a["return_deg"].values()) < 0.05
    h = a["hold"]
    # the whole 10 s hold from the brake release (the start-up of a real arm, sim/brakes.py)
    assert h["fault"] == 0 and h["joint_drift_deg"] < 0.5 and h["hold_from_release_s"] == 10.0
    assert h["brakes_settled"] and h["brake_residual_max_Nm"] < 0.01 and h["brake_release_s"] < 0.1
    assert h["free_start_joint_drift_deg"] > h["joint_drift_deg"]   # what the brakes remove
    assert EXP["8_pose_compliance"]["hold_s"] == 10.0


def test_fig8_at_the_tool_apparent_mass_and_smaller_M_smaller_impact():
    cs = EXP["9_pose_collision"]["cases"]
    for a in "xyz":
        for r in ("0.75", "0.5"):
            c = cs[f"{a}/r={r}"]
            assert c["fault"] == 0 and abs(c["M_apparent_kg"] / c["M_expected_kg"] - 1) < 0.15, (a, r)
        peaks = [cs[f"{a}/r={r}"]["peak_force_N"] for r in ("0.5", "0.75", "1")]
        assert peaks == sorted(peaks) and peaks[0] < peaks[-1], (a, peaks)
        # a smaller commanded M gives a smaller apparent mass, down to r = 0.25
        m = [cs[f"{a}/r={r}"]["M_apparent_kg"] for r in ("0.25", "0.5", "0.75", "1")]
        assert m == sorted(m), (a, m)


def test_fig8_at_the_tool_the_lag_sets_the_limit_at_a_quarter_of_lambda():
    """r = 0.25: the error of the apparent mass falls with the modelled loop delay (a faster
    acceleration filter, then no compute delay), the runs' own setting first."""
    lag = EXP["9_pose_collision"]["lag"]
    cs = EXP["9_pose_collision"]["cases"]
    rows = sorted(lag.values(), key=lambda v: -v["loop_delay_ms"])
    assert len(rows) == 5 and rows[0]["accel_cutoff_hz"] == 50.0
    for a in "xyz":
        assert rows[0]["rel_error"][a] == cs[f"{a}/r=0.25"]["rel_error"] > 0.15
        errs = [v["rel_error"][a] for v in rows]
        assert errs == sorted(errs, reverse=True) and errs[-1] < 0.1, (a, errs)


def test_panda_null_space_push_moves_the_elbow_not_the_tool():
    e = EXP["10_pose_nullspace"]
    p, post, nop = e["elbow_push"], e["posture_target"], e["posture_target_without_projector"]
    assert p["fault"] == 0 and p["elbow_deg"] > 2.0
    assert p["tool_mm"] < 1.0 and p["tool_deg"] < 0.5
    assert post["joint_motion_deg"] > 2.0 and post["tool_mm"] < 1.0
    assert nop["tool_mm"] > 3.0 * post["tool_mm"]          # the projector is what keeps it


def test_friction_on_a_stick_slip_plant():
    f = EXP["11_friction"]
    z, u = f["z1_hold"], f["ur5_push"]
    assert f["hold_s"] == 10.0 and set(z) == set(u) == {"model", "sign", "none", "hybrid"}
    rec = f["recommended"]
    # the recommended law meets the targets: the Z1 holds (the whole 10 s from the
    # brake release), the UR5 push gives F/K within 5 % and the estimate reads it within 0.5 N
    assert z[rec]["tool_max_mm"] < 0.5 and z[rec]["fault"] == 0 and z[rec]["brakes_settled"]
    assert abs(u[rec]["compliance_ratio"] - 1.0) < 0.05
    assert abs(u[rec]["estimate_N"] - f["push"]["F"]) < 0.5
    # without compensation the static friction holds the tool short of F/K: the band
    assert u["none"]["compliance_ratio"] < 0.6
    band = f["ur5_friction_band_x_N"]
    assert 1.0 < band < f["push"]["F"]
    # at rest after the push the model's own term reads its sign flips as force; the
    # consistent one not
    assert u[rec]["estimate_after_release_max_N"] < 0.5 * u["model"]["estimate_after_release_max_N"]
