"""Orchestration: arm file -> model -> expression set -> programs -> files.

`generate()` renders every backend into memory, checks the result (the C
compiles warning-free, the Python compiles), and only then replaces
generated/<module>/ atomically (one rename, or one renameat2 exchange; see
write_atomically), so a failed run never leaves half-regenerated code. Free text
(the description, the arm file's path) is escaped for each file it lands in
(backends/escape.py). manifest.json is the machine-readable interface (functions, ports,
sizes, units, op counts, file hashes). A `.fingerprint` stamp beside it records the
inputs (arm file bytes, options, generator version, the generator's own sources and
templates); when it matches and no file changed, nothing is redone (acados-style).
`--check` compares the artefacts themselves, never the stamp.
"""
from __future__ import annotations

import hashlib
import importlib.resources
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from . import GENERATOR_NAME, GENERATOR_VERSION, outdir
from .cbuild import BUILD_DIR
from .armfile import Arm, ArmFileError
from .armload import load_arm

#: The folder holding the derive/ package: the checkout, or site-packages after a plain
#: `pip install .` (then the default output folder is ./generated, see default_out_root).
ROOT = Path(__file__).resolve().parent.parent
#: The jinja2 templates, package data of `derive` (derive/templates links to the
#: checkout's top-level templates/ folder; a wheel carries a copy).
TEMPLATES = Path(str(importlib.resources.files("derive") / "templates"))
DERIVE = ROOT / "derive"


def in_checkout() -> bool:
    """True when derive/ runs from a source checkout (not from an installed wheel)."""
    return (ROOT / "pyproject.toml").is_file() and (ROOT / "templates").is_dir()


def default_out_root() -> Path:
    """generated/ of the checkout, or ./generated in the working directory when installed."""
    return ROOT / "generated" if in_checkout() else Path.cwd() / "generated"


from .backends.cflags import C_FLAGS, C_FLOAT_FLAGS  # noqa: E402 (the one definition of the flags)


class OptionError(ValueError):
    """Generation options that do not go together (e.g. --c-route casadi --c-scalar float)."""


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


# The sources whose change can change generated files (identification, the SymPy
# reference used by tests and the CLI are deliberately not part of it).
FINGERPRINT_SOURCES = ("derive/__init__.py", "derive/armfile.py", "derive/trigpoly.py",
                       "derive/kinematics.py", "derive/dynamics.py", "derive/taskspace.py",
                       "derive/closedform.py", "derive/recursive.py", "derive/regressor.py", "derive/expressions.py", "derive/sxconvert.py", "derive/program.py",
                       "derive/generate.py", "derive/armload.py", "derive/urdf_import.py", "derive/inertia.py",
                       "derive/urdf_rules.py", "derive/inertia_policy.py", "derive/pose.py", "derive/sxmath.py",
                       "derive/safe_io.py", "derive/outdir.py",
                       "derive/backends/*.py",
                       "templates/python/*.j2", "templates/c/*.j2", "templates/urdf/*.j2",
                       "templates/runtime/*.j2", "derive/cbuild.py",
                       # the C step reads runtime.errors and runtime.faults; importing them
                       # runs runtime/__init__, which registers the pose space and the C
                       # engine with the controller: the whole runtime package is loaded
                       "runtime/*.py", "runtime/c/step_core.h", "runtime/c/step_core.c")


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


FORMULATIONS = ("auto", "closed", "recursive")


class _Stage:
    """Times one stage into `timings`; when it runs for more than a second, `progress`
    (a callable taking a line, or None) hears that it started and how long it took."""

    def __init__(self, name: str, timings: dict, progress=None):
        self.name, self.timings, self.progress = name, timings, progress
        self.timer = None
        self.announced = False

    def _announce(self):
        self.announced = True
        self.progress(f"{self.name} ...")

    def __enter__(self):
        self.t0 = time.perf_counter()
        if self.progress is not None:
            import threading
            self.timer = threading.Timer(1.0, self._announce)
            self.timer.daemon = True
            self.timer.start()
        return self

    def __exit__(self, *exc):
        dt = time.perf_counter() - self.t0
        self.timings[self.name] = self.timings.get(self.name, 0.0) + dt
        if self.timer is not None:
            self.timer.cancel()
            if self.announced and exc[0] is None:
                self.progress(f"{self.name} done in {dt:.1f} s")
        return False


def build_programs(arm: Arm, symbolic: bool, formulation: str, timings: dict,
                   progress=None, notes: list | None = None):
    """Lowered programs of every generated function, each from the formulation that
    costs fewer operations (`auto`; ties go to the closed form), or from the one asked
    for. Returns (programs, ops by formulation: {function: {formulation: n_ops}}, params).

    `auto` only tries the closed form when its geometry gate (dynamics.closed_form_outlook)
    passes and stops it at dynamics.MAX_INERTIA_TERMS; both decisions count terms and
    axes, never seconds, so the choice is the same on every machine."""
    from .dynamics import MAX_INERTIA_TERMS, ClosedFormTooLarge, closed_form_outlook, \
        derive_model
    from .expressions import ExpressionSet
    from .program import lower
    from .recursive import ABA_MIN_JOINTS, dh_folding_applies

    if formulation not in FORMULATIONS:
        raise ValueError(f"formulation must be one of {FORMULATIONS}, got {formulation!r}")
    notes = notes if notes is not None else []
    candidates = {}
    if formulation in ("auto", "closed"):
        why = closed_form_outlook(arm) if formulation == "auto" else None
        if why is not None:
            notes.append(f"closed form not tried: {why}; using the recursive formulation")
        else:
            try:
                with _Stage("model (closed form)", timings, progress):
                    model = derive_model(arm, symbolic=symbolic,
                                         max_terms=MAX_INERTIA_TERMS
                                         if formulation == "auto" else None)
                    fns = ExpressionSet(arm, "closed", symbolic, model=model).functions()
                with _Stage("cse (closed form)", timings, progress):
                    candidates["closed"] = [lower(f) for f in fns]
            except ClosedFormTooLarge as e:
                notes.append(f"closed form stopped: {e}; using the recursive formulation")
    if formulation in ("auto", "recursive"):
        with _Stage("model (recursive)", timings, progress):
            # the folding of constant rotations (recursive.Recursive, dh): where it changes
            # anything, the one whose eq. 8 costs fewer operations (ties to the DH-like one)
            fns = ExpressionSet(arm, "recursive", symbolic, dh=True).functions()
            dh = True
            if dh_folding_applies(arm):
                key = f"impedance_torque_{arm.task_spaces[0]}"
                plain = ExpressionSet(arm, "recursive", symbolic, dh=False).functions()
                cost = [lower(next(f for f in fs if f.name == key)).n_ops for fs in (fns, plain)]
                if cost[1] < cost[0]:
                    fns, dh = plain, False
            # forward dynamics: LDL^T of the CRBA result or the articulated-body algorithm,
            # per function the one with fewer operations; ABA is only tried from
            # ABA_MIN_JOINTS joints (below that it has cost more on every arm we measured)
            aba = {}
            if arm.n >= ABA_MIN_JOINTS:
                aba = {f.name: f for f in ExpressionSet(arm, "recursive", symbolic, dh=dh,
                                                        aba=True).functions()
                       if f.name.startswith("forward_dynamics")}
        with _Stage("cse (recursive)", timings, progress):
            progs = [lower(f) for f in fns]
            for i, p in enumerate(progs):
                if p.fn.name in aba:
                    alt = lower(aba[p.fn.name])
                    if alt.n_ops < p.n_ops:
                        progs[i] = alt
            candidates["recursive"] = progs
    if "recursive" not in candidates:
        # functions only the recursive pass builds: the regressor, and the pose space (the
        # closed form declines it)
        pose = "pose" in arm.task_spaces
        if pose:
            notes.append("pose space: generated from the recursive formulation (the closed "
                         "form declines it)")
        with _Stage(f"regressor{' and pose' if pose else ''} (recursive)", timings, progress):
            fns = [f for f in ExpressionSet(arm, "recursive", symbolic).functions()
                   if f.name == "regressor" or (pose and f.name.endswith("_pose"))]
            candidates["recursive"] = [lower(f) for f in fns]
    names = [p.fn.name for p in next(iter(candidates.values()))]
    names += [p.fn.name for progs in candidates.values() for p in progs
              if p.fn.name not in names]
    by_name = {k: {p.fn.name: p for p in progs} for k, progs in candidates.items()}
    chosen, table = [], {}
    for name in names:
        opts = [(by_name[k][name].n_ops, i, k) for i, k in enumerate(("closed", "recursive"))
                if name in by_name.get(k, {})]
        _, _, best = min(opts)
        prog = by_name[best][name]
        prog.formulation = best
        chosen.append(prog)
        table[name] = {k: by_name[k][name].n_ops for _, _, k in opts}
    from .expressions import parameter_table
    return chosen, table, parameter_table(arm, symbolic)


def render(arm: Arm, arm_file: str, symbolic: bool, timings: dict,
           c_route: str = "printer", formulation: str = "auto", progress=None,
           notes: list | None = None, c_scalar: str = "double") -> tuple[dict, dict, dict]:
    """Derive and render all files in memory. Returns (files, op counts, interface).

    c_scalar: the C scalar type, "double" or "float" (<PREFIX>_REAL in every C file)."""
    import jinja2

    from .backends.c import CBackend
    from .backends.cstep import StepMeta, render_step
    from .backends.escape import FILTERS as ESCAPE_FILTERS
    from .backends.escape import c_comment
    from .backends.python import PythonBackend
    from .backends.urdf import urdf_text

    progs, op_table, (param_names, param_values) = build_programs(
        arm, symbolic, formulation, timings, progress, notes)
    formulations = sorted({k for v in op_table.values() for k in v})
    for p in progs:
        p.alternatives = op_table[p.fn.name]

    t = time.perf_counter()
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES)),
                             undefined=jinja2.StrictUndefined, keep_trailing_newline=True,
                             trim_blocks=False, lstrip_blocks=False, autoescape=False)
    env.filters.update(ESCAPE_FILTERS)      # free text: escaped for the file it lands in
    module = module_name(arm, symbolic)
    common = {"generator": GENERATOR_NAME, "version": GENERATOR_VERSION, "arm": arm,
              "arm_file": arm_file, "n": arm.n, "symbolic": symbolic, "module": module,
              "param_names": param_names, "param_values": param_values,
              "total_ops": sum(p.n_ops for p in progs), "formulation": formulation,
              "formulations": formulations}
    files = {}
    py = PythonBackend()
    pyfns = [py.function_context(p) for p in progs]
    files[f"{module}.py"] = env.get_template(py.template).render(
        functions=pyfns, math_names=py.used_math([f["body"] for f in pyfns]), **common)
    cb = CBackend(module, scalar=c_scalar)
    cfns = [cb.function_context(p) for p in progs]
    cenv = env.overlay()
    cenv.filters["c_lit"] = cb.literal
    ctx = dict(common, functions=cfns, prefix=module, PREFIX=module.upper(),
               fast_trig=cb.fast_trig, scalar=c_scalar, c_route=c_route,
               guard=f"{module.upper()}_H")
    header = cenv.get_template("c/header.h.j2").render(**ctx)
    # the generation identity: the first 32 bits of the sha256 of the generator version, the
    # arm file's sha256, the options and the header below its provenance comment (with the
    # placeholder; the C route is left out: both give the same header), so the arm file's path
    # (which depends on where it lies) is not part of it
    abi_src = " ".join([GENERATOR_VERSION, arm.sha256,
                        json.dumps(options(symbolic, "printer", formulation, c_scalar),
                                   sort_keys=True), header[header.index("*/") + 2:]])
    abi = "0x" + hashlib.sha256(abi_src.encode()).hexdigest()[:8] + "UL"
    files[f"{module}.h"] = header.replace("@ABI@", abi)
    ctx["abi"] = abi
    if c_route == "casadi":
        from .backends.casadi_c import CasadiCBackend
        files[f"{module}.c"] = CasadiCBackend(module).source(progs, cenv, ctx)
    else:
        files[f"{module}.c"] = cenv.get_template("c/source.c.j2").render(**ctx)
    files[f"{module}.urdf"] = urdf_text(arm, env, common)
    if not symbolic and all(j.encoder_counts_per_rev for j in arm.joints) \
            and any(s != "pose" for s in arm.task_spaces):
        # the whole control step (estimator, eq. 8, safety) in C (backends/cstep.py)
        meta = StepMeta(module, arm.n, [j.torque_limit for j in arm.joints],
                        [j.encoder_counts_per_rev for j in arm.joints],
                        [s for s in arm.task_spaces if s != "pose"],   # 3-D spaces only
                        scalar=c_scalar,
                        provenance={"generator": GENERATOR_NAME, "version": GENERATOR_VERSION,
                                    "arm_file": c_comment(arm_file), "sha256": arm.sha256,
                                    "ops": {p.fn.name: p.n_ops for p in progs}, "abi": abi})
        files[f"{module}_step.h"], files[f"{module}_step.c"] = render_step(cenv, meta)
    timings["codegen"] = time.perf_counter() - t
    ops = {p.fn.name: p.n_ops for p in progs}
    return files, ops, interface(progs)


def check_files(files: dict, module: str, timings: dict, c_scalar: str = "double") -> bool:
    """Compile-check the rendered code; raise RuntimeError with the compiler's words.
    A float build is also checked with -Wdouble-promotion (no implicit double). Returns
    False when no C compiler was found (the C was then not checked)."""
    compile(files[f"{module}.py"], f"{module}.py", "exec")
    cc = shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")
    if not cc:
        return False
    with tempfile.TemporaryDirectory() as d:
        for name, text in files.items():
            if name.endswith((".h", ".c")):
                Path(d, name).write_text(text)
        for src in sorted(n for n in files if n.endswith(".c")):
            flags = C_FLAGS + (C_FLOAT_FLAGS if c_scalar == "float" else [])
            r = subprocess.run([cc, *flags, "-c", src, "-o", src[:-2] + ".o"],
                               cwd=d, capture_output=True, text=True)
            if r.returncode != 0:
                raise RuntimeError(f"generated {src} does not compile cleanly:\n{r.stderr}")
    return True


#: SI unit of each port, by port name (task-space ports: per space, see _port_unit)
PORT_UNITS = {"q": "rad", "qd": "rad/s", "qdd": "rad/s^2", "tau": "N*m", "I": "kg*m^2",
              "c": "N*m", "g": "N*m", "f": "N*m", "C": "N*m", "E": "J", "p": "SI (per entry)",
              "status": "1", "Y": "SI (N*m per theta unit)", "J": "task unit/rad",
              "Jdot": "task unit/(rad*s)"}
_TASK_UNITS = {"cartesian": ("m", "m", "m"), "cylindrical": ("m", "rad", "m"), "pose": None}
#: the pose space's ports: translation first, then rotation (derive/pose.py)
_POSE_UNITS = {"X": "m (3), 1 (rotation matrix, 9)", "X0": "m (3), 1 (rotation matrix, 9)",
               "e": "m (3), rad (3)", "Xd0": "m/s (3), rad/s (3)",
               "Xdd0": "m/s^2 (3), rad/s^2 (3)", "a": "m/s^2 (3), rad/s^2 (3)",
               "Fe": "N (3), N*m (3)", "M": "kg, kg*m, kg*m^2 (6x6 blocks)",
               "B": "N*s/m .. N*m*s/rad (6x6 blocks)", "K": "N/m .. N*m/rad (6x6 blocks)",
               "J": "m/rad (rows 1-3), 1 (rows 4-6)"}
_TASK_PORTS = {"X": "{}", "X0": "{}", "L": "{}", "Xd0": "{}/s", "Xdd0": "{}/s^2",
               "a": "{}/s^2", "Fe": "N", "M": "kg", "B": "N*s/m", "K": "N/m"}


def _port_unit(name: str, space: str | None) -> str:
    """The unit of a port; task-space ports list one unit per component (cylindrical
    coordinates are r [m], phi [rad], z [m]; gains in rad-based units for phi)."""
    if space == "pose" and name in _POSE_UNITS:
        return _POSE_UNITS[name]
    if name in PORT_UNITS:
        return PORT_UNITS[name]
    if _TASK_UNITS.get(space) and name in _TASK_PORTS:
        fmt = _TASK_PORTS[name]
        return ", ".join(fmt.format(u) for u in _TASK_UNITS[space]) if "{}" in fmt else fmt
    return ""


OP_KINDS = ("add", "mul", "div", "trig", "sqrt", "other")


def interface(progs) -> dict:
    """The machine-readable interface of the generated functions: for each function its
    ports (name, size, unit, meaning) in call order, op count and formulation. Matrices are
    row-major; all values SI."""
    out = {}
    for p in progs:
        fn = p.fn
        space = next((s for s in _TASK_UNITS if fn.name.endswith("_" + s)), None)
        ports = lambda ps: [{"name": x.name, "size": x.size, "unit": _port_unit(x.name, space),
                             "doc": x.doc} for x in ps]
        out[fn.name] = {"doc": fn.doc, "inputs": ports(fn.inputs), "outputs": ports(fn.outputs),
                        "ops": p.n_ops, "op_breakdown": {k: p.ops.get(k, 0) for k in OP_KINDS},
                        "formulation": getattr(p, "formulation", None),
                        "alternatives": dict(sorted(getattr(p, "alternatives", {}).items())),
                        "space": space,
                        # C return value: the forward dynamics report a failed factorisation
                        "c_returns": "int <PREFIX>_FD_*" if fn.name.startswith("forward_dynamics")
                        else "void"}
    return out


def manifest_text(arm: Arm, arm_file: str, module: str, opts: dict, files: dict, ops: dict,
                  functions: dict | None = None) -> str:
    """manifest.json: what was generated, from which inputs, and the interface (read by the
    tests, the bench and the C-step binding instead of parsing generated text). The source
    fingerprint is not in it (see STAMP), so it changes only when an artefact changes."""
    data = {
        "generator": GENERATOR_NAME, "version": GENERATOR_VERSION, "module": module,
        "arm": arm.name, "arm_file": arm_file, "arm_sha256": arm.sha256,
        "options": opts, "n_joints": arm.n, "task_spaces": list(arm.task_spaces),
        "c_scalar": opts.get("c_scalar", "double"),
        "joints": [{"name": j.name, "torque_limit": j.torque_limit,
                    "encoder_counts_per_rev": j.encoder_counts_per_rev} for j in arm.joints],
        "functions": functions or {},
        "ops": ops, "files": {k: hashlib.sha256(v.encode()).hexdigest()
                              for k, v in sorted(files.items())},
    }
    return json.dumps(data, indent=2, sort_keys=True) + "\n"


_RENAME_EXCHANGE = 2      # linux/fs.h
_AT_FDCWD = -100
_renameat2 = None         # the libc function, False when this system has none


def exchange(a: Path, b: Path) -> bool:
    """Atomically swap the directory entries a and b (Linux renameat2 RENAME_EXCHANGE):
    every lookup of either path sees one of the two complete folders, never none.
    Returns False, having done nothing, where the exchange is not available (not Linux,
    glibc < 2.28, kernel < 3.15, or a filesystem without it); raises OSError otherwise."""
    global _renameat2
    if _renameat2 is None:
        _renameat2 = False
        if sys.platform.startswith("linux"):
            import ctypes
            try:
                fn = ctypes.CDLL(None, use_errno=True).renameat2
                fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                               ctypes.c_uint]
                fn.restype = ctypes.c_int
                _renameat2 = fn
            except (AttributeError, OSError):
                pass
    if not _renameat2:
        return False
    import ctypes
    import errno
    if _renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def write_atomically(out_dir: Path, files: dict) -> None:
    """Replace out_dir by a directory holding exactly `files`, atomically.

    The files are written to a new folder beside out_dir, which then takes out_dir's
    place: by one rename when out_dir does not exist yet, else by one atomic exchange
    (renameat2 RENAME_EXCHANGE), after which the old folder is removed. A reader polling
    out_dir/<file> always finds the complete old or the complete new file. Where the
    exchange is not available, two renames (out_dir aside, the new one in) leave a gap of
    microseconds in which out_dir is missing."""
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.new-", dir=out_dir.parent))
    os.chmod(tmp, 0o755)
    try:
        for name, text in files.items():
            with open(tmp / name, "w", encoding="utf-8", newline="\n") as fh:
                fh.write(text)
        if not os.path.lexists(out_dir):
            os.rename(tmp, out_dir)               # nothing to replace: one rename
            return
        if out_dir.is_dir() and not out_dir.is_symlink() and exchange(tmp, out_dir):
            shutil.rmtree(tmp, ignore_errors=True)  # tmp now holds the old folder
            return
        old = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.old-", dir=out_dir.parent))
        old.rmdir()
        os.replace(out_dir, old)
        try:
            os.replace(tmp, out_dir)
        except BaseException:                     # also Ctrl-C: put the old folder back
            os.replace(old, out_dir)
            raise
        shutil.rmtree(old, ignore_errors=True)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def write_output(out_dir: Path, files: dict) -> None:
    """write_atomically under the output root's lock (derive.outdir): simultaneous writers,
    first-time ones too, take turns; the folder is checked again under the lock."""
    with outdir.lock(out_dir.parent):
        why = outdir.replace_problem(out_dir, STAMP, BUILD_DIR)
        if why:
            raise OverwriteError(why)
        write_atomically(out_dir, files)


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
        files, ops, functions = render(arm, arm_file, symbolic, timings, c_route, formulation,
                                       progress, notes, c_scalar)
    except (NonFiniteConstant, OverflowError, FloatingPointError) as e:
        raise ArmFileError([f"{arm.source}: the model's constants overflow double precision "
                            f"({e}); the arm file's values are far outside SI ranges"]) from None
    with _Stage("compile check", timings, progress):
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
