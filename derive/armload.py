"""Load an arm from a file: an arm file (TOML), an arm file over a URDF, or a URDF itself.

The one entry point above the parsers: derive.armfile validates an arm-file dict,
derive.urdf_import turns a URDF chain into one; this module reads the file and picks the
route, so neither parser needs the other (no import cycle in the arm-spec layer).
"""
from __future__ import annotations

import hashlib
import tomllib
from pathlib import Path

from .armfile import Arm, ArmFileError, parse_arm


def load_arm(path: str | Path, tip: str | None = None, name: str | None = None,
             inertia: str | None = None) -> Arm:
    """Read and validate an arm file, or a URDF (`*.urdf`: the chain root -> `tip`, arm
    `name` default the robot name; see derive.urdf_import). An arm file with
    `[arm] urdf = ...` completes that URDF. `inertia` (warn, repair, strict) overrides the
    file's inertia policy (default: warn for a URDF, strict for an arm file). Raises ArmFileError (never a bare
    traceback-worthy error)."""
    path = Path(path)
    source = str(path)
    if path.suffix.lower() == ".urdf":
        from .urdf_import import load_urdf_arm
        return load_urdf_arm(path, tip, name, inertia=inertia)
    if tip is not None or name is not None:
        raise ArmFileError([f"{source}: --tip and --name apply to a URDF input; an arm file "
                            "names its URDF's tip in [arm] tip and its name in [arm] name"])
    from .safe_io import read_bytes
    try:
        blob = read_bytes(path)          # a regular file within TACHI_MAX_FILE_MB
    except OSError as e:
        raise ArmFileError([f"{source}: cannot read file: {e.strerror or e}"]) from None
    except ValueError as e:              # a path the OS cannot take
        raise ArmFileError([f"{source}: cannot read file: {e}"]) from None
    try:
        data = tomllib.loads(blob.decode("utf-8-sig"))     # a byte-order mark is fine
    except UnicodeDecodeError as e:
        raise ArmFileError([f"{source}: not UTF-8 text: {e}"]) from None
    except tomllib.TOMLDecodeError as e:
        raise ArmFileError([f"{source}: TOML syntax error: {e}"]) from None
    except RecursionError:
        raise ArmFileError([f"{source}: TOML nested too deeply to read (arrays or inline "
                            "tables inside each other)"]) from None
    if isinstance(data.get("arm"), dict) and "urdf" in data["arm"]:
        from .urdf_import import load_overlay_arm
        return load_overlay_arm(data, blob, source, inertia=inertia)
    sha = hashlib.sha256(blob + (f"\0inertia={inertia}".encode() if inertia else b""))
    return parse_arm(data, source=source, sha256=sha.hexdigest(), inertia=inertia)
