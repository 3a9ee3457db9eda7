"""The scaling table: random general-geometry arms of n = 1..N joints, derived, checked and
timed (eq. 8 in C beside Pinocchio C++), and drawn in scaling.png."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from bench.common import (ARGS, ArmSpec, C_FUNCS, PIN_FUNCS, SCALING_SEED, State, TAU, compare,
    flat, log, make_states, run, summarize)
from bench.build import (build_generated_c, load_generated, op_counts, time_derive,
    time_gcc_c)
from bench.peers import parse_time_output, pin_model, pin_model_text, read_check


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
