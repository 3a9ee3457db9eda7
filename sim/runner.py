"""Run registered experiments (sim.registry.Experiment) and write their results.

``run(experiments, out, ...)`` runs a list of them and writes ``out/results.json`` (and a
copy with the quoted numbers, ``--results``); ``main(argv, experiments, prog)`` is the
command line shared by the driver (``python -m sim.experiments``: all of them) and each
experiment module (``python -m sim.exp_<name>``: one). The runner knows no experiment by
name: every choice it makes reads the registry entry.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

from .quotes import quoted_numbers
from .results_io import figures_renamed, write_json
from .scenario import ARM_NAME, PERIOD, log

FIGURE_DIR = "docs/figures"     # where `make experiments` copies the PNGs


def selected(experiments, fast=False, only=None, mismatch_pct=0.0):
    """The entries a run executes: those in `only` (ids), without the full-run variants unless
    this is the full run."""
    full = not fast and only is None and not mismatch_pct
    return [e for e in experiments
            if (only is None or e.id in only) and (full or not e.full_only)]


def run(experiments, out, fast=False, only=None, mismatch_pct=0.0, workers=2, results_path=None,
        animate=False):
    """Run the selected experiments; write out/results.json (and a copy at results_path with
    the figures in FIGURE_DIR and the quoted numbers); return the results."""
    os.makedirs(out, exist_ok=True)
    warnings.simplefilter("ignore", category=UserWarning)     # passivity warnings etc.
    results = {"fast": fast, "mismatch_pct": mismatch_pct, "period_s": PERIOD, "arm": ARM_NAME,
               "command": "python -m sim.experiments " + " ".join(sys.argv[1:]) if sys.argv else "",
               "experiments": {}}
    given = {"mismatch_pct": mismatch_pct, "workers": workers, "animate": animate}
    t_all = time.time()
    for e in selected(experiments, fast, only, mismatch_pct):
        where = os.path.join(out, e.subdir) if e.subdir else out
        os.makedirs(where, exist_ok=True)
        if e.title:
            log(f"[{e.id}] {e.title} ...")
        t0 = time.time()
        r = e.run(where, fast=fast, **{k: given[k] for k in e.options})
        r["wall_time_s"] = time.time() - t0
        results["experiments"][e.key] = r
        log(f"    -> {e.name}: {time.time() - t0:.1f} s, pass: "
            + ", ".join(f"{k}={v}" for k, v in r.get("pass", {}).items()))
    gates = {e.key for e in experiments if e.gate}
    results["wall_time_s"] = time.time() - t_all
    results["all_pass"] = all(all(v for v in r.get("pass", {}).values())
                              for k, r in results["experiments"].items() if k in gates)
    results["quoted"] = quoted_numbers(results)
    path = os.path.join(out, "results.json")
    write_json(path, results)
    if results_path:
        write_json(results_path, figures_renamed(results, FIGURE_DIR))
    log(f"wrote {path}{' and ' + results_path if results_path else ''} ({results['wall_time_s']:.0f} s); "
        f"all pass criteria met: {results['all_pass']}")
    return results


def ids(spec, experiments):
    """'1,5' or 'stability_map' -> the set of ids; ValueError naming an unknown one."""
    names = {e.name: e.id for e in experiments}
    known = {e.id for e in experiments}
    out = set()
    for s in spec.split(","):
        s = s.strip()
        if s in known:
            out.add(s)
        elif s in names:
            out.add(names[s])
        else:
            raise ValueError(s)
    return out


def main(argv, experiments, prog, description=None):
    """The command line over `experiments`; returns the exit code (0: every gate passed)."""
    ap = argparse.ArgumentParser(prog=prog, description=description,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, help="output directory (figures + results.json)")
    ap.add_argument("--fast", action="store_true", help="short horizons, coarse sweeps (tests)")
    ap.add_argument("--only", default=None,
                    help="comma-separated experiment ids or names, e.g. 1,4 or stability_map")
    ap.add_argument("--mismatch", type=float, default=0.0, metavar="PCT",
                    help="controller model parameters off by PCT %% (experiments 1-3)")
    ap.add_argument("--workers", type=int, default=2, help="processes for experiments 5, 6 and 8")
    ap.add_argument("--animate", action="store_true",
                    help="also write a GIF of the arm per experiment that has one (anim_*.gif)")
    ap.add_argument("--video", action="store_true",
                    help="with the GIFs also write each animation as an .mp4 (implies "
                         "--animate; needs imageio-ffmpeg: pip install -e '.[video]')")
    ap.add_argument("--results", default=None, metavar="PATH",
                    help="also write the results (with the quoted numbers) to PATH, "
                         "e.g. docs/results.json")
    ap.add_argument("--quiet", action="store_true",
                    help="no progress lines (each experiment's start and result, and the "
                         "simulations' line every few seconds); errors still print")
    ap.add_argument("--backend", choices=("auto", "python"), default=None,
                    help="auto (default): the generated C model and C control step where the "
                         "arm's library is built (make derive); python: the pure-Python "
                         "reference (same results to 1e-9, slower)")
    a = ap.parse_args(argv)
    if a.quiet:
        from .progress import set_quiet
        set_quiet(True)                               # the worker processes inherit it
    if a.backend:
        from .simulator import BACKEND_ENV
        os.environ[BACKEND_ENV] = a.backend          # the worker processes inherit it
    only = None
    if a.only is not None:
        try:
            only = ids(a.only, experiments)
        except ValueError as e:
            ap.error(f"--only: unknown experiment {e}; ids {sorted(x.id for x in experiments)} "
                     f"or names {', '.join(x.name for x in experiments)}")
    if a.workers < 1:
        ap.error("--workers must be >= 1")
    if a.results and (a.fast or only is not None or a.mismatch or len(experiments) == 1):
        ap.error("--results writes the committed numbers: only with the full run "
                 "(python -m sim.experiments, no --fast, --only or --mismatch)")
    if a.video:
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            ap.error("--video needs imageio-ffmpeg: pip install -e '.[video]'")
    res = run(experiments, a.out, fast=a.fast, only=only, mismatch_pct=a.mismatch,
              workers=a.workers, results_path=a.results,
              animate="video" if a.video else a.animate)
    return 0 if res["all_pass"] else 1


def main_one(experiment, doc=None):
    """``python -m sim.exp_<name> --out DIR [--fast] ...``: one experiment, the driver's options."""
    module = experiment.run.__module__
    if module == "__main__":        # python -m sim.exp_<name>: the module's real name
        module = getattr(sys.modules["__main__"].__spec__, "name", module)
    sys.exit(main(sys.argv[1:], [experiment], f"python -m {module}", doc))
