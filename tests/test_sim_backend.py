"""The simulator on its fastest backend (generated C model and C control step) gives the
pure-Python run's results to 1e-9: one strike of experiment 3 (collision with a pendulum)."""
import numpy as np
import pytest

from runtime.model import backend_of
from runtime_test_support import ensure_c_library
from sim import simulator
from sim.exp_collision import strike as collision_strike


def strike_on(monkeypatch, backend):
    monkeypatch.setenv(simulator.BACKEND_ENV, backend)
    out, r, _ = collision_strike(0.4, True, fast=True, T_end=1.25)
    return out, r


def test_one_short_experiment_is_the_same_on_c_and_on_python(monkeypatch):
    ensure_c_library()
    monkeypatch.setenv(simulator.BACKEND_ENV, "auto")
    assert backend_of(simulator.load_arm_module("tachi_dd3")) == "c"
    from sim.scenario import make_controller, true_arm
    assert make_controller(true_arm()).engine == "c"
    monkeypatch.setenv(simulator.BACKEND_ENV, "python")
    assert type(make_controller(true_arm())).__name__ == "ImpedanceController"
    assert backend_of(true_arm()) == "python"
    fast, rc = strike_on(monkeypatch, "auto")
    ref, rp = strike_on(monkeypatch, "python")
    assert ref["peak_force_N"] > 1.0 and not ref["diverged"] and ref["fault"] == 0
    for k, v in ref.items():
        assert fast[k] == pytest.approx(v, rel=1e-9, abs=1e-9), k
    for name in ("q", "qd", "tau", "Fe_est", "F"):
        np.testing.assert_allclose(getattr(rc, name), getattr(rp, name), rtol=1e-9, atol=1e-9,
                                   err_msg=name)


def test_the_backend_setting_is_checked(monkeypatch):
    monkeypatch.setenv(simulator.BACKEND_ENV, "fortran")
    with pytest.raises(ValueError, match="must be auto or python"):
        simulator.sim_backend()
