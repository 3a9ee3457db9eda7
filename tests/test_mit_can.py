"""The MIT-mode CAN driver (runtime.mit_can) end to end on python-can's virtual bus, with
simulated drives (sim.mit_drive) moving the default arm on the other end.

* Packing and scaling: the frames of the firmware's formulas (a hand-computed zero command,
  the special frames), round trips within one LSB, clamping, bad lengths refused.
* The runtime controller holds the arm through the bus with the difference estimator; the
  torque reaches the drives to one torque LSB.
* Faults: lost replies are held and counted, a drive that stops answering raises DriveTimeout
  after max_missed replies and every drive ends at zero torque, an error code raises
  DriveFault (zero torque), a bus that refuses frames and a NaN torque too; a drive missing
  at start is named.
* Only runtime/mit_can.py imports python-can.
"""
from __future__ import annotations

import ast
import math
from pathlib import Path

import can
import pytest

from runtime.controller import ImpedanceController
from runtime.fake_hardware import SimulatedArm
from runtime.faults import FAULT_LOOP_EXCEPTION
from runtime.loop import EncoderReading, LoopRunner, VirtualClock
from runtime.mit_can import DriveFault, DriveTimeout, MitCanDriver, MitJoint
from runtime.mit_protocol import (ENTER_MOTOR_MODE, EXIT_MOTOR_MODE, MINI_CHEETAH, Limits, ProtocolError,
                                  pack_command, pack_reply, unpack_command, unpack_reply)
from runtime.model import load_generated
from sim.mit_drive import SimulatedDrives, SteppedBus
from sim.scenario import Q_GUESS, X_HOME
from sim.simulator import ik_cartesian

ROOT = Path(__file__).resolve().parent.parent
IDS = (1, 2, 3)
_channels = iter(range(10 ** 6))


def test_the_zero_command_frame_is_the_firmware_s():
    # p = 0: int(12.5 * 65535 / 25) = 32767; v, t = 0: int(2047.5) = 2047; kp = kd = 0
    assert pack_command(0, 0, 0, 0, 0) == bytes.fromhex("7fff7ff0000007ff")
    assert ENTER_MOTOR_MODE == bytes.fromhex("fffffffffffffffc")
    # full scale and clamping
    assert pack_command(99, 99, 999, 99, 99) == bytes.fromhex("ffffffffffffffff")
    assert pack_command(-99, -99, -1, -1, -99) == bytes(8)


def test_command_and_reply_round_trip_within_one_lsb():
    lim = Limits(v_min=-50, v_max=50, t_min=-25, t_max=25)
    for p, v, kp, kd, t in ((1.234, -3.2, 10.0, 0.5, 7.7), (-12.0, 49.0, 499.0, 4.9, -24.9)):
        got = unpack_command(pack_command(p, v, kp, kd, t, lim), lim)
        steps = (lim.p_lsb, 100 / 4095, 500 / 4095, 5 / 4095, lim.t_lsb)
        for a, b, s in zip(got, (p, v, kp, kd, t), steps):
            assert b - s <= a <= b + 1e-12                 # truncation: never above
        i, p2, v2, t2, err = unpack_reply(pack_reply(7, p, v, t, lim), lim)
        assert i == 7 and err == 0 and abs(p2 - p) <= lim.p_lsb and abs(t2 - t) <= lim.t_lsb
    assert unpack_reply(pack_reply(7, 0, 0, 0, error=3, temperature=40))[4] == 3
    with pytest.raises(ProtocolError):
        unpack_reply(b"\x01\x02\x03")
    with pytest.raises(ValueError):
        pack_command(math.nan, 0, 0, 0, 0)
    with pytest.raises(ValueError):
        Limits(t_min=5, t_max=-5)


def _rig(stepped=True, **drive_kw):
    """The default arm on simulated drives, the controller on the host side of a virtual bus;
    the drives answer in their own thread, or stepped by the host's receives (SteppedBus)."""
    arm = load_generated("tachi_dd3")
    ch = f"mit-test-{next(_channels)}"
    host = can.Bus(interface="virtual", channel=ch, preserve_timestamps=True)
    plant = SimulatedArm(arm, ik_cartesian(arm, X_HOME, Q_GUESS), period=0.0035)
    drives = SimulatedDrives(can.Bus(interface="virtual", channel=ch), plant, IDS, **drive_kw)
    clk = VirtualClock()
    if stepped:
        host = SteppedBus(host, drives)
        drives.start = drives.stop = lambda: None           # no thread
    # a generous wall-time timeout: in the threaded rig no reply is ever late on a loaded machine
    drv = MitCanDriver(host, [MitJoint(i, name=f"j{i}") for i in IDS], clock=clk, timeout=1.0)
    ctrl = ImpedanceController(arm, space="cartesian", M=1.0, K=[600.0, 600.0, 1000.0],
                               X_hold=list(X_HOME), estimator="difference",
                               counts_per_rev=drv.counts_per_rev, velocity_cutoff=70.0,
                               accel_cutoff=35.0)
    return arm, plant, drives, drv, ctrl, clk


def _close(drives, drv):
    drives.stop()
    drives.serve_pending()                                   # the stepped rig's last frames
    drv.bus.shutdown()
    drives.bus.shutdown()
    assert not drives.errors


def test_the_controller_holds_the_arm_through_the_bus():
    """With the drives in their own thread, as on a real bus."""
    arm, plant, drives, drv, ctrl, clk = _rig(stepped=False)
    worst = [0.0]
    taus = []

    def on_step(k, rd, tau, Fe):
        x = arm.fk_cartesian(plant.q)
        worst[0] = max(worst[0], max(abs(a - b) for a, b in zip(x, X_HOME)))
        taus.append(list(tau))
    try:
        drives.start()
        drv.start()
        stats = LoopRunner(ctrl, drv, clock=clk, on_step=on_step).run(steps=300)
        assert stats.faults == 0 and drv.lost == 0 and drv.ignored == 0
        drv.stop()
    finally:
        _close(drives, drv)
    assert worst[0] < 1e-3                                  # the tool holds its target
    assert max(abs(t) for t in taus[-1]) > 5.0              # carrying gravity
    # each step's torque reached the drives to one LSB (command 0 came from start())
    lsb = MINI_CHEETAH.t_lsb
    for i in range(3):
        got = drives.applied[i][1:301]
        assert len(got) == 300
        assert max(abs(g - tau[i]) for g, tau in zip(got, taus)) <= lsb
    assert all(t == 0.0 for t in drives.tau) and not any(drives.motor_mode)


def test_lost_replies_are_held_and_counted():
    arm, plant, drives, drv, ctrl, clk = _rig(drop=(40, 41, 90, 150))
    try:
        drives.start()
        drv.start()
        stats = LoopRunner(ctrl, drv, clock=clk).run(steps=200)
    finally:
        _close(drives, drv)
    assert stats.faults == 0
    assert drv.lost == 4 * 3                                  # every drive lost the same four
    x = arm.fk_cartesian(plant.q)
    assert max(abs(a - b) for a, b in zip(x, X_HOME)) < 1e-3


def test_a_drive_that_stops_answering_ends_at_zero_torque():
    arm, plant, drives, drv, ctrl, clk = _rig(silent_after=100)
    try:
        drives.start()
        drv.start()
        with pytest.raises(DriveTimeout, match=r"CAN id 1 missed 3 replies in a row"):
            LoopRunner(ctrl, drv, clock=clk).run(steps=200)
        assert ctrl.fault == FAULT_LOOP_EXCEPTION
        assert "DriveTimeout" in ctrl.fault_message
    finally:
        _close(drives, drv)
    # the drives still take frames: every one got zero torque and left motor mode
    assert drives.tau == [0.0, 0.0, 0.0] and not any(drives.motor_mode)


def test_a_drive_error_code_is_a_fault_with_zero_torque():
    arm, plant, drives, drv, ctrl, clk = _rig(error_after=20, reply_bytes=8)
    try:
        drives.start()
        drv.start()
        with pytest.raises(DriveFault, match="error code 2"):
            LoopRunner(ctrl, drv, clock=clk).run(steps=100)
        assert ctrl.fault == FAULT_LOOP_EXCEPTION
    finally:
        _close(drives, drv)
    assert drives.tau == [0.0, 0.0, 0.0] and not any(drives.motor_mode)


def test_a_missing_drive_is_named_at_start():
    ch = f"mit-test-{next(_channels)}"
    host = can.Bus(interface="virtual", channel=ch)
    drv = MitCanDriver(host, [MitJoint(5, name="elbow")], timeout=0.01)
    try:
        with pytest.raises(DriveTimeout, match=r"no reply from joint 0 \(elbow\), CAN id 5"):
            drv.start(timeout=0.02)
    finally:
        host.shutdown()


class _RefusingBus:
    def send(self, msg, timeout=None):
        raise can.CanOperationError("bus off")

    def recv(self, timeout=None):
        return None


def test_a_bus_that_refuses_frames_and_a_nan_torque_are_faults():
    drv = MitCanDriver(_RefusingBus(), [MitJoint(1), MitJoint(2)])
    with pytest.raises(DriveFault, match="refused a frame: bus off"):
        drv.write([0.0, 0.0])
    ch = f"mit-test-{next(_channels)}"
    host, other = (can.Bus(interface="virtual", channel=ch) for _ in range(2))
    try:
        drv = MitCanDriver(host, [MitJoint(1), MitJoint(2)])
        with pytest.raises(DriveFault, match="not a number"):
            drv.write([0.0, math.nan])
        # joint 0's command went out, then zero torque and exit motor mode to both drives
        frames = [other.recv(timeout=0.1) for _ in range(5)]
        assert [f.arbitration_id for f in frames] == [1, 1, 2, 1, 2]
        assert [bytes(f.data) for f in frames[1:]] == [pack_command(0, 0, 0, 0, 0)] * 2 + \
            [EXIT_MOTOR_MODE] * 2
    finally:
        host.shutdown()
        other.shutdown()


def test_foreign_frames_are_ignored_and_counted():
    ch = f"mit-test-{next(_channels)}"
    host, other = (can.Bus(interface="virtual", channel=ch) for _ in range(2))
    try:
        drv = MitCanDriver(host, [MitJoint(1)], timeout=0.01)
        for arb, data in ((0x123, pack_reply(1, 0.5, 0, 0)), (0, b"\x01\x02"), (0, pack_reply(9, 0, 0, 0)),
                          (0, pack_reply(1, 0.5, 0, 0))):
            other.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))
        drv._awaiting[0] = True
        rd = EncoderReading(1)
        drv.read(rd)
        assert drv.ignored == 3 and drv.lost == 0
        assert abs(rd.counts[0] * 2 * math.pi / drv.counts_per_rev[0] - 0.5) <= MINI_CHEETAH.p_lsb
    finally:
        host.shutdown()
        other.shutdown()


def test_only_the_driver_imports_python_can():
    importers = []
    for f in sorted((ROOT / "runtime").rglob("*.py")):
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level else []
            if any(n == "can" or n.startswith("can.") for n in names):
                importers.append(f.name)
    assert importers == ["mit_can.py"]


def test_the_cost_figures_in_the_docs_are_the_results_file():
    """docs/hardware.md quotes docs/bus_estimation.json (python -m sim.bus_estimation), and
    the claims it makes of them hold."""
    import json
    res = json.loads((ROOT / "docs" / "bus_estimation.json").read_text())
    doc = (ROOT / "docs" / "hardware.md").read_text()
    missing = []
    rows = {"accel_feedback_off": ["pulse_163840", "difference_163840", "pulse_16384",
                                   "difference_16384", "mit_bus_difference", "mit_bus_difference_slow"],
            "accel_feedback_on": ["pulse_163840", "difference_163840", "difference_16384",
                                  "mit_bus_difference"]}
    for blk, names in rows.items():
        for name in names:
            v = res[blk][name]
            cells = (f"{v['qd_rms_error_rad_s']:.4f}", f"{v['qdd_rms_error_rad_s2']:.2f}",
                     f"{v['Fe_rms_N']:.3f} / {v['Fe_peak_N']:.2f}")
            if not any(all(c in line for c in cells) for line in doc.splitlines()):
                missing.append((blk, name, cells))
    assert not missing, f"docs/hardware.md does not quote {missing}"
    on, off = res["accel_feedback_on"], res["accel_feedback_off"]
    assert on["mit_bus_difference"]["qd_peak_rad_s"] > 10 * off["mit_bus_difference"]["qd_peak_rad_s"]
    assert f"{on['mit_bus_difference']['qd_peak_rad_s']:.1f} rad/s" in doc
    assert on["difference_16384"]["qd_peak_rad_s"] < 1.2            # stable without the delay
    assert off["mit_bus_difference"]["lost_frames"] == 0
    r10 = off["difference_163840"]["Fe_rms_N"] / off["pulse_163840"]["Fe_rms_N"]
    r80 = off["mit_bus_difference"]["Fe_rms_N"] / off["pulse_16384"]["Fe_rms_N"]
    assert 8 < r10 < 13 and 65 < r80 < 95, (r10, r80)                # "about 10" and "about 80"


def _replies(positions, lim=MINI_CHEETAH, sign=1, offset=0.0):
    """Counts the driver gives the controller for a series of reply positions (rad, drive
    side), and the command frames it sends for tau = 1 N*m."""
    ch = f"mit-test-{next(_channels)}"
    host, other = (can.Bus(interface="virtual", channel=ch) for _ in range(2))
    try:
        drv = MitCanDriver(host, [MitJoint(1, lim, sign=sign, offset=offset)], timeout=0.05)
        rd = EncoderReading(1)
        out = []
        for p in positions:
            drv._awaiting[0] = True
            other.send(can.Message(arbitration_id=0, data=pack_reply(1, p, 0, 0, lim),
                                   is_extended_id=False))
            drv.read(rd)
            out.append(rd.counts[0] * 2 * math.pi / drv.counts_per_rev[0])
        drv.write([1.0])
        sent = other.recv(timeout=0.1)
        return out, unpack_command(bytes(sent.data), lim)[4]
    finally:
        host.shutdown()
        other.shutdown()


def test_direction_offset_and_the_position_wrap():
    lsb = MINI_CHEETAH.p_lsb
    q, t = _replies([1.0, 2.0], sign=-1, offset=0.25)
    assert abs(q[0] - (-1.0 + 0.25)) <= lsb and abs(q[1] - (-2.0 + 0.25)) <= lsb
    assert abs(t + 1.0) <= MINI_CHEETAH.t_lsb                 # the drive gets -tau
    # past +12.5 rad the 16-bit position wraps to -12.5: the driver keeps counting on
    q, _ = _replies([12.3, 12.49, -12.4, -12.2])
    assert all(abs(a - b) <= 1.5 * lsb for a, b in zip(q, [12.3, 12.49, 12.6, 12.8])), q
