"""`bench/run.py --smoke` end to end, at a tiny size, so the benchmark cannot rot.

No timing assertions: only that it ran, wrote its results where it was told (never
bench/results.*), that every number is positive and finite, and that every peer's
agreement check against the generated code passed.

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
    pytest.importorskip("casadi")
    pytest.importorskip("sympy")
    out = tmp_path_factory.mktemp("bench_smoke")
    md_before = (ROOT / "bench" / "results.md").read_bytes() \
        if (ROOT / "bench" / "results.md").exists() else None
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "run.py"), "--smoke", "--out",
                        str(out)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, f"bench/run.py --smoke failed:\n{r.stdout}\n{r.stderr}"
    md_after = (ROOT / "bench" / "results.md").read_bytes() \
        if (ROOT / "bench" / "results.md").exists() else None
    assert md_before == md_after, "a smoke run must not touch bench/results.md"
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
    assert res["c"]["O2"][tau]["median"] > 0 and res["c"]["O3_native"][tau]["median"] > 0
    assert res["python"]["ours"][tau]["median"] > 0
    assert res["ops"][tau]["total"] > 0
    assert res["derive"]["cold_s"]["median"] > 0 and res["derive"]["nochange_s"]["median"] > 0
    for section in ("c", "python", "derive", "ops"):
        for path, v in _numbers(res[section], section):
            assert math.isfinite(v), f"{path} = {v}"
            assert v >= 0, f"{path} = {v}"
            if path.endswith((".median", ".min", ".max")):
                assert v > 0, f"{path} = {v}"


def test_smoke_peer_agreement_passed(smoke):
    _, res = smoke
    agr = res["agreement"]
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
