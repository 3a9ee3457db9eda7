"""The campaign against the prior's physics, and the identified model against the logs.

prior_mismatches / ieff_mismatches: metadata that contradicts what the prior arm file
predicts (one line each, naming the likely cause); validate: each log re-simulated with the
identified model; arm_file_ieff: what a swing sees with the written arm file.
"""
from __future__ import annotations

import math

import numpy as np

from .model import NP, arm_theta, pendulum_constants, swing_regressors
from .scale import added_theta
from .swing_model import simulate_fast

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

def prior_theta(arm, names, theta0, lg):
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
        th = prior_theta(arm, names, theta0, lg)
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
        th = prior_theta(arm, names, theta0, lg)
        I0, _, _ = pendulum_constants(arm, lg.joint, lg.locked, th)
        I = a["I"]
        if I <= 0 or not (1 / IEFF_RATIO_LIMIT <= I / I0 <= IEFF_RATIO_LIMIT):
            what = "negative" if I <= 0 else f"{I / I0:.3g} x the prior's"
            out.append(f"{lg.source}: Ieff = {I:.4g} kg m^2 from {a['method']} is {what} "
                       f"({I0:.4g} kg m^2): likely cause: the scale measurement (units, sign), "
                       "the log's `direction` or zero_counts, or the axis sign in the prior")
    return out

def validate(arm, campaign, fits, theta):
    """Re-simulate every log with the identified model; angle RMS error per log (rad)."""
    names = [j.name for j in arm.joints]
    out = {}
    for lg in campaign.logs:
        fit = fits[lg.name]
        sc = lg.scale or {}
        th = prior_theta(arm, names, theta, lg)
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


def arm_file_ieff(arm, lg, sol) -> dict:
    """Ieff this swing sees with the written arm file's parameters (plus the log's known
    added mass) and the gravity moment Gm, with 1-sigmas from the campaign covariance plus
    the prior's PRIOR_REL_SIGMA along the directions the campaign does not determine."""
    names = [j.name for j in arm.joints]
    th = prior_theta(arm, names, sol.theta, lg)
    pI, pGs, pGc = swing_regressors(arm, lg.joint, lg.locked)
    C = sol.cov_with_prior()
    var_I = float(pI @ C @ pI)
    sc = lg.scale or {}
    if sc.get("method") == "added_mass":     # the mass and its position, as measured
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
