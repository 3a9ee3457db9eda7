"""Benchmarks against peers (issues 6 and 9): `make bench` runs this script.

    python bench/run.py                 # full run: writes bench/results.md, results.json, scaling.png
    python bench/run.py --smoke --out D # tiny counts, default arm and n = 1..2 (used by make test)

One run measures, side by side and from the same inputs:

* per arm -- tachi_dd3 (arms/tachi_dd3.toml), the UR5 and the Panda (from their URDFs in
  tests/data/robots/) -- eq. 8 and the other benchmarked functions: the generated C at -O2
  and -O3 -march=native against Pinocchio C++, the generated Python against Pinocchio from
  Python, a CasADi Function of the same SX graphs and (where the closed form is tried)
  SymPy lambdify; the eq. 8 op count, the cold derive time, the generated .c size and its
  `gcc -std=c99 -O2 -c` time. For the UR5 and the Panda, Pinocchio loads the ORIGINAL URDF
  (`buildModelFromUrdf`; the Panda reduced with its fingers locked at 0);
* a scaling table over random general-geometry arms, n = 1..12 (fixed seeds): cold derive,
  eq. 8 ops, .c size, C ns per call of eq. 8 beside Pinocchio C++ on the URDF the generator
  exports; drawn in scaling.png;
* the targets of issue 9 (and those of issue 6 that still apply) with pass / miss.

Order of work, so that nothing timed overlaps anything else this script starts:

A. derive timing (fresh processes `python -m derive ... --force --out TMP`; the code that is
   benchmarked is the output of the last cold run) and `gcc -O2 -c` timing, per arm and per
   random arm;
B. the Pinocchio C++ harness build starts in the background if it is not cached (ONE build
   for every arm: the joint count is read at run time); meanwhile the C harnesses are built
   and every implementation is CHECKED against the generated Python at every state to 1e-9
   (|peer - ours| <= 1e-9 max(1, |ours|)); the run stops with exit code 1 if one disagrees;
C. timing: C per call in ns (cycling through a ring of states, outputs summed into a sink),
   Python per call in us from Python floats; repeats interleaved between implementations;
D. the scaling table's C and Pinocchio C++ timing (eq. 8 only, fewer calls);
E. results.json, results.md and scaling.png.

Nothing here asserts a timing; tests/test_bench_smoke.py runs `--smoke` so the script
cannot rot.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import gc
import hashlib
import importlib.util
import json
import math
import os
import platform
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / "bench"
HARNESS = BENCH / "harness"
sys.path.insert(0, str(ROOT))
sys.path.insert(1, str(ROOT / "tests"))  # codegen_reference: the SymPy code-generation check

import numpy as np  # noqa: E402

TOL = 1e-9
SEED = 20240601
SCALING_SEED = 9000          # random arm of n joints: np.random.default_rng(SCALING_SEED + n)
TAU = "impedance_torque_cartesian"
# the functions of the C table (bench_generated.c), in output order; the Pinocchio
# harness has the same ones, less the cylindrical eq. 8, in the same order
C_FUNCS = ["impedance_torque_cartesian", "inertia", "fk_cartesian", "jacobian_cartesian",
           "jdot_qd_cartesian", "force_estimate_cartesian", "forward_dynamics_cartesian",
           "impedance_torque_cylindrical"]
PIN_FUNCS = C_FUNCS[:7]
LABELS = {
    "impedance_torque_cartesian": "eq. 8 torque Ta (cartesian)",
    "inertia": "I(q)",
    "fk_cartesian": "forward kinematics L(q)",
    "jacobian_cartesian": "Jacobian J(q)",
    "jdot_qd_cartesian": "Jdot*qd",
    "force_estimate_cartesian": "force estimate Fe (+ status)",
    "forward_dynamics_cartesian": "forward dynamics qdd (with Fe)",
    "impedance_torque_cylindrical": "eq. 8 torque Ta (cylindrical)",
}
# issue 6, default arm
TARGETS6 = {"tau_c_ns": 50.0, "tau_c_ratio": 12.0, "tau_py_us": 4.0, "tau_py_ratio": 2.5,
            "tau_ops": 450, "derive_cold_s": 5.0, "derive_nochange_s": 0.5}
# issue 9, per arm: eq. 8 C / Pinocchio C++ ratio (at -O2) and op count, Python /
# Pinocchio-Python ratio, cold derive, generated .c size (KB = 1024 bytes) and gcc -O2 -c
TARGETS9 = {
    "tachi_dd3": {"c_ratio": 16.0, "ops": 259, "py_ratio": 4.5, "derive_s": 1.0},
    "ur5": {"c_ratio": 12.0, "ops": 800, "py_ratio": 1.5, "derive_s": 3.0, "c_kb": 150,
            "gcc_s": 5.0},
    "panda": {"c_ratio": 10.0, "ops": 1300, "py_ratio": 1.0, "derive_s": 5.0, "c_kb": 200,
              "gcc_s": 5.0},
}
TARGET9_RANDOM7_DERIVE_S = 5.0


@dataclass
class ArmSpec:
    key: str                 # label in the report (and the generated module's name)
    path: Path               # arm file or URDF
    tip: str | None = None   # URDF tip link
    what: str = ""

    def cli(self) -> list[str]:
        return [str(self.path)] + (["--tip", self.tip] if self.tip else [])

    @property
    def rel(self) -> str:
        try:
            return str(self.path.relative_to(ROOT))
        except ValueError:
            return str(self.path)

    @property
    def cli_text(self) -> str:
        return self.rel + (f" --tip {self.tip}" if self.tip else "")


SPECS = {
    "tachi_dd3": ArmSpec("tachi_dd3", ROOT / "arms" / "tachi_dd3.toml", None,
                         "the paper's 3-joint direct-drive arm (default arm)"),
    "ur5": ArmSpec("ur5", ROOT / "tests" / "data" / "robots" / "ur5_robot.urdf", "tool0",
                   "Universal Robots UR5, 6 joints"),
    "panda": ArmSpec("panda", ROOT / "tests" / "data" / "robots" / "panda.urdf",
                     "panda_hand_tcp", "Franka Emika Panda, 7 joints, fingers locked at 0"),
}


class BenchError(RuntimeError):
    pass


def log(msg: str) -> None:
    print(f"bench: {msg}", flush=True)


def run(cmd, **kw) -> subprocess.CompletedProcess:
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    if r.returncode != 0:
        raise BenchError(f"command failed ({r.returncode}): {' '.join(map(str, cmd))}\n"
                         f"{r.stdout[-3000:]}\n{r.stderr[-3000:]}")
    return r


# ------------------------------------------------------------------ environment
def machine_info() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    info = {"cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(),
            "machine": platform.machine()}
    try:
        info["loadavg_at_start"] = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        pass
    return info


def tool_version(cmd) -> str:
    try:
        return subprocess.run(cmd, capture_output=True, text=True).stdout.strip().splitlines()[0]
    except (OSError, IndexError):
        return "not found"


def versions(pin_mod) -> dict:
    import casadi
    import sympy
    return {"python": platform.python_version(), "gcc": tool_version(["gcc", "-dumpfullversion"]),
            "g++": tool_version(["g++", "-dumpfullversion"]), "casadi": casadi.__version__,
            "sympy": sympy.__version__, "numpy": np.__version__,
            "pinocchio": getattr(pin_mod, "__version__", "not installed") if pin_mod else
            "not installed"}


def git_info() -> dict:
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                              capture_output=True, text=True).stdout.strip()
        # only what is measured: the generator, its templates, the arms and generated code
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "derive", "generated",
                                "templates", "arms", "tests/data/robots"],
                               cwd=ROOT, capture_output=True, text=True).stdout.strip()
        return {"commit": head, "dirty": bool(dirty)}
    except OSError:
        return {}


# ------------------------------------------------------------------ statistics
def summarize(samples: list[float]) -> dict:
    """Median, range and quartiles; the samples themselves are kept in run order, so that
    two implementations timed in alternation can be compared pair by pair (ratio())."""
    s = sorted(samples)
    q1, _, q3 = statistics.quantiles(s, n=4, method="inclusive") if len(s) >= 2 else (s[0], s[0], s[0])
    return {"median": statistics.median(s), "min": s[0], "max": s[-1], "q1": q1, "q3": q3,
            "n": len(s), "samples": list(samples)}


# ------------------------------------------------------------------ inputs
def spd(rng, lo, hi, off):
    """A random symmetric positive definite 3x3 (row-major flat): diagonal in [lo, hi]
    plus a small symmetric coupling."""
    d = rng.uniform(lo, hi, 3)
    A = rng.uniform(-1.0, 1.0, (3, 3))
    S = np.diag(d) + off * (A @ A.T) / 3.0 * lo
    return S.reshape(-1)


def make_states(arm, gen, nstates: int) -> np.ndarray:
    """Random states (the layout of bench/harness/state.h), row per state."""
    n = arm.n
    rng = np.random.default_rng(SEED)
    lim = np.array([j.torque_limit for j in arm.joints])
    rows = []
    for _ in range(nstates):
        q = rng.uniform(-math.pi, math.pi, n)
        qd = rng.uniform(-2.0, 2.0, n)
        qd = np.where(np.abs(qd) < 1e-3, 1e-3, qd)      # keep clear of sgn(0)
        qdd = rng.uniform(-5.0, 5.0, n)
        L = np.array(gen.fk_cartesian([float(x) for x in q]))
        X0 = L + rng.normal(0.0, 0.05, 3)
        Xd0 = rng.uniform(-0.5, 0.5, 3)
        Xdd0 = rng.uniform(-2.0, 2.0, 3)
        M = spd(rng, 1.0, 5.0, 0.3)
        B = spd(rng, 20.0, 80.0, 0.3)
        K = spd(rng, 200.0, 2000.0, 0.3)
        tau = rng.uniform(-0.5, 0.5, n) * lim
        Fe = rng.uniform(-20.0, 20.0, 3)
        rows.append(np.concatenate([q, qd, qdd, X0, Xd0, Xdd0, M, B, K, tau, Fe]))
    return np.ascontiguousarray(np.array(rows, dtype="<f8"))


class State:
    """Named views of one state row, as Python floats (lists: the generated Python is
    called with floats only; an int in M, B or K would slow it down 2x) and numpy arrays."""

    def __init__(self, row: np.ndarray, n: int):
        o = 0
        self.np = {}
        for name, size in (("q", n), ("qd", n), ("qdd", n), ("X0", 3), ("Xd0", 3),
                           ("Xdd0", 3), ("M", 9), ("B", 9), ("K", 9), ("tau", n), ("Fe", 3)):
            self.np[name] = np.array(row[o:o + size], dtype=float)
            o += size
        self.py = {k: [float(x) for x in v] for k, v in self.np.items()}
        for k in ("M", "B", "K"):
            self.np[k + "m"] = self.np[k].reshape(3, 3)


ARGS = {
    "impedance_torque_cartesian": ("q", "qd", "qdd", "X0", "Xd0", "Xdd0", "M", "B", "K"),
    "impedance_torque_cylindrical": ("q", "qd", "qdd", "X0", "Xd0", "Xdd0", "M", "B", "K"),
    "inertia": ("q",), "fk_cartesian": ("q",), "jacobian_cartesian": ("q",),
    "jdot_qd_cartesian": ("q", "qd"), "force_estimate_cartesian": ("q", "qd", "qdd", "tau"),
    "forward_dynamics_cartesian": ("q", "qd", "tau", "Fe"),
}


def flat(x) -> list:
    """Output of any implementation -> flat list of floats (Fe and status concatenated)."""
    if isinstance(x, tuple):
        return [v for part in x for v in flat(part)]
    if hasattr(x, "full"):                       # casadi DM
        return [float(v) for v in np.asarray(x.full()).reshape(-1)]
    if isinstance(x, np.ndarray):
        return [float(v) for v in x.reshape(-1)]
    return [float(v) for v in x]


# ------------------------------------------------------------------ agreement
def compare(name: str, impl: str, ours, theirs) -> dict:
    a = np.asarray(ours, dtype=float)
    b = np.asarray(theirs, dtype=float)
    if a.shape != b.shape:
        raise BenchError(f"{impl} {name}: output shape {b.shape} != ours {a.shape}")
    err = np.abs(a - b)
    scaled = err / np.maximum(1.0, np.abs(a))
    worst = float(scaled.max()) if scaled.size else 0.0
    res = {"states": int(a.shape[0]), "max_abs": float(err.max()) if err.size else 0.0,
           "max_scaled": worst, "ok": bool(np.all(np.isfinite(b)) and worst <= TOL)}
    if not res["ok"]:
        i = np.unravel_index(int(np.argmax(scaled)), scaled.shape)
        raise BenchError(f"AGREEMENT FAILED: {impl} {name} differs from the generated code by "
                         f"{worst:.3e} (> {TOL:g}, scaled) at state {i[0]}, output {i[1]}: "
                         f"ours {a[i]!r}, {impl} {b[i]!r}")
    return res


# ------------------------------------------------------------------ generated code
def load_generated(module_dir: Path, module: str, tag: str = ""):
    spec = importlib.util.spec_from_file_location(f"bench_gen_{tag}{module}",
                                                  module_dir / f"{module}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


OPS_RE = re.compile(r"^#\s+(\w+)\s+(\d+) ops \((\d+) add, (\d+) mul, (\d+) div, (\d+) trig, "
                    r"(\d+) sqrt, (\d+) other\)(?:, (closed|recursive)"
                    r"(?: \((closed|recursive): (\d+)\))?)?", re.M)


def op_counts(module_dir: Path, module: str) -> dict:
    """Per-function op counts (and the formulation chosen, with the other one's count) from
    the generated module's header comment, checked against manifest.json's totals."""
    text = (module_dir / f"{module}.py").read_text()
    out = {}
    for m in OPS_RE.finditer(text):
        g = m.groups()
        total, *parts = map(int, g[1:8])
        out[g[0]] = dict(zip(("total", "add", "mul", "div", "trig", "sqrt", "other"),
                             [total, *parts]))
        if g[8]:
            out[g[0]]["formulation"] = g[8]
        if g[9]:
            out[g[0]]["other_formulation"] = {g[9]: int(g[10])}
    try:
        man = json.loads((module_dir / "manifest.json").read_text())
        for k, v in man.get("ops", {}).items():
            if k in out and out[k]["total"] != v:
                raise BenchError(f"op count of {k}: header says {out[k]['total']}, "
                                 f"manifest.json {v}")
    except (OSError, ValueError):
        pass
    if not out:
        raise BenchError(f"no op counts found in the header of {module}.py")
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


def eigen_include(prefix: Path, allow_install: bool) -> Path | None:
    for cand in (prefix / "include" / "eigen3", Path("/usr/include/eigen3")):
        if (cand / "Eigen" / "Core").exists():
            return cand
    if allow_install:
        # the `pin` wheel ships Pinocchio's headers but not Eigen's: bring the cmeel
        # distribution of Eigen (headers only) into the same environment
        log("Eigen headers missing: installing cmeel-eigen (headers) with pip")
        subprocess.run([sys.executable, "-m", "pip", "install", "-q",
                        "--disable-pip-version-check", "cmeel-eigen"], check=False)
        cand = prefix / "include" / "eigen3"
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


class PinBuild:
    """The Pinocchio C++ harness: one cached executable for every joint count, or a
    compile running in the background (it takes a minute or two; untimed work overlaps
    it)."""

    def __init__(self, build: Path, pin_version: str, allow_compile: bool,
                 allow_install: bool):
        self.exe = None
        self.proc = None
        self.reason = ""
        self.flags = " ".join(PIN_FLAGS)
        self.compile_s = None
        prefix = cmeel_prefix()
        if prefix is None or not (prefix / "include" / "pinocchio").is_dir():
            self.reason = "the pin wheel's headers (cmeel.prefix/include/pinocchio) not found"
            return
        eig = eigen_include(prefix, allow_install)
        if eig is None:
            self.reason = ("Eigen headers not found (install cmeel-eigen, or libeigen3-dev)")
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


# ------------------------------------------------------------------ Pinocchio models
def pin_model(pin, spec: ArmSpec | None, arm, code_dir: Path, module: str):
    """The pinocchio.Model of an arm, with the frame of its tool point.

    A URDF arm: `buildModelFromUrdf` of the ORIGINAL URDF, reduced (`buildReducedModel`)
    with every joint off the chain locked at 0 (the Panda's fingers), frame = the tip link.
    An arm file: `buildModelFromUrdf` of the URDF the generator exported, frame
    `end_effector`. Either way: armature = the arm's rotor inertia, gravity = the arm's."""
    if spec is not None and spec.tip is not None:
        full = pin.buildModelFromUrdf(str(spec.path))
        chain = list(arm.raw["provenance"]["urdf_import"]["joint_names"].values())
        lock = [i for i in range(1, full.njoints) if full.names[i] not in chain]
        locked = [full.names[i] for i in lock]
        model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
        names = [model.names[i] for i in range(1, model.njoints)]
        if names != chain:
            raise BenchError(f"{spec.rel}: Pinocchio's joints {names} != the chain {chain}")
        frame = spec.tip
        desc = (f"`pin.buildModelFromUrdf('{spec.rel}')`"
                + (f" + `buildReducedModel` locking {', '.join(locked)} at 0" if locked else "")
                + f", frame `{frame}`")
    else:
        urdf = code_dir / f"{module}.urdf"
        model = pin.buildModelFromUrdf(str(urdf))
        frame = "end_effector"
        desc = f"`pin.buildModelFromUrdf` of the exported `{module}.urdf`, frame `{frame}`"
    if model.nq != arm.n or model.nv != arm.n:
        raise BenchError(f"{module}: Pinocchio model has nq={model.nq}, nv={model.nv}, "
                         f"the arm {arm.n} joints (continuous joints are not supported here)")
    model.armature = np.array([float(j.rotor_inertia) for j in arm.joints])
    model.gravity.linear = np.array([float(x) for x in arm.gravity])
    fid = model.getFrameId(frame)
    if fid >= model.nframes:
        raise BenchError(f"{module}: no frame {frame!r} in the Pinocchio model")
    return model, fid, desc + "; armature = rotor inertia, gravity from the arm, friction " \
                              "added by hand from the arm's Dv and Cr"


def pin_model_text(pin, model, arm, fid) -> str:
    """A pinocchio.Model, dumped joint by joint for bench_pinocchio.cpp."""
    def se3(M):
        return " ".join(repr(float(x)) for x in np.asarray(M.rotation).reshape(-1)) + " " + \
            " ".join(repr(float(x)) for x in np.asarray(M.translation))
    lines = [str(model.njoints - 1)]
    for j in range(1, model.njoints):
        jm = model.joints[j]
        short = jm.shortname()
        if short in ("JointModelRX", "JointModelRY", "JointModelRZ"):
            typ, axis = short[-2:], (0.0, 0.0, 0.0)
        elif short == "JointModelRevoluteUnaligned":
            typ, axis = "RU", tuple(float(x) for x in jm.extract().axis)
        else:
            raise BenchError(f"joint {model.names[j]}: {short} not supported by the harness")
        Y = model.inertias[j]
        lines.append(" ".join([model.names[j], typ, str(model.parents[j]),
                               *(repr(a) for a in axis), se3(model.jointPlacements[j]),
                               repr(float(Y.mass)),
                               *(repr(float(x)) for x in np.asarray(Y.lever)),
                               *(repr(float(x)) for x in np.asarray(Y.inertia).reshape(-1))]))
    fr = model.frames[fid]
    lines.append(f"{fr.name} {fr.parentJoint} {se3(fr.placement)}")
    lines.append(" ".join(repr(float(x)) for x in np.asarray(model.gravity.linear)))
    lines.append(" ".join(repr(float(x)) for x in model.armature))
    lines.append(" ".join(repr(float(j.viscous_friction)) for j in arm.joints))
    lines.append(" ".join(repr(float(j.coulomb_friction)) for j in arm.joints))
    lines.append(f"{float(arm.manipulability_threshold)!r} {float(arm.damping_max)!r} "
                 f"{arm.coulomb_model} {float(arm.tanh_velocity)!r}")
    return "\n".join(lines) + "\n"


def read_check(path: Path, funcs: list, sizes: dict, nstates: int) -> dict:
    data = np.fromfile(path, dtype="<f8")
    out, o = {}, 0
    for f in funcs:
        k = sizes[f] * nstates
        out[f] = data[o:o + k].reshape(nstates, sizes[f])
        o += k
    if o != data.size:
        raise BenchError(f"{path}: {data.size} doubles, expected {o}")
    return out


def parse_time_output(text: str) -> dict:
    res: dict = {}
    for line in text.splitlines():
        name, _, val = line.split()
        if name == "sink":
            continue
        res.setdefault(name, []).append(float(val))
    return res


# ------------------------------------------------------------------ Python peers
class PinPython:
    """Pinocchio from Python, composing the same functions as bench_pinocchio.cpp."""

    def __init__(self, pin, model, arm, fid):
        self.pin, self.model, self.fid = pin, model, fid
        self.data = model.createData()
        self.Dv = np.array([float(j.viscous_friction) for j in arm.joints])
        self.Cr = np.array([float(j.coulomb_friction) for j in arm.joints])
        self.zero = np.zeros(model.nv)
        self.w0, self.lmax = float(arm.manipulability_threshold), float(arm.damping_max)
        self.LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        self.vt = float(arm.tanh_velocity) if arm.coulomb_model == "tanh" else None

    def friction(self, qd):
        """Dv qd + Cr sgn(qd), or the smooth Cr tanh(qd / tanh_velocity)."""
        c = np.tanh(qd / self.vt) if self.vt else np.sign(qd)
        return self.Dv * qd + self.Cr * c

    def impedance_torque_cartesian(self, q, qd, qdd, X0, Xd0, Xdd0, M, B, K):
        pin, m, d, fid = self.pin, self.model, self.data, self.fid
        tau = pin.rnea(m, d, q, qd, qdd) + self.friction(qd)
        pin.forwardKinematics(m, d, q, qd, self.zero)
        pin.updateFramePlacement(m, d, fid)
        L = d.oMf[fid].translation
        a = pin.getFrameClassicalAcceleration(m, d, fid, self.LWA).linear
        J = pin.computeFrameJacobian(m, d, q, fid, self.LWA)[:3]
        f = M @ (J @ qdd + a - Xdd0) + B @ (J @ qd - Xd0) + K @ (L - X0)
        return tau - J.T @ f

    def inertia(self, q):
        Mq = self.pin.crba(self.model, self.data, q)
        return np.triu(Mq) + np.triu(Mq, 1).T

    def fk_cartesian(self, q):
        self.pin.forwardKinematics(self.model, self.data, q)
        self.pin.updateFramePlacement(self.model, self.data, self.fid)
        return self.data.oMf[self.fid].translation

    def jacobian_cartesian(self, q):
        return self.pin.computeFrameJacobian(self.model, self.data, q, self.fid, self.LWA)[:3]

    def jdot_qd_cartesian(self, q, qd):
        self.pin.forwardKinematics(self.model, self.data, q, qd, self.zero)
        return self.pin.getFrameClassicalAcceleration(self.model, self.data, self.fid,
                                                      self.LWA).linear

    def force_estimate_cartesian(self, q, qd, qdd, tau):
        pin, m, d = self.pin, self.model, self.data
        text = pin.rnea(m, d, q, qd, qdd) + self.friction(qd) - tau
        J = pin.computeFrameJacobian(m, d, q, self.fid, self.LWA)[:3]
        # the generated code's definition: damped least squares on J J^T, or on J^T J for
        # fewer than 3 joints (README, "Force estimate near singularities")
        A = J @ J.T if m.nv >= 3 else J.T @ J
        w = math.sqrt(max(np.linalg.det(A), 0.0))
        g = max(0.0, 1.0 - w / self.w0)
        Ad = A + (self.lmax ** 2 * g * g) * np.eye(A.shape[0])
        Fe = np.linalg.solve(Ad, J @ text) if m.nv >= 3 else J @ np.linalg.solve(Ad, text)
        return Fe, [1.0 if w < self.w0 else 0.0, w]

    def forward_dynamics_cartesian(self, q, qd, tau, Fe):
        pin, m, d = self.pin, self.model, self.data
        J = pin.computeFrameJacobian(m, d, q, self.fid, self.LWA)[:3]
        u = tau + J.T @ Fe - self.friction(qd)
        return pin.aba(m, d, q, qd, u)

    @staticmethod
    def args(fn: str, s: State) -> tuple:
        names = ARGS[fn]
        return tuple(s.np[k + "m"] if k in ("M", "B", "K") else s.np[k] for k in names)


def casadi_functions(arm, ops: dict) -> tuple[dict, float, dict]:
    """CasADi Functions of the same SX expressions the generator lowers: per function,
    from the formulation the generated header names (closed form or recursive)."""
    import casadi as ca

    from derive.expressions import ExpressionSet
    t = time.perf_counter()
    want = {f: ops.get(f, {}).get("formulation", "closed") for f in C_FUNCS}
    fns = {}
    for form in sorted(set(want.values())):
        for gf in ExpressionSet(arm, form).functions():
            if want.get(gf.name) == form:
                fns[gf.name] = ca.Function(gf.name, gf.sx_in, gf.sx_out)
    return fns, time.perf_counter() - t, want


def _sympy_parts_from_reference(model):
    """SymPy expressions of I, c, g, friction, L, J, Jdot*qd from codegen_reference (the
    test suite's independent SymPy model: Coriolis and derivatives by SymPy
    differentiation), or None when that module is not there."""
    try:
        from codegen_reference import Reference
    except ImportError:
        return None
    ref = Reference(model)
    sp_ = ref.spaces["cartesian"]
    n = model.n
    return {"q": ref.q, "qd": ref.qd, "qdd": ref.qdd,
            "I": [[ref.I[a, b] for b in range(n)] for a in range(n)],
            "c": list(ref.c), "g": list(ref.g), "viscous": list(ref.viscous_expr),
            "coulomb": list(ref.coulomb_expr), "L": list(sp_["L"]),
            "J": [[sp_["J"][r, k] for k in range(n)] for r in range(3)],
            "a": list(sp_["Jdqd"]),
            "source": "codegen_reference.Reference: SymPy expressions, Coriolis and "
                      "derivatives by SymPy differentiation"}


def _sympy_parts_from_model(model):
    """The same from the exact polynomial model through TrigRing.to_sympy."""
    import sympy as sp
    R, n = model.ring, model.n
    q, qd, qdd = sp.symbols(f"q0:{n}"), sp.symbols(f"qd0:{n}"), sp.symbols(f"qdd0:{n}")
    syms = R.sympy_symbols(q, qd, qdd)

    def S(p):
        return R.to_sympy(R.reduce(p), syms)
    pe = model.kin.ee
    Jp = [[R.diff_q(pe[r], k) for k in range(n)] for r in range(3)]
    Jdp = [[R.reduce(sum((R.diff_q(Jp[r][k], l) * R.qd[l] for l in range(n)), R.R(0)))
            for k in range(n)] for r in range(3)]
    adp = [R.reduce(sum((Jdp[r][k] * R.qd[k] for k in range(n)), R.R(0))) for r in range(3)]
    Dv, Cr = [S(x) for x in model.Dv], [S(x) for x in model.Cr]
    return {"q": q, "qd": qd, "qdd": qdd,
            "I": [[S(model.I[a][b]) for b in range(n)] for a in range(n)],
            "c": [S(x) for x in model.coriolis], "g": [S(x) for x in model.gravity],
            "viscous": [Dv[i] * qd[i] for i in range(n)],
            "coulomb": [Cr[i] * sp.sign(qd[i]) for i in range(n)],
            "L": [S(x) for x in pe], "J": [[S(x) for x in row] for row in Jp],
            "a": [S(x) for x in adp],
            "source": "derive.dynamics Model via TrigRing.to_sympy"}


def sympy_functions(arm) -> tuple[dict, str, float]:
    """SymPy lambdify (math module, cse=True) of eq. 8 and of its parts, scalar in and
    out like the generated Python. The SymPy expressions come from codegen_reference
    when it exists (else from the polynomial model); eq. 8 is composed in the same
    factored form as the generator's:
        Ta = I qdd + Dv qd + c + g + Cr sgn(qd) - J^T [M (J qdd + Jdot qd - Xdd0) + B (J qd - Xd0) + K (L - X0)]
    """
    import sympy as sp

    from derive.dynamics import derive_model
    t = time.perf_counter()
    model = derive_model(arm)
    n = model.n
    parts = _sympy_parts_from_reference(model) or _sympy_parts_from_model(model)
    q, qd, qdd = parts["q"], parts["qd"], parts["qdd"]
    I, J, L, a = parts["I"], parts["J"], parts["L"], parts["a"]
    X0, Xd0, Xdd0 = sp.symbols("X0_0:3"), sp.symbols("Xd0_0:3"), sp.symbols("Xdd0_0:3")
    Mf, Bf, Kf = sp.symbols("M0:9"), sp.symbols("B0:9"), sp.symbols("K0:9")
    tau_id = [sum(I[i][j] * qdd[j] for j in range(n)) + parts["c"][i] + parts["g"][i]
              + parts["viscous"][i] + parts["coulomb"][i] for i in range(n)]
    Xdd = [sum(J[r][k] * qdd[k] for k in range(n)) + a[r] for r in range(3)]
    Xd = [sum(J[r][k] * qd[k] for k in range(n)) for r in range(3)]
    f = [sum(Mf[3 * r + c] * (Xdd[c] - Xdd0[c]) + Bf[3 * r + c] * (Xd[c] - Xd0[c])
             + Kf[3 * r + c] * (L[c] - X0[c]) for c in range(3)) for r in range(3)]
    tau = [tau_id[i] - sum(J[r][i] * f[r] for r in range(3)) for i in range(n)]

    def lam(args, exprs):
        return sp.lambdify([list(x) for x in args], list(exprs), modules="math", cse=True)
    fns = {
        "impedance_torque_cartesian": lam((q, qd, qdd, X0, Xd0, Xdd0, Mf, Bf, Kf), tau),
        "inertia": lam((q,), [x for row in I for x in row]),
        "fk_cartesian": lam((q,), L),
        "jacobian_cartesian": lam((q,), [x for row in J for x in row]),
        "jdot_qd_cartesian": lam((q, qd), a),
    }
    return fns, parts["source"], time.perf_counter() - t


# ------------------------------------------------------------------ Python timing
def time_python(fn, arglist: list, calls: int, repeats: int) -> list[float]:
    """Per-call time in us of fn(*args), cycling through arglist; `repeats` samples."""
    laps = max(1, calls // len(arglist))
    samples = []
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for a in arglist[:64]:
            fn(*a)
        for _ in range(repeats):
            t = time.perf_counter()
            for _ in range(laps):
                for a in arglist:
                    fn(*a)
            samples.append((time.perf_counter() - t) / (laps * len(arglist)) * 1e6)
    finally:
        if gc_was:
            gc.enable()
    return samples


def _noop(*args):
    return args


# ------------------------------------------------------------------ the control step hook
def control_step_hook() -> dict:
    """The whole control step is measured by bench/runtime_step.py (run right after this
    script by `make bench`, same machine): its C step (generated/<arm>/<arm>_step.c, built
    from templates/runtime) and its Python step, beside a Pinocchio-based Python step.
    This reports the figures of its last run from bench/runtime_results.md."""
    res = BENCH / "runtime_results.md"
    if not res.exists():
        return {"status": "not measured yet: run `python bench/runtime_step.py`", "files": []}
    rows = [ln for ln in res.read_text().splitlines()
            if ln.startswith("| pure Python") or ln.startswith("| generated C")
            or ln.startswith("| Pinocchio")]
    return {"status": "measured by `bench/runtime_step.py` (part of `make bench`, run after "
                      "this script, so these are the figures of its previous run), see "
                      "[runtime_results.md](runtime_results.md):\n\n"
                      "| step | time per step | target | share of the paper's 3.5 ms period |\n"
                      "|---|---|---|---|\n" + "\n".join(rows),
            "files": ["generated/tachi_dd3/tachi_dd3_step.c", "runtime/controller.py"]}


# ------------------------------------------------------------------ one arm
class ArmBench:
    """Everything measured for one arm, in the phases of the module docstring."""

    def __init__(self, spec: ArmSpec, ctx: dict):
        self.spec, self.ctx = spec, ctx
        self.R: dict = {"source": spec.cli_text, "what": spec.what}

    # A: derivation and gcc timing (nothing else running)
    def derive_phase(self):
        from derive.armfile import load_arm
        from derive.dynamics import closed_form_outlook
        ctx, spec, R = self.ctx, self.spec, self.R
        self.arm = load_arm(spec.path, tip=spec.tip)
        self.module = self.arm.name
        self.n = self.arm.n
        R.update({"module": self.module, "n": self.n,
                  "closed_form_outlook": closed_form_outlook(self.arm)})
        log(f"{self.module}: timing the derivation ({ctx['derive_runs']} cold runs)")
        gen_root = ctx["work"] / f"gen_{spec.key}"
        R["derive"] = time_derive(spec, ctx["derive_runs"], gen_root)
        self.code_dir = gen_root / self.module
        if spec.key == "tachi_dd3":
            committed = ROOT / "generated" / self.module
            R["committed_generated_up_to_date"] = generated_up_to_date(spec.path, committed)
            # the committed code against this run's fresh output, file by file
            # (manifest.json aside: its fingerprint covers the generator's sources too)
            names = sorted(p.name for p in self.code_dir.iterdir() if p.name != "manifest.json")
            R["committed_generated_same_code"] = all(
                (committed / nm).is_file() and (committed / nm).read_bytes() ==
                (self.code_dir / nm).read_bytes() for nm in names)
            if not ctx["smoke"] and R["committed_generated_up_to_date"]:
                R["derive"]["make_derive_nochange_s"] = time_make_derive(ctx["derive_runs"])
        c_file = self.code_dir / f"{self.module}.c"
        R["c_bytes"] = c_file.stat().st_size
        R["py_bytes"] = (self.code_dir / f"{self.module}.py").stat().st_size
        self.obj_o2 = ctx["work"] / f"{spec.key}_O2.o"
        R["gcc_O2_c_s"] = time_gcc_c(c_file, self.obj_o2, ctx["derive_runs"])
        R["ops"] = op_counts(self.code_dir, self.module)
        head = (self.code_dir / f"{self.module}.py").read_text()[:400]
        m = re.search(r"Operation count: (\d+) ops in (\d+) functions", head)
        R["ops_all"] = {"total": int(m.group(1)), "functions": int(m.group(2))} if m else None

    # B: builds and agreement checks (the Pinocchio C++ build may run in the background)
    def check_phase(self, pin):
        ctx, spec, R, n, module = self.ctx, self.spec, self.R, self.n, self.module
        work, nstates = ctx["work"], ctx["nstates"]
        R["agreement"] = {}
        self.gen = load_generated(self.code_dir, module, tag=spec.key + "_")
        states = make_states(self.arm, self.gen, nstates)
        self.sfile = work / f"states_{spec.key}_{nstates}.bin"
        states.tofile(self.sfile)
        self.S = [State(row, n) for row in states]
        self.ref, self.sizes = {}, {}
        for f in C_FUNCS:
            fn = getattr(self.gen, f)
            self.ref[f] = np.array([flat(fn(*[s.py[k] for k in ARGS[f]])) for s in self.S])
            self.sizes[f] = self.ref[f].shape[1]
        full = spec.key == "tachi_dd3" and not ctx["smoke"]
        log(f"{module}: building the generated-C harness (-O2, -O3 -march=native"
            + (", CasADi C route)" if full else ")"))
        # the smoke run skips the FMA-contracted build and the CasADi C route (time)
        opts = C_OPTS if not ctx["smoke"] else {k: C_OPTS[k] for k in ("O2", "O3_native")}
        self.cexe = build_generated_c(self.code_dir, module, n, work, opts,
                                      objects={"O2": self.obj_o2})
        if full:
            self.cexe.update(build_casadi_route(spec, module, n, work))
        for key, e in self.cexe.items():
            chk = work / f"check_{spec.key}_{key}.bin"
            run([e["exe"], "check", self.sfile, nstates, chk])
            got = read_check(chk, C_FUNCS, self.sizes, nstates)
            R["agreement"][f"generated C {key}"] = {
                f: compare(f, f"{module} C {key}", self.ref[f], got[f]) for f in C_FUNCS}
        self.pinpy = None
        if pin is not None:
            pmodel, fid, desc = pin_model(pin, spec, self.arm, self.code_dir, module)
            R["pinocchio_model"] = desc
            self.pinpy = PinPython(pin, pmodel, self.arm, fid)
            R["agreement"]["Pinocchio Python"] = {
                f: compare(f, f"{module} Pinocchio Python", self.ref[f],
                           [flat(getattr(self.pinpy, f)(*PinPython.args(f, s))) for s in self.S])
                for f in PIN_FUNCS}
            self.mfile = work / f"pin_model_{spec.key}.txt"
            self.mfile.write_text(pin_model_text(pin, pmodel, self.arm, fid))
        else:
            R["agreement"]["Pinocchio Python"] = "skipped: pinocchio not installed"
        log(f"{module}: building the CasADi" + ("" if R["closed_form_outlook"] else
                                              " and SymPy") + " peers")
        self.cas, cas_s, forms = casadi_functions(self.arm, R["ops"])
        R["casadi_formulations"] = forms
        R["setup_s"] = {"casadi_functions": cas_s}
        R["agreement"]["CasADi Function"] = {
            f: compare(f, f"{module} CasADi", self.ref[f],
                       [flat(self.cas[f](*[s.py[k] for k in ARGS[f]])) for s in self.S])
            for f in C_FUNCS}
        self.sym = {}
        if R["closed_form_outlook"]:
            R["sympy"] = (f"not run: the closed form is not tried for this arm "
                          f"({R['closed_form_outlook']})")
            R["agreement"]["SymPy lambdify"] = f"skipped: {R['sympy']}"
        else:
            self.sym, src, sym_s = sympy_functions(self.arm)
            R["sympy"] = src
            R["setup_s"]["sympy_lambdify"] = sym_s
            R["agreement"]["SymPy lambdify"] = {
                f: compare(f, f"{module} SymPy", self.ref[f],
                           [flat(self.sym[f](*[s.py[k] for k in ARGS[f]])) for s in self.S])
                for f in self.sym}

    def check_pin_cxx(self, pin_exe, reason: str):
        R, work, nstates = self.R, self.ctx["work"], self.ctx["nstates"]
        self.pin_exe = pin_exe if self.pinpy is not None else None
        if self.pin_exe is None:
            R["agreement"]["Pinocchio C++"] = f"skipped: {reason or 'pinocchio not installed'}"
            return
        chk = work / f"check_{self.spec.key}_pinocchio.bin"
        run([pin_exe, "check", self.mfile, self.sfile, nstates, chk])
        got = read_check(chk, PIN_FUNCS, self.sizes, nstates)
        R["agreement"]["Pinocchio C++"] = {
            f: compare(f, f"{self.module} Pinocchio C++", self.ref[f], got[f])
            for f in PIN_FUNCS}

    # C: timing
    def time_phase(self):
        ctx, R, nstates = self.ctx, self.R, self.ctx["nstates"]
        repeats = ctx["repeats"]
        # fewer calls for longer arms, so each repeat of each function lasts about as long
        c_calls = max(1000, ctx["c_calls"] * 3 // max(self.n, 3))
        pin_calls = max(c_calls // 4, 500)
        log(f"{self.module}: timing C ({c_calls:,} calls per repeat, Pinocchio {pin_calls:,}) "
            f"and Python")
        raw_c: dict = {key: {} for key in list(self.cexe) + (["pinocchio"] if self.pin_exe else [])}
        # interleaved function by function (ours, each peer, the next function, ...; then
        # the next repeat): the k-th samples of every implementation of one function are
        # taken within a fraction of a second of each other, so a burst of load from
        # elsewhere on the machine does not favour one of them
        for _ in range(repeats):
            for f in ["noop", "trig_floor"] + C_FUNCS:
                for key, e in self.cexe.items():
                    r = run([e["exe"], "time", self.sfile, nstates, c_calls, 1, f])
                    for g, v in parse_time_output(r.stdout).items():
                        raw_c[key].setdefault(g, []).extend(v)
                if self.pin_exe is not None and f in PIN_FUNCS:
                    r = run([self.pin_exe, "time", self.mfile, self.sfile, nstates, pin_calls,
                             1, f])
                    for g, v in parse_time_output(r.stdout).items():
                        raw_c["pinocchio"].setdefault(g, []).extend(v)
        C = {key: {f: summarize(v) for f, v in per.items()} for key, per in raw_c.items()}
        for key, e in self.cexe.items():
            C[key + "_flags"] = e["flags"]
        C["calls"] = {"ours": c_calls, "pinocchio": pin_calls if self.pin_exe else None}
        R["c"] = C

        import casadi as ca
        py_calls = ctx["py_calls"]
        impls = {"ours": {}, "pinocchio": {}, "casadi": {}, "sympy": {}, "casadi_dm_inputs": {}}
        for f in C_FUNCS:
            pyargs = [tuple(s.py[k] for k in ARGS[f]) for s in self.S]
            impls["ours"][f] = (getattr(self.gen, f), pyargs, py_calls)
            if self.pinpy is not None and f in PIN_FUNCS:
                impls["pinocchio"][f] = (getattr(self.pinpy, f),
                                         [PinPython.args(f, s) for s in self.S], py_calls // 2)
            impls["casadi"][f] = (self.cas[f], pyargs, max(py_calls // 16, 64))
            if f in self.sym:
                impls["sympy"][f] = (self.sym[f], pyargs, py_calls // 2)
        # CasADi with its inputs already converted to DM (converting Python lists dominates)
        impls["casadi_dm_inputs"][TAU] = (self.cas[TAU], [tuple(ca.DM(s.py[k]) for k in ARGS[TAU])
                                                          for s in self.S],
                                          max(py_calls // 16, 64))
        impls["noop"] = {"noop": (_noop, [tuple(s.py[k] for k in ARGS[TAU]) for s in self.S],
                                  py_calls)}
        raw_p: dict = {name: {} for name in impls}
        for _ in range(repeats):
            for f in C_FUNCS + ["noop"]:
                for name, per in impls.items():
                    if f in per:
                        fn, arglist, calls = per[f]
                        raw_p[name].setdefault(f, []).extend(time_python(fn, arglist, calls, 1))
        P = {name: {f: summarize(v) for f, v in per.items()} for name, per in raw_p.items()}
        P["noop"] = P["noop"]["noop"]
        R["python"] = P


# ------------------------------------------------------------------ scaling
class Scaling:
    """Random general-geometry arms of n = 1..N joints (seed SCALING_SEED + n): cold derive,
    eq. 8 ops, .c size, gcc -O2 -c, and the C ns per call of eq. 8 beside Pinocchio C++ on
    the URDF the generator exports."""

    def __init__(self, ns: list[int], ctx: dict):
        self.ns, self.ctx = ns, ctx
        self.rows: list[dict] = []

    def derive_phase(self):
        from derive.random_arm import random_arm
        from derive.urdf_import import resolved_arm_text
        work = self.ctx["work"] / "scaling"
        work.mkdir(parents=True, exist_ok=True)
        self.items = []
        for n in self.ns:
            arm = random_arm(np.random.default_rng(SCALING_SEED + n), n)
            path = work / f"{arm.name}.toml"
            path.write_text(resolved_arm_text(arm, f"random_arm(np.random.default_rng("
                                                   f"{SCALING_SEED + n}), {n})"))
            spec = ArmSpec(arm.name, path)
            log(f"scaling: n = {n}: cold derive")
            D = time_derive(spec, self.ctx["scaling_derive_runs"], work / "gen", nochange_reps=0)
            code = work / "gen" / arm.name
            c_file = code / f"{arm.name}.c"
            obj = work / f"{arm.name}_O2.o"
            g = time_gcc_c(c_file, obj, 1)
            ops = op_counts(code, arm.name)
            row = {"n": n, "seed": SCALING_SEED + n, "arm": arm.name,
                   "derive_cold_s": D["cold_s"]["min"], "derive_runs": D["cold_s"]["n"],
                   "derive_cold_cpu_s": D["cold_cpu_s"]["min"], "stages_s": D["stages_s"],
                   "notes": D.get("notes", []),
                   "eq8_ops": ops[TAU]["total"], "eq8_formulation": ops[TAU].get("formulation"),
                   "c_bytes": c_file.stat().st_size, "gcc_O2_c_s": g["min"]}
            self.rows.append(row)
            self.items.append((row, arm, code, obj))

    def run_phase(self, pin, pin_exe):
        ctx = self.ctx
        work, nstates = ctx["work"] / "scaling", ctx["scaling_states"]
        for row, arm, code, obj in self.items:
            n, module = arm.n, arm.name
            gen = load_generated(code, module, tag="scaling_")
            states = make_states(arm, gen, nstates)
            sfile = work / f"states_{module}.bin"
            states.tofile(sfile)
            S = [State(r, n) for r in states]
            ref = {f: np.array([flat(getattr(gen, f)(*[s.py[k] for k in ARGS[f]])) for s in S])
                   for f in C_FUNCS}
            sizes = {f: ref[f].shape[1] for f in C_FUNCS}
            exe = build_generated_c(code, module, n, work, {"O2": ["-O2"]},
                                    objects={"O2": obj})["O2"]["exe"]
            chk = work / f"check_{module}.bin"
            run([exe, "check", sfile, nstates, chk])
            got = read_check(chk, C_FUNCS, sizes, nstates)
            agr = {"generated C O2": {f: compare(f, f"{module} C O2", ref[f], got[f])
                                      for f in C_FUNCS}}
            mfile = None
            if pin is not None and pin_exe is not None:
                pmodel, fid, desc = pin_model(pin, None, arm, code, module)
                mfile = work / f"pin_model_{module}.txt"
                mfile.write_text(pin_model_text(pin, pmodel, arm, fid))
                chk = work / f"check_{module}_pin.bin"
                run([pin_exe, "check", mfile, sfile, nstates, chk])
                got = read_check(chk, PIN_FUNCS, sizes, nstates)
                agr["Pinocchio C++"] = {f: compare(f, f"{module} Pinocchio C++", ref[f], got[f])
                                        for f in PIN_FUNCS}
            row["agreement"] = agr
            calls = max(500, ctx["scaling_calls"] * 3 // max(n, 3))
            pcalls = max(250, calls // 4)
            log(f"scaling: n = {n}: timing eq. 8 in C ({calls:,} calls) and Pinocchio C++")
            ours, theirs = [], []
            for _ in range(ctx["scaling_repeats"]):
                r = run([exe, "time", sfile, nstates, calls, 1, TAU])
                ours += parse_time_output(r.stdout)[TAU]
                if mfile is not None:
                    r = run([pin_exe, "time", mfile, sfile, nstates, pcalls, 1, TAU])
                    theirs += parse_time_output(r.stdout)[TAU]
            row["c_ns"] = summarize(ours)
            row["pinocchio_ns"] = summarize(theirs) if theirs else None
            row["calls"] = {"ours": calls, "pinocchio": pcalls if theirs else None}


def plot_scaling(rows: list[dict], arms: dict, path: Path) -> bool:
    """bench/scaling.png: derive time, eq. 8 ops, .c size and ns per call against n, log
    scale; the named arms as separate markers."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    ns = [r["n"] for r in rows]
    fig, axes = plt.subplots(2, 2, figsize=(10, 7.5))
    panels = [
        (axes[0][0], "cold derive, s", [("random arms", [r["derive_cold_s"] for r in rows], "o-")],
         lambda a: a["derive"]["cold_s"]["min"]),
        (axes[0][1], "eq. 8 operations", [("random arms", [r["eq8_ops"] for r in rows], "o-")],
         lambda a: a["ops"][TAU]["total"]),
        (axes[1][0], "generated .c, KB", [("random arms", [r["c_bytes"] / 1024 for r in rows], "o-")],
         lambda a: a["c_bytes"] / 1024),
        (axes[1][1], "eq. 8, ns per call",
         [("ours, C -O2 (random arms)", [r["c_ns"]["min"] for r in rows], "o-"),
          ("Pinocchio C++ (random arms)",
           [r["pinocchio_ns"]["min"] if r.get("pinocchio_ns") else float("nan")
            for r in rows], "s--")],
         None),
    ]
    markers = {"tachi_dd3": "^", "ur5": "D", "panda": "*"}
    for ax, title, series, named in panels:
        for label, ys, style in series:
            ax.plot(ns, ys, style, label=label, ms=4)
        for key, a in arms.items():
            if "n" not in a:
                continue
            try:
                if named is not None:
                    ax.plot([a["n"]], [named(a)], markers.get(key, "x"), ms=9, ls="none",
                            label=key)
                else:
                    ax.plot([a["n"]], [a["c"]["O2"][TAU]["min"]], markers.get(key, "x"),
                            ms=9, ls="none", color="C0", label=f"{key}, ours")
                    pc = a["c"].get("pinocchio", {}).get(TAU)
                    if pc:
                        ax.plot([a["n"]], [pc["min"]], markers.get(key, "x"), ms=9,
                                ls="none", color="C1", label=f"{key}, Pinocchio")
            except (KeyError, TypeError):
                pass
        ax.set_yscale("log")
        ax.set_xlabel("joints n")
        ax.set_title(title)
        ax.set_xticks(ns)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6, loc="upper left" if named is not None else "lower right",
                  ncol=2 if named is None else 1)
    fig.suptitle("Scaling with the number of joints (random general-geometry arms; "
                 "named arms as markers)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


# ------------------------------------------------------------------ targets
def ratio(peer: dict | None, ours: dict | None) -> float | None:
    """peer / ours, best against best: the minimum over the repeats of each. Other jobs on
    a shared machine only ever add time, and they slow the implementations unequally (NumPy-
    and allocation-heavy Pinocchio-Python more than the generated code, for instance), so
    the minima are the most comparable figures; ratio_pairs() is the alternative."""
    if not peer or not ours:
        return None
    return peer["min"] / ours["min"]


def ratio_pairs(peer: dict | None, ours: dict | None) -> float | None:
    """peer / ours as the median of the per-repeat ratios (the k-th samples of the two were
    taken one right after the other), or None without paired samples."""
    if not peer or not ours:
        return None
    a, b = peer.get("samples"), ours.get("samples")
    if a and b and len(a) == len(b):
        return statistics.median(x / y for x, y in zip(a, b))
    return None


def _get(d, *keys):
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


def targets9(R: dict) -> list[dict]:
    """Issue 9's target table: one row per arm, one check per target, each pass / miss."""
    rows = []
    for key, T in TARGETS9.items():
        a = R["arms"].get(key)
        if not a:
            continue
        checks = {}
        c2, c3 = _get(a, "c", "O2", TAU), _get(a, "c", "O3_native", TAU)
        pc = _get(a, "c", "pinocchio", TAU)
        rc, rc3 = ratio(pc, c2), ratio(pc, c3)
        checks["c_ratio"] = {"target": f">= {T['c_ratio']:g}x", "value": rc,
                             "measured": f"{rc:.1f}x (-O3n {rc3:.1f}x)" if rc else "n/a",
                             "pass": rc >= T["c_ratio"] if rc else None}
        ops = a["ops"][TAU]["total"]
        checks["ops"] = {"target": f"<= {T['ops']:,} ops", "value": ops,
                         "measured": f"{ops:,} ops", "pass": ops <= T["ops"]}
        rp = ratio(_get(a, "python", "pinocchio", TAU), _get(a, "python", "ours", TAU))
        checks["py_ratio"] = {"target": f">= {T['py_ratio']:g}x", "value": rp,
                              "measured": f"{rp:.1f}x" if rp else "n/a",
                              "pass": rp >= T["py_ratio"] if rp else None}
        # absolute times: best of the runs (the minimum is the figure least disturbed by
        # other jobs on the machine, as timeit's documentation argues); medians in the tables
        ds = a["derive"]["cold_s"]["min"]
        checks["derive_s"] = {"target": f"<= {T['derive_s']:g} s", "value": ds,
                              "measured": f"{ds:.2f} s", "pass": ds <= T["derive_s"]}
        if "c_kb" in T:
            kb = a["c_bytes"] / 1024
            checks["c_kb"] = {"target": f"<= {T['c_kb']} KB", "value": kb,
                              "measured": f"{kb:.0f} KB", "pass": kb <= T["c_kb"]}
            gs = a["gcc_O2_c_s"]["min"]
            checks["gcc_s"] = {"target": f"<= {T['gcc_s']:g} s", "value": gs,
                               "measured": f"{gs:.2f} s", "pass": gs <= T["gcc_s"]}
        rows.append({"arm": key, "checks": checks})
    r7 = next((r for r in R.get("scaling", {}).get("rows", []) if r["n"] == 7), None)
    if r7:
        ds = r7["derive_cold_s"]
        rows.append({"arm": "random 7-joint arm", "checks": {
            "derive_s": {"target": f"<= {TARGET9_RANDOM7_DERIVE_S:g} s", "value": ds,
                         "measured": f"{ds:.2f} s (seed {r7['seed']})",
                         "pass": ds <= TARGET9_RANDOM7_DERIVE_S}}})
    return rows


def targets6(R: dict) -> list[dict]:
    a = R["arms"].get("tachi_dd3")
    if not a:
        return []
    C, P, D = a["c"], a["python"], a["derive"]
    c2, c3 = C["O2"].get(TAU), C["O3_native"].get(TAU)
    pc = C.get("pinocchio", {}).get(TAU)
    py, pp = P["ours"].get(TAU), P["pinocchio"].get(TAU)
    ops = a["ops"].get(TAU, {}).get("total")
    rc, rp = ratio(pc, c2), ratio(pp, py)
    out = [
        {"key": "tau_c_ns", "what": "eq. 8 torque in C, ns per call", "target": "<= 50 ns",
         "measured": f"{c2['min']:.1f} ns at -O2 ({c3['min']:.1f} at -O3 -march=native; "
                     f"medians {c2['median']:.1f} and {c3['median']:.1f})"
         if c2 else "n/a", "pass": c2["min"] <= TARGETS6["tau_c_ns"] if c2 else None},
        {"key": "tau_c_ratio", "what": "eq. 8 torque in C vs Pinocchio C++",
         "target": ">= 12x faster", "measured": f"{rc:.1f}x (-O2; "
         f"{ratio(pc, c3):.1f}x at -O3 -march=native)" if rc else "n/a",
         "pass": rc >= TARGETS6["tau_c_ratio"] if rc else None},
        {"key": "tau_py_us", "what": "eq. 8 torque in Python, µs per call", "target": "<= 4 µs",
         "measured": f"{py['min']:.2f} µs (median {py['median']:.2f})" if py else "n/a",
         "pass": py["min"] <= TARGETS6["tau_py_us"] if py else None},
        {"key": "tau_py_ratio", "what": "eq. 8 torque in Python vs Pinocchio from Python",
         "target": ">= 2.5x faster", "measured": f"{rp:.1f}x" if rp else "n/a",
         "pass": rp >= TARGETS6["tau_py_ratio"] if rp else None},
        {"key": "tau_ops", "what": "eq. 8 torque, operations", "target": "< 450",
         "measured": str(ops), "pass": ops < TARGETS6["tau_ops"] if ops else None},
    ]
    cold = D["cold_s"]["min"]
    out.append({"key": "derive_cold_s", "what": "`make derive` cold (fresh process, --force)",
                "target": "<= 5 s", "measured": f"{cold:.2f} s", "pass": cold <= 5.0})
    if D.get("nochange_s"):
        warm = D["nochange_s"]["min"]
        out.append({"key": "derive_nochange_s", "what": "`make derive` with nothing changed",
                    "target": "<= 0.5 s", "measured": f"{warm:.2f} s", "pass": warm <= 0.5})
    return out


# ------------------------------------------------------------------ report
def fmt(x, nd=1):
    if x is None:
        return "n/a"
    if x >= 100:
        return f"{x:.0f}"
    if x >= 10:
        return f"{x:.1f}" if nd >= 1 else f"{x:.0f}"
    return f"{x:.{max(nd, 1) + (1 if x < 1 else 0)}f}"


def cell(st: dict | None, nd=1) -> str:
    """best of the repeats, then the median and the worst in parentheses"""
    if not st:
        return "n/a"
    return f"{fmt(st['min'], nd)} ({fmt(st['median'], nd)}, {fmt(st['max'], nd)})"


def rcell(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.1f}x"


def verdict(p) -> str:
    return "pass" if p else ("**MISS**" if p is False else "n/a")


COMMAND = "make bench"


def _committed_note(a: dict | None) -> str:
    if not a or a.get("committed_generated_up_to_date") is None:
        return ""
    if a["committed_generated_up_to_date"]:
        return "; the committed generated/tachi_dd3 is up to date (same fingerprint)"
    if a.get("committed_generated_same_code"):
        return ("; the committed generated/tachi_dd3 has the same code as this run's "
                "regeneration, only its manifest fingerprint is out of date (`make derive` "
                "would refresh it)")
    return ("; **the committed generated/tachi_dd3 differs from a regeneration: rerun "
            "`make derive`**")


def write_report(R: dict, out: Path) -> None:
    L = []
    add = L.append
    m, v = R["machine"], R["versions"]
    A = R["arms"]
    add("# Benchmarks against peers (issues 6 and 9)")
    add("")
    add(f"**Regenerate this file, `results.json` and `scaling.png` with one command: "
        f"`{COMMAND}`** (it installs the `bench` extra, then runs `.venv/bin/python "
        "bench/run.py`, `bench/runtime_step.py` and `bench/loop_timing.py`; `bench/run.py` "
        "alone rewrites everything here). Do not edit by hand.")
    add("")
    add(f"Generated by `{R['command']}` on {R['date']}"
        + (" — **SMOKE RUN, tiny counts: these numbers mean nothing**" if R["smoke"] else "")
        + ".")
    add("")
    add(f"- Machine: {m['cpu']}, {m['cores']} cores ({m['platform']}); load average at start "
        f"{m.get('loadavg_at_start', 'n/a')}, at the end {m.get('loadavg_at_end', 'n/a')} (other "
        "jobs on the machine count in it). A shared VM: absolute times move with its load, "
        "the ratios from one run (every implementation timed in the same run on the same "
        "inputs, repeats interleaved) are the figures that count.")
    add(f"- Versions: Python {v['python']}, gcc {v['gcc']}, g++ {v['g++']}, CasADi "
        f"{v['casadi']}, SymPy {v['sympy']}, NumPy {v['numpy']}, Pinocchio {v['pinocchio']}.")
    g = R.get("git", {})
    add(f"- Repo commit {g.get('commit', '?')}"
        + (" (derive/, templates/, arms/, generated/ or the test URDFs modified since: the "
           "measured code is the working tree's)" if g.get("dirty") else "")
        + ". Every arm's code is generated afresh by the timed cold derive of this run "
          "(`python -m derive ... --force --out <tmp>`) and that output is what is benchmarked"
        + _committed_note(A.get("tachi_dd3")) + ".")
    p = R["params"]
    add(f"- Inputs: {p['states']} random states per arm (seed {SEED}) in one ring buffer shared "
        f"by every implementation, Python inputs as Python floats. C: {p['c_calls']:,} calls per "
        f"repeat for 3 joints (scaled by 3/n for longer arms; Pinocchio a quarter of that), "
        f"{p['c_repeats']} repeats; Python: {p['py_calls']:,} calls per repeat for ours (1/2 "
        f"of that for Pinocchio and SymPy, 1/16 for CasADi), {p['py_repeats']} repeats, "
        "alternating between the implementations function by function (C: one process per "
        "function and implementation). **Cells are best (median, worst)** over the repeats; "
        "**every ratio is peer / ours, best against best, from this run**: other jobs on this "
        "shared machine only ever add time, and unequally between implementations, so the "
        "minima are the comparable figures (`results.json` keeps every sample, and the eq. 8 "
        "table gives the median of the per-repeat ratios too).")
    add("")

    # --- issue 9 targets
    T9 = R["targets9"]
    add("## Targets (issue 9), measured in this run")
    add("")
    add("| arm | eq. 8 in C vs Pinocchio C++ | eq. 8 in Python vs Pinocchio-Python | "
        "cold derive | generated .c / gcc -O2 |")
    add("| --- | --- | --- | --- | --- |")

    def ck(c, key):
        x = c.get(key)
        if not x:
            return None
        return f"{x['measured']} ({x['target']}: {verdict(x['pass'])})"
    for row in T9:
        c = row["checks"]
        col1 = ", ".join(s for s in (ck(c, "c_ratio"), ck(c, "ops")) if s) or "-"
        col4 = " / ".join(s for s in (ck(c, "c_kb"), ck(c, "gcc_s")) if s) or "-"
        add(f"| {row['arm']} | {col1} | {ck(c, 'py_ratio') or '-'} | {ck(c, 'derive_s') or '-'} "
            f"| {col4} |")
    add("")
    npass = sum(1 for r in T9 for x in r["checks"].values() if x["pass"])
    nall = sum(1 for r in T9 for x in r["checks"].values() if x["pass"] is not None)
    add(f"{npass} of {nall} checks pass. C ratios are judged at -O2 (the -O3 -march=native "
        "ratio in parentheses); Pinocchio C++ is `-O3 -DNDEBUG`; every ratio is best against "
        "best. Cold derive = a fresh `python -m derive ... --force --out "
        f"<tmp>` process, best of {p['derive_runs']} (random arm: best of "
        f"{p.get('scaling_derive_runs', 1)}); absolute times are the best of the runs because "
        "other jobs on this shared machine only ever add to them (medians and CPU times in the "
        "derivation table); .c size in KB of 1024 bytes; gcc = `gcc -std=c99 -O2 -c` of the "
        "generated .c, best of "
        f"{p['derive_runs']}. Reasons for every miss: [below](#where-targets-are-missed-and-why).")
    add("")

    # --- issue 6 targets
    T6 = R["targets6"]
    if T6:
        add("## Targets (issue 6, default arm tachi_dd3)")
        add("")
        add("| what | target | measured | result |")
        add("| --- | --- | --- | --- |")
        for t in T6:
            add(f"| {t['what']} | {t['target']} | {t['measured']} | {verdict(t['pass'])} |")
        add("")

    # --- arms overview
    add("## The arms")
    add("")
    add("| arm | source (`python -m derive ...`) | joints | eq. 8 formulation (ops; other) | "
        "Pinocchio model | SymPy peer |")
    add("| --- | --- | --- | --- | --- | --- |")
    for key, a in A.items():
        o = a["ops"][TAU]
        other = o.get("other_formulation")
        of = f"; {', '.join(f'{k} {v}' for k, v in other.items())}" if other else ""
        add(f"| {key} | `{a['source']}` | {a['n']} | {o.get('formulation', '?')} "
            f"({o['total']}{of}) | {a.get('pinocchio_model', 'n/a')} | "
            f"{'run' if not a['closed_form_outlook'] else 'not run: ' + a['closed_form_outlook']} |")
    add("")
    add("SymPy lambdify is only a peer where the closed form is tried "
        "(`derive.dynamics.closed_form_outlook(arm)` gives no reason against it): for the "
        "others the Lagrange expansion behind it is not attempted at all. The CasADi "
        "Function peer takes each function from the formulation the generated header names "
        "(`ExpressionSet(arm, formulation).functions()`).")
    add("")

    # --- eq. 8 side by side
    add("## Eq. 8 side by side")
    add("")
    add("| arm | n | ops | C -O2, ns | C -O3 -march=native, ns | Pinocchio C++, ns | "
        "Pin / ours -O2 (median of pairs) | Pin / ours -O3n | Python, µs | Pinocchio-Python, µs | "
        "Pin / ours (median of pairs) | cold derive, s | .c, KB | gcc -O2 -c, s |")
    add("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for key, a in A.items():
        C, P = a["c"], a["python"]
        c2, c3, pc = C["O2"].get(TAU), C["O3_native"].get(TAU), C.get("pinocchio", {}).get(TAU)
        py, pp = P["ours"].get(TAU), P["pinocchio"].get(TAU)
        add(f"| {key} | {a['n']} | {a['ops'][TAU]['total']} | {cell(c2)} | {cell(c3)} | "
            f"{cell(pc)} | {rcell(ratio(pc, c2))} ({rcell(ratio_pairs(pc, c2))}) | "
            f"{rcell(ratio(pc, c3))} | {cell(py, 2)} | {cell(pp, 2)} | {rcell(ratio(pp, py))} "
            f"({rcell(ratio_pairs(pp, py))}) | {cell(a['derive']['cold_s'], 2)} | "
            f"{a['c_bytes'] / 1024:.0f} | {cell(a['gcc_O2_c_s'], 2)} |")
    add("")

    # --- per arm C tables
    add("## Generated C, ns per call")
    add("")
    first = next(iter(A.values()))
    add("Harness `bench/harness/bench_generated.c`; the generated `.c` is its own translation "
        "unit (nothing inlined into the loop or hoisted); each call reads the next state of the "
        "ring and its outputs go into a sink. Pinocchio C++: `bench/harness/bench_pinocchio.cpp` "
        "(one build for every arm; joint count read at run time, Eigen dynamic sizes, no "
        f"allocation per call), `g++ {R.get('pinocchio_cxx_flags', '')}`, linked against the "
        "wheel's `libpinocchio_default`. Harness overhead (an empty function with eq. 8's "
        f"signature): {cell(first['c']['O2'].get('noop'))} ns at -O2 ({first['module']}), "
        "included in every figure. The CasADi C route (`python -m derive --c-route casadi`: "
        "CasADi's own C code generator for the same SX graphs, behind the same API) is built "
        "for the default arm only.")
    add("")
    for key, a in A.items():
        C = a["c"]
        calls = C.get("calls", {})
        add(f"### {key} ({a['n']} joints)")
        add("")
        add(f"{calls.get('ours', 0):,} calls per repeat for ours, "
            + (f"{calls['pinocchio']:,} for Pinocchio." if calls.get("pinocchio") else
               f"Pinocchio C++ not run ({a['agreement'].get('Pinocchio C++')}).")
            + f" Generated from `{a['source']}`: {a['c_bytes'] / 1024:.0f} KB of C, "
            f"{a['py_bytes'] / 1024:.0f} KB of Python.")
        add("")
        cas = "casadi_O2" in C
        add("| function | ours -O2 | ours -O3 -march=native | ours, same + -ffp-contract=fast | "
            + ("CasADi C route -O2 | " if cas else "") + "Pinocchio C++ | Pinocchio / ours -O2 | "
            "Pinocchio / ours -O3n |" + (" CasADi C / ours -O2 |" if cas else ""))
        add("| --- " * (7 + 2 * cas) + "|")
        for f in C_FUNCS:
            o2, o3, pc = C["O2"].get(f), C["O3_native"].get(f), C.get("pinocchio", {}).get(f)
            o3f = C.get("O3_native_fma", {}).get(f)
            cs = C.get("casadi_O2", {}).get(f)
            add(f"| {LABELS[f]} | {cell(o2)} | {cell(o3)} | {cell(o3f)} | "
                + (f"{cell(cs)} | " if cas else "") + f"{cell(pc)} | {rcell(ratio(pc, o2))} | "
                f"{rcell(ratio(pc, o3))} |" + (f" {rcell(ratio(cs, o2))} |" if cas else ""))
        add("")

    # --- per arm Python tables
    add("## Generated Python, µs per call")
    add("")
    add("From Python floats (lists), `<arm>.py` as generated. Peers: Pinocchio from Python "
        "composing the same functions (inputs prepared as NumPy arrays outside the timed loop, "
        "which favours it); a `casadi.Function` of the very SX graphs the generator lowers, "
        "called with Python lists; SymPy `lambdify(..., modules='math', cse=True)` of eq. 8 "
        "and its parts, where run.")
    add("")
    for key, a in A.items():
        P = a["python"]
        add(f"### {key} ({a['n']} joints)")
        add("")
        src = a.get("sympy", "")
        add(f"Loop and call overhead (a Python function taking eq. 8's arguments): "
            f"{cell(P.get('noop'), 2)} µs, included. SymPy: {src}.")
        add("")
        add("| function | ours | Pinocchio (Py) | CasADi Function | SymPy lambdify | "
            "Pin / ours | CasADi / ours | SymPy / ours |")
        add("| --- | --- | --- | --- | --- | --- | --- | --- |")
        for f in C_FUNCS:
            o, pp, cc, ss = (P["ours"].get(f), P["pinocchio"].get(f), P["casadi"].get(f),
                             P["sympy"].get(f))
            add(f"| {LABELS[f]} | {cell(o, 2)} | {cell(pp, 2)} | {cell(cc, 2)} | {cell(ss, 2)} | "
                f"{rcell(ratio(pp, o))} | {rcell(ratio(cc, o))} | {rcell(ratio(ss, o))} |")
        add("")
        cdm = P.get("casadi_dm_inputs", {}).get(TAU)
        if cdm:
            add(f"CasADi with the inputs already converted to `DM` outside the loop: eq. 8 "
                f"{cell(cdm, 2)} µs ({rcell(ratio(cdm, P['ours'].get(TAU)))} ours).")
            add("")

    # --- scaling
    Sc = R.get("scaling")
    if Sc and Sc.get("rows"):
        add("## Scaling with the number of joints")
        add("")
        add(f"Random general-geometry arms (`derive.random_arm.random_arm(np.random.default_rng("
            f"{SCALING_SEED} + n), n)`: arbitrary unit axes, all three origin_rpy angles, full "
            "inertia tensors, rotor inertia, random gravity direction), written as arm files and "
            f"derived in fresh processes (`--force`; best of {p.get('scaling_derive_runs', 1)} "
            "cold runs, its CPU time in parentheses; gcc -O2 -c one run). C: the -O2 harness, "
            f"eq. 8 only, {Sc['params']['calls']:,} calls per repeat at 3 joints (scaled by 3/n), "
            f"{Sc['params']['repeats']} repeats, {Sc['params']['states']} states; Pinocchio C++ "
            "on the URDF the generator exports (`<arm>.urdf`) with armature and gravity set, "
            "same harness as above. Every row passed the agreement checks (C and Pinocchio C++ "
            "against the generated Python, all functions) before timing.")
        add("")
        add("| n | eq. 8 ops | eq. 8 formulation | cold derive, s (CPU s) | .c, KB | gcc -O2 -c, s | "
            "C -O2 eq. 8, ns | Pinocchio C++ eq. 8, ns | Pin / ours |")
        add("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        for r in Sc["rows"]:
            cpu = f" ({r['derive_cold_cpu_s']:.2f})" if r.get("derive_cold_cpu_s") else ""
            add(f"| {r['n']} | {r['eq8_ops']:,} | {r.get('eq8_formulation') or '?'} | "
                f"{r['derive_cold_s']:.2f}{cpu} | {r['c_bytes'] / 1024:.0f} | {r['gcc_O2_c_s']:.2f} | "
                f"{cell(r.get('c_ns'))} | {cell(r.get('pinocchio_ns'))} | "
                f"{rcell(ratio(r.get('pinocchio_ns'), r.get('c_ns')))} |")
        add("")
        if Sc.get("png"):
            add(f"![scaling]({Sc['png']})")
            add("")
        fit = Sc.get("fit")
        if fit:
            add(fit)
            add("")

    # --- agreement
    add("## Agreement with the generated code (checked before timing)")
    add("")
    add(f"Every implementation is compared with the generated Python at every state: "
        f"|peer - ours| <= {TOL:g} max(1, |ours|). The run stops if one disagrees.")
    add("")
    add("| arm | implementation | functions | states | max abs diff | max scaled diff | result |")
    add("| --- | --- | --- | --- | --- | --- | --- |")
    for key, a in A.items():
        for impl, res in a["agreement"].items():
            if isinstance(res, str):
                add(f"| {key} | {impl} | — | — | — | — | {res} |")
                continue
            add(f"| {key} | {impl} | {len(res)} | {max(r['states'] for r in res.values())} | "
                f"{max(r['max_abs'] for r in res.values()):.1e} | "
                f"{max(r['max_scaled'] for r in res.values()):.1e} | "
                f"{'pass' if all(r['ok'] for r in res.values()) else 'FAIL'} |")
    if Sc and Sc.get("rows"):
        for impl in ("generated C O2", "Pinocchio C++"):
            res = [x for r in Sc["rows"] for x in (r.get("agreement", {}).get(impl) or {}).values()]
            if res:
                add(f"| random n = {Sc['rows'][0]['n']}..{Sc['rows'][-1]['n']} | {impl} | "
                    f"{len(C_FUNCS) if impl.startswith('generated') else len(PIN_FUNCS)} | "
                    f"{max(r['states'] for r in res)} | {max(r['max_abs'] for r in res):.1e} | "
                    f"{max(r['max_scaled'] for r in res):.1e} | "
                    f"{'pass' if all(r['ok'] for r in res) else 'FAIL'} |")
    add("")

    # --- derivation
    add("## Derivation time")
    add("")
    add(f"`python -m derive <arm> --force --out <tmp>` in a fresh process (SymPy import "
        f"included), then the same without `--force` (nothing changed); {p['derive_runs']} runs "
        "each, best (median, worst), seconds. Stages from the CLI's own timings (median); "
        f"interpreter start-up {R['startup']['python_startup_s']:.3f} s and `import sympy, "
        f"casadi, jinja2` {R['startup']['imports_sympy_casadi_jinja2_s']:.3f} s are part of "
        "every cold run.")
    add("")
    stage_names = []
    for a in A.values():
        for k in a["derive"]["stages_s"]:
            if k not in stage_names:
                stage_names.append(k)
    add("| arm | cold (`--force`), wall | cold, CPU (user + sys) | nothing changed | "
        + " | ".join(stage_names) + " |")
    add("| --- " * (4 + len(stage_names)) + "|")
    for key, a in A.items():
        D = a["derive"]
        add(f"| {key} | {cell(D['cold_s'], 2)} | {cell(D.get('cold_cpu_s'), 2)} | "
            f"{cell(D.get('nochange_s'), 2)} | "
            + " | ".join(f"{D['stages_s'][k]:.3f}" if k in D["stages_s"] else "—"
                         for k in stage_names) + " |")
    add("")
    md = _get(A, "tachi_dd3", "derive", "make_derive_nochange_s")
    if md:
        add(f"`make derive` (default arm) with nothing changed: {cell(md, 2)} s.")
        add("")

    # --- ops
    add("## Operation counts (from the generated module's header)")
    add("")
    keys = list(A)
    add("Benchmarked functions, total operations (formulation chosen by `--formulation auto`):")
    add("")
    add("| function | " + " | ".join(keys) + " |")
    add("| --- " * (1 + len(keys)) + "|")
    for f in C_FUNCS:
        add(f"| {f} | " + " | ".join(
            f"{A[k]['ops'][f]['total']:,} ({A[k]['ops'][f].get('formulation', '?')})"
            if f in A[k]["ops"] else "—" for k in keys) + " |")
    add("| all generated functions | " + " | ".join(
        f"{A[k]['ops_all']['total']:,} in {A[k]['ops_all']['functions']}"
        if A[k].get("ops_all") else "—" for k in keys) + " |")
    add("")
    if "tachi_dd3" in A:
        add("Default arm (tachi_dd3), every function:")
        add("")
        add("| function | total | add/sub | mul | div | trig | sqrt | other | formulation |")
        add("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        for f, o in A["tachi_dd3"]["ops"].items():
            oth = o.get("other_formulation")
            add(f"| {f} | {o['total']} | {o['add']} | {o['mul']} | {o['div']} | {o['trig']} | "
                f"{o['sqrt']} | {o['other']} | {o.get('formulation', '?')}"
                + (f" ({', '.join(f'{k}: {v}' for k, v in oth.items())})" if oth else "") + " |")
        add("")
        add("`other` is sign, fmax, comparisons, remainder; trig counts sin and cos separately "
            "(the C computes each pair in one sincos kernel call, not counted further). `M`, `B`, "
            "`K` are full 3x3 runtime inputs, so about 60 of eq. 8's operations (27 mul, 24 add, "
            "9 sub) are the impedance law itself and 15 are J^T f (3n for n joints).")
        add("")

    add("## Whole control step")
    add("")
    add(R["control_step"]["status"])
    add("")
    add("## Where targets are missed, and why")
    add("")
    for para in R["analysis"]:
        add(para)
        add("")
    add("## Rerun")
    add("")
    pc = R.get("pinocchio_cxx_compile_s")
    add(f"`{COMMAND}`: `bench/run.py` took {R['wall_s']:.0f} s in this run"
        + (f", including the one-off Pinocchio C++ harness compile ({pc:.0f} s, in the "
           "background during untimed work; cached in `bench/build/` afterwards)" if pc else
           " (Pinocchio C++ harness cached in `bench/build/`; compiling it the first time "
           "takes 1 to 3 minutes on 2 cores, in the background during untimed work)")
        + ". `python bench/run.py --help` for counts and for a subset of arms; raw numbers in "
          "`bench/results.json`; method in `bench/README.md`.")
    out.joinpath("results.md").write_text("\n".join(L) + "\n")


def _closed_form_note(a: dict) -> str:
    """When the closed form was derived but few functions use it: what it cost."""
    st = a["derive"]["stages_s"]
    cost = st.get("model (closed form)", 0.0) + st.get("cse (closed form)", 0.0)
    if not cost:
        return ""
    used = [f for f, o in a["ops"].items() if o.get("formulation") == "closed"]
    return (f" The closed form passes the geometry gate and costs {cost:.2f} s of model + cse, "
            f"yet only {len(used)} of {len(a['ops'])} functions take it"
            + (f" ({', '.join(used)})" if 0 < len(used) <= 8 else "")
            + (f"; eq. 8 is {a['ops'][TAU].get('formulation')}" if TAU in a["ops"] else "")
            + ".")


def analysis(R: dict) -> list[str]:
    """Why each missed target is missed, where Pinocchio is faster and which functions
    dominate, from this run's own measurements."""
    paras = []
    A = R["arms"]
    for row in R["targets9"]:
        key = row["arm"]
        a = A.get(key)
        for ck, x in row["checks"].items():
            if x["pass"] is not False:
                continue
            if a is None:
                if ck == "derive_s":
                    r7 = next(r for r in R["scaling"]["rows"] if r["n"] == 7)
                    st = ", ".join(f"{k} {v:.2f} s" for k, v in sorted(
                        r7["stages_s"].items(), key=lambda kv: -kv[1])[:4])
                    paras.append(f"**Random 7-joint arm, cold derive {x['measured']} "
                                 f"({x['target']}).** CPU time "
                                 f"{r7.get('derive_cold_cpu_s') or float('nan'):.2f} s. "
                                 f"Largest stages: {st}.")
                continue
            o = a["ops"][TAU]
            if ck == "c_ratio":
                c2 = a["c"]["O2"][TAU]["min"]
                pc = a["c"]["pinocchio"][TAU]["min"]
                per_op = c2 / o["total"]
                need = pc / TARGETS9[key]["c_ratio"] / per_op
                paras.append(
                    f"**{key}: eq. 8 in C {x['measured']} of Pinocchio ({x['target']}).** Ours "
                    f"{c2:.0f} ns for {o['total']} operations ({per_op * 1000:.0f} ps per op; "
                    f"{o['mul']} mul, {o['add']} add, {o['trig']} trig; "
                    f"{o.get('formulation', '?')} formulation), Pinocchio {pc:.0f} ns. At this "
                    f"run's cost per operation the target needs eq. 8 in about {need:.0f} "
                    f"operations ({o['total'] / a['n']:.0f} per joint now, {need / a['n']:.0f} "
                    "needed), or fewer nanoseconds per operation (-O3 -march=native and "
                    "FMA contraction: see the C table). Both our op count and Pinocchio's time "
                    "grow about linearly with the joint count (scaling table), so the ratio is "
                    "set by the operations per joint.")
            elif ck == "py_ratio":
                py = a["python"]["ours"][TAU]["min"]
                pp = a["python"]["pinocchio"][TAU]["min"]
                nop = a["python"].get("noop", {}).get("min", 0.0)
                per_op = (py - nop) / o["total"]
                need = (pp / TARGETS9[key]["py_ratio"] - nop) / per_op
                paras.append(
                    f"**{key}: eq. 8 in Python {x['measured']} of Pinocchio-Python "
                    f"({x['target']}).** Ours {py:.2f} µs: CPython executes each of the "
                    f"{o['total']} operations as bytecode with a float allocation "
                    f"({per_op * 1000:.1f} ns per op after {nop:.2f} µs of call overhead); "
                    f"Pinocchio-Python {pp:.2f} µs is four C++ calls plus NumPy 3x3 algebra, "
                    f"nearly flat in the joint count. The target needs about {need:.0f} "
                    "operations at this cost per operation.")
            elif ck == "derive_s":
                st = ", ".join(f"{k} {v:.2f} s" for k, v in sorted(
                    a["derive"]["stages_s"].items(), key=lambda kv: -kv[1])[:4])
                cpu = _get(a, "derive", "cold_cpu_s", "min")
                paras.append(f"**{key}: cold derive {x['measured']} ({x['target']}).** "
                             + ((f"Its CPU time (user + sys, the derive process and the "
                                 f"compile check it runs) is {cpu:.2f} s: the rest is waiting "
                                 "for a core on this shared machine. ") if cpu and
                                cpu < 0.9 * x["value"] else
                                (f"Its CPU time (user + sys, with the compile check it runs) "
                                 f"is {cpu:.2f} s, as much as the wall time: compute-bound "
                                 "(other jobs on the machine still slow the CPU down through "
                                 "the shared cores and caches: compare the median and worst "
                                 "runs in the derivation table). ") if cpu else "")
                             + f"Largest stages: {st}; plus interpreter start and imports "
                             f"({R['startup']['python_startup_s'] + R['startup']['imports_sympy_casadi_jinja2_s']:.2f} s)."
                             + _closed_form_note(a))
            elif ck == "c_kb":
                tot = a.get("ops_all") or {}
                big = sorted(((f, v["total"]) for f, v in a["ops"].items()), key=lambda t: -t[1])[:4]
                nops = max(tot.get("total", 1), 1)
                share = o["total"] / nops * 100
                paras.append(
                    f"**{key}: generated .c {x['measured']} ({x['target']}).** The file holds all "
                    f"{tot.get('functions', '?')} functions, {nops:,} operations in all, each "
                    "function a standalone straight-line program (its own sincos calls and "
                    "CSE; nothing shared between functions), printed one `const double tK = "
                    f"...;` line per operation: {a['c_bytes'] / nops:.0f} bytes per operation. "
                    f"Eq. 8 is {share:.0f} % of it; the largest are "
                    + ", ".join(f"{f} ({n:,})" for f, n in big)
                    + f". The target needs about {TARGETS9[key]['c_kb'] * 1024 / nops:.0f} bytes "
                      "per operation at this op count, or fewer operations in the file (fewer "
                      "generated functions, or sub-programs such as the forward pass shared "
                      "between them).")
            elif ck == "gcc_s":
                paras.append(f"**{key}: gcc -O2 -c {x['measured']} ({x['target']}).** It grows "
                             "with the .c size above.")
            elif ck == "ops":
                paras.append(f"**{key}: eq. 8 has {x['measured']} ({x['target']}).**")
    for t in R["targets6"]:
        if t["pass"] is False:
            paras.append(f"**Issue 6, default arm: {t['what']} {t['measured']} "
                         f"({t['target']}).**" + (
                             " Absolute nanoseconds move with the load on this shared 2-core "
                             "machine; -O3 -march=native and -ffp-contract=fast figures are in "
                             "the tachi_dd3 C table." if t["key"] == "tau_c_ns" else ""))
    if not paras:
        paras.append("No target is missed in this run.")
    # where Pinocchio is faster than the generated code
    slower = []
    for key, a in A.items():
        for f in PIN_FUNCS:
            rc = ratio(_get(a, "c", "pinocchio", f), _get(a, "c", "O2", f))
            if rc is not None and rc < 1.0:
                slower.append(f"{key} {f} in C ({rc:.2f}x)")
            rp = ratio(_get(a, "python", "pinocchio", f), _get(a, "python", "ours", f))
            if rp is not None and rp < 1.0:
                slower.append(f"{key} {f} in Python ({rp:.2f}x)")
    for r in R.get("scaling", {}).get("rows", []):
        rc = ratio(r.get("pinocchio_ns"), r.get("c_ns"))
        if rc is not None and rc < 1.0:
            slower.append(f"random n = {r['n']} eq. 8 in C ({rc:.2f}x)")
    paras.append("**Where Pinocchio is faster than the generated code** (Pinocchio / ours < 1): "
                 + ("; ".join(slower) if slower else "nowhere in this run") + ".")
    # which functions dominate
    dom = []
    for key, a in A.items():
        t = {f: v["min"] for f, v in a["c"]["O2"].items() if f in C_FUNCS}
        if TAU in t:
            top = [f"{f} {v:.0f} ns" for f, v in sorted(t.items(), key=lambda kv: -kv[1])
                   if v > t[TAU]]
            dom.append(f"{key}: eq. 8 {t[TAU]:.0f} ns; slower: "
                       + (", ".join(top) if top else "none"))
    if dom:
        paras.append("**Generated C functions slower than eq. 8 (cartesian), per arm** (-O2): "
                     + "; ".join(dom) + ".")
    return paras


# ------------------------------------------------------------------ main
def _ns(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        if "-" in part:
            a, b = part.split("-")
            out += list(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bench/run.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--arms", default=None,
                    help=f"comma-separated arms of {', '.join(SPECS)} (default: all; "
                         "--smoke: tachi_dd3)")
    ap.add_argument("--scaling", default=None,
                    help="joint counts of the scaling table, e.g. 1-12 (default; --smoke: "
                         "1-2); 'none' to skip")
    ap.add_argument("--out", default=None, help="where results.md/.json and scaling.png go "
                                                "(default bench/)")
    ap.add_argument("--build-dir", default=None, help="build directory (default bench/build)")
    ap.add_argument("--smoke", action="store_true",
                    help="tiny counts, for tests; requires --out (never writes bench/results.*)")
    ap.add_argument("--states", type=int, default=None, help="ring size (power of two)")
    ap.add_argument("--c-calls", type=int, default=None, help="C calls per repeat (3 joints)")
    ap.add_argument("--py-calls", type=int, default=None, help="Python calls per repeat")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--derive-runs", type=int, default=None)
    ap.add_argument("--scaling-calls", type=int, default=None,
                    help="C calls per repeat in the scaling table (3 joints)")
    ap.add_argument("--report-only", default=None, metavar="RESULTS.json",
                    help="measure nothing: rewrite results.md, results.json (targets, "
                         "analysis, control-step figures) and scaling.png in --out from an "
                         "existing results.json")
    args = ap.parse_args(argv)

    if args.report_only:
        R = json.loads(Path(args.report_only).read_text())
        out = Path(args.out) if args.out else BENCH
        out.mkdir(parents=True, exist_ok=True)
        R["control_step"] = control_step_hook()
        R["targets9"], R["targets6"] = targets9(R), targets6(R)
        R["analysis"] = analysis(R)
        if R.get("scaling", {}).get("rows") and plot_scaling(R["scaling"]["rows"], R["arms"],
                                                             out / "scaling.png"):
            R["scaling"]["png"] = "scaling.png"
        (out / "results.json").write_text(json.dumps(R, indent=1, sort_keys=False) + "\n")
        write_report(R, out)
        log(f"rewrote {out / 'results.md'} and results.json from {args.report_only}")
        return 0

    smoke = args.smoke
    if smoke and not args.out:
        ap.error("--smoke needs --out (a smoke run must not overwrite bench/results.*)")
    out = Path(args.out) if args.out else BENCH
    out.mkdir(parents=True, exist_ok=True)
    build = Path(args.build_dir) if args.build_dir else BENCH / "build"
    build.mkdir(parents=True, exist_ok=True)
    nstates = args.states or (64 if smoke else 1024)
    if nstates & (nstates - 1):
        ap.error("--states must be a power of two")
    arm_keys = [k.strip() for k in (args.arms or ("tachi_dd3" if smoke else ",".join(SPECS)))
                .split(",") if k.strip()]
    for k in arm_keys:
        if k not in SPECS:
            ap.error(f"--arms: unknown arm {k!r} (choose from {', '.join(SPECS)})")
    scaling_text = args.scaling or ("1-2" if smoke else "1-12")
    ns = [] if scaling_text == "none" else _ns(scaling_text)
    ctx = {"smoke": smoke, "nstates": nstates,
           "c_calls": args.c_calls or (20_000 if smoke else 600_000),
           "py_calls": args.py_calls or (256 if smoke else 8192),
           "repeats": args.repeats or (2 if smoke else 9),
           "derive_runs": args.derive_runs or (1 if smoke else 3),
           "scaling_calls": args.scaling_calls or (5_000 if smoke else 200_000),
           "scaling_repeats": 1 if smoke else 5,
           "scaling_derive_runs": 1 if smoke else 2,
           "scaling_states": 64 if smoke else 256}
    t_start = time.perf_counter()

    try:
        import pinocchio as pin
    except ImportError:
        pin = None
    R: dict = {"smoke": smoke, "date": _dt.datetime.now(_dt.timezone.utc).isoformat(
        timespec="seconds"), "command": ("python bench/run.py " + " ".join(
            argv if argv is not None else sys.argv[1:])).strip(),
        "regenerate": COMMAND, "machine": machine_info(), "versions": versions(pin),
        "git": git_info(),
        "params": {"states": nstates, "c_calls": ctx["c_calls"], "c_repeats": ctx["repeats"],
                   "py_calls": ctx["py_calls"], "py_repeats": ctx["repeats"],
                   "derive_runs": ctx["derive_runs"],
                   "scaling_derive_runs": ctx["scaling_derive_runs"], "arms": arm_keys,
                   "scaling_n": ns},
        "arms": {}}
    work = Path(tempfile.mkdtemp(prefix="bench-run-"))     # transient files of this run
    ctx["work"] = work
    try:
        # A. derivation and gcc timing, nothing else running
        R["startup"] = startup_costs()
        benches = [ArmBench(SPECS[k], ctx) for k in arm_keys]
        for b in benches:
            b.derive_phase()
        scaling = Scaling(ns, ctx) if ns else None
        if scaling:
            scaling.derive_phase()

        # B. the Pinocchio C++ build (background, if not cached), builds and agreement
        pinb = None
        if pin is not None:
            allow = (not smoke) or os.environ.get("BENCH_SMOKE_CXX") == "1"
            pinb = PinBuild(build, R["versions"]["pinocchio"], allow_compile=allow,
                            allow_install=not smoke)
            R["pinocchio_cxx_flags"] = pinb.flags
        for b in benches:
            b.check_phase(pin)
        pin_exe, reason = None, "pinocchio not installed"
        if pinb is not None:
            pin_exe = pinb.wait()
            reason = pinb.reason
            R["pinocchio_cxx_compile_s"] = pinb.compile_s
            if pin_exe is None and not smoke:
                raise BenchError(f"Pinocchio C++ harness unavailable: {pinb.reason}")
        for b in benches:
            b.check_pin_cxx(pin_exe, reason)
        log("all implementations agree to 1e-9; timing")

        # C. timing
        for b in benches:
            b.time_phase()
            R["arms"][b.spec.key] = b.R

        # D. scaling
        if scaling:
            scaling.run_phase(pin, pin_exe)
            R["scaling"] = {"rows": scaling.rows, "params": {
                "calls": ctx["scaling_calls"], "repeats": ctx["scaling_repeats"],
                "states": ctx["scaling_states"], "seed": f"{SCALING_SEED} + n"}}
            rows = [r for r in scaling.rows if r.get("pinocchio_ns")]
            if len(rows) >= 2:
                a, b_ = rows[0], rows[-1]
                R["scaling"]["fit"] = (
                    f"From n = {a['n']} to n = {b_['n']}: eq. 8 ops x{b_['eq8_ops'] / a['eq8_ops']:.1f}, "
                    f"C ns x{b_['c_ns']['min'] / a['c_ns']['min']:.1f}, Pinocchio C++ ns "
                    f"x{b_['pinocchio_ns']['min'] / a['pinocchio_ns']['min']:.1f}, .c size "
                    f"x{b_['c_bytes'] / a['c_bytes']:.1f}, cold derive "
                    f"x{b_['derive_cold_s'] / a['derive_cold_s']:.1f}.")
            png = out / "scaling.png"
            if plot_scaling(scaling.rows, R["arms"], png):
                R["scaling"]["png"] = png.name
    finally:
        shutil.rmtree(work, ignore_errors=True)

    # E. report
    R["control_step"] = control_step_hook()
    R["targets9"] = targets9(R)
    R["targets6"] = targets6(R)
    R["analysis"] = analysis(R)
    R["wall_s"] = time.perf_counter() - t_start
    try:
        R["machine"]["loadavg_at_end"] = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        pass

    def clean(x):
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        if isinstance(x, Path):
            return str(x)
        return x
    (out / "results.json").write_text(json.dumps(clean(R), indent=1, sort_keys=False) + "\n")
    write_report(R, out)
    log(f"wrote {out / 'results.md'} and {out / 'results.json'} in {R['wall_s']:.0f} s")
    for row in R["targets9"]:
        for k, x in row["checks"].items():
            log(f"  issue 9, {row['arm']}, {k}: {x['measured']} (target {x['target']}): "
                f"{'pass' if x['pass'] else 'MISS' if x['pass'] is False else 'n/a'}")
    for t in R["targets6"]:
        log(f"  issue 6, {t['what']}: {t['measured']} (target {t['target']}): "
            f"{'pass' if t['pass'] else 'MISS' if t['pass'] is False else 'n/a'}")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except BenchError as e:
        print(f"bench: error: {e}", file=sys.stderr)
        sys.exit(1)
