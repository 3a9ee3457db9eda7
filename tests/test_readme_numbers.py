"""Every number in the README's prose comes from a committed results file, or is a stated
input (a setting, a name, an equation number) listed here with its phrase.

A number in README.md (outside code blocks, inline code, HTML tags and link targets) that is
neither a FIGURES text (checked against its results file, formatted) nor inside a DEFINITIONS
phrase fails the test, and so does a FIGURES text the README no longer contains. The
experiments' numbers come from docs/results.json["quoted"] (those whose docs include the
README; tests/test_experiments_docs.py checks their values). The model table of
docs/model.md is checked against the benchmark run too.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text(encoding="utf-8")
BENCH = json.loads((ROOT / "bench" / "results.json").read_text())
EMBEDDED = json.loads((ROOT / "embedded" / "results.json").read_text())
QUOTED = json.loads((ROOT / "docs" / "results.json").read_text())["quoted"]


def _eq8_c(arm, impl):
    return BENCH["arms"][arm]["c"][impl]["impedance_torque_cartesian"]["min"]   # ns, best of


#: text in the README -> (results file, the value formatted as that text)
FIGURES = {
    "259 operations": ("bench/results.json",
                       lambda: f"{BENCH['arms']['tachi_dd3']['ops']['impedance_torque_cartesian']['total']} operations"),
    "91.2 ns": ("bench/results.json", lambda: f"{_eq8_c('tachi_dd3', 'O2'):.1f} ns"),
    "17.6x": ("bench/results.json",
              lambda: f"{_eq8_c('tachi_dd3', 'pinocchio') / _eq8_c('tachi_dd3', 'O2'):.1f}x"),
    "16,363 B": ("embedded/results.json", lambda: f"{EMBEDDED['flash_bytes']:,} B"),
}
FIGURES.update({q["text"]: ("docs/results.json", (lambda q=q: q["text"]))
                for q in QUOTED.values() if "README.md" in q["docs"]})

#: phrases whose numbers are inputs, names or references, not results
DEFINITIONS = (
    "(1990)",                 # the paper
    "(eq. 8)", "eqs. 13-29",  # equation numbers
    "K = 600 N/m",            # the compliance experiment's target
    "(3.11+)",                # the Python version needed
    "3-joint", "6 or more joints", "6- or 7-joint", "7-joint", "6-D",
    "6 N along x", "300 N/m", "20 mm",               # the five-minute program's push and K
    "10 N along x", "1 N*m about z",                 # the UR5 program's push and twist
    "1 MHz",                  # the encoder clock of the driver contract
    "Fig. 4", "Fig. 6", "Fig. 8", "eq. 27*",         # the claims map's claims (paper numbering)
    "within 2 %",             # Fig. 4's pass criterion (sim/exp_compliance.py)
)

FENCE = re.compile(r"^```.*?^```[ \t]*$", re.S | re.M)
NUMBER = re.compile(r"(?<![\w.])\d+(?:[.,]\d+)*")


def prose():
    t = FENCE.sub("", README)
    t = re.sub(r"`[^`\n]*`", " ", t)            # inline code: commands, names, values typed
    t = re.sub(r"<[^>]*>", " ", t)              # HTML tags (image sizes)
    t = re.sub(r"\]\([^)]*\)", "]", t)          # link targets
    return t


@pytest.mark.parametrize("text", sorted(FIGURES))
def test_figure_is_its_results_value_and_in_the_readme(text):
    source, value = FIGURES[text]
    assert value() == text, f"README quotes {text!r}, {source} now gives {value()!r}"
    assert text in prose(), f"README no longer quotes {text!r} ({source}): drop it from FIGURES"


def test_every_readme_number_has_a_source():
    t = prose()
    for phrase in sorted(FIGURES, key=len, reverse=True):
        t = t.replace(phrase, " ")
    for phrase in DEFINITIONS:
        t = t.replace(phrase, " ")
    left = []
    for line_no, line in enumerate(t.splitlines(), 1):
        left += [f"{m.group()!r} in: {line.strip()[:90]}" for m in NUMBER.finditer(line)]
    assert not left, ("README numbers without a results file (add them to FIGURES with their "
                      "source, or to DEFINITIONS if an input):\n" + "\n".join(left))


def test_model_table_is_the_benchmark_run():
    """docs/model.md: eq. 8 ops and the cold derive time per arm, as bench/results.json."""
    rows = {}
    for line in (ROOT / "docs" / "model.md").read_text().splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) == 5 and cells[3].replace(",", "").isdigit():
            rows[cells[0]] = (cells[3], cells[4])
    arms = BENCH["arms"]
    seven = [r for r in BENCH["scaling"]["rows"] if r["arm"] == "random7"][0]
    want = {
        "`arms/tachi_dd3.toml`": arms["tachi_dd3"],
        "UR5 (`tests/data/robots/ur5_robot.urdf`)": arms["ur5"],
        "Panda (`tests/data/robots/panda.urdf`, fingers locked)": arms["panda"],
    }
    assert len(rows) == 4, rows
    for label, a in want.items():
        ops = a["ops"]["impedance_torque_cartesian"]["total"]
        t = min(a["derive"]["cold_s"]["samples"])
        assert rows[label] == (f"{ops:,}", f"{t:.2f} s"), label
    label = [k for k in rows if k.startswith("random general geometry, 7 joints")][0]
    assert rows[label] == (f"{seven['eq8_ops']:,}", f"{seven['derive_cold_s']:.2f} s")
