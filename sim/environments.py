"""Environments: world-frame forces on the end-effector point (they enter the arm as J^T Fe).

Every environment has

* ``initial_state() -> list``            its own state (empty for static ones),
* ``force(t, p, v, s) -> (F, sdot)``     F: force ON the end-effector, world cartesian, N;
                                          sdot: time derivative of its state,
* ``energy(p, s) -> float``              energy stored in it (springs, pendulum), J,

with p, v the end-effector position (m) and velocity (m/s).  Contacts are unilateral
(they push, never pull): the normal force is clipped at zero, so a damper cannot glue
the end-effector to a surface.  Damping is linear (``b * penetration rate``) or, with
``hunt_crossley=True``, ``F = k d^n + lam d^n d'`` (Hunt & Crossley 1975), which starts
from zero force at first touch.

Several environments can be combined with :class:`Combined`.

The ones a user reaches for first: :class:`Push` (a force on the tool over a time window),
:class:`Wall` (a plane: a :class:`PlanarSurface`), :class:`CylinderWall`, :class:`Ball`,
:class:`Pendulum`. :class:`Twist` is a moment on the tool; a moment is no force at the tool
point, so it is not an environment but a *disturbance* (``Simulator(...,
disturbances=[Twist(...)])``: ``joint_torque(arm, t, q, qd)`` = J_w^T m with the angular rows
of the pose Jacobian, arms with the pose space). docs/simulation.md lists them all.
"""
from __future__ import annotations

import math


def _contact_force(k, b, d, dd, hunt_crossley=False, exponent=1.0):
    """Normal contact force magnitude (>= 0) for penetration d >= 0 and its rate dd."""
    if d <= 0.0:
        return 0.0
    if hunt_crossley:
        dn = d ** exponent
        f = k * dn + b * dn * dd
    else:
        f = k * d + b * dd
    return f if f > 0.0 else 0.0


class Free:
    """No contact (free space)."""

    def initial_state(self):
        return []

    def force(self, t, p, v, s):
        return (0.0, 0.0, 0.0), []

    def energy(self, p, s):
        return 0.0


class PlanarSurface:
    """Spring-damper half-space: contact where (p - point) . normal < 0.

    normal: unit outward normal of the surface (points out of the material, towards the
    arm).  k: N/m, b: N*s/m (or lam with hunt_crossley, N*s/m^(n+1)).  The force is along
    the normal; the surface is frictionless."""

    def __init__(self, point, normal, k, b=0.0, hunt_crossley=False, exponent=1.5):
        nn = math.sqrt(sum(c * c for c in normal))
        self.n = [c / nn for c in normal]
        self.point = [float(c) for c in point]
        self.k, self.b = float(k), float(b)
        self.hc, self.exp = bool(hunt_crossley), float(exponent)

    def initial_state(self):
        return []

    def penetration(self, p):
        return -sum((p[i] - self.point[i]) * self.n[i] for i in range(3))

    def force(self, t, p, v, s):
        d = self.penetration(p)
        if d <= 0.0:
            return (0.0, 0.0, 0.0), []
        dd = -sum(v[i] * self.n[i] for i in range(3))
        f = _contact_force(self.k, self.b, d, dd, self.hc, self.exp)
        n = self.n
        return (f * n[0], f * n[1], f * n[2]), []

    def energy(self, p, s):
        d = self.penetration(p)
        if d <= 0.0:
            return 0.0
        if self.hc:
            return self.k * d ** (self.exp + 1.0) / (self.exp + 1.0)
        return 0.5 * self.k * d * d


#: A wall: a plane with a spring-damper normal force (PlanarSurface).
#: ``Wall(point=[0, 0, 0.3], normal=[0, 0, 1], k=5e4, b=50)`` is a floor at z = 0.3 m.
Wall = PlanarSurface


def _window(t, t_on, t_off, ramp):
    """0..1: off before t_on and from t_off on, linear ramps of `ramp` s at both ends."""
    if t < t_on or t >= t_off:
        return 0.0
    if ramp <= 0.0:
        return 1.0
    return min(1.0, (t - t_on) / ramp, (t_off - t) / ramp)


class Push:
    """A prescribed force on the tool point, world axes, N: F from t_on to t_off (s), with
    linear ramps of `ramp` s (0: a step). Independent of the motion (a hand, a weight)."""

    def __init__(self, F, t_on=0.0, t_off=math.inf, ramp=0.0):
        self.F = tuple(float(x) for x in F)
        if len(self.F) != 3:
            raise ValueError(f"Push: F needs 3 values (N, world x, y, z), got {len(self.F)}")
        self.t_on, self.t_off, self.ramp = float(t_on), float(t_off), float(ramp)

    def initial_state(self):
        return []

    def force(self, t, p, v, s):
        a = _window(t, self.t_on, self.t_off, self.ramp)
        return (a * self.F[0], a * self.F[1], a * self.F[2]), []

    def energy(self, p, s):
        return 0.0


class Twist:
    """A prescribed moment on the tool link, world axes, N*m, from t_on to t_off (s) with
    ramps of `ramp` s: a disturbance for ``Simulator(..., disturbances=[...])``. It acts on
    the joints as J_w(q)^T m (J_w: the angular rows of the arm's ``jacobian_pose``), so the
    arm needs the pose space (6 or more joints, derived from a URDF or with
    ``[task] spaces = [..., "pose"]``)."""

    def __init__(self, moment, t_on=0.0, t_off=math.inf, ramp=0.0):
        self.m = tuple(float(x) for x in moment)
        if len(self.m) != 3:
            raise ValueError(f"Twist: moment needs 3 values (N*m, world x, y, z), got {len(self.m)}")
        self.t_on, self.t_off, self.ramp = float(t_on), float(t_off), float(ramp)

    def check(self, arm):
        if not hasattr(arm, "jacobian_pose"):
            raise ValueError(f"Twist: arm {getattr(arm, 'ARM_NAME', '?')} has no pose space "
                             "(jacobian_pose); a moment on the tool needs it (6+ joints)")

    def joint_torque(self, arm, t, q, qd):
        n = arm.N_JOINTS
        a = _window(t, self.t_on, self.t_off, self.ramp)
        if a == 0.0:
            return [0.0] * n
        J = arm.jacobian_pose(list(q))           # 6 x n row-major, linear rows on top
        m = self.m
        return [a * sum(J[n * (3 + r) + i] * m[r] for r in range(3)) for i in range(n)]


class CylinderWall:
    """The inside of a vertical cylinder of radius R about the base z axis (axis 1).

    The end-effector, a sphere of radius ``tip_radius`` centred on the tool point, is in
    contact when r + tip_radius > R (r: distance of the tool point from the axis);
    the force pushes it back towards the axis.  k, b, hunt_crossley: as PlanarSurface."""

    def __init__(self, R, k, b=0.0, tip_radius=0.0, hunt_crossley=False, exponent=1.5):
        self.R, self.k, self.b = float(R), float(k), float(b)
        self.tip = float(tip_radius)
        self.hc, self.exp = bool(hunt_crossley), float(exponent)

    def initial_state(self):
        return []

    def force(self, t, p, v, s):
        r = math.hypot(p[0], p[1])
        d = r + self.tip - self.R
        if d <= 0.0 or r == 0.0:
            return (0.0, 0.0, 0.0), []
        er = (p[0] / r, p[1] / r)
        dd = v[0] * er[0] + v[1] * er[1]
        f = _contact_force(self.k, self.b, d, dd, self.hc, self.exp)
        return (-f * er[0], -f * er[1], 0.0), []

    def energy(self, p, s):
        d = math.hypot(p[0], p[1]) + self.tip - self.R
        if d <= 0.0:
            return 0.0
        if self.hc:
            return self.k * d ** (self.exp + 1.0) / (self.exp + 1.0)
        return 0.5 * self.k * d * d


class Ball:
    """A fixed (rigid, very stiff) ball of radius ``radius`` centred at ``center``.

    Contact when |p - center| < radius + tip_radius; force along the line of centres.
    Model a steel ball with a large k (1e5 N/m and up) and a little damping."""

    def __init__(self, center, radius, k=1e5, b=50.0, tip_radius=0.0, hunt_crossley=False,
                 exponent=1.5):
        self.c = [float(x) for x in center]
        self.rho = float(radius)
        self.k, self.b = float(k), float(b)
        self.tip = float(tip_radius)
        self.hc, self.exp = bool(hunt_crossley), float(exponent)

    def initial_state(self):
        return []

    def force(self, t, p, v, s):
        dx = [p[i] - self.c[i] for i in range(3)]
        dist = math.sqrt(dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2])
        d = self.rho + self.tip - dist
        if d <= 0.0 or dist == 0.0:
            return (0.0, 0.0, 0.0), []
        n = [c / dist for c in dx]
        dd = -(v[0] * n[0] + v[1] * n[1] + v[2] * n[2])
        f = _contact_force(self.k, self.b, d, dd, self.hc, self.exp)
        return (f * n[0], f * n[1], f * n[2]), []

    def energy(self, p, s):
        dist = math.dist(p, self.c)
        d = self.rho + self.tip - dist
        if d <= 0.0:
            return 0.0
        if self.hc:
            return self.k * d ** (self.exp + 1.0) / (self.exp + 1.0)
        return 0.5 * self.k * d * d

    @classmethod
    def on_cylinder(cls, R, phi, z, radius, **kw):
        """A ball resting on the inside of the cylinder wall of radius R at angle phi and
        height z (its centre is at distance R - radius from the axis)."""
        rc = R - radius
        return cls((rc * math.cos(phi), rc * math.sin(phi), z), radius, **kw)


class Pendulum:
    """A free pendulum swinging in the vertical plane through ``pivot`` along ``direction``.

    A point mass ``mass`` (kg) on a massless rod of length ``length`` (m), plus a bob
    moment of inertia ``bob_inertia`` (kg*m^2) about the pivot, pivot friction
    ``pivot_damping`` (N*m*s/rad).  State s = [angle, rate]; angle 0 hangs straight down,
    positive swings the bob towards +direction.  A soft ball (the paper's tennis ball) of
    radius ``ball_radius`` is on the bob: the end-effector (sphere of radius tip_radius)
    touches it through a spring-damper (k, b; Hunt-Crossley optional)."""

    def __init__(self, pivot, length=0.5, mass=0.5, direction=(1.0, 0.0, 0.0), bob_inertia=0.0,
                 pivot_damping=0.0, ball_radius=0.033, k=5e3, b=5.0, tip_radius=0.0,
                 hunt_crossley=False, exponent=1.5, g=9.81, angle0=0.0):
        self.pivot = [float(x) for x in pivot]
        dn = math.sqrt(sum(c * c for c in direction))
        self.u = [c / dn for c in direction]
        self.L, self.m = float(length), float(mass)
        self.Ip = self.m * self.L ** 2 + float(bob_inertia)
        self.cp = float(pivot_damping)
        self.rho = float(ball_radius) + float(tip_radius)
        self.k, self.b = float(k), float(b)
        self.hc, self.exp = bool(hunt_crossley), float(exponent)
        self.g = float(g)
        self.angle0 = float(angle0)

    def initial_state(self):
        return [self.angle0, 0.0]

    def bob(self, s):
        th = s[0]
        S, C = math.sin(th), math.cos(th)
        u, L = self.u, self.L
        pos = [self.pivot[i] + L * S * u[i] for i in range(3)]
        pos[2] -= L * C
        tangent = [C * u[i] for i in range(3)]
        tangent[2] += S
        return pos, tangent

    def force(self, t, p, v, s):
        th, om = s
        pos, tan = self.bob(s)
        vb = [self.L * om * tan[i] for i in range(3)]
        dx = [p[i] - pos[i] for i in range(3)]
        dist = math.sqrt(dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2])
        d = self.rho - dist
        f = 0.0
        n = (0.0, 0.0, 0.0)
        if d > 0.0 and dist > 0.0:
            n = [c / dist for c in dx]                     # from bob to end-effector
            dd = -sum((v[i] - vb[i]) * n[i] for i in range(3))
            f = _contact_force(self.k, self.b, d, dd, self.hc, self.exp)
        F = (f * n[0], f * n[1], f * n[2])                   # on the end-effector
        # torque on the pendulum from -F at the bob
        tq = -self.L * sum(F[i] * tan[i] for i in range(3))
        alpha = (tq - self.m * self.g * self.L * math.sin(th) - self.cp * om) / self.Ip
        return F, [om, alpha]

    def energy(self, p, s):
        th, om = s
        E = 0.5 * self.Ip * om * om + self.m * self.g * self.L * (1.0 - math.cos(th))
        pos, _ = self.bob(s)
        d = self.rho - math.dist(p, pos)
        if d > 0.0:
            E += (self.k * d ** (self.exp + 1.0) / (self.exp + 1.0)) if self.hc else 0.5 * self.k * d * d
        return E

    def momentum(self, s):
        """Linear momentum of the bob along its path, kg*m/s (= I_p omega / L)."""
        return self.Ip * s[1] / self.L


class Hand:
    """A human hand modelled as a soft spring-damper dragged along a path.

    The hand's contact point follows ``path(t) -> (position, velocity)`` (world, m, m/s).
    It pushes the end-effector with F = k (h - p) + b (hv - v) along the hand's push
    direction ``direction`` only when that component is positive (a hand pushes, it does
    not pull), and with the full vector when ``bilateral=True`` (a grip)."""

    def __init__(self, path, k=2000.0, b=5.0, direction=None, bilateral=False):
        self.path = path
        self.k, self.b = float(k), float(b)
        if direction is not None:
            dn = math.sqrt(sum(c * c for c in direction))
            direction = [c / dn for c in direction]
        self.u = direction
        self.bilateral = bool(bilateral)

    def initial_state(self):
        return []

    def force(self, t, p, v, s):
        h, hv = self.path(t)
        k, b = self.k, self.b
        if self.bilateral or self.u is None:
            return (k * (h[0] - p[0]) + b * (hv[0] - v[0]), k * (h[1] - p[1]) + b * (hv[1] - v[1]),
                    k * (h[2] - p[2]) + b * (hv[2] - v[2])), []
        u = self.u
        gap = (h[0] - p[0]) * u[0] + (h[1] - p[1]) * u[1] + (h[2] - p[2]) * u[2]
        if gap <= 0.0:
            return (0.0, 0.0, 0.0), []
        fn = k * gap + b * ((hv[0] - v[0]) * u[0] + (hv[1] - v[1]) * u[1] + (hv[2] - v[2]) * u[2])
        if fn <= 0.0:
            return (0.0, 0.0, 0.0), []
        return (fn * u[0], fn * u[1], fn * u[2]), []

    def energy(self, p, s):
        return 0.0          # the hand is an active energy source; not counted


class RaisedCosinePath:
    """A path for Hand: ``path(t) -> (position, velocity)``, world, m and m/s. At
    start + s(t) u with s = -gap, except over t_on < t < t_on + Tp, where the hand goes out
    along u and back, s = -gap + amp (1 - cos(2 pi (t - t_on) / Tp)) / 2 (the compliance
    experiment's push). A path the C plant evaluates as well (sim.cplant); any other
    callable is sampled in Python."""

    def __init__(self, start, u, t_on, Tp, amp, gap):
        self.start = [float(c) for c in start]
        self.u = [float(c) for c in u]
        self.t_on, self.Tp, self.amp, self.gap = float(t_on), float(Tp), float(amp), float(gap)

    def __call__(self, t):
        x = t - self.t_on
        if 0.0 < x < self.Tp:
            w = 2.0 * math.pi / self.Tp
            s = -self.gap + self.amp * 0.5 * (1.0 - math.cos(w * x))
            sd = self.amp * 0.5 * w * math.sin(w * x)
        else:
            s, sd = -self.gap, 0.0
        X0, u = self.start, self.u
        return [X0[i] + s * u[i] for i in range(3)], [sd * u[i] for i in range(3)]


class Combined:
    """Several environments acting at once (forces add, states are concatenated)."""

    def __init__(self, *envs):
        self.envs = envs
        self.sizes = [len(e.initial_state()) for e in envs]

    def initial_state(self):
        out = []
        for e in self.envs:
            out += list(e.initial_state())
        return out

    def _split(self, s):
        i = 0
        for n in self.sizes:
            yield s[i:i + n]
            i += n

    def force(self, t, p, v, s):
        F = [0.0, 0.0, 0.0]
        sd = []
        for e, si in zip(self.envs, self._split(s)):
            f, d = e.force(t, p, v, si)
            F[0] += f[0]
            F[1] += f[1]
            F[2] += f[2]
            sd += list(d)
        return tuple(F), sd

    def energy(self, p, s):
        return sum(e.energy(p, si) for e, si in zip(self.envs, self._split(s)))

    def parts(self, t, p, v, s):
        """Force of each environment separately (for plots)."""
        return [e.force(t, p, v, si)[0] for e, si in zip(self.envs, self._split(s))]


class Striker:
    """A free mass (an impact hammer on a frictionless guide, no gravity) that flies along the
    unit vector u at speed V into the tool and bounces off it: the impact of Fig. 8 in any
    direction. State s = [position along u of its front face (m), its speed (m/s)], the
    front face starting `gap` m before the tool point p0 (so s0 = u.p0 - gap). Contact
    while the front face is past the tool point (penetration d = s - u.p > 0): force
    k d + b d' (>= 0) pushes the tool along +u and the mass back."""

    def __init__(self, p0, direction, mass=0.5, V=0.2, gap=0.005, k=1e3, b=1.0):
        nn = math.sqrt(sum(c * c for c in direction))
        self.u = [c / nn for c in direction]
        self.m, self.V, self.k, self.b = float(mass), float(V), float(k), float(b)
        self.s0 = sum(a * c for a, c in zip(self.u, p0)) - float(gap)

    def initial_state(self):
        return [self.s0, self.V]

    def force(self, t, p, v, s):
        x, w = s
        pu = sum(a * c for a, c in zip(self.u, p))
        vu = sum(a * c for a, c in zip(self.u, v))
        f = _contact_force(self.k, self.b, x - pu, w - vu)
        return (f * self.u[0], f * self.u[1], f * self.u[2]), [w, -f / self.m]

    def energy(self, p, s):
        d = s[0] - sum(a * c for a, c in zip(self.u, p))
        return 0.5 * self.m * s[1] ** 2 + (0.5 * self.k * d * d if d > 0.0 else 0.0)


class ForceSignal:
    """A prescribed external force on the tool, independent of the motion: F(t) = f(t) u.

    f: callable t -> N (e.g. a multisine); direction: unit vector u (world). Used to measure
    the rendered impedance Z(jw) = F / X (sim.exp_impedance)."""

    def __init__(self, f, direction=(1.0, 0.0, 0.0)):
        nn = math.sqrt(sum(c * c for c in direction))
        self.u = [c / nn for c in direction]
        self.f = f

    def initial_state(self):
        return []

    def force(self, t, p, v, s):
        a = self.f(t)
        return (a * self.u[0], a * self.u[1], a * self.u[2]), []

    def energy(self, p, s):
        return 0.0
