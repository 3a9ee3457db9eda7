"""Simulated MIT-mode drives on a python-can bus: the other end of runtime.mit_can.MitCanDriver.

    import can
    from sim.mit_drive import SimulatedDrives
    host = can.Bus(interface="virtual", channel="arm", preserve_timestamps=True)
    drives = SimulatedDrives(can.Bus(interface="virtual", channel="arm"), plant, ids=[1, 2, 3])
    with drives:                               # a thread answering every command
        ...  MitCanDriver(host, joints, clock=clock) ...

`plant` is a simulated arm with ``advance_to(t)``, ``q``, ``qd`` and ``write(tau)``
(runtime.fake_hardware.SimulatedArm, sim.mujoco_plant.MujocoPlant). Like the firmware, a drive
in motor mode answers every command frame: it advances the plant to the command's time stamp
(the host driver stamps each frame with its clock; the virtual bus keeps it with
``preserve_timestamps=True``, so the run is deterministic whatever the thread timing), applies
the commanded torque tau = kp (p - p_meas) + kd (v - v_meas) + t_ff (clamped to its range) and
replies with its position, velocity and torque, quantized by the protocol. Outside motor mode
it applies no torque and does not answer commands.

Faults to inject: ``drop(k)`` (the replies to these command numbers are lost; one counter per
drive), ``silent_after`` (the drive stops answering after that many commands), ``error_after``
(then replies with an error code, CubeMars 8-byte replies), ``reply_bytes`` (6 or 8).

Without a thread, :class:`SteppedBus` wraps the host's bus so that each receive first lets the
drives answer everything sent so far: single-threaded and deterministic in wall time too (a
lost reply costs no waiting), for tests.
"""
from __future__ import annotations

import threading

import can

from runtime.mit_protocol import (ENTER_MOTOR_MODE, EXIT_MOTOR_MODE, MINI_CHEETAH, SET_ZERO,
                                  pack_reply, unpack_command)


class SimulatedDrives:
    """One simulated drive per plant joint, ids[i] on joint i, all on one bus."""

    def __init__(self, bus, plant, ids, limits=MINI_CHEETAH, host_id=0, reply_bytes=6,
                 drop=(), silent_after=None, error_after=None, error_code=2):
        self.bus = bus
        self.plant = plant
        self.ids = list(ids)
        self.index = {d: i for i, d in enumerate(self.ids)}
        self.lim = limits if isinstance(limits, (list, tuple)) else [limits] * len(self.ids)
        self.host_id = host_id
        self.reply_bytes = int(reply_bytes)
        self.drop = {int(k) for k in drop}
        self.silent_after = silent_after
        self.error_after = error_after
        self.error_code = int(error_code)
        n = len(self.ids)
        self.motor_mode = [False] * n
        self.zero = [0.0] * n                  # the position set as zero (SET_ZERO)
        self.commands = [0] * n                # command frames received per drive
        self.tau = [0.0] * n
        self.applied = [[] for _ in range(n)]  # the torque each command frame set, per drive
        self.replies = 0
        self._stop = threading.Event()
        self._thread = None
        self.errors = []                       # exceptions in the thread (a test checks none)

    # the drive's side -------------------------------------------------------------------
    def handle(self, msg) -> None:
        """Process one frame from the host."""
        i = self.index.get(msg.arbitration_id)
        if i is None or msg.is_error_frame or msg.is_remote_frame:
            return
        data = bytes(msg.data)
        if data == ENTER_MOTOR_MODE:
            self.motor_mode[i] = True
            return
        if data == EXIT_MOTOR_MODE:
            self.motor_mode[i] = False
            self._apply(i, 0.0, msg.timestamp)
            return
        if data == SET_ZERO:
            self.zero[i] = self.plant.q[i]
            return
        if not self.motor_mode[i] or len(data) != 8:
            return
        k = self.commands[i]
        self.commands[i] += 1
        lim = self.lim[i]
        p_des, v_des, kp, kd, t_ff = unpack_command(data, lim)
        self.plant.advance_to(msg.timestamp)
        p, v = self.plant.q[i] - self.zero[i], self.plant.qd[i]
        t = kp * (p_des - p) + kd * (v_des - v) + t_ff
        t = min(max(t, lim.t_min), lim.t_max)
        self._apply(i, t, None)
        self.applied[i].append(t)
        if self.silent_after is not None and k >= self.silent_after:
            return
        if k in self.drop:
            return
        err = self.error_code if self.error_after is not None and k >= self.error_after else 0
        # an error code needs CubeMars' 8-byte reply
        extra = {"temperature": 30, "error": err} if (self.reply_bytes == 8 or err) else {}
        reply = pack_reply(self.ids[i], p, v, t, lim, **extra)
        self.bus.send(can.Message(arbitration_id=self.host_id, data=reply, is_extended_id=False))
        self.replies += 1

    def _apply(self, i, t, when):
        if when is not None:
            self.plant.advance_to(when)
        self.tau[i] = t
        self.plant.write(self.tau)

    def serve_pending(self) -> None:
        """Process every frame waiting on the drives' bus (the stepped responder)."""
        while (msg := self.bus.recv(timeout=0.0)) is not None:
            self.handle(msg)

    # the thread ---------------------------------------------------------------------------
    def _run(self):
        try:
            while not self._stop.is_set():
                msg = self.bus.recv(timeout=0.01)
                if msg is not None:
                    self.handle(msg)
            while (msg := self.bus.recv(timeout=0.0)) is not None:    # what was sent before stop
                self.handle(msg)
        except Exception as e:                 # noqa: BLE001  (reported to the test)
            self.errors.append(e)

    def start(self):
        self._thread = threading.Thread(target=self._run, name="simulated-mit-drives", daemon=True)
        self._thread.start()
        return self

    def stop(self):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
        return False


class SteppedBus:
    """The host's bus with the drives stepped in: recv() serves the drives' pending frames,
    then returns a waiting frame or None at once (nothing else can arrive)."""

    def __init__(self, bus, drives: SimulatedDrives):
        self.bus, self.drives = bus, drives

    def send(self, msg, timeout=None):
        self.bus.send(msg, timeout=timeout)

    def recv(self, timeout=None):
        self.drives.serve_pending()
        return self.bus.recv(timeout=0.0)

    def shutdown(self):
        self.bus.shutdown()
