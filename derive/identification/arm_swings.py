"""Swing logs in a whole-arm campaign: their fits as equations on the regressor's theta.

A campaign manifest may list swing logs (kind = free, spring, coast_down; the swing tool's
format) next to excitation logs (kind = excitation). Both constrain the one parameter
vector of the arm file. Every fitted swing gives linear equations in the 13-per-link
origin-form vector of identification.model (campaign.build_rows: the swing's G/Ieff and
q_eq give Gs - a cos(qe) Ieff = 0 and Gc + a sin(qe) Ieff = 0, its Dv/Ieff and Cr/Ieff
give Dv_j - d Ieff = 0 and Cr_j - c Ieff = 0, a static torque or a virtual spring gives an
absolute row), with Ieff = M_jj(q_locked) + Ia_j and G = dV/dq_j both linear in theta.

The regressor's theta (derive.regressor) holds the same quantities per link in
Pinocchio's dynamic order (m, h, ixx, ixy, iyy, ixz, iyz, izz, then Dv, Cr, Ia), so a
row is carried over by the permutation `to_regressor_order` (derive.inertia.to_dynamic),
and onto the base parameters by its independent columns: every such row is a physical
function of the dynamics, hence a combination of the regressor's rows (checked:
`base_rows`). The scale measurements' shared uncertainties (an added mass and its
position) are added in quadrature to each row's sigma here (conservative: their
correlation across the rows of one log is not used).
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass

import numpy as np

from ..inertia import LinkVector, to_dynamic
from .logs import KINDS, LogError

#: a swing row off the regressor's row space by more than this (relative) is refused
ROW_SPACE_TOL = 1e-6


@dataclass
class SwingRow:
    """One equation phi . theta = b (+- sigma) on the regressor's theta (13 n)."""
    phi: np.ndarray
    b: float
    sigma: float
    what: str                # "<log>: <equation>"


@dataclass
class SwingPart:
    """The swing logs of a campaign: the campaign view, their fits and their rows."""
    campaign: object          # identification.logs.Campaign of the swing logs
    fits: dict                # log name -> fit.FitResult
    rows: list                # SwingRow


def manifest_kinds(path) -> list[str]:
    """The kind of every [[log]] in a manifest (a swing log's default: "free"); [] when the
    manifest cannot be read (the loader then says why)."""
    from ..safe_io import read_bytes           # bounded: a device or a huge file is refused
    try:
        data = tomllib.loads(read_bytes(path, "manifest").decode("utf-8-sig"))
    except (OSError, ValueError, UnicodeDecodeError, RecursionError, MemoryError):
        return []                              # (safe_io's refusals are OSError) the loader says why
    entries = data.get("log")
    if not isinstance(entries, list):
        return []
    return [str(e.get("kind", "free")) if isinstance(e, dict) else "?" for e in entries]


def is_swing_kind(kind) -> bool:
    return kind in KINDS


def to_regressor_order(v) -> np.ndarray:
    """A 13-per-link vector (or row) in identification.model's order (m, h, Ixx, Iyy,
    Izz, Ixy, Ixz, Iyz, Dv, Cr, Ia) -> the regressor's order (m, h, ixx, ixy, iyy, ixz,
    iyz, izz, Dv, Cr, Ia). A permutation, so it maps rows phi as it maps theta."""
    v = np.asarray(v, float)
    out = []
    for i in range(len(v) // LinkVector.SIZE):
        b = v[LinkVector.block(i)]
        out += list(to_dynamic(b[LinkVector.MASS], b[LinkVector.FIRST], b[LinkVector.INERTIA]))
        out += list(b[LinkVector.DV:LinkVector.IA + 1])
    return np.array(out)


def swing_part(prior, manifest, allow_outside=False, jobs=None) -> SwingPart | None:
    """Load, fit and turn into rows the swing logs of a (mixed) manifest; None when it has
    none. Raises LogError: a log that cannot be loaded or fit, or whose fit is unreliable
    (its RMS above fit.POOR_FIT_RATIO x what a perfect model leaves), one line each."""
    from .campaign import build_rows, fit_all
    from .fit import POOR_FIT_RATIO
    from .logs import load_campaign
    from .model import arm_theta
    if not any(is_swing_kind(k) for k in manifest_kinds(manifest)):
        return None
    camp = load_campaign(manifest, prior, allow_outside=allow_outside,
                         exclude_kinds=("excitation",))
    fits = fit_all(camp, n_boot=0, jobs=jobs)
    poor = [lg for lg in camp.logs if not fits[lg.name].reliable]
    if poor:
        raise LogError([f"{lg.source}: the swing fit is unreliable: its RMS "
                        f"{fits[lg.name].rms * 1e3:.4g} mrad is {fits[lg.name].rms_ratio:.3g} x "
                        f"what a perfect model leaves (limit {POOR_FIT_RATIO:g} x); fit the "
                        "swings alone (python -m derive.identification --logs) to inspect it"
                        for lg in poor])
    rows = []
    for r in build_rows(prior, camp, fits, arm_theta(prior)):
        s = math.sqrt(r.sigma ** 2 + sum(v * v for v in r.sens.values()))
        rows.append(SwingRow(to_regressor_order(r.phi), float(r.b), s, r.what))
    return SwingPart(camp, fits, rows)


def base_rows(rows, base):
    """(Phi_b, b, sigma) of the rows on the base parameters: Phi_b = Phi[:, independent],
    valid because every row is a combination of the regressor's rows (Phi = Phi_b K).
    Raises ValueError naming a row that is not."""
    Phi = np.array([r.phi for r in rows])
    Pb = Phi[:, base.independent]
    off = np.abs(Phi - Pb @ base.K).max(axis=1)
    scale = np.maximum(np.abs(Phi).max(axis=1), 1e-300)
    for r, o, s in zip(rows, off, scale):
        if o > ROW_SPACE_TOL * s:
            raise ValueError(f"{r.what}: this swing equation constrains parameters the "
                             f"whole-arm regressor does not see (off its row space by "
                             f"{o / s:.2g}, relative)")
    return Pb, np.array([r.b for r in rows]), np.array([r.sigma for r in rows])
