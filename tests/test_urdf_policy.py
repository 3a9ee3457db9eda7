"""URDF import of CAD-exported robots as they are: inertia policy, locks, mimic joints,
float32 axes, massless links, --list, [joint_defaults], and refusals that name the fix.

Each problem kind found in the `example-robot-data` sweep (bench/urdf_sweep.py,
bench/urdf_sweep.md) is synthesised here in a small URDF (the wheel's files are large and
under several licences), and every chain that derives is compared with Pinocchio loading
the SAME file (off-chain and locked joints held with buildReducedModel) on the recursive
formulation's inertia, inverse dynamics and eq. 8 at random states, to 1e-9 scaled.
Pinocchio is imported unconditionally: these tests fail, never skip, without it.
"""
from __future__ import annotations

import subprocess
import sys
import tomllib

import numpy as np
import pinocchio  # noqa: F401 - no importorskip: without Pinocchio these tests must fail
import pytest

from bench.urdf_sweep import compare, pin_reference
from derive.armfile import ArmFileError
from derive.armload import load_arm
from derive.generate import ROOT
from derive.inertia_policy import principal, repair, violation

TOL = 1e-9
GOOD = ROOT / "tests" / "data" / "urdf_good"
I_OK = (0.01, 0.012, 0.008, 0.001, 0.0, 0.0005)
# principal moments 0.01, 0.01, 0.025: the triangle inequality broken by 0.005
I_TRIANGLE = (0.01, 0.01, 0.025, 0.0, 0.0, 0.0)
I_NOISE = (-2e-22, 0.003, 0.003, 0.0, 0.0, 0.0)          # 0 written by CAD as -2e-22
I_INDEFINITE = (-0.0028, 0.04, 0.05, 0.0, 0.0, 0.0)       # Romeo's RHipPitch_link kind


def _inertial(mass, I, com="0.02 0.01 0.1"):
    if mass is None:
        return ""
    ixx, iyy, izz, ixy, ixz, iyz = I
    return (f'<inertial><origin xyz="{com}" rpy="0.1 0 0.2"/><mass value="{mass}"/>'
            f'<inertia ixx="{ixx!r}" iyy="{iyy!r}" izz="{izz!r}" ixy="{ixy!r}" ixz="{ixz!r}" '
            f'iyz="{iyz!r}"/></inertial>')


def chain_urdf(joints, extra="", base_I=I_OK, name="cad"):
    """base -> l1 -> ... -> ln -> tool (fixed). joints: dicts with optional type, axis, xyz,
    rpy, mass, I, effort, mimic (XML), name."""
    out = [f'<?xml version="1.0"?>\n<robot name="{name}">',
           f'<link name="base">{_inertial(1.0, base_I)}</link>']
    parent = "base"
    for k, j in enumerate(joints):
        jn, child = j.get("name", f"j{k + 1}"), j.get("link", f"l{k + 1}")
        lim = f'<limit effort="{j.get("effort", 50)}" lower="-3" upper="3" velocity="2"/>'
        out.append(f'<joint name="{jn}" type="{j.get("type", "revolute")}"><parent link='
                   f'"{parent}"/><child link="{child}"/><origin xyz="{j.get("xyz", "0.05 0 0.3")}" '
                   f'rpy="{j.get("rpy", "0.3 -0.2 0.1")}"/><axis xyz="{j.get("axis", "0 0 1")}"/>'
                   f'{lim}{j.get("mimic", "")}<dynamics damping="0.1" friction="0.2"/></joint>')
        out.append(f'<link name="{child}">{_inertial(j.get("mass", 1.5), j.get("I", I_OK))}'
                   '</link>')
        parent = child
    out.append(f'<joint name="tool_joint" type="fixed"><parent link="{parent}"/><child '
               'link="tool"/><origin xyz="0.02 0.03 0.15"/></joint><link name="tool"/>')
    out.append(extra)
    out.append("</robot>")
    return "\n".join(out)


def write(tmp_path, text, name="robot.urdf"):
    p = tmp_path / name
    p.write_text(text)
    return p


def agree(arm, urdf, tip="tool"):
    """Max scaled difference to Pinocchio on the same URDF (held joints held there too)."""
    imp = arm.raw["provenance"]["urdf_import"]
    oracle = pin_reference(urdf, tip, arm, list(imp["joint_names"].values()),
                           dict(imp.get("locked", {})))
    return compare(arm, oracle, seed=3)


def overlay(tmp_path, urdf, body="", tip="tool"):
    p = tmp_path / "overlay.toml"
    p.write_text(f'[arm]\nurdf = "{urdf}"\ntip = "{tip}"\n{body}')
    return p


# ---------------------------------------------------------------- float32 axes
def test_float32_axis_is_not_snapped(tmp_path):
    """`0 -1 -4.37114e-08` (float32 cos(pi/2) in CAD exports) is a 4.4e-8 rad tilt, not the
    axis -y: the recursive formulation must keep it (it agreed to 4e-7 only when snapped)."""
    ax = "0 -1 -4.37114e-08"
    u = write(tmp_path, chain_urdf([{"axis": ax, "xyz": "0 0 0.4", "rpy": "0 0 0"},
                                    {"axis": ax, "xyz": "0.6 0 0", "rpy": "0 0 0", "mass": 5},
                                    {"axis": "-4.37114e-08 1 0", "xyz": "0.5 0.1 0",
                                     "mass": 3}]))
    arm = load_arm(u, tip="tool")
    assert arm.joints[0].axis[2] == pytest.approx(-4.37114e-08, rel=1e-6)
    assert agree(arm, u) <= TOL


# ---------------------------------------------------------------- inertia policy
def test_triangle_violation_warn_keeps_raw_values_and_matches_pinocchio(tmp_path):
    u = write(tmp_path, chain_urdf([{}, {"I": I_TRIANGLE}, {}]))
    arm = load_arm(u, tip="tool")
    assert arm.inertia_policy == "warn"
    w = [x for x in arm.warnings if "link 'l2'" in x]
    assert len(w) == 1 and "break the triangle inequality" in w[0] and "on the chain" in w[0]
    assert "--inertia repair" in w[0]
    assert agree(arm, u) <= TOL                         # the raw values, as Pinocchio uses
    with pytest.raises(ArmFileError, match=r"link 'l2': <inertia> principal moments .*"
                                           r"triangle inequality .*on the chain.*--inertia"):
        load_arm(u, tip="tool", inertia="strict")


def test_repair_projects_onto_consistent_tensors_and_reports_each_link(tmp_path):
    u = write(tmp_path, chain_urdf([{"I": I_INDEFINITE}, {"I": I_TRIANGLE}, {}]))
    with pytest.raises(ArmFileError, match=r"link 'l1': <inertia> is indefinite .*on the "
                                           r"chain.*--inertia repair"):
        load_arm(u, tip="tool")                       # warn refuses a truly indefinite one
    arm = load_arm(u, tip="tool", inertia="repair")
    notes = [n for n in arm.notes if "inertia repaired" in n]
    assert [n.split(":")[0] for n in notes] == ["link 'l1' (on the chain)",
                                                "link 'l2' (on the chain)"]
    for j in arm.joints:
        assert violation(j.link.inertia_matrix()) is None
    assert arm.joints[0].link.mass == 1.5
    # the repair: nearest PSD second-moment matrix; a consistent tensor is a fixed point
    A = np.array([[0.01, 0.001, 0], [0.001, 0.012, 0.0005], [0, 0.0005, 0.008]])
    assert np.allclose(repair(A), A, rtol=0, atol=1e-17)
    lam = principal(repair(np.diag(I_TRIANGLE[:3])))
    assert lam[0] + lam[1] == pytest.approx(lam[2], rel=1e-12)
    assert np.allclose(lam, [0.0125, 0.0125, 0.025])    # S = diag(.0125, .0125, -.0025) clipped


def test_only_what_enters_the_model_is_checked(tmp_path):
    """A bad tensor on a link fixed to the root (camera, antenna), or on a branch that is
    not the chain's and does not move with it (the other leg) is ignored, with a note."""
    extra = ('<joint name="cam_joint" type="fixed"><parent link="base"/><child link="camera"/>'
             '<origin xyz="0.1 0 0"/></joint><link name="camera">'
             + _inertial(0.2, I_INDEFINITE) + '</link>'
             '<joint name="leg_joint" type="revolute"><parent link="base"/><child link="leg"/>'
             '<axis xyz="1 0 0"/><limit effort="1" velocity="1"/></joint><link name="leg">'
             + _inertial(0.5, I_TRIANGLE) + '</link>')
    u = write(tmp_path, chain_urdf([{}, {}], extra=extra, base_I=I_NOISE))
    arm = load_arm(u, tip="tool", inertia="strict")
    note = [n for n in arm.notes if "do not enter the model" in n]
    assert len(note) == 1 and "camera" in note[0] and "leg" in note[0]
    assert not [w for w in arm.warnings if "inertia" in w]
    assert agree(arm, u) <= TOL


def test_noise_moments_count_as_zero_under_every_policy(tmp_path):
    u = write(tmp_path, chain_urdf([{}, {"I": I_NOISE, "com": "0.1 0 0"}, {}]))
    for policy in ("warn", "repair"):
        arm = load_arm(u, tip="tool", inertia=policy)
        assert not [w for w in arm.warnings if "inertia" in w], policy
        assert not [n for n in arm.notes if "repaired" in n], policy
    assert agree(arm, u) <= TOL
    # strict counts it as zero too: refused as a zero moment (not positive definite),
    # not as a negative one (indefinite)
    with pytest.raises(ArmFileError, match=r"link 'l2': <inertia> is not positive definite "
                                           r".*--inertia warn accepts a zero moment"):
        load_arm(u, tip="tool", inertia="strict")
    assert violation(np.diag([-2e-35, 0.0, 2e-35])) is None          # a zero tensor's noise
    assert violation(np.diag([-1e-9, 0.003, 0.003]))[0] == "indefinite"


def test_massless_links_are_massless_as_in_pinocchio(tmp_path):
    """The virtual links of a spherical joint built from three revolutes (human.urdf)."""
    u = write(tmp_path, chain_urdf([{}, {"mass": None, "axis": "1 0 0"},
                                    {"mass": None, "axis": "0 1 0"}, {"axis": "0 0 1"}]))
    arm = load_arm(u, tip="tool")
    assert [j.link.mass for j in arm.joints] == [1.5, 0.0, 0.0, 1.5]
    assert sum("has no mass" in n for n in arm.notes) == 2
    assert agree(arm, u) <= TOL
    with pytest.raises(ArmFileError, match="link 'l2': has no <inertial>"):
        load_arm(u, tip="tool", inertia="strict")


def test_write_arm_records_the_policy_and_reloads(tmp_path):
    u = write(tmp_path, chain_urdf([{}, {"I": I_TRIANGLE}]))
    for policy in ("warn", "repair"):
        out = tmp_path / f"{policy}.toml"
        r = subprocess.run([sys.executable, "-m", "derive", str(u), "--tip", "tool",
                            "--inertia", policy, "--write-arm", str(out)], cwd=ROOT,
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        data = tomllib.loads(out.read_text())
        assert data["arm"]["inertia"] == policy
        assert data["provenance"]["urdf_import"]["inertia"] == policy
        assert f"Inertia policy applied: {policy}" in out.read_text()
        again = load_arm(out)
        assert again.inertia_policy == policy
        first = load_arm(u, tip="tool", inertia=policy)
        assert [j.link for j in again.joints] == [j.link for j in first.joints]
    with pytest.raises(ArmFileError, match="triangle inequality"):
        load_arm(tmp_path / "warn.toml", inertia="strict")


# ---------------------------------------------------------------- locks and mimic
TORSO = [{"name": "torso_lift_joint", "type": "prismatic", "axis": "0 0 1", "mass": 8},
         {"name": "arm_1_joint"}, {"name": "arm_2_joint", "axis": "0 1 0"},
         {"name": "arm_3_joint", "axis": "1 0 0"}]


def test_prismatic_torso_is_refused_naming_the_lock(tmp_path):
    u = write(tmp_path, chain_urdf(TORSO))
    with pytest.raises(ArmFileError) as e:
        load_arm(u, tip="tool")
    (msg,) = e.value.problems
    assert "joint 'torso_lift_joint': prismatic joint on the chain base -> tool" in msg
    assert '[[lock]] joint = "torso_lift_joint", value = ...' in msg


@pytest.mark.parametrize("value", [0.15, -0.05])
def test_locked_prismatic_torso_matches_pinocchio(tmp_path, value):
    u = write(tmp_path, chain_urdf(TORSO))
    arm = load_arm(overlay(tmp_path, u, f'[[lock]]\njoint = "torso_lift_joint"\n'
                                        f'value = {value}\n'))
    assert [j.name for j in arm.joints] == ["arm_1_joint", "arm_2_joint", "arm_3_joint"]
    assert any("'torso_lift_joint' (prismatic" in n and "locked at" in n for n in arm.notes)
    assert arm.raw["provenance"]["urdf_import"]["locked"] == {"torso_lift_joint": value}
    assert agree(arm, u) <= TOL


def test_locked_revolute_joint_on_and_off_the_chain(tmp_path):
    extra = ('<joint name="finger" type="revolute"><parent link="l2"/><child link="f"/>'
             '<origin xyz="0 0.1 0"/><axis xyz="1 0 0"/><limit effort="1" velocity="1"/></joint>'
             '<link name="f">' + _inertial(0.4, I_OK) + '</link>')
    u = write(tmp_path, chain_urdf([{}, {"axis": "0 1 0"}, {}], extra=extra))
    arm = load_arm(overlay(tmp_path, u, '[[lock]]\njoint = "j2"\nvalue = 0.7\n'
                                        '[[lock]]\njoint = "finger"\nvalue = -0.4\n'))
    assert arm.n == 2
    assert agree(arm, u) <= TOL


@pytest.mark.parametrize("body, expect", [
    ('[[lock]]\njoint = "nope"\nvalue = 1\n', "[[lock]] joint 'nope': is not a joint"),
    ('[[lock]]\njoint = "tool_joint"\nvalue = 1\n', "only revolute, continuous and prismatic"),
    ('[[lock]]\njoint = "j1"\n', "lock[0].value: missing"),
    ('[[lock]]\njoint = "j1"\nvalue = 1\nspeed = 2\n', "lock[0].speed: unknown key"),
    ('[joint_defaults]\nmass = 1\n', "joint_defaults.mass: unknown key"),
    ('[arm.x]\n', "arm.x: unknown key"),
])
def test_overlay_lock_errors(tmp_path, body, expect):
    u = write(tmp_path, chain_urdf([{}, {}]))
    with pytest.raises(ArmFileError) as e:
        load_arm(overlay(tmp_path, u, body))
    assert any(expect in p for p in e.value.problems), e.value.problems


def test_mimic_joint_on_the_chain_is_locked_at_its_offset(tmp_path):
    u = GOOD / "mimic_on_chain.urdf"
    arm = load_arm(u, tip="tool")
    assert [j.name for j in arm.joints] == ["shoulder"]
    assert arm.raw["provenance"]["urdf_import"]["locked"] == {"elbow": 0.3}
    assert any("<mimic joint='shoulder'>" in n and "locked at 0.3" in n for n in arm.notes)
    assert agree(arm, u) <= TOL
    arm2 = load_arm(overlay(tmp_path, u, '[[lock]]\njoint = "elbow"\nvalue = -1.0\n'))
    assert arm2.raw["provenance"]["urdf_import"]["locked"] == {"elbow": -1.0}
    assert agree(arm2, u) <= TOL


# ---------------------------------------------------------------- defaults and messages
def test_joint_defaults_apply_to_every_chain_joint(tmp_path):
    u = write(tmp_path, chain_urdf([{"effort": 0}, {"effort": 0}, {"effort": 0}]))
    with pytest.raises(ArmFileError, match=r"\[joint_defaults\] torque_limit"):
        load_arm(u, tip="tool")
    arm = load_arm(overlay(tmp_path, u, '[joint_defaults]\nencoder_counts_per_rev = 4096\n'
                                        'torque_limit = 20.0\n\n[[joint]]\nname = "j2"\n'
                                        'encoder_counts_per_rev = 65536\n'))
    assert [j.encoder_counts_per_rev for j in arm.joints] == [4096, 65536, 4096]
    assert [j.torque_limit for j in arm.joints] == [20.0, 20.0, 20.0]


def test_list_prints_the_tree_and_each_tips_chain(tmp_path):
    r = subprocess.run([sys.executable, "-m", "derive", str(GOOD / "gripper_arm.urdf"),
                        "--list"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "tree (joint [type] -> child link):" in out and "candidate tips" in out
    for line in out.splitlines():
        if line.strip().startswith(("tcp:",)):
            assert "joints:" in line
    u = write(tmp_path, chain_urdf(TORSO + [{"name": "gripper_finger_joint",
                                             "link": "finger"}]))
    r = subprocess.run([sys.executable, "-m", "derive", str(u), "--list"], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    assert "torso_lift_joint [prismatic] -> l1" in r.stdout
    tips = {ln.split(":")[0].strip(): ln for ln in r.stdout.split("candidate tips")[1]
            .splitlines()[1:]}
    assert "needs [[lock]] for torso_lift_joint" in tips["tool"]
    assert "warning: ends in the gripper/finger-like joint 'gripper_finger_joint'" \
        in tips["tool"]
    assert "l4" in tips                   # the link before the gripper is a candidate tip


def test_a_chain_ending_in_a_finger_joint_warns(tmp_path):
    u = write(tmp_path, chain_urdf([{}, {}, {"name": "finger_joint", "link": "finger"}]))
    arm = load_arm(u, tip="tool")
    assert any("ends in joint 'finger_joint'" in w and "pick the tip 'l2'" in w
               for w in arm.warnings)


def test_arm_file_policy(tmp_path):
    """The same policy for a plain arm file ([arm] inertia, --inertia); default strict."""
    src = (ROOT / "arms" / "tachi_dd3.toml").read_text()
    data = tomllib.loads(src)
    link = data["joint"][1]["link"]["inertia"]
    bad = src.replace(f"ixx = {link['ixx']!r}", f"ixx = {-link['ixx']!r}", 1)
    assert bad != src
    p = tmp_path / "a.toml"
    p.write_text(bad)
    with pytest.raises(ArmFileError, match=r"joint\[1\]\.link\.inertia: inertia tensor .*"
                                           r"\[arm\] inertia = \"warn\" or \"repair\""):
        load_arm(p)
    with pytest.raises(ArmFileError, match=r"is indefinite .*set \[arm\] inertia = "
                                           r"\"repair\""):
        load_arm(p, inertia="warn")
    arm = load_arm(p, inertia="repair")
    assert any("joint[1].link.inertia" in w and "inertia repaired" in w for w in arm.warnings)
    assert violation(arm.joints[1].link.inertia_matrix()) is None
    assert arm.sha256 != load_arm(ROOT / "arms" / "tachi_dd3.toml").sha256
    p.write_text(src.replace("[arm]\n", '[arm]\ninertia = "sloppy"\n', 1))
    with pytest.raises(ArmFileError, match=r"arm\.inertia: must be one of warn, repair, strict"):
        load_arm(p)
