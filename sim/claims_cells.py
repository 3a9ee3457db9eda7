"""One cell of the claims map (sim.exp_claims): one claim of the paper at one control period,
actuation delay and contact stiffness, judged by the experiment's own pass criterion.

Each claim runs its experiment's function (or the experiment's own building block) with the
cell's settings and reads that experiment's ``pass`` checks; nothing of a criterion is
restated here. The horizons are the experiments' ``--fast`` versions (short pushes and
sweeps) so that the whole map fits in minutes; the stability cells run the map's full
1 s press.

Claims (CLAIMS), with the stiffness each one sweeps:

* ``fig4_compliance`` -- experiment 1 (sim.exp_compliance): both force/displacement slopes
  within 2 % of K, stable; the hand's stiffness.
* ``fig6_surface`` -- experiment 2 (sim.exp_surface): normal force within 15 % of the
  expected force away from the ball, no contact loss over 20 ms, the ball touched and passed
  stably; the wall's stiffness (expected force: K_r and the wall in series).
* ``fig6_unified`` -- the same with the paper's unified strategy on (runtime.unified:
  contact detection, object estimate, eq. 27* retune bounded by the loop delay).
* ``fig8_collision`` -- experiment 3 (sim.exp_collision.fig8_pass): the low target inertia
  (0.3 kg, acceleration feedback on) lowers both the impact peak and the pendulum's swing by
  more than FIG8_MARGIN against the arm's own inertia (feedback off); the ball's stiffness.
  Estimator cut-offs: the experiment's 80 / 60 Hz or the period's Nyquist fractions, the
  higher (a faster loop estimates a wider band).
* ``eq27_retuned`` / ``eq27_bounded`` -- experiment 5 (sim.exp_stability, classify_contact):
  the press into a stiff surface settles after the eq. 27* retune, unbounded / capped at the
  loop-delay limit; the surface's stiffness.

Delays (DELAYS): ``none`` (the torque written at the sample instant) and ``one_sample`` (one
control period, as on the paper's hardware).
"""
from __future__ import annotations

import os
import tempfile
import time
import warnings

from .scenario import nyquist_cutoffs

FIG8_MARGIN = 0.10        # fraction: Fig. 8's reductions must exceed 10 %
M_LOW = 0.3               # kg: Fig. 8's low target inertia (experiment 3)
COLLISION_CUTOFFS = (80.0, 60.0)   # Hz: experiment 3's velocity / acceleration cut-offs
DELAYS = ("none", "one_sample")
CLAIMS = {
    "fig4_compliance": {"title": "Fig. 4: slope within 2 % of K", "stiffness": "hand",
                        "experiment": "1_compliance"},
    "fig6_surface": {"title": "Fig. 6: wall force within 15 %, ball passed", "stiffness": "wall",
                     "experiment": "2_surface_following"},
    "fig6_unified": {"title": "Fig. 6 with the unified strategy (the paper's remedy)",
                     "stiffness": "wall", "experiment": "2_surface_following"},
    "fig8_collision": {"title": f"Fig. 8: impact peak and swing > {100 * FIG8_MARGIN:.0f} % lower "
                                "with low M", "stiffness": "ball", "experiment": "3_collision"},
    "eq27_retuned": {"title": "eqs. 27-28: stiff contact stable after the eq. 27* retune",
                     "stiffness": "surface", "experiment": "5_stability_map"},
    "eq27_bounded": {"title": "eqs. 27-28 with the retune capped at the loop-delay limit",
                     "stiffness": "surface", "experiment": "5_stability_map"},
}
STAB_DURATION = 1.0       # s: the stability map's full press


def delay_arg(delay):
    """The simulator's compute_delay for a DELAYS name."""
    if delay not in DELAYS:
        raise ValueError(f"unknown delay {delay!r} (known: {', '.join(DELAYS)})")
    return 0.0 if delay == "none" else "one_sample"


def _fig4(T, delay, k, out):
    from .exp_compliance import exp_compliance
    r = exp_compliance(out, fast=True, k_hand=k, period=T, compute_delay=delay_arg(delay),
                       figure=False)
    errs = [a["slope_rel_error"] for a in r["axes"].values()]
    return r["pass"], {"slope_rel_error_max": max(errs, key=abs),
                       "slope_rel_errors": errs}


def _fig6(T, delay, k, out, unified=None):
    from .exp_surface import SURFACE, exp_surface
    r = exp_surface(out, fast=True, cfg=dict(SURFACE, k_wall=k, series_wall=True), period=T,
                    compute_delay=delay_arg(delay), unified=unified, figure=False)
    m = {"normal_force_band": r["normal_force_max_rel_deviation_away_from_ball"],
         "peak_force_on_ball_N": r["peak_force_on_ball_N"],
         "longest_contact_loss_away_s": r["longest_contact_loss_away_s"],
         "expected_normal_force_N": r["expected_normal_force_N"]}
    if "unified" in r:
        m["unified"] = r["unified"]
    return r["pass"], m


def collision_cfg(T, delay, k):
    """Experiment 3's configuration at period T with the cell's delay and ball stiffness."""
    from .exp_collision import COLLISION
    fv, fa = nyquist_cutoffs(T)
    return dict(COLLISION, k_ball=k, compute_delay=delay_arg(delay),
                velocity_cutoff=max(COLLISION_CUTOFFS[0], fv),
                accel_cutoff=max(COLLISION_CUTOFFS[1], fa))


def _fig8(T, delay, k, out):
    from .exp_collision import fig8_pass, strike_pair
    cfg = collision_cfg(T, delay, k)
    lo, hi = strike_pair(M_LOW, cfg=cfg, period=T)
    ok = fig8_pass(lo, hi, FIG8_MARGIN)
    ok["stable"] = all(not o["diverged"] and o["fault"] == 0 for o in (lo, hi))

    def red(key):
        return 1.0 - lo[key] / hi[key] if hi.get(key) else None
    return ok, {"peak_reduction": red("peak_force_N"), "swing_reduction": red("swing_deg"),
                "peak_force_N": [lo["peak_force_N"], hi["peak_force_N"]],
                "swing_deg": [lo["swing_deg"], hi["swing_deg"]],
                "cutoffs_Hz": [cfg["velocity_cutoff"], cfg["accel_cutoff"]]}


def _eq27(T, delay, k, out, variant):
    from .exp_stability import stab_cell
    setting = "nyquist_no_delay" if delay == "none" else "nyquist_one_sample"
    c = stab_cell((variant, setting, k, T, STAB_DURATION))
    return {"stable": c["stable"]}, {k_: c.get(k_) for k_ in (
        "B", "delay_limit_B", "B_tau_over_m", "reason", "F_mean_late", "F_ss")}


RUNNERS = {
    "fig4_compliance": _fig4,
    "fig6_surface": _fig6,
    # the strategy's delay bound for the loop's own delay (None: one period)
    "fig6_unified": lambda T, d, k, out: _fig6(T, d, k, out, unified={
        "compute_delay": 0.0 if d == "none" else None}),
    "fig8_collision": _fig8,
    "eq27_retuned": lambda T, d, k, out: _eq27(T, d, k, out, "retuned"),
    "eq27_bounded": lambda T, d, k, out: _eq27(T, d, k, out, "bounded"),
}
assert set(RUNNERS) == set(CLAIMS)


def run_cell(job):
    """job = (claim, period s, delay name, stiffness N/m) -> the cell: ``holds`` (every
    check of the claim's criterion), the checks, the measures behind them, the wall time.
    An exception in a run is a cell that does not hold, with the error named."""
    claim, T, delay, k = job
    warnings.simplefilter("ignore", category=UserWarning)
    cell = {"claim": claim, "period_s": float(T), "delay": delay, "stiffness_N_per_m": float(k)}
    t0 = time.time()
    with tempfile.TemporaryDirectory(prefix="claims_") as out:
        try:
            checks, measures = RUNNERS[claim](T, delay, k, out)
            cell.update(holds=bool(all(checks.values())), checks={a: bool(b) for a, b in checks.items()},
                        measures=measures)
        except (ArithmeticError, ValueError, IndexError) as e:     # LinAlgError is a ValueError
            cell.update(holds=False, checks={}, measures={},
                        error=f"{type(e).__name__}: {e}".splitlines()[0][:200])
    cell["wall_time_s"] = time.time() - t0
    return cell


def quiet():
    """Silence the experiments' log lines in a worker process (stdout to /dev/null)."""
    import sys
    sys.stdout = open(os.devnull, "w")
