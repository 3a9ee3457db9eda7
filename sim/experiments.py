"""The paper's experiments in simulation (Tachi, Sakaki & Arai 1990, section IV), a stability
map and the rendered impedance.

    python -m sim.experiments --out DIR [--fast] [--only 1,5 | --only stability_map]
                              [--results docs/results.json]

writes one PNG per experiment and DIR/results.json (all numbers and pass/fail checks); with
``--results PATH`` also the committed copy whose numbers the docs quote (``quoted``). One
experiment alone: ``--only ID`` or ``python -m sim.exp_<name> --out DIR``.

1. compliance (Fig. 4)           sim.exp_compliance
4. estimation (Fig. A-1)         sim.exp_estimation
3. collision (Figs. 7-8)         sim.exp_collision
2. surface following (Figs. 5-6) sim.exp_surface
5. stability map                 sim.exp_stability
6. rendered impedance Z(jw)      sim.exp_impedance
7. unified strategy online       sim.exp_unified

The controller in the loop is the runtime's ``runtime.controller.ImpedanceController``; the
tuning is ``runtime.tuning``; shared set-up in sim.scenario, measures in sim.criteria, figure
plumbing in sim.plots. ``--mismatch PCT`` gives every controller a model whose dynamic
parameters are off by PCT % (sim.mismatch). ``--fast`` is the short version that
``tests/test_sim_experiments.py`` runs and checks.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import warnings

import numpy as np

from .exp_collision import exp_collision
from .exp_compliance import exp_compliance
from .exp_estimation import exp_estimation
from .exp_impedance import exp_impedance
from .exp_stability import exp_stability
from .exp_surface import exp_surface
from .exp_unified import exp_unified
from .scenario import ARM_NAME, PERIOD, log

# ============================================================================ driver
EXPERIMENTS = {
    "1": ("compliance", exp_compliance),
    "4": ("estimation", exp_estimation),
    "3": ("collision", exp_collision),
    "2": ("surface_following", exp_surface),
    "5": ("stability_map", exp_stability),
    "6": ("rendered_impedance", exp_impedance),
    "7": ("unified_strategy", exp_unified),
}
ORDER = ("1", "4", "3", "2", "5", "6", "7")
DOCS = ("README.md", "docs/experiments.md")

# Numbers the docs quote: (key, experiment key in results, path inside it, format, scale).
# `make experiments` writes them to docs/results.json["quoted"]; tests/test_experiments_docs.py
# checks that README.md and docs/experiments.md contain every one of them.
QUOTES = (
    ("compliance_slope_x", "1_compliance", ("axes", "horizontal", "slope_N_per_m"), "{:.1f} N/m", 1),
    ("compliance_slope_z", "1_compliance", ("axes", "vertical", "slope_N_per_m"), "{:.0f} N/m", 1),
    ("compliance_estimate_rms", "1_compliance", ("estimate_rms_error_N", "norm_in_contact"), "{:.2f} N", 1),
    ("estimation_velocity_rms_pulse", "4_estimation",
     ("cases", "pulse_interval_8192cpr", "rms_velocity_after_lag_rad_s"), "{:.3f} rad/s", 1),
    ("estimation_velocity_rms_difference", "4_estimation",
     ("cases", "difference_8192cpr", "rms_velocity_after_lag_rad_s"), "{:.3f} rad/s", 1),
    ("estimation_accel_rms_pulse", "4_estimation",
     ("cases", "pulse_interval_8192cpr", "rms_accel_after_lag_rad_s2"), "{:.2f} rad/s^2", 1),
    ("estimation_accel_rms_difference", "4_estimation",
     ("cases", "difference_8192cpr", "rms_accel_after_lag_rad_s2"), "{:.2f} rad/s^2", 1),
    ("collision_peak_on", "3_collision", ("cases", "low_impedance_feedback_on", "peak_force_N"), "{:.2f} N", 1),
    ("collision_peak_off", "3_collision", ("cases", "actual_inertia_feedback_off", "peak_force_N"), "{:.2f} N", 1),
    ("collision_swing_on", "3_collision", ("cases", "low_impedance_feedback_on", "swing_deg"), "{:.1f} deg", 1),
    ("collision_swing_off", "3_collision", ("cases", "actual_inertia_feedback_off", "swing_deg"), "{:.1f} deg", 1),
    ("collision_momentum_ratio", "3_collision", ("cases", "low_impedance_feedback_on", "momentum_over_MV"),
     "{:.1f} x M V", 1),
    ("surface_max_deviation", "2_surface_following", ("normal_force_max_rel_deviation_away_from_ball",),
     "{:.1f} %", 100),
    ("surface_peak_ball", "2_surface_following", ("peak_force_on_ball_N",), "{:.1f} N", 1),
    ("surface_fig6_radial_rms", "2_surface_following",
     ("fig6_claim_force_proportional_to_deviation", "F_r", "rms_error"), "{:.2f} N", 1),
    ("surface_fig6_radial_peak", "2_surface_following",
     ("fig6_claim_force_proportional_to_deviation", "F_r", "peak_true"), "{:.1f} N", 1),
    ("surface_one_sample_peak_ball", "2d_surface_following_one_sample_delay", ("peak_force_on_ball_N",),
     "{:.0f} N", 1),
    ("surface_one_sample_max_deviation", "2d_surface_following_one_sample_delay",
     ("normal_force_max_rel_deviation_away_from_ball",), "{:.0f} %", 100),
    ("impedance_M_collision", "6_rendered_impedance", ("settings", "collision_3.5ms", "M_rendered"), "{:.2f} kg", 1),
    ("impedance_M_one_sample", "6_rendered_impedance",
     ("settings", "collision_3.5ms_one_sample", "M_rendered"), "{:.2f} kg", 1),
    ("impedance_M_nyquist_3.5ms", "6_rendered_impedance", ("settings", "nyquist_3.5ms", "M_rendered"), "{:.2f} kg", 1),
    ("impedance_M_nyquist_1ms", "6_rendered_impedance", ("settings", "nyquist_1ms", "M_rendered"), "{:.2f} kg", 1),
    ("impedance_M_nyquist_0.5ms", "6_rendered_impedance", ("settings", "nyquist_0.5ms", "M_rendered"), "{:.2f} kg", 1),
    ("impedance_M_feedback_off", "6_rendered_impedance", ("settings", "feedback_off_3.5ms", "M_rendered"),
     "{:.2f} kg", 1),
    ("arm_mass_x", "6_rendered_impedance", ("arm_mass_x_kg",), "{:.2f} kg", 1),
    ("single_interval_lag_163840", "4_estimation",
     ("single_interval_vs_average", "lag_difference_163840cpr", "raw_s"), "{:.2f} ms", 1000),
    ("single_interval_lag_8192", "4_estimation",
     ("single_interval_vs_average", "lag_difference_8192cpr", "raw_s"), "{:.2f} ms", 1000),
    ("unified_K_soft", "7_unified_strategy", ("runs", "soft/unified", "K_est_final"), "{:.0f} N/m", 1),
    ("unified_K_medium", "7_unified_strategy", ("runs", "medium/unified", "K_est_final"), "{:.0f} N/m", 1),
    ("unified_B_bound_medium", "7_unified_strategy", ("runs", "medium/unified", "B_max"), "{:.1f} N s/m", 1),
    ("unified_overshoot_stiff", "7_unified_strategy",
     ("runs", "stiff/unified", "overshoot_pct_of_commanded"), "{:.1f} %", 1),
    ("unified_overshoot_stiff_safe", "7_unified_strategy",
     ("runs", "stiff/safe", "overshoot_pct_of_commanded"), "{:.1f} %", 1),
)
README_QUOTES = {"compliance_slope_x", "compliance_slope_z", "compliance_estimate_rms",
                 "estimation_velocity_rms_pulse", "estimation_velocity_rms_difference",
                 "estimation_accel_rms_pulse", "estimation_accel_rms_difference",
                 "collision_peak_on", "collision_peak_off", "collision_swing_on", "collision_swing_off",
                 "collision_momentum_ratio", "surface_max_deviation", "surface_peak_ball",
                 "surface_fig6_radial_rms", "surface_one_sample_peak_ball", "impedance_M_collision",
                 "impedance_M_nyquist_0.5ms", "arm_mass_x"}
STAB_QUOTES = ("default/nyquist_one_sample", "retuned/nyquist_one_sample", "bounded/nyquist_one_sample",
               "retuned/fixed40_no_delay", "bounded/fixed40_no_delay")


def _get(d, path):
    for k in path:
        d = d[k]
    return d


def quoted_numbers(results):
    """{key: {"text", "value", "experiment", "path", "docs"}} for every number the docs quote
    (QUOTES, plus the stability map's stable-cell counts as "a/b")."""
    ex = results["experiments"]
    q = {}
    for key, e, path, fmt, scale in QUOTES:
        if e not in ex:
            continue
        v = _get(ex[e], path)
        q[key] = {"text": fmt.format(v * scale), "value": v, "experiment": e, "path": list(path),
                  "format": fmt, "scale": scale,
                  "docs": list(DOCS) if key in README_QUOTES else ["docs/experiments.md"]}
    if "5_stability_map" in ex:
        sm = ex["5_stability_map"]["summary"]
        for name in STAB_QUOTES:
            s = sm[name]
            q["stability_" + name.replace("/", "_")] = {
                "text": f"{s['stable_cells']}/{s['cells']}", "value": s["stable_cells"],
                "experiment": "5_stability_map", "path": ["summary", name, "stable_cells"],
                "format": "{}/" + str(s["cells"]), "scale": 1,
                "docs": ["docs/experiments.md"] if name.startswith("default") else list(DOCS)}
    return q


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items() if not str(k).startswith("_")}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    return x


def _write_json(path, obj):
    """Write JSON atomically (a temporary file renamed over the target)."""
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w") as f:
        json.dump(_jsonable(obj), f, indent=1, sort_keys=False)
        f.write("\n")
    os.replace(tmp, path)


FIGURE_DIR = "docs/figures"     # where `make experiments` copies the PNGs


def _figures_renamed(x, folder):
    """A copy of the results with every "figure" path pointing into `folder` (the committed copy)."""
    if isinstance(x, dict):
        return {k: (f"{folder}/{os.path.basename(v)}" if k == "figure" and isinstance(v, str)
                    else _figures_renamed(v, folder)) for k, v in x.items()}
    if isinstance(x, list):
        return [_figures_renamed(v, folder) for v in x]
    return x


def run_all(out, fast=False, only=None, mismatch_pct=0.0, workers=2, results_path=None):
    """Run the experiments (all, or the ids in `only`); write out/results.json (and a copy at
    results_path with the quoted numbers); return the results."""
    os.makedirs(out, exist_ok=True)
    warnings.simplefilter("ignore", category=UserWarning)     # passivity warnings etc.
    ids = [i for i in ORDER if only is None or i in only]
    results = {"fast": fast, "mismatch_pct": mismatch_pct, "period_s": PERIOD, "arm": ARM_NAME,
               "command": "python -m sim.experiments " + " ".join(sys.argv[1:]) if sys.argv else "",
               "experiments": {}}
    t_all = time.time()
    for i in ids:
        name, fn = EXPERIMENTS[i]
        t0 = time.time()
        kw = {"fast": fast}
        if i in ("1", "2", "3"):
            kw["mismatch_pct"] = mismatch_pct
        if i in ("5", "6"):
            kw["workers"] = workers
        r = fn(out, **kw)
        r["wall_time_s"] = time.time() - t0
        results["experiments"][f"{i}_{name}"] = r
        log(f"    -> {name}: {time.time() - t0:.1f} s, pass: "
            + ", ".join(f"{k}={v}" for k, v in r.get("pass", {}).items()))
    if not fast and only is None and not mismatch_pct:
        log("[1m] compliance again with the controller's model off by +10 % (robustness) ...")
        sub = os.path.join(out, "variants")
        os.makedirs(sub, exist_ok=True)
        results["experiments"]["1m_compliance_mismatch_10pct"] = exp_compliance(
            sub, fast=False, mismatch_pct=10.0)
        log("[2d] surface following again with the one-sample actuation delay ...")
        results["experiments"]["2d_surface_following_one_sample_delay"] = exp_surface(
            sub, fast=False, compute_delay="one_sample")
    results["wall_time_s"] = time.time() - t_all
    results["all_pass"] = all(all(v for v in r.get("pass", {}).values())
                              for k, r in results["experiments"].items() if k[1:2] == "_")
    results["quoted"] = quoted_numbers(results)
    path = os.path.join(out, "results.json")
    _write_json(path, results)
    if results_path:
        _write_json(results_path, _figures_renamed(results, FIGURE_DIR))
    log(f"wrote {path}{' and ' + results_path if results_path else ''} ({results['wall_time_s']:.0f} s); "
        f"all pass criteria met: {results['all_pass']}")
    return results


def _ids(spec):
    """'1,5' or 'stability_map' -> the set of ids; None for everything."""
    names = {n: i for i, (n, _) in EXPERIMENTS.items()}
    out = set()
    for s in spec.split(","):
        s = s.strip()
        if s in EXPERIMENTS:
            out.add(s)
        elif s in names:
            out.add(names[s])
        else:
            raise ValueError(s)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m sim.experiments", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, help="output directory (figures + results.json)")
    ap.add_argument("--fast", action="store_true", help="short horizons, coarse sweeps (tests)")
    ap.add_argument("--only", default=None,
                    help="comma-separated experiment ids or names, e.g. 1,4 or stability_map")
    ap.add_argument("--mismatch", type=float, default=0.0, metavar="PCT",
                    help="controller model parameters off by PCT %% (experiments 1-3)")
    ap.add_argument("--workers", type=int, default=2, help="processes for experiments 5 and 6")
    ap.add_argument("--results", default=None, metavar="PATH",
                    help="also write the results (with the quoted numbers) to PATH, "
                         "e.g. docs/results.json")
    ap.add_argument("--backend", choices=("auto", "python"), default=None,
                    help="auto (default): the generated C model and C control step where the "
                         "arm's library is built (make derive); python: the pure-Python "
                         "reference (same results to 1e-9, slower)")
    a = ap.parse_args(argv)
    if a.backend:
        from .simulator import BACKEND_ENV
        os.environ[BACKEND_ENV] = a.backend          # the worker processes inherit it
    only = None
    if a.only is not None:
        try:
            only = _ids(a.only)
        except ValueError as e:
            ap.error(f"--only: unknown experiment {e}; ids {sorted(EXPERIMENTS)} or names "
                     f"{', '.join(n for n, _ in EXPERIMENTS.values())}")
    if a.workers < 1:
        ap.error("--workers must be >= 1")
    if a.results and (a.fast or only is not None or a.mismatch):
        ap.error("--results writes the committed numbers: only with the full run "
                 "(no --fast, --only or --mismatch)")
    res = run_all(a.out, fast=a.fast, only=only, mismatch_pct=a.mismatch, workers=a.workers,
                  results_path=a.results)
    return 0 if res["all_pass"] else 1


def main_one(exp_id, argv=None):
    """``python -m sim.exp_<name> --out DIR [--fast]``: one experiment (the driver's options)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    sys.exit(main(argv + ["--only", exp_id]))


if __name__ == "__main__":
    sys.exit(main())
