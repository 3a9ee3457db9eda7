"""The committed results of the C-backend benches (issue 22) are complete, and the
experiments' backend comparison finds what differs. Cheap: no benchmark runs.

bench/cbackend.py -> bench/cbackend_results.md, bench/loop_timing.py ->
bench/loop_results.md, bench/exp_backends.py -> bench/exp_backends.md.
"""
from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.common import PIN_FUNCS  # noqa: E402
from bench.exp_backends import differences  # noqa: E402

BENCH = ROOT / "bench"


def _rows(text: str, first: str) -> list[list[str]]:
    return [[c.strip() for c in line.strip().strip("|").split("|")]
            for line in text.splitlines() if line.startswith(f"| {first}")]


def test_cbackend_results_have_every_function_the_overhead_and_the_step():
    text = (BENCH / "cbackend_results.md").read_text()
    assert "load average" in text and "bench/cbackend.py" in text.splitlines()[0]
    for arm in ("ur5", "panda"):
        section = text.split(f"## {arm}:")[1].split("\n## ")[0]
        for f in PIN_FUNCS:
            (row,) = _rows(section, f + " ")
            # extension, extension out=, ctypes, ctypes out=, Python, Pinocchio: "median
            # (min)", then four ratios
            assert len(row) == 11, row
            assert all(re.fullmatch(r"[\d.]+ \([\d.]+\)", c) for c in row[1:7]), row
            assert all(re.fullmatch(r"[\d.]+x", c) for c in row[7:11]), row
    for call in ("eq. 8 wrapper (as the backend calls it)", "bare foreign call, no argument",
                 "bare foreign call, one bound pointer"):
        assert f"empty C, {call}" in text, call
    assert _rows(text, "tachi_dd3, 3 joints") and _rows(text, "Panda (19-bit encoders)")


def test_loop_results_have_the_1khz_60s_run_of_both_engines():
    text = (BENCH / "loop_results.md").read_text()
    section = text.split("## 1 kHz over 60 s")[1].split("\n## ")[0]
    rows = {r[0]: r for r in _rows(section, "python") + _rows(section, "c ")}
    assert set(rows) == {"python", "c"}
    for r in rows.values():
        assert r[1] == "1 ms" and int(r[2]) == 60000 and re.match(r"\d+ \(", r[-1]), r
    assert "jitter p99.9" in section


def test_the_experiments_comparison_finds_a_difference_beyond_1e9_and_nothing_else():
    a = {"experiments": {"x": {"v": 1.0, "w": [0.5, 2.0], "figure": "/a/x.png",
                               "wall_time_s": 3.0, "ok": True, "n": float("nan")}},
         "command": "python -m sim.experiments --backend python"}
    b = {"experiments": {"x": {"v": 1.0 + 1e-10, "w": [0.5, 2.0], "figure": "/b/x.png",
                               "wall_time_s": 9.0, "ok": True, "n": float("nan")}},
         "command": "python -m sim.experiments --backend auto"}
    assert differences(a, b) == []
    b["experiments"]["x"]["w"][1] = 2.0 * (1 + 1e-8)
    b["experiments"]["x"]["ok"] = False
    d = differences(a, b)
    assert len(d) == 2 and "/experiments/x/w[1]" in d[0] + d[1] and "/experiments/x/ok" in d[0] + d[1]
    text = (BENCH / "exp_backends.md").read_text()
    assert "load average" in text and len(_rows(text, "1 ")) == 1
