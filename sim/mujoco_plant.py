"""MuJoCo as the plant: the runtime controller drives a MuJoCo model of the same arm file.

    from sim.mujoco_plant import MujocoPlant, run_loop
    plant = MujocoPlant("arms/tachi_dd3.toml", q0, period=ctrl.period, clock=clock)
    plant.push((5.0, 0.0, 0.0), t_on=0.5)               # a constant force on the tool point
    log = run_loop(ctrl, plant, clock, steps=1000)      # runtime.loop.LoopRunner underneath

`MujocoPlant` implements runtime.loop's hardware interface (``read(reading)``,
``write(tau)``), exactly as runtime.fake_hardware.SimulatedArm does, so the controller and
the loop are the ones a real arm runs:

* ``read`` advances MuJoCo to ``clock()`` (mj_step at ``timestep``, the torque written last
  held meanwhile: a zero-order hold starting at the write, as on the real loop) and fills the
  reading from runtime.fake_hardware.EncoderModel: counts and the latest / previous edge
  time stamps on a 1 MHz clock, the edges interpolated between MuJoCo's steps;
* ``write`` sets the motors' ``ctrl`` (clipped at the arm's torque limits by the motors'
  force range).

The arm is built by sim.mujoco_scene.mjcf from the arm file or URDF (derive.armload), so
MuJoCo's own rigid-body dynamics (not the generated model) move it; friction is MuJoCo's
joint damping (Dv) and dry-friction constraint (Cr); contacts with the scene objects (planes,
balls, the cylinder wall, a pendulum) are MuJoCo's soft contacts. ``push`` adds a force at the
tool point (through mj_applyFT, J^T F); ``contact_force()`` is the world force MuJoCo's
contacts apply to the tool (mj_contactForce), ``tool()`` its position.

docs/mujoco.md compares the runs with the project's simulator (sim.simulator).
"""
from __future__ import annotations

import math

import numpy as np

from runtime.fake_hardware import EncoderModel
from runtime.loop import LoopRunner

from .mujoco_scene import TOOL, Pendulum, mjcf


def _mujoco():
    try:
        import mujoco
    except ImportError:
        raise SystemExit("sim.mujoco_plant needs MuJoCo: pip install -e '.[mujoco]' "
                         "(make venv installs it)") from None
    return mujoco


def mass_matrix(model, data) -> np.ndarray:
    """MuJoCo's joint-space inertia matrix (with the armature), dense, at data's state
    (after mj_forward); mj_fullM's arguments differ between MuJoCo 3 and 4."""
    mujoco = _mujoco()
    M = np.zeros((model.nv, model.nv))
    try:
        mujoco.mj_fullM(model, data, M)             # MuJoCo >= 4
    except TypeError:
        mujoco.mj_fullM(model, M, data.qM)          # MuJoCo 3
    return M


class MujocoPlant:
    """A MuJoCo arm with incremental encoders behind runtime.loop's hardware interface.

    arm: an arm file / URDF path (with `tip`) or a derive.armfile.Arm.
    q0, qd0: initial joint angles (rad) and rates (rad/s).
    scene: sim.mujoco_scene objects. timestep: MuJoCo's step, s (the period is split into
    whole steps: the step is rounded down so that it divides `period`).
    counts_per_rev: per joint (default: the arm file's); f_clock: edge clock, Hz.
    clock: the loop's clock (runtime.loop.VirtualClock for simulated time); the plant starts
    at its current time. integrator: MuJoCo's ("implicitfast", "RK4", "Euler", "implicit").
    coulomb: the joints' Coulomb friction Cr: "mujoco" (default) MuJoCo's dry-friction
    constraint (frictionloss): it holds the joint still below Cr (stiction), so a push
    settles anywhere in a band around F / K; "tanh" the project simulator's smooth
    Cr tanh(qd / coulomb_velocity) as an applied joint force (no stiction: the push settles
    at F / K); "none" no Coulomb friction.
    """

    def __init__(self, arm, q0, qd0=None, *, tip=None, period=0.0035, timestep=1e-4, scene=(),
                 counts_per_rev=None, f_clock=1e6, clock=None, tool_radius=0.02,
                 integrator="implicitfast", coulomb="mujoco", coulomb_velocity=5e-3):
        mujoco = self.mj = _mujoco()
        if isinstance(arm, str) or hasattr(arm, "__fspath__"):
            from derive.armload import load_arm
            arm = load_arm(arm, tip=tip)
        self.arm = arm
        n = self.n = len(arm.joints)
        if coulomb not in ("mujoco", "tanh", "none"):
            raise ValueError(f"coulomb must be 'mujoco', 'tanh' or 'none', got {coulomb!r}")
        self.coulomb = coulomb
        self.coulomb_velocity = float(coulomb_velocity)
        self.Cr = np.array([j.coulomb_friction for j in arm.joints], float)
        self.nsub = max(1, int(math.ceil(period / timestep - 1e-9)))
        self.h = period / self.nsub
        self.xml = mjcf(arm, scene, timestep=self.h, tool_radius=tool_radius,
                        integrator=integrator, frictionloss=(coulomb == "mujoco"))
        try:
            self.model = m = mujoco.MjModel.from_xml_string(self.xml)
        except ValueError as e:          # e.g. a link inertia MuJoCo finds not physical
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise ValueError(f"{arm.source or arm.name}: MuJoCo refuses the arm's model: {first}"
                             " (an inconsistent URDF inertia: derive.armload.load_arm(..., "
                             "inertia=\"repair\"), as derive's --inertia repair)") from None
        self.data = d = mujoco.MjData(m)
        self.scene = tuple(scene)
        self._qadr = [int(m.jnt_qposadr[m.joint(j.name).id]) for j in arm.joints]
        self._vadr = [int(m.jnt_dofadr[m.joint(j.name).id]) for j in arm.joints]
        for k, obj in enumerate(self.scene):
            if isinstance(obj, Pendulum):
                jid = m.joint(f"pendulum{k}").id
                d.qpos[m.jnt_qposadr[jid]] = obj.q0
                d.qvel[m.jnt_dofadr[jid]] = obj.qd0
        q0 = [float(x) for x in q0]
        if len(q0) != n:
            raise ValueError(f"q0 needs {n} values (one per joint), got {len(q0)}")
        for i in range(n):
            d.qpos[self._qadr[i]] = q0[i]
            d.qvel[self._vadr[i]] = 0.0 if qd0 is None else float(qd0[i])
        mujoco.mj_forward(m, d)
        self.site = m.site(TOOL).id
        self.tool_geom = m.geom(TOOL).id
        self.tool_body = int(m.site_bodyid[self.site])
        cpr = [j.encoder_counts_per_rev for j in arm.joints] if counts_per_rev is None \
            else list(counts_per_rev)
        if any(c is None for c in cpr):
            raise ValueError(f"{arm.source or arm.name}: no encoder_counts_per_rev for some joints; "
                             "pass counts_per_rev=[...] (one per joint)")
        self.encoder = EncoderModel(cpr, clock_hz=f_clock, offset_counts=0.0)
        self._clock = clock
        self.t0 = 0.0 if clock is None else float(clock())
        self.encoder.reset(self.q, self.t0)
        self.pushes = []                     # (t_on, t_off, F world)
        self._jac = np.zeros((3, m.nv))
        self.writes = 0

    # state ----------------------------------------------------------------------------
    @property
    def t(self) -> float:
        return self.t0 + float(self.data.time)

    @property
    def q(self) -> list:
        return [float(self.data.qpos[a]) for a in self._qadr]

    @property
    def qd(self) -> list:
        return [float(self.data.qvel[a]) for a in self._vadr]

    def tool(self) -> np.ndarray:
        """Tool point, m, world."""
        return self.data.site_xpos[self.site].copy()

    def tool_velocity(self) -> np.ndarray:
        self.mj.mj_jacSite(self.model, self.data, self._jac, None, self.site)
        return self._jac @ self.data.qvel

    def contact_force(self) -> np.ndarray:
        """The world force (N) MuJoCo's contacts apply to the tool sphere, summed."""
        mj, m, d = self.mj, self.model, self.data
        F = np.zeros(3)
        f6 = np.zeros(6)
        for c in range(d.ncon):
            con = d.contact[c]
            g1, g2 = int(con.geom1), int(con.geom2)
            if self.tool_geom not in (g1, g2):
                continue
            mj.mj_contactForce(m, d, c, f6)
            fw = con.frame.reshape(3, 3).T @ f6[:3]      # force of geom1 on geom2, world
            F += fw if g2 == self.tool_geom else -fw
        return F

    def push_force(self, t=None) -> np.ndarray:
        """The sum of the pushes acting at time t (default now), N, world."""
        t = self.t if t is None else t
        F = np.zeros(3)
        for t_on, t_off, f in self.pushes:
            if t_on <= t < t_off:
                F += f
        return F

    # disturbances -----------------------------------------------------------------------
    def push(self, F, t_on=0.0, t_off=math.inf):
        """A constant world force F (N) on the tool point from t_on to t_off (s)."""
        self.pushes.append((float(t_on), float(t_off), np.asarray(F, float)))

    # simulation -------------------------------------------------------------------------
    def advance_to(self, t_end):
        """Step MuJoCo (whole steps of h) up to t_end, the encoders following."""
        mj, m, d = self.mj, self.model, self.data
        while self.t < t_end - 1e-6 * self.h:
            ta, qa = self.t, self.q
            d.qfrc_applied[:] = 0.0
            if self.coulomb == "tanh":
                v = d.qvel[self._vadr]
                d.qfrc_applied[self._vadr] = -self.Cr * np.tanh(v / self.coulomb_velocity)
            if self.pushes:
                F = self.push_force(ta)
                if F.any():
                    mj.mj_applyFT(m, d, F, np.zeros(3), d.site_xpos[self.site], self.tool_body,
                                  d.qfrc_applied)
            mj.mj_step(m, d)
            self.encoder.advance(ta, qa, self.t, self.q)
        mj.mj_forward(m, d)

    # hardware interface (runtime.loop.HardwareInterface) ---------------------------------
    def read(self, reading):
        if self._clock is not None:
            self.advance_to(float(self._clock()))
        reading.t = self.t
        snaps = self.encoder.read(self.t)
        reading.now_ticks = snaps[0].sample_tick
        for i in range(self.n):
            reading.counts[i] = snaps[i].count
            e, p = snaps[i].last_edge_tick, snaps[i].prev_edge_tick
            reading.edge_ticks[i] = -1 if e is None else e
            reading.prev_edge_ticks[i] = -1 if p is None else p

    def write(self, tau):
        for i in range(self.n):
            self.data.ctrl[i] = float(tau[i])
        self.writes += 1


class Record:
    """Per control step: t (s), tool position x (m), true force F on the tool (contacts +
    pushes, N), the controller's force estimate Fe and torque tau, and the joint angles q."""

    def __init__(self):
        self.t, self.x, self.F, self.Fe, self.tau, self.q = [], [], [], [], [], []

    def arrays(self):
        return {k: np.asarray(getattr(self, k), float) for k in ("t", "x", "F", "Fe", "tau", "q")}


def run_loop(controller, plant, clock, steps=None, duration=None, progress=None):
    """Run the controller on the plant with runtime.loop.LoopRunner on `clock` (a
    VirtualClock: simulated time). Returns (Record arrays dict, TimingStats). Like every
    LoopRunner run, it ends with zero torque written and FAULT_LOOP_STOPPED latched."""
    rec = Record()

    def on_step(k, rd, tau, Fe):
        rec.t.append(rd.t)
        rec.x.append(plant.tool())
        rec.F.append(plant.contact_force() + plant.push_force())
        rec.Fe.append(list(Fe))
        rec.tau.append(list(tau))
        rec.q.append(plant.q)
        if progress is not None:
            progress(k, rd.t)

    runner = LoopRunner(controller, plant, clock=clock, on_step=on_step)
    stats = runner.run(steps=steps, duration=duration)
    return rec.arrays(), stats
