"""The per-step call path of the C control step (runtime.cstep): inputs in, one foreign call.

A foreign call through ctypes costs about 0.1 us per argument and a Python statement
30-60 ns, so the step's Python side is kept to what it must do:

* `input_taker(n, prev)`: a function, compiled once per joint count, that takes the
  step's inputs on the common path -- a float t that is finite, exact ints for now_ticks
  and every count and edge tick, sequences of the right length -- and packs them with one
  struct.pack_into into the C step's tick buffer. It returns False (nothing decided) for
  anything else, and the caller then runs the Python step's own checks
  (ImpedanceController._take_inputs: the same faults and messages). The ranges
  (+-INPUT_LIMIT) are checked in C by <arm>_step_checked before the step runs
  (runtime.clib.shim_source), which returns STEP_FAST_PATH_REFUSED for the Python checks
  to name the fault.
* `StepCall`: the packed buffers (r = t, X0, Xd0, Xdd0; k = now, counts, edges, prev
  edges; out = tau, Fe) and the step as one foreign call with one pre-built argument.
"""
from __future__ import annotations

import ctypes
import struct

from .clib import STEP_FAST_PATH_REFUSED

__all__ = ["STEP_FAST_PATH_REFUSED", "StepCall", "input_taker"]

_TAKERS: dict = {}


def _taker_source(n: int, prev: bool) -> str:
    c = [f"c{i}" for i in range(n)]
    e = [f"e{i}" for i in range(n)]
    p = [f"p{i}" for i in range(n)] if prev else []
    types = " and ".join(f"type({v}) is int" for v in ["now", *c, *e, *p])
    L = ["def take(kb, t, now, counts, edges, prev):",
         "    try:",
         f"        if len(counts) != {n} or len(edges) != {n}" +
         (f" or prev is None or len(prev) != {n}:" if prev else ":"),
         "            return False",
         # indexed, not iterated: what the Python step reads (a mapping with int keys 0..n-1
         # passes both, one without them fails both)
         f"        {', '.join(c)}, = " + ", ".join(f"counts[{i}]" for i in range(n)) + ",",
         f"        {', '.join(e)}, = " + ", ".join(f"edges[{i}]" for i in range(n)) + ","]
    if prev:
        L.append(f"        {', '.join(p)}, = " + ", ".join(f"prev[{i}]" for i in range(n)) + ",")
    L += [f"        if type(t) is float and t - t == 0.0 and {types}:",
          f"            _pack(kb, 0, now, {', '.join(c + e + p)})",
          "            return True",
          "    except Exception:",
          "        pass",
          "    return False"]
    return "\n".join(L) + "\n"


def input_taker(n: int, prev: bool):
    """take(kb, t, now, counts, edges, prev) -> bool (see the module doc); cached per
    (n, prev)."""
    key = (n, prev)
    f = _TAKERS.get(key)
    if f is None:
        ns = {"_pack": struct.Struct(f"={1 + (3 if prev else 2) * n}q").pack_into}
        exec(compile(_taker_source(n, prev), f"<C step inputs, {n} joints>", "exec"), ns)
        f = _TAKERS[key] = ns["take"]
    return f


class StepArgs(ctypes.Structure):
    """<arm>_step_args of the shim (its size is checked against the library's)."""
    _fields_ = [("s", ctypes.c_void_p), ("r", ctypes.c_void_p), ("k", ctypes.c_void_p),
                ("out", ctypes.c_void_p), ("use_prev", ctypes.c_int), ("pose", ctypes.c_int)]


class StepCall:
    """The buffers of one controller's C step and the step as one call.

    r: R * nr (t, then the reference), k: long long * (1 + 3 n) (now, counts, edges, prev
    edges), out: R * (n + nfe) (tau, then Fe). `call()` runs <arm>_step_checked and
    returns its code (0, a fault code, or STEP_FAST_PATH_REFUSED); `pack_r(rb, 0, t, *X0,
    *Xd0, *Xdd0)` fills r; `tau()` / `Fe()` are the outputs as new lists."""

    def __init__(self, lib, module: str, R, state, n: int, nr: int, nfe: int, use_prev: bool,
                 pose: bool):
        from .errors import ModelLoadError
        size = getattr(lib, f"{module}_lib_step_args_size")
        size.restype, size.argtypes = ctypes.c_size_t, []
        if size() != ctypes.sizeof(StepArgs):
            raise ModelLoadError(f"{module}: the shim's step_args is {size()} bytes, "
                                 f"runtime.cstep_call's {ctypes.sizeof(StepArgs)}")
        self.rb, self.kb, self.ob = (R * nr)(), (ctypes.c_longlong * (1 + 3 * n))(), \
            (R * (n + nfe))()
        self.args = StepArgs(ctypes.addressof(state), ctypes.addressof(self.rb),
                             ctypes.addressof(self.kb), ctypes.addressof(self.ob),
                             1 if use_prev else 0, 1 if pose else 0)
        self._keep = state
        fn = getattr(lib, f"{module}_step_checked")
        # no argtypes: a pre-built byref() is the cheapest argument ctypes passes
        fn.restype, fn.argtypes = ctypes.c_int, None
        import functools
        self.call = functools.partial(fn, ctypes.byref(self.args))
        code = "f" if R is ctypes.c_float else "d"
        self.pack_r = struct.Struct(f"={nr}{code}").pack_into
        self.pack_k = struct.Struct(f"={1 + 3 * n}q").pack_into
        view = memoryview(self.ob).cast("B").cast(code)
        self.tau, self.Fe = view[:n].tolist, view[n:].tolist
