"""Build side of the benchmark: the generated code, derive timing and the C harness builds."""
from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

from bench.common import (ArmSpec, BenchError, HARNESS, ROOT, log, run, summarize,
    tool_version)


# ------------------------------------------------------------------ generated code
def load_generated(module_dir: Path, module: str, tag: str = ""):
    spec = importlib.util.spec_from_file_location(f"bench_gen_{tag}{module}",
                                                  module_dir / f"{module}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def op_counts(module_dir: Path, module: str) -> dict:
    """Per-function op counts (total and by kind), the formulation chosen and the other
    formulation's count, from manifest.json (the generator's machine-readable interface)."""
    try:
        man = json.loads((module_dir / "manifest.json").read_text())
    except (OSError, ValueError) as e:
        raise BenchError(f"{module_dir / 'manifest.json'}: cannot read it: {e}") from None
    out = {}
    for name, fn in man.get("functions", {}).items():
        out[name] = {"total": fn["ops"], **fn["op_breakdown"],
                     "formulation": fn["formulation"]}
        other = {k: v for k, v in fn["alternatives"].items() if k != fn["formulation"]}
        if other:
            out[name]["other_formulation"] = other
    if not out:
        raise BenchError(f"{module_dir / 'manifest.json'} lists no functions")
    return out


def generated_up_to_date(arm_path: Path, module_dir: Path) -> bool | None:
    """Whether the committed files equal a fresh regeneration (what `derive --check` does)."""
    try:
        from derive.generate import compare, generate
        return not compare(generate(arm_path, module_dir.parent, write=False))
    except Exception:  # noqa: BLE001 - informative only
        return None


# ------------------------------------------------------------------ derivation timing
def _stages(line: str) -> dict:
    """`derive: wrote DIR (5 files; load 77 ms, model (closed form) 848 ms, ...)` -> s."""
    m = re.search(r"files; (.*)\)\s*$", line)
    out = {}
    for part in (m.group(1).split(", ") if m else []):
        try:
            name, val, unit = part.rsplit(" ", 2)
        except ValueError:
            continue
        if unit == "ms":
            out[name] = int(val) / 1000.0
    return out


def time_derive(spec: ArmSpec, reps: int, out_root: Path, nochange_reps: int | None = None) -> dict:
    """Cold (fresh process, --force: SymPy import included) and nothing-changed runs of
    `python -m derive`, into out_root; the code of the last cold run stays there."""
    py = sys.executable
    nochange_reps = reps if nochange_reps is None else nochange_reps
    res: dict = {"command_cold": f"python -m derive {spec.cli_text} --force --out <tmp>",
                 "command_nochange": f"python -m derive {spec.cli_text} --out <tmp>"}
    cold, cpu, warm, stages = [], [], [], []
    out_root.mkdir(parents=True, exist_ok=True)
    for _ in range(reps):
        c0 = _children_cpu()
        t = time.perf_counter()
        r = run([py, "-m", "derive", *spec.cli(), "--force", "--out", out_root], cwd=ROOT)
        cold.append(time.perf_counter() - t)
        cpu.append(_children_cpu() - c0)
        line = next((ln for ln in r.stdout.splitlines() if "wrote" in ln), "")
        stages.append(_stages(line))
        res["notes"] = [ln.split("note: ", 1)[1] for ln in r.stdout.splitlines()
                        if "note: " in ln]
    for _ in range(nochange_reps):
        t = time.perf_counter()
        r = run([py, "-m", "derive", *spec.cli(), "--out", out_root], cwd=ROOT)
        warm.append(time.perf_counter() - t)
        if "up to date" not in r.stdout:
            raise BenchError(f"second derive run did not skip: {r.stdout}")
    keys = list(stages[-1]) if stages else []
    res["cold_s"] = summarize(cold)
    res["cold_cpu_s"] = summarize(cpu)
    res["nochange_s"] = summarize(warm) if warm else None
    res["stages_s"] = {k: statistics.median(s.get(k, 0.0) for s in stages) for k in keys}
    return res


def _children_cpu() -> float:
    """user + sys CPU seconds of every finished child process (and the children they
    waited for) so far: a derive run's CPU time is the difference around it, which,
    unlike its wall time, barely moves with load from elsewhere on the machine."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def startup_costs() -> dict:
    """Where a cold run's time goes outside the stages: interpreter start and imports."""
    py = sys.executable
    t = time.perf_counter()
    run([py, "-c", "pass"])
    startup = time.perf_counter() - t
    t = time.perf_counter()
    run([py, "-c", "import sympy, casadi, jinja2"], cwd=ROOT)
    imports = time.perf_counter() - t - startup
    return {"python_startup_s": startup, "imports_sympy_casadi_jinja2_s": max(0.0, imports)}


def time_make_derive(reps: int) -> dict | None:
    """`make derive` itself, with nothing changed (only when generated/ is up to date,
    so that it cannot rewrite the committed files)."""
    if shutil.which("make") is None or not (ROOT / ".venv" / ".installed").exists():
        return None
    out = []
    for _ in range(reps):
        t = time.perf_counter()
        r = subprocess.run(["make", "-s", "derive"], cwd=ROOT, capture_output=True, text=True)
        out.append(time.perf_counter() - t)
        if r.returncode != 0 or "up to date" not in r.stdout:
            return None
    return summarize(out)


def time_gcc_c(c_file: Path, obj: Path, reps: int) -> dict:
    """`gcc -std=c99 -O2 -c` of the generated .c (the object is linked into the -O2
    harness afterwards)."""
    samples = []
    for _ in range(reps):
        t = time.perf_counter()
        run(["gcc", "-std=c99", "-O2", "-c", c_file, "-o", obj])
        samples.append(time.perf_counter() - t)
    return summarize(samples)


# ------------------------------------------------------------------ C builds
# -std=c99 (ISO mode) makes gcc default to -ffp-contract=off: no FMA even with
# -march=native. The third build shows what contraction into FMAs buys (informative; it
# still has to pass the 1e-9 agreement check).
C_OPTS = {"O2": ["-O2"], "O3_native": ["-O3", "-march=native"],
          "O3_native_fma": ["-O3", "-march=native", "-ffp-contract=fast"]}


def build_generated_c(module_dir: Path, module: str, n: int, build: Path,
                      opts: dict = C_OPTS, tag: str = "", objects: dict | None = None) -> dict:
    """The C harness per build; objects: {key: .o of the generated .c already compiled
    with those options} (the -O2 object from the gcc timing), else the .c is compiled."""
    exes = {}
    for key, opt in opts.items():
        exe = build / f"bench_generated_{module}_{tag}{key}"
        arm_unit = (objects or {}).get(key) or module_dir / f"{module}.c"
        cmd = ["gcc", "-std=c99", *opt, "-Wall", "-Wextra", f"-DNJ={n}",
               f"-DARM_PREFIX={module}_", f'-DARM_HEADER="{module}.h"', f"-I{module_dir}",
               f"-I{HARNESS}", HARNESS / "bench_generated.c", HARNESS / "noop.c",
               arm_unit, "-lm", "-o", exe]
        run(cmd)
        exes[tag + key] = {"exe": exe, "flags": " ".join(opt)}
    return exes


def build_casadi_route(spec: ArmSpec, module: str, n: int, build: Path) -> dict:
    """The alternative C route (python -m derive --c-route casadi): CasADi's own C code
    generator behind the same API, so the same harness times it."""
    from derive.generate import generate
    res = generate(spec.path, out_root=build / "casadi_route", force=True, c_route="casadi",
                   tip=spec.tip)
    return build_generated_c(res.out_dir, module, n, build, {"O2": ["-O2"]}, tag="casadi_")


def cmeel_prefix() -> Path | None:
    try:
        import cmeel
        p = Path(cmeel.__file__).resolve().parent.parent / "cmeel.prefix"
        return p if p.is_dir() else None
    except ImportError:
        return None


def eigen_include(prefix: Path) -> Path | None:
    """Eigen's headers: the cmeel-eigen wheel (the `bench` extra, which `make bench`
    installs) or the system's libeigen3-dev. The benchmark never installs anything."""
    for cand in (prefix / "include" / "eigen3", Path("/usr/include/eigen3")):
        if (cand / "Eigen" / "Core").exists():
            return cand
    return None


# No -march=native here: the harness links the wheel's prebuilt libpinocchio_default
# (explicit template instantiations, built for baseline x86-64), and Eigen's alignment
# and vectorisation ABI must match it (with -march=native the harness crashes).
PIN_FLAGS = ["-std=c++17", "-O3", "-DNDEBUG",
             # what the wheel's CMake target pinocchio::pinocchio_default exports
             "-DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION", "-DBOOST_MPL_LIMIT_LIST_SIZE=30",
             "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30", "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS"]


def harness_key(sources) -> tuple[Path, Path, str]:
    """(the pin wheel's cmeel prefix, Eigen's include folder, a 16-hex cache key) for a C++
    harness in bench/harness built against Pinocchio: the key hashes the harness files named
    in `sources`, PIN_FLAGS and the prefix. Raises BenchError without the headers."""
    prefix = cmeel_prefix()
    eig = eigen_include(prefix) if prefix else None
    if prefix is None or eig is None:
        raise BenchError("Pinocchio's C++ headers or Eigen not found (make bench installs them)")
    h = hashlib.sha256()
    for f in sources:
        h.update((HARNESS / f).read_bytes())
    h.update(" ".join(PIN_FLAGS).encode() + str(prefix).encode())
    return prefix, eig, h.hexdigest()[:16]


class PinBuild:
    """The Pinocchio C++ harness: one cached executable for every joint count, or a
    compile running in the background (it takes a minute or two; untimed work overlaps
    it)."""

    def __init__(self, build: Path, pin_version: str, allow_compile: bool):
        self.exe = None
        self.proc = None
        self.reason = ""
        self.flags = " ".join(PIN_FLAGS)
        self.compile_s = None
        prefix = cmeel_prefix()
        if prefix is None or not (prefix / "include" / "pinocchio").is_dir():
            self.reason = "the pin wheel's headers (cmeel.prefix/include/pinocchio) not found"
            return
        eig = eigen_include(prefix)
        if eig is None:
            self.reason = ("Eigen headers not found: `make bench` installs them (the bench "
                           "extra, cmeel-eigen), or install libeigen3-dev")
            return
        h = hashlib.sha256()
        for f in (HARNESS / "bench_pinocchio.cpp", HARNESS / "state.h"):
            h.update(f.read_bytes())
        h.update(" ".join(PIN_FLAGS).encode())
        h.update(f"pin={pin_version} gxx={tool_version(['g++', '-dumpfullversion'])} "
                 f"prefix={prefix}".encode())
        self.target = build / f"bench_pinocchio_{h.hexdigest()[:16]}"
        lib = prefix / "lib"
        self.cmd = ["g++", *PIN_FLAGS, f"-I{prefix / 'include'}", f"-I{eig}",
                    f"-I{HARNESS}", str(HARNESS / "bench_pinocchio.cpp"), "-o",
                    str(self.target) + ".tmp", f"-L{lib}", f"-Wl,-rpath,{lib}",
                    "-lpinocchio_default"]
        if self.target.exists():
            self.exe = self.target
            self.compile_s = 0.0
            return
        if not allow_compile:
            self.reason = ("not cached in the build directory and compiling it takes longer "
                           "than the smoke test may (run `make bench` once, or set "
                           "BENCH_SMOKE_CXX=1)")
            return
        log("compiling the Pinocchio C++ harness in the background (once; cached afterwards)")
        self.t0 = time.perf_counter()
        self.proc = subprocess.Popen(self.cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True)

    def wait(self) -> Path | None:
        if self.proc is not None:
            log("waiting for the Pinocchio C++ harness build")
            out, err = self.proc.communicate()
            self.compile_s = time.perf_counter() - self.t0
            if self.proc.returncode != 0:
                raise BenchError(f"the Pinocchio C++ harness does not compile:\n{err[-4000:]}")
            os.replace(str(self.target) + ".tmp", self.target)
            self.exe = self.target
            self.proc = None
            log(f"Pinocchio C++ harness compiled in {self.compile_s:.0f} s")
        return self.exe


