"""Model mismatch: a controller model whose arm parameters are off by a given percentage.

``perturbed_arm(pct)`` writes a copy of the arm file with every dynamic parameter of every
link scaled by (1 + pct/100) -- link mass, the inertia tensor about the centre of mass,
viscous friction Dv, Coulomb friction Cr and rotor inertia -- generates the code for it
with the normal pipeline (derive.generate, about 1 s) into a cache directory, and returns
the loaded module.  Geometry (link lengths, centre-of-mass positions, the tool point)
is unchanged: that is what a mis-identified arm looks like (identification from
pendulum swings gets masses and friction wrong, a ruler gets the lengths right).
``pattern`` chooses the sign per joint: "uniform" (all +pct) or "alternating"
(+pct, -pct, +pct, ...), which also makes the mass distribution wrong.

The simulator integrates the TRUE arm (the nominal module); only the controller gets the
perturbed one.
"""
from __future__ import annotations

import hashlib
import os
import re
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_ARM = ROOT / "arms" / "tachi_dd3.toml"
_SCALED_KEYS = ("mass", "viscous_friction", "coulomb_friction", "rotor_inertia")
_cache: dict = {}


def _scale_numbers(text: str, f: float) -> str:
    return re.sub(r"(?<![\w.])(-?\d+\.?\d*(?:[eE][-+]?\d+)?)",
                  lambda m: repr(float(m.group(1)) * f), text)


def perturbed_toml(source: str, pct: float, pattern: str = "uniform", name_suffix: str = "") -> str:
    """The arm file text with dynamic parameters scaled per joint (see module doc)."""
    if pattern not in ("uniform", "alternating"):
        raise ValueError(f"pattern must be 'uniform' or 'alternating', got {pattern!r}")
    out, joint = [], -1
    for line in source.splitlines():
        code, sep, comment = line.partition("#")
        stripped = code.strip()
        if stripped == "[[joint]]":
            joint += 1
        sign = 1.0 if (pattern == "uniform" or joint % 2 == 0) else -1.0
        f = 1.0 + sign * pct / 100.0
        m = re.match(r"\s*(\w+)\s*=", code)
        key = m.group(1) if m else None
        if joint >= 0 and key in _SCALED_KEYS:
            k, _, v = code.partition("=")
            code = f"{k}= {_scale_numbers(v.strip(), f)} "
        elif joint >= 0 and key == "inertia":
            k, _, v = code.partition("=")
            code = f"{k}= {_scale_numbers(v.strip(), f)} "
        elif key == "name" and stripped.startswith("name") and joint < 0 and name_suffix:
            code = re.sub(r'"(\w+)"', lambda mm: f'"{mm.group(1)}{name_suffix}"', code)
        out.append(code + (sep + comment if sep else ""))
    return "\n".join(out) + "\n"


def perturbed_arm(pct: float, pattern: str = "uniform", arm_file=DEFAULT_ARM, cache_dir=None):
    """Generate (cached) and load the controller model with parameters off by pct %."""
    src = Path(arm_file).read_text()
    tag = hashlib.sha256(f"{src}{pct}{pattern}".encode()).hexdigest()[:10]
    if tag in _cache:
        return _cache[tag]
    suffix = "_mm" + tag
    text = perturbed_toml(src, pct, pattern, name_suffix=suffix)
    base = Path(cache_dir) if cache_dir else Path(tempfile.gettempdir()) / "tachi_sim_mismatch"
    base.mkdir(parents=True, exist_ok=True)
    toml = base / f"arm{suffix}.toml"
    toml.write_text(text)
    from derive.generate import generate
    res = generate(toml, out_root=base, force=False)
    from runtime.model import load_generated
    mod = load_generated(str(Path(res.out_dir) / f"{res.module}.py"))
    _cache[tag] = mod
    return mod
