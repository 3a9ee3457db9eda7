"""Progress lines for long simulations and experiments, quiet on request.

A run that lasts longer than `every` seconds of wall time (default 3 s,
``TACHI_PROGRESS_S``) prints one line to stderr every `every` seconds:

    sim: tachi_dd3 1.80 / 3.00 s simulated (60 %), 3.0 s elapsed, about 2 s left

Short runs print nothing. The lines are rate-limited per process, so many short
simulations in a row (a sweep) give one line every few seconds, not one each.
``TACHI_QUIET=1`` in the environment (``--quiet`` of the experiments' command line sets it,
so worker processes inherit it) or `set_quiet(True)` silences them. Standard library only.
"""
from __future__ import annotations

import os
import sys
import time

QUIET_ENV = "TACHI_QUIET"
EVERY_ENV = "TACHI_PROGRESS_S"
_state = {"last": None}


def quiet() -> bool:
    return os.environ.get(QUIET_ENV, "") not in ("", "0")


def set_quiet(on: bool = True) -> None:
    """Silence (or restore) progress lines here and in processes started later."""
    if on:
        os.environ[QUIET_ENV] = "1"
    else:
        os.environ.pop(QUIET_ENV, None)


def interval() -> float:
    try:
        return max(0.01, float(os.environ.get(EVERY_ENV, "3")))
    except ValueError:
        return 3.0


class Progress:
    """`p(done)` reports `done` of `total` (in `unit`) at most once every `every` seconds.

    label: what runs (e.g. "sim: tachi_dd3"); stream: default sys.stderr. Does nothing when
    quiet() was true at construction."""

    def __init__(self, label, total, unit="s simulated", every=None, stream=None):
        self.label, self.total, self.unit = label, float(total), unit
        self.every = interval() if every is None else float(every)
        self.stream = stream
        self.enabled = not quiet()
        self.t0 = time.monotonic()
        if _state["last"] is None or self.t0 - _state["last"] > self.every:
            _state["last"] = self.t0        # the first line comes `every` s after the start
        self.lines = 0

    def __call__(self, done):
        if not self.enabled:
            return
        now = time.monotonic()
        if now - _state["last"] < self.every:
            return
        _state["last"] = now
        self.lines += 1
        el = now - self.t0
        frac = done / self.total if self.total > 0 else 0.0
        left = f", about {el * (1 - frac) / frac:.0f} s left" if 0 < frac < 1 else ""
        print(f"{self.label} {done:.2f} / {self.total:.2f} {self.unit} ({100 * frac:.0f} %), "
              f"{el:.1f} s elapsed{left}", file=self.stream or sys.stderr, flush=True)
