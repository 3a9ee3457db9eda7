"""Lean runtime for sensorless impedance control (Tachi, Sakaki & Arai 1990).

Everything under `runtime/` that runs in the control path imports only the
Python standard library and the generated arm module (loaded by path with
`runtime.model.load_generated`). No numpy, scipy or sympy.

Modules:
    model       load_generated(): import generated/<arm>/<arm>.py by path (backend="auto":
                the generated C where `make derive` built it: extension, else ctypes)
    clib        the compiled library of an arm: its sources, its identity, the refusal check
    cext        the generated module's API over the arm's generated CPython extension
    cmodel      the generated module's API over the C library (ctypes)
    cstep       ImpedanceController(engine="c"): the generated C control step, same API
    cstep_pose  the same in space="pose" (the C pose step behind PoseController's API)
    estimation  encoder velocity/acceleration estimators (paper Appendix, eqs. A-1, A-2)
    controller  ImpedanceController: estimators + eq. 8 + safety + force estimate
    step_inputs the step's input check (never raises; a bad input latches a fault)
    gains       the target impedance in use and its blending after set_impedance()
    error_zeroing  eq. 29 against a known object; the tool's task-space motion
    safety      the fault latch (zero torque) and the torque saturation / rate limit
    pose        PoseController: space="pose", eq. 8 in 6-D (registered with the controller)
    nullspace   the dynamically consistent null-space posture impedance
    tuning      target-impedance design and contact stability (paper section II.B)
    impedance_design  tuning's continuous-time half (eqs. 10-29)
    sampled_design    tuning's sampled-loop half: loop delay, damping limit, passivity
    loop        fixed-rate loop runner, hardware-interface protocol, timing statistics
    sim         a simulated arm with an encoder model (fake hardware for tests and demos)
    errors      RuntimeConfigError and CONFIG_RULES, the configuration rules shared with C
    config      the Python checks of CONFIG_RULES
    faults      fault codes shared with C
"""
from .errors import RuntimeConfigError, ModelLoadError  # noqa: F401
from . import pose as _pose  # noqa: F401,E402  (registers space="pose" with the controller)
from . import cstep as _cstep  # noqa: F401,E402  (registers engine="c" / "auto")
from . import cstep_pose as _cstep_pose  # noqa: F401,E402  (engine="c" in space="pose")

__all__ = ["RuntimeConfigError", "ModelLoadError"]
