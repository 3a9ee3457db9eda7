"""Benchmarks against peers: `make bench` runs this script (modules: bench/common.py,
bench/build.py, bench/peers.py, bench/report.py).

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

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))     # `python bench/run.py` as well as `python -m bench.run`

from bench.common import (ARGS, ArmSpec, BENCH, BenchError, C_FUNCS, PIN_FUNCS, ROOT,
    SCALING_SEED, SPECS, State, TAU, compare, flat, git_info, log, machine_info, make_states,
    run, summarize, versions)
from bench.build import (C_OPTS, PinBuild, build_casadi_route, build_generated_c,
    generated_up_to_date, load_generated, op_counts, startup_costs, time_derive, time_gcc_c,
    time_make_derive)
from bench.peers import (PinPython, _noop, casadi_functions, parse_time_output, pin_model,
    pin_model_text, read_check, sympy_functions, time_python)
from bench.report import (COMMAND, analysis, targets6, targets9, write_report)  # noqa: E402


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


# ------------------------------------------------------------------ one arm
class ArmBench:
    """Everything measured for one arm, in the phases of the module docstring."""

    def __init__(self, spec: ArmSpec, ctx: dict):
        self.spec, self.ctx = spec, ctx
        self.R: dict = {"source": spec.cli_text, "what": spec.what}

    # A: derivation and gcc timing (nothing else running)
    def derive_phase(self):
        from derive.armload import load_arm
        from derive.dynamics import closed_form_outlook
        ctx, spec, R = self.ctx, self.spec, self.R
        self.arm = load_arm(spec.path, tip=spec.tip)
        self.module = self.arm.name
        self.n = self.arm.n
        R.update({"module": self.module, "n": self.n,
                  "closed_form_outlook": closed_form_outlook(self.arm)})
        log(f"{self.module}: timing the derivation ({ctx['derive_runs']} cold runs)")
        gen_root = ctx["work"] / f"gen_{spec.key}"
        R["derive"] = time_derive(spec, ctx["derive_runs"], gen_root)
        self.code_dir = gen_root / self.module
        if spec.key == "tachi_dd3":
            committed = ROOT / "generated" / self.module
            R["committed_generated_up_to_date"] = generated_up_to_date(spec.path, committed)
            # the committed code against this run's fresh output, file by file
            # (manifest.json aside: its fingerprint covers the generator's sources too)
            names = sorted(p.name for p in self.code_dir.iterdir() if p.name != "manifest.json")
            R["committed_generated_same_code"] = all(
                (committed / nm).is_file() and (committed / nm).read_bytes() ==
                (self.code_dir / nm).read_bytes() for nm in names)
            if not ctx["smoke"] and R["committed_generated_up_to_date"]:
                R["derive"]["make_derive_nochange_s"] = time_make_derive(ctx["derive_runs"])
        c_file = self.code_dir / f"{self.module}.c"
        R["c_bytes"] = c_file.stat().st_size
        R["py_bytes"] = (self.code_dir / f"{self.module}.py").stat().st_size
        self.obj_o2 = ctx["work"] / f"{spec.key}_O2.o"
        R["gcc_O2_c_s"] = time_gcc_c(c_file, self.obj_o2, ctx["derive_runs"])
        R["ops"] = op_counts(self.code_dir, self.module)
        R["ops_all"] = {"total": sum(o["total"] for o in R["ops"].values()),
                        "functions": len(R["ops"])}

    # B: builds and agreement checks (the Pinocchio C++ build may run in the background)
    def check_phase(self, pin):
        ctx, spec, R, n, module = self.ctx, self.spec, self.R, self.n, self.module
        work, nstates = ctx["work"], ctx["nstates"]
        R["agreement"] = {}
        self.gen = load_generated(self.code_dir, module, tag=spec.key + "_")
        states = make_states(self.arm, self.gen, nstates)
        self.sfile = work / f"states_{spec.key}_{nstates}.bin"
        states.tofile(self.sfile)
        self.S = [State(row, n) for row in states]
        self.ref, self.sizes = {}, {}
        for f in C_FUNCS:
            fn = getattr(self.gen, f)
            self.ref[f] = np.array([flat(fn(*[s.py[k] for k in ARGS[f]])) for s in self.S])
            self.sizes[f] = self.ref[f].shape[1]
        full = spec.key == "tachi_dd3" and not ctx["smoke"]
        log(f"{module}: building the generated-C harness (-O2, -O3 -march=native"
            + (", CasADi C route)" if full else ")"))
        # the smoke run skips the FMA-contracted build and the CasADi C route (time)
        opts = C_OPTS if not ctx["smoke"] else {k: C_OPTS[k] for k in ("O2", "O3_native")}
        self.cexe = build_generated_c(self.code_dir, module, n, work, opts,
                                      objects={"O2": self.obj_o2})
        if full:
            self.cexe.update(build_casadi_route(spec, module, n, work))
        for key, e in self.cexe.items():
            chk = work / f"check_{spec.key}_{key}.bin"
            run([e["exe"], "check", self.sfile, nstates, chk])
            got = read_check(chk, C_FUNCS, self.sizes, nstates)
            R["agreement"][f"generated C {key}"] = {
                f: compare(f, f"{module} C {key}", self.ref[f], got[f]) for f in C_FUNCS}
        self.pinpy = None
        if pin is not None:
            pmodel, fid, desc = pin_model(pin, spec, self.arm, self.code_dir, module)
            R["pinocchio_model"] = desc
            self.pinpy = PinPython(pin, pmodel, self.arm, fid)
            R["agreement"]["Pinocchio Python"] = {
                f: compare(f, f"{module} Pinocchio Python", self.ref[f],
                           [flat(getattr(self.pinpy, f)(*PinPython.args(f, s))) for s in self.S])
                for f in PIN_FUNCS}
            self.mfile = work / f"pin_model_{spec.key}.txt"
            self.mfile.write_text(pin_model_text(pin, pmodel, self.arm, fid))
        else:
            R["agreement"]["Pinocchio Python"] = "skipped: pinocchio not installed"
        log(f"{module}: building the CasADi" + ("" if R["closed_form_outlook"] else
                                              " and SymPy") + " peers")
        self.cas, cas_s, forms = casadi_functions(self.arm, R["ops"])
        R["casadi_formulations"] = forms
        R["setup_s"] = {"casadi_functions": cas_s}
        R["agreement"]["CasADi Function"] = {
            f: compare(f, f"{module} CasADi", self.ref[f],
                       [flat(self.cas[f](*[s.py[k] for k in ARGS[f]])) for s in self.S])
            for f in C_FUNCS}
        self.sym = {}
        if R["closed_form_outlook"]:
            R["sympy"] = (f"not run: the closed form is not tried for this arm "
                          f"({R['closed_form_outlook']})")
            R["agreement"]["SymPy lambdify"] = f"skipped: {R['sympy']}"
        else:
            self.sym, src, sym_s = sympy_functions(self.arm)
            R["sympy"] = src
            R["setup_s"]["sympy_lambdify"] = sym_s
            R["agreement"]["SymPy lambdify"] = {
                f: compare(f, f"{module} SymPy", self.ref[f],
                           [flat(self.sym[f](*[s.py[k] for k in ARGS[f]])) for s in self.S])
                for f in self.sym}

    def check_pin_cxx(self, pin_exe, reason: str):
        R, work, nstates = self.R, self.ctx["work"], self.ctx["nstates"]
        self.pin_exe = pin_exe if self.pinpy is not None else None
        if self.pin_exe is None:
            R["agreement"]["Pinocchio C++"] = f"skipped: {reason or 'pinocchio not installed'}"
            return
        chk = work / f"check_{self.spec.key}_pinocchio.bin"
        run([pin_exe, "check", self.mfile, self.sfile, nstates, chk])
        got = read_check(chk, PIN_FUNCS, self.sizes, nstates)
        R["agreement"]["Pinocchio C++"] = {
            f: compare(f, f"{self.module} Pinocchio C++", self.ref[f], got[f])
            for f in PIN_FUNCS}

    # C: timing
    def time_phase(self):
        ctx, R, nstates = self.ctx, self.R, self.ctx["nstates"]
        repeats = ctx["repeats"]
        # fewer calls for longer arms, so each repeat of each function lasts about as long
        c_calls = max(1000, ctx["c_calls"] * 3 // max(self.n, 3))
        pin_calls = max(c_calls // 4, 500)
        log(f"{self.module}: timing C ({c_calls:,} calls per repeat, Pinocchio {pin_calls:,}) "
            f"and Python")
        raw_c: dict = {key: {} for key in list(self.cexe) + (["pinocchio"] if self.pin_exe else [])}
        # interleaved function by function (ours, each peer, the next function, ...; then
        # the next repeat): the k-th samples of every implementation of one function are
        # taken within a fraction of a second of each other, so a burst of load from
        # elsewhere on the machine does not favour one of them
        for _ in range(repeats):
            for f in ["noop", "trig_floor"] + C_FUNCS:
                for key, e in self.cexe.items():
                    r = run([e["exe"], "time", self.sfile, nstates, c_calls, 1, f])
                    for g, v in parse_time_output(r.stdout).items():
                        raw_c[key].setdefault(g, []).extend(v)
                if self.pin_exe is not None and f in PIN_FUNCS:
                    r = run([self.pin_exe, "time", self.mfile, self.sfile, nstates, pin_calls,
                             1, f])
                    for g, v in parse_time_output(r.stdout).items():
                        raw_c["pinocchio"].setdefault(g, []).extend(v)
        C = {key: {f: summarize(v) for f, v in per.items()} for key, per in raw_c.items()}
        for key, e in self.cexe.items():
            C[key + "_flags"] = e["flags"]
        C["calls"] = {"ours": c_calls, "pinocchio": pin_calls if self.pin_exe else None}
        R["c"] = C

        import casadi as ca
        py_calls = ctx["py_calls"]
        impls = {"ours": {}, "pinocchio": {}, "casadi": {}, "sympy": {}, "casadi_dm_inputs": {}}
        for f in C_FUNCS:
            pyargs = [tuple(s.py[k] for k in ARGS[f]) for s in self.S]
            impls["ours"][f] = (getattr(self.gen, f), pyargs, py_calls)
            if self.pinpy is not None and f in PIN_FUNCS:
                impls["pinocchio"][f] = (getattr(self.pinpy, f),
                                         [PinPython.args(f, s) for s in self.S], py_calls // 2)
            impls["casadi"][f] = (self.cas[f], pyargs, max(py_calls // 16, 64))
            if f in self.sym:
                impls["sympy"][f] = (self.sym[f], pyargs, py_calls // 2)
        # CasADi with its inputs already converted to DM (converting Python lists dominates)
        impls["casadi_dm_inputs"][TAU] = (self.cas[TAU], [tuple(ca.DM(s.py[k]) for k in ARGS[TAU])
                                                          for s in self.S],
                                          max(py_calls // 16, 64))
        impls["noop"] = {"noop": (_noop, [tuple(s.py[k] for k in ARGS[TAU]) for s in self.S],
                                  py_calls)}
        raw_p: dict = {name: {} for name in impls}
        for _ in range(repeats):
            for f in C_FUNCS + ["noop"]:
                for name, per in impls.items():
                    if f in per:
                        fn, arglist, calls = per[f]
                        raw_p[name].setdefault(f, []).extend(time_python(fn, arglist, calls, 1))
        P = {name: {f: summarize(v) for f, v in per.items()} for name, per in raw_p.items()}
        P["noop"] = P["noop"]["noop"]
        R["python"] = P


# ------------------------------------------------------------------ scaling
class Scaling:
    """Random general-geometry arms of n = 1..N joints (seed SCALING_SEED + n): cold derive,
    eq. 8 ops, .c size, gcc -O2 -c, and the C ns per call of eq. 8 beside Pinocchio C++ on
    the URDF the generator exports."""

    def __init__(self, ns: list[int], ctx: dict):
        self.ns, self.ctx = ns, ctx
        self.rows: list[dict] = []

    def derive_phase(self):
        from derive.random_arm import random_arm
        from derive.armwrite import resolved_arm_text
        work = self.ctx["work"] / "scaling"
        work.mkdir(parents=True, exist_ok=True)
        self.items = []
        for n in self.ns:
            arm = random_arm(np.random.default_rng(SCALING_SEED + n), n)
            path = work / f"{arm.name}.toml"
            path.write_text(resolved_arm_text(arm, f"random_arm(np.random.default_rng("
                                                   f"{SCALING_SEED + n}), {n})"))
            spec = ArmSpec(arm.name, path)
            log(f"scaling: n = {n}: cold derive")
            D = time_derive(spec, self.ctx["scaling_derive_runs"], work / "gen", nochange_reps=0)
            code = work / "gen" / arm.name
            c_file = code / f"{arm.name}.c"
            obj = work / f"{arm.name}_O2.o"
            g = time_gcc_c(c_file, obj, 1)
            ops = op_counts(code, arm.name)
            row = {"n": n, "seed": SCALING_SEED + n, "arm": arm.name,
                   "derive_cold_s": D["cold_s"]["min"], "derive_runs": D["cold_s"]["n"],
                   "derive_cold_cpu_s": D["cold_cpu_s"]["min"], "stages_s": D["stages_s"],
                   "notes": D.get("notes", []),
                   "eq8_ops": ops[TAU]["total"], "eq8_formulation": ops[TAU].get("formulation"),
                   "c_bytes": c_file.stat().st_size, "gcc_O2_c_s": g["min"]}
            self.rows.append(row)
            self.items.append((row, arm, code, obj))

    def run_phase(self, pin, pin_exe):
        ctx = self.ctx
        work, nstates = ctx["work"] / "scaling", ctx["scaling_states"]
        for row, arm, code, obj in self.items:
            n, module = arm.n, arm.name
            gen = load_generated(code, module, tag="scaling_")
            states = make_states(arm, gen, nstates)
            sfile = work / f"states_{module}.bin"
            states.tofile(sfile)
            S = [State(r, n) for r in states]
            ref = {f: np.array([flat(getattr(gen, f)(*[s.py[k] for k in ARGS[f]])) for s in S])
                   for f in C_FUNCS}
            sizes = {f: ref[f].shape[1] for f in C_FUNCS}
            exe = build_generated_c(code, module, n, work, {"O2": ["-O2"]},
                                    objects={"O2": obj})["O2"]["exe"]
            chk = work / f"check_{module}.bin"
            run([exe, "check", sfile, nstates, chk])
            got = read_check(chk, C_FUNCS, sizes, nstates)
            agr = {"generated C O2": {f: compare(f, f"{module} C O2", ref[f], got[f])
                                      for f in C_FUNCS}}
            mfile = None
            if pin is not None and pin_exe is not None:
                pmodel, fid, desc = pin_model(pin, None, arm, code, module)
                mfile = work / f"pin_model_{module}.txt"
                mfile.write_text(pin_model_text(pin, pmodel, arm, fid))
                chk = work / f"check_{module}_pin.bin"
                run([pin_exe, "check", mfile, sfile, nstates, chk])
                got = read_check(chk, PIN_FUNCS, sizes, nstates)
                agr["Pinocchio C++"] = {f: compare(f, f"{module} Pinocchio C++", ref[f], got[f])
                                        for f in PIN_FUNCS}
            row["agreement"] = agr
            calls = max(500, ctx["scaling_calls"] * 3 // max(n, 3))
            pcalls = max(250, calls // 4)
            log(f"scaling: n = {n}: timing eq. 8 in C ({calls:,} calls) and Pinocchio C++")
            ours, theirs = [], []
            for _ in range(ctx["scaling_repeats"]):
                r = run([exe, "time", sfile, nstates, calls, 1, TAU])
                ours += parse_time_output(r.stdout)[TAU]
                if mfile is not None:
                    r = run([pin_exe, "time", mfile, sfile, nstates, pcalls, 1, TAU])
                    theirs += parse_time_output(r.stdout)[TAU]
            row["c_ns"] = summarize(ours)
            row["pinocchio_ns"] = summarize(theirs) if theirs else None
            row["calls"] = {"ours": calls, "pinocchio": pcalls if theirs else None}


def plot_scaling(rows: list[dict], arms: dict, path: Path) -> bool:
    """bench/scaling.png: derive time, eq. 8 ops, .c size and ns per call against n, log
    scale; the named arms as separate markers."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    ns = [r["n"] for r in rows]
    fig, axes = plt.subplots(2, 2, figsize=(10, 7.5))
    panels = [
        (axes[0][0], "cold derive, s", [("random arms", [r["derive_cold_s"] for r in rows], "o-")],
         lambda a: a["derive"]["cold_s"]["min"]),
        (axes[0][1], "eq. 8 operations", [("random arms", [r["eq8_ops"] for r in rows], "o-")],
         lambda a: a["ops"][TAU]["total"]),
        (axes[1][0], "generated .c, KB", [("random arms", [r["c_bytes"] / 1024 for r in rows], "o-")],
         lambda a: a["c_bytes"] / 1024),
        (axes[1][1], "eq. 8, ns per call",
         [("ours, C -O2 (random arms)", [r["c_ns"]["min"] for r in rows], "o-"),
          ("Pinocchio C++ (random arms)",
           [r["pinocchio_ns"]["min"] if r.get("pinocchio_ns") else float("nan")
            for r in rows], "s--")],
         None),
    ]
    markers = {"tachi_dd3": "^", "ur5": "D", "panda": "*"}
    for ax, title, series, named in panels:
        for label, ys, style in series:
            ax.plot(ns, ys, style, label=label, ms=4)
        for key, a in arms.items():
            if "n" not in a:
                continue
            try:
                if named is not None:
                    ax.plot([a["n"]], [named(a)], markers.get(key, "x"), ms=9, ls="none",
                            label=key)
                else:
                    ax.plot([a["n"]], [a["c"]["O2"][TAU]["min"]], markers.get(key, "x"),
                            ms=9, ls="none", color="C0", label=f"{key}, ours")
                    pc = a["c"].get("pinocchio", {}).get(TAU)
                    if pc:
                        ax.plot([a["n"]], [pc["min"]], markers.get(key, "x"), ms=9,
                                ls="none", color="C1", label=f"{key}, Pinocchio")
            except (KeyError, TypeError):
                pass
        ax.set_yscale("log")
        ax.set_xlabel("joints n")
        ax.set_title(title)
        ax.set_xticks(ns)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6, loc="upper left" if named is not None else "lower right",
                  ncol=2 if named is None else 1)
    fig.suptitle("Scaling with the number of joints (random general-geometry arms; "
                 "named arms as markers)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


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
        R["targets9"], R["targets6"] = targets9(R), targets6(R)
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
    R["targets9"] = targets9(R)
    R["targets6"] = targets6(R)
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
