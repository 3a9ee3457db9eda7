"""Test and benchmark support for the generated C control step (not part of the product).

    from cstep_binding import CStep, compile_shared
    so = compile_shared("tachi_dd3", tmp_dir)          # or a generated/<arm> directory
    c = CStep(so, "tachi_dd3")

`write_step` copies <arm>.h/.c and <arm>_step.h/.c of a generated arm into a folder,
`compile_shared` builds them into lib<arm>_step.so with the project's one set of warning
flags (derive.backends.cflags), and `CStep` drives it through ctypes, with the struct
layouts built from derive.backends.cstep's field tables. The scalar type (double or
float) is read from the arm's manifest.json (options.c_scalar).
"""
from __future__ import annotations

import ctypes
import json
import os
import shutil
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from derive.backends.cflags import C_FLAGS, C_FLOAT_FLAGS  # noqa: E402
from derive.backends.cstep import CONFIG_FIELDS, STATUS_FIELDS  # noqa: E402,F401
from runtime.errors import RuntimeConfigError  # noqa: E402
from runtime.model import resolve_module_path  # noqa: E402

import gencache  # noqa: E402  (tests/gencache.py; uncached outside the test session)

_CTYPES = {"long long": ctypes.c_longlong, "int": ctypes.c_int,
           "unsigned long long": ctypes.c_ulonglong}


def generated_dir(arm_module_dir):
    """(directory, module name) of a generated arm given by name, directory or .py path."""
    path = resolve_module_path(arm_module_dir)
    return os.path.dirname(path), os.path.splitext(os.path.basename(path))[0]


def manifest(arm_module_dir) -> dict:
    d, _ = generated_dir(arm_module_dir)
    with open(os.path.join(d, "manifest.json")) as fh:
        return json.load(fh)


def c_scalar(arm_module_dir) -> str:
    """The C scalar type of a generated arm ("double" unless generated with --c-scalar)."""
    return manifest(arm_module_dir).get("options", {}).get("c_scalar", "double")


def step_sources(arm_module_dir):
    """(header, source) text of a generated arm's <arm>_step.h / <arm>_step.c."""
    gen_dir, name = generated_dir(arm_module_dir)
    with open(os.path.join(gen_dir, f"{name}_step.h")) as h, \
            open(os.path.join(gen_dir, f"{name}_step.c")) as c:
        return h.read(), c.read()


def write_step(arm_module_dir, out_dir):
    """Copy the generated model and step C files of an arm into out_dir. Returns the paths
    of (<arm>_step.h, <arm>_step.c)."""
    gen_dir, name = generated_dir(arm_module_dir)
    os.makedirs(out_dir, exist_ok=True)
    for fn in (f"{name}.h", f"{name}.c", f"{name}_step.h", f"{name}_step.c"):
        src, dst = os.path.join(gen_dir, fn), os.path.join(out_dir, fn)
        if not os.path.isfile(src):
            raise FileNotFoundError(f"{src}: missing (regenerate with `make derive`; an arm "
                                    "needs encoder_counts_per_rev on every joint for a C step)")
        if os.path.abspath(src) != os.path.abspath(dst):
            shutil.copyfile(src, dst)
    return os.path.join(out_dir, f"{name}_step.h"), os.path.join(out_dir, f"{name}_step.c")


def compile_shared(arm_module_dir, out_dir, opt="-O2", cc=None):
    """Copy the step and the model into out_dir and compile them into
    out_dir/lib<module>_step.so (warnings are errors; a float build also with
    -Wdouble-promotion), once per test run for the same bytes and flags (tests/gencache.py).
    Raises RuntimeError with the compiler's message."""
    hp, cp = write_step(arm_module_dir, out_dir)
    name = os.path.basename(cp)[:-len("_step.c")]
    flags = C_FLAGS + (C_FLOAT_FLAGS if c_scalar(arm_module_dir) == "float" else [])
    cc = cc or os.environ.get("CC", "gcc")
    so = os.path.join(out_dir, f"lib{name}_step.so")
    cmd = [cc, *flags, opt, "-fPIC", "-shared", "-o", so, cp,
           os.path.join(out_dir, name + ".c"), "-lm"]
    inputs = [os.path.join(out_dir, f) for f in (f"{name}.h", f"{name}.c", f"{name}_step.h",
                                                  f"{name}_step.c")]
    r = gencache.compile_so(cmd, inputs, so, cwd=out_dir)      # once per run per bytes+flags
    if r.returncode != 0:
        raise RuntimeError(f"C step does not compile cleanly ({' '.join(cmd)}):\n{r.stderr}")
    return so


# ----------------------------------------------------------------------------- ctypes binding
_CONFIGS = {}


def _ct(ctype, scalar):
    return (ctypes.c_float if scalar == "float" else ctypes.c_double) if ctype == "real" \
        else _CTYPES[ctype]


def step_config_struct(n, scalar="double"):
    """The ctypes layout of <module>_step_config for an n-joint arm (from CONFIG_FIELDS)."""
    if (n, scalar) not in _CONFIGS:
        _CONFIGS[n, scalar] = type(f"StepConfig{n}{scalar}", (ctypes.Structure,), {"_fields_": [
            (name, _ct(ctype, scalar) * n if per_joint else _ct(ctype, scalar))
            for name, ctype, per_joint, _ in CONFIG_FIELDS]})
    return _CONFIGS[n, scalar]


class _StatusBase(ctypes.Structure):
    def as_dict(self):
        return {name: getattr(self, name) for name, *_ in STATUS_FIELDS}


_STATUS = {}


def step_status_struct(scalar="double"):
    """The ctypes layout of <module>_step_status (from STATUS_FIELDS)."""
    if scalar not in _STATUS:
        _STATUS[scalar] = type(f"StepStatus{scalar}", (_StatusBase,), {"_fields_": [
            (name, _ct(ctype, scalar)) for name, ctype, _, _ in STATUS_FIELDS]})
    return _STATUS[scalar]


StepStatus = step_status_struct("double")
StepConfig = step_config_struct(3)


class CStep:
    """ctypes wrapper around a compiled <module>_step library (tests and benchmarks)."""

    def __init__(self, so_path, module, spaces=("cartesian", "cylindrical"), n=3,
                 scalar="double"):
        lib = ctypes.CDLL(so_path)
        self.lib, self.p, self.n, self.scalar = lib, module, n, scalar
        N = n
        self.spaces = tuple(spaces)
        R = ctypes.c_float if scalar == "float" else ctypes.c_double
        StepStatus = step_status_struct(scalar)
        self.Status = StepStatus
        f = lambda name: getattr(lib, f"{module}_{name}")
        for name in ("step_config_size", "step_state_size", "step_status_size"):
            f(name).restype = ctypes.c_size_t
        Config = step_config_struct(n, scalar)
        if f("step_config_size")() != ctypes.sizeof(Config):
            raise RuntimeError("C step config layout does not match "
                               "derive.backends.cstep.CONFIG_FIELDS")
        if f("step_status_size")() != ctypes.sizeof(StepStatus):
            raise RuntimeError("C step status layout does not match "
                               "derive.backends.cstep.STATUS_FIELDS")
        self.state = ctypes.create_string_buffer(f("step_state_size")())
        self.cfg = Config()
        f("step_config_default")(ctypes.byref(self.cfg))
        D3, D9, L3 = R * 3, R * 9, ctypes.c_longlong * N
        DN = R * N
        self.D3, self.D9, self.L3 = D3, D9, L3
        self._step = f("step")
        self._step.restype = ctypes.c_int
        self._step.argtypes = [ctypes.c_void_p, R, ctypes.c_longlong, L3, L3, ctypes.c_void_p,
                               D3, D3, D3, DN, D3]
        self._set_object = f("step_set_object")
        self._set_object.restype = ctypes.c_int
        self._contact = f("step_contact")
        self._contact.restype = ctypes.c_int
        self._contact.argtypes = [ctypes.c_void_p, ctypes.c_int]
        self._init = f("step_init")
        self._init.restype = ctypes.c_int
        self._set = f("step_set_impedance")
        self._set.restype = ctypes.c_int
        self._reset = f("step_reset")
        self._trip = f("step_trip")
        self._trip.argtypes = [ctypes.c_void_p, ctypes.c_int]
        self._get = f("step_get")
        for name in ("step_config_message", "step_fault_message"):
            f(name).restype = ctypes.c_char_p
            f(name).argtypes = [ctypes.c_int]
        self._config_message = f("step_config_message")
        self._fault_message = f("step_fault_message")
        self.tau, self.Fe = DN(), D3()
        self.counts, self.edges, self.prev_edges = L3(), L3(), L3()
        self.X0, self.Xd0, self.Xdd0 = D3(), D3(), D3()
        self.q, self.qd, self.qdd, self.status = DN(), DN(), DN(), StepStatus()

    def config_message(self, code):
        return self._config_message(code).decode()

    def fault_message(self, code):
        return self._fault_message(code).decode()

    def default_config(self):
        c = step_config_struct(self.n, self.scalar)()
        getattr(self.lib, f"{self.p}_step_config_default")(ctypes.byref(c))
        return c

    def init(self, cfg, M, B, K):
        """<module>_step_init with a config struct: the return code (0 = valid)."""
        return self._init(self.state, ctypes.byref(cfg), self.D9(*M), self.D9(*B), self.D9(*K))

    def configure(self, M, B, K, space="cartesian", method="pulse_interval", mode="impedance",
                  **kw):
        """Set the config from keyword values (Python names and units; torque_rate_limit
        None = inf) and init; raises RuntimeConfigError(code) with the C step's message."""
        c = self.cfg
        getattr(self.lib, f"{self.p}_step_config_default")(ctypes.byref(c))
        for k, v in kw.items():
            if k in ("torque_limits", "offsets", "counts_per_rev"):
                arr = getattr(c, k)
                for i, x in enumerate(v):
                    arr[i] = x
            elif k == "torque_rate_limit" and v is None:
                c.torque_rate_limit = float("inf")
            else:
                setattr(c, k, v)
        if isinstance(space, str):
            space = self.spaces.index(space) if space in self.spaces else -1
        if isinstance(method, str):
            method = {"pulse_interval": 0, "difference": 1, "single_interval": 2}.get(method, -1)
        if isinstance(mode, str):
            mode = {"impedance": 0, "error_zeroing": 1}.get(mode, -1)
        c.space, c.method, c.mode = space, method, mode
        rc = self.init(c, M, B, K)
        if rc != 0:
            raise RuntimeConfigError(f"invalid C step configuration: {self.config_message(rc)}", rc)

    def set_impedance(self, M, B, K):
        """<module>_step_set_impedance; raises RuntimeConfigError(code) when it refuses."""
        rc = self._set(self.state, self.D9(*M), self.D9(*B), self.D9(*K))
        if rc != 0:
            raise RuntimeConfigError(f"invalid gains: {self.config_message(rc)}", rc)

    def reset(self):
        self._reset(self.state)

    def trip(self, code):
        self._trip(self.state, code)

    def set_object(self, Mo, Bo, Ko, X1, Xd1=(0.0, 0.0, 0.0), Xdd1=(0.0, 0.0, 0.0)):
        """<module>_step_set_object (eq. 29); raises RuntimeConfigError when it refuses."""
        rc = self._set_object(self.state, self.D9(*Mo), self.D9(*Bo), self.D9(*Ko), self.D3(*X1),
                              self.D3(*Xd1), self.D3(*Xdd1))
        if rc != 0:
            raise RuntimeConfigError(f"invalid object: {self.config_message(rc)}", rc)

    def set_unified(self, **settings):
        """<module>_step_set_unified with runtime.unified's names (compute_delay None = one
        period); returns the C return code (0 ok, 1 invalid settings, 2 non-diagonal)."""
        R = self.D3._type_
        class U(ctypes.Structure):
            _fields_ = [("window", R), ("forgetting", R), ("confidence", R),
                        ("min_samples", ctypes.c_int), ("retune_change", R), ("B_min", R),
                        ("compute_delay", R), ("phase_margin", R), ("prior_sd", R * 4)]
        u = U()
        getattr(self.lib, f"{self.p}_step_unified_default")(ctypes.byref(u))
        for k, v in settings.items():
            if k == "prior_sd":
                for i, x in enumerate(v):
                    u.prior_sd[i] = x
            elif k == "compute_delay" and v is None:
                u.compute_delay = -1.0
            else:
                setattr(u, k, v)
        self._unified = u
        return getattr(self.lib, f"{self.p}_step_set_unified")(self.state, ctypes.byref(u))

    def object_estimate(self, i):
        """(theta[4], (k_rel_sd, b_rel_sd), retuned) of task axis i."""
        R = self.D3._type_
        th, sd = (R * 4)(), (R * 2)()
        f = getattr(self.lib, f"{self.p}_step_object")
        f.restype = ctypes.c_int
        r = f(self.state, i, th, sd)
        return list(th), list(sd), r

    def contact(self):
        """The contact detector's state per task axis (list of 3 ints)."""
        return [self._contact(self.state, i) for i in range(3)]

    def step(self, t, now, counts, edges, X0, Xd0, Xdd0, prev_edges=None):
        for i in range(self.n):
            self.counts[i] = counts[i]
            self.edges[i] = edges[i]
            if prev_edges is not None:
                self.prev_edges[i] = prev_edges[i]
        for i in range(3):
            self.X0[i], self.Xd0[i], self.Xdd0[i] = X0[i], Xd0[i], Xdd0[i]
        pe = ctypes.cast(self.prev_edges, ctypes.c_void_p) if prev_edges is not None else None
        code = self._step(self.state, t, now, self.counts, self.edges, pe, self.X0, self.Xd0,
                          self.Xdd0, self.tau, self.Fe)
        return code, list(self.tau), list(self.Fe)

    def estimates(self):
        """(q, qd, qdd, status): lists and a StepStatus with named fields."""
        self._get(self.state, self.q, self.qd, self.qdd, ctypes.byref(self.status))
        st = self.Status()
        ctypes.memmove(ctypes.byref(st), ctypes.byref(self.status), ctypes.sizeof(st))
        return list(self.q), list(self.qd), list(self.qdd), st
