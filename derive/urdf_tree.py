"""`python -m derive robot.urdf --list`: the kinematic tree of a URDF, and what each
candidate tip would make the chain (moving joints root -> tip, with the joints that need a
[[lock]] and a warning for a gripper- or finger-like last joint)."""
from __future__ import annotations

from pathlib import Path

from .arm_types import ArmFileError
from .urdf_parse import UrdfTree, read_urdf
from .urdf_rules import GRIPPER_WORDS, MOVING


def tree_listing(path) -> str:
    path = Path(path)
    u = UrdfTree(str(path), read_urdf(path))
    if u.problems:
        raise ArmFileError(u.problems)
    roots = [n for n in u.links if n not in u.parent_joint]
    if len(roots) != 1:
        raise ArmFileError([f"{path}: <robot>: {len(roots)} root links; a URDF is one tree"])
    root = roots[0]
    lines = [f"{path}: robot {u.robot_name!r}, {len(u.links)} links, {len(u.joints)} joints",
             "", "tree (joint [type] -> child link):", f"  {root}"]
    seen = set()

    def walk(link, depth):
        for j in u.children[link]:
            if j.child in seen:
                continue
            seen.add(j.child)
            mimic = " mimic" if u.find(j.elem, "mimic") is not None else ""
            lines.append(f"  {'  ' * depth}{j.name} [{j.type}{mimic}] -> {j.child}")
            walk(j.child, depth + 1)
    walk(root, 1)
    lines += ["", "candidate tips (leaf links, and the link before a gripper; "
                  "--tip LINK):"]
    for tip in _tips(u, root):
        chain, link = [], tip
        while link != root and link in u.parent_joint:
            chain.append(u.parent_joint[link])
            link = u.parent_joint[link].parent
        chain.reverse()
        moving = [j for j in chain if j.type in MOVING and u.find(j.elem, "mimic") is None]
        lock = [j for j in chain if j.type == "prismatic"
                or (j.type in MOVING and u.find(j.elem, "mimic") is not None)]
        bad = [j for j in chain if j.type in ("floating", "planar")]
        desc = f"{len(moving)} joints: {', '.join(j.name for j in moving) or '-'}"
        if lock:
            desc += f"; needs [[lock]] for {', '.join(j.name for j in lock)}" \
                    if any(j.type == "prismatic" for j in lock) else \
                    f"; locks the mimic joint(s) {', '.join(j.name for j in lock)}"
        if bad:
            desc += f"; not importable ({', '.join(f'{j.name} is {j.type}' for j in bad)})"
        if moving and len(moving) > 1 and any(
                w in f"{moving[-1].name} {moving[-1].child}".lower() for w in GRIPPER_WORDS):
            desc += f"; warning: ends in the gripper/finger-like joint {moving[-1].name!r}"
        lines.append(f"  {tip}: {desc}")
    return "\n".join(lines)


def _tips(u: UrdfTree, root: str) -> list:
    """Leaf links, and links whose subtree holds a gripper- or finger-like moving joint (the
    arm's tip before the gripper), in document order; leaves with no moving joint before
    them are left out."""
    out = []
    for ln in u.links:
        link, moving = ln, False
        while link in u.parent_joint:
            moving |= u.parent_joint[link].type in (*MOVING, "prismatic")
            link = u.parent_joint[link].parent
        if ln == root or not moving:
            continue
        if not u.children.get(ln) or _gripper_below(u, ln):
            out.append(ln)
    return out


def _gripper_below(u: UrdfTree, ln: str) -> bool:
    """True when a child joint of ln is a moving joint that looks like a gripper/finger."""
    return any(j.type in (*MOVING, "prismatic") and
               any(w in f"{j.name} {j.child}".lower() for w in GRIPPER_WORDS)
               for j in u.children.get(ln, []))
