"""Every generated function, Python and C, against the independent SymPy reference.

Tolerance: |a - b| <= 1e-10 (1 + |b|) elementwise, b the reference, at 1000
random states per function (fewer for the symbolic-parameter variant).
"""
from __future__ import annotations

import ast
import copy
import json
import subprocess
import sys

import numpy as np
import pytest

from derive.armfile import parse_arm
from derive.dynamics import PARAMS_PER_LINK
from codegen_reference import random_inputs, reference_for

TOL = 1e-10
N_STATES = 1000
N_STATES_SYM = 200
BAKED = ["tachi_dd3", "offset_dd3"]


def assert_close(actual, ref, what, tol=TOL):
    actual, ref = np.asarray(actual, dtype=float), np.asarray(ref, dtype=float)
    assert actual.shape == ref.shape, f"{what}: shape {actual.shape} != reference {ref.shape}"
    assert np.all(np.isfinite(ref)), f"{what}: reference not finite"
    err = np.abs(actual - ref)
    bad = ~(err <= tol * (1.0 + np.abs(ref)))          # also catches NaN in `actual`
    if bad.any():
        i = np.argwhere(bad)[0]
        rel = (err / (1.0 + np.abs(ref)))[bad].max()
        pytest.fail(f"{what}: {bad.sum()} of {bad.size} entries differ, worst scaled error "
                    f"{rel:.3g}; first at state {i[0]} entry {i[1]}: "
                    f"{actual[tuple(i)]!r} vs reference {ref[tuple(i)]!r}")


def function_names(build):
    return sorted(build.sigs)


# The 1e-10 comparison runs on well-conditioned states: the reference and the
# generated code round differently, and near a singular J (or near the axis of
# the cylindrical frame, where phi is undefined and J_phi ~ 1/r) both lose
# accuracy in proportion to the conditioning. Those states get their own test
# (test_generated_matches_reference_near_singularities) with a
# conditioning-scaled tolerance.
COND_MAX = 100.0        # cond(J_cartesian)
R_MIN = 0.05            # m, distance of the end effector from joint 1's axis


def conditioning(ref, q):
    """kappa = max(cond J_cart, cond J_cyl, R_MIN / r) per state (1 = as good as it gets)."""
    kappa = np.linalg.cond(ref.jacobian("cartesian", q)) if "cartesian" in ref.spaces else \
        np.ones(len(q))
    if "cylindrical" in ref.spaces:
        r = ref.fk("cylindrical", q)[:, 0]
        kappa = np.maximum(kappa, np.linalg.cond(ref.jacobian("cylindrical", q)))
        kappa = np.maximum(kappa, COND_MAX * R_MIN / np.maximum(np.abs(r), 1e-300))
    return kappa


def _inputs(build, name, N, seed, p=None, ref=None, select="good"):
    """N random inputs; with `ref`, only states with conditioning <= COND_MAX
    (select="good") or > COND_MAX (select="bad")."""
    rng = np.random.default_rng([seed, sum(map(ord, name))])
    ports = build.sigs[name].inputs
    if ref is None or "q" not in dict(ports):
        return random_inputs(ports, N, rng, p=p)
    chunks, have = [], 0
    for _ in range(200):
        x = random_inputs(ports, 4 * N, rng, p=p)
        k = conditioning(ref, x["q"])
        keep = (k <= COND_MAX) if select == "good" else (k > COND_MAX)
        chunks.append({n: v[keep] for n, v in x.items()})
        have += int(keep.sum())
        if have >= N:
            break
    return {n: np.concatenate([c[n] for c in chunks])[:N] for n in chunks[0]}


# ------------------------------------------------------------------ API consistency

@pytest.mark.parametrize("variant", BAKED + ["tachi_dd3_sym"])
def test_python_and_c_expose_the_same_functions(gen_builds, gen_reference, variant):
    b = gen_builds.get(variant)
    tree = ast.parse((b.out_dir / f"{b.module}.py").read_text())
    py_fns = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)
              and not n.name.startswith("_")}
    assert py_fns == set(b.sigs), "generated Python and manifest.json list different functions"
    from conftest import parse_header
    header = parse_header((b.out_dir / f"{b.module}.h").read_text(), b.module)
    assert header == b.sigs, "the C header declares other signatures than manifest.json lists"
    ref = gen_reference(b.variant.removesuffix("_sym"))
    assert set(ref.function_names()) == set(b.sigs), \
        "the reference does not cover exactly the generated functions"
    manifest = json.loads((b.out_dir / "manifest.json").read_text())
    assert set(manifest["ops"]) == set(b.sigs)


# ------------------------------------------------------------------ numerical agreement

@pytest.mark.parametrize("variant", BAKED)
def test_generated_matches_reference(gen_builds, gen_reference, variant):
    b = gen_builds.get(variant)
    ref = gen_reference(variant)
    for k, name in enumerate(function_names(b)):
        x = _inputs(b, name, N_STATES, seed=k, ref=ref)
        want = ref.call(name, x)
        got_py = b.py_batch(name, x)
        got_c = b.c_batch(name, x)
        assert len(want) == len(got_py) == len(b.sigs[name].outputs)
        for (oname, _), w, gp, gc in zip(b.sigs[name].outputs, want, got_py, got_c):
            assert_close(gp, w, f"{variant}.py {name} -> {oname}")
            assert_close(gc, w, f"{variant}.c {name} -> {oname}")


def test_symbolic_params_with_defaults_equal_baked(gen_builds, gen_reference):
    """--symbolic-params fed DEFAULT_PARAMETERS equals the baked-in reference and code."""
    s = gen_builds.get("tachi_dd3_sym")
    b = gen_builds.get("tachi_dd3")
    ref = gen_reference("tachi_dd3")
    p = s.default_parameters
    assert len(p) == len(PARAMS_PER_LINK) * s.py.N_JOINTS
    assert set(s.sigs) == set(b.sigs)
    for k, name in enumerate(function_names(s)):
        if name == "regressor":     # tau = Y theta: theta is its parameter vector, no p input
            assert s.sigs[name].inputs == b.sigs[name].inputs
            continue
        assert s.sigs[name].inputs[-1][0] == "p"
        assert s.sigs[name].inputs[:-1] == b.sigs[name].inputs
        x = _inputs(s, name, N_STATES_SYM, seed=100 + k, p=p, ref=ref)
        want = ref.call(name, x)
        baked = b.py_batch(name, x)
        for (oname, _), w, gp, gc, bk in zip(s.sigs[name].outputs, want, s.py_batch(name, x),
                                             s.c_batch(name, x), baked):
            assert_close(gp, w, f"sym.py {name} -> {oname}")
            assert_close(gc, w, f"sym.c {name} -> {oname}")
            assert_close(gp, bk, f"sym.py vs baked.py {name} -> {oname}")


def _perturbed_arm(arm, rng):
    """The arm with every inertial and friction parameter changed (still valid),
    including the ones that are zero in the default arm, and its p vector."""
    raw = copy.deepcopy(arm.raw)
    p = []
    for i, jd in enumerate(raw["joint"]):
        lk = jd["link"]
        lk["mass"] = float(lk["mass"] * rng.uniform(0.7, 1.3))
        lk["com"] = [float(c + rng.uniform(-0.03, 0.03)) for c in lk["com"]]
        I = lk["inertia"]
        for key in ("ixx", "iyy", "izz"):
            I[key] = float(I[key] * rng.uniform(0.9, 1.1) + 0.01)
        for key in ("ixy", "ixz", "iyz"):
            I[key] = float(rng.uniform(-1e-3, 1e-3))
        jd["viscous_friction"] = float(jd["viscous_friction"] * rng.uniform(0.5, 1.5))
        jd["coulomb_friction"] = float(jd["coulomb_friction"] * rng.uniform(0.5, 1.5))
        jd["rotor_inertia"] = float(jd.get("rotor_inertia", 0.0) + rng.uniform(0.001, 0.01))
        p += [lk["mass"], *lk["com"], *(I[k] for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")),
              jd["viscous_friction"], jd["coulomb_friction"], jd["rotor_inertia"]]
    return parse_arm(raw, source="<perturbed>"), np.array(p)


def test_symbolic_params_follow_the_parameter_vector(gen_builds):
    """The runtime p vector is wired to the right parameters: symbolic code at a
    perturbed p equals the reference of an arm file holding those values."""
    s = gen_builds.get("tachi_dd3_sym")
    from derive.armload import load_arm
    arm, p = _perturbed_arm(load_arm(s.arm_path), np.random.default_rng(7))
    ref = reference_for(arm)
    for k, name in enumerate(function_names(s)):
        x = _inputs(s, name, 100, seed=200 + k, p=p, ref=ref)
        want = ref.call(name, x)
        for (oname, _), w, gp, gc in zip(s.sigs[name].outputs, want, s.py_batch(name, x),
                                         s.c_batch(name, x)):
            assert_close(gp, w, f"sym.py(p') {name} -> {oname}")
            assert_close(gc, w, f"sym.c(p') {name} -> {oname}")


def test_out_arguments_are_filled_and_returned(gen_builds):
    b = gen_builds.get("offset_dd3")
    rng = np.random.default_rng(3)
    for name in function_names(b):
        sig = b.sigs[name]
        x = random_inputs(sig.inputs, 1, rng)
        args = [x[n][0].tolist() for n, _ in sig.inputs]
        fresh = getattr(b.py, name)(*args)
        bufs = [[0.0] * size for _, size in sig.outputs]
        if len(sig.outputs) == 1:
            r = getattr(b.py, name)(*args, out=bufs[0])
            assert r is bufs[0] and r == fresh
        else:
            kw = {f"out_{o}": buf for (o, _), buf in zip(sig.outputs, bufs)}
            r = getattr(b.py, name)(*args, **kw)
            assert isinstance(r, tuple) and all(a is c for a, c in zip(r, bufs))
            assert list(r) == list(fresh)


# ------------------------------------------------------------------ dependency-free Python

@pytest.mark.parametrize("variant", BAKED + ["tachi_dd3_sym"])
def test_generated_python_imports_only_math(gen_builds, variant):
    b = gen_builds.get(variant)
    tree = ast.parse((b.out_dir / f"{b.module}.py").read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add(node.module)
        elif isinstance(node, ast.Call) and getattr(node.func, "id", "") in ("__import__",
                                                                               "exec", "eval"):
            imported.add(node.func.id)
    assert imported == {"math"}


_RUN_S = r"""
import sys
before = set(sys.modules)
sys.path.insert(0, sys.argv[1])
import {module} as m
new = sorted(set(sys.modules) - before - {{"{module}"}})
import json
cases = json.loads(sys.stdin.read())
out = {{name: getattr(m, name)(*args) for name, args in cases.items()}}
print(json.dumps({{"new_modules": new, "site": "site" in sys.modules, "out": out}}))
"""


@pytest.mark.parametrize("variant", ["tachi_dd3", "tachi_dd3_sym"])
def test_generated_python_runs_under_python_S(gen_builds, variant):
    """`python3 -S -I`: no site packages, no environment; imports only math and gives
    the same numbers as in-process."""
    b = gen_builds.get(variant)
    rng = np.random.default_rng(11)
    cases = {}
    for name in function_names(b):
        x = random_inputs(b.sigs[name].inputs, 1, rng, p=b.default_parameters)
        cases[name] = [x[n][0].tolist() for n, _ in b.sigs[name].inputs]
    r = subprocess.run([sys.executable, "-S", "-I", "-c", _RUN_S.format(module=b.module),
                        str(b.out_dir)], input=json.dumps(cases), capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    assert res["site"] is False
    assert set(res["new_modules"]) <= {"math"}, res["new_modules"]
    for name, args in cases.items():
        want = getattr(b.py, name)(*args)
        want = list(want) if isinstance(want, tuple) else want
        assert res["out"][name] == json.loads(json.dumps(want)), name


@pytest.mark.parametrize("variant", BAKED)
def test_generated_matches_reference_near_singularities(gen_builds, gen_reference, variant):
    """States the main test excludes (ill-conditioned J, end effector near the
    cylindrical axis): outputs stay finite and agree to 1e-10 (kappa/COND_MAX)^2
    (rounding grows like cond(J J^T) and like 1/r^2 in the cylindrical Jdot)."""
    b = gen_builds.get(variant)
    ref = gen_reference(variant)
    for k, name in enumerate(function_names(b)):
        if "q" not in dict(b.sigs[name].inputs):
            continue
        x = _inputs(b, name, 100, seed=300 + k, ref=ref, select="bad")
        scale = (conditioning(ref, x["q"]) / COND_MAX) ** 2
        assert scale.min() >= 1.0
        want = ref.call(name, x)
        for (oname, _), w, gp, gc in zip(b.sigs[name].outputs, want, b.py_batch(name, x),
                                         b.c_batch(name, x)):
            for tag, got in (("py", gp), ("c", gc)):
                assert np.all(np.isfinite(got)), f"{variant}.{tag} {name} -> {oname}: not finite"
                err = np.abs(got - w) / (1.0 + np.abs(w))
                assert np.all(err <= TOL * scale[:, None]), \
                    f"{variant}.{tag} {name} -> {oname}: worst {np.max(err / scale[:, None]):.3g}"
