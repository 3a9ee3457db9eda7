"""Swing-log generator: simulate a swing of one joint of an arm file and write the log.

Physics: the one-joint model of identification.swing_model with the arm's exact Ieff and
gravity moment at the locked configuration (identification.model), viscous and
Coulomb friction from the arm file, optional stiction (breakaway = stiction * Cr),
an optional virtual spring (a P-only loop of stiffness K about a setpoint) and an
optional point mass added to a link. Model-mismatch cases (the fitter assumes ideal
Coulomb + viscous): `friction = "tanh"` (soft Coulomb: the link creeps near rest) or
`"stribeck"` (breakaway `stiction` x Cr decaying to Cr above `stribeck_velocity`, also
smooth at zero), timing jitter (`jitter`), any `counts_per_rev` (12-bit 4096, 16-bit 65536). Measurement: the link is held, then released
with a short half-sine acceleration transient; the encoder quantizes with a random
grid phase, samples are taken at jittered instants but stamped with the nominal time,
and white angle noise is added before quantization. A coast-down log of a joint
without gravity starts at rest, is pushed by a half-sine pulse and coasts to a stop.

`generate` returns the columns, the metadata for a manifest entry and the true
values; `write_csv` writes a log file. `make_examples` regenerates logs/examples/.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..armfile import Arm
from .model import NP, arm_theta, pendulum_constants
from .swing_model import simulate_reference, simulate_smooth


@dataclass
class SwingSpec:
    joint: str
    locked: dict                       # other joints' angles, rad
    kind: str = "free"                 # free | spring | coast_down
    amplitude: float = 0.3             # rad: release offset from the equilibrium
    duration: float = 20.0             # s after release
    rate: float = 500.0                # Hz
    counts_per_rev: int | None = 4096  # None: write q in rad (float, no quantization)
    noise: float = 0.0                 # rad, white noise std before quantization
    jitter: float = 20e-6              # s, std of the actual sample instant
    hold: float = 0.3                  # s held before release
    transient: float = 0.5             # rad/s^2 peak of the release transient
    transient_time: float = 0.04       # s
    stiction: float = 1.0              # breakaway / Cr (>= 1)
    stiffness: float = 0.0             # N*m/rad virtual spring (kind = spring)
    setpoint: float | None = None      # rad; default: the gravity equilibrium
    added_mass: dict | None = None     # {mass, position (link frame), link (joint name)}
    coast_speed: float = 1.5           # rad/s peak speed of a coast-down push
    push_time: float = 0.3             # s
    seed: int = 0
    friction: str = "coulomb"          # coulomb (the fitter's model) | tanh | stribeck (mismatch)
    creep_velocity: float = 2e-3       # rad/s: tanh/stribeck smoothing speed (creep near rest)
    stribeck_velocity: float = 0.05    # rad/s: Stribeck decay speed (stribeck: breakaway =
                                       # stiction * Cr at rest, Cr at speed)
    wrap: bool = False                 # counts modulo counts_per_rev (saturating counter test)
    zero_counts: int | None = None     # default: a quarter revolution


def true_theta(arm: Arm, spec: SwingSpec) -> np.ndarray:
    th = arm_theta(arm)
    am = spec.added_mass
    if am:
        names = [j.name for j in arm.joints]
        li = names.index(am.get("link", spec.joint))
        m = float(am["mass"])
        p = np.asarray(am["position"], float)
        b = NP * li
        Io = m * (p @ p * np.eye(3) - np.outer(p, p))
        th = th.copy()
        th[b] += m
        th[b + 1:b + 4] += m * p
        th[b + 4:b + 10] += [Io[0, 0], Io[1, 1], Io[2, 2], Io[0, 1], Io[0, 2], Io[1, 2]]
    return th


def true_ratios(arm: Arm, spec: SwingSpec) -> dict:
    names = [j.name for j in arm.joints]
    j = names.index(spec.joint)
    locked = {names.index(k): float(v) for k, v in spec.locked.items()}
    I, Gm, qe = pendulum_constants(arm, j, locked, true_theta(arm, spec))
    jt = arm.joints[j]
    if Gm < 1e-9:
        Gm, qe = 0.0, 0.0
    qs = spec.setpoint if spec.setpoint is not None else qe
    return {"Ieff": I, "Gm": Gm, "Dv": jt.viscous_friction, "Cr": jt.coulomb_friction,
            "K": spec.stiffness, "a": Gm / I, "k": spec.stiffness / I,
            "d": jt.viscous_friction / I, "c": jt.coulomb_friction / I, "qe": qe, "qs": qs}


def _equilibrium(a, k, qe, qs):
    if a == 0:
        return qs
    x = qs if k > 0 else qe
    for _ in range(50):
        f = a * math.sin(x - qe) + k * (x - qs)
        x -= f / (a * math.cos(x - qe) + k)
    return x


def generate(arm: Arm, spec: SwingSpec):
    """(columns dict, manifest metadata dict, truth dict) for one swing."""
    rng = np.random.default_rng(spec.seed)
    tr = true_ratios(arm, spec)
    a, k, d, c, qe, qs = tr["a"], tr["k"], tr["d"], tr["c"], tr["qe"], tr["qs"]
    p = (a, k, d, c, qe, qs)
    t_rel = spec.hold
    t_end = spec.hold + spec.duration
    q_eq = _equilibrium(a, k, qe, qs)
    if spec.kind == "coast_down":
        q0 = q_eq
        A = spec.coast_speed * math.pi / (2 * spec.push_time)
        T = spec.push_time
        u = lambda t: A * math.sin(math.pi * (t - t_rel) / T) if t_rel <= t <= t_rel + T else 0.0
        u_end = t_rel + T
    else:
        q0 = q_eq + spec.amplitude
        A, T = spec.transient, spec.transient_time
        u = lambda t: A * math.sin(math.pi * (t - t_rel) / T) if t_rel <= t <= t_rel + T else 0.0
        u_end = t_rel + T
    # hold until release: no motion; then free dynamics (with the transient)
    if spec.friction == "coulomb":
        dense, t_stop = simulate_reference(p, q0, 0.0, t_rel, t_end, cs=spec.stiction * c,
                                           u=u, u_end=u_end)
    else:
        dense, t_stop = simulate_smooth(p, q0, 0.0, t_rel, t_end, law=spec.friction,
                                        vs=spec.creep_velocity, cs=spec.stiction * c,
                                        vst=spec.stribeck_velocity, u=u, u_end=u_end)
    n = int(round(spec.duration * spec.rate + spec.hold * spec.rate))
    t_nom = np.arange(n) / spec.rate
    t_act = t_nom + rng.normal(0.0, spec.jitter, n) if spec.jitter > 0 else t_nom
    q = np.full(n, q0)
    m = t_act > t_rel
    q[m], _ = dense(t_act[m])
    if spec.noise > 0:
        q = q + rng.normal(0.0, spec.noise, n)
    meta = {"joint": spec.joint, "kind": spec.kind, "locked": dict(spec.locked)}
    cols = {"t": np.round(t_nom, 6)}
    if spec.counts_per_rev:
        cpr = spec.counts_per_rev
        lsb = 2 * math.pi / cpr
        zero = cpr // 4 if spec.zero_counts is None else spec.zero_counts
        phase = rng.uniform(0.0, 1.0)
        counts = np.floor(q / lsb + phase).astype(np.int64) + zero
        if spec.wrap:
            counts = np.mod(counts, cpr)
        cols["counts"] = counts
        meta.update(units="counts", counts_per_rev=cpr, zero_counts=int(zero))
    else:
        cols["q"] = q
        meta.update(units="rad")
    truth = dict(tr)
    truth.update(release=t_rel, stop=t_stop, q_release=q0, stiction=spec.stiction)
    return cols, meta, truth


def write_csv(path: str | Path, cols: dict, header: dict | None = None) -> None:
    from ..armwrite import toml_value
    path = Path(path)
    lines = []
    for k, v in (header or {}).items():
        lines.append(f"# {k} = {toml_value(v)}")
    names = list(cols)
    lines.append(",".join(names))
    arrs = [cols[k] for k in names]
    fmts = []
    for a in arrs:
        if np.issubdtype(np.asarray(a).dtype, np.integer):
            fmts.append(lambda x: str(int(x)))
        else:
            fmts.append(lambda x: f"{x:.10g}")
    fmt_t = lambda x: f"{x:.6f}".rstrip("0").rstrip(".") if x else "0"
    for i in range(len(arrs[0])):
        row = [fmt_t(arrs[0][i]) if names[0] == "t" else fmts[0](arrs[0][i])]
        row += [f(a[i]) for f, a in zip(fmts[1:], arrs[1:])]
        lines.append(",".join(row))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


# ----------------------------------------------------------------- example campaign
def example_truth_arm(prior: Arm) -> Arm:
    """The 'real' arm behind logs/examples: the prior (CAD) arm with masses, COMs and
    inertias perturbed by a fixed pattern, and the low friction of a direct-drive arm."""
    from .model import theta_links
    from ..armwrite import arm_toml, check_arm_text
    links = []
    fac_m = (1.04, 0.94, 1.07)
    fac_c = (1.0, 1.08, 0.93)
    fac_i = (1.12, 0.90, 1.10)
    fric = ((0.08, 0.06), (0.05, 0.045), (0.006, 0.012))
    fac_ia = (1.1, 0.9, 1.15)
    for i, j in enumerate(prior.joints):
        lk = j.link
        ic = list(lk.inertia)
        ic = [x * fac_i[i % 3] for x in ic[:3]] + [x * fac_i[i % 3] for x in ic[3:]]
        links.append((lk.mass * fac_m[i % 3], tuple(x * fac_c[i % 3] for x in lk.com),
                      tuple(ic), fric[i % 3][0], fric[i % 3][1], j.rotor_inertia * fac_ia[i % 3]))
    text = arm_toml(prior, links, name=prior.name,
                    description=prior.description + " -- TRUE parameters of the example logs")
    return check_arm_text(text, "<truth>"), text


def example_specs(rate=200.0, duration=15.0, cpr=65536):
    base = dict(rate=rate, duration=duration, counts_per_rev=cpr, noise=0.0)
    S = []
    S.append(("elbow_s0", SwingSpec("elbow", {"waist": 0.0, "shoulder": 0.0}, seed=11, **base),
              {"method": "static_torque", "angle": 0.0, "rel_error": 0.003, "rel_sigma": 0.005}))
    S.append(("elbow_s90", SwingSpec("elbow", {"waist": 0.0, "shoulder": 1.5707963267948966},
                                     amplitude=0.35, seed=12, **base), None))
    S.append(("shoulder_e0", SwingSpec("shoulder", {"waist": 0.0, "elbow": 0.0}, seed=21, **base),
              None))
    S.append(("shoulder_e90", SwingSpec("shoulder", {"waist": 0.0, "elbow": 1.5707963267948966},
                                        seed=22, **base), None))
    S.append(("shoulder_em90", SwingSpec("shoulder", {"waist": 0.0, "elbow": -1.5707963267948966},
                                         seed=23, **base), None))
    S.append(("shoulder_e0_mass", SwingSpec("shoulder", {"waist": 0.0, "elbow": 0.0}, seed=24,
                                            added_mass={"mass": 1.0, "position": [0.3, 0.0, 0.0],
                                                        "link": "elbow"}, **base),
              {"method": "added_mass", "base": "shoulder_e0", "rel_error": -0.002}))
    S.append(("waist_spring_ext", SwingSpec("waist", {"shoulder": 0.0, "elbow": 0.0},
                                            kind="spring", stiffness=40.0, setpoint=0.0,
                                            seed=31, **base),
              {"method": "virtual_spring", "rel_error": 0.002, "rel_sigma": 0.005}))
    S.append(("waist_spring_up", SwingSpec("waist", {"shoulder": 1.5707963267948966, "elbow": 0.0},
                                           kind="spring", stiffness=5.0, setpoint=0.0,
                                           seed=32, **base),
              {"method": "virtual_spring", "rel_error": -0.003, "rel_sigma": 0.005}))
    S.append(("waist_coast_ext", SwingSpec("waist", {"shoulder": 0.0, "elbow": 0.0},
                                           kind="coast_down", seed=33, **base), None))
    return S


def make_examples(out_dir: str | Path, prior_path: str | Path = "arms/tachi_dd3.toml",
                  rate=200.0, duration=15.0) -> list[Path]:
    """Regenerate the example campaign deterministically (fixed seeds) into out_dir.

    The campaign is the one of the paper's 3-joint arm (joints waist, shoulder, elbow, as in
    arms/tachi_dd3.toml); another prior is refused with ArmFileError before anything is
    written. Every file is rendered into a temporary folder beside out_dir and moved into
    place only when all of them are complete, so a failure leaves out_dir as it was."""
    import shutil
    import tempfile

    from ..armfile import ArmFileError
    from ..armload import load_arm
    prior = load_arm(prior_path)
    names = [j.name for j in prior.joints]
    if names != list(EXAMPLE_JOINTS):
        raise ArmFileError([
            f"{prior_path}: make-examples writes the example campaign of the paper's 3-joint "
            f"arm (joints {', '.join(EXAMPLE_JOINTS)}, as arms/tachi_dd3.toml); this arm has "
            f"joints {', '.join(names[:8])}{' ...' if len(names) > 8 else ''}: for another arm "
            "write its swings with derive.identification.synthetic_logs.generate and a "
            "SwingSpec per swing (docs/identification.md)"])
    out = Path(out_dir)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.new-", dir=out.parent))
    try:
        files = _write_examples(tmp, prior, rate, duration)
        out.mkdir(exist_ok=True)
        for f in sorted(tmp.iterdir()):
            f.replace(out / f.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return [out / f.name for f in files]


EXAMPLE_JOINTS = ("waist", "shoulder", "elbow")


def _write_examples(out: Path, prior, rate, duration) -> list[Path]:
    from ..armwrite import toml_value
    truth_arm, truth_text = example_truth_arm(prior)
    (out / "truth_arm.toml").write_text(
        "# True parameters behind the example logs (generator ground truth).\n"
        "# Regenerate: python -m derive.identification make-examples --out logs/examples\n"
        + truth_text, encoding="utf-8")
    man = ["# Example identification campaign, made by the swing-log generator (fixed seeds).",
           "# Regenerate: python -m derive.identification make-examples --out logs/examples",
           "# Identify:   python -m derive.identification --logs logs/examples/campaign.toml "
           "--arm arms/tachi_dd3.toml --out /tmp/identified.toml", "",
           "[campaign]", f"name = \"examples\"", f"arm = {toml_value(prior.name)}",
           "description = \"elbow, shoulder and waist swings of tachi_dd3 (simulated)\"", ""]
    truth_lines = ["# True per-swing values of the example logs (ratios per Ieff).", ""]
    written = []
    rng = np.random.default_rng(2024)
    for name, spec, scale in example_specs(rate=rate, duration=duration):
        cols, meta, tr = generate(truth_arm, spec)
        f = out / f"{name}.csv"
        write_csv(f, cols, {"notes": f"generated swing {name}, seed {spec.seed}"})
        written.append(f)
        man += ["[[log]]", f"name = {toml_value(name)}", f"file = {toml_value(f.name)}"]
        for k in ("joint", "kind", "units", "counts_per_rev", "zero_counts"):
            man.append(f"{k} = {toml_value(meta[k])}")
        man.append(f"locked = {toml_value(meta['locked'])}")
        man.append(f"sample_rate = {toml_value(rate)}")
        if scale:
            sc = {"method": scale["method"]}
            if scale["method"] == "static_torque":
                names = [j.name for j in truth_arm.joints]
                jj = names.index(spec.joint)
                lockedi = {names.index(k): v for k, v in spec.locked.items()}
                I, Gm, qe = pendulum_constants(truth_arm, jj, lockedi)
                tau = Gm * math.sin(scale["angle"] - qe)
                sc.update(torque=round(tau * (1 + scale["rel_error"]), 5), angle=scale["angle"],
                          sigma=round(abs(tau) * scale["rel_sigma"], 5))
                tr["static_torque_true"] = tau
            elif scale["method"] == "added_mass":
                am = spec.added_mass
                sc.update(mass=round(am["mass"] * (1 + scale["rel_error"]), 6),
                          position=am["position"], link=am["link"], base=scale["base"],
                          sigma_mass=0.002, sigma_position=0.001)
            elif scale["method"] == "virtual_spring":
                sc.update(stiffness=round(spec.stiffness * (1 + scale["rel_error"]), 6),
                          sigma=round(spec.stiffness * scale["rel_sigma"], 6),
                          setpoint=spec.setpoint)
            man.append(f"scale = {toml_value(sc)}")
        man.append("")
        truth_lines += [f"[{name}]"] + [f"{k} = {toml_value(v)}" for k, v in tr.items()
                                        if v is not None] + [""]
    (out / "campaign.toml").write_text("\n".join(man), encoding="utf-8")
    (out / "truth_swings.toml").write_text("\n".join(truth_lines), encoding="utf-8")
    return written


# ----------------------------------------------------------------- coverage campaigns
MISMATCH_CASES = {
    # name: SwingSpec overrides (the fitter always assumes ideal Coulomb + viscous)
    "standard": {},
    "creep": {"friction": "tanh", "creep_velocity": 5e-3},
    "stribeck": {"friction": "stribeck", "stiction": 1.2, "stribeck_velocity": 0.05,
                 "creep_velocity": 2e-3},
    "jitter": {"jitter": 200e-6},
}


def perturbed_prior(truth: Arm, rel: float = 0.3, seed: int = 0, rel_mass: float = 0.05):
    """A CAD-like prior: every link inertia value, rotor inertia, Dv and Cr of `truth`
    off by +-rel (random signs), masses and COMs off by +-rel_mass; redrawn until it is a
    valid arm file (a thin link's triangle inequality). Returns (Arm, TOML text)."""
    from ..armwrite import arm_toml, check_arm_text
    from ..armfile import ArmFileError
    rng = np.random.default_rng(seed)
    for _ in range(200):
        links = []
        for j in truth.joints:
            lk = j.link
            f = lambda: 1 + rel * rng.choice((-1.0, 1.0))
            fm = lambda: 1 + rel_mass * rng.choice((-1.0, 1.0))
            links.append((lk.mass * fm(), tuple(x * fm() for x in lk.com),
                          tuple(x * f() for x in lk.inertia), j.viscous_friction * f(),
                          j.coulomb_friction * f(), j.rotor_inertia * f()))
        text = arm_toml(truth, links, name=truth.name,
                        description=f"prior: truth with inertias and friction off by "
                                    f"+-{rel:.0%} (seed {seed})")
        try:
            return check_arm_text(text, "<prior>"), text
        except ArmFileError:
            continue
    raise RuntimeError("no valid perturbed prior found")


def target_specs(cpr=4096, rate=500.0, duration=20.0, seed=0, case="standard"):
    """The target campaign of the calibration: 7 swings of tachi_dd3 (a static-torque elbow, an
    added-mass shoulder pair, two waist virtual springs), as (name, spec, scale)."""
    over = MISMATCH_CASES[case]
    base = dict(rate=rate, duration=duration, counts_per_rev=cpr, noise=0.0, **over)
    hp = math.pi / 2
    rng = np.random.default_rng(10_000 + seed)
    amp = lambda lo, hi: float(rng.uniform(lo, hi))
    S = [("elbow_s0", SwingSpec("elbow", {"waist": 0.0, "shoulder": 0.0},
                                amplitude=amp(0.25, 0.5), **base),
          {"method": "static_torque", "angle": 0.0, "rel_sigma": 0.003}),
         ("elbow_s90", SwingSpec("elbow", {"waist": 0.0, "shoulder": hp},
                                 amplitude=amp(0.25, 0.5), **base), None),
         ("shoulder_e0", SwingSpec("shoulder", {"waist": 0.0, "elbow": 0.0},
                                   amplitude=amp(0.25, 0.5), **base), None),
         ("shoulder_e0_mass", SwingSpec("shoulder", {"waist": 0.0, "elbow": 0.0},
                                        amplitude=amp(0.25, 0.5),
                                        added_mass={"mass": 1.0, "position": [0.3, 0.0, 0.0],
                                                    "link": "elbow"}, **base),
          {"method": "added_mass", "base": "shoulder_e0"}),
         ("shoulder_e90", SwingSpec("shoulder", {"waist": 0.0, "elbow": hp},
                                    amplitude=amp(0.25, 0.5), **base), None),
         ("waist_spring_ext", SwingSpec("waist", {"shoulder": 0.0, "elbow": 0.0},
                                        kind="spring", stiffness=40.0, setpoint=0.0,
                                        amplitude=amp(0.2, 0.4), **base),
          {"method": "virtual_spring", "rel_sigma": 0.003}),
         ("waist_spring_up", SwingSpec("waist", {"shoulder": hp, "elbow": 0.0},
                                       kind="spring", stiffness=5.0, setpoint=0.0,
                                       amplitude=amp(0.2, 0.4), **base),
          {"method": "virtual_spring", "rel_sigma": 0.003})]
    return [(n, replace(sp, seed=1000 * seed + i), sc) for i, (n, sp, sc) in enumerate(S)]


def write_campaign(truth: Arm, specs, out_dir: str | Path, seed: int = 0) -> tuple[Path, dict]:
    """Write the logs and manifest of `specs` (from target_specs) simulated on `truth`; the
    scale measurements get random errors drawn from their stated sigmas. Returns
    (manifest path, {log name: true ratios and constants})."""
    from ..armwrite import toml_value
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(20_000 + seed)
    names = [j.name for j in truth.joints]
    man = ["[campaign]", 'name = "target"', f"arm = {toml_value(truth.name)}", ""]
    truths = {}
    for name, spec, scale in specs:
        cols, meta, tr = generate(truth, spec)
        write_csv(out / f"{name}.csv", cols)
        truths[name] = tr
        man += ["[[log]]", f"name = {toml_value(name)}", f"file = {toml_value(name + '.csv')}"]
        for k in ("joint", "kind", "units", "counts_per_rev", "zero_counts"):
            if k in meta:
                man.append(f"{k} = {toml_value(meta[k])}")
        man.append(f"locked = {toml_value(meta['locked'])}")
        if scale:
            sc = {"method": scale["method"]}
            if scale["method"] == "static_torque":
                jj = names.index(spec.joint)
                lk = {names.index(k): v for k, v in spec.locked.items()}
                _, Gm, qe = pendulum_constants(truth, jj, lk)
                tau = Gm * math.sin(scale["angle"] - qe)
                st = abs(tau) * scale["rel_sigma"]
                sc.update(torque=float(tau + rng.normal(0, st)), angle=scale["angle"],
                          sigma=float(st))
            elif scale["method"] == "added_mass":
                am = spec.added_mass
                sm, sp = 0.002, 0.001
                sc.update(mass=float(am["mass"] + rng.normal(0, sm)),
                          position=[float(x + rng.normal(0, sp)) for x in am["position"]],
                          link=am["link"], base=scale["base"], sigma_mass=sm,
                          sigma_position=sp)
            elif scale["method"] == "virtual_spring":
                sK = spec.stiffness * scale["rel_sigma"]
                sc.update(stiffness=float(spec.stiffness + rng.normal(0, sK)), sigma=float(sK),
                          setpoint=spec.setpoint)
            man.append(f"scale = {toml_value(sc)}")
        man.append("")
    p = out / "campaign.toml"
    p.write_text("\n".join(man), encoding="utf-8")
    return p, truths
