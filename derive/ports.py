"""The unit of every port of the generated functions, by port name and task space.

Ports get their unit where they are defined (derive/expressions.py, `Port.unit`); the
manifest and the headers read it from there. Task-space ports list one unit per component
(cylindrical coordinates are r [m], phi [rad], z [m]; gains in rad-based units for phi);
the pose space's ports are translation first, then rotation (derive/pose.py).
"""
from __future__ import annotations

#: SI unit of each port, by port name (task-space ports: per space, see _port_unit)
PORT_UNITS = {"q": "rad", "qd": "rad/s", "qdd": "rad/s^2", "tau": "N*m", "I": "kg*m^2",
              "c": "N*m", "g": "N*m", "f": "N*m", "C": "N*m", "E": "J", "p": "SI (per entry)",
              "status": "1", "Y": "SI (N*m per theta unit)", "J": "task unit/rad",
              "Jdot": "task unit/(rad*s)"}
_TASK_UNITS = {"cartesian": ("m", "m", "m"), "cylindrical": ("m", "rad", "m"), "pose": None}
#: the pose space's ports: translation first, then rotation (derive/pose.py)
_POSE_UNITS = {"X": "m (3), 1 (rotation matrix, 9)", "X0": "m (3), 1 (rotation matrix, 9)",
               "e": "m (3), rad (3)", "Xd0": "m/s (3), rad/s (3)",
               "Xdd0": "m/s^2 (3), rad/s^2 (3)", "a": "m/s^2 (3), rad/s^2 (3)",
               "Fe": "N (3), N*m (3)", "M": "kg, kg*m, kg*m^2 (6x6 blocks)",
               "B": "N*s/m .. N*m*s/rad (6x6 blocks)", "K": "N/m .. N*m/rad (6x6 blocks)",
               "J": "m/rad (rows 1-3), 1 (rows 4-6)"}
_TASK_PORTS = {"X": "{}", "X0": "{}", "L": "{}", "Xd0": "{}/s", "Xdd0": "{}/s^2",
               "a": "{}/s^2", "Fe": "N", "M": "kg", "B": "N*s/m", "K": "N/m"}


def port_unit(name: str, space: str | None) -> str:
    """The unit of a port; task-space ports list one unit per component (cylindrical
    coordinates are r [m], phi [rad], z [m]; gains in rad-based units for phi)."""
    if space == "pose" and name in _POSE_UNITS:
        return _POSE_UNITS[name]
    if name in PORT_UNITS:
        return PORT_UNITS[name]
    if _TASK_UNITS.get(space) and name in _TASK_PORTS:
        fmt = _TASK_PORTS[name]
        return ", ".join(fmt.format(u) for u in _TASK_UNITS[space]) if "{}" in fmt else fmt
    return ""



def function_space(fn_name: str) -> str | None:
    """The task space a generated function belongs to (its name's suffix), or None."""
    return next((s for s in _TASK_UNITS if fn_name.endswith("_" + s)), None)
