"""Command line: python -m derive.identification --logs MANIFEST --arm PRIOR --out OUT.toml

Prints the per-swing ratios and absolute values and the arm-parameter table with
uncertainties, writes OUT.toml (an arm file with [provenance]) atomically, and PNG plots
with --plots DIR. Bad input: one line per problem on stderr, exit code 2, no output
file (checked before any work: the output is not the prior, the manifest or a log; the
plots folder can be written). Refused unless overridden: a fit whose RMS is far above
what a perfect model leaves (--accept-poor-fits), a swing whose equilibrium, torque sign
or Ieff contradicts the prior arm file (--accept-prior-mismatch).
`python -m derive.identification make-examples [--out logs/examples]` regenerates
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
    ok = (re.match(r"^[A-Za-z_][A-Za-z0-9_]*\Z", stem) and not keyword.iskeyword(stem)
          and stem not in sys.stdlib_module_names and stem != prior_name)
    return stem if ok else f"{prior_name}_identified"


def _problems_exit(lines):
    from ..armfile import one_line
    for ln in lines:
        print(f"error: {one_line(ln)}", file=sys.stderr)
    return 2


def _same_file(a, b) -> bool:
    a, b = Path(a), Path(b)
    try:
        if a.resolve() == b.resolve():
            return True
        return a.exists() and b.exists() and a.samefile(b)
    except (OSError, ValueError):
        return False


def _plots_problem(path) -> str | None:
    """Why --plots PATH cannot take the plots (checked before any work), or None."""
    d = Path(path)
    if d.exists() and not d.is_dir():
        return f"{d}: --plots: not a folder"
    probe = d
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        return f"{d}: --plots: {probe} is not a folder"
    import tempfile
    try:
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as e:
        return f"{d}: --plots: cannot write in {probe}: {e.strerror or e}"
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return f"{d}: --plots needs matplotlib (pip install matplotlib)"
    return None


def _preflight(args) -> list[str]:
    """Problems with the command line found before any work."""
    out = []
    for what, other in (("--arm", args.arm), ("--logs", args.logs)):
        if _same_file(args.out, other):
            out.append(f"{args.out}: --out is the same file as {what} {other}; write the "
                       "identified arm file to a new file (the prior stays as it is)")
    parent = Path(args.out).parent
    if Path(args.out).is_dir():
        out.append(f"{args.out}: --out is a folder; give the arm file to write")
    elif not parent.is_dir():
        out.append(f"{parent}: cannot write {args.out}: the output folder does not exist")
    if args.plots:
        p = _plots_problem(args.plots)
        if p:
            out.append(p)
    return out


def identify(args) -> int:
    t0 = time.perf_counter()
    pre = _preflight(args)
    if pre:
        return _problems_exit(pre)
    try:
        prior = load_arm(args.arm)
    except ArmFileError as e:
        return _problems_exit(e.problems)
    from .logs import LogError, load_campaign
    try:
        camp = load_campaign(args.logs, prior)
    except LogError as e:
        return _problems_exit(e.problems)
    clash = [f"{args.out}: --out is the log file of {lg.name!r}; write the identified arm "
             "file to a new file" for lg in camp.logs if _same_file(args.out, lg.path)]
    if clash:
        return _problems_exit(clash)
    if not any((lg.scale or {}).get("method", "none") != "none" for lg in camp.logs):
        return _problems_exit([f"{args.logs}: scale is missing: no log gives an absolute scale "
                               "(static_torque, added_mass or virtual_spring); a free swing only "
                               "gives G/Ieff, Dv/Ieff and Cr/Ieff, so absolute inertias are refused"])
    from .campaign import (arm_table, build_rows, fit_all, ieff_mismatches, make_consistent,
                           left_out_consequences, prior_mismatches, solve, suggest,
                           table_links, validate, without_failed)
    from .fit import POOR_FIT_RATIO, WARN_FIT_RATIO
    from .model import arm_theta
    from .scale import ScaleError, per_swing_absolute
    from ..armwrite import arm_toml, check_arm_text, write_atomic
    fits, failed = fit_all(camp, n_boot=args.boot, jobs=args.jobs, keep_going=True)
    t_fit = time.perf_counter() - t0
    full_camp = camp
    camp = without_failed(camp, fits)
    lost = []
    if failed:
        # a log that cannot be fit is left out and the campaign goes on, unless nothing
        # that gives an absolute scale is left
        scaled = [lg for lg in camp.logs if (lg.scale or {}).get("method", "none") != "none"]
        if not camp.logs or not scaled:
            why = ("no log could be fit" if not camp.logs else
                   "no log that gives an absolute scale could be fit")
            return _problems_exit([p for probs in failed.values() for p in probs]
                                  + [f"{args.logs}: {why}: nothing to identify"])
        lost = left_out_consequences(prior, full_camp, fits, failed, arm_theta(prior))
        for name, probs in failed.items():
            for p_ in probs:
                print(f"warning: left out of the campaign: {p_}", file=sys.stderr)
        print(f"warning: {args.logs}: {len(failed)} log(s) left out ("
              + ", ".join(failed) + "); " + ("no longer determined without them: "
                                             + ", ".join(lost) if lost else
                                             "the other logs determine the same quantities"),
              file=sys.stderr)
    flagged = [lg for lg in camp.logs
               if fits[lg.name].reliable and fits[lg.name].rms_ratio > WARN_FIT_RATIO]
    for lg in flagged:
        f = fits[lg.name]
        print(f"warning: {lg.source}: fit RMS {f.rms * 1e3:.3g} mrad is {f.rms_ratio:.3g} x the "
              f"{f.expected_rms * 1e3:.3g} mrad a perfect model leaves (quantisation floor or "
              "the log's noise): friction or a disturbance the Coulomb + viscous model lacks; "
              "its sigmas include the model mismatch", file=sys.stderr)
    # fits far above what a perfect model leaves, and metadata against the prior's physics
    poor = [lg for lg in camp.logs if not fits[lg.name].reliable]
    poor_lines = [f"{lg.source}: the fit is unreliable: its RMS {fits[lg.name].rms * 1e3:.4g} "
                  f"mrad is {fits[lg.name].rms_ratio:.3g} x the {fits[lg.name].expected_rms * 1e3:.3g}"
                  f" mrad a perfect model leaves (quantisation floor or the log's noise; limit "
                  f"{POOR_FIT_RATIO:g} x): look for disturbances, glitches or wrong metadata "
                  "(kind, locked angles), or pass --accept-poor-fits to write the result "
                  "marked as unreliable" for lg in poor]
    mismatch = prior_mismatches(prior, camp, fits)
    refused = ([] if args.accept_poor_fits else poor_lines) + \
        ([] if args.accept_prior_mismatch else
         [m + " (--accept-prior-mismatch to go on)" for m in mismatch])
    if refused:
        return _problems_exit(refused)
    try:
        absolute = per_swing_absolute(prior, camp, fits)
    except ScaleError as e:
        return _problems_exit([str(e)])
    ieff_bad = ieff_mismatches(prior, camp, absolute)
    if ieff_bad and not args.accept_prior_mismatch:
        return _problems_exit([m + " (--accept-prior-mismatch to go on)" for m in ieff_bad])
    mismatch += ieff_bad
    for m in mismatch:
        print(f"warning: {m}", file=sys.stderr)
    theta0 = arm_theta(prior)
    rows = build_rows(prior, camp, fits, theta0)
    sol, _moved = make_consistent(prior, rows, solve(prior, rows, theta0))
    table = arm_table(prior, sol)
    if poor:
        table = _mark_poor(prior, camp, fits, rows, table, theta0, {lg.name for lg in poor})
    sugg, never = suggest(prior, rows, theta0, sol) if not args.no_suggest else ([], [])
    # a value this campaign did identify (e.g. through an added-mass swing) is not "never"
    identified_now = {n for n, _, _, st, _ in table if st in ("identified", "poor-fit")}
    never = [n for n in never if n not in identified_now]
    links = table_links(table, prior.n)
    val = validate(prior, camp, fits, sol.theta)

    # ---------------------------------------------------------------- report
    print(f"campaign {camp.name}: {len(camp.logs)} logs, prior {args.arm}")
    print("\nper swing (ratios per Ieff; sigma: honest (residual correlation, model mismatch, "
          "integrator) / white-residual covariance / bootstrap):")
    hdr = f"{'log':18s} {'joint':9s} {'kind':10s} {'param':6s} {'value':>12s} {'sigma':>9s} {'sig_white':>9s} {'sig_boot':>9s}"
    print(hdr)
    for lg in camp.logs:
        f = fits[lg.name]
        for k in f.free:
            if k in ("q0", "v0"):
                continue
            label = {"a": "G/I", "k": "K/I", "d": "Dv/I", "c": "Cr/I", "qe": "q_eq", "qs": "q_set"}[k]
            sb = f"{f.sigma_boot[k]:9.2g}" if k in f.sigma_boot else f"{'-':>9s}"
            print(f"{lg.name:18s} {lg.joint_name:9s} {lg.kind:10s} {label:6s} {f.values[k]:12.6g} "
                  f"{f.sigma[k]:9.2g} {f.sigma_white.get(k, float('nan')):9.2g} {sb}")
        print(f"{'':18s} half-cycles {f.n_half}, fit RMS {f.rms * 1e3:.3g} mrad "
              f"({f.rms_ratio:.2g} x the expected {f.expected_rms * 1e3:.3g} mrad"
              f"{'' if f.reliable else ': UNRELIABLE'}), validation RMS "
              f"{val[lg.name] * 1e3:.3g} mrad, fit {f.fit_seconds:.2f} s")
        if f.outliers:
            pts = ", ".join(f"t = {t_:g} s ({d_ * 1e3:+.4g} mrad)" for t_, d_ in f.outliers[:5])
            more = f" and {len(f.outliers) - 5} more" if len(f.outliers) > 5 else ""
            print(f"{'':18s} outliers removed before the fit ({len(f.outliers)} sample(s) far "
                  f"off their neighbours): {pts}{more}")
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
    poor_q = [n for n, _, _, st, _ in table if st == "poor-fit"]
    if poor_q:
        print("\nUNRELIABLE (--accept-poor-fits): these values depend on the unreliable fit(s) "
              + ", ".join(lg.name for lg in poor) + ": " + ", ".join(poor_q))
    adjusted = [n for n, _, _, st, _ in table if st == "adjusted"]
    if adjusted:
        print("\nadjusted for physical consistency (not determined by the swings; moved from "
              "the prior only as far as mass > 0, a positive-definite inertia with the "
              "triangle inequality and friction >= 0 need): " + ", ".join(adjusted))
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
    unc = {n: float(s) for n, _, s, st, _ in table
           if st in ("identified", "poor-fit") and np.isfinite(s)}
    prov = {
        "tool": "derive.identification (pendulum-swing identification)",
        "date": _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat(),
        "prior": str(args.arm), "prior_sha256": prior.sha256,
        "manifest": str(args.logs),
        "manifest_sha256": hashlib.sha256(Path(args.logs).read_bytes()).hexdigest(),
        "method": "output-error fit per swing (scipy least_squares), campaign linear least "
                  "squares on base parameters, minimum-norm update of the prior",
        "rank": sol.rank, "equations": sol.n_rows,
        "identified": [n for n, _, _, st, _ in table if st == "identified"],
        "combinations": comb, "kept_from_prior": kept, "adjusted_for_consistency": adjusted,
        "unreliable_fits": [lg.name for lg in poor], "poor_fit": poor_q,
        "left_out": [f"{n}: " + "; ".join(p_.split(": ", 1)[-1] for p_ in pr)
                     for n, pr in failed.items()],
        "undetermined_after_left_out": lost,
        "flagged_fits": [lg.name for lg in flagged],
        "prior_mismatch": mismatch,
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
               "fit_rms_rad": f.rms, "expected_rms_rad": f.expected_rms,
               "reliable": f.reliable, "validation_rms_rad": val[lg.name],
               "half_cycles": f.n_half, "fit_seconds": round(f.fit_seconds, 4),
               "effective_samples": round(f.n_eff, 1)}
        if f.outliers:
            ent["outliers_removed"] = [[t_, d_] for t_, d_ in f.outliers]   # [t s, offset rad]
        for k in f.free:
            if k not in ("q0", "v0"):
                ent[k] = f.values[k]
                ent["sigma_" + k] = f.sigma[k]
                if k in f.sigma_boot:
                    ent["sigma_boot_" + k] = f.sigma_boot[k]
        if lg.name in absolute:
            ent["Ieff"] = absolute[lg.name]["I"]
            ent["sigma_Ieff"] = absolute[lg.name]["sI"]
        ent.update(arm_file_ieff(prior, lg, sol))
        prov["log"].append(ent)
    header = (f"Identified by derive.identification from {args.logs}\n"
              f"prior: {args.arm}; see [provenance] for logs, date and uncertainties.")
    if poor:
        header += ("\nUNRELIABLE: written with --accept-poor-fits; the values listed in "
                   "[provenance] poor_fit depend on the unreliable fits " +
                   ", ".join(lg.name for lg in poor) + ".")
    text = arm_toml(prior, links, name=_arm_name(args.name, args.out, prior.name),
                    provenance=prov, header=header)
    try:
        check_arm_text(text, str(args.out))
    except ArmFileError as e:
        return _problems_exit([f"{args.out}: the identified parameters do not form a valid arm "
                               "file (not written): " + p.split(": ", 1)[-1] for p in e.problems]
                              + ["hint: the consistent solve keeps every link a valid rigid "
                                 "body, so what breaks here comes from values the swings "
                                 "determine: check the logs' metadata (locked angles, "
                                 "direction, zero_counts) and the scale measurements"])
    if args.plots:                    # before the arm file: a failure leaves no output file
        from .plots import plot_fit
        d = Path(args.plots)
        try:
            d.mkdir(parents=True, exist_ok=True)
            for lg in camp.logs:
                plot_fit(fits[lg.name], d / f"{lg.name}.png",
                         title=f"{lg.name}: {lg.joint_name} {lg.kind}")
        except OSError as e:
            return _problems_exit([f"{e.filename or d}: --plots: cannot write: "
                                   f"{e.strerror or e}"])
    try:
        write_atomic(args.out, text, validate_arm=False)
    except OSError as e:
        return _problems_exit([f"{e.filename or args.out}: cannot write: {e.strerror or e}"])
    print(f"\nwrote {args.out} (fits {t_fit:.2f} s, total {time.perf_counter() - t0:.2f} s)"
          + (f"; plots in {args.plots}" if args.plots else ""))
    print(f"next: make derive ARM={args.out}")
    return 0


ARM_COMMANDS = ("base", "excite", "fit-arm", "make-arm-examples")


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        print(f"error: {message} (usage: {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in ARM_COMMANDS:        # whole-arm identification (arm_cli.py)
        from .arm_cli import main as arm_main
        return arm_main(argv)
    if argv and argv[0] == "make-examples":
        p = _Parser(prog="python -m derive.identification make-examples",
                    description="Regenerate the example campaign (deterministic, fixed seeds).")
        p.add_argument("--out", default="logs/examples")
        p.add_argument("--prior", default="arms/tachi_dd3.toml")
        a = p.parse_args(argv[1:])
        from .synthetic_logs import make_examples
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
    p.add_argument("--boot", type=_boot_count, default=200,
                   help="bootstrap replicates per swing (0: no bootstrap, else >= 2)")
    p.add_argument("--jobs", type=_positive_int, default=None,
                   help="worker processes (default 2)")
    p.add_argument("--no-suggest", action="store_true", help="skip the suggestion search")
    p.add_argument("--accept-poor-fits", action="store_true",
                   help="write the result even when a fit's RMS is more than "
                        "5 x what a perfect model leaves; the values that depend on it are "
                        "marked 'poor-fit'")
    p.add_argument("--accept-prior-mismatch", action="store_true",
                   help="go on (with warnings) when a swing's equilibrium, torque sign or "
                        "Ieff contradicts the prior arm file")
    try:
        a = p.parse_args(argv)
        return identify(a)
    except KeyboardInterrupt:
        print("identification: interrupted", file=sys.stderr)
        return 130


def _boot_count(text):
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if n < 0 or n == 1:
        raise argparse.ArgumentTypeError(f"must be 0 (no bootstrap) or at least 2, got {n}")
    return n


def _positive_int(text):
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {n}")
    return n


def arm_file_ieff(arm, lg, sol) -> dict:
    """Ieff this swing sees with the written arm file's parameters (plus the log's known
    added mass) and the gravity moment Gm, with 1-sigmas from the campaign covariance plus
    the prior's PRIOR_REL_SIGMA along the directions the campaign does not determine."""
    from .campaign import _prior_theta
    from .model import swing_regressors
    names = [j.name for j in arm.joints]
    th = _prior_theta(arm, names, sol.theta, lg)
    pI, pGs, pGc = swing_regressors(arm, lg.joint, lg.locked)
    C = sol.cov_with_prior()
    var_I = float(pI @ C @ pI)
    sc = lg.scale or {}
    if sc.get("method") == "added_mass":     # the mass and its position, as measured
        from .scale import added_theta
        link = names.index(sc.get("link", names[lg.joint]))
        pos = np.asarray(sc["position"], float)
        d0 = pI @ added_theta(arm, link, sc["mass"], pos)
        sm, sp = sc.get("sigma_mass", 0.0), sc.get("sigma_position", 0.0)
        var_I += (pI @ added_theta(arm, link, sc["mass"] + sm, pos) - d0) ** 2
        for e in np.eye(3):
            var_I += (pI @ added_theta(arm, link, sc["mass"], pos + sp * e) - d0) ** 2
    out = {"Ieff_arm": float(pI @ th), "sigma_Ieff_arm": float(math.sqrt(max(var_I, 0)))}
    if lg.has_gravity:
        Gs, Gc = pGs @ th, pGc @ th
        Gm = math.hypot(Gs, Gc)
        if Gm > 0:
            g = (Gs * pGs + Gc * pGc) / Gm
            out.update(Gm_arm=float(Gm), sigma_Gm_arm=float(math.sqrt(max(g @ C @ g, 0))))
    return out


def _mark_poor(prior, camp, fits, rows, table, theta0, poor_names):
    """Table rows whose value or status would differ without the unreliable fits' rows get
    the status 'poor-fit' (when they were identified or a combination)."""
    from .campaign import arm_table, solve
    keep = [r for r in rows if r.what.split(": ", 1)[0] not in poor_names]
    alt = arm_table(prior, solve(prior, keep, theta0))
    out = []
    for (n, v, s, st, v0), (_, va, _, sta, _) in zip(table, alt):
        moved = abs(v - va) > 1e-9 * max(abs(v), abs(va), 1e-12) or st != sta
        out.append((n, v, s, "poor-fit" if moved and st in ("identified", "combination") else st,
                    v0))
    return out
