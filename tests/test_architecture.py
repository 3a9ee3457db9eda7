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
    "armspec": ["derive", "derive.armfile", "derive.armwrite", "derive.urdf_import",
                "derive.random_arm"],
    "model": ["derive.trigpoly", "derive.kinematics", "derive.taskspace", "derive.dynamics",
              "derive.recursive", "derive.closedform", "derive.sxconvert", "derive.regressor"],
    "expressions": ["derive.expressions", "derive.program"],
    "backends": ["derive.backends", "derive.urdf"],
    "generate": ["derive.generate", "derive.__main__"],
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
    "sim": {"armspec", "model", "expressions", "backends", "generate", "runtime"},
}


#: (importer prefix, imported module) pairs allowed across layers, with the reason
CONTRACTS = {
    ("derive.backends.cstep", "runtime.errors"):
        "the C step embeds the runtime's configuration rules (CONFIG_RULES), number for number",
    ("derive.backends.cstep", "runtime.faults"):
        "the C step uses the runtime's fault codes, number for number",
    ("derive.backends.cstep", "runtime"):
        "the package of the two tables above (from runtime import errors, faults)",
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


def imports(name: str, path: Path, mods: dict) -> set[str]:
    found = set()
    is_pkg = path.name == "__init__.py"
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".")
                base = base[:len(base) - node.level + (1 if is_pkg else 0)]
                tgt = ".".join(base + ([node.module] if node.module else []))
            else:
                tgt = node.module or ""
            found.add(tgt)
            found |= {f"{tgt}.{a.name}" for a in node.names if f"{tgt}.{a.name}" in mods}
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
