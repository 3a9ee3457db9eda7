"""What a position-reporting bus drive costs against pulse timing: the estimator's velocity,
acceleration and force-estimate errors in simulation (the figures of docs/hardware.md).

    .venv/bin/python -m sim.bus_estimation --out docs/bus_estimation.json      # about 20 s

The default arm, in free space, follows a straight move along x (0.1 m/s cruise, 0.2 m;
sim.scenario.Profile1D) at K = 600, 600, 1000 N/m, M = 1 kg, T = 3.5 ms, the controller on
runtime.loop.LoopRunner. The true force is zero, so the force estimate is all error. Errors are
against the true joint rates and accelerations at each read instant, rms over the move
(0.3..2.0 s):

* ``pulse_163840``: the paper's encoder board, 163,840 counts/rev, edges stamped on 1 MHz,
  the ``pulse_interval`` estimator (runtime.fake_hardware.SimulatedArm);
* ``difference_163840``: the same encoders, the ``difference`` estimator (eq. A-1);
* ``mit_bus_difference``: MIT-mode drives on a virtual CAN bus (sim.mit_drive, stepped;
  runtime.mit_can):
  16-bit positions over +-12.5 rad (3.8e-4 rad, about 16,500 steps/rev), sampled when the drive
  takes the previous command (one period old at the read), ``difference``;
* ``mit_bus_difference_slow``: the same with the filters at half the cut-offs;
* ``pulse_16384``, ``difference_16384``: an encoder board at about the drive's resolution
  (16,384 counts/rev), pulse timing and difference: what edge timing gives at that resolution,
  and the difference estimator without the bus's one-period-old sample.

Each case runs with the acceleration feedback of eq. 8 on (the default) and off.

Cut-offs: velocity 70 Hz, acceleration 35 Hz (the experiments' Nyquist fractions at 3.5 ms),
halved in the ``_slow`` case.
"""
from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from runtime.controller import ImpedanceController
from runtime.fake_hardware import SimulatedArm
from runtime.loop import LoopRunner, VirtualClock

from .results_io import write_json
from .scenario import PERIOD, Q_GUESS, X_HOME, Profile1D
from .simulator import ik_cartesian, load_arm_module

K = (600.0, 600.0, 1000.0)
WINDOW = (0.3, 2.0)
T_END = 2.3
CUTOFFS = (70.0, 35.0)


def _controller(arm, estimator, cpr, slow=False, accel_feedback=True):
    fv, fa = CUTOFFS
    if slow:
        fv, fa = fv / 2, fa / 2
    traj = Profile1D(list(X_HOME), (1.0, 0.0, 0.0), 0.1, 0.2, t_start=0.1, t_ramp=0.2)
    return ImpedanceController(arm, space="cartesian", M=1.0, K=list(K), trajectory=traj,
                               period=PERIOD, estimator=estimator, counts_per_rev=cpr,
                               velocity_cutoff=fv, accel_cutoff=fa, engine="python",
                               accel_feedback=accel_feedback)


def _errors(arm, rec):
    """rms errors over WINDOW of qd, qdd (rad/s, rad/s^2, the worst joint) and |Fe| (N)."""
    t = np.asarray(rec["t"])
    sel = (t >= WINDOW[0]) & (t <= WINDOW[1])
    qd, qd_e = np.asarray(rec["qd"])[sel], np.asarray(rec["qd_est"])[sel]
    qdd, qdd_e = np.asarray(rec["qdd"])[sel], np.asarray(rec["qdd_est"])[sel]
    Fe = np.asarray(rec["Fe"])[sel]
    rms = lambda e: np.sqrt(np.mean(e ** 2, axis=0))    # noqa: E731
    return {"qd_rms_error_rad_s": float(rms(qd_e - qd).max()),
            "qdd_rms_error_rad_s2": float(rms(qdd_e - qdd).max()),
            "Fe_rms_N": float(np.sqrt(np.mean(np.sum(Fe ** 2, axis=1)))),
            "Fe_peak_N": float(np.abs(Fe).max()),
            "qd_peak_rad_s": float(np.abs(qd).max())}


def _truth(arm, q, qd, tau):
    return list(arm.forward_dynamics_cartesian(list(q), list(qd), list(tau), [0.0, 0.0, 0.0]))


def run_encoder_board(estimator, cpr_value, accel_feedback=True):
    arm = load_arm_module("tachi_dd3")
    q0 = ik_cartesian(arm, X_HOME, Q_GUESS)
    cpr = [cpr_value] * 3
    ctrl = _controller(arm, estimator, cpr, accel_feedback=accel_feedback)
    clk = VirtualClock()
    plant = SimulatedArm(arm, q0, period=PERIOD, clock=clk, counts_per_rev=cpr, substeps=35)
    rec = {k: [] for k in ("t", "qd", "qdd", "qd_est", "qdd_est", "Fe")}

    def on_step(k, rd, tau, Fe):
        rec["t"].append(rd.t)
        rec["qd"].append(list(plant.qd))
        rec["qdd"].append(_truth(arm, plant.q, plant.qd, plant.tau))
        rec["qd_est"].append(list(ctrl.estimator.qd))
        rec["qdd_est"].append(list(ctrl.estimator.qdd))
        rec["Fe"].append(list(Fe))
    LoopRunner(ctrl, plant, clock=clk, on_step=on_step).run(duration=T_END)
    return _errors(arm, rec)


def run_mit_bus(slow=False, accel_feedback=True):
    import can

    from runtime.mit_can import MitCanDriver, MitJoint

    from .mit_drive import SimulatedDrives, SteppedBus
    arm = load_arm_module("tachi_dd3")
    q0 = ik_cartesian(arm, X_HOME, Q_GUESS)
    ch = f"bus-estimation-{slow}-{accel_feedback}"
    host = can.Bus(interface="virtual", channel=ch, preserve_timestamps=True)
    plant = SimulatedArm(arm, q0, period=PERIOD, substeps=35)
    drives = SimulatedDrives(can.Bus(interface="virtual", channel=ch), plant, (1, 2, 3))
    truth = []
    handle = drives.handle

    def handle_and_log(msg):                 # the true state when drive 1 takes a command
        handle(msg)
        if msg.arbitration_id == 1 and len(msg.data) == 8 and drives.motor_mode[0] \
                and bytes(msg.data)[:7] != b"\xff" * 7:
            truth.append((msg.timestamp, list(plant.q), list(plant.qd), list(plant.tau)))
    drives.handle = handle_and_log
    clk = VirtualClock()
    # the drives stepped by the host's receives: deterministic, whatever the machine's load
    drv = MitCanDriver(SteppedBus(host, drives), [MitJoint(i) for i in (1, 2, 3)], clock=clk)
    ctrl = _controller(arm, "difference", drv.counts_per_rev, slow, accel_feedback)
    rec = {k: [] for k in ("t", "qd_est", "qdd_est", "Fe")}

    def on_step(k, rd, tau, Fe):
        rec["t"].append(rd.t)
        rec["qd_est"].append(list(ctrl.estimator.qd))
        rec["qdd_est"].append(list(ctrl.estimator.qdd))
        rec["Fe"].append(list(Fe))
    try:
        drv.start()
        LoopRunner(ctrl, drv, clock=clk, on_step=on_step).run(duration=T_END)
        drv.stop()
        drives.serve_pending()               # the last commands (the truth of the last step)
    finally:
        host.shutdown()
        drives.bus.shutdown()
    if drives.errors:
        raise drives.errors[0]
    # truth[0] is start()'s command at t = 0; truth[k + 1] the command of step k, at the read
    # time of step k (the virtual clock does not move between read and write)
    tr = truth[1:1 + len(rec["t"])]
    assert len(tr) == len(rec["t"]), (len(tr), len(rec["t"]))
    assert all(abs(a[0] - b) < 1e-9 for a, b in zip(tr, rec["t"])), "truth and reads out of step"
    rec["qd"] = [x[2] for x in tr]
    rec["qdd"] = [_truth(arm, x[1], x[2], x[3]) for x in tr]
    out = _errors(arm, rec)
    out["lost_frames"] = drv.lost
    return out


def run_all():
    res = {"window_s": WINDOW, "period_s": PERIOD, "cutoffs_hz": CUTOFFS,
           "command": "python -m sim.bus_estimation --out docs/bus_estimation.json"}
    cases = (("pulse_163840", lambda af: run_encoder_board("pulse_interval", 163840, af)),
             ("difference_163840", lambda af: run_encoder_board("difference", 163840, af)),
             ("pulse_16384", lambda af: run_encoder_board("pulse_interval", 16384, af)),
             ("difference_16384", lambda af: run_encoder_board("difference", 16384, af)),
             ("mit_bus_difference", lambda af: run_mit_bus(False, af)),
             ("mit_bus_difference_slow", lambda af: run_mit_bus(True, af)))
    for af in (True, False):
        block = res["accel_feedback_on" if af else "accel_feedback_off"] = {}
        for name, fn in cases:
            print(f"[bus_estimation] {name}, acceleration feedback {'on' if af else 'off'} ...",
                  file=sys.stderr, flush=True)
            block[name] = fn(af)
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m sim.bus_estimation", description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="bus_estimation.json")
    a = ap.parse_args(argv)
    res = run_all()
    res["command"] = "python -m sim.bus_estimation --out " + a.out
    write_json(a.out, res)
    for blk in ("accel_feedback_on", "accel_feedback_off"):
        for k, v in res[blk].items():
            print(f"{blk:19s} {k:24s} qd {v['qd_rms_error_rad_s']:.2e} rad/s  qdd "
                  f"{v['qdd_rms_error_rad_s2']:.2e} rad/s^2  Fe rms {v['Fe_rms_N']:.3f} N  "
                  f"peak {v['Fe_peak_N']:.2f} N  qd peak {v['qd_peak_rad_s']:.2f} rad/s")


if __name__ == "__main__":
    main()
