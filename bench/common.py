"""Shared pieces of the benchmark: the arms, targets, environment, statistics, inputs
and the agreement check."""
from __future__ import annotations

import math
import os
import platform
import statistics
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np


ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / "bench"
HARNESS = BENCH / "harness"
sys.path.insert(0, str(ROOT))
sys.path.insert(1, str(ROOT / "tests"))  # codegen_reference: the SymPy code-generation check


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
# first-phase targets, default arm (results.json: "targets6")
DEFAULT_ARM_TARGETS = {"tau_c_ns": 50.0, "tau_c_ratio": 12.0, "tau_py_us": 4.0,
                       "tau_py_ratio": 2.5, "tau_ops": 450, "derive_cold_s": 5.0,
                       "derive_nochange_s": 0.5}
# recursive-formulation targets, per arm: eq. 8 C / Pinocchio C++ ratio (at -O2) and op count, Python /
# Pinocchio-Python ratio, cold derive, generated .c size (KB = 1024 bytes) and gcc -O2 -c
# (results.json: "targets9")
RECURSIVE_TARGETS = {
    "tachi_dd3": {"c_ratio": 16.0, "ops": 259, "py_ratio": 4.5, "derive_s": 1.0},
    "ur5": {"c_ratio": 12.0, "ops": 800, "py_ratio": 1.5, "derive_s": 3.0, "c_kb": 150,
            "gcc_s": 5.0},
    "panda": {"c_ratio": 10.0, "ops": 1300, "py_ratio": 1.0, "derive_s": 5.0, "c_kb": 200,
              "gcc_s": 5.0},
}
RANDOM7_DERIVE_S_TARGET = 5.0     # the random 7-joint arm's cold derive, s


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


