"""Whole-arm identification: the issue's metric for the prior, the textbook method and ours.

Run:  python bench/arm_identification.py [--seed 1] [--logs sim|ideal] [--out ...results.md]

Cases: the UR5 and the Panda URDFs as priors (nominal, no friction); the true arm has every
link's mass, COM and principal inertias perturbed by +-25 %, Dv in 0.05-0.5 N*m*s/rad, Cr in
0.2-1.5 N*m, rotor inertia 0.01-0.1 kg*m^2 (derive.identification.arm_synth.perturbed_truth).
Logs: two 20 s training logs at 1 kHz of the trajectory designed by the project (excite),
one validation log of an unoptimised one, with Gaussian torque noise of 0.5 % (standard) or
2 % (hard) of each joint's peak, angles as 131,072 (standard) or 16,384 (hard) counts/rev.
--logs sim (default): the closed-loop simulator plays them (sim.excitation_logs: the true
arm generated and integrated, a PD + prior-feedforward tracking controller on the encoder
counts, so the motion has a tracking error; the logged torque is the applied one).
--logs ideal: the trajectory is followed exactly and the torque is Pinocchio's RNEA on the
true arm plus friction (an independent engine). The sigma calibration always uses ideal
logs (ten true arms would need ten generated models).

Methods, on the same logs:
* prior: the URDF values, no friction;
* textbook: Pinocchio's computeJointTorqueRegressor plus Dv, Cr, Ia columns at states from
  a 15 Hz zero-phase Butterworth (order 4) of q, central differences; tau through the same
  15 Hz filter; QR base parameters; ordinary least squares;
* ours: derive.identification.arm_fit.fit (bandwidth cut-off, parallel filtering, Gautier
  WLS, physically consistent set).
Metric on 2,000 random states within the limits: RMS(tau_id - tau_true) / RMS(tau_true) over
all joints, and the phantom tool force RMS ||pinv(J_lin^T) (tau_id - tau_true)|| (N).
"""
from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402
import scipy.linalg  # noqa: E402
import scipy.signal  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from derive.armfile import rpy_matrix
from derive.armload import load_arm  # noqa: E402
from derive.identification.arm_fit import fit  # noqa: E402
from derive.identification.arm_logs import ExcitationLog  # noqa: E402
from derive.identification.arm_synth import (excitation_log, perturbed_truth,  # noqa: E402
                                             random_trajectory)
from derive.identification.excitation import Limits, design  # noqa: E402
from derive.regressor import regressor_function  # noqa: E402

ROBOTS = {"UR5": (ROOT / "tests/data/robots/ur5_robot.urdf", "tool0"),
          "Panda": (ROOT / "tests/data/robots/panda.urdf", "panda_hand_tcp")}
CASES = {"standard": (131072, 0.005), "hard": (16384, 0.02)}
RATE, DURATION = 1000.0, 20.0


class PinArm:
    """Pinocchio model transliterated from an Arm's fields, with a tool frame."""

    def __init__(self, arm):
        m = pin.Model()
        parent = 0
        for j in arm.joints:
            place = pin.SE3(np.array(rpy_matrix(j.origin_rpy)), np.array(j.origin_xyz))
            jid = m.addJoint(parent, pin.JointModelRevoluteUnaligned(np.array(j.axis)), place,
                             j.name)
            m.appendBodyToJoint(jid, pin.Inertia(j.link.mass, np.array(j.link.com),
                                                 np.array(j.link.inertia_matrix())),
                                pin.SE3.Identity())
            parent = jid
        m.addFrame(pin.Frame("tool", parent, 0, pin.SE3(np.eye(3), np.array(arm.ee_point)),
                             pin.FrameType.OP_FRAME))
        m.gravity.linear = np.array(arm.gravity)
        m.armature = np.array([j.rotor_inertia for j in arm.joints])
        self.m, self.d, self.fid = m, m.createData(), m.getFrameId("tool")
        self.Dv = np.array([j.viscous_friction for j in arm.joints])
        self.Cr = np.array([j.coulomb_friction for j in arm.joints])

    def torque(self, q, qd, qdd):
        out = np.array([pin.rnea(self.m, self.d, a, b, c) for a, b, c in zip(q, qd, qdd)])
        return out + self.Dv * qd + self.Cr * np.sign(qd)

    def regressor(self, q, qd, qdd):
        """Pinocchio's inertial columns, then Dv, Cr, Ia per joint: N x n x (10 n + 3 n)."""
        N, n = q.shape
        Y = np.empty((N, n, 13 * n))
        for k in range(N):
            Y[k, :, :10 * n] = pin.computeJointTorqueRegressor(self.m, self.d, q[k], qd[k],
                                                               qdd[k])
        Y[:, :, 10 * n:] = 0.0
        for i in range(n):
            Y[:, i, 10 * n + i] = qd[:, i]
            Y[:, i, 11 * n + i] = np.sign(qd[:, i])
            Y[:, i, 12 * n + i] = qdd[:, i]
        return Y

    def jlin(self, q):
        J = pin.computeFrameJacobian(self.m, self.d, q, self.fid,
                                     pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return np.asarray(J)[:3]


def textbook(pa, logs, cutoff=15.0, step=5):
    """15 Hz Butterworth + central differences, Pinocchio regressor, QR base, OLS."""
    Ys, taus = [], []
    for lg in logs:
        sos = scipy.signal.butter(4, cutoff, fs=lg.rate, output="sos")
        qf = scipy.signal.sosfiltfilt(sos, lg.q, axis=0)
        qd = np.gradient(qf, lg.t, axis=0)
        qdd = np.gradient(qd, lg.t, axis=0)
        tf = scipy.signal.sosfiltfilt(sos, lg.tau, axis=0)
        e = int(lg.rate / cutoff)
        sl = slice(e, len(lg.t) - e, step)
        Ys.append(pa.regressor(qf[sl], qd[sl], qdd[sl]))
        taus.append(tf[sl])
    Y, tau = np.concatenate(Ys), np.concatenate(taus)
    n = tau.shape[1]
    W = Y.reshape(-1, Y.shape[2])
    _, R, piv = scipy.linalg.qr(W, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    r = int(np.sum(d > 1e-9 * d[0]))
    ind = np.sort(piv[:r])
    th, *_ = np.linalg.lstsq(W[:, ind], tau.reshape(-1), rcond=None)
    return ind, th, n


def truth_seeds(prior, count):
    return [100 + k for k in range(count)]


def sigma_coverage(prior, seeds, train, val, cpr, noise):
    """Fraction of base parameters within 2 sigma of the truth over seeded campaigns."""
    inside = total = 0
    for sd in seeds:
        truth = perturbed_truth(prior, rel=0.25, seed=sd)
        pt = PinArm(truth)
        logs = []
        for k, (tr, v) in enumerate(((train, False), (train, False), (val, True))):
            cols = excitation_log(truth, tr, DURATION, RATE, cpr, noise, seed=sd * 10 + k,
                                  torque=pt.torque)
            q = np.column_stack([cols[f"counts_{j.name}"] for j in prior.joints]) \
                * (2 * math.pi / cpr)
            tau = np.column_stack([cols[f"tau_{j.name}"] for j in prior.joints])
            logs.append(ExcitationLog(f"log{k}", None, cols["t"], q, tau, v, "counts", None))
        res = fit(prior, [lg for lg in logs if not lg.validate], physical=False)
        from derive.regressor import theta_of
        tb_true = res.base.base_of(np.array(theta_of(truth)))
        z = np.abs(res.theta_b - tb_true) / res.sigma_b
        inside += int(np.sum(z <= 2.0))
        total += z.size
    return inside / total


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--logs", choices=("sim", "ideal"), default="sim",
                    help="log generator: the closed-loop simulator (default) or exact tracking "
                         "with Pinocchio's torque")
    ap.add_argument("--coverage", type=int, default=10,
                    help="seeded campaigns for the sigma calibration (standard case)")
    ap.add_argument("--out", default=str(ROOT / "bench" / "arm_identification_results.md"))
    a = ap.parse_args()
    rows = []
    timing = []
    coverage = []
    simlog = []
    for robot, (path, tip) in ROBOTS.items():
        prior = load_arm(path, tip=tip)
        t0, c0 = time.perf_counter(), time.process_time()
        ex = design(prior, period=10.0, harmonics=5, seed=0)
        t_design = (time.perf_counter() - t0, time.process_time() - c0)
        val = random_trajectory(prior, 10.0, 5, seed=99)
        truth = perturbed_truth(prior, rel=0.25, seed=a.seed)
        pt, pp = PinArm(truth), PinArm(prior)
        # 2,000 random states within the limits
        lim = Limits.of_arm(prior, margin=0.0)
        rng = np.random.default_rng(a.seed + 1000)
        n = prior.n
        Sq = rng.uniform(lim.q_lo, lim.q_hi, (2000, n))
        Sqd = rng.uniform(-lim.qd, lim.qd, (2000, n))
        Sqdd = rng.uniform(-lim.qdd, lim.qdd, (2000, n))
        tau_true = pt.torque(Sq, Sqd, Sqdd)
        Jl = [pt.jlin(q) for q in Sq]

        def metric(tau_id):
            d = tau_id - tau_true
            rel = math.sqrt(np.mean(d ** 2) / np.mean(tau_true ** 2))
            F = [np.linalg.pinv(J.T) @ x for J, x in zip(Jl, d)]
            return rel, math.sqrt(np.mean([f @ f for f in F]))

        Yours = regressor_function(prior)
        from derive.identification.base_params import stacked
        Ws = stacked(Yours, Sq, Sqd, Sqdd)
        Ypin = pp.regressor(Sq, Sqd, Sqdd).reshape(2000 * n, -1)
        if a.logs == "sim":
            from sim.excitation_logs import simulated_log, truth_model
            c0 = time.process_time()
            model = truth_model(truth)
            print(f"{robot}: true arm generated ({time.process_time() - c0:.1f} s CPU)", flush=True)
        for case, (cpr, noise) in CASES.items():
            logs = []
            for k, (tr, v) in enumerate(((ex.trajectory, False), (ex.trajectory, False),
                                         (val, True))):
                if a.logs == "sim":
                    cols, info = simulated_log(prior, truth, tr, DURATION, RATE, cpr, noise,
                                               seed=a.seed * 10 + k, model=model)
                    simlog.append((robot, case, k, info["tracking_rms"], info["cpu_s"],
                                   info["backend"]))
                    print(f"  {robot} {case} log{k}: simulated in {info['cpu_s']:.1f} s CPU "
                          f"({info['backend']}), tracking RMS "
                          f"{1e3 * float(np.max(info['tracking_rms'])):.3g} mrad (worst joint)",
                          flush=True)
                else:
                    cols = excitation_log(truth, tr, DURATION, RATE, cpr, noise,
                                          seed=a.seed * 10 + k, torque=pt.torque)
                q = np.column_stack([cols[f"counts_{j.name}"] for j in prior.joints]) \
                    * (2 * math.pi / cpr)
                tau = np.column_stack([cols[f"tau_{j.name}"] for j in prior.joints])
                logs.append(ExcitationLog(f"log{k}", None, cols["t"], q, tau, v, "counts", None))
            prior_m = metric(pp.torque(Sq, Sqd, Sqdd))
            t0 = time.perf_counter()
            ind, th, _ = textbook(pp, [lg for lg in logs if not lg.validate])
            t_text = time.perf_counter() - t0
            text_m = metric((Ypin[:, ind] @ th).reshape(2000, n))
            t0, c0 = time.perf_counter(), time.process_time()
            res = fit(prior, logs)
            t_fit = (time.perf_counter() - t0, time.process_time() - c0)
            ours_m = metric((Ws @ res.theta).reshape(2000, n))
            z = None
            rows.append((robot, case, prior_m, text_m, ours_m))
            timing.append((robot, case, t_design, t_text, t_fit, res.cutoff, ex.condition))
            print(robot, case, prior_m, text_m, ours_m, f"fit {t_fit} s", flush=True)
            if case == "standard" and a.coverage:
                coverage.append((robot, sigma_coverage(prior, truth_seeds(prior, a.coverage),
                                                       ex.trajectory, val, cpr, noise)))
            del z
    lines = ["# Whole-arm identification: prior, textbook OLS, ours", "",
             f"Command: `python bench/arm_identification.py --seed {a.seed}"
             + (" --logs ideal" if a.logs == "ideal" else "") + "` "
             f"({platform.machine()}, {platform.python_version()}, one run, shared machine).", "",
             "Logs: " + ("the closed-loop simulator (sim/excitation_logs.py: tracking "
                         "controller on the prior, encoder quantisation, the applied torque "
                         "plus noise)" if a.logs == "sim" else
                         "exact tracking, Pinocchio's RNEA torque plus noise") + ".", "",
             "Torque error: RMS(tau_id - tau_true) / RMS(tau_true) on 2,000 random states "
             "within the limits; phantom force: RMS ||pinv(J_lin^T)(tau_id - tau_true)||.", "",
             "| case | prior | textbook OLS (15 Hz) | ours | ours / textbook (torque, force) |",
             "| --- | --- | --- | --- | --- |"]
    for robot, case, p, t, o in rows:
        lines.append(f"| {robot}, {case} | {100 * p[0]:.2f} %, {p[1]:.2f} N | "
                     f"{100 * t[0]:.3f} %, {t[1]:.3f} N | {100 * o[0]:.3f} %, {o[1]:.3f} N | "
                     f"{o[0] / t[0]:.2f}x, {o[1] / t[1]:.2f}x |")
    lines += ["", "| case | excitation design: wall, CPU (s) | textbook fit wall (s) | our fit: wall, "
              "CPU (s) | our cut-off (Hz) | cond(W_b) of the design |",
              "| --- | --- | --- | --- | --- | --- |"]
    for robot, case, td, tt, tf, fc, c in timing:
        lines.append(f"| {robot}, {case} | {td[0]:.1f}, {td[1]:.1f} | {tt:.1f} | {tf[0]:.1f}, "
                     f"{tf[1]:.1f} | {fc:.2f} | {c:.3g} |")
    if simlog:
        lines += ["", "| case | log | simulated 20 s at 1 kHz: CPU (s), backend | tracking "
                  "error RMS, worst joint (mrad) |", "| --- | --- | --- | --- |"]
        for robot, case, k, err, cpu, be in simlog:
            lines.append(f"| {robot}, {case} | {'validate' if k == 2 else f'train{k + 1}'} | "
                         f"{cpu:.1f}, {be} | {1e3 * float(np.max(err)):.3g} |")
    lines.append("")
    lines.append("Seconds on a 2-core machine shared with other jobs (wall clock is an upper "
                 "bound; CPU is this process's). Our fit covers 40 s of 1 kHz training logs "
                 "plus the 20 s validation log, including the base-parameter QR.")
    if coverage:
        lines += ["", "sigma calibration (standard case, the same trajectories, "
                  f"{a.coverage} seeded true arms and noise): fraction of base parameters "
                  "within 2 sigma of the truth (K theta_true):", ""]
        for robot, frac in coverage:
            lines.append(f"- {robot}: {100 * frac:.1f} %")
    Path(a.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
