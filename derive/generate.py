"""Orchestration: arm file -> model -> expression set -> programs -> files.

`generate()` loads the arm (derive/armload.py), picks each function's program
(derive/selection.py), renders every backend into memory (derive/render.py), checks the
result (the C compiles warning-free, the Python compiles), writes manifest.json
(derive/manifest.py) and only then replaces generated/<module>/ atomically
(derive/outdir.py: one rename, or one renameat2 exchange), so a failed run never leaves
half-regenerated code. A `.fingerprint` stamp beside it records the
inputs (arm file bytes, options, generator version, the generator's own sources and
templates); when it matches and no file changed, nothing is redone (acados-style).
`--check` compares the artefacts themselves, never the stamp.
"""
from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from . import GENERATOR_NAME, GENERATOR_VERSION, outdir
from .armfile import Arm, ArmFileError
from .armload import load_arm
from .cbuild import BUILD_DIR
from .manifest import manifest_text
from .outdir import OverwriteError
from .render import TEMPLATES, check_files, render
from .selection import FORMULATIONS, Stage

#: The folder holding the derive/ package: the checkout, or site-packages after a plain
#: `pip install .` (then the default output folder is ./generated, see default_out_root).
ROOT = Path(__file__).resolve().parent.parent
DERIVE = ROOT / "derive"


def in_checkout() -> bool:
    """True when derive/ runs from a source checkout (not from an installed wheel)."""
    return (ROOT / "pyproject.toml").is_file() and (ROOT / "templates").is_dir()


def default_out_root() -> Path:
    """generated/ of the checkout, or ./generated in the working directory when installed."""
    return ROOT / "generated" if in_checkout() else Path.cwd() / "generated"



class OptionError(ValueError):
    """Generation options that do not go together (e.g. --c-route casadi --c-scalar float)."""


@dataclass
class Result:
    module: str
    out_dir: Path
    skipped: bool
    files: dict = field(default_factory=dict)        # name -> text (empty when skipped)
    timings: dict = field(default_factory=dict)      # stage -> seconds
    ops: dict = field(default_factory=dict)          # function -> op count
    notes: list = field(default_factory=list)        # things the user should know
    warnings: tuple = ()                             # arm-file plausibility warnings


def module_name(arm: Arm, symbolic: bool) -> str:
    return f"{arm.name}_sym" if symbolic else arm.name


def display_path(path: Path, base: Path | None = None) -> str:
    """The arm file's name as written in headers and manifest.json: relative to the
    repository root when inside the checkout (`arms/tachi_dd3.toml`, what `make derive
    ARM=...` takes there); otherwise relative to `base`, the output folder
    (`../../my_arm.toml`), so no absolute path of the machine lands in generated files
    (absolute only without `base`, or on another drive). Never depends on the cwd, so
    regeneration (and `--check`) gives the same bytes wherever it is run from."""
    p = Path(path).resolve()
    try:
        return p.relative_to(ROOT.resolve()).as_posix()
    except ValueError:
        pass
    if base is not None:
        try:
            return Path(os.path.relpath(p, Path(base).resolve())).as_posix()
        except ValueError:            # another drive (Windows)
            pass
    return p.as_posix()


# The sources whose change can change generated files: every module of the derive package
# (identification/ is deliberately not part of it), the backends and the templates.
FINGERPRINT_SOURCES = ("derive/*.py", "derive/backends/*.py",
                       "templates/python/*.j2", "templates/c/*.j2", "templates/urdf/*.j2",
                       "templates/runtime/*.j2",
                       # the C step reads runtime.errors and runtime.faults; importing them
                       # runs runtime/__init__, which registers the pose space and the C
                       # engine with the controller: the whole runtime package is loaded
                       "runtime/*.py", "runtime/c/*.h", "runtime/c/*.c")


def fingerprint_files() -> list[tuple[str, Path]]:
    """(name, path) of every source in FINGERPRINT_SOURCES, sorted by name; templates are
    found in TEMPLATES, so an installed package fingerprints the same names."""
    found = {}
    for pat in FINGERPRINT_SOURCES:
        base, rel = (TEMPLATES, pat.removeprefix("templates/")) \
            if pat.startswith("templates/") else (ROOT, pat)
        for f in base.glob(rel):
            name = ("templates/" + f.relative_to(base).as_posix()) if base is TEMPLATES \
                else f.relative_to(ROOT).as_posix()
            found[name] = f
    return sorted(found.items())


def generator_fingerprint() -> str:
    h = hashlib.sha256(f"{GENERATOR_NAME} {GENERATOR_VERSION}".encode())
    for name, f in fingerprint_files():
        h.update(name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def options(symbolic: bool, c_route: str = "printer", formulation: str = "auto",
            c_scalar: str = "double") -> dict:
    """The generation options as recorded in the manifest (defaults other than
    `symbolic` left out, so older manifests keep their fingerprint)."""
    opts = {"symbolic": symbolic}
    if c_scalar != "double":
        opts["c_scalar"] = c_scalar
    if c_route != "printer":
        opts["c_route"] = c_route
    if formulation != "auto":
        opts["formulation"] = formulation
    return opts


def input_fingerprint(arm: Arm, opts: dict) -> str:
    h = hashlib.sha256()
    h.update(arm.sha256.encode())
    h.update(json.dumps(opts, sort_keys=True).encode())
    h.update(generator_fingerprint().encode())
    return h.hexdigest()


#: The stamp file that records the input fingerprint of a generated folder. It only
#: decides whether `derive` may skip regeneration; it is not committed and `--check` ignores
#: it (a docstring edit in a generator source changes the fingerprint, not the artefacts).
STAMP = ".fingerprint"


def up_to_date(out_dir: Path, fingerprint: str) -> bool:
    """True when out_dir was generated from these inputs and no file has changed since."""
    try:
        stamp = (out_dir / STAMP).read_text().strip()
        data = json.loads((out_dir / "manifest.json").read_text())
    except (OSError, ValueError):
        return False
    if stamp != fingerprint:
        return False
    for name, digest in data.get("files", {}).items():
        try:
            if hashlib.sha256((out_dir / name).read_bytes()).hexdigest() != digest:
                return False
        except OSError:
            return False
    return True


C_ROUTES = ("printer", "casadi")
C_SCALARS = ("double", "float")


def generate(arm_path: str | Path, out_root: str | Path | None = None,
             symbolic: bool = False, force: bool = False, write: bool = True,
             c_route: str = "printer", replace_other: bool = False,
             tip: str | None = None, name: str | None = None,
             formulation: str = "auto", progress=None, c_scalar: str = "double",
             inertia: str | None = None) -> Result:
    """Regenerate code for one arm file. Raises ArmFileError or RuntimeError.

    c_route: "printer" (default: the SX program printed through templates/c) or
    "casadi" (CasADi's C code generator behind the same API; see backends.casadi_c).
    tip, name: for a URDF arm_path (see derive.urdf_import).
    formulation: "auto" (default: per function the cheaper of the closed form and the
    recursive formulation), "closed" or "recursive" (see build_programs).
    progress: a callable taking one line, told of stages that run longer than a second.
    c_scalar: "double" (default) or "float": the scalar type <PREFIX>_REAL of all generated
    C (float: sinf/cosf/sqrtf, f literals, a float sincos kernel; for single-precision
    FPUs such as the Cortex-M4F). The Python module is double either way."""
    if c_route not in C_ROUTES:
        raise ValueError(f"c_route must be one of {C_ROUTES}, got {c_route!r}")
    if c_scalar not in C_SCALARS:
        raise ValueError(f"c_scalar must be one of {C_SCALARS}, got {c_scalar!r}")
    if c_scalar != "double" and c_route == "casadi":
        raise OptionError("--c-scalar float needs the printer route (--c-route printer): "
                          "CasADi's generated C is double only")
    if formulation not in FORMULATIONS:
        raise ValueError(f"formulation must be one of {FORMULATIONS}, got {formulation!r}")
    timings: dict = {}
    t = time.perf_counter()
    out_root = default_out_root() if out_root is None else out_root
    arm = load_arm(arm_path, tip=tip, name=name, inertia=inertia)   # inertia: its policy
    module = module_name(arm, symbolic)
    out_dir = Path(out_root) / module
    arm_file = display_path(Path(arm_path), out_dir)    # outside the checkout: relative to out_dir
    if write:
        why = outdir.replace_problem(out_dir, STAMP, BUILD_DIR)
        if why:
            raise OverwriteError(why)
    opts = options(symbolic, c_route, formulation, c_scalar)
    fingerprint = input_fingerprint(arm, opts)
    timings["load"] = time.perf_counter() - t
    if write and not replace_other:
        try:
            prev = json.loads((out_dir / "manifest.json").read_text()).get("arm_file")
        except (OSError, ValueError):
            prev = None
        other = None
        if prev is not None and prev != arm_file:
            # relative to the folder (or, in manifests written before, to the checkout)
            cands = [Path(prev)] if Path(prev).is_absolute() else [out_dir / prev, ROOT / prev]
            cand = next((c for c in cands if c.is_file()), None)
            if cand is not None and cand.resolve() != Path(arm_path).resolve():
                other = cand          # another arm file that still exists owns the folder
        if other is not None:
            raise OverwriteError(
                f"{out_dir} holds code generated from {prev}, and {arm_file} has the same "
                f"[arm] name {arm.name!r}; give the new arm its own name in [arm] name "
                "(the output folder and every symbol are named after it), or pass "
                "--replace to overwrite it")
    if write and not force and up_to_date(out_dir, fingerprint):
        return Result(module, out_dir, True, timings=timings, warnings=arm.warnings)
    notes, warnings = list(arm.notes), tuple(arm.warnings)
    from .backends.base import NonFiniteConstant
    try:
        files, ops, functions = render(arm, arm_file, module, symbolic, timings, c_route,
                                       formulation, progress, notes, c_scalar,
                                       abi_options=options(symbolic, "printer", formulation,
                                                           c_scalar))
    except (NonFiniteConstant, OverflowError, FloatingPointError) as e:
        raise ArmFileError([f"{arm.source}: the model's constants overflow double precision "
                            f"({e}); the arm file's values are far outside SI ranges"]) from None
    with Stage("compile check", timings, progress):
        if not check_files(files, module, timings, c_scalar):
            warnings = (*warnings, "no C compiler found (CC, gcc or cc on PATH): the "
                        "generated C was not compile-checked")
    files["manifest.json"] = manifest_text(arm, arm_file, module, opts, files, ops, functions)
    if write:
        t = time.perf_counter()
        write_output(out_dir, dict(files, **{STAMP: fingerprint + "\n"}))
        timings["write"] = time.perf_counter() - t
    missing = [j.name for j in arm.joints if not j.encoder_counts_per_rev]
    if symbolic:
        notes.append("no C control step for a symbolic-parameter build")
    elif missing:
        notes.append("no C control step (<arm>_step.c): joint(s) " + ", ".join(missing)
                     + " have no encoder_counts_per_rev; set it per [[joint]], or for every "
                     "joint with [joint_defaults] encoder_counts_per_rev = ... (for a URDF: in "
                     "an arm-file overlay, [arm] urdf = ..., tip = ...; docs/urdf.md)")
    return Result(module, out_dir, False, files=files, timings=timings, ops=ops, notes=notes,
                  warnings=warnings)


def compare(result: Result) -> list[str]:
    """Differences between a fresh (unwritten) result and the files on disk."""
    diffs = []
    on_disk = ({p.name for p in result.out_dir.glob("*") if not p.name.startswith(".")}
               if result.out_dir.exists() else set())
    for name, text in sorted(result.files.items()):
        path = result.out_dir / name
        if not path.exists():
            diffs.append(f"{path}: missing")
        elif path.read_text(encoding="utf-8") != text:
            diffs.append(f"{path}: differs from a fresh regeneration")
    for name in sorted(on_disk - set(result.files)):
        diffs.append(f"{result.out_dir / name}: not produced by the generator")
    return diffs


def write_output(out_dir: Path, files: dict) -> None:
    """outdir.write_output for a generated folder (it keeps the stamp and the C build folder)."""
    outdir.write_output(out_dir, files, (STAMP, BUILD_DIR))
