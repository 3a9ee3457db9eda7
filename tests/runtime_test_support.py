"""Helpers shared by the runtime tests (not a test module)."""
import os
import shutil

import pytest


def require_gcc():
    """The path of gcc. Without it the test is skipped on a workstation and fails when the
    CI environment variable is set (a CI run must not pass by skipping the C tests)."""
    cc = shutil.which("gcc")
    if cc is None:
        msg = "needs gcc (C step tests)"
        if os.environ.get("CI"):
            pytest.fail(msg + "; CI is set, so a missing compiler is an error")
        pytest.skip(msg)
    return cc


METHOD_CODES = {"pulse_interval": 0, "difference": 1, "single_interval": 2}


def c_config(step, cfg):
    """A C step config struct and the three flat gains for a configuration given as
    ImpedanceController keywords (period, ..., estimator, space, M, B, K); names the C
    step does not know (a bad method or space) become out-of-range codes."""
    from runtime.config import gain_matrix
    s = step.default_config()
    for k in ("period", "f_clock", "velocity_cutoff", "accel_cutoff", "decay_tau", "max_speed",
              "blend_time", "contact_on", "contact_off", "onset_time", "release_time",
              "clock_min_advance", "clock_max_advance"):
        if k in cfg:
            setattr(s, k, cfg[k])
    if "torque_rate_limit" in cfg:
        r = cfg["torque_rate_limit"]
        s.torque_rate_limit = float("inf") if r is None else r
    for k in ("torque_limits", "offsets", "counts_per_rev"):
        if cfg.get(k) is not None:
            for i, x in enumerate(cfg[k]):
                getattr(s, k)[i] = x
    s.method = METHOD_CODES.get(cfg.get("estimator", "pulse_interval"), 7)
    sp = cfg.get("space", "cartesian")
    s.space = step.spaces.index(sp) if sp in step.spaces else len(step.spaces)
    s.accel_feedback = int(bool(cfg.get("accel_feedback", True)))
    s.allow_self_motion = int(bool(cfg.get("allow_self_motion", False)))
    s.force_alignment = int(bool(cfg.get("force_alignment", True)))
    s.mode = {"impedance": 0, "error_zeroing": 1}.get(cfg.get("mode", "impedance"), 7)
    gains = [gain_matrix(g, cfg[g]) for g in ("M", "B", "K")]
    return s, gains


def ensure_c_library(gen_dir=None):
    """Build (or find up to date) the C backend library of generated/tachi_dd3 of this
    checkout (what `make derive` builds; ignored by git), for engine="c" and backend="c"."""
    require_gcc()
    from pathlib import Path
    from derive import cbuild
    root = Path(__file__).resolve().parent.parent
    return cbuild.build(gen_dir or root / "generated" / "tachi_dd3")
