"""The simulator's plant in C: Simulator.run's integration, one foreign call per control period.

sim/c/plant.c (and sim/c/plant_env.c, the environments) is sim.simulator's RK4
(runtime.fake_hardware.rk4_step) over the arm's generated forward dynamics and
sim.environments' forces, written in the same order of operations, so that on the C
backend (runtime.cmodel: the same generated C functions) a run gives the Python plant's
numbers bit for bit (tests/test_sim_cplant.py); it records the same fine samples
(t, q, qd, qdd, x, v, F, s, E, torque) into one array and flags the steps where an encoder
count changes, so that Python advances the encoder model (runtime.fake_hardware.EncoderModel,
its noise included) only there. The control instants (encoders, the controller, brakes,
the compute delay) stay in Python: a period whose held torque changes part-way (a delay
that is not a whole number of periods) is two calls.

THE RULE (python_reason): the plant runs in C when the arm is the C backend (double
scalars), coulomb is "smooth" or "sign", there are no disturbances and no external_torque,
and the environment is None or one of Free, PlanarSurface (Wall), CylinderWall, Ball,
Pendulum, Striker, Push, Hand, ForceSignal, or a Combined of them (exact classes: a
subclass may change the formulas; a Hand's RaisedCosinePath is evaluated in C, any other
path and ForceSignal's f are Python callables of t alone, sampled in Python at the RK4
stage times before each call), and the library builds;
anything else (stick-slip friction, disturbances, external_torque, subclasses, a nested
Combined, a float arm, no C compiler) runs the Python plant for the whole run, with
SimResult.info["plant_why"] saying why. Periods with the start-up brakes closed run the
Python steps (only the environment moves); the library is built on first use next to the
arm's own (generated/<arm>/.build/lib<arm>_plant.so, derive.cbuild with its stamp: rebuilt
when a source, plant.c or the flags change) and checked at load (runtime.clib.open_library,
plus plant.c's own digest).
"""
from __future__ import annotations

import ctypes
import hashlib
import json
import math
import os
import warnings

import numpy as np

from . import environments as E

C_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "c")
PLANT_C = os.path.join(C_DIR, "plant.c")
PLANT_ENV_C = os.path.join(C_DIR, "plant_env.c")
PLANT_H = os.path.join(C_DIR, "plant.h")
SOURCES = (PLANT_C, PLANT_ENV_C, PLANT_H)
MAX_ENV, NPAR, MAX_S, MAX_X = 8, 24, 16, 64          # plant.h
FREE, PLANE, CYLINDER, BALL, PENDULUM, STRIKER, PUSH, HAND, SIGNAL = range(9)
FD_FAILED, RECORD_FULL = 1, 2
FD_MESSAGE = ("forward_dynamics_cartesian: a pivot or divisor is not > 0 at this input "
              "(I(q) not positive definite, or a task-space singularity)")


class PlantNotice(UserWarning):
    """The C plant library could not be built or loaded: the Python plant runs instead."""


class Unsupported(Exception):
    """A part of the simulation has no C version (the message says which)."""


def source_sha256() -> str:
    """sha256 of plant.c, plant_env.c and plant.h (compiled into the library, compared at
    load)."""
    h = hashlib.sha256()
    for p in SOURCES:
        with open(p, "rb") as fh:
            h.update(hashlib.sha256(fh.read()).hexdigest().encode())
    return h.hexdigest()


# ---------------------------------------------------------------------- environments
def _hand(e):
    full = e.bilateral or e.u is None
    path = e.path
    par = [e.k, e.b, 1.0 if full else 0.0, *(e.u if not full else (0.0, 0.0, 0.0))]
    if type(path) is E.RaisedCosinePath:            # evaluated in C
        return HAND, par + [1.0, *path.start, *path.u, path.t_on, path.Tp, path.amp,
                            path.gap], None

    def sample(t):
        hp, hv = path(t)
        return (hp[0], hp[1], hp[2], hv[0], hv[1], hv[2])
    return HAND, par + [0.0], (6, sample)


def _signal(e):
    f = e.f
    return SIGNAL, list(e.u), (1, lambda t: (f(t),))


_KINDS = {
    E.Free: lambda e: (FREE, [], None),
    E.PlanarSurface: lambda e: (PLANE, [*e.n, *e.point, e.k, e.b, float(e.hc), e.exp], None),
    E.CylinderWall: lambda e: (CYLINDER, [e.R, e.k, e.b, e.tip, float(e.hc), e.exp], None),
    E.Ball: lambda e: (BALL, [*e.c, e.rho, e.k, e.b, e.tip, float(e.hc), e.exp], None),
    E.Pendulum: lambda e: (PENDULUM, [*e.pivot, *e.u, e.L, e.m, e.Ip, e.cp, e.rho, e.k, e.b,
                                      float(e.hc), e.exp, e.g], None),
    E.Striker: lambda e: (STRIKER, [*e.u, e.m, e.k, e.b], None),
    E.Push: lambda e: (PUSH, [*e.F, e.t_on, e.t_off, e.ramp], None),
    E.Hand: _hand,
    E.ForceSignal: _signal,
}


def env_program(env) -> dict:
    """The C description of an environment: kinds, parameters, state and sample offsets, the
    Python samplers of the time-only inputs. Raises Unsupported naming what has no C twin."""
    if env is None:
        return {"parts": [], "combined": 0, "has_energy": 0, "ns": 0, "nx": 0, "samplers": []}
    combined = type(env) is E.Combined
    parts = list(env.envs) if combined else [env]
    if len(parts) > MAX_ENV:
        raise Unsupported(f"a Combined of {len(parts)} environments (the C plant takes {MAX_ENV})")
    out, samplers, soff, xoff = [], [], 0, 0
    for e in parts:
        make = _KINDS.get(type(e))
        if make is None:
            raise Unsupported(f"environment {type(e).__module__}.{type(e).__qualname__} has no C "
                              "version")
        kind, par, sampled = make(e)
        ns = len(e.initial_state())
        if ns != (2 if kind in (PENDULUM, STRIKER) else 0):
            raise Unsupported(f"{type(e).__name__} with {ns} states")
        out.append((kind, [float(x) for x in par], soff, xoff))
        if sampled is not None:
            samplers.append(sampled[1])
            xoff += sampled[0]
        soff += ns
    if soff > MAX_S or xoff > MAX_X:
        raise Unsupported("more environment states or sampled inputs than the C plant takes")
    return {"parts": out, "combined": int(combined), "has_energy": int(hasattr(env, "energy")),
            "ns": soff, "nx": xoff, "samplers": samplers}


# ---------------------------------------------------------------------- the library
_LIBS: dict = {}


def _structs(n):
    d, i, ll, vp = ctypes.c_double, ctypes.c_int, ctypes.c_longlong, ctypes.c_void_p

    class Model(ctypes.Structure):
        _fields_ = [("n", i), ("ns", i), ("nenv", i), ("combined", i), ("coulomb", i),
                    ("has_energy", i), ("nx", i), ("enc_skip", i), ("h", d), ("cv", d),
                    ("Cr", d * n), ("enc_delta", d * n), ("enc_off", d * n),
                    ("enc_level", ll * n), ("kind", i * MAX_ENV), ("soff", i * MAX_ENV),
                    ("xoff", i * MAX_ENV), ("par", (d * NPAR) * MAX_ENV)]

    class Args(ctypes.Structure):
        _fields_ = [("t", d), ("q", d * n), ("qd", d * n), ("s", d * MAX_S), ("tau", d * n),
                    ("x", vp), ("rec", vp), ("rec_row", ll), ("rec_cap", ll), ("tq", vp),
                    ("flags", vp), ("k_fine", ll), ("m", i), ("record_every", i), ("nflag", i)]
    return Model, Args


def _lock(path):
    """An exclusive lock file (POSIX) around a build: worker processes build once."""
    try:
        import fcntl
    except ImportError:                  # no fcntl: the build's atomic rename still holds
        return None
    fh = open(path, "a")
    fcntl.flock(fh, fcntl.LOCK_EX)
    return fh


def library(arm):
    """(ctypes library, Model, Args) of the arm's plant, building it on first use; raises
    Unsupported (one line) when it cannot be built or loaded."""
    path = getattr(arm, "LIBRARY", None)
    if not path:
        raise Unsupported("the arm's C backend has no library path")
    gen_dir = os.path.dirname(os.path.dirname(os.path.abspath(path)))
    module = os.path.basename(gen_dir)
    try:
        key = (gen_dir, os.stat(os.path.join(gen_dir, "manifest.json")).st_mtime_ns,
               *(os.stat(p).st_mtime_ns for p in SOURCES))
    except OSError as e:
        raise Unsupported(f"{gen_dir}: {e}") from None
    hit = _LIBS.get(key)
    if hit is None:
        try:
            hit = _LIBS[key] = _load(gen_dir, module, int(arm.N_JOINTS))
        except Unsupported as e:
            hit = _LIBS[key] = e
            warnings.warn(f"{e}; the simulator integrates in Python", PlantNotice, stacklevel=3)
    if isinstance(hit, Exception):
        raise hit
    return hit


def _load(gen_dir, module, n):
    from derive.cbuild import BuildError, build
    from runtime.clib import open_library
    from runtime.errors import ModelLoadError
    with open(os.path.join(gen_dir, "manifest.json")) as fh:
        if json.load(fh).get("c_scalar") == "float":
            raise Unsupported(f"{gen_dir}: a float (--c-scalar float) arm; the C plant is double")
    sha = source_sha256()
    out = os.path.join(gen_dir, ".build", f"lib{module}_plant.so")
    defines = [f"PLANT_ARM={module}", f"PLANT_N={n}", f'PLANT_HEADER="{module}.h"',
               f'PLANT_SOURCE_SHA256="{sha}"']
    try:
        os.makedirs(os.path.dirname(out), exist_ok=True)
        lock = _lock(out + ".lock")
        try:
            lib_path = build(gen_dir, extra_sources=SOURCES[:2], defines=defines, library=out)
        finally:
            if lock is not None:
                lock.close()
        lib = open_library(gen_dir, module, str(lib_path))
    except (BuildError, ModelLoadError, OSError) as e:
        raise Unsupported(f"the C plant library of {module}: {str(e).splitlines()[0]}") from None
    fn = lib.plant_source_sha256
    fn.restype, fn.argtypes = ctypes.c_char_p, []
    Model, Args = _structs(n)
    sizes = (ctypes.c_int * 2)()
    lib.plant_sizes.argtypes = [ctypes.c_void_p]
    lib.plant_sizes(sizes)
    if fn().decode() != sha or list(sizes) != [ctypes.sizeof(Model), ctypes.sizeof(Args)]:
        raise Unsupported(f"{lib_path}: refused, built from other sim/c/plant sources")
    for name in ("plant_segment", "plant_record"):
        f = getattr(lib, name)
        f.argtypes, f.restype = [ctypes.POINTER(Model), ctypes.POINTER(Args)], ctypes.c_int
    lib.plant_force.argtypes = [ctypes.POINTER(Model), ctypes.c_double] + [ctypes.c_void_p] * 6
    lib.plant_force.restype = ctypes.c_int
    lib.plant_energy_env.argtypes = [ctypes.POINTER(Model), ctypes.c_void_p, ctypes.c_void_p]
    lib.plant_energy_env.restype = ctypes.c_double
    lib.plant_hypot.argtypes, lib.plant_hypot.restype = [ctypes.c_int, ctypes.c_void_p], \
        ctypes.c_double
    return lib, Model, Args


def python_reason(sim):
    """None when sim's run can integrate in C (then sim._cplant holds what it needs), else
    why not (THE RULE of the module doc); Simulator(plant="c") raises ValueError instead."""
    if sim.plant == "python":
        return "plant='python'"
    try:
        arm = sim.arm
        if getattr(arm, "BACKEND", "python") != "c":
            raise Unsupported("the arm is the generated Python (runtime.model backend 'python')")
        if sim.coulomb not in ("smooth", "sign"):
            raise Unsupported(f"coulomb={sim.coulomb!r} has no C version (sim/stickslip.py)")
        if sim.disturbances:
            raise Unsupported("disturbances (joint torques of Python objects)")
        if sim.external_torque is not None:
            raise Unsupported("external_torque (a Python callable)")
        prog = env_program(sim.env)
        sim._cplant = (library(arm), prog)
    except Unsupported as e:
        if sim.plant == "c":
            raise ValueError(f"Simulator(plant='c'): {e}") from None
        return str(e)
    return None


def model_struct(sim, Model, prog):
    """The plant_model of a simulator (its arm, environment, Coulomb model, encoders)."""
    M = Model()
    n = sim.n
    M.n, M.ns, M.nenv, M.combined = n, prog["ns"], len(prog["parts"]), prog["combined"]
    M.coulomb, M.cv, M.h = (1 if sim.coulomb == "smooth" else 0), sim.coulomb_velocity, sim.dt
    M.has_energy, M.nx = prog["has_energy"], prog["nx"]
    M.Cr[0:n] = [float(c) for c in sim.Cr]
    enc = sim.enc
    from runtime.fake_hardware import EncoderModel
    M.enc_skip = int(type(enc) is EncoderModel and not enc.angle_noise)
    if M.enc_skip:
        M.enc_delta[0:n] = enc.delta
        M.enc_off[0:n] = enc.offset
    for e, (kind, par, soff, xoff) in enumerate(prog["parts"]):
        M.kind[e], M.soff[e], M.xoff[e] = kind, soff, xoff
        M.par[e][0:len(par)] = par
    return M


# ---------------------------------------------------------------------- the run
def run(sim, t_end, progress, stop_on_divergence):
    """Simulator.run with the integration in C (same loop, same records, same result)."""
    (lib, Model, Args), prog = sim._cplant
    n, h, nsub, every = sim.n, sim.dt, sim.nsub, sim.record_every
    M = model_struct(sim, Model, prog)
    q, qd = list(sim.q0), list(sim.qd0)
    s = list(sim.env.initial_state()) if sim.env is not None else []
    ns, nx, samplers = len(s), prog["nx"], prog["samplers"]
    enc = sim.enc
    enc.reset(q, 0.0)
    brakes, braked, released = sim.brakes, False, False
    if brakes is not None:
        brakes.reset()
    if hasattr(sim.ctrl, "reset") and getattr(sim.ctrl, "steps", 0):
        sim.ctrl.reset()
    nsteps = int(round(t_end / sim.period))
    W = 2 + 4 * n + 9 + ns
    rec = np.empty((-(-nsteps * nsub // every) + 2, W))
    xbuf = (ctypes.c_double * max(1, (2 * nsub + 1) * nx))()
    tq = (ctypes.c_double * ((nsub + 1) * (n + 1)))()
    flags = (ctypes.c_int * nsub)()
    A = Args()
    A.rec, A.rec_row, A.rec_cap = rec.ctypes.data, 0, rec.shape[0]
    A.x, A.tq, A.flags = ctypes.addressof(xbuf), ctypes.addressof(tq), ctypes.addressof(flags)
    A.record_every = every
    pM, pA = ctypes.byref(M), ctypes.byref(A)
    segment, record_c = lib.plant_segment, lib.plant_record
    crec = {k: [] for k in ("tc", "tau", "Fe", "X0", "qe", "qde", "qdde")}
    tau_now, pending = [0.0] * n, []
    est = getattr(sim.ctrl, "estimator", None)
    diverged, t, k_fine = False, 0.0, 0

    def sample(t, m):
        """The time-only inputs at t_j, t_j + h/2 (j < m) and t_m, as the RK4 stages ask."""
        vals, tt = [], t
        for _ in range(m):
            for ts in (tt, tt + 0.5 * h):
                for f in samplers:
                    vals.extend(f(ts))
            tt = tt + h
        for f in samplers:
            vals.extend(f(tt))
        xbuf[0:len(vals)] = vals

    def load(t, q, qd, s, tau):
        A.t = t
        A.q[0:n], A.qd[0:n], A.tau[0:n] = q, qd, tau
        if ns:
            A.s[0:ns] = s

    def check(rc):
        if rc == FD_FAILED:
            raise ZeroDivisionError(FD_MESSAGE)
        if rc:
            raise RuntimeError(f"sim/c/plant.c: error {rc} (record buffer {rec.shape[0]} rows)")

    def record_py(t, q, qd, s, tau):          # a braked step's record, as Simulator.run's
        _, _, F, p, v = sim._deriv(t, q, qd, s, tau)
        i = A.rec_row
        rec[i] = [t, *q, *qd, *([0.0] * n), *p, *v, *F, *s, sim.energy(q, qd, s), *tau]
        A.rec_row = i + 1

    for k in range(nsteps):
        t = k * sim.period
        cmd = sim._control_instant(t, crec, est)
        if brakes is not None and brakes.engaged:
            braked = brakes.update(t, cmd)
            released = not braked
        if sim.delay_steps == 0:
            tau_now = cmd
        else:
            pending.append((k_fine + sim.delay_steps, cmd))
        if progress is not None:
            progress(t)
        j = 0
        while j < nsub:
            while pending and pending[0][0] <= k_fine:
                tau_now = pending.pop(0)[1]
            if braked:                      # locked: Simulator.run's own step
                if k_fine % every == 0:
                    record_py(t, q, qd, s, tau_now)
                if ns:
                    s = sim._rk4(t, q, qd, s, tau_now, h)[2]
                enc.advance(t, q, t + h, q)
                t += h
                k_fine += 1
                j += 1
                continue
            if released:
                brakes.residual = brakes.held_torque(
                    sim.arm, q, sim._ext_tau(t, q, qd, tau_now), sim._env_force(t, q, qd, s))
                released = False
            m = nsub - j
            if pending:
                m = max(1, min(m, pending[0][0] - k_fine))
            load(t, q, qd, s, tau_now)
            if nx:
                sample(t, m)
            A.m, A.k_fine = m, k_fine
            if M.enc_skip:
                M.enc_level[0:n] = [js.level for js in enc.joints]
            check(segment(pM, pA))
            if A.nflag:
                w = n + 1
                for i in range(m):
                    if flags[i]:
                        a, b = tq[i * w:(i + 1) * w], tq[(i + 1) * w:(i + 2) * w]
                        enc.advance(a[0], a[1:], b[0], b[1:])
            t, q, qd = A.t, A.q[0:n], A.qd[0:n]
            s = A.s[0:ns]
            k_fine += m
            j += m
        if not all(math.isfinite(x) for x in q + qd) or \
                max(abs(x) for x in qd) > sim.divergence_speed:
            diverged = True
            if stop_on_divergence:
                break
    if not diverged:
        load(t, q, qd, s, tau_now)
        if nx:
            sample(t, 0)
        check(record_c(pM, pA))
    return sim._result(fine_arrays(rec[:A.rec_row], n, ns), crec, diverged,
                       {"plant": "c", "plant_why": None})


def fine_arrays(R, n, ns) -> dict:
    """The record rows [t, q, qd, qdd, x, v, F, s, E, tau] as Simulator.run's arrays."""
    N = R.shape[0]
    if N == 0:
        z = np.zeros((0, 3))
        return {"t": np.asarray([]), "q": z, "qd": z, "qdd": z, "x": z, "v": z, "F": z,
                "ta": z, "E": np.asarray([]), "s": np.zeros((0, ns))}
    cols, out, c = (("q", n), ("qd", n), ("qdd", n), ("x", 3), ("v", 3), ("F", 3), ("s", ns),
                    ("E", 1), ("ta", n)), {"t": R[:, 0].copy()}, 1
    for key, w in cols:
        out[key] = R[:, c:c + w].copy()
        c += w
    out["E"] = out["E"][:, 0].copy()
    return out
