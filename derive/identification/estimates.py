"""Identification results per arm-file quantity: the status Enum, ParamEstimate, the table.

Quantities are the arm file's own (ARM_QUANTITIES per joint: mass, com, inertia about the
COM in link-frame axes, friction, rotor inertia), not the 13 base parameters of
identification.model. `classify` is the one rule that says whether a direction of the
parameter space is determined by a campaign (used for base parameters and quantities alike).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from .model import NP

IN_SUBSPACE = 1e-3          # |residual of e_k outside the determined subspace|
IN_COMBINATION = 0.05       # |projection onto the determined subspace| of a combination


class Status(StrEnum):
    """How a campaign determined a parameter (the strings are those of the provenance)."""
    IDENTIFIED = "identified"      # inside the determined subspace: value and sigma
    COMBINATION = "combination"    # only in combinations with others (minimum-norm split)
    PRIOR = "prior"                # not determined: the prior's value, exactly
    ADJUSTED = "adjusted"          # not determined, moved by the physical-consistency solve
    POOR_FIT = "poor-fit"          # depends on a fit accepted with --accept-poor-fits


def classify(direction, basis, rank) -> Status:
    """Status of a unit direction (scaled coordinates) given the determined directions
    (`basis`, orthonormal columns, `rank` of them)."""
    inside = float(np.linalg.norm(basis.T @ direction)) if rank else 0.0
    outside = math.sqrt(max(1 - inside ** 2, 0.0))
    if outside < IN_SUBSPACE:
        return Status.IDENTIFIED
    return Status.COMBINATION if inside > IN_COMBINATION else Status.PRIOR


@dataclass(frozen=True)
class ParamEstimate:
    """One arm-file quantity after a campaign: value in SI units (sigma nan unless identified)."""
    name: str           # "joint.quantity", e.g. "shoulder.inertia.izz"
    value: float
    sigma: float
    status: Status
    prior: float        # the prior arm file's value

ARM_QUANTITIES = ("mass", "com.x", "com.y", "com.z", "inertia.ixx", "inertia.iyy", "inertia.izz",
                  "inertia.ixy", "inertia.ixz", "inertia.iyz", "viscous_friction",
                  "coulomb_friction", "rotor_inertia")


def arm_param_names(arm):
    """ "joint.quantity" of every arm-file quantity, in table order."""
    return [f"{j.name}.{q}" for j in arm.joints for q in ARM_QUANTITIES]


def arm_values(theta):
    """The arm-file quantities (ARM_QUANTITIES per joint) of a base-parameter vector."""
    from .model import theta_links
    out = []
    for (m, c, ic, dv, cr, ia) in theta_links(theta):
        out += [m, *c, *ic, dv, cr, ia]
    return np.array(out, float)

def arm_table(arm, sol) -> list[ParamEstimate]:
    """Per arm-file quantity of `arm`, from a solve.Solution: value, sigma (first-order
    propagation of the solution's covariance), status and the prior's value."""
    v = arm_values(sol.theta)
    vf = v if sol.theta_free is None else arm_values(sol.theta_free)
    # the prior's own numbers (not round-tripped through barycentric parameters)
    v0 = np.array([x for j in arm.joints for x in j.parameters()], float)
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
            st = classify(g / ng, sol.basis, sol.rank) if ng else Status.PRIOR
            s = math.sqrt(max(C[k, k], 0.0)) if st is Status.IDENTIFIED else float("nan")
            # a value the campaign does not determine keeps the prior exactly (the round
            # trip through barycentric parameters would otherwise leave ~1e-17 noise),
            # unless physical consistency moved it ("adjusted")
            if st is Status.PRIOR:
                if abs(v[k] - vf[k]) > 1e-9 * max(abs(v0[k]), abs(v[k]), 1e-12):
                    st = Status.ADJUSTED
                    val = float(v[k])
                else:
                    val = float(v0[k])
            else:
                val = float(v[k])
            rows.append(ParamEstimate(f"{jt.name}.{name}", val, s, st, float(v0[k])))
    return rows

def table_links(table, n_joints: int):
    """Per joint (mass, com, inertia6, Dv, Cr, Ia), from arm_table rows (prior-snapped)."""
    vals = [r.value for r in table]
    nq = len(ARM_QUANTITIES)
    out = []
    for i in range(n_joints):
        t = vals[nq * i:nq * (i + 1)]
        out.append((t[0], tuple(t[1:4]), tuple(t[4:10]), t[10], t[11], t[12]))
    return out
