"""PNG plots per log: measured vs fitted angle, residuals, and the amplitude decay
with its viscous (geometric) and Coulomb (linear) parts."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np


def decay_parts(fit):
    """Half-cycle amplitudes of the fitted model: (k, combined, viscous-only, coulomb-only)."""
    et, eq = fit.extrema
    if len(eq) < 2:
        return None
    v = fit.values
    w2 = v["a"] + v["k"]
    if w2 <= 0:
        return None
    wn = math.sqrt(w2)
    zeta = min(v["d"] / (2 * wn), 0.99)
    r = math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2))
    thc = v["c"] / w2
    center = v["qe"] if fit.kind == "free" else v["qs"]
    A0 = abs(eq[0] - center)
    n = len(eq)
    comb, visc, coul = [A0], [A0], [A0]
    for _ in range(n - 1):
        comb.append(max(r * comb[-1] - (1 + r) * thc, 0.0))
        visc.append(r * visc[-1])
        coul.append(max(coul[-1] - 2 * thc, 0.0))
    return np.arange(n), np.abs(eq - center), np.array(comb), np.array(visc), np.array(coul)


def plot_fit(fit, path: str | Path, title: str = "") -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    path = Path(path)
    fig, ax = plt.subplots(3, 1, figsize=(8, 9), constrained_layout=True)
    ax[0].plot(fit.t, fit.q, ".", ms=1.5, label="measured")
    ax[0].plot(fit.t, fit.q_fit, "-", lw=0.8, label="fitted model")
    ax[0].set_ylabel("angle (rad)")
    ax[0].legend(loc="upper right")
    ax[0].set_title(title or fit.name)
    ax[1].plot(fit.t, (fit.q - fit.q_fit) * 1e3, "-", lw=0.5)
    ax[1].set_ylabel("residual (mrad)")
    ax[1].set_xlabel("t (s)")
    ax[1].set_title(f"RMS {fit.rms * 1e3:.3g} mrad")
    parts = decay_parts(fit)
    if parts is not None:
        k, meas, comb, visc, coul = parts
        ax[2].plot(k, meas, "o", ms=3, label="measured |A_k|")
        ax[2].plot(k, comb, "-", label="fit: viscous + Coulomb")
        ax[2].plot(k, visc, "--", label="viscous part only (geometric)")
        ax[2].plot(k, coul, ":", label="Coulomb part only (linear)")
        ax[2].set_xlabel("half-cycle k")
        ax[2].set_ylabel("amplitude (rad)")
        ax[2].legend(loc="upper right")
    else:
        v = np.gradient(fit.q_fit, fit.t)
        ax[2].plot(fit.t, v, "-")
        ax[2].set_xlabel("t (s)")
        ax[2].set_ylabel("fitted speed (rad/s)")
        ax[2].set_title("coast-down: viscous (exponential) + Coulomb (linear) deceleration")
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
