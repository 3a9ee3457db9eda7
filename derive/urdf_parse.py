"""URDF parsing: the XML tree of a URDF, its joints and links, numbers and inertials read
on demand with one-line problems that name the file and the element (xml.etree; no mesh is
read). Frames are the URDF's (joint `<origin>` in m, rpy fixed-axis R = Rz(y) Ry(p) Rx(r)).
Used by the import (derive/urdf_import.py), the chain (derive/urdf_chain.py) and the tree
listing (derive/urdf_tree.py).
"""
from __future__ import annotations

import keyword
import math
import re
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .arm_checks import inertia_problem, near_names, short
from .arm_types import INERTIA_KEYS, MAX_MAGNITUDE, ArmFileError
from .inertia import rpy_matrix
from .safe_io import read_bytes, xsd_doubles

JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")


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
    """The 4x4 homogeneous transform of a URDF <origin xyz rpy> (m, rad)."""
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(rpy)
    T[:3, 3] = xyz
    return T


# ---------------------------------------------------------------- parsing
def local_tag(tag) -> str:
    """An element's tag without its XML namespace ('' for comments)."""
    return tag.rsplit("}", 1)[-1] if isinstance(tag, str) else ""


@dataclass
class UrdfJoint:
    name: str
    type: str
    parent: str
    child: str
    elem: ET.Element


class UrdfTree:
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
        if local_tag(root.tag) != "robot":
            raise ArmFileError([f"{source}: the root element is <{local_tag(root.tag)}>, "
                                "a URDF needs <robot>"])
        if any("xacro" in (e.tag if isinstance(e.tag, str) else "") for e in root.iter()):
            raise ArmFileError([f"{source}: contains xacro elements; expand it first "
                                "(xacro robot.urdf.xacro > robot.urdf)"])
        self.robot_name = root.get("name", "")
        self.links: dict[str, ET.Element] = {}
        self.joints: dict[str, UrdfJoint] = {}
        self.parent_joint: dict[str, UrdfJoint] = {}
        self.children: dict[str, list[UrdfJoint]] = {}
        for k, e in enumerate(c for c in root if local_tag(c.tag) == "link"):
            n = e.get("name")
            if not n:
                self.err(f"<link> number {k + 1}", "has no name attribute")
            elif n in self.links:
                self.err(f"link {n!r}", "declared twice")
            else:
                self.links[n] = e
                self.children[n] = []
        for k, e in enumerate(c for c in root if local_tag(c.tag) == "joint"):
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
            j = UrdfJoint(n, t, ends["parent"], ends["child"], e)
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
            if local_tag(c.tag) == tag:
                return c
        return None

    def hint(self, name, names) -> str:
        """' (did you mean ...?)' for the first HINTS names of a file, against at most
        1,000 candidates: 1,000 undeclared links cost milliseconds, not minutes."""
        self._hints += 1
        if self._hints > self.HINTS:
            return ""
        near = near_names(str(name), names)
        return f" (did you mean {near[0]!r}?)" if near else ""

    def numbers(self, where: str, e, attr: str, n: int, default):
        """Attribute `attr` of element e as n floats (default when absent); None if bad."""
        if e is None or e.get(attr) is None:
            return default
        text = e.get(attr)
        xs = xsd_doubles(text) or []      # the XML Schema grammar: ASCII digits, no '_'
        if len(xs) != n or not all(math.isfinite(x) for x in xs):
            what = f"{n} numbers" if n > 1 else "a number"
            self.err(where, f"<{local_tag(e.tag)} {attr}={short(text)}> must be {what}")
            return None
        if not all(abs(x) <= MAX_MAGNITUDE for x in xs):
            self.err(where, f"<{local_tag(e.tag)} {attr}={short(text)}>: every value must be at "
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
        R = T[:3, :3]       # consistency: checked where the link enters the model (urdf_rules)
        return m, T[:3, 3].copy(), R @ I @ R.T


def inertia_ok(u: UrdfTree, where: str, I: np.ndarray, definite: bool, what="<inertia>",
               fix: str = "") -> bool:
    """Whether inertia I (3x3, kg*m^2) is physical (positive definite when `definite`);
    if not, a problem naming `where` is added to u."""
    why = inertia_problem(I, definite)
    if why is not None:
        u.err(where, f"{what} {why}{fix}")
        return False
    return True


def leaf_links(u: UrdfTree) -> list[str]:
    """The links that are no joint's parent, in declaration order."""
    return [n for n in u.links if not u.children.get(n)]


def read_urdf(path: Path) -> bytes:
    """The bytes of a URDF file (a regular file under the size cap); ArmFileError if not."""
    try:
        return read_bytes(path)          # a regular file within TACHI_MAX_FILE_MB
    except OSError as e:
        raise ArmFileError([f"{path}: cannot read file: {e.strerror or e}"]) from None
    except ValueError as e:
        raise ArmFileError([f"{path}: cannot read file: {e}"]) from None
