"""The experiment registry entry: what the driver needs to know of one experiment.

Each ``sim/exp_*.py`` declares ``EXPERIMENT = Experiment(...)`` beside its function; the
driver (``sim.experiments``) lists them and ``sim.runner`` runs them. This module is a leaf:
it imports nothing of the package, so declaring an experiment creates no import cycle.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable


@dataclass(frozen=True)
class Experiment:
    """One experiment of ``python -m sim.experiments``.

    id:        the short id of ``--only`` ("1", "5", "1m", ...)
    name:      the results key's name part; the key is ``f"{id}_{name}"``
    run:       ``run(out_dir, fast=..., **options) -> dict`` (numbers, ``pass`` checks, figure)
    options:   which driver options ``run`` takes, of ``"mismatch_pct"``, ``"workers"`` and
               ``"animate"``
    gate:      its ``pass`` checks count toward the run's ``all_pass``
    full_only: only in the full run (no ``--fast``, ``--only`` or ``--mismatch``): variants
    subdir:    sub-folder of the output folder for its figures ("" = the folder itself)
    title:     the log line's description
    """
    id: str
    name: str
    run: Callable
    options: tuple = ()
    gate: bool = True
    full_only: bool = False
    subdir: str = ""
    title: str = ""

    @property
    def key(self) -> str:
        return f"{self.id}_{self.name}"
