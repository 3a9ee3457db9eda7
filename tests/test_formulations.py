"""Both formulations (closed form and recursive Newton-Euler) against Pinocchio.

Every generated function, in Python and in C (compiled with the strict flags), is checked
at 500 random states per arm against tests/pin_oracle.py, to 1e-9 scaled
(|ours - pin| / (1 + |pin|)):

* random arms with general geometry (derive.random_arm: arbitrary unit axes, all three
  origin_rpy angles, off-axis COMs, full inertia tensors, rotor inertia, both Coulomb
  models, non-default gravity), n = 1..7, recursive formulation; n = 6 and 7 also with a
  random tool orientation and the pose space (6-D: fk_pose, error_pose with log3,
  jacobian_pose, jdot_qd_pose, the 6-D eq. 8, the wrench estimate, forward dynamics);
* the closed form on the random arms it can expand: general geometry for n = 1, 2 and
  right-angle geometry (axes and rpy on multiples of pi/2) for n = 3..5;
* the UR5 and the Panda imported from their URDFs (`auto`, so a mix of both
  formulations), with Pinocchio on the ORIGINAL URDF (Panda fingers locked at 0);
* closed form and recursive formulation agree with each other on both example arms.

Pinocchio is imported unconditionally: without it these tests fail, they never skip.
"""
from __future__ import annotations

import ctypes
import zlib

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from conftest import CFunction, compile_shared, import_by_path, signatures
from derive.armload import load_arm
from derive.expressions import ExpressionSet
from derive.generate import ROOT, generate
from derive.random_arm import random_arm
from derive.armwrite import resolved_arm_text
from pin_oracle import PinOracle, model_from_arm_urdf

N_STATES = 500
TOL = 1e-9
ROBOTS = ROOT / "tests" / "data" / "robots"

# case id -> (builder, formulation)
CASES = {f"recursive_general_{n}": (("general", n), "recursive") for n in range(1, 8)}
CASES.update({f"closed_general_{n}": (("general", n), "closed") for n in (1, 2)})
CASES.update({f"closed_right_{n}": (("right", n), "closed") for n in (3, 4, 5)})
CASES.update({"ur5c": (("urdf", "ur5"), "closed"), "ur5": (("urdf", "ur5"), "auto"), "panda": (("urdf", "panda"), "auto")})
URDFS = {"ur5": (ROBOTS / "ur5_robot.urdf", "tool0", ()),
         "panda": (ROBOTS / "panda.urdf", "panda_hand_tcp",
                   ("panda_finger_joint1", "panda_finger_joint2"))}


def _random(kind: str, n: int):
    right = kind == "right"
    return random_arm(np.random.default_rng(7000 + 10 * n + right), n,
                      name=f"{kind}{n}", right_angles=right, pose=not right and n >= 6)


class Built:
    """Generated code of one case, loaded in Python and C, with its Pinocchio oracle."""

    def __init__(self, case: str, root, shared=None):
        (kind, arg), formulation = CASES[case]
        root.mkdir(parents=True, exist_ok=True)
        if kind == "urdf":
            path, tip, locked = URDFS[arg]
            arm = load_arm(path, tip=tip)
            res = shared(arg) if formulation == "auto" and shared is not None else \
                generate(path, out_root=root, tip=tip, formulation=formulation, force=True)
            model = pin.buildModelFromUrdf(str(path))
            if locked:
                model = pin.buildReducedModel(model, [model.getJointId(j) for j in locked],
                                              pin.neutral(model))
            model.armature = np.array([j.rotor_inertia for j in arm.joints])
            model.gravity.linear = np.array(arm.gravity)
            fid = model.getFrameId(tip)
        else:
            arm = _random(kind, arg)
            path = root / f"{arm.name}.toml"
            path.write_text(resolved_arm_text(arm))
            arm = load_arm(path)
            res = generate(path, out_root=root, formulation=formulation, force=True)
            model, fid = model_from_arm_urdf(res.files[f"{arm.name}.urdf"], arm)
        self.arm, self.res = arm, res
        self.oracle = PinOracle(model, fid, arm)
        out = res.out_dir
        self.py = import_by_path(f"_form_{case}", out / f"{res.module}.py")
        lib = root / f"lib{res.module}.so"
        r = compile_shared(out / f"{res.module}.c", lib)
        assert r.returncode == 0, f"generated C does not compile cleanly:\n{r.stderr}"
        self.lib = ctypes.CDLL(str(lib))
        self.sigs = signatures(res.out_dir)
        self.c = {k: CFunction(self.lib, res.module, s) for k, s in self.sigs.items()}


@pytest.fixture(scope="module")
def built(tmp_path_factory, gen_urdf_robots):
    cache = {}
    root = tmp_path_factory.mktemp("formulations")

    def get(case):
        if case not in cache:
            cache[case] = Built(case, root / case, gen_urdf_robots)
        return cache[case]
    return get


def _spd(rng, lo, hi):
    A = rng.normal(size=(3, 3))
    return (A @ A.T * (hi - lo) / 3 + lo * np.eye(3)).ravel()


def _spd6(rng, kt, kr):
    """A full 6x6 SPD gain D (A A^T / 6 + 1) D, D = diag(sqrt(kt) x 3, sqrt(kr) x 3):
    translational (N/m-like) and rotational (N*m/rad-like) blocks, coupled."""
    A = rng.normal(size=(6, 6))
    D = np.diag(np.sqrt([kt] * 3 + [kr] * 3))
    return (D @ (A @ A.T / 6 + np.eye(6)) @ D).ravel()


def _rotation(rng):
    """A uniformly random rotation (row-major 9), from pin.exp3 of a random rotation vector
    of angle up to pi - 0.01 (the error log(R R0^T) then covers the whole range too)."""
    u = rng.normal(size=3)
    return pin.exp3(u / np.linalg.norm(u) * rng.uniform(0, np.pi - 0.01)).ravel()


_POSE_GEN = {"X0": lambda rng: np.r_[rng.normal(0, 0.3, 3), _rotation(rng)],
             "Xd0": lambda rng: rng.normal(0, 0.5, 6), "Xdd0": lambda rng: rng.normal(0, 2, 6),
             "M": lambda rng: _spd6(rng, 3, 0.1), "B": lambda rng: _spd6(rng, 50, 2),
             "K": lambda rng: _spd6(rng, 800, 50), "Fe": lambda rng: rng.normal(0, 10, 6)}


def _inputs(rng, sig, n, N):
    if sig.name.endswith("_pose"):
        gen = {k: (lambda f=f: f(rng)) for k, f in _POSE_GEN.items()}
        gen.update({"q": lambda: rng.uniform(-np.pi, np.pi, n),
                    "qd": lambda: rng.uniform(-2, 2, n), "qdd": lambda: rng.uniform(-5, 5, n),
                    "tau": lambda: rng.uniform(-20, 20, n)})
        return {name: np.array([gen[name]() for _ in range(N)]) for name, _ in sig.inputs}
    gen = {"q": lambda: rng.uniform(-np.pi, np.pi, n), "qd": lambda: rng.uniform(-2, 2, n),
           "qdd": lambda: rng.uniform(-5, 5, n), "tau": lambda: rng.uniform(-20, 20, n),
           "X0": lambda: rng.normal(0, 0.3, 3), "Xd0": lambda: rng.normal(0, 0.5, 3),
           "Xdd0": lambda: rng.normal(0, 2, 3), "M": lambda: _spd(rng, 0.5, 3),
           "B": lambda: _spd(rng, 5, 50), "K": lambda: _spd(rng, 50, 800),
           "Fe": lambda: rng.normal(0, 10, 3)}
    return {name: np.array([gen[name]() for _ in range(N)]) for name, _ in sig.inputs}


def _close(got, want, what, scale=None):
    """Scaled difference <= TOL (times `scale`, per state, when given)."""
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    err = np.abs(got - want) / (1.0 + np.abs(want))
    if scale is not None:
        err = err / scale.reshape((-1,) + (1,) * (err.ndim - 1))
    worst = np.unravel_index(np.argmax(err), err.shape)
    assert err.max() <= TOL, (f"{what}: max scaled difference {err.max():.3g} at state "
                              f"{worst[0]} (got {got[worst]!r}, Pinocchio {want[worst]!r})")


#: cases whose geometry a neighbour already covers (n +- 1 or 2, the same formulation; the closed
#: form on 6 joints is ur5c): make test-all
#: only (the `exhaustive` marker), to keep make test within its budget
NEIGHBOUR_CASES = {"recursive_general_2", "recursive_general_4", "recursive_general_5",
                   "recursive_general_7",     # 7 joints, recursive: the Panda and n = 6 cover it
                   "closed_general_1", "closed_right_4", "closed_right_5"}


@pytest.mark.parametrize("case", [pytest.param(c, marks=pytest.mark.exhaustive)
                                  if c in NEIGHBOUR_CASES else c for c in sorted(CASES)])
def test_every_function_matches_pinocchio(built, case):
    b = built(case)
    n = b.arm.n
    rng = np.random.default_rng(zlib.crc32(case.encode()))
    assert set(b.sigs) >= {"inertia", "impedance_torque_cartesian", "forward_dynamics"}
    for name, sig in sorted(b.sigs.items()):
        ins = _inputs(rng, sig, n, N_STATES)
        want = [np.array([b.oracle.call(name, {k: v[i] for k, v in ins.items()})[o]
                          for i in range(N_STATES)]) for o in range(len(sig.outputs))]
        got_c = b.c[name].batch(ins)
        fn = getattr(b.py, name)
        lists = [ins[k].tolist() for k, _ in sig.inputs]
        got_py = [fn(*[lst[i] for lst in lists]) for i in range(N_STATES)]
        if len(sig.outputs) == 1:
            got_py = [got_py]
        else:
            got_py = [[r[o] for r in got_py] for o in range(len(sig.outputs))]
        scale = np.ones(N_STATES)
        if name.startswith("force_estimate"):
            # a least-squares solve amplifies the rounding of tau_ext by
            # kappa(J) = sqrt(kappa(J J^T)): the forward
            # tolerance grows with kappa(J) / 10, and so does that of the residual of the
            # normal equations
            if name.endswith("_pose"):
                # the 6 x 6 normal equations: kappa(J J^T) = kappa(J)^2 (undamped, so that
                # a near-singular state, where the damping switches on with w, counts as
                # such); strict 1e-9 up to kappa(J J^T) = 1e4, then growing with it
                kappa = np.array([np.linalg.cond(b.oracle.frame(
                    ins["q"][i], ins["qd"][i], ins["qdd"][i])[4] @ b.oracle.frame(
                    ins["q"][i], ins["qd"][i], ins["qdd"][i])[4].T) for i in range(N_STATES)])
                scale = np.maximum(1.0, kappa / 1e4)
            else:
                scale = np.array([max(1.0, np.sqrt(b.oracle.force_conditioning(
                    name, {k: v[i] for k, v in ins.items()})) / 10) for i in range(N_STATES)])
            for got, lang in ((np.asarray(got_c[0]), "C"),
                              (np.asarray(got_py[0], dtype=float), "Python")):
                res = np.array([b.oracle.force_residual(name, {k: v[i] for k, v in
                                                              ins.items()}, got[i])
                                for i in range(N_STATES)]) / scale
                assert res.max() <= TOL, f"{case}: {lang} {name} residual {res.max():.3g}"
        for o, (oname, _) in enumerate(sig.outputs):
            _close(got_c[o], want[o], f"{case}: C {name}.{oname}", scale)
            _close(got_py[o], want[o], f"{case}: Python {name}.{oname}", scale)


def test_the_formulation_in_the_header_is_the_one_asked_for(built):
    for case in ("recursive_general_3", "closed_right_3"):
        b = built(case)
        want = CASES[case][1]
        header = (b.res.out_dir / f"{b.res.module}.h").read_text()
        assert f"formulation={want}" in header
        # the regressor always comes from the recursive pass (derive/regressor.py)
        assert all(f"{want}" in line for line in header.splitlines()
                   if " ops (" in line and "_regressor " not in line)


def test_auto_mixes_formulations_for_the_ur5(built):
    """The UR5 passes the closed form's gate; auto keeps the cheaper of each function."""
    b = built("ur5")
    text = (b.res.out_dir / f"{b.res.module}.h").read_text()
    rows = [line for line in text.splitlines() if " ops (" in line]
    assert any("), closed" in r for r in rows) and any("), recursive" in r for r in rows)
    for r in rows:     # the chosen count is the smaller one
        fn = r.split(" ops (")[0].split()[-2]
        if fn.endswith("_pose") or fn.endswith("_regressor"):
            # the closed form declines the pose space; the regressor is the recursive pass's
            assert r.endswith("), recursive"), r
            continue
        chosen = int(r.split(" ops (")[0].split()[-1])
        alt = int(r.rsplit(": ", 1)[1].rstrip(")"))
        assert chosen <= alt, r


@pytest.mark.parametrize("arm_file", ["tachi_dd3", "offset_dd3"])
def test_closed_and_recursive_agree_on_the_example_arms(arm_file):
    arm = load_arm(ROOT / "arms" / f"{arm_file}.toml")
    fc = {f.name: f for f in ExpressionSet(arm, "closed").functions()}
    fr = {f.name: f for f in ExpressionSet(arm, "recursive").functions()}
    assert fc.keys() == fr.keys() - {"regressor"}     # the regressor: recursive only
    rng = np.random.default_rng(5)
    for name in fc:
        a = ca.Function("a", fc[name].sx_in, fc[name].sx_out)
        b = ca.Function("b", fr[name].sx_in, fr[name].sx_out)
        for _ in range(100):
            x = [rng.normal(size=s.numel()) for s in fc[name].sx_in]
            ra, rb = a.call(x), b.call(x)
            for u, v in zip(ra, rb):
                u, v = np.array(u), np.array(v)
                assert np.all(np.abs(u - v) <= 1e-10 * (1 + np.abs(v))), name


def test_symbolic_parameters_in_the_recursive_formulation(tmp_path):
    """--symbolic-params with the recursive formulation: p = DEFAULT_PARAMETERS gives the
    baked build, and a changed p gives the baked build of the changed arm."""
    arm = _random("general", 3)
    path = tmp_path / "sym3.toml"
    path.write_text(resolved_arm_text(arm).replace(f'name = "{arm.name}"', 'name = "sym3"'))
    sym = generate(path, out_root=tmp_path, symbolic=True, formulation="recursive", force=True)
    base = generate(path, out_root=tmp_path, formulation="recursive", force=True)
    ps = import_by_path("_sym3p", sym.out_dir / f"{sym.module}.py")
    pb = import_by_path("_sym3b", base.out_dir / f"{base.module}.py")
    heavier = arm.joints[1].link.mass * 1.5
    text = path.read_text().replace(f"mass = {arm.joints[1].link.mass!r}",
                                    f"mass = {heavier!r}", 1)
    path2 = tmp_path / "sym3h.toml"
    path2.write_text(text.replace('name = "sym3"', 'name = "sym3h"'))
    ph = import_by_path("_sym3h", generate(path2, out_root=tmp_path, formulation="recursive",
                                           force=True).out_dir / "sym3h.py")
    p = list(ps.DEFAULT_PARAMETERS)
    p2 = list(p)
    p2[13 * 1 + 0] = heavier
    rng = np.random.default_rng(9)
    for _ in range(50):
        q, qd, qdd = (rng.normal(size=3).tolist() for _ in range(3))
        np.testing.assert_allclose(ps.inverse_dynamics(q, qd, qdd, p),
                                   pb.inverse_dynamics(q, qd, qdd), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ps.inertia(q, p2), ph.inertia(q), rtol=1e-12, atol=1e-12)


def test_articulated_body_algorithm_matches_pinocchio_aba():
    """The ABA variant of the recursive forward dynamics (generated from ABA_MIN_JOINTS
    joints, where it can cost fewer operations than LDL^T of the CRBA result) against
    Pinocchio's aba on random arms below and above that size, with a tool force."""
    from derive.recursive import ABA_MIN_JOINTS
    for n in (3, ABA_MIN_JOINTS + 1):
        arm = _random("general", n)
        fns = {f.name: f for f in ExpressionSet(arm, "recursive", aba=True).functions()}
        f = ca.Function("fd", fns["forward_dynamics_cartesian"].sx_in,
                        fns["forward_dynamics_cartesian"].sx_out)
        # the arm as the URDF backend writes it (the exporter alone: no need to generate
        # and compile every function of a 9-joint arm for its URDF)
        from derive.backends.job import RenderJob
        from derive.backends.urdf import UrdfBackend
        from derive.render import environment
        job = RenderJob(arm=arm, arm_file=f"{arm.name}.toml", module=arm.name, symbolic=False,
                        formulation="recursive", programs=())
        urdf = UrdfBackend().render(environment(), job, {})[f"{arm.name}.urdf"]
        model, fid = model_from_arm_urdf(urdf, arm)
        oracle = PinOracle(model, fid, arm)
        rng = np.random.default_rng(n)
        for _ in range(100):
            args = {"q": rng.uniform(-3, 3, n), "qd": rng.uniform(-2, 2, n),
                    "tau": rng.uniform(-20, 20, n), "Fe": rng.normal(0, 10, 3)}
            want = oracle.call("forward_dynamics_cartesian", args)[0]
            got = np.array(f(args["q"], args["qd"], args["tau"], args["Fe"])).ravel()
            _close(got, want, f"ABA forward dynamics, {n} joints")


@pytest.mark.parametrize("case", ["recursive_general_6", "panda"])
def test_log3_near_zero_and_pi(built, case):
    """error_pose's rotation vector log(R R0^T) against pinocchio.log3 where a log3 is
    fragile: at the identity, tiny angles, the branch switch and up to pi - 1e-9 (the
    rotation vector at pi itself is +-pi u, so its sign is not compared there)."""
    b = built(case)
    n = b.arm.n
    rng = np.random.default_rng(3)
    angles = [0.0, 1e-300, 1e-12, 1e-8, 1e-4, 0.5, 2.0, 2.85, 2.87, 3.0, np.pi - 1e-3,
              np.pi - 1e-6, np.pi - 1e-9]
    rows = []
    for th in angles:
        for _ in range(8):
            q = rng.uniform(-np.pi, np.pi, n)
            R = np.reshape(b.py.fk_pose(q.tolist())[3:], (3, 3))
            u = rng.normal(size=3)
            E = pin.exp3(u / np.linalg.norm(u) * th)      # R R0^T = E
            rows.append((q, np.r_[rng.normal(0, 0.3, 3), (E.T @ R).ravel()], th))
    Q = np.array([r[0] for r in rows])
    X0 = np.array([r[1] for r in rows])
    got_c = b.c["error_pose"].batch({"q": Q, "X0": X0})[0]
    for i, (q, x0, th) in enumerate(rows):
        R = np.reshape(b.py.fk_pose(q.tolist())[3:], (3, 3))
        want = pin.log3(R @ x0[3:].reshape(3, 3).T)
        for lang, got in (("C", got_c[i, 3:]), ("Python", b.py.error_pose(q.tolist(),
                                                                          x0.tolist())[3:])):
            err = np.max(np.abs(np.asarray(got) - want)) / (1 + np.abs(want).max())
            # near pi the rotation, not the vector, is well defined to rounding: compare
            # the angle there and the vector elsewhere
            tol = 1e-9 if th < np.pi - 1e-6 else 1e-6
            assert err <= tol, f"{case} {lang}: log3 at theta = {th!r}: {got} vs {want}"
            assert abs(np.linalg.norm(got) - th) <= 1e-9 + 1e-12 * th, (lang, th, got)
