"""Benchmark of the C backend from Python (runtime.cext, runtime.cmodel, engine="c") against Pinocchio-Python.

    .venv/bin/python bench/cbackend.py [--rounds 7] [--out bench/cbackend_results.md]

Measured in one run, interleaved round by round (every implementation once per round, the
order rotating), per call from Python; the median and the minimum over the rounds:

* ctypes overhead: an empty C function with eq. 8's buffer layout, called through the
  same generated wrapper as eq. 8 (runtime.cmodel.bind: length checks, struct.pack_into,
  one foreign call without arguments, a new output list or out=); also the bare foreign
  calls (no argument; one pointer, as a CModule.copy() calls), and an empty C function with
  eq. 8's 10-pointer signature called directly with ctypes arrays;
* every generated function of bench's list (bench/common.py PIN_FUNCS) via both C paths of
  the C backend (the generated CPython extension, runtime.cext, what load_generated gives
  where it is built; and the ctypes CModule, runtime.cmodel), the generated Python and
  Pinocchio-Python (bench/peers.py PinPython), UR5 and Panda, on the same random states
  (bench/common.py make_states);
* the whole control step, ImpedanceController.step with engine="c" and engine="python", on
  the paper's 3-joint arm and on the Panda (its URDF with 19-bit encoders on every joint,
  so it has a C step), varying encoder readings.

Timings are reported, never asserted.
"""
from __future__ import annotations

import argparse
import ctypes
import functools
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.common import ARGS, PIN_FUNCS, SPECS as ARMS, State, make_states  # noqa: E402
from derive import cbuild, cextbuild  # noqa: E402
from derive.generate import generate  # noqa: E402
from runtime.model import load_generated  # noqa: E402

WORK = ROOT / "bench" / "build" / "cbackend"
CALLS = 4000          # calls per implementation per round (cycling through the states)
#: the clock of every timing: "wall" (time.perf_counter) or "cpu" (time.process_time: this
#: process's CPU time, which a shared machine's other processes do not add to; --timer)
TIMER = {"wall": time.perf_counter, "cpu": time.process_time}
clock = time.perf_counter


def gen_arm(key):
    spec = ARMS[key]
    res = generate(spec.path, out_root=WORK / "gen", tip=spec.tip)
    cbuild.build(res.out_dir)
    if cextbuild.build_extension(res.out_dir) is None:
        raise SystemExit(f"bench/cbackend.py: {cextbuild.NO_HEADERS}")
    return res.out_dir, res.module


def panda_with_encoders():
    """The Panda URDF with encoder_counts_per_rev = 2^19 on every joint (a C step)."""
    spec = ARMS["panda"]
    toml = WORK / "panda_enc.toml"
    subprocess.run([sys.executable, "-m", "derive", str(spec.path), "--tip", spec.tip,
                    "--name", "panda_enc", "--write-arm", str(toml), "--quiet"], check=True,
                   cwd=ROOT)
    text = toml.read_text().replace("[[joint]]\n", "[[joint]]\nencoder_counts_per_rev = 524288\n")
    toml.write_text(text)
    res = generate(toml, out_root=WORK / "gen")
    cbuild.build(res.out_dir)
    return res.out_dir


def out_buffers(name, man) -> tuple:
    """Preallocated output lists, one per output (passed positionally after the inputs:
    out= / out_<name>= are the parameters after them)."""
    return tuple([0.0] * o["size"] for o in man["functions"][name]["outputs"])


def time_calls(fn, arglist, calls=CALLS):
    """Per-call time in us of fn(*args) cycling through arglist (gc off)."""
    import gc
    laps = max(1, calls // len(arglist))
    gc.disable()
    try:
        t = clock()
        for _ in range(laps):
            for a in arglist:
                fn(*a)
        return (clock() - t) / (laps * len(arglist)) * 1e6
    finally:
        gc.enable()


def interleaved(impls: dict, rounds: int) -> dict:
    """name -> list of per-round per-call us; the order rotates every round."""
    names = list(impls)
    for name in names:                      # warm-up
        fn, args = impls[name]
        time_calls(fn, args, calls=200)
    out = {n: [] for n in names}
    for r in range(rounds):
        order = names[r % len(names):] + names[:r % len(names)]
        for name in order:
            fn, args = impls[name]
            out[name].append(time_calls(fn, args))
    return out


def stat(samples):
    return statistics.median(samples), min(samples)


# ------------------------------------------------------------------ the ctypes overhead
EMPTY_C = """
double empty_io[NB];
void empty_call(void);
void empty_call(void) { }
void empty_buf(double *b);
void empty_buf(double *b) { (void)b; }
void empty_eq8(const double *q, const double *qd, const double *qdd, const double *X0,
               const double *Xd0, const double *Xdd0, const double *M, const double *B,
               const double *K, double *tau);
void empty_eq8(const double *q, const double *qd, const double *qdd, const double *X0,
               const double *Xd0, const double *Xdd0, const double *M, const double *B,
               const double *K, double *tau)
{ (void)q; (void)qd; (void)qdd; (void)X0; (void)Xd0; (void)Xdd0; (void)M; (void)B; (void)K;
  (void)tau; }
"""


def overhead_impls(man_fn: dict, py_module, states, n):
    """An empty C function with eq. 8's layout wrapped exactly as runtime.cmodel wraps
    eq. 8 (runtime.cmodel.bind: the same generated wrapper and the same foreign call)."""
    from derive.backends.cflags import C_FLAGS
    from runtime.cmodel import bind
    nb = sum(p["size"] for p in (*man_fn["inputs"], *man_fn["outputs"]))
    src, so = WORK / "empty.c", WORK / "libempty.so"
    src.write_text(EMPTY_C.replace("NB", str(nb)).replace(
        "double empty_io", "extern double empty_io[%d];\ndouble empty_io" % nb))
    subprocess.run(["gcc", *C_FLAGS, "-O2", "-fPIC", "-shared", "-o", str(so), str(src)],
                   check=True)
    lib = ctypes.PyDLL(str(so))
    buf = (ctypes.c_double * nb).in_dll(lib, "empty_io")
    call = lib.empty_call
    call.argtypes, call.restype = [], None
    wrapped = bind("impedance_torque_cartesian", man_fn, call, buf,
                   py_module.impedance_torque_cartesian)
    own = (ctypes.c_double * nb)()
    one = lib.empty_buf
    one.argtypes, one.restype = None, None
    arrays = [(ctypes.c_double * s)() for s in (n, n, n, 3, 3, 3, 9, 9, 9, n)]
    g = lib.empty_eq8
    g.argtypes, g.restype = [type(a) for a in arrays], None
    args = [tuple(s.py[k] for k in ARGS["impedance_torque_cartesian"]) for s in states]
    tau = [0.0] * n
    return {"empty C, eq. 8 wrapper (as the backend calls it), new list": (wrapped, args),
            "empty C, eq. 8 wrapper, out= list": (
                lambda *a: wrapped(*a, out=tau), args),
            "empty C, bare foreign call, no argument (the first object's)": (call, [()]),
            "empty C, bare foreign call, one bound pointer (a copy()'s)": (
                functools.partial(one, ctypes.byref(own)), [()]),
            "empty C, eq. 8 10-pointer signature, ctypes arrays": (
                functools.partial(g, *arrays), [()])}


# ------------------------------------------------------------------ the control step
def step_impls(gen_dir: Path, nsteps=600):
    from runtime.controller import ImpedanceController
    from runtime.fake_hardware import edges_from_function
    from runtime.trajectory import MinimumJerk
    mod = load_generated(str(gen_dir), backend="python")
    n, T = mod.N_JOINTS, 0.001
    q0 = [0.2, 0.6, -1.2] + [0.3] * (n - 3) if n > 3 else [0.2, 0.6, -1.2]
    cols = []
    for i in range(n):
        A, fr = 0.05 + 0.02 * i, 0.3 + 0.1 * i
        w = 2 * math.pi * fr
        cols.append(edges_from_function(lambda t, A=A, w=w, i=i: q0[i] + A * math.sin(w * t),
                                        mod.ENCODER_COUNTS_PER_REV[i], T, (nsteps - 1) * T, sub=4))
    data = [(cols[0][0][k], cols[0][1][k], [c[2][k] for c in cols], [c[3][k] for c in cols])
            for k in range(nsteps)]
    X = mod.fk_cartesian(q0)
    kw = dict(M=1.0, K=300.0, period=T, torque_rate_limit=None, warn_passivity=False,
              allow_self_motion=n > 3)

    def runner(engine):
        def run_all():
            c = ImpedanceController(mod, engine=engine, trajectory=MinimumJerk(
                X, [X[0] - 0.05, X[1] + 0.05, X[2] + 0.03], 1e3), **kw)
            step = c.step
            t0 = clock()
            for t, now, counts, edges in data:
                step(t, now, counts, edges)
            dt = (clock() - t0) / len(data) * 1e6
            assert c.fault == 0, c.fault_message
            return dt
        return run_all
    return {f"step engine={e}": runner(e) for e in ("c", "python")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--states", type=int, default=64)
    ap.add_argument("--out", default=str(ROOT / "bench" / "cbackend_results.md"))
    ap.add_argument("--timer", choices=sorted(TIMER), default="wall",
                    help="wall: time.perf_counter; cpu: time.process_time (a loaded machine)")
    a = ap.parse_args(argv)
    global clock
    clock = TIMER[a.timer]
    import pinocchio as pin
    from bench.peers import PinPython, pin_model
    from derive.armload import load_arm
    WORK.mkdir(parents=True, exist_ok=True)
    lines = [f"# C backend from Python vs Pinocchio-Python (`{' '.join(['.venv/bin/python', 'bench/cbackend.py', *(argv if argv is not None else sys.argv[1:])])}`)",
             "",
             f"{time.strftime('%Y-%m-%d %H:%M')}; {platform.processor() or platform.machine()}, "
             f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the start "
             f"(shared machine: a run under load, other sessions working beside it, is noisy: "
             f"compare the ratios of one table; rounds interleaved); Python "
             f"{platform.python_version()}, Pinocchio {pin.__version__}; {a.rounds} rounds of "
             f"{CALLS} calls over {a.states} random states, timed by "
             f"{'time.process_time (CPU time of this process)' if a.timer == 'cpu' else 'time.perf_counter (wall clock)'}. "
             "us per call: median (min).", ""]
    import json
    overhead_done = False
    for key in ("ur5", "panda"):
        gen_dir, module = gen_arm(key)
        spec = ARMS[key]
        arm = load_arm(spec.path, tip=spec.tip)
        py = load_generated(str(gen_dir), backend="python")
        c = load_generated(str(gen_dir), backend="c")
        assert c.C_PATH == "extension", c
        from runtime.clib import library_path
        from runtime.cmodel import CModule
        ct = CModule(py, str(gen_dir), module, library_path(str(gen_dir), module))
        states_np = make_states(arm, py, a.states)
        S = [State(row, arm.n) for row in states_np]
        pmodel, fid, _ = pin_model(pin, spec, arm, gen_dir, module)
        pp = PinPython(pin, pmodel, arm, fid)
        man = json.loads((gen_dir / "manifest.json").read_text())
        if not overhead_done:
            ov = interleaved(overhead_impls(man["functions"]["impedance_torque_cartesian"], py,
                                            S, arm.n), a.rounds)
            lines += [f"## ctypes call overhead ({key}'s eq. 8 signature: "
                      f"{sum(i['size'] for i in man['functions']['impedance_torque_cartesian']['inputs'])} inputs)",
                      "", "| call | us median | us min |", "| --- | --- | --- |"]
            for name, v in ov.items():
                md, mn = stat(v)
                lines.append(f"| {name} | {md:.3f} | {mn:.3f} |")
            lines.append("")
            overhead_done = True
        lines += [f"## {key}: {arm.n} joints", "",
                  "| function | C extension | C extension, out= | C ctypes | C ctypes, out= "
                  "| generated Python | Pinocchio-Python | extension vs Pinocchio (median) "
                  "| extension vs Pinocchio (min) | extension out= vs Pinocchio (median) "
                  "| ctypes vs Pinocchio (median) |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for f in PIN_FUNCS:
            argl = [tuple(s.py[k] for k in ARGS[f]) for s in S]
            outs = [x + out_buffers(f, man) for x in argl]
            impls = {"c": (getattr(c, f), argl), "c_out": (getattr(c, f), outs),
                     "ct": (getattr(ct, f), argl), "ct_out": (getattr(ct, f), outs),
                     "py": (getattr(py, f), argl),
                     "pin": (getattr(pp, f), [PinPython.args(f, s) for s in S])}
            res = interleaved(impls, a.rounds)
            (cm, cn), (om, on), (tm, tn), (um, un), (pm_, pn), (nm, nn) = (
                stat(res[k]) for k in ("c", "c_out", "ct", "ct_out", "py", "pin"))
            lines.append(f"| {f} | {cm:.2f} ({cn:.2f}) | {om:.2f} ({on:.2f}) | {tm:.2f} ({tn:.2f}) "
                         f"| {um:.2f} ({un:.2f}) | {pm_:.2f} ({pn:.2f}) | {nm:.2f} ({nn:.2f}) "
                         f"| {nm / cm:.1f}x | {nn / cn:.1f}x | {nm / om:.1f}x | {nm / tm:.1f}x |")
            print(lines[-1], flush=True)
        lines.append("")
    lines += ["## Whole control step (ImpedanceController.step, 1 kHz readings, moving reference)",
              "", "| arm | engine=\"c\" | engine=\"python\" | ratio (median) |", "| --- | --- | --- | --- |"]
    for label, gen_dir in (("tachi_dd3, 3 joints", ROOT / "generated" / "tachi_dd3"),
                           ("Panda (19-bit encoders), 7 joints", panda_with_encoders())):
        cbuild.build(gen_dir)
        impls = step_impls(gen_dir)
        res = {k: [] for k in impls}
        for r in range(a.rounds):
            for k in (list(impls) if r % 2 == 0 else list(impls)[::-1]):
                res[k].append(impls[k]())
        (cm, cn), (pm_, pn) = stat(res["step engine=c"]), stat(res["step engine=python"])
        lines.append(f"| {label} | {cm:.2f} ({cn:.2f}) | {pm_:.2f} ({pn:.2f}) | {pm_ / cm:.1f}x |")
        print(lines[-1], flush=True)
    lines.append("")
    Path(a.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
