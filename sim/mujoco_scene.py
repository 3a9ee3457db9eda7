"""An arm file (or URDF) as a MuJoCo model (MJCF text), with the experiments' surroundings.

`mjcf(arm, scene=(), ...)` writes one MuJoCo body per joint, nested as the chain:

* body pose: the joint's ``origin_xyz`` and ``origin_rpy`` (URDF fixed-axis roll-pitch-yaw,
  written as a quaternion), so the body frame is the arm file's joint frame at q = 0;
* a hinge along ``axis`` (its range: the arm file's position limits, where given) with
  ``damping`` = Dv (viscous friction), ``frictionloss`` = Cr (MuJoCo's dry friction: a
  constraint, not Cr sgn(qd) or tanh, see docs/mujoco.md) and ``armature`` = the rotor
  inertia (added to I[i][i], as the generated model does);
* the link's mass, centre of mass and full inertia tensor about it (``fullinertia``, the arm
  file's ixx iyy izz ixy ixz iyz, in the joint frame: MuJoCo diagonalises it itself);
* a capsule from the joint origin to the next joint origin (visual only: no collisions), and
  in the last body a site ``tool`` at ``ee_point`` with a sphere geom ``tool`` of
  ``tool_radius``, the one arm geom that touches the scene;
* one motor per joint (gear 1, N*m), force-limited at the arm's torque limit (the amplifier).

Scene objects (contacts are MuJoCo's own, between the tool sphere and them):

* :class:`Plane` -- a flat surface (a thin box) through a point with an outward normal;
* :class:`Ball` -- a fixed sphere;
* :class:`CylinderWall` -- the inside of a vertical cylinder about the base z axis, a ring of
  ``segments`` boxes (MuJoCo's primitives are convex: the wall is faceted);
* :class:`Pendulum` -- a free pendulum (a hinge at a pivot and a spherical bob) to collide
  with.

Contact softness is MuJoCo's ``solref`` / ``solimp``: ``timeconst`` (s) and ``dampratio``
(MuJoCo's default 0.02 s, 1), which set a mass-normalised reference acceleration, not a
stiffness in N/m. The plant measures the contact force with mj_contactForce instead.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

import numpy as np

from derive.inertia import rpy_matrix

TOOL = "tool"            # site and geom name of the end-effector point


def _f(x) -> str:
    return repr(float(x))


def _v(xs) -> str:
    return " ".join(_f(x) for x in xs)


def _quat(R) -> np.ndarray:
    """(w, x, y, z) of a rotation matrix (Shepperd's method, w >= 0)."""
    R = np.asarray(R, float)
    tr = R.trace()
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = [0.0] * 4
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    q = np.asarray(q)
    return q if q[0] >= 0 else -q


def _frame_z(normal) -> np.ndarray:
    """A rotation whose z column is the unit vector `normal`."""
    z = np.asarray(normal, float)
    z = z / np.linalg.norm(z)
    a = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _soft(timeconst, dampratio) -> str:
    return f'solref="{_f(timeconst)} {_f(dampratio)}" solimp="0.95 0.99 0.001 0.5 2"'


@dataclass(frozen=True)
class Plane:
    """A flat surface through `point` (m) with outward unit `normal` (towards the arm): a box
    `half_size` (m) wide and 5 cm thick behind the surface."""
    point: tuple
    normal: tuple
    half_size: float = 0.5
    timeconst: float = 0.005
    dampratio: float = 1.0

    def xml(self, k: int) -> str:
        R = _frame_z(self.normal)
        c = np.asarray(self.point, float) - 0.025 * R[:, 2]
        return (f'<geom name="plane{k}" type="box" size="{_v((self.half_size, self.half_size, 0.025))}" '
                f'pos="{_v(c)}" quat="{_v(_quat(R))}" rgba="0.6 0.6 0.6 0.6" '
                f'{_soft(self.timeconst, self.dampratio)} friction="0 0 0"/>')


@dataclass(frozen=True)
class Ball:
    """A fixed sphere: centre (m) and radius (m)."""
    center: tuple
    radius: float
    timeconst: float = 0.002
    dampratio: float = 1.0

    def xml(self, k: int) -> str:
        return (f'<geom name="ball{k}" type="sphere" size="{_f(self.radius)}" pos="{_v(self.center)}" '
                f'rgba="0.5 0.5 0.5 1" {_soft(self.timeconst, self.dampratio)} friction="0 0 0"/>')


@dataclass(frozen=True)
class CylinderWall:
    """The inside of a vertical cylinder of radius R (m) about the base z axis, from z0 to
    z1 (m): `segments` boxes 2 cm thick whose inner faces are tangent to the circle."""
    R: float
    z0: float
    z1: float
    segments: int = 72
    timeconst: float = 0.005
    dampratio: float = 1.0

    def xml(self, k: int) -> str:
        out = []
        half_w = self.R * math.tan(math.pi / self.segments) * 1.02
        hz = 0.5 * (self.z1 - self.z0)
        zc = 0.5 * (self.z1 + self.z0)
        for s in range(self.segments):
            a = 2.0 * math.pi * s / self.segments
            c = ((self.R + 0.01) * math.cos(a), (self.R + 0.01) * math.sin(a), zc)
            q = (math.cos(a / 2), 0.0, 0.0, math.sin(a / 2))
            out.append(f'<geom name="cyl{k}_{s}" type="box" size="{_v((0.01, half_w, hz))}" '
                       f'pos="{_v(c)}" quat="{_v(q)}" rgba="0.7 0.7 0.8 0.3" '
                       f'{_soft(self.timeconst, self.dampratio)} friction="0 0 0"/>')
        return "\n".join(out)


@dataclass(frozen=True)
class Pendulum:
    """A pendulum hanging from `pivot` (m): a massless rod of `length` (m) down -z and a bob
    sphere of `radius` (m) and `mass` (kg), swinging about `axis` (unit, world), starting at
    angle `q0` (rad) with rate `qd0` (rad/s); joint name "pendulum{k}"."""
    pivot: tuple
    length: float
    radius: float
    mass: float
    axis: tuple = (0.0, 1.0, 0.0)
    q0: float = 0.0
    qd0: float = 0.0
    damping: float = 0.0
    timeconst: float = 0.002
    dampratio: float = 1.0

    def xml(self, k: int) -> str:
        I = 0.4 * self.mass * self.radius ** 2
        return (f'<body name="pendulum{k}" pos="{_v(self.pivot)}">'
                f'<joint name="pendulum{k}" type="hinge" axis="{_v(self.axis)}" damping="{_f(self.damping)}"/>'
                f'<geom type="capsule" fromto="0 0 0 0 0 {_f(-self.length)}" size="0.005" '
                f'contype="0" conaffinity="0" mass="0" rgba="0.3 0.3 0.3 1"/>'
                f'<geom name="bob{k}" type="sphere" size="{_f(self.radius)}" pos="0 0 {_f(-self.length)}" '
                f'mass="{_f(self.mass)}" rgba="0.8 0.3 0.2 1" {_soft(self.timeconst, self.dampratio)} '
                f'friction="0 0 0"/>'
                f'<inertial pos="0 0 {_f(-self.length)}" mass="{_f(self.mass)}" diaginertia="{_v((I, I, I))}"/>'
                f'</body>')


def mjcf(arm, scene=(), timestep=1e-4, tool_radius=0.02, integrator="implicitfast",
         torque_limits=True, frictionloss=True, joint_limits=True) -> str:
    """The MJCF text of `arm` (a derive.armfile.Arm) in `scene` (Plane, Ball, CylinderWall,
    Pendulum objects). Joint names are the arm's; motors are named after the joints.
    frictionloss=False leaves the Coulomb friction out (the plant may add its own).
    joint_limits: the arm file's position limits (where given) as MuJoCo joint ranges, hard
    stops the project's simulator does not have."""
    n = len(arm.joints)
    body_xml = []
    ee = np.asarray(arm.ee_point, float)
    for i, j in enumerate(arm.joints):
        lk = j.link
        nxt = np.asarray(arm.joints[i + 1].origin_xyz, float) if i + 1 < n else ee
        m = max(float(lk.mass), 1e-9)
        ic = lk.inertia if lk.mass > 0 else (1e-12, 1e-12, 1e-12, 0.0, 0.0, 0.0)
        ixx, iyy, izz, ixy, ixz, iyz = ic
        rng = (f' range="{_v(j.position_limits)}"' if joint_limits and j.position_limits else "")
        s = (f'<body name={quoteattr("link_" + j.name)} pos="{_v(j.origin_xyz)}" '
             f'quat="{_v(_quat(rpy_matrix(j.origin_rpy)))}">'
             f'<joint name={quoteattr(j.name)} type="hinge" axis="{_v(j.axis)}" '
             f'damping="{_f(j.viscous_friction)}" frictionloss="{_f(j.coulomb_friction if frictionloss else 0.0)}" '
             f'armature="{_f(j.rotor_inertia)}"{rng}/>'
             f'<inertial pos="{_v(lk.com)}" mass="{_f(m)}" '
             f'fullinertia="{_v((ixx, iyy, izz, ixy, ixz, iyz))}"/>')
        if np.linalg.norm(nxt) > 1e-6:
            s += (f'<geom type="capsule" fromto="0 0 0 {_v(nxt)}" size="0.02" contype="0" '
                  f'conaffinity="0" mass="0" rgba="0.29 0.47 0.71 1"/>')
        if i == n - 1:
            s += (f'<site name="{TOOL}" pos="{_v(ee)}" size="0.005"/>'
                  f'<geom name="{TOOL}" type="sphere" size="{_f(tool_radius)}" pos="{_v(ee)}" '
                  f'mass="0" contype="1" conaffinity="1" friction="0 0 0" rgba="0.9 0.1 0.1 1"/>')
        body_xml.append(s)
    chain = "".join(body_xml) + "</body>" * n
    motors = []
    for j in arm.joints:
        lim = (f' forcelimited="true" forcerange="{_f(-j.torque_limit)} {_f(j.torque_limit)}"'
               if torque_limits and math.isfinite(j.torque_limit) else "")
        motors.append(f'<motor name={quoteattr(j.name)} joint={quoteattr(j.name)} gear="1"{lim}/>')
    world = "\n".join(obj.xml(k) for k, obj in enumerate(scene))
    return (f'<mujoco model={quoteattr(arm.name)}>\n'
            f'<compiler angle="radian" autolimits="true"/>\n'
            f'<option timestep="{_f(timestep)}" gravity="{_v(arm.gravity)}" integrator="{integrator}"/>\n'
            f'<default><geom contype="0" conaffinity="1" condim="1"/></default>\n'
            f'<worldbody>\n{chain}\n{world}\n</worldbody>\n'
            f'<actuator>{"".join(motors)}</actuator>\n</mujoco>\n')
