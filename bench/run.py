"""Benchmarks against peers (issue 6): `make bench` runs this script.

    python bench/run.py                 # full run: writes bench/results.md and bench/results.json
    python bench/run.py --smoke --out D # tiny counts, writes D/results.{md,json} (used by make test)

What it does, in this order, on one random input ring buffer (seeded) shared by every
implementation:

1. builds the C harness (bench/harness/bench_generated.c) against the committed
   generated C, at -O2 and at -O3 -march=native, and the Pinocchio C++ harness
   (bench/harness/bench_pinocchio.cpp) against the `pin` wheel's headers and libraries
   (cached in the build directory: it takes a minute or two to compile);
2. builds the peers: Pinocchio from Python, a CasADi Function of the same SX graphs the
   generator lowers, and SymPy lambdify of eq. 8 built from the exact polynomial model;
3. CHECKS every implementation against the generated Python at every state, to 1e-9
   (|peer - ours| <= 1e-9 max(1, |ours|)), and stops with exit code 1 if any disagrees;
4. THEN times everything: C per call in ns (>= 1e6 calls per repeat, cycling through the
   ring, outputs summed into a sink), Python per call in us from Python floats, each
   repeated; reports the median and the min/max spread, and ratios peer / ours from this
   run;
5. times the derivation (`python -m derive ARM --force --out TMP`, cold, fresh process,
   SymPy import included; then again with nothing changed) and reads the per-stage
   timings from the CLI;
6. reads the operation counts from the generated module's header;
7. writes results.json and results.md with the machine, the versions, the date, the
   command, and the targets of issue 6 with pass / miss.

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
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / "bench"
HARNESS = BENCH / "harness"
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

TOL = 1e-9
SEED = 20240601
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
TARGETS = {"tau_c_ns": 50.0, "tau_c_ratio": 12.0, "tau_py_us": 4.0, "tau_py_ratio": 2.5,
           "tau_ops": 450, "derive_cold_s": 5.0, "derive_nochange_s": 0.5}


class BenchError(RuntimeError):
    pass


def log(msg: str) -> None:
    print(f"bench: {msg}", flush=True)


def run(cmd, **kw) -> subprocess.CompletedProcess:
    r = subprocess.run(cmd, capture_output=True, text=True, **kw)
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
    v = {"python": platform.python_version(), "gcc": tool_version(["gcc", "-dumpfullversion"]),
         "g++": tool_version(["g++", "-dumpfullversion"]), "casadi": casadi.__version__,
         "sympy": sympy.__version__, "numpy": np.__version__,
         "pinocchio": getattr(pin_mod, "__version__", "not installed") if pin_mod else
         "not installed"}
    return v


def git_info() -> dict:
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                              capture_output=True, text=True).stdout.strip()
        # only what is measured: the generator, its templates, the arms and generated code
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "derive", "generated",
                                "templates", "arms"],
                               cwd=ROOT, capture_output=True, text=True).stdout.strip()
        return {"commit": head, "dirty": bool(dirty)}
    except OSError:
        return {}


# ------------------------------------------------------------------ statistics
def summarize(samples: list[float]) -> dict:
    s = sorted(samples)
    q1, _, q3 = statistics.quantiles(s, n=4, method="inclusive") if len(s) >= 2 else (s[0], s[0], s[0])
    return {"median": statistics.median(s), "min": s[0], "max": s[-1], "q1": q1, "q3": q3,
            "n": len(s)}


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
        L = np.array(gen.fk_cartesian(q.tolist()))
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
    """Named views of one state row, as Python floats (lists) and numpy arrays."""

    def __init__(self, row: np.ndarray, n: int):
        o = 0
        self.np = {}
        for name, size in (("q", n), ("qd", n), ("qdd", n), ("X0", 3), ("Xd0", 3),
                           ("Xdd0", 3), ("M", 9), ("B", 9), ("K", 9), ("tau", n), ("Fe", 3)):
            self.np[name] = np.array(row[o:o + size])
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
def compare(name: str, impl: str, ours: list, theirs: list) -> dict:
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
def load_generated(module_dir: Path, module: str):
    spec = importlib.util.spec_from_file_location(f"bench_gen_{module}",
                                                  module_dir / f"{module}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def op_counts(module_dir: Path, module: str) -> dict:
    """Per-function op counts from the generated module's header comment, checked
    against manifest.json's totals."""
    text = (module_dir / f"{module}.py").read_text()
    pat = re.compile(r"^#\s+(\w+)\s+(\d+) ops \((\d+) add, (\d+) mul, (\d+) div, (\d+) trig, "
                     r"(\d+) sqrt, (\d+) other\)", re.M)
    out = {}
    for m in pat.finditer(text):
        total, *parts = map(int, m.groups()[1:])
        out[m.group(1)] = dict(zip(("total", "add", "mul", "div", "trig", "sqrt", "other"),
                                   [total, *parts]))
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
    try:
        from derive.armfile import load_arm
        from derive.generate import input_fingerprint, options
        fp = input_fingerprint(load_arm(arm_path), options(False))
        man = json.loads((module_dir / "manifest.json").read_text())
        return man.get("fingerprint") == fp
    except Exception:  # noqa: BLE001 - informative only
        return None


# ------------------------------------------------------------------ C builds
# -std=c99 (ISO mode) makes gcc default to -ffp-contract=off: no FMA even with
# -march=native. The third build shows what contraction into FMAs buys (informative; it
# still has to pass the 1e-9 agreement check).
C_OPTS = {"O2": ["-O2"], "O3_native": ["-O3", "-march=native"],
          "O3_native_fma": ["-O3", "-march=native", "-ffp-contract=fast"]}


def build_generated_c(module_dir: Path, module: str, n: int, build: Path,
                      opts: dict = C_OPTS, tag: str = "") -> dict:
    exes = {}
    for key, opt in opts.items():
        exe = build / f"bench_generated_{module}_{tag}{key}"
        cmd = ["gcc", "-std=c99", *opt, "-Wall", "-Wextra", f"-DNJ={n}",
               f"-DARM_PREFIX={module}_", f'-DARM_HEADER="{module}.h"', f"-I{module_dir}",
               f"-I{HARNESS}", str(HARNESS / "bench_generated.c"), str(HARNESS / "noop.c"),
               str(module_dir / f"{module}.c"), "-lm", "-o", str(exe)]
        run(cmd)
        exes[tag + key] = {"exe": exe, "flags": " ".join(opt)}
    return exes


def build_casadi_route(arm_path: Path, module: str, n: int, build: Path) -> dict:
    """The alternative C route (python -m derive --c-route casadi): CasADi's own C code
    generator behind the same API, so the same harness times it."""
    from derive.generate import generate
    res = generate(arm_path, out_root=build / "casadi_route", force=True, c_route="casadi")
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
    """The Pinocchio C++ harness: a cached executable, or a compile running in the
    background (it takes a minute or two; the Python work overlaps it)."""

    def __init__(self, n: int, build: Path, pin_version: str, allow_compile: bool,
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
        src = [HARNESS / "bench_pinocchio.cpp", HARNESS / "state.h"]
        h = hashlib.sha256()
        for f in src:
            h.update(f.read_bytes())
        h.update(" ".join(PIN_FLAGS).encode())
        h.update(f"NJ={n} pin={pin_version} gxx={tool_version(['g++', '-dumpfullversion'])}"
                 .encode())
        self.target = build / f"bench_pinocchio_{h.hexdigest()[:16]}"
        lib = prefix / "lib"
        self.cmd = ["g++", *PIN_FLAGS, f"-DNJ={n}", f"-I{prefix / 'include'}", f"-I{eig}",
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
        log("compiling the Pinocchio C++ harness in the background (cached afterwards)")
        self.t0 = time.perf_counter()
        self.proc = subprocess.Popen(self.cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True)

    def wait(self) -> Path | None:
        if self.proc is not None:
            out, err = self.proc.communicate()
            self.compile_s = time.perf_counter() - self.t0
            if self.proc.returncode != 0:
                raise BenchError(f"the Pinocchio C++ harness does not compile:\n{err[-4000:]}")
            os.replace(str(self.target) + ".tmp", self.target)
            self.exe = self.target
            self.proc = None
            log(f"Pinocchio C++ harness compiled in {self.compile_s:.0f} s")
        return self.exe


def pin_model_text(pin, model, arm, fid) -> str:
    """The pinocchio.Model built from the URDF, dumped for bench_pinocchio.cpp."""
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
    lines.append(" ".join(repr(j.viscous_friction) for j in arm.joints))
    lines.append(" ".join(repr(j.coulomb_friction) for j in arm.joints))
    lines.append(f"{arm.manipulability_threshold!r} {arm.damping_max!r}")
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
        self.Dv = np.array([j.viscous_friction for j in arm.joints])
        self.Cr = np.array([j.coulomb_friction for j in arm.joints])
        self.zero = np.zeros(model.nv)
        self.w0, self.lmax = arm.manipulability_threshold, arm.damping_max
        self.LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def impedance_torque_cartesian(self, q, qd, qdd, X0, Xd0, Xdd0, M, B, K):
        pin, m, d, fid = self.pin, self.model, self.data, self.fid
        tau = pin.rnea(m, d, q, qd, qdd) + self.Dv * qd + self.Cr * np.sign(qd)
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
        text = pin.rnea(m, d, q, qd, qdd) + self.Dv * qd + self.Cr * np.sign(qd) - tau
        J = pin.computeFrameJacobian(m, d, q, self.fid, self.LWA)[:3]
        A = J @ J.T
        w = math.sqrt(max(np.linalg.det(A), 0.0))
        g = max(0.0, 1.0 - w / self.w0)
        Fe = np.linalg.solve(A + (self.lmax ** 2 * g * g) * np.eye(3), J @ text)
        return Fe, [1.0 if w < self.w0 else 0.0, w]

    def forward_dynamics_cartesian(self, q, qd, tau, Fe):
        pin, m, d = self.pin, self.model, self.data
        J = pin.computeFrameJacobian(m, d, q, self.fid, self.LWA)[:3]
        u = tau + J.T @ Fe - self.Dv * qd - self.Cr * np.sign(qd)
        return pin.aba(m, d, q, qd, u)

    @staticmethod
    def args(fn: str, s: State) -> tuple:
        names = ARGS[fn]
        return tuple(s.np[k + "m"] if k in ("M", "B", "K") else s.np[k] for k in names)


def casadi_functions(arm_path: Path) -> tuple[dict, float]:
    """CasADi Functions of the same SX expressions the generator lowers."""
    import casadi as ca

    from derive.armfile import load_arm
    from derive.expressions import ExpressionSet
    t = time.perf_counter()
    es = ExpressionSet(load_arm(arm_path), "closed")
    fns = {}
    for gf in es.functions():
        if gf.name in C_FUNCS:
            fns[gf.name] = ca.Function(gf.name, gf.sx_in, gf.sx_out)
    return fns, time.perf_counter() - t


def _sympy_parts_from_reference(model):
    """SymPy expressions of I, c, g, friction, L, J, Jdot*qd from derive.reference (the
    test suite's independent SymPy model: Coriolis and derivatives by SymPy
    differentiation), or None when that module is not there."""
    try:
        from derive.reference import Reference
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
            "source": "derive.reference.Reference: SymPy expressions, Coriolis and "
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


def sympy_functions(arm_path: Path) -> tuple[dict, str, float]:
    """SymPy lambdify (math module, cse=True) of eq. 8 and of its parts, scalar in and
    out like the generated Python. The SymPy expressions come from derive.reference
    when it exists (else from the polynomial model); eq. 8 is composed in the same
    factored form as the generator's:
        Ta = I qdd + Dv qd + c + g + Cr sgn(qd) - J^T [M (J qdd + Jdot qd - Xdd0) + B (J qd - Xd0) + K (L - X0)]
    """
    import sympy as sp

    from derive.armfile import load_arm
    from derive.dynamics import derive_model
    t = time.perf_counter()
    model = derive_model(load_arm(arm_path))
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


# ------------------------------------------------------------------ derivation timing
STAGE_RE = re.compile(r"(\w+) (\d+) ms")


def time_derive(arm_path: Path, reps: int) -> dict:
    """Cold (fresh process, --force: SymPy import included) and nothing-changed runs of
    `python -m derive`, into a temporary output root; stage timings from its output."""
    py = sys.executable
    res: dict = {"command_cold": f"{Path(py).name} -m derive {arm_path.relative_to(ROOT)} "
                                 f"--force --out <tmp>",
                 "command_nochange": f"{Path(py).name} -m derive "
                                     f"{arm_path.relative_to(ROOT)} --out <tmp>"}
    cold, warm, stages = [], [], []
    with tempfile.TemporaryDirectory(prefix="bench-derive-") as tmp:
        for _ in range(reps):
            t = time.perf_counter()
            r = run([py, "-m", "derive", str(arm_path), "--force", "--out", tmp], cwd=ROOT)
            cold.append(time.perf_counter() - t)
            line = next((ln for ln in r.stdout.splitlines() if "wrote" in ln), "")
            stages.append({k: int(v) / 1000.0 for k, v in STAGE_RE.findall(line)})
        for _ in range(reps):
            t = time.perf_counter()
            r = run([py, "-m", "derive", str(arm_path), "--out", tmp], cwd=ROOT)
            warm.append(time.perf_counter() - t)
            if "up to date" not in r.stdout:
                raise BenchError(f"second derive run did not skip: {r.stdout}")
    # where a cold run's time goes outside the stages: interpreter start and imports
    t = time.perf_counter()
    run([py, "-c", "pass"])
    startup = time.perf_counter() - t
    t = time.perf_counter()
    run([py, "-c", "import sympy, casadi, jinja2"], cwd=ROOT)
    imports = time.perf_counter() - t - startup
    keys = list(stages[0]) if stages else []
    res["cold_s"] = summarize(cold)
    res["nochange_s"] = summarize(warm)
    res["stages_s"] = {k: statistics.median(s.get(k, 0.0) for s in stages) for k in keys}
    res["python_startup_s"] = startup
    res["imports_sympy_casadi_jinja2_s"] = max(0.0, imports)
    return res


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
    return {"status": "measured by `bench/runtime_step.py` (part of `make bench`), see "
                      "[runtime_results.md](runtime_results.md):\n\n"
                      "| step | time per step | target | share of the paper's 3.5 ms period |\n"
                      "|---|---|---|---|\n" + "\n".join(rows),
            "files": ["generated/tachi_dd3/tachi_dd3_step.c", "runtime/controller.py"]}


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
    if not st:
        return "n/a"
    return f"{fmt(st['median'], nd)} ({fmt(st['min'], nd)}–{fmt(st['max'], nd)})"


def ratio(peer: dict | None, ours: dict | None) -> float | None:
    if not peer or not ours:
        return None
    return peer["median"] / ours["median"]


def rcell(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.1f}x"


def write_report(R: dict, out: Path) -> None:
    L = []
    add = L.append
    m, v = R["machine"], R["versions"]
    add("# Benchmarks against peers (issue 6)")
    add("")
    add(f"Generated by `{R['command']}` (`make bench`) on {R['date']}"
        + (" — **SMOKE RUN, tiny counts: these numbers mean nothing**" if R["smoke"] else "")
        + ". Do not edit: rerun `make bench`.")
    add("")
    add(f"- Machine: {m['cpu']}, {m['cores']} cores ({m['platform']}); load average at start "
        f"{m.get('loadavg_at_start', 'n/a')}.")
    add(f"- Versions: Python {v['python']}, gcc {v['gcc']}, g++ {v['g++']}, CasADi "
        f"{v['casadi']}, SymPy {v['sympy']}, NumPy {v['numpy']}, Pinocchio {v['pinocchio']}.")
    g = R.get("git", {})
    add(f"- Arm `{R['arm_file']}`, module `{R['module']}`, repo commit {g.get('commit', '?')}"
        + (" (derive/, templates/, arms/ or generated/ modified since)" if g.get("dirty")
           else "")
        + ("" if R.get("generated_up_to_date") is not False else
           " — **generated/ is stale against derive/: rerun `make derive`**") + ".")
    p = R["params"]
    add(f"- Inputs: {p['states']} random states (seed {SEED}) in one ring buffer shared by "
        f"every implementation. C: {p['c_calls']:,} calls per repeat, {p['c_repeats']} repeats; "
        f"Python: {p['py_calls']:,} calls per repeat for ours (1/2 of that for Pinocchio and "
        f"SymPy, 1/16 for CasADi), {p['py_repeats']} repeats. Cells are "
        "median (min–max) over the repeats; ratios are peer median / ours from this run.")
    add("")

    T = R["targets"]
    add("## Targets (issue 6, default arm)")
    add("")
    add("| what | target | measured | result |")
    add("| --- | --- | --- | --- |")
    for t in T:
        add(f"| {t['what']} | {t['target']} | {t['measured']} | "
            f"{'pass' if t['pass'] else ('**MISS**' if t['pass'] is False else 'n/a')} |")
    add("")

    C = R["c"]
    add("## Generated C, ns per call")
    add("")
    pin_note = C.get("pinocchio_note", "")
    add("Harness `bench/harness/bench_generated.c`; the generated `.c` is its own translation "
        "unit (nothing inlined into the loop or hoisted); each call reads the next state of the "
        "ring and its outputs go into a sink. Pinocchio C++: `bench/harness/bench_pinocchio.cpp`"
        f", `g++ {C.get('pinocchio_flags', '')}`, linked against the wheel's "
        "`libpinocchio_default`. "
        f"Harness overhead (an empty function with eq. 8's signature): "
        f"{cell(C['O2'].get('noop'))} ns at -O2, included in every figure. {pin_note}")
    add("")
    add("| function | ours -O2 | ours -O3 -march=native | ours, same + -ffp-contract=fast | "
        "CasADi C route -O2 | Pinocchio C++ | Pinocchio / ours -O2 | Pinocchio / ours -O3n | "
        "CasADi C / ours -O2 |")
    add("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for f in C_FUNCS:
        o2, o3, pc = C["O2"].get(f), C["O3_native"].get(f), C.get("pinocchio", {}).get(f)
        o3f = C.get("O3_native_fma", {}).get(f)
        cs = C.get("casadi_O2", {}).get(f)
        add(f"| {LABELS[f]} | {cell(o2)} | {cell(o3)} | {cell(o3f)} | {cell(cs)} | {cell(pc)} | "
            f"{rcell(ratio(pc, o2))} | {rcell(ratio(pc, o3))} | {rcell(ratio(cs, o2))} |")
    add("")
    add("The CasADi C route is `python -m derive --c-route casadi`: CasADi's own C code "
        "generator for the same SX graphs, behind the same API (same harness). The default "
        "route prints the SX program through templates/c with its own sincos kernel and "
        "FMA-ready products; the last column is the ratio between the two routes.")
    add("")

    P = R["python"]
    add("## Generated Python, µs per call")
    add("")
    add("From Python floats (lists), `generated/<arm>/<arm>.py`. Peers: Pinocchio from Python "
        "composing the same functions (inputs prepared as NumPy arrays outside the timed loop, "
        "which favours it); a `casadi.Function` of the very SX graphs the generator lowers, "
        "called with Python lists; SymPy `lambdify(..., modules='math', cse=True)` of eq. 8 "
        f"and its parts ({R.get('sympy_source', '')}). Loop and call overhead (a Python "
        f"function taking the same arguments): {cell(P.get('noop'), 2)} µs, included.")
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

    cdm = P.get("casadi_dm_inputs", {}).get("impedance_torque_cartesian")
    if cdm:
        add(f"CasADi with the inputs already converted to `DM` outside the loop: eq. 8 "
            f"{cell(cdm, 2)} µs ({rcell(ratio(cdm, P['ours'].get('impedance_torque_cartesian')))}"
            " ours).")
        add("")
    add("## Agreement with the generated code (checked before timing)")
    add("")
    add(f"Every implementation is compared with the generated Python at every state: "
        f"|peer - ours| <= {TOL:g} max(1, |ours|). The run stops if one disagrees.")
    add("")
    add("| implementation | functions | states | max abs diff | max scaled diff | result |")
    add("| --- | --- | --- | --- | --- | --- |")
    for impl, res in R["agreement"].items():
        if isinstance(res, str):
            add(f"| {impl} | — | — | — | — | {res} |")
            continue
        add(f"| {impl} | {len(res)} | {max(r['states'] for r in res.values())} | "
            f"{max(r['max_abs'] for r in res.values()):.1e} | "
            f"{max(r['max_scaled'] for r in res.values()):.1e} | "
            f"{'pass' if all(r['ok'] for r in res.values()) else 'FAIL'} |")
    add("")

    D = R["derive"]
    add("## Derivation time")
    add("")
    if D:
        add(f"`{D['command_cold']}` in a fresh process (SymPy import included), then "
            f"`{D['command_nochange']}` with nothing changed; {D['cold_s']['n']} runs each, "
            "median (min–max), seconds.")
        add("")
        add("| run | wall time, s |")
        add("| --- | --- |")
        add(f"| cold (`--force`) | {cell(D['cold_s'], 2)} |")
        add(f"| nothing changed | {cell(D['nochange_s'], 2)} |")
        if D.get("make_derive_nochange_s"):
            add(f"| `make derive`, nothing changed | {cell(D['make_derive_nochange_s'], 2)} |")
        add("")
        add("Cold run by stage (from the CLI's own timings, median):")
        add("")
        add("| stage | s |")
        add("| --- | --- |")
        add(f"| interpreter start-up | {D['python_startup_s']:.3f} |")
        add(f"| import sympy, casadi, jinja2 | {D['imports_sympy_casadi_jinja2_s']:.3f} |")
        for k, val in D["stages_s"].items():
            add(f"| {k} | {val:.3f} |")
        add("")
    add("## Operation counts (from the generated module's header)")
    add("")
    add("| function | total | add/sub | mul | div | trig | sqrt | other |")
    add("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for f, o in R["ops"].items():
        add(f"| {f} | {o['total']} | {o['add']} | {o['mul']} | {o['div']} | {o['trig']} | "
            f"{o['sqrt']} | {o['other']} |")
    add("")
    add("`other` is sign, fmax, comparisons, remainder; trig counts sin and cos separately "
        "(the C computes each pair in one sincos kernel call, not counted further). `M`, `B`, "
        "`K` are full 3x3 runtime inputs, so about 60 of eq. 8's operations (27 mul, 24 add, "
        "9 sub) are the impedance law itself and 15 are J^T f.")
    add("")
    add("## Whole control step")
    add("")
    cs = R["control_step"]
    add(cs["status"])
    add("")
    add("## Where targets are missed, and why")
    add("")
    for para in R["analysis"]:
        add(para)
        add("")
    add("## Rerun")
    add("")
    add(f"`make bench`: this run took {R['wall_s']:.0f} s"
        + (f", of which the Pinocchio C++ harness compile overlapped "
           f"{R['pinocchio_cxx_compile_s']:.0f} s (cached in `bench/build/` afterwards)"
           if R.get("pinocchio_cxx_compile_s") else " (Pinocchio C++ harness cached in "
           "`bench/build/`; compiling it takes 1 to 4 minutes on 2 cores the first time)")
        + ". `python bench/run.py --help` for counts; raw numbers in `bench/results.json`; "
        "method in `bench/README.md`.")
    out.joinpath("results.md").write_text("\n".join(L) + "\n")


def analysis(R: dict) -> list[str]:
    """Why each missed target is missed, from this run's own measurements."""
    paras = []
    C, P, ops = R["c"], R["python"], R["ops"]
    tau = "impedance_torque_cartesian"
    o = ops.get(tau, {})
    t2 = C["O2"].get(tau, {}).get("median")
    trig = C["O2"].get("trig_floor", {}).get("median")
    noop = C["O2"].get("noop", {}).get("median")
    byname = {t["key"]: t for t in R["targets"]}
    if byname.get("tau_c_ns", {}).get("pass") is False and t2:
        own = R.get("generated_c_sincos_kernel")
        t3 = C["O3_native"].get(tau, {}).get("median")
        tf = C.get("O3_native_fma", {}).get(tau, {}).get("median")
        paras.append(
            f"**eq. 8 in C ({t2:.0f} ns at -O2 > 50 ns).** {o.get('total')} counted operations "
            f"({o.get('mul')} mul, {o.get('add')} add, {o.get('trig')} trig"
            + (", the trig being three calls of the generated sincos kernel, about 25 flops "
               "each, not in the count" if own else "") + "). About 60 of them (27 mul, 24 add, 9 sub) are the "
            "impedance law itself, with full runtime 3x3 M, B and K, and 15 more are J^T f. "
            f"For scale: libm sin and cos of the three angles cost {fmt(trig)} ns "
            f"through the same harness (`trig_floor` in results.json), the harness itself "
            f"{fmt(noop)} ns. -O3 -march=native gives {fmt(t3)} ns: the generated C writes its "
            "products-into-sums as PREFIX_FMA(a, b, c), which becomes fma() when the target "
            "has fast FMA (FP_FAST_FMA), while a plain x86-64 -O2 build has no FMA; letting gcc "
            f"contract everything else too (-ffp-contract=fast) gives {fmt(tf)} ns. The remaining time is arithmetic on long dependent chains "
            "(nested Horner products), so fewer operations is the lever. Absolute "
            f"nanoseconds move with the load on this shared 2-core machine (this run: "
            f"{cell(C['O2'].get(tau))} ns, load average at start "
            f"{R['machine'].get('loadavg_at_start')}); the ratios to Pinocchio are the "
            "stable figure.")
    if byname.get("tau_c_ratio", {}).get("pass") is False:
        paras.append(
            f"**Ratio to Pinocchio C++ ({byname['tau_c_ratio']['measured']} < 12x).** Pinocchio's "
            "composed eq. 8 runs three tree passes (rnea, forwardKinematics with velocity, "
            "computeFrameJacobian) plus Eigen 3x3 products; the ratio is set by our absolute "
            "time above.")
    if byname.get("tau_py_us", {}).get("pass") is False:
        tp = P["ours"].get(tau, {}).get("median")
        nop = P.get("noop", {}).get("median")
        if tp:
            paras.append(
                f"**eq. 8 in Python ({tp:.2f} µs > 4 µs).** CPython executes every generated "
                f"operation as one bytecode with a float allocation: {o.get('total')} ops at "
                f"{(tp - (nop or 0)) * 1000 / max(o.get('total', 1), 1):.0f} ns each, plus "
                f"{fmt(nop, 2)} µs of call overhead and unpacking of 45 input floats. Only "
                "fewer operations (and fewer temporaries) bring it down.")
    if byname.get("tau_py_ratio", {}).get("pass") is False:
        paras.append(f"**Ratio to Pinocchio from Python ({byname['tau_py_ratio']['measured']} "
                     "< 2.5x):** set by our absolute Python time above.")
    if byname.get("tau_ops", {}).get("pass") is False:
        paras.append(f"**Operation count ({o.get('total')} >= 450).**")
    if byname.get("derive_cold_s", {}).get("pass") is False:
        paras.append("**Cold derive > 5 s:** see the stage table above.")
    if byname.get("derive_nochange_s", {}).get("pass") is False:
        paras.append("**Derive with nothing changed > 0.5 s:** see the stage table above.")
    if not paras:
        paras.append("No target is missed in this run.")
    return paras


def targets(R: dict) -> list[dict]:
    tau = "impedance_torque_cartesian"
    C, P, D = R["c"], R["python"], R["derive"]
    c2 = C["O2"].get(tau)
    c3 = C["O3_native"].get(tau)
    pc = C.get("pinocchio", {}).get(tau)
    py = P["ours"].get(tau)
    pp = P["pinocchio"].get(tau)
    ops = R["ops"].get(tau, {}).get("total")
    rc, rp = ratio(pc, c2), ratio(pp, py)
    out = [
        {"key": "tau_c_ns", "what": "eq. 8 torque in C, ns per call", "target": "<= 50 ns",
         "measured": f"{c2['median']:.1f} ns at -O2 ({c3['median']:.1f} at -O3 -march=native)"
         if c2 else "n/a", "pass": c2["median"] <= TARGETS["tau_c_ns"] if c2 else None},
        {"key": "tau_c_ratio", "what": "eq. 8 torque in C vs Pinocchio C++",
         "target": ">= 12x faster", "measured": f"{rc:.1f}x (-O2; "
         f"{ratio(pc, c3):.1f}x at -O3 -march=native)" if rc else "n/a",
         "pass": rc >= TARGETS["tau_c_ratio"] if rc else None},
        {"key": "tau_py_us", "what": "eq. 8 torque in Python, µs per call", "target": "<= 4 µs",
         "measured": f"{py['median']:.2f} µs" if py else "n/a",
         "pass": py["median"] <= TARGETS["tau_py_us"] if py else None},
        {"key": "tau_py_ratio", "what": "eq. 8 torque in Python vs Pinocchio from Python",
         "target": ">= 2.5x faster", "measured": f"{rp:.1f}x" if rp else "n/a",
         "pass": rp >= TARGETS["tau_py_ratio"] if rp else None},
        {"key": "tau_ops", "what": "eq. 8 torque, operations", "target": "< 450",
         "measured": str(ops), "pass": ops < TARGETS["tau_ops"] if ops else None},
    ]
    if D:
        cold, warm = D["cold_s"]["median"], D["nochange_s"]["median"]
        out += [
            {"key": "derive_cold_s", "what": "`make derive` cold (fresh process, --force)",
             "target": "<= 5 s", "measured": f"{cold:.2f} s", "pass": cold <= 5.0},
            {"key": "derive_nochange_s", "what": "`make derive` with nothing changed",
             "target": "<= 0.5 s", "measured": f"{warm:.2f} s", "pass": warm <= 0.5},
        ]
    return out


# ------------------------------------------------------------------ main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bench/run.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--arm", default="arms/tachi_dd3.toml", help="arm file (default arm)")
    ap.add_argument("--out", default=None, help="where results.md/.json go (default bench/)")
    ap.add_argument("--build-dir", default=None, help="build directory (default bench/build)")
    ap.add_argument("--smoke", action="store_true",
                    help="tiny counts, for tests; requires --out (never writes bench/results.*)")
    ap.add_argument("--states", type=int, default=None, help="ring size (power of two)")
    ap.add_argument("--c-calls", type=int, default=None, help="C calls per repeat")
    ap.add_argument("--py-calls", type=int, default=None, help="Python calls per repeat")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--derive-runs", type=int, default=None)
    args = ap.parse_args(argv)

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
    c_calls = args.c_calls or (20_000 if smoke else 1_000_000)
    py_calls = args.py_calls or (256 if smoke else 12_288)
    repeats = args.repeats or (2 if smoke else 7)
    derive_runs = args.derive_runs or (1 if smoke else 3)
    t_start = time.perf_counter()

    from derive.armfile import load_arm
    arm_path = (ROOT / args.arm).resolve() if not Path(args.arm).is_absolute() else Path(args.arm)
    arm = load_arm(arm_path)
    module = arm.name
    module_dir = ROOT / "generated" / module
    if not (module_dir / f"{module}.py").exists():
        raise BenchError(f"{module_dir} has no generated code: run `make derive ARM={args.arm}`")
    n = arm.n
    gen = load_generated(module_dir, module)
    try:
        import pinocchio as pin
    except ImportError:
        pin = None
    R: dict = {"smoke": smoke, "date": _dt.datetime.now(_dt.timezone.utc).isoformat(
        timespec="seconds"), "command": "python bench/run.py " + " ".join(
        argv if argv is not None else sys.argv[1:]), "machine": machine_info(),
        "versions": versions(pin), "git": git_info(), "arm_file": args.arm, "module": module,
        "generated_up_to_date": generated_up_to_date(arm_path, module_dir),
        "params": {"states": nstates, "c_calls": c_calls, "c_repeats": repeats,
                   "py_calls": py_calls, "py_repeats": repeats}, "agreement": {}}
    R["command"] = R["command"].strip()

    # -- the Pinocchio C++ build starts first: it runs while the Python side is set up
    pinb = None
    if pin is not None:
        allow = (not smoke) or os.environ.get("BENCH_SMOKE_CXX") == "1"
        pinb = PinBuild(n, build, R["versions"]["pinocchio"], allow_compile=allow,
                        allow_install=not smoke)

    # -- inputs and the reference (generated Python)
    states = make_states(arm, gen, nstates)
    work = Path(tempfile.mkdtemp(prefix="bench-run-"))     # transient files of this run
    sfile = work / f"states_{module}_{nstates}.bin"
    states.tofile(sfile)
    S = [State(row, n) for row in states]
    ref, sizes = {}, {}
    for f in C_FUNCS:
        fn = getattr(gen, f)
        ref[f] = np.array([flat(fn(*[s.py[k] for k in ARGS[f]])) for s in S])
        sizes[f] = ref[f].shape[1]

    # -- generated C: build, check
    log("building the generated-C harness (-O2, -O3 -march=native)")
    cexe = build_generated_c(module_dir, module, n, work)
    cexe.update(build_casadi_route(arm_path, module, n, work))
    for key, e in cexe.items():
        chk = work / f"check_{key}.bin"
        run([str(e["exe"]), "check", str(sfile), str(nstates), str(chk)])
        got = read_check(chk, C_FUNCS, sizes, nstates)
        R["agreement"][f"generated C {key}"] = {f: compare(f, f"C {key}", ref[f], got[f])
                                               for f in C_FUNCS}

    # -- Python peers: build, check
    pinpy = None
    if pin is not None:
        pmodel = pin.buildModelFromUrdf(str(module_dir / f"{module}.urdf"))
        pmodel.armature = np.array([j.rotor_inertia for j in arm.joints])
        pmodel.gravity.linear = np.array(arm.gravity)
        fid = pmodel.getFrameId("end_effector")
        pinpy = PinPython(pin, pmodel, arm, fid)
        R["agreement"]["Pinocchio Python"] = {
            f: compare(f, "Pinocchio Python", ref[f],
                       [flat(getattr(pinpy, f)(*PinPython.args(f, s))) for s in S])
            for f in PIN_FUNCS}
        mfile = work / f"pin_model_{module}.txt"
        mfile.write_text(pin_model_text(pin, pmodel, arm, fid))
    else:
        R["agreement"]["Pinocchio Python"] = "skipped: pinocchio not installed"
    log("building the CasADi and SymPy peers")
    cas, cas_s = casadi_functions(arm_path)
    R["agreement"]["CasADi Function"] = {
        f: compare(f, "CasADi", ref[f], [flat(cas[f](*[s.py[k] for k in ARGS[f]])) for s in S])
        for f in C_FUNCS}
    sym, sym_src, sym_s = sympy_functions(arm_path)
    R["sympy_source"] = sym_src
    R["setup_s"] = {"casadi_functions": cas_s, "sympy_lambdify": sym_s}
    R["agreement"]["SymPy lambdify"] = {
        f: compare(f, "SymPy", ref[f], [flat(sym[f](*[s.py[k] for k in ARGS[f]])) for s in S])
        for f in sym}

    # -- Pinocchio C++: wait for the build, check
    pin_exe = None
    if pinb is not None:
        pin_exe = pinb.wait()
        R["pinocchio_cxx_compile_s"] = pinb.compile_s
        if pin_exe is not None:
            chk = work / "check_pinocchio.bin"
            run([str(pin_exe), "check", str(mfile), str(sfile), str(nstates), str(chk)])
            got = read_check(chk, PIN_FUNCS, sizes, nstates)
            R["agreement"]["Pinocchio C++"] = {f: compare(f, "Pinocchio C++", ref[f], got[f])
                                               for f in PIN_FUNCS}
        else:
            R["agreement"]["Pinocchio C++"] = f"skipped: {pinb.reason}"
            if not smoke:
                raise BenchError(f"Pinocchio C++ harness unavailable: {pinb.reason}")
    log("all implementations agree to 1e-9; timing")

    # -- timing. Repeats are interleaved (ours, then each peer, then again), so a burst of
    # load from elsewhere on the machine hits every implementation alike, not one.
    C: dict = {}
    pin_calls = max(c_calls // 4, 1000)
    raw_c: dict = {key: {} for key in list(cexe) + (["pinocchio"] if pin_exe else [])}
    for rep in range(repeats):
        for key, e in cexe.items():
            r = run([str(e["exe"]), "time", str(sfile), str(nstates), str(c_calls), "1"])
            for f, v in parse_time_output(r.stdout).items():
                raw_c[key].setdefault(f, []).extend(v)
        if pin_exe is not None:
            r = run([str(pin_exe), "time", str(mfile), str(sfile), str(nstates), str(pin_calls),
                     "1"])
            for f, v in parse_time_output(r.stdout).items():
                raw_c["pinocchio"].setdefault(f, []).extend(v)
    for key, per in raw_c.items():
        C[key] = {f: summarize(v) for f, v in per.items()}
    for key, e in cexe.items():
        C[key + "_flags"] = e["flags"]
    if pin_exe is not None:
        C["pinocchio_flags"] = pinb.flags
        C["pinocchio_note"] = (f"Pinocchio runs {pin_calls:,} calls per repeat (it is slower; "
                               "same ring).")
    R["c"] = C

    import casadi as ca
    tau = "impedance_torque_cartesian"
    impls = {"ours": {}, "pinocchio": {}, "casadi": {}, "sympy": {}, "casadi_dm_inputs": {}}
    for f in C_FUNCS:
        pyargs = [tuple(s.py[k] for k in ARGS[f]) for s in S]
        impls["ours"][f] = (getattr(gen, f), pyargs, py_calls)
        if pinpy is not None and f in PIN_FUNCS:
            impls["pinocchio"][f] = (getattr(pinpy, f), [PinPython.args(f, s) for s in S],
                                     py_calls // 2)
        impls["casadi"][f] = (cas[f], pyargs, max(py_calls // 16, 64))
        if f in sym:
            impls["sympy"][f] = (sym[f], pyargs, py_calls // 2)
    # CasADi with its inputs already converted to DM (converting Python lists dominates)
    impls["casadi_dm_inputs"][tau] = (cas[tau], [tuple(ca.DM(s.py[k]) for k in ARGS[tau])
                                                 for s in S], max(py_calls // 16, 64))
    impls["noop"] = {"noop": (_noop, [tuple(s.py[k] for k in ARGS[tau]) for s in S], py_calls)}
    raw_p: dict = {name: {} for name in impls}
    for rep in range(repeats):
        for f in C_FUNCS + ["noop"]:
            for name, per in impls.items():
                if f in per:
                    fn, arglist, calls = per[f]
                    raw_p[name].setdefault(f, []).extend(time_python(fn, arglist, calls, 1))
    P = {name: {f: summarize(v) for f, v in per.items()} for name, per in raw_p.items()}
    P["noop"] = P["noop"]["noop"]
    R["python"] = P

    # -- derivation
    log("timing the derivation")
    D = time_derive(arm_path, derive_runs)
    if not smoke and R["generated_up_to_date"] and args.arm == "arms/tachi_dd3.toml":
        D["make_derive_nochange_s"] = time_make_derive(derive_runs)
    R["derive"] = D

    R["ops"] = op_counts(module_dir, module)
    R["generated_c_sincos_kernel"] = "_sincos(" in (module_dir / f"{module}.c").read_text()
    R["control_step"] = control_step_hook()
    R["targets"] = targets(R)
    R["analysis"] = analysis(R)
    R["wall_s"] = time.perf_counter() - t_start

    def clean(x):
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        if isinstance(x, Path):
            return str(x)
        return x
    shutil.rmtree(work, ignore_errors=True)
    (out / "results.json").write_text(json.dumps(clean(R), indent=1, sort_keys=False) + "\n")
    write_report(R, out)
    log(f"wrote {out / 'results.md'} and {out / 'results.json'} in {R['wall_s']:.0f} s")
    for t in R["targets"]:
        log(f"  {t['what']}: {t['measured']} (target {t['target']}): "
            f"{'pass' if t['pass'] else 'MISS' if t['pass'] is False else 'n/a'}")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except BenchError as e:
        print(f"bench: error: {e}", file=sys.stderr)
        sys.exit(1)
