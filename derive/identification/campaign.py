"""A campaign's fits and the linear equations they give (rows for identification.solve).

Each fitted swing gives linear equations in the base parameters theta (13 per link,
identification.model): with u = (cos qe, -sin qe),
    free swing:     Gs(theta) - a cos(qe) Ieff(theta) = 0,  Gc(theta) + a sin(qe) Ieff(theta) = 0
    any swing:      Dv_j - d Ieff(theta) = 0,  Cr_j - c Ieff(theta) = 0
    static torque:  G(theta; q_h) = tau
    added mass:     the free-swing equations with theta + dtheta (nonhomogeneous)
    virtual spring: Ieff(theta) = K / k
identification.solve solves them, .consistency makes the result physically consistent,
.suggest names what stays undetermined, .diagnostics checks the logs against the prior.
"""
from __future__ import annotations

import math
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from .fit import fit_swing
from .logs import LogError
from .model import NP, regressors, swing_regressors
from .scale import added_theta
from .solve import Row

def _fit_one(args):
    lg, ref, n_boot = args
    try:
        return lg.name, fit_swing(lg, ref=ref, n_boot=n_boot), None
    except LogError as e:
        return lg.name, None, e.problems

def fit_all(campaign, n_boot=200, jobs=None, keep_going=False):
    """Fit every log (2 processes by default).

    keep_going=False: raise LogError with every problem. keep_going=True: return
    (fits, failed) with failed = {log name: [problem lines]}; a spring swing whose
    reference free swing could not be fit fails too (it needs that fit)."""
    jobs = jobs or min(2, os.cpu_count() or 1)
    first = [lg for lg in campaign.logs if not (lg.kind == "spring" and lg.has_gravity)]
    second = [lg for lg in campaign.logs if lg not in first]
    fits, failed = {}, {}

    def run(batch):
        args = []
        for lg in batch:
            ref_name = lg.scale.get("reference")
            if ref_name is not None and ref_name in failed:
                failed[lg.name] = [f"{lg.source}: its reference free swing {ref_name!r} could "
                                   "not be fit (the spring fit needs its G/I and q_eq)"]
                continue
            args.append((lg, fits.get(ref_name), n_boot))
        if jobs > 1 and len(args) > 1:
            import multiprocessing as mp
            ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
            with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as ex:
                res = list(ex.map(_fit_one, args))
        else:
            res = [_fit_one(a) for a in args]
        for name, fit, probs in res:
            if fit is None:
                failed[name] = probs
            else:
                fits[name] = fit
    run(first)
    if keep_going or not failed:
        run(second)
    if keep_going:
        return fits, failed
    if failed:
        raise LogError([p for probs in failed.values() for p in probs])
    return fits

class SubCampaign:
    """A campaign view with only some of its logs (the ones that could be fit)."""
    def __init__(self, campaign, logs):
        self.name, self.path, self.meta = campaign.name, campaign.path, campaign.meta
        self.logs = list(logs)

    def by_name(self, name):
        for lg in self.logs:
            if lg.name == name:
                return lg
        raise KeyError(name)

def without_failed(campaign, fits):
    """The campaign restricted to the logs that were fit."""
    return SubCampaign(campaign, [lg for lg in campaign.logs if lg.name in fits])

def _ratio_rows(fit, pI, pGs, pGc, dth, jb, Iprior, gravity):
    rows = []
    a, qe = fit.values["a"], fit.values["qe"]
    As, Ac = a * math.cos(qe), -a * math.sin(qe)
    if gravity and "a" in fit.free and fit.kind == "free":
        ia, iq = fit.free.index("a"), fit.free.index("qe")
        C = fit.cov[np.ix_([ia, iq], [ia, iq])].copy()
        C[1, 1] = max(C[1, 1], fit.sigma["qe"] ** 2)
        Jm = np.array([[math.cos(qe), -a * math.sin(qe)], [-math.sin(qe), -a * math.cos(qe)]])
        CA = Jm @ C @ Jm.T
        for phiG, A, var, tag in ((pGs, As, CA[0, 0], "Gs"), (pGc, Ac, CA[1, 1], "Gc")):
            phi = phiG - A * pI
            b = -(phiG @ dth) + A * (pI @ dth)
            rows.append(Row(phi, b, math.sqrt(var) * Iprior + 1e-12, f"{fit.name}: {tag}"))
    for key, off, tag in (("d", 10, "Dv"), ("c", 11, "Cr")):
        if key in fit.free:
            v, s = fit.values[key], fit.sigma[key]
            phi = -v * pI.copy()
            phi[jb + off] += 1.0
            rows.append(Row(phi, v * (pI @ dth), s * Iprior + 1e-12, f"{fit.name}: {tag}"))
    return rows

def build_rows(arm, campaign, fits, theta0):
    rows = []
    names = [j.name for j in arm.joints]
    for lg in campaign.logs:
        fit = fits[lg.name]
        j = lg.joint
        pI, pGs, pGc = swing_regressors(arm, j, lg.locked)
        sc = lg.scale or {"method": "none"}
        dth = np.zeros_like(theta0)
        if sc["method"] == "added_mass":
            link = names.index(sc.get("link", names[j]))
            dth = added_theta(arm, link, sc["mass"], sc["position"])
        Ip = float(pI @ (theta0 + dth))
        new = _ratio_rows(fit, pI, pGs, pGc, dth, NP * j, Ip, lg.has_gravity)
        if sc["method"] == "added_mass":
            # the mass and position uncertainties enter the nonhomogeneous terms of all
            # of this log's rows at once (correlated): kept apart as shared measurements
            # and propagated through the solution (solve), not added to each row's sigma
            sm, sp = sc.get("sigma_mass", 0.0), sc.get("sigma_position", 0.0)
            pos = np.asarray(sc["position"], float)
            for tag, dm, dpos in [("mass", sm, np.zeros(3))] + [
                    (f"position[{i}]", 0.0, sp * e) for i, e in enumerate(np.eye(3))]:
                if dm == 0 and not np.any(dpos):
                    continue
                d2 = added_theta(arm, link, sc["mass"] + dm, pos + dpos)
                alt = _ratio_rows(fit, pI, pGs, pGc, d2, NP * j, Ip, lg.has_gravity)
                for r0, r1 in zip(new, alt):
                    r0.sens[f"{lg.name}: scale.{tag}"] = r1.b - r0.b
        rows += new
        if sc["method"] == "static_torque":
            q = np.zeros(arm.n)
            for k, v in lg.locked.items():
                q[k] = v
            q[j] = sc["angle"]
            _, pG = regressors(arm, j, q)
            rows.append(Row(pG, sc["torque"], sc.get("sigma", 0.0) + 1e-9 * abs(sc["torque"]) + 1e-12,
                            f"{lg.name}: static torque"))
        if sc["method"] == "virtual_spring":
            K, sK = sc["stiffness"], sc.get("sigma", 0.0)
            k, sk = fit.values["k"], fit.sigma["k"]
            rows.append(Row(pI, K / k, (K / k) * math.hypot(sK / K, sk / k) + 1e-12,
                            f"{lg.name}: virtual spring"))
    return rows
