"""The peers the generated code is measured against: Pinocchio (C++ and Python), CasADi, SymPy."""
from __future__ import annotations

import gc
import math
import time
from pathlib import Path

import numpy as np

from bench.common import (ARGS, ArmSpec, BenchError, C_FUNCS, State)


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
        # fewer than 3 joints (docs/generated-api.md, "Force estimate near singularities")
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


def noop(*args):
    return args


