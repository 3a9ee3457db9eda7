"""Contact detection on the sensorless force estimate, per task axis (both modes use it:
eq. 8 with the unified strategy, runtime/unified.py, and eq. 29's error zeroing).

A threshold with hysteresis: contact starts when |Fe_i| > ``contact_on`` has held for
``onset_time`` seconds (a Coulomb-friction sign flip at a slow joint gives spikes of the
estimate of a few N lasting a sample or two) and ends when |Fe_i| < ``contact_off``
(< contact_on) has held for ``release_time`` seconds. Times are rounded up to samples. The
controller owns it and updates it before the unified strategy.
Standard library only (control path); the C step core has the same state and operations
(runtime/c/step_core.c, the 3-D step).
"""
from __future__ import annotations

import math


class ContactDetector:
    """Per-axis contact from |Fe_i| with hysteresis and a release time (see module doc).

    update(Fe) returns a bit mask of events: bit i: axis i started contact (``started``) or
    ended it (``released``); ``contact[i]`` is the state."""

    def __init__(self, period, contact_on, contact_off, onset_time, release_time, n=3):
        self.n = n
        self.on = float(contact_on)
        self.off = float(contact_off)
        self.onset_steps = max(1, int(math.ceil(onset_time / period - 1e-9)))
        self.release_steps = max(1, int(math.ceil(release_time / period - 1e-9)))
        self.contact = [False] * n
        self._above = [0] * n
        self._below = [0] * n
        self.started = 0
        self.released = 0

    def reset(self):
        for i in range(self.n):
            self.contact[i] = False
            self._above[i] = self._below[i] = 0
        self.started = self.released = 0

    def update(self, Fe):
        started = released = 0
        for i in range(self.n):
            f = Fe[i] if Fe[i] >= 0.0 else -Fe[i]
            if not self.contact[i]:
                if f > self.on:
                    self._above[i] += 1
                    if self._above[i] >= self.onset_steps:
                        self.contact[i] = True
                        self._above[i] = self._below[i] = 0
                        started |= 1 << i
                else:
                    self._above[i] = 0
            elif f < self.off:
                self._below[i] += 1
                if self._below[i] >= self.release_steps:
                    self.contact[i] = False
                    self._above[i] = self._below[i] = 0
                    released |= 1 << i
            else:
                self._below[i] = 0
        self.started = started
        self.released = released
        return started | released
