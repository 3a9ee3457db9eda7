"""A campaign's result as text (the command's report), provenance and the arm file's header."""
from __future__ import annotations

import datetime as _dt
import hashlib

import numpy as np

from ..safe_io import read_bytes
from .diagnostics import arm_file_ieff
from .estimates import Status
from .pipeline import CampaignResult

_LABELS = {"a": "G/I", "k": "K/I", "d": "Dv/I", "c": "Cr/I", "qe": "q_eq", "qs": "q_set"}


def _fmt(v, s=None):
    if s is None or not np.isfinite(s):
        return f"{v:.6g}"
    return f"{v:.6g} ± {s:.2g}"


def _ratio_params(fit):
    return [k for k in fit.free if k not in ("q0", "v0")]


def report_lines(r: CampaignResult, prior_label) -> list[str]:
    """The per-swing ratios, absolute values and the arm-parameter table with statuses."""
    out = [f"campaign {r.campaign.name}: {len(r.campaign.logs)} logs, prior {prior_label}",
           "", "per swing (ratios per Ieff; sigma: honest (residual correlation, model mismatch, "
           "integrator) / white-residual covariance / bootstrap):",
           f"{'log':18s} {'joint':9s} {'kind':10s} {'param':6s} {'value':>12s} {'sigma':>9s} "
           f"{'sig_white':>9s} {'sig_boot':>9s}"]
    for lg in r.campaign.logs:
        f = r.fits[lg.name]
        for k in _ratio_params(f):
            sb = f"{f.sigma_boot[k]:9.2g}" if k in f.sigma_boot else f"{'-':>9s}"
            out.append(f"{lg.name:18s} {lg.joint_name:9s} {lg.kind:10s} {_LABELS[k]:6s} "
                       f"{f.values[k]:12.6g} {f.sigma[k]:9.2g} "
                       f"{f.sigma_white.get(k, float('nan')):9.2g} {sb}")
        out.append(f"{'':18s} half-cycles {f.n_half}, fit RMS {f.rms * 1e3:.3g} mrad "
                   f"({f.rms_ratio:.2g} x the expected {f.expected_rms * 1e3:.3g} mrad"
                   f"{'' if f.reliable else ': UNRELIABLE'}), validation RMS "
                   f"{r.validation[lg.name] * 1e3:.3g} mrad, fit {f.fit_seconds:.2f} s")
        if f.outliers:
            pts = ", ".join(f"t = {t_:g} s ({d_ * 1e3:+.4g} mrad)" for t_, d_ in f.outliers[:5])
            more = f" and {len(f.outliers) - 5} more" if len(f.outliers) > 5 else ""
            out.append(f"{'':18s} outliers removed before the fit ({len(f.outliers)} sample(s) "
                       f"far off their neighbours): {pts}{more}")
    out += ["", "absolute per swing (needs a scale; 'no scale' = refused):"]
    for lg in r.campaign.logs:
        a = r.absolute.get(lg.name)
        if a is None:
            out.append(f"  {lg.name:18s} no scale (ratios only)")
            continue
        parts = [f"Ieff {_fmt(a['I'], a['sI'])} kg m^2"]
        for k, u in (("Gm", "N m"), ("Dv", "N m s/rad"), ("Cr", "N m")):
            if k in a:
                parts.append(f"{k} {_fmt(a[k], a['s' + k])} {u}")
        out.append(f"  {lg.name:18s} " + ", ".join(parts) + f"  [{a['method']}]")
    sol = r.solution
    out += ["", f"arm parameters (rank {sol.rank} of {len(sol.theta)} base parameters, "
                f"{sol.n_rows} equations):",
            f"{'parameter':30s} {'value':>13s} {'sigma':>10s} {'prior':>11s}  status"]
    for e in r.table:
        ss = f"{e.sigma:10.2g}" if np.isfinite(e.sigma) else f"{'-':>10s}"
        out.append(f"{e.name:30s} {e.value:13.6g} {ss} {e.prior:11.5g}  {e.status}")
    poor_q, adjusted = r.names(Status.POOR_FIT), r.names(Status.ADJUSTED)
    comb, kept = r.names(Status.COMBINATION), r.names(Status.PRIOR)
    if poor_q:
        out += ["", "UNRELIABLE (--accept-poor-fits): these values depend on the unreliable "
                "fit(s) " + ", ".join(lg.name for lg in r.poor) + ": " + ", ".join(poor_q)]
    if adjusted:
        out += ["", "adjusted for physical consistency (not determined by the swings; moved "
                "from the prior only as far as mass > 0, a positive-definite inertia with the "
                "triangle inequality and friction >= 0 need): " + ", ".join(adjusted)]
    if comb:
        out += ["", "only in combinations (the correction is split minimum-norm about the "
                "prior): " + ", ".join(comb)]
    if kept:
        out.append("kept from the prior (not determined by this campaign): " + ", ".join(kept))
    for s_ in r.suggestions:
        out.append(f"suggestion: {_suggestion(s_, '.4g', 'determined combination(s)')}")
    if r.never:
        out.append("no free or spring swing can determine individually (base-parameter "
                   "combinations only): " + ", ".join(r.never))
    return out


def _suggestion(s_, fmt, noun) -> str:
    lk = ", ".join(f"{k} = {v:{fmt}}" for k, v in s_["locked"].items())
    det = ("; determines " + ", ".join(s_["determines"])) if s_["determines"] else ""
    return f"{s_['kind']} swing of {s_['joint']} with {lk} -> +{s_['rank_gain']} {noun}{det}"


def provenance(r: CampaignResult, prior_path, manifest_path) -> dict:
    """The arm file's [provenance] table: tool, inputs with hashes, statuses, per-log fits."""
    sol = r.solution
    prov = {
        "tool": "derive.identification (pendulum-swing identification)",
        "date": _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat(),
        "prior": str(prior_path), "prior_sha256": r.prior.sha256,
        "manifest": str(manifest_path),
        "manifest_sha256": hashlib.sha256(read_bytes(manifest_path)).hexdigest(),
        "method": "output-error fit per swing (scipy least_squares), campaign linear least "
                  "squares on base parameters, minimum-norm update of the prior",
        "rank": sol.rank, "equations": sol.n_rows,
        "identified": r.names(Status.IDENTIFIED),
        "combinations": r.names(Status.COMBINATION), "kept_from_prior": r.names(Status.PRIOR),
        "adjusted_for_consistency": r.names(Status.ADJUSTED),
        "unreliable_fits": [lg.name for lg in r.poor], "poor_fit": r.names(Status.POOR_FIT),
        "left_out": [f"{n}: " + "; ".join(p_.split(": ", 1)[-1] for p_ in pr)
                     for n, pr in r.failed.items()],
        "undetermined_after_left_out": r.lost,
        "flagged_fits": [lg.name for lg in r.flagged],
        "prior_mismatch": r.mismatch,
        "suggestions": [_suggestion(s_, ".6g", "combination(s)") for s_ in r.suggestions],
        "not_identifiable_by_swings": r.never,
        "uncertainty": {e.name: float(e.sigma) for e in r.table
                        if e.status in (Status.IDENTIFIED, Status.POOR_FIT)
                        and np.isfinite(e.sigma)},
        "log": [],
    }
    for lg in r.campaign.logs:
        f = r.fits[lg.name]
        ent = {"name": lg.name, "file": str(lg.path), "sha256": lg.sha256, "joint": lg.joint_name,
               "kind": lg.kind, "scale": (lg.scale or {}).get("method", "none"),
               "fit_rms_rad": f.rms, "expected_rms_rad": f.expected_rms,
               "reliable": f.reliable, "validation_rms_rad": r.validation[lg.name],
               "half_cycles": f.n_half, "fit_seconds": round(f.fit_seconds, 4),
               "effective_samples": round(f.n_eff, 1)}
        if f.outliers:
            ent["outliers_removed"] = [[t_, d_] for t_, d_ in f.outliers]   # [t s, offset rad]
        for k in _ratio_params(f):
            ent[k] = f.values[k]
            ent["sigma_" + k] = f.sigma[k]
            if k in f.sigma_boot:
                ent["sigma_boot_" + k] = f.sigma_boot[k]
        if lg.name in r.absolute:
            ent["Ieff"] = r.absolute[lg.name]["I"]
            ent["sigma_Ieff"] = r.absolute[lg.name]["sI"]
        ent.update(arm_file_ieff(r.prior, lg, sol))
        prov["log"].append(ent)
    return prov


def header(r: CampaignResult, prior_path, manifest_path) -> str:
    """The comment at the top of the identified arm file."""
    text = (f"Identified by derive.identification from {manifest_path}\n"
            f"prior: {prior_path}; see [provenance] for logs, date and uncertainties.")
    if r.poor:
        text += ("\nUNRELIABLE: written with --accept-poor-fits; the values listed in "
                 "[provenance] poor_fit depend on the unreliable fits " +
                 ", ".join(lg.name for lg in r.poor) + ".")
    return text
