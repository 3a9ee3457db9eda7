"""Arm file (TOML) loading and validation.

An arm file describes a serial chain of revolute joints. Units are SI: m, kg,
kg*m^2, rad, N*m, N*m*s/rad, m/s^2. Each `[[joint]]` places its joint frame in
the parent link's frame (`origin_xyz` in m, `origin_rpy` fixed-axis
roll-pitch-yaw in rad, the URDF convention) and rotates about `axis`, given in
the joint frame. The link driven by the joint lives in the joint frame: its
`com` (m) and its `inertia` tensor about the centre of mass (kg*m^2) are in
that frame. See docs/armfile.md for every key. An arm file may
instead name a URDF (`[arm] urdf`, `tip`) and override its friction, rotor
inertia, encoder counts and torque limits per joint (derive/urdf_import.py).

`parse_arm(data)` returns an `Arm` or raises `ArmFileError`, which carries one message
per problem, each naming the file and the key; `derive.armload.load_arm(path)` reads a
file (TOML, an arm file over a URDF, or a URDF) and calls it.
"""
from __future__ import annotations

import math

from .arm_checks import Checker, inertia_problem, near_names, short, unit_vector  # noqa: F401
from .arm_types import (COULOMB_MODELS, DEFAULT_TASK_SPACES, INERTIA_KEYS, MAX_COUNTS,  # noqa: F401
                        MAX_JOINTS, MAX_MAGNITUDE, NAME_RE, POSE_MIN_JOINTS, TASK_SPACES, Arm,
                        ArmFileError, Joint, Link, joint_count_problem, one_line)
from .inertia import rpy_matrix  # noqa: F401 (re-exported: the one rpy convention)


# ---------------------------------------------------------------- schema
# key -> (kind, required, default)
_ARM_KEYS = {"name": ("name", True, None), "description": ("str", False, ""),
             "gravity": ("vec3", False, (0.0, 0.0, -9.81)),
             "inertia": ("str", False, "strict")}
JOINT_KEYS = {
    "name": ("name", True, None),
    "origin_xyz": ("vec3", True, None),
    "origin_rpy": ("vec3", False, (0.0, 0.0, 0.0)),
    "axis": ("vec3", True, None),
    "viscous_friction": ("nonneg", True, None),
    "coulomb_friction": ("nonneg", True, None),
    "rotor_inertia": ("nonneg", False, 0.0),
    "torque_limit": ("pos", True, None),
    "encoder_counts_per_rev": ("posint", False, None),
    "link": ("table", True, None),
    "position_limits": ("range", False, None),
    "velocity_limit": ("pos", False, None),
}
#: the joint keys [joint_defaults] may set for every joint (a [[joint]] entry wins); in an
#: arm file and in an overlay over a URDF (derive.urdf_rules)
DEFAULTABLE_JOINT_KEYS = ("viscous_friction", "coulomb_friction", "rotor_inertia",
                          "encoder_counts_per_rev", "torque_limit", "position_limits",
                          "velocity_limit")
#: joint keys whose absence (None) is a valid value
_OPTIONAL_JOINT_KEYS = ("encoder_counts_per_rev", "position_limits", "velocity_limit")
_LINK_KEYS = {"mass": ("pos", True, None), "com": ("vec3", True, None),
              "inertia": ("table", True, None)}
# warn / repair inertia policies: a massless link is allowed (M(q) is checked instead)
_LINK_KEYS_MASSLESS = {**_LINK_KEYS, "mass": ("nonneg", True, None)}
_EE_KEYS = {"point": ("vec3", True, None), "rpy": ("vec3", False, (0.0, 0.0, 0.0))}
_FRICTION_KEYS = {"coulomb_model": ("str", False, "sign"), "tanh_velocity": ("pos", False, 0.01)}
_TASK_KEYS = {"spaces": ("strlist", False, list(DEFAULT_TASK_SPACES))}
_FE_KEYS = {"manipulability_threshold": ("nonneg", False, 1e-3),
            "damping_max": ("nonneg", False, 0.05)}
_TOP_KEYS = {"arm": ("table", True, None), "joint": ("tablelist", True, None),
             "end_effector": ("table", True, None), "friction": ("table", False, {}),
             "task": ("table", False, {}), "force_estimate": ("table", False, {}),
             "provenance": ("table", False, {}), "joint_defaults": ("table", False, {})}


def _check_inertia(chk: Checker, key: str, data, policy: str = "strict",
                   out: list | None = None, checked: bool = False) -> tuple[float, ...] | None:
    if not isinstance(data, dict):
        chk.err(key, "must be a table {ixx, iyy, izz, ixy, ixz, iyz}")
        return None
    for k in data:
        if k not in INERTIA_KEYS:
            chk.unknown_key(f"{key}.{k}", k, INERTIA_KEYS)
    vals = []
    for k in INERTIA_KEYS:
        if k not in data:
            chk.err(f"{key}.{k}", "missing required key")
            vals.append(None)
        else:
            vals.append(chk.number(f"{key}.{k}", data[k]))
    if any(v is None for v in vals):
        return None
    ixx, iyy, izz, ixy, ixz, iyz = vals
    I = [[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]
    if policy == "strict":
        why = inertia_problem(I)
        if why is not None:
            chk.err(key, f"inertia tensor {why} (an [arm] inertia = \"warn\" or \"repair\" "
                         "policy accepts or fixes CAD values; see derive/inertia_policy.py)")
            return None
        return tuple(vals)
    return _policy_inertia(chk, key, I, policy, out, checked)


def _policy_inertia(chk, key, I, policy, out, checked):
    """The warn / repair policies for one arm-file link tensor (see inertia_policy)."""
    from .inertia_policy import repair, repair_note, violation
    bad = violation(I)
    where = f"{chk.source}: {key}" + (f" (joint {chk.joint_names[int(key[6:key.index(']')])]!r})"
                                      if key.startswith("joint[") else "")
    if bad is None or (checked and bad[0] == "triangle"):
        v = I
    elif policy == "repair":
        v = repair(I).tolist()
        if out is not None:
            out.append(repair_note(where, I, v))
    elif bad[0] == "indefinite":
        chk.err(key, f"inertia tensor {bad[1]}: its spatial inertia is not positive "
                     "semi-definite, no model can use it; fix the values, or set [arm] "
                     "inertia = \"repair\" (--inertia repair) for the nearest consistent one")
        return None
    else:
        v = I
        if out is not None:
            out.append(f"{where}: inertia tensor {bad[1]}; kept as is (--inertia warn; "
                       "--inertia repair for the nearest consistent tensor)")
    return (v[0][0], v[1][1], v[2][2], v[0][1], v[0][2], v[1][2])


def _joint_defaults(chk, jd) -> dict:
    """The valid [joint_defaults] entries (raw values, merged under each [[joint]]); a bad
    one is reported under its own key and not merged."""
    out = {}
    for k, v in jd.items():
        if k not in DEFAULTABLE_JOINT_KEYS:
            chk.unknown_key(f"joint_defaults.{k}", k, DEFAULTABLE_JOINT_KEYS,
                            "; geometry and links are per joint")
        elif chk.value(f"joint_defaults.{k}", JOINT_KEYS[k][0], v) is not None:
            out[k] = v
    return out


def parse_arm(data: dict, source: str = "<arm>", sha256: str = "", inertia: str | None = None,
              checked: bool = False) -> Arm:
    """Validate an already-parsed TOML document; raise ArmFileError listing every problem.

    inertia: the policy for inconsistent link inertias (warn, repair, strict), overriding
    [arm] inertia (default strict). checked: the caller (the URDF import) has applied the
    policy to the parts of each link already; only an indefinite merged tensor is refused."""
    from .inertia_policy import POLICIES, joint_space_problem
    chk = Checker(source)
    if isinstance(data.get("joint"), list) and len(data["joint"]) > MAX_JOINTS:
        raise ArmFileError([joint_count_problem(source, len(data["joint"]))])
    top = chk.table("", data, _TOP_KEYS)
    arm = chk.table("arm.", top["arm"], _ARM_KEYS) if top["arm"] is not None else None
    policy = inertia or (arm or {}).get("inertia") or "strict"
    if policy not in POLICIES:
        chk.err("arm.inertia", f"must be one of {', '.join(POLICIES)}, got {short(policy)}")
        policy = "strict"
    inertia_notes: list = []
    joints = []
    names = set()
    defaults = _joint_defaults(chk, top["joint_defaults"] or {})
    for i, jd in enumerate(top["joint"] or []):
        if defaults and isinstance(jd, dict):
            jd = {**defaults, **jd}
        jn = jd.get("name") if isinstance(jd, dict) else None
        p = f"joint[{i}]."
        if isinstance(jn, str):
            chk.joint_names[i] = jn
        j = chk.table(p, jd, JOINT_KEYS)
        link = None
        if j["link"] is not None:
            lk = chk.table(p + "link.", j["link"],
                           _LINK_KEYS if policy == "strict" else _LINK_KEYS_MASSLESS)
            inertia = None
            if lk["inertia"] is not None:
                inertia = _check_inertia(chk, p + "link.inertia", lk["inertia"], policy,
                                         inertia_notes, checked)
            if None not in (lk["mass"], lk["com"], inertia):
                link = Link(lk["mass"], lk["com"], inertia)
        if j["axis"] is not None:
            norm = math.sqrt(sum(a * a for a in j["axis"]))
            if norm < 1e-9:
                chk.err(p + "axis", f"must be a non-zero vector, got {list(j['axis'])}")
                j["axis"] = None
            else:
                j["axis"] = unit_vector(j["axis"])
        if j["name"] is not None:
            if j["name"] in names:
                chk.err(p + "name", f"duplicate joint name {j['name']!r}")
            names.add(j["name"])
        if link is not None and all(v is not None for k, v in j.items()
                                    if k not in _OPTIONAL_JOINT_KEYS):
            joints.append(Joint(j["name"], j["origin_xyz"], j["origin_rpy"], j["axis"],
                                j["viscous_friction"], j["coulomb_friction"],
                                j["rotor_inertia"], j["torque_limit"],
                                j["encoder_counts_per_rev"], link, j["position_limits"],
                                j["velocity_limit"]))
    ee = chk.table("end_effector.", top["end_effector"], _EE_KEYS) \
        if top["end_effector"] is not None else {"point": None, "rpy": None}
    fr = chk.table("friction.", top["friction"], _FRICTION_KEYS) \
        if top["friction"] is not None else {}
    if fr.get("coulomb_model") not in (None, *COULOMB_MODELS):
        chk.err("friction.coulomb_model",
                f"must be one of {', '.join(COULOMB_MODELS)}, got {fr['coulomb_model']!r}")
    task = chk.table("task.", top["task"], _TASK_KEYS) if top["task"] is not None else {}
    spaces = task.get("spaces")
    if spaces is not None:
        for s in spaces:
            if s not in TASK_SPACES:
                chk.err("task.spaces", f"unknown task space {s!r} (allowed: {', '.join(TASK_SPACES)})")
        if not spaces:
            chk.err("task.spaces", "must list at least one task space")
        if len(set(spaces)) != len(spaces):
            chk.err("task.spaces", "lists a task space twice")
        if "pose" in spaces and len(joints) < POSE_MIN_JOINTS:
            chk.err("task.spaces", f"'pose' needs at least {POSE_MIN_JOINTS} joints (this arm "
                    f"has {len(joints)}): use 'cartesian' to control the tool position")
    fe = chk.table("force_estimate.", top["force_estimate"], _FE_KEYS) \
        if top["force_estimate"] is not None else {}
    if chk.problems:
        raise ArmFileError(chk.problems)
    if len(joints) != len(top["joint"]):  # pragma: no cover - every skip records a problem
        raise ArmFileError([f"{source}: joint: invalid joint table"])
    res = Arm(name=arm["name"], description=arm["description"], gravity=arm["gravity"],
               joints=tuple(joints), ee_point=ee["point"], ee_rpy=tuple(ee["rpy"]),
               coulomb_model=fr["coulomb_model"], tanh_velocity=fr["tanh_velocity"],
               task_spaces=tuple(spaces), manipulability_threshold=fe["manipulability_threshold"],
               damping_max=fe["damping_max"], source=source, sha256=sha256, raw=data,
               warnings=tuple(inertia_notes + _plausibility(source, arm["gravity"], joints,
                                                            ee["point"])),
               inertia_policy=policy)
    if policy != "strict":
        why = joint_space_problem(res)
        if why is not None:
            raise ArmFileError([f"{source}: {why} (--inertia {policy})"])
    return res


def _plausibility(source, gravity, joints, ee_point):
    """Values that are valid but unlikely in SI units (mm for m, g for kg, ...): warnings."""
    out = []
    g = math.sqrt(sum(x * x for x in gravity))
    if g and not 0.5 < g < 30.0:
        out.append(f"{source}: arm.gravity: magnitude {g:g} m/s^2 is far from 9.81 "
                   "(units are SI: m/s^2)")
    for i, j in enumerate(joints):
        p = f"joint[{i}]"
        for key, vec in (("origin_xyz", j.origin_xyz), ("link.com", j.link.com)):
            d = math.sqrt(sum(x * x for x in vec))
            if d > 10.0:
                out.append(f"{source}: {p}.{key}: {d:g} m from its frame origin "
                           f"(joint {j.name!r}; units are SI: m, not mm)")
        if j.link.mass > 1000.0:
            out.append(f"{source}: {p}.link.mass: {j.link.mass:g} kg (units are SI: kg, not g)")
        if any(abs(x) > 1e3 for x in j.origin_rpy):
            out.append(f"{source}: {p}.origin_rpy: angles are in rad, got {list(j.origin_rpy)}")
    if math.sqrt(sum(x * x for x in ee_point)) > 10.0:
        out.append(f"{source}: end_effector.point: more than 10 m from the last joint "
                   "(units are SI: m)")
    return out
