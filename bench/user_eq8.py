"""Eq. 8 in C as a user's controller calls it (issue 22), against Pinocchio C++ in the same
process, for the UR5 and the Panda, in 3-D (`impedance_torque_cartesian`) and 6-D
(`impedance_torque_pose`):

    python bench/user_eq8.py [--calls N] [--repeats R] [--states S] [--cflags "-O2 ..."]

The arm's generated .c is built on its own as a user would, `gcc -O2 -fPIC -shared` (no
-std, no -march: --cflags changes the optimisation flags), opened with dlopen and called
through the dlsym'd pointers by bench/harness/bench_user.cpp, with its inputs packed (one
row per state, as the other harnesses) and scattered (every input of every state its own
Eigen::VectorXd, allocated in a shuffled order). Random states, dense SPD M, B, K (the 3-D
rows of bench/common.make_states, the 6-D rows of bench/pose_eq8.make_states). Every output
(ours packed and scattered, the peer) is checked against the generated Python at every
state to 1e-9 (scaled) before anything is timed. Per repeat all eight blocks (space x
layout x ours / Pinocchio) run interleaved; a ratio is the median of the per-repeat
ratios, beside the ratio of the minima.

Writes bench/user_results.md (and .json) with the command and the load average.
"""
from __future__ import annotations

import argparse
import json
import os
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.build import PIN_FLAGS, harness_key  # noqa: E402
from bench.common import BENCH, HARNESS, SPECS, TOL, BenchError, log, make_states  # noqa: E402
from bench import pose_eq8  # noqa: E402
from bench.peers import pin_model, pin_model_text  # noqa: E402

#: C vs Pinocchio C++ targets: issue 22 (3-D eq. 8), issue 19 (6-D)
TARGETS = {("ur5", "cartesian"): 12.0, ("panda", "cartesian"): 10.0,
           ("ur5", "pose"): 10.0, ("panda", "pose"): 10.0}
SPACES, LAYOUTS = ("cartesian", "pose"), ("packed", "scattered")
USER_CFLAGS = "-O2"


def harness_exe(build: Path) -> Path:
    """bench_user.cpp compiled and linked once (arm-independent; cached by its hash)."""
    prefix, eig, key = harness_key(("bench_user.cpp", "pose_peer.h", "bench_pinocchio.cpp",
                                    "state.h"))
    exe = build / f"bench_user_{key}"
    if not exe.exists():
        log("compiling bench/harness/bench_user.cpp (once; cached in bench/build)")
        lib = prefix / "lib"
        cmd = ["g++", *PIN_FLAGS, f"-I{prefix / 'include'}", f"-I{eig}", f"-I{HARNESS}",
               str(HARNESS / "bench_user.cpp"), "-o", str(exe) + ".tmp", f"-L{lib}",
               f"-Wl,-rpath,{lib}", "-lpinocchio_default", "-ldl"]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise BenchError(f"bench_user.cpp does not compile:\n{r.stderr[-4000:]}")
        Path(str(exe) + ".tmp").replace(exe)
    return exe


def build_library(gen_dir: Path, module: str, work: Path, cflags: str) -> Path:
    """The generated .c as a user builds it: gcc <cflags> -fPIC -shared (no -std, -march)."""
    so = work / f"lib{module}.so"
    subprocess.run(["gcc", *shlex.split(cflags), "-fPIC", "-shared", str(gen_dir / f"{module}.c"),
                    "-o", str(so), "-lm"], check=True)
    return so


def summary(xs):
    return {"median": statistics.median(xs), "min": min(xs)}


def bench_arm(key, work: Path, exe: Path, calls, repeats, nstates, cflags):
    import pinocchio as pin
    from derive.armload import load_arm
    from derive.generate import generate
    from runtime.model import load_generated
    spec = SPECS[key]
    res = generate(spec.path, out_root=work / "gen", tip=spec.tip, force=True)
    gen = load_generated(str(res.out_dir), backend="python")
    arm = load_arm(spec.path, tip=spec.tip)
    n = arm.n
    man = json.loads((res.out_dir / "manifest.json").read_text())["functions"]
    model, fid, _ = pin_model(pin, spec, arm, res.out_dir, res.module)
    mfile = work / f"{key}_model.txt"
    mfile.write_text(pin_model_text(pin, model, arm, fid))
    s3 = make_states(arm, gen, nstates)
    s6 = pose_eq8.make_states(gen, n, nstates)
    f3, f6 = work / f"{key}_s3.bin", work / f"{key}_s6.bin"
    np.ascontiguousarray(s3, dtype="<f8").tofile(f3)
    np.ascontiguousarray(np.pad(s6, ((0, 0), (0, 6))), dtype="<f8").tofile(f6)
    so = build_library(res.out_dir, res.module, work, cflags)
    args = [str(mfile), str(so), res.module, str(f3), str(f6), str(nstates)]
    subprocess.run([str(exe), "check", *args, str(work / f"{key}_out.bin")], check=True)
    out = np.fromfile(work / f"{key}_out.bin").reshape(2, 3, nstates, n)
    o = 3 * n
    ref = {"cartesian": np.array([gen.impedance_torque_cartesian(
               *[list(r[a:b]) for a, b in ((0, n), (n, 2 * n), (2 * n, o), (o, o + 3),
                                            (o + 3, o + 6), (o + 6, o + 9), (o + 9, o + 18),
                                            (o + 18, o + 27), (o + 27, o + 36))])
                                   for r in s3]),
           "pose": np.array([gen.impedance_torque_pose(*pose_eq8.split(r, n)) for r in s6])}
    errs = {}
    for si, sp in enumerate(SPACES):
        for wi, who in enumerate(("ours_packed", "ours_scattered", "pinocchio_cxx")):
            errs[f"{sp}_{who}"] = pose_eq8.agree(out[si, wi], ref[sp])
    bad = {k: v for k, v in errs.items() if not v <= TOL}
    if bad:
        raise BenchError(f"{key}: eq. 8 disagrees with the generated Python: {bad}")
    log(f"{key}: eq. 8 (3-D, 6-D; packed, scattered, Pinocchio) agrees at {nstates} states "
        f"(worst {max(errs.values()):.1e})")
    r = subprocess.run([str(exe), "time", *args, str(calls), str(repeats)], check=True,
                       capture_output=True, text=True)
    t: dict = {}
    for line in r.stdout.splitlines():
        if line.strip():
            sp, lay, who, _, ns = line.split()
            t.setdefault((sp, lay, who), []).append(float(ns))
    rows = []
    for sp in SPACES:
        for lay in LAYOUTS:
            a, b = t[(sp, lay, "ours")], t[(sp, lay, "pinocchio")]
            rows.append({"arm": key, "n": n, "space": sp, "layout": lay,
                         "ops": man[f"impedance_torque_{sp}"]["ops"],
                         "ours_ns": summary(a), "pinocchio_ns": summary(b),
                         "ratio": statistics.median(y / x for x, y in zip(a, b)),
                         "ratio_of_minima": min(b) / min(a), "target": TARGETS[(key, sp)]})
    return {"rows": rows, "agreement": errs}


def report(data) -> str:
    load = data["loadavg"]
    lines = ["# Eq. 8 in C as a user calls it, against Pinocchio C++ (issue 22)", "",
             f"Written by `{data['command']}` ({data['date']}, load average "
             f"{load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f} at the start on "
             f"{data['cores']} cores; {data['repeats']} repeats of {data['calls']} calls, "
             f"the peer {max(1, data['calls'] // 8)}, all blocks interleaved in each "
             "repeat). The generated .c built as `gcc "
             f"{data['cflags']} -fPIC -shared`, opened with dlopen, called through the "
             "dlsym'd pointer (bench/harness/bench_user.cpp); packed: every input a pointer "
             "into one row per state; scattered: every input of every state its own "
             "Eigen::VectorXd, allocated in a shuffled order. The peer (Pinocchio C++, same "
             "process, same inputs) is bench/harness/pose_peer.h. Random states, dense SPD "
             "M, B, K; ours (both layouts) and the peer agree with the generated Python to "
             "1e-9 at every state first. Times in ns, median (min); ratio = median of the "
             "per-repeat ratios, then the ratio of the minima.", "",
             "| arm | space | layout | ops | ours ns | Pinocchio C++ ns | ratio | ratio of minima | target |",
             "|---|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in data["rows"]:
        lines.append(f"| {r['arm']} | {r['space']} | {r['layout']} | {r['ops']} | "
                     f"{r['ours_ns']['median']:.1f} ({r['ours_ns']['min']:.1f}) | "
                     f"{r['pinocchio_ns']['median']:.0f} ({r['pinocchio_ns']['min']:.0f}) | "
                     f"**{r['ratio']:.1f}x** | {r['ratio_of_minima']:.1f}x | "
                     f">= {r['target']:.0f}x |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=11)
    ap.add_argument("--states", type=int, default=256, help="a power of two")
    ap.add_argument("--cflags", default=USER_CFLAGS,
                    help="the user's optimisation flags (default: -O2)")
    ap.add_argument("--out", type=Path, default=BENCH,
                    help="directory of user_results.md / .json (default: bench/)")
    args = ap.parse_args(argv)
    if args.states <= 0 or args.states & (args.states - 1):
        print("bench: error: --states must be a power of two", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    load = os.getloadavg()
    try:
        build = BENCH / "build"
        build.mkdir(exist_ok=True)
        exe = harness_exe(build)
        with tempfile.TemporaryDirectory(prefix="bench_user_") as tmp:
            per = [bench_arm(k, Path(tmp), exe, args.calls, args.repeats, args.states,
                             args.cflags) for k in ("ur5", "panda")]
    except (BenchError, subprocess.CalledProcessError) as e:
        print(f"bench: error: {e}", file=sys.stderr)
        return 1
    argv_ = sys.argv[1:] if argv is None else argv
    data = {"command": " ".join(["python bench/user_eq8.py", *argv_]),
            "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "loadavg": [round(x, 2) for x in load], "cores": os.cpu_count(),
            "calls": args.calls, "repeats": args.repeats, "states": args.states,
            "cflags": args.cflags, "rows": [r for p in per for r in p["rows"]],
            "agreement": {k: p["agreement"] for k, p in zip(("ur5", "panda"), per)},
            "seconds": round(time.perf_counter() - t0)}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "user_results.json").write_text(json.dumps(data, indent=1) + "\n")
    (args.out / "user_results.md").write_text(report(data))
    for r in data["rows"]:
        log(f"{r['arm']} {r['space']} {r['layout']}: ours {r['ours_ns']['median']:.1f} ns, "
            f"Pinocchio {r['pinocchio_ns']['median']:.0f} ns: {r['ratio']:.1f}x "
            f"(minima {r['ratio_of_minima']:.1f}x; target {r['target']:.0f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
