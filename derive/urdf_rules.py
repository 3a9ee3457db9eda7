"""The URDF import's rules for what enters the model (used by derive/urdf_import.py).

* [[lock]] and mimic joints: a locked joint is a fixed one at its value (rad, or m for a
  prismatic joint); a <mimic> joint on the chain is locked at offset + multiplier * the
  leader's locked value (0 when the leader moves): it is not an independent degree of
  freedom. An unlocked prismatic, floating or planar joint on the chain is refused,
  naming the fix.
* the inertia policy per URDF link (derive/inertia_policy.py): only links that move with a
  chain joint are checked; links rigid with the fixed root are named in a note.
* the overlay's [[lock]], [joint_defaults] and [arm] inertia.
* a warning when the chain ends in a gripper- or finger-like joint.
"""
from __future__ import annotations

import math

import numpy as np

from .arm_checks import Checker, short, unit_vector
from .armfile import DEFAULTABLE_JOINT_KEYS, JOINT_KEYS

MOVING = ("revolute", "continuous")
LOCKABLE = (*MOVING, "prismatic")
OVERLAY_JOINT_KEYS = DEFAULTABLE_JOINT_KEYS      # what an overlay [[joint]] may set


def _lock_snippet(j) -> str:
    return f'[[lock]] joint = "{j.name}", value = ...'


def chain_joint_checks(u, chain, root: str, tip: str) -> list:
    """Locks and joint types on the chain: unknown or unlockable [[lock]] joints, unlocked
    prismatic / floating / planar joints (refused, naming the fix), mimic joints (locked at
    offset + multiplier * the leader's locked value, 0 if the leader moves). Notes."""
    notes, on = [], f"on the chain {root} -> {tip}"
    for name in list(u.locks):
        j = u.joints.get(name)
        if j is None:
            u.err(f"[[lock]] joint {name!r}", "is not a joint of the URDF"
                  + u.hint(name, u.joints))
        elif j.type not in LOCKABLE:
            u.err(f"[[lock]] joint {name!r}", f"is a {j.type} joint; only revolute, "
                  "continuous and prismatic joints can be locked at a value")
    for j in chain:
        where = f"joint {j.name!r}"
        mimic = u.find(j.elem, "mimic")
        if j.name in u.locks:
            if j.name in u.joints and j.type in LOCKABLE:
                unit = "m" if j.type == "prismatic" else "rad"
                notes.append(f"joint {j.name!r} ({j.type}, {on}) is locked at "
                             f"{u.locks[j.name]:g} {unit} ([[lock]]): a fixed joint")
            continue
        if mimic is not None and j.type in LOCKABLE:
            mult = u.numbers(where, mimic, "multiplier", 1, 1.0)
            off = u.numbers(where, mimic, "offset", 1, 0.0)
            lead = mimic.get("joint", "")
            v = (off or 0.0) + (mult if mult is not None else 1.0) * u.locks.get(lead, 0.0)
            u.locks[j.name] = v
            notes.append(f"joint {j.name!r} ({j.type}, {on}) has <mimic joint={lead!r}>: it "
                         f"is not an independent degree of freedom, so it is locked at {v:g} "
                         f"(offset + multiplier * {lead!r} at "
                         f"{u.locks.get(lead, 0.0):g}); another value: "
                         f"{_lock_snippet(j)} in an overlay")
            continue
        if j.type == "prismatic":
            u.err(where, f"prismatic joint {on}: the model has revolute joints only; lock it "
                         f"in an arm-file overlay ([arm] urdf = ..., tip = ...; "
                         f"{_lock_snippet(j)} in m) or pick a tip before it")
        elif j.type in ("floating", "planar"):
            u.err(where, f"{j.type} joint {on}: not supported (a fixed-base serial chain); "
                         "pick a tip before it, or a URDF rooted after it")
    return notes


def joint_motion(j, value: float, axis) -> np.ndarray:
    """The joint's own motion at `value`: rotation (rad) or translation (m) along axis."""
    T = np.eye(4)
    if value:
        a = np.asarray(unit_vector(axis), dtype=float)
        if j.type == "prismatic":
            T[:3, 3] = value * a
        else:
            K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
            T[:3, :3] = np.eye(3) + math.sin(value) * K + (1 - math.cos(value)) * K @ K
    return T


GRIPPER_WORDS = ("finger", "gripper", "jaw", "knuckle", "thumb")


def gripper_warning(source: str, moving, root: str, tip: str) -> list:
    """A warning when the chain's last moving joint looks like a gripper or finger joint."""
    if len(moving) < 2:
        return []
    j = moving[-1]
    if any(w in f"{j.name} {j.child}".lower() for w in GRIPPER_WORDS):
        return [f"{source}: the chain {root} -> {tip} ends in joint {j.name!r}, which looks "
                f"like a gripper/finger joint: it becomes arm joint {len(moving)}; for the "
                f"arm alone pick the tip {j.parent!r} or one before it (--list shows every "
                "tip's chain)"]
    return []


def chain_links(chain) -> set:
    """The links on the chain (children of its joints)."""
    return {j.child for j in chain}


def inertia_policy_check(u, ln: str, ine, policy: str, host, on_chain: bool, notes: list,
                         warnings: list):
    """One URDF link's (mass, com, inertia) as it enters the model, under the policy."""
    from .inertia_policy import repair, repair_note, violation
    m, c, I = ine
    bad = violation(I)
    if bad is None:
        return ine
    where = f"link {ln!r}"
    place = ("on the chain" if on_chain else
             f"off the chain, rigid with link {host.child!r} (moved by joint {host.name!r})")
    fix = ("--inertia repair (or [arm] inertia = \"repair\" in an overlay) for the nearest "
           "consistent tensor, or fix the URDF")
    if policy == "strict":
        u.err(where, f"<inertia> {bad[1]} ({place}); {fix}, or --inertia warn to keep it"
              if bad[0] == "triangle" else f"<inertia> {bad[1]} ({place}); {fix}")
        return None
    if policy == "repair":
        J = repair(I)
        notes.append(repair_note(f"{where} ({place})", I, J))
        return m, c, J
    if bad[0] == "indefinite":
        u.err(where, f"<inertia> {bad[1]} ({place}): its spatial inertia is not positive "
                     f"semi-definite, no model can use it; {fix}")
        return None
    warnings.append(f"{u.source}: {where}: <inertia> {bad[1]} ({place}); kept as is, as "
                    f"Pinocchio uses it (--inertia warn); {fix}")
    return ine


def base_notes(parts) -> list:
    """Notes on the links rigid with the fixed root: their mass and inertia are dropped
    (never checked), naming the ones whose inertia is inconsistent."""
    from .inertia_policy import violation
    out = []
    base_mass = sum(m for _, m, _, _ in parts)
    if base_mass > 0:
        held = [ln for ln, m, _, _ in parts if m > 0]
        out.append(f"link(s) {', '.join(held)} ({base_mass:.6g} kg) are rigid with the base: "
                   "they do not move, their mass is dropped")
    odd = [ln for ln, _, _, I in parts if violation(I) is not None]
    if odd:
        out.append(f"link(s) {', '.join(odd)}: inconsistent <inertia>, ignored: rigid with "
                   "the fixed root, they do not enter the model")
    return out


def overlay_extras(chk: Checker, data: dict, inertia: str | None):
    """([[lock]] {joint: value}, [joint_defaults] {key: value}, inertia policy) of an
    overlay; problems go to chk."""
    from .inertia_policy import POLICIES
    locks = {}
    ll = data.get("lock", [])
    if not isinstance(ll, list) or not all(isinstance(t, dict) for t in ll):
        chk.err("lock", "must be an array of tables ([[lock]] joint = \"...\", value = ...)")
        ll = []
    for i, t in enumerate(ll):
        for k in t:
            if k not in ("joint", "value"):
                chk.err(f"lock[{i}].{k}", "unknown key (allowed: joint, value)")
        jn = t.get("joint")
        if not isinstance(jn, str):
            chk.err(f"lock[{i}].joint", "missing: the URDF joint to hold at `value`")
            continue
        if "value" not in t:
            chk.err(f"lock[{i}].value", f"missing: the value (rad, or m) to hold {jn!r} at")
            continue
        v = chk.number(f"lock[{i}].value", t["value"])
        if jn in locks:
            chk.err(f"lock[{i}].joint", f"joint {jn!r} is locked twice")
        elif v is not None:
            locks[jn] = v
    defaults = {}
    jd = data.get("joint_defaults", {})
    if not isinstance(jd, dict):
        chk.err("joint_defaults", "must be a table of per-joint keys for every chain joint")
        jd = {}
    for k, v in jd.items():
        if k not in OVERLAY_JOINT_KEYS:
            chk.err(f"joint_defaults.{k}", f"unknown key (allowed: "
                                           f"{', '.join(OVERLAY_JOINT_KEYS)})")
        else:
            x = chk.value(f"joint_defaults.{k}", JOINT_KEYS[k][0], v)
            if x is not None:
                defaults[k] = x
    policy = inertia or data["arm"].get("inertia", "warn")
    if policy not in POLICIES:
        chk.err("arm.inertia", f"must be one of {', '.join(POLICIES)}, got {short(policy)}")
        policy = "warn"
    return locks, defaults, policy
