"""Experiment 2 (paper Figs. 5-6): surface following in cylindrical coordinates along a
cylinder wall with a steel ball in the path."""
from __future__ import annotations

import math

import numpy as np

from . import environments as envs
from . import plots
from .registry import Experiment
from .runner import main_one
from .criteria import best_lag, rms, runs_of_true  # noqa: F401
from .scenario import (PERIOD, cutoff_kw, Q_GUESS, X_HOME, CylSweep, Profile1D, controller_model,  # noqa: F401
                       log, make_controller, true_arm)
from .simulator import (Simulator, cart_to_cyl, force_cart_to_cyl, ik_cartesian,  # noqa: F401
                        task_space_inertia)

SURFACE = dict(R=0.60, tip=0.03, z=0.30, ball_radius=0.0075, ball_phi=0.0, k_wall=5e4, b_wall=50.0,
               k_ball=2e5, b_ball=100.0, K=(1000.0, None, 1000.0), Kt=1000.0, M=1.0, d0=0.02)


def exp_surface(out, fast=False, mismatch_pct=0.0, cfg=SURFACE, compute_delay=0.0, cutoffs=None,
                animate=False, period=PERIOD, unified=None, figure=True):
    """Figs. 5-6: the tool slides along a cylinder wall about axis 1 (cylindrical
    coordinates r, phi, z) and passes over a steel ball lying in its path.

    period: the control period, s; unified: None or the runtime.unified settings (the
    paper's unified strategy online: contact detection, object estimate, delay-bounded
    eq. 27* retune); figure=False skips the PNG. cfg["series_wall"] (default False): the
    expected normal force is K_r and the wall in series, K_r k_w / (K_r + k_w) d0, instead
    of K_r d0 (the stiff-wall value; sim.exp_claims sweeps soft walls)."""
    log("[2] surface following with a ball obstacle (Figs. 5-6) ...")
    c = cfg
    arm = true_arm()
    model = controller_model(mismatch_pct)
    r_touch = c["R"] - c["tip"]                    # tool-point radius at first touch
    r0 = r_touch + c["d0"]                         # commanded: d0 beyond the wall surface
    Kr, Kz, M = c["K"][0], c["K"][2], c["M"]
    Kphi = c["Kt"] * r0 * r0                       # N*m/rad: tangential stiffness Kt at r0
    Mphi = M * r0 * r0                             # kg*m^2
    phi_a, phi_b, rate = (-0.12, 0.12, 0.12) if fast else (-0.25, 0.25, 0.1)
    traj = CylSweep(r0, c["z"], phi_a, phi_b, rate, t_start=0.3, t_ramp=0.3)
    wall = envs.CylinderWall(c["R"], c["k_wall"], c["b_wall"], tip_radius=c["tip"])
    ball = envs.Ball.on_cylinder(c["R"], c["ball_phi"], c["z"], c["ball_radius"], k=c["k_ball"],
                                 b=c["b_ball"], tip_radius=c["tip"])
    env = envs.Combined(wall, ball)
    F0 = Kr * c["d0"]                              # expected normal force, N
    if c.get("series_wall", False):
        F0 = Kr * c["k_wall"] / (Kr + c["k_wall"]) * c["d0"]
    r_start = r_touch + F0 / c["k_wall"]           # static equilibrium on the wall
    x_start = [r_start * math.cos(phi_a), r_start * math.sin(phi_a), c["z"]]
    q0 = ik_cartesian(arm, x_start, Q_GUESS)
    ukw = {} if unified is None else {"unified": unified}
    ctrl = make_controller(model, **cutoff_kw(cutoffs), space="cylindrical", M=(M, Mphi, M), K=(Kr, Kphi, Kz),
                           trajectory=traj, period=period, **ukw)
    sim = Simulator(arm, ctrl, env, q0=q0, dt=1e-4, compute_delay=compute_delay)
    T_end = traj.t_end + 0.4
    r = sim.run(T_end)
    t = r.t
    Fw = np.array([wall.force(0.0, r.x[i], r.v[i], [])[0] for i in range(len(t))])
    Fb = np.array([ball.force(0.0, r.x[i], r.v[i], [])[0] for i in range(len(t))])
    cyl = cart_to_cyl(r.x)
    Fn = np.linalg.norm(Fw, axis=1)                # wall normal force, N
    Fball = np.linalg.norm(Fb, axis=1)
    on_ball = Fball > 0
    settle = 0.25                                  # s after the last ball contact: landing
    ball_idx = np.flatnonzero(on_ball)
    ball_region = np.zeros_like(on_ball)
    if ball_idx.size:
        tb0, tb1 = t[ball_idx[0]], t[ball_idx[-1]]
        ball_region = (t >= tb0) & (t <= tb1 + settle)
    else:
        tb0 = tb1 = float("nan")
    t_move_end = traj.t_end                        # the reference stops here
    away = (t > 0.3) & (t <= t_move_end) & ~ball_region
    dev = np.abs(Fn[away] - F0) / F0
    rest = t > t_move_end + 0.1
    dev_rest = np.abs(Fn[rest] - F0) / F0
    # contact losses away from the ball
    losses = [(t[a], t[b - 1]) for a, b in runs_of_true((Fn == 0) & away)]
    longest = max((b - a for a, b in losses), default=0.0)
    # generalized (r, tau_phi, z) true force vs the controller's estimate
    Ftrue_cyl = force_cart_to_cyl(r.x, r.F)
    Fe = r.Fe_est
    Ftc = r.at_ctrl(Ftrue_cyl)
    after = r.tc > 0.3
    res = {"config": dict(c, K=(Kr, Kphi, Kz)), "M": (M, Mphi, M), "r0": r0,
           "reference": {"phi_from": phi_a, "phi_to": phi_b, "rate_rad_s": rate},
           "expected_normal_force_N": F0,
           "normal_force_max_rel_deviation_away_from_ball": float(dev.max()),
           "normal_force_mean_away_N": float(Fn[away].mean()),
           "normal_force_rms_rel_deviation_away": rms(dev),
           "normal_force_max_deviation_at_s": float(t[away][np.argmax(dev)]) if away.any() else None,
           "criterion_window": "0.3 s .. end of the reference sweep, minus [first ball contact, "
                               "last ball contact + 0.25 s]",
           "at_rest_after_sweep": {
               "normal_force_mean_N": float(Fn[rest].mean()) if rest.any() else None,
               "max_rel_deviation": float(dev_rest.max()) if rest.any() else None,
               "note": "at rest the joints stick in their Coulomb friction band (the "
                       "controller compensates Cr sgn(qd_est), which is 0 at rest), so the "
                       "static force can differ from K x penetration by up to J^-T Cr"},
           "contact_losses_away_from_ball": len(losses),
           "longest_contact_loss_away_s": float(longest),
           "ball_contact_s": [float(tb0), float(tb1)],
           "peak_force_on_ball_N": float(Fball.max()),
           "peak_normal_force_wall_N": float(Fn.max()),
           "max_lift_over_ball_m": float(r_start - cyl[:, 0].min()),
           "final_phi_error_rad": float(abs(cyl[-1, 1] - phi_b)),
           "estimate_rms_error": {"F_r_N": rms((Fe - Ftc)[after, 0]),
                                  "tau_phi_Nm": rms((Fe - Ftc)[after, 1]),
                                  "F_z_N": rms((Fe - Ftc)[after, 2])},
           "period_s": period, "compute_delay_s": sim.compute_delay,
           "diverged": r.diverged, "fault": r.fault}
    if ctrl.unified is not None:
        res["unified"] = _unified_state(ctrl)
    # Fig. 6's claim as the paper makes it: the force on the obstacle is proportional to the
    # deviation from X0, i.e. F = K (X - X0) (eq. 3 quasi-statically), per generalized axis
    Xc = r.at_ctrl(cyl)
    Kvec = np.array([Kr, Kphi, Kz])
    F_pred = (Xc - r.X0) * Kvec                    # (F_r, tau_phi, F_z) predicted, N, N*m, N
    onb = r.at_ctrl(on_ball.astype(float)) > 0.5   # control instants in contact with the ball
    Fb_cyl = force_cart_to_cyl(r.x, Fb)
    Fbc = r.at_ctrl(Fb_cyl)
    Fwc = r.at_ctrl(force_cart_to_cyl(r.x, Fw))
    claim = {"definition": "during ball contact: the true generalized contact force (wall + ball, "
                           "F_r and tau_phi) against K (X - X0) from the controller's reference X0",
             "samples": int(onb.sum())}
    if onb.any():
        for j, nm in ((0, "F_r"), (1, "tau_phi")):
            e = (Ftc - F_pred)[onb, j]
            scale = float(np.abs(Ftc[onb, j]).max())
            claim[nm] = {"rms_error": rms(e), "peak_true": scale,
                         "rms_error_rel_to_peak": rms(e) / scale if scale > 0 else None,
                         "correlation": float(np.corrcoef(Ftc[onb, j], F_pred[onb, j])[0, 1])}
        # the obstacle's own share: the ball force against K (X - X0) minus the wall's force
        eb = (Fbc - (F_pred - Fwc))[onb, :2]
        claim["ball_force_rms_error_N"] = rms(np.hypot(eb[:, 0], eb[:, 1] / Xc[onb, 0]))
        claim["peak_ball_force_N"] = float(Fball.max())
    res["fig6_claim_force_proportional_to_deviation"] = claim
    res["pass"] = {"normal_force_within_15pct": bool(dev.max() <= 0.15),
                   "no_contact_loss_over_20ms": bool(longest <= 0.020),
                   "ball_touched": bool(ball_idx.size > 0),
                   "ball_passed_stably": bool(not r.diverged and r.fault == 0
                                              and cyl[-1, 1] > c["ball_phi"] + 0.05
                                              and abs(cyl[-1, 1] - phi_b) < 0.01
                                              and np.abs(r.qd[-1]).max() < 0.05)}
    log(f"    normal force {F0:.2f} N expected: max deviation away from the ball "
         f"{100 * dev.max():.1f} %, longest contact loss {1e3 * longest:.1f} ms, "
         f"peak force on the ball {Fball.max():.1f} N, lift {1e3 * res['max_lift_over_ball_m']:.1f} mm")
    if not figure:
        return res
    # ---- figure
    plt = plots.pyplot()
    fig, axs = plt.subplots(1, 3, figsize=(19, 4.4), gridspec_kw={"width_ratios": [1, 1.5, 1.2]})
    ax = axs[0]
    arc = cyl[:, 1] * c["R"]
    ax.plot(1e3 * arc, 1e3 * (cyl[:, 0] - r_touch), color="tab:blue", lw=1.5,
            label="tool point (centre of the tip sphere)")
    ax.axhline(0.0, color="k", lw=1, label=f"wall (k = {c['k_wall']:.0e} N/m) touch radius")
    ax.axhline(1e3 * c["d0"], color="tab:gray", ls="--", lw=1, label=f"reference r0 (d0 = {1e3 * c['d0']:.0f} mm into wall)")
    ang = np.linspace(0, 2 * np.pi, 200)
    rc = c["R"] - c["ball_radius"]
    rr = c["ball_radius"] + c["tip"]
    ax.plot(1e3 * (c["ball_phi"] * c["R"] + rr * np.cos(ang)), 1e3 * (rc - r_touch + rr * np.sin(ang)),
            color="tab:red", lw=1, ls=":", label="ball, inflated by the tip radius")
    ax.set_aspect("equal")
    ax.set_ylim(1e3 * 0.6 * rr, -1e3 * 1.6 * rr)
    ax.set_xlim(-60, 60)
    ax.set_xlabel("arc length along the wall, R*phi [mm]")
    ax.set_ylabel("radial position from touch radius (+ = into the wall) [mm]")
    ax.set_title("(a) tool path over the ball (axes equal)")
    ax.legend(loc="lower left", fontsize=7)
    ax = axs[1]
    rt = cyl[:, 0]
    tc = r.tc
    rc_t = r.at_ctrl(rt)
    ax.plot(t, Fn, color="tab:blue", lw=1.2, label="normal force from the wall (true)")
    ax.plot(t, Fball, color="tab:red", lw=1.2, label="force from the ball (true)")
    ax.plot(tc, -Fe[:, 0], color="tab:cyan", lw=0.8, ls="--", label="estimated normal force $-F_r$")
    ax.plot(tc, Fe[:, 1] / rc_t, color="tab:green", lw=0.8, ls="--",
            label="estimated tangential force $\\tau_\\phi / r$")
    ax.plot(tc, Fe[:, 2], color="tab:purple", lw=0.8, ls="--", label="estimated vertical force $F_z$")
    ax.axhline(F0, color="k", ls=":", lw=1, label=f"K_r x d0 = {F0:.1f} N (band +-15 %)")
    ax.axhspan(0.85 * F0, 1.15 * F0, color="k", alpha=0.06)
    if ball_idx.size:
        ax.axvspan(tb0, tb1 + settle, color="tab:red", alpha=0.08, label="over the ball (excluded)")
    ax.axvline(t_move_end, color="k", lw=0.8, ls="-.", label="reference stops")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("force [N]")
    ax.set_title(f"(b) forces; peak on the ball {Fball.max():.1f} N, "
                 f"normal force within {100 * dev.max():.1f} % away from it")
    ax.legend(loc="upper left", fontsize=7, ncol=2)
    ax = axs[2]
    if ball_idx.size:
        win = (tc > tb0 - 0.1) & (tc < tb1 + settle)
        ax.plot(tc[win], -Ftc[win, 0], color="tab:blue", lw=1.2, label="true radial force (wall + ball), $-F_r$")
        ax.plot(tc[win], -F_pred[win, 0], color="k", ls="--", lw=1, label="$K_r (r_0 - r)$: deviation from X0")
        ax.plot(tc[win], Ftc[win, 1] / rc_t[win], color="tab:green", lw=1.2, label="true tangential force $\\tau_\\phi / r$")
        ax.plot(tc[win], F_pred[win, 1] / rc_t[win], color="tab:olive", ls="--", lw=1,
                label="$K_\\phi (\\phi - \\phi_0) / r$")
        ax.plot(tc[win], r.at_ctrl(Fball)[win], color="tab:red", lw=1, label="force from the ball (true)")
        ax.axhspan(0.85 * F0, 1.15 * F0, color="k", alpha=0.06, label="wall-force band +-15 %")
        cl = res["fig6_claim_force_proportional_to_deviation"]
        ax.set_title(f"(c) Fig. 6 claim: F = K (X - X0); radial RMS error "
                     f"{cl['F_r']['rms_error']:.2f} N (peak {cl['F_r']['peak_true']:.1f} N)", fontsize=9)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("force [N]")
        ax.legend(loc="upper left", fontsize=7)
    fig.suptitle(f"Experiment 2 (paper Figs. 5-6): surface following on a cylinder wall (R = {c['R']} m) "
                 f"in cylindrical coordinates, steel ball (radius {1e3 * c['ball_radius']:g} mm) in the path; "
                 f"K_r = {Kr:g} N/m, K_t = {c['Kt']:g} N/m, T = {period * 1e3:g} ms", fontsize=10)
    fig.tight_layout()
    res["figure"] = plots.save(fig, out, "fig6_surface.png", dpi=90)
    if animate:
        from . import animations
        res["animation"] = animations.surface(r, c, f"{out}/anim_surface.gif",
                                                video=animate == "video")
    return res


def _unified_state(ctrl):
    """The unified strategy's state at the end of a run, per axis (r, phi, z): the object
    stiffness estimate K' and whether the axis was retuned (the C step keeps its own state,
    read through object_estimate; the Python step's strategy object otherwise)."""
    u = ctrl.unified
    out = {"settings": {k: v for k, v in u.cfg.items() if k != "prior_sd"}}
    if hasattr(ctrl, "object_estimate"):
        est = [ctrl.object_estimate(i) for i in range(3)]
        out.update(K_est_final=[e[0][2] for e in est], retuned_final=[e[2] for e in est])
    else:
        out.update(K_est_final=[th[2] for th in u.estimate], retunes=u.retunes,
                   B_final=list(ctrl.B[::4]), B_max_final=list(u.B_max))
    return out


EXPERIMENT = Experiment("2", "surface_following", exp_surface, options=("mismatch_pct", "animate"))

if __name__ == "__main__":
    main_one(EXPERIMENT, __doc__)
