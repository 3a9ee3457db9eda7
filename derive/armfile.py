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

import difflib
import keyword
import math
import re
import sys
from dataclasses import dataclass, field

from .inertia import rpy_matrix  # noqa: F401 (re-exported: the one rpy convention)

TASK_SPACES = ("cartesian", "cylindrical", "pose")
#: the spaces generated when [task] spaces is not given (a URDF import of an arm with
#: POSE_MIN_JOINTS joints or more adds "pose")
DEFAULT_TASK_SPACES = ("cartesian", "cylindrical")
POSE_MIN_JOINTS = 6     # the pose space (position + orientation, 6 task axes) needs n >= 6
COULOMB_MODELS = ("sign", "tanh")
NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*\Z")    # \Z: no trailing newline
INERTIA_KEYS = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")
# Every number's magnitude is at most MAX_MAGNITUDE (SI units): far beyond any arm, and
# small enough that the products the model forms (m l^2, g m l, inertia minors, ...)
# stay finite in double precision. Encoder counts are at most MAX_COUNTS (exact in a
# double and in the C step's long long).
MAX_MAGNITUDE = 1e12
MAX_COUNTS = 2 ** 53
# At most MAX_JOINTS joints (arm file or URDF chain): the symbolic derivation's memory and
# time grow steeply with n, and no serial arm comes near it.
MAX_JOINTS = 64


class ArmFileError(Exception):
    """Invalid arm file. `problems` holds one 'file: key: what is wrong' line each."""

    def __init__(self, problems: list[str]):
        self.problems = [one_line(p) for p in problems]
        super().__init__("\n".join(self.problems))


def one_line(text: str) -> str:
    """text with every non-printable character (newlines, controls, ...) escaped, so a
    problem is one line however odd the file name or key it quotes."""
    return "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in str(text))


@dataclass(frozen=True)
class Link:
    mass: float                       # kg
    com: tuple[float, float, float]   # m, in the joint (link) frame
    inertia: tuple[float, ...]        # kg*m^2 about the COM: ixx, iyy, izz, ixy, ixz, iyz

    def inertia_matrix(self) -> tuple[tuple[float, ...], ...]:
        ixx, iyy, izz, ixy, ixz, iyz = self.inertia
        return ((ixx, ixy, ixz), (ixy, iyy, iyz), (ixz, iyz, izz))


@dataclass(frozen=True)
class Joint:
    name: str
    origin_xyz: tuple[float, float, float]   # m, in the parent link frame
    origin_rpy: tuple[float, float, float]   # rad, fixed-axis roll, pitch, yaw
    axis: tuple[float, float, float]         # unit vector in the joint frame
    viscous_friction: float                  # Dv, N*m*s/rad
    coulomb_friction: float                  # Cr, N*m
    rotor_inertia: float                     # kg*m^2, added to I[i][i] (armature)
    torque_limit: float                      # N*m
    encoder_counts_per_rev: int | None
    link: Link
    position_limits: tuple[float, float] | None = None   # rad, (lower, upper); None: none
    velocity_limit: float | None = None                  # rad/s; None: none given

    def parameters(self) -> tuple:
        """The link's 13 parameters in com form (inertia.LinkVector, COM_NAMES order)."""
        lk = self.link
        return (lk.mass, *lk.com, *lk.inertia, self.viscous_friction, self.coulomb_friction,
                self.rotor_inertia)


@dataclass(frozen=True)
class Arm:
    name: str
    description: str
    gravity: tuple[float, float, float]      # m/s^2, base frame
    joints: tuple[Joint, ...]
    ee_point: tuple[float, float, float]     # m, in the last link frame
    coulomb_model: str                       # "sign" or "tanh"
    tanh_velocity: float                     # rad/s
    task_spaces: tuple[str, ...]
    manipulability_threshold: float          # units of det(J)
    damping_max: float                       # lambda_max, units of J
    warnings: tuple = ()                     # plausibility notes (likely unit mistakes)
    source: str = ""                         # file name, for messages and headers
    sha256: str = ""                         # of the file bytes (and of its URDF's, if any)
    raw: dict = field(default_factory=dict, compare=False, repr=False)
    urdf_source: str = ""                    # the URDF the chain was imported from, if any
    notes: tuple = field(default=(), compare=False)   # URDF import: merged, locked, renamed
    inertia_policy: str = "strict"           # warn, repair or strict (derive/inertia_policy.py)
    # the tool frame's orientation in the last link frame (rad, fixed-axis roll, pitch, yaw,
    # as origin_rpy): the pose space controls this frame, placed at ee_point
    ee_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def n(self) -> int:
        return len(self.joints)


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


def short(v, limit: int = 60) -> str:
    """repr(v) for a message, cut to `limit` characters (a 400-digit number stays one short
    line)."""
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) >= 10 ** limit:
        return f"an integer of {len(str(abs(v)))} digits"
    r = repr(v)
    return r if len(r) <= limit else r[:limit - 3] + "..."


class Checker:
    def __init__(self, source: str):
        self.source = source
        self.problems: list[str] = []
        self.joint_names: dict[int, str] = {}

    def err(self, key: str, msg: str) -> None:
        m = re.match(r"^joint\[(\d+)\]", key)
        if m and int(m.group(1)) in self.joint_names:
            msg = f"{msg} (joint {self.joint_names[int(m.group(1))]!r})"
        self.problems.append(f"{self.source}: {key}: {msg}")

    def number(self, key, v):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.err(key, f"must be a number, got {type(v).__name__} {short(v)}")
            return None
        try:
            x = float(v)
        except OverflowError:           # an integer beyond the double range
            x = math.inf if v > 0 else -math.inf
        if math.isnan(x) or (math.isinf(x) and isinstance(v, float)):
            self.err(key, f"must be finite, got {x}")
            return None
        if not abs(x) <= MAX_MAGNITUDE:
            self.err(key, f"must be at most {MAX_MAGNITUDE:g} in magnitude (SI units; larger "
                          f"values overflow double precision in the model), got {short(v)}")
            return None
        return x

    def value(self, key, kind, v):
        if kind == "str":
            if not isinstance(v, str):
                self.err(key, f"must be a string, got {type(v).__name__}")
                return None
            return v
        if kind == "name":
            if not isinstance(v, str) or not NAME_RE.match(v):
                self.err(key, f"must be an identifier ([A-Za-z_][A-Za-z0-9_]*), got {short(v)}")
                return None
            if key == "arm.name" and (keyword.iskeyword(v) or v in sys.stdlib_module_names):
                self.err(key, f"{v!r} is a Python keyword or standard-library module name; the "
                              "generated module is imported by this name, pick another")
                return None
            return v
        if kind in ("pos", "nonneg"):
            x = self.number(key, v)
            if x is None:
                return None
            if kind == "pos" and x <= 0:
                self.err(key, f"must be > 0, got {x}")
                return None
            if kind == "nonneg" and x < 0:
                self.err(key, f"must be >= 0, got {x}")
                return None
            return x
        if kind == "posint":
            if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
                self.err(key, f"must be a positive integer, got {short(v)}")
                return None
            if v > MAX_COUNTS:
                self.err(key, f"must be at most 2^53 = {MAX_COUNTS}, got {short(v)}")
                return None
            return v
        if kind == "vec3":
            if not isinstance(v, list) or len(v) != 3:
                self.err(key, f"must be a list of 3 numbers, got {short(v)}")
                return None
            xs = [self.number(f"{key}[{i}]", x) for i, x in enumerate(v)]
            return None if any(x is None for x in xs) else tuple(xs)
        if kind == "range":
            if not isinstance(v, list) or len(v) != 2:
                self.err(key, f"must be [lower, upper] (rad), got {short(v)}")
                return None
            xs = [self.number(f"{key}[{i}]", x) for i, x in enumerate(v)]
            if any(x is None for x in xs):
                return None
            if not xs[0] < xs[1]:
                self.err(key, f"lower must be < upper, got {short(v)}")
                return None
            return tuple(xs)
        if kind == "strlist":
            if not isinstance(v, list) or not all(isinstance(s, str) for s in v):
                self.err(key, f"must be a list of strings, got {short(v)}")
                return None
            return list(v)
        if kind == "table":
            if not isinstance(v, dict):
                self.err(key, f"must be a table, got {type(v).__name__}")
                return None
            return v
        if kind == "tablelist":
            if not isinstance(v, list) or not v or not all(isinstance(t, dict) for t in v):
                self.err(key, "must be a non-empty array of tables ([[joint]])")
                return None
            return v
        raise AssertionError(kind)

    def table(self, prefix, data, schema):
        """Check a table against its schema; return dict of converted values (None if bad)."""
        out = {}
        for k in data:
            if k not in schema:
                near = _near(str(k), schema)
                hint = f"did you mean {near[0]!r}? " if near else ""
                self.err(f"{prefix}{k}", f"unknown key ({hint}allowed: {', '.join(schema)})")
        for k, (kind, required, default) in schema.items():
            if k not in data:
                if required:
                    self.err(f"{prefix}{k}", "missing required key")
                    out[k] = None
                else:
                    out[k] = default
                continue
            out[k] = self.value(f"{prefix}{k}", kind, data[k])
        return out


def unit_vector(v) -> tuple[float, ...]:
    """v / |v|, iterated to a fixed point (at most a few ulp away from one division), so
    that normalising the result again changes nothing: an arm file written from an Arm
    (--write-arm, identification) loads to the identical axes."""
    v = [float(x) for x in v]
    for _ in range(4):
        n = math.sqrt(sum(x * x for x in v))
        w = [x / n for x in v]
        if w == v:
            break
        v = w
    return tuple(v)


def _check_inertia(chk: Checker, key: str, data, policy: str = "strict",
                   out: list | None = None, checked: bool = False) -> tuple[float, ...] | None:
    if not isinstance(data, dict):
        chk.err(key, "must be a table {ixx, iyy, izz, ixy, ixz, iyz}")
        return None
    for k in data:
        if k not in INERTIA_KEYS:
            near = _near(str(k), INERTIA_KEYS)
            hint = f"did you mean {near[0]!r}? " if near else ""
            chk.err(f"{key}.{k}", f"unknown key ({hint}allowed: {', '.join(INERTIA_KEYS)})")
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


def inertia_problem(I, definite: bool = True) -> str | None:
    """Why a 3x3 inertia tensor (rows, kg*m^2, any frame) is not physical, or None: it must
    be positive definite (semi-definite when `definite` is False, e.g. a point mass) and its
    principal moments must satisfy the triangle inequality. The one check of arm files,
    URDF links and identified links."""
    import numpy as np  # local: only needed here
    A = np.asarray(I, dtype=float)
    if A.shape != (3, 3) or not np.all(np.isfinite(A)):
        return "must be 3 x 3 and finite"
    a, b, c = (float(x) for x in np.linalg.eigvalsh(0.5 * (A + A.T)))
    tol = 1e-12 * max(abs(a) + abs(b) + abs(c), 1e-300)
    if a < -tol or (definite and a <= tol):
        kind = "positive definite" if definite else "positive semi-definite"
        return f"is not {kind} (principal moments {a:g}, {b:g}, {c:g})"
    if a + b < c - tol:
        return (f"principal moments {a:g}, {b:g}, {c:g} break the triangle inequality "
                "(each must be <= the sum of the other two)")
    return None


def _joint_defaults(chk, jd) -> dict:
    """The valid [joint_defaults] entries (raw values, merged under each [[joint]]); a bad
    one is reported under its own key and not merged."""
    out = {}
    for k, v in jd.items():
        if k not in DEFAULTABLE_JOINT_KEYS:
            hint = _near(k, DEFAULTABLE_JOINT_KEYS)
            hint = f"did you mean {hint[0]!r}? " if hint else ""
            chk.err(f"joint_defaults.{k}", f"unknown key ({hint}allowed: "
                                           f"{', '.join(DEFAULTABLE_JOINT_KEYS)}; geometry and "
                                           "links are per joint)")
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


def joint_count_problem(source: str, n: int) -> str:
    return (f"{source}: {n} joints: at most {MAX_JOINTS} are supported (the derivation's "
            "memory and time grow steeply with the number of joints)")


def _near(word: str, choices) -> list:
    """difflib's closest match among at most 1,000 choices (a hint stays cheap)."""
    choices = list(choices)
    return difflib.get_close_matches(word[:100], choices[:1000], n=1) if len(choices) else []
