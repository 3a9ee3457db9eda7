"""The claims map (sim.exp_claims, experiment 12): the known points from real runs (its --fast
subset), the region logic and the whole aggregation on synthetic cells, and the committed map
in docs/results.json against its own cells."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from sim import claims_cells, claims_plot, exp_claims as X

ROOT = Path(__file__).resolve().parent.parent


def test_known_points_come_out_as_committed(tmp_path):
    """--fast: Fig. 4 holds at 3.5 ms (no delay, the 3e3 N/m hand); Fig. 6 fails at 3.5 ms with
    the one-sample delay on the 5e4 N/m wall without the remedy. Real runs, both."""
    r = X.exp_claims(str(tmp_path), fast=True, workers=1)
    assert r["pass"] and all(r["pass"].values()), r["pass"]
    got = {(k["claim"], k["holds"]) for k in r["known_points"]}
    assert got == {("fig4_compliance", True), ("fig6_surface", False)}
    fig6 = next(c for c in r["cells"] if c["claim"] == "fig6_surface")
    assert not fig6["checks"]["normal_force_within_15pct"]      # the experiment's own check
    assert fig6["measures"]["normal_force_band"] > 1.0


def _cells(claim, delay, holds):
    return [{"claim": claim, "delay": delay, "period_s": T, "stiffness_N_per_m": k,
             "holds": holds(T, k)} for T in X.PERIODS for k in X.STIFFNESS]


def test_region_is_the_boundary_and_the_statement_says_it():
    # holds for T <= 2 ms up to 1e4, for T <= 0.5 ms up to 1e5; an isolated hold at 3.5 ms / 1e5
    def h(T, k):
        return (T <= 2e-3 and k <= 1e4) or T <= 5e-4 or (T == 3.5e-3 and k == 1e5)
    reg = X.region(_cells("c", "none", h), "c", "none", X.PERIODS, X.STIFFNESS)
    assert reg["rectangles"] == [[2e-3, 1e3, 1e4], [5e-4, 1e3, 1e5]]
    assert reg["T_max_s"]["1e3"] == 2e-3 and reg["T_max_s"]["1e5"] == 5e-4
    assert reg["holds_outside"] == [[3.5e-3, 1e5]]
    s = X.statement(reg, "none", X.PERIODS, X.STIFFNESS)
    assert s.startswith("holds with no delay for T ≤ 2 ms, contact ≤ 1e4 N/m; "
                        "for T ≤ 0.5 ms, contact ≤ 1e5 N/m"), s
    assert "3.5 ms / 1e5" in s
    # fails at the shortest period on the softest contact: the region starts where it holds
    reg = X.region(_cells("c", "none", lambda T, k: k >= 1e4), "c", "none", X.PERIODS, X.STIFFNESS)
    assert reg["rectangles"] == [[3.5e-3, 1e4, 1e5]]
    assert "contact 1e4-1e5 N/m" in X.statement(reg, "none", X.PERIODS, X.STIFFNESS)
    reg = X.region(_cells("c", "one_sample", lambda T, k: False), "c", "one_sample",
                   X.PERIODS, X.STIFFNESS)
    assert reg["rectangles"] == [] and X.statement(reg, "one_sample").startswith("holds nowhere")
    # a failure inside a period column cuts the column there (holding at every T' <= T*)
    reg = X.region(_cells("c", "none", lambda T, k: T != 1e-3), "c", "none", X.PERIODS, X.STIFFNESS)
    assert reg["rectangles"] == [[5e-4, 1e3, 1e5]] and len(reg["holds_outside"]) == 10
    assert [X.fmt_k(k) for k in X.STIFFNESS] == ["1e3", "3e3", "1e4", "5e4", "1e5"]


def test_whole_map_from_synthetic_cells(tmp_path, monkeypatch):
    """The aggregation, the remedy summary, Fig. 8 across periods, both figures and the
    docs' table, with the runs replaced by a rule (no simulation)."""
    def fake(job):
        if job[0] == "impedance":
            T, d = job[1]
            return {"period_s": T, "delay": d, "M_rendered": 0.3 + 300 * T, "cutoffs_Hz": [80.0, 60.0],
                    "diverged": False, "fault": 0}
        claim, T, d, k = job
        holds = T <= (1e-3 if d == "one_sample" else 3.5e-3) and k <= 5e4
        if (claim, T, d, k) == ("fig6_surface", 3.5e-3, "one_sample", 5e4):
            holds = False
        m = {"peak_reduction": 0.2 if holds else 0.04, "swing_reduction": 0.2,
             "normal_force_band": 0.1 if holds else 8.0, "peak_force_on_ball_N": 40.0,
             "longest_contact_loss_away_s": 0.0, "slope_rel_error_max": 0.001, "B": 60.0}
        return {"claim": claim, "period_s": T, "delay": d, "stiffness_N_per_m": k, "holds": holds,
                "checks": {"ball_passed_stably": holds}, "measures": m, "wall_time_s": 0.0}
    monkeypatch.setattr(X, "_job", fake)
    r = X.exp_claims(str(tmp_path), fast=False, workers=1)
    assert all(r["pass"].values()), r["pass"]
    n = len(claims_cells.CLAIMS) * len(claims_cells.DELAYS) * len(X.PERIODS) * len(X.STIFFNESS)
    assert len(r["cells"]) == n and (tmp_path / "claims_cells.json").exists()
    st = r["claims"]["fig4_compliance"]["statement"]
    assert st["none"] == "holds with no delay for T ≤ 3.5 ms, contact ≤ 5e4 N/m"
    assert st["one_sample"] == "holds with a one-sample delay for T ≤ 1 ms, contact ≤ 5e4 N/m"
    assert r["fig6_remedy"]["longest_period_passing_at_5e4_s"] == 1e-3
    assert r["fig6_remedy"]["fig6_surface"]["ball_passed"] is False
    f8 = r["fig8_across_periods"]
    assert f8["longest_period_holding_s"] == {"none": 3.5e-3, "one_sample": 1e-3}
    assert len(f8["rows"]) == 2 * len(X.PERIODS)
    assert Path(r["figure"]).is_file() and Path(f8["figure"]).is_file()
    t = claims_plot.table(r)
    assert t.count("\n") == 1 + len(claims_cells.CLAIMS) and st["one_sample"] in t
    # --cells: the same map again from the saved cells, without running them
    monkeypatch.setattr(X, "_job", None)
    monkeypatch.setattr(claims_plot, "map_figure", lambda out, res: "map.png")     # drawn above
    monkeypatch.setattr(claims_plot, "fig8_figure", lambda out, res: "fig8.png")
    (tmp_path / "again").mkdir()
    r2 = X.exp_claims(str(tmp_path / "again"), cells_file=str(tmp_path / "claims_cells.json"))
    assert r2["claims"] == r["claims"] and r2["cells"] == r["cells"]


def test_a_cell_that_raises_is_a_failing_cell(monkeypatch):
    def boom(T, d, k, out):
        raise ValueError("no contact\nsecond line")
    monkeypatch.setitem(claims_cells.RUNNERS, "fig4_compliance", boom)
    c = claims_cells.run_cell(("fig4_compliance", 3.5e-3, "none", 3e3))
    assert c["holds"] is False and c["error"] == "ValueError: no contact"
    with pytest.raises(ValueError, match="unknown delay"):
        claims_cells.delay_arg("two_samples")


def test_committed_map_is_complete_and_its_regions_follow_from_its_cells():
    res = json.loads((ROOT / "docs" / "results.json").read_text())["experiments"][X.KEY]
    g = res["grid"]
    assert g["periods_s"] == list(X.PERIODS) and g["stiffness_N_per_m"] == list(X.STIFFNESS)
    assert res["pass"] and all(res["pass"].values())
    assert not any("error" in c for c in res["cells"])
    for name, c in res["claims"].items():
        for d in X.DELAYS:
            reg = X.region(res["cells"], name, d, X.PERIODS, X.STIFFNESS)
            assert reg == c["regions"][d], (name, d)
            assert X.statement(reg, d, X.PERIODS, X.STIFFNESS) == c["statement"][d]
    assert set(res["claims"]) == set(claims_cells.CLAIMS)
    assert res["map_wall_time_s"] < 1e4 and res["workers"] >= 1


def test_cli_refuses_results_with_fast(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        X.main(["--out", str(tmp_path), "--fast", "--results", str(tmp_path / "r.json")])
    assert e.value.code == 2
    with pytest.raises(SystemExit):
        X.main(["--out", str(tmp_path), "--results", str(tmp_path / "missing.json")])
    assert "no such file" in capsys.readouterr().err


def test_fig8_criterion_is_the_experiments_with_a_margin():
    from sim.exp_collision import fig8_pass
    lo, hi = {"swing_deg": 7.26, "peak_force_N": 6.25}, {"swing_deg": 8.95, "peak_force_N": 6.50}
    assert all(fig8_pass(lo, hi).values())                  # experiment 3: just lower
    m = fig8_pass(lo, hi, claims_cells.FIG8_MARGIN)          # the map: > 10 % lower
    assert m == {"low_impedance_smaller_swing": True, "low_impedance_smaller_peak_force": False}
    lo = {"swing_deg": 8.5, "peak_force_N": 5.0}               # swing 5 % lower, peak 23 %
    assert fig8_pass(lo, hi) == {"low_impedance_smaller_swing": True,
                                 "low_impedance_smaller_peak_force": True}
    assert fig8_pass(lo, hi, 0.10) == {"low_impedance_smaller_swing": False,
                                       "low_impedance_smaller_peak_force": True}
