"""Experiment 1 (paper Fig. 4): compliance control; a soft hand pushes the tool along x, then
along z, and the force/displacement slope is compared with the commanded K."""
from __future__ import annotations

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

def exp_compliance(out, fast=False, mismatch_pct=0.0, coulomb="smooth", Tp=None, dt=3.5e-4,
                   K=(600.0, 600.0, 1000.0), k_hand=3000.0, compute_delay=0.0, cutoffs=None,
                   animate=False, period=PERIOD, figure=True):
    """Fig. 4: compliance control; a soft hand pushes the tool along x, then along z.

    period: the control period, s (cut-offs at its Nyquist fractions unless `cutoffs`);
    figure=False skips the PNG (sim.exp_claims runs it many times)."""
    log("[1] compliance (Fig. 4) ...")
    arm = true_arm()
    model = controller_model(mismatch_pct)
    M = (1.0, 1.0, 1.0)                           # kg
    X0 = list(X_HOME)
    q0 = ik_cartesian(arm, X0, Q_GUESS)
    if Tp is None:
        Tp = 3.5 if fast else 8.0                 # s per push (load + unload)
    b_hand, gap = 5.0, 0.003
    d_max = 0.03                                  # m, aimed displacement
    pushes = [("horizontal", 0, (-1.0, 0.0, 0.0), 0.3),
              ("vertical", 2, (0.0, 0.0, -1.0), 0.3 + Tp + 0.3)]

    def hand_path(u, t_on, Kax):        # out along u by amp and back over Tp
        return envs.RaisedCosinePath(X0, u, t_on, Tp, gap + d_max * (Kax + k_hand) / k_hand, gap)

    hands = [envs.Hand(hand_path(u, t_on, K[ax]), k=k_hand, b=b_hand, direction=u)
             for _, ax, u, t_on in pushes]
    env = envs.Combined(*hands)
    ctrl = make_controller(model, **cutoff_kw(cutoffs), space="cartesian", M=M, K=K, X_hold=X0,
                           period=period)
    sim = Simulator(arm, ctrl, env, q0=q0, dt=dt, coulomb=coulomb, compute_delay=compute_delay)
    T_end = pushes[-1][3] + Tp + 0.3
    res = sim.run(T_end)
    Fc = res.at_ctrl(res.F)                       # true force at control instants
    xc = res.at_ctrl(res.x)
    vc = res.at_ctrl(res.v)
    disp = xc - np.asarray(X0)
    out_r = {"K_commanded": K, "M": M, "hand_stiffness": k_hand, "push_duration_s": Tp,
             "mismatch_pct": mismatch_pct, "axes": {}}
    tc = res.tc
    for name, ax, u, t_on in pushes:
        uu = np.asarray(u)
        sel = (tc > t_on) & (tc < t_on + Tp)
        f_true = Fc[sel] @ uu                     # force along the push, N
        f_est = res.Fe_est[sel] @ uu
        d = disp[sel] @ uu                        # displacement along the push, m
        dv = vc[sel] @ uu
        contact = f_true > 0.3
        load = (tc[sel] - t_on) < Tp / 2.0         # the hand moves in during the first half
        A = np.column_stack([d[contact], np.ones(contact.sum())])
        slope, icpt = np.linalg.lstsq(A, f_true[contact], rcond=None)[0]
        # hysteresis-loop fit: one slope, separate offsets for the loading and unloading
        # branches (Coulomb friction shifts them by +-f_c), plus the damping term B*v
        A2 = np.column_stack([d, dv, load, ~load]).astype(float)[contact]
        slope2, bfit, c_load, c_unload = np.linalg.lstsq(A2, f_true[contact], rcond=None)[0]
        slope_est = np.linalg.lstsq(A, f_est[contact], rcond=None)[0][0]
        # branch slopes: loading and unloading separately, over 10..90 % of the maximum
        # displacement (Coulomb friction offsets each branch by a constant; the turnaround,
        # where friction reverses at constant displacement, is left out)
        dm = d.max()
        mid = contact & (d > 0.1 * dm) & (d < 0.9 * dm)
        br = []
        for m in (mid & load, mid & ~load):
            Ab = np.column_stack([d[m], np.ones(m.sum())])
            br.append(float(np.linalg.lstsq(Ab, f_true[m], rcond=None)[0][0]))
        slope_br = 0.5 * (br[0] + br[1])
        other = [i for i in range(3) if i != ax]
        out_r["axes"][name] = {
            "axis": "xyz"[ax], "K": K[ax],
            "slope_N_per_m": slope_br, "slope_rel_error": slope_br / K[ax] - 1.0,
            "slope_loading_N_per_m": br[0], "slope_unloading_N_per_m": br[1],
            "slope_all_points_N_per_m": float(slope),
            "slope_all_points_rel_error": float(slope / K[ax] - 1.0),
            "loop_fit_slope_N_per_m": float(slope2), "loop_fit_rel_error": float(slope2 / K[ax] - 1.0),
            "loop_fit_damping_Ns_per_m": float(bfit),
            "loop_fit_friction_band_N": float(c_load - c_unload),
            "slope_of_estimated_force_N_per_m": float(slope_est),
            "max_displacement_m": float(d.max()), "max_force_N": float(f_true.max()),
            "cross_axis_displacement_max_m": float(np.abs(disp[sel][:, other]).max()),
            "estimate_rms_error_N": rms(res.Fe_est[sel][contact] - Fc[sel][contact]),
            "_plot": (d, f_true, f_est)}
    err = (res.Fe_est - Fc)[tc > 0.2]             # after the start-up transient
    busy = np.linalg.norm(Fc[tc > 0.2], axis=1) > 0.3
    out_r["estimate_rms_error_N"] = {"per_axis_xyz": [rms(err[:, i]) for i in range(3)],
                                     "norm_all": rms(np.linalg.norm(err, axis=1)),
                                     "norm_in_contact": rms(np.linalg.norm(err[busy], axis=1)),
                                     "peak_true_force_N": float(np.abs(Fc).max())}
    out_r["slope_definition"] = (
        "mean of the least-squares slopes of the loading and the unloading branch of the "
        "force/displacement loop, each over 10-90 % of the maximum displacement (damping and "
        "Coulomb friction shift the two branches in opposite directions; the mean cancels it); "
        "slope_all_points is one line through every in-contact sample")
    out_r["period_s"] = period
    out_r["pass"] = {"slope_within_2pct": all(abs(a["slope_rel_error"]) < 0.02
                                              for a in out_r["axes"].values()),
                     "stable": not res.diverged and res.fault == 0}
    if not figure:
        for a in out_r["axes"].values():
            a.pop("_plot")
        return out_r
    # ---- figure
    plt = plots.pyplot()
    fig, axs = plt.subplots(1, 3, figsize=(13, 3.9))
    for k, (name, ax, u, t_on) in enumerate(pushes):
        a = out_r["axes"][name]
        d, f_true, f_est = a.pop("_plot")
        dd = np.linspace(0, d.max(), 10)
        axs[k].plot(d * 1e3, f_est, ".", ms=2, color="tab:orange", alpha=0.5,
                    label="sensorless estimate $F_e$ (eq. 1)")
        axs[k].plot(d * 1e3, f_true, "-", color="tab:blue", lw=1.2, label="true contact force")
        axs[k].plot(dd * 1e3, K[ax] * dd, "k--", lw=1, label=f"commanded K = {K[ax]:.0f} N/m")
        axs[k].set_xlabel(f"displacement from equilibrium along push ({name}, {'-x' if ax == 0 else '-z'}) [mm]")
        axs[k].set_ylabel("reaction force along push [N]")
        axs[k].set_title(f"{name}: fitted slope {a['slope_N_per_m']:.1f} N/m "
                         f"({100 * a['slope_rel_error']:+.2f} %)")
        axs[k].legend(loc="upper left")
    axs[2].plot(tc, Fc[:, 0], color="tab:blue", lw=1, label="true $F_x$")
    axs[2].plot(tc, res.Fe_est[:, 0], color="tab:cyan", lw=0.8, ls="--", label="estimated $F_x$")
    axs[2].plot(tc, Fc[:, 2], color="tab:red", lw=1, label="true $F_z$")
    axs[2].plot(tc, res.Fe_est[:, 2], color="tab:pink", lw=0.8, ls="--", label="estimated $F_z$")
    axs[2].set_xlabel("time [s]")
    axs[2].set_ylabel("force on the tool [N]")
    axs[2].set_title(f"force estimate, RMS error {out_r['estimate_rms_error_N']['norm_in_contact']:.2f} N in contact")
    axs[2].legend(loc="lower left")
    fig.suptitle("Experiment 1 (paper Fig. 4): compliance control, a hand pushes the end-effector; "
                 f"M = {M[0]:g} kg, critical damping, T = {period * 1e3:g} ms", fontsize=10)
    fig.tight_layout()
    out_r["figure"] = plots.save(fig, out, "fig4_compliance.png")
    if animate:
        from . import animations
        out_r["animation"] = animations.compliance(res, f"{out}/anim_compliance.gif",
                                                    video=animate == "video")
    for name, a in out_r["axes"].items():
        log(f"    {name}: slope {a['slope_N_per_m']:.2f} N/m vs K {a['K']:.0f} "
             f"({100 * a['slope_rel_error']:+.2f} %), estimate RMS {a['estimate_rms_error_N']:.3f} N")
    return out_r


EXPERIMENT = Experiment("1", "compliance", exp_compliance, options=("mismatch_pct", "animate"))

if __name__ == "__main__":
    main_one(EXPERIMENT, __doc__)
