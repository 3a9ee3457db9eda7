"""Swing-log format, campaign manifest, and their validation (see docs/identification.md).

A log is a CSV file: optional `# key = value` header lines (TOML values), a header row
naming the columns, then one row per sample. Columns: `t` (s) and either `q` (rad) or
`counts` (encoder counts); other columns are ignored. Metadata (joint, locked angles,
counts per revolution, scale, ...) comes from the log's header, from the campaign
manifest's [[log]] entry, or both; a key given in both places must agree.

Every problem is reported as one line "file: problem"; `LogError.problems` holds them.
"""
from __future__ import annotations

import hashlib
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..armfile import Arm, short, one_line
from ..safe_io import read_bytes
from .csvlog import columns_text, read_csv, time_problem  # noqa: F401  (read_csv: API)
from .model import joint_has_gravity

KINDS = ("free", "spring", "coast_down")
SCALE_METHODS = ("none", "static_torque", "added_mass", "virtual_spring")
META_KEYS = {
    "name": "log name (default: file stem)",
    "file": "CSV path, relative to the manifest (manifest only)",
    "joint": "name of the swinging joint",
    "kind": "free | spring | coast_down",
    "locked": "table: angle (rad) of every other joint",
    "units": "rad | counts",
    "counts_per_rev": "encoder counts per revolution (counts logs)",
    "zero_counts": "counts at q = 0 (default 0)",
    "direction": "+1 or -1: sign of counts relative to the joint angle (default +1)",
    "sample_rate": "nominal sample rate, Hz (optional, checked against t)",
    "skip": "s to skip after the detected release (default 0.1)",
    "scale": "table: absolute-scale measurement, see docs",
    "notes": "free text",
}
SCALE_KEYS = {
    "none": {"method"},
    "static_torque": {"method", "torque", "angle", "sigma"},
    "added_mass": {"method", "mass", "position", "base", "link", "sigma_mass", "sigma_position"},
    "virtual_spring": {"method", "stiffness", "sigma", "setpoint", "reference"},
}
SCALE_REQUIRED = {
    "static_torque": ("torque", "angle"),
    "added_mass": ("mass", "position", "base"),
    "virtual_spring": ("stiffness",),
}


class LogError(Exception):
    """Bad log or manifest. `problems`: one 'file: what is wrong' line each."""

    def __init__(self, problems: list[str]):
        self.problems = [one_line(p) for p in problems]
        super().__init__("\n".join(self.problems))


@dataclass
class SwingLog:
    name: str
    path: Path
    joint: int
    joint_name: str
    kind: str
    locked: dict            # joint index -> angle, rad
    t: np.ndarray           # s
    q: np.ndarray           # rad
    lsb: float | None       # rad per count (counts logs), else None
    skip: float
    scale: dict             # {"method": ...} (validated)
    has_gravity: bool
    sha256: str
    meta: dict = field(default_factory=dict)
    units: str = "rad"      # of the log's angle column: "rad" or "counts"

    @property
    def source(self) -> str:
        return str(self.path)


@dataclass
class Campaign:
    name: str
    path: Path
    logs: list
    meta: dict

    def by_name(self, name: str) -> SwingLog:
        for lg in self.logs:
            if lg.name == name:
                return lg
        raise KeyError(name)


MAX_MAGNITUDE = 1e12      # like the arm file: larger metadata numbers are refused
MAX_COUNTS = 2 ** 53


def _num(v):
    """A finite number of sane magnitude (an integer too large for a double is not)."""
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        return False
    try:
        return abs(float(v)) <= MAX_MAGNITUDE
    except OverflowError:
        return False


def _counts_ok(cpr):
    return not isinstance(cpr, bool) and isinstance(cpr, int) and 1 < cpr <= MAX_COUNTS


def _merge(src_m: str, src_f: str, man: dict, head: dict, problems: list) -> dict:
    out = dict(man)
    for k, v in head.items():
        if k in out and out[k] != v:
            problems.append(f"{src_f}: metadata contradicts itself: {k} = {short(v)} in the file "
                            f"header but {short(out[k])} in {src_m}")
        out[k] = v
    return out


def _check_scale(src, sc, kind, has_gravity, problems):
    if sc is None:
        sc = {"method": "none"}
    if not isinstance(sc, dict):
        problems.append(f"{src}: scale: must be a table {{method = ...}}, got {short(sc)}")
        return None
    m = sc.get("method")
    if m not in SCALE_METHODS:
        problems.append(f"{src}: scale.method: must be one of {', '.join(SCALE_METHODS)}, got {short(m)}")
        return None
    ok = True
    for k in sc:
        if k not in SCALE_KEYS[m]:
            problems.append(f"{src}: scale.{k}: unknown key for method {m!r} "
                            f"(allowed: {', '.join(sorted(SCALE_KEYS[m]))})")
            ok = False
    for k in SCALE_REQUIRED.get(m, ()):
        if k not in sc:
            problems.append(f"{src}: scale is missing: method {m!r} needs scale.{k}")
            ok = False
    for k in ("torque", "angle", "sigma", "mass", "stiffness", "setpoint", "sigma_mass",
              "sigma_position"):
        if k in sc and not _num(sc[k]):
            problems.append(f"{src}: scale.{k}: must be a finite number (|x| <= 1e12), got {short(sc[k])}")
            ok = False
    if "position" in sc and not (isinstance(sc["position"], list) and len(sc["position"]) == 3
                                 and all(_num(x) for x in sc["position"])):
        problems.append(f"{src}: scale.position: must be [x, y, z] in m, got {short(sc['position'])}")
        ok = False
    for k in ("mass", "stiffness"):
        if k in sc and _num(sc[k]) and sc[k] <= 0:
            problems.append(f"{src}: scale.{k}: must be > 0, got {sc[k]}")
            ok = False
    for k in ("sigma", "sigma_mass", "sigma_position"):
        if k in sc and _num(sc[k]) and sc[k] < 0:
            problems.append(f"{src}: scale.{k}: must be >= 0, got {sc[k]}")
            ok = False
    # consistency with the log kind and the joint
    if m == "virtual_spring" and kind != "spring":
        problems.append(f"{src}: metadata contradicts itself: scale.method = 'virtual_spring' "
                        f"but kind = {kind!r} (a virtual-spring swing has kind = 'spring')")
        ok = False
    if kind == "spring" and m != "virtual_spring":
        problems.append(f"{src}: scale is missing: kind = 'spring' needs scale = "
                        "{method = 'virtual_spring', stiffness = K_N*m/rad}")
        ok = False
    if m in ("static_torque", "added_mass") and not has_gravity:
        problems.append(f"{src}: metadata contradicts itself: scale.method = {m!r} needs a "
                        "gravity moment, but this joint's axis is vertical (use a virtual "
                        "spring swing)")
        ok = False
    if m in ("static_torque", "added_mass") and kind != "free":
        problems.append(f"{src}: metadata contradicts itself: scale.method = {m!r} applies "
                        f"to a free swing, but kind = {kind!r}")
        ok = False
    if m == "virtual_spring" and has_gravity and "reference" not in sc:
        problems.append(f"{src}: scale is missing: a virtual-spring swing of a joint with "
                        "gravity needs scale.reference = <name of a free swing at the same "
                        "locked angles>")
        ok = False
    return dict(sc) if ok else None


def load_log(arm: Arm, path: Path, man: dict | None = None, man_src: str = "manifest",
             problems: list | None = None) -> SwingLog | None:
    """Read and validate one log (CSV + metadata). Appends problems (one line each);
    returns None if bad."""
    own = [] if problems is None else problems
    n0 = len(own)
    try:
        return _load_log(arm, path, man, man_src, own)
    finally:
        own[n0:] = [one_line(p) for p in own[n0:]]


def _load_log(arm, path, man, man_src, own):
    """Metadata, columns and data checks in turn; every problem is reported together."""
    n0 = len(own)
    src = str(path)
    digest = hashlib.sha256()
    head, cols, data, probs = read_csv(path, digest)
    own += probs
    meta = _merge(man_src, src, man or {}, head, own)
    for k in meta:
        if k not in META_KEYS:
            own.append(f"{src}: unknown metadata key {k!r} (allowed: {', '.join(META_KEYS)})")
    joint, jn = _meta_joint(arm, meta, src, own)
    kind = meta.get("kind", "free")
    if kind not in KINDS:
        own.append(f"{src}: kind: must be one of {', '.join(KINDS)}, got {short(kind)}")
    locked = _meta_locked(arm, meta, joint, jn, src, own)
    tcol, acol, units, cpr, lsb = _meta_columns(meta, cols, src, own)
    direction, zero, skip = _meta_encoder(meta, src, own)
    has_g = joint_has_gravity(arm, joint, locked) if joint is not None else True
    scale = _check_scale(src, meta.get("scale"), kind, has_g, own)
    if kind == "coast_down" and has_g and joint is not None:
        own.append(f"{src}: metadata contradicts itself: kind = 'coast_down' needs a joint "
                   f"without gravity moment, but {jn!r} swings against gravity")
    if tcol is None or acol is None or (units == "counts" and lsb is None):
        return None
    meta_bad = len(own) > n0
    # data checks (reported together with any metadata problems)
    t, raw = data[:, cols.index(tcol)], data[:, cols.index(acol)]
    if not _check_samples(t, raw, meta, src, own):
        return None
    q = _angle(t, raw, units, direction, zero, lsb, cpr, src, own)
    if len(own) > n0 or meta_bad:
        return None
    name = meta.get("name", path.stem)
    return SwingLog(name=str(name), path=path, joint=joint, joint_name=jn, kind=kind,
                    locked=locked, t=t, q=q, lsb=lsb, skip=float(skip),
                    scale=scale, has_gravity=has_g,
                    sha256=digest.hexdigest(), meta=meta, units=units)


def _meta_joint(arm, meta, src, own):
    """(index, name) of the swinging joint, (None, name) when it is missing or unknown."""
    names = [j.name for j in arm.joints]
    jn = meta.get("joint")
    if jn is None:
        own.append(f"{src}: metadata: missing 'joint' (one of {', '.join(names)})")
    elif jn not in names:
        own.append(f"{src}: joint: {short(jn)} is not a joint of arm {arm.name!r} "
                   f"({', '.join(names)})")
    else:
        return names.index(jn), jn
    return None, jn


def _meta_locked(arm, meta, joint, jn, src, own) -> dict:
    """{joint index: angle rad} of every other joint, from `locked`."""
    names = [j.name for j in arm.joints]
    locked = {}
    lk = meta.get("locked", {})
    if not isinstance(lk, dict):
        own.append(f"{src}: locked: must be a table {{joint = angle_rad, ...}}, got {short(lk)}")
        lk = {}
    for k, v in lk.items():
        if k not in names:
            own.append(f"{src}: locked.{k}: not a joint of arm {arm.name!r}")
        elif k == jn:
            own.append(f"{src}: metadata contradicts itself: joint {k!r} swings but is "
                       "also listed in 'locked'")
        elif not _num(v):
            own.append(f"{src}: locked.{k}: must be a finite angle in rad, got {short(v)}")
        else:
            locked[names.index(k)] = float(v)
    if joint is not None:
        missing = [names[i] for i in range(arm.n) if i != joint and i not in locked]
        if missing:
            own.append(f"{src}: locked: missing angle for {', '.join(missing)} (every other "
                       "joint's locked angle is needed)")
    return locked


def _meta_columns(meta, cols, src, own):
    """(time column, angle column, units, counts_per_rev, LSB rad or None)."""
    tcol = next((c for c in ("t", "time", "t_s") if c in cols), None)
    qcol = next((c for c in ("q", "q_rad", "angle") if c in cols), None)
    ccol = "counts" if "counts" in cols else None
    units = meta.get("units")
    if units is None:
        units = "counts" if ccol and not qcol else "rad"
    if units not in ("rad", "counts"):
        own.append(f"{src}: units: must be 'rad' or 'counts', got {short(units)}")
    if cols and tcol is None:
        own.append(f"{src}: missing column 't' (time, s); found columns: {columns_text(cols)}")
    if cols and units == "rad" and qcol is None:
        what = " (the file has 'counts': set units = 'counts')" if ccol else ""
        own.append(f"{src}: missing column 'q' (angle, rad) for units = 'rad'{what}; found "
                   f"columns: {columns_text(cols)}")
    if cols and units == "counts" and ccol is None:
        what = " (the file has 'q' in rad)" if qcol else ""
        own.append(f"{src}: metadata contradicts itself: units = 'counts' but no 'counts' "
                   f"column{what}; found columns: {columns_text(cols)}")
    cpr = meta.get("counts_per_rev")
    lsb = None
    if units == "counts" and cpr is None:
        own.append(f"{src}: counts_per_rev: missing (needed to convert counts to rad)")
    elif cpr is not None:
        if not _counts_ok(cpr):
            own.append(f"{src}: counts_per_rev: must be an integer > 1 and <= 2^53, got "
                       f"{short(cpr)}")
        else:
            lsb = 2 * math.pi / cpr   # (a rad log from an encoder: its quantum is known)
    acol = qcol if units == "rad" else (ccol if units == "counts" else None)
    return tcol, acol, units, cpr, lsb


def _meta_encoder(meta, src, own):
    """(direction, zero_counts, skip s), each checked."""
    direction = meta.get("direction", 1)
    if direction not in (1, -1):
        own.append(f"{src}: direction: must be 1 or -1, got {short(direction)}")
    zero = meta.get("zero_counts", 0)
    if not _num(zero):
        own.append(f"{src}: zero_counts: must be a number (|x| <= 1e12), got {short(zero)}")
    skip = meta.get("skip", 0.1)
    if not _num(skip) or skip < 0:
        own.append(f"{src}: skip: must be a number of seconds >= 0, got {short(skip)}")
    return direction, zero, skip


def _check_samples(t, raw, meta, src, own) -> bool:
    """Enough finite samples at strictly increasing times (and the stated sample_rate);
    False when the data cannot be used at all."""
    if len(t) < 10:
        own.append(f"{src}: only {len(t)} samples")
        return False
    bad = np.where(~np.isfinite(t) | ~np.isfinite(raw))[0]
    if bad.size:
        own.append(f"{src}: NaN or infinite value in {bad.size} row(s), first at data row "
                   f"{bad[0] + 1} (t = {float(t[bad[0]])!r})")
        return False
    bad_t = time_problem(src, t)
    if bad_t:
        own.append(bad_t)
        return False
    dt = np.diff(t)
    sr = meta.get("sample_rate")
    if sr is not None:
        if not _num(sr) or sr <= 0:
            own.append(f"{src}: sample_rate: must be > 0 Hz, got {short(sr)}")
        elif abs(float(np.median(dt)) * sr - 1) > 0.01 * float(np.median(dt)) * sr:
            own.append(f"{src}: metadata contradicts itself: sample_rate = {sr} Hz but the "
                       f"time column has {1.0 / np.median(dt):.6g} Hz")
    return True


def _angle(t, raw, units, direction, zero, lsb, cpr, src, own):
    """The joint angle (rad) from the raw column; a wrapping or clipped (saturated)
    encoder is reported."""
    if units == "counts":
        if np.any(raw != np.round(raw)):
            own.append(f"{src}: counts column holds non-integer values")
        q = (direction if direction in (1, -1) else 1) * (raw - (zero if _num(zero) else 0)
                                                          + 0.5) * lsb
        jumps = np.where(np.abs(np.diff(raw)) > cpr / 2)[0]
        if jumps.size:
            k = jumps[0]
            own.append(f"{src}: saturated log: the encoder wraps at t = {t[k + 1]:g} s (counts "
                       f"jump from {raw[k]:.0f} to {raw[k + 1]:.0f}, more than half a "
                       f"revolution in one sample); unwrap or re-record within the counter range")
    else:
        q = raw.astype(float)
        jumps = np.where(np.abs(np.diff(q)) > math.pi)[0]
        if jumps.size:
            k = jumps[0]
            own.append(f"{src}: saturated log: the angle wraps at t = {t[k + 1]:g} s (q jumps "
                       f"from {q[k]:.4f} to {q[k + 1]:.4f} rad in one sample); unwrap the angle")
    if not jumps.size:
        clip = _clipped(q)
        if clip:
            own.append(f"{src}: saturated log: the angle is clipped at {clip[0]:.6g} rad "
                       f"({clip[1]} separate flat stretches at the {clip[2]}); the encoder "
                       "or counter saturates")
    return q


def _clipped(q):
    """(value, runs, 'maximum'|'minimum') when q sits flat at its extreme in >= 2 stretches."""
    span = np.ptp(q)
    if span <= 0:
        return None
    for val, what in ((q.max(), "maximum"), (q.min(), "minimum")):
        at = np.abs(q - val) <= 1e-12 * max(1.0, abs(val))
        edges = np.diff(at.astype(int))
        starts = list(np.where(edges == 1)[0] + 1)
        if at[0]:
            starts = [0] + starts
        ends = list(np.where(edges == -1)[0] + 1)
        if at[-1]:
            ends = ends + [len(q)]
        runs = [(s, e) for s, e in zip(starts, ends) if e - s >= 3]
        # runs must be separated by a real excursion (not one flat top split by noise)
        sep = 0
        for (s0, e0), (s1, e1) in zip(runs, runs[1:]):
            if np.max(np.abs(q[e0:s1] - val)) > 0.25 * span:
                sep += 1
        if sep >= 1:
            return float(val), sep + 1, what
    return None


def _inside(p: Path, folder: Path) -> bool:
    """p (symbolic links followed) lies in folder or below it."""
    try:
        return p.resolve().is_relative_to(folder.resolve())
    except (OSError, ValueError, RuntimeError):
        return False


def load_campaign(manifest: str | Path, arm: Arm, allow_outside: bool = False,
                  exclude_kinds=()) -> Campaign:
    """Parse a campaign manifest and all its logs; raise LogError listing every problem.
    Entries whose kind is in `exclude_kinds` are left to another reader (excitation logs).

    Each [[log]] file must lie in the manifest's folder or below it (after following
    symbolic links) unless allow_outside: a manifest cannot make the tool read, and quote
    from, an arbitrary file."""
    path = Path(manifest)
    src = str(path)
    try:
        data = tomllib.loads(read_bytes(path).decode("utf-8-sig"))
    except OSError as e:
        raise LogError([f"{src}: cannot read manifest: {e.strerror or e}"]) from None
    except UnicodeDecodeError:
        raise LogError([f"{src}: manifest is not UTF-8 text"]) from None
    except tomllib.TOMLDecodeError as e:
        raise LogError([f"{src}: manifest TOML syntax error: {e}"]) from None
    except RecursionError:
        raise LogError([f"{src}: manifest TOML nested too deeply to read"]) from None
    except ValueError as e:
        raise LogError([f"{src}: cannot read manifest: {e}"]) from None
    problems: list[str] = []
    for k in data:
        if k not in ("campaign", "log"):
            problems.append(f"{src}: unknown top-level key {k!r} (allowed: campaign, log)")
    camp = data.get("campaign", {})
    if not isinstance(camp, dict):
        problems.append(f"{src}: campaign: must be a table")
        camp = {}
    if "arm" in camp and camp["arm"] != arm.name:
        problems.append(f"{src}: campaign.arm: the logs are for arm {short(camp['arm'])} but the "
                        f"prior arm file is {arm.name!r}")
    entries = data.get("log")
    if not isinstance(entries, list) or not entries or not all(isinstance(e, dict) for e in entries):
        problems.append(f"{src}: log: need at least one [[log]] table with file = ...")
        raise LogError(problems)
    logs = []
    seen = set()
    for i, e in enumerate(entries):
        if e.get("kind") in exclude_kinds:
            continue
        if "file" not in e or not isinstance(e["file"], str):
            problems.append(f"{src}: log[{i}]: missing file = \"<csv path>\"")
            continue
        if "\0" in e["file"]:
            problems.append(f"{src}: log[{i}]: file {short(e['file'])}: the path contains a "
                            "NUL byte")
            continue
        fpath = path.parent / e["file"]
        if not allow_outside and not _inside(fpath, path.parent):
            problems.append(f"{src}: log[{i}]: file {short(e['file'])} is outside the "
                            "manifest's folder (pass --allow-outside to read it anyway)")
            continue
        man = {k: v for k, v in e.items() if k != "file"}
        lg = load_log(arm, fpath, man, src, problems)
        if lg is not None:
            if lg.name in seen:
                problems.append(f"{src}: log[{i}]: duplicate log name {lg.name!r}")
            seen.add(lg.name)
            logs.append(lg)
    # cross-log references
    names = {lg.name: lg for lg in logs}
    for lg in logs:
        ref = lg.scale.get("base") or lg.scale.get("reference")
        if ref is None:
            continue
        key = "base" if "base" in lg.scale else "reference"
        other = names.get(ref)
        if other is None:
            problems.append(f"{lg.source}: scale.{key}: no log named {short(ref)} in {src}")
            continue
        if other is lg or other.joint != lg.joint or other.kind != "free" or any(
                abs(other.locked[k] - v) > 1e-6 for k, v in lg.locked.items()):
            problems.append(f"{lg.source}: metadata contradicts itself: scale.{key} = {short(ref)} "
                            "must name a free swing of the same joint at the same locked angles")
    if problems:
        raise LogError(problems)
    return Campaign(name=str(camp.get("name", path.stem)), path=path, logs=logs, meta=camp)
