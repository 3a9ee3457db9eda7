"""Holding brakes at start-up, as real arms have them, for the simulator (Simulator(brakes=)).

Geared arms carry spring-applied holding brakes on their joints (UR, Franka, KUKA): with the
drives off the brakes hold the arm. At start-up the control loop
runs with the brakes still closed, its torque comes up to the holding torque (gravity),
and only then do the brakes open (UR: "brake release" after the drives are powered; Franka:
the joints are unlocked before the torque loop takes over). The arm therefore never falls
while a rate-limited torque ramps up from zero, which is what a simulation that starts the
loop on a free arm shows in its first fraction of a second.

Brakes model that sequence: from t = 0 every joint is locked (q fixed, qd = qdd = 0; the
controller reads the resting encoders and its torque goes to the brakes). The brakes open at
the first control instant t >= min_time at which the commanded torque has stayed within
`tol` N*m (on every joint) over the last `settle_steps` control periods -- the controller
has reached its holding torque -- or at max_time if it never settles (then `settled` is
False). With the one-sample compute delay the torque acting on the arm at release is the
settled command. `residual` is the torque the brakes were carrying at the release, per joint
(the arm's rest torque I(q) qdd_free with qdd_free its free acceleration under the applied
torque; dry friction not counted): the step the release hands over to the controller,
about 0 for a controller that holds gravity.
"""
from __future__ import annotations

import math


class Brakes:
    """Start-up holding brakes: released once the commanded torque has settled."""

    def __init__(self, settle_steps=10, tol=1e-3, min_time=0.02, max_time=1.0):
        if not (isinstance(settle_steps, int) and settle_steps >= 1):
            raise ValueError(f"Brakes: settle_steps must be an integer >= 1, got {settle_steps!r}")
        for name, v in (("tol", tol), ("min_time", min_time), ("max_time", max_time)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"Brakes: {name} must be a finite number >= 0, got {v!r}")
        if max_time < min_time:
            raise ValueError(f"Brakes: max_time {max_time!r} is below min_time {min_time!r}")
        self.settle_steps = settle_steps
        self.tol = float(tol)
        self.min_time = float(min_time)
        self.max_time = float(max_time)
        self.reset()

    def reset(self):
        self.engaged = True
        self.release_time = None        # s, the control instant the brakes opened
        self.settled = False            # the release came from a settled torque (not max_time)
        self.residual = None            # N*m per joint, the torque the brakes held at release
        self._last = None
        self._calm = 0

    def update(self, t, cmd):
        """One control instant t with the new command `cmd`; True while the brakes stay
        closed over the period that follows."""
        if not self.engaged:
            return False
        if self._last is not None and all(abs(a - b) <= self.tol for a, b in zip(cmd, self._last)):
            self._calm += 1
        else:
            self._calm = 0
        self._last = list(cmd)
        if t >= self.min_time and self._calm >= self.settle_steps:
            self.settled = True
        elif t < self.max_time:
            return True
        self.engaged = False
        self.release_time = float(t)
        return False

    def held_torque(self, arm, q, tau, F):
        """The torque the locked joints carry (I(q) qdd_free, N*m): what they would need
        to stay at rest with no brake under the applied torque tau and the force F."""
        n = arm.N_JOINTS
        qdd = arm.forward_dynamics_cartesian(list(q), [0.0] * n, list(tau), list(F))
        I = arm.inertia(list(q))
        return [-sum(I[n * i + j] * qdd[j] for j in range(n)) for i in range(n)]
