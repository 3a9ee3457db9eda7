"""The generated C behind the generated module's Python API (ctypes, standard library only;
load_generated uses the arm's CPython extension instead where it is built: runtime.cext).

    >>> from runtime.model import load_generated
    >>> arm = load_generated("tachi_dd3", backend="c")
    >>> arm.impedance_torque_cartesian(q, qd, qdd, X0, Xd0, Xdd0, M, B, K, out=tau)

`CModule` has every function of the generated module with the same name, signature,
`out=` / `out_<name>=` buffers and return values (a new list when no buffer is given, the
buffer itself when one is), and the same constants (ARM_NAME, N_JOINTS, ...; BACKEND is
"c" here). A call costs one Python function, one length check per input, one
struct.pack_into of all inputs into a preallocated ctypes array, one foreign call (argtypes
set once: without arguments on the library's own buffer <fn>_io for the first object of a
library, with one bound pointer for the others; runtime.clib.shim_source) and one
memoryview.tolist per output; with `out=` a list gets one slice assignment, any other
buffer per-index stores. Inputs of the wrong length or with non-numbers raise the generated
Python's own error, word for word (on that rare path the Python function itself runs to
raise it), before any C runs.

Differences from the Python module, all at the edges:
* forward_dynamics*: where the C reports a pivot <= 0 (I(q) not positive definite, or a
  task-space divisor), ZeroDivisionError is raised (the Python divides and raises it only
  for an exact zero; for a negative pivot it returns a meaningless qdd);
* every input element is checked to be a number, also one the model does not read;
* one object shares its argument buffers: use one object per thread
  (`CModule.copy()` has buffers of its own); the calls hold the GIL (ctypes.PyDLL).
"""
from __future__ import annotations

import ctypes
import functools
import json
import os
import struct

from .clib import open_library

_OWNED: set = set()        # (library path, handle) whose <fn>_io buffers an object uses

_CONST_SKIP = ("SYMBOLIC_PARAMETERS",)


def _wrapper_source(name: str, fn: dict) -> str:
    """Python source of one wrapper: pack the inputs (lengths checked first) into the
    buffer, one foreign call, the outputs as new lists (one tolist each) or into `out`."""
    ins, outs = fn["inputs"], fn["outputs"]
    params = [i["name"] for i in ins]
    out_params = ["out"] if len(outs) == 1 else [f"out_{o['name']}" for o in outs]
    sig = ", ".join(params + [f"{p}=None" for p in out_params])
    lens = " or ".join(f"len({p}) != {i['size']}" for p, i in zip(params, ins))
    star = ", ".join(f"*{p}" for p in params)
    L = [f"def {name}({sig}):",
         "    try:",
         f"        if {lens}:",
         "            raise ValueError",
         f"        _pack(_b, 0, {star})",
         "    except Exception:",
         f"        _slow_inputs({', '.join(params)})"]
    if fn["c_returns"] == "void":
        L.append("    _call()")
    else:
        L += ["    if _call():",
              f"        raise ZeroDivisionError('{name}: a pivot or divisor is not > 0 at "
              "this input (I(q) not positive definite, or a task-space singularity)')"]
    rets = []
    for k, (o, p) in enumerate(zip(outs, out_params)):
        n = o["size"]
        # a list as long as the output or longer: one slice assignment (what the Python's
        # per-index stores do to it); any other buffer: per-index stores, as the Python
        L += [f"    if {p} is None:",
              f"        {p} = _o{k}()",
              f"    elif {p}.__class__ is list and len({p}) >= {n}:",
              f"        {p}[0:{n}] = _o{k}()",
              "    else:",
              "        " + ", ".join(f"{p}[{j}]" for j in range(n)) + f", = _o{k}()"]
        rets.append(p)
    L.append(f"    return {rets[0]}" if len(rets) == 1 else f"    return ({', '.join(rets)}, )")
    # the slow path (a length or a type the fast path refused): the generated Python itself
    # runs first, so an error is its error word for word; only if it passes (an iterable
    # that is not a sequence, an element the model does not read) are the inputs unpacked
    L += ["", f"def _slow_inputs({', '.join(params)}):"]
    L.append(f"    {', '.join(params)}, = (" + ", ".join(f"_seq({p})" for p in params) + ", )")
    L.append(f"    _python({', '.join(params)})")
    vals = []
    for k, (i, p) in enumerate(zip(ins, params)):
        names = [f"_v{k}_{j}" for j in range(i["size"])]
        L.append(f"    {', '.join(names)}, = {p}")
        vals += names
    L.append(f"    _x[0:{len(vals)}] = [{', '.join(vals)}]")
    return "\n".join(L) + "\n"


def bind(name: str, fn: dict, call, buf, python_fn, scalar=ctypes.c_double):
    """The Python function of one generated function: `call()` is the foreign call that
    reads the inputs from the ctypes array `buf` (inputs, then outputs: the shim's layout)
    and writes the outputs after them; `python_fn` the generated Python's function (its
    errors). Also what bench/cbackend.py wraps an empty C function with."""
    nx = sum(i["size"] for i in fn["inputs"])
    code = "f" if scalar is ctypes.c_float else "d"
    view = memoryview(buf).cast("B").cast(code)
    ns = {"_call": call, "_b": buf, "_x": buf, "_y": view[nx:], "_seq": _seq,
          "_python": python_fn, "_pack": struct.Struct(f"={nx}{code}").pack_into}
    off = nx
    for k, o in enumerate(fn["outputs"]):
        ns[f"_o{k}"] = view[off:off + o["size"]].tolist
        off += o["size"]
    exec(compile(_wrapper_source(name, fn), f"<C backend: {name}>", "exec"), ns)
    f = ns[name]
    f.__doc__ = python_fn.__doc__
    f.__qualname__ = name
    return f


def _seq(v):
    """A non-sequence iterable (a generator) as a tuple, so it can be read twice."""
    if isinstance(v, (list, tuple)) or not hasattr(v, "__iter__"):
        return v
    try:
        return tuple(v)
    except Exception:
        return v


class CModule:
    """The C library of one arm with the generated module's API (see the module doc)."""

    BACKEND = "c"
    C_PATH = "ctypes"           # runtime.cext's CExtModule: "extension"

    def __init__(self, py_module, gen_dir: str, module: str, lib_path: str | None = None):
        self._py, self._gen_dir, self._module_name = py_module, gen_dir, module
        self.LIBRARY = lib_path
        lib = open_library(gen_dir, module, lib_path)
        self._lib = lib
        with open(os.path.join(gen_dir, "manifest.json")) as fh:
            man = json.load(fh)
        scalar = ctypes.c_float if man.get("c_scalar") == "float" else ctypes.c_double
        for k, v in vars(py_module).items():
            if k.isupper() and k not in _CONST_SKIP:
                setattr(self, k, v)
        self.SYMBOLIC_PARAMETERS = False
        self.__doc__ = py_module.__doc__
        self._functions = []
        # the first object of a library calls the entry points without arguments on the
        # library's own buffers (<fn>_io); any further one (copy(), another thread) has
        # buffers of its own and passes one pointer
        key = (os.path.realpath(lib_path or ""), lib._handle)
        owner = key not in _OWNED
        if owner:       # for good: its functions may outlive the object
            _OWNED.add(key)
        self.SHARES_LIBRARY_BUFFERS = owner
        for name, fn in man["functions"].items():
            if not hasattr(py_module, name):
                continue
            nb = sum(p["size"] for p in (*fn["inputs"], *fn["outputs"]))
            restype = None if fn["c_returns"] == "void" else ctypes.c_int
            if owner:
                buf = (scalar * nb).in_dll(lib, f"{module}_{name}_io")
                call = getattr(lib, f"{module}_{name}_call")
                call.argtypes, call.restype = [], restype
            else:
                buf = (scalar * nb)()
                cfn = getattr(lib, f"{module}_{name}_buf")
                cfn.argtypes, cfn.restype = [type(buf)], restype
                call = functools.partial(cfn, buf)
            setattr(self, name, bind(name, fn, call, buf, getattr(py_module, name), scalar))
            self._functions.append(name)

    def copy(self) -> "CModule":
        """A new object over the same library with its own argument buffers (per thread)."""
        return CModule(self._py, self._gen_dir, self._module_name, self.LIBRARY)

    def __repr__(self):
        return f"<generated arm {self.ARM_NAME!r}, C backend {self.LIBRARY}>"
