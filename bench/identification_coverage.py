"""Calibration of the stated uncertainties: seeded synthetic identification campaigns.

Run:  python bench/identification_coverage.py [--seeds 4] [--out bench/identification_coverage.md]

Each campaign is the calibration target: tachi_dd3 truth (logs/examples' truth arm), a prior
with every inertia and friction value +-30 % off (masses and COMs +-5 %), 7 swings of
20 s at 500 Hz (a static-torque elbow, an added-mass shoulder pair, two waist virtual
springs), run through the command line exactly as a user would (in-process `main`).
Cases: encoder 4096 / 65536 counts/rev x friction model standard (ideal Coulomb, what
the fitter assumes), creep (tanh soft Coulomb), Stribeck (1.2 x breakaway), and 10x
timing jitter (200 us). Reported per quantity: the worst and the median |error|, and
the fraction of truths within the stated 2 sigma (coverage), per case and overall.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import platform
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from derive.armload import load_arm  # noqa: E402
from derive.identification.cli import main  # noqa: E402
from derive.identification.synthetic_logs import (example_truth_arm, perturbed_prior,  # noqa: E402
                                                  target_specs, write_campaign)

CASES = [(4096, "standard"), (65536, "standard"), (4096, "creep"), (65536, "creep"),
         (65536, "stribeck"), (65536, "jitter")]
RATIO = {"a": "G/I", "d": "Dv/I", "c": "Cr/I", "k": "K/I"}


def run_campaign(tmp, cpr, case, seed, boot=0, jobs=2):
    """One campaign: returns (records, info). A record is (quantity, error_rel, z)."""
    prior_src = load_arm(ROOT / "arms/tachi_dd3.toml")
    truth, _ = example_truth_arm(prior_src)
    prior, prior_text = perturbed_prior(truth, 0.3, seed)
    d = Path(tmp) / f"{case}_{cpr}_{seed}"
    d.mkdir(parents=True, exist_ok=True)
    (d / "prior.toml").write_text(prior_text)
    man, truths = write_campaign(truth, target_specs(cpr=cpr, seed=seed, case=case), d, seed)
    out = d / "identified.toml"
    so, se = io.StringIO(), io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(so), contextlib.redirect_stderr(se):
        rc = main(["--logs", str(man), "--arm", str(d / "prior.toml"), "--out", str(out),
                   "--boot", str(boot), "--jobs", str(jobs), "--no-suggest",
                   "--accept-poor-fits"])
    wall = time.perf_counter() - t0
    info = {"rc": rc, "written": out.exists(), "wall": wall, "stderr": se.getvalue(),
            "warnings": [ln for ln in se.getvalue().splitlines() if ln.startswith("warning")]}
    recs = []
    if not out.exists():
        return recs, info
    doc = tomllib.loads(out.read_text())
    prov = doc["provenance"]
    info["fit_seconds"] = [ent["fit_seconds"] for ent in prov["log"]]
    info["adjusted"] = bool(prov.get("adjusted_for_consistency"))
    for ent in prov["log"]:
        tr = truths[ent["name"]]
        for k in ("a", "d", "c", "k"):
            if k in ent and tr.get(k):
                e = ent[k] - tr[k]
                recs.append((f"per-swing {RATIO[k]}", e / tr[k], e / ent["sigma_" + k]))
        if "Ieff_arm" in ent:
            e = ent["Ieff_arm"] - tr["Ieff"]
            recs.append(("arm file Ieff", e / tr["Ieff"], e / max(ent["sigma_Ieff_arm"], 1e-300)))
    unc = prov["uncertainty"]
    for jt, jtrue in zip(doc["joint"], truth.joints):
        for key, true in (("viscous_friction", jtrue.viscous_friction),
                          ("coulomb_friction", jtrue.coulomb_friction)):
            name = f"{jt['name']}.{key}"
            if name in unc:
                e = jt[key] - true
                recs.append((f"arm file {'Dv' if key[0] == 'v' else 'Cr'}", e / true,
                             e / max(unc[name], 1e-300)))
    return recs, info


def summarise(recs):
    out = {}
    for q, e, z in recs:
        out.setdefault(q, []).append((abs(e), abs(z)))
    rows = {}
    for q, v in out.items():
        a = np.array(v)
        rows[q] = (float(np.max(a[:, 0])), float(np.median(a[:, 0])),
                   float(np.mean(a[:, 1] <= 2.0)), len(a))
    return rows


ORDER = ["per-swing G/I", "per-swing Dv/I", "per-swing Cr/I", "per-swing K/I", "arm file Ieff",
         "arm file Dv", "arm file Cr"]


def table(rows, title):
    L = [f"### {title}", "", "| quantity | n | max abs error % | median abs error % | "
         "within 2 sigma |", "| --- | --- | --- | --- | --- |"]
    for q in ORDER:
        if q in rows:
            mx, md, cov, n = rows[q]
            L.append(f"| {q} | {n} | {100 * mx:.3g} | {100 * md:.2g} | {100 * cov:.0f} % |")
    return L + [""]


def targets(per_case, infos):
    """The issue's targets table: standard friction against soft friction (creep)."""
    groups = {"standard friction": "standard", "soft friction (creep)": "creep"}
    L = ["### Issue 13 targets (4096 and 65536 counts/rev pooled)", "",
         "| quantity | standard friction | soft friction (creep) |", "| --- | --- | --- |"]
    cells = {}
    for label, case in groups.items():
        rows = {}
        for (cpr, c), r in per_case.items():
            if c != case:
                continue
            for q, (mx, md, cov, n) in r.items():
                a = rows.setdefault(q, [0.0, 0.0, 0])
                a[0] = max(a[0], mx)
                a[1] += cov * n
                a[2] += n
        cells[label] = rows
    def fmt(rows, qs):
        return ", ".join(f"{100 * rows[q][0]:.2g} %" for q in qs if q in rows)
    per = ["per-swing G/I", "per-swing Dv/I", "per-swing Cr/I"]
    ab = ["arm file Ieff", "arm file Dv", "arm file Cr"]
    L.append("| max per-swing error G/I, Dv/I, Cr/I | "
             + " | ".join(fmt(cells[g], per) for g in groups) + " |")
    L.append("| max absolute error Ieff, Dv, Cr (arm file) | "
             + " | ".join(fmt(cells[g], ab) for g in groups) + " |")
    def cov(rows):
        k = sum(v[1] for v in rows.values())
        n = sum(v[2] for v in rows.values())
        return f"{100 * k / max(n, 1):.0f} % of {n}"
    L.append("| truth within the stated 2 sigma (all quantities) | "
             + " | ".join(cov(cells[g]) for g in groups) + " |")
    w = {g: [i[3] for i in infos if i[1] == c] for g, c in groups.items()}
    L.append("| arm file written | " + " | ".join(
        f"{sum(x['written'] for x in w[g])} of {len(w[g])}"
        + (f" ({sum(bool(x['warnings']) for x in w[g])} with warnings)" if w[g] else "")
        for g in groups) + " |")
    return L + [""]


def main_bench(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--out", default=str(ROOT / "bench/identification_coverage.md"))
    a = ap.parse_args(argv)
    allrecs, per_case, infos = [], {}, []
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for cpr, case in CASES:
            recs_c = []
            for seed in range(a.seeds):
                recs, info = run_campaign(tmp, cpr, case, seed)
                infos.append((cpr, case, seed, info))
                recs_c += recs
                print(f"{case:9s} {cpr:6d} seed {seed}: rc {info['rc']}, written "
                      f"{info['written']}, {info['wall']:.2f} s, {len(info['warnings'])} warnings",
                      flush=True)
            per_case[(cpr, case)] = summarise(recs_c)
            allrecs += recs_c
    total = time.perf_counter() - t0
    n = len(infos)
    written = sum(i[3]["written"] for i in infos)
    walls = [i[3]["wall"] for i in infos]
    L = ["# Identification: calibration of the stated uncertainties", "",
         f"Command: `python bench/identification_coverage.py --seeds {a.seeds}` "
         f"({n} campaigns, {total:.0f} s, {platform.processor() or platform.machine()}, "
         f"Python {platform.python_version()}).", "",
         "Each campaign: tachi_dd3 truth, prior +-30 % on every inertia and friction value, "
         "7 swings (20 s, 500 Hz) incl. an added-mass pair and two waist virtual springs, "
         "through the command line (`--boot 0 --jobs 2 --no-suggest --accept-poor-fits`). "
         "Errors are relative to the truth; coverage is the fraction of truths within the "
         "stated 2 sigma.", "",
         f"Arm file written: {written} of {n} campaigns. Campaign wall time (fit + solve + "
         f"write, 2 processes): median {np.median(walls):.2f} s, max {max(walls):.2f} s.", ""]
    fit_s = [x for i in infos for x in i[3].get("fit_seconds", [])]
    L += [f"Per-log fit time (one process of two busy): median {np.median(fit_s):.2f} s, "
          f"max {max(fit_s):.2f} s over {len(fit_s)} logs. Campaigns in which the consistent "
          f"solve had to move a link: {sum(i[3].get('adjusted', False) for i in infos)}.", ""]
    L += targets(per_case, infos)
    L += table(summarise(allrecs), f"All cases ({n} campaigns)")
    for (cpr, case), rows in per_case.items():
        L += table(rows, f"{case}, {cpr} counts/rev ({a.seeds} campaigns)")
    Path(a.out).write_text("\n".join(L))
    print("\n".join(L))
    return 0 if written == n else 1


if __name__ == "__main__":
    raise SystemExit(main_bench())
