"""Write an arm file (the derive/armfile.py TOML schema) with a [provenance] table.

The TOML text is written here (no extra dependency); the result is re-read with
derive.armload.load_arm before it replaces the output file, so a written file always
loads. Writing goes to a temporary file in the output directory, then os.replace: an
output file is either the complete new one or untouched.
"""
from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

from .armfile import Arm, ArmFileError, parse_arm


def toml_value(v) -> str:
    """A value as TOML text (bool, int, float, str, lists and inline tables of those)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return '"nan"' if math.isnan(v) else ('"inf"' if v > 0 else '"-inf"')
        r = repr(float(v))
        return r if ("." in r or "e" in r or "n" in r) else r + ".0"
    if isinstance(v, str):
        return '"' + "".join(_str_char(ch) for ch in v) + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {toml_value(x)}" for k, x in v.items()) + " }"
    if hasattr(v, "item"):      # numpy scalar
        return toml_value(v.item())
    import datetime as _dt
    if isinstance(v, (_dt.datetime, _dt.date, _dt.time)):   # TOML's own date-times
        return v.isoformat()
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


_val = toml_value     # the former private name (the tests still write TOML with it)


def _str_char(ch: str) -> str:
    """One character inside a TOML basic string: quote, backslash and the control
    characters TOML forbids escaped; a lone surrogate (no Unicode scalar value, so not
    representable in TOML) becomes U+FFFD."""
    o = ord(ch)
    if ch == '"':
        return '\\"'
    if ch == "\\":
        return "\\\\"
    if ch == "\n":
        return "\\n"
    if o < 0x20 and ch != "\t" or o == 0x7F:
        return f"\\u{o:04X}"
    if 0xD800 <= o <= 0xDFFF:
        return "\ufffd"
    return ch


def _comment(line: str) -> str:
    """Text for a TOML comment: control characters (other than tab) and surrogates, which
    TOML forbids there, written as escapes."""
    return "".join(ch if not (ord(ch) < 0x20 and ch != "\t" or ord(ch) == 0x7F
                              or 0xD800 <= ord(ch) <= 0xDFFF) else f"\\u{ord(ch):04X}"
                   for ch in line)


def _key(k: str) -> str:
    import re
    return k if re.match(r"^[A-Za-z0-9_-]+\Z", k) else toml_value(k)


def _table(lines, name, d):
    """[name] with scalar keys, then sub-tables and arrays of tables."""
    lines.append(f"[{name}]")
    subs = []
    for k, v in d.items():
        if isinstance(v, dict) and v and any(isinstance(x, (dict, list)) for x in v.values()):
            subs.append((k, v))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            subs.append((k, v))
        else:
            lines.append(f"{_key(k)} = {toml_value(v)}")
    lines.append("")
    for k, v in subs:
        if isinstance(v, dict):
            _table(lines, f"{name}.{_key(k)}", v)
        else:
            for item in v:
                lines.append(f"[[{name}.{_key(k)}]]")
                for kk, vv in item.items():
                    lines.append(f"{_key(kk)} = {toml_value(vv)}")
                lines.append("")


def arm_toml(prior: Arm, links, name: str | None = None, description: str | None = None,
             provenance: dict | None = None, header: str = "") -> str:
    """TOML text: the prior's geometry and settings with `links` = per joint
    (mass, com, inertia6, Dv, Cr, Ia) from identification.model.theta_links."""
    L = []
    for line in header.splitlines():
        L.append(f"# {_comment(line)}".rstrip())
    if header:
        L.append("")
    L += ["[arm]", f"name = {toml_value(name or prior.name)}",
          f"description = {toml_value(description if description is not None else prior.description)}",
          f"gravity = {toml_value(list(prior.gravity))}"]
    if getattr(prior, "inertia_policy", "strict") != "strict":     # the policy applied
        L.append(f"inertia = {toml_value(prior.inertia_policy)}")
    L.append("")
    for j, (m, c, ic, dv, cr, ia) in zip(prior.joints, links):
        L += ["[[joint]]", f"name = {toml_value(j.name)}", f"origin_xyz = {toml_value(list(j.origin_xyz))}",
              f"origin_rpy = {toml_value(list(j.origin_rpy))}", f"axis = {toml_value(list(j.axis))}",
              f"viscous_friction = {toml_value(float(dv))}", f"coulomb_friction = {toml_value(float(cr))}",
              f"rotor_inertia = {toml_value(float(ia))}", f"torque_limit = {toml_value(j.torque_limit)}"]
        if j.encoder_counts_per_rev is not None:
            L.append(f"encoder_counts_per_rev = {j.encoder_counts_per_rev}")
        if j.position_limits is not None:
            L.append(f"position_limits = {toml_value(list(j.position_limits))}")
        if j.velocity_limit is not None:
            L.append(f"velocity_limit = {toml_value(j.velocity_limit)}")
        ixx, iyy, izz, ixy, ixz, iyz = (float(x) for x in ic)
        L += ["", "[joint.link]", f"mass = {toml_value(float(m))}", f"com = {toml_value([float(x) for x in c])}",
              f"inertia = {{ ixx = {toml_value(ixx)}, iyy = {toml_value(iyy)}, izz = {toml_value(izz)}, "
              f"ixy = {toml_value(ixy)}, ixz = {toml_value(ixz)}, iyz = {toml_value(iyz)} }}", ""]
    L += ["[end_effector]", f"point = {toml_value(list(prior.ee_point))}"]
    if any(prior.ee_rpy):
        L.append(f"rpy = {toml_value(list(prior.ee_rpy))}")
    L += ["",
          "[friction]", f"coulomb_model = {toml_value(prior.coulomb_model)}",
          f"tanh_velocity = {toml_value(prior.tanh_velocity)}", "",
          "[task]", f"spaces = {toml_value(list(prior.task_spaces))}", "",
          "[force_estimate]", f"manipulability_threshold = {toml_value(prior.manipulability_threshold)}",
          f"damping_max = {toml_value(prior.damping_max)}", ""]
    if provenance:
        _table(L, "provenance", provenance)
    return "\n".join(L).rstrip() + "\n"


def check_arm_text(text: str, source: str) -> Arm:
    import tomllib
    return parse_arm(tomllib.loads(text), source=source)


def write_atomic(path: str | Path, text: str, validate_arm: bool = True) -> None:
    """Write text to path via a temp file + os.replace; validate as an arm file first."""
    path = Path(path)
    if validate_arm:
        check_arm_text(text, str(path))     # raises ArmFileError, nothing written
    d = path.parent if str(path.parent) else Path(".")
    if not d.is_dir():
        raise OSError(2, "the output folder does not exist", str(d))
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=d)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)       # an ordinary file, not mkstemp's 0600
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def resolved_arm_text(arm: Arm, header: str = "") -> str:
    """The fully resolved arm file (explicit geometry, inertia, friction) for `arm`."""
    links = [(j.link.mass, j.link.com, j.link.inertia, j.viscous_friction, j.coulomb_friction,
              j.rotor_inertia) for j in arm.joints]
    prov = arm.raw.get("provenance") if isinstance(arm.raw, dict) else None
    return arm_toml(arm, links, provenance=prov or None, header=header)


__all__ = ["arm_toml", "resolved_arm_text", "write_atomic", "check_arm_text", "ArmFileError"]
