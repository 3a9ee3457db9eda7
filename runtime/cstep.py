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
from . import faults as _faults
from .model import ROOT, load_generated, resolve_module_path

TEMPLATES = os.path.join(ROOT, "templates", "runtime")
C_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror"]


def _fault_list():
    return [(k, v) for k, v in vars(_faults).items() if k.startswith("FAULT_") and isinstance(v, int)]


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
    ctx = {"module": module, "prefix": module, "PREFIX": module.upper(), "n": int(n_joints),
           "guard": f"{module.upper()}_STEP_H",
           "torque_limits": [repr(float(x)) for x in torque_limits],
           "counts_per_rev": [f"{int(c)}LL" for c in counts_per_rev],
           "spaces": list(task_spaces), "faults": _fault_list(),
           "provenance": provenance}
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
    """The ctypes layout of <module>_step_config for an n-joint arm."""
    if n not in _CONFIGS:
        _CONFIGS[n] = type(f"StepConfig{n}", (ctypes.Structure,), {"_fields_": [
            ("period", ctypes.c_double), ("f_clock", ctypes.c_double),
            ("velocity_cutoff", ctypes.c_double), ("accel_cutoff", ctypes.c_double),
            ("decay_tau", ctypes.c_double), ("max_speed", ctypes.c_double),
            ("torque_rate_limit", ctypes.c_double), ("blend_time", ctypes.c_double),
            ("torque_limits", ctypes.c_double * n), ("offsets", ctypes.c_double * n),
            ("counts_per_rev", ctypes.c_longlong * n), ("method", ctypes.c_int),
            ("space", ctypes.c_int), ("accel_feedback", ctypes.c_int)]})
    return _CONFIGS[n]


StepConfig = step_config_struct(3)


class CStep:
    """ctypes wrapper around a compiled <module>_step library (tests and benchmarks)."""

    def __init__(self, so_path, module, spaces=("cartesian", "cylindrical"), n=3):
        lib = ctypes.CDLL(so_path)
        self.lib, self.p, self.n = lib, module, n
        N = n
        self.spaces = tuple(spaces)
        f = lambda name: getattr(lib, f"{module}_{name}")
        f("step_config_size").restype = ctypes.c_size_t
        f("step_state_size").restype = ctypes.c_size_t
        Config = step_config_struct(n)
        if f("step_config_size")() != ctypes.sizeof(Config):
            raise RuntimeError("C step config layout does not match runtime.cstep.StepConfig")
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
        self._reset = f("step_reset")
        self._get = f("step_get")
        self.tau, self.Fe = DN(), D3()
        self.counts, self.edges = L3(), L3()
        self.X0, self.Xd0, self.Xdd0 = D3(), D3(), D3()
        self.q, self.qd, self.qdd, self.status = DN(), DN(), DN(), (ctypes.c_double * 6)()

    def configure(self, M, B, K, space="cartesian", method="pulse_interval", **kw):
        c = self.cfg
        getattr(self.lib, f"{self.p}_step_config_default")(ctypes.byref(c))
        for k, v in kw.items():
            if k in ("torque_limits", "offsets", "counts_per_rev"):
                arr = getattr(c, k)
                for i, x in enumerate(v):
                    arr[i] = x
            elif k == "torque_rate_limit" and v is None:
                c.torque_rate_limit = 0.0
            else:
                setattr(c, k, v)
        c.space = self.spaces.index(space)
        c.method = 0 if method == "pulse_interval" else 1
        if self._init(self.state, ctypes.byref(c), self.D9(*M), self.D9(*B), self.D9(*K)) != 0:
            raise RuntimeConfigError("invalid C step configuration")

    def set_impedance(self, M, B, K):
        self._set(self.state, self.D9(*M), self.D9(*B), self.D9(*K))

    def reset(self):
        self._reset(self.state)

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
        self._get(self.state, self.q, self.qd, self.qdd, self.status)
        return list(self.q), list(self.qd), list(self.qdd), list(self.status)
