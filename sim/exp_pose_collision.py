"""Experiment 9 (paper Fig. 8 at the tool, in 6-D): a free mass strikes the UR5's tool along
x, y and z; the apparent tool mass from the impact against the commanded M, and a smaller
M gives a smaller impact.

The UR5 holds its start pose in the pose space (acceleration feedback on, M = r Lambda(q0)
for r = 0.75, 0.5 and 0.25; K = diag(500 N/m, 20 N*m/rad) and critical B through the start
transient, then, at rest 0.15 s before the impact, a nearly free K = diag(1 N/m, 0.1 N*m/rad) and B = diag(0.05 N*s/m,
0.005 N*m*s/rad), so that the impact meets the inertia alone: over the ~0.1 s contact the
spring and damper carry under 1 % of the impulse), or with accel_feedback=False (the
arm's own inertia Lambda, r = 1). A 3 kg striker (sim.environments.Striker: a free mass
on a frictionless guide, contact spring 1,000 N/m, the paper's tennis ball) arrives at
0.1 m/s along +u after the start transient.

Apparent mass along u: the impulse of the contact over the tool's velocity change along
u, M_app = (J - J_imp) / dv, J = integral of F.u over the contact, J_imp = integral of
(B_uu v_u + K_uu x_u) (the commanded damper and spring's part, 1-D along u), dv the tool's
velocity along u at the end of the contact (it starts at rest). Expected: the mass a pure
force along u sees, 1 / (u^T (M^-1)_tt u) ((M^-1)_tt: the translational block of the 6x6
inverse) -- with r = 1, the arm's own 1 / (u^T (Lambda^-1)_tt u).

The pass criteria: within 15 % for r = 0.75 and 0.5, and the peak force falling with M
(r = 1, 0.75, 0.5). r = 0.25 is reported beside them: the acceleration feedback then
feeds back 1 - r = 75 % of a lagged acceleration estimate, and the rendered mass comes out
30-36 % heavier than commanded: the lag, not the formulation, limits how far M can be
shaped. `lag` shows where it comes from: r = 0.25 again with the acceleration filter's
cut-off raised from the runs' 50 Hz to 100, 150 and 240 Hz (Nyquist: 250 Hz), and at 240 Hz
with no compute delay, each with the loop delay runtime.tuning.loop_delay models (the
filter's group delay + the compute delay + one period).
"""
from __future__ import annotations

import tempfile

import numpy as np

from . import environments as envs
from . import plots
from . import pose_runs as pr
from .registry import Experiment
from .runner import main_one
from .scenario import log

K_IMPACT = (1.0, 1.0, 1.0, 0.1, 0.1, 0.1)
B_IMPACT = (0.05, 0.05, 0.05, 0.005, 0.005, 0.005)
STRIKER = dict(mass=3.0, V=0.1, k=1e3, b=1.0)
T_HIT = 0.6           # s, contact begins
T_FREE = 0.45         # s, the gains switch from K6_HOLD to K_IMPACT (the tool at rest)
K6_HOLD = pr.UR5_K
RATIOS = (1.0, 0.75, 0.5, 0.25)     # 1.0: accel_feedback=False, the arm's own inertia
SHAPED = (0.75, 0.5)                # the pass criterion's M (0.25: see the module doc)
ACCEL_CUTOFF = 50.0                 # Hz, the runs' acceleration filter (sim.pose_runs)
LAG = ((100.0, "one_sample"), (150.0, "one_sample"), (240.0, "one_sample"), (240.0, 0.0))


def strike(model, q0, axis, ratio, dt=5e-4, accel_cutoff=ACCEL_CUTOFF, compute_delay="one_sample"):
    """One impact along base axis `axis`; the measured and expected apparent mass, the peak
    force and the tool's peak displacement."""
    from runtime.controller import ImpedanceController
    from runtime.fake_hardware import EncoderModel
    from runtime.pose import apparent_inertia
    from sim.simulator import Simulator
    n = model.N_JOINTS
    L = np.array(apparent_inertia(model, list(q0)))
    L = 0.5 * (L + L.T)
    M = ratio * L
    # held stiff (the experiments' K, critical B) through the start transient, then nearly
    # free from T_FREE on, at rest, before the mass arrives
    ctrl = ImpedanceController(model, space="pose", M=M.tolist(), K=K6_HOLD,
                               period=pr.PERIOD, counts_per_rev=[pr.COUNTS] * n,
                               velocity_cutoff=100.0, accel_cutoff=accel_cutoff, blend_time=0.0,
                               accel_feedback=ratio != 1.0, warn_passivity=False)
    freed = []

    def free(t):
        if t >= T_FREE and not freed:
            ctrl.set_impedance(M=M.tolist(), K=K_IMPACT, B=B_IMPACT)
            freed.append(t)
    u = [1.0 if i == axis else 0.0 for i in range(3)]
    p0 = model.fk_pose(list(q0))[:3]
    env = envs.Striker(p0, u, gap=STRIKER["V"] * T_HIT, **{k: v for k, v in STRIKER.items()})
    sim = Simulator(model, ctrl, env, encoder=EncoderModel([pr.COUNTS] * n), dt=dt, q0=list(q0),
                    brakes=pr.start_brakes(), compute_delay=compute_delay)
    r = sim.run(T_HIT + 0.5, progress=free)
    f = r.F[:, axis]
    on = np.flatnonzero(f > 0.0)
    i0, i1 = on[0], on[-1] + 1
    # the first contact only (the tool and the mass part; a second touch is not counted)
    gaps = np.flatnonzero(np.diff(on) > 1)
    if gaps.size:
        i1 = on[gaps[0]] + 1
    if i1 >= len(r.t) - 1:
        raise RuntimeError(f"the contact along axis {axis} did not end within the run")
    h = np.diff(r.t)
    x = r.x[:, axis] - r.x[i0, axis]
    v = r.v[:, axis]
    J = float(np.sum(f[i0:i1] * h[i0:i1]))
    Jimp = float(np.sum((B_IMPACT[axis] * v[i0:i1] + K_IMPACT[axis] * x[i0:i1]) * h[i0:i1]))
    dv = float(v[i1] - v[i0])
    Minv = np.linalg.inv(M)[:3, :3]
    want = 1.0 / float(np.asarray(u) @ Minv @ np.asarray(u))
    return {"fault": r.fault, "diverged": r.diverged, "M_expected_kg": want,
            "M_apparent_kg": (J - Jimp) / dv, "M_apparent_raw_kg": J / dv,
            "rel_error": (J - Jimp) / dv / want - 1.0, "impulse_Ns": J,
            "contact_ms": 1e3 * float(r.t[i1] - r.t[i0]),
            "tool_speed_at_contact_m_s": float(v[i0]),
            "peak_force_N": float(f[i0:i1].max()),            # of the first contact
            "peak_force_all_contacts_N": float(f.max()),
            "peak_displacement_mm": float(1e3 * np.abs(x[i0:]).max()),
            "_trace": (r.t - r.t[i0], f)}


def lag_sweep(model, q0, cases, ratio=0.25):
    """r = `ratio` with a faster acceleration filter (LAG), and without the compute delay:
    {"<cut-off>Hz/<delay>": {"loop_delay_ms", "rel_error": {axis: ...}}}, the runs' own
    setting (ACCEL_CUTOFF, one-sample delay) first, from `cases`."""
    from runtime.tuning import loop_delay
    out = {f"{ACCEL_CUTOFF:g}Hz/one_sample": {
        "accel_cutoff_hz": ACCEL_CUTOFF, "compute_delay": "one_sample",
        "loop_delay_ms": 1e3 * loop_delay(pr.PERIOD, ACCEL_CUTOFF),
        "rel_error": {a: cases[f"{a}/r={ratio:g}"]["rel_error"] for a in "xyz"}}}
    for fc, delay in LAG:
        err = {}
        for axis in range(3):
            c = strike(model, q0, axis, ratio, accel_cutoff=fc, compute_delay=delay)
            if c["fault"] or c["diverged"]:
                raise RuntimeError(f"the lag sweep's strike along {'xyz'[axis]} at {fc:g} Hz failed")
            err["xyz"[axis]] = c["rel_error"]
        key = f"{fc:g}Hz/{delay if delay == 'one_sample' else 'no_delay'}"
        out[key] = {"accel_cutoff_hz": fc, "compute_delay": delay,
                    "loop_delay_ms": 1e3 * loop_delay(pr.PERIOD, fc, None if delay == "one_sample"
                                                      else 0.0),
                    "rel_error": err}
        log(f"    lag: r = {ratio:g} at {key}: " + ", ".join(f"{a} {100 * v:+.1f} %"
                                                       for a, v in err.items()))
    return out


def exp_pose_collision(out, fast=False):
    log("[9] pose collision (Fig. 8 at the UR5's tool) ...")
    res = {"K": list(K_IMPACT), "B": list(B_IMPACT), "striker": dict(STRIKER),
           "M": "r Lambda(q0); r = 1 is accel_feedback=False", "cases": {}}
    traces = {}
    with tempfile.TemporaryDirectory() as d:
        model = pr.generated("ur5", d)
        for axis in range(3):
            for ratio in RATIOS:
                c = strike(model, pr.UR5_Q0, axis, ratio)
                key = f"{'xyz'[axis]}/r={ratio:g}"
                traces[key] = c.pop("_trace")
                res["cases"][key] = c
                log(f"    {key}: M_app {c['M_apparent_kg']:.3f} kg vs {c['M_expected_kg']:.3f} "
                    f"({100 * c['rel_error']:+.1f} %), peak {c['peak_force_N']:.2f} N")
        res["lag"] = lag_sweep(model, pr.UR5_Q0, res["cases"])
    cs = res["cases"]
    shaped = [cs[f"{a}/r={r:g}"] for a in "xyz" for r in SHAPED]
    res["pass"] = {
        "apparent_mass_within_15pct": all(abs(c["rel_error"]) < 0.15 for c in shaped),
        "smaller_M_smaller_impact": all(
            cs[f"{a}/r=0.5"]["peak_force_N"] < cs[f"{a}/r=0.75"]["peak_force_N"]
            < cs[f"{a}/r=1"]["peak_force_N"] for a in "xyz"),
        "stable": all(c["fault"] == 0 and not c["diverged"] for c in cs.values())}
    plt = plots.pyplot()
    fig, axs = plt.subplots(1, 3, figsize=(13, 3.6))
    for k, a in enumerate("xyz"):
        for ratio in RATIOS:
            t, f = traces[f"{a}/r={ratio:g}"]
            c = cs[f"{a}/r={ratio:g}"]
            lab = ("own inertia (feedback off)" if ratio == 1.0 else f"M = {ratio:g} Lambda") + \
                f": M_app {c['M_apparent_kg']:.2f} kg (want {c['M_expected_kg']:.2f})"
            axs[k].plot(1e3 * t, f, lw=1.2, label=lab)
        axs[k].set_xlim(-10, 150)
        axs[k].set_xlabel("time from first contact [ms]")
        axs[k].set_ylabel(f"contact force along {a} [N]")
        axs[k].set_ylim(0.0, 1.6 * max(c["peak_force_N"] for kk, c in cs.items() if kk[0] == a))
        axs[k].set_title(f"{STRIKER['mass']:g} kg at {STRIKER['V']:g} m/s along +{a}")
        axs[k].legend(loc="upper right", fontsize=7)
    fig.suptitle("Experiment 9 (paper Fig. 8 at the tool): UR5 pose space, an impact along x, y, z; "
                 "smaller M, smaller impact", fontsize=10)
    fig.tight_layout()
    res["figure"] = plots.save(fig, out, "fig8_pose_collision.png")
    return res


EXPERIMENT = Experiment("9", "pose_collision", exp_pose_collision,
                        title="pose space: Fig. 8's impact at the UR5's tool along x, y, z")

if __name__ == "__main__":
    main_one(EXPERIMENT, __doc__)
