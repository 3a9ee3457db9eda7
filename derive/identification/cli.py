"""Command line: python -m derive.identification --logs MANIFEST --arm PRIOR --out OUT.toml

Prints the per-swing ratios and absolute values and the arm-parameter table with
uncertainties, writes OUT.toml (an arm file with [provenance]) atomically, and PNG plots
with --plots DIR. Bad input: one line per problem on stderr, exit code 2, no output
file. `python -m derive.identification make-examples [--out logs/examples]` regenerates
the example campaign.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import hashlib
import math
import sys
import time
from pathlib import Path

import numpy as np

from ..armfile import ArmFileError, load_arm


def _fmt(v, s=None):
    if s is None or not np.isfinite(s):
        return f"{v:.6g}"
    return f"{v:.6g} ± {s:.2g}"


def _arm_name(explicit, out, prior_name):
    """The identified arm's [arm] name: --name, else the output file's stem when it is a
    usable module name, else '<prior>_identified'."""
    import keyword
    import re
    import sys
    if explicit:
        return explicit
    stem = Path(out).stem
    ok = (re.match(r"^[A-Za-z_][A-Za-z0-9_]*$", stem) and not keyword.iskeyword(stem)
          and stem not in sys.stdlib_module_names and stem != prior_name)
    return stem if ok else f"{prior_name}_identified"


def _problems_exit(lines):
    for ln in lines:
        print(f"error: {ln}", file=sys.stderr)
    return 2


def identify(args) -> int:
    t0 = time.perf_counter()
    try:
        prior = load_arm(args.arm)
    except ArmFileError as e:
        return _problems_exit(e.problems)
    from .logs import LogError, load_campaign
    try:
        camp = load_campaign(args.logs, prior)
    except LogError as e:
        return _problems_exit(e.problems)
    if not any((lg.scale or {}).get("method", "none") != "none" for lg in camp.logs):
        return _problems_exit([f"{args.logs}: scale is missing: no log gives an absolute scale "
                               "(static_torque, added_mass or virtual_spring); a free swing only "
                               "gives G/Ieff, Dv/Ieff and Cr/Ieff, so absolute inertias are refused"])
    from .campaign import (arm_table, build_rows, fit_all, solve, suggest, table_links,
                           validate)
    from .model import arm_theta, theta_links
    from .scale import ScaleError, per_swing_absolute
    from .armwrite import arm_toml, write_atomic
    try:
        fits = fit_all(camp, n_boot=args.boot, jobs=args.jobs)
    except LogError as e:
        return _problems_exit(e.problems)
    t_fit = time.perf_counter() - t0
    try:
        absolute = per_swing_absolute(prior, camp, fits)
    except ScaleError as e:
        return _problems_exit([str(e)])
    theta0 = arm_theta(prior)
    rows = build_rows(prior, camp, fits, theta0)
    sol = solve(prior, rows, theta0)
    table = arm_table(prior, sol)
    sugg, never = suggest(prior, rows, theta0, sol) if not args.no_suggest else ([], [])
    # a value this campaign did identify (e.g. through an added-mass swing) is not "never"
    identified_now = {n for n, _, _, st, _ in table if st == "identified"}
    never = [n for n in never if n not in identified_now]
    links = table_links(table, prior.n)
    val = validate(prior, camp, fits, sol.theta)

    # ---------------------------------------------------------------- report
    print(f"campaign {camp.name}: {len(camp.logs)} logs, prior {args.arm}")
    print("\nper swing (ratios per Ieff; sigma: covariance / bootstrap):")
    hdr = f"{'log':18s} {'joint':9s} {'kind':10s} {'param':6s} {'value':>12s} {'sig_cov':>9s} {'sig_boot':>9s}"
    print(hdr)
    for lg in camp.logs:
        f = fits[lg.name]
        for k in f.free:
            if k in ("q0", "v0"):
                continue
            label = {"a": "G/I", "k": "K/I", "d": "Dv/I", "c": "Cr/I", "qe": "q_eq", "qs": "q_set"}[k]
            print(f"{lg.name:18s} {lg.joint_name:9s} {lg.kind:10s} {label:6s} {f.values[k]:12.6g} "
                  f"{f.sigma[k]:9.2g} {f.sigma_boot.get(k, float('nan')):9.2g}")
        print(f"{'':18s} half-cycles {f.n_half}, fit RMS {f.rms * 1e3:.3g} mrad, validation RMS "
              f"{val[lg.name] * 1e3:.3g} mrad, fit {f.fit_seconds:.2f} s")
    print("\nabsolute per swing (needs a scale; 'no scale' = refused):")
    for lg in camp.logs:
        a = absolute.get(lg.name)
        if a is None:
            print(f"  {lg.name:18s} no scale (ratios only)")
            continue
        parts = [f"Ieff {_fmt(a['I'], a['sI'])} kg m^2"]
        for k, u in (("Gm", "N m"), ("Dv", "N m s/rad"), ("Cr", "N m")):
            if k in a:
                parts.append(f"{k} {_fmt(a[k], a['s' + k])} {u}")
        print(f"  {lg.name:18s} " + ", ".join(parts) + f"  [{a['method']}]")
    print(f"\narm parameters (rank {sol.rank} of {len(theta0)} base parameters, {sol.n_rows} equations):")
    print(f"{'parameter':30s} {'value':>13s} {'sigma':>10s} {'prior':>11s}  status")
    for name, v, s, st, v0 in table:
        ss = f"{s:10.2g}" if np.isfinite(s) else f"{'-':>10s}"
        print(f"{name:30s} {v:13.6g} {ss} {v0:11.5g}  {st}")
    kept = [n for n, _, _, st, _ in table if st == "prior"]
    comb = [n for n, _, _, st, _ in table if st == "combination"]
    if comb:
        print("\nonly in combinations (the correction is split minimum-norm about the prior): "
              + ", ".join(comb))
    if kept:
        print("kept from the prior (not determined by this campaign): " + ", ".join(kept))
    for sgi in sugg:
        lk = ", ".join(f"{k} = {v:.4g}" for k, v in sgi["locked"].items())
        det = ("; determines " + ", ".join(sgi["determines"])) if sgi["determines"] else ""
        print(f"suggestion: {sgi['kind']} swing of {sgi['joint']} with {lk} -> "
              f"+{sgi['rank_gain']} determined combination(s){det}")
    if never:
        print("no free or spring swing can determine individually (base-parameter "
              "combinations only): " + ", ".join(never))

    # ---------------------------------------------------------------- arm file
    unc = {n: float(s) for n, _, s, st, _ in table if st == "identified"}
    prov = {
        "tool": "derive.identification (pendulum-swing identification, issue 5)",
        "date": _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat(),
        "prior": str(args.arm), "prior_sha256": prior.sha256,
        "manifest": str(args.logs),
        "manifest_sha256": hashlib.sha256(Path(args.logs).read_bytes()).hexdigest(),
        "method": "output-error fit per swing (scipy least_squares), campaign linear least "
                  "squares on base parameters, minimum-norm update of the prior",
        "rank": sol.rank, "equations": sol.n_rows,
        "identified": [n for n, _, _, st, _ in table if st == "identified"],
        "combinations": comb, "kept_from_prior": kept,
        "suggestions": [f"{s_['kind']} swing of {s_['joint']} with "
                        + ", ".join(f"{k} = {v:.6g}" for k, v in s_["locked"].items())
                        + f" -> +{s_['rank_gain']} combination(s)"
                        + ("; determines " + ", ".join(s_["determines"]) if s_["determines"] else "")
                        for s_ in sugg],
        "not_identifiable_by_swings": never,
        "uncertainty": unc,
        "log": [],
    }
    for lg in camp.logs:
        f = fits[lg.name]
        ent = {"name": lg.name, "file": str(lg.path), "sha256": lg.sha256, "joint": lg.joint_name,
               "kind": lg.kind, "scale": (lg.scale or {}).get("method", "none"),
               "fit_rms_rad": f.rms, "validation_rms_rad": val[lg.name], "half_cycles": f.n_half}
        for k in f.free:
            if k not in ("q0", "v0"):
                ent[k] = f.values[k]
                ent["sigma_" + k] = f.sigma[k]
                ent["sigma_boot_" + k] = f.sigma_boot.get(k, float("nan"))
        if lg.name in absolute:
            ent["Ieff"] = absolute[lg.name]["I"]
            ent["sigma_Ieff"] = absolute[lg.name]["sI"]
        prov["log"].append(ent)
    header = (f"Identified by derive.identification from {args.logs}\n"
              f"prior: {args.arm}; see [provenance] for logs, date and uncertainties.")
    text = arm_toml(prior, links, name=_arm_name(args.name, args.out, prior.name),
                    provenance=prov, header=header)
    try:
        write_atomic(args.out, text)
    except ArmFileError as e:
        return _problems_exit([f"{args.out}: the identified parameters do not form a valid arm "
                               "file (not written): " + p.split(": ", 1)[-1] for p in e.problems]
                              + ["hint: add swings that determine these links (see the "
                                 "suggestions above) or check the logs' metadata"])
    except OSError as e:
        return _problems_exit([f"{args.out}: cannot write: {e.strerror or e}"])
    if args.plots:
        from .plots import plot_fit
        d = Path(args.plots)
        d.mkdir(parents=True, exist_ok=True)
        for lg in camp.logs:
            plot_fit(fits[lg.name], d / f"{lg.name}.png",
                     title=f"{lg.name}: {lg.joint_name} {lg.kind}")
    print(f"\nwrote {args.out} (fits {t_fit:.2f} s, total {time.perf_counter() - t0:.2f} s)"
          + (f"; plots in {args.plots}" if args.plots else ""))
    print(f"next: make derive ARM={args.out}")
    return 0


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        print(f"error: {message}", file=sys.stderr)
        print(f"usage: {self.format_usage().strip()}", file=sys.stderr)
        raise SystemExit(2)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "make-examples":
        p = _Parser(prog="python -m derive.identification make-examples",
                    description="Regenerate the example campaign (deterministic, fixed seeds).")
        p.add_argument("--out", default="logs/examples")
        p.add_argument("--prior", default="arms/tachi_dd3.toml")
        a = p.parse_args(argv[1:])
        from .generator import make_examples
        try:
            files = make_examples(a.out, a.prior)
        except ArmFileError as e:
            return _problems_exit(e.problems)
        print(f"wrote {len(files)} logs, campaign.toml, truth_arm.toml, truth_swings.toml to {a.out}")
        return 0
    p = _Parser(prog="python -m derive.identification",
                description="Pendulum-swing identification: logs -> arm file (docs/identification.md).")
    p.add_argument("--logs", required=True, help="campaign manifest (TOML)")
    p.add_argument("--arm", required=True, help="prior arm file (CAD values)")
    p.add_argument("--out", required=True, help="identified arm file to write")
    p.add_argument("--name", default=None,
                   help="[arm] name of the identified arm (default: the output file's stem, "
                        "so `make derive ARM=OUT` writes generated/<stem>/ and leaves the "
                        "prior's generated code alone)")
    p.add_argument("--plots", help="directory for one PNG per log")
    p.add_argument("--boot", type=int, default=200, help="bootstrap replicates per swing")
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default 2)")
    p.add_argument("--no-suggest", action="store_true", help="skip the suggestion search")
    a = p.parse_args(argv)
    try:
        return identify(a)
    except KeyboardInterrupt:
        return 130
