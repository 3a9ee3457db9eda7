"""Real-time behaviour of runtime.loop.LoopRunner on this machine (wall clock, not virtual).

A replay driver feeds the controller pre-recorded encoder samples of a slow sinusoidal
motion (so the driver itself costs next to nothing) and discards the torques. For each
control period the loop runs for a fixed wall-clock duration and reports step-duration
percentiles, release jitter and missed deadlines, for the pure-Python step
(engine="python") and the generated C step behind the same API (engine="c", runtime.cstep);
then the issue-22 run, 1 kHz over --long seconds (60) per engine (in --chunk 10 s pieces,
the engines alternating, so both see the same load), with the jitter
percentiles (|release-to-release period - nominal|). Writes bench/loop_results.md.

    python bench/loop_timing.py [--seconds 3] [--long 60] [--engines python,c] [--out bench/loop_results.md]
"""
from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from runtime.controller import ImpedanceController  # noqa: E402
from runtime.loop import LoopRunner  # noqa: E402
from runtime.model import load_generated  # noqa: E402
from runtime.fake_hardware import edges_from_function  # noqa: E402

PERIODS = (3.5e-3, 1e-3, 2.5e-4, 1e-4)


class ReplayDriver:
    """HardwareInterface that replays recorded samples, timestamped with the real clock."""

    def __init__(self, samples, clock=time.perf_counter, f_clock=1e6):
        self.samples = samples           # per joint: (t, now_ticks, counts, edge_ticks)
        self.k = 0
        self.clock = clock
        self.t0 = clock()
        self.f_clock = f_clock
        self.n = len(samples)
        self.length = len(samples[0][0])

    def read(self, rd):
        k = self.k % self.length
        lap = self.k // self.length
        self.k += 1
        t_rec = self.samples[0][0][k]
        span = self.samples[0][0][-1] + (self.samples[0][0][1] - self.samples[0][0][0])
        shift = int(round(lap * span * self.f_clock))
        rd.t = t_rec + lap * span
        rd.now_ticks = self.samples[0][1][k] + shift
        for i in range(self.n):
            _, _, counts, edges = self.samples[i]
            rd.counts[i] = counts[k]
            rd.edge_ticks[i] = edges[k] + shift if edges[k] >= 0 else -1

    def write(self, tau):
        pass


def run_period(model, period, seconds, engine="python"):
    n = model.N_JOINTS
    cpr = model.ENCODER_COUNTS_PER_REV
    q0 = [0.2, 0.6, -1.2][:n] + [0.0] * max(0, n - 3)
    samples = []
    for i in range(n):
        # one closed period of a slow sine, so replaying it laps seamlessly
        f = 0.5
        fn = (lambda i: lambda t: q0[i] + 0.05 * math.sin(2 * math.pi * f * t))(i)
        t, now, c, e, _ = edges_from_function(fn, cpr[i], period, 2.0, sub=4)
        samples.append((t[:-1], now[:-1], c[:-1], e[:-1]))
    X = model.fk_cartesian(q0)
    ctrl = ImpedanceController(model, engine=engine, M=1.0, K=[300.0, 300.0, 300.0], X_hold=X,
                               period=period, warn_passivity=False)
    assert getattr(ctrl, "engine", "python") == engine, engine
    drv = ReplayDriver(samples)
    steps = int(seconds / period)
    stats = LoopRunner(ctrl, drv).run(steps=steps)
    return stats


def merge(parts):
    """One TimingStats of consecutive runs (the periods across their joins left out)."""
    from runtime.loop import TimingStats
    dur, per = [], []
    for st in parts:
        dur += st.durations[:st.steps]
        per += st.periods[:max(st.steps - 1, 0)]
    out = TimingStats(parts[0].period, dur, per, sum(st.missed for st in parts),
                      sum(st.faults for st in parts), len(dur))
    return out


def jitter_percentiles(stats, ps=(50, 99, 99.9, 100)) -> dict:
    """Percentiles of |release-to-release period - nominal|, s."""
    dev = sorted(abs(x - stats.period) for x in stats.periods[:max(stats.steps - 1, 0)])
    if not dev:
        return {p: 0.0 for p in ps}
    return {p: dev[min(len(dev) - 1, int(round((len(dev) - 1) * p / 100.0)))] for p in ps}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--long", type=float, default=60.0,
                    help="seconds of the 1 kHz run per engine (0: none)")
    ap.add_argument("--chunk", type=float, default=10.0,
                    help="the 1 kHz run in chunks of this many seconds, engines alternating")
    ap.add_argument("--engines", default="python,c")
    ap.add_argument("--out", default=str(ROOT / "bench" / "loop_results.md"))
    args = ap.parse_args(argv)
    engines = [e.strip() for e in args.engines.split(",") if e.strip()]
    model = load_generated("tachi_dd3", backend="python")
    with open("/proc/loadavg") as fh:
        load0 = fh.read().split()[:3]
    rows, long_rows = [], []
    for p in PERIODS:
        for e in engines:       # the engines interleaved, period by period
            print(f"loop: engine={e}, period {p * 1e3:.3g} ms for {args.seconds:g} s", flush=True)
            rows.append((e, p, run_period(model, p, args.seconds, e)))
    if args.long > 0:
        # in chunks, the engines alternating, so that both see the same (shared-machine) load
        chunks = max(1, int(math.ceil(args.long / args.chunk)))
        parts = {e: [] for e in engines}
        for k in range(chunks):
            for e in (engines if k % 2 == 0 else engines[::-1]):
                print(f"loop: engine={e}, 1 kHz, chunk {k + 1}/{chunks} of "
                      f"{args.long / chunks:g} s", flush=True)
                parts[e].append(run_period(model, 1e-3, args.long / chunks, e))
        long_rows = [(e, 1e-3, merge(parts[e])) for e in engines]
    with open("/proc/loadavg") as fh:
        load = fh.read().split()[:3]
    us = lambda x: f"{x * 1e6:.1f} µs"  # noqa: E731
    cmd = " ".join(["python bench/loop_timing.py", *(sys.argv[1:] if argv is None else argv)])
    lines = ["# Real-time loop timing (`runtime.loop.LoopRunner`, engine=\"python\" and \"c\")", "",
             f"Command: `{cmd}` (part of `make bench`). Wall clock (`time.perf_counter`), sleep "
             "then spin 0.2 ms before each release; a replay driver (pre-recorded encoder edges, "
             "negligible cost); the whole control step of `tachi_dd3` "
             "(ImpedanceController.step): engine=\"python\" the pure-Python step, engine=\"c\" "
             "the generated C step behind the same API (runtime.cstep). Not a real-time OS: the "
             "tails show what a stock Linux scheduler does to a Python loop.", "",
             f"Machine: {platform.machine()}, {os.cpu_count()} cores, "
             f"{platform.python_implementation()} {platform.python_version()}, load average "
             f"{' '.join(load0)} at the start, {' '.join(load)} at the end.", ""]

    def table(title, rs):
        out = [title, "", "| engine | period | steps | step p50 | step p99 | step max | jitter p50 | "
               "jitter p99 | jitter p99.9 | jitter max | jitter rms | missed deadlines |",
               "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for e, p, st in rs:
            s, j = st.summary(), jitter_percentiles(st)
            out.append(f"| {e} | {p * 1e3:.3g} ms | {s['steps']} | {us(s['step_p50_s'])} | "
                       f"{us(s['step_p99_s'])} | {us(s['step_max_s'])} | {us(j[50])} | "
                       f"{us(j[99])} | {us(j[99.9])} | {us(j[100])} | {us(s['jitter_rms_s'])} | "
                       f"{s['missed_deadlines']} "
                       f"({100.0 * s['missed_deadlines'] / max(s['steps'], 1):.2f} %) |")
        return out + [""]
    if long_rows:
        lines += table(f"## 1 kHz over {args.long:g} s per engine (issue 22; in chunks of "
                       f"{args.long / max(1, int(math.ceil(args.long / args.chunk))):g} s, the "
                       "engines alternating)", long_rows)
    lines += table(f"## Periods, {args.seconds:g} s each", rows)
    Path(args.out).write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
