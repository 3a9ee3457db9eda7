"""The numbers the docs quote are the committed results (docs/results.json, written by
`make experiments`): a doc that no longer quotes them, or a quoted text that is not its value
formatted, fails."""
from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
RESULTS = json.loads((ROOT / "docs" / "results.json").read_text())
QUOTED = RESULTS["quoted"]


def _get(d, path):
    for k in path:
        d = d[k]
    return d


def test_results_are_a_full_passing_run():
    assert RESULTS["fast"] is False and RESULTS["mismatch_pct"] == 0.0
    assert RESULTS["all_pass"] is True
    from sim.experiments import REGISTRY
    for e in REGISTRY:
        assert e.key in RESULTS["experiments"]
    assert len(QUOTED) >= 30


def test_quoted_numbers_follow_sim_quotes():
    """The committed quoted numbers (and the docs named for each) are what sim.quotes makes
    of the committed results: moving a number between docs cannot leave them stale."""
    from sim.quotes import quoted_numbers
    assert quoted_numbers(RESULTS) == QUOTED


@pytest.mark.parametrize("key", sorted(QUOTED))
def test_quoted_number_is_its_value_and_in_the_docs(key):
    q = QUOTED[key]
    v = _get(RESULTS["experiments"][q["experiment"]], q["path"])
    assert v == q["value"]
    assert q["format"].format(v * q["scale"]) == q["text"]
    for doc in q["docs"]:
        text = (ROOT / doc).read_text()
        assert q["text"] in text, f"{doc} does not quote {key} = {q['text']!r} (docs/results.json)"


def test_figures_of_the_results_are_committed():
    figs = []

    def walk(x):
        if isinstance(x, dict):
            for k, v in x.items():
                if k == "figure" and isinstance(v, str):
                    figs.append(v)
                else:
                    walk(v)
        elif isinstance(x, list):
            for v in x:
                walk(v)
    walk(RESULTS["experiments"])
    assert figs
    for f in figs:
        if "variants" in f:
            continue
        assert (ROOT / f).is_file() and os.path.getsize(ROOT / f) < 300_000, f
