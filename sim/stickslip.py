"""Dry friction with true stiction for the simulator's arm (a switching model, per joint).

Each joint with a Coulomb coefficient Cr > 0 is either *slipping* in a direction d = +-1,
with the kinetic friction -Cr d, or *stuck*: q_i' = 0 and q_i'' = 0, held by whatever
friction torque f_i that takes, as long as |f_i| <= Fs_i = stiction_ratio * Cr_i (the
static limit). Joints with Cr = 0 have no dry friction. The viscous Dv qd of the generated
model is kept as it is; its Cr sgn(qd) is replaced by this model.

The stuck joints' friction is the constraint force of the coupled arm (not a per-joint
guess): with A = I(q)^-1 and qdd0 the accelerations with the stuck joints' friction left
out, the stuck set S needs  A_SS f_S = -qdd0_S.  The modes are decided at the start of
every integration step (Simulator.run) and frozen over it (RK4 then integrates a smooth
right-hand side, and a stuck joint's rate stays exactly 0 in every stage):

* modes(): a joint at rest (rate exactly 0) is tried as stuck; if the holding torque of
  some stuck joint exceeds its static limit, the one furthest beyond it (|f_i| / Fs_i)
  breaks free and slips in the direction the load drives it (d = -sgn f_i); repeat;
* stops(): after the step, a slipping joint whose rate reached 0 or changed sign is set to
  rate 0 (at rest; the next modes() decides whether it sticks or slips back).

This is Karnopp's model with the stick force solved exactly for the coupled joints and the
stop event located to one integration step (the position error of that is below
|q_i'| dt, under 1e-7 rad at the experiments' steps). There is no velocity band, no
smoothing of the sign and no chattering of the friction torque at rest.
"""
from __future__ import annotations

import numpy as np


class StickSlip:
    """Per-joint stick/slip state of the true arm. arm: generated module (inertia,
    forward_dynamics_cartesian); Cr: its Coulomb coefficients (N*m); stiction_ratio >= 1."""

    def __init__(self, arm, Cr, stiction_ratio=1.0):
        if not (isinstance(stiction_ratio, (int, float)) and stiction_ratio >= 1.0):
            raise ValueError(f"stiction_ratio must be a number >= 1, got {stiction_ratio!r}")
        self.arm = arm
        self.n = arm.N_JOINTS
        self.Cr = [float(c) for c in Cr]
        self.Fs = [float(stiction_ratio) * c for c in self.Cr]
        self.dry = [c > 0.0 for c in self.Cr]
        self.dir = [0] * self.n         # 0: stuck, +1 / -1: slipping that way
        self.stuck = []                 # the stuck joints of this step
        self.breaks = 0                 # how many times a joint broke free (a statistic)

    def reset(self, qd):
        self.dir = [(1 if v > 0.0 else -1 if v < 0.0 else 0) if d else 0
                    for v, d in zip(qd, self.dry)]
        self.stuck = []
        self.breaks = 0

    # ------------------------------------------------------------------ dynamics
    def _free(self, q, qd, tau, F):
        """Accelerations with the slipping joints' kinetic friction and no stuck-joint
        friction (the generated model's Cr sgn(qd) taken out)."""
        n = self.n
        t = list(tau)
        for i in range(n):
            if self.dry[i]:
                s = 1.0 if qd[i] > 0.0 else -1.0 if qd[i] < 0.0 else 0.0
                t[i] += self.Cr[i] * (s - self.dir[i])    # model's +Cr sgn back, -Cr d
        return np.asarray(self.arm.forward_dynamics_cartesian(list(q), list(qd), t, list(F)),
                          dtype=float)

    def _hold(self, q, qdd0, S):
        """(A, f_S): the friction torques that keep the joints S at rest."""
        n = self.n
        A = np.linalg.inv(np.asarray(self.arm.inertia(list(q)), dtype=float).reshape(n, n))
        f = np.linalg.solve(A[np.ix_(S, S)], -qdd0[S])
        return A, f

    def qdd(self, q, qd, tau, F):
        """Joint accelerations in the current modes (a list)."""
        qdd0 = self._free(q, qd, tau, F)
        S = self.stuck
        if S:
            A, f = self._hold(q, qdd0, S)
            qdd0 = qdd0 + A[:, S] @ f
            qdd0[S] = 0.0
        return [float(x) for x in qdd0]

    def modes(self, q, qd, tau, F):
        """Decide stick or slip for this step (see the module doc). tau: the applied joint
        torque including any external joint torque; F: the environment force."""
        S = [i for i in range(self.n) if self.dry[i] and self.dir[i] == 0 and qd[i] == 0.0]
        for i in range(self.n):         # a joint at rest that is not tried as stuck
            if self.dry[i] and self.dir[i] == 0 and i not in S:
                self.dir[i] = 1 if qd[i] > 0.0 else -1
        while S:
            self.stuck = []
            qdd0 = self._free(q, qd, tau, F)
            _, f = self._hold(q, qdd0, S)
            r = [abs(f[k]) / self.Fs[i] for k, i in enumerate(S)]
            k = int(np.argmax(r))
            if r[k] <= 1.0:
                break
            i = S.pop(k)
            self.dir[i] = -1 if f[k] > 0.0 else 1
            self.breaks += 1
        self.stuck = S

    def stops(self, qd):
        """After a step: a slipping joint whose rate reached 0 or reversed is at rest."""
        out = list(qd)
        for i in range(self.n):
            d = self.dir[i]
            if d and self.dry[i] and out[i] * d <= 0.0:
                out[i] = 0.0
                self.dir[i] = 0
        for i in self.stuck:
            out[i] = 0.0
        return out
