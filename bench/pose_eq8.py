"""The 6-D eq. 8 row of `make bench` (issue 19): the generated C against Pinocchio C++ and
the generated Python against Pinocchio-Python, for the UR5 and the Panda.

    python bench/pose_eq8.py [--calls N] [--repeats R] [--states S]

Run by `make bench` after bench/run.py: it adds the key "pose_eq8" to bench/results.json
and the section between the POSE_EQ8 markers of bench/results.md (appended if absent), so
the figures sit beside the 3-D rows of the same run.

The peer composes eq. 8 in 6-D as issue 19 says: rnea, the frame Jacobian in
LOCAL_WORLD_ALIGNED, the frame's velocity and classical acceleration, log3 and the 6x6
products (bench/harness/bench_pose.cpp in C++; `peer_python` below from Python), on the
Pinocchio model bench/peers.py builds from the ORIGINAL URDF (the Panda's fingers locked),
with armature and friction as the 3-D peer. Every implementation is checked against the
generated Python at every state to 1e-9 (scaled) before anything is timed. States: random
q, qd, qdd; X0 = the tool pose at q perturbed (5 cm, 0.2 rad); dense SPD 6x6 M, B, K.
Ratios are medians of per-repeat ratios of the two, timed interleaved.
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.build import PIN_FLAGS, cmeel_prefix, harness_key  # noqa: E402
from bench.common import BENCH, HARNESS, SPECS, TOL, BenchError, log  # noqa: E402
from bench.report import write_report  # noqa: E402
from bench.peers import pin_model, pin_model_text, time_python  # noqa: E402

TARGETS = {"ur5": {"c_ratio": 10.0, "ops": 1100, "py_ratio": 1.0},
           "panda": {"c_ratio": 10.0, "ops": 1500, "py_ratio": 1.0}}


def spd6(rng, lo, hi):
    A = rng.normal(size=(6, 6))
    D = np.diag(np.sqrt(rng.uniform(lo, hi, 6)))
    return (D @ (A @ A.T / 6 + np.eye(6)) @ D).ravel()


def make_states(gen, n, nstates, seed=20261221):
    import pinocchio as pin
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(nstates):
        q = rng.uniform(-math.pi, math.pi, n)
        qd = rng.uniform(-2.0, 2.0, n)
        qd = np.where(np.abs(qd) < 1e-3, 1e-3, qd)
        qdd = rng.uniform(-5.0, 5.0, n)
        X = np.array(gen.fk_pose([float(x) for x in q]))
        u = rng.normal(size=3)
        R0 = pin.exp3(u / np.linalg.norm(u) * 0.2) @ X[3:].reshape(3, 3)
        X0 = np.r_[X[:3] + rng.normal(0, 0.05, 3), R0.ravel()]
        rows.append(np.concatenate([q, qd, qdd, X0, rng.uniform(-0.5, 0.5, 6),
                                    rng.uniform(-2, 2, 6), spd6(rng, 1, 5),
                                    spd6(rng, 20, 80), spd6(rng, 200, 2000)]))
    return np.ascontiguousarray(np.array(rows, dtype="<f8"))


def split(row, n):
    o, out = 0, []
    for size in (n, n, n, 12, 6, 6, 36, 36, 36):
        out.append([float(x) for x in row[o:o + size]])
        o += size
    return out


def peer_python(pin, model, data, fid, Dv, Cr, coulomb, vt, rot_sign=1.0):
    """Eq. 8 in 6-D from Pinocchio's Python bindings, as a user writes it (rot_sign = -1:
    a deliberately wrong orientation-error sign, for the test that the check can fail)."""
    LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def eq8(q, qd, qdd, X0, Xd0, Xdd0, M, B, K):
        fr = Dv * qd + Cr * (np.tanh(qd / vt) if coulomb == "tanh" else np.sign(qd))
        tau = pin.rnea(model, data, q, qd, qdd) + fr
        pin.forwardKinematics(model, data, q, qd, qdd)
        pin.updateFramePlacement(model, data, fid)
        oMf = data.oMf[fid]
        v = pin.getFrameVelocity(model, data, fid, LWA)
        a = pin.getFrameClassicalAcceleration(model, data, fid, LWA)
        J = pin.computeFrameJacobian(model, data, q, fid, LWA)
        e = np.r_[oMf.translation - X0[:3], rot_sign * pin.log3(oMf.rotation @ X0[3:].reshape(3, 3).T)]
        f = M @ (np.r_[a.linear, a.angular] - Xdd0) + B @ (np.r_[v.linear, v.angular] - Xd0) \
            + K @ e
        return tau - J.T @ f
    return eq8


def harness_object(build: Path) -> Path:
    """bench_pose.cpp compiled once (arm-independent; cached by its hash in bench/build)."""
    prefix, eig, key = harness_key(("bench_pose.cpp", "pose_peer.h", "bench_pinocchio.cpp",
                                    "state.h"))
    obj = build / f"bench_pose_{key}.o"
    if not obj.exists():
        log("compiling bench/harness/bench_pose.cpp (once; cached in bench/build)")
        cmd = ["g++", *PIN_FLAGS, f"-I{prefix / 'include'}", f"-I{eig}", f"-I{HARNESS}", "-c",
               str(HARNESS / "bench_pose.cpp"), "-o", str(obj) + ".tmp"]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise BenchError(f"bench_pose.cpp does not compile:\n{r.stderr[-4000:]}")
        Path(str(obj) + ".tmp").replace(obj)
    return obj


def build_harness(gen_dir: Path, module: str, work: Path, cxx_obj: Path) -> Path:
    """Link the harness with the arm's generated C (gcc -std=c99 -O2) and its shim."""
    obj = work / f"{module}_O2.o"
    subprocess.run(["gcc", "-std=c99", "-O2", "-c", str(gen_dir / f"{module}.c"), "-o", str(obj)],
                   check=True)
    shim = work / f"{module}_shim.c"
    shim.write_text(f'#include "{module}.h"\nvoid bench_pose_ours(const double *q, const double '
                    '*qd, const double *qdd, const double *X0, const double *Xd0, const double '
                    '*Xdd0, const double *M, const double *B, const double *K, double *tau);\n'
                    'void bench_pose_ours(const double *q, const double *qd, const double *qdd, '
                    'const double *X0, const double *Xd0, const double *Xdd0, const double *M, '
                    'const double *B, const double *K, double *tau)\n'
                    f'{{ {module}_impedance_torque_pose(q, qd, qdd, X0, Xd0, Xdd0, M, B, K, tau); }}\n')
    shim_o = work / f"{module}_shim.o"
    subprocess.run(["gcc", "-std=c99", "-O2", f"-I{gen_dir}", "-c", str(shim), "-o", str(shim_o)],
                   check=True)
    lib = cmeel_prefix() / "lib"
    exe = work / f"bench_pose_{module}"
    subprocess.run(["g++", str(cxx_obj), str(shim_o), str(obj), "-o", str(exe), f"-L{lib}",
                    f"-Wl,-rpath,{lib}", "-lpinocchio_default"], check=True)
    return exe


def agree(a, b):
    return float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b))))


def bench_arm(key, work: Path, calls, repeats, nstates, cxx_obj):
    import pinocchio as pin
    from derive.armload import load_arm
    from derive.generate import generate
    from runtime.model import load_generated
    spec = SPECS[key]
    res = generate(spec.path, out_root=work / "gen", tip=spec.tip, force=True)
    gen = load_generated(str(res.out_dir), backend="python")
    arm = load_arm(spec.path, tip=spec.tip)
    n = arm.n
    ops = json.loads((res.out_dir / "manifest.json").read_text())["functions"][
        "impedance_torque_pose"]["ops"]
    model, fid, desc = pin_model(pin, spec, arm, res.out_dir, res.module)
    (work / f"{key}_model.txt").write_text(pin_model_text(pin, model, arm, fid))
    states = make_states(gen, n, nstates)
    # bench_pose.cpp's row stride is 3 n + 138 doubles: the layout's 3 n + 132 and 6 spare
    np.ascontiguousarray(np.pad(states, ((0, 0), (0, 6)))).tofile(work / f"{key}_states.bin")
    exe = build_harness(res.out_dir, res.module, work, cxx_obj)
    # agreement: ours (C), the peer (C++), the peer (Python) against the generated Python
    ref = np.array([gen.impedance_torque_pose(*split(r, n)) for r in states])
    subprocess.run([str(exe), "check", str(work / f"{key}_model.txt"),
                    str(work / f"{key}_states.bin"), str(nstates), str(work / f"{key}_out.bin")],
                   check=True)
    out = np.fromfile(work / f"{key}_out.bin").reshape(2, nstates, n)
    Dv = np.array([j.viscous_friction for j in arm.joints])
    Cr = np.array([j.coulomb_friction for j in arm.joints])
    peer = peer_python(pin, model, model.createData(), fid, Dv, Cr, arm.coulomb_model,
                       float(arm.tanh_velocity))
    np_args = []
    for r in states:
        a = [np.array(x) for x in split(r, n)]
        a[6:9] = [x.reshape(6, 6) for x in a[6:9]]
        np_args.append(a)
    py_peer = np.array([peer(*a) for a in np_args])
    errs = {"c": agree(out[0], ref), "pinocchio_cxx": agree(out[1], ref),
            "pinocchio_python": agree(py_peer, ref)}
    bad = {k: v for k, v in errs.items() if not v <= TOL}
    if bad:
        raise BenchError(f"{key}: 6-D eq. 8 disagrees with the generated Python: {bad}")
    log(f"{key}: 6-D eq. 8 agrees at {nstates} states (worst {max(errs.values()):.1e})")
    # timing: C vs C++ interleaved in one process; Python vs Pinocchio-Python interleaved
    r = subprocess.run([str(exe), "time", str(work / f"{key}_model.txt"),
                        str(work / f"{key}_states.bin"), str(nstates), str(calls), str(repeats)],
                       check=True, capture_output=True, text=True)
    t = {"ours": [], "pinocchio": []}
    for line in r.stdout.split("\n"):
        if line.strip():
            name, _, ns = line.split()
            t[name].append(float(ns))
    py_args = [split(row, n) for row in states]
    py, pp = [], []
    for _ in range(repeats):
        py += time_python(gen.impedance_torque_pose, py_args, calls // 50, 1)
        pp += time_python(peer, np_args, calls // 50, 1)
    med = statistics.median
    return {"arm": key, "n": n, "ops": ops, "pinocchio_model": desc, "states": nstates,
            "agreement": errs,
            "c_ns": {"median": med(t["ours"]), "min": min(t["ours"])},
            "pinocchio_cxx_ns": {"median": med(t["pinocchio"]), "min": min(t["pinocchio"])},
            "c_ratio": med([b / a for a, b in zip(t["ours"], t["pinocchio"])]),
            "python_us": {"median": med(py), "min": min(py)},
            "pinocchio_python_us": {"median": med(pp), "min": min(pp)},
            "py_ratio": med([b / a for a, b in zip(py, pp)]),
            "targets": TARGETS[key]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--states", type=int, default=256, help="a power of two")
    ap.add_argument("--out", type=Path, default=BENCH)
    args = ap.parse_args(argv)
    if not (args.out / "results.json").is_file():   # checked before minutes of timing
        print(f"bench: error: --out {args.out}: no results.json there (bench/run.py writes it "
              f"first; this script adds its pose_eq8 key)", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    try:
        build = BENCH / "build"
        build.mkdir(exist_ok=True)
        cxx = harness_object(build)
        with tempfile.TemporaryDirectory(prefix="bench_pose_") as tmp:
            rows = [bench_arm(k, Path(tmp), args.calls, args.repeats, args.states, cxx)
                    for k in ("ur5", "panda")]
    except (BenchError, subprocess.CalledProcessError) as e:
        print(f"bench: error: {e}", file=sys.stderr)
        return 1
    cmd = "python bench/pose_eq8.py" + ("" if argv is None and len(sys.argv) == 1
                                        else " " + " ".join(sys.argv[1:] if argv is None else argv))
    jpath = args.out / "results.json"
    data = json.loads(jpath.read_text()) if jpath.exists() else {}
    data["pose_eq8"] = {"command": cmd, "rows": rows, "seconds": round(time.perf_counter() - t0)}
    jpath.write_text(json.dumps(data, indent=1, sort_keys=False) + "\n")   # as bench/run.py
    write_report(data, args.out)          # results.md: the report renders the pose_eq8 key
    for r in rows:
        log(f"{r['arm']}: 6-D eq. 8 {r['ops']} ops; C {r['c_ns']['median']:.0f} ns vs Pinocchio "
            f"C++ {r['pinocchio_cxx_ns']['median']:.0f} ns ({r['c_ratio']:.1f}x); Python "
            f"{r['python_us']['median']:.1f} us vs Pinocchio-Python "
            f"{r['pinocchio_python_us']['median']:.1f} us ({r['py_ratio']:.2f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
