"""Command line: `python -m derive ARM_FILE [--out DIR] [--symbolic-params] [--force] [--check]`.

ARM_FILE may be a URDF (`python -m derive robot.urdf --tip LINK [--name NAME]`);
`--write-arm OUT.toml` writes the resolved arm file instead of generating code.

Exit codes: 0 success (or up to date), 1 `--check` found differences,
2 invalid input (arm file problems; one line each, no traceback),
3 the generated code failed its compile check (or the C backend library its build), 130 interrupted (Ctrl-C; nothing is
left half-written: generated/<arm>/ is only ever replaced whole).
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path


def main(argv=None) -> int:
    from . import run_cli
    return run_cli("derive", lambda: _main(argv),
                   memory_hint=" (is the input far larger than an arm?)")


def _main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m derive",
                                 description="Derive an arm's model and generate Python and C.")
    ap.add_argument("arm", help="arm file (TOML), e.g. arms/tachi_dd3.toml, or a URDF (*.urdf)")
    ap.add_argument("--tip", default=None, metavar="LINK",
                    help="URDF input: the chain's last link (the end-effector point is its origin)")
    ap.add_argument("--name", default=None,
                    help="URDF input: the arm name (default: the URDF robot name)")
    ap.add_argument("--inertia", choices=("warn", "repair", "strict"), default=None,
                    help="physically inconsistent link inertias: warn (default for a URDF: "
                         "kept as Pinocchio uses them, with a warning; an indefinite one on "
                         "the chain is refused), repair (the nearest consistent tensor, "
                         "reported per link) or strict (refused; default for an arm file). "
                         "Also [arm] inertia in an arm file")
    ap.add_argument("--list", action="store_true",
                    help="URDF input: print the kinematic tree (joints, links, candidate "
                         "tips and the chain each would make) and stop")
    ap.add_argument("--write-arm", default=None, metavar="OUT.toml",
                    help="write the fully resolved arm file (explicit geometry, inertia, "
                         "friction) and stop")
    ap.add_argument("--out", default=None, help="output root (default: generated/ of the checkout, or ./generated "
                         "when installed)")
    ap.add_argument("--symbolic-params", action="store_true",
                    help="keep inertial and friction parameters as a runtime vector p")
    ap.add_argument("--c-route", choices=("printer", "casadi"), default="printer",
                    help="C code route: our SX printer (default, fastest) or CasADi's "
                         "C code generator behind the same API")
    ap.add_argument("--formulation", choices=("auto", "closed", "recursive"), default="auto",
                    help="model formulation: auto (default; per function the cheaper of the "
                         "two by op count, the closed form only where its geometry and term "
                         "budget allow), closed (trigonometric-polynomial Lagrange) or "
                         "recursive (Newton-Euler, linear in the number of joints)")
    ap.add_argument("--c-scalar", choices=("double", "float"), default="double",
                    help="scalar type of all generated C (<ARM>_REAL): double (default) or "
                         "float (sinf/cosf/sqrtf, f literals, for single-precision FPUs such "
                         "as the Cortex-M4F; recorded in the manifest and the headers)")
    ap.add_argument("--force", action="store_true", help="regenerate even if up to date")
    ap.add_argument("--replace", action="store_true",
                    help="overwrite generated/<name>/ even if another arm file generated it")
    ap.add_argument("--check", action="store_true",
                    help="regenerate in memory and compare with the files on disk")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)

    from .armfile import ArmFileError, one_line
    from .safe_io import capped_lines
    from .generate import OptionError, OverwriteError, compare, default_out_root, generate
    out = args.out or default_out_root()
    if args.list:
        return _list(args)
    if args.write_arm:
        return _write_arm(args)
    try:
        res = generate(args.arm, out_root=out, symbolic=args.symbolic_params,
                       force=args.force or args.check, write=not args.check,
                       c_route=args.c_route, replace_other=args.replace,
                       tip=args.tip, name=args.name, formulation=args.formulation,
                       progress=None if args.quiet else _progress, c_scalar=args.c_scalar,
                       inertia=args.inertia)
    except ArmFileError as e:
        for line in capped_lines(e.problems):
            print(f"error: {line}", file=sys.stderr)
        return 2
    except OverwriteError as e:
        print(one_line(f"error: {args.arm}: {e}"), file=sys.stderr)
        return 2
    except OptionError as e:      # an option combination the generator refuses
        print(one_line(f"error: {args.arm}: {e}"), file=sys.stderr)
        return 2
    except RuntimeError as e:
        print(f"error: {args.arm}: {e}", file=sys.stderr)
        return 3
    except OSError as e:
        where = e.filename or out
        print(one_line(f"error: {where}: cannot write the generated files: {e.strerror or e}"),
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
    if not args.symbolic_params:
        return _build_library(res.out_dir, args.quiet)
    return 0


def _build_library(out_dir, quiet: bool) -> int:
    """The C backend's shared library (derive.cbuild) and CPython extension
    (derive.cextbuild): without a compiler one note, and the runtime uses the generated
    Python; without Python's headers one note, and the runtime calls the C through ctypes."""
    from .cbuild import BuildError, build, find_compiler
    if not find_compiler():
        print("derive: note: no C compiler found (CC, gcc or cc on PATH): the C backend "
              "library is not built; the runtime uses the generated Python", file=sys.stderr)
        return 0
    try:
        lib = build(out_dir)
    except BuildError as e:
        print(f"error: {e}", file=sys.stderr)
        return 3
    if not quiet:
        print(f"derive: C backend library {lib} (not committed)")
    from .cextbuild import EXT_ENV, NO_HEADERS, build_extension
    if os.environ.get(EXT_ENV, "").strip() == "0":      # the library only (the test suite)
        return 0
    try:
        ext = build_extension(out_dir)
    except BuildError as e:
        print(f"error: {e}", file=sys.stderr)
        return 3
    if ext is None:
        print(f"derive: note: {NO_HEADERS}", file=sys.stderr)
    elif not quiet:
        print(f"derive: C extension {ext} (not committed)")
    return 0


def _progress(line: str) -> None:
    print(f"derive: {line}", file=sys.stderr, flush=True)


def _write_arm(args) -> int:
    """--write-arm: the resolved arm file, validated, written atomically."""
    from . import GENERATOR_NAME, GENERATOR_VERSION
    from .armfile import ArmFileError, one_line
    from .armload import load_arm
    from .generate import display_path
    from .armwrite import write_atomic
    from .safe_io import capped_lines, same_file
    from .armwrite import resolved_arm_text
    try:
        if same_file(args.write_arm, args.arm):
            raise ArmFileError([f"{args.write_arm}: --write-arm is the input {args.arm}; write "
                                "the resolved arm file to a new file (the input stays as it is)"])
        arm = load_arm(args.arm, tip=args.tip, name=args.name, inertia=args.inertia)
        if arm.urdf_source and same_file(args.write_arm, arm.urdf_source):
            raise ArmFileError([f"{args.write_arm}: --write-arm is the URDF {arm.urdf_source} "
                                f"that {args.arm} reads; write the resolved arm file to a "
                                "new file"])
        here = Path(args.write_arm).parent          # paths relative to the written file
        src = display_path(args.arm, here)
        lines = [f"Generated by {GENERATOR_NAME} {GENERATOR_VERSION} --write-arm from {src}",
                 f"(input sha256 {arm.sha256})."]
        if arm.urdf_source:
            imp = (arm.raw.get("provenance") or {}).get("urdf_import") or {}
            lines.append(f"URDF {display_path(arm.urdf_source, here)} (sha256 "
                         f"{imp.get('urdf_sha256')}), chain {imp.get('root')} -> "
                         f"{imp.get('tip')}.")
        lines += [f"Inertia policy applied: {arm.inertia_policy} ([arm] inertia)."]
        lines += ["Every value is explicit; edit freely (this file no longer follows the URDF)."]
        lines += [f"note: {n}" for n in arm.notes]
        write_atomic(args.write_arm, resolved_arm_text(arm, "\n".join(lines)))
    except ArmFileError as e:
        for line in capped_lines(e.problems):
            print(f"error: {line}", file=sys.stderr)
        return 2
    except OSError as e:
        print(one_line(f"error: {e.filename or args.write_arm}: cannot write: "
                       f"{e.strerror or e}"), file=sys.stderr)
        return 2
    for w in arm.warnings:
        print(f"warning: {w}", file=sys.stderr)
    if not args.quiet:
        for n in arm.notes:
            print(f"derive: note: {n}")
        print(f"derive: wrote {args.write_arm} ({arm.n} joints, arm {arm.name!r})")
    return 0


def _list(args) -> int:
    """--list: the URDF's kinematic tree and what each candidate tip makes the chain."""
    from .armfile import ArmFileError
    from .urdf_tree import tree_listing
    try:
        text = tree_listing(args.arm)
    except ArmFileError as e:
        for line in e.problems:
            print(f"error: {line}", file=sys.stderr)
        return 2
    print(text)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:         # a second Ctrl-C while the first is handled
        print("derive: interrupted", file=sys.stderr)
        sys.exit(130)
