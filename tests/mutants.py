"""Deliberate model bugs: each one must make at least one test fail that cannot skip.

Not collected by pytest (run it by hand; about 1-3 min per mutant):

    .venv/bin/python tests/mutants.py            # all mutants
    .venv/bin/python tests/mutants.py rpy_pitch  # one

Each mutant is applied to a scratch copy of the checkout (the working tree is never
touched) and the model tests run there with CI=1, so a missing Pinocchio or gcc would
fail rather than skip. A mutant that survives (every test passes) is reported and the
script exits 1. The mutants are the bugs a review found to pass the suite once: the axis
expressed in the wrong frame, the rotational term dropped from the off-diagonal inertia,
a sign error in the pitch of origin_rpy, plus errors in the recursive formulation, the
pose space's orientation-error sign and the null-space projector.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: name -> (file, exact text, replacement, what the bug is)
MUTANTS = {
    "axis_frame": (
        "derive/dynamics.py",
        "cols = [T.matvec(RiT, kin.z[k]) if k < i else axis_i for k in range(i + 1)]",
        "cols = [kin.z[k] if k < i else axis_i for k in range(i + 1)]",
        "closed form: earlier joint axes not rotated into link i's frame (RiT removed)"),
    "offdiag_rotation": (
        "derive/dynamics.py",
        "I[a][b] = T.reduce(I[a][b] + m * lin + rot)",
        "I[a][b] = T.reduce(I[a][b] + m * lin + (rot if a == b else zero))",
        "closed form: rotational term dropped from the off-diagonal inertia"),
    "rpy_pitch": (
        "derive/inertia.py",
        "math.cos(p), math.sin(p),",
        "math.cos(p), -math.sin(p),",
        "origin_rpy: pitch rotation with the wrong sign (both formulations)"),
    "rnea_gyroscopic": (
        "derive/recursive.py",
        "N = vadd(vadd(mv(lk.Io, dw), cross(w, mv(lk.Io, w))), cross(lk.h, a))",
        "N = vadd(mv(lk.Io, dw), cross(lk.h, a))",
        "recursive: gyroscopic w x (I w) moment dropped from the Newton-Euler backward pass"),
    "rnea_tool_force": (
        "derive/recursive.py",
        "N = vsub(N, cross(self.ee, Fl))",
        "N = vadd(N, cross(self.ee, Fl))",
        "recursive: moment of the tool force with the wrong sign"),
    "pose_error_sign": (
        "derive/pose.py",
        "e = [L[i] - X0[i] for i in range(3)] + orientation_error(R, mat(X0[3:], 3, 3))",
        "e = [L[i] - X0[i] for i in range(3)] + [-x for x in orientation_error(R, mat(X0[3:], 3, 3))]",
        "pose space: the orientation error of the 6-D eq. 8 with the wrong sign"),
    "nullspace_projector": (
        "runtime/nullspace.py",
        "        if project:\n",
        "        if False:\n",
        "runtime: the null-space posture torque applied without the projector N^T"),
}

#: the model tests: textbook oracles, Pinocchio, both formulations, URDF import
TESTS = ["tests/test_textbook_oracles.py", "tests/test_pinocchio.py",
         "tests/test_formulations.py", "tests/test_urdf_import.py"]
#: mutants checked by other tests than TESTS
MUTANT_TESTS = {"pose_error_sign": ["tests/test_formulations.py"],
                "nullspace_projector": ["tests/test_pose_runtime.py"]}


def scratch_copy() -> Path:
    dst = Path(tempfile.mkdtemp(prefix="mutant-"))
    ignore = shutil.ignore_patterns(".venv", ".git", "__pycache__", ".pytest_cache",
                                    "bench", "logs", "*.egg-info", ".hypothesis")
    shutil.copytree(ROOT, dst / "repo", ignore=ignore)
    return dst / "repo"


def run_mutant(name: str) -> tuple[bool, str]:
    """(killed, detail) for one mutant."""
    path, old, new, _ = MUTANTS[name]
    repo = scratch_copy()
    try:
        f = repo / path
        src = f.read_text()
        if src.count(old) != 1:
            return False, f"mutation site not found exactly once in {path} (code changed?)"
        f.write_text(src.replace(old, new))
        env = dict(os.environ, CI="1", PYTHONDONTWRITEBYTECODE="1")
        r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider",
                            *MUTANT_TESTS.get(name, TESTS)], cwd=repo, env=env, capture_output=True, text=True)
        failed = [ln for ln in r.stdout.splitlines() if ln.startswith(("FAILED", "ERROR"))]
        if r.returncode == 1 and failed:
            return True, failed[0]
        return False, f"pytest exit {r.returncode}: {r.stdout.strip().splitlines()[-1:]}"
    finally:
        shutil.rmtree(repo.parent, ignore_errors=True)


def main(argv: list[str]) -> int:
    names = argv or list(MUTANTS)
    survivors = 0
    for name in names:
        killed, detail = run_mutant(name)
        survivors += not killed
        print(f"{'killed  ' if killed else 'SURVIVED'} {name}: {MUTANTS[name][3]}\n"
              f"         {detail}", flush=True)
    return 1 if survivors else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
