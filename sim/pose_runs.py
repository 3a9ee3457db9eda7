"""Pose-space runs (6-D eq. 8 with acceleration feedback, null-space posture): the figures of
docs/runtime.md and the qualitative tests (not one of the registered experiments).


In the project's simulator (sim/simulator.py: RK4 on the generated forward dynamics,
quantised encoders on a 1 MHz edge clock, one-sample compute delay), T = 2 ms,
131,072 counts/rev, controller model = true model, starting as real arms do (sim.brakes:
the joints are held by their brakes until the controller's torque has settled at the
holding torque, ~25 ms, then released; `brakes=False` starts the loop on a free arm):

* `ur5_compliance`: the UR5 holds its start pose; a 10 N push along x and a 1 N*m twist
  about z (a wrench on the tool frame, base axes) are applied and released; the steady
  displacement / rotation against F/K and tau/K_rot, the return after release, the joint
  drift over a hold without push;
* `panda_nullspace`: the Panda holds its tool while its elbow is pushed in the null space
  (the part of an elbow push that does not reach the tool, N^T tau_push); the elbow moves,
  the tool does not; and a posture target away from the start, which the projector keeps
  out of the task.

    .venv/bin/python -m sim.pose_runs          # prints the figures of docs/runtime.md
"""
from __future__ import annotations

import math

import numpy as np

COUNTS = 131072
PERIOD = 0.002
UR5_Q0 = (0.3, -1.2, 1.5, -1.9, -1.57, 0.2)
PANDA_Q0 = (0.2, -0.4, 0.1, -2.0, 0.05, 1.7, 0.6)
UR5_K = (500.0, 500.0, 500.0, 20.0, 20.0, 20.0)      # N/m, N*m/rad


ARMS = {"ur5": ("robots/ur5_robot.urdf", "tool0"), "panda": ("robots/panda.urdf", "panda_hand_tcp"),
        "z1": ("robots/z1.urdf", "gripperStator"), "ur5_friction": ("ur5_friction.toml", None)}


def generated(key, out_root):
    """Generate an arm of tests/data (ARMS: the UR5, the Panda, the Z1, the UR5 with dry
    friction) into out_root, with its C library where a compiler exists; the module."""
    import warnings
    from pathlib import Path

    from derive.cbuild import build, find_compiler
    from derive.generate import ROOT, generate
    from runtime.model import BackendNotice, load_generated
    path, tip = ARMS[key]
    res = generate(ROOT / "tests" / "data" / path, out_root=Path(out_root), force=True, tip=tip)
    if find_compiler():
        build(res.out_dir)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BackendNotice)
        return load_generated(res.out_dir)


def target_inertia(model, q0, ratio=0.5):
    """M = ratio * Lambda(q0): the arm's own task inertia at the start pose, scaled (inertia
    shaping in all 6 directions). With acceleration feedback the eigenvalues of
    Lambda^-1 M must stay inside (0, 2) (docs/runtime.md): a hand-picked diagonal M fails
    that on wrists, whose rotational inertia differs 20-50x between axes and is coupled to
    the translation (a block-diagonal M = (3 kg, Lambda_rr) has eigenvalues up to 14 on the
    Panda and diverges)."""
    from runtime.pose import apparent_inertia
    L = np.array(apparent_inertia(model, list(q0)))
    return (ratio * 0.5 * (L + L.T)).tolist()


def _controller(model, q0, K, **kw):
    from runtime.controller import ImpedanceController
    return ImpedanceController(model, space="pose", M=target_inertia(model, q0), K=K,
                               period=PERIOD, counts_per_rev=[COUNTS] * model.N_JOINTS,
                               velocity_cutoff=100.0, accel_cutoff=50.0, **kw)


def start_brakes():
    """The pose runs' start-up brakes (sim.brakes.Brakes): released once the commanded
    torque has held within 1e-3 N*m for 10 periods, after 20 ms at the earliest and 0.1 s
    at the latest."""
    from sim.brakes import Brakes
    return Brakes(settle_steps=10, tol=1e-3, min_time=0.02, max_time=0.1)


def _sim(model, ctrl, q0, wrench=None, joint_push=None, dt=5e-4, brakes=True, **kw):
    from runtime.fake_hardware import EncoderModel
    from sim.simulator import Simulator
    n = model.N_JOINTS
    sim = Simulator(model, ctrl, encoder=EncoderModel([COUNTS] * n), dt=dt, q0=list(q0),
                    brakes=start_brakes() if brakes else None, **kw)

    def ext(t, q, qd):
        tau = [0.0] * n
        if wrench is not None:
            w = wrench(t)
            if any(w):
                J = model.jacobian_pose(q)
                tau = [sum(J[n * r + c] * w[r] for r in range(6)) for c in range(n)]
        if joint_push is not None:
            tp = joint_push(t, q)
            tau = [a + b for a, b in zip(tau, tp)]
        return [float(x) for x in tau]
    sim.external_torque = ext
    return sim


def pose_log(model, Q, R0):
    """Tool position and rotation vector log(R R0^T) (base axes) along joint samples Q."""
    P, W = [], []
    for q in Q:
        X = model.fk_pose([float(x) for x in q])
        P.append(X[:3])
        W.append(_log3(np.reshape(X[3:], (3, 3)) @ np.asarray(R0).T))
    return np.array(P), np.array(W)


def _log3(E):
    c = max(-1.0, min(1.0, 0.5 * (np.trace(E) - 1.0)))
    w = 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    s = np.linalg.norm(w)
    th = math.atan2(s, c)
    return w * (th / s) if s > 0 else w


def ur5_compliance(model, t_push=(0.3, 1.5), t_twist=(2.0, 3.2), t_end=4.0, F=10.0, tau=1.0,
                   dt=5e-4):
    """Push F along x, twist tau about z, each held then released. Returns a dict of the
    steady responses (averaged over the last 0.2 s of each load), the ratios to F/K,
    the return after release and the fault code."""
    q0 = UR5_Q0
    ctrl = _controller(model, q0, UR5_K)

    def wrench(t):
        return [F if t_push[0] <= t < t_push[1] else 0.0, 0.0, 0.0, 0.0, 0.0,
                tau if t_twist[0] <= t < t_twist[1] else 0.0]
    r = _sim(model, ctrl, q0, wrench=wrench, dt=dt).run(t_end)
    X0 = model.fk_pose(list(q0))
    P, W = pose_log(model, r.q, np.reshape(X0[3:], (3, 3)))
    d = P - np.asarray(X0[:3])

    def window(t1):
        sel = (r.t > t1 - 0.2) & (r.t <= t1)
        return sel
    push, twist = window(t_push[1]), window(t_twist[1])
    end = window(t_end)
    fe = r.Fe_est[(r.tc > t_push[1] - 0.2) & (r.tc <= t_push[1])].mean(axis=0)
    return {"fault": r.fault, "dx": float(d[push, 0].mean()),
            "x_ratio": float(d[push, 0].mean() / (F / UR5_K[0])),
            "cross_push_m": float(np.abs(d[push, 1:]).max()),
            "rz": float(W[twist, 2].mean()), "rz_ratio": float(W[twist, 2].mean() / (tau / UR5_K[5])),
            "cross_twist_rad": float(np.abs(W[twist, :2]).max()),
            "return_mm": float(1e3 * np.abs(d[end]).max()),
            "return_deg": float(np.degrees(np.abs(W[end]).max())),
            "Fe_push": [float(x) for x in fe]}


def ur5_six_axes(model, load=0.8, rest=0.4, F=10.0, tau=1.0, dt=5e-4):
    """The compliance on each of the 6 axes in turn (10 N along x, y, z, then 1 N*m about
    x, y, z; each held `load` s, then released for `rest` s): the steady response on the
    loaded axis over the last 0.2 s of each load, as a ratio to F/K or tau/K_rot, and the
    largest response on the 5 other axes (the recovered stiffness matrix's off-diagonal)."""
    q0 = UR5_Q0
    ctrl = _controller(model, q0, UR5_K)
    t0 = 0.3
    period = load + rest

    def wrench(t):
        k = int((t - t0) // period)
        w = [0.0] * 6
        if t >= t0 and k < 6 and (t - t0) - k * period < load:
            w[k] = F if k < 3 else tau
        return w
    r = _sim(model, ctrl, q0, wrench=wrench, dt=dt).run(t0 + 6 * period)
    X0 = model.fk_pose(list(q0))
    P, W = pose_log(model, r.q, np.reshape(X0[3:], (3, 3)))
    D = np.hstack([P - np.asarray(X0[:3]), W])
    out = {"fault": r.fault, "ratio": [], "cross": []}
    for k in range(6):
        t1 = t0 + k * period + load
        sel = (r.t > t1 - 0.2) & (r.t <= t1)
        resp = D[sel].mean(axis=0)
        want = (F if k < 3 else tau) / UR5_K[k]
        out["ratio"].append(float(resp[k] / want))
        out["cross"].append(float(max(abs(resp[j]) / ((F if j < 3 else tau) / UR5_K[j])
                                      for j in range(6) if j != k)))
    return out


def released(r):
    """(release time, the samples from the release on) of a run with start-up brakes; a
    ValueError if the brakes never opened."""
    t_rel = r.info.get("brake_release_s")
    if t_rel is None:
        raise ValueError("the brakes did not release within the run")
    return t_rel, r.t >= t_rel - 1e-12


def brake_info(r):
    """The start-up figures of a braked run: release time (s), whether the torque had settled,
    the largest torque the brakes handed over at the release (N*m)."""
    return {"brake_release_s": r.info["brake_release_s"], "brakes_settled": r.info["brakes_settled"],
            "brake_residual_max_Nm": float(np.abs(r.info["brake_residual_Nm"]).max())}


def hold(model, q0, t_end, dt=5e-4, free_start_s=1.0, **kw):
    """Hold the start pose with no load for t_end s from the brake release: the largest joint
    drift (deg) and tool drift (mm, deg) over the whole hold. Beside it, `free_start_s` s of
    the same loop started on a free arm (no brakes: the rate-limited torque ramps up from 0
    while gravity pulls), its largest joint drift (0: not run)."""
    ctrl = _controller(model, q0, UR5_K, **kw)
    r = _sim(model, ctrl, q0, dt=dt).run(t_end + start_brakes().max_time)
    t_rel, sel = released(r)
    sel &= r.t <= t_rel + t_end + 1e-9
    X0 = model.fk_pose(list(q0))
    P, W = pose_log(model, r.q[sel], np.reshape(X0[3:], (3, 3)))
    out = {"fault": r.fault, "hold_from_release_s": t_end, **brake_info(r),
           "joint_drift_deg": float(np.degrees(np.abs(r.q[sel] - np.asarray(q0)).max())),
           "tool_drift_mm": float(1e3 * np.abs(P - np.asarray(X0[:3])).max()),
           "tool_rot_deg": float(np.degrees(np.abs(W).max()))}
    if free_start_s:
        f = _sim(model, _controller(model, q0, UR5_K, **kw), q0, dt=dt, brakes=False).run(free_start_s)
        out["free_start_joint_drift_deg"] = float(np.degrees(np.abs(f.q - np.asarray(q0)).max()))
        out["free_start_s"] = free_start_s
    return out


def panda_nullspace(model, t_push=(0.3, 1.3), t_end=2.0, push=2.0, joint=2, q_null=None,
                    project=True, dt=5e-4):
    """Push the Panda's elbow (a torque `push` N*m on `joint`, projected on the null space
    by N^T at each instant) and release; or, with q_null, hold a posture target away from
    the start. Returns the largest elbow-joint motion (deg) and tool motion (mm, deg).
    `project=False` drops the controller's null-space projector (the test's mutant)."""
    from runtime.linalg import cholesky_solve as _solve
    from runtime.nullspace import Posture
    q0 = PANDA_Q0
    n = model.N_JOINTS
    ns = {"stiffness": 5.0, "damping": 1.0}
    if q_null is not None:
        ns["q_null"] = list(q_null)
    ctrl = _controller(model, q0, UR5_K, nullspace=ns)
    if not project:
        add = ctrl.posture.add_torque
        ctrl.posture.add_torque = lambda q, qd, tau: add(q, qd, tau, project=False)
    P = Posture(model, n, 6, 0.0, 0.0)
    Jb = [0.0] * (6 * n)

    def joint_push(t, q):
        if not t_push[0] <= t < t_push[1]:
            return [0.0] * n
        qq = [float(x) for x in q]
        model.jacobian_pose(qq, Jb)
        P.update(qq, Jb)
        tau0 = [push if i == joint else 0.0 for i in range(n)]
        out = list(tau0)          # N^T tau0 = tau0 - J^T Lambda (I^-1 J^T)^T tau0
        b = [sum(P._Y[n * k + c] * tau0[c] for c in range(n)) for k in range(6)]
        _solve(P._G, 6, b, b)
        for c in range(n):
            out[c] -= sum(Jb[n * k + c] * b[k] for k in range(6))
        return out
    if q_null is not None:
        ctrl.posture.q_null = list(q0)      # hold the start posture until t_push[0] ...
        target = list(q_null)

        def switch(t):                      # ... then move the posture target
            if t >= t_push[0]:
                ctrl.posture.q_null = target
    r = _sim(model, ctrl, q0, joint_push=None if q_null is not None else joint_push,
             dt=dt).run(t_end, progress=switch if q_null is not None else None)
    # measured from the state at t_push[0] (the brakes released at ~25 ms, the tool at rest)
    late = r.t >= t_push[0]
    i0 = int(np.argmax(late))
    X0 = model.fk_pose([float(x) for x in r.q[i0]])
    Pp, W = pose_log(model, r.q[late], np.reshape(X0[3:], (3, 3)))
    return {"fault": r.fault,
            "elbow_deg": float(np.degrees(np.abs(r.q[late, joint] - r.q[i0, joint]).max())),
            "joint_motion_deg": float(np.degrees(np.abs(r.q[late] - r.q[i0]).max())),
            "tool_mm": float(1e3 * np.abs(Pp - np.asarray(X0[:3])).max()),
            "tool_deg": float(np.degrees(np.abs(W).max()))}


def main():
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        ur5 = generated("ur5", d)
        panda = generated("panda", d)
        print("UR5 push/twist:", ur5_compliance(ur5))
        print("UR5 six axes:", ur5_six_axes(ur5))
        print("UR5 10 s hold:", hold(ur5, UR5_Q0, 10.0))
        print("Panda elbow null-space push:", panda_nullspace(panda))
        off = [a + (0.3 if i == 2 else 0.0) for i, a in enumerate(PANDA_Q0)]
        print("Panda posture target +0.3 rad on joint 3:", panda_nullspace(panda, q_null=off))
        print("  same without the projector:", panda_nullspace(panda, q_null=off, project=False))


if __name__ == "__main__":
    main()
