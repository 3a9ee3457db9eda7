"""Figures and the docs' table of the claims map (sim.exp_claims results)."""
from __future__ import annotations

import numpy as np

from . import plots
from .claims_cells import CLAIMS, DELAYS

DELAY_LABEL = {"none": "no actuation delay", "one_sample": "one-sample actuation delay"}


def _label(c):
    """The short number written in a cell: the claim's deciding measure."""
    m = c.get("measures", {})
    if "error" in c:
        return "err"
    if c["claim"] == "fig4_compliance" and m.get("slope_rel_error_max") is not None:
        return f"{100 * m['slope_rel_error_max']:+.1f}%"
    if c["claim"].startswith("fig6") and m.get("normal_force_band") is not None:
        return f"{100 * m['normal_force_band']:.0f}%"
    if c["claim"] == "fig8_collision" and m.get("peak_reduction") is not None:
        return f"{100 * m['peak_reduction']:.0f}/{100 * m['swing_reduction']:.0f}"
    if c["claim"].startswith("eq27") and m.get("B") is not None:
        return f"B{m['B']:.0f}"
    return ""


NOTE = {"fig4_compliance": "cell: worst slope error", "fig6_surface": "cell: wall-force band",
        "fig6_unified": "cell: wall-force band", "fig8_collision": "cell: peak / swing reduction %",
        "eq27_retuned": "cell: target B [N s/m]", "eq27_bounded": "cell: target B [N s/m]"}


def map_figure(out, res):
    """Claim (rows) x delay (columns) panels, each a period x stiffness grid: green holds,
    red fails, the boundary of the region, the deciding measure written in each cell."""
    plt = plots.pyplot()
    Ts = res["grid"]["periods_s"]
    ks = res["grid"]["stiffness_N_per_m"]
    names = list(CLAIMS)
    fig, axs = plt.subplots(len(names), len(DELAYS), figsize=(11, 2.3 * len(names) + 0.8),
                            squeeze=False)
    from matplotlib.colors import ListedColormap
    cmap = ListedColormap(["#f4c7c3", "#c8e6c9"])
    for r, name in enumerate(names):
        for col, d in enumerate(DELAYS):
            ax = axs[r, col]
            cells = {(c["period_s"], c["stiffness_N_per_m"]): c for c in res["cells"]
                     if c["claim"] == name and c["delay"] == d}
            H = np.array([[float(cells[(T, k)]["holds"]) if (T, k) in cells else np.nan for k in ks]
                          for T in Ts])
            ax.imshow(H, cmap=cmap, vmin=0, vmax=1, aspect="auto", origin="upper")
            for i, T in enumerate(Ts):
                for j, k in enumerate(ks):
                    if (T, k) in cells:
                        ax.text(j, i, _label(cells[(T, k)]), ha="center", va="center", fontsize=7)
            reg = res["claims"][name]["regions"][d]
            for Tstar, k0, k1 in reg["rectangles"]:          # the region's outline
                i0, j0, j1 = Ts.index(Tstar), ks.index(k0), ks.index(k1)
                ax.add_patch(plt.Rectangle((j0 - 0.5, i0 - 0.5), j1 - j0 + 1, len(Ts) - i0,
                                           fill=False, lw=2, ec="k"))
            ax.set_xticks(range(len(ks)))
            ax.set_xticklabels([f"{k:.0e}".replace("+0", "") for k in ks], fontsize=7)
            ax.set_yticks(range(len(Ts)))
            ax.set_yticklabels([f"{1e3 * T:g}" for T in Ts], fontsize=7)
            if col == 0:
                ax.set_ylabel(f"{name}\nperiod T [ms]", fontsize=8)
            if r == len(names) - 1:
                ax.set_xlabel(f"contact stiffness [N/m] ({CLAIMS[name]['stiffness']})", fontsize=8)
            else:
                ax.set_xlabel(f"{CLAIMS[name]['stiffness']} stiffness [N/m]", fontsize=7)
            ax.set_title(f"{CLAIMS[name]['title']}\n{DELAY_LABEL[d]}; {NOTE[name]}", fontsize=7.5)
    fig.suptitle("Claims map: where each claim holds (green) over control period, contact "
                 "stiffness and actuation delay; black outline: the region 'T <= T*, contact <= k*'",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.98))
    return plots.save(fig, out, "fig_claims_map.png", dpi=80)


def fig8_figure(out, res):
    """Fig. 8 across periods: the impact-peak and swing reductions (left) beside the inertia
    rendered over the impact band (right)."""
    plt = plots.pyplot()
    f8 = res["fig8_across_periods"]
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    style = {"none": "-", "one_sample": "--"}
    for d in DELAYS:
        rows = [x for x in f8["rows"] if x["delay"] == d]
        T = [1e3 * x["period_s"] for x in rows]
        for key, color, lab in (("peak_reduction", "tab:red", "impact peak"),
                                ("swing_reduction", "tab:blue", "swing")):
            a.plot(T, [100 * (x[key] if x[key] is not None else np.nan) for x in rows], "o" + style[d],
                   color=color, label=f"{lab}, {DELAY_LABEL[d]}")
        b.plot(T, [x["M_rendered_3_20Hz"] if x["M_rendered_3_20Hz"] is not None else np.nan for x in rows],
               "s" + style[d], color="tab:purple", label=f"rendered M (3-20 Hz), {DELAY_LABEL[d]}")
    a.axhline(10.0, color="k", lw=0.8, ls=":", label="claim's margin (10 %)")
    a.set_xscale("log")
    a.set_xlabel("control period T [ms]")
    a.set_ylabel("reduction with M = 0.3 kg vs feedback off [%]")
    a.set_title(f"(a) Fig. 8 across periods (ball {f8['ball_stiffness_N_per_m']:.0e} N/m)", fontsize=9)
    a.legend(fontsize=7)
    b.axhline(f8["M_target_kg"], color="k", lw=1.5, label="target M")
    b.axhline(f8["arm_mass_x_kg"], color="k", ls=":", label="arm's own apparent mass")
    b.set_xscale("log")
    b.set_xlabel("control period T [ms]")
    b.set_ylabel("apparent inertia over 3-20 Hz [kg]")
    b.set_title("(b) the inertia the impact feels (sim.exp_impedance at each period)", fontsize=9)
    b.legend(fontsize=7)
    for ax in (a, b):
        ax.set_xticks([1e3 * t for t in res["grid"]["periods_s"]])
        ax.set_xticklabels([f"{1e3 * t:g}" for t in res["grid"]["periods_s"]])
        ax.minorticks_off()
    fig.tight_layout()
    return plots.save(fig, out, "fig_claims_fig8_periods.png", dpi=90)


def table(res):
    """The docs' markdown table: claim | no delay | one-sample delay (the statements)."""
    lines = ["| claim | no actuation delay | one-sample actuation delay |", "| --- | --- | --- |"]
    for name, c in res["claims"].items():
        lines.append(f"| {c['title']} (`{name}`) | {c['statement']['none']} | {c['statement']['one_sample']} |")
    return "\n".join(lines)


def fig8_table(res):
    """The docs' table of Fig. 8 across periods: reductions and the rendered inertia."""
    f8 = res["fig8_across_periods"]
    Ts = res["grid"]["periods_s"]
    lines = ["| delay | " + " | ".join(f"T = {1e3 * T:g} ms" for T in Ts) + " |",
             "| --- |" + " --- |" * len(Ts)]
    for d in DELAYS:
        rows = [f8["by_setting"][f"{d}/{1e3 * T:g}ms"] for T in Ts]
        cell = [f"{100 * r['peak_reduction']:.1f} % / {100 * r['swing_reduction']:.1f} % / "
                f"{r['M_rendered_3_20Hz']:.2f} kg" + (" **holds**" if r["holds"] else "")
                if r["peak_reduction"] is not None and r["M_rendered_3_20Hz"] is not None else "n/a"
                for r in rows]
        lines.append(f"| {DELAY_LABEL[d]} | " + " | ".join(cell) + " |")
    return "\n".join(lines)
