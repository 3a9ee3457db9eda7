"""What a campaign leaves undetermined, and which extra swings would determine it."""
from __future__ import annotations

import itertools
import math

import numpy as np

from .campaign import SubCampaign, build_rows
from .diagnostics import prior_theta
from .estimates import Status, arm_param_names, arm_table
from .model import NP, swing_regressors
from .solve import Row, solve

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
        return {e.name for e in arm_table(arm, sl) if e.status is Status.IDENTIFIED}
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
    never = [e.name for e in arm_table(arm, every) if e.status is not Status.IDENTIFIED]
    return out, never

def left_out_consequences(arm, campaign, fits, failed, theta0) -> list[str]:
    """Arm-file quantities that the left-out logs would have determined and that the
    remaining ones do not: the campaign's status with, for each failed log, the rows a
    fit at the prior's values would have given, against the status without them."""
    if not failed:
        return []
    kept = [lg for lg in campaign.logs if lg.name in fits]
    sub = SubCampaign(campaign, kept)
    rows = build_rows(arm, sub, fits, theta0)
    extra = []
    for lg in campaign.logs:
        if lg.name in failed:
            extra += candidate_rows(arm, prior_theta(arm, [j.name for j in arm.joints],
                                                      theta0, lg), lg.joint, lg.locked)
    def identified(rows_):
        return {e.name for e in arm_table(arm, solve(arm, rows_, theta0))
                if e.status is Status.IDENTIFIED}
    order = arm_param_names(arm)
    return sorted(identified(rows + extra) - identified(rows), key=order.index)
