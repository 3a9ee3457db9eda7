"""embedded/run.py's guards: which arms the golden trace can drive (`check_arm`, one line
naming why not) and writing a results file whole (`write_atomic`)."""
from __future__ import annotations

import os

TRACE_JOINTS = 3                 # embedded/golden_trace.py: Q0, the 3-D gains, the wall


def check_arm(arm_file):
    """None if the arm can replay the golden trace, else the one-line reason."""
    from derive.armfile import ArmFileError, one_line
    from derive.armload import load_arm
    try:
        arm = load_arm(arm_file)
    except ArmFileError as e:
        return one_line(e.problems[0]) if e.problems else f"{arm_file}: not a valid arm"
    n = len(arm.joints)
    if n != TRACE_JOINTS:
        return (f"{arm_file}: the golden trace (embedded/golden_trace.py) drives a "
                f"{TRACE_JOINTS}-joint arm in cartesian space; this arm has {n} joints")
    missing = [j.name for j in arm.joints if not j.encoder_counts_per_rev]
    if missing:
        return (f"{arm_file}: joint(s) {', '.join(missing)} have no encoder_counts_per_rev, so "
                "no C control step is generated; set it per joint or for all joints in "
                "[joint_defaults] encoder_counts_per_rev = ...")
    return None


def write_atomic(path, text):
    """Write text to path through a temporary file in the same folder and a rename."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = f"{path}.tmp{os.getpid()}"
    try:
        with open(tmp, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
