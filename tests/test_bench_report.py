"""bench/results.md is a template (bench/results.md.j2) rendered from bench/results.json.

Golden: the committed results.json renders to the committed results.md byte for byte, and
the target tables and the analysis paragraphs stored in results.json are what
bench/targets.py and bench/analysis.py compute from it (a change to a target or to the
analysis needs `python bench/run.py --report-only bench/results.json`, or `make bench`).
A key missing from the results is a one-line error naming the template line, never an
empty cell (StrictUndefined). Cheap: no benchmark runs, only rendering.
"""
from __future__ import annotations

import copy
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.analysis import analysis  # noqa: E402
from bench.report import ReportError, render_report, write_report  # noqa: E402
from bench.targets import default_arm_targets, recursive_targets  # noqa: E402

RESULTS = ROOT / "bench" / "results.json"
REPORT = ROOT / "bench" / "results.md"


@pytest.fixture(scope="module")
def committed() -> dict:
    return json.loads(RESULTS.read_text())


def test_committed_results_render_to_the_committed_report(committed, tmp_path):
    write_report(copy.deepcopy(committed), tmp_path)
    got, want = (tmp_path / "results.md").read_bytes(), REPORT.read_bytes()
    if got != want:
        gl, wl = got.decode().splitlines(), want.decode().splitlines()
        i = next((k for k, (a, b) in enumerate(zip(gl, wl)) if a != b), min(len(gl), len(wl)))
        pytest.fail(f"bench/results.md differs from a render of bench/results.json at line "
                    f"{i + 1}:\n  rendered:  {gl[i] if i < len(gl) else '<end>'}\n"
                    f"  committed: {wl[i] if i < len(wl) else '<end>'}")


def test_stored_targets_and_analysis_are_what_the_code_computes(committed):
    # results.json keeps the historical keys: targets9 = recursive, targets6 = default arm
    assert recursive_targets(committed) == committed["targets9"]
    assert default_arm_targets(committed) == committed["targets6"]
    assert analysis(committed) == committed["analysis"]


def _drop(d, path):
    for k in path[:-1]:
        d = d[k]
    del d[path[-1]]


@pytest.mark.parametrize("path, name", [
    (("machine", "cpu"), "cpu"),                          # the header
    (("arms", "ur5", "c_bytes"), "c_bytes"),              # a table cell of one arm
    (("scaling", "rows", 3, "eq8_ops"), "eq8_ops"),        # a row of the scaling table
    (("startup", "python_startup_s"), "python_startup_s"),  # a figure in the prose
])
def test_a_missing_key_is_a_clear_error(committed, tmp_path, path, name):
    R = copy.deepcopy(committed)
    _drop(R, path)
    with pytest.raises(ReportError, match=rf"^bench/results\.md\.j2 line \d+: .*'{name}'") as e:
        write_report(R, tmp_path)
    assert "\n" not in str(e.value)
    assert not (tmp_path / "results.md").exists(), "a failed render must not write a file"


def test_a_missing_table_is_a_clear_error(committed):
    R = copy.deepcopy(committed)
    del R["targets9"]
    with pytest.raises(ReportError, match="'targets9'"):
        render_report(R)


def test_optional_figures_read_n_a_not_an_error(committed):
    R = copy.deepcopy(committed)
    del R["machine"]["loadavg_at_start"]
    R["arms"]["ur5"]["c"].pop("pinocchio")
    md = render_report(R)
    assert "load average at start n/a," in md
    assert "| eq. 8 torque Ta (cartesian) | " in md and "| n/a | n/a | n/a |" in md
