"""Absolute scale: a free swing only gives G/Ieff, Dv/Ieff and Cr/Ieff.

Methods (each refuses to give absolute values without its measurement):
- static gravity torque: tau measured at joint angle q_h with the link at rest
  -> Gm = tau / sin(q_h - qe), Ieff = Gm / a;
- added mass: a second free swing with a point mass m at a known position p in a
  link frame -> known dI = m |p_perp|^2 and gravity moment dG; from
  Ieff a1 u1 + dG = (Ieff + dI) a2 u2 (u = gravity direction (cos qe, -sin qe))
  -> Ieff by least squares;
- virtual spring: a P-only loop of known stiffness K -> k = K/Ieff, Ieff = K / k.
The vertical waist (no gravity) takes the virtual spring; a coast-down log of it
(d, c only) borrows Ieff from a scaled swing of the same joint at the same distal
locked angles (Ieff of joint j does not depend on the angles of joints 0..j).
Uncertainties: first-order propagation (numerical derivatives) of the fit
covariances and the stated measurement sigmas.
"""
from __future__ import annotations

import math

import numpy as np

from .model import NP, swing_regressors


def added_theta(arm, link: int, mass: float, position) -> np.ndarray:
    """Base-parameter increment of a point mass at `position` in link `link`'s frame."""
    th = np.zeros(NP * arm.n)
    p = np.asarray(position, float)
    b = NP * link
    Io = mass * (p @ p * np.eye(3) - np.outer(p, p))
    th[b] = mass
    th[b + 1:b + 4] = mass * p
    th[b + 4:b + 10] = [Io[0, 0], Io[1, 1], Io[2, 2], Io[0, 1], Io[0, 2], Io[1, 2]]
    return th


def _delta(f, x0, cov):
    """Value and 1-sigma of f(x) for x ~ (x0, cov), by central differences."""
    x0 = np.asarray(x0, float)
    v = f(x0)
    g = np.zeros(len(x0))
    for i in range(len(x0)):
        h = 1e-6 * max(abs(x0[i]), 1e-3)
        e = np.zeros(len(x0)); e[i] = h
        g[i] = (f(x0 + e) - f(x0 - e)) / (2 * h)
    return float(v), float(math.sqrt(max(g @ cov @ g, 0.0)))


def _sub_cov(fit, keys):
    idx = [fit.free.index(k) for k in keys]
    C = fit.cov[np.ix_(idx, idx)].copy()
    for n, k in enumerate(keys):     # quantization-offset term on the angles
        C[n, n] = max(C[n, n], fit.sigma[k] ** 2)
    return C


def from_static_torque(fit, scale) -> tuple[float, float]:
    """Ieff from a free swing and a static torque measurement."""
    tau, qh, st = scale["torque"], scale["angle"], scale.get("sigma", 0.0)
    C = np.zeros((3, 3))
    C[:2, :2] = _sub_cov(fit, ["a", "qe"])
    C[2, 2] = st ** 2

    def f(x):
        a, qe, t = x
        s = math.sin(qh - qe)
        return t / s / a
    s = math.sin(qh - fit.values["qe"])
    if abs(s) < 0.2:
        raise ValueError(f"static torque angle {qh:g} rad is within {math.degrees(math.asin(abs(s))):.0f} "
                         "deg of the equilibrium: the gravity moment there is too small; "
                         "measure the torque with the link near horizontal")
    return _delta(f, [fit.values["a"], fit.values["qe"], tau], C)


def from_added_mass(arm, fit_base, fit_mass, scale, joint: int, locked: dict):
    """Ieff (without the mass) from a base swing and a swing with a known added mass."""
    names = [j.name for j in arm.joints]
    link = names.index(scale.get("link", names[joint]))
    pI, pGs, pGc = swing_regressors(arm, joint, locked)
    sm, sp = scale.get("sigma_mass", 0.0), scale.get("sigma_position", 0.0)
    C = np.zeros((8, 8))
    C[:2, :2] = _sub_cov(fit_base, ["a", "qe"])
    C[2:4, 2:4] = _sub_cov(fit_mass, ["a", "qe"])
    C[4, 4] = sm ** 2
    C[5, 5] = C[6, 6] = C[7, 7] = sp ** 2

    def f(x):
        a1, q1, a2, q2, m = x[:5]
        dth = added_theta(arm, link, m, x[5:8])
        dI, dGs, dGc = pI @ dth, pGs @ dth, pGc @ dth
        v = np.array([a1 * math.cos(q1) - a2 * math.cos(q2), -a1 * math.sin(q1) + a2 * math.sin(q2)])
        w = np.array([a2 * math.cos(q2) * dI - dGs, -a2 * math.sin(q2) * dI - dGc])
        return float(v @ w / (v @ v))
    x0 = [fit_base.values["a"], fit_base.values["qe"], fit_mass.values["a"], fit_mass.values["qe"],
          scale["mass"], *scale["position"]]
    return _delta(f, x0, C)


def from_virtual_spring(fit, scale) -> tuple[float, float]:
    K, sK = scale["stiffness"], scale.get("sigma", 0.0)
    k, sk = fit.values["k"], fit.sigma["k"]
    I = K / k
    return I, I * math.hypot(sK / K, sk / k)


def distal_key(lg, ndigits=6):
    return (lg.joint, tuple(round(v, ndigits) for j, v in sorted(lg.locked.items()) if j > lg.joint))


def per_swing_absolute(arm, campaign, fits) -> dict:
    """name -> dict(I, sI, method, Gm, sGm, Dv, sDv, Cr, sCr) for swings with a scale."""
    direct = {}
    for lg in campaign.logs:
        sc = lg.scale or {"method": "none"}
        fit = fits.get(lg.name)
        if fit is None:
            continue
        m = sc["method"]
        try:
            if m == "static_torque":
                direct[lg.name] = (*from_static_torque(fit, sc), "static torque")
            elif m == "virtual_spring":
                direct[lg.name] = (*from_virtual_spring(fit, sc), "virtual spring")
            elif m == "added_mass":
                if sc["base"] not in fits:
                    continue        # base swing left out: the campaign rows still use it
                base = fits[sc["base"]]
                I, sI = from_added_mass(arm, base, fit, sc, lg.joint, lg.locked)
                direct[sc["base"]] = (I, sI, "added mass")
                names = [j.name for j in arm.joints]
                link = names.index(sc.get("link", names[lg.joint]))
                pI, _, _ = swing_regressors(arm, lg.joint, lg.locked)
                dI = pI @ added_theta(arm, link, sc["mass"], sc["position"])
                direct[lg.name] = (I + dI, sI, "added mass")
        except ValueError as e:
            raise ScaleError(f"{lg.source}: {e}") from None
    # transfer within groups of equal Ieff (same joint, same distal locked angles)
    groups = {}
    for lg in campaign.logs:
        if lg.scale.get("method") == "added_mass":
            continue          # its Ieff includes the mass
        groups.setdefault(distal_key(lg), []).append(lg.name)
    out = {}
    for lg in campaign.logs:
        fit = fits.get(lg.name)
        if fit is None:
            continue
        if lg.name in direct:
            I, sI, how = direct[lg.name]
        else:
            cands = [direct[n] for n in groups.get(distal_key(lg), []) if n in direct]
            if not cands:
                continue
            w = np.array([1 / c[1] ** 2 if c[1] > 0 else 1e30 for c in cands])
            I = float(np.sum(w * [c[0] for c in cands]) / w.sum())
            sI = float(1 / math.sqrt(w.sum()))
            how = "same Ieff as " + ", ".join(n for n in groups[distal_key(lg)] if n in direct)
        row = {"I": I, "sI": sI, "method": how}
        for key, par in (("Gm", "a"), ("K", "k"), ("Dv", "d"), ("Cr", "c")):
            if par in fit.free:
                v, s = fit.values[par], fit.sigma[par]
                row[key] = I * v
                row["s" + key] = math.hypot(sI * v, I * s)
        out[lg.name] = row
    return out


class ScaleError(Exception):
    pass
