"""Torque safety of the control step: the fault latch (zero torque until reset()) and the
saturation / rate limit every torque passes.

`FaultLatch` is a mixin of runtime.controller.ImpedanceController (and so of the pose and C
engines); it reads `n`, `model`, the output lists `tau`, `Fe` and the step's own `_tau`,
`_tau_cmd`, `_Fe`, `_zero_n`, `_zero_3`. While a fault is latched the output torque is 0 on
every joint (the documented safe value for a direct-drive arm: free, no stored energy in the
controller) and the force estimate is 0.
"""
from __future__ import annotations

from .faults import FAULT_EXTERNAL, fault_message


def limit_torque(cmd, tau, lims, dmax, n):
    """Saturate cmd at +-lims, then limit its change from tau to +-dmax, into tau (N*m):
    (saturated bits, rate-limited bits, the first joint whose command is not finite or -1;
    tau is then written up to that joint only)."""
    sat = 0
    rl = 0
    for i in range(n):
        x = cmd[i]
        if x - x != 0.0:
            return sat, rl, i
        lim = lims[i]
        if x > lim:
            x = lim
            sat |= 1 << i
        elif x < -lim:
            x = -lim
            sat |= 1 << i
        p = tau[i]
        d = x - p
        if d > dmax:
            x = p + dmax
            rl |= 1 << i
        elif d < -dmax:
            x = p - dmax
            rl |= 1 << i
        tau[i] = x
    return sat, rl, -1


class FaultLatch:
    """trip(), fault_message and the zeroed outputs of a latched fault."""

    @property
    def fault_message(self) -> str:
        msg = self._fault_text if self._fault_text and self.fault else fault_message(self.fault)
        if self.fault_joint >= 0:
            msg += f" (joint {self.fault_joint}: {self.model.JOINT_NAMES[self.fault_joint]})"
        if self.fault_detail:
            msg += f": {self.fault_detail}"
        return msg

    def trip(self, code=FAULT_EXTERNAL, joint=-1, detail=None):
        """Latch a fault: zero torque until reset(). A code that is not a positive int
        (0 in particular) latches FAULT_EXTERNAL: trip() never clears a fault. `detail`
        (a string) is appended to fault_message."""
        if type(code) is not int or code <= 0:
            code = FAULT_EXTERNAL
        self.fault = code
        self._applied = False
        self._tau_primed = False
        self.saturated = 0
        self.rate_limited = 0
        self.fault_joint = joint
        self.fault_detail = "" if detail is None else str(detail)
        self._fault_text = None
        for i in range(self.n):
            self._tau[i] = 0.0
            self._tau_cmd[i] = 0.0
        for i in range(3):
            self._Fe[i] = 0.0
        self._zero_out()


    def _zero_out(self):
        """Zeros into the returned lists, whatever the caller did to them."""
        self.tau[:] = self._zero_n
        self.Fe[:] = self._zero_3

    def _trip_text(self, code, text, detail):
        """Latch `code` with a fault_message that names what failed (`text`)."""
        self.trip(code, -1, detail)
        self._fault_text = text

