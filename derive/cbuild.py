"""Build the shared library of a generated arm for the runtime's C backend.

    python -m derive.cbuild generated/tachi_dd3      # `make derive` does this after generating

Compiles runtime.clib.c_sources (the model and the control step) and the build-time shim
(runtime.clib.shim_source: identity, packed entry points) with the strict flags of
derive.backends.cflags plus -O2 -fPIC -shared into generated/<arm>/.build/lib<arm>.so
(TACHI_CBUILD_OPT=-O0 .. -O3 or -Os sets another optimisation level for new builds: the test
suite builds its throw-away arms with -O0, ten times faster to compile; an existing
library of the same sources built at a level at least as high is kept). Not committed,
invisible to `--check`; the generated
folder is replaced whole on regeneration, so the library goes with its sources. The
sources must still match manifest.json's hashes (a hand-edited file is refused). The
library is written under a temporary name and renamed into place; a stamp beside it
(the sources digest, compiler and flags) skips a rebuild that would change nothing.

Exit codes: 0 built or up to date, 2 no such generated folder / sources not matching the
manifest, 3 the compiler failed, 4 no C compiler found.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from runtime.clib import (BUILD_DIR, c_headers, c_include_dirs, c_sources, library_path, shim_source,
                          sources_digest)

from .backends.cflags import C_FLAGS, C_FLOAT_FLAGS

OPT_FLAGS = ["-fPIC", "-shared"]
OPT_ENV = "TACHI_CBUILD_OPT"
#: optimisation level -> rank (a library built at a rank >= the one asked for is kept)
OPT_LEVELS = {"-O0": 0, "-O1": 1, "-Os": 2, "-O2": 2, "-O3": 3}
DEFAULT_OPT = "-O2"


def opt_level() -> str:
    """The optimisation flag for a new build: $TACHI_CBUILD_OPT, else -O2."""
    opt = os.environ.get(OPT_ENV, "").strip() or DEFAULT_OPT
    if opt not in OPT_LEVELS:
        raise BuildError(f"{OPT_ENV}={opt!r}: must be one of {', '.join(OPT_LEVELS)}")
    return opt


class BuildError(RuntimeError):
    """The library could not be built (message: one line, or the compiler's words)."""


def find_compiler() -> str | None:
    """CC, else gcc, else cc on PATH; None when there is none."""
    return shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")


def _check_sources(gen_dir: Path, module: str) -> dict:
    try:
        man_bytes = (gen_dir / "manifest.json").read_bytes()
        man = json.loads(man_bytes)
    except (OSError, ValueError) as e:
        raise BuildError(f"{gen_dir / 'manifest.json'}: cannot read it ({e})") from None
    files = man.get("files", {})
    for p in (*c_sources(str(gen_dir), module), *c_headers(str(gen_dir), module)):
        name = os.path.basename(p)
        if name in files and hashlib.sha256(Path(p).read_bytes()).hexdigest() != files[name]:
            raise BuildError(f"{p}: differs from manifest.json (edited after generation); "
                             "regenerate with `make derive`")
    return man


def build(gen_dir, cc: str | None = None, force: bool = False, arm_override: str | None = None,
          check_sources: bool = True, extra_sources=(), defines=(), library=None) -> Path:
    """Build (or find up to date) the library of a generated folder; returns its path.
    Raises BuildError. `arm_override` and check_sources=False exist for the refusal tests
    (a library that claims another arm; sources edited after generation).

    extra_sources, defines, library: a library of the same sources (and shim, so
    runtime.clib.open_library checks it alike) plus hand-written C files compiled with
    -D`defines`, written to `library` instead of the default path (sim/cplant.py: the
    simulator's plant); the stamp then covers those files and defines too."""
    gen_dir = Path(gen_dir).resolve()
    module = gen_dir.name
    if not (gen_dir / f"{module}.c").is_file():
        raise BuildError(f"{gen_dir}: no generated {module}.c here (run `make derive` first)")
    man = _check_sources(gen_dir, module) if check_sources else \
        json.loads((gen_dir / "manifest.json").read_text())
    if man.get("options", {}).get("symbolic"):
        raise BuildError(f"{gen_dir}: a --symbolic-params generation has no C backend")
    cc = cc or find_compiler()
    if not cc:
        raise BuildError("no C compiler found (CC, gcc or cc on PATH): the C backend is not "
                         "built; the runtime uses the generated Python")
    srcs = c_sources(str(gen_dir), module)
    opt = opt_level()
    flags = C_FLAGS + (C_FLOAT_FLAGS if man.get("c_scalar") == "float" else []) + OPT_FLAGS
    digest = sources_digest(str(gen_dir), module)
    man_sha = hashlib.sha256((gen_dir / "manifest.json").read_bytes()).hexdigest()
    arm = arm_override or man.get("arm", module)
    out = Path(library) if library is not None else Path(library_path(str(gen_dir), module))
    extra = [str(Path(x).resolve()) for x in extra_sources]
    shim = shim_source(module, arm, man_sha, digest, any(s.endswith("_step.c") for s in srcs),
                       man["functions"])
    stamp_text = json.dumps({"digest": digest, "cc": cc, "flags": flags, "arm": arm,
                             "shim": hashlib.sha256(shim.encode()).hexdigest(),
                             "sources": [os.path.basename(s) for s in srcs],
                             **({"extra": [[x, hashlib.sha256(Path(x).read_bytes()).hexdigest()]
                                           for x in extra], "defines": list(defines)}
                                if extra or defines else {})}, sort_keys=True)
    stamp = out.with_suffix(".stamp")
    if not force and out.is_file() and _kept(stamp, stamp_text, opt):
        return out
    out.parent.mkdir(exist_ok=True)
    ident = out.parent / f"{module}_shim.c"
    ident.write_text(shim)
    incs = [f"-I{d}" for d in dict.fromkeys([*c_include_dirs(str(gen_dir), module),
                                             *(os.path.dirname(x) for x in extra)])]
    return compile_into(out, [cc, *flags, opt, *incs, *(f"-D{d}" for d in defines)],
                        [*srcs, str(ident), *extra, "-lm"], stamp, f"{opt}\n{stamp_text}")


def compile_into(out: Path, head: list, tail: list, stamp: Path, stamp_text: str) -> Path:
    """Run `head -o TMP tail` with TMP a temporary file beside `out`, renamed onto `out` only
    when the compiler succeeds (a failed or interrupted build never leaves a half-written
    library under the real name), then write the stamp. Raises BuildError with the
    compiler's words."""
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}-", suffix=".tmp", dir=out.parent)
    os.close(fd)
    cmd = [*head, "-o", tmp, *tail]
    try:
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise BuildError(f"building {out} failed ({' '.join(cmd)}):\n{r.stderr}")
        os.chmod(tmp, 0o755)
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    stamp.write_text(stamp_text)
    return out


def _kept(stamp: Path, stamp_text: str, opt: str) -> bool:
    """The stamp's library is built from these sources with these flags, at an
    optimisation level at least as high as `opt`."""
    try:
        level, _, text = stamp.read_text().partition("\n")
    except OSError:
        return False
    return text == stamp_text and OPT_LEVELS.get(level, -1) >= OPT_LEVELS[opt]


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m derive.cbuild GENERATED_DIR", file=sys.stderr)
        return 2
    try:
        path = build(args[0])
    except BuildError as e:
        print(f"error: {e}", file=sys.stderr)
        return 4 if "no C compiler" in str(e) else (3 if "failed" in str(e) else 2)
    print(f"cbuild: {path}")
    return 0


__all__ = ["build", "find_compiler", "BuildError", "BUILD_DIR", "main"]

if __name__ == "__main__":
    sys.exit(main())
