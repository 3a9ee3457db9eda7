"""bench/pose_eq8.py, the 6-D eq. 8 row of `make bench`, without timing: its Pinocchio-Python
peer (rnea, LOCAL_WORLD_ALIGNED frame Jacobian, classical acceleration, log3, 6x6 products)
agrees with the generated impedance_torque_pose on the UR5 and the Panda, a peer with the
orientation error's sign flipped does not, and the results.md section is replaced in
place between its markers."""
from __future__ import annotations

import numpy as np
import pinocchio as pin   # no importorskip: these tests must fail without it
import pytest

from bench import pose_eq8, pose_report
from bench.common import SPECS
from bench.peers import pin_model
from derive.armload import load_arm


@pytest.mark.parametrize("key", ["ur5", "panda"])
def test_python_peer_agrees_with_the_generated_pose_eq8(gen_urdf_robots, key):
    from runtime.model import load_generated
    res = gen_urdf_robots(key)
    gen = load_generated(str(res.out_dir), backend="python")
    spec = SPECS[key]
    arm = load_arm(spec.path, tip=spec.tip)
    model, fid, _ = pin_model(pin, spec, arm, res.out_dir, res.module)
    Dv = np.array([j.viscous_friction for j in arm.joints])
    Cr = np.array([j.coulomb_friction for j in arm.joints])
    args = (pin, model, model.createData(), fid, Dv, Cr, arm.coulomb_model,
            float(arm.tanh_velocity))
    peer, wrong = pose_eq8.peer_python(*args), pose_eq8.peer_python(*args, rot_sign=-1.0)
    states = pose_eq8.make_states(gen, arm.n, 8)
    worst = flipped = 0.0
    for row in states:
        a = pose_eq8.split(row, arm.n)
        want = np.array(gen.impedance_torque_pose(*a))
        b = [np.array(x) for x in a]
        b[6:9] = [x.reshape(6, 6) for x in b[6:9]]
        worst = max(worst, pose_eq8.agree(peer(*b), want))
        flipped = max(flipped, pose_eq8.agree(wrong(*b), want))
    assert worst <= 1e-9
    assert flipped > 1e-3          # the check sees a wrong orientation-error sign


def test_results_section_is_replaced_between_markers(tmp_path):
    rows = [{"arm": "ur5", "n": 6, "ops": 1070, "targets": pose_eq8.TARGETS["ur5"],
             "c_ns": {"median": 300.0, "min": 290.0},
             "pinocchio_cxx_ns": {"median": 3300.0, "min": 3200.0}, "c_ratio": 11.0,
             "python_us": {"median": 30.0, "min": 29.0},
             "pinocchio_python_us": {"median": 40.0, "min": 39.0}, "py_ratio": 1.3}]
    md = pose_report.merge_section("# results\n\nbefore\n", pose_report.section(rows, "a"))
    md += "after\n"
    rows[0]["c_ratio"] = 12.5
    out = pose_report.merge_section(md, pose_report.section(rows, "b"))
    assert out.count(pose_report.MARK_BEGIN) == 1 and "**12.5x**" in out and "**11.0x**" not in out
    assert out.startswith("# results\n\nbefore\n\n") and out.endswith("after\n")
