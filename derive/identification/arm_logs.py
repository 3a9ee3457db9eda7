"""Excitation logs of a whole-arm campaign and their validation.

Manifest (TOML), one [[log]] per file:

    [campaign]
    name = "UR5 excitation"
    arm = "ur5"                        # optional: must equal the prior's arm.name
    [[log]]
    name = "train1"                    # default: the file stem
    file = "train1.csv"                # relative to the manifest
    kind = "excitation"
    units = "counts"                   # or "rad"
    counts_per_rev = 131072            # counts logs: one value or one per joint
    zero_counts = 0                    # counts at q = 0: one value or one per joint
    sample_rate = 1000.0               # Hz, optional: checked against t
    validate = true                    # held out: only for the validation RMS

CSV columns: t (s), then counts_<joint> or q_<joint> (rad), then tau_<joint> (N*m), for
every joint of the arm (other columns are ignored). Refused, one line each naming the file,
the column and the row: a missing column, a non-number or NaN, time not increasing, a
torque flat at its limit (saturation), an angle outside the joint's position limits.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..armfile import Arm, short
from .logs import KINDS as SWING_KINDS
from .csvlog import time_problem
from .logs import LogError, read_csv

LOG_KEYS = ("name", "file", "kind", "units", "counts_per_rev", "zero_counts", "sample_rate",
            "validate", "notes")
#: |tau| >= SATURATION x torque_limit on this many consecutive rows, or the column's
#: extreme value repeated this many times in a row, is a saturated (clipped) torque
SATURATION = 0.999
SATURATED_ROWS = 5


@dataclass
class ExcitationLog:
    name: str
    path: Path
    t: np.ndarray          # s
    q: np.ndarray          # N x n, rad
    tau: np.ndarray        # N x n, N*m
    validate: bool
    units: str
    lsb: np.ndarray | None  # rad per count per joint (counts logs)

    @property
    def rate(self) -> float:
        return float((len(self.t) - 1) / (self.t[-1] - self.t[0]))


def _per_joint(src, key, v, n, integer, problems):
    vals = v if isinstance(v, list) else [v] * n
    if len(vals) != n:
        problems.append(f"{src}: {key}: must be one value or {n} (one per joint), got {len(vals)}")
        return None
    for x in vals:
        ok = isinstance(x, int) if integer else isinstance(x, (int, float))
        if isinstance(x, bool) or not ok or (integer and x <= 1) or \
                (not integer and not math.isfinite(float(x))):
            problems.append(f"{src}: {key}: must be {'integers > 1' if integer else 'numbers'}, "
                            f"got {short(x)}")
            return None
    return np.array(vals, float)


def load_campaign(path, arm: Arm, swings: bool = False) -> list[ExcitationLog]:
    """Every [[log]] of kind "excitation" in the manifest, validated; raises LogError.
    swings: the manifest may also list swing logs (their kinds, or no kind: a free swing),
    which are left to identification.arm_swings."""
    path = Path(path)
    src = str(path)
    try:
        man = tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except OSError as e:
        raise LogError([f"{src}: cannot read file: {e.strerror or e}"]) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise LogError([f"{src}: not a TOML manifest: {e}"]) from None
    problems = []
    camp = man.get("campaign", {})
    if isinstance(camp, dict) and "arm" in camp and camp["arm"] != arm.name:
        problems.append(f"{src}: campaign.arm: {camp['arm']!r} but the prior is {arm.name!r}")
    entries = man.get("log")
    if not isinstance(entries, list) or not entries:
        raise LogError(problems + [f"{src}: log: no [[log]] entries"])
    logs = []
    for k, e in enumerate(entries):
        where = f"{src}: log[{k}]"
        if not isinstance(e, dict):
            problems.append(f"{where}: must be a table")
            continue
        if swings and e.get("kind", "free") in SWING_KINDS:
            continue
        for key in e:
            if key not in LOG_KEYS:
                problems.append(f"{where}.{key}: unknown key (allowed: {', '.join(LOG_KEYS)})")
        if e.get("kind") != "excitation":
            problems.append(f"{where}.kind: must be \"excitation\" here, got {short(e.get('kind'))}"
                            " (swing logs: python -m derive.identification --logs)")
            continue
        if not isinstance(e.get("file"), str):
            problems.append(f"{where}.file: missing (the CSV, relative to the manifest)")
            continue
        lg = load_log(arm, path.parent / e["file"], e, where, problems)
        if lg is not None:
            logs.append(lg)
    if not problems and not logs:
        problems.append(f"{src}: log: no log with kind = \"excitation\"")
    elif not problems and not any(not lg.validate for lg in logs):
        problems.append(f"{src}: every excitation log has validate = true: nothing to fit")
    if problems:
        raise LogError(problems)
    return logs


def load_log(arm: Arm, csv: Path, e: dict, where: str, problems: list) -> ExcitationLog | None:
    n0 = len(problems)
    n = arm.n
    units = e.get("units", "rad")
    if units not in ("rad", "counts"):
        problems.append(f"{where}.units: must be \"rad\" or \"counts\", got {short(units)}")
        return None
    lsb = zero = None
    if units == "counts":
        if "counts_per_rev" not in e:
            problems.append(f"{where}.counts_per_rev: missing (units = \"counts\")")
            return None
        cpr = _per_joint(where, "counts_per_rev", e["counts_per_rev"], n, True, problems)
        zero = _per_joint(where, "zero_counts", e.get("zero_counts", 0), n, False, problems)
        if cpr is None or zero is None:
            return None
        lsb = 2 * math.pi / cpr
    validate = e.get("validate", False)
    if not isinstance(validate, bool):
        problems.append(f"{where}.validate: must be true or false, got {short(validate)}")
        return None
    src = str(csv)
    _, cols, data, probs = read_csv(csv)
    if probs:
        problems += probs
        return None
    ang = "counts" if units == "counts" else "q"
    need = ["t"] + [f"{ang}_{j.name}" for j in arm.joints] + [f"tau_{j.name}" for j in arm.joints]
    missing = [c for c in need if c not in cols]
    if missing:
        problems.append(f"{src}: column {missing[0]}: missing (need t, {ang}_<joint> and "
                        f"tau_<joint> for every joint of {arm.name}"
                        + (f"; {len(missing) - 1} more missing" if len(missing) > 1 else "") + ")")
        return None
    if len(data) < 100:
        problems.append(f"{src}: only {len(data)} rows: a log needs at least 100")
        return None
    X = {c: data[:, cols.index(c)] for c in need}
    for c in need:
        bad = np.flatnonzero(~np.isfinite(X[c]))
        if bad.size:
            problems.append(f"{src}: column {c}, row {bad[0] + 1}: not a finite number")
            return None
    t = X["t"]
    bad_t = time_problem(src, t)
    if bad_t:
        problems.append(bad_t)
        return None
    dt = np.diff(t)
    rate = e.get("sample_rate")
    if rate is not None:
        if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not rate > 0:
            problems.append(f"{where}.sample_rate: must be a number > 0, got {short(rate)}")
            return None
        got = 1.0 / float(np.median(dt))
        if abs(got - rate) > 0.01 * rate:
            problems.append(f"{src}: column t: sample rate {got:.6g} Hz, the manifest says "
                            f"sample_rate = {rate:g}")
            return None
    q = np.column_stack([X[f"{ang}_{j.name}"] for j in arm.joints])
    if units == "counts":
        q = (q - zero) * lsb
    tau = np.column_stack([X[f"tau_{j.name}"] for j in arm.joints])
    for i, j in enumerate(arm.joints):
        c = f"tau_{j.name}"
        row = _saturated(tau[:, i], j.torque_limit)
        if row is not None:
            problems.append(f"{src}: column {c}, row {row + 1}: torque flat at "
                            f"{tau[row, i]:.6g} N*m for {SATURATED_ROWS}+ rows (saturated; "
                            f"limit {j.torque_limit:g} N*m): the regressor cannot explain it")
            return None
        if j.position_limits is not None:
            lo, hi = j.position_limits
            tol = lsb[i] if lsb is not None else 1e-9
            out = np.flatnonzero((q[:, i] < lo - tol) | (q[:, i] > hi + tol))
            if out.size:
                problems.append(f"{src}: column {ang}_{j.name}, row {out[0] + 1}: angle "
                                f"{q[out[0], i]:.6g} rad outside the position limits "
                                f"[{lo:g}, {hi:g}] of the arm file")
                return None
    if len(problems) > n0:
        return None
    return ExcitationLog(e.get("name", csv.stem), csv, t, q, tau, validate, units,
                         None if lsb is None else np.asarray(lsb))


def _saturated(x, limit) -> int | None:
    """First row of a run of SATURATED_ROWS samples at the torque limit, or of the column's
    extreme value repeated (clipped at an unknown level)."""
    at = np.abs(x) >= SATURATION * limit
    peak = np.abs(x).max()
    flat = (np.abs(x) == peak) & (peak > 0)
    for mask in (at, flat):
        if mask.sum() >= SATURATED_ROWS:
            run = np.convolve(mask.astype(int), np.ones(SATURATED_ROWS, int), "valid")
            hit = np.flatnonzero(run == SATURATED_ROWS)
            if hit.size:
                return int(hit[0])
    return None
