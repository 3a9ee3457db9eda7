"""Benchmarks against peers: `make bench` runs this script, the driver (modules:
bench/common.py shared pieces, build.py builds and derive timing, peers.py the peers,
arm_bench.py one named arm, scaling.py the scaling table and figure, targets.py the
targets, analysis.py the misses explained, report.py with results.md.j2 the report).

    python bench/run.py                 # full run: writes bench/results.md, results.json, scaling.png
    python bench/run.py --smoke --out D # tiny counts, default arm and n = 1..2 (used by make test)

One run measures, side by side and from the same inputs:

* per arm -- tachi_dd3 (arms/tachi_dd3.toml), the UR5 and the Panda (from their URDFs in
  tests/data/robots/) -- eq. 8 and the other benchmarked functions: the generated C at -O2
  and -O3 -march=native against Pinocchio C++, the generated Python against Pinocchio from
  Python, a CasADi Function of the same SX graphs and (where the closed form is tried)
  SymPy lambdify; the eq. 8 op count, the cold derive time, the generated .c size and its
  `gcc -std=c99 -O2 -c` time. For the UR5 and the Panda, Pinocchio loads the ORIGINAL URDF
  (`buildModelFromUrdf`; the Panda reduced with its fingers locked at 0);
* a scaling table over random general-geometry arms, n = 1..12 (fixed seeds): cold derive,
  eq. 8 ops, .c size, C ns per call of eq. 8 beside Pinocchio C++ on the URDF the generator
  exports; drawn in scaling.png;
* the recursive-formulation targets (and the first-phase ones that still apply) with pass / miss.

Order of work, so that nothing timed overlaps anything else this script starts:

A. derive timing (fresh processes `python -m derive ... --force --out TMP`; the code that is
   benchmarked is the output of the last cold run) and `gcc -O2 -c` timing, per arm and per
   random arm;
B. the Pinocchio C++ harness build starts in the background if it is not cached (ONE build
   for every arm: the joint count is read at run time); meanwhile the C harnesses are built
   and every implementation is CHECKED against the generated Python at every state to 1e-9
   (|peer - ours| <= 1e-9 max(1, |ours|)); the run stops with exit code 1 if one disagrees;
C. timing: C per call in ns (cycling through a ring of states, outputs summed into a sink),
   Python per call in us from Python floats; repeats interleaved between implementations;
D. the scaling table's C and Pinocchio C++ timing (eq. 8 only, fewer calls);
E. results.json, results.md and scaling.png.

Nothing here asserts a timing; tests/test_bench_smoke.py runs `--smoke` so the script
cannot rot.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))     # `python bench/run.py` as well as `python -m bench.run`

from bench.arm_bench import ArmBench  # noqa: E402
from bench.analysis import analysis  # noqa: E402
from bench.build import PinBuild, startup_costs  # noqa: E402
from bench.common import (BENCH, BenchError, SCALING_SEED, SPECS, git_info, log,  # noqa: E402
    machine_info, versions)
from bench.report import COMMAND, write_report  # noqa: E402
from bench.scaling import Scaling, plot_scaling  # noqa: E402
# results.json keeps the historical keys "targets9" (recursive_targets) and "targets6"
# (default_arm_targets), which tests/test_bench_smoke.py and older results files use
from bench.targets import default_arm_targets, recursive_targets  # noqa: E402


# ------------------------------------------------------------------ the control step hook
def control_step_hook() -> dict:
    """The whole control step is measured by bench/runtime_step.py (run right after this
    script by `make bench`, same machine): its C step (generated/<arm>/<arm>_step.c, built
    from templates/runtime) and its Python step, beside a Pinocchio-based Python step.
    This reports the figures of its last run from bench/runtime_results.md."""
    res = BENCH / "runtime_results.md"
    if not res.exists():
        return {"status": "not measured yet: run `python bench/runtime_step.py`", "files": []}
    rows = [ln for ln in res.read_text().splitlines()
            if ln.startswith("| pure Python") or ln.startswith("| generated C")
            or ln.startswith("| Pinocchio")]
    return {"status": "measured by `bench/runtime_step.py` (part of `make bench`, run after "
                      "this script, so these are the figures of its previous run), see "
                      "[runtime_results.md](runtime_results.md):\n\n"
                      "| step | time per step | target | share of the paper's 3.5 ms period |\n"
                      "|---|---|---|---|\n" + "\n".join(rows),
            "files": ["generated/tachi_dd3/tachi_dd3_step.c", "runtime/controller.py"]}
# ------------------------------------------------------------------ main
def _ns(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        if "-" in part:
            a, b = part.split("-")
            out += list(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bench/run.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--arms", default=None,
                    help=f"comma-separated arms of {', '.join(SPECS)} (default: all; "
                         "--smoke: tachi_dd3)")
    ap.add_argument("--scaling", default=None,
                    help="joint counts of the scaling table, e.g. 1-12 (default; --smoke: "
                         "1-2); 'none' to skip")
    ap.add_argument("--out", default=None, help="where results.md/.json and scaling.png go "
                                                "(default bench/)")
    ap.add_argument("--build-dir", default=None, help="build directory (default bench/build)")
    ap.add_argument("--smoke", action="store_true",
                    help="tiny counts, for tests; requires --out (never writes bench/results.*)")
    ap.add_argument("--states", type=int, default=None, help="ring size (power of two)")
    ap.add_argument("--c-calls", type=int, default=None, help="C calls per repeat (3 joints)")
    ap.add_argument("--py-calls", type=int, default=None, help="Python calls per repeat")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--derive-runs", type=int, default=None)
    ap.add_argument("--scaling-calls", type=int, default=None,
                    help="C calls per repeat in the scaling table (3 joints)")
    ap.add_argument("--report-only", default=None, metavar="RESULTS.json",
                    help="measure nothing: rewrite results.md, results.json (targets, "
                         "analysis, control-step figures) and scaling.png in --out from an "
                         "existing results.json")
    args = ap.parse_args(argv)

    if args.report_only:
        R = json.loads(Path(args.report_only).read_text())
        out = Path(args.out) if args.out else BENCH
        out.mkdir(parents=True, exist_ok=True)
        R["control_step"] = control_step_hook()
        R["targets9"], R["targets6"] = recursive_targets(R), default_arm_targets(R)
        R["analysis"] = analysis(R)
        if R.get("scaling", {}).get("rows") and plot_scaling(R["scaling"]["rows"], R["arms"],
                                                             out / "scaling.png"):
            R["scaling"]["png"] = "scaling.png"
        (out / "results.json").write_text(json.dumps(R, indent=1, sort_keys=False) + "\n")
        write_report(R, out)
        log(f"rewrote {out / 'results.md'} and results.json from {args.report_only}")
        return 0

    smoke = args.smoke
    if smoke and not args.out:
        ap.error("--smoke needs --out (a smoke run must not overwrite bench/results.*)")
    out = Path(args.out) if args.out else BENCH
    out.mkdir(parents=True, exist_ok=True)
    build = Path(args.build_dir) if args.build_dir else BENCH / "build"
    build.mkdir(parents=True, exist_ok=True)
    nstates = args.states or (64 if smoke else 1024)
    if nstates & (nstates - 1):
        ap.error("--states must be a power of two")
    arm_keys = [k.strip() for k in (args.arms or ("tachi_dd3" if smoke else ",".join(SPECS)))
                .split(",") if k.strip()]
    for k in arm_keys:
        if k not in SPECS:
            ap.error(f"--arms: unknown arm {k!r} (choose from {', '.join(SPECS)})")
    scaling_text = args.scaling or ("1-2" if smoke else "1-12")
    ns = [] if scaling_text == "none" else _ns(scaling_text)
    ctx = {"smoke": smoke, "nstates": nstates,
           "c_calls": args.c_calls or (20_000 if smoke else 600_000),
           "py_calls": args.py_calls or (256 if smoke else 8192),
           "repeats": args.repeats or (2 if smoke else 9),
           "derive_runs": args.derive_runs or (1 if smoke else 3),
           "scaling_calls": args.scaling_calls or (5_000 if smoke else 200_000),
           "scaling_repeats": 1 if smoke else 5,
           "scaling_derive_runs": 1 if smoke else 2,
           "scaling_states": 64 if smoke else 256}
    t_start = time.perf_counter()

    try:
        import pinocchio as pin
    except ImportError:
        pin = None
    R: dict = {"smoke": smoke, "date": _dt.datetime.now(_dt.timezone.utc).isoformat(
        timespec="seconds"), "command": ("python bench/run.py " + " ".join(
            argv if argv is not None else sys.argv[1:])).strip(),
        "regenerate": COMMAND, "machine": machine_info(), "versions": versions(pin),
        "git": git_info(),
        "params": {"states": nstates, "c_calls": ctx["c_calls"], "c_repeats": ctx["repeats"],
                   "py_calls": ctx["py_calls"], "py_repeats": ctx["repeats"],
                   "derive_runs": ctx["derive_runs"],
                   "scaling_derive_runs": ctx["scaling_derive_runs"], "arms": arm_keys,
                   "scaling_n": ns},
        "arms": {}}
    work = Path(tempfile.mkdtemp(prefix="bench-run-"))     # transient files of this run
    ctx["work"] = work
    try:
        # A. derivation and gcc timing, nothing else running
        R["startup"] = startup_costs()
        benches = [ArmBench(SPECS[k], ctx) for k in arm_keys]
        for b in benches:
            b.derive_phase()
        scaling = Scaling(ns, ctx) if ns else None
        if scaling:
            scaling.derive_phase()

        # B. the Pinocchio C++ build (background, if not cached), builds and agreement
        pinb = None
        if pin is not None:
            allow = (not smoke) or os.environ.get("BENCH_SMOKE_CXX") == "1"
            pinb = PinBuild(build, R["versions"]["pinocchio"], allow_compile=allow)
            R["pinocchio_cxx_flags"] = pinb.flags
        for b in benches:
            b.check_phase(pin)
        pin_exe, reason = None, "pinocchio not installed"
        if pinb is not None:
            pin_exe = pinb.wait()
            reason = pinb.reason
            R["pinocchio_cxx_compile_s"] = pinb.compile_s
            if pin_exe is None and not smoke:
                raise BenchError(f"Pinocchio C++ harness unavailable: {pinb.reason}")
        for b in benches:
            b.check_pin_cxx(pin_exe, reason)
        log("all implementations agree to 1e-9; timing")

        # C. timing
        for b in benches:
            b.time_phase()
            R["arms"][b.spec.key] = b.R

        # D. scaling
        if scaling:
            scaling.run_phase(pin, pin_exe)
            R["scaling"] = {"rows": scaling.rows, "params": {
                "calls": ctx["scaling_calls"], "repeats": ctx["scaling_repeats"],
                "states": ctx["scaling_states"], "seed": f"{SCALING_SEED} + n"}}
            rows = [r for r in scaling.rows if r.get("pinocchio_ns")]
            if len(rows) >= 2:
                a, b_ = rows[0], rows[-1]
                R["scaling"]["fit"] = (
                    f"From n = {a['n']} to n = {b_['n']}: eq. 8 ops x{b_['eq8_ops'] / a['eq8_ops']:.1f}, "
                    f"C ns x{b_['c_ns']['min'] / a['c_ns']['min']:.1f}, Pinocchio C++ ns "
                    f"x{b_['pinocchio_ns']['min'] / a['pinocchio_ns']['min']:.1f}, .c size "
                    f"x{b_['c_bytes'] / a['c_bytes']:.1f}, cold derive "
                    f"x{b_['derive_cold_s'] / a['derive_cold_s']:.1f}.")
            png = out / "scaling.png"
            if plot_scaling(scaling.rows, R["arms"], png):
                R["scaling"]["png"] = png.name
    finally:
        shutil.rmtree(work, ignore_errors=True)

    # E. report
    R["control_step"] = control_step_hook()
    R["targets9"] = recursive_targets(R)
    R["targets6"] = default_arm_targets(R)
    R["analysis"] = analysis(R)
    R["wall_s"] = time.perf_counter() - t_start
    try:
        R["machine"]["loadavg_at_end"] = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        pass

    def clean(x):
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        if isinstance(x, Path):
            return str(x)
        return x
    (out / "results.json").write_text(json.dumps(clean(R), indent=1, sort_keys=False) + "\n")
    write_report(R, out)
    log(f"wrote {out / 'results.md'} and {out / 'results.json'} in {R['wall_s']:.0f} s")
    for row in R["targets9"]:
        for k, x in row["checks"].items():
            log(f"  target, {row['arm']}, {k}: {x['measured']} (target {x['target']}): "
                f"{'pass' if x['pass'] else 'MISS' if x['pass'] is False else 'n/a'}")
    for t in R["targets6"]:
        log(f"  first-phase target, {t['what']}: {t['measured']} (target {t['target']}): "
            f"{'pass' if t['pass'] else 'MISS' if t['pass'] is False else 'n/a'}")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except BenchError as e:
        print(f"bench: error: {e}", file=sys.stderr)
        sys.exit(1)
