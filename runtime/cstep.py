"""ImpedanceController(..., engine="c"): the generated C control step behind the same API.

`CStepController` is what `ImpedanceController(arm, engine="c")` returns (runtime.controller
dispatches in __new__). The Python controller's constructor runs first, so configuration,
gains, trajectories, the object of eq. 29 and the unified settings are checked by the same
code with the same errors; then the C step (<arm>_step.c in the arm's library,
runtime.clib) is initialised from that configuration and runs every step: estimators,
eq. 8 (+ eq. 29), force estimate, contact detector, unified strategy, saturation, rate
limit, gain blending and the fault latch, all in C. The pure-Python step stays the
reference (tests/test_runtime_cengine.py holds the two together to 1e-9).

What stays in Python per step: the input checks of the Python step (same faults and
fault messages), the reference X0(t) (and X1(t) of a moving object), the hold-the-first-
pose default, and copying tau and Fe into the lists step() returns. A controller's `step`
is its common path compiled per joint count (runtime.cstep_call.hot_step, bound to the
instance); the class's `step` is the general path it falls back to.

Fields: fault, fault_joint, fault_detail, fault_message, tau, Fe, X0/Xd0/Xdd0 as in
Python; saturated, rate_limited, steps, contact and estimator.q/qd/qdd/v_raw are read from
the C state when accessed. M, B, K are the targets last set (the C blends internally).
fault_detail is empty for faults the C step latches (the Python names e.g. the exception); a
trajectory that raises latches the Python step's FAULT_REFERENCE_NONFINITE and message.
"""
from __future__ import annotations

import ctypes
import functools
import os
import struct

from .clib import open_library
from .controller import ImpedanceController
from .step_inputs import short_repr
from .config_rules import CONFIG_CODES, FRICTION_LAW_CODES
from .errors import ModelLoadError, RuntimeConfigError
from .cstep_call import (STEP_FAST_PATH_REFUSED, bind_step_call, finish_c_step, lib_fn,
                         reference_overflow, refresh_hot)
from .faults import FAULT_INPUT_RANGE, FAULT_REFERENCE_NONFINITE, FAULT_TORQUE_NONFINITE
from .trajectory import Constant

# The layouts of <arm>_step_config / _status / _unified: the same tables as
# derive.backends.cstep.CONFIG_FIELDS / STATUS_FIELDS (names and C types; a test holds them
# equal, and the C library's sizeof of each struct is checked at load).
CONFIG_LAYOUT = (
    ("period", "real", False), ("f_clock", "real", False), ("velocity_cutoff", "real", False),
    ("accel_cutoff", "real", False), ("decay_tau", "real", False), ("max_speed", "real", False),
    ("torque_rate_limit", "real", False), ("blend_time", "real", False),
    ("torque_limits", "real", True), ("offsets", "real", True),
    ("counts_per_rev", "long long", True), ("method", "int", False), ("space", "int", False),
    ("accel_feedback", "int", False), ("allow_self_motion", "int", False),
    ("force_alignment", "int", False), ("contact_on", "real", False),
    ("contact_off", "real", False), ("onset_time", "real", False),
    ("release_time", "real", False), ("mode", "int", False),
    ("clock_min_advance", "real", False), ("clock_max_advance", "real", False),
    ("friction_law", "int", False), ("friction_velocity", "real", True),
    ("friction_ratio", "real", False))
STATUS_LAYOUT = (("fault", "int"), ("fault_joint", "int"), ("damped", "int"),
                 ("manipulability", "real"), ("saturated", "unsigned long long"),
                 ("rate_limited", "unsigned long long"), ("steps", "long long"))
UNIFIED_LAYOUT = (("window", "real"), ("forgetting", "real"), ("confidence", "real"),
                  ("min_samples", "int"), ("retune_change", "real"), ("B_min", "real"),
                  ("compute_delay", "real"), ("phase_margin", "real"), ("prior_sd", "real4"))
METHODS = {"pulse_interval": 0, "difference": 1, "single_interval": 2}
MODES = {"impedance": 0, "error_zeroing": 1}


def _ctypes(ctype, R):
    return {"real": R, "int": ctypes.c_int, "long long": ctypes.c_longlong,
            "unsigned long long": ctypes.c_ulonglong, "real4": R * 4}[ctype]


@functools.lru_cache(maxsize=None)
def structs(n: int, R):
    """(Config, Status, Unified) ctypes structures for an n-joint arm of scalar R."""
    cfg = type(f"StepConfig{n}", (ctypes.Structure,), {"_fields_": [
        (name, _ctypes(t, R) * n if per_joint else _ctypes(t, R)) for name, t, per_joint in
        CONFIG_LAYOUT]})
    st = type("StepStatus", (ctypes.Structure,), {"_fields_": [
        (name, _ctypes(t, R)) for name, t in STATUS_LAYOUT]})
    uni = type("StepUnified", (ctypes.Structure,), {"_fields_": [
        (name, _ctypes(t, R)) for name, t in UNIFIED_LAYOUT]})
    return cfg, st, uni


def library_of(model):
    """(ctypes library, module name, scalar type) of a loaded model (C or Python backend)."""
    if getattr(model, "BACKEND", "python") == "c":
        gen_dir, module, lib_path = model._gen_dir, model._module_name, model.LIBRARY
    else:
        path = getattr(model, "__file__", None)
        if not path:
            raise ModelLoadError("engine='c' needs a generated arm loaded from its folder")
        gen_dir = os.path.dirname(os.path.abspath(path))
        module, lib_path = os.path.splitext(os.path.basename(path))[0], None
    try:
        lib = open_library(gen_dir, module, lib_path)
    except FileNotFoundError as e:
        raise ModelLoadError(f"{e}: no compiled C library for arm {module!r}, so no "
                             "engine='c' (`make derive` builds it when a C compiler is on "
                             "PATH)") from None
    if not hasattr(lib, f"{module}_step"):
        raise ModelLoadError(f"arm {module!r} has no C control step (every joint needs "
                             "encoder_counts_per_rev)")
    scalar = ctypes.c_float if getattr(lib, f"{module}_lib_real_is_float")() else ctypes.c_double
    return lib, module, scalar


def sync_c(ctl, fn, *args):
    """fn(ctl's C state, *args) once the C step is set up (trip, reset), and mark the state's
    read-outs stale."""
    if hasattr(ctl, "_c_step"):
        fn(ctl._state, *args)
        ctl._c_steps += 1


def read_c_state(self):
    """(q, qd, qdd, status) of the C state, read once per step on demand (the engines'
    _read)."""
    if self._read_token != self._c_steps:
        self._c_get()
        self._read_token = self._c_steps
    return self._cq, self._cqd, self._cqdd, self._status


def set_c_gains(ctl, G):
    """The gains ctl's Python set_impedance checked and set as its target (_M_to, _B_to, _K_to)
    into the C step (G: the ctypes array type, 9 or 36 reals); the C code's refusal raises."""
    rc = ctl._c_set(ctl._state, G(*ctl._M_to), G(*ctl._B_to), G(*ctl._K_to))
    if rc:
        raise RuntimeConfigError(f"invalid gains: {ctl._c_msg(rc).decode()}", rc)


def c_status_field(name):
    """A read-only property of the C state's status (saturated, rate_limited, ...); writes
    are ignored (the C state owns the value)."""
    def get(self):
        return getattr(self._read()[3], name) if hasattr(self, "_c_step") else 0
    return property(get, lambda self, v: None)


# fields fill_config sets from the controller itself, not from its config dict
_SET_BY_CONTROLLER = ("method", "mode", "space", "friction_law", "friction_velocity",
                      "friction_ratio")


def fill_config(c, ctl):
    """The configuration ctl's Python constructor checked (ctl.config, its space and its
    friction law, runtime.friction), into the C struct c."""
    cfg = ctl.config
    for name, _, per_joint in CONFIG_LAYOUT:
        if name in _SET_BY_CONTROLLER:
            continue
        v = cfg[name]
        if per_joint:
            getattr(c, name)[:] = list(v)
        else:
            setattr(c, name, v)
    c.method, c.mode = METHODS[cfg["method"]], MODES[cfg["mode"]]
    c.space = list(ctl.model.TASK_SPACES).index(ctl.space)
    fc = ctl.friction
    c.friction_law = FRICTION_LAW_CODES[fc.law]
    c.friction_velocity[:] = list(fc.velocity)
    c.friction_ratio = fc.ratio


class EstimatesView:
    """estimator.q / qd / qdd / v_raw of the C step (read when accessed)."""

    def __init__(self, owner, py_estimator):
        self._owner, self._py = owner, py_estimator

    @property
    def q(self):
        return self._owner._read()[0][:]

    @property
    def qd(self):
        return self._owner._read()[1][:]

    @property
    def qdd(self):
        return self._owner._read()[2][:]

    def __getattr__(self, name):          # configuration (angle_per_count, accel_coeffs, ...)
        return getattr(self._py, name)


def make_class(base):
    """The engine="c" subclass of runtime.controller.ImpedanceController."""

    class CStepController(base):
        __doc__ = __doc__
        engine = "c"

        def __init__(self, arm="tachi_dd3", *, engine="c", **kw):
            base.__init__(self, arm, engine="python", **kw)
            self._setup_c()

        # ------------------------------------------------------------ set-up
        def _setup_c(self):
            lib, module, R = library_of(self.model)
            n = self.n
            Config, Status, Unified = structs(n, R)
            for name, S in (("config", Config), ("status", Status), ("unified", Unified)):
                fn = f"lib_{name}_size" if name == "unified" else f"step_{name}_size"
                size = lib_fn(lib, module, fn, ctypes.c_size_t, [])()
                if size != ctypes.sizeof(S):
                    raise ModelLoadError(f"{module}: the C step's {name} struct is {size} bytes, "
                                         f"runtime.cstep's layout {ctypes.sizeof(S)}")
            D3, D9 = R * 3, R * 9
            vp = ctypes.c_void_p
            self._R, self._D3, self._D9 = R, D3, D9
            self._state = ctypes.create_string_buffer(
                lib_fn(lib, module, "step_state_size", ctypes.c_size_t, [])())
            self._cfg, self._status = Config(), Status()
            f = lambda name, res, args: lib_fn(lib, module, name, res, args)  # noqa: E731
            f("step_config_default", None, [vp])(ctypes.byref(self._cfg))
            self._c_init = f("step_init", ctypes.c_int, [vp, vp, D9, D9, D9])
            self._c_set = f("step_set_impedance", ctypes.c_int, [vp, D9, D9, D9])
            self._c_object = f("step_set_object", ctypes.c_int, [vp, D9, D9, D9, D3, D3, D3])
            self._c_reset = f("step_reset", None, [vp])
            self._c_trip = f("step_trip", None, [vp, ctypes.c_int])
            self._c_contact = f("step_contact", ctypes.c_int, [vp, ctypes.c_int])
            self._c_unified = f("step_set_unified", ctypes.c_int, [vp, vp])
            self._c_obj_est = f("step_object", ctypes.c_int, [vp, ctypes.c_int, R * 4, R * 2])
            self._c_msg = f("step_config_message", ctypes.c_char_p, [ctypes.c_int])
            bind_step_call(self, lib, module, R, n, (3, 3, 3), 3, False)
            c = self._cfg
            fill_config(c, self)
            rc = self._c_init(self._state, ctypes.byref(c), D9(*self.M), D9(*self.B), D9(*self.K))
            if rc:
                raise RuntimeConfigError("the C step refuses this configuration: "
                                         f"{self._c_msg(rc).decode()}", rc)
            self._obj_const = False
            if self.mode == "error_zeroing":
                self._push_object()
            if self.unified is not None:
                u = Unified()
                for name, t in UNIFIED_LAYOUT:
                    v = self.unified.cfg[name]
                    if t == "real4":
                        u.prior_sd[:] = list(v)
                    else:
                        setattr(u, name, v)
                rc = self._c_unified(self._state, ctypes.byref(u))
                if rc:
                    raise RuntimeConfigError(f"the C step refuses the unified settings (code {rc})")
            self.estimator = EstimatesView(self, self.estimator)
            self._read_token = -1
            self._refresh_hot()

        def _refresh_hot(self):
            refresh_hot(self, not self._hold_from_first and not (
                self.mode == "error_zeroing" and not self._obj_const))

        def _push_object(self):
            """The object of eq. 29 into C: once for a constant one, else every step."""
            traj = self.object_trajectory
            try:
                traj.evaluate(0.0, self.X1, self.Xd1, self.Xdd1)
            except Exception:         # the first step evaluates it again and latches the fault
                self._obj_const = False
                if hasattr(self, "_hot"):
                    self._refresh_hot()
                return
            self._obj_const = type(traj) is Constant
            if hasattr(self, "_hot"):
                self._refresh_hot()
            D3, D9 = self._D3, self._D9
            self._c_object(self._state, D9(*self.object_M), D9(*self.object_B),
                           D9(*self.object_K), D3(*self.X1), D3(*self.Xd1), D3(*self.Xdd1))

        # ------------------------------------------------------------ state read-outs
        _read = read_c_state

        saturated = c_status_field("saturated")
        rate_limited = c_status_field("rate_limited")
        steps = c_status_field("steps")

        @property
        def contact(self):
            if not hasattr(self, "_c_step"):
                return [False] * 3
            return [bool(self._c_contact(self._state, i)) for i in range(3)]

        @contact.setter
        def contact(self, v):
            pass

        def object_estimate(self, i):
            """The unified strategy's estimate of axis i in C: (theta[4], (k_rel_sd,
            b_rel_sd), retuned)."""
            th, sd = (self._R * 4)(), (self._R * 2)()
            r = self._c_obj_est(self._state, i, th, sd)
            return list(th), list(sd), bool(r)

        # ------------------------------------------------------------ configuration
        def set_impedance(self, M=None, B=None, K=None):
            base.set_impedance(self, M, B, K)
            set_c_gains(self, self._D9)

        def set_object(self, impedance, trajectory):
            base.set_object(self, impedance, trajectory)
            if hasattr(self, "_c_step"):
                self._push_object()

        def trip(self, code=None, joint=-1, detail=None):
            from .faults import FAULT_EXTERNAL
            base.trip(self, FAULT_EXTERNAL if code is None else code, joint, detail)
            sync_c(self, self._c_trip, self.fault)

        def reset(self):
            base.reset(self)
            sync_c(self, self._c_reset)

        # ------------------------------------------------------------ the step
        _c_steps = 0

        def step(self, t, now_ticks, counts, edge_ticks, prev_edge_ticks=None):
            """One control step in C; same arguments, returns and faults as the Python step."""
            if self.fault:
                self._zero_out()          # zeros, whatever the caller did to the lists
                return self._result
            sc = self._sc
            if not self._take_fast(sc.kb, t, now_ticks, counts, edge_ticks, prev_edge_ticks):
                # anything off the common path: the Python step's checks and faults
                taken = self._take_inputs(t, now_ticks, counts, edge_ticks, prev_edge_ticks)
                if taken is None:
                    return self._result
                t, now_ticks = taken
                sc.pack_k(sc.kb, 0, now_ticks, *self._counts, *self._edges, *self._prev_edges)
            # the reference (and the hold-the-first-pose default, from the first estimate)
            hold = self._hold_from_first
            if hold:
                est, kb = self.estimator._py, sc.kb
                q0 = [kb[1 + i] * est.angle_per_count[i] + est.offsets[i] for i in range(self.n)]
                traj = Constant(self._fk(q0))
            else:
                traj = self.trajectory
            X0, Xd0, Xdd0 = self.X0, self.Xd0, self.Xdd0
            try:
                traj.evaluate(t, X0, Xd0, Xdd0)
            except Exception as e:        # a broken trajectory: zero torque, as in Python
                return self._reference_raised(e)
            try:
                sc.pack_r(sc.rb, 0, t, *X0, *Xd0, *Xdd0)
            except (TypeError, ValueError, OverflowError, struct.error) as e:
                return self._reference_refused(e)
            obj_bad = False
            if self.mode == "error_zeroing" and not self._obj_const:
                obj_bad = self._step_object(t)
                if obj_bad is None:
                    return self._result
            code = self._c_step()
            self._c_steps += 1
            if code:
                return self._c_code(code, t, now_ticks, counts, edge_ticks, prev_edge_ticks)
            if obj_bad:
                self.trip(FAULT_REFERENCE_NONFINITE, -1,
                          "the object trajectory X1(t) returned a non-finite value")
                return self._result
            return finish_c_step(self, hold, traj, sc)

        _step_general = step

        # the step's outcomes other than a clean step (both paths)
        def _reference_raised(self, e):
            self._trip_text(FAULT_REFERENCE_NONFINITE, "reference trajectory failed",
                            f"trajectory.evaluate() raised {type(e).__name__}: "
                            f"{short_repr(str(e), 200)}")
            return self._result

        def _reference_refused(self, why):
            over = reference_overflow(self.X0, self.Xd0, self.Xdd0)  # an int no float holds
            if over:
                self.trip(FAULT_TORQUE_NONFINITE, -1, over)
            else:
                self.trip(FAULT_REFERENCE_NONFINITE, -1, "the reference is not a number")
            return self._result

        def _c_code(self, code, t, now_ticks, counts, edge_ticks, prev_edge_ticks):
            """The C step returned `code` (non-zero): a fault it latched (zero torque), or
            STEP_FAST_PATH_REFUSED (a range: the Python checks name it)."""
            if code == STEP_FAST_PATH_REFUSED:
                if self._take_inputs(t, now_ticks, counts, edge_ticks,
                                     prev_edge_ticks) is not None:
                    self.trip(FAULT_INPUT_RANGE, -1, "input out of range")
                return self._result
            st = self._read()[3]
            self.fault, self.fault_joint, self.fault_detail = code, st.fault_joint, ""
            tau, Fe = self.tau, self.Fe
            for i in range(self.n):
                tau[i] = 0.0
            Fe[0] = Fe[1] = Fe[2] = 0.0
            return self._result

        def _step_object(self, t):
            """The moving object of eq. 29 into C: False, True (non-finite: the fault
            after the step, as before) or None (its evaluate raised: latched)."""
            X1, Xd1, Xdd1 = self.X1, self.Xd1, self.Xdd1
            try:
                self.object_trajectory.evaluate(t, X1, Xd1, Xdd1)
            except Exception as e:
                self._trip_text(FAULT_REFERENCE_NONFINITE, "object trajectory failed",
                                f"object_trajectory.evaluate() raised {type(e).__name__}: "
                                f"{short_repr(str(e), 200)}")
                return None
            if all(x - x == 0.0 for x in (*X1, *Xd1, *Xdd1)):
                D3 = self._D3
                self._c_object(self._state, self._D9(*self.object_M), self._D9(*self.object_B),
                               self._D9(*self.object_K), D3(*X1), D3(*Xd1), D3(*Xdd1))
                return False
            return True

    CStepController.__name__ = CStepController.__qualname__ = "CStepController"
    return CStepController


_CLASS = []
#: space name -> its engine="c" class (runtime.cstep_pose registers "pose")
SPACE_ENGINE_CLASSES: dict = {}


def controller_class(arm, engine, space="cartesian"):
    """The class ImpedanceController(arm, engine=..., space=...) instantiates:
    CStepController for "c" (raises ModelLoadError, one line, when the arm has no usable
    library) and for "auto" where the library opens, ImpedanceController otherwise; in the
    pose space runtime.cstep_pose.CPoseController or runtime.pose.PoseController alike."""
    from .model import load_generated
    if engine not in ("auto", "c"):
        raise RuntimeConfigError(f"engine must be 'python', 'c' or 'auto', got {engine!r}")
    if not _CLASS:
        _CLASS.append(make_class(ImpedanceController))
    if space in ImpedanceController.SPACE_CLASSES:
        if space not in SPACE_ENGINE_CLASSES:
            raise RuntimeConfigError(f"engine={engine!r}: the generated C step has no {space!r} "
                                     "space; use engine='python'", CONFIG_CODES["space"])
        python, c = ImpedanceController.SPACE_CLASSES[space], SPACE_ENGINE_CLASSES[space]
    else:
        python, c = ImpedanceController, _CLASS[0]
    if engine == "auto":
        try:
            model = load_generated(arm) if isinstance(arm, (str, bytes)) or \
                hasattr(arm, "__fspath__") else arm
            lib, module, _ = library_of(model)
            if space == "pose" and not hasattr(lib, f"{module}_step_pose_packed"):
                return python
        except ModelLoadError:
            return python
    return c


ImpedanceController.ENGINE_CLASS = controller_class     # engine="c" / "auto"
