"""bench/user_eq8.py (issue 22: eq. 8 in C as a user calls it, a `gcc -O2 -fPIC -shared`
library through dlopen, inputs packed or scattered, against Pinocchio C++): its committed
results are complete, and its report renders every row. Cheap: no benchmark runs."""
from __future__ import annotations

import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench import user_eq8  # noqa: E402

BENCH = ROOT / "bench"
CELL = r"[\d.]+ \([\d.]+\)"


def _rows(text):
    return [[c.strip() for c in line.strip().strip("|").split("|")]
            for line in text.splitlines() if re.match(r"\| (ur5|panda) \|", line)]


def test_committed_results_have_every_arm_space_and_layout():
    text = (BENCH / "user_results.md").read_text()
    assert "python bench/user_eq8.py" in text and "load average" in text
    rows = _rows(text)
    keys = {(r[0], r[1], r[2]) for r in rows}
    assert keys == {(a, s, lay) for a in ("ur5", "panda") for s in user_eq8.SPACES
                    for lay in user_eq8.LAYOUTS}, keys
    for r in rows:
        assert re.fullmatch(CELL, r[4]) and re.fullmatch(r"\d+ \(\d+\)", r[5]), r
        assert re.fullmatch(r"\*\*[\d.]+x\*\*", r[6]) and re.fullmatch(r"[\d.]+x", r[7]), r
        assert r[8] == f">= {user_eq8.TARGETS[(r[0], r[1])]:.0f}x", r
    data = json.loads((BENCH / "user_results.json").read_text())
    assert data["command"] in text and len(data["rows"]) == len(rows)
    assert all(v <= 1e-9 for arm in data["agreement"].values() for v in arm.values())


def test_report_renders_each_row_with_median_minimum_and_both_ratios():
    row = {"arm": "ur5", "n": 6, "space": "pose", "layout": "scattered", "ops": 1070,
           "ours_ns": {"median": 301.25, "min": 290.0},
           "pinocchio_ns": {"median": 3300.0, "min": 3200.0}, "ratio": 10.96,
           "ratio_of_minima": 11.53, "target": 10.0}
    data = {"command": "python bench/user_eq8.py", "date": "d", "loadavg": [1.0, 2.0, 3.0],
            "cores": 2, "calls": 100, "repeats": 3, "cflags": "-O2", "rows": [row]}
    (r,) = _rows(user_eq8.report(data))
    assert r == ["ur5", "pose", "scattered", "1070", "301.2 (290.0)", "3300 (3200)",
                 "**11.0x**", "11.5x", ">= 10x"]
