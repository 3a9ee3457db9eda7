"""Sweep: every URDF of the `example-robot-data` wheel, up to three tips per robot, imported
with the default policy and compared with Pinocchio loading the same file.

    .venv/bin/python bench/urdf_sweep.py [--wheel-dir ~/.cache/tachi-erd] [--out bench/urdf_sweep.md]

The wheel (example-robot-data 6.0.0, BSD-2 and per-robot licences) is fetched by
`pip download --no-deps` into the cache folder the first time. Tips per robot: among the
leaf links whose chain has a moving joint, greedily the one that adds the most moving
joints not yet covered by an earlier pick (ties: the longer chain, then the name), so the
picks spread over the limbs. Each chain is loaded with `load_arm(urdf, tip)` (default
policy; mimic joints on the chain are locked by the import itself). A chain refused for a
prismatic joint on it is retried through an overlay that locks it (`[[lock]]`, at 0, or
at the nearer limit when 0 is outside the limits); one refused for `effort="0"` through
an overlay with `[joint_defaults] torque_limit = 100`. Pinocchio loads the ORIGINAL URDF, locks every joint off the
chain (at 0) and the locked chain joints (at the same values) with buildReducedModel, and
the recursive model's inertia, inverse dynamics and eq. 8 (impedance_torque_cartesian),
evaluated as CasADi functions (no code generation), are compared at 20 random states:
max |ours - pin| / (1 + |pin|).
"""
from __future__ import annotations

import argparse
import glob
import math
import os
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

WHEEL = "example-robot-data==6.0.0"
MOVING = ("revolute", "continuous", "prismatic")
N_STATES = 20
TOL = 1e-9


def wheel_robots(cache: Path) -> Path:
    """The robots/ folder of the unpacked wheel in `cache` (downloaded on first use)."""
    cache.mkdir(parents=True, exist_ok=True)
    whl = sorted(cache.glob("example_robot_data-6.0.0-*.whl"))
    if not whl:
        subprocess.run([sys.executable, "-m", "pip", "download", WHEEL, "--no-deps", "-d",
                        str(cache), "-q", "--disable-pip-version-check"], check=True)
        whl = sorted(cache.glob("example_robot_data-6.0.0-*.whl"))
    out = cache / "unpacked"
    robots = out / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
    if not robots.is_dir():
        with zipfile.ZipFile(whl[0]) as z:
            z.extractall(out)
    return robots


def tree(path: Path):
    """(root, {child link: (joint name, type, parent link)}, leaves) from the XML."""
    r = ET.parse(path).getroot()
    links = [e.get("name") for e in r if e.tag == "link"]
    parent = {}
    for e in r:
        if e.tag == "joint":
            parent[e.find("child").get("link")] = (e.get("name"), e.get("type"),
                                                    e.find("parent").get("link"))
    has_child = {p for _, _, p in parent.values()}
    roots = [n for n in links if n not in parent]
    leaves = [n for n in links if n not in has_child]
    return roots[0], parent, leaves


def chain(parent, tip):
    out, ln = [], tip
    while ln in parent:
        j, t, p = parent[ln]
        out.append((j, t))
        ln = p
    return out[::-1]


def pick_tips(parent, leaves, k=3):
    cands = {ln: [j for j, t in chain(parent, ln) if t in MOVING] for ln in leaves}
    cands = {ln: c for ln, c in cands.items() if c}
    covered, picks = set(), []
    while cands and len(picks) < k:
        best = max(sorted(cands), key=lambda ln: (len(set(cands[ln]) - covered),
                                                   len(cands[ln])))
        if picks and not set(cands[best]) - covered:
            break
        picks.append(best)
        covered |= set(cands.pop(best))
    return picks


def lock_values(path: Path):
    """{joint: value to lock at}: 0, or the nearer limit when 0 is outside the limits."""
    out = {}
    for e in ET.parse(path).getroot():
        if e.tag != "joint":
            continue
        v, lim = 0.0, e.find("limit")
        if lim is not None and e.get("type") in ("revolute", "prismatic"):
            lo, hi = float(lim.get("lower", 0)), float(lim.get("upper", 0))
            if lo < hi and not lo <= 0.0 <= hi:
                v = lo if abs(lo) < abs(hi) else hi
        out[e.get("name")] = v
    return out


def pin_reference(path: Path, tip: str, arm, chain_names, locked: dict):
    import pinocchio as pin
    from pin_oracle import PinOracle
    xml, tip = _distinct_names(path, tip)
    full = pin.buildModelFromXML(xml) if xml else pin.buildModelFromUrdf(str(path))
    q0 = pin.neutral(full)
    for name, v in locked.items():
        jid = full.getJointId(name)
        jm = full.joints[jid]
        if jm.nq == 1:
            q0[jm.idx_q] = v
        elif jm.nq == 2:                     # continuous: (cos, sin)
            q0[jm.idx_q:jm.idx_q + 2] = (math.cos(v), math.sin(v))
    lock = [i for i in range(1, full.njoints) if full.names[i] not in chain_names]
    model = pin.buildReducedModel(full, lock, q0) if lock else full
    assert [model.names[i] for i in range(1, model.njoints)] == list(chain_names)
    model.armature = np.array([j.rotor_inertia for j in arm.joints])
    model.gravity.linear = np.array(arm.gravity)
    class Oracle(PinOracle):
        """q as joint angles: continuous joints (nq = 2) get (cos, sin)."""

        def call(self, name, args):
            q, cfg = args["q"], []
            for i in range(1, model.njoints):
                x = q[model.joints[i].idx_v]
                cfg += [math.cos(x), math.sin(x)] if model.joints[i].nq == 2 else [x]
            return super().call(name, {**args, "q": np.array(cfg)})
    return Oracle(model, model.getFrameId(tip, pin.FrameType.BODY), arm)


def _distinct_names(path: Path, tip: str):
    """(URDF text with links renamed "link:NAME", new tip) when a link shares its name
    with a joint (Pinocchio's buildReducedModel then finds two frames and fails), else
    (None, tip). Renaming changes nothing physical."""
    r = ET.parse(path).getroot()
    joints = {e.get("name") for e in r if e.tag == "joint"}
    if not joints & {e.get("name") for e in r if e.tag == "link"}:
        return None, tip
    for e in r.iter():
        if e.tag == "link" and e.get("name"):
            e.set("name", "link:" + e.get("name"))
        elif e.tag in ("parent", "child") and e.get("link"):
            e.set("link", "link:" + e.get("link"))
    return ET.tostring(r, encoding="unicode"), "link:" + tip


def compare(arm, oracle, seed=0) -> float:
    import casadi as ca
    from derive.expressions import ExpressionSet
    fs = {f.name: f for f in ExpressionSet(arm, "recursive").functions()}
    rng = np.random.default_rng(seed)
    worst = 0.0
    for name in ("inertia", "inverse_dynamics", "impedance_torque_cartesian"):
        f = fs[name]
        fn = ca.Function(name, f.sx_in, f.sx_out)
        ins = [port.name for port in f.inputs]
        for _ in range(N_STATES):
            args = {}
            for port in f.inputs:
                nm, size = port.name, port.size
                if nm in ("M", "B", "K"):
                    A = rng.normal(size=(3, 3))
                    args[nm] = (A @ A.T + np.eye(3)).ravel()
                elif nm == "q":
                    args[nm] = rng.uniform(-math.pi, math.pi, size)
                else:
                    args[nm] = rng.uniform(-1, 1, size)
            got = np.asarray(fn.call([args[k] for k in ins])[0], dtype=float).ravel()
            want = np.asarray(oracle.call(name, args)[0], dtype=float).ravel()
            worst = max(worst, float(np.max(np.abs(got - want) / (1 + np.abs(want)))))
    return worst


def run_chain(path: Path, tip: str, parent, tmp: Path):
    """One row: (status, n, worst difference or None, message)."""
    from derive.armfile import ArmFileError
    from derive.armload import load_arm
    ch = chain(parent, tip)
    locks = {}
    try:
        arm = load_arm(path, tip=tip)
        status = "derived"
    except ArmFileError as e:
        first = e.problems[0]
        lockable = [j for j, t in ch if t == "prismatic" or
                    (t in MOVING and _has_mimic(path, j))]
        effort = "<limit effort>" in first
        if not (lockable and "[[lock]]" in first) and not effort:
            return "refused", None, None, first.split(": ", 1)[-1]
        vals = lock_values(path)
        locks = {j: vals[j] for j in lockable} if "[[lock]]" in first else {}
        ov = tmp / f"{path.stem}_{tip}.toml"
        body = [f'[arm]\nurdf = "{path}"\ntip = "{tip}"\n']
        if effort:          # effort="0": the overlay gives every joint a torque limit
            body.append("[joint_defaults]\ntorque_limit = 100.0\n")
        body += [f'[[lock]]\njoint = "{j}"\nvalue = {v!r}\n' for j, v in locks.items()]
        ov.write_text("\n".join(body))
        try:
            arm = load_arm(ov)
            status = "derived with " + " and ".join(
                (["[[lock]]"] if locks else []) + (["[joint_defaults]"] if effort else []))
        except ArmFileError as e2:
            return "refused", None, None, e2.problems[0].split(": ", 1)[-1]
    imp = arm.raw["provenance"]["urdf_import"]
    names = list(imp["joint_names"].values())
    locks = dict(imp.get("locked", {}))          # [[lock]] and the chain's mimic joints
    try:
        oracle = pin_reference(path, tip, arm, names, locks)
    except Exception as e:                                  # noqa: BLE001 - reported
        return status, arm.n, None, f"Pinocchio: {type(e).__name__}: {e}"
    try:
        err = compare(arm, oracle)
    except Exception as e:                                  # noqa: BLE001 - reported
        return status, arm.n, None, f"comparison failed: {type(e).__name__}: {e}"
    warned = [w.split(": ", 1)[-1] for w in arm.warnings]
    return status, arm.n, err, (f"{len(warned)} warning(s): " + "; ".join(warned))[:240] \
        if warned else ""


def _no_chain(path: Path) -> str:
    """Why a URDF offers no chain: our loader's refusal without a tip."""
    from derive.armfile import ArmFileError
    from derive.armload import load_arm
    try:
        load_arm(path)
    except ArmFileError as e:
        return e.problems[0].split(": ", 1)[-1]
    return "no moving joint"


def _has_mimic(path: Path, joint: str) -> bool:
    for e in ET.parse(path).getroot():
        if e.tag == "joint" and e.get("name") == joint:
            return e.find("mimic") is not None
    return False


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--wheel-dir", default=os.path.expanduser("~/.cache/tachi-erd"))
    ap.add_argument("--out", default=str(ROOT / "bench" / "urdf_sweep.md"))
    ap.add_argument("--only", default=None, help="substring of the URDF paths to run")
    a = ap.parse_args(argv)
    robots = wheel_robots(Path(a.wheel_dir))
    files = sorted(Path(p) for p in glob.glob(str(robots / "**" / "*.urdf"), recursive=True))
    if a.only:
        files = [f for f in files if a.only in str(f)]
    rows, t0 = [], time.time()
    with tempfile.TemporaryDirectory() as tmp:
        for f in files:
            rel = f.relative_to(robots)
            try:
                root, parent, leaves = tree(f)
                tips = pick_tips(parent, leaves)
            except (IndexError, AttributeError, ET.ParseError):
                tips = []
            if not tips:
                rows.append((str(rel), "-", "no chain", None, None, _no_chain(f)))
                print(f"{rel}: no chain: {rows[-1][-1]}", flush=True)
            for tip in tips:
                st, n, err, msg = run_chain(f, tip, parent, Path(tmp))
                rows.append((str(rel), tip, st, n, err, msg))
                e = "" if err is None else f"{err:.1e}"
                print(f"{rel} {tip}: {st} {n or ''} {e} {msg[:100]}", flush=True)
    chains = [r for r in rows if r[2] != "no chain"]
    derived = [r for r in rows if r[2].startswith("derived")]
    agree = [r for r in derived if r[4] is not None and r[4] <= TOL]
    text = [f"# URDF sweep: example-robot-data 6.0.0 ({len(files)} URDFs, {len(chains)} chains)",
            "", "Command: `.venv/bin/python bench/urdf_sweep.py` "
            f"({time.time() - t0:.0f} s). Default policy (`--inertia warn`); a chain refused "
            "for a prismatic joint is retried with it locked (`[[lock]]`), one refused for "
            "`effort=\"0\"` with `[joint_defaults] torque_limit = 100`.",
            "", f"- derived: {len(derived)} "
            f"({sum('[[lock]]' in r[2] for r in rows)} of them with [[lock]], "
            f"{sum('[joint_defaults]' in r[2] for r in rows)} with [joint_defaults] "
            "torque_limit for a URDF's effort=\"0\")",
            f"- refused: {len(chains) - len(derived)}",
            f"- URDFs without a chain (not a URDF we can read, or no moving joint): "
            f"{len(rows) - len(chains)}",
            f"- agree with Pinocchio to {TOL:g} scaled (inertia, inverse dynamics, eq. 8 at "
            f"{N_STATES} random states): {len(agree)} of {len(derived)}", "",
            "| URDF | tip | result | n | max scaled diff | warnings / refusal |",
            "|---|---|---|---|---|---|"]
    for rel, tip, st, n, err, msg in rows:
        e = "" if err is None else f"{err:.1e}"
        text.append(f"| {rel} | {tip} | {st} | {n or ''} | {e} | {msg.replace('|', '/')} |")
    Path(a.out).write_text("\n".join(text) + "\n")
    print(f"{len(chains)} chains: {len(derived)} derived, {len(agree)} agree, "
          f"{len(chains) - len(derived)} refused -> {a.out}")
    return 0 if len(agree) == len(derived) else 1


if __name__ == "__main__":
    sys.exit(main())
