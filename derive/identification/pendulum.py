"""A one-joint pendulum arm (period 2 s) for benchmarks, tests and experiment planning."""
from __future__ import annotations

PENDULUM_TOML = """
[arm]
name = "pendulum"
description = "one-joint test pendulum: m = 1 kg at 0.5 m, period ~2 s"
gravity = [0.0, 0.0, -9.81]

[[joint]]
name = "j"
origin_xyz = [0.0, 0.0, 0.0]
axis = [0.0, -1.0, 0.0]
viscous_friction = {dv!r}
coulomb_friction = {cr!r}
rotor_inertia = 0.0
torque_limit = 10.0

[joint.link]
mass = 1.0
com = [0.5, 0.0, 0.0]
inertia = {{ ixx = 0.01, iyy = 0.247, izz = 0.247, ixy = 0.0, ixz = 0.0, iyz = 0.0 }}

[end_effector]
point = [0.6, 0.0, 0.0]
"""


def pendulum_arm(d_ratio: float = 0.1, c_ratio: float = 0.05):
    """The pendulum with Dv/I = d_ratio and Cr/I = c_ratio (I = 0.497 kg m^2, G/I = 9.87)."""
    import tomllib
    from ..armfile import parse_arm
    I = 0.247 + 0.25
    return parse_arm(tomllib.loads(PENDULUM_TOML.format(dv=d_ratio * I, cr=c_ratio * I)),
                     source="<pendulum>")
