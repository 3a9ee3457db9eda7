"""Build the CPython extension of a generated arm: the C backend's fast path (runtime.cext).

    python -m derive.cextbuild generated/tachi_dd3   # `make derive` does this after the library

Renders the wrapper (derive/backends/pyext.py, templates/pyext/module.c.j2) from the
folder's manifest.json into generated/<arm>/.build/<arm>_pyext.c and compiles it with the
generated model C (<arm>.c; the control step is not in it) into
generated/<arm>/.build/<arm>_pyext_<manifest sha256[:16]><this interpreter's suffix>
(runtime.cext.extension_path), beside the ctypes library and, like it, not committed and
invisible to `--check`. An extension of an older manifest is deleted when the new one is in
place. Python's headers are where sysconfig says (get_paths()["include"]/Python.h); without
them nothing is built (None: the runtime calls the C through ctypes).

Flags: derive.backends.cflags.C_FLAGS (-std=c99 -Wall -Wextra -pedantic -Werror; the
headers of CPython 3.11, 3.12 and 3.13 compile clean under them, included with -I, not
-isystem, so a warning in them would fail the build) plus -Wdouble-promotion for a float arm, the optimisation
level of derive.cbuild (TACHI_CBUILD_OPT), -fPIC -shared -fvisibility=hidden (only
PyInit_<arm>_pyext is exported). Written under a temporary name and renamed into place; a
stamp (sources digest, compiler, flags, the wrapper's sha256) skips a rebuild that would
change nothing. Exit codes as derive.cbuild: 0 built, up to date or no Python headers (one
note), 2 no such folder / sources not matching the manifest, 3 the compiler failed, 4 no C
compiler.
"""
from __future__ import annotations

import glob
import hashlib
import json
import os
import sys
import sysconfig
from pathlib import Path

from runtime.cext import EXT_VERSION, SUFFIX, extension_path, extension_stem
from runtime.clib import BUILD_DIR, header_identity, sources_digest

from .backends.cflags import C_FLAGS, C_FLOAT_FLAGS
from .backends.pyext import ExtJob, render_extension
from .cbuild import BuildError, _check_sources, _kept, compile_into, find_compiler, opt_level

#: TACHI_CBUILD_EXT=0: `python -m derive` builds the ctypes library only (the test suite's
#: CLI runs: their throw-away arms take the ctypes path; build_extension itself ignores it)
EXT_ENV = "TACHI_CBUILD_EXT"
EXT_FLAGS = ["-fPIC", "-shared", "-fvisibility=hidden"] + (
    ["-undefined", "dynamic_lookup"] if sys.platform == "darwin" else [])


def python_include() -> str | None:
    """The folder of this interpreter's Python.h, or None when it has none (no -dev package;
    on Windows, where an extension links against pythonXY.lib, none is built)."""
    if sys.platform == "win32":
        return None
    inc = sysconfig.get_paths().get("include")
    return inc if inc and os.path.isfile(os.path.join(inc, "Python.h")) else None


def wrapper_text(gen_dir, arm_override: str | None = None) -> tuple[str, str]:
    """(file name, text) of the arm's wrapper, rendered from the folder's files."""
    from .render import environment
    gen_dir = Path(gen_dir).resolve()
    module = gen_dir.name
    man_bytes = (gen_dir / "manifest.json").read_bytes()
    job = ExtJob(module=module, manifest=json.loads(man_bytes),
                 manifest_sha256=hashlib.sha256(man_bytes).hexdigest(),
                 sources_sha256=sources_digest(str(gen_dir), module),
                 abi=header_identity(str(gen_dir), module)["abi"], ext_version=EXT_VERSION,
                 arm=arm_override or "")
    return render_extension(environment(), job)


def build_extension(gen_dir, cc: str | None = None, force: bool = False,
                    arm_override: str | None = None) -> Path | None:
    """Build (or find up to date) the extension of a generated folder; its path, or None
    when this interpreter has no Python headers. Raises BuildError. `arm_override` exists
    for the refusal tests (an extension that claims another arm)."""
    gen_dir = Path(gen_dir).resolve()
    module = gen_dir.name
    if not (gen_dir / f"{module}.c").is_file():
        raise BuildError(f"{gen_dir}: no generated {module}.c here (run `make derive` first)")
    man = _check_sources(gen_dir, module)
    if man.get("options", {}).get("symbolic"):
        raise BuildError(f"{gen_dir}: a --symbolic-params generation has no C backend")
    inc = python_include()
    if inc is None:
        return None
    cc = cc or find_compiler()
    if not cc:
        raise BuildError("no C compiler found (CC, gcc or cc on PATH): the C extension is not "
                         "built")
    name, text = wrapper_text(gen_dir, arm_override)
    man_sha = hashlib.sha256((gen_dir / "manifest.json").read_bytes()).hexdigest()
    out = Path(extension_path(str(gen_dir), module, man_sha))
    opt = opt_level()
    flags = C_FLAGS + (C_FLOAT_FLAGS if man.get("c_scalar") == "float" else []) + EXT_FLAGS
    stamp_text = json.dumps({"cc": cc, "flags": flags, "include": inc, "out": out.name,
                             "wrapper": hashlib.sha256(text.encode()).hexdigest()}, sort_keys=True)
    stamp = out.parent / f"{module}_pyext.stamp"
    if not force and out.is_file() and _kept(stamp, stamp_text, opt):
        return out
    out.parent.mkdir(exist_ok=True)
    src = out.parent / name
    src.write_text(text)
    compile_into(out, [cc, *flags, opt, f"-I{inc}", f"-I{gen_dir}"],
                 [str(gen_dir / f"{module}.c"), str(src), "-lm"], stamp, f"{opt}\n{stamp_text}")
    for old in glob.glob(os.path.join(glob.escape(str(out.parent)),
                                      f"{extension_stem(module)}*{SUFFIX}")):
        if os.path.basename(old) != out.name:     # another manifest's: refused anyway
            os.unlink(old)
    return out


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m derive.cextbuild GENERATED_DIR", file=sys.stderr)
        return 2
    try:
        path = build_extension(args[0])
    except BuildError as e:
        print(f"error: {e}", file=sys.stderr)
        return 4 if "no C compiler" in str(e) else (3 if "failed" in str(e) else 2)
    if path is None:
        print(f"cextbuild: note: {NO_HEADERS}", file=sys.stderr)
        return 0
    print(f"cextbuild: {path}")
    return 0


NO_HEADERS = ("no Python headers for this interpreter (Python.h in sysconfig's include folder; "
              "none on Windows): the C extension is not built; backend=\"c\" calls the C "
              "through ctypes")

__all__ = ["build_extension", "python_include", "wrapper_text", "main", "BUILD_DIR"]

if __name__ == "__main__":
    sys.exit(main())
