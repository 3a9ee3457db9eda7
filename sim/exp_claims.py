"""Experiment 12: the claims map -- where each of the paper's claims holds over the control
period, the actuation delay and the contact stiffness (issue 25).

    python -m sim.exp_claims --out DIR [--fast] [--workers N] [--results docs/results.json]

Grid: PERIODS (3.5 ms, the paper's, down to 0.25 ms) x DELAYS (none, one sample) x STIFFNESS
(1e3 .. 1e5 N/m: the hand of Fig. 4, the wall of Fig. 6, the ball of Fig. 8, the surface of
the stability map); one cell per claim (sim.claims_cells.CLAIMS) judged by its experiment's
own pass criterion. Per claim and delay the region where it holds (``region``): for each
stiffness the longest period T* such that the claim holds at every grid period <= T*, and
from those the rectangles "T <= T*, contact <= k*" (the boundary). Beside the map: Fig. 8
across the periods (the impact-peak and swing reductions at the experiment's 1e3 N/m ball)
with the inertia the tool renders over the impact band at each period (sim.exp_impedance,
the collision's cut-offs, its short multisine), and Fig. 6 with the paper's remedy
(``fig6_unified``). Figures and the docs' table: sim.claims_plot.

``--fast`` (what ``make test`` runs) evaluates only the KNOWN points (Fig. 4 holds at 3.5 ms;
Fig. 6 fails at 3.5 ms with the one-sample delay without the remedy) and checks they come out
as in the committed results. ``--workers N``: processes for the cells. ``--results PATH``
merges this experiment into an existing full results file (docs/results.json: its entry,
``all_pass`` and the quoted numbers), copying the figures into docs/figures, so the map is
rerun without rerunning the other experiments; ``make experiments`` runs it as experiment 12.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import shutil
import sys
import time
from concurrent.futures import ProcessPoolExecutor

from .claims_cells import CLAIMS, DELAYS, collision_cfg, quiet, run_cell
from .registry import Experiment
from .scenario import log

PERIODS = (3.5e-3, 2e-3, 1e-3, 5e-4, 2.5e-4)           # s
STIFFNESS = (1e3, 3e3, 1e4, 5e4, 1e5)                 # N/m (each experiment's default is one)
FIG8_STIFFNESS = 1e3                                   # N/m: experiment 3's ball
#: (claim, period, delay, stiffness, holds): the points the committed experiments establish
KNOWN = (("fig4_compliance", 3.5e-3, "none", 3e3, True),
         ("fig6_surface", 3.5e-3, "one_sample", 5e4, False))
KEY = "12_claims_map"


def _pool_map(fn, jobs, workers):
    """fn over jobs, in order; `workers` processes (their stdout silenced), or in-process."""
    if workers > 1 and len(jobs) > 1:
        with ProcessPoolExecutor(max_workers=workers, initializer=quiet) as ex:
            return list(ex.map(fn, jobs, chunksize=1))
    out = []
    for j in jobs:
        with contextlib.redirect_stdout(io.StringIO()):
            out.append(fn(j))
    return out


def _cost(job):
    """A rough relative cost, to start the long cells first."""
    claim, T, _, _ = job
    base = {"fig4_compliance": 3.5, "fig6_surface": 5.5, "fig6_unified": 6.0, "fig8_collision": 6.0,
            "eq27_retuned": 1.0, "eq27_bounded": 1.0}[claim]
    return base * (1.0 + 0.35e-3 / T)


def impedance_cell(job):
    """(period, delay) -> the inertia rendered over 3-20 Hz with the collision's controller
    at that period (sim.exp_impedance.measure, its --fast multisine)."""
    from .claims_cells import delay_arg
    from .exp_impedance import measure
    T, delay = job
    cfg = collision_cfg(T, delay, FIG8_STIFFNESS)
    st = dict(period=T, velocity_cutoff=cfg["velocity_cutoff"], accel_cutoff=cfg["accel_cutoff"],
              compute_delay=delay_arg(delay), accel_feedback=True,
              label=f"{1e3 * T:g} ms, {cfg['velocity_cutoff']:g}/{cfg['accel_cutoff']:g} Hz, delay {delay}")
    r = measure((f"claims_{T}_{delay}", True, st))
    return {"period_s": T, "delay": delay, "M_rendered": r.get("M_rendered"),
            "K_rendered_low": r.get("K_rendered_low"), "diverged": r["diverged"], "fault": r["fault"],
            "cutoffs_Hz": [cfg["velocity_cutoff"], cfg["accel_cutoff"]]}


def _job(j):
    return impedance_cell(j[1]) if j[0] == "impedance" else run_cell(j)


def fmt_k(k):
    """1e3, 3e3, 5e4 ... (N/m) as the docs write them."""
    e = len(str(int(round(k)))) - 1
    m = k / 10 ** e
    return f"{m:g}e{e}"


def region(cells, claim, delay, periods=PERIODS, stiffness=STIFFNESS):
    """Where `claim` holds with `delay`: ``T_max_s`` per stiffness (the longest grid period T*
    with the claim holding at every grid period <= T*, None if not even at the shortest),
    ``rectangles`` [(T*, k_lo, k_hi)]: "holds for T <= T*, k_lo <= contact <= k_hi" over
    contiguous stiffness ranges from the softest stiffness where it holds, none dominated,
    and ``holds_outside``: cells that hold beyond every rectangle."""
    ps = sorted(periods)
    ks = sorted(stiffness)
    grid = {(c["period_s"], c["stiffness_N_per_m"]): c["holds"] for c in cells
            if c["claim"] == claim and c["delay"] == delay}
    tmax = {}
    for k in ks:
        t = None
        for T in ps:
            if not grid.get((T, k), False):
                break
            t = T
        tmax[k] = t
    rects = []
    lo = next((i for i, k in enumerate(ks) if tmax[k] is not None), None)
    if lo is not None:
        tstar = None
        for j in range(lo, len(ks)):
            if tmax[ks[j]] is None:
                break
            tstar = tmax[ks[j]] if tstar is None else min(tstar, tmax[ks[j]])
            rects.append([tstar, ks[lo], ks[j]])
        # keep only the undominated: a longer range at the same T* replaces the shorter
        rects = [r for i, r in enumerate(rects) if i + 1 == len(rects) or rects[i + 1][0] < r[0]]
    inside = {(T, k) for Ts, k0, k1 in rects for T in ps for k in ks if T <= Ts and k0 <= k <= k1}
    outside = sorted([T, k] for (T, k), h in grid.items() if h and (T, k) not in inside)
    return {"T_max_s": {fmt_k(k): tmax[k] for k in ks}, "rectangles": rects,
            "holds_outside": outside, "cells_holding": sum(grid.values()), "cells": len(grid)}


def statement(reg, delay, periods=PERIODS, stiffness=STIFFNESS):
    """The docs' sentence for one region: "holds with <delay> for T ≤ ... ms, contact ≤ ... N/m"."""
    d = "no delay" if delay == "none" else "a one-sample delay"
    if not reg["rectangles"]:
        return (f"holds nowhere on the grid with {d} (T {1e3 * min(periods):g}-{1e3 * max(periods):g} ms, "
                f"contact {fmt_k(min(stiffness))}-{fmt_k(max(stiffness))} N/m)")
    parts = []
    for Ts, k0, k1 in reg["rectangles"]:      # the longest period first
        kk = f"contact ≤ {fmt_k(k1)} N/m" if k0 == min(stiffness) else \
            f"contact {fmt_k(k0)}-{fmt_k(k1)} N/m"
        parts.append(f"T ≤ {1e3 * Ts:g} ms, {kk}")
    s = f"holds with {d} for " + "; for ".join(parts)
    if reg["holds_outside"]:
        s += " (and at " + ", ".join(f"{1e3 * T:g} ms / {fmt_k(k)}" for T, k in reg["holds_outside"]) + ")"
    return s


def exp_claims(out, fast=False, workers=2, cells_file=None):
    """The claims map (full grid), or only the KNOWN points with fast=True. cells_file: the
    claims_cells.json of an earlier full run (DIR/claims_cells.json) to aggregate and plot
    again instead of running the cells; its wall times are kept."""
    from . import claims_plot
    log("[8] claims map: period x delay x contact stiffness per claim ...")
    t0 = time.time()
    if fast:
        jobs = [(c, T, d, k) for c, T, d, k, _ in KNOWN]
        imp_jobs = []
    else:
        jobs = sorted(((c, T, d, k) for c in CLAIMS for d in DELAYS for T in PERIODS for k in STIFFNESS),
                      key=_cost, reverse=True)
        imp_jobs = [("impedance", (T, d)) for T in PERIODS for d in DELAYS]
    if cells_file:
        with open(cells_file) as f:
            saved = json.load(f)
        done, wall, cpu = saved["results"], saved["map_wall_time_s"], saved.get("cpu_time_s")
        if len(done) != len(imp_jobs) + len(jobs):
            raise ValueError(f"{cells_file}: {len(done)} results, the grid has {len(imp_jobs) + len(jobs)}")
    else:
        c0 = os.times()
        done = _pool_map(_job, imp_jobs + jobs, workers)
        wall = time.time() - t0
        c1 = os.times()     # the workers are joined: their CPU time is in children_*
        cpu = sum(getattr(c1, a) - getattr(c0, a) for a in ("user", "system", "children_user",
                                                             "children_system"))
    if not fast and not cells_file:     # the expensive part, kept before anything can fail on it
        from .results_io import write_json
        write_json(os.path.join(out, "claims_cells.json"), {"results": done, "map_wall_time_s": wall,
                                                            "cpu_time_s": cpu, "workers": workers,
                                                            "command": _command()})
    imp, cells = done[:len(imp_jobs)], done[len(imp_jobs):]
    cells.sort(key=lambda c: (list(CLAIMS).index(c["claim"]), DELAYS.index(c["delay"]),
                              -c["period_s"], c["stiffness_N_per_m"]))
    known = []
    for c, T, d, k, holds in KNOWN:
        cell = next(x for x in cells if (x["claim"], x["period_s"], x["delay"], x["stiffness_N_per_m"])
                    == (c, T, d, k))
        known.append({"claim": c, "period_s": T, "delay": d, "stiffness_N_per_m": k,
                      "expected_holds": holds, "holds": cell["holds"]})
    res = {"grid": {"periods_s": list(PERIODS), "delays": list(DELAYS), "stiffness_N_per_m": list(STIFFNESS)},
           "workers": workers, "cells": cells, "known_points": known,
           "cells_wall_time_sum_s": sum(c["wall_time_s"] for c in cells),
           "command": _command()}
    res["pass"] = {f"known_{k['claim']}_{1e3 * k['period_s']:g}ms_{k['delay']}_"
                   f"{'holds' if k['expected_holds'] else 'fails'}": k["holds"] == k["expected_holds"]
                   for k in known}
    res["pass"]["no_cell_errors"] = not any("error" in c for c in cells)
    if not fast:
        res["claims"] = {}
        for name, meta in CLAIMS.items():
            regs = {d: region(cells, name, d, PERIODS, STIFFNESS) for d in DELAYS}
            res["claims"][name] = dict(meta, regions=regs, statement={
                d: statement(regs[d], d, PERIODS, STIFFNESS) for d in DELAYS})
        res["fig8_across_periods"] = _fig8_periods(cells, imp)
        res["fig6_remedy"] = _fig6_remedy(cells)
        res["pass"]["map_complete"] = len(cells) == len(CLAIMS) * len(DELAYS) * len(PERIODS) * len(STIFFNESS)
        res["figure"] = claims_plot.map_figure(out, res)
        res["fig8_across_periods"]["figure"] = claims_plot.fig8_figure(out, res)
        for name in CLAIMS:
            for d in DELAYS:
                log(f"    {name:16s} {d:10s} {res['claims'][name]['statement'][d]}")
    for k in known:
        log(f"    known point {k['claim']} at {1e3 * k['period_s']:g} ms, delay {k['delay']}, "
            f"{fmt_k(k['stiffness_N_per_m'])} N/m: holds {k['holds']} (expected {k['expected_holds']})")
    res["map_wall_time_s"] = wall        # the cells' wall time (the figures add seconds)
    if not fast:
        # CPU seconds of the cells (this process and its workers): / 2 = the wall time on 2 idle cores
        res["cpu_time_s"] = cpu
    if cells_file:
        res["workers"] = saved.get("workers", workers)
        res["command"] = saved.get("command", res["command"])
        res["aggregated_by"] = _command()
    return res


def _command():
    if sys.argv and sys.argv[0].endswith("exp_claims.py"):
        return "python -m sim.exp_claims " + " ".join(sys.argv[1:])
    return "python -m sim.experiments (experiment 12)"


def _fig8_periods(cells, imp):
    rows = []
    for d in DELAYS:
        for T in PERIODS:
            c = next(x for x in cells if x["claim"] == "fig8_collision" and x["delay"] == d
                     and x["period_s"] == T and x["stiffness_N_per_m"] == FIG8_STIFFNESS)
            i = next(x for x in imp if x["delay"] == d and x["period_s"] == T)
            m = c["measures"]
            rows.append({"setting": f"{d}/{1e3 * T:g}ms", "period_s": T, "delay": d, "holds": c["holds"],
                         "peak_reduction": m.get("peak_reduction"), "swing_reduction": m.get("swing_reduction"),
                         "M_rendered_3_20Hz": i["M_rendered"], "cutoffs_Hz": i["cutoffs_Hz"]})
    first = {d: max((r["period_s"] for r in rows if r["delay"] == d and r["holds"]), default=None)
             for d in DELAYS}
    from .exp_stability import arm_mass_x
    return {"ball_stiffness_N_per_m": FIG8_STIFFNESS, "rows": rows,
            "by_setting": {r["setting"]: r for r in rows}, "longest_period_holding_s": first,
            "M_target_kg": 0.3, "arm_mass_x_kg": arm_mass_x(),
            "note": "M_rendered_3_20Hz: sim.exp_impedance's fit over the impact band with the "
                    "collision's controller at that period (short multisine, --fast)"}


def _fig6_remedy(cells):
    """Fig. 6 with the one-sample delay: without and with the unified strategy, at the paper's
    period and wall, and where the remedy makes it pass."""
    def at(claim, T, k):
        return next(x for x in cells if x["claim"] == claim and x["delay"] == "one_sample"
                    and x["period_s"] == T and x["stiffness_N_per_m"] == k)
    out = {}
    for claim in ("fig6_surface", "fig6_unified"):
        c = at(claim, 3.5e-3, 5e4)
        out[claim] = {"holds": c["holds"], **{k: c["measures"].get(k) for k in (
            "normal_force_band", "peak_force_on_ball_N", "longest_contact_loss_away_s")}}
        out[claim]["ball_passed"] = c["checks"].get("ball_passed_stably")
    uni = [x for x in cells if x["claim"] == "fig6_unified" and x["delay"] == "one_sample" and x["holds"]]
    out["longest_period_passing_at_5e4_s"] = max((x["period_s"] for x in uni
                                                 if x["stiffness_N_per_m"] == 5e4), default=None)
    out["stiffest_wall_passing_at_3.5ms_N_per_m"] = max((x["stiffness_N_per_m"] for x in uni
                                                       if x["period_s"] == 3.5e-3), default=None)
    return out


EXPERIMENT = Experiment("12", "claims_map", exp_claims, options=("workers",))


def merge_results(run_results, path, figure_dir="docs/figures"):
    """Put this experiment's entry of a run into the full results file at `path` (its entry,
    all_pass, the quoted numbers) and copy its figures into figure_dir; atomic."""
    from .quotes import quoted_numbers
    from .results_io import figures_renamed, write_json
    with open(path) as f:
        full = json.load(f)
    entry = run_results["experiments"][KEY]
    for fig in (entry.get("figure"), entry.get("fig8_across_periods", {}).get("figure")):
        if fig:
            shutil.copy(fig, os.path.join(figure_dir, os.path.basename(fig)))
    full["experiments"][KEY] = figures_renamed(json.loads(json.dumps(entry)), figure_dir)
    full["all_pass"] = bool(full["all_pass"]) and all(entry["pass"].values())
    full["quoted"] = quoted_numbers(full)
    write_json(path, full)


def main(argv=None):
    from . import runner
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(prog="python -m sim.exp_claims", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, help="output directory (figures + results.json)")
    ap.add_argument("--fast", action="store_true", help="only the known points (make test)")
    ap.add_argument("--workers", type=int, default=2, help="processes for the cells")
    ap.add_argument("--cells", default=None, metavar="FILE",
                    help="aggregate and plot the cells of an earlier full run "
                         "(its DIR/claims_cells.json) instead of running them")
    ap.add_argument("--results", default=None, metavar="PATH",
                    help="merge the map into this full results file (docs/results.json)")
    a = ap.parse_args(argv)
    if a.workers < 1:
        ap.error("--workers must be >= 1")
    if a.results and a.fast:
        ap.error("--results merges the committed numbers: only without --fast")
    if a.results and not os.path.isfile(a.results):
        ap.error(f"--results {a.results}: no such file (a full run writes it: make experiments)")
    if a.cells and a.fast:
        ap.error("--cells aggregates a full run: not with --fast")
    if a.cells and not os.path.isfile(a.cells):
        ap.error(f"--cells {a.cells}: no such file")
    exp = EXPERIMENT
    if a.cells:
        from functools import partial
        exp = Experiment(EXPERIMENT.id, EXPERIMENT.name, partial(exp_claims, cells_file=a.cells),
                         options=EXPERIMENT.options)
    res = runner.run([exp], a.out, fast=a.fast, workers=a.workers)
    if a.results:
        merge_results(res, a.results)
        log(f"merged {KEY} into {a.results}")
    return 0 if res["all_pass"] else 1


if __name__ == "__main__":
    sys.exit(main())
