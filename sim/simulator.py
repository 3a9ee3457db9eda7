"""Closed-loop simulation of a direct-drive arm, an environment and the runtime controller.

The *true* arm is integrated with the generated forward dynamics (eq. 1 solved for qdd):

    qdd = I(q)^-1 (Ta + J(q)^T Fe - Dv qd - C(q, qd))      (forward_dynamics_cartesian)

where ``Fe`` is the world-frame cartesian force the environment applies at the
end-effector point.  Integration is fixed-step classical RK4 with step ``dt``
(default 0.1 ms, 35 sub-steps per 3.5 ms control period); the environment's own states
(a pendulum, ...) are integrated in the same RK4 state vector.  ``tests/test_sim_core.py``
shows the step has converged (halving it changes a free swing and a stiff contact by far
less than the quantities the experiments measure).

The controller runs at its own period ``controller.period``.  At each control instant
``t_k = k T`` the encoder model (:mod:`sim.encoder`) is sampled and the controller's
``step(t, now_ticks, counts, edge_ticks)`` -- the runtime's ImpedanceController
interface -- returns the joint torques, which are held constant (zero-order hold) over
``[t_k + delay, t_{k+1} + delay)`` and clipped at the arm's torque limits (the
amplifier).  ``compute_delay`` (s) is the sample-to-torque delay: by default one control
period (``"one_sample"``: the torque computed from the sample at t_k is written at t_{k+1},
as on the paper's hardware, where a step's computation fills the period); 0 writes it at the
sample instant (the idealised loop); any value in [0, 4 T] (rounded to the integration step).
The RK4 step and the encoder model are runtime.fake_hardware's (one implementation).

Any object with ``period`` and ``step(t, now_ticks, counts, edge_ticks) -> (tau, Fe)``
can be the controller (tests use a trivial one); the experiments use
``runtime.controller.ImpedanceController``.
"""
from __future__ import annotations

import math
import os
from operator import mul
from dataclasses import dataclass, field

import numpy as np

from runtime.fake_hardware import EncoderModel, rk4_step

from . import cplant
from .progress import Progress


#: The simulator's backend: "auto" (the default: the generated C through runtime.cmodel and
#: the C control step where the arm's library is built, else Python) or "python" (the pure
#: Python reference everywhere). The environment variable reaches the worker processes too.
BACKEND_ENV = "TACHI_SIM_BACKEND"


#: the default of Simulator(plant=): "auto" (C where sim.cplant can), "python" or "c"
PLANT_ENV = "TACHI_SIM_PLANT"


def sim_backend() -> str:
    b = os.environ.get(BACKEND_ENV, "auto")
    if b not in ("auto", "python"):
        raise ValueError(f"{BACKEND_ENV}={b!r}: must be auto or python")
    return b


def load_arm_module(arm="tachi_dd3"):
    """The generated model for an arm name / directory / .py (runtime.model loader), on the
    simulator's backend (sim_backend)."""
    if hasattr(arm, "forward_dynamics_cartesian"):
        return arm
    import warnings
    from runtime.model import BackendNotice, load_generated
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BackendNotice)
        return load_generated(arm, backend=sim_backend())


def _matvec(J, v):
    """J v for a flat row-major 3 x n J (sum(map(mul)): the same sums in the same order as
    a generator expression, bit for bit, at half the cost; the plant calls it 5 times a
    fine step)."""
    n = len(v)
    return [sum(map(mul, J[0:n], v)), sum(map(mul, J[n:2 * n], v)),
            sum(map(mul, J[2 * n:3 * n], v))]


@dataclass
class SimResult:
    """Recorded trajectories (numpy arrays; fine = every integration step)."""
    t: np.ndarray            # (N,) fine time, s
    q: np.ndarray            # (N, n) true joint angles, rad
    qd: np.ndarray           # (N, n) true joint rates, rad/s
    qdd: np.ndarray          # (N, n) true joint accelerations, rad/s^2
    x: np.ndarray            # (N, 3) end-effector position, world cartesian, m
    v: np.ndarray            # (N, 3) end-effector velocity, m/s
    F: np.ndarray            # (N, 3) true contact force on the end-effector, world, N
    s: np.ndarray            # (N, ns) environment states
    energy: np.ndarray       # (N,) arm kinetic + potential + environment stored energy, J
    tau_applied: np.ndarray  # (N, n) torque acting on the arm (after amplifier clipping), N*m
    tc: np.ndarray           # (K,) control instants, s
    tau: np.ndarray          # (K, n) controller output torques, N*m
    Fe_est: np.ndarray       # (K, 3) controller force estimate (controller's task space)
    X0: np.ndarray           # (K, 3) controller reference (controller's task space), or nan
    q_est: np.ndarray        # (K, n) controller's angle estimates (nan if not exposed)
    qd_est: np.ndarray       # (K, n)
    qdd_est: np.ndarray      # (K, n)
    fault: int = 0           # controller fault code at the end (0 = none)
    diverged: bool = False   # the state became non-finite or left the physical range
    info: dict = field(default_factory=dict)

    def at_ctrl(self, a):
        """Fine-grid array `a` sampled at the control instants (nearest earlier sample)."""
        idx = np.searchsorted(self.t, self.tc - 1e-12)
        idx = np.clip(idx, 0, len(self.t) - 1)
        return a[idx]


class Simulator:
    """Arm + environment + encoders + controller in the loop.

    arm: generated module of the TRUE arm (or a name for runtime.model.load_generated).
    controller: runtime ImpedanceController (or anything with period and step()).
    environment: sim.environments object or None (free space).
    encoder: EncoderModel; default: the arm's counts per revolution on a 1 MHz clock.
    dt: integration step, s (rounded down so that it divides the control period).
    q0, qd0: initial true state (default: zeros, one per joint).
    torque_limits: amplifier clipping (default: the arm file's limits; None to disable
        pass math.inf values).
    compute_delay: s between the sample and the torque output, 0 <= delay <= 4 periods, or
        "one_sample" (default) = one period (see the module doc).
    record_every: keep one fine sample every this many integration steps.
    coulomb: "smooth" (default) replaces the true arm's Coulomb term Cr sgn(qd) by
        Cr tanh(qd / coulomb_velocity): the discontinuous sign makes any fixed-step
        integrator chatter at rest and the resting pose depend on the step; "sign" keeps
        the generated model exactly.  The controller's model is not affected.
    coulomb_velocity: rad/s, the tanh width (5e-3 default, far below the speeds of the
        experiments; stable with RK4 at dt = 0.1 ms for this arm).
        coulomb="stick_slip" is true dry friction (sim/stickslip.py): a joint at rest sticks
        while the torque needed to hold it is below its static limit
        stiction_ratio * Cr, and slips with the kinetic Cr against its motion otherwise.
    stiction_ratio: static over kinetic friction for "stick_slip" (>= 1; 1 default, as a
        URDF's single `friction` value and MuJoCo's frictionloss).
    disturbances: objects with ``joint_torque(arm, t, q, qd) -> n torques`` (N*m) added to
        the arm's drive torque, e.g. sim.environments.Twist (a moment on the tool); the
        attribute ``external_torque`` (a function f(t, q, qd)) is one more.
    brakes: None (default: the arm is free from t = 0) or a sim.brakes.Brakes: every joint
        locked at q0 from t = 0 until the controller's torque has settled at its holding
        torque, then released (real arms' start-up; SimResult.info gets brake_release_s,
        brake_residual_Nm and brakes_settled). The environment's states move on meanwhile
        (their force on the locked arm goes to the brakes too). Needs qd0 = 0.
    plant: "auto" (default; $TACHI_SIM_PLANT sets another): the integration runs in C
        (sim.cplant: one call per control period, the same numbers) wherever
        sim.cplant.python_reason finds nothing it lacks, else in Python; "python": always the Python plant (the reference); "c": C or a
        ValueError naming what is missing. SimResult.info["plant"] says which one ran and
        info["plant_why"] why not C.
    """

    def __init__(self, arm, controller, environment=None, encoder=None, dt=1e-4,
                 q0=None, qd0=None, torque_limits="arm",
                 compute_delay="one_sample", record_every=1, divergence_speed=100.0,
                 coulomb="smooth", coulomb_velocity=5e-3, stiction_ratio=1.0,
                 disturbances=(), brakes=None, plant=None):
        self.arm = load_arm_module(arm)
        plant = os.environ.get(PLANT_ENV, "auto") if plant is None else plant
        if plant not in ("auto", "python", "c"):
            raise ValueError(f"plant must be 'auto', 'python' or 'c', got {plant!r}")
        self.plant = plant
        self.ctrl = controller
        self.env = environment
        self.n = self.arm.N_JOINTS
        if encoder is None:
            encoder = EncoderModel(self.arm.ENCODER_COUNTS_PER_REV)
        self.enc = encoder
        self.period = float(controller.period)
        self.nsub = max(1, int(math.ceil(self.period / dt - 1e-9)))
        self.dt = self.period / self.nsub
        if compute_delay == "one_sample":
            compute_delay = self.period
        if not (isinstance(compute_delay, (int, float)) and 0.0 <= compute_delay <= 4 * self.period + 1e-15):
            raise ValueError(f"compute_delay must be 'one_sample' or a number of s in [0, 4 T], "
                             f"got {compute_delay!r}")
        self.compute_delay = float(compute_delay)
        self.delay_steps = int(round(compute_delay / self.dt))
        if torque_limits == "arm":
            torque_limits = self.arm.TORQUE_LIMITS
        self.tlim = [math.inf] * self.n if torque_limits is None else [float(x) for x in torque_limits]
        self.q0 = [0.0] * self.n if q0 is None else [float(x) for x in q0]
        self.qd0 = [0.0] * self.n if qd0 is None else [float(x) for x in qd0]
        if len(self.q0) != self.n or len(self.qd0) != self.n:
            raise ValueError(f"q0 and qd0 need {self.n} values (one per joint)")
        if brakes is not None and any(self.qd0):
            raise ValueError("brakes hold the arm at rest: qd0 must be 0 with brakes")
        self.brakes = brakes
        self.record_every = int(record_every)
        self.divergence_speed = float(divergence_speed)
        self.external_torque = None     # optional f(t, q, qd) -> joint torque (disturbance)
        self.disturbances = tuple(disturbances)
        for d in self.disturbances:
            if hasattr(d, "check"):
                d.check(self.arm)
        if coulomb not in ("smooth", "sign", "stick_slip"):
            raise ValueError(f"coulomb must be 'smooth', 'sign' or 'stick_slip', got {coulomb!r}")
        self.coulomb = coulomb
        self.coulomb_velocity = float(coulomb_velocity)
        # Cr per joint from the generated friction(qd) = Dv qd + Cr sgn(qd)
        f1 = self.arm.friction([1.0] * self.n)
        f2 = self.arm.friction([2.0] * self.n)
        self.Cr = [2.0 * a - b for a, b in zip(f1, f2)]
        self.stick = None
        if coulomb == "stick_slip":
            from .stickslip import StickSlip
            self.stick = StickSlip(self.arm, self.Cr, stiction_ratio)

    # ------------------------------------------------------------------ dynamics
    def _ee(self, q, qd):
        arm = self.arm
        p = arm.fk_cartesian(q)
        J = arm.jacobian_cartesian(q)
        return p, _matvec(J, qd)

    def _deriv(self, t, q, qd, s, tau):
        p, v = self._ee(q, qd)
        if self.env is not None:
            F, sd = self.env.force(t, p, v, s)
            F = (float(F[0]), float(F[1]), float(F[2]))
        else:
            F, sd = (0.0, 0.0, 0.0), []
        tau = self._ext_tau(t, q, qd, tau)
        if self.stick is not None:
            qdd = self.stick.qdd(q, qd, tau, F)
            return qdd, sd, F, p, v
        if self.coulomb == "smooth":
            # add back the generated Cr sgn(qd), subtract the smooth Cr tanh(qd / v)
            cv = self.coulomb_velocity
            tau = [tau[i] + self.Cr[i] * (float((qd[i] > 0.0) - (qd[i] < 0.0))
                                          - math.tanh(qd[i] / cv)) for i in range(self.n)]
        qdd = self.arm.forward_dynamics_cartesian(q, qd, tau, F)
        return qdd, sd, F, p, v

    def _ext_tau(self, t, q, qd, tau):
        """The applied torque plus the disturbances (`disturbances`, `external_torque`)."""
        if self.external_torque is not None:
            tx = self.external_torque(t, q, qd)
            tau = [tau[i] + tx[i] for i in range(self.n)]
        for d in self.disturbances:
            tx = d.joint_torque(self.arm, t, q, qd)
            tau = [tau[i] + tx[i] for i in range(self.n)]
        return tau

    def _env_force(self, t, q, qd, s):
        if self.env is None:
            return (0.0, 0.0, 0.0)
        p, v = self._ee(q, qd)
        F, _ = self.env.force(t, p, v, s)
        return (float(F[0]), float(F[1]), float(F[2]))

    def _rk4(self, t, q, qd, s, tau, h):
        def deriv(tt, qq, vv, ss):
            qdd, sd, _, _, _ = self._deriv(tt, qq, vv, ss, tau)
            return qdd, sd
        return rk4_step(deriv, t, q, qd, s, h)

    def energy(self, q, qd, s):
        T, V = self.arm.energy(q, qd)
        E = T + V
        if self.env is not None and hasattr(self.env, "energy"):
            p, _ = self._ee(q, qd)
            E += self.env.energy(p, s)
        return E

    # ------------------------------------------------------------------ run
    def run(self, t_end: float, progress=None, stop_on_divergence=True) -> SimResult:
        """Simulate [0, t_end]. `progress(t)` is called once per control step if given;
        by default a run longer than a few seconds of wall time prints a line every few
        seconds to stderr (sim.progress; TACHI_QUIET=1 or progress=False silences it)."""
        if progress is None:
            progress = Progress(f"sim: {getattr(self.arm, 'ARM_NAME', 'arm')}", t_end)
        elif progress is False:
            progress = None
        why = cplant.python_reason(self)
        if why is None:
            return cplant.run(self, t_end, progress, stop_on_divergence)
        n = self.n
        q, qd = list(self.q0), list(self.qd0)
        s = list(self.env.initial_state()) if self.env is not None else []
        ns = len(s)
        self.enc.reset(q, 0.0)
        if self.stick is not None:
            self.stick.reset(qd)
        brakes, braked, released = self.brakes, False, False
        if brakes is not None:
            brakes.reset()
        if hasattr(self.ctrl, "reset") and getattr(self.ctrl, "steps", 0):
            self.ctrl.reset()
        nsteps = int(round(t_end / self.period))
        h = self.dt
        rec = {k: [] for k in ("t", "q", "qd", "qdd", "x", "v", "F", "s", "E", "ta")}
        crec = {k: [] for k in ("tc", "tau", "Fe", "X0", "qe", "qde", "qdde")}
        tau_now = [0.0] * n                  # torque acting on the arm
        pending = []                         # (fine step index, torque) waiting for the delay
        est = getattr(self.ctrl, "estimator", None)
        diverged = False
        t = 0.0
        k_fine = 0

        def record(t, q, qd, s, tau, locked=False):
            qdd, _, F, p, v = self._deriv(t, q, qd, s, tau)
            if locked:
                qdd = [0.0] * n
            rec["t"].append(t)
            rec["q"].append(q)
            rec["qd"].append(qd)
            rec["qdd"].append(qdd)
            rec["x"].append(p)
            rec["v"].append(v)
            rec["F"].append(list(F))
            rec["s"].append(s)
            rec["E"].append(self.energy(q, qd, s))
            rec["ta"].append(list(tau))

        for k in range(nsteps):
            t = k * self.period
            cmd = self._control_instant(t, crec, est)
            if brakes is not None and brakes.engaged:
                braked = brakes.update(t, cmd)
                released = not braked
            if self.delay_steps == 0:
                tau_now = cmd
            else:
                pending.append((k_fine + self.delay_steps, cmd))
            if progress is not None:
                progress(t)
            # --- integrate over the period
            for j in range(self.nsub):
                while pending and pending[0][0] <= k_fine:
                    tau_now = pending.pop(0)[1]
                if braked:                     # locked: the torque goes to the brakes
                    if k_fine % self.record_every == 0:
                        record(t, q, qd, s, tau_now, locked=True)
                    if ns:                     # the environment moves on (a striker, ...)
                        s = self._rk4(t, q, qd, s, tau_now, h)[2]
                    self.enc.advance(t, q, t + h, q)
                    t += h
                    k_fine += 1
                    continue
                if released:                   # the torque the brakes carried, handed over
                    brakes.residual = brakes.held_torque(
                        self.arm, q, self._ext_tau(t, q, qd, tau_now), self._env_force(t, q, qd, s))
                    released = False
                if self.stick is not None:     # stick or slip, per joint, for this step
                    self.stick.modes(q, qd, self._ext_tau(t, q, qd, tau_now),
                                     self._env_force(t, q, qd, s))
                if k_fine % self.record_every == 0:
                    record(t, q, qd, s, tau_now)
                qn, vn, sn = self._rk4(t, q, qd, s, tau_now, h)
                if self.stick is not None:     # a slipping joint whose rate crossed 0 stops
                    vn = self.stick.stops(vn)
                tn = t + h
                self.enc.advance(t, q, tn, qn)
                q, qd, s, t = qn, vn, sn, tn
                k_fine += 1
            if not all(math.isfinite(x) for x in q + qd) or \
                    max(abs(x) for x in qd) > self.divergence_speed:
                diverged = True
                if stop_on_divergence:
                    break
        if not diverged:
            record(t, q, qd, s, tau_now)
        A = lambda key, w=None: (np.asarray(rec[key], dtype=float) if rec[key]
                                 else np.zeros((0, w or 3)))
        fine = {k: A(k) for k in ("q", "qd", "qdd", "x", "v", "F", "ta")}
        fine.update(t=np.asarray(rec["t"]), E=np.asarray(rec["E"]),
                    s=np.asarray(rec["s"], dtype=float).reshape(len(rec["t"]), ns))
        return self._result(fine, crec, diverged, {"plant": "python", "plant_why": why})

    def _control_instant(self, t, crec, est):
        """Sample the encoders at t, run the controller, record its outputs in crec; returns
        the command after the amplifier's clipping."""
        readings = self.enc.read(t)
        now = readings[0].sample_tick
        counts = [r.count for r in readings]
        edges = [r.last_edge_tick if r.last_edge_tick is not None else -1 for r in readings]
        if getattr(self.ctrl, "needs_prev_edges", False):    # the single_interval estimator
            prev = [r.prev_edge_tick if r.prev_edge_tick is not None else -1 for r in readings]
            out_tau, out_Fe = self.ctrl.step(t, now, counts, edges, prev)
        else:
            out_tau, out_Fe = self.ctrl.step(t, now, counts, edges)
        cmd = [max(-self.tlim[i], min(self.tlim[i], float(out_tau[i]))) for i in range(self.n)]
        crec["tc"].append(t)
        crec["tau"].append(list(out_tau))
        crec["Fe"].append(list(out_Fe))
        X0 = getattr(self.ctrl, "X0", None)
        crec["X0"].append(list(X0) if X0 is not None else [math.nan] * 3)
        if est is not None:
            crec["qe"].append(list(est.q))
            crec["qde"].append(list(est.qd))
            crec["qdde"].append(list(est.qdd))
        return cmd

    def _result(self, fine, crec, diverged, info) -> SimResult:
        """The SimResult of a run: `fine` the fine-grid arrays (t, q, qd, qdd, x, v, F, s, E,
        ta), crec the control-instant lists."""
        K = len(crec["tc"])
        C = lambda key: (np.asarray(crec[key], dtype=float) if crec[key]
                         else np.full((K, 3), np.nan))
        info = {"dt": self.dt, "period": self.period, "compute_delay": self.compute_delay, **info}
        brakes = self.brakes
        if brakes is not None:
            info.update(brake_release_s=brakes.release_time, brakes_settled=brakes.settled,
                        brake_residual_Nm=brakes.residual)
        return SimResult(t=fine["t"], q=fine["q"], qd=fine["qd"], qdd=fine["qdd"], x=fine["x"],
                         v=fine["v"], F=fine["F"], s=fine["s"], energy=fine["E"],
                         tau_applied=fine["ta"], tc=np.asarray(crec["tc"]), tau=C("tau"),
                         Fe_est=C("Fe"), X0=C("X0"), q_est=C("qe"), qd_est=C("qde"),
                         qdd_est=C("qdde"), fault=int(getattr(self.ctrl, "fault", 0) or 0),
                         diverged=diverged, info=info)


# ---------------------------------------------------------------------- helpers
def ik_cartesian(arm, x, q_guess=(0.0, 0.6, -1.2), iters=50):
    """Joint angles putting the end-effector at world point x (Newton on fk_cartesian;
    for n != 3 joints the minimum-norm step, so q stays near q_guess)."""
    q = np.array(q_guess, dtype=float)
    n = len(q)
    x = np.asarray(x, dtype=float)
    for _ in range(iters):
        e = x - np.asarray(arm.fk_cartesian(list(q)))
        if np.linalg.norm(e) < 1e-13:
            break
        J = np.asarray(arm.jacobian_cartesian(list(q))).reshape(3, n)
        q = q + (np.linalg.solve(J, e) if n == 3 else np.linalg.lstsq(J, e, rcond=None)[0])
    if np.linalg.norm(x - np.asarray(arm.fk_cartesian(list(q)))) > 1e-9:
        raise ValueError(f"ik_cartesian did not converge for {x}")
    return [float(v) for v in q]


def cart_to_cyl(x):
    """World cartesian point(s) -> cylindrical (r, phi, z) about the base z axis."""
    x = np.asarray(x, dtype=float)
    r = np.hypot(x[..., 0], x[..., 1])
    return np.stack([r, np.arctan2(x[..., 1], x[..., 0]), x[..., 2]], axis=-1)


def cyl_to_cart(c):
    c = np.asarray(c, dtype=float)
    return np.stack([c[..., 0] * np.cos(c[..., 1]), c[..., 0] * np.sin(c[..., 1]), c[..., 2]],
                    axis=-1)


def force_cart_to_cyl(x, F):
    """World force(s) F at point(s) x -> generalized cylindrical force (F_r, tau_phi, F_z).

    tau_phi = r F_t (N*m) is the moment about the base axis, the generalized force
    conjugate to phi (what force_estimate_cylindrical returns)."""
    x = np.asarray(x, dtype=float)
    F = np.asarray(F, dtype=float)
    r = np.hypot(x[..., 0], x[..., 1])
    c, s = x[..., 0] / r, x[..., 1] / r
    Fr = c * F[..., 0] + s * F[..., 1]
    Ft = -s * F[..., 0] + c * F[..., 1]
    return np.stack([Fr, r * Ft, F[..., 2]], axis=-1)


def task_space_inertia(arm, q, space="cartesian"):
    """Apparent (operational-space) inertia Lambda = (J I^-1 J^T)^-1 of the arm at q."""
    n = len(q)
    I = np.asarray(arm.inertia(list(q))).reshape(n, n)
    J = np.asarray(getattr(arm, "jacobian_" + space)(list(q))).reshape(3, n)
    return np.linalg.inv(J @ np.linalg.solve(I, J.T))
