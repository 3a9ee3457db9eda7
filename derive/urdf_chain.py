"""The serial chain of a URDF from its root link to a tip: the chain's joints, the moving
ones among them (locked and mimic joints are fixed) and their arm-file identifiers.
"""
from __future__ import annotations

from pathlib import Path

from .arm_types import MAX_JOINTS, ArmFileError, joint_count_problem
from .safe_io import capped
from .urdf_parse import UrdfTree, identifier, leaf_links, read_urdf
from .urdf_rules import MOVING, chain_joint_checks


def find_chain(u: UrdfTree, tip: str | None, locks: dict | None = None):
    """(root, chain joints root -> tip, moving joints, {identifier: URDF name}, notes).

    locks: {URDF joint name: value (rad or m)} from the overlay's [[lock]]; a locked joint is
    a fixed one at that value. Sets u.locks: those plus the chain's mimic joints."""
    source = u.source
    u.locks = dict(locks or {})
    if u.problems:
        raise ArmFileError(u.problems)
    roots = [n for n in u.links if n not in u.parent_joint]
    if not u.links:
        raise ArmFileError([f"{source}: <robot>: declares no <link>"])
    if not roots:
        raise ArmFileError([f"{source}: <robot>: no root link (every link is the child of a "
                            "joint: the joints form a cycle)"])
    if len(roots) > 1:
        raise ArmFileError([f"{source}: <robot>: several root links (links that are no joint's "
                            f"child): {capped(roots, fmt=repr)}; a URDF is a single tree"])
    root = roots[0]
    leaves = leaf_links(u)
    if tip is None:
        raise ArmFileError([f"{source}: no tip link given (--tip LINK, or [arm] tip in an arm "
                            f"file); leaf links: {capped(leaves)}"])
    if tip not in u.links:
        raise ArmFileError([f"{source}: tip link {tip!r} is not declared"
                            + u.hint(tip, u.links) + f"; leaf links: {capped(leaves)}"])
    reached, todo = {root}, [root]
    while todo:
        for j in u.children[todo.pop()]:
            if j.child not in reached:
                reached.add(j.child)
                todo.append(j.child)
    if tip not in reached:
        raise ArmFileError([f"{source}: link {tip!r}: the tip is not a descendant of the root "
                            f"link {root!r} (its ancestors form a cycle)"])
    if len(reached) < len(u.links):
        lost = [n for n in u.links if n not in reached]
        raise ArmFileError([f"{source}: <robot>: link(s) {capped(lost, fmt=repr)} are not "
                            f"reachable from the root link {root!r} (their joints form a cycle)"])
    chain, link = [], tip
    while link != root:
        j = u.parent_joint[link]
        chain.append(j)
        link = j.parent
    chain.reverse()
    if not chain:
        raise ArmFileError([f"{source}: link {tip!r}: the tip is the root link; the chain has no "
                            "joints"])
    notes = chain_joint_checks(u, chain, root, tip)
    moving = [j for j in chain if j.type in MOVING and j.name not in u.locks]
    if len(moving) > MAX_JOINTS:
        raise ArmFileError([joint_count_problem(f"{source}: chain {root} -> {tip}", len(moving))])
    if not moving and not u.problems:
        u.err(f"link {tip!r}", f"no revolute or continuous joint between the root {root!r} and "
                               "the tip")
    if u.problems:
        raise ArmFileError(u.problems)
    names, used = {}, set()
    for j in moving:
        s = base = identifier(j.name)
        k = 2
        while s in used:
            s, k = f"{base}_{k}", k + 1
        used.add(s)
        names[s] = j.name
        if s != j.name:
            notes.append(f"joint {j.name!r} is named {s!r} in the arm file")
    return root, chain, moving, names, notes


def overlay_joint(key: str, names: dict) -> tuple:
    """(arm-file identifier, problem) of the chain joint an overlay [[joint]] name means;
    `names` is {arm-file identifier: URDF name}. An exact URDF joint name wins. Otherwise
    an arm-file identifier is taken, unless it is the normalised form of several URDF
    names (joints `a b` and `a-b` are both `a_b` once normalised; `a_b` is then refused
    as ambiguous, the exact names or the arm file's `a_b_2` are fine). (None, "") when
    the name is not on the chain."""
    by_urdf = {v: k for k, v in names.items()}
    if key in by_urdf:
        return by_urdf[key], ""
    if key not in names:
        return None, ""
    base = identifier(names[key])
    same = [u for u in names.values() if identifier(u) == base]
    if key == base and len(same) > 1:
        return None, (f"{key!r} is ambiguous: URDF joints {capped(same, fmt=repr)} all "
                      f"normalise to {base!r}; use the exact URDF joint name")
    return key, ""


def chain_joint_names(path, tip: str | None, blob: bytes | None = None,
                      source: str | None = None, locks: dict | None = None
                      ) -> tuple[str, dict]:
    """(root link, {arm-file identifier: URDF joint name}) of the moving joints root -> tip."""
    path = Path(path)
    u = UrdfTree(source or str(path), read_urdf(path) if blob is None else blob)
    root, _, _, names, _ = find_chain(u, tip, locks)
    return root, names
