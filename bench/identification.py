"""Accuracy / speed benchmark of pendulum-swing identification on generator logs (known truth).

Run:  python bench/identification.py [--seeds N] [--out bench/identification_results.md]
Cases: 12-bit encoder, 500 Hz, 20 s, 0.3 rad; a 4 s log (two cycles); 80 deg;
absolute Ieff given a scale measurement with 0.5% error (static torque, added mass, virtual
spring); a whole campaign (logs/examples) on 2 processes. Compared: the output-error fit,
the closed-form decrement seed alone, and least squares on numerical derivatives.
"""
from __future__ import annotations

import argparse
import math
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from derive.armload import load_arm  # noqa: E402
from derive.identification.fit import fit_swing, savgol_filter  # noqa: E402
from derive.identification.synthetic_logs import SwingSpec, generate, write_csv  # noqa: E402
from derive.identification.logs import load_log, load_campaign  # noqa: E402
from derive.identification.pendulum import pendulum_arm  # noqa: E402
from derive.identification import scale as S  # noqa: E402


def derivative_ls(fit):
    """Least squares on SG numerical derivatives: qdd = -As sin q - Ac cos q - d qd - c sgn(qd)."""
    t, q = fit.t, fit.q
    dt = float(np.median(np.diff(t)))
    w = max(7, int(0.1 * 2 * math.pi / math.sqrt(fit.values["a"]) / dt) | 1)
    v = savgol_filter(q, w, 3, deriv=1, delta=dt)
    acc = savgol_filter(q, w, 3, deriv=2, delta=dt)
    m = np.abs(v) > 0.05 * np.max(np.abs(v))
    A = np.column_stack([-np.sin(q[m]), -np.cos(q[m]), -v[m], -np.sign(v[m])])
    (As, Ac, d, c), *_ = np.linalg.lstsq(A, acc[m], rcond=None)
    return {"a": math.hypot(As, Ac), "d": d, "c": c}


def one(tmp, arm, spec):
    cols, meta, truth = generate(arm, spec)
    f = Path(tmp) / "swing.csv"
    write_csv(f, cols)
    lg = load_log(arm, f, meta)
    t0 = time.perf_counter()
    fit = fit_swing(lg)
    el = time.perf_counter() - t0
    return fit, truth, el, lg


def case(tmp, name, arm, make_spec, seeds):
    errs = {m: {k: [] for k in "adc"} for m in ("fit", "seed", "deriv")}
    times, fits_only = [], []
    within_sig = {k: 0 for k in "adc"}
    for s in seeds:
        fit, tr, el, _ = one(tmp, arm, make_spec(s))
        times.append(el)
        fits_only.append(fit.fit_seconds)
        dv = derivative_ls(fit)
        for k in "adc":
            errs["fit"][k].append(100 * abs(fit.values[k] / tr[k] - 1))
            sk = "stiffness" if k == "a" else k
            errs["seed"][k].append(100 * abs(fit.seed[sk] / tr[k] - 1))
            errs["deriv"][k].append(100 * abs(dv[k] / tr[k] - 1))
            within_sig[k] += abs(fit.values[k] - tr[k]) < 2 * fit.sigma[k]
    return name, errs, times, fits_only, within_sig, len(seeds)


def fmt_case(res, bounds):
    name, errs, times, fits_only, within, n = res
    L = [f"### {name} ({n} seeds)", "",
         "| method | G/Ieff err % (median / max) | Dv/Ieff err % | Cr/Ieff err % |",
         "| --- | --- | --- | --- |"]
    for m, label in (("fit", "output-error fit"), ("seed", "decrement seed alone"),
                     ("deriv", "LS on numerical derivatives")):
        cells = [f"{np.median(errs[m][k]):.3g} / {np.max(errs[m][k]):.3g}" for k in "adc"]
        L.append(f"| {label} | " + " | ".join(cells) + " |")
    bl = [f"{k}: bound {b}% -> {sum(e <= b for e in errs['fit'][k])}/{n} within"
          for k, b in zip("adc", bounds) if b]
    L += ["", "Issue bound (output-error fit): " + "; ".join(bl) + ".",
          "True value within the stated 2 sigma (residual correlation, mismatch, integrator): " +
          ", ".join(f"{k} {within[k]}/{n}" for k in "adc") + ".",
          f"Fit time per log (incl. 200-replicate bootstrap): median {np.median(times):.2f} s, "
          f"max {np.max(times):.2f} s (fit alone: median {np.median(fits_only):.2f} s).", ""]
    return L


def absolute_cases(tmp, seeds):
    """Ieff error given a scale measurement with +0.5% error."""
    arm = pendulum_arm()
    I_true = 0.497
    out = {"static torque": [], "added mass": [], "virtual spring": []}
    for s in seeds:
        base = SwingSpec("j", {}, duration=20, rate=500, counts_per_rev=4096, seed=s)
        fit, tr, _, lg = one(tmp, arm, base)
        tau = tr["Gm"] * math.sin(0.0 - tr["qe"])
        I, _ = S.from_static_torque(fit, {"torque": tau * 1.005, "angle": 0.0, "sigma": 0.005 * tau})
        out["static torque"].append(100 * abs(I / I_true - 1))
        ms = SwingSpec("j", {}, duration=20, rate=500, counts_per_rev=4096, seed=s + 100,
                       added_mass={"mass": 0.5, "position": [0.25, 0.0, 0.0]})
        fit2, tr2, _, lg2 = one(tmp, arm, ms)
        I2, _ = S.from_added_mass(arm, fit, fit2, {"mass": 0.5 * 1.005, "position": [0.25, 0.0, 0.0],
                                                   "sigma_mass": 0.0025}, 0, {})
        out["added mass"].append(100 * abs(I2 / I_true - 1))
        sp = SwingSpec("j", {}, kind="spring", stiffness=10.0, duration=20, rate=500,
                       counts_per_rev=4096, seed=s + 200)
        cols, meta, tr3 = generate(arm, sp)
        f = Path(tmp) / "spring.csv"
        write_csv(f, cols)
        meta["scale"] = {"method": "virtual_spring", "stiffness": 10.0 * 1.005, "sigma": 0.05,
                         "reference": "ref"}
        lg3 = load_log(arm, f, meta)
        fit3 = fit_swing(lg3, ref=fit)
        I3, _ = S.from_virtual_spring(fit3, meta["scale"])
        out["virtual spring"].append(100 * abs(I3 / I_true - 1))
    L = ["### Absolute Ieff with a scale measurement 0.5% off", "",
         "| scale method | Ieff err % (median / max) | within 1% |", "| --- | --- | --- |"]
    for k, v in out.items():
        L.append(f"| {k} | {np.median(v):.3g} / {np.max(v):.3g} | {sum(x <= 1 for x in v)}/{len(v)} |")
    return L + [""]


def campaign_case():
    from derive.identification.campaign import fit_all
    prior = load_arm(ROOT / "arms/tachi_dd3.toml")
    camp = load_campaign(ROOT / "logs/examples/campaign.toml", prior)
    t0 = time.perf_counter()
    fit_all(camp, n_boot=200, jobs=2)
    t_fit = time.perf_counter() - t0
    import subprocess
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        r = subprocess.run([sys.executable, "-m", "derive.identification", "--logs",
                            "logs/examples/campaign.toml", "--arm", "arms/tachi_dd3.toml",
                            "--out", f"{d}/id.toml"], cwd=ROOT, capture_output=True, text=True)
    t_cli = time.perf_counter() - t0
    assert r.returncode == 0, r.stderr
    return ["### Campaign (logs/examples: 9 logs, 200 Hz, 15 s)", "",
            f"- fit_all on 2 processes: {t_fit:.2f} s",
            f"- whole CLI run (process start, fits, least squares, rank analysis, suggestions, "
            f"validation, arm file; no plots): {t_cli:.2f} s", ""]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--out", default=str(ROOT / "bench/identification_results.md"))
    a = ap.parse_args()
    seeds = list(range(1, a.seeds + 1))
    arm = pendulum_arm()
    L = ["# Pendulum-swing identification benchmark", "",
         f"Command: `python bench/identification.py --seeds {a.seeds}`  ",
         f"Machine: {platform.machine()}, Python {platform.python_version()}, "
         f"load average at start {open('/proc/loadavg').read().split()[0] if Path('/proc/loadavg').exists() else '?'}  ",
         "Pendulum (derive/identification/pendulum.py): G/Ieff = 9.87 s^-2 (period 2 s), "
         "Dv/Ieff = 0.1 s^-1, Cr/Ieff = 0.05 s^-2; release transient 0.5 rad/s^2 for 40 ms, "
         "sample jitter 20 us, encoder grid phase random per seed.", ""]
    with tempfile.TemporaryDirectory() as tmp:
        L += fmt_case(case(tmp, "12-bit encoder, 500 Hz, 20 s, 0.3 rad", arm,
                           lambda s: SwingSpec("j", {}, amplitude=0.3, duration=20, rate=500,
                                               counts_per_rev=4096, seed=s), seeds),
                      (0.05, 0.5, 0.5))
        L += fmt_case(case(tmp, "4 s log (two cycles), 12-bit, 500 Hz, 0.3 rad", arm,
                           lambda s: SwingSpec("j", {}, amplitude=0.3, duration=4, rate=500,
                                               counts_per_rev=4096, seed=s), seeds),
                      (None, 3, 3))
        L += fmt_case(case(tmp, "large amplitude 80 deg, 12-bit, 500 Hz, 20 s", arm,
                           lambda s: SwingSpec("j", {}, amplitude=math.radians(80), duration=20,
                                               rate=500, counts_per_rev=4096, seed=s),
                           seeds[:max(3, len(seeds) // 2)]), (0.05, 0.5, 0.5))
        L += absolute_cases(tmp, seeds[:max(3, len(seeds) // 2)])
    L += campaign_case()
    Path(a.out).write_text("\n".join(L) + "\n")
    print("\n".join(L))


if __name__ == "__main__":
    main()
