"""Command line: `python -m derive ARM_FILE [--out DIR] [--symbolic-params] [--force] [--check]`.

Exit codes: 0 success (or up to date), 1 `--check` found differences,
2 invalid input (arm file problems; one line each, no traceback),
3 the generated code failed its compile check.
"""
from __future__ import annotations

import argparse
import sys


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m derive",
                                 description="Derive an arm's model and generate Python and C.")
    ap.add_argument("arm", help="arm file (TOML), e.g. arms/tachi_dd3.toml")
    ap.add_argument("--out", default=None, help="output root (default: <repo>/generated)")
    ap.add_argument("--symbolic-params", action="store_true",
                    help="keep inertial and friction parameters as a runtime vector p")
    ap.add_argument("--c-route", choices=("printer", "casadi"), default="printer",
                    help="C code route: our SX printer (default, fastest) or CasADi's "
                         "C code generator behind the same API")
    ap.add_argument("--force", action="store_true", help="regenerate even if up to date")
    ap.add_argument("--replace", action="store_true",
                    help="overwrite generated/<name>/ even if another arm file generated it")
    ap.add_argument("--check", action="store_true",
                    help="regenerate in memory and compare with the files on disk")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)

    from .armfile import ArmFileError
    from .generate import ROOT, OverwriteError, compare, generate
    out = args.out or (ROOT / "generated")
    try:
        res = generate(args.arm, out_root=out, symbolic=args.symbolic_params,
                       force=args.force or args.check, write=not args.check,
                       c_route=args.c_route, replace_other=args.replace)
    except ArmFileError as e:
        for line in e.problems:
            print(f"error: {line}", file=sys.stderr)
        return 2
    except OverwriteError as e:
        print(f"error: {args.arm}: {e}", file=sys.stderr)
        return 2
    except RuntimeError as e:
        print(f"error: {args.arm}: {e}", file=sys.stderr)
        return 3
    except OSError as e:
        where = e.filename or out
        print(f"error: {where}: cannot write the generated files: {e.strerror or e}",
              file=sys.stderr)
        return 2
    for w in getattr(res, "warnings", ()):
        print(f"warning: {w}", file=sys.stderr)
    if args.check:
        diffs = compare(res)
        for d in diffs:
            print(f"check-generated: {d}", file=sys.stderr)
        if diffs:
            print("check-generated: regenerate with `make derive` and commit the result",
                  file=sys.stderr)
            return 1
        if not args.quiet:
            print(f"check-generated: {res.out_dir} matches a fresh regeneration")
        return 0
    if not args.quiet:
        if res.skipped:
            print(f"derive: {res.out_dir} is up to date (inputs unchanged)")
        else:
            stages = ", ".join(f"{k} {v * 1000:.0f} ms" for k, v in res.timings.items())
            print(f"derive: wrote {res.out_dir} ({len(res.files)} files; {stages})")
            key = [k for k in res.ops if k.startswith("impedance_torque")]
            for k in key:
                print(f"derive:   {k}: {res.ops[k]} ops")
            for note in res.notes:
                print(f"derive: note: {note}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
