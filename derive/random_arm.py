"""Seeded random arms with general geometry, for tests and benchmarks.

`random_arm_data(rng, n)` returns an arm-file document (the dict `tomllib` would give), so
every random arm passes through the same validation as a user's file (armfile.parse_arm).
The geometry is deliberately general: arbitrary unit axes, all three origin_rpy angles,
off-axis centres of mass, full inertia tensors (positive definite, triangle inequality),
rotor inertia, either Coulomb model and a non-default gravity vector.
"""
from __future__ import annotations

import math

import numpy as np

from .armfile import Arm, parse_arm


def _unit(rng) -> list:
    v = rng.normal(size=3)
    return [float(x) for x in v / np.linalg.norm(v)]


def _inertia(rng, mass: float) -> dict:
    """A full inertia tensor about the COM: principal moments from a random box, rotated."""
    a, b, c = rng.uniform(0.04, 0.4, 3)
    pm = mass / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    Ic = Q @ np.diag(pm) @ Q.T
    return {"ixx": float(Ic[0, 0]), "iyy": float(Ic[1, 1]), "izz": float(Ic[2, 2]),
            "ixy": float(Ic[0, 1]), "ixz": float(Ic[0, 2]), "iyz": float(Ic[1, 2])}


_AXES = ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0],
         [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0])


def random_arm_data(rng: np.random.Generator, n: int, name: str | None = None,
                    coulomb_model: str | None = None, right_angles: bool = False,
                    pose: bool = False) -> dict:
    """An arm-file dict for an n-joint random arm (SI units).

    right_angles: axes along +-x, +-y, +-z and origin_rpy in multiples of pi/2 (industrial
    arms such as the UR5 and the Panda), with everything else still random.
    pose: also a random tool orientation ([end_effector] rpy) and the pose task space
    (n >= 6); the draws of the other values are unchanged."""
    joints = []
    for i in range(n):
        mass = float(rng.uniform(0.5, 6.0))
        if right_angles:
            rpy = [float(x) for x in rng.integers(-2, 3, 3) * (math.pi / 2)]
            axis = list(_AXES[int(rng.integers(6))])
        else:
            rpy = [float(x) for x in rng.uniform(-math.pi, math.pi, 3)]
            axis = _unit(rng)
        joints.append({
            "name": f"j{i}",
            "origin_xyz": [float(x) for x in rng.uniform(-0.3, 0.3, 3)],
            "origin_rpy": rpy,
            "axis": axis,
            "viscous_friction": float(rng.uniform(0.0, 2.0)),
            "coulomb_friction": float(rng.uniform(0.0, 1.0)),
            "rotor_inertia": float(rng.uniform(0.0, 0.05)),
            "torque_limit": float(rng.uniform(20.0, 200.0)),
            "encoder_counts_per_rev": 65536,
            "link": {"mass": mass, "com": [float(x) for x in rng.uniform(-0.2, 0.2, 3)],
                     "inertia": _inertia(rng, mass)},
        })
    g = rng.normal(size=3)
    g = 9.81 * g / np.linalg.norm(g)
    model = coulomb_model or ("sign", "tanh")[int(rng.integers(2))]
    data = {
        "arm": {"name": name or f"random{n}", "description": f"random {n}-joint arm",
                "gravity": [float(x) for x in g]},
        "joint": joints,
        "end_effector": {"point": [float(x) for x in rng.uniform(-0.2, 0.2, 3)]},
        "friction": {"coulomb_model": model, "tanh_velocity": float(rng.uniform(0.005, 0.05))},
        "task": {"spaces": ["cartesian", "cylindrical"]},
    }
    if pose:
        data["end_effector"]["rpy"] = [float(x) for x in rng.uniform(-math.pi, math.pi, 3)]
        data["task"]["spaces"].append("pose")
    return data


def random_arm(rng: np.random.Generator, n: int, **kw) -> Arm:
    """A validated random Arm (see random_arm_data)."""
    data = random_arm_data(rng, n, **kw)
    return parse_arm(data, source=f"<random_arm n={n}>")
