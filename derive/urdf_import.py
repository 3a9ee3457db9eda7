"""URDF import: the serial chain root -> tip of a URDF as an arm-file dict.

`urdf_to_arm_data(path, tip)` parses the URDF (xml.etree, no mesh is read) and
returns the dict `tomllib` would give for the equivalent arm file, plus notes.
Frames are the URDF's: joint k's frame is its child link's frame, placed by the
joint `<origin>` (m; rpy fixed-axis, R = Rz(y) Ry(p) Rx(r)) in the parent link
frame, rotated by q about `<axis>` (default x). Units SI.

* fixed joints on the chain are composed into the next moving joint's origin;
  after the last moving joint they give `[end_effector] point` (the tip link's
  origin in the last moving link frame) and `rpy` (its orientation: the tool frame);
  an arm of 6 or more joints gets `[task] spaces` with "pose";
* each moving link carries the mass of every link rigidly attached to it: its
  fixed children and whole off-chain subtrees (grippers, sensors; their joints,
  of any type, locked at 0), merged about the combined COM (parallel axes) in
  the moving link's frame. Mass attached to the base does not move: dropped;
* `<dynamics damping friction>` -> viscous_friction, coulomb_friction (default 0),
  `<limit effort>` -> torque_limit, `<limit lower upper>` -> position_limits (revolute
  only; a continuous joint has none), `<limit velocity>` -> velocity_limit (when > 0),
  `continuous` = revolute;
* a joint with a [[lock]] (overlay), and a <mimic> joint on the chain, is a fixed joint at
  its value; an unlocked prismatic joint on the chain is refused, naming the [[lock]] fix
  (derive/urdf_rules.py);
* the inertia of each link that moves with the chain goes through the inertia policy
  (warn, repair, strict: derive/inertia_policy.py); links rigid with the base are not
  checked.

`load_urdf_arm(path, tip, name)` validates the result into an `Arm`;
`load_overlay_arm(...)` does the same for an arm file with `[arm] urdf = ...`
whose `[[joint]]` entries override friction, rotor inertia, encoder counts and
torque limits per joint name. Every problem is one line of an ArmFileError that
names the file and the URDF element.
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .arm_checks import Checker, near_names, short, unit_vector
from .arm_types import DEFAULT_TASK_SPACES, INERTIA_KEYS, POSE_MIN_JOINTS, Arm, ArmFileError
from .armfile import JOINT_KEYS, parse_arm
from .safe_io import capped, read_bytes
from .urdf_chain import chain_joint_names, find_chain, overlay_joint
from .urdf_parse import UrdfTree, arm_identifier, inertia_ok, read_urdf
from .urdf_rules import (OVERLAY_JOINT_KEYS, base_notes, gripper_warning, joint_motion,
                         overlay_extras, inertia_policy_check, chain_links)
# the public names this module had before the parser and the chain left it (re-exported)
from .inertia import matrix_rpy, rpy_matrix  # noqa: F401,E402
from .urdf_parse import JOINT_TYPES, identifier, leaf_links, transform  # noqa: F401,E402
from .urdf_rules import GRIPPER_WORDS, MOVING  # noqa: F401,E402

# [[joint]] keys an arm file may set on top of a URDF, per joint name: OVERLAY_JOINT_KEYS
GEOMETRY_KEYS = ("origin_xyz", "origin_rpy", "axis", "link")
OVERLAY_ARM_KEYS = ("name", "description", "gravity", "urdf", "tip", "inertia")


# ---------------------------------------------------------------- import
@dataclass
class UrdfImport:
    data: dict                     # arm-file-shaped dict (what tomllib gives for an arm file)
    notes: list                    # what was merged, locked, dropped or renamed
    joint_names: dict              # arm-file identifier -> URDF joint name, chain order
    robot_name: str
    tip: str
    sha256: str                    # of the URDF bytes
    warnings: list = None          # inertia policy warnings, gripper-like last joint
    policy: str = "warn"           # the inertia policy applied


def import_urdf(path, tip: str | None, name: str | None = None, overrides: dict | None = None,
                source: str | None = None, blob: bytes | None = None,
                locks: dict | None = None, inertia: str = "warn",
                defaults: dict | None = None) -> UrdfImport:
    """Parse a URDF into an arm-file dict for the chain root -> tip.

    overrides: {joint name (URDF name or identifier): {key: value}} with OVERLAY_JOINT_KEYS,
    applied before the torque_limit check (unknown names are ignored here; the overlay
    checks them); defaults: the same keys for every chain joint (overrides win).
    locks: {URDF joint name: value}, joints held fixed at a value. inertia: the policy for
    inconsistent link inertias (derive/inertia_policy.py). Raises ArmFileError, one line
    per problem."""
    path = Path(path)
    source = source or str(path)
    blob = read_urdf(path) if blob is None else blob
    u = UrdfTree(source, blob)
    root, chain, moving, names, notes = find_chain(u, tip, locks)
    warnings: list = []
    on_chain = {j.name for j in chain}
    index = {j.name: k for k, j in enumerate(moving)}

    ident = {v: k for k, v in names.items()}

    # carriers: every link, the moving link it is rigid with (-1: the base), and its
    # transform in that link's frame at q = 0
    carrier = {root: -1}
    T = {root: np.eye(4)}
    origin = {}
    stack = [root]
    while stack:
        p = stack.pop()
        for j in u.children[p]:
            To = T[p] @ u.origin(f"joint {j.name!r}", j.elem)
            if j.name in u.locks:
                ax = u.numbers(f"joint {j.name!r}", u.find(j.elem, "axis"), "xyz", 3,
                               [1.0, 0.0, 0.0])
                if ax is not None and math.sqrt(sum(a * a for a in ax)) >= 1e-9:
                    To = To @ joint_motion(j, u.locks[j.name], ax)
            if j.name in index:
                origin[j.name] = To
                carrier[j.child], T[j.child] = index[j.name], np.eye(4)
            else:
                carrier[j.child], T[j.child] = carrier[p], To
                if j.name not in on_chain and j.type != "fixed":
                    host = moving[carrier[p]].name if carrier[p] >= 0 else None
                    notes.append(f"joint {j.name!r} ({j.type}) is off the chain: locked at "
                                 f"{u.locks.get(j.name, 0.0):g}, "
                                 + (f"its subtree's mass is merged into link "
                                    f"{moving[carrier[p]].child!r} (joint {host!r})"
                                    if host else "attached to the base (its mass is dropped)")
                                 + (" (its <mimic> is ignored)"
                                    if u.find(j.elem, "mimic") is not None else ""))
        stack.extend(j.child for j in reversed(u.children[p]))

    # inertia per moving link, merged about the combined COM in the link frame
    parts = {k: [] for k in range(-1, len(moving))}
    has_inertial = {k: [] for k in range(-1, len(moving))}
    bad = set()                        # carriers with an <inertial> already reported
    for ln in u.links:
        k = carrier[ln]
        before = len(u.problems)
        ine = u.inertial(ln)
        if ine is not None and k >= 0:
            ine = inertia_policy_check(u, ln, ine, inertia, moving[k], ln in chain_links(chain),
                          notes, warnings)
        if len(u.problems) > before:
            bad.add(k)
        if ine is None:
            continue
        has_inertial[k].append(ln)
        m, c, I = ine
        R, pos = T[ln][:3, :3], T[ln][:3, 3]
        parts[k].append((ln, m, R @ c + pos, R @ I @ R.T))
    notes.extend(base_notes(parts[-1]))
    links = []
    for k, j in enumerate(moving):
        where = f"link {j.child!r}"
        M = sum(m for _, m, _, _ in parts[k])
        if k in bad:
            links.append(None)
            continue
        if M <= 0 and inertia != "strict":
            notes.append(f"{where} (moved by joint {j.name!r}) has no mass: massless, as in "
                         "Pinocchio (the joint-space inertia must stay positive definite)")
            links.append({"mass": 0.0, "com": [0.0, 0.0, 0.0],
                          "inertia": {k_: 0.0 for k_ in INERTIA_KEYS}})
            continue
        if M <= 0:
            if not has_inertial[k]:
                u.err(where, f"has no <inertial>; the link moved by joint {j.name!r} needs a "
                             "mass > 0 under --inertia strict (warn accepts a massless link)")
            else:
                u.err(where, f"mass is zero (with everything rigidly attached to it); the link "
                             f"moved by joint {j.name!r} needs a mass > 0 under --inertia "
                             "strict (warn accepts a massless link)")
            links.append(None)
            continue
        com = sum((m / M) * c for _, m, c, _ in parts[k])
        I = np.zeros((3, 3))
        for _, m, c, Ic in parts[k]:
            d = c - com
            I += Ic + m * (float(d @ d) * np.eye(3) - np.outer(d, d))
        I = 0.5 * (I + I.T)
        merged = [ln for ln, m, _, _ in parts[k] if m > 0 and ln != j.child]
        if merged:
            notes.append(f"joint {j.name!r}: link {j.child!r} carries the rigidly attached "
                         f"link(s) {', '.join(merged)} ({M:.6g} kg in all)")
        what = "the merged inertia" if merged else "<inertia>"
        if inertia == "strict" and not inertia_ok(
                u, where, I, definite=True, what=what,
                fix=" (--inertia strict; --inertia warn accepts a zero moment as long as the "
                    "joint-space inertia stays positive definite)"):
            links.append(None)
            continue
        links.append({"mass": float(M), "com": [float(x) for x in com],
                      "inertia": {"ixx": float(I[0, 0]), "iyy": float(I[1, 1]),
                                  "izz": float(I[2, 2]), "ixy": float(I[0, 1]),
                                  "ixz": float(I[0, 2]), "iyz": float(I[1, 2])}})

    # overrides by joint name
    overrides = dict(overrides or {})
    defaults = dict(defaults or {})
    by_ident = {}
    for key, vals in overrides.items():
        s, _ = overlay_joint(key, names)
        if s is not None:
            by_ident[s] = vals

    joints = []
    for k, j in enumerate(moving):
        where = f"joint {j.name!r}"
        s = ident[j.name]
        To = origin[j.name]
        ax_el = u.find(j.elem, "axis")
        axis = u.numbers(where, ax_el, "xyz", 3, [1.0, 0.0, 0.0])
        if axis is not None and math.sqrt(sum(a * a for a in axis)) < 1e-9:
            u.err(where, f"<axis xyz> must be a non-zero vector, got {ax_el.get('xyz')!r}")
            axis = None
        dyn = u.find(j.elem, "dynamics")
        dv = u.numbers(where, dyn, "damping", 1, 0.0)
        cr = u.numbers(where, dyn, "friction", 1, 0.0)
        for key, v in (("damping", dv), ("friction", cr)):
            if v is not None and v < 0:
                u.err(where, f"<dynamics {key}> must be >= 0, got {v:g}")
        lim = u.find(j.elem, "limit")
        effort = u.numbers(where, lim, "effort", 1, None)
        ov = {**defaults, **by_ident.get(s, {})}
        jd = {"name": s, "origin_xyz": [float(x) for x in To[:3, 3]],
              "origin_rpy": list(matrix_rpy(To[:3, :3])),
              "axis": list(unit_vector(axis)) if axis else [1.0, 0.0, 0.0],
              "viscous_friction": float(dv or 0.0), "coulomb_friction": float(cr or 0.0)}
        if "torque_limit" not in ov:
            fix = (f"; set it in an arm-file overlay ([arm] urdf = ..., tip = ...; [[joint]] "
                   f"name = \"{j.name}\", torque_limit = ..., or [joint_defaults] "
                   "torque_limit = ... for every joint)")
            if effort is None:
                if lim is None or lim.get("effort") is None:
                    u.err(where, "has no <limit effort=...> (N*m) and no override gives its "
                                 "torque_limit" + fix)
            elif effort <= 0:
                u.err(where, f"<limit effort> must be > 0 (N*m), got {effort:g}" + fix)
            else:
                jd["torque_limit"] = float(effort)
        jd.update(_limits(u, where, j.type, lim))
        jd.update(ov)
        jd["link"] = links[k]
        joints.append(jd)
    if u.problems:
        raise ArmFileError(u.problems)

    ee = T[tip][:3, 3]
    if name is None:
        name = arm_identifier(u.robot_name or path.stem)
        if name != u.robot_name:
            notes.append(f"arm name {name!r} (from the URDF robot name {u.robot_name!r})")
    sha = hashlib.sha256(blob).hexdigest()
    data = {"arm": {"name": name, "description": f"{u.robot_name or path.stem} from "
                                                 f"{path.name}, chain {root} -> {tip}",
                    "gravity": [0.0, 0.0, -9.81]},
            "joint": joints,
            "end_effector": {"point": [float(x) for x in ee],
                             "rpy": list(matrix_rpy(T[tip][:3, :3]))},   # the tip's frame
            # arms that can hold an orientation get the pose space by default
            **({"task": {"spaces": [*DEFAULT_TASK_SPACES, "pose"]}}
               if len(moving) >= POSE_MIN_JOINTS else {}),
            "provenance": {"urdf_import": {"urdf": path.name, "urdf_sha256": sha,
                                           "root": root, "tip": tip,
                                           "joint_names": dict(names), "inertia": inertia}}}
    if u.locks:
        data["provenance"]["urdf_import"]["locked"] = {k: float(v) for k, v in u.locks.items()}
    if inertia != "strict":
        data["arm"]["inertia"] = inertia
    warnings += gripper_warning(source, moving, root, tip)
    return UrdfImport(data, notes, names, u.robot_name, tip, sha, warnings, inertia)


def _limits(u, where, jtype, lim) -> dict:
    """position_limits and velocity_limit of one joint from its <limit> (may be None)."""
    out = {}
    if lim is None:
        return out
    lo = u.numbers(where, lim, "lower", 1, None)
    hi = u.numbers(where, lim, "upper", 1, None)
    if jtype == "revolute" and lo is not None and hi is not None:
        if lo < hi:
            out["position_limits"] = [float(lo), float(hi)]
        elif not lo == hi == 0.0:       # URDF's default 0, 0 means "not given"
            u.err(where, f"<limit lower> must be < upper, got {lo:g} and {hi:g}")
    vel = u.numbers(where, lim, "velocity", 1, None)
    if vel is not None and vel > 0:
        out["velocity_limit"] = float(vel)
    return out


def urdf_to_arm_data(path, tip: str | None, name: str | None = None) -> tuple[dict, list]:
    """(arm-file dict, notes) for the URDF chain root -> tip; parse_arm validates the dict."""
    imp = import_urdf(path, tip, name)
    return imp.data, imp.notes


def _digest(*parts: bytes) -> str:
    h = hashlib.sha256(b"tachi-impedance urdf arm\0")
    for p in parts:
        h.update(len(p).to_bytes(8, "little"))
        h.update(p)
    return h.hexdigest()


def load_urdf_arm(path, tip: str | None, name: str | None = None,
                  inertia: str | None = None) -> Arm:
    """An Arm straight from a URDF. sha256 covers the URDF bytes, the tip, the name and the
    inertia policy (default warn)."""
    path = Path(path)
    blob = read_urdf(path)
    policy = _checkinertia_policy_check(str(path), "--inertia", inertia or "warn")
    imp = import_urdf(path, tip, name, blob=blob, inertia=policy)
    sha = _digest(blob, f"tip={tip}\nname={name or ''}\ninertia={policy}\n".encode())
    return _finish(imp, str(path), sha, path)


def _checkinertia_policy_check(source: str, key: str, policy) -> str:
    from .inertia_policy import POLICIES
    if policy not in POLICIES:
        raise ArmFileError([f"{source}: {key}: must be one of {', '.join(POLICIES)}, got "
                            f"{short(policy)}"])
    return policy


def _finish(imp: UrdfImport, source: str, sha: str, upath: Path) -> Arm:
    """parse_arm on the import (the policy already applied per URDF link), with its notes
    and warnings."""
    arm = parse_arm(imp.data, source=source, sha256=sha, inertia=imp.policy, checked=True)
    return replace(arm, urdf_source=str(upath), notes=tuple(imp.notes),
                   warnings=tuple(imp.warnings) + arm.warnings)


def load_overlay_arm(data: dict, blob: bytes, source: str, inertia: str | None = None) -> Arm:
    """An arm file with `[arm] urdf = ...` (relative to the arm file) and `tip = ...`.

    Its [[joint]] entries set OVERLAY_JOINT_KEYS per joint name (URDF name or identifier),
    [joint_defaults] the same keys for every chain joint; [[lock]] joint = ..., value = ...
    holds a URDF joint at a value (rad, or m for a prismatic joint); [arm] inertia is the
    inertia policy (default warn; `inertia`, from --inertia, wins);
    [arm] name/description/gravity, [end_effector] point, [friction], [task],
    [force_estimate] and [provenance] replace the URDF's defaults. sha256 covers the
    arm-file bytes, the URDF bytes and the policy."""
    chk = Checker(source)
    locks, defaults, policy = overlay_extras(chk, data, inertia)
    arm = data.get("arm")
    for k in arm:
        if k not in OVERLAY_ARM_KEYS:
            chk.unknown_key(f"arm.{k}", k, OVERLAY_ARM_KEYS)
    urdf_rel = chk.value("arm.urdf", "str", arm["urdf"])
    tip = arm.get("tip")
    if tip is not None:
        tip = chk.value("arm.tip", "str", tip)
    overrides, seen = [], {}            # [(index, name, values)]
    jl = data.get("joint", [])
    if not isinstance(jl, list) or not all(isinstance(t, dict) for t in jl):
        chk.err("joint", "must be an array of tables ([[joint]])")
        jl = []
    for i, jd in enumerate(jl):
        p = f"joint[{i}]."
        jn = jd.get("name")
        if not isinstance(jn, str):
            chk.err(p + "name", "missing: an overlay [[joint]] names the URDF joint it changes")
            continue
        chk.joint_names[i] = jn
        vals = {}
        for k, v in jd.items():
            if k == "name":
                continue
            if k in GEOMETRY_KEYS:
                chk.err(p + k, "geometry and link inertia come from the URDF; edit the URDF, "
                               "or write the resolved arm file with --write-arm and edit that")
            elif k not in OVERLAY_JOINT_KEYS:
                chk.unknown_key(p + k, k, OVERLAY_JOINT_KEYS, label="allowed over a URDF")
            else:
                x = chk.value(p + k, JOINT_KEYS[k][0], v)
                if x is not None:
                    vals[k] = x
        overrides.append((i, jn, vals))
    if chk.problems or urdf_rel is None:
        raise ArmFileError(chk.problems)
    upath = Path(urdf_rel)
    if not upath.is_absolute():
        upath = Path(source).parent / upath
    try:
        ublob = read_bytes(upath)        # a regular file within TACHI_MAX_FILE_MB
    except OSError as e:
        raise ArmFileError([f"{source}: arm.urdf: cannot read {upath}: {e.strerror or e}"]) \
            from None
    except ValueError as e:
        raise ArmFileError([f"{source}: arm.urdf: cannot read {short(str(upath))}: {e}"]) \
            from None
    # overlay joint names must be on the chain (URDF name or identifier)
    root, names = chain_joint_names(upath, tip, blob=ublob, locks=locks)
    for i, jn, _ in overrides:
        s, why = overlay_joint(jn, names)
        if why:
            chk.err(f"joint[{i}].name", f"{why} in {upath}")
        elif s is None:
            cands = list(names.values()) + list(names)
            near = near_names(jn, cands)
            hint = f"did you mean {near[0]!r}? " if near else ""
            chk.err(f"joint[{i}].name", f"{jn!r} is not a moving joint of the chain "
                    f"{root} -> {tip} in {upath} "
                    f"({hint}chain joints: {capped(names.values())})")
        elif s in seen:
            chk.err(f"joint[{i}].name", f"joint {jn!r} is already set by joint[{seen[s]}]")
        else:
            seen[s] = i
    if chk.problems:
        raise ArmFileError(chk.problems)
    name = arm.get("name") if isinstance(arm.get("name"), str) else None
    imp = import_urdf(upath, tip, name, blob=ublob,
                      overrides={jn: v for _, jn, v in overrides}, locks=locks,
                      inertia=policy, defaults=defaults)
    out = imp.data
    for k in ("name", "description", "gravity"):
        if k in arm:
            out["arm"][k] = arm[k]
    for k, v in data.items():
        if k in ("arm", "joint", "lock", "joint_defaults"):
            continue
        if k == "provenance" and isinstance(v, dict):
            out["provenance"] = {**v, "urdf_import": out["provenance"]["urdf_import"]}
        elif k == "end_effector" and isinstance(v, dict) and \
                isinstance(out.get("end_effector"), dict):
            # key by key: an overlay giving only `point` keeps the URDF tip's `rpy`
            out["end_effector"] = {**out["end_effector"], **v}
        else:
            out[k] = v
    sha = _digest(blob, ublob, f"inertia={policy}".encode())
    return _finish(imp, source, sha, upath)
