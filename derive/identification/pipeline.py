"""Identification as a library: a swing campaign -> the identified arm parameters.

    prior, camp = load(prior_path, manifest_path)
    result = identify_campaign(prior, camp)           # CampaignResult, or IdentificationError

The pipeline: fit every log (logs that cannot be fit are left out, with what they would
have determined), refuse what the policy refuses (unreliable fits, metadata against the
prior's physics; each overridable), absolute scales, the campaign's rows, the solve, the
physical-consistency solve, the table of arm-file quantities with their status, the
suggestions and the re-simulation of every log. Nothing here prints or writes: warnings go
to `warn` (and `CampaignResult.warnings`), refusals raise IdentificationError with one
line per problem; identification.report formats a result and identification.cli is the
command line.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

from ..armfile import ArmFileError
from ..armload import load_arm
from .campaign import build_rows, fit_all, without_failed
from .consistency import make_consistent
from .diagnostics import ieff_mismatches, prior_mismatches, validate
from .estimates import ParamEstimate, Status, arm_table, table_links
from .fit import POOR_FIT_RATIO, WARN_FIT_RATIO
from .logs import LogError, load_campaign
from .model import arm_theta
from .scale import ScaleError, per_swing_absolute
from .solve import Solution, solve
from .suggest import left_out_consequences, suggest


class IdentificationError(Exception):
    """The campaign is refused: `problems` holds one line each (file first)."""

    def __init__(self, problems):
        super().__init__("\n".join(problems))
        self.problems = list(problems)


@dataclass
class CampaignResult:
    """Everything a campaign determined, for the report, the provenance and the arm file."""
    prior: object                    # the prior Arm
    campaign: object                 # the campaign of the logs that were fit
    fits: dict                       # log name -> fit.FitResult
    failed: dict                     # log name -> problem lines (left out)
    lost: list                       # quantities no longer determined without the left-out logs
    flagged: list                    # logs whose fit RMS is above WARN_FIT_RATIO x expected
    poor: list                       # logs whose fit is unreliable (accepted by option)
    mismatch: list                   # metadata against the prior's physics (accepted by option)
    absolute: dict                   # log name -> absolute Ieff, Gm, Dv, Cr with sigmas
    rows: list                       # the campaign's equations (solve.Row)
    solution: Solution
    table: list[ParamEstimate]
    suggestions: list
    never: list                      # quantities no free or spring swing can determine alone
    validation: dict                 # log name -> re-simulated angle RMS (rad)
    fit_seconds: float
    warnings: list = field(default_factory=list)

    @property
    def links(self):
        """Per joint (mass, com, inertia6, Dv, Cr, Ia) for the arm file."""
        return table_links(self.table, self.prior.n)

    def names(self, *statuses: Status) -> list[str]:
        """The quantities with one of these statuses, in table order."""
        return [e.name for e in self.table if e.status in statuses]


def load(prior_path, manifest_path, allow_outside=False):
    """(prior Arm, campaign); IdentificationError with the arm file's or manifest's problems.
    allow_outside: read [[log]] files outside the manifest's folder."""
    try:
        prior = load_arm(prior_path)
    except ArmFileError as e:
        raise IdentificationError(e.problems) from None
    try:
        return prior, load_campaign(manifest_path, prior, allow_outside=allow_outside)
    except LogError as e:
        raise IdentificationError(e.problems) from None


def _scaled(logs):
    return [lg for lg in logs if (lg.scale or {}).get("method", "none") != "none"]


def identify_campaign(prior, camp, *, n_boot=200, jobs=None, suggestions=True,
                      accept_poor_fits=False, accept_prior_mismatch=False,
                      warn: Callable[[str], None] | None = None) -> CampaignResult:
    """Identify `prior`'s parameters from the campaign `camp` (identification.logs)."""
    t0 = time.perf_counter()
    said = []

    def warning(msg):
        said.append(msg)
        if warn is not None:
            warn(msg)

    if not _scaled(camp.logs):
        raise IdentificationError([
            f"{camp.path}: scale is missing: no log gives an absolute scale (static_torque, "
            "added_mass or virtual_spring); a free swing only gives G/Ieff, Dv/Ieff and "
            "Cr/Ieff, so absolute inertias are refused"])
    fits, failed = fit_all(camp, n_boot=n_boot, jobs=jobs, keep_going=True)
    t_fit = time.perf_counter() - t0
    full = camp
    camp = without_failed(camp, fits)
    theta0 = arm_theta(prior)
    lost = []
    if failed:
        # a log that cannot be fit is left out and the campaign goes on, unless nothing
        # that gives an absolute scale is left
        if not camp.logs or not _scaled(camp.logs):
            why = ("no log could be fit" if not camp.logs else
                   "no log that gives an absolute scale could be fit")
            raise IdentificationError([p for probs in failed.values() for p in probs]
                                      + [f"{full.path}: {why}: nothing to identify"])
        lost = left_out_consequences(prior, full, fits, failed, theta0)
        for probs in failed.values():
            for p_ in probs:
                warning(f"left out of the campaign: {p_}")
        warning(f"{full.path}: {len(failed)} log(s) left out (" + ", ".join(failed) + "); "
                + ("no longer determined without them: " + ", ".join(lost) if lost else
                   "the other logs determine the same quantities"))
    flagged = [lg for lg in camp.logs
               if fits[lg.name].reliable and fits[lg.name].rms_ratio > WARN_FIT_RATIO]
    for lg in flagged:
        f = fits[lg.name]
        warning(f"{lg.source}: fit RMS {f.rms * 1e3:.3g} mrad is {f.rms_ratio:.3g} x the "
                f"{f.expected_rms * 1e3:.3g} mrad a perfect model leaves (quantisation floor or "
                "the log's noise): friction or a disturbance the Coulomb + viscous model lacks; "
                "its sigmas include the model mismatch")
    # fits far above what a perfect model leaves, and metadata against the prior's physics
    poor = [lg for lg in camp.logs if not fits[lg.name].reliable]
    poor_lines = [f"{lg.source}: the fit is unreliable: its RMS {fits[lg.name].rms * 1e3:.4g} "
                  f"mrad is {fits[lg.name].rms_ratio:.3g} x the {fits[lg.name].expected_rms * 1e3:.3g}"
                  f" mrad a perfect model leaves (quantisation floor or the log's noise; limit "
                  f"{POOR_FIT_RATIO:g} x): look for disturbances, glitches or wrong metadata "
                  "(kind, locked angles), or pass --accept-poor-fits to write the result "
                  "marked as unreliable" for lg in poor]
    mismatch = prior_mismatches(prior, camp, fits)
    refused = ([] if accept_poor_fits else poor_lines) + \
        ([] if accept_prior_mismatch else
         [m + " (--accept-prior-mismatch to go on)" for m in mismatch])
    if refused:
        raise IdentificationError(refused)
    try:
        absolute = per_swing_absolute(prior, camp, fits)
    except ScaleError as e:
        raise IdentificationError([str(e)]) from None
    ieff_bad = ieff_mismatches(prior, camp, absolute)
    if ieff_bad and not accept_prior_mismatch:
        raise IdentificationError([m + " (--accept-prior-mismatch to go on)" for m in ieff_bad])
    mismatch += ieff_bad
    for m in mismatch:
        warning(m)
    rows = build_rows(prior, camp, fits, theta0)
    sol, _moved = make_consistent(prior, rows, solve(prior, rows, theta0))
    table = arm_table(prior, sol)
    if poor:
        table = mark_poor(prior, rows, table, theta0, {lg.name for lg in poor})
    sugg, never = suggest(prior, rows, theta0, sol) if suggestions else ([], [])
    # a value this campaign did identify (e.g. through an added-mass swing) is not "never"
    now = {e.name for e in table if e.status in (Status.IDENTIFIED, Status.POOR_FIT)}
    never = [n for n in never if n not in now]
    return CampaignResult(
        prior=prior, campaign=camp, fits=fits, failed=failed, lost=lost, flagged=flagged,
        poor=poor, mismatch=mismatch, absolute=absolute, rows=rows, solution=sol, table=table,
        suggestions=sugg, never=never, validation=validate(prior, camp, fits, sol.theta),
        fit_seconds=t_fit, warnings=said)


def mark_poor(prior, rows, table, theta0, poor_names) -> list[ParamEstimate]:
    """Table entries whose value or status would differ without the unreliable fits' rows
    get the status POOR_FIT (when they were identified or a combination)."""
    keep = [r for r in rows if r.what.split(": ", 1)[0] not in poor_names]
    alt = arm_table(prior, solve(prior, keep, theta0))
    out = []
    for e, a in zip(table, alt):
        moved = abs(e.value - a.value) > 1e-9 * max(abs(e.value), abs(a.value), 1e-12) \
            or e.status != a.status
        poor = moved and e.status in (Status.IDENTIFIED, Status.COMBINATION)
        out.append(ParamEstimate(e.name, e.value, e.sigma, Status.POOR_FIT if poor else e.status,
                                 e.prior))
    return out
