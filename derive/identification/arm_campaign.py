"""Whole-arm identification as a library: a campaign manifest -> the identified arm.

    result = identify_arm_campaign(prior, "campaign.toml")    # ArmCampaign, or LogError

The manifest's excitation logs are read and validated (arm_logs), its swing logs fitted and
turned into rows on the same parameters (arm_swings), and both go into one fit (arm_fit:
filtering, weighted least squares on the base parameters, the physically consistent set).
Nothing here prints or writes: arm_cli formats the result and writes the arm file.
"""
from __future__ import annotations

from dataclasses import dataclass

from .arm_fit import ArmFit, fit
from .arm_logs import load_campaign
from .arm_swings import SwingPart, swing_part
from .logs import LogError


@dataclass
class ArmCampaign:
    prior: object                 # the prior Arm
    logs: list                    # arm_logs.ExcitationLog (validate = true ones held out)
    swings: SwingPart | None      # the swing logs, their fits and rows (None: no swings)
    fit: ArmFit

    def log_paths(self) -> list:
        """Every file the campaign read (excitation and swing logs)."""
        return [lg.path for lg in self.logs if lg.path is not None] + \
            [lg.path for lg in (self.swings.campaign.logs if self.swings else ())]


def identify_arm_campaign(prior, manifest, *, cutoff: float | None = None,
                          allow_outside: bool = False, jobs: int | None = None) -> ArmCampaign:
    """Identify `prior` from the manifest's excitation logs and swing logs. Raises LogError
    with one line per problem (a bad log, an unreliable swing fit, a swing equation the
    regressor cannot see)."""
    logs = load_campaign(manifest, prior, swings=True)
    swings = swing_part(prior, manifest, allow_outside=allow_outside, jobs=jobs)
    try:
        res = fit(prior, logs, cutoff=cutoff, rows=swings.rows if swings else None)
    except ValueError as e:
        raise LogError([f"{manifest}: {e}"]) from None
    return ArmCampaign(prior, logs, swings, res)
