"""The paper's experiments, short version (`python -m sim.experiments --fast`), with the
pass criteria of the simulation phase.  Each experiment runs once per session (module fixture)."""
from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from sim import experiments as E
from sim import runner
from sim.exp_collision import COLLISION
from sim.exp_surface import SURFACE


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    return str(tmp_path_factory.mktemp("experiments"))


@pytest.fixture(scope="module")
def compliance(out):
    return E.EXPERIMENTS["1"].run(out, fast=True)


@pytest.fixture(scope="module")
def estimation(out):
    return E.EXPERIMENTS["4"].run(out, fast=True)


@pytest.fixture(scope="module")
def collision(out):
    return E.EXPERIMENTS["3"].run(out, fast=True)


@pytest.fixture(scope="module")
def surface(out):
    return E.EXPERIMENTS["2"].run(out, fast=True)


@pytest.fixture(scope="module")
def impedance(out):
    return E.EXPERIMENTS["6"].run(out, fast=True)


@pytest.fixture(scope="module")
def stability(out):
    return E.EXPERIMENTS["5"].run(out, fast=True, workers=2)


def _png_ok(path):
    assert os.path.isfile(path), path
    with open(path, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    assert 20_000 < os.path.getsize(path) < 200_000     # small enough for docs/figures/


# ----------------------------------------------------------------------------- 1
def test_compliance_slope_within_2pct_of_K_on_each_axis(compliance):
    for name, a in compliance["axes"].items():
        assert abs(a["slope_rel_error"]) < 0.02, (name, a["slope_N_per_m"], a["K"])
        # the push really displaced the tool ~3 cm and produced the matching force
        assert 0.025 < a["max_displacement_m"] < 0.035
        assert a["max_force_N"] == pytest.approx(a["K"] * a["max_displacement_m"], rel=0.1)
    assert compliance["pass"]["stable"]
    _png_ok(compliance["figure"])


def test_compliance_force_estimate_tracks_true_force(compliance):
    e = compliance["estimate_rms_error_N"]
    # the estimate's RMS error is a small fraction of the peak force, and it is not 0
    # (quantization, filtering and friction make it imperfect)
    assert 0.0 < e["norm_in_contact"] < 0.1 * e["peak_true_force_N"]
    for a in compliance["axes"].values():
        assert abs(a["slope_of_estimated_force_N_per_m"] / a["K"] - 1.0) < 0.05


# ----------------------------------------------------------------------------- 4
def test_estimation_pulse_interval_beats_differencing(estimation):
    cs = estimation["cases"]
    for cpr in (163840, 8192):
        pi, df = cs[f"pulse_interval_{cpr}cpr"], cs[f"difference_{cpr}cpr"]
        assert pi["rms_accel_after_lag_rad_s2"] < df["rms_accel_after_lag_rad_s2"]
        assert pi["rms_velocity_after_lag_rad_s"] <= df["rms_velocity_after_lag_rad_s"] * 1.001
        # angle: both read the same counter, error within one count
        assert pi["rms_angle_rad"] < 2 * np.pi / cpr
    coarse_pi, coarse_df = cs["pulse_interval_8192cpr"], cs["difference_8192cpr"]
    assert coarse_pi["rms_accel_after_lag_rad_s2"] < 0.5 * coarse_df["rms_accel_after_lag_rad_s2"]
    # errors are small against the signal (peak 1.57 rad/s, 4.9 rad/s^2)
    assert coarse_pi["rms_velocity_after_lag_rad_s"] < 0.02 * coarse_pi["peak_velocity_rad_s"]
    _png_ok(estimation["figure"])


# ----------------------------------------------------------------------------- 3
def test_collision_low_impedance_smaller_swing_and_peak_force(collision):
    lo = collision["cases"]["low_impedance_feedback_on"]
    hi = collision["cases"]["actual_inertia_feedback_off"]
    for o in (lo, hi):
        assert o["contacts"] >= 1 and not o["diverged"] and o["fault"] == 0
        assert o["speed_at_hit_m_s"] == pytest.approx(COLLISION["V"], rel=0.05)
    assert lo["swing_deg"] < hi["swing_deg"]
    assert lo["peak_force_N"] < hi["peak_force_N"]
    assert lo["momentum_after_first_contact"] < hi["momentum_after_first_contact"]
    # momentum vs M x V: recorded, and of the right order (between M V and 2 m_eff V)
    assert lo["M_times_V"] < lo["momentum_after_first_contact"] < 2 * lo["arm_apparent_mass_x_kg"] * COLLISION["V"]
    _png_ok(collision["figure"])


def test_collision_peak_force_monotonic_in_M(collision):
    pk = [o["peak_force_N"] for o in collision["sweep"]]
    Ms = [o["M"] for o in collision["sweep"]]
    assert Ms == sorted(Ms) and len(Ms) >= 3
    assert all(b > a for a, b in zip(pk, pk[1:])), pk
    mom = [o["momentum_after_first_contact"] for o in collision["sweep"]]
    assert all(b > a for a, b in zip(mom, mom[1:])), mom


# ----------------------------------------------------------------------------- 2
def test_surface_following_normal_force_and_contact(surface):
    assert surface["normal_force_max_rel_deviation_away_from_ball"] <= 0.15
    assert surface["longest_contact_loss_away_s"] <= 0.020
    assert surface["pass"]["ball_touched"]
    # the tool had to climb: lifted by about the ball's diameter
    assert surface["max_lift_over_ball_m"] > 1.5 * SURFACE["ball_radius"]
    assert surface["peak_force_on_ball_N"] > surface["expected_normal_force_N"]
    _png_ok(surface["figure"])


def test_surface_following_ball_passed_stably(surface):
    assert surface["pass"]["ball_passed_stably"]
    assert not surface["diverged"] and surface["fault"] == 0
    assert surface["final_phi_error_rad"] < 0.01


# ----------------------------------------------------------------------------- 2 (Fig. 6 claim)
def test_surface_force_on_obstacle_follows_K_times_deviation(surface):
    """Fig. 6's claim: during the ball contact the contact force is K (X - X0)."""
    cl = surface["fig6_claim_force_proportional_to_deviation"]
    assert cl["samples"] > 10
    assert cl["F_r"]["rms_error_rel_to_peak"] < 0.25
    assert cl["F_r"]["correlation"] > 0.5
    assert cl["F_r"]["peak_true"] > surface["expected_normal_force_N"]


# ----------------------------------------------------------------------------- 5
def test_stability_map_complete_and_classified(stability):
    from sim import exp_stability as S
    cells = stability["cells"]
    assert len(cells) == len(stability["k_env"]) * len(stability["periods"]) * 5
    # a soft environment is stable for every target, setting and period
    assert all(c["stable"] for c in cells if c["k_env"] <= 1e2)
    # stable cells really hold the commanded contact force (no oscillation, no loss)
    for c in cells:
        if c["stable"]:
            assert c["contact_losses_late"] < 2
            assert c["F_mean_late"] == pytest.approx(c["F_ss"], rel=0.2)
    by = {(c["variant"], c["setting"], c["k_env"], c["period"]): c for c in cells}
    # eq. 27* against 1e5 N/m at 3.5 ms: B = 2 sqrt(0.3 * 101000) - 10 = 338.14 N s/m chatters
    # under both loop settings (the finding, and the paper's caveat, ref. 24)
    for st in S.LOOP_SETTINGS:
        c = by[("retuned", st, 1e5, 3.5e-3)]
        assert c["B"] == pytest.approx(338.14, abs=0.01)
        assert not c["stable"] and not c["within_delay_limit"]
    # capped at the loop-delay limit, the former settings hold every cell
    assert all(c["stable"] for c in cells if c["variant"] == "bounded" and c["setting"] == "fixed40_no_delay")
    # the cap never adds damping, and leaves soft contacts at eq. 27*
    for (v, st, k, T), c in by.items():
        if v == "bounded":
            r = by[("retuned", st, k, T)]
            assert c["B"] <= r["B"] + 1e-9
            if k <= 1e2:
                assert c["B"] == pytest.approx(r["B"])
    assert stability["pass"]["bounded_at_least_as_stable_as_retuned"]
    _png_ok(stability["figure"])


def test_stability_targets_and_loop_settings_known_values():
    from sim import exp_stability as S
    M, B, K = S._target_for("default", 1e4, 1e-3)
    assert (M, K) == (0.3, 1000.0) and B == pytest.approx(2 * math.sqrt(300.0))        # 34.64
    assert S._target_for("retuned", 1e4, 1e-3)[1] == pytest.approx(104.89, abs=0.01)   # eq. 27*
    fv, fa, cd = S.loop_of("nyquist_one_sample", 3.5e-3)
    assert (fv, fa, cd) == (pytest.approx(71.43, abs=0.01), pytest.approx(35.71, abs=0.01), 3.5e-3)
    assert S.loop_of("fixed40_no_delay", 1e-3) == (40.0, 20.0, 0.0)
    # the arm's apparent mass along x from its forward dynamics: a 1 N push at rest
    # (gravity compensated) accelerates the tool by 1/m along x
    arm = S.true_arm()
    from sim.simulator import ik_cartesian
    q = ik_cartesian(arm, S.X_HOME, S.Q_GUESS)
    qdd = arm.forward_dynamics_cartesian(q, [0.0] * 3, arm.gravity(q), [1.0, 0.0, 0.0])
    J = np.asarray(arm.jacobian_cartesian(q)).reshape(3, 3)
    assert S.arm_mass_x(arm) == pytest.approx(1.0 / (J @ np.asarray(qdd))[0], rel=1e-9)


# ----------------------------------------------------------------------------- 6
def test_rendered_impedance(impedance):
    """Z(jw): the static stiffness is the target's K = 200 N/m; with acceleration feedback off
    the tool shows the arm's own inertia; with it on (3.5 ms, 80/60 Hz) the 3-20 Hz band is far
    heavier than the target M = 0.3 kg (why the pendulum gets about 3 x M V)."""
    st = impedance["settings"]
    for r in st.values():
        assert not r["diverged"] and r["fault"] == 0
        assert r["K_rendered_low"] == pytest.approx(200.0, rel=0.1)
    off = st["feedback_off_3.5ms"]
    assert off["M_rendered"] == pytest.approx(impedance["arm_mass_x_kg"], rel=0.3)
    assert st["collision_3.5ms"]["M_rendered"] > 2 * impedance["target"]["M"]
    _png_ok(impedance["figure"])


# ----------------------------------------------------------------------------- driver
def test_cli_writes_results_json(tmp_path):
    rc = E.main(["--out", str(tmp_path), "--fast", "--only", "4"])
    data = json.loads((tmp_path / "results.json").read_text())
    assert rc == 0 and data["all_pass"] is True
    assert "4_estimation" in data["experiments"]
    assert (tmp_path / "figA1_estimation.png").is_file()


def test_cli_runs_one_experiment_by_name_and_refuses_bad_options(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        E.main(["--out", str(tmp_path), "--only", "nonsense"])
    assert e.value.code == 2 and "unknown experiment" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        E.main(["--out", str(tmp_path), "--fast", "--results", str(tmp_path / "r.json")])
    assert not (tmp_path / "r.json").exists()
    assert runner.ids("estimation,5", E.REGISTRY) == {"4", "5"}


def test_every_experiment_module_is_registered():
    """Each sim/exp_*.py declares EXPERIMENT, and the driver's registry lists it once."""
    import importlib
    from pathlib import Path
    names = sorted(p.stem for p in (Path(E.__file__).parent).glob("exp_*.py"))
    declared = [importlib.import_module(f"sim.{n}").EXPERIMENT for n in names]
    assert all(d in E.REGISTRY for d in declared), names
    assert len({e.id for e in E.REGISTRY}) == len(E.REGISTRY)
    assert len({e.key for e in E.REGISTRY}) == len(E.REGISTRY)


def test_runner_reads_only_the_registry(tmp_path):
    """Options, variants, gates and sub-folders come from the entries, not from ids."""
    from sim.registry import Experiment
    calls = []

    def fake(name, ok):
        def run(out, fast=False, **kw):
            calls.append((name, out, fast, kw))
            return {"pass": {"ok": ok}}
        return run
    reg = (Experiment("a", "alpha", fake("a", True), options=("workers",)),
           Experiment("b", "beta", fake("b", True), options=("mismatch_pct",)),
           Experiment("v", "variant", fake("v", False), gate=False, full_only=True, subdir="sub"))
    r = runner.run(reg, str(tmp_path), workers=3)
    assert [c[0] for c in calls] == ["a", "b", "v"]
    assert calls[0][3] == {"workers": 3} and calls[1][3] == {"mismatch_pct": 0.0}
    assert calls[2][1] == str(tmp_path / "sub")
    assert r["all_pass"] is True                      # the failing variant is no gate
    assert set(r["experiments"]) == {"a_alpha", "b_beta", "v_variant"}
    calls.clear()
    r = runner.run(reg, str(tmp_path), fast=True)     # variants only in the full run
    assert [c[0] for c in calls] == ["a", "b"] and calls[0][2] is True
    calls.clear()
    reg2 = reg[:1] + (Experiment("c", "gamma", fake("c", False)),)
    assert runner.run(reg2, str(tmp_path))["all_pass"] is False
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["experiments"]["c_gamma"]["pass"] == {"ok": False}


def test_quotes_skip_what_a_fast_run_lacks():
    """A --fast run of experiment 6 has fewer settings than the quotes name: those are left
    out of "quoted" instead of failing the run after its experiments."""
    from sim.quotes import quoted_numbers
    res = {"experiments": {"6_rendered_impedance": {"settings": {"nyquist_1ms": {"M_rendered": 0.5}},
                                                     "arm_mass_x_kg": 0.93}}}
    q = quoted_numbers(res)
    assert q["impedance_M_nyquist_1ms"]["text"] == "0.50 kg" and q["arm_mass_x"]["value"] == 0.93
    assert "impedance_M_collision" not in q
