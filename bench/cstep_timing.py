"""The whole control step from Python with engine="c", against its floor (issue 22: <= 2 us
for 3 joints, <= 4 us for the Panda).

    .venv/bin/python bench/cstep_timing.py [--rounds 9] [--out bench/cstep_results.md]

On the paper's arm and on the Panda (its URDF with 19-bit encoders, built as
bench/cbackend.py builds it), 1 kHz encoder readings of a moving arm, in one run, the
implementations interleaved round by round (the order rotating), per step:

* `ImpedanceController.step` with engine="c": the controller's compiled common path
  (runtime.cstep_call.hot_step) and the class's general step (the path every step took
  before the compiled one, with today's trajectory code), each with a MinimumJerk and a
  Constant reference;
* the floor: the bare foreign call of the C step (`StepCall.call`, one pre-built pointer)
  in the same loop, and the loop alone (the readings unpacked, a no-op call).

Each round runs STEPS steps of a fresh controller and keeps its least disturbed chunk of
CHUNK steps (a chunk lasts less than a scheduler slice, so a loaded machine's preemptions
drop out); reported: the median and minimum over the rounds, and the ratio to the bare
foreign call of the same round. Timings are reported, never asserted.
"""
from __future__ import annotations

import argparse
import gc
import math
import os
import platform
import statistics
import sys
import time
import types
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from runtime.controller import ImpedanceController  # noqa: E402
from runtime.fake_hardware import edges_from_function  # noqa: E402
from runtime.model import load_generated  # noqa: E402
from runtime.trajectory import Constant, MinimumJerk  # noqa: E402

STEPS = 2000
CHUNK = 100          # steps per timed chunk


def readings(mod, nsteps=STEPS, T=0.001):
    """(t, now_ticks, counts, edge_ticks) per step: each joint a slow sine (bench/cbackend.py's)."""
    n = mod.N_JOINTS
    q0 = [0.2, 0.6, -1.2] + [0.3] * (n - 3)
    cols = []
    for i in range(n):
        A, w = 0.05 + 0.02 * i, 2 * math.pi * (0.3 + 0.1 * i)
        cols.append(edges_from_function(lambda t, A=A, w=w, i=i: q0[i] + A * math.sin(w * t),
                                        mod.ENCODER_COUNTS_PER_REV[i], T, (nsteps - 1) * T, sub=4))
    data = [(cols[0][0][k], cols[0][1][k], [c[2][k] for c in cols], [c[3][k] for c in cols])
            for k in range(nsteps)]
    return data, mod.fk_cartesian(q0)


def impls(mod):
    """name -> a function of no argument returning us per step (a fresh controller each)."""
    data, X = readings(mod)
    n = mod.N_JOINTS
    kw = dict(M=1.0, K=300.0, period=0.001, torque_rate_limit=None, warn_passivity=False,
              allow_self_motion=n > 3)
    refs = {"MinimumJerk": lambda: MinimumJerk(X, [X[0] - 0.05, X[1] + 0.05, X[2] + 0.03], 1e3),
            "Constant": lambda: Constant(X)}

    chunks = [data[k:k + CHUNK] for k in range(0, len(data), CHUNK)]

    def timed(body):
        """us per step of body(readings) over the run in chunks of CHUNK steps: the least
        disturbed chunk's (a chunk is shorter than a scheduler slice)."""
        gc.disable()
        try:
            best = math.inf
            for part in chunks:
                t0 = time.perf_counter()
                body(part)
                best = min(best, time.perf_counter() - t0)
            return best / CHUNK * 1e6
        finally:
            gc.enable()

    def stepper(ref, general):
        def run():
            c = ImpedanceController(mod, engine="c", trajectory=refs[ref](), **kw)
            step = types.MethodType(type(c).step, c) if general else c.step

            def body(part):
                for t, now, counts, edges in part:
                    step(t, now, counts, edges)
            us = timed(body)
            assert c.fault == 0, c.fault_message
            return us
        return run

    c0 = ImpedanceController(mod, engine="c", trajectory=refs["Constant"](), **kw)
    call = c0._sc.call

    def bare():
        def body(part):
            for t, now, counts, edges in part:
                call()
        return timed(body)

    def empty():
        nop = lambda *a: None  # noqa: E731

        def body(part):
            for t, now, counts, edges in part:
                nop(t, now, counts, edges)
        return timed(body)
    out = {"bare foreign call of the C step": bare, "the loop alone (a no-op call)": empty}
    for ref in refs:
        out[f"step, compiled path, {ref}"] = stepper(ref, False)
        out[f"step, general path (before), {ref}"] = stepper(ref, True)
    return out


def interleaved(fns: dict, rounds: int) -> dict:
    names = list(fns)
    for f in fns.values():                    # warm-up
        f()
    res = {k: [] for k in names}
    for r in range(rounds):
        for k in names[r % len(names):] + names[:r % len(names)]:
            res[k].append(fns[k]())
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--arms", default="tachi_dd3,panda")
    ap.add_argument("--out", default=str(ROOT / "bench" / "cstep_results.md"))
    a = ap.parse_args(argv)
    cmd = " ".join([".venv/bin/python bench/cstep_timing.py",
                    *(argv if argv is not None else sys.argv[1:])])
    lines = [f"# The engine=\"c\" control step from Python (`{cmd}`)", "",
             f"{time.strftime('%Y-%m-%d %H:%M')}; {platform.machine()}, {os.cpu_count()} cores, "
             f"load average {os.getloadavg()[0]:.1f} at the start (a shared machine: the ratios "
             f"to the bare call of the same round are what counts); Python "
             f"{platform.python_version()}; {a.rounds} rounds of {STEPS} steps, interleaved, "
             f"each round's best chunk of {CHUNK} steps. us per step: median (min) over the "
             "rounds; ratio: to the bare foreign call of the same round, median (min).", ""]
    for arm in a.arms.split(","):
        if arm == "panda":
            from bench.cbackend import WORK, panda_with_encoders
            WORK.mkdir(parents=True, exist_ok=True)
            gen, label = panda_with_encoders(), "Panda (19-bit encoders), 7 joints, target <= 4 us"
        else:
            from derive import cbuild
            gen = ROOT / "generated" / arm
            cbuild.build(gen)
            label = f"{arm}, {load_generated(str(gen), backend='python').N_JOINTS} joints" + (
                ", target <= 2 us" if arm == "tachi_dd3" else "")
        res = interleaved(impls(load_generated(str(gen), backend="python")), a.rounds)
        bare = res["bare foreign call of the C step"]
        lines += [f"## {label}", "", "| per step | us median (min) | / bare call, median (min) |",
                  "| --- | --- | --- |"]
        for k, v in res.items():
            ratio = [x / b for x, b in zip(v, bare)]
            lines.append(f"| {k} | {statistics.median(v):.3f} ({min(v):.3f}) | "
                         f"{statistics.median(ratio):.1f} ({min(ratio):.1f}) |")
            print(lines[-1], flush=True)
        lines.append("")
    Path(a.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
