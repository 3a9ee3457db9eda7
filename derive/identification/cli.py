"""Command line: python -m derive.identification --logs MANIFEST --arm PRIOR --out OUT.toml

A manifest with an excitation log goes to the whole-arm fit (arm_cli.cmd_fit, which also
takes the manifest's swing logs); a swing-only manifest to the swing pipeline below.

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
import os
import sys
import time
from pathlib import Path

from ..armfile import ArmFileError
from ..safe_io import capped_lines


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
    for ln in capped_lines(lines):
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
    """The command: check the command line, run the pipeline, report, write the arm file."""
    from ..armwrite import arm_toml, check_arm_text, write_atomic
    from .pipeline import IdentificationError, identify_campaign, load
    from .report import header, provenance, report_lines
    t0 = time.perf_counter()
    pre = _preflight(args)
    if pre:
        return _problems_exit(pre)
    try:
        prior, camp = load(args.arm, args.logs, allow_outside=args.allow_outside)
        clash = [f"{args.out}: --out is the log file of {lg.name!r}; write the identified arm "
                 "file to a new file" for lg in camp.logs if _same_file(args.out, lg.path)]
        if clash:
            return _problems_exit(clash)
        if os.path.lexists(args.out) and not args.force:
            return _problems_exit([f"{args.out}: --out exists; pass --force to replace it (or "
                                   "write a new file)"])
        res = identify_campaign(prior, camp, n_boot=args.boot, jobs=args.jobs,
                                suggestions=not args.no_suggest,
                                accept_poor_fits=args.accept_poor_fits,
                                accept_prior_mismatch=args.accept_prior_mismatch,
                                warn=lambda m: print(f"warning: {m}", file=sys.stderr))
    except IdentificationError as e:
        return _problems_exit(e.problems)
    for line in report_lines(res, args.arm):
        print(line)
    text = arm_toml(prior, res.links, name=_arm_name(args.name, args.out, prior.name),
                    provenance=provenance(res, args.arm, args.logs),
                    header=header(res, args.arm, args.logs))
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
            for lg in res.campaign.logs:
                plot_fit(res.fits[lg.name], d / f"{lg.name}.png",
                         title=f"{lg.name}: {lg.joint_name} {lg.kind}")
        except OSError as e:
            return _problems_exit([f"{e.filename or d}: --plots: cannot write: "
                                   f"{e.strerror or e}"])
    try:
        write_atomic(args.out, text, validate_arm=False)
    except OSError as e:
        return _problems_exit([f"{e.filename or args.out}: cannot write: {e.strerror or e}"])
    print(f"\nwrote {args.out} (fits {res.fit_seconds:.2f} s, total "
          f"{time.perf_counter() - t0:.2f} s)" + (f"; plots in {args.plots}" if args.plots else ""))
    print(f"next: make derive ARM={args.out}")
    return 0


ARM_COMMANDS = ("base", "excite", "fit-arm")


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
    if _has_excitation(argv):                   # one entry point for both kinds of campaign
        from .arm_cli import cmd_fit
        return cmd_fit(argv, prog="python -m derive.identification")
    p = _Parser(prog="python -m derive.identification",
                description="Pendulum-swing identification: logs -> arm file (docs/identification.md).")
    p.add_argument("--logs", required=True, help="campaign manifest (TOML)")
    p.add_argument("--arm", required=True, help="prior arm file (CAD values)")
    p.add_argument("--out", required=True, help="identified arm file to write")
    p.add_argument("--force", action="store_true",
                   help="replace --out when it exists (never the prior, the manifest or a log)")
    p.add_argument("--allow-outside", action="store_true",
                   help="read [[log]] files outside the manifest's folder")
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
    from .. import run_cli
    return run_cli("identification", lambda: identify(p.parse_args(argv)),
                   "derive.identification")


def _has_excitation(argv) -> bool:
    """Whether the --logs manifest lists an excitation log (then the whole-arm fit, which
    also takes the campaign's swing logs, runs instead of the swing-only pipeline)."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--logs")
    known, _ = p.parse_known_args(argv)
    if not known.logs:
        return False
    from .arm_swings import manifest_kinds
    return "excitation" in manifest_kinds(known.logs)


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
