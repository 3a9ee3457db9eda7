"""Whole-arm identification subcommands of `python -m derive.identification`:

  base  --arm ARM [--tip TIP]                 the base parameters, before any motion
  excite --arm ARM --out traj.csv [...]       an optimised excitation trajectory (CSV)
  fit-arm --logs CAMPAIGN --arm PRIOR --out ARM.toml   identify from excitation logs (and
                                              swing logs listed in the same manifest)

The UR5 example campaign comes from the closed-loop simulator: python -m sim.excitation_logs.

Errors are one line each ("error: file: what"), exit code 2, nothing written.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from ..armfile import ArmFileError, one_line
from ..armload import load_arm


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        print(f"error: {message} (usage: {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)


def _fail(lines) -> int:
    for ln in lines:
        print(f"error: {one_line(ln)}", file=sys.stderr)
    return 2


def _positive(kind):
    def conv(text):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a {kind.__name__}, got {text!r}") from None
        if not (v > 0 and math.isfinite(v)):
            raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
        return v
    return conv


def _load(args):
    return load_arm(args.arm, tip=args.tip) if args.tip else load_arm(args.arm)


def cmd_base(argv) -> int:
    p = _Parser(prog="python -m derive.identification base",
                description="Print the arm's base (identifiable) parameters.")
    p.add_argument("--arm", required=True, help="arm file or URDF")
    p.add_argument("--tip", help="tip link (URDF input)")
    p.add_argument("--states", type=_positive(int), default=400,
                   help="random states for the QR (default 400)")
    a = p.parse_args(argv)
    try:
        arm = _load(a)
    except ArmFileError as e:
        return _fail(e.problems)
    from .base_params import arm_base_parameters
    from .excitation import Limits
    lim = Limits.of_arm(arm, margin=0.0)
    bp = arm_base_parameters(arm, count=a.states, limits=(lim.q_lo, lim.q_hi))
    print(f"{arm.name}: theta per joint = m, m*c (3), inertia about the joint origin "
          "(ixx, ixy, iyy, ixz, iyz, izz), Dv, Cr, Ia")
    print("\n".join(bp.report()))
    return 0


def cmd_excite(argv) -> int:
    p = _Parser(prog="python -m derive.identification excite",
                description="Design a rest-to-rest Fourier excitation trajectory (CSV).")
    p.add_argument("--arm", required=True, help="arm file or URDF (the prior)")
    p.add_argument("--tip", help="tip link (URDF input)")
    p.add_argument("--out", required=True, help="CSV to write (t, q_<joint>, tau_pred_<joint>)")
    p.add_argument("--period", type=_positive(float), default=10.0, help="s (default 10)")
    p.add_argument("--harmonics", type=_positive(int), default=5, help="default 5")
    p.add_argument("--periods", type=_positive(int), default=2,
                   help="periods written (default 2)")
    p.add_argument("--rate", type=_positive(float), default=1000.0,
                   help="samples per second, >= 500 (default 1000)")
    p.add_argument("--acc-limit", type=_positive(float), default=None,
                   help="rad/s^2 for every joint (default 8; URDF has none)")
    p.add_argument("--margin", type=float, default=0.05,
                   help="fraction of every limit kept free (default 0.05)")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    if a.rate < 500:
        return _fail([f"--rate: must be at least 500 samples/s, got {a.rate:g}"])
    if not 0.0 <= a.margin < 1.0:
        return _fail([f"--margin: must be in [0, 1), got {a.margin:g}"])
    out = Path(a.out)
    if not (out.parent if str(out.parent) else Path(".")).is_dir():
        return _fail([f"{out}: the output folder does not exist"])
    try:
        arm = _load(a)
    except ArmFileError as e:
        return _fail(e.problems)
    from .excitation import Limits, Status, design, trajectory_csv
    lim = Limits.of_arm(arm, a.acc_limit, a.margin)
    ex = design(arm, a.period, a.harmonics, lim, seed=a.seed)
    if ex.status is not Status.OK:
        return _fail([f"{a.arm}: no trajectory within the limits; binding: {b}"
                      for b in ex.binding])
    from ..armwrite import write_atomic
    write_atomic(out, trajectory_csv(arm, ex, a.rate, a.periods), validate_arm=False)
    print(f"wrote {out}: {a.periods} x {a.period:g} s at {a.rate:g} Hz, {a.harmonics} harmonics "
          f"(bandwidth {a.harmonics / a.period:g} Hz), cond(W_b) = {ex.condition:.4g} "
          f"({ex.base.rank} base parameters; {ex.iterations} iterations, {ex.seconds:.1f} s)")
    for b in ex.binding:
        print(f"  active: {b}")
    print("  starts and ends at rest at q(0); move the arm there first. Self-collision is "
          "not checked.")
    return 0


def cmd_fit(argv, prog="python -m derive.identification fit-arm") -> int:
    p = _Parser(prog=prog, description="Identify the whole arm from excitation logs (and "
                "swing logs in the same campaign).")
    p.add_argument("--logs", required=True,
                   help="campaign manifest (TOML): kind = excitation logs, optionally swings")
    p.add_argument("--arm", required=True, help="prior arm file or URDF")
    p.add_argument("--tip", help="tip link (URDF prior)")
    p.add_argument("--out", required=True, help="identified arm file to write")
    p.add_argument("--force", action="store_true", help="replace --out when it exists")
    p.add_argument("--allow-outside", action="store_true",
                   help="read swing log files outside the manifest's folder")
    p.add_argument("--jobs", type=_positive(int), default=None,
                   help="worker processes for the swing fits (default 2)")
    p.add_argument("--name", help="[arm] name of the result (default <prior>_identified)")
    p.add_argument("--cutoff", type=_positive(float), help="Hz (default: from the bandwidth)")
    p.add_argument("--plots", help="folder for measured vs predicted torque PNGs")
    a = p.parse_args(argv)
    out = Path(a.out)
    if not (out.parent if str(out.parent) else Path(".")).is_dir():
        return _fail([f"{out}: the output folder does not exist"])
    for what, other in (("--arm", a.arm), ("--logs", a.logs)):
        if out.exists() and Path(other).exists() and out.resolve() == Path(other).resolve():
            return _fail([f"{out}: --out is the same file as {what}; write the identified arm "
                           "file to a new file"])
    if out.exists() and not a.force:
        return _fail([f"{out}: --out exists; pass --force to replace it (or write a new file)"])
    if a.plots and not Path(a.plots).is_dir():
        return _fail([f"{a.plots}: --plots folder does not exist"])
    from .arm_campaign import identify_arm_campaign
    from .logs import LogError
    try:
        prior = _load(a)
        camp = identify_arm_campaign(prior, a.logs, cutoff=a.cutoff,
                                     allow_outside=a.allow_outside, jobs=a.jobs)
    except (ArmFileError, LogError) as e:
        return _fail(e.problems)
    if any(out.resolve() == p_.resolve() for p_ in camp.log_paths()):
        return _fail([f"{out}: --out is one of the campaign's logs"])
    res, logs, swings = camp.fit, camp.logs, camp.swings
    text = identified_arm_text(prior, res, a, logs, swings)
    if a.plots:                     # before the arm file: a failure leaves no output file
        try:
            _plots(prior, res, logs, Path(a.plots))
        except OSError as e:
            return _fail([f"{e.filename or a.plots}: --plots: cannot write: {e.strerror or e}"])
    from ..armwrite import write_atomic
    try:
        write_atomic(out, text)
    except ArmFileError as e:
        return _fail(e.problems)
    _print_fit(prior, res, swings)
    print(f"wrote {out}\nnext: make derive ARM={out}")
    return 0


def identified_arm_text(prior, res, a, logs, swings=None) -> str:
    import hashlib

    from ..armwrite import arm_toml
    from .arm_fit import identified_links
    bp = res.base
    prov = {"identification": {
        "method": "whole-arm excitation: parallel-filtered weighted least squares on the base "
                  "parameters, then the physically consistent set nearest the prior",
        "prior": str(a.arm), "campaign": str(a.logs), "status": res.status.value,
        "cutoff_hz": round(res.cutoff, 6), "bandwidth_hz": round(res.bandwidth, 6),
        "condition": round(res.condition, 6), "rows": res.rows,
        "reproduction_sigma": round(res.reproduction, 6),
        "logs": {lg.name: hashlib.sha256(lg.path.read_bytes()).hexdigest()
                 for lg in logs if lg.path is not None},
        "kept_prior": [bp.combination(k) for k in res.kept_prior],
        "base": [f"{bp.combination(k)} = {res.theta_b[k]:.9g} +- {res.sigma_b[k]:.3g}"
                 for k in range(bp.rank)],
        "warnings": list(res.warnings)}}
    if swings:
        prov["identification"]["swing_logs"] = {lg.name: lg.sha256 for lg in swings.campaign.logs}
        prov["identification"]["swing_rows"] = [f"{r.what}: {r.b:.9g} +- {r.sigma:.3g}"
                                                for r in swings.rows]
    name = a.name or f"{prior.name}_identified"
    return arm_toml(prior, identified_links(res.theta, prior.n), name=name,
                    provenance=prov, header=f"Identified from {a.logs} (prior {a.arm}) by "
                    "python -m derive.identification fit-arm")


def _print_fit(prior, res, swings=None):
    bp = res.base
    if swings:
        print(f"swing logs: {len(swings.campaign.logs)} fitted, {len(swings.rows)} equations "
              "on the same parameters (G/Ieff, q_eq, Dv/Ieff, Cr/Ieff, absolute scales)")
        for lg in swings.campaign.logs:
            f = swings.fits[lg.name]
            print(f"  {lg.name}: {lg.kind} swing of {lg.joint_name}, fit RMS "
                  f"{f.rms * 1e3:.3g} mrad ({f.rms_ratio:.3g} x the floor)")
    print(f"filter: zero-phase Butterworth order 4 at {res.cutoff:.3g} Hz (trajectory bandwidth "
          f"{res.bandwidth:.3g} Hz), parallel filtering of tau and the regressor")
    print(f"{bp.rank} base parameters, cond {res.condition:.3g}, {res.rows} rows; "
          f"status: {res.status.value}")
    for w in res.warnings:
        print(f"warning: {w}")
    for k in range(bp.rank):
        mark = "  (prior: not excited)" if k in res.kept_prior else ""
        print(f"  theta_b{k + 1} = {res.theta_b[k]:+.6g} +- {res.sigma_b[k]:.2g}   "
              f"[{bp.combination(k, 4)}]{mark}")
    print(f"physically consistent set: reproduces the base parameters within "
          f"{res.reproduction:.2g} sigma")
    names = [j.name for j in prior.joints]
    for lg, v in res.validation.items():
        print(f"validation {lg}: torque RMS per joint (N*m), prior -> identified")
        for i, nm in enumerate(names):
            print(f"  {nm:<24} {v['prior'][i]:10.4g} -> {v['identified'][i]:.4g}")


def _plots(prior, res, logs, folder):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..regressor import regressor_function
    from .arm_fit import coulomb_column, process
    Yfun = regressor_function(prior)
    for lg in logs:
        if not lg.validate:
            continue
        p = process(lg, Yfun, res.cutoff, coulomb=coulomb_column(prior))
        t = np.arange(len(p.tau)) / p.rate
        fig, axs = plt.subplots(prior.n, 1, figsize=(8, 1.6 * prior.n), sharex=True)
        for i, ax in enumerate(np.atleast_1d(axs)):
            ax.plot(t, p.tau[:, i], "k", lw=1, label="measured (filtered)")
            ax.plot(t, p.Y[:, i] @ res.theta_prior, "C1", lw=0.8, label="prior")
            ax.plot(t, p.Y[:, i] @ res.theta, "C0--", lw=0.8, label="identified")
            ax.set_ylabel(f"{prior.joints[i].name}\nN*m", fontsize=7)
        np.atleast_1d(axs)[0].legend(fontsize=7)
        fig.savefig(folder / f"{lg.name}_torque.png", dpi=90)
        plt.close(fig)


COMMANDS = {"base": cmd_base, "excite": cmd_excite, "fit-arm": cmd_fit}


def main(argv) -> int:
    cmd, rest = argv[0], argv[1:]
    if cmd not in COMMANDS:
        return _fail([f"{cmd}: not available yet"])
    return COMMANDS[cmd](rest)
