"""The 6-D eq. 8 section of bench/results.md, from the `pose_eq8` key of results.json
(written by bench/pose_eq8.py); bench/report.py renders it after the template, between the
POSE_EQ8 markers."""
from __future__ import annotations

MARK_BEGIN, MARK_END = "<!-- POSE_EQ8 BEGIN -->", "<!-- POSE_EQ8 END -->"


def section(rows, cmd) -> str:
    lines = [MARK_BEGIN, "## 6-D eq. 8 (pose space), against Pinocchio", "",
             "Written by `python bench/pose_eq8.py` (run by `make bench` after bench/run.py); "
             "the peer composes eq. 8 in 6-D from rnea, the frame Jacobian "
             "(LOCAL_WORLD_ALIGNED), the frame velocity and classical acceleration, log3 and "
             "the 6x6 products, in C++ (bench/harness/bench_pose.cpp, in the same process as "
             "the generated C at -O2) and from Python. Dense SPD 6x6 gains, random states; "
             "every implementation agrees with the generated Python to 1e-9 first. Ratio = "
             "median of the per-repeat ratios (interleaved); times are median (min).", "",
             "| arm | ops (target) | C ns | Pinocchio C++ ns | C vs C++ (target) | Python us | "
             "Pinocchio-Python us | Python vs Pinocchio-Python (target) |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        tg = r["targets"]
        lines.append(
            f"| {r['arm']} ({r['n']} joints) | {r['ops']} (<= {tg['ops']}) | "
            f"{r['c_ns']['median']:.0f} ({r['c_ns']['min']:.0f}) | "
            f"{r['pinocchio_cxx_ns']['median']:.0f} ({r['pinocchio_cxx_ns']['min']:.0f}) | "
            f"**{r['c_ratio']:.1f}x** (>= {tg['c_ratio']:.0f}x) | "
            f"{r['python_us']['median']:.1f} ({r['python_us']['min']:.1f}) | "
            f"{r['pinocchio_python_us']['median']:.1f} ({r['pinocchio_python_us']['min']:.1f}) | "
            f"**{r['py_ratio']:.2f}x** (>= {tg['py_ratio']:.0f}x) |")
    lines += ["", f"Command: `{cmd}`.", MARK_END, ""]
    return "\n".join(lines)


def merge_section(md: str, sec: str) -> str:
    """results.md with `sec` between the POSE_EQ8 markers (appended if they are absent)."""
    if MARK_BEGIN in md and MARK_END in md:
        return md[:md.index(MARK_BEGIN)] + sec + md[md.index(MARK_END) + len(MARK_END) + 1:]
    return md.rstrip("\n") + "\n\n" + sec
