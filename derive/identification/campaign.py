"""Combine the swings of a campaign into the arm file's parameters.

Each fitted swing gives linear equations in the base parameters theta (13 per link,
identification.model): with u = (cos qe, -sin qe),
    free swing:     Gs(theta) - a cos(qe) Ieff(theta) = 0,  Gc(theta) + a sin(qe) Ieff(theta) = 0
    any swing:      Dv_j - d Ieff(theta) = 0,  Cr_j - c Ieff(theta) = 0
    static torque:  G(theta; q_h) = tau
    added mass:     the free-swing equations with theta + dtheta (nonhomogeneous)
    virtual spring: Ieff(theta) = K / k
Rows are weighted by their standard deviations. The parameters are scaled by
characteristic sizes from the prior; the SVD of the weighted, scaled matrix gives the
directions the campaign determines (posterior std below DETERMINED_STD of the scale).
The solution moves the prior only along those directions (minimum-norm update): the
undetermined directions keep the prior (CAD) values. Parameters whose unit vector lies
in the determined subspace are "identified"; the others keep the prior, and
`suggest` searches candidate swings (joint, locked angles) that would determine them.
"""
from __future__ import annotations

import itertools
import math
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from .fit import FitResult, fit_swing
from .logs import LogError
from .model import NP, THETA_NAMES, arm_theta, pendulum_constants, swing_regressors, regressors
from .scale import added_theta
from .swing_model import simulate_fast

DETERMINED_STD = 0.05       # a direction is determined when its std < 5% of the parameter scale
PRIOR_REL_SIGMA = 0.3       # the prior's (CAD) 1-sigma, relative to the parameter scale
IN_SUBSPACE = 1e-3          # |residual of e_k outside the determined subspace|


@dataclass
class Row:
    phi: np.ndarray
    b: float
    sigma: float            # independent (per-row) 1-sigma of b
    what: str
    sens: dict = field(default_factory=dict)   # shared measurement -> change of b at +1 sigma


@dataclass
class Solution:
    theta: np.ndarray
    cov: np.ndarray
    prior: np.ndarray
    scale: np.ndarray
    status: list            # per parameter: "identified" | "combination" | "prior"
    sigma: np.ndarray       # per parameter, nan unless identified
    rank: int
    n_rows: int
    names: list             # "joint.param"
    sv: np.ndarray
    basis: np.ndarray       # determined directions (scaled coordinates), columns
    consistency: dict | None = None   # set by make_consistent when it moved links
    theta_free: np.ndarray | None = None   # the solution before make_consistent

    def cov_with_prior(self, rel=None):
        """Covariance that also holds the prior's uncertainty (rel x the parameter scale,
        PRIOR_REL_SIGMA by default) along the directions no swing determines."""
        rel = PRIOR_REL_SIGMA if rel is None else rel
        P = len(self.theta)
        B = self.basis if self.rank else np.zeros((P, 0))
        Pn = np.eye(P) - B @ B.T
        return self.cov + rel ** 2 * Pn * np.outer(self.scale, self.scale)


def param_names(arm):
    return [f"{j.name}.{p}" for j in arm.joints for p in THETA_NAMES]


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


def left_out_consequences(arm, campaign, fits, failed, theta0) -> list[str]:
    """Arm-file quantities that the left-out logs would have determined and that the
    remaining ones do not: the campaign's status with, for each failed log, the rows a
    fit at the prior's values would have given, against the status without them."""
    if not failed:
        return []
    kept = [lg for lg in campaign.logs if lg.name in fits]
    sub = _SubCampaign(campaign, kept)
    rows = build_rows(arm, sub, fits, theta0)
    extra = []
    for lg in campaign.logs:
        if lg.name in failed:
            extra += candidate_rows(arm, _prior_theta(arm, [j.name for j in arm.joints],
                                                      theta0, lg), lg.joint, lg.locked)
    with_ = {n for n, _, _, st, _ in arm_table(arm, solve(arm, rows + extra, theta0))
             if st == "identified"}
    without = {n for n, _, _, st, _ in arm_table(arm, solve(arm, rows, theta0))
               if st == "identified"}
    return sorted(with_ - without, key=lambda n: [q for q in param_names_arm(arm)].index(n)
                  if n in param_names_arm(arm) else 0)


def param_names_arm(arm):
    return [f"{j.name}.{q}" for j in arm.joints for q in ARM_QUANTITIES]


class _SubCampaign:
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
    return _SubCampaign(campaign, [lg for lg in campaign.logs if lg.name in fits])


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


def param_scale(arm, theta0):
    s = np.zeros_like(theta0)
    for i, j in enumerate(arm.joints):
        b = NP * i
        m = max(theta0[b], 0.1)
        L = 0.1 + max(abs(x) for x in j.origin_xyz)
        s[b] = m
        s[b + 1:b + 4] = np.maximum(np.abs(theta0[b + 1:b + 4]), m * 0.02)
        Iscale = max(float(np.max(np.abs(theta0[b + 4:b + 7]))), 1e-4)
        s[b + 4:b + 7] = np.maximum(np.abs(theta0[b + 4:b + 7]), 0.05 * Iscale)
        s[b + 7:b + 10] = 0.05 * Iscale
        s[b + 10] = max(theta0[b + 10], 0.01)
        s[b + 11] = max(theta0[b + 11], 0.01)
        s[b + 12] = max(theta0[b + 12], 1e-3)
        del L
    return s


def weighted_system(rows, S):
    """(A, b) of the equations whitened by their full covariance: each row's own sigma plus
    the shared measurements (an added mass and its position enter all rows of its log:
    C_b = diag(sigma^2) + sum_n s_n s_n^T, s_n = the change of b at +1 sigma of n);
    A = L^-1 Phi diag(S), b = L^-1 b with C_b = L L^T (generalised least squares)."""
    Phi = np.array([r.phi for r in rows]) * S
    bb = np.array([r.b for r in rows])
    sig = np.array([r.sigma for r in rows])
    keys = sorted({k for r in rows for k in r.sens})
    if not keys:
        return Phi / sig[:, None], bb / sig
    from scipy.linalg import cholesky, solve_triangular
    Sn = np.array([[r.sens.get(k, 0.0) for k in keys] for r in rows])
    C = np.diag(sig ** 2) + Sn @ Sn.T
    L = cholesky(C, lower=True)
    return solve_triangular(L, Phi, lower=True), solve_triangular(L, bb, lower=True)


def solve(arm, rows, theta0) -> Solution:
    S = param_scale(arm, theta0)
    names = param_names(arm)
    P = len(theta0)
    if not rows:
        return Solution(theta0.copy(), np.zeros((P, P)), theta0, S, ["prior"] * P,
                        np.full(P, np.nan), 0, 0, names, np.zeros(0), np.zeros((P, 0)))
    A, b = weighted_system(rows, S)
    U, sv, Vt = np.linalg.svd(A, full_matrices=False)
    r = int(np.sum(sv > 1.0 / DETERMINED_STD))
    Ur, sr, Vr = U[:, :r], sv[:r], Vt[:r].T
    x0 = theta0 / S
    dx = Vr @ ((Ur.T @ (b - A @ x0)) / sr)
    theta = (x0 + dx) * S
    Cx = (Vr / sr ** 2) @ Vr.T
    cov = Cx * np.outer(S, S)
    status, sig = [], np.full(P, np.nan)
    for k in range(P):
        e = np.zeros(P); e[k] = 1.0
        inside = np.linalg.norm(Vr.T @ e) if r else 0.0
        out = math.sqrt(max(1 - inside ** 2, 0.0))
        if out < IN_SUBSPACE:
            status.append("identified")
            sig[k] = math.sqrt(max(cov[k, k], 0.0))
        elif inside > 0.05:
            status.append("combination")
        else:
            status.append("prior")
    return Solution(theta, cov, theta0, S, status, sig, r, len(rows), names, sv, Vr)


# ---------------------------------------------------------------- physical consistency
CONSISTENCY_MARGIN = 1e-3   # J(theta) >= this x J(prior): a strict, printable margin


def pseudo_inertia(th13):
    """4x4 pseudo-inertia J = [[Sigma, h], [h^T, m]] of one link's base parameters
    (Sigma = tr(I_o)/2 1 - I_o, I_o about the link-frame origin, h = m c). J > 0 exactly
    when m > 0 and the inertia about the COM is positive definite and satisfies the
    triangle inequality (Wensing, Kim & Slotine 2017)."""
    m, hx, hy, hz, ixx, iyy, izz, ixy, ixz, iyz = th13[:10]
    Io = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    J = np.zeros((4, 4))
    J[:3, :3] = 0.5 * np.trace(Io) * np.eye(3) - Io
    J[:3, 3] = J[3, :3] = (hx, hy, hz)
    J[3, 3] = m
    return J


def _from_pseudo(J):
    S = J[:3, :3]
    Io = np.trace(S) * np.eye(3) - S
    return [J[3, 3], *J[:3, 3], Io[0, 0], Io[1, 1], Io[2, 2], Io[0, 1], Io[0, 2], Io[1, 2]]


def inconsistent_links(arm, theta, J0=None):
    """Indices of links whose parameters are not physically consistent: pseudo-inertia not
    positive definite (mass, inertia, triangle inequality), or Dv, Cr, Ia < 0."""
    bad = []
    for i in range(arm.n):
        t = theta[NP * i:NP * (i + 1)]
        J = pseudo_inertia(t)
        if J0 is not None:
            J = J - CONSISTENCY_MARGIN * J0[i]
        if np.linalg.eigvalsh(J)[0] <= 0 or min(t[10], t[11], t[12]) < 0:
            bad.append(i)
    return bad


def _pseudo_basis():
    """E_k (4x4) with J = sum_k theta_k E_k over the 10 inertial base parameters."""
    E = []
    for k in range(10):
        t = np.zeros(10)
        t[k] = 1.0
        E.append(pseudo_inertia(t))
    return np.array(E)


def make_consistent(arm, rows, sol: Solution, eps=1e-4) -> tuple[Solution, list]:
    """The nearest physically consistent parameters to the campaign's solution, in the
    campaign's own information metric.

    Minimises |R (x - x_sol)|^2 with R^T R = A^T A + eps 1, in the scaled coordinates
    x = theta / scale (A: the weighted, scaled equations of the swings), so that the
    combinations the swings determine stay where they put them and the directions no swing
    determines move only as far as consistency needs. Each inconsistent link is
    parametrised so that it cannot be anything but consistent: the log-Cholesky factor L of
    its pseudo-inertia, J = L L^T + CONSISTENCY_MARGIN J_prior (mass > 0, inertia positive
    definite with the triangle inequality, for any L), and Dv, Cr, Ia = s^2 >= 0; scipy
    least_squares (trf) with the analytic Jacobian. The other links are not touched.
    Returns (solution, indices of links moved); the solution is unchanged when it is
    consistent already."""
    from scipy.optimize import least_squares
    J0 = [pseudo_inertia(sol.prior[NP * i:NP * (i + 1)]) for i in range(arm.n)]
    bad = inconsistent_links(arm, sol.theta, J0)
    if not bad:
        return sol, []
    S = sol.scale
    P = len(S)
    A = weighted_system(rows, S)[0] if rows else np.zeros((0, P))
    _, sv, Vt = np.linalg.svd(A, full_matrices=True) if rows else (None, np.zeros(0), np.eye(P))
    lam = np.zeros(P)
    lam[:len(sv)] = sv ** 2
    R = np.sqrt(lam + eps)[:, None] * Vt        # R^T R = A^T A + eps 1
    xu = sol.theta / S
    tril = np.tril_indices(4)
    diag_pos = [k for k, (r_, c_) in enumerate(zip(*tril)) if r_ == c_]
    E = _pseudo_basis().reshape(10, 16)          # J = theta_10 . E
    Einv = np.linalg.pinv(E)                     # theta_10 = vec(J) . Einv

    def unpack(phi):
        th = sol.theta.copy()
        dth = np.zeros((P, len(phi)))
        for n, i in enumerate(bad):
            p = phi[13 * n:13 * (n + 1)]
            b = NP * i
            L = np.zeros((4, 4))
            L[tril] = p[:10]
            dl = np.diag(L).copy()
            L[np.diag_indices(4)] = np.exp(dl)
            J = L @ L.T + CONSISTENCY_MARGIN * J0[i]
            th[b:b + 10] = J.reshape(16) @ Einv
            for k, (r_, c_) in enumerate(zip(*tril)):
                Ek = np.zeros((4, 4))
                Ek[r_, c_] = L[r_, c_] if r_ == c_ else 1.0     # d L / d p_k
                dJ = Ek @ L.T + L @ Ek.T
                dth[b:b + 10, 13 * n + k] = dJ.reshape(16) @ Einv
            th[b + 10:b + 13] = p[10:13] ** 2
            for m in range(3):
                dth[b + 10 + m, 13 * n + 10 + m] = 2 * p[10 + m]
        return th, dth

    def pack():
        phi = np.zeros(13 * len(bad))
        for n, i in enumerate(bad):
            b = NP * i
            J = pseudo_inertia(sol.theta[b:b + NP]) - CONSISTENCY_MARGIN * J0[i]
            w, V = np.linalg.eigh(0.5 * (J + J.T))
            J = (V * np.maximum(w, 1e-6 * max(w[-1], 1e-300))) @ V.T
            L = np.linalg.cholesky(J)
            L[np.diag_indices(4)] = np.log(np.diag(L))
            phi[13 * n:13 * n + 10] = L[tril]
            phi[13 * n + 10:13 * n + 13] = np.sqrt(np.maximum(sol.theta[b + 10:b + 13], 0.0))
        return phi

    def fun(phi):
        th, _ = unpack(phi)
        return R @ (th / S - xu)

    def jac(phi):
        _, dth = unpack(phi)
        return R @ (dth / S[:, None])
    res = least_squares(fun, pack(), jac=jac, method="trf", xtol=1e-12, ftol=1e-12,
                        gtol=1e-12, max_nfev=300)
    theta, _ = unpack(res.x)
    del diag_pos
    moved = [i for i in range(arm.n)
             if np.any(np.abs(theta[NP * i:NP * (i + 1)] - sol.theta[NP * i:NP * (i + 1)])
                       > 1e-9 * S[NP * i:NP * (i + 1)])]
    out = Solution(theta, sol.cov, sol.prior, sol.scale, sol.status, sol.sigma, sol.rank,
                   sol.n_rows, sol.names, sol.sv, sol.basis, theta_free=sol.theta.copy())
    dx = theta / S - xu
    out.consistency = {"links": [arm.joints[i].name for i in bad],
                       "moved": [arm.joints[i].name for i in moved],
                       "data_chi2": float(np.sum((A @ dx) ** 2)), "nfev": int(res.nfev)}
    return out, moved


def candidate_rows(arm, theta0, joint, locked, sigma_rel=1e-4):
    """Rows a new swing (free, or virtual spring if no gravity) would add, from the prior."""
    pI, pGs, pGc = swing_regressors(arm, joint, locked)
    I = pI @ theta0
    Gs, Gc = pGs @ theta0, pGc @ theta0
    rows = []
    if math.hypot(Gs, Gc) > 1e-9:
        a = math.hypot(Gs, Gc) / I
        qe = math.atan2(-Gc, Gs)
        As, Ac = a * math.cos(qe), -a * math.sin(qe)
        rows.append(Row(pGs - As * pI, 0.0, sigma_rel * a * I, "Gs"))
        rows.append(Row(pGc - Ac * pI, 0.0, sigma_rel * a * I, "Gc"))
    else:
        rows.append(Row(pI, I, sigma_rel * I, "spring"))
    b = NP * joint
    for off in (10, 11):
        v = theta0[b + off] / I
        phi = -v * pI.copy()
        phi[b + off] += 1.0
        rows.append(Row(phi, 0.0, max(sigma_rel * v * I, 1e-6), "friction"))
    return rows


def suggest(arm, rows, theta0, sol, max_suggestions=4):
    """Greedy search of extra swings that determine parameters the campaign leaves at the prior."""
    grid = (-math.pi / 2, -math.pi / 4, 0.0, math.pi / 4, math.pi / 2)
    cands = []
    for j in range(arm.n):
        others = [k for k in range(arm.n) if k != j]
        for angles in itertools.product(grid, repeat=len(others)):
            # proximal angles only rotate the gravity direction: vary them only if they matter
            locked = dict(zip(others, angles))
            cands.append((j, locked))
    # remove duplicates that give identical rows
    uniq, seen = [], set()
    for j, lk in cands:
        rr = candidate_rows(arm, theta0, j, lk)
        key = tuple(np.round(np.concatenate([r.phi / np.linalg.norm(r.phi) for r in rr
                                             if np.linalg.norm(r.phi) > 0]), 6))
        if key in seen:
            continue
        seen.add(key)
        uniq.append((j, lk, rr))
    def identified(sl):
        return {name for name, _, _, st, _ in arm_table(arm, sl) if st == "identified"}
    cur = list(rows)
    base = solve(arm, cur, theta0)
    have = identified(base)
    rank = base.rank
    out = []
    for _ in range(max_suggestions):
        best = None
        for j, lk, rr in uniq:
            s = solve(arm, cur + rr, theta0)
            if s.rank <= rank:
                continue
            new = identified(s) - have
            score = (len(new), s.rank)
            if best is None or score > best[0]:
                best = (score, j, lk, rr, new, s.rank)
        if best is None:
            break
        _, j, lk, rr, new, r_new = best
        cur += rr
        have |= new
        out.append({"joint": arm.joints[j].name,
                    "kind": "free" if len(rr) == 4 else "spring",
                    "locked": {arm.joints[k].name: v for k, v in lk.items()},
                    "rank_gain": r_new - rank,
                    "determines": sorted(new)})
        rank = r_new
    every = solve(arm, rows + [r for _, _, rr in uniq for r in rr], theta0)
    never = [name for name, _, _, st, _ in arm_table(arm, every) if st != "identified"]
    return out, never


def validate(arm, campaign, fits, theta):
    """Re-simulate every log with the identified model; angle RMS error per log (rad)."""
    names = [j.name for j in arm.joints]
    out = {}
    for lg in campaign.logs:
        fit = fits[lg.name]
        sc = lg.scale or {}
        th = _prior_theta(arm, names, theta, lg)
        I, Gm, qe = pendulum_constants(arm, lg.joint, lg.locked, th)
        b = NP * lg.joint
        K = sc.get("stiffness", 0.0) if lg.kind == "spring" else 0.0
        qs = fit.values["qs"]
        if Gm < 1e-9:
            Gm, qe = 0.0, 0.0
        p = (Gm / I, K / I, th[b + 10] / I, th[b + 11] / I, qe, qs)
        qsim = simulate_fast(p, fit.values["q0"], fit.values["v0"], float(fit.t[0]), fit.t, fit.h)
        out[lg.name] = float(np.sqrt(np.mean((qsim - fit.q) ** 2)))
    return out


ARM_QUANTITIES = ("mass", "com.x", "com.y", "com.z", "inertia.ixx", "inertia.iyy", "inertia.izz",
                  "inertia.ixy", "inertia.ixz", "inertia.iyz", "viscous_friction",
                  "coulomb_friction", "rotor_inertia")


def arm_values(theta):
    from .model import theta_links
    out = []
    for (m, c, ic, dv, cr, ia) in theta_links(theta):
        out += [m, *c, *ic, dv, cr, ia]
    return np.array(out, float)


def arm_table(arm, sol: Solution):
    """Per arm-file quantity: (name, value, sigma, status, prior value), first-order propagation."""
    v = arm_values(sol.theta)
    vf = v if sol.theta_free is None else arm_values(sol.theta_free)
    # the prior's own numbers (not round-tripped through barycentric parameters)
    v0 = np.array([x for j in arm.joints for x in (j.link.mass, *j.link.com, *j.link.inertia,
                                                   j.viscous_friction, j.coulomb_friction,
                                                   j.rotor_inertia)], float)
    P = len(sol.theta)
    J = np.zeros((P, P))
    for k in range(P):
        h = 1e-6 * sol.scale[k]
        e = np.zeros(P); e[k] = h
        J[:, k] = (arm_values(sol.theta + e) - arm_values(sol.theta - e)) / (2 * h)
    C = J @ sol.cov @ J.T
    rows = []
    for i, jt in enumerate(arm.joints):
        for q, name in enumerate(ARM_QUANTITIES):
            k = NP * i + q
            g = J[k] * sol.scale                 # gradient in scaled coordinates
            ng = np.linalg.norm(g)
            if ng == 0:
                st = "prior"
            else:
                inside = np.linalg.norm(sol.basis.T @ (g / ng)) if sol.rank else 0.0
                out = math.sqrt(max(1 - inside ** 2, 0.0))
                st = "identified" if out < IN_SUBSPACE else ("combination" if inside > 0.05 else "prior")
            s = math.sqrt(max(C[k, k], 0.0)) if st == "identified" else float("nan")
            # a value the campaign does not determine keeps the prior exactly (the round
            # trip through barycentric parameters would otherwise leave ~1e-17 noise),
            # unless physical consistency moved it ("adjusted")
            if st == "prior":
                if abs(v[k] - vf[k]) > 1e-9 * max(abs(v0[k]), abs(v[k]), 1e-12):
                    st = "adjusted"
                    val = float(v[k])
                else:
                    val = float(v0[k])
            else:
                val = float(v[k])
            rows.append((f"{jt.name}.{name}", val, s, st, float(v0[k])))
    return rows


def table_links(table, n_joints: int):
    """Per joint (mass, com, inertia6, Dv, Cr, Ia), from arm_table rows (prior-snapped)."""
    vals = [r[1] for r in table]
    nq = len(ARM_QUANTITIES)
    out = []
    for i in range(n_joints):
        t = vals[nq * i:nq * (i + 1)]
        out.append((t[0], tuple(t[1:4]), tuple(t[4:10]), t[10], t[11], t[12]))
    return out


# ---------------------------------------------------------------- metadata against physics
PRIOR_COM_ERROR = 0.01          # m: plausible error of the prior's centre of mass ...
PRIOR_COM_REL_ERROR = 0.10      # ... plus this fraction of its lever arm about the axis
MIN_QE_TOLERANCE = math.radians(10.0)
IEFF_RATIO_LIMIT = 5.0          # absolute Ieff vs the prior's: beyond this factor, refused


def _wrap(x):
    return (x + math.pi) % (2 * math.pi) - math.pi


def qe_tolerance(arm, joint, theta, Gm):
    """The plausible error (rad) of the prior's equilibrium angle: a centre of mass off by
    PRIOR_COM_ERROR + PRIOR_COM_REL_ERROR x its lever arm, seen from the axis."""
    g = float(np.linalg.norm(arm.gravity))
    M = sum(float(theta[NP * i]) for i in range(joint, arm.n))
    r = Gm / (g * M) if g > 0 and M > 0 else 0.0
    tol = math.atan2(PRIOR_COM_ERROR + PRIOR_COM_REL_ERROR * r, r)
    return max(tol, MIN_QE_TOLERANCE)


def _prior_theta(arm, names, theta0, lg):
    """The parameter vector theta0 as the log's swing sees it: with the added mass when
    the log's scale is `added_mass` (a new array then; theta0 itself otherwise)."""
    sc = lg.scale or {}
    if sc.get("method") != "added_mass":
        return theta0
    return theta0 + added_theta(arm, names.index(sc.get("link", names[lg.joint])),
                                sc["mass"], sc["position"])


def prior_mismatches(arm, campaign, fits) -> list[str]:
    """Metadata that contradicts the physics the prior arm file predicts (one line each,
    naming the likely cause): the fitted equilibrium of every swing with gravity against
    the prior's at the locked angles, and the sign of a static torque against the prior's
    gravity moment at its angle."""
    theta0 = arm_theta(arm)
    names = [j.name for j in arm.joints]
    out = []
    for lg in campaign.logs:
        fit = fits.get(lg.name)
        if fit is None or not lg.has_gravity or "qe" not in fit.free:
            continue
        sc = lg.scale or {}
        th = _prior_theta(arm, names, theta0, lg)
        _, Gm0, qe0 = pendulum_constants(arm, lg.joint, lg.locked, th)
        if Gm0 <= 0:
            continue
        tol = qe_tolerance(arm, lg.joint, th, Gm0) + 3 * fit.sigma.get("qe", 0.0)
        qe = fit.values["qe"]
        d = _wrap(qe - qe0)
        where = (f"{lg.source}: q_eq = {qe:.4f} rad from the fit, but the prior arm file puts "
                 f"the equilibrium of {lg.joint_name!r} at {_wrap(qe0):.4f} rad at these locked "
                 f"angles (off by {math.degrees(d):+.1f} deg; the prior's plausible error is "
                 f"{math.degrees(tol):.0f} deg)")
        if abs(d) > tol:
            counts = lg.units == "counts"
            if abs(_wrap(qe + qe0)) <= tol:
                cause = ("the fitted equilibrium is the mirror image of the predicted one: the "
                         "angle's sign is reversed; check `direction` (+1/-1) of the log"
                         if counts else "the fitted equilibrium is the mirror image of the "
                         "predicted one: the angle's sign is reversed in the log")
                cause += f", or the sign of joint {lg.joint_name!r}'s axis in the prior arm file"
            elif counts and lg.lsb:
                z = lg.meta.get("zero_counts", 0)
                direction = lg.meta.get("direction", 1)
                n = int(round(-d / lg.lsb * direction))
                cause = (f"a constant angle offset: zero_counts = {z} looks {abs(n)} counts too "
                         f"{'large' if n > 0 else 'small'} (zero_counts = {z - n} would agree "
                         "with the prior), or the locked angles are wrong")
            else:
                cause = ("a constant angle offset: the log's q = 0 is not the arm file's zero "
                         "pose, or the locked angles are wrong")
            out.append(f"{where}: likely cause: {cause}")
        if sc.get("method") == "static_torque":
            pred = Gm0 * math.sin(sc["angle"] - qe0)
            if abs(math.sin(sc["angle"] - qe0)) > 0.2 and pred * sc["torque"] < 0:
                out.append(f"{lg.source}: scale.torque = {sc['torque']:g} N m, but the prior arm "
                           f"file predicts a gravity moment of {pred:+.4g} N m at angle "
                           f"{sc['angle']:g} rad (opposite sign): likely cause: the torque's "
                           "sign convention (it is the holding torque, = G(q_h)), the log's "
                           f"`direction`, or the sign of joint {lg.joint_name!r}'s axis")
    return out


def ieff_mismatches(arm, campaign, absolute) -> list[str]:
    """Absolute Ieff of each scaled swing against the prior's at its locked angles:
    negative, or more than IEFF_RATIO_LIMIT times off, names the likely causes."""
    theta0 = arm_theta(arm)
    names = [j.name for j in arm.joints]
    out = []
    for lg in campaign.logs:
        a = absolute.get(lg.name)
        if a is None:
            continue
        th = _prior_theta(arm, names, theta0, lg)
        I0, _, _ = pendulum_constants(arm, lg.joint, lg.locked, th)
        I = a["I"]
        if I <= 0 or not (1 / IEFF_RATIO_LIMIT <= I / I0 <= IEFF_RATIO_LIMIT):
            what = "negative" if I <= 0 else f"{I / I0:.3g} x the prior's"
            out.append(f"{lg.source}: Ieff = {I:.4g} kg m^2 from {a['method']} is {what} "
                       f"({I0:.4g} kg m^2): likely cause: the scale measurement (units, sign), "
                       "the log's `direction` or zero_counts, or the axis sign in the prior")
    return out
