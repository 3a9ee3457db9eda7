"""Figure plumbing of the experiments (matplotlib, Agg backend)."""
from __future__ import annotations

import os


def pyplot():
    """matplotlib.pyplot on the Agg backend with the experiments' style."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plt.rcParams.update({"figure.dpi": 100, "font.size": 9, "axes.grid": True,
                         "grid.alpha": 0.3, "legend.fontsize": 8})
    return plt


def save(fig, out, name, dpi=100):
    """Save fig as out/name (PNG) and close it; returns the path."""
    path = os.path.join(out, name)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    import matplotlib.pyplot as plt
    plt.close(fig)
    return path
