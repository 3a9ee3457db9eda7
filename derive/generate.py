"""Orchestration: arm file -> model -> expression set -> programs -> files.

`generate()` renders every backend into memory, checks the result (the C
compiles warning-free, the Python compiles), and only then replaces
generated/<module>/ in one swap, so a failed run never leaves half-regenerated
code. A manifest.json records the fingerprint of the inputs (arm file bytes,
options, generator version and the generator's own sources and templates);
when it matches, nothing is redone (acados-style).
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from . import GENERATOR_NAME, GENERATOR_VERSION
from .armfile import Arm, load_arm

ROOT = Path(__file__).resolve().parent.parent
TEMPLATES = ROOT / "templates"
DERIVE = ROOT / "derive"
C_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror"]


class OverwriteError(Exception):
    """generated/<module>/ holds code generated from a different arm file."""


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


def display_path(path: Path) -> str:
    """The arm file's name as written in headers: relative to the repository root when
    inside it, else its absolute path. Never depends on the cwd, so regeneration (and
    `--check`) gives the same bytes wherever it is run from."""
    p = Path(path).resolve()
    try:
        return p.relative_to(ROOT.resolve()).as_posix()
    except ValueError:
        return p.as_posix()


# The sources whose change can change generated files (identification, the SymPy
# reference used by tests and the CLI are deliberately not part of it).
FINGERPRINT_SOURCES = ("derive/__init__.py", "derive/armfile.py", "derive/trigpoly.py",
                       "derive/kinematics.py", "derive/dynamics.py", "derive/taskspace.py",
                       "derive/expressions.py", "derive/sxconvert.py", "derive/program.py",
                       "derive/generate.py", "derive/urdf.py", "derive/urdf_import.py",
                       "derive/backends/*.py",
                       "templates/python/*.j2", "templates/c/*.j2", "templates/urdf/*.j2",
                       "templates/runtime/*.j2", "runtime/cstep.py", "runtime/faults.py")


def generator_fingerprint() -> str:
    h = hashlib.sha256(f"{GENERATOR_NAME} {GENERATOR_VERSION}".encode())
    files = sorted({f for pat in FINGERPRINT_SOURCES for f in ROOT.glob(pat)})
    for f in files:
        h.update(f.relative_to(ROOT).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def input_fingerprint(arm: Arm, symbolic: bool, c_route: str = "printer") -> str:
    h = hashlib.sha256()
    h.update(arm.sha256.encode())
    opts = {"symbolic": symbolic} if c_route == "printer" else {"symbolic": symbolic,
                                                                  "c_route": c_route}
    h.update(json.dumps(opts, sort_keys=True).encode())
    h.update(generator_fingerprint().encode())
    return h.hexdigest()


def up_to_date(out_dir: Path, fingerprint: str) -> bool:
    man = out_dir / "manifest.json"
    try:
        data = json.loads(man.read_text())
    except (OSError, ValueError):
        return False
    if data.get("fingerprint") != fingerprint:
        return False
    for name, digest in data.get("files", {}).items():
        try:
            if hashlib.sha256((out_dir / name).read_bytes()).hexdigest() != digest:
                return False
        except OSError:
            return False
    return True


C_ROUTES = ("printer", "casadi")


def render(arm: Arm, arm_file: str, symbolic: bool, timings: dict,
           c_route: str = "printer") -> tuple[dict, dict]:
    """Derive and render all files in memory. Returns (files, op counts)."""
    import jinja2

    from .backends.c import CBackend
    from .backends.python import PythonBackend
    from .dynamics import derive_model
    from .expressions import ExpressionSet
    from .program import lower
    from .urdf import urdf_text

    t = time.perf_counter()
    model = derive_model(arm, symbolic=symbolic)
    es = ExpressionSet(model)
    fns = es.functions()
    timings["model"] = time.perf_counter() - t

    t = time.perf_counter()
    progs = [lower(f) for f in fns]
    timings["cse"] = time.perf_counter() - t

    t = time.perf_counter()
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES)),
                             undefined=jinja2.StrictUndefined, keep_trailing_newline=True,
                             trim_blocks=False, lstrip_blocks=False, autoescape=False)
    module = module_name(arm, symbolic)
    common = {"generator": GENERATOR_NAME, "version": GENERATOR_VERSION, "arm": arm,
              "arm_file": arm_file, "n": arm.n, "symbolic": symbolic, "module": module,
              "param_names": model.params, "param_values": model.param_values,
              "total_ops": sum(p.n_ops for p in progs)}
    files = {}
    py = PythonBackend()
    pyfns = [py.function_context(p) for p in progs]
    files[f"{module}.py"] = env.get_template(py.template).render(
        functions=pyfns, math_names=py.used_math([f["body"] for f in pyfns]), **common)
    cb = CBackend(module)
    cfns = [cb.function_context(p) for p in progs]
    ctx = dict(common, functions=cfns, prefix=module, PREFIX=module.upper(),
               fast_trig=cb.fast_trig,
               guard=f"{module.upper()}_H")
    files[f"{module}.h"] = env.get_template("c/header.h.j2").render(**ctx)
    if c_route == "casadi":
        from .backends.casadi_c import CasadiCBackend
        files[f"{module}.c"] = CasadiCBackend(module).source(progs, env, ctx)
    else:
        files[f"{module}.c"] = env.get_template("c/source.c.j2").render(**ctx)
    files[f"{module}.urdf"] = urdf_text(arm, env, common)
    if not symbolic and all(j.encoder_counts_per_rev for j in arm.joints):
        # the whole control step (estimator, eq. 8, safety) in C, from templates/runtime
        from runtime.cstep import render_step_from_meta
        files[f"{module}_step.h"], files[f"{module}_step.c"] = render_step_from_meta(
            module, arm.n, [j.torque_limit for j in arm.joints],
            [j.encoder_counts_per_rev for j in arm.joints], arm.task_spaces,
            provenance={"generator": GENERATOR_NAME, "version": GENERATOR_VERSION,
                        "arm_file": arm_file, "sha256": arm.sha256,
                        "ops": {p.fn.name: p.n_ops for p in progs}})
    timings["codegen"] = time.perf_counter() - t
    ops = {p.fn.name: p.n_ops for p in progs}
    return files, ops


def check_files(files: dict, module: str, timings: dict) -> None:
    """Compile-check the rendered code; raise RuntimeError with the compiler's words."""
    t = time.perf_counter()
    compile(files[f"{module}.py"], f"{module}.py", "exec")
    cc = shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")
    if cc:
        with tempfile.TemporaryDirectory() as d:
            for name, text in files.items():
                if name.endswith((".h", ".c")):
                    Path(d, name).write_text(text)
            for src in sorted(n for n in files if n.endswith(".c")):
                r = subprocess.run([cc, *C_FLAGS, "-c", src, "-o", src[:-2] + ".o"],
                                   cwd=d, capture_output=True, text=True)
                if r.returncode != 0:
                    raise RuntimeError(f"generated {src} does not compile cleanly:\n{r.stderr}")
    timings["compile_check"] = time.perf_counter() - t


def manifest_text(arm: Arm, arm_file: str, module: str, symbolic: bool, fingerprint: str,
                  files: dict, ops: dict, c_route: str = "printer") -> str:
    data = {
        "generator": GENERATOR_NAME, "version": GENERATOR_VERSION, "module": module,
        "arm": arm.name, "arm_file": arm_file, "arm_sha256": arm.sha256,
        "options": ({"symbolic": symbolic} if c_route == "printer"
                    else {"symbolic": symbolic, "c_route": c_route}),
        "fingerprint": fingerprint,
        "ops": ops, "files": {k: hashlib.sha256(v.encode()).hexdigest()
                              for k, v in sorted(files.items())},
    }
    return json.dumps(data, indent=2, sort_keys=True) + "\n"


def write_atomically(out_dir: Path, files: dict) -> None:
    """Replace out_dir by a directory holding exactly `files`, in one rename."""
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.new-", dir=out_dir.parent))
    os.chmod(tmp, 0o755)
    try:
        for name, text in files.items():
            with open(tmp / name, "w", encoding="utf-8", newline="\n") as fh:
                fh.write(text)
        old = None
        if out_dir.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.old-", dir=out_dir.parent))
            old.rmdir()
            os.replace(out_dir, old)
        try:
            os.replace(tmp, out_dir)
        except OSError:
            if old is not None:
                os.replace(old, out_dir)
            raise
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def generate(arm_path: str | Path, out_root: str | Path = ROOT / "generated",
             symbolic: bool = False, force: bool = False, write: bool = True,
             c_route: str = "printer", replace_other: bool = False,
             tip: str | None = None, name: str | None = None) -> Result:
    """Regenerate code for one arm file. Raises ArmFileError or RuntimeError.

    c_route: "printer" (default: the SX program printed through templates/c) or
    "casadi" (CasADi's C code generator behind the same API; see backends.casadi_c).
    tip, name: for a URDF arm_path (see derive.urdf_import)."""
    if c_route not in C_ROUTES:
        raise ValueError(f"c_route must be one of {C_ROUTES}, got {c_route!r}")
    timings: dict = {}
    t = time.perf_counter()
    arm = load_arm(arm_path, tip=tip, name=name)
    arm_file = display_path(Path(arm_path))
    module = module_name(arm, symbolic)
    out_dir = Path(out_root) / module
    fingerprint = input_fingerprint(arm, symbolic, c_route)
    timings["load"] = time.perf_counter() - t
    if write and not replace_other:
        try:
            prev = json.loads((out_dir / "manifest.json").read_text()).get("arm_file")
        except (OSError, ValueError):
            prev = None
        other = None
        if prev is not None and prev != arm_file:
            cand = Path(prev) if Path(prev).is_absolute() else ROOT / prev
            if cand.is_file() and cand.resolve() != Path(arm_path).resolve():
                other = cand          # another arm file that still exists owns the folder
        if other is not None:
            raise OverwriteError(
                f"{out_dir} holds code generated from {prev}, and {arm_file} has the same "
                f"[arm] name {arm.name!r}; give the new arm its own name in [arm] name "
                "(the output folder and every symbol are named after it), or pass "
                "--replace to overwrite it")
    if write and not force and up_to_date(out_dir, fingerprint):
        return Result(module, out_dir, True, timings=timings, warnings=arm.warnings)
    files, ops = render(arm, arm_file, symbolic, timings, c_route)
    check_files(files, module, timings)
    files["manifest.json"] = manifest_text(arm, arm_file, module, symbolic, fingerprint,
                                           files, ops, c_route)
    if write:
        t = time.perf_counter()
        write_atomically(out_dir, files)
        timings["write"] = time.perf_counter() - t
    notes = list(arm.notes)
    missing = [j.name for j in arm.joints if not j.encoder_counts_per_rev]
    if symbolic:
        notes.append("no C control step for a symbolic-parameter build")
    elif missing:
        notes.append("no C control step (<arm>_step.c): joint(s) " + ", ".join(missing)
                     + " have no encoder_counts_per_rev")
    return Result(module, out_dir, False, files=files, timings=timings, ops=ops, notes=notes,
                  warnings=arm.warnings)


def compare(result: Result) -> list[str]:
    """Differences between a fresh (unwritten) result and the files on disk."""
    diffs = []
    on_disk = {p.name for p in result.out_dir.glob("*")} if result.out_dir.exists() else set()
    for name, text in sorted(result.files.items()):
        path = result.out_dir / name
        if not path.exists():
            diffs.append(f"{path}: missing")
        elif path.read_text(encoding="utf-8") != text:
            diffs.append(f"{path}: differs from a fresh regeneration")
    for name in sorted(on_disk - set(result.files)):
        diffs.append(f"{result.out_dir / name}: not produced by the generator")
    return diffs
