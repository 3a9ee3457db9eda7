"""ImpedanceController(arm, space="pose", engine="c"): the generated C pose step.

`CPoseController` is the engine="c" twin of runtime.pose.PoseController, as
runtime.cstep.CStepController is of the 3-D controller: PoseController's constructor runs
first (configuration, 6x6 gains, posture, trajectory: the same checks and errors), then
the C pose step (<arm>_step_pose in the arm's library, runtime/c/step_pose.c) is
initialised from it and runs every step: estimators, the wrench estimate, the posture
task, 6-D eq. 8, gain blending, saturation, rate limit and the fault latch.
tests/test_runtime_cpose.py holds it to the Python step to 1e-9.

What stays in Python per step: the input checks (runtime.controller._take_inputs), the
reference X0(t) and the hold-the-first-pose default; an exception of the trajectory latches
FAULT_TORQUE_NONFINITE as in the Python step, and a reference C cannot take as it is (a
rotation entry that is not a float, which the Python step refuses; a value ctypes does not
convert) gets the Python step's verdict. Faults C latches carry the Python step's
fault_detail (the reference's problem, "non-finite torque", ...). The unified strategy and eq. 29 are refused
by PoseController before C is reached. A user's later `posture.set_q_null(...)` is not
seen by C: use `set_q_null` of this class.
"""
from __future__ import annotations

import ctypes
import functools
import struct

from .cstep import (SPACE_ENGINE_CLASSES, EstimatesView, c_status_field, fill_config,
                    library_of, read_c_state, set_c_gains, structs, sync_c)
from .errors import ModelLoadError, RuntimeConfigError
from .cstep_call import (STEP_FAST_PATH_REFUSED, bind_step_call, finish_c_step, lib_fn,
                         reference_overflow, refresh_hot)
from .faults import FAULT_INPUT_RANGE, FAULT_REFERENCE_NONFINITE, FAULT_TORQUE_NONFINITE
from .pose import ConstantPose, PoseController, rotation_problem


class CPoseController(PoseController):
    """PoseController with its step in C (see the module docstring)."""

    engine = "c"
    _c_steps = 0

    def __init__(self, arm="tachi_dd3", *, engine="c", **kw):
        PoseController.__init__(self, arm, **kw)
        self._setup_c()

    # ---------------------------------------------------------------- set-up
    def _setup_c(self):
        lib, module, R = library_of(self.model)
        if not hasattr(lib, f"{module}_step_pose_packed"):
            raise ModelLoadError(f"arm {module!r}: its C library has no pose step (regenerate "
                                 "it with this version: python -m derive ...)")
        n = self.n
        Config, Status, _ = structs(n, R)
        for name, S in (("config", Config), ("status", Status)):
            size = lib_fn(lib, module, f"step_{name}_size", ctypes.c_size_t, [])()
            if size != ctypes.sizeof(S):
                raise ModelLoadError(f"{module}: the C step's {name} struct is {size} bytes, "
                                     f"runtime.cstep's layout {ctypes.sizeof(S)}")
        vp, DN, D12, D36 = ctypes.c_void_p, R * n, R * 12, R * 36
        self._R, self._D36, self._DN = R, D36, DN
        f = functools.partial(lib_fn, lib, module)
        self._state = ctypes.create_string_buffer(f("step_state_size", ctypes.c_size_t, [])())
        self._cfg, self._status = Config(), Status()
        f("step_config_default", None, [vp])(ctypes.byref(self._cfg))
        self._c_init = init = f("step_pose_init", ctypes.c_int,
                                [vp, vp, D36, D36, D36, vp, vp, vp, ctypes.c_int])
        self._c_set = f("step_pose_set_impedance", ctypes.c_int, [vp, D36, D36, D36])
        self._c_q_null = f("step_pose_set_q_null", ctypes.c_int, [vp, vp, ctypes.c_int])
        self._c_check_reference = f("step_pose_check_reference", ctypes.c_int, [D12])
        self._c_reset = f("step_reset", None, [vp])
        self._c_trip = f("step_pose_trip", None, [vp, ctypes.c_int])
        self._c_msg = f("step_config_message", ctypes.c_char_p, [ctypes.c_int])
        # the step as one foreign call with one pre-built argument (runtime.cstep_call)
        bind_step_call(self, lib, module, R, n, (12, 6, 6), 6, True)
        c = self._cfg
        fill_config(c, self)
        post = self.posture
        args = [None, None, None, 0]
        if post is not None:
            args[:2] = [DN(*post.K), DN(*post.B)]
            if post.q_null is not None:
                args[2:] = [DN(*post.q_null), n]
        rc = init(self._state, ctypes.byref(c), D36(*self.M), D36(*self.B), D36(*self.K),
                  *[ctypes.cast(a, vp) if a is not None else None for a in args[:3]], args[3])
        if rc:
            raise RuntimeConfigError("the C pose step refuses this configuration: "
                                     f"{self._c_msg(rc).decode()}", rc)
        if isinstance(self.trajectory, ConstantPose):
            rc = self._c_check_reference(D12(*self.trajectory.X))
            if rc:
                raise RuntimeConfigError(f"X_hold: {self._c_msg(rc).decode()}", rc)
        self.estimator = EstimatesView(self, self.estimator)
        self._read_token = -1
        self._refresh_hot()

    def _refresh_hot(self):
        refresh_hot(self, not self._hold_from_first)

    # ---------------------------------------------------------------- read-outs
    _read = read_c_state

    saturated = c_status_field("saturated")
    rate_limited = c_status_field("rate_limited")
    _py_steps = 0                  # steps that latched their fault before reaching C

    @property
    def steps(self):
        """Steps since init, as the Python step counts them (C's, plus those that ended in
        Python: an input or reference fault)."""
        return (self._read()[3].steps if hasattr(self, "_c_step") else 0) + self._py_steps

    @steps.setter
    def steps(self, v):
        pass

    @property
    def fe_status(self):
        """[damped (0/1), manipulability] of the last wrench estimate (C state)."""
        if not hasattr(self, "_c_step"):
            return [0.0, 0.0]
        st = self._read()[3]
        return [float(st.damped), st.manipulability]

    @fe_status.setter
    def fe_status(self, v):
        pass

    # ---------------------------------------------------------------- configuration
    def set_impedance(self, M=None, B=None, K=None):
        PoseController.set_impedance(self, M, B, K)
        set_c_gains(self, self._D36)

    def set_q_null(self, q_null):
        """A new posture (rad, one per joint) for the null-space task, in Python and C."""
        if self.posture is None:
            raise RuntimeConfigError("no null-space posture task on this controller "
                                     "(nullspace=False, or 6 joints)")
        self.posture.set_q_null(q_null)
        rc = self._c_q_null(self._state, self._DN(*self.posture.q_null), self.n)
        if rc:   # pragma: no cover - the Python check above refuses first
            raise RuntimeConfigError(f"q_null: {self._c_msg(rc).decode()}", rc)

    def trip(self, code=None, joint=-1, detail=None):
        PoseController.trip(self, code, joint, detail)
        sync_c(self, self._c_trip, self.fault)

    def reset(self):
        PoseController.reset(self)
        sync_c(self, self._c_reset)

    # ---------------------------------------------------------------- the step
    def _python_reference_fault(self, X0, Xd0, Xdd0, why_not):
        """The Python step's verdict on a reference C cannot take as it is (why_not: the
        conversion's exception, or None); latches its fault."""
        try:
            if not all(x - x == 0.0 for x in X0 + Xd0 + Xdd0) or rotation_problem(X0[3:]):
                why = rotation_problem(X0[3:]) or "a non-finite value"
                self.trip(FAULT_REFERENCE_NONFINITE, -1, f"pose reference: the orientation {why}")
                return
        except Exception as e:          # as PoseController.step: the exception's fault
            why_not = e
        # accepted by the Python step's checks, not by its arithmetic (a huge int)
        self.trip(FAULT_TORQUE_NONFINITE, -1, reference_overflow(X0, Xd0, Xdd0)
                  or f"{type(why_not).__name__}: {why_not}")

    def _c_fault_detail(self, code, joint, X0):
        """The Python step's fault_detail of a fault C latched."""
        if code == FAULT_REFERENCE_NONFINITE:
            return f"pose reference: the orientation {rotation_problem(X0[3:]) or 'a non-finite value'}"
        if code == FAULT_TORQUE_NONFINITE:
            return "non-finite torque" if joint >= 0 else "non-finite wrench estimate"
        return ""

    def _latch_input_fault(self, code, joint, detail):
        """As PoseController._step: the fault with its detail (no range text); used by the
        input checks' slow path (_inputs_checked)."""
        self.trip(code, joint, detail)

    def step(self, t, now_ticks, counts, edge_ticks, prev_edge_ticks=None):
        """One control step in C; same arguments, returns and faults as the Python step."""
        if self.fault:
            self._zero_out()
            return self._result
        n = self.n
        sc = self._sc
        if not self._take_fast(sc.kb, t, now_ticks, counts, edge_ticks, prev_edge_ticks):
            # anything off the common path: the Python pose step's checks and faults
            taken = self._inputs_checked(t, now_ticks, counts, edge_ticks, prev_edge_ticks)
            if taken is None:
                self._py_steps += 1
                return self._result
            t, now_ticks = taken
            sc.pack_k(sc.kb, 0, now_ticks, *self._counts, *self._edges, *self._prev_edges)
        hold = self._hold_from_first
        X0, Xd0, Xdd0 = self.X0, self.Xd0, self.Xdd0
        try:
            if hold:
                est = self.estimator._py
                kb = sc.kb
                traj = ConstantPose(self._fk([kb[1 + i] * est.angle_per_count[i] + est.offsets[i]
                                              for i in range(n)]))
            else:
                traj = self.trajectory
            traj.evaluate(t, X0, Xd0, Xdd0)
        except Exception as e:          # a fault, never an exception out of step()
            return self._reference_raised(e)
        try:
            sc.pack_r(sc.rb, 0, t, *X0, *Xd0, *Xdd0)
            bad = None if all(type(x) is float for x in X0[3:]) else True
        except (TypeError, ValueError, OverflowError, struct.error) as e:
            bad = e
        if bad is not None:
            return self._reference_refused(bad)
        code = self._c_step()
        self._c_steps += 1
        if code:
            return self._c_code(code, t, now_ticks, counts, edge_ticks, prev_edge_ticks)
        return finish_c_step(self, hold, traj, sc)

    _step_general = step

    # the step's outcomes other than a clean step (both paths)
    def _reference_raised(self, e):
        self.trip(FAULT_TORQUE_NONFINITE, -1, f"{type(e).__name__}: {e}")
        self._py_steps += 1
        return self._result

    def _reference_refused(self, why_not):
        self._python_reference_fault(self.X0, self.Xd0, self.Xdd0, why_not)
        self._py_steps += 1
        return self._result

    def _c_code(self, code, t, now_ticks, counts, edge_ticks, prev_edge_ticks):
        """The C step returned `code` (non-zero): STEP_FAST_PATH_REFUSED (a range: the
        Python checks name it) or a fault it latched (zero torque)."""
        if code == STEP_FAST_PATH_REFUSED:
            if self._inputs_checked(t, now_ticks, counts, edge_ticks,
                                    prev_edge_ticks) is not None:
                self.trip(FAULT_INPUT_RANGE, -1, "input out of range")
            self._py_steps += 1
            return self._result
        st = self._read()[3]
        self.fault, self.fault_joint = code, st.fault_joint
        self.fault_detail = self._c_fault_detail(code, st.fault_joint, self.X0)
        self._fault_text = None
        self._applied = False
        self._zero_out()
        return self._result


SPACE_ENGINE_CLASSES["pose"] = CPoseController
