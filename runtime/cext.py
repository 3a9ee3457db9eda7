"""The generated C behind the generated module's Python API through a generated CPython
extension: the fast C path (standard library + generated code only).

    >>> from runtime.model import load_generated, c_path_of
    >>> arm = load_generated("tachi_dd3", backend="c")
    >>> c_path_of(arm)                       # "extension" here, "ctypes" for runtime.cmodel
    >>> arm.impedance_torque_cartesian(q, qd, qdd, X0, Xd0, Xdd0, M, B, K, out=tau)

`make derive` builds generated/<arm>/.build/<arm>_pyext_<manifest sha256[:16]><suffix>
(derive.cextbuild; the suffix is this interpreter's, e.g. .cpython-311-x86_64-linux-gnu.so)
where Python's headers exist; load_generated uses it where it is current, else the ctypes
CModule (runtime.cmodel). `CExtModule` has the functions of the generated module as the
extension's METH_FASTCALL functions themselves, with the same names, signatures
(positional inputs, `out=` / `out_<name>=`), return values (a new list, or the buffer
itself) and constants as the generated module (BACKEND "c", C_PATH "extension"), and
the CModule's edges: inputs of the wrong length or with non-numbers raise the generated
Python's own error word for word before any C runs (the Python function runs on that path
to raise it; every element is checked to be a number, also one the model does not read);
forward_dynamics* raise ZeroDivisionError where the C reports a pivot <= 0. The wrappers
keep no state (the arguments live on the C stack): one object serves every thread (the
calls hold the GIL); `copy()` exists for CModule's API.

Refusals (ModelLoadError, one line): an extension of another manifest is refused by its
file name, before it is loaded; one that claims another arm, scalar type, generation (ABI
macro), arm file, generator, manifest or C sources than the files beside it is refused
after its import (its module init only sets its identity), before any function of it runs.
"""
from __future__ import annotations

import glob
import hashlib
import importlib.machinery
import importlib.util
import json
import os

from .clib import BUILD_DIR, header_identity, library_path, sources_digest
from .errors import ModelLoadError

#: the version of the wrapper's calling convention (templates/pyext): another is refused
EXT_VERSION = 1
#: this interpreter's extension suffix (what the import system loads)
SUFFIX = importlib.machinery.EXTENSION_SUFFIXES[0]

_CONST_SKIP = ("SYMBOLIC_PARAMETERS",)


def extension_stem(module: str) -> str:
    return f"{module}_pyext_"


def extension_path(gen_dir: str, module: str, manifest_sha256: str) -> str:
    """generated/<arm>/.build/<arm>_pyext_<manifest sha256[:16]><suffix>."""
    return os.path.join(gen_dir, BUILD_DIR, f"{extension_stem(module)}{manifest_sha256[:16]}{SUFFIX}")


def _rebuild(gen_dir: str) -> str:
    return f"rebuild it with `make derive` (or python -m derive.cextbuild {gen_dir})"


def _manifest(gen_dir: str) -> tuple[dict, str]:
    try:
        with open(os.path.join(gen_dir, "manifest.json"), "rb") as fh:
            data = fh.read()
        return json.loads(data), hashlib.sha256(data).hexdigest()
    except (OSError, ValueError) as e:
        raise ModelLoadError(f"{gen_dir}/manifest.json: cannot read it ({e})") from None


def find_extension(gen_dir: str, module: str) -> str | None:
    """The path of the arm's current extension, or None when none is built for this
    interpreter. Raises ModelLoadError (one line) when only one of another manifest is
    there (stale: refused by its name, never loaded)."""
    _, sha = _manifest(gen_dir)
    path = extension_path(gen_dir, module, sha)
    if os.path.isfile(path):
        return path
    pattern = os.path.join(glob.escape(os.path.join(gen_dir, BUILD_DIR)),
                           f"{extension_stem(module)}*{SUFFIX}")
    stale = sorted(glob.glob(pattern))
    if stale:
        tag = os.path.basename(stale[0])[len(extension_stem(module)):-len(SUFFIX)]
        raise ModelLoadError(f"{stale[0]}: refused, stale: built from another manifest.json "
                             f"(manifest sha256 {tag} in its name, {sha[:16]} in {gen_dir}); "
                             f"{_rebuild(gen_dir)}")
    return None


def import_extension(gen_dir: str, module: str, path: str):
    """The extension module at `path` after checking it belongs to the files in gen_dir
    (ModelLoadError, one line, naming what differs)."""
    man, sha = _manifest(gen_dir)
    name = f"{module}_pyext"
    try:
        loader = importlib.machinery.ExtensionFileLoader(name, path)
        spec = importlib.util.spec_from_file_location(name, path, loader=loader)
        ext = importlib.util.module_from_spec(spec)
        loader.exec_module(ext)
    except (ImportError, OSError) as e:
        raise ModelLoadError(f"{path}: cannot load it ({' '.join(str(e).split())}); "
                             f"{_rebuild(gen_dir)}") from None
    hdr = header_identity(gen_dir, module)
    want_float = man.get("c_scalar", "double") == "float"

    def get(attr):
        return getattr(ext, attr, None)
    abi = get("ABI")
    try:
        abi = hex(int(str(abi).rstrip("UuLl"), 16))
    except ValueError:
        pass
    checks = (
        ("wrapper version", get("EXT_VERSION"), EXT_VERSION, "built by another runtime version"),
        ("arm", get("ARM"), man.get("arm", module), "built for another arm"),
        ("scalar type", "float" if get("REAL_IS_FLOAT") else "double",
         "float" if want_float else "double", "built for another scalar type"),
        ("real size", get("REAL_SIZE"), 4 if want_float else 8, "built for another scalar type"),
        (f"{module.upper()}_ABI", abi, hex(hdr["abi"]), "built for another generation (ABI macro)"),
        ("arm file sha256", get("ARM_SHA256"), hdr["arm_sha256"], "built from another arm file"),
        ("generator version", get("GENERATOR_VERSION"), hdr["generator_version"],
         "built by another generator version"),
        ("manifest sha256", get("MANIFEST_SHA256"), sha,
         "stale: manifest.json changed since it was built"),
        ("sources sha256", get("SOURCES_SHA256"), sources_digest(gen_dir, module),
         "stale: the C sources changed since it was built"),
    )
    for what, have, want, why in checks:
        if have != want:
            raise ModelLoadError(f"{path}: refused, {why} ({what} {str(have)[:16]} in the "
                                 f"extension, {str(want)[:16]} in {gen_dir}); {_rebuild(gen_dir)}")
    return ext


class CExtModule:
    """The extension of one arm with the generated module's API (see the module doc)."""

    BACKEND = "c"
    C_PATH = "extension"
    SHARES_LIBRARY_BUFFERS = False          # no buffers at all: the C stack

    def __init__(self, py_module, gen_dir: str, module: str, ext_path: str, ext=None):
        self._py, self._gen_dir, self._module_name = py_module, gen_dir, module
        self.EXTENSION = ext_path
        self.LIBRARY = library_path(gen_dir, module)   # the ctypes library (engine="c")
        if ext is None:
            ext = import_extension(gen_dir, module, ext_path)
        self._ext = ext
        for k, v in vars(py_module).items():
            if k.isupper() and k not in _CONST_SKIP:
                setattr(self, k, v)
        self.SYMBOLIC_PARAMETERS = False
        self.__doc__ = py_module.__doc__
        names = ext.FUNCTIONS.split()
        missing = [n for n in names if not callable(getattr(py_module, n, None))]
        if missing:
            raise ModelLoadError(f"{ext_path}: refused, the generated Python module has no "
                                 f"{missing[0]} (another generation); {_rebuild(gen_dir)}")
        ext.bind(tuple(getattr(py_module, n) for n in names))
        for n in names:
            setattr(self, n, getattr(ext, n))
        self._functions = names

    def copy(self) -> "CExtModule":
        """Another object over the same extension (the wrappers keep no state: the same
        functions serve every thread; CModule's API)."""
        return CExtModule(self._py, self._gen_dir, self._module_name, self.EXTENSION, self._ext)

    def __repr__(self):
        return f"<generated arm {self.ARM_NAME!r}, C backend (extension) {self.EXTENSION}>"


def load_extension(py_module, gen_dir: str, module: str):
    """CExtModule of the arm's current extension, or None when none is built for this
    interpreter. Raises ModelLoadError (one line) for one that is refused."""
    path = find_extension(gen_dir, module)
    return None if path is None else CExtModule(py_module, gen_dir, module, path)
