"""A generation and C-build cache shared by the xdist workers and test modules of one run.

Deriving an arm and compiling its C are most of the suite's set-up time, and several test
modules (on both xdist workers) ask for the same arm with the same options. Here each
(input, options) is derived once per test run, and each (sources, compiler, flags) is
compiled once:

    from gencache import generate, compile_so, cbuild
    res = generate(arm_path, out_root, tip=..., ...)   # as derive.generate.generate
    so  = compile_so(cmd, sources, out)                # a gcc command producing `out`
    lib = cbuild(gen_dir)                              # as derive.cbuild.build

The key of a generation is derive.generate.input_fingerprint (the arm file's bytes and its
URDF's, the options and every generator source: derive/, templates/, runtime/), plus the
arm-file path as the generated files record it, the tip/name/inertia and the compiler
(the generation compile-checks its C). A build is keyed by the bytes of every source and
header it reads, the compiler's path and every flag. An entry is written once, under an
fcntl lock (the other worker waits instead of deriving the same arm), into the run's
shared temporary folder, never into the checkout.

No test sees another's files: every caller gets its own copy of the generated folder (or
library) where it asked for it, byte for byte what generate() would have written there,
with a Result whose out_dir is that copy. A generation that failed, or one that would not
write a fresh folder (write=False, an existing target folder, a progress callback), is not
cached: it runs derive.generate.generate as asked. Without the cache root (set by the
session fixture `gen_cache` in conftest.py; TACHI_TEST_NO_GENCACHE=1 disables it) every
call runs uncached.
"""
from __future__ import annotations

import dataclasses
import fcntl
import hashlib
import json
import os
import pickle
import shutil
import subprocess
from contextlib import contextmanager
from pathlib import Path

#: the run's shared cache folder (conftest.py's `gen_cache` sets it); None: no cache
ROOT: Path | None = None
#: how often each kind of entry was derived here and reused (the test of the cache reads it)
STATS = {"generate": 0, "generate_hit": 0, "compile": 0, "compile_hit": 0}

_HERE: set = set()          # manifest.json texts of the generations run in this process

_GENERATE_KW = ("symbolic", "c_route", "formulation", "c_scalar", "tip", "name", "inertia")


def set_root(path) -> None:
    global ROOT
    ROOT = None if os.environ.get("TACHI_TEST_NO_GENCACHE") == "1" else Path(path)


def _key(*parts) -> str:
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:40]


@contextmanager
def _locked(name: str):
    """An exclusive lock on ROOT/locks/<name> (held by one process of the run at a time)."""
    d = ROOT / "locks"
    d.mkdir(parents=True, exist_ok=True)
    with open(d / name, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _copy_dir(src: Path, dst: Path) -> None:
    shutil.copytree(src, dst, symlinks=True)


def _compiler() -> str:
    return shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc") or ""


# ----------------------------------------------------------------------------- generation
def generate(arm_path, out_root, force: bool = False, write: bool = True, **kw):
    """derive.generate.generate(arm_path, out_root=out_root, force=..., write=..., **kw),
    derived once per run for the same inputs (see the module docstring)."""
    from derive import generate as G
    plain = lambda: G.generate(arm_path, out_root=out_root, force=force, write=write, **kw)  # noqa: E731
    if ROOT is None or not write or set(kw) - set(_GENERATE_KW) or out_root is None:
        return plain()
    from derive.armload import load_arm
    arm_path, out_root = Path(arm_path), Path(out_root)
    opts = {k: kw.get(k) for k in _GENERATE_KW}
    symbolic = bool(opts["symbolic"])
    c_route = opts["c_route"] or "printer"
    formulation = opts["formulation"] or "auto"
    c_scalar = opts["c_scalar"] or "double"
    try:
        arm = load_arm(arm_path, tip=opts["tip"], name=opts["name"], inertia=opts["inertia"])
    except Exception:
        return plain()                                  # the error is generate()'s to raise
    module = G.module_name(arm, symbolic)
    target = out_root / module
    if target.exists() or target.is_symlink():
        return plain()                                  # skip/overwrite rules: not cached
    shown = G.display_path(arm_path, target)            # the arm_file the files record
    fp = G.input_fingerprint(arm, G.options(symbolic, c_route, formulation, c_scalar))
    key = _key("generate", fp, shown, module, [symbolic, c_route, formulation, c_scalar],
               [opts["tip"], opts["name"], opts["inertia"]], _compiler())
    entry = ROOT / "gen" / key
    with _locked(key):
        if not (entry / "result.pickle").is_file():
            res = _derive(G, load_arm, arm, arm_path, shown, entry, module, opts, kw)
            if res is None:
                return plain()
            STATS["generate"] += 1
            _HERE.add(res.files.get("manifest.json"))
        else:
            STATS["generate_hit"] += 1
    res = pickle.loads((entry / "result.pickle").read_bytes())
    out_root.mkdir(parents=True, exist_ok=True)
    _copy_dir(entry / "out" / module, target)
    src, dst = res.pop("source"), arm.source
    fix = lambda s: s.replace(src, dst) if src != dst else s              # noqa: E731
    return dataclasses.replace(res["result"], out_dir=target,
                               notes=[fix(n) for n in res["result"].notes],
                               warnings=tuple(fix(w) for w in res["result"].warnings))


def derived_here(result) -> bool:
    """True when this process ran the generation behind `result` (not another worker)."""
    return result.files.get("manifest.json") in _HERE


def _derive(G, load_arm, arm, arm_path, shown, entry, module, opts, kw):
    """Generate into entry/out (the arm file copied beside it when it lies outside the
    checkout, at the same relative place, so that the files record the same arm_file).
    Returns None when the copy would not be the same input (then the caller runs uncached)."""
    if entry.exists():
        shutil.rmtree(entry)                            # a half-written entry of a failed try
    work = entry / "work"
    out_root = entry / "out"
    src_path = arm_path
    if G.display_path(arm_path, out_root / module) != shown:     # relative to the output
        ups = Path(shown).parts
        k = next((i for i, p in enumerate(ups) if p != ".."), len(ups))
        out_root = work.joinpath(*[f"d{i}" for i in range(k)], "out")
        src_path = Path(os.path.normpath(out_root / module / shown))
        src_path.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(arm_path, src_path)
        try:
            twin = load_arm(src_path, tip=opts["tip"], name=opts["name"], inertia=opts["inertia"])
        except Exception:
            twin = None
        if twin is None or twin.sha256 != arm.sha256 or \
                G.display_path(src_path, out_root / module) != shown:
            shutil.rmtree(entry)
            return None
        source = twin.source
    else:
        source = arm.source
    try:
        res = G.generate(src_path, out_root=out_root, force=True, write=True, **kw)
    except Exception:            # not cached: the caller's own call raises it with its paths
        shutil.rmtree(entry, ignore_errors=True)
        return None
    if out_root != entry / "out":
        (entry / "out").mkdir(parents=True, exist_ok=True)
        os.replace(out_root / module, entry / "out" / module)
    res = dataclasses.replace(res, out_dir=None)
    tmp = entry / "result.pickle.tmp"
    tmp.write_bytes(pickle.dumps({"result": res, "source": source}))
    os.replace(tmp, entry / "result.pickle")
    return res


# ----------------------------------------------------------------------------- C builds
def _digest(paths) -> list:
    return sorted((os.path.basename(str(p)), hashlib.sha256(Path(p).read_bytes()).hexdigest())
                  for p in paths)


def compile_so(cmd: list, inputs, out, cwd=None) -> subprocess.CompletedProcess:
    """Run the compiler command `cmd`, which writes the library `out` from the files
    `inputs` (every source and header it reads), once per run for the same bytes, compiler
    and flags: `out` is a copy of the one build. The command's paths other than `out` and
    the inputs' folders must not matter. A failed compile is not cached."""
    out = Path(out)
    if ROOT is None:
        return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    cc = shutil.which(cmd[0]) or cmd[0]
    names = {str(out): "<out>", **{str(p): f"<{os.path.basename(str(p))}>" for p in inputs}}
    args = [names.get(str(a), a) for a in cmd[1:]]
    key = _key("compile", cc, args, _digest(inputs))
    entry = ROOT / "lib" / key
    out.parent.mkdir(parents=True, exist_ok=True)
    with _locked(key):
        if not (entry / "done.json").is_file():
            entry.mkdir(parents=True, exist_ok=True)
            r = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
            if r.returncode != 0:
                return r
            shutil.copyfile(out, entry / "lib.so")
            (entry / "done.json").write_text(json.dumps([r.stdout, r.stderr]))
            STATS["compile"] += 1
            return r
        STATS["compile_hit"] += 1
    stdout, stderr = json.loads((entry / "done.json").read_text())
    tmp = out.with_name(out.name + ".tmp")
    shutil.copyfile(entry / "lib.so", tmp)
    os.chmod(tmp, 0o755)
    os.replace(tmp, out)
    return subprocess.CompletedProcess(cmd, 0, stdout, stderr)


def cbuild(gen_dir) -> Path:
    """derive.cbuild.build(gen_dir) (the runtime's C backend library in gen_dir/.build/),
    compiled once per run for the same generated sources, compiler and flags; the library
    folder is copied in first, so that cbuild.build finds it up to date and keeps it."""
    from derive import cbuild as CB
    from runtime.clib import BUILD_DIR, c_headers, c_sources
    gen_dir = Path(gen_dir).resolve()
    if ROOT is None or (gen_dir / BUILD_DIR).exists():
        return CB.build(gen_dir)
    module = gen_dir.name
    files = [*c_sources(str(gen_dir), module), *c_headers(str(gen_dir), module),
             gen_dir / "manifest.json"]
    key = _key("cbuild", CB.find_compiler(), CB.C_FLAGS, CB.C_FLOAT_FLAGS, CB.OPT_FLAGS,
               CB.opt_level(), module, _digest(files))
    entry = ROOT / "cbuild" / key
    with _locked(key):
        if not (entry / "done").is_file():
            lib = CB.build(gen_dir)
            if entry.exists():
                shutil.rmtree(entry)
            _copy_dir(gen_dir / BUILD_DIR, entry / BUILD_DIR)
            (entry / "done").write_text(lib.name)
            STATS["compile"] += 1
            return lib
        STATS["compile_hit"] += 1
    _copy_dir(entry / BUILD_DIR, gen_dir / BUILD_DIR)
    return CB.build(gen_dir)            # finds the copied library up to date
