"""Render the C99 control step from templates/runtime/step.{h,c}.j2 (build time only).

    from runtime.cstep import render_step
    header, source = render_step("generated/tachi_dd3")      # or an arm name
    # -> tachi_dd3_step.h, tachi_dd3_step.c; compile with tachi_dd3.c and -lm

`render_step_from_meta(...)` takes the metadata directly (what derive/generate.py has in
memory before anything is written), so the generator can emit the step next to the model.

This module is not part of the control path: it imports jinja2 lazily, inside the render
function. `compile_shared()` and `CStep` (ctypes) are helpers for tests and benchmarks.
"""
from __future__ import annotations

import ctypes
import os
import shutil
import subprocess

from .errors import RuntimeConfigError
from . import errors as _errors
from . import faults as _faults
from .model import ROOT, load_generated, resolve_module_path

# the templates ship as package data of derive (build time only; see derive.generate)
TEMPLATES = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                         "derive", "templates", "runtime")
C_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror"]

# ----------------------------------------------------------------------------- field tables
# One table per struct shared with the caller: the template writes the C struct from it and
# step_config_struct() / step_status_struct() build the ctypes layout from it, so the two
# cannot drift apart. (name, C type, per joint, comment); config defaults come from
# runtime.errors.CONFIG_DEFAULTS (the Python keyword defaults).
CONFIG_FIELDS = (
    ("period", "double", False, "s, control period (paper: 0.0035)"),
    ("f_clock", "double", False, "Hz, edge time-stamp clock (1e6)"),
    ("velocity_cutoff", "double", False, "Hz, 0 < fc < 1/(2 period)"),
    ("accel_cutoff", "double", False, "Hz, 0 < fc < 1/(2 period)"),
    ("decay_tau", "double", False, "s, decay of an overdue pulse-interval estimate"),
    ("max_speed", "double", False, "rad/s, larger count jumps are faults"),
    ("torque_rate_limit", "double", False, "N*m/s, > 0; HUGE_VAL (inf) = no limit"),
    ("blend_time", "double", False, "s, gain blending; 0 = immediate"),
    ("torque_limits", "double", True, "N*m, finite, > 0"),
    ("offsets", "double", True, "rad, q = count * angle_per_count + offset"),
    ("counts_per_rev", "long long", True, "encoder counts per revolution, 1 .. 2^53"),
    ("method", "int", False, "METHOD_PULSE_INTERVAL or METHOD_DIFFERENCE"),
    ("space", "int", False, "SPACE_*"),
    ("accel_feedback", "int", False, "0: the qdd term of eq. 8 is omitted"),
    ("allow_self_motion", "int", False, "more than 3 joints: 1 accepts accel_feedback"),
)

# (name, C type, expression in <arm>_step_get over the state s, comment)
STATUS_FIELDS = (
    ("fault", "int", "s->fault", "latched fault code (FAULT_*), 0 = none"),
    ("fault_joint", "int", "s->fault_joint", "joint of a per-joint fault, else -1"),
    ("damped", "int", "s->fe_status[0] != 0.0", "1: the force estimate's damping is active"),
    ("manipulability", "double", "s->fe_status[1]", "w of the force estimate (units of det J)"),
    ("saturated", "unsigned long long", "s->saturated", "bit i: joint i at its torque limit"),
    ("rate_limited", "unsigned long long", "s->rate_limited", "bit i: joint i rate limited"),
    ("steps", "long long", "s->steps", "steps since init"),
)

_CTYPES = {"double": ctypes.c_double, "long long": ctypes.c_longlong, "int": ctypes.c_int,
           "unsigned long long": ctypes.c_ulonglong}
C_RULE_KINDS = ("period", "finite_positive", "finite_nonnegative", "cutoff", "counts",
                "max_speed", "rate", "limits", "offsets", "method", "space", "self_motion",
                "positive_definite", "positive_semidefinite")


def _fault_list():
    return [(k, v) for k, v in vars(_faults).items() if k.startswith("FAULT_") and isinstance(v, int)]


def _c_string(text):
    return text.replace("\\", "\\\\").replace('"', '\\"')


def _c_literal(ctype, value):
    if ctype == "double":
        return repr(float(value))
    if ctype == "long long":
        return f"{int(value)}LL"
    return str(int(value))


def _render_context(module, n, torque_limits, counts_per_rev, task_spaces, provenance):
    PREFIX = module.upper()
    d = _errors.CONFIG_DEFAULTS
    defaults = dict(d, method=0 if d["method"] == "pulse_interval" else 1,
                    accel_feedback=int(d["accel_feedback"]),
                    allow_self_motion=int(d["allow_self_motion"]), space=0)
    per_joint_default = {"torque_limits": "default_limits[i]", "offsets": "0.0",
                         "counts_per_rev": "default_counts[i]"}
    config_fields = []
    for name, ctype, per_joint, comment in CONFIG_FIELDS:
        decl = f"{ctype} {name}[{n}];" if per_joint else f"{ctype} {name};"
        default = per_joint_default[name] if per_joint else _c_literal(ctype, defaults[name])
        config_fields.append({"name": name, "ctype": ctype, "per_joint": per_joint,
                              "decl": decl.ljust(27) + " ",
                              "comment": comment, "default": default})
    status_fields = [{"name": name, "ctype": ctype, "expr": expr, "comment": comment,
                      "decl": f"{ctype} {name};".ljust(27) + " "}
                     for name, ctype, expr, comment in STATUS_FIELDS]
    rules = []
    for code, name, kind, rule in _errors.CONFIG_RULES:
        if kind not in C_RULE_KINDS:
            raise RuntimeConfigError(f"configuration rule {name}: kind {kind!r} has no C check")
        rules.append({"code": code, "name": name, "kind": kind, "rule": rule,
                      "macro": f"{PREFIX}_CONFIG_{name.upper()}",
                      "message": _c_string(_errors.config_rule_message(code))})
    gain_names = {r[1] for r in _errors.GAIN_RULES}
    return {"module": module, "prefix": module, "PREFIX": PREFIX, "n": int(n),
            "guard": f"{PREFIX}_STEP_H",
            "torque_limits": [repr(float(x)) for x in torque_limits],
            "counts_per_rev": [f"{int(c)}LL" for c in counts_per_rev],
            "spaces": list(task_spaces), "faults": _fault_list(),
            "fault_messages": [(k, v, _c_string(_faults.fault_message(v))) for k, v in _fault_list()],
            "config_fields": config_fields, "status_fields": status_fields, "rules": rules,
            "config_rules": [r for r in rules if r["name"] not in gain_names],
            "gain_rules": [r for r in rules if r["name"] in gain_names],
            "input_limit": f"{_faults.INPUT_LIMIT}LL",
            "period_min": repr(float(_errors.PERIOD_MIN)),
            "counts_max": f"{int(_errors.COUNTS_PER_REV_MAX)}LL",
            "max_jump": repr(float(_errors.MAX_JUMP_COUNTS)),
            "psd_tolerance": repr(float(_errors.PSD_TOLERANCE)),
            "provenance": provenance}


def render_step_from_meta(module, n_joints, torque_limits, counts_per_rev, task_spaces,
                          provenance=None):
    """(header, source) of <module>_step.h / .c for the given generated-module metadata.

    provenance: optional dict with generator, version, arm_file, sha256 and ops (function
    name -> op count of the generated model), written into the file headers."""
    try:
        import jinja2
    except ImportError:  # pragma: no cover - jinja2 is a build dependency
        raise RuntimeConfigError("rendering the C step needs jinja2 (pip install jinja2)") from None
    if any(c is None for c in counts_per_rev):
        raise RuntimeConfigError(f"{module}: every joint needs encoder_counts_per_rev for the C step")
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(TEMPLATES), undefined=jinja2.StrictUndefined,
                             keep_trailing_newline=True, autoescape=False)
    ctx = _render_context(module, n_joints, torque_limits, counts_per_rev, task_spaces, provenance)
    return (env.get_template("step.h.j2").render(**ctx), env.get_template("step.c.j2").render(**ctx))


def render_step(arm_module_dir):
    """(header, source) for a generated arm (name, directory or .py path)."""
    mod = load_generated(arm_module_dir)
    name = os.path.splitext(os.path.basename(resolve_module_path(arm_module_dir)))[0]
    return render_step_from_meta(name, mod.N_JOINTS, mod.TORQUE_LIMITS, mod.ENCODER_COUNTS_PER_REV,
                                 mod.TASK_SPACES)


def write_step(arm_module_dir, out_dir):
    """Render and write <module>_step.h/.c into out_dir (plus a copy of the model C files).
    Returns the paths of (header, source)."""
    path = resolve_module_path(arm_module_dir)
    gen_dir = os.path.dirname(path)
    name = os.path.splitext(os.path.basename(path))[0]
    h, c = render_step(path)
    os.makedirs(out_dir, exist_ok=True)
    for ext in (".h", ".c"):
        src = os.path.join(gen_dir, name + ext)
        if os.path.abspath(src) != os.path.abspath(os.path.join(out_dir, name + ext)):
            shutil.copyfile(src, os.path.join(out_dir, name + ext))
    hp, cp = os.path.join(out_dir, f"{name}_step.h"), os.path.join(out_dir, f"{name}_step.c")
    with open(hp, "w") as f:
        f.write(h)
    with open(cp, "w") as f:
        f.write(c)
    return hp, cp


def compile_shared(arm_module_dir, out_dir, opt="-O2", cc=None):
    """Write the step and compile it with the model into out_dir/lib<module>_step.so
    (warnings are errors). Raises RuntimeError with the compiler's message."""
    hp, cp = write_step(arm_module_dir, out_dir)
    name = os.path.basename(cp)[:-len("_step.c")]
    cc = cc or os.environ.get("CC", "gcc")
    so = os.path.join(out_dir, f"lib{name}_step.so")
    cmd = [cc, *C_FLAGS, opt, "-fPIC", "-shared", "-o", so, cp, os.path.join(out_dir, name + ".c"), "-lm"]
    r = subprocess.run(cmd, cwd=out_dir, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"C step does not compile cleanly ({' '.join(cmd)}):\n{r.stderr}")
    return so


# ----------------------------------------------------------------------------- ctypes binding
_CONFIGS = {}


def step_config_struct(n):
    """The ctypes layout of <module>_step_config for an n-joint arm (from CONFIG_FIELDS)."""
    if n not in _CONFIGS:
        _CONFIGS[n] = type(f"StepConfig{n}", (ctypes.Structure,), {"_fields_": [
            (name, _CTYPES[ctype] * n if per_joint else _CTYPES[ctype])
            for name, ctype, per_joint, _ in CONFIG_FIELDS]})
    return _CONFIGS[n]


class StepStatus(ctypes.Structure):
    """The ctypes layout of <module>_step_status (from STATUS_FIELDS)."""
    _fields_ = [(name, _CTYPES[ctype]) for name, ctype, _, _ in STATUS_FIELDS]

    def as_dict(self):
        return {name: getattr(self, name) for name, *_ in STATUS_FIELDS}


StepConfig = step_config_struct(3)


class CStep:
    """ctypes wrapper around a compiled <module>_step library (tests and benchmarks)."""

    def __init__(self, so_path, module, spaces=("cartesian", "cylindrical"), n=3):
        lib = ctypes.CDLL(so_path)
        self.lib, self.p, self.n = lib, module, n
        N = n
        self.spaces = tuple(spaces)
        f = lambda name: getattr(lib, f"{module}_{name}")
        for name in ("step_config_size", "step_state_size", "step_status_size"):
            f(name).restype = ctypes.c_size_t
        Config = step_config_struct(n)
        if f("step_config_size")() != ctypes.sizeof(Config):
            raise RuntimeError("C step config layout does not match runtime.cstep.CONFIG_FIELDS")
        if f("step_status_size")() != ctypes.sizeof(StepStatus):
            raise RuntimeError("C step status layout does not match runtime.cstep.STATUS_FIELDS")
        self.state = ctypes.create_string_buffer(f("step_state_size")())
        self.cfg = Config()
        f("step_config_default")(ctypes.byref(self.cfg))
        D3, D9, L3 = ctypes.c_double * 3, ctypes.c_double * 9, ctypes.c_longlong * N
        DN = ctypes.c_double * N
        self.D3, self.D9, self.L3 = D3, D9, L3
        self._step = f("step")
        self._step.restype = ctypes.c_int
        self._step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_longlong, L3, L3, D3, D3, D3, DN, D3]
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
        self.counts, self.edges = L3(), L3()
        self.X0, self.Xd0, self.Xdd0 = D3(), D3(), D3()
        self.q, self.qd, self.qdd, self.status = DN(), DN(), DN(), StepStatus()

    def config_message(self, code):
        return self._config_message(code).decode()

    def fault_message(self, code):
        return self._fault_message(code).decode()

    def default_config(self):
        c = step_config_struct(self.n)()
        getattr(self.lib, f"{self.p}_step_config_default")(ctypes.byref(c))
        return c

    def init(self, cfg, M, B, K):
        """<module>_step_init with a config struct: the return code (0 = valid)."""
        return self._init(self.state, ctypes.byref(cfg), self.D9(*M), self.D9(*B), self.D9(*K))

    def configure(self, M, B, K, space="cartesian", method="pulse_interval", **kw):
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
            method = {"pulse_interval": 0, "difference": 1}.get(method, -1)
        c.space, c.method = space, method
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

    def step(self, t, now, counts, edges, X0, Xd0, Xdd0):
        for i in range(self.n):
            self.counts[i] = counts[i]
            self.edges[i] = edges[i]
        for i in range(3):
            self.X0[i], self.Xd0[i], self.Xdd0[i] = X0[i], Xd0[i], Xdd0[i]
        code = self._step(self.state, t, now, self.counts, self.edges, self.X0, self.Xd0, self.Xdd0,
                          self.tau, self.Fe)
        return code, list(self.tau), list(self.Fe)

    def estimates(self):
        """(q, qd, qdd, status): lists and a StepStatus with named fields."""
        self._get(self.state, self.q, self.qd, self.qdd, ctypes.byref(self.status))
        st = StepStatus()
        ctypes.memmove(ctypes.byref(st), ctypes.byref(self.status), ctypes.sizeof(StepStatus))
        return list(self.q), list(self.qd), list(self.qdd), st
