"""Results files of the experiments: JSON-ready values, atomic writes, figure paths.

A leaf module (numpy and the standard library only), used by the runner and by any
experiment that writes a file of its own.
"""
from __future__ import annotations

import json
import math
import os

import numpy as np


def jsonable(x):
    """`x` with numpy scalars/arrays as Python numbers/lists, non-finite floats as None and
    dict keys starting with "_" (private intermediates) dropped."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items() if not str(k).startswith("_")}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    return x


def write_json(path, obj):
    """Write JSON atomically (a temporary file renamed over the target)."""
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w") as f:
        json.dump(jsonable(obj), f, indent=1, sort_keys=False)
        f.write("\n")
    os.replace(tmp, path)


def figures_renamed(x, folder):
    """A copy of the results with every "figure" and "animation" path pointing into `folder`
    (the committed copy)."""
    if isinstance(x, dict):
        return {k: (f"{folder}/{os.path.basename(v)}" if k in ("figure", "animation") and isinstance(v, str)
                    else figures_renamed(v, folder)) for k, v in x.items()}
    if isinstance(x, list):
        return [figures_renamed(v, folder) for v in x]
    return x
