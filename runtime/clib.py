"""The compiled generated C of an arm: where it lives, what it is built from, and its identity.

`make derive` (derive.cbuild) compiles the generated C of generated/<arm>/ into
generated/<arm>/.build/lib<arm>.so (not committed: a dot folder, ignored by git and by
`--check`; regeneration replaces the whole folder, so a library never outlives its sources).
The runtime only loads it (runtime.cmodel, runtime.cstep) and refuses one that does not
belong to the sources beside it:

* the library carries a build-time unit (`shim_source`, compiled with it) that reports
  the arm, the scalar type and the ABI macros of the headers it was compiled against, the
  sha256 of manifest.json and a digest of every C source and header it was built from;
* `open_library` compares them with the files on disk and raises ModelLoadError (one line)
  on the first difference, so a stale or foreign library is never called.

The shim also has the entry points runtime.cmodel and runtime.cstep call: per function
one without arguments on a buffer in the library and one on a caller's buffer (inputs and
outputs in one array), and the step with one argument (see shim_source).

`c_sources` is the one list of the C files the library is built from (the builder and the
loader's digest both read it).
"""
from __future__ import annotations

import ctypes
import hashlib
import json
import os
import re
import sys

from .errors import ModelLoadError
from .faults import INPUT_LIMIT

BUILD_DIR = ".build"
#: the version of the shim's entry points (shim_source); a library of another is refused
SHIM_VERSION = 2
#: what <module>_step_checked returns, before the step runs, for inputs Python must name
STEP_FAST_PATH_REFUSED = -1

_SUFFIX = ".dylib" if sys.platform == "darwin" else (".dll" if sys.platform == "win32" else ".so")


def library_path(gen_dir: str, module: str) -> str:
    """generated/<arm>/.build/lib<arm>.so (.dylib, .dll)."""
    return os.path.join(gen_dir, BUILD_DIR, f"lib{module}{_SUFFIX}")


def c_sources(gen_dir: str, module: str) -> list[str]:
    """THE list of C files the library is built from, in compile order: the model, then the
    control step when the arm has one (an arm without encoder counts has no <arm>_step.c).
    A hand-written C file the step uses joins this list (one line): its folder becomes an
    include folder and its header (same name, .h) part of the digest by themselves."""
    out = [os.path.join(gen_dir, f"{module}.c")]
    step = os.path.join(gen_dir, f"{module}_step.c")
    if os.path.isfile(step):
        out.append(step)
    return out


def c_include_dirs(gen_dir: str, module: str) -> list[str]:
    """The -I folders of the build: the folders of the sources, in order."""
    out = []
    for p in c_sources(gen_dir, module):
        d = os.path.dirname(os.path.abspath(p))
        if d not in out:
            out.append(d)
    return out


def c_headers(gen_dir: str, module: str) -> list[str]:
    """The headers of the sources (same name, .h), part of the digest."""
    return [p[:-2] + ".h" for p in c_sources(gen_dir, module) if os.path.isfile(p[:-2] + ".h")]


def _sha256(path: str) -> str:
    with open(path, "rb") as fh:
        return hashlib.sha256(fh.read()).hexdigest()


def sources_digest(gen_dir: str, module: str) -> str:
    """sha256 over (name, sha256) of every source and header, and manifest.json."""
    h = hashlib.sha256()
    for p in (*c_sources(gen_dir, module), *c_headers(gen_dir, module),
              os.path.join(gen_dir, "manifest.json")):
        h.update(f"{os.path.basename(p)} {_sha256(p)}\n".encode())
    return h.hexdigest()


def header_identity(gen_dir: str, module: str) -> dict:
    """The ABI macros of <arm>.h (and <arm>_step.h): abi, step_abi, real_is_float,
    arm_sha256, generator_version. Raises ModelLoadError when a macro is missing."""
    P = module.upper()
    out = {}
    for fn, key, pat in ((f"{module}.h", "abi", rf"#define {P}_ABI (0x[0-9a-fA-F]+)UL"),
                         (f"{module}.h", "real_is_float", rf"#define {P}_REAL_IS_FLOAT ([01])"),
                         (f"{module}.h", "arm_sha256", rf'#define {P}_ARM_SHA256 "([0-9a-f]*)"'),
                         (f"{module}.h", "generator_version",
                          rf'#define {P}_GENERATOR_VERSION "([^"]*)"'),
                         (f"{module}_step.h", "step_abi", rf"#define {P}_STEP_ABI (0x[0-9a-fA-F]+)UL")):
        path = os.path.join(gen_dir, fn)
        if fn.endswith("_step.h") and not os.path.isfile(path):
            out[key] = None
            continue
        try:
            with open(path, encoding="utf-8") as fh:
                m = re.search(pat, fh.read())
        except OSError as e:
            raise ModelLoadError(f"{path}: cannot read it ({e.strerror or e})") from None
        if m is None:
            raise ModelLoadError(f"{path}: no {pat.split()[1]} macro (not a generated header)")
        out[key] = int(m.group(1), 16) if key.endswith("abi") else (
            int(m.group(1)) if key == "real_is_float" else m.group(1))
    return out


def shim_source(module: str, arm: str, manifest_sha256: str, digest: str, has_step: bool,
                functions: dict) -> str:
    """The build-time unit compiled into the library (C99, warning-free): the identity
    functions <module>_lib_*; per generated function one buffer <module>_<fn>_io (inputs,
    then outputs) and two entry points, <module>_<fn>_call(void) on that buffer and
    <module>_<fn>_buf(b) on another one laid out alike (runtime.cmodel: a foreign call
    costs about 0.1 us per argument, so none or one instead of one per port); the packed
    steps and <module>_step_checked(args), the step with its input ranges checked."""
    P = module.upper()
    R = f"{P}_REAL"
    lines = [f"/* Build-time shim of lib{module} (derive.cbuild; runtime.clib.shim_source). */",
             f'#include "{module}.h"']
    if has_step:
        lines.append(f'#include "{module}_step.h"')
    fns = [("const char *", "arm", f'"{arm}"'),
           ("unsigned long ", "abi", f"{P}_ABI"),
           ("unsigned long ", "step_abi", f"{P}_STEP_ABI" if has_step else "0UL"),
           ("int ", "real_is_float", f"{P}_REAL_IS_FLOAT"),
           ("int ", "real_size", f"(int)sizeof({R})"),
           ("const char *", "arm_sha256", f"{P}_ARM_SHA256"),
           ("const char *", "generator_version", f"{P}_GENERATOR_VERSION"),
           ("const char *", "manifest_sha256", f'"{manifest_sha256}"'),
           ("const char *", "sources_sha256", f'"{digest}"'),
           ("int ", "shim_version", str(SHIM_VERSION))]
    for ret, name, value in fns:
        lines.append(f"{ret}{module}_lib_{name}(void);")
        lines.append(f"{ret}{module}_lib_{name}(void) {{ return {value}; }}")
    if has_step:
        lines.append(f"size_t {module}_lib_unified_size(void);")
        lines.append(f"size_t {module}_lib_unified_size(void) "
                     f"{{ return sizeof({module}_step_unified); }}")
        # the step with its inputs packed: r = t, X0, Xd0, Xdd0; k = now, counts, edges,
        # prev edges; out = tau, Fe (all bound once from Python: a call without arguments)
        sig = (f"int {module}_step_packed({module}_step_state *s, const {R} *r, "
               f"const long long *k, int use_prev, {R} *out)")
        N = f"{P}_STEP_N"
        lines.append(f"{sig};")
        lines.append(f"{sig}\n{{ return {module}_step(s, r[0], k[0], k + 1, k + 1 + {N}, "
                     f"use_prev ? k + 1 + 2 * {N} : NULL, r + 1, r + 4, r + 7, out, "
                     f"out + {N}); }}")
    if has_step and "impedance_torque_pose" in functions:
        # the pose step packed alike: r = t, X0[12], Xd0[6], Xdd0[6]; out = tau, Fe[6]
        sig = (f"int {module}_step_pose_packed({module}_step_state *s, const {R} *r, "
               f"const long long *k, int use_prev, {R} *out)")
        lines.append(f"#if !defined({P}_STEP_NO_POSE)\n{sig};")
        lines.append(f"{sig}\n{{ return {module}_step_pose(s, r[0], k[0], k + 1, k + 1 + {N}, "
                     f"use_prev ? k + 1 + 2 * {N} : NULL, r + 1, r + 13, r + 19, out, "
                     f"out + {N}); }}\n#endif")
    if has_step:
        # the checked step: one pointer argument (runtime.cstep's StepArgs) instead of five;
        # returns STEP_FAST_PATH_REFUSED before the step runs when t is not finite or a tick
        # or count is outside +-INPUT_LIMIT, so that Python's input checks name the fault
        A = f"{module}_step_args"
        lines.append(f"typedef struct {{ {module}_step_state *s; const {R} *r; "
                     f"const long long *k; {R} *out; int use_prev; int pose; }} {A};")
        lines.append(f"size_t {module}_lib_step_args_size(void);")
        lines.append(f"size_t {module}_lib_step_args_size(void) {{ return sizeof({A}); }}")
        lines.append(f"int {module}_step_checked(const {A} *a);")
        nk = f"(1 + (a->use_prev ? 3 : 2) * {N})"
        call = (f"{module}_step(a->s, a->r[0], a->k[0], a->k + 1, a->k + 1 + {N}, "
                f"a->use_prev ? a->k + 1 + 2 * {N} : NULL, a->r + 1, a->r + 4, a->r + 7, "
                f"a->out, a->out + {N})")
        if "impedance_torque_pose" in functions:
            pose = (f"#if !defined({P}_STEP_NO_POSE)\n    if (a->pose) return {module}_step_pose("
                    f"a->s, a->r[0], a->k[0], a->k + 1, a->k + 1 + {N}, a->use_prev ? "
                    f"a->k + 1 + 2 * {N} : NULL, a->r + 1, a->r + 13, a->r + 19, a->out, "
                    f"a->out + {N});\n#endif\n")
        else:
            pose = ""
        lines.append(f"int {module}_step_checked(const {A} *a)\n{{\n    int i;\n"
                     f"    if (!(a->r[0] - a->r[0] == 0)) return {STEP_FAST_PATH_REFUSED};\n"
                     f"    for (i = 0; i < {nk}; i++)\n"
                     f"        if (a->k[i] < -{INPUT_LIMIT}LL || a->k[i] > {INPUT_LIMIT}LL) "
                     f"return {STEP_FAST_PATH_REFUSED};\n"
                     f"{pose}    return {call};\n}}")
    for name, fn in functions.items():
        nx = sum(i["size"] for i in fn["inputs"])
        ny = sum(o["size"] for o in fn["outputs"])
        ret = "void" if fn["c_returns"] == "void" else "int"
        rtn = "" if ret == "void" else "return "
        io = f"{module}_{name}_io"

        def args(b):
            out, off = [], 0
            for p in (*fn["inputs"], *fn["outputs"]):
                out.append(f"{b} + {off}")
                off += p["size"]
            return ", ".join(out)
        # one buffer: the inputs, then the outputs (one pointer per call from Python);
        # <fn>_io is the buffer of <fn>_call (no argument at all), which one CModule per
        # loaded library owns (runtime.cmodel)
        lines.append(f"extern {R} {io}[{nx + ny}];\n{R} {io}[{nx + ny}];")
        lines.append(f"{ret} {module}_{name}_call(void);")
        lines.append(f"{ret} {module}_{name}_call(void) {{ {rtn}{module}_{name}({args(io)}); }}")
        lines.append(f"{ret} {module}_{name}_buf({R} *b);")
        lines.append(f"{ret} {module}_{name}_buf({R} *b) {{ {rtn}{module}_{name}({args('b')}); }}")
    return "\n".join(lines) + "\n"


def _read_identity(lib, module: str) -> dict:
    out = {}
    for name, restype in (("arm", ctypes.c_char_p), ("abi", ctypes.c_ulong),
                          ("step_abi", ctypes.c_ulong), ("real_is_float", ctypes.c_int),
                          ("real_size", ctypes.c_int), ("arm_sha256", ctypes.c_char_p),
                          ("generator_version", ctypes.c_char_p),
                          ("manifest_sha256", ctypes.c_char_p), ("sources_sha256", ctypes.c_char_p)):
        fn = getattr(lib, f"{module}_lib_{name}")
        fn.restype, fn.argtypes = restype, []
        v = fn()
        out[name] = v.decode() if isinstance(v, bytes) else v
    return out


_VERIFIED: dict = {}      # (library, gen_dir, module) -> (files' stat signature, library)


def _signature(gen_dir: str, module: str, path: str):
    """(mtime_ns, size, inode) of the library and of every file its check reads."""
    out = []
    for p in (path, os.path.join(gen_dir, "manifest.json"), *c_sources(gen_dir, module),
              *c_headers(gen_dir, module)):
        st = os.stat(p)
        out.append((st.st_mtime_ns, st.st_size, st.st_ino))
    return tuple(out)


def open_library(gen_dir: str, module: str, path: str | None = None):
    """ctypes.PyDLL of the arm's library after checking it belongs to the sources in
    gen_dir. Raises FileNotFoundError when there is no library, ModelLoadError (one line,
    naming the library and what differs) when it belongs to other sources. A library
    checked before is returned at once while none of the files the check read has changed
    (mtime, size, inode): every controller with engine="c" opens it."""
    path = os.path.abspath(path or library_path(gen_dir, module))
    if not os.path.isfile(path):
        raise FileNotFoundError(path)
    key = (path, os.path.abspath(gen_dir), module)
    try:
        sig = _signature(gen_dir, module, path)
    except OSError:
        sig = None
    hit = _VERIFIED.get(key)
    if hit is not None and sig is not None and hit[0] == sig:
        return hit[1]
    lib = _open_checked(gen_dir, module, path)
    if sig is not None:
        _VERIFIED[key] = (sig, lib)
    return lib


def _open_checked(gen_dir: str, module: str, path: str):
    rebuild = f"rebuild it with `make derive` (or python -m derive.cbuild {gen_dir})"
    try:
        with open(os.path.join(gen_dir, "manifest.json"), "rb") as fh:
            man_bytes = fh.read()
        man = json.loads(man_bytes)
    except (OSError, ValueError) as e:
        raise ModelLoadError(f"{gen_dir}/manifest.json: cannot read it ({e})") from None
    arm = man.get("arm", module)
    want_float = 1 if man.get("c_scalar", man.get("options", {}).get("c_scalar")) == "float" else 0
    hdr = header_identity(gen_dir, module)
    try:
        # PyDLL: the calls are sub-microsecond and never block, so they keep the GIL
        lib = ctypes.PyDLL(path)
    except OSError as e:
        raise ModelLoadError(f"{path}: cannot load it ({e}); {rebuild}") from None
    try:
        got = _read_identity(lib, module)
    except AttributeError:
        raise ModelLoadError(f"{path}: not a library of arm {arm!r} (no {module}_lib_* "
                             f"identity); {rebuild}") from None
    try:
        shim = getattr(lib, f"{module}_lib_shim_version")
        shim.restype, shim.argtypes = ctypes.c_int, []
        shim = shim()
    except AttributeError:
        shim = 1
    if shim != SHIM_VERSION:
        raise ModelLoadError(f"{path}: refused, built by another runtime version (shim "
                             f"version {shim} in the library, {SHIM_VERSION} here); {rebuild}")
    checks = (
        ("arm", got["arm"], arm, "built for another arm"),
        ("scalar type", "float" if got["real_is_float"] else "double",
         "float" if want_float else "double", "built for another scalar type"),
        ("real size", got["real_size"], 4 if want_float else 8, "built for another scalar type"),
        (f"{module.upper()}_ABI", hex(got["abi"]), hex(hdr["abi"]),
         "built for another generation (ABI macro)"),
        (f"{module.upper()}_STEP_ABI", hex(got["step_abi"]), hex(hdr["step_abi"] or 0),
         "built for another generation (step ABI macro)"),
        ("arm file sha256", got["arm_sha256"], hdr["arm_sha256"], "built from another arm file"),
        ("generator version", got["generator_version"], hdr["generator_version"],
         "built by another generator version"),
        ("manifest sha256", got["manifest_sha256"], hashlib.sha256(man_bytes).hexdigest(),
         "stale: manifest.json changed since it was built"),
        ("sources sha256", got["sources_sha256"], sources_digest(gen_dir, module),
         "stale: the C sources changed since it was built"),
    )
    for what, have, want, why in checks:
        if have != want:
            raise ModelLoadError(f"{path}: refused, {why} ({what} {str(have)[:16]} in the "
                                 f"library, {str(want)[:16]} in {gen_dir}); {rebuild}")
    return lib
