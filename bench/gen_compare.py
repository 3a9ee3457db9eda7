"""Two generations of one arm's C side by side: the bench/run.py C functions timed in one
interleaved run of the C harness (-O2; min and median ns per call) and their instructions per
call under valgrind --tool=cachegrind (the difference of 2000 and 1000 calls: load-independent).

    python bench/gen_compare.py ARM_FILE TIP MODULE BEFORE_DIR AFTER_DIR [ROUNDS CALLS]

BEFORE_DIR / AFTER_DIR: generated folders (python -m derive ARM_FILE --tip TIP --out DIR,
then DIR/MODULE) of the two generations. Not part of make bench.
"""
import statistics
import subprocess
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench.build import build_generated_c, load_generated  # noqa: E402
from bench.common import C_FUNCS, make_states  # noqa: E402
from derive.armload import load_arm  # noqa: E402

NSTATES = 256


def instructions(exe, states, f: str, calls: int) -> int:
    r = subprocess.run(["valgrind", "--tool=cachegrind", "--cache-sim=no",
                        "--cachegrind-out-file=/dev/null", str(exe), "time", str(states),
                        str(NSTATES), str(calls), "1", f], capture_output=True, text=True)
    line = next(x for x in r.stderr.splitlines() if "I" in x and "refs" in x)
    return int(line.split(":")[1].replace(",", "").split()[0])


def main(arm_file, tip, module, before, after, rounds="14", calls="20000"):
    rounds, calls = int(rounds), int(calls)
    work = Path("bench/build/gen_compare") / module
    work.mkdir(parents=True, exist_ok=True)
    arm = load_arm(arm_file, tip=tip)
    states = work / "states.bin"
    make_states(arm, load_generated(Path(after), module, tag="cmp_"), NSTATES).tofile(states)
    exes = {tag: build_generated_c(Path(d), module, arm.n, work, {"O2": ["-O2"]},
                                   tag=tag + "_")[tag + "_O2"]["exe"]
            for tag, d in (("before", before), ("after", after))}
    out = {}
    for tag, e in exes.items():
        subprocess.run([str(e), "check", str(states), str(NSTATES), str(work / tag)], check=True)
        out[tag] = np.fromfile(work / tag)
    diff = np.max(np.abs(out["before"] - out["after"]) / (1 + np.abs(out["before"])))
    print(f"{module}: outputs of the two builds agree to {diff:.1e} (relative)")
    T = {tag: {f: [] for f in C_FUNCS} for tag in exes}
    for r in range(rounds):
        for tag in (("before", "after") if r % 2 == 0 else ("after", "before")):
            res = subprocess.run([str(exes[tag]), "time", str(states), str(NSTATES), str(calls),
                                  "1", *C_FUNCS], capture_output=True, text=True, check=True)
            for line in res.stdout.splitlines():
                name, _, v = line.split()
                if name in T[tag]:
                    T[tag][name].append(float(v))
    print(f"| function | min before / after (ns) | median before / after | instructions "
          f"before / after |\n| --- | --- | --- | --- |")
    for f in C_FUNCS:
        ir = {t: (instructions(e, states, f, 2000) - instructions(e, states, f, 1000)) / 1000
              for t, e in exes.items()}
        b, a = T["before"][f], T["after"][f]
        print(f"| {f} | {min(b):.1f} / {min(a):.1f} | {statistics.median(b):.1f} / "
              f"{statistics.median(a):.1f} | {ir['before']:.0f} / {ir['after']:.0f} |")


if __name__ == "__main__":
    main(*sys.argv[1:])
