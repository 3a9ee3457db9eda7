"""The import graph follows the one-way data flow of docs/architecture.md.

    arm file / URDF -> model -> expression set -> backends -> generate -> generated/ -> runtime
                 \\-> identification (beside the model: arm-file layer, its own numeric model
                      and the model layer's regressor for whole-arm identification)

Every import statement of derive/, runtime/ and sim/ is read with `ast` (also the ones
inside functions) and resolved to a module; each module belongs to one layer, and may only
import its own layer or the layers its layer is allowed to see. A new module that fits no
layer fails the test, so the map below stays complete.
"""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("derive", "runtime", "sim")
OURS = PACKAGES + ("bench", "tests")

#: layer -> module name prefixes (longest prefix wins)
LAYERS = {
    "armspec": ["derive", "derive.armfile", "derive.arm_types", "derive.arm_checks",
                "derive.armwrite", "derive.urdf_import", "derive.urdf_parse", "derive.urdf_chain",
                "derive.urdf_tree", "derive.urdf_rules", "derive.inertia_policy",
                "derive.random_arm", "derive.safe_io"],
    "model": ["derive.trigpoly", "derive.kinematics", "derive.taskspace", "derive.dynamics",
              "derive.recursive", "derive.closedform", "derive.sxconvert", "derive.sxmath", "derive.regressor",
              "derive.sxfold", "derive.aba"],
    "expressions": ["derive.expressions", "derive.program", "derive.pose", "derive.ports",
                    "derive.schedule",
                    "derive.impedance_terms"],
    "backends": ["derive.backends"],
    "generate": ["derive.generate", "derive.__main__", "derive.outdir", "derive.cbuild",
                 "derive.cextbuild",
                 "derive.selection", "derive.render", "derive.manifest"],
    "identification": ["derive.identification"],
    "runtime": ["runtime"],
    "sim": ["sim"],
}
#: layer -> the layers it may import (besides itself)
ALLOWED = {
    "armspec": set(),
    "model": {"armspec"},
    "expressions": {"armspec", "model"},
    "backends": {"armspec", "model", "expressions"},
    "generate": {"armspec", "model", "expressions", "backends"},
    # whole-arm identification evaluates the model's regressor (derive.regressor)
    "identification": {"armspec", "model"},
    "runtime": set(),
    # sim plays identification's excitation trajectories into logs (sim/excitation_logs.py)
    "sim": {"armspec", "model", "expressions", "backends", "generate", "identification",
            "runtime"},
}


#: (importer prefix, imported module) pairs allowed across layers, with the reason
CONTRACTS = {
    ("derive.backends.cstep", "runtime.config_rules"):
        "the C step embeds the runtime's configuration rules (CONFIG_RULES), number for number",
    ("derive.backends.cstep", "runtime.faults"):
        "the C step uses the runtime's fault codes, number for number",
    ("derive.cbuild", "runtime.clib"):
        "the builder and the runtime's loader share one list of C sources and one identity unit",
    ("derive.cextbuild", "runtime.clib"):
        "the extension is built from the library's sources and carries its sources digest",
    ("derive.cextbuild", "runtime.cext"):
        "the builder and the runtime's loader share the extension's path and wrapper version",
    ("derive.backends.cstep", "runtime"):
        "the package of the two tables above (from runtime import config_rules, faults)",
}


def modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            rel = f.relative_to(ROOT).with_suffix("")
            name = ".".join(rel.parts)
            out[name.removesuffix(".__init__")] = f
    return out


def layer_of(name: str) -> str | None:
    best, layer = -1, None
    for lay, prefixes in LAYERS.items():
        for p in prefixes:
            if (name == p or name.startswith(p + ".")) and len(p) > best:
                best, layer = len(p), lay
    return layer


def _statements(name: str, path: Path, mods: dict):
    """Per import statement of a module (also inside functions): (target, its names that
    are modules of ours, whether some name is not a module)."""
    is_pkg = path.name == "__init__.py"
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, set(), False
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".")
                base = base[:len(base) - node.level + (1 if is_pkg else 0)]
                tgt = ".".join(base + ([node.module] if node.module else []))
            else:
                tgt = node.module or ""
            subs = {f"{tgt}.{a.name}" for a in node.names if f"{tgt}.{a.name}" in mods}
            yield tgt, subs, len(subs) < len(node.names)


def imports(name: str, path: Path, mods: dict) -> set[str]:
    found = set()
    for tgt, subs, _ in _statements(name, path, mods):
        found |= {tgt} | subs
    return {t for t in found if t.split(".")[0] in OURS and t != name}


def test_every_module_has_a_layer():
    missing = [m for m in modules() if layer_of(m) is None]
    assert not missing, f"modules outside every layer of docs/architecture.md: {missing}"


def test_no_import_against_the_data_flow():
    mods = modules()
    bad = []
    for name, path in mods.items():
        here = layer_of(name)
        for tgt in sorted(imports(name, path, mods)):
            if tgt.split(".")[0] in ("bench", "tests"):
                bad.append(f"{name} imports {tgt} (test/bench code)")
                continue
            there = layer_of(tgt)
            if (name, tgt) in CONTRACTS:
                continue
            if there != here and there not in ALLOWED[here]:
                bad.append(f"{name} ({here}) imports {tgt} ({there})")
    assert not bad, "imports against the data flow:\n" + "\n".join(bad)


def test_the_checker_sees_a_violation(tmp_path):
    """The rule itself can fail: a model module importing the runtime is reported."""
    f = tmp_path / "dynamics.py"
    f.write_text("from runtime.model import load_generated\nimport derive.generate\n")
    got = imports("derive.dynamics", f, modules())
    assert got == {"runtime.model", "derive.generate"}
    assert layer_of("runtime.model") not in ALLOWED[layer_of("derive.dynamics")]
    assert layer_of("derive.generate") not in ALLOWED["model"]


def dependencies(name: str, path: Path, mods: dict) -> set[str]:
    """The modules of ours that `name` needs loaded, lazy imports included: `from pkg import
    sub` depends on pkg.sub (and on pkg only when a name is not a submodule)."""
    found = set()
    for tgt, subs, other in _statements(name, path, mods):
        found |= subs | ({tgt} if other or not subs else set())
    return {t for t in found if t in mods and t != name}


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        x = stack.pop()
                        on.discard(x)
                        comp.append(x)
                        if x == v:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
            elif w not in index:
                index[w] = low[w] = counter[0]
                counter[0] += 1
                stack.append(w)
                on.add(w)
                work.append((w, iter(sorted(graph.get(w, ())))))
            elif w in on:
                low[v] = min(low[v], index[w])
    return out


def test_no_import_cycles():
    """No module reaches itself through imports, lazy (function-level) ones included."""
    mods = modules()
    graph = {n: dependencies(n, p, mods) for n, p in mods.items()}
    cycles = import_cycles(graph)
    assert not cycles, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_the_cycle_check_sees_a_lazy_cycle(tmp_path):
    """The check itself can fail: a lazy import back into the importer is a cycle."""
    a, b, c = tmp_path / "a.py", tmp_path / "b.py", tmp_path / "c.py"
    a.write_text("from derive import b\n")
    b.write_text("def f():\n    from .c import g\n    return g\n")
    c.write_text("import derive.a\nfrom derive.b import f\n")
    mods = {"derive.a": a, "derive.b": b, "derive.c": c}
    graph = {n: dependencies(n, p, mods) for n, p in mods.items()}
    assert graph == {"derive.a": {"derive.b"}, "derive.b": {"derive.c"},
                     "derive.c": {"derive.a", "derive.b"}}
    assert import_cycles(graph) == [["derive.a", "derive.b", "derive.c"]]
    assert import_cycles({"x": {"y"}, "y": set()}) == []


# ----------------------------------------------------------------- module and template sizes
#: the longest a module (.py, .c, .h) may be outside generated/ and tests/, and a template
#: (templates/**, any *.j2), in lines (the developers' guide: one module, one job; issue 21)
MAX_MODULE_LINES = 500
MAX_TEMPLATE_LINES = 300
#: top-level folders outside the rule, and folders never read anywhere (tools, builds)
SIZE_EXEMPT_TOP = {"generated", "tests", "out", "experiments_out"}
SIZE_SKIP_DIRS = {".git", ".venv", "__pycache__", ".pytest_cache", "build", "node_modules"}


def _size_limit(rel: str):
    """The line limit of a repository file (posix path), or None when it is not checked."""
    if rel.startswith("templates/") or rel.endswith(".j2"):
        return MAX_TEMPLATE_LINES
    if rel.endswith((".py", ".c", ".h")):
        return MAX_MODULE_LINES
    return None


def sized_files(root: Path) -> dict[str, tuple[int, int]]:
    """posix path -> (lines, limit) of every checked file below root (links not followed:
    derive/templates is the templates/ folder again)."""
    import os
    out = {}
    for d, dirs, files in os.walk(root):
        rel_d = Path(d).relative_to(root)
        dirs[:] = sorted(x for x in dirs if x not in SIZE_SKIP_DIRS
                         and not x.endswith(".egg-info")
                         and not (rel_d == Path(".") and x in SIZE_EXEMPT_TOP)
                         and not (Path(d) / x).is_symlink())
        for f in sorted(files):
            rel = (rel_d / f).as_posix()
            limit = _size_limit(rel)
            p = Path(d) / f
            if limit is None or p.is_symlink():
                continue
            with open(p, "rb") as fh:
                lines = sum(1 for _ in fh)
            out[rel] = (lines, limit)
    return out


def oversized(root: Path, allow=frozenset()) -> list[str]:
    return [f"{rel}: {n} lines (limit {lim})" for rel, (n, lim) in sized_files(root).items()
            if n > lim and rel not in allow]


def test_no_module_or_template_is_too_long():
    """No module outside generated/ and tests/ over 500 lines, no template over 300."""
    bad = oversized(ROOT)
    assert not bad, ("split these along their jobs (the developers' guide: no module over "
                     f"{MAX_MODULE_LINES} lines, no template over {MAX_TEMPLATE_LINES}):\n"
                     + "\n".join(bad))


def test_the_size_check_sees_long_files(tmp_path):
    """The size rule itself can fail: a 501-line module, a 301-line template and a long C
    file are reported; generated/, tests/ and an allow-list are not."""
    def write(rel, n):
        p = tmp_path / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text("x = 1\n" * n)
    write("derive/big.py", 501)
    write("derive/ok.py", 500)
    write("templates/c/big.c.j2", 301)
    write("templates/c/ok.c.j2", 300)
    write("bench/report.md.j2", 301)
    write("embedded/big.c", 501)
    write("runtime/c/step_core.c", 900)
    write("generated/arm/arm.c", 5000)
    write("tests/test_big.py", 5000)
    write("derive/notes.txt", 5000)
    assert sorted(oversized(tmp_path, allow={"runtime/c/step_core.c"})) == [
        "bench/report.md.j2: 301 lines (limit 300)", "derive/big.py: 501 lines (limit 500)",
        "embedded/big.c: 501 lines (limit 500)", "templates/c/big.c.j2: 301 lines (limit 300)"]
    assert "runtime/c/step_core.c: 900 lines (limit 500)" in oversized(tmp_path)
