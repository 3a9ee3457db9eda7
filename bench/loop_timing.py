"""Real-time behaviour of runtime.loop.LoopRunner on this machine (wall clock, not virtual).

A replay driver feeds the controller pre-recorded encoder samples of a slow sinusoidal
motion (so the driver itself costs next to nothing) and discards the torques. For each
control period the loop runs for a fixed wall-clock duration and reports step-duration
percentiles, release jitter and missed deadlines. Writes bench/loop_results.md.

    python bench/loop_timing.py [--seconds 3] [--out bench/loop_results.md]
"""
from __future__ import annotations

import argparse
import math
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


def run_period(model, period, seconds):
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
    ctrl = ImpedanceController(model, M=1.0, K=[300.0, 300.0, 300.0], X_hold=X, period=period,
                               warn_passivity=False)
    drv = ReplayDriver(samples)
    steps = int(seconds / period)
    stats = LoopRunner(ctrl, drv).run(steps=steps)
    return stats


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--out", default=str(ROOT / "bench" / "loop_results.md"))
    args = ap.parse_args(argv)
    model = load_generated("tachi_dd3", backend="python")    # the pure-Python loop
    rows = []
    for p in PERIODS:
        print(f"loop: period {p * 1e3:.3g} ms for {args.seconds:g} s", flush=True)
        s = run_period(model, p, args.seconds).summary()
        rows.append((p, s))
    with open("/proc/loadavg") as fh:
        load = fh.read().split()[:3]
    lines = ["# Real-time loop timing (`runtime.loop.LoopRunner`, Python controller)", "",
             f"Command: `python bench/loop_timing.py --seconds {args.seconds:g}` (part of "
             "`make bench`). Wall clock (`time.perf_counter`), sleep then spin 0.2 ms before "
             "each release; a replay driver (pre-recorded encoder edges, negligible cost); "
             "the full Python control step of `tachi_dd3`. Not a real-time OS: the tails show "
             "what a stock Linux scheduler does to a Python loop.", "",
             f"Machine: {platform.machine()}, {platform.python_implementation()} "
             f"{platform.python_version()}, load average {' '.join(load)} at the end.", "",
             "| period | steps | step p50 | step p99 | step max | jitter rms | jitter max | "
             "missed deadlines |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for p, s in rows:
        us = lambda x: f"{x * 1e6:.1f} µs"  # noqa: E731
        lines.append(f"| {p * 1e3:.3g} ms | {s['steps']} | {us(s['step_p50_s'])} | "
                     f"{us(s['step_p99_s'])} | {us(s['step_max_s'])} | {us(s['jitter_rms_s'])} | "
                     f"{us(s['jitter_max_s'])} | {s['missed_deadlines']} "
                     f"({100.0 * s['missed_deadlines'] / s['steps']:.2f} %) |")
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
