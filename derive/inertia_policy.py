"""What to do with a physically inconsistent link inertia: `warn`, `repair` or `strict`.

A rigid body's rotational inertia about its centre of mass, I_c (kg*m^2), is physically
consistent when its principal moments l1 <= l2 <= l3 are >= 0 and satisfy the triangle
inequality l1 + l2 >= l3. Equivalently the COM second-moment matrix
S = tr(I_c)/2 * E - I_c (the pseudo-inertia with mass and COM fixed) is positive
semi-definite: its eigenvalues are s_i = (l_j + l_k - l_i) / 2.

* Tolerance: every comparison allows REL_TOL times |l1| + |l2| + |l3| (the trace for a
  positive tensor) plus ABS_TOL: principal moments within it of zero count as zero (CAD
  exports write -2e-22 for a point-like part, or +-2e-35 for a zero tensor), and a
  triangle inequality broken by less passes.
* `strict`: both conditions must hold, and a moving link's inertia must be positive
  definite (the arm-file rule, and the default for arm files).
* `warn` (default for URDF input): the raw values are kept, exactly as Pinocchio and the
  simulators use them. A broken triangle inequality is a warning. A negative moment beyond
  the tolerance makes the link's spatial inertia indefinite (spatial inertia is PSD iff
  m >= 0 and I_c is PSD), which no model can use: refused. The joint-space inertia M(q)
  must then be positive definite; `joint_space_problem` checks it at JS_SAMPLES
  configurations (q = 0 and pseudo-random ones, fixed seed).
* `repair`: S is projected onto the PSD cone (eigenvalues clipped at 0, which is the
  nearest PSD matrix in the Frobenius norm, Higham 1988) and I_c = tr(S) E - S rebuilt;
  mass and COM are kept, the principal axes too. The change is reported per link.
"""
from __future__ import annotations

import numpy as np

POLICIES = ("warn", "repair", "strict")
REL_TOL = 1e-12
ABS_TOL = 1e-18        # kg*m^2: 1 mg at 1 um; a tensor of CAD noise about zero passes
JS_SAMPLES = 32


def principal(I) -> np.ndarray:
    """Principal moments, ascending."""
    A = np.asarray(I, dtype=float)
    return np.linalg.eigvalsh(0.5 * (A + A.T))


def violation(I) -> tuple[str, str] | None:
    """(kind, text) for an inconsistent tensor, kind "indefinite" or "triangle"; None if
    consistent within REL_TOL."""
    a, b, c = (float(x) for x in principal(I))
    tol = REL_TOL * (abs(a) + abs(b) + abs(c)) + ABS_TOL
    moments = f"principal moments {a:.6g}, {b:.6g}, {c:.6g}"
    if a < -tol:
        return "indefinite", f"is indefinite ({moments}: a negative moment)"
    if a + b < c - tol:
        return "triangle", (f"{moments} break the triangle inequality by {c - a - b:.3g} "
                            f"({(c - a - b) / (a + b + c):.2g} of the trace)")
    return None


def repair(I) -> np.ndarray:
    """The nearest consistent tensor: S = tr(I)/2 E - I projected onto the PSD cone."""
    A = np.asarray(I, dtype=float)
    A = 0.5 * (A + A.T)
    S = 0.5 * np.trace(A) * np.eye(3) - A
    w, V = np.linalg.eigh(S)
    S2 = (V * np.maximum(w, 0.0)) @ V.T
    out = np.trace(S2) * np.eye(3) - S2
    return 0.5 * (out + out.T)


def repair_note(where: str, I, J) -> str:
    a = ", ".join(f"{x:.6g}" for x in principal(I))
    b = ", ".join(f"{x:.6g}" for x in principal(J))
    d = float(np.max(np.abs(np.asarray(J) - np.asarray(I))))
    return (f"{where}: inertia repaired (--inertia repair): principal moments {a} -> {b} "
            f"(largest entry change {d:.3g} kg*m^2)")


def joint_space_inertia(arm, q) -> np.ndarray:
    """M(q) of an Arm (numpy, kinetic-energy form: sum of m Jv^T Jv + Jw^T I Jw, plus the
    rotor inertias on the diagonal), from the numeric frames of derive.frames."""
    from .frames import joint_frames
    n = arm.n
    fr = joint_frames(arm, q)
    M = np.diag([j.rotor_inertia for j in arm.joints])
    for i, j in enumerate(arm.joints):
        R, p, _ = fr[i]
        c = p + R @ np.array(j.link.com)
        Jv, Jw = np.zeros((3, n)), np.zeros((3, n))
        for k in range(i + 1):
            _, pk, zk = fr[k]
            Jw[:, k] = zk
            Jv[:, k] = np.cross(zk, c - pk)
        Iw = R @ np.array(j.link.inertia_matrix()) @ R.T
        M += j.link.mass * Jv.T @ Jv + Jw.T @ Iw @ Jw
    return 0.5 * (M + M.T)


def joint_space_problem(arm) -> str | None:
    """Why M(q) is not positive definite at some sampled q (smallest eigenvalue at most
    REL_TOL times the largest), or None."""
    rng = np.random.default_rng(0)
    qs = [np.zeros(arm.n)] + [rng.uniform(-np.pi, np.pi, arm.n) for _ in range(JS_SAMPLES - 1)]
    for q in qs:
        w, V = np.linalg.eigh(joint_space_inertia(arm, q))
        if not w[0] > REL_TOL * max(w[-1], 1e-300):
            k = int(np.argmax(np.abs(V[:, 0])))
            return (f"the joint-space inertia M(q) is singular at q = "
                    f"[{', '.join(f'{x:.3g}' for x in q)}] (eigenvalues {w[0]:.3g} .. "
                    f"{w[-1]:.3g}; a joint moves no mass, e.g. joint "
                    f"{arm.joints[k].name!r}: give the link beyond it a mass/inertia or "
                    "a rotor_inertia in the overlay)")
    return None
