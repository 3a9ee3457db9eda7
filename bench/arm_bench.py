"""One named arm's benchmark (tachi_dd3, the UR5, the Panda), in bench/run.py's phases:
A. derive and gcc timing, B. builds and agreement checks against the generated Python,
C. C and Python timing of ours and every peer, interleaved repeat by repeat."""
from __future__ import annotations

import numpy as np

from bench.common import (ARGS, ArmSpec, C_FUNCS, PIN_FUNCS, ROOT, State, TAU, compare, flat,
    log, make_states, run, summarize)
from bench.build import (C_OPTS, build_casadi_route, build_generated_c, generated_up_to_date,
    load_generated, op_counts, time_derive, time_gcc_c, time_make_derive)
from bench.peers import (PinPython, noop, casadi_functions, parse_time_output, pin_model,
    pin_model_text, read_check, sympy_functions, time_python)


class ArmBench:
    """Everything measured for one arm; R is its entry in results.json["arms"]."""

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
        impls["noop"] = {"noop": (noop, [tuple(s.py[k] for k in ARGS[TAU]) for s in self.S],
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
