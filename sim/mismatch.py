"""Model mismatch: a controller model whose arm parameters are off by a given percentage.

``perturbed_arm(pct)`` parses the arm file (tomllib + derive.armfile.parse_arm), scales every
dynamic parameter of every link by (1 + pct/100) -- link mass, the inertia tensor about the
centre of mass, viscous friction Dv, Coulomb friction Cr and rotor inertia -- writes the
result with the arm-file writer (derive.armwrite.arm_toml,
which re-reads what it writes), generates the code for it with the normal pipeline
(derive.generate, about 1 s) into a cache directory, and returns the loaded module.
Geometry (link lengths, centre-of-mass positions, the tool point) is unchanged: that is what a
mis-identified arm looks like (identification from pendulum swings gets masses and friction
wrong, a ruler gets the lengths right). ``pattern`` chooses the sign per joint: "uniform"
(all +pct) or "alternating" (+pct, -pct, +pct, ...), which also makes the mass distribution
wrong.

The simulator integrates the TRUE arm (the nominal module); only the controller gets the
perturbed one.
"""
from __future__ import annotations

import hashlib
import tempfile
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_ARM = ROOT / "arms" / "tachi_dd3.toml"
_cache: dict = {}


def perturbed_toml(source: str, pct: float, pattern: str = "uniform", name_suffix: str = "",
                   filename: str = "<arm file>") -> str:
    """The arm file text with the dynamic parameters scaled per joint (see the module doc).

    source: arm-file TOML text. Raises derive.armfile.ArmFileError (naming `filename`) for
    an invalid arm file, ValueError for a bad pattern or a factor that is not positive."""
    from derive.armfile import parse_arm
    from derive.armwrite import arm_toml, check_arm_text
    if pattern not in ("uniform", "alternating"):
        raise ValueError(f"pattern must be 'uniform' or 'alternating', got {pattern!r}")
    arm = parse_arm(tomllib.loads(source), source=filename)
    links = []
    for i, j in enumerate(arm.joints):
        sign = 1.0 if (pattern == "uniform" or i % 2 == 0) else -1.0
        f = 1.0 + sign * float(pct) / 100.0
        if not f > 0:
            raise ValueError(f"pct = {pct} makes joint {i} parameters non-positive (factor {f})")
        L = j.link
        links.append((L.mass * f, L.com, tuple(x * f for x in L.inertia), j.viscous_friction * f,
                      j.coulomb_friction * f, j.rotor_inertia * f))
    header = (f"{arm.name} with its dynamic parameters scaled by {pct:+g} % ({pattern}); "
              f"written by sim.mismatch from {filename}")
    text = arm_toml(arm, links, name=arm.name + name_suffix, header=header)
    check_arm_text(text, filename)
    return text


def perturbed_arm(pct: float, pattern: str = "uniform", arm_file=DEFAULT_ARM, cache_dir=None):
    """Generate (cached) and load the controller model with parameters off by pct %."""
    src = Path(arm_file).read_text()
    tag = hashlib.sha256(f"{src}{pct}{pattern}".encode()).hexdigest()[:10]
    if tag in _cache:
        return _cache[tag]
    suffix = "_mm" + tag
    text = perturbed_toml(src, pct, pattern, name_suffix=suffix, filename=str(arm_file))
    base = Path(cache_dir) if cache_dir else Path(tempfile.gettempdir()) / "tachi_sim_mismatch"
    base.mkdir(parents=True, exist_ok=True)
    toml = base / f"arm{suffix}.toml"
    from derive.armwrite import write_atomic
    write_atomic(toml, text)
    from derive.generate import generate
    res = generate(toml, out_root=base, force=False)
    from .simulator import load_arm_module, sim_backend
    if sim_backend() == "auto":
        from derive.cbuild import BuildError, build, find_compiler
        if find_compiler():
            try:
                build(res.out_dir)
            except BuildError:
                pass              # the model then runs in Python (load_arm_module)
    mod = load_arm_module(str(Path(res.out_dir) / f"{res.module}.py"))
    _cache[tag] = mod
    return mod
