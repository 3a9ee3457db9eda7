"""The benchmark's targets, judged from one run's results: pass / miss per check.

results.json keeps the two tables under their historical keys "targets9" (the
recursive-formulation targets, recursive_targets) and "targets6" (the first-phase,
default-arm targets, default_arm_targets), so that older results files and readers of them
(tests/test_bench_smoke.py) keep working."""
from __future__ import annotations

import statistics

from bench.common import (DEFAULT_ARM_TARGETS, RANDOM7_DERIVE_S_TARGET, RECURSIVE_TARGETS,
    TAU)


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


def dig(d, *keys):
    """d[k0][k1]..., or None where a key (or a dict) is missing."""
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


def recursive_targets(R: dict) -> list[dict]:
    """The recursive-formulation targets: one row per arm (and the random 7-joint arm's
    derive), one check per target, each pass / miss. Stored as results.json's "targets9"."""
    rows = []
    for key, T in RECURSIVE_TARGETS.items():
        a = R["arms"].get(key)
        if not a:
            continue
        checks = {}
        c2, c3 = dig(a, "c", "O2", TAU), dig(a, "c", "O3_native", TAU)
        pc = dig(a, "c", "pinocchio", TAU)
        rc, rc3 = ratio(pc, c2), ratio(pc, c3)
        checks["c_ratio"] = {"target": f">= {T['c_ratio']:g}x", "value": rc,
                             "measured": f"{rc:.1f}x (-O3n {rc3:.1f}x)" if rc else "n/a",
                             "pass": rc >= T["c_ratio"] if rc else None}
        ops = a["ops"][TAU]["total"]
        checks["ops"] = {"target": f"<= {T['ops']:,} ops", "value": ops,
                         "measured": f"{ops:,} ops", "pass": ops <= T["ops"]}
        rp = ratio(dig(a, "python", "pinocchio", TAU), dig(a, "python", "ours", TAU))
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
            "derive_s": {"target": f"<= {RANDOM7_DERIVE_S_TARGET:g} s", "value": ds,
                         "measured": f"{ds:.2f} s (seed {r7['seed']})",
                         "pass": ds <= RANDOM7_DERIVE_S_TARGET}}})
    return rows


def default_arm_targets(R: dict) -> list[dict]:
    """The first-phase targets that still apply, default arm only: absolute ns and µs, the
    ratios, the op count and the derive times. Stored as results.json's "targets6"."""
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
         if c2 else "n/a", "pass": c2["min"] <= DEFAULT_ARM_TARGETS["tau_c_ns"] if c2 else None},
        {"key": "tau_c_ratio", "what": "eq. 8 torque in C vs Pinocchio C++",
         "target": ">= 12x faster", "measured": f"{rc:.1f}x (-O2; "
         f"{ratio(pc, c3):.1f}x at -O3 -march=native)" if rc else "n/a",
         "pass": rc >= DEFAULT_ARM_TARGETS["tau_c_ratio"] if rc else None},
        {"key": "tau_py_us", "what": "eq. 8 torque in Python, µs per call", "target": "<= 4 µs",
         "measured": f"{py['min']:.2f} µs (median {py['median']:.2f})" if py else "n/a",
         "pass": py["min"] <= DEFAULT_ARM_TARGETS["tau_py_us"] if py else None},
        {"key": "tau_py_ratio", "what": "eq. 8 torque in Python vs Pinocchio from Python",
         "target": ">= 2.5x faster", "measured": f"{rp:.1f}x" if rp else "n/a",
         "pass": rp >= DEFAULT_ARM_TARGETS["tau_py_ratio"] if rp else None},
        {"key": "tau_ops", "what": "eq. 8 torque, operations", "target": "< 450",
         "measured": str(ops), "pass": ops < DEFAULT_ARM_TARGETS["tau_ops"] if ops else None},
    ]
    cold = D["cold_s"]["min"]
    out.append({"key": "derive_cold_s", "what": "`make derive` cold (fresh process, --force)",
                "target": "<= 5 s", "measured": f"{cold:.2f} s", "pass": cold <= 5.0})
    if D.get("nochange_s"):
        warm = D["nochange_s"]["min"]
        out.append({"key": "derive_nochange_s", "what": "`make derive` with nothing changed",
                    "target": "<= 0.5 s", "measured": f"{warm:.2f} s", "pass": warm <= 0.5})
    return out
