"""A python-can driver for position-reporting drives in "MIT mode" (Mini Cheetah / CubeMars AK):
runtime.loop's hardware interface over a CAN bus.

    import can
    from runtime.mit_can import MitCanDriver, MitJoint
    from runtime.mit_protocol import Limits
    bus = can.Bus(interface="socketcan", channel="can0", bitrate=1_000_000)
    ak = Limits(v_min=-50, v_max=50, t_min=-25, t_max=25)        # from the drive's manual
    drv = MitCanDriver(bus, [MitJoint(1, ak), MitJoint(2, ak), MitJoint(3, ak, sign=-1)])
    ctrl = ImpedanceController(arm, estimator="difference", counts_per_rev=drv.counts_per_rev, ...)
    with drv:                                  # enter motor mode ... zero torque, exit motor mode
        LoopRunner(ctrl, drv).run(duration=10.0)

This is the one module of the runtime that imports python-can (the optional `can` extra); the
controller and the loop do not.

Each period the loop calls ``read`` then ``write``:

* ``write(tau)`` sends one command frame per joint with kp = kd = 0 and t_ff = sign * tau
  (the drive is a torque amplifier; the protocol clamps t_ff to the drive's range, counted in
  ``clipped``);
* every command is answered by a reply (position, velocity, torque); ``read`` waits for the
  replies to the last write (at most ``timeout`` s) and turns each position into the
  controller's input: a cumulative count on a virtual encoder of ``counts_per_rev`` counts
  (2^20 by default: far finer than the drive's 16-bit position, so the drive's own resolution,
  (p_max - p_min) / 65535 rad, is what the controller sees), the sample time from ``clock``,
  and an "edge" stamp at that time whenever the count changes. There is no edge timing on a
  bus: use the ``"difference"`` estimator (docs/hardware.md). The positions are those of the
  drive when it took the last command, about one period before the read.

Faults. A reply missing at a read (lost frame) holds that joint's last position (counted in
``lost``); ``max_missed`` (default 2) missed replies in a row from one drive raise
:class:`DriveTimeout`; a reply with an error code (CubeMars' 8-byte reply), a bus error on
send or a torque that is not a number raise :class:`DriveFault`. Before raising, the driver
sends every drive a zero-torque command and then "exit motor mode" (``safe_off``: the drive
applies no torque at all; the protocol's zero command alone is half a torque LSB off zero);
runtime.loop.LoopRunner then latches FAULT_LOOP_EXCEPTION and writes zero torque once more
(ignored by drives out of motor mode). Frames that are not replies of our drives (other ids, wrong
length, error frames) are ignored and counted in ``ignored``. A drive that loses the host
stops only by its own CAN timeout: enable it in the drive's firmware.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import can

from .mit_protocol import (ENTER_MOTOR_MODE, EXIT_MOTOR_MODE, MINI_CHEETAH, SET_ZERO, Limits,
                           ProtocolError, pack_command, unpack_reply_raw)

TWO_PI = 2.0 * math.pi


class DriveError(RuntimeError):
    """A drive or bus failure; the driver has sent zero torque."""


class DriveTimeout(DriveError):
    """A drive stopped answering."""


class DriveFault(DriveError):
    """A drive reported an error, or the bus refused a frame."""


@dataclass(frozen=True)
class MitJoint:
    """One joint's drive: CAN id, scaling limits, direction and zero: q = sign * p + offset
    (rad; p the drive's position), tau_drive = sign * tau."""
    can_id: int
    limits: Limits = MINI_CHEETAH
    sign: int = 1
    offset: float = 0.0
    name: str = ""

    def __post_init__(self):
        if not (isinstance(self.can_id, int) and 0 < self.can_id < 0x800):
            raise ValueError(f"MIT joint: can_id must be an 11-bit id 1..2047, got {self.can_id!r}")
        if self.sign not in (1, -1):
            raise ValueError(f"MIT joint {self.can_id}: sign must be +1 or -1, got {self.sign!r}")


class MitCanDriver:
    """runtime.loop.HardwareInterface for MIT-mode drives on a python-can bus.

    bus: a can.BusABC. joints: MitJoint per controller joint, in order. host_id: the CAN id
    the drives answer on (0 for the Mini Cheetah and CubeMars firmware; None accepts any).
    timeout: s to wait at a read for the replies (default 0.5 ms; a reply takes ~0.13 ms per
    frame at 1 Mbit/s). max_missed: replies in a row a drive may miss. clock: the loop's clock.
    """

    def __init__(self, bus, joints, *, counts_per_rev=1 << 20, host_id=0, timeout=5e-4,
                 max_missed=2, clock=None, f_clock=1e6, send_timeout=1e-3):
        self.bus = bus
        self.joints = tuple(joints)
        ids = [j.can_id for j in self.joints]
        if len(set(ids)) != len(ids):
            raise ValueError(f"MIT joints: CAN ids must differ, got {ids}")
        self.n = len(self.joints)
        self.counts_per_rev = [int(counts_per_rev)] * self.n
        self.apc = TWO_PI / int(counts_per_rev)
        self.host_id = host_id
        self.timeout = float(timeout)
        self.max_missed = int(max_missed)
        self.clock = time.perf_counter if clock is None else clock
        self.f_clock = float(f_clock)
        self.send_timeout = send_timeout
        self._index = {j.can_id: i for i, j in enumerate(self.joints)}
        self._raw = [None] * self.n           # last raw 16-bit position per joint
        self._cum = [0] * self.n              # unwrapped position, LSBs
        self._count = [None] * self.n         # latest position as a count
        self._shown = [None] * self.n         # the count given to the controller last
        self._edge = [-1] * self.n
        self._prev_edge = [-1] * self.n
        self._awaiting = [False] * self.n
        self.missed = [0] * self.n            # consecutive missed replies
        self.lost = 0                         # replies missing at a read, in all
        self.ignored = 0                      # frames that were not replies of our drives
        self.clipped = 0                      # torques clamped to a drive's range
        self.velocity = [0.0] * self.n        # the drives' own reported velocity, rad/s
        self.torque = [0.0] * self.n          # ... and torque, N*m
        self.started = False

    # lifecycle -------------------------------------------------------------------------
    def start(self, zero=False, timeout=0.1):
        """Enter motor mode on every drive (optionally set the present position as zero
        first), send zero torque and wait for every drive's reply (DriveTimeout names the
        silent ones)."""
        for j in self.joints:
            if zero:
                self._send(j.can_id, SET_ZERO)
            self._send(j.can_id, ENTER_MOTOR_MODE)
        self._drain()
        self.write([0.0] * self.n)
        deadline = time.perf_counter() + timeout
        while any(self._awaiting) and time.perf_counter() < deadline:
            self._receive(deadline)
        silent = [self._label(i) for i in range(self.n) if self._awaiting[i]]
        if silent:
            self.safe_off()
            raise DriveTimeout(f"no reply from {', '.join(silent)} within {timeout * 1e3:.0f} ms "
                               "of entering motor mode (wiring, bitrate, CAN id, host id?)")
        self.started = True

    def stop(self):
        """Zero torque, then exit motor mode on every drive (errors are ignored: best effort)."""
        self.safe_off()

    def safe_off(self):
        """Best effort on every drive: a zero-torque command, then exit motor mode (the drive
        then applies no torque at all and ignores commands until start()). Every fault path
        calls it before raising. Send errors are ignored."""
        self.zero_torque()
        for j in self.joints:
            try:
                self._send(j.can_id, EXIT_MOTOR_MODE)
            except DriveError:
                pass
        self.started = False

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()
        return False

    # hardware interface ------------------------------------------------------------------
    def read(self, reading):
        """Wait for the replies to the last write and fill `reading` (runtime.loop)."""
        deadline = time.perf_counter() + self.timeout
        while any(self._awaiting):
            if not self._receive(deadline):
                break
        self._drain()                       # late replies to older commands: newest wins
        for i in range(self.n):
            if self._awaiting[i]:
                self._awaiting[i] = False
                self.missed[i] += 1
                self.lost += 1
                if self.missed[i] > self.max_missed or self._count[i] is None:
                    self.safe_off()
                    raise DriveTimeout(f"{self._label(i)} missed {self.missed[i]} replies in a row "
                                       f"(max_missed = {self.max_missed}); zero torque sent")
        t = float(self.clock())
        now = math.floor(t * self.f_clock + 1e-9)
        reading.t = t
        reading.now_ticks = now
        for i in range(self.n):
            c = self._count[i]
            if c is None:
                self.safe_off()
                raise DriveTimeout(f"{self._label(i)} has not reported a position yet; call start()")
            if self._shown[i] is not None and c != self._shown[i]:
                self._prev_edge[i], self._edge[i] = self._edge[i], now
            self._shown[i] = c
            reading.counts[i] = c
            reading.edge_ticks[i] = self._edge[i]
            reading.prev_edge_ticks[i] = self._prev_edge[i]

    def write(self, tau):
        """Send tau (N*m per joint) as kp = kd = 0 torque commands."""
        for i, j in enumerate(self.joints):
            t = float(tau[i])
            if not math.isfinite(t):
                self.safe_off()
                raise DriveFault(f"{self._label(i)}: torque {t!r} is not a number; zero torque sent")
            t *= j.sign
            lim = j.limits
            if t < lim.t_min or t > lim.t_max:
                self.clipped += 1
            self._send(j.can_id, pack_command(0.0, 0.0, 0.0, 0.0, t, lim))
            self._awaiting[i] = True

    def zero_torque(self):
        """Best effort: a zero-torque command (kp = kd = t_ff = 0) to every drive (send errors
        ignored). The frame's t_ff = 0 is the 12-bit code int(2047.5) = 2047, which the drive
        decodes as -half a torque LSB (-0.0044 N*m on the Mini Cheetah's +-18 N*m): only
        exiting motor mode (safe_off) is exactly zero."""
        for j in self.joints:
            try:
                self._send(j.can_id, pack_command(0.0, 0.0, 0.0, 0.0, 0.0, j.limits))
            except DriveError:
                pass

    # internals ---------------------------------------------------------------------------
    def _label(self, i):
        j = self.joints[i]
        return f"joint {i}{' (' + j.name + ')' if j.name else ''}, CAN id {j.can_id}"

    def _send(self, can_id, data):
        msg = can.Message(arbitration_id=can_id, data=data, is_extended_id=False,
                          timestamp=float(self.clock()))
        try:
            self.bus.send(msg, timeout=self.send_timeout)
        except can.CanError as e:
            raise DriveFault(f"CAN id {can_id}: the bus refused a frame: {e}") from e

    def _receive(self, deadline) -> bool:
        """Take one frame (waiting until `deadline`, perf_counter s); False on timeout."""
        left = deadline - time.perf_counter()
        msg = self.bus.recv(timeout=max(left, 0.0))
        if msg is None:
            return False
        self._take(msg)
        return True

    def _drain(self):
        while True:
            msg = self.bus.recv(timeout=0.0)
            if msg is None:
                return
            self._take(msg)

    def _take(self, msg):
        if msg.is_error_frame or msg.is_remote_frame or \
                (self.host_id is not None and msg.arbitration_id != self.host_id):
            self.ignored += 1
            return
        try:
            did, p_int, v_int, t_int, err = unpack_reply_raw(msg.data)
        except ProtocolError:
            self.ignored += 1
            return
        i = self._index.get(did)
        if i is None:
            self.ignored += 1
            return
        if err:
            self.safe_off()
            raise DriveFault(f"{self._label(i)} reports error code {err}; zero torque sent")
        j = self.joints[i]
        lim = j.limits
        if self._raw[i] is None:
            self._cum[i] = p_int
        else:
            self._cum[i] += ((p_int - self._raw[i] + 32768) & 0xFFFF) - 32768
        self._raw[i] = p_int
        p = lim.p_min + self._cum[i] * lim.p_lsb
        q = j.sign * p + j.offset
        self._count[i] = math.floor(q / self.apc + 0.5)
        self.velocity[i] = j.sign * (v_int * (lim.v_max - lim.v_min) / 4095.0 + lim.v_min)
        self.torque[i] = j.sign * (t_int * lim.t_lsb + lim.t_min)
        self._awaiting[i] = False
        self.missed[i] = 0
