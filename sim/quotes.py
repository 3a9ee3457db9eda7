"""The numbers the docs quote from the experiments' results.

`make experiments` writes them to docs/results.json["quoted"]; tests/test_experiments_docs.py
checks that every doc named for a number (docs/experiments.md always, docs/simulation.md for
the summary table's, README.md for the README's) contains it. Data plus one function over a
results dict: a leaf module.
"""
from __future__ import annotations

DOCS = ("README.md", "docs/simulation.md", "docs/experiments.md")

# Numbers the docs quote: (key, experiment key in results, path inside it, format, scale).
# `make experiments` writes them to docs/results.json["quoted"]; tests/test_experiments_docs.py
# checks that the docs contain every one of them (see quoted_numbers for which docs).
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
# The claims map (experiment 12): each claim's region as a sentence, per delay, and the numbers
# its section quotes (sim.exp_claims).
CLAIM_NAMES = ("fig4_compliance", "fig6_surface", "fig6_unified", "fig8_collision", "eq27_retuned",
               "eq27_bounded")
QUOTES += tuple((f"claims_{c}_{d}", "12_claims_map", ("claims", c, "statement", d), "{}", 1)
                for c in CLAIM_NAMES for d in ("none", "one_sample"))
QUOTES += (
    ("claims_wall_time", "12_claims_map", ("map_wall_time_s",), "{:.0f} s", 1),
    ("claims_cpu_time", "12_claims_map", ("cpu_time_s",), "{:.0f} s", 1),
    ("claims_remedy_band", "12_claims_map", ("fig6_remedy", "fig6_unified", "normal_force_band"),
     "{:.0f} %", 100),
    ("claims_remedy_ball", "12_claims_map", ("fig6_remedy", "fig6_unified", "peak_force_on_ball_N"),
     "{:.0f} N", 1),
    ("claims_no_remedy_band", "12_claims_map", ("fig6_remedy", "fig6_surface", "normal_force_band"),
     "{:.0f} %", 100),
    ("claims_no_remedy_ball", "12_claims_map", ("fig6_remedy", "fig6_surface", "peak_force_on_ball_N"),
     "{:.0f} N", 1),
) + tuple((f"claims_fig8_{key}_{d}_{T}", "12_claims_map",
           ("fig8_across_periods", "by_setting", f"{d}/{T}ms", key), fmt, scale)
          for d in ("none", "one_sample") for T in ("3.5", "2", "1", "0.5", "0.25")
          for key, fmt, scale in (("peak_reduction", "{:.1f} %", 100), ("swing_reduction", "{:.1f} %", 100),
                                  ("M_rendered_3_20Hz", "{:.2f} kg", 1)))
#: the experiments' summary table of docs/simulation.md
SUMMARY_QUOTES = {"compliance_slope_x", "compliance_slope_z", "compliance_estimate_rms",
                 "estimation_velocity_rms_pulse", "estimation_velocity_rms_difference",
                 "estimation_accel_rms_pulse", "estimation_accel_rms_difference",
                 "collision_peak_on", "collision_peak_off", "collision_swing_on", "collision_swing_off",
                 "collision_momentum_ratio", "surface_max_deviation", "surface_peak_ball",
                 "surface_fig6_radial_rms", "surface_one_sample_peak_ball", "impedance_M_collision",
                 "impedance_M_nyquist_0.5ms", "arm_mass_x"}
#: the few the README itself quotes (tests/test_readme_numbers.py: every README number has a source):
#: two of experiment 1 and the claims map's statements (its table)
README_QUOTES = {"compliance_slope_x", "compliance_estimate_rms"} | {
    f"claims_{c}_{d}" for c in CLAIM_NAMES for d in ("none", "one_sample")}
STAB_QUOTES = ("default/nyquist_one_sample", "retuned/nyquist_one_sample", "bounded/nyquist_one_sample",
               "retuned/fixed40_no_delay", "bounded/fixed40_no_delay")


def _get(d, path):
    for k in path:
        d = d[k]
    return d


def _docs(readme, summary):
    return ((["README.md"] if readme else []) + (["docs/simulation.md"] if summary else [])
            + ["docs/experiments.md"])


def quoted_numbers(results):
    """{key: {"text", "value", "experiment", "path", "docs"}} for every number the docs quote
    (QUOTES, plus the stability map's stable-cell counts as "a/b")."""
    ex = results["experiments"]
    q = {}
    for key, e, path, fmt, scale in QUOTES:
        try:
            v = _get(ex[e], path)
        except KeyError:          # not run, or a --fast run without this setting
            continue
        q[key] = {"text": fmt.format(v * scale), "value": v, "experiment": e, "path": list(path),
                  "format": fmt, "scale": scale,
                  "docs": _docs(key in README_QUOTES, key in SUMMARY_QUOTES)}
    if "5_stability_map" in ex:
        sm = ex["5_stability_map"]["summary"]
        for name in STAB_QUOTES:
            s = sm[name]
            q["stability_" + name.replace("/", "_")] = {
                "text": f"{s['stable_cells']}/{s['cells']}", "value": s["stable_cells"],
                "experiment": "5_stability_map", "path": ["summary", name, "stable_cells"],
                "format": "{}/" + str(s["cells"]), "scale": 1,
                "docs": _docs(False, not name.startswith("default"))}
    return q


