"""Reference trajectories X0(t) with first and second derivatives (pure Python).

A trajectory is any object with ``evaluate(t, X0, Xd0, Xdd0)`` that fills the three
preallocated lists in place (task coordinates of the controller's space: cartesian
[x, y, z] in m, or cylindrical [r, phi, z] in m, rad, m). ``Callable(fn)`` wraps a
function ``fn(t) -> (X0, Xd0, Xdd0)`` (that one allocates; fine for scripts).
"""
from __future__ import annotations

import math

from .errors import RuntimeConfigError
from .linalg import as_vector


def _vec(name, v, n=3):
    return as_vector(name, v, n)


class Constant:
    """X0(t) = X, zero derivatives (set-point regulation, compliance control)."""

    def __init__(self, X):
        self.X = _vec("X", X)

    def evaluate(self, t, X0, Xd0, Xdd0):
        X = self.X                 # unrolled: this runs every control step
        X0[0] = X[0]
        X0[1] = X[1]
        X0[2] = X[2]
        Xd0[0] = Xd0[1] = Xd0[2] = Xdd0[0] = Xdd0[1] = Xdd0[2] = 0.0


class MinimumJerk:
    """Minimum-jerk move from `start` to `end` over [t0, t0 + duration], constant outside."""

    def __init__(self, start, end, duration, t0=0.0):
        self.start = _vec("start", start)
        self.end = _vec("end", end)
        if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
            raise RuntimeConfigError(f"duration must be positive, got {duration!r}")
        self.duration = float(duration)
        self.t0 = float(t0)

    def evaluate(self, t, X0, Xd0, Xdd0):
        D = self.duration
        s = (t - self.t0) / D
        if s <= 0.0:
            p, v, a = 0.0, 0.0, 0.0
        elif s >= 1.0:
            p, v, a = 1.0, 0.0, 0.0
        else:
            s2 = s * s
            p = s2 * s * (10.0 - 15.0 * s + 6.0 * s2)
            v = s2 * (30.0 - 60.0 * s + 30.0 * s2) / D
            a = s * (60.0 - 180.0 * s + 120.0 * s2) / (D * D)
        X, Y = self.start, self.end   # unrolled (every control step); the same arithmetic
        x = X[0]
        d = Y[0] - x
        X0[0] = x + d * p
        Xd0[0] = d * v
        Xdd0[0] = d * a
        x = X[1]
        d = Y[1] - x
        X0[1] = x + d * p
        Xd0[1] = d * v
        Xdd0[1] = d * a
        x = X[2]
        d = Y[2] - x
        X0[2] = x + d * p
        Xd0[2] = d * v
        Xdd0[2] = d * a


class Sine:
    """X0(t) = center + amplitude * sin(2 pi f t + phase), per axis."""

    def __init__(self, center, amplitude, frequency, phase=(0.0, 0.0, 0.0)):
        self.center = _vec("center", center)
        self.amplitude = _vec("amplitude", amplitude)
        self.w = [2.0 * math.pi * f for f in _vec("frequency", frequency)]
        self.phase = _vec("phase", phase)

    def evaluate(self, t, X0, Xd0, Xdd0):
        for i in range(3):
            w = self.w[i]
            arg = w * t + self.phase[i]
            s = math.sin(arg)
            A = self.amplitude[i]
            X0[i] = self.center[i] + A * s
            Xd0[i] = A * w * math.cos(arg)
            Xdd0[i] = -A * w * w * s


class Callable:
    """Wrap fn(t) -> (X0, Xd0, Xdd0)."""

    def __init__(self, fn):
        if not callable(fn):
            raise RuntimeConfigError("Callable trajectory needs a function fn(t) -> (X0, Xd0, Xdd0)")
        self.fn = fn

    def evaluate(self, t, X0, Xd0, Xdd0):
        a, b, c = self.fn(t)
        for i in range(3):
            X0[i] = a[i]
            Xd0[i] = b[i]
            Xdd0[i] = c[i]
