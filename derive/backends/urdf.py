"""URDF backend: the arm file exported as a URDF (for Pinocchio, MuJoCo, ROS tools and our cross-checks).

Links are named `link_<joint name>`, the tool frame (ee_point, ee_rpy) is a massless
link `end_effector` on a fixed joint. Joint limits are set to +-2 pi (the arm file
has none); `rotor_inertia` is written as a comment because URDF has no
armature element: Pinocchio's `model.armature` or MuJoCo's `armature` take it.
"""
from __future__ import annotations

from .job import Backend, RenderJob
from .preamble import preamble


def _f(x: float) -> str:
    return repr(float(x))


def _v(xs) -> str:
    return " ".join(_f(x) for x in xs)


class UrdfBackend(Backend):
    """<module>.urdf: the arm as the other tools read it."""
    name = "urdf"

    def templates_to_render(self, job: RenderJob) -> list[tuple[str, str]]:
        return [("urdf/arm.urdf.j2", f"{job.module}.urdf")]

    def context(self, job: RenderJob, files: dict) -> dict:
        return dict(urdf_context(job.arm), **job.common(),
                    preamble=preamble(job, "xml", see=f"{job.module}.h; this file has none"))


def urdf_context(arm) -> dict:
    """The template values of the links and joints (strings, shortest round trip)."""
    joints = []
    parent = "base"
    for j in arm.joints:
        child = f"link_{j.name}"
        joints.append({
            "name": j.name, "parent": parent, "child": child, "xyz": _v(j.origin_xyz),
            "rpy": _v(j.origin_rpy), "axis": _v(j.axis), "effort": _f(j.torque_limit),
            "damping": _f(j.viscous_friction), "friction": _f(j.coulomb_friction),
            "armature": _f(j.rotor_inertia), "com": _v(j.link.com), "mass": _f(j.link.mass),
            "I": [_f(x) for x in j.link.inertia],
        })
        parent = child
    return {"joints": joints, "ee": _v(arm.ee_point),
            "ee_rpy": _v(arm.ee_rpy) if any(arm.ee_rpy) else "0 0 0"}
