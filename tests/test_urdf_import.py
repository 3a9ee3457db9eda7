"""URDF import: a URDF's chain root -> tip used directly as an arm file.

The reference is always Pinocchio loading the ORIGINAL URDF (fixed joints merged
by Pinocchio itself, off-chain joints locked at 0 with buildReducedModel):

* the imported Arm, evaluated by an independent numpy model (tests/numpy_model.py,
  no code generation), at 500 random states: I(q), g, nonlinear effects, RNEA,
  tip point, 6 x n tip Jacobian, tip classical acceleration, kinetic and potential
  energy; friction and torque limits as parameters;
* the generated Python for the UR5 and a small URDF of our own;
* the exported URDF (derive/backends/urdf.py) of the imported Arm loaded into Pinocchio
  (round trip).

Every malformed URDF in tests/data/urdf_bad/ names its tip and the expected message
in its leading comment and is run through the CLI. Arm files over a URDF
(`[arm] urdf = ...`) and `--write-arm` are checked last.
"""
from __future__ import annotations

import importlib.util
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin   # no importorskip: without Pinocchio these tests must fail
import pytest

from derive import GENERATOR_NAME, GENERATOR_VERSION
from derive.armfile import ArmFileError
from derive.armload import load_arm
from derive.generate import ROOT, generate
from derive.backends.urdf import UrdfBackend
from derive.urdf_import import (arm_identifier, identifier, import_urdf, matrix_rpy,
                                rpy_matrix, urdf_to_arm_data)
import gencache
from numpy_model import NumpyArm

DATA = ROOT / "tests" / "data"
ROBOTS = {
    "ur5": (DATA / "robots" / "ur5_robot.urdf", "tool0"),
    "panda": (DATA / "robots" / "panda.urdf", "panda_hand_tcp"),
    "odd_names": (DATA / "urdf_good" / "odd_names.urdf", "tool0"),
    "gripper_arm": (DATA / "urdf_good" / "gripper_arm.urdf", "tcp"),
}
GENERATED = ["ur5", "odd_names"]
N_STATES = 500
TOL = 1e-9
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def close(a, b, what, tol=TOL):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, f"{what}: shapes {a.shape} vs {b.shape}"
    err = np.abs(a - b) / (1 + np.abs(b))
    assert err.max() <= tol, f"{what}: max scaled difference {err.max():.3g}"


def urdf_names(arm):
    """The URDF names of the arm's joints, in chain order."""
    return list(arm.raw["provenance"]["urdf_import"]["joint_names"].values())


class PinRef:
    """Pinocchio on a URDF, reduced to the given chain joints (others locked at 0)."""

    def __init__(self, urdf: Path, frame: str, chain: list, arm=None):
        full = pin.buildModelFromUrdf(str(urdf))
        lock = [i for i in range(1, full.njoints) if full.names[i] not in chain]
        self.model = (pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full)
        m = self.model
        assert [m.names[i] for i in range(1, m.njoints)] == list(chain)
        assert m.nv == len(chain)
        if arm is not None:
            m.armature = np.array([j.rotor_inertia for j in arm.joints])
            m.gravity.linear = np.array(arm.gravity)
        self.data = m.createData()
        self.fid = m.getFrameId(frame)
        assert self.fid < m.nframes, f"no frame {frame!r}"

    def q(self, q):
        """Angles -> Pinocchio configuration (continuous joints are (cos, sin))."""
        out = np.zeros(self.model.nq)
        for jid in range(1, self.model.njoints):
            jm = self.model.joints[jid]
            if jm.nq == 2:
                out[jm.idx_q:jm.idx_q + 2] = math.cos(q[jm.idx_v]), math.sin(q[jm.idx_v])
            else:
                out[jm.idx_q] = q[jm.idx_v]
        return out

    def evaluate(self, q, qd, qdd):
        m, d, fid = self.model, self.data, self.fid
        qp = self.q(q)
        zero = np.zeros(m.nv)
        M = pin.crba(m, d, qp).copy()
        M = np.triu(M) + np.triu(M, 1).T
        out = {"inertia": M,
               "gravity": pin.computeGeneralizedGravity(m, d, qp).copy(),
               "nle": pin.nonLinearEffects(m, d, qp, qd).copy(),
               "rnea": pin.rnea(m, d, qp, qd, qdd).copy()}
        pin.forwardKinematics(m, d, qp, qd, zero)
        pin.updateFramePlacements(m, d)
        out["fk"] = d.oMf[fid].translation.copy()
        out["jdot_qd"] = pin.getFrameClassicalAcceleration(m, d, fid, LWA).linear.copy()
        pin.computeJointJacobians(m, d, qp)
        out["jacobian"] = pin.getFrameJacobian(m, d, fid, LWA).copy()
        out["energy"] = np.array([pin.computeKineticEnergy(m, d, qp, qd),
                                  pin.computePotentialEnergy(m, d, qp)])
        return out


def states(n, count, seed):
    rng = np.random.default_rng(seed)
    return (rng.uniform(-np.pi, np.pi, (count, n)), rng.uniform(-3, 3, (count, n)),
            rng.uniform(-10, 10, (count, n)))


_ARMS = {}


def imported(key):
    if key not in _ARMS:
        path, tip = ROBOTS[key]
        _ARMS[key] = load_arm(path, tip=tip)
    return _ARMS[key]


def reference(key, arm=None):
    path, tip = ROBOTS[key]
    arm = arm or imported(key)
    return PinRef(path, tip, urdf_names(arm), arm)


# ---------------------------------------------------------------- the model
#: the Panda's imported model only in make test-all: its generated code meets Pinocchio in
#: tests/test_formulations.py[panda], every function, at every state
@pytest.mark.parametrize("key", [pytest.param(k, marks=pytest.mark.exhaustive) if k == "panda"
                                 else k for k in ROBOTS])
def test_imported_model_matches_pinocchio(key):
    arm = imported(key)
    ref = reference(key)
    na = NumpyArm(arm)
    m = ref.model
    close([j.viscous_friction for j in arm.joints], m.damping, "damping -> viscous_friction")
    close([j.coulomb_friction for j in arm.joints], m.friction, "friction -> coulomb_friction")
    close([j.torque_limit for j in arm.joints], m.effortLimit, "effort -> torque_limit")
    Q, QD, QDD = states(arm.n, N_STATES, seed=len(key))
    zero = np.zeros(arm.n)
    for i in range(N_STATES):
        q, qd, qdd = Q[i], QD[i], QDD[i]
        r = ref.evaluate(q, qd, qdd)
        close(na.inertia(q), r["inertia"], f"{key}: I(q) at state {i}")
        close(na.gravity(q), r["gravity"], f"{key}: gravity at state {i}")
        close(na.rnea(q, qd, zero), r["nle"], f"{key}: nonlinear effects at state {i}")
        close(na.rnea(q, qd, qdd), r["rnea"], f"{key}: rnea at state {i}")
        close(na.fk(q), r["fk"], f"{key}: tip point at state {i}")
        close(na.jacobian(q), r["jacobian"], f"{key}: tip Jacobian at state {i}")
        close(na.jdot_qd(q, qd), r["jdot_qd"], f"{key}: tip classical acceleration {i}")
        close(na.energy(q, qd), r["energy"], f"{key}: energy at state {i}")


def test_numpy_model_inertia_is_the_rnea_one():
    """The two routes inside the numpy model agree (I(q) columns = RNEA of unit qdd)."""
    arm = imported("gripper_arm")
    na = NumpyArm(arm)
    Q, _, _ = states(arm.n, 20, seed=3)
    for q in Q:
        g = na.gravity(q)
        cols = np.array([na.rnea(q, np.zeros(arm.n), e) - g for e in np.eye(arm.n)]).T
        close(na.inertia(q), cols, "I(q) from Jacobians vs RNEA", tol=1e-12)


def test_mapping_details():
    ur5 = imported("ur5")
    assert [j.name for j in ur5.joints] == ["shoulder_pan_joint", "shoulder_lift_joint",
                                           "elbow_joint", "wrist_1_joint", "wrist_2_joint",
                                           "wrist_3_joint"]
    assert ur5.name == "ur5" and ur5.ee_point == (0.0, 0.0823, 0.0)
    assert ur5.gravity == (0.0, 0.0, -9.81) and ur5.urdf_source.endswith("ur5_robot.urdf")
    assert any("base_link" in n and "dropped" in n for n in ur5.notes)
    panda = imported("panda")
    assert panda.n == 7
    notes = "\n".join(panda.notes)
    assert "'panda_finger_joint1' (prismatic) is off the chain: locked at 0" in notes
    assert "<mimic> is ignored" in notes and "panda_leftfinger" in notes
    # panda_link7 carries the hand and both fingers (URDF masses)
    assert panda.joints[-1].link.mass == pytest.approx(0.735522 + 0.73 + 2 * 0.015, abs=1e-12)
    odd = imported("odd_names")
    assert odd.name == "j_3_axis_arm"
    assert [j.name for j in odd.joints] == ["j_1st_joint", "shoulder_pitch", "elbow_joint"]
    assert urdf_names(odd) == ["1st joint", "shoulder.pitch", "elbow joint"]
    assert odd.joints[1].axis == (1.0, 0.0, 0.0)             # no <axis>: URDF default x
    assert odd.joints[0].viscous_friction == 0.25 and odd.joints[0].coulomb_friction == 0.4
    assert odd.joints[1].coulomb_friction == 0.0             # <dynamics> without friction
    assert "joint '1st joint' is named 'j_1st_joint' in the arm file" in odd.notes
    data, notes = urdf_to_arm_data(ROBOTS["odd_names"][0], "tool0", name="odd")
    assert data["arm"]["name"] == "odd" and len(data["joint"]) == 3 and notes


def test_identifiers_are_deterministic(tmp_path):
    assert identifier("base_link-base_fixed_joint") == "base_link_base_fixed_joint"
    assert identifier("panda joint 1") == "panda_joint_1"
    assert identifier("9lives") == "j_9lives" and identifier("") == "j_"
    assert arm_identifier("math") == "math_arm" and arm_identifier("for") == "for_arm"
    text = (DATA / "urdf_bad" / "tip_unknown.urdf").read_text()
    text = text.replace('"shoulder"', '"a-b"').replace('"elbow"', '"a b"')
    p = tmp_path / "dup.urdf"
    p.write_text(text.replace('<robot name="bad">', '<robot name="json">'))
    imp = import_urdf(p, "tool")
    assert imp.joint_names == {"a_b": "a-b", "a_b_2": "a b"}
    assert imp.data["arm"]["name"] == "json_arm"
    assert load_arm(p, tip="tool").joints[1].name == "a_b_2"


@pytest.mark.parametrize("pitch", [0.0, 0.7, -1.2, math.pi / 2, -math.pi / 2,
                                   math.pi / 2 - 1e-9, -math.pi / 2 + 1e-7, math.pi / 2 - 1e-5])
def test_rpy_round_trip_near_gimbal_lock(pitch):
    rng = np.random.default_rng(int(abs(pitch) * 1e6) % 1000)
    for _ in range(200):
        r, y = rng.uniform(-np.pi, np.pi, 2)
        R = np.array(rpy_matrix((r, pitch, y)))
        back = np.array(rpy_matrix(matrix_rpy(R)))
        assert np.abs(back - R).max() < 4e-16 * 8, (r, pitch, y, matrix_rpy(R))


# ---------------------------------------------------------------- round trip
def exported_urdf(arm) -> str:
    """The URDF backend's text for an arm (no generated functions: an export alone)."""
    from derive.backends.job import RenderJob
    from derive.render import environment
    job = RenderJob(arm=arm, arm_file=str(arm.source), module=arm.name, symbolic=False,
                    formulation="auto", programs=(), generator=GENERATOR_NAME,
                    version=GENERATOR_VERSION)
    return UrdfBackend().render(environment(), job, {})[f"{arm.name}.urdf"]


def compare_pinocchio_models(a: PinRef, b: PinRef, n, what, count=N_STATES):
    Q, QD, QDD = states(n, count, seed=7)
    for i in range(count):
        ra, rb = a.evaluate(Q[i], QD[i], QDD[i]), b.evaluate(Q[i], QD[i], QDD[i])
        for k in ("inertia", "gravity", "nle", "rnea", "fk", "jdot_qd", "energy"):
            close(ra[k], rb[k], f"{what}: {k} at state {i}")
        close(ra["jacobian"][:3], rb["jacobian"][:3], f"{what}: linear Jacobian at state {i}")
    close(a.model.damping, b.model.damping, f"{what}: damping")
    close(a.model.friction, b.model.friction, f"{what}: friction")


@pytest.mark.parametrize("key", list(ROBOTS))
def test_round_trip_through_the_exported_urdf(key, tmp_path):
    arm = imported(key)
    p = tmp_path / f"{arm.name}.urdf"
    p.write_text(exported_urdf(arm))
    back = PinRef(p, "end_effector", [j.name for j in arm.joints], arm)
    compare_pinocchio_models(back, reference(key), arm.n, f"{key} round trip")


# ---------------------------------------------------------------- generated code
def _import(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    root = tmp_path_factory.mktemp("urdf_gen")
    out = {}
    for key in GENERATED:
        path, tip = ROBOTS[key]
        res = gencache.generate(path, out_root=root, write=True, force=True, tip=tip)
        out[key] = (res, _import(res.out_dir / f"{res.module}.py", f"_urdf_gen_{res.module}"))
    return out


@pytest.mark.parametrize("key", GENERATED)
def test_generated_code_matches_pinocchio(generated, key):
    res, mod = generated[key]
    arm = imported(key)
    ref = reference(key)
    assert mod.N_JOINTS == arm.n
    assert any("dropped" in n for n in res.notes)          # import notes reach the CLI
    Dv, Cr = ref.model.damping, ref.model.friction
    count = 300
    Q, QD, QDD = states(arm.n, count, seed=11)
    for i in range(count):
        q, qd, qdd = Q[i], QD[i], QDD[i]
        r = ref.evaluate(q, qd, qdd)
        ql, qdl, qddl = q.tolist(), qd.tolist(), qdd.tolist()
        close(np.reshape(mod.inertia(ql), (arm.n, arm.n)), r["inertia"], f"{key}: inertia {i}")
        close(mod.gravity(ql), r["gravity"], f"{key}: gravity {i}")
        close(mod.inverse_dynamics(ql, qdl, qddl), r["rnea"] + Dv * qd + Cr * np.sign(qd),
              f"{key}: inverse_dynamics {i}")
        close(mod.fk_cartesian(ql), r["fk"], f"{key}: fk_cartesian {i}")
        close(np.reshape(mod.jacobian_cartesian(ql), (3, arm.n)), r["jacobian"][:3],
              f"{key}: jacobian_cartesian {i}")
        close(mod.jdot_qd_cartesian(ql, qdl), r["jdot_qd"], f"{key}: jdot_qd_cartesian {i}")


@pytest.mark.parametrize("key", GENERATED)
def test_generated_urdf_round_trip(generated, key):
    res, _ = generated[key]
    arm = imported(key)
    urdf = res.out_dir / f"{res.module}.urdf"
    assert urdf.read_text() == res.files[f"{res.module}.urdf"]
    back = PinRef(urdf, "end_effector", [j.name for j in arm.joints], arm)
    compare_pinocchio_models(back, reference(key), arm.n, f"{key} generated URDF", count=200)


# ---------------------------------------------------------------- errors
def _cli(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "derive", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


BAD = sorted((DATA / "urdf_bad").glob("*.urdf"))


def test_every_rule_has_a_bad_file():
    assert len(BAD) >= 20


@pytest.mark.parametrize("path", BAD, ids=[p.stem for p in BAD])
def test_bad_urdf_is_refused(path, tmp_path):
    text = path.read_text()
    tip = re.search(r"^\s*tip: (\S+)$", text, re.M).group(1)
    expect = re.findall(r"^\s*expect: (.+)$", text, re.M)
    policy = re.findall(r"^\s*policy: (\S+)$", text, re.M)     # --inertia (default warn)
    args = ["--inertia", policy[0]] if policy else []
    assert expect, f"{path.name} names no expected message"
    r = _cli(path, "--tip", tip, "--out", tmp_path / "gen", *args)
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    for e in expect:
        assert e in r.stderr, f"{path.name}: expected {e!r} in:\n{r.stderr}"
    lines = r.stderr.strip().splitlines()
    assert lines and all(ln.startswith(f"error: {path}: ") for ln in lines), r.stderr
    assert not (tmp_path / "gen").exists()
    with pytest.raises(ArmFileError):
        load_arm(path, tip=tip, inertia=args[1] if args else None)


def test_urdf_without_tip_lists_leaf_links(tmp_path):
    r = _cli(ROBOTS["panda"][0], "--out", tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "no tip link given" in r.stderr
    assert "leaf links: panda_hand_tcp, panda_leftfinger, panda_rightfinger" in r.stderr


def test_tip_and_name_are_for_urdf_inputs_and_checked(tmp_path):
    r = _cli(ROOT / "arms" / "tachi_dd3.toml", "--tip", "tool0", "--out", tmp_path)
    assert r.returncode == 2 and "--tip and --name apply to a URDF input" in r.stderr
    r = _cli(ROBOTS["ur5"][0], "--tip", "tool0", "--name", "json", "--out", tmp_path)
    assert r.returncode == 2 and "arm.name" in r.stderr and "Traceback" not in r.stderr
    r = _cli(ROBOTS["ur5"][0], "--tip", "wrist_3_lnk", "--out", tmp_path)
    assert r.returncode == 2 and "did you mean 'wrist_3_link'?" in r.stderr


def test_makefile_passes_the_tip():
    # make is a prerequisite of the project (README): without it this fails, never skips
    assert shutil.which("make") is not None, "make is not on PATH"
    # PY=echo prints the arguments the derive command gets (through the environment)
    r = subprocess.run(["make", "-s", "-o", ".venv/.installed", "derive", "ARM=robot.urdf",
                        "TIP=tool0", "PY=echo"], cwd=ROOT, capture_output=True, text=True)
    assert r.stdout.strip() == "-m derive robot.urdf --tip tool0", r.stdout + r.stderr
    r = subprocess.run(["make", "-s", "-o", ".venv/.installed", "derive", "PY=echo"], cwd=ROOT,
                       capture_output=True, text=True)
    assert r.stdout.strip() == "-m derive arms/tachi_dd3.toml", r.stdout + r.stderr


# ---------------------------------------------------------------- arm file over a URDF
OVERLAY = DATA / "ur5_arm.toml"


def test_overlay_applies_overrides_per_joint_name():
    arm = load_arm(OVERLAY)
    base = imported("ur5")
    assert arm.name == "ur5_overlay" and arm.task_spaces == ("cartesian",)
    assert arm.ee_point == (0.0, 0.0823, 0.05)
    assert arm.urdf_source == str(DATA / "robots" / "ur5_robot.urdf")
    by = {j.name: j for j in arm.joints}
    sp, el, wr = by["shoulder_pan_joint"], by["elbow_joint"], by["wrist_1_joint"]
    assert (sp.viscous_friction, sp.coulomb_friction, sp.rotor_inertia,
            sp.encoder_counts_per_rev, sp.torque_limit) == (0.8, 1.2, 0.05, 524288, 150.0)
    assert (el.viscous_friction, el.coulomb_friction, el.torque_limit) == (0.5, 0.0, 100.0)
    assert wr == base.joints[3]
    for a, b in zip(arm.joints, base.joints):          # geometry and links from the URDF
        assert (a.origin_xyz, a.origin_rpy, a.axis, a.link) == \
            (b.origin_xyz, b.origin_rpy, b.axis, b.link)
    # rotor inertia is the armature: the numpy model with it equals Pinocchio's
    ref = PinRef(ROBOTS["ur5"][0], "tool0", urdf_names(arm), arm)
    na = NumpyArm(arm)
    Q, QD, QDD = states(arm.n, 50, seed=5)
    for i in range(50):
        r = ref.evaluate(Q[i], QD[i], QDD[i])
        close(na.inertia(Q[i]), r["inertia"], "overlay I(q) with rotor inertia")
        close(na.rnea(Q[i], QD[i], QDD[i]), r["rnea"], "overlay rnea with rotor inertia")


def _overlay(tmp_path, urdf, body, name="over.toml"):
    p = tmp_path / name
    p.write_text(f'[arm]\nname = "over"\nurdf = "{urdf}"\n' + body)
    return p


def test_overlay_accepts_urdf_names_and_identifiers(tmp_path):
    odd = ROBOTS["odd_names"][0]
    p = _overlay(tmp_path, odd, 'tip = "tool0"\n\n[[joint]]\nname = "1st joint"\n'
                 'viscous_friction = 2.0\n\n[[joint]]\nname = "elbow_joint"\n'
                 'coulomb_friction = 0.3\nrotor_inertia = 0.01\n')
    arm = load_arm(p)
    assert arm.joints[0].viscous_friction == 2.0 and arm.joints[0].coulomb_friction == 0.4
    assert arm.joints[2].coulomb_friction == 0.3 and arm.joints[2].rotor_inertia == 0.01
    assert arm.ee_point == imported("odd_names").ee_point
    # a torque limit the URDF lacks comes from the arm file
    no_eff = DATA / "urdf_bad" / "no_effort.urdf"
    p = _overlay(tmp_path, no_eff, 'tip = "tool"\n\n[[joint]]\nname = "elbow"\n'
                 'torque_limit = 5.0\n', name="eff.toml")
    assert load_arm(p).joints[1].torque_limit == 5.0


@pytest.mark.parametrize("body, expect", [
    ('tip = "tool0"\n[[joint]]\nname = "shoulder_pan"\nviscous_friction = 1.0\n',
     ["joint[0].name: 'shoulder_pan' is not a moving joint of the chain",
      "did you mean 'shoulder_pan_joint'?"]),
    ('tip = "tool0"\n[[joint]]\nname = "elbow_joint"\norigin_xyz = [0.0, 0.0, 1.0]\n',
     ["joint[0].origin_xyz: geometry and link inertia come from the URDF", "--write-arm"]),
    ('tip = "tool0"\n[[joint]]\nname = "elbow_joint"\nviscous_frition = 1.0\n',
     ["joint[0].viscous_frition: unknown key (did you mean 'viscous_friction'?"]),
    ('tip = "tool0"\n[[joint]]\nname = "elbow_joint"\nviscous_friction = -1.0\n',
     ["joint[0].viscous_friction: must be >= 0, got -1.0 (joint 'elbow_joint')"]),
    ('tip = "tool0"\n[[joint]]\nname = "elbow_joint"\n[[joint]]\nname = "elbow_joint"\n',
     ["joint[1].name: joint 'elbow_joint' is already set by joint[0]"]),
    ('tipp = "tool0"\n', ["arm.tipp: unknown key (did you mean 'tip'?"]),
    ('', ["no tip link given", "leaf links: ee_link, base, tool0"]),
])
def test_overlay_errors(tmp_path, body, expect):
    p = _overlay(tmp_path, ROBOTS["ur5"][0], body)
    r = _cli(p, "--out", tmp_path / "gen")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    for e in expect:
        assert e in r.stderr, r.stderr


def test_overlay_with_a_missing_urdf(tmp_path):
    p = _overlay(tmp_path, "nowhere.urdf", 'tip = "tool0"\n')
    with pytest.raises(ArmFileError) as e:
        load_arm(p)
    assert "arm.urdf: cannot read" in str(e.value) and "nowhere.urdf" in str(e.value)


def test_fingerprint_follows_the_urdf_bytes(tmp_path):
    # an overlay over a 2-joint URDF (derived twice here; the UR5 takes seconds each time)
    d = tmp_path / "src"
    (d / "robots").mkdir(parents=True)
    (d / "arm.toml").write_text('[arm]\nname = "fp2"\nurdf = "robots/two.urdf"  # relative\n'
                                'tip = "tool"\n')
    urdf = d / "robots" / "two.urdf"
    text = (DATA / "urdf_good" / "mimic_on_chain.urdf").read_text()
    urdf.write_text(re.sub(r"\s*<mimic [^>]*/>", "", text))
    res = generate(d / "arm.toml", out_root=tmp_path / "gen", write=True, force=True)
    arm = load_arm(d / "arm.toml")
    assert arm.n == 2 and res.files["manifest.json"].count(arm.sha256) == 1
    assert generate(d / "arm.toml", out_root=tmp_path / "gen").skipped
    upper = '<link name="upper">\n    <inertial>\n      <origin xyz="0 0 0.1"/>\n      <mass value="1.0"/>'
    assert urdf.read_text().count(upper) == 1
    urdf.write_text(urdf.read_text().replace(upper, upper.replace('"1.0"', '"1.5"')))
    arm2 = load_arm(d / "arm.toml")
    assert arm2.sha256 != arm.sha256 and arm2.joints[0].link.mass == 1.5
    res2 = generate(d / "arm.toml", out_root=tmp_path / "gen")
    assert not res2.skipped and res2.files["manifest.json"].count(arm2.sha256) == 1
    assert generate(d / "arm.toml", out_root=tmp_path / "gen").skipped
    urdf.write_bytes(urdf.read_bytes() + b"<!-- a comment changes the bytes -->\n")
    assert load_arm(d / "arm.toml").sha256 != arm2.sha256
    # a URDF used directly: the tip and the name are part of the fingerprint
    a = load_arm(urdf, tip="tool")
    assert load_arm(urdf, tip="fore").sha256 != a.sha256
    assert load_arm(urdf, tip="tool", name="other").sha256 != a.sha256
    assert load_arm(urdf, tip="tool").sha256 == a.sha256


def _same_model(a, b):
    for f in ("name", "description", "gravity", "joints", "ee_point", "coulomb_model",
              "tanh_velocity", "task_spaces", "manipulability_threshold", "damping_max"):
        assert getattr(a, f) == getattr(b, f), f


@pytest.mark.parametrize("key", [*ROBOTS, "overlay"])
def test_write_arm_reloads_to_the_same_arm(key, tmp_path):
    if key == "overlay":
        args, arm = [OVERLAY], load_arm(OVERLAY)
    else:
        path, tip = ROBOTS[key]
        args, arm = [path, "--tip", tip], imported(key)
    out = tmp_path / f"{key}.toml"
    r = _cli(*args, "--write-arm", out)
    assert r.returncode == 0, r.stderr
    assert f"wrote {out}" in r.stdout and "derive: note:" in r.stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]   # no temp file left
    text = out.read_text()
    urdf = Path(arm.urdf_source).resolve().relative_to(ROOT).as_posix()
    sha = arm.raw["provenance"]["urdf_import"]["urdf_sha256"]
    assert text.startswith("# Generated by ") and f"URDF {urdf} (sha256 {sha})" in text
    back = load_arm(out)
    _same_model(back, arm)
    assert back.urdf_source == "" and all(j.link is not None for j in back.joints)
    # and the resolved file resolves to itself
    out2 = tmp_path / "again.toml"
    assert _cli(out, "--write-arm", out2).returncode == 0
    _same_model(load_arm(out2), arm)


def test_write_arm_into_a_missing_folder_writes_nothing(tmp_path):
    r = _cli(ROBOTS["ur5"][0], "--tip", "tool0", "--write-arm", tmp_path / "no" / "x.toml")
    assert r.returncode == 2 and "Traceback" not in r.stderr and "cannot write" in r.stderr
    assert not (tmp_path / "no").exists()


def test_overlay_point_only_keeps_the_urdf_tip_rpy(tmp_path):
    # the Panda's tip (panda_hand_tcp) is rotated -pi/4 about z from the last link: an
    # overlay that moves only the point must keep that orientation (it once dropped it)
    base = imported("panda")
    assert max(abs(x) for x in base.ee_rpy) > 0.1
    p = _overlay(tmp_path, ROBOTS["panda"][0],
                 'tip = "panda_hand_tcp"\n\n[end_effector]\npoint = [0.0, 0.0, 0.2]\n')
    arm = load_arm(p)
    assert arm.ee_point == (0.0, 0.0, 0.2)
    assert arm.ee_rpy == base.ee_rpy
    q = _overlay(tmp_path, ROBOTS["panda"][0], 'tip = "panda_hand_tcp"\n\n[end_effector]\n'
                 'point = [0.0, 0.0, 0.2]\nrpy = [0.0, 0.0, 0.0]\n', name="over2.toml")
    assert load_arm(q).ee_rpy == (0.0, 0.0, 0.0)      # an explicit rpy still wins
