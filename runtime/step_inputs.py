"""The input check of one control step: times, counts and edge ticks, validated into the
controller's preallocated buffers without ever raising (docs/runtime.md, "Faults").

`InputChecks` is a mixin of runtime.controller.ImpedanceController (and so of the pose and C
engines): it reads `n`, `needs_prev_edges` and the buffers `_counts`, `_edges`,
`_prev_edges`, and latches through `trip()`. A NaN/inf time, count or tick latches
FAULT_INPUT_NONFINITE, one beyond +-(2^62 - 1) (or a time beyond a double)
FAULT_INPUT_RANGE, and a wrong number of values, a fractional count or a non-number
FAULT_INPUT_INVALID; fault_message then names the value.
"""
from __future__ import annotations

import numbers

from .config import real
from .faults import (FAULT_INPUT_INVALID, FAULT_INPUT_NONFINITE, FAULT_INPUT_RANGE, FAULT_NONE,
                     INPUT_LIMIT)


class InputChecks:
    """The input half of step(): a fast path for well-formed inputs, a slow one that names
    what is wrong."""

    def _take_inputs(self, t, now_ticks, counts, edge_ticks, prev_edge_ticks):
        """Validate one step's inputs into self._counts, _edges (and _prev_edges): the fast
        path takes a float t and int ticks and counts in range, anything else goes through
        _check_inputs. Returns (t, now_ticks), or None after latching the input fault. Both
        engines (this class and runtime.cstep) take their inputs here."""
        n = self.n
        lim = INPUT_LIMIT
        cb, eb = self._counts, self._edges
        ok = type(t) is float and t - t == 0.0 and type(now_ticks) is int and -lim <= now_ticks <= lim
        if ok:
            try:
                if len(counts) != n or len(edge_ticks) != n:
                    ok = False
                else:
                    for i in range(n):
                        c = counts[i]
                        e = edge_ticks[i]
                        if type(c) is int and type(e) is int and -lim <= c <= lim and -lim <= e <= lim:
                            cb[i] = c
                            eb[i] = e
                        else:
                            ok = False
                            break
            except Exception:
                ok = False
        if ok and self.needs_prev_edges:
            pb = self._prev_edges
            try:
                if prev_edge_ticks is None or len(prev_edge_ticks) != n:
                    ok = False
                else:
                    for i in range(n):
                        p = prev_edge_ticks[i]
                        if type(p) is int and -lim <= p <= lim:
                            pb[i] = p
                        else:
                            ok = False
                            break
            except Exception:
                ok = False
        if not ok:
            return self._inputs_checked(t, now_ticks, counts, edge_ticks, prev_edge_ticks)
        return t, now_ticks

    def _inputs_checked(self, t, now_ticks, counts, edge_ticks, prev_edge_ticks):
        """The slow path alone: _check_inputs, then _latch_input_fault; (t, now_ticks), or None
        after latching the fault."""
        code, joint, detail, t, now_ticks = self._check_inputs(t, now_ticks, counts, edge_ticks,
                                                               prev_edge_ticks)
        if code:
            self._latch_input_fault(code, joint, detail)
            return None
        return t, now_ticks

    def _latch_input_fault(self, code, joint, detail):
        """Latch a fault _check_inputs found; a range fault's message names the input (t, a
        count or a tick) through its detail instead of the generic text."""
        self.trip(code, joint, detail)
        if code == FAULT_INPUT_RANGE:
            self._fault_text = "input out of range"

    def _check_inputs(self, t, now_ticks, counts, edge_ticks, prev_edge_ticks=None):
        """The slow path of the input check: (code, joint, detail, t, now). Fills the
        validated counts and edge ticks (and previous edge ticks when the estimator needs
        them) on success. Never raises."""
        n = self.n
        if isinstance(t, bool) or not isinstance(t, numbers.Real):
            return FAULT_INPUT_INVALID, -1, f"t = {short_repr(t)} is not a real number", 0.0, 0
        try:
            x = float(t)
        except OverflowError:
            return FAULT_INPUT_RANGE, -1, f"t = {short_repr(t)} is beyond a double", 0.0, 0
        except (TypeError, ValueError):
            return FAULT_INPUT_INVALID, -1, f"t = {short_repr(t)} is not a real number", 0.0, 0
        if x - x != 0.0:
            return FAULT_INPUT_NONFINITE, -1, f"t = {x!r}", 0.0, 0
        code, now, why = tick_value(now_ticks)
        if code:
            return code, -1, f"now_ticks = {short_repr(now_ticks)} {why}", 0.0, 0
        seqs = [("counts", counts, self._counts), ("edge_ticks", edge_ticks, self._edges)]
        if self.needs_prev_edges:
            if prev_edge_ticks is None:
                return (FAULT_INPUT_INVALID, -1, "the single_interval estimator needs "
                        "prev_edge_ticks (the edge before the latest, per joint)", 0.0, 0)
            seqs.append(("prev_edge_ticks", prev_edge_ticks, self._prev_edges))
        for name, seq, _ in seqs:
            try:
                m = len(seq)
            except Exception:
                return FAULT_INPUT_INVALID, -1, f"{name} = {short_repr(seq)} is not a sequence", 0.0, 0
            if m != n:
                return (FAULT_INPUT_INVALID, -1,
                        f"{name} has {m} values for {n} joints", 0.0, 0)
        for i in range(n):
            for name, seq, buf in seqs:
                try:
                    v = seq[i]
                except Exception as e:
                    return (FAULT_INPUT_INVALID, i,
                            f"{name}[{i}] cannot be read ({type(e).__name__})", 0.0, 0)
                code, c, why = tick_value(v)
                if code:
                    return code, i, f"{name}[{i}] = {short_repr(v)} {why}", 0.0, 0
                buf[i] = c
        return FAULT_NONE, -1, "", x, now


def short_repr(x, limit=40):
    """repr(x) cut to `limit` characters (a count of 2**1100 has 332 digits)."""
    try:
        r = repr(x)
    except Exception:
        r = f"<{type(x).__name__}>"
    return r if len(r) <= limit else r[:limit - 3] + "..."


def tick_value(x):
    """(code, int value, reason) for a count or clock tick: an integer (or a float with an
    integral value) within +-INPUT_LIMIT."""
    if type(x) is int or (isinstance(x, numbers.Integral) and not isinstance(x, bool)):
        v = int(x)
    else:
        f = real(x)
        if f is None:
            return FAULT_INPUT_INVALID, 0, "is not an integer"
        if f - f != 0.0:
            return FAULT_INPUT_NONFINITE, 0, "is not finite"
        if not f.is_integer():
            return FAULT_INPUT_INVALID, 0, "is not an integer"
        v = int(f)
    if -INPUT_LIMIT <= v <= INPUT_LIMIT:
        return FAULT_NONE, v, ""
    return FAULT_INPUT_RANGE, 0, "is outside +-(2^62 - 1)"
