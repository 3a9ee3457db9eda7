"""The report's analysis: which targets are missed and why, where Pinocchio is faster and
which generated functions dominate, as paragraphs built from one run's own figures (the
logic of which paragraphs apply lives here; bench/results.md.j2 prints them)."""
from __future__ import annotations

from bench.common import C_FUNCS, PIN_FUNCS, RECURSIVE_TARGETS, TAU
from bench.targets import dig, ratio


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
    for row in R["targets9"]:          # recursive_targets(R)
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
                need = pc / RECURSIVE_TARGETS[key]["c_ratio"] / per_op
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
                need = (pp / RECURSIVE_TARGETS[key]["py_ratio"] - nop) / per_op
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
                cpu = dig(a, "derive", "cold_cpu_s", "min")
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
                    f"{tot.get('functions', '?')} functions, {nops:,} operations in all "
                    f"({a['c_bytes'] / nops:.0f} bytes per operation). A double build composes "
                    "the functions that repeat another one's program (derive/backends/ccompose.py: "
                    "Coriolis and the nonlinear torques call the inverse dynamics, the task-space "
                    "forward dynamics and force estimates the Jacobian and the joint-space "
                    "dynamics, in the cartesian and pose spaces as trig kernels that share one "
                    "sincos); every other function is a standalone straight-line program with "
                    f"its own CSE. Eq. 8 is {share:.0f} % of the operations; the largest are "
                    + ", ".join(f"{f} ({n:,})" for f, n in big)
                    + f". The target needs about {RECURSIVE_TARGETS[key]['c_kb'] * 1024 / nops:.0f} bytes "
                      "per operation at this op count, or fewer operations in the file (fewer "
                      "generated functions, or sub-programs such as the forward pass shared "
                      "between eq. 8 and the kinematics).")
            elif ck == "gcc_s":
                paras.append(f"**{key}: gcc -O2 -c {x['measured']} ({x['target']}).** It grows "
                             "with the .c size above.")
            elif ck == "ops":
                paras.append(f"**{key}: eq. 8 has {x['measured']} ({x['target']}).**")
    for t in R["targets6"]:            # default_arm_targets(R)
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
            rc = ratio(dig(a, "c", "pinocchio", f), dig(a, "c", "O2", f))
            if rc is not None and rc < 1.0:
                slower.append(f"{key} {f} in C ({rc:.2f}x)")
            rp = ratio(dig(a, "python", "pinocchio", f), dig(a, "python", "ours", f))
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
