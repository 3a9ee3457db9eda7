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

import difflib
import hashlib
import keyword
import math
import re
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .inertia import matrix_rpy, rpy_matrix  # noqa: F401 (matrix_rpy: re-exported)
from .armfile import (JOINT_KEYS, DEFAULT_TASK_SPACES, INERTIA_KEYS, MAX_JOINTS, MAX_MAGNITUDE,
                      POSE_MIN_JOINTS, Arm, ArmFileError, Checker, _near, short, inertia_problem,
                      joint_count_problem, parse_arm, unit_vector)
from .safe_io import capped, read_bytes, xsd_doubles

from .urdf_rules import (GRIPPER_WORDS, MOVING, OVERLAY_JOINT_KEYS, _base_notes,  # noqa: F401
                         _chain_joint_checks, _gripper_warning, _joint_motion, _overlay_extras,
                         _policy, chain_links)

JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
# [[joint]] keys an arm file may set on top of a URDF, per joint name: OVERLAY_JOINT_KEYS
GEOMETRY_KEYS = ("origin_xyz", "origin_rpy", "axis", "link")
OVERLAY_ARM_KEYS = ("name", "description", "gravity", "urdf", "tip", "inertia")


# ---------------------------------------------------------------- names
def identifier(name: str) -> str:
    """A URDF name as an arm-file identifier: invalid characters -> '_', 'j_' before a digit."""
    s = re.sub(r"[^A-Za-z0-9_]", "_", name)
    if not s or s[0].isdigit():
        s = "j_" + s
    return s


def arm_identifier(name: str) -> str:
    """identifier(), and '_arm' appended to a Python keyword or standard-library module name."""
    s = identifier(name)
    if keyword.iskeyword(s) or s in sys.stdlib_module_names:
        s += "_arm"
    return s


# ---------------------------------------------------------------- transforms
def transform(xyz, rpy) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(rpy)
    T[:3, 3] = xyz
    return T


# ---------------------------------------------------------------- parsing
def _local(tag) -> str:
    return tag.rsplit("}", 1)[-1] if isinstance(tag, str) else ""


@dataclass
class _Joint:
    name: str
    type: str
    parent: str
    child: str
    elem: ET.Element


class _Urdf:
    """The parsed tree; numbers are read on demand, problems collected in `problems`."""

    HINTS = 10          # did-you-mean hints per file (each one compares against every name)

    def __init__(self, source: str, blob: bytes):
        self.source = source
        self.problems: list[str] = []
        self._hints = 0
        try:
            root = ET.fromstring(blob)
        except ET.ParseError as e:
            line, col = e.position
            msg = str(e).split(":")[0]
            raise ArmFileError([f"{source}: line {line}, column {col}: malformed XML ({msg})"]) \
                from None
        if _local(root.tag) != "robot":
            raise ArmFileError([f"{source}: the root element is <{_local(root.tag)}>, "
                                "a URDF needs <robot>"])
        if any("xacro" in (e.tag if isinstance(e.tag, str) else "") for e in root.iter()):
            raise ArmFileError([f"{source}: contains xacro elements; expand it first "
                                "(xacro robot.urdf.xacro > robot.urdf)"])
        self.robot_name = root.get("name", "")
        self.links: dict[str, ET.Element] = {}
        self.joints: dict[str, _Joint] = {}
        self.parent_joint: dict[str, _Joint] = {}
        self.children: dict[str, list[_Joint]] = {}
        for k, e in enumerate(c for c in root if _local(c.tag) == "link"):
            n = e.get("name")
            if not n:
                self.err(f"<link> number {k + 1}", "has no name attribute")
            elif n in self.links:
                self.err(f"link {n!r}", "declared twice")
            else:
                self.links[n] = e
                self.children[n] = []
        for k, e in enumerate(c for c in root if _local(c.tag) == "joint"):
            n = e.get("name")
            if not n:
                self.err(f"<joint> number {k + 1}", "has no name attribute")
                continue
            if n in self.joints:
                self.err(f"joint {n!r}", "declared twice")
                continue
            t = e.get("type", "")
            if t not in JOINT_TYPES:
                self.err(f"joint {n!r}", f"type {t!r} is not a URDF joint type "
                                         f"({', '.join(JOINT_TYPES)})")
                continue
            ends = {}
            for end in ("parent", "child"):
                el = self.find(e, end)
                ln = el.get("link") if el is not None else None
                if not ln:
                    self.err(f"joint {n!r}", f"has no <{end} link=...>")
                elif ln not in self.links:
                    self.err(f"joint {n!r}", f"<{end} link={ln!r}> names an undeclared link"
                                             + self.hint(ln, self.links))
                else:
                    ends[end] = ln
            if len(ends) < 2:
                continue
            j = _Joint(n, t, ends["parent"], ends["child"], e)
            self.joints[n] = j
            if j.child in self.parent_joint:
                self.err(f"link {j.child!r}", f"is the child of two joints "
                         f"({self.parent_joint[j.child].name!r} and {n!r}); a URDF is a tree")
                continue
            self.parent_joint[j.child] = j
            self.children[j.parent].append(j)

    # -- helpers
    def err(self, element: str, msg: str) -> None:
        self.problems.append(f"{self.source}: {element}: {msg}")

    @staticmethod
    def find(e, tag):
        for c in e:
            if _local(c.tag) == tag:
                return c
        return None

    def hint(self, name, names) -> str:
        """' (did you mean ...?)' for the first HINTS names of a file, against at most
        1,000 candidates: 1,000 undeclared links cost milliseconds, not minutes."""
        self._hints += 1
        if self._hints > self.HINTS:
            return ""
        near = _near(str(name), names)
        return f" (did you mean {near[0]!r}?)" if near else ""

    def numbers(self, where: str, e, attr: str, n: int, default):
        """Attribute `attr` of element e as n floats (default when absent); None if bad."""
        if e is None or e.get(attr) is None:
            return default
        text = e.get(attr)
        xs = xsd_doubles(text) or []      # the XML Schema grammar: ASCII digits, no '_'
        if len(xs) != n or not all(math.isfinite(x) for x in xs):
            what = f"{n} numbers" if n > 1 else "a number"
            self.err(where, f"<{_local(e.tag)} {attr}={short(text)}> must be {what}")
            return None
        if not all(abs(x) <= MAX_MAGNITUDE for x in xs):
            self.err(where, f"<{_local(e.tag)} {attr}={short(text)}>: every value must be at "
                            f"most {MAX_MAGNITUDE:g} in magnitude (SI units; larger values "
                            "overflow double precision in the model)")
            return None
        return xs if n > 1 else xs[0]

    def origin(self, where: str, e) -> np.ndarray:
        o = self.find(e, "origin")
        xyz = self.numbers(where, o, "xyz", 3, [0.0, 0.0, 0.0])
        rpy = self.numbers(where, o, "rpy", 3, [0.0, 0.0, 0.0])
        return transform(xyz or [0.0] * 3, rpy or [0.0] * 3)

    def inertial(self, link: str):
        """(mass kg, com m, inertia 3x3 kg*m^2 about the COM) in the link frame, or None."""
        where = f"link {link!r}"
        e = self.find(self.links[link], "inertial")
        if e is None:
            return None
        T = self.origin(where, e)
        m_el, i_el = self.find(e, "mass"), self.find(e, "inertia")
        if m_el is None or m_el.get("value") is None:
            self.err(where, "<inertial> has no <mass value=...>")
            return None
        m = self.numbers(where, m_el, "value", 1, None)
        if m is None:
            return None
        if m < 0:
            self.err(where, f"<mass value> must be >= 0, got {m:g}")
            return None
        if i_el is None:
            self.err(where, "<inertial> has no <inertia ixx=... iyz=...>")
            return None
        vals = {}
        for k in INERTIA_KEYS:
            if i_el.get(k) is None:
                self.err(where, f"<inertia> has no {k}")
                return None
            vals[k] = self.numbers(where, i_el, k, 1, None)
            if vals[k] is None:
                return None
        I = np.array([[vals["ixx"], vals["ixy"], vals["ixz"]],
                      [vals["ixy"], vals["iyy"], vals["iyz"]],
                      [vals["ixz"], vals["iyz"], vals["izz"]]])
        R = T[:3, :3]       # consistency: checked where the link enters the model (_policy)
        return m, T[:3, 3].copy(), R @ I @ R.T


def _inertia_ok(u: _Urdf, where: str, I: np.ndarray, definite: bool, what="<inertia>",
                fix: str = "") -> bool:
    why = inertia_problem(I, definite)
    if why is not None:
        u.err(where, f"{what} {why}{fix}")
        return False
    return True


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


def leaf_links(u: _Urdf) -> list[str]:
    return [n for n in u.links if not u.children.get(n)]


def _read(path: Path) -> bytes:
    try:
        return read_bytes(path)          # a regular file within TACHI_MAX_FILE_MB
    except OSError as e:
        raise ArmFileError([f"{path}: cannot read file: {e.strerror or e}"]) from None
    except ValueError as e:
        raise ArmFileError([f"{path}: cannot read file: {e}"]) from None


def _chain(u: _Urdf, tip: str | None, locks: dict | None = None):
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
    notes = _chain_joint_checks(u, chain, root, tip)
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
    u = _Urdf(source or str(path), _read(path) if blob is None else blob)
    root, _, _, names, _ = _chain(u, tip, locks)
    return root, names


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
    blob = _read(path) if blob is None else blob
    u = _Urdf(source, blob)
    root, chain, moving, names, notes = _chain(u, tip, locks)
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
                    To = To @ _joint_motion(j, u.locks[j.name], ax)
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
            ine = _policy(u, ln, ine, inertia, moving[k], ln in chain_links(chain),
                          notes, warnings)
        if len(u.problems) > before:
            bad.add(k)
        if ine is None:
            continue
        has_inertial[k].append(ln)
        m, c, I = ine
        R, pos = T[ln][:3, :3], T[ln][:3, 3]
        parts[k].append((ln, m, R @ c + pos, R @ I @ R.T))
    notes.extend(_base_notes(parts[-1]))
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
        if inertia == "strict" and not _inertia_ok(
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
    warnings += _gripper_warning(source, moving, root, tip)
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
    blob = _read(path)
    policy = _check_policy(str(path), "--inertia", inertia or "warn")
    imp = import_urdf(path, tip, name, blob=blob, inertia=policy)
    sha = _digest(blob, f"tip={tip}\nname={name or ''}\ninertia={policy}\n".encode())
    return _finish(imp, str(path), sha, path)


def _check_policy(source: str, key: str, policy) -> str:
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
    locks, defaults, policy = _overlay_extras(chk, data, inertia)
    arm = data.get("arm")
    for k in arm:
        if k not in OVERLAY_ARM_KEYS:
            near = difflib.get_close_matches(str(k), OVERLAY_ARM_KEYS, n=1)
            hint = f"did you mean {near[0]!r}? " if near else ""
            chk.err(f"arm.{k}", f"unknown key ({hint}allowed: {', '.join(OVERLAY_ARM_KEYS)})")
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
                near = difflib.get_close_matches(str(k), OVERLAY_JOINT_KEYS, n=1)
                hint = f"did you mean {near[0]!r}? " if near else ""
                chk.err(p + k, f"unknown key ({hint}allowed over a URDF: "
                               f"{', '.join(OVERLAY_JOINT_KEYS)})")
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
    ident = {v: k for k, v in names.items()}
    for i, jn, _ in overrides:
        s, why = overlay_joint(jn, names)
        if why:
            chk.err(f"joint[{i}].name", f"{why} in {upath}")
        elif s is None:
            cands = list(names.values()) + list(names)
            near = _near(jn, cands)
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
