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
* `hot_step(n, prev, pose)`: the whole common step as one function, compiled once per
  (joints, estimator, space) and bound to each controller as its `step`: the input take
  above inlined (a list or tuple unpacked, the types checked in one chained `is`), the
  reference evaluated and packed, the foreign call, tau and Fe unpacked from one
  `tolist()`; the per-controller objects come from one tuple (`ctl._hot`), so a step reads
  four attributes (fault, _hot, trajectory, _c_steps) and writes one (_c_steps). Every
  other case -- a latched fault, inputs off the common path, the hold-the-first-pose step,
  a moving object of eq. 29 (`_hot` is None) -- goes to the class's general step
  (`_step_general`), and every outcome but a clean step to the controller's own handlers
  (`_reference_raised`, `_reference_refused`, `_c_code`): the same faults and messages.
"""
from __future__ import annotations

import ctypes
import functools
import struct
import types

from .clib import STEP_FAST_PATH_REFUSED

__all__ = ["STEP_FAST_PATH_REFUSED", "StepCall", "bind_step_call", "finish_c_step", "hot_step",
           "input_taker", "lib_fn", "reference_overflow", "refresh_hot"]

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


def _hot_source(n: int, prev: bool, pose: bool) -> str:
    c = [f"c{i}" for i in range(n)]
    e = [f"e{i}" for i in range(n)]
    p = [f"p{i}" for i in range(n)] if prev else []
    args = "t, now_ticks, counts, edge_ticks, prev_edge_ticks"
    general = f"return self._step_general({args})"
    types = " is ".join(f"type({v})" for v in ["now_ticks", *c, *e, *p]) + " is _int"
    seqs = " and ".join(f"type({v}) in _SEQ" for v in
                        ["counts", "edge_ticks", *(["prev_edge_ticks"] if prev else [])])
    lens = f"len(counts) == {n} and len(edge_ticks) == {n}" + (
        f" and prev_edge_ticks is not None and len(prev_edge_ticks) == {n}" if prev else "")
    outs = ", ".join([f"tau[{i}]" for i in range(n)] + [f"Fe[{i}]" for i in range(6 if pose else 3)])
    L = [f"def step(self, {args}=None):",
         "    if self.fault:",
         f"        {general}",
         "    hot = self._hot",
         "    if hot is None:",
         f"        {general}",
         "    kb, rb, pack_k, pack_r, call, out, X0, Xd0, Xdd0, tau, Fe, result = hot",
         "    ok = False",
         "    try:",
         # a list or tuple unpacked (a wrong length raises: the general step names it)
         f"        if {seqs}:",
         f"            {', '.join(c)}, = counts",
         f"            {', '.join(e)}, = edge_ticks"]
    if prev:
        L.append(f"            {', '.join(p)}, = prev_edge_ticks")
    # any other sequence indexed, not iterated, as the Python step reads it (_taker_source)
    L += ["            ok = True",
          f"        elif {lens}:",
          f"            {', '.join(c)}, = " + ", ".join(f"counts[{i}]" for i in range(n)) + ",",
          f"            {', '.join(e)}, = " + ", ".join(f"edge_ticks[{i}]" for i in range(n)) + ","]
    if prev:
        L.append(f"            {', '.join(p)}, = " +
                 ", ".join(f"prev_edge_ticks[{i}]" for i in range(n)) + ",")
    L += ["            ok = True",
          "        if ok:",
          f"            ok = type(t) is float and t - t == 0.0 and {types}",
          "            if ok:",
          f"                pack_k(kb, 0, now_ticks, {', '.join(c + e + p)})",
          "    except Exception:",
          "        ok = False",
          "    if not ok:",
          f"        {general}",
          "    try:",
          "        self.trajectory.evaluate(t, X0, Xd0, Xdd0)",
          "    except Exception as x:",
          "        return self._reference_raised(x)",
          "    try:",
          "        pack_r(rb, 0, t, *X0, *Xd0, *Xdd0)",
          "    except (TypeError, ValueError, OverflowError, _struct_error) as x:",
          "        return self._reference_refused(x)"]
    if pose:      # a rotation entry that is not a float: the Python pose step refuses it
        rot = " and ".join(f"type(X0[{k}]) is float" for k in range(3, 12))
        L += [f"    if not (len(X0) == 12 and {rot}) and not all(type(x) is float for x in X0[3:]):",
              "        return self._reference_refused(True)"]
    L += ["    code = call()",
          "    self._c_steps += 1",
          "    if code:",
          f"        return self._c_code(code, {args})",
          f"    {outs}, = out()",
          "    return result"]
    return "\n".join(L) + "\n"


_HOT: dict = {}


def hot_step(n: int, prev: bool, pose: bool):
    """The common step of an n-joint controller as one function step(self, t, now_ticks,
    counts, edge_ticks, prev_edge_ticks=None) (see the module doc); cached per (n, prev,
    pose). The controller provides _hot, _step_general, _reference_raised,
    _reference_refused and _c_code."""
    key = (n, prev, pose)
    f = _HOT.get(key)
    if f is None:
        ns = {"_struct_error": struct.error, "_int": int, "_SEQ": frozenset((list, tuple))}
        exec(compile(_hot_source(n, prev, pose), f"<C step, {n} joints>", "exec"), ns)
        f = _HOT[key] = ns["step"]
    return f


def hot_tuple(ctl, sc, n: int, prev: bool):
    """ctl._hot: what hot_step's step reads per step (sc: the controller's StepCall)."""
    pack_k = struct.Struct(f"={1 + (3 if prev else 2) * n}q").pack_into
    return (sc.kb, sc.rb, pack_k, sc.pack_r, sc.call, sc.out, ctl.X0, ctl.Xd0, ctl.Xdd0,
            ctl.tau, ctl.Fe, ctl._result)


class StepArgs(ctypes.Structure):
    """<arm>_step_args of the shim (its size is checked against the library's)."""
    _fields_ = [("s", ctypes.c_void_p), ("r", ctypes.c_void_p), ("k", ctypes.c_void_p),
                ("out", ctypes.c_void_p), ("use_prev", ctypes.c_int), ("pose", ctypes.c_int)]


class StepCall:
    """The buffers of one controller's C step and the step as one call.

    r: R * nr (t, then the reference), k: long long * (1 + 3 n) (now, counts, edges, prev
    edges), out: R * (n + nfe) (tau, then Fe). `call()` runs <arm>_step_checked and
    returns its code (0, a fault code, or STEP_FAST_PATH_REFUSED); `pack_r(rb, 0, t, *X0,
    *Xd0, *Xdd0)` fills r; `tau()` / `Fe()` / `out()` are the outputs (both) as new lists."""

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
        self.call = functools.partial(fn, ctypes.byref(self.args))
        code = "f" if R is ctypes.c_float else "d"
        self.pack_r = struct.Struct(f"={nr}{code}").pack_into
        self.pack_k = struct.Struct(f"={1 + 3 * n}q").pack_into
        view = memoryview(self.ob).cast("B").cast(code)
        self.tau, self.Fe, self.out = view[:n].tolist, view[n:].tolist, view.tolist


def lib_fn(lib, module, name, restype, argtypes):
    f = getattr(lib, f"{module}_{name}")
    f.restype, f.argtypes = restype, argtypes
    return f


def reference_overflow(*vectors):
    """The OverflowError text of the first int in the reference no float holds, or None (the
    Python step's eq. 8 raises it: FAULT_TORQUE_NONFINITE)."""
    for v in vectors:
        for x in v:
            if isinstance(x, int):
                try:
                    float(x)
                except OverflowError as e:
                    return f"OverflowError: {e}"
    return None


def bind_step_call(ctl, lib, module, R, n, ref, fe, pose):
    """The step as one foreign call with one pre-built argument (StepCall):
    the state and three buffers bound once. `ref`: the sizes of X0, Xd0, Xdd0; `fe`: the force
    estimate's. Sets ctl's _sc, _rb, _kb, _cX0, _cXd0, _cXdd0, _ccounts, _cedges, _cprev,
    _ctau, _cFe, _cq, _cqd, _cqdd, _c_get, _c_step, _take_fast and step (hot_step's, bound
    to ctl; ctl._refresh_hot() sets the _hot it reads)."""
    sc = StepCall(lib, module, R, ctl._state, n, 1 + sum(ref), fe, ctl.needs_prev_edges, pose)
    size, DN, LN = ctypes.sizeof(R), R * n, ctypes.c_longlong * n
    ctl._sc, ctl._rb, ctl._kb = sc, sc.rb, sc.kb
    offsets = (1, 1 + ref[0], 1 + ref[0] + ref[1])
    ctl._cX0, ctl._cXd0, ctl._cXdd0 = ((R * k).from_buffer(sc.rb, size * o)
                                       for k, o in zip(ref, offsets))
    ctl._ccounts, ctl._cedges, ctl._cprev = (LN.from_buffer(sc.kb, 8 * o) for o in
                                             (1, 1 + n, 1 + 2 * n))
    ctl._ctau, ctl._cFe = DN.from_buffer(sc.ob, 0), (R * fe).from_buffer(sc.ob, size * n)
    ctl._cq, ctl._cqd, ctl._cqdd = DN(), DN(), DN()
    get = lib_fn(lib, module, "step_get", None, [ctypes.c_void_p, DN, DN, DN, ctypes.c_void_p])
    ctl._c_get = functools.partial(get, ctl._state, ctl._cq, ctl._cqd, ctl._cqdd,
                                   ctypes.byref(ctl._status))
    ctl._c_step = sc.call
    ctl._take_fast = input_taker(n, ctl.needs_prev_edges)
    ctl.step = types.MethodType(hot_step(n, ctl.needs_prev_edges, pose), ctl)


def refresh_hot(ctl, common):
    """ctl._hot: the common path's tuple (runtime.cstep_call.hot_tuple) when `common`, else
    None (the general step runs)."""
    ctl._hot = hot_tuple(ctl, ctl._sc, ctl.n, ctl.needs_prev_edges) if common else None


def finish_c_step(ctl, hold, traj, sc):
    """A step C ran without a fault: the held first pose becomes the trajectory, tau and Fe
    are copied out of the output buffer; returns the step's result."""
    if hold:
        ctl.trajectory = traj
        ctl._hold_from_first = False
        ctl._refresh_hot()
    ctl.tau[:] = sc.tau()
    ctl.Fe[:] = sc.Fe()
    return ctl._result
