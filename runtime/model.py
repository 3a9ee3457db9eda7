"""Load the generated arm module by path (no package install, no sys.path edits).

    >>> from runtime.model import load_generated
    >>> arm = load_generated("tachi_dd3")           # generated/tachi_dd3/tachi_dd3.py
    >>> arm = load_generated("generated/tachi_dd3")  # a directory
    >>> arm = load_generated("/path/to/x/x.py")      # a file

The module is imported with importlib under the private name
`_runtime_generated_<arm>` and cached per resolved file path.

backend: "python" (the generated module), "c" (the generated C: same functions,
signatures, buffers and constants) or "auto" (the default: C where `make derive` built it
into generated/<arm>/.build/, else Python with one notice). The C comes through the arm's
CPython extension where it is built and current (runtime.cext, the fast path), else through
ctypes (runtime.cmodel; an extension that is there but refused gives one notice).
`backend_of(mod)` says which backend an object is, `c_path_of(mod)` which C path.
"""
from __future__ import annotations

import importlib.util
import os
import sys
import warnings

from .errors import ModelLoadError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GENERATED = os.path.join(ROOT, "generated")

REQUIRED_CONSTANTS = ("ARM_NAME", "N_JOINTS", "TORQUE_LIMITS", "ENCODER_COUNTS_PER_REV",
                      "TASK_SPACES", "JOINT_NAMES")
REQUIRED_PER_SPACE = ("impedance_torque_", "force_estimate_", "fk_", "jacobian_",
                      "forward_dynamics_")

_cache: dict = {}


def resolve_module_path(arm_name_or_dir) -> str:
    """The path of the generated .py file for an arm name, a directory or a file.

    A bare arm name is looked up as ./generated/<name>/<name>.py in the working directory,
    then in the generated/ folder of the checkout this package lives in."""
    s = os.fspath(arm_name_or_dir)
    if s.endswith(".py"):
        path = s
    elif os.path.isdir(s):
        d = os.path.abspath(s)
        path = os.path.join(d, os.path.basename(d.rstrip(os.sep)) + ".py")
    elif os.sep not in s and "/" not in s:
        # an arm name: ./generated/<name>/ of the working directory first (the user's own
        # checkout or project), then the generated/ folder next to this package
        local = os.path.join(os.getcwd(), "generated", s, s + ".py")
        path = local if os.path.isfile(local) else os.path.join(GENERATED, s, s + ".py")
    else:
        path = s
    if not os.path.isfile(path):
        raise ModelLoadError(
            f"generated arm module not found: {path} (from {s!r}); run `make derive ARM=arms/<arm>.toml` "
            "or pass the directory holding <arm>.py")
    return os.path.abspath(path)


BACKENDS = ("auto", "c", "python")
_c_cache: dict = {}
_noticed: set = set()


class BackendNotice(UserWarning):
    """backend="auto" fell back to the generated Python (no usable C library)."""


def backend_of(mod) -> str:
    """"c" for the C backend object, "python" for the generated module."""
    return getattr(mod, "BACKEND", "python")


def c_path_of(mod) -> str | None:
    """"extension" (runtime.cext) or "ctypes" (runtime.cmodel) for a C backend object, None
    for the generated module."""
    return getattr(mod, "C_PATH", None) if backend_of(mod) == "c" else None


def load_generated(arm_name_or_dir, backend="auto"):
    """The generated model of an arm (see the module doc for `backend`). Raises
    ModelLoadError (one line): no module, a broken one, backend="c" without a usable
    library, or a library that belongs to other sources (stale, another arm, scalar type
    or generation) -- "auto" then falls back to Python with one notice instead."""
    if backend not in BACKENDS:
        raise ModelLoadError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    mod = _load_python(arm_name_or_dir)
    if backend == "python":
        return mod
    path = resolve_module_path(arm_name_or_dir)
    hit = _c_cache.get(path)
    if hit is not None:
        return hit
    from .cext import load_extension
    from .clib import library_path
    from .cmodel import CModule
    gen_dir, module = os.path.dirname(path), os.path.splitext(os.path.basename(path))[0]
    lib = library_path(gen_dir, module)
    try:
        cmod, ext_refused = load_extension(mod, gen_dir, module), None
    except ModelLoadError as e:
        cmod, ext_refused = None, e
    if cmod is None:
        try:
            if not os.path.isfile(lib):
                raise ModelLoadError(f"{lib}: no compiled C library for arm {module!r} (`make "
                                     "derive` builds it when a C compiler is on PATH)")
            cmod = CModule(mod, gen_dir, module, lib)
        except ModelLoadError as e:
            if backend == "c":
                raise
            if path not in _noticed:
                _noticed.add(path)
                warnings.warn(f"{e}; using the generated Python", BackendNotice, stacklevel=2)
            return mod
        if ext_refused is not None:
            warnings.warn(f"{ext_refused}; calling the C through ctypes instead", BackendNotice,
                          stacklevel=2)
    _c_cache[path] = cmod
    return cmod


def _load_python(arm_name_or_dir):
    """Import the generated module of an arm and check its API. Raises ModelLoadError."""
    path = resolve_module_path(arm_name_or_dir)
    mod = _cache.get(path)
    if mod is not None:
        return mod
    name = "_runtime_generated_" + os.path.splitext(os.path.basename(path))[0]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ModelLoadError(f"cannot import {path}")
    mod = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(mod)
    except Exception as e:  # a broken generated file: report it plainly
        raise ModelLoadError(f"importing {path} failed: {type(e).__name__}: {e}") from e
    missing = [c for c in REQUIRED_CONSTANTS if not hasattr(mod, c)]
    for space in getattr(mod, "TASK_SPACES", ()):
        missing += [p + space for p in REQUIRED_PER_SPACE if not hasattr(mod, p + space)]
    if missing:
        raise ModelLoadError(f"{path} is not a generated arm module (missing: {', '.join(missing)})")
    if getattr(mod, "SYMBOLIC_PARAMETERS", False):
        raise ModelLoadError(f"{path} was generated with --symbolic-params; the runtime needs "
                             "baked-in parameters (regenerate without --symbolic-params)")
    sys.modules.setdefault(name, mod)
    _cache[path] = mod
    return mod


def space_functions(mod, space: str):
    """(impedance_torque, force_estimate, fk, jacobian) for a task space of the module."""
    if space not in mod.TASK_SPACES:
        from .errors import RuntimeConfigError
        raise RuntimeConfigError(f"task space {space!r} is not generated for arm {mod.ARM_NAME} "
                                 f"(available: {', '.join(mod.TASK_SPACES)})")
    return (getattr(mod, "impedance_torque_" + space), getattr(mod, "force_estimate_" + space),
            getattr(mod, "fk_" + space), getattr(mod, "jacobian_" + space))
