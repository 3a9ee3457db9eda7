"""The benchmark's targets and its report: results.json, results.md and scaling.png."""
from __future__ import annotations

import statistics
from pathlib import Path

from bench.common import (C_FUNCS, LABELS, PIN_FUNCS, SCALING_SEED, SEED,
    TARGET9_RANDOM7_DERIVE_S, TARGETS6, TARGETS9, TAU, TOL)


# ------------------------------------------------------------------ targets
def ratio(peer: dict | None, ours: dict | None) -> float | None:
    """peer / ours, best against best: the minimum over the repeats of each. Other jobs on
    a shared machine only ever add time, and they slow the implementations unequally (NumPy-
    and allocation-heavy Pinocchio-Python more than the generated code, for instance), so
    the minima are the most comparable figures; ratio_pairs() is the alternative."""
    if not peer or not ours:
        return None
    return peer["min"] / ours["min"]


def ratio_pairs(peer: dict | None, ours: dict | None) -> float | None:
    """peer / ours as the median of the per-repeat ratios (the k-th samples of the two were
    taken one right after the other), or None without paired samples."""
    if not peer or not ours:
        return None
    a, b = peer.get("samples"), ours.get("samples")
    if a and b and len(a) == len(b):
        return statistics.median(x / y for x, y in zip(a, b))
    return None


def _get(d, *keys):
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


def targets9(R: dict) -> list[dict]:
    """Issue 9's target table: one row per arm, one check per target, each pass / miss."""
    rows = []
    for key, T in TARGETS9.items():
        a = R["arms"].get(key)
        if not a:
            continue
        checks = {}
        c2, c3 = _get(a, "c", "O2", TAU), _get(a, "c", "O3_native", TAU)
        pc = _get(a, "c", "pinocchio", TAU)
        rc, rc3 = ratio(pc, c2), ratio(pc, c3)
        checks["c_ratio"] = {"target": f">= {T['c_ratio']:g}x", "value": rc,
                             "measured": f"{rc:.1f}x (-O3n {rc3:.1f}x)" if rc else "n/a",
                             "pass": rc >= T["c_ratio"] if rc else None}
        ops = a["ops"][TAU]["total"]
        checks["ops"] = {"target": f"<= {T['ops']:,} ops", "value": ops,
                         "measured": f"{ops:,} ops", "pass": ops <= T["ops"]}
        rp = ratio(_get(a, "python", "pinocchio", TAU), _get(a, "python", "ours", TAU))
        checks["py_ratio"] = {"target": f">= {T['py_ratio']:g}x", "value": rp,
                              "measured": f"{rp:.1f}x" if rp else "n/a",
                              "pass": rp >= T["py_ratio"] if rp else None}
        # absolute times: best of the runs (the minimum is the figure least disturbed by
        # other jobs on the machine, as timeit's documentation argues); medians in the tables
        ds = a["derive"]["cold_s"]["min"]
        checks["derive_s"] = {"target": f"<= {T['derive_s']:g} s", "value": ds,
                              "measured": f"{ds:.2f} s", "pass": ds <= T["derive_s"]}
        if "c_kb" in T:
            kb = a["c_bytes"] / 1024
            checks["c_kb"] = {"target": f"<= {T['c_kb']} KB", "value": kb,
                              "measured": f"{kb:.0f} KB", "pass": kb <= T["c_kb"]}
            gs = a["gcc_O2_c_s"]["min"]
            checks["gcc_s"] = {"target": f"<= {T['gcc_s']:g} s", "value": gs,
                               "measured": f"{gs:.2f} s", "pass": gs <= T["gcc_s"]}
        rows.append({"arm": key, "checks": checks})
    r7 = next((r for r in R.get("scaling", {}).get("rows", []) if r["n"] == 7), None)
    if r7:
        ds = r7["derive_cold_s"]
        rows.append({"arm": "random 7-joint arm", "checks": {
            "derive_s": {"target": f"<= {TARGET9_RANDOM7_DERIVE_S:g} s", "value": ds,
                         "measured": f"{ds:.2f} s (seed {r7['seed']})",
                         "pass": ds <= TARGET9_RANDOM7_DERIVE_S}}})
    return rows


def targets6(R: dict) -> list[dict]:
    a = R["arms"].get("tachi_dd3")
    if not a:
        return []
    C, P, D = a["c"], a["python"], a["derive"]
    c2, c3 = C["O2"].get(TAU), C["O3_native"].get(TAU)
    pc = C.get("pinocchio", {}).get(TAU)
    py, pp = P["ours"].get(TAU), P["pinocchio"].get(TAU)
    ops = a["ops"].get(TAU, {}).get("total")
    rc, rp = ratio(pc, c2), ratio(pp, py)
    out = [
        {"key": "tau_c_ns", "what": "eq. 8 torque in C, ns per call", "target": "<= 50 ns",
         "measured": f"{c2['min']:.1f} ns at -O2 ({c3['min']:.1f} at -O3 -march=native; "
                     f"medians {c2['median']:.1f} and {c3['median']:.1f})"
         if c2 else "n/a", "pass": c2["min"] <= TARGETS6["tau_c_ns"] if c2 else None},
        {"key": "tau_c_ratio", "what": "eq. 8 torque in C vs Pinocchio C++",
         "target": ">= 12x faster", "measured": f"{rc:.1f}x (-O2; "
         f"{ratio(pc, c3):.1f}x at -O3 -march=native)" if rc else "n/a",
         "pass": rc >= TARGETS6["tau_c_ratio"] if rc else None},
        {"key": "tau_py_us", "what": "eq. 8 torque in Python, µs per call", "target": "<= 4 µs",
         "measured": f"{py['min']:.2f} µs (median {py['median']:.2f})" if py else "n/a",
         "pass": py["min"] <= TARGETS6["tau_py_us"] if py else None},
        {"key": "tau_py_ratio", "what": "eq. 8 torque in Python vs Pinocchio from Python",
         "target": ">= 2.5x faster", "measured": f"{rp:.1f}x" if rp else "n/a",
         "pass": rp >= TARGETS6["tau_py_ratio"] if rp else None},
        {"key": "tau_ops", "what": "eq. 8 torque, operations", "target": "< 450",
         "measured": str(ops), "pass": ops < TARGETS6["tau_ops"] if ops else None},
    ]
    cold = D["cold_s"]["min"]
    out.append({"key": "derive_cold_s", "what": "`make derive` cold (fresh process, --force)",
                "target": "<= 5 s", "measured": f"{cold:.2f} s", "pass": cold <= 5.0})
    if D.get("nochange_s"):
        warm = D["nochange_s"]["min"]
        out.append({"key": "derive_nochange_s", "what": "`make derive` with nothing changed",
                    "target": "<= 0.5 s", "measured": f"{warm:.2f} s", "pass": warm <= 0.5})
    return out


# ------------------------------------------------------------------ report
def fmt(x, nd=1):
    if x is None:
        return "n/a"
    if x >= 100:
        return f"{x:.0f}"
    if x >= 10:
        return f"{x:.1f}" if nd >= 1 else f"{x:.0f}"
    return f"{x:.{max(nd, 1) + (1 if x < 1 else 0)}f}"


def cell(st: dict | None, nd=1) -> str:
    """best of the repeats, then the median and the worst in parentheses"""
    if not st:
        return "n/a"
    return f"{fmt(st['min'], nd)} ({fmt(st['median'], nd)}, {fmt(st['max'], nd)})"


def rcell(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.1f}x"


def verdict(p) -> str:
    return "pass" if p else ("**MISS**" if p is False else "n/a")


COMMAND = "make bench"


def _committed_note(a: dict | None) -> str:
    if not a or a.get("committed_generated_up_to_date") is None:
        return ""
    if a["committed_generated_up_to_date"]:
        return "; the committed generated/tachi_dd3 is up to date (same fingerprint)"
    if a.get("committed_generated_same_code"):
        return ("; the committed generated/tachi_dd3 has the same code as this run's "
                "regeneration, only its manifest fingerprint is out of date (`make derive` "
                "would refresh it)")
    return ("; **the committed generated/tachi_dd3 differs from a regeneration: rerun "
            "`make derive`**")


def write_report(R: dict, out: Path) -> None:
    L = []
    add = L.append
    m, v = R["machine"], R["versions"]
    A = R["arms"]
    add("# Benchmarks against peers (first-phase and recursive-formulation targets)")
    add("")
    add(f"**Regenerate this file, `results.json` and `scaling.png` with one command: "
        f"`{COMMAND}`** (it installs the `bench` extra, then runs `.venv/bin/python "
        "bench/run.py`, `bench/runtime_step.py` and `bench/loop_timing.py`; `bench/run.py` "
        "alone rewrites everything here). Do not edit by hand.")
    add("")
    add(f"Generated by `{R['command']}` on {R['date']}"
        + (" — **SMOKE RUN, tiny counts: these numbers mean nothing**" if R["smoke"] else "")
        + ".")
    add("")
    add(f"- Machine: {m['cpu']}, {m['cores']} cores ({m['platform']}); load average at start "
        f"{m.get('loadavg_at_start', 'n/a')}, at the end {m.get('loadavg_at_end', 'n/a')} (other "
        "jobs on the machine count in it). A shared VM: absolute times move with its load, "
        "the ratios from one run (every implementation timed in the same run on the same "
        "inputs, repeats interleaved) are the figures that count.")
    add(f"- Versions: Python {v['python']}, gcc {v['gcc']}, g++ {v['g++']}, CasADi "
        f"{v['casadi']}, SymPy {v['sympy']}, NumPy {v['numpy']}, Pinocchio {v['pinocchio']}.")
    g = R.get("git", {})
    add(f"- Repo commit {g.get('commit', '?')}"
        + (" (derive/, templates/, arms/, generated/ or the test URDFs modified since: the "
           "measured code is the working tree's)" if g.get("dirty") else "")
        + ". Every arm's code is generated afresh by the timed cold derive of this run "
          "(`python -m derive ... --force --out <tmp>`) and that output is what is benchmarked"
        + _committed_note(A.get("tachi_dd3")) + ".")
    p = R["params"]
    add(f"- Inputs: {p['states']} random states per arm (seed {SEED}) in one ring buffer shared "
        f"by every implementation, Python inputs as Python floats. C: {p['c_calls']:,} calls per "
        f"repeat for 3 joints (scaled by 3/n for longer arms; Pinocchio a quarter of that), "
        f"{p['c_repeats']} repeats; Python: {p['py_calls']:,} calls per repeat for ours (1/2 "
        f"of that for Pinocchio and SymPy, 1/16 for CasADi), {p['py_repeats']} repeats, "
        "alternating between the implementations function by function (C: one process per "
        "function and implementation). **Cells are best (median, worst)** over the repeats; "
        "**every ratio is peer / ours, best against best, from this run**: other jobs on this "
        "shared machine only ever add time, and unequally between implementations, so the "
        "minima are the comparable figures (`results.json` keeps every sample, and the eq. 8 "
        "table gives the median of the per-repeat ratios too).")
    add("")

    # --- recursive-formulation targets
    T9 = R["targets9"]
    add("## Targets (recursive formulation), measured in this run")
    add("")
    add("| arm | eq. 8 in C vs Pinocchio C++ | eq. 8 in Python vs Pinocchio-Python | "
        "cold derive | generated .c / gcc -O2 |")
    add("| --- | --- | --- | --- | --- |")

    def ck(c, key):
        x = c.get(key)
        if not x:
            return None
        return f"{x['measured']} ({x['target']}: {verdict(x['pass'])})"
    for row in T9:
        c = row["checks"]
        col1 = ", ".join(s for s in (ck(c, "c_ratio"), ck(c, "ops")) if s) or "-"
        col4 = " / ".join(s for s in (ck(c, "c_kb"), ck(c, "gcc_s")) if s) or "-"
        add(f"| {row['arm']} | {col1} | {ck(c, 'py_ratio') or '-'} | {ck(c, 'derive_s') or '-'} "
            f"| {col4} |")
    add("")
    npass = sum(1 for r in T9 for x in r["checks"].values() if x["pass"])
    nall = sum(1 for r in T9 for x in r["checks"].values() if x["pass"] is not None)
    add(f"{npass} of {nall} checks pass. C ratios are judged at -O2 (the -O3 -march=native "
        "ratio in parentheses); Pinocchio C++ is `-O3 -DNDEBUG`; every ratio is best against "
        "best. Cold derive = a fresh `python -m derive ... --force --out "
        f"<tmp>` process, best of {p['derive_runs']} (random arm: best of "
        f"{p.get('scaling_derive_runs', 1)}); absolute times are the best of the runs because "
        "other jobs on this shared machine only ever add to them (medians and CPU times in the "
        "derivation table); .c size in KB of 1024 bytes; gcc = `gcc -std=c99 -O2 -c` of the "
        "generated .c, best of "
        f"{p['derive_runs']}. Reasons for every miss: [below](#where-targets-are-missed-and-why).")
    add("")

    # --- first-phase targets
    T6 = R["targets6"]
    if T6:
        add("## Targets (first phase, default arm tachi_dd3)")
        add("")
        add("| what | target | measured | result |")
        add("| --- | --- | --- | --- |")
        for t in T6:
            add(f"| {t['what']} | {t['target']} | {t['measured']} | {verdict(t['pass'])} |")
        add("")

    # --- arms overview
    add("## The arms")
    add("")
    add("| arm | source (`python -m derive ...`) | joints | eq. 8 formulation (ops; other) | "
        "Pinocchio model | SymPy peer |")
    add("| --- | --- | --- | --- | --- | --- |")
    for key, a in A.items():
        o = a["ops"][TAU]
        other = o.get("other_formulation")
        of = f"; {', '.join(f'{k} {v}' for k, v in other.items())}" if other else ""
        add(f"| {key} | `{a['source']}` | {a['n']} | {o.get('formulation', '?')} "
            f"({o['total']}{of}) | {a.get('pinocchio_model', 'n/a')} | "
            f"{'run' if not a['closed_form_outlook'] else 'not run: ' + a['closed_form_outlook']} |")
    add("")
    add("SymPy lambdify is only a peer where the closed form is tried "
        "(`derive.dynamics.closed_form_outlook(arm)` gives no reason against it): for the "
        "others the Lagrange expansion behind it is not attempted at all. The CasADi "
        "Function peer takes each function from the formulation the generated header names "
        "(`ExpressionSet(arm, formulation).functions()`).")
    add("")

    # --- eq. 8 side by side
    add("## Eq. 8 side by side")
    add("")
    add("| arm | n | ops | C -O2, ns | C -O3 -march=native, ns | Pinocchio C++, ns | "
        "Pin / ours -O2 (median of pairs) | Pin / ours -O3n | Python, µs | Pinocchio-Python, µs | "
        "Pin / ours (median of pairs) | cold derive, s | .c, KB | gcc -O2 -c, s |")
    add("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for key, a in A.items():
        C, P = a["c"], a["python"]
        c2, c3, pc = C["O2"].get(TAU), C["O3_native"].get(TAU), C.get("pinocchio", {}).get(TAU)
        py, pp = P["ours"].get(TAU), P["pinocchio"].get(TAU)
        add(f"| {key} | {a['n']} | {a['ops'][TAU]['total']} | {cell(c2)} | {cell(c3)} | "
            f"{cell(pc)} | {rcell(ratio(pc, c2))} ({rcell(ratio_pairs(pc, c2))}) | "
            f"{rcell(ratio(pc, c3))} | {cell(py, 2)} | {cell(pp, 2)} | {rcell(ratio(pp, py))} "
            f"({rcell(ratio_pairs(pp, py))}) | {cell(a['derive']['cold_s'], 2)} | "
            f"{a['c_bytes'] / 1024:.0f} | {cell(a['gcc_O2_c_s'], 2)} |")
    add("")

    # --- per arm C tables
    add("## Generated C, ns per call")
    add("")
    first = next(iter(A.values()))
    add("Harness `bench/harness/bench_generated.c`; the generated `.c` is its own translation "
        "unit (nothing inlined into the loop or hoisted); each call reads the next state of the "
        "ring and its outputs go into a sink. Pinocchio C++: `bench/harness/bench_pinocchio.cpp` "
        "(one build for every arm; joint count read at run time, Eigen dynamic sizes, no "
        f"allocation per call), `g++ {R.get('pinocchio_cxx_flags', '')}`, linked against the "
        "wheel's `libpinocchio_default`. Harness overhead (an empty function with eq. 8's "
        f"signature): {cell(first['c']['O2'].get('noop'))} ns at -O2 ({first['module']}), "
        "included in every figure. The CasADi C route (`python -m derive --c-route casadi`: "
        "CasADi's own C code generator for the same SX graphs, behind the same API) is built "
        "for the default arm only.")
    add("")
    for key, a in A.items():
        C = a["c"]
        calls = C.get("calls", {})
        add(f"### {key} ({a['n']} joints)")
        add("")
        add(f"{calls.get('ours', 0):,} calls per repeat for ours, "
            + (f"{calls['pinocchio']:,} for Pinocchio." if calls.get("pinocchio") else
               f"Pinocchio C++ not run ({a['agreement'].get('Pinocchio C++')}).")
            + f" Generated from `{a['source']}`: {a['c_bytes'] / 1024:.0f} KB of C, "
            f"{a['py_bytes'] / 1024:.0f} KB of Python.")
        add("")
        cas = "casadi_O2" in C
        add("| function | ours -O2 | ours -O3 -march=native | ours, same + -ffp-contract=fast | "
            + ("CasADi C route -O2 | " if cas else "") + "Pinocchio C++ | Pinocchio / ours -O2 | "
            "Pinocchio / ours -O3n |" + (" CasADi C / ours -O2 |" if cas else ""))
        add("| --- " * (7 + 2 * cas) + "|")
        for f in C_FUNCS:
            o2, o3, pc = C["O2"].get(f), C["O3_native"].get(f), C.get("pinocchio", {}).get(f)
            o3f = C.get("O3_native_fma", {}).get(f)
            cs = C.get("casadi_O2", {}).get(f)
            add(f"| {LABELS[f]} | {cell(o2)} | {cell(o3)} | {cell(o3f)} | "
                + (f"{cell(cs)} | " if cas else "") + f"{cell(pc)} | {rcell(ratio(pc, o2))} | "
                f"{rcell(ratio(pc, o3))} |" + (f" {rcell(ratio(cs, o2))} |" if cas else ""))
        add("")

    # --- per arm Python tables
    add("## Generated Python, µs per call")
    add("")
    add("From Python floats (lists), `<arm>.py` as generated. Peers: Pinocchio from Python "
        "composing the same functions (inputs prepared as NumPy arrays outside the timed loop, "
        "which favours it); a `casadi.Function` of the very SX graphs the generator lowers, "
        "called with Python lists; SymPy `lambdify(..., modules='math', cse=True)` of eq. 8 "
        "and its parts, where run.")
    add("")
    for key, a in A.items():
        P = a["python"]
        add(f"### {key} ({a['n']} joints)")
        add("")
        src = a.get("sympy", "")
        add(f"Loop and call overhead (a Python function taking eq. 8's arguments): "
            f"{cell(P.get('noop'), 2)} µs, included. SymPy: {src}.")
        add("")
        add("| function | ours | Pinocchio (Py) | CasADi Function | SymPy lambdify | "
            "Pin / ours | CasADi / ours | SymPy / ours |")
        add("| --- | --- | --- | --- | --- | --- | --- | --- |")
        for f in C_FUNCS:
            o, pp, cc, ss = (P["ours"].get(f), P["pinocchio"].get(f), P["casadi"].get(f),
                             P["sympy"].get(f))
            add(f"| {LABELS[f]} | {cell(o, 2)} | {cell(pp, 2)} | {cell(cc, 2)} | {cell(ss, 2)} | "
                f"{rcell(ratio(pp, o))} | {rcell(ratio(cc, o))} | {rcell(ratio(ss, o))} |")
        add("")
        cdm = P.get("casadi_dm_inputs", {}).get(TAU)
        if cdm:
            add(f"CasADi with the inputs already converted to `DM` outside the loop: eq. 8 "
                f"{cell(cdm, 2)} µs ({rcell(ratio(cdm, P['ours'].get(TAU)))} ours).")
            add("")

    # --- scaling
    Sc = R.get("scaling")
    if Sc and Sc.get("rows"):
        add("## Scaling with the number of joints")
        add("")
        add(f"Random general-geometry arms (`derive.random_arm.random_arm(np.random.default_rng("
            f"{SCALING_SEED} + n), n)`: arbitrary unit axes, all three origin_rpy angles, full "
            "inertia tensors, rotor inertia, random gravity direction), written as arm files and "
            f"derived in fresh processes (`--force`; best of {p.get('scaling_derive_runs', 1)} "
            "cold runs, its CPU time in parentheses; gcc -O2 -c one run). C: the -O2 harness, "
            f"eq. 8 only, {Sc['params']['calls']:,} calls per repeat at 3 joints (scaled by 3/n), "
            f"{Sc['params']['repeats']} repeats, {Sc['params']['states']} states; Pinocchio C++ "
            "on the URDF the generator exports (`<arm>.urdf`) with armature and gravity set, "
            "same harness as above. Every row passed the agreement checks (C and Pinocchio C++ "
            "against the generated Python, all functions) before timing.")
        add("")
        add("| n | eq. 8 ops | eq. 8 formulation | cold derive, s (CPU s) | .c, KB | gcc -O2 -c, s | "
            "C -O2 eq. 8, ns | Pinocchio C++ eq. 8, ns | Pin / ours |")
        add("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        for r in Sc["rows"]:
            cpu = f" ({r['derive_cold_cpu_s']:.2f})" if r.get("derive_cold_cpu_s") else ""
            add(f"| {r['n']} | {r['eq8_ops']:,} | {r.get('eq8_formulation') or '?'} | "
                f"{r['derive_cold_s']:.2f}{cpu} | {r['c_bytes'] / 1024:.0f} | {r['gcc_O2_c_s']:.2f} | "
                f"{cell(r.get('c_ns'))} | {cell(r.get('pinocchio_ns'))} | "
                f"{rcell(ratio(r.get('pinocchio_ns'), r.get('c_ns')))} |")
        add("")
        if Sc.get("png"):
            add(f"![scaling]({Sc['png']})")
            add("")
        fit = Sc.get("fit")
        if fit:
            add(fit)
            add("")

    # --- agreement
    add("## Agreement with the generated code (checked before timing)")
    add("")
    add(f"Every implementation is compared with the generated Python at every state: "
        f"|peer - ours| <= {TOL:g} max(1, |ours|). The run stops if one disagrees.")
    add("")
    add("| arm | implementation | functions | states | max abs diff | max scaled diff | result |")
    add("| --- | --- | --- | --- | --- | --- | --- |")
    for key, a in A.items():
        for impl, res in a["agreement"].items():
            if isinstance(res, str):
                add(f"| {key} | {impl} | — | — | — | — | {res} |")
                continue
            add(f"| {key} | {impl} | {len(res)} | {max(r['states'] for r in res.values())} | "
                f"{max(r['max_abs'] for r in res.values()):.1e} | "
                f"{max(r['max_scaled'] for r in res.values()):.1e} | "
                f"{'pass' if all(r['ok'] for r in res.values()) else 'FAIL'} |")
    if Sc and Sc.get("rows"):
        for impl in ("generated C O2", "Pinocchio C++"):
            res = [x for r in Sc["rows"] for x in (r.get("agreement", {}).get(impl) or {}).values()]
            if res:
                add(f"| random n = {Sc['rows'][0]['n']}..{Sc['rows'][-1]['n']} | {impl} | "
                    f"{len(C_FUNCS) if impl.startswith('generated') else len(PIN_FUNCS)} | "
                    f"{max(r['states'] for r in res)} | {max(r['max_abs'] for r in res):.1e} | "
                    f"{max(r['max_scaled'] for r in res):.1e} | "
                    f"{'pass' if all(r['ok'] for r in res) else 'FAIL'} |")
    add("")

    # --- derivation
    add("## Derivation time")
    add("")
    add(f"`python -m derive <arm> --force --out <tmp>` in a fresh process (SymPy import "
        f"included), then the same without `--force` (nothing changed); {p['derive_runs']} runs "
        "each, best (median, worst), seconds. Stages from the CLI's own timings (median); "
        f"interpreter start-up {R['startup']['python_startup_s']:.3f} s and `import sympy, "
        f"casadi, jinja2` {R['startup']['imports_sympy_casadi_jinja2_s']:.3f} s are part of "
        "every cold run.")
    add("")
    stage_names = []
    for a in A.values():
        for k in a["derive"]["stages_s"]:
            if k not in stage_names:
                stage_names.append(k)
    add("| arm | cold (`--force`), wall | cold, CPU (user + sys) | nothing changed | "
        + " | ".join(stage_names) + " |")
    add("| --- " * (4 + len(stage_names)) + "|")
    for key, a in A.items():
        D = a["derive"]
        add(f"| {key} | {cell(D['cold_s'], 2)} | {cell(D.get('cold_cpu_s'), 2)} | "
            f"{cell(D.get('nochange_s'), 2)} | "
            + " | ".join(f"{D['stages_s'][k]:.3f}" if k in D["stages_s"] else "—"
                         for k in stage_names) + " |")
    add("")
    md = _get(A, "tachi_dd3", "derive", "make_derive_nochange_s")
    if md:
        add(f"`make derive` (default arm) with nothing changed: {cell(md, 2)} s.")
        add("")

    # --- ops
    add("## Operation counts (from the generated module's header)")
    add("")
    keys = list(A)
    add("Benchmarked functions, total operations (formulation chosen by `--formulation auto`):")
    add("")
    add("| function | " + " | ".join(keys) + " |")
    add("| --- " * (1 + len(keys)) + "|")
    for f in C_FUNCS:
        add(f"| {f} | " + " | ".join(
            f"{A[k]['ops'][f]['total']:,} ({A[k]['ops'][f].get('formulation', '?')})"
            if f in A[k]["ops"] else "—" for k in keys) + " |")
    add("| all generated functions | " + " | ".join(
        f"{A[k]['ops_all']['total']:,} in {A[k]['ops_all']['functions']}"
        if A[k].get("ops_all") else "—" for k in keys) + " |")
    add("")
    if "tachi_dd3" in A:
        add("Default arm (tachi_dd3), every function:")
        add("")
        add("| function | total | add/sub | mul | div | trig | sqrt | other | formulation |")
        add("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        for f, o in A["tachi_dd3"]["ops"].items():
            oth = o.get("other_formulation")
            add(f"| {f} | {o['total']} | {o['add']} | {o['mul']} | {o['div']} | {o['trig']} | "
                f"{o['sqrt']} | {o['other']} | {o.get('formulation', '?')}"
                + (f" ({', '.join(f'{k}: {v}' for k, v in oth.items())})" if oth else "") + " |")
        add("")
        add("`other` is sign, fmax, comparisons, remainder; trig counts sin and cos separately "
            "(the C computes each pair in one sincos kernel call, not counted further). `M`, `B`, "
            "`K` are full 3x3 runtime inputs, so about 60 of eq. 8's operations (27 mul, 24 add, "
            "9 sub) are the impedance law itself and 15 are J^T f (3n for n joints).")
        add("")

    add("## Whole control step")
    add("")
    add(R["control_step"]["status"])
    add("")
    add("## Where targets are missed, and why")
    add("")
    for para in R["analysis"]:
        add(para)
        add("")
    add("## Rerun")
    add("")
    pc = R.get("pinocchio_cxx_compile_s")
    add(f"`{COMMAND}`: `bench/run.py` took {R['wall_s']:.0f} s in this run"
        + (f", including the one-off Pinocchio C++ harness compile ({pc:.0f} s, in the "
           "background during untimed work; cached in `bench/build/` afterwards)" if pc else
           " (Pinocchio C++ harness cached in `bench/build/`; compiling it the first time "
           "takes 1 to 3 minutes on 2 cores, in the background during untimed work)")
        + ". `python bench/run.py --help` for counts and for a subset of arms; raw numbers in "
          "`bench/results.json`; method in `bench/README.md`.")
    out.joinpath("results.md").write_text("\n".join(L) + "\n")


def _closed_form_note(a: dict) -> str:
    """When the closed form was derived but few functions use it: what it cost."""
    st = a["derive"]["stages_s"]
    cost = st.get("model (closed form)", 0.0) + st.get("cse (closed form)", 0.0)
    if not cost:
        return ""
    used = [f for f, o in a["ops"].items() if o.get("formulation") == "closed"]
    return (f" The closed form passes the geometry gate and costs {cost:.2f} s of model + cse, "
            f"yet only {len(used)} of {len(a['ops'])} functions take it"
            + (f" ({', '.join(used)})" if 0 < len(used) <= 8 else "")
            + (f"; eq. 8 is {a['ops'][TAU].get('formulation')}" if TAU in a["ops"] else "")
            + ".")


def analysis(R: dict) -> list[str]:
    """Why each missed target is missed, where Pinocchio is faster and which functions
    dominate, from this run's own measurements."""
    paras = []
    A = R["arms"]
    for row in R["targets9"]:
        key = row["arm"]
        a = A.get(key)
        for ck, x in row["checks"].items():
            if x["pass"] is not False:
                continue
            if a is None:
                if ck == "derive_s":
                    r7 = next(r for r in R["scaling"]["rows"] if r["n"] == 7)
                    st = ", ".join(f"{k} {v:.2f} s" for k, v in sorted(
                        r7["stages_s"].items(), key=lambda kv: -kv[1])[:4])
                    paras.append(f"**Random 7-joint arm, cold derive {x['measured']} "
                                 f"({x['target']}).** CPU time "
                                 f"{r7.get('derive_cold_cpu_s') or float('nan'):.2f} s. "
                                 f"Largest stages: {st}.")
                continue
            o = a["ops"][TAU]
            if ck == "c_ratio":
                c2 = a["c"]["O2"][TAU]["min"]
                pc = a["c"]["pinocchio"][TAU]["min"]
                per_op = c2 / o["total"]
                need = pc / TARGETS9[key]["c_ratio"] / per_op
                paras.append(
                    f"**{key}: eq. 8 in C {x['measured']} of Pinocchio ({x['target']}).** Ours "
                    f"{c2:.0f} ns for {o['total']} operations ({per_op * 1000:.0f} ps per op; "
                    f"{o['mul']} mul, {o['add']} add, {o['trig']} trig; "
                    f"{o.get('formulation', '?')} formulation), Pinocchio {pc:.0f} ns. At this "
                    f"run's cost per operation the target needs eq. 8 in about {need:.0f} "
                    f"operations ({o['total'] / a['n']:.0f} per joint now, {need / a['n']:.0f} "
                    "needed), or fewer nanoseconds per operation (-O3 -march=native and "
                    "FMA contraction: see the C table). Both our op count and Pinocchio's time "
                    "grow about linearly with the joint count (scaling table), so the ratio is "
                    "set by the operations per joint.")
            elif ck == "py_ratio":
                py = a["python"]["ours"][TAU]["min"]
                pp = a["python"]["pinocchio"][TAU]["min"]
                nop = a["python"].get("noop", {}).get("min", 0.0)
                per_op = (py - nop) / o["total"]
                need = (pp / TARGETS9[key]["py_ratio"] - nop) / per_op
                paras.append(
                    f"**{key}: eq. 8 in Python {x['measured']} of Pinocchio-Python "
                    f"({x['target']}).** Ours {py:.2f} µs: CPython executes each of the "
                    f"{o['total']} operations as bytecode with a float allocation "
                    f"({per_op * 1000:.1f} ns per op after {nop:.2f} µs of call overhead); "
                    f"Pinocchio-Python {pp:.2f} µs is four C++ calls plus NumPy 3x3 algebra, "
                    f"nearly flat in the joint count. The target needs about {need:.0f} "
                    "operations at this cost per operation.")
            elif ck == "derive_s":
                st = ", ".join(f"{k} {v:.2f} s" for k, v in sorted(
                    a["derive"]["stages_s"].items(), key=lambda kv: -kv[1])[:4])
                cpu = _get(a, "derive", "cold_cpu_s", "min")
                paras.append(f"**{key}: cold derive {x['measured']} ({x['target']}).** "
                             + ((f"Its CPU time (user + sys, the derive process and the "
                                 f"compile check it runs) is {cpu:.2f} s: the rest is waiting "
                                 "for a core on this shared machine. ") if cpu and
                                cpu < 0.9 * x["value"] else
                                (f"Its CPU time (user + sys, with the compile check it runs) "
                                 f"is {cpu:.2f} s, as much as the wall time: compute-bound "
                                 "(other jobs on the machine still slow the CPU down through "
                                 "the shared cores and caches: compare the median and worst "
                                 "runs in the derivation table). ") if cpu else "")
                             + f"Largest stages: {st}; plus interpreter start and imports "
                             f"({R['startup']['python_startup_s'] + R['startup']['imports_sympy_casadi_jinja2_s']:.2f} s)."
                             + _closed_form_note(a))
            elif ck == "c_kb":
                tot = a.get("ops_all") or {}
                big = sorted(((f, v["total"]) for f, v in a["ops"].items()), key=lambda t: -t[1])[:4]
                nops = max(tot.get("total", 1), 1)
                share = o["total"] / nops * 100
                paras.append(
                    f"**{key}: generated .c {x['measured']} ({x['target']}).** The file holds all "
                    f"{tot.get('functions', '?')} functions, {nops:,} operations in all, each "
                    "function a standalone straight-line program (its own sincos calls and "
                    "CSE; nothing shared between functions), printed one `const double tK = "
                    f"...;` line per operation: {a['c_bytes'] / nops:.0f} bytes per operation. "
                    f"Eq. 8 is {share:.0f} % of it; the largest are "
                    + ", ".join(f"{f} ({n:,})" for f, n in big)
                    + f". The target needs about {TARGETS9[key]['c_kb'] * 1024 / nops:.0f} bytes "
                      "per operation at this op count, or fewer operations in the file (fewer "
                      "generated functions, or sub-programs such as the forward pass shared "
                      "between them).")
            elif ck == "gcc_s":
                paras.append(f"**{key}: gcc -O2 -c {x['measured']} ({x['target']}).** It grows "
                             "with the .c size above.")
            elif ck == "ops":
                paras.append(f"**{key}: eq. 8 has {x['measured']} ({x['target']}).**")
    for t in R["targets6"]:
        if t["pass"] is False:
            paras.append(f"**Issue 6, default arm: {t['what']} {t['measured']} "
                         f"({t['target']}).**" + (
                             " Absolute nanoseconds move with the load on this shared 2-core "
                             "machine; -O3 -march=native and -ffp-contract=fast figures are in "
                             "the tachi_dd3 C table." if t["key"] == "tau_c_ns" else ""))
    if not paras:
        paras.append("No target is missed in this run.")
    # where Pinocchio is faster than the generated code
    slower = []
    for key, a in A.items():
        for f in PIN_FUNCS:
            rc = ratio(_get(a, "c", "pinocchio", f), _get(a, "c", "O2", f))
            if rc is not None and rc < 1.0:
                slower.append(f"{key} {f} in C ({rc:.2f}x)")
            rp = ratio(_get(a, "python", "pinocchio", f), _get(a, "python", "ours", f))
            if rp is not None and rp < 1.0:
                slower.append(f"{key} {f} in Python ({rp:.2f}x)")
    for r in R.get("scaling", {}).get("rows", []):
        rc = ratio(r.get("pinocchio_ns"), r.get("c_ns"))
        if rc is not None and rc < 1.0:
            slower.append(f"random n = {r['n']} eq. 8 in C ({rc:.2f}x)")
    paras.append("**Where Pinocchio is faster than the generated code** (Pinocchio / ours < 1): "
                 + ("; ".join(slower) if slower else "nowhere in this run") + ".")
    # which functions dominate
    dom = []
    for key, a in A.items():
        t = {f: v["min"] for f, v in a["c"]["O2"].items() if f in C_FUNCS}
        if TAU in t:
            top = [f"{f} {v:.0f} ns" for f, v in sorted(t.items(), key=lambda kv: -kv[1])
                   if v > t[TAU]]
            dom.append(f"{key}: eq. 8 {t[TAU]:.0f} ns; slower: "
                       + (", ".join(top) if top else "none"))
    if dom:
        paras.append("**Generated C functions slower than eq. 8 (cartesian), per arm** (-O2): "
                     + "; ".join(dom) + ".")
    return paras


