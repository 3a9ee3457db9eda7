"""results.md from one run's results. The prose and the tables are the template
bench/results.md.j2; this module gives it the number formats (as jinja filters) and the
few aggregates a template should not compute (report_context)."""
from __future__ import annotations

import functools
import traceback
from pathlib import Path

import jinja2

from bench.common import (BENCH, C_FUNCS, LABELS, PIN_FUNCS, SCALING_SEED, SEED, TAU, TOL,
    BenchError)
from bench.pose_report import merge_section, section
from bench.targets import dig, ratio, ratio_pairs

COMMAND = "make bench"
TEMPLATE = "results.md.j2"


class ReportError(BenchError):
    """The results lack something the report needs (one line: what and where)."""


# ------------------------------------------------------------------ number formats
def fmt(x, nd=1):
    """3 significant-ish digits: 123, 12.3, 1.23 (nd=1) or 1.234 (nd=2), 0.123 ..."""
    if x is None:
        return "n/a"
    if x >= 100:
        return f"{x:.0f}"
    if x >= 10:
        return f"{x:.1f}" if nd >= 1 else f"{x:.0f}"
    return f"{x:.{max(nd, 1) + (1 if x < 1 else 0)}f}"


def cell(st: dict | None, nd=1) -> str:
    """best of the repeats, then the median and the worst in parentheses"""
    if not st:
        return "n/a"
    return f"{fmt(st['min'], nd)} ({fmt(st['median'], nd)}, {fmt(st['max'], nd)})"


def rcell(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.1f}x"


def verdict(p) -> str:
    return "pass" if p else ("**MISS**" if p is False else "n/a")


def check_cell(checks: dict, key: str) -> str | None:
    """One target check as 'measured (target: verdict)', None if the arm has no such check."""
    x = checks.get(key)
    if not x:
        return None
    return f"{x['measured']} ({x['target']}: {verdict(x['pass'])})"


def _strict(fn):
    """A filter that fails on an undefined value (a key missing from the results) with the
    template's own UndefinedError, instead of formatting it (format specs raise TypeError)."""
    def f(x, *args):
        if isinstance(x, jinja2.Undefined):
            str(x)                          # StrictUndefined: raises UndefinedError
        return fn(x, *args)
    return f


FILTERS = {
    "cell": cell, "rcell": rcell, "verdict": verdict,
    "fixed": lambda x, nd: f"{x:.{nd}f}",
    "thousands": lambda x: f"{x:,}",
    "kb": lambda nbytes: f"{nbytes / 1024:.0f}",
    "sci": lambda x: f"{x:.1e}",
    "general": lambda x: f"{x:g}",
    "pairs": lambda d, sep: ", ".join(f"{k}{sep}{v}" for k, v in d.items()),
}


# ------------------------------------------------------------------ aggregates
def _agreement_rows(A: dict, scaling: dict | None) -> list[dict]:
    """One row per arm and implementation (and one per implementation over the scaling
    table's random arms): functions checked, states, worst differences, pass / FAIL; or the
    reason it was skipped."""
    rows = []

    def summary(arm, impl, nfun, res):
        return {"arm": arm, "impl": impl, "skipped": None, "functions": nfun,
                "states": max(r["states"] for r in res),
                "max_abs": max(r["max_abs"] for r in res),
                "max_scaled": max(r["max_scaled"] for r in res),
                "ok": all(r["ok"] for r in res)}
    for key, a in A.items():
        for impl, res in a["agreement"].items():
            if isinstance(res, str):
                rows.append({"arm": key, "impl": impl, "skipped": res})
            else:
                rows.append(summary(key, impl, len(res), list(res.values())))
    if scaling and scaling.get("rows"):
        sr = scaling["rows"]
        for impl in ("generated C O2", "Pinocchio C++"):
            res = [x for r in sr for x in (r.get("agreement", {}).get(impl) or {}).values()]
            if res:
                nfun = len(C_FUNCS) if impl.startswith("generated") else len(PIN_FUNCS)
                rows.append(summary(f"random n = {sr[0]['n']}..{sr[-1]['n']}", impl, nfun, res))
    return rows


def report_context(R: dict) -> dict:
    """What the template reads: the results themselves (R), the two target tables, and the
    aggregates: checks passed, the union of the derive stages, the agreement summary."""
    A = R["arms"]
    recursive = R["targets9"]          # results.json keeps the historical keys
    stage_names: list[str] = []
    for a in A.values():
        for k in a["derive"]["stages_s"]:
            if k not in stage_names:
                stage_names.append(k)
    return {
        "R": R, "recursive": recursive, "default_arm": R["targets6"],
        "npass": sum(1 for r in recursive for x in r["checks"].values() if x["pass"]),
        "nall": sum(1 for r in recursive for x in r["checks"].values()
                    if x["pass"] is not None),
        "first": next(iter(A.values())),
        "stage_names": stage_names,
        "agreement": _agreement_rows(A, R.get("scaling")),
        "make_derive_nochange": dig(A, "tachi_dd3", "derive", "make_derive_nochange_s"),
        "COMMAND": COMMAND, "SEED": SEED, "SCALING_SEED": SCALING_SEED, "TOL": TOL,
        "TAU": TAU, "C_FUNCS": C_FUNCS, "LABELS": LABELS,
        "ratio": ratio, "ratio_pairs": ratio_pairs, "check_cell": check_cell,
    }


# ------------------------------------------------------------------ rendering
@functools.lru_cache(maxsize=None)
def environment() -> jinja2.Environment:
    """The report's jinja2 environment (StrictUndefined, the filters), built once."""
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(BENCH)),
                             undefined=jinja2.StrictUndefined, keep_trailing_newline=True,
                             trim_blocks=True, lstrip_blocks=True, autoescape=False)
    env.filters.update({name: _strict(fn) for name, fn in FILTERS.items()})
    return env


def render_report(R: dict) -> str:
    """results.md as text; ReportError (one line) if the results lack a key it needs."""
    try:
        text = environment().get_template(TEMPLATE).render(report_context(R))
        pose = R.get("pose_eq8")
        if pose:                               # bench/pose_eq8.py's 6-D eq. 8 rows
            text = merge_section(text, section(pose["rows"], pose["command"]))
        return text
    except jinja2.UndefinedError as e:
        lines = [fr.lineno for fr in traceback.extract_tb(e.__traceback__)
                 if fr.filename.endswith(TEMPLATE)]
        where = f"bench/{TEMPLATE}" + (f" line {lines[-1]}" if lines else "")
        raise ReportError(f"{where}: the results lack a value: {e.message}") from None
    except KeyError as e:
        raise ReportError(f"bench/report.py: the results lack the key {e}") from None


def write_report(R: dict, out: Path) -> None:
    """out/results.md; rendered whole first, so that bad results leave no partial file."""
    text = render_report(R)
    Path(out).joinpath("results.md").write_text(text)
