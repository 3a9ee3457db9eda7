"""`bench/run.py --smoke` end to end, at a tiny size, so the benchmark cannot rot.

The smoke run covers the default arm and the scaling table's code path at n = 1..2 (the
UR5 and the Panda only run in `make bench`). No timing assertions: only that it ran, wrote
its results where it was told (never bench/results.*), that every number is positive and
finite, that every peer's agreement check against the generated code passed, and that the
target tables and the scaling figure are there.

The Pinocchio C++ harness takes minutes to compile, so the smoke run uses it only when
`make bench` has already built and cached it in bench/build/ (or when
BENCH_SMOKE_CXX=1 asks for the compile); otherwise that one peer is reported skipped.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _numbers(x, path=""):
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _numbers(v, f"{path}.{k}")
    elif isinstance(x, (list, tuple)):
        for i, v in enumerate(x):
            yield from _numbers(v, f"{path}[{i}]")
    elif isinstance(x, (int, float)) and not isinstance(x, bool):
        yield path, x


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench_smoke")
    committed = [ROOT / "bench" / f for f in ("results.md", "results.json", "scaling.png")]
    before = [p.read_bytes() if p.exists() else None for p in committed]
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "run.py"), "--smoke", "--out",
                        str(out)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, f"bench/run.py --smoke failed:\n{r.stdout}\n{r.stderr}"
    after = [p.read_bytes() if p.exists() else None for p in committed]
    assert before == after, "a smoke run must not touch bench/results.* or bench/scaling.png"
    return out, json.loads((out / "results.json").read_text())


def test_smoke_writes_results(smoke):
    out, res = smoke
    md = (out / "results.md").read_text()
    assert "SMOKE RUN" in md
    assert res["smoke"] is True
    for key in ("cpu", "cores"):
        assert res["machine"][key]
    for key in ("python", "gcc", "casadi", "sympy", "pinocchio"):
        assert res["versions"][key]
    assert res["date"] and res["command"].startswith("python bench/run.py")


def test_smoke_numbers_are_sane(smoke):
    _, res = smoke
    tau = "impedance_torque_cartesian"
    arm = res["arms"]["tachi_dd3"]
    assert arm["n"] == 3
    assert arm["c"]["O2"][tau]["median"] > 0 and arm["c"]["O3_native"][tau]["median"] > 0
    assert arm["python"]["ours"][tau]["median"] > 0
    assert arm["ops"][tau]["total"] > 0
    assert arm["c_bytes"] > 0 and arm["gcc_O2_c_s"]["median"] > 0
    assert arm["derive"]["cold_s"]["median"] > 0 and arm["derive"]["nochange_s"]["median"] > 0
    for section in ("c", "python", "derive", "ops"):
        for path, v in _numbers(arm[section], section):
            assert math.isfinite(v), f"{path} = {v}"
            assert v >= 0, f"{path} = {v}"
            if path.endswith((".median", ".min", ".max")):
                assert v > 0, f"{path} = {v}"


def test_smoke_scaling_path(smoke):
    out, res = smoke
    rows = res["scaling"]["rows"]
    assert [r["n"] for r in rows] == [1, 2]
    for r in rows:
        assert r["eq8_ops"] > 0 and r["c_bytes"] > 0 and r["derive_cold_s"] > 0
        assert r["c_ns"]["median"] > 0
        for impl, checks in r["agreement"].items():
            for fn, c in checks.items():
                assert c["ok"] and c["max_scaled"] <= 1e-9, (r["n"], impl, fn, c)
    if res["scaling"].get("png"):
        assert (out / res["scaling"]["png"]).stat().st_size > 0
        assert "![scaling](scaling.png)" in (out / "results.md").read_text()


def test_smoke_target_tables(smoke):
    out, res = smoke
    md = (out / "results.md").read_text()
    assert "## Targets (recursive formulation)" in md and "## Targets (first phase" in md
    assert "make bench" in md.splitlines()[2]           # the one command, at the top
    rows = {r["arm"]: r["checks"] for r in res["targets9"]}
    assert set(rows["tachi_dd3"]) == {"c_ratio", "ops", "py_ratio", "derive_s"}
    for checks in rows.values():
        for c in checks.values():
            assert c["pass"] in (True, False, None)


def test_smoke_peer_agreement_passed(smoke):
    _, res = smoke
    agr = res["arms"]["tachi_dd3"]["agreement"]
    must = ["generated C O2", "generated C O3_native", "CasADi Function", "SymPy lambdify"]
    try:
        import pinocchio  # noqa: F401
        must.append("Pinocchio Python")
    except ImportError:
        pass
    for impl in must:
        assert isinstance(agr.get(impl), dict), f"{impl}: {agr.get(impl)}"
    for impl, checks in agr.items():
        if isinstance(checks, str):
            assert impl == "Pinocchio C++" and checks.startswith("skipped"), (impl, checks)
            continue
        assert checks, impl
        for fn, c in checks.items():
            assert c["ok"] and c["max_scaled"] <= 1e-9 and c["states"] > 0, (impl, fn, c)
    assert "impedance_torque_cartesian" in agr["SymPy lambdify"]
    assert "impedance_torque_cartesian" in agr["CasADi Function"]
