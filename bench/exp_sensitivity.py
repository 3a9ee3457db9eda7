"""Why experiment 1 differs between the pure-Python and the C backend (bench/exp_backends.md).

    .venv/bin/python bench/exp_sensitivity.py        # ~3 runs of experiment 1 --fast

Prints (1) how far the generated C model functions of the true arm are from the generated
Python ones at random states (the C has its own sincos kernel and other groupings: about an
ulp, relative errors up to ~1e-12 on components near zero); (2) the results of experiment 1
with the pure-Python true arm whose fk_cartesian is moved by 1e-15 m (about 9 ulp, far below
any physical meaning) against the plain run: the same values differ, by the same amounts,
as between the backends; (3) where the two runs part: the first encoder reading that
differs, an edge time stamp one tick (1 us) apart, because the simulated encoder floors
the interpolated edge time onto its 1 MHz clock. The experiments measure the closed loop
through that clock, so an ulp in the plant can move one edge by one tick and the results
by ~1e-6 relative; the controller's model and the C control step contribute nothing (the
same experiment with only those in C gives the Python results to 1e-9).
"""
from __future__ import annotations

import json
import os
import random
import re
import sys
import tempfile
import types
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault("TACHI_QUIET", "1")
os.environ["TACHI_SIM_BACKEND"] = "python"

from bench.exp_backends import differences  # noqa: E402
from runtime.model import load_generated  # noqa: E402
import sim.exp_compliance as EC  # noqa: E402
import sim.simulator as S  # noqa: E402


def per_call(P, C, n=20000):
    rng = random.Random(0)
    for name, k in (("fk_cartesian", 1), ("jacobian_cartesian", 1),
                    ("forward_dynamics_cartesian", 4)):
        nd = tot = 0
        worst = 0.0
        for _ in range(n):
            a = [[rng.uniform(-2.0, 2.0) for _ in range(3)] for _ in range(k)]
            for u, v in zip(getattr(P, name)(*a), getattr(C, name)(*a)):
                tot += 1
                if u != v:
                    nd += 1
                    worst = max(worst, abs(u - v) / max(abs(u), abs(v)))
        print(f"(1) {name}: {nd} of {tot} outputs differ between C and Python, worst "
              f"relative {worst:.1e}")


def experiment(arm, reads):
    orig_run, orig_arm = S.Simulator.run, EC.true_arm

    def run(self, *a, **k):
        read = self.enc.read

        def logged(t):
            r = read(t)
            reads.append([(x.count, x.last_edge_tick) for x in r])
            return r
        self.enc.read = logged
        return orig_run(self, *a, **k)
    S.Simulator.run, EC.true_arm = run, (lambda: arm)
    try:
        with tempfile.TemporaryDirectory() as d:
            r = EC.exp_compliance(d, fast=True, figure=False)
    finally:
        S.Simulator.run, EC.true_arm = orig_run, orig_arm
    plain = lambda o: o.tolist() if hasattr(o, "tolist") else str(o)     # noqa: E731
    return json.loads(json.dumps(r, default=plain))


def main() -> int:
    P = load_generated("tachi_dd3", backend="python")
    C = load_generated("tachi_dd3", backend="c")
    per_call(P, C)
    shifted = types.SimpleNamespace(**{k: getattr(P, k) for k in dir(P) if not k.startswith("__")})
    shifted.fk_cartesian = lambda q, out=None: [c + 1e-15 for c in P.fk_cartesian(q)]
    ra, rb = [], []
    a, b = experiment(P, ra), experiment(shifted, rb)
    d = differences(a, b)
    print(f"(2) experiment 1 (--fast), Python true arm vs the same with fk + 1e-15 m: {len(d)} "
          "values differ beyond 1e-9, e.g.")
    for x in d[:3]:
        print("      " + x)
    k = next((i for i in range(min(len(ra), len(rb))) if ra[i] != rb[i]), None)
    if k is not None:
        print(f"(3) first differing encoder reading: control step {k} (t = {k * EC.PERIOD:.4f} s):"
              f" (count, last edge tick) per joint {ra[k]} vs {rb[k]}")
    rel = []
    for x in d:
        m = re.search(r": (\S+) vs (\S+)$", x)
        try:
            u, v = float(m.group(1)), float(m.group(2))
            rel.append(abs(u - v) / max(abs(u), abs(v)))
        except (AttributeError, ValueError, ZeroDivisionError):
            pass
    if rel:
        print(f"    largest relative difference of the results: {max(rel):.1e}; median "
              f"{float(np.median(rel)):.1e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
