"""The arm as the model layer sees it: the `Arm`, `Joint` and `Link` dataclasses (SI units,
frames of docs/armfile.md), the limits every arm file and URDF chain is held to, and
`ArmFileError` (one line per problem). derive/armfile.py builds them from an arm file.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field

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


def joint_count_problem(source: str, n: int) -> str:
    return (f"{source}: {n} joints: at most {MAX_JOINTS} are supported (the derivation's "
            "memory and time grow steeply with the number of joints)")
