"""Wall time of the experiments on the pure-Python backend and on the C backend, same results.

    .venv/bin/python bench/exp_backends.py [--only 1,3,4,6] [--full] [--rounds 1]
                                           [--python-plant] [--out bench/exp_backends.md]

Runs `python -m sim.experiments --out DIR --only ID [--fast] --backend B` for each
experiment, B = python (the generated Python and engine="python" everywhere) and auto (the
generated C through runtime.cmodel and the C control step where the arm's library is
built), interleaved (the order alternates per round), and reports per experiment the wall
and CPU time (the child's user + sys) of each, their ratio, and whether every number of
the two results.json files agrees to 1e-9 (relative, or absolute below 1): the
experiments' results must not change with the backend. --fast (the default) is the short
version the tests run; --full the `make experiments` horizons (minutes each).
--python-plant adds a third run per round, the C backend with the simulator's Python plant
(TACHI_SIM_PLANT=python: what the C backend ran before sim/cplant.py), and whether its
results are the C plant's exactly (they must be: the same generated C underneath).

Timings are reported, never asserted.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TOL = 1e-9
#: run metadata, not results (the command names the backend and the folder)
SKIP = ("command", "timing", "wall_s", "wall_time_s", "elapsed_s", "seconds", "generated",
        "date", "backend", "figure", "figures", "gif", "png")


def run_one(exp: str, backend: str, fast: bool, out: Path) -> tuple[float, float, dict]:
    """(wall s, child CPU s, results.json) of one experiment on one backend ("pyplant": the
    C backend with the simulator's Python plant)."""
    cmd = [sys.executable, "-m", "sim.experiments", "--out", str(out), "--only", exp,
           "--quiet", "--backend", "auto" if backend == "pyplant" else backend] + \
        (["--fast"] if fast else [])
    env = dict(os.environ, TACHI_SIM_PLANT="python" if backend == "pyplant" else "auto")
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({p.returncode}):\n{p.stderr[-2000:]}")
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return wall, cpu, json.loads((out / "results.json").read_text())


def differences(a, b, path="", tol=TOL) -> list[str]:
    """Where two results trees differ: numbers beyond tol, anything else not equal."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = [f"{path}/{k}: only one side" for k in set(a) ^ set(b)]
        for k in sorted(set(a) & set(b)):
            if k in SKIP:
                continue                       # run metadata, not results
            out += differences(a[k], b[k], f"{path}/{k}", tol)
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: length {len(a)} vs {len(b)}"]
        return [d for x, y, i in zip(a, b, range(len(a)))
                for d in differences(x, y, f"{path}[{i}]", tol)]
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and \
            not isinstance(a, bool) and not isinstance(b, bool):
        if a == b or (math.isnan(a) and math.isnan(b)):
            return []
        if abs(a - b) <= tol * max(1.0, abs(a), abs(b)):
            return []
        return [f"{path}: {a!r} vs {b!r}"]
    return [] if a == b else [f"{path}: {a!r} vs {b!r}"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="1,3,4,6")
    ap.add_argument("--full", action="store_true", help="make experiments' horizons")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--python-plant", action="store_true",
                    help="also the C backend with the Python plant (TACHI_SIM_PLANT=python)")
    ap.add_argument("--out", default=str(ROOT / "bench" / "exp_backends.md"))
    a = ap.parse_args(argv)
    exps = [e.strip() for e in a.only.split(",") if e.strip()]
    load0 = os.getloadavg()
    rows = []
    with tempfile.TemporaryDirectory(prefix="exp-backends-") as tmp:
        for exp in exps:
            configs = ("python", "auto") + (("pyplant",) if a.python_plant else ())
            res = {b: [] for b in configs}
            results = {}
            for r in range(a.rounds):
                order = configs if r % 2 == 0 else configs[::-1]
                for b in order:
                    wall, cpu, rj = run_one(exp, b, not a.full, Path(tmp) / f"{exp}-{b}-{r}")
                    res[b].append((wall, cpu))
                    results[b] = rj
                    print(f"experiment {exp}, backend {b}: {wall:.1f} s wall, {cpu:.1f} s CPU",
                          flush=True)
            diff = differences(results["python"], results["auto"])
            same = (differences(results["pyplant"], results["auto"], tol=0.0)
                    if a.python_plant else None)
            rows.append((exp, res, diff, same))
    load1 = os.getloadavg()
    cmd = " ".join(["bench/exp_backends.py", *(sys.argv[1:] if argv is None else argv)])
    lines = [f"# Experiments: pure-Python backend vs C backend (`.venv/bin/python {cmd}`)", "",
             f"{time.strftime('%Y-%m-%d %H:%M')}; {platform.machine()}, {os.cpu_count()} cores, "
             f"load average {load0[0]:.1f} at the start, {load1[0]:.1f} at the end (shared "
             f"machine: wall times are noisy, CPU times less so); Python "
             f"{platform.python_version()}; {'full' if a.full else '--fast'} horizons; "
             f"{a.rounds} round(s), the order alternating. Seconds: min over the rounds.", "",
             "| experiment | python wall | C wall | wall ratio | python CPU | C CPU | CPU ratio "
             "| results equal (1e-9) |"
             + (" C backend, Python plant: wall / CPU | its results = the C plant's, exactly |"
                if a.python_plant else ""),
             "| --- | --- | --- | --- | --- | --- | --- | --- |"
             + (" --- | --- |" if a.python_plant else "")]
    for exp, res, diff, same in rows:
        pw, pc = min(w for w, _ in res["python"]), min(c for _, c in res["python"])
        cw, cc = min(w for w, _ in res["auto"]), min(c for _, c in res["auto"])
        eq = "yes" if not diff else f"NO: {len(diff)} differ, e.g. {diff[0]}"
        line = (f"| {exp} | {pw:.1f} | {cw:.1f} | {pw / cw:.2f}x | {pc:.1f} | {cc:.1f} | "
                f"{pc / cc:.2f}x | {eq} |")
        if same is not None:
            ow, oc = min(w for w, _ in res["pyplant"]), min(c for _, c in res["pyplant"])
            line += (f" {ow:.1f} / {oc:.1f} | "
                     + ("yes" if not same else f"NO: {len(same)} differ, e.g. {same[0]}") + " |")
        lines.append(line)
    Path(a.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0 if all(not d and not s for _, _, d, s in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
