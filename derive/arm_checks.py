"""The value checks of arm files and URDFs: `Checker` (typed values against a schema, one
problem line per bad key, naming the file and the key), short reprs and did-you-mean
hints for messages, `unit_vector`, and `inertia_problem`, the one physical check of an
inertia tensor (arm files, URDF links, identified links).
"""
from __future__ import annotations

import difflib
import keyword
import math
import re
import sys

from .arm_types import MAX_COUNTS, MAX_MAGNITUDE, NAME_RE


def short(v, limit: int = 60) -> str:
    """repr(v) for a message, cut to `limit` characters (a 400-digit number stays one short
    line)."""
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) >= 10 ** limit:
        return f"an integer of {len(str(abs(v)))} digits"
    r = repr(v)
    return r if len(r) <= limit else r[:limit - 3] + "..."


#: value kinds that are only a Python type: kind -> (type, what the message says)
_TYPED_KINDS = {"str": (str, "a string"), "table": (dict, "a table")}


class Checker:
    """Collects one 'source: key: what is wrong' line per problem (joint keys name the
    joint); each check returns the converted value, or None after reporting it."""

    def __init__(self, source: str):
        self.source = source
        self.problems: list[str] = []
        self.joint_names: dict[int, str] = {}

    def err(self, key: str, msg: str) -> None:
        m = re.match(r"^joint\[(\d+)\]", key)
        if m and int(m.group(1)) in self.joint_names:
            msg = f"{msg} (joint {self.joint_names[int(m.group(1))]!r})"
        self.problems.append(f"{self.source}: {key}: {msg}")

    def unknown_key(self, key: str, name, allowed, note: str = "",
                    label: str = "allowed") -> None:
        """`name` (at `key`) is not one of `allowed`: a did-you-mean hint and the list."""
        near = near_names(str(name), allowed)
        hint = f"did you mean {near[0]!r}? " if near else ""
        self.err(key, f"unknown key ({hint}{label}: {', '.join(allowed)}{note})")

    def number(self, key, v):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.err(key, f"must be a number, got {type(v).__name__} {short(v)}")
            return None
        try:
            x = float(v)
        except OverflowError:           # an integer beyond the double range
            x = math.inf if v > 0 else -math.inf
        if math.isnan(x) or (math.isinf(x) and isinstance(v, float)):
            self.err(key, f"must be finite, got {x}")
            return None
        if not abs(x) <= MAX_MAGNITUDE:
            self.err(key, f"must be at most {MAX_MAGNITUDE:g} in magnitude (SI units; larger "
                          f"values overflow double precision in the model), got {short(v)}")
            return None
        return x

    def value(self, key, kind, v):
        if kind in _TYPED_KINDS:
            typ, what = _TYPED_KINDS[kind]
            if not isinstance(v, typ):
                self.err(key, f"must be {what}, got {type(v).__name__}")
                return None
            return v
        if kind == "name":
            if not isinstance(v, str) or not NAME_RE.match(v):
                self.err(key, f"must be an identifier ([A-Za-z_][A-Za-z0-9_]*), got {short(v)}")
                return None
            if key == "arm.name" and (keyword.iskeyword(v) or v in sys.stdlib_module_names):
                self.err(key, f"{v!r} is a Python keyword or standard-library module name; the "
                              "generated module is imported by this name, pick another")
                return None
            return v
        if kind in ("pos", "nonneg"):
            x = self.number(key, v)
            if x is None:
                return None
            if kind == "pos" and x <= 0:
                self.err(key, f"must be > 0, got {x}")
                return None
            if kind == "nonneg" and x < 0:
                self.err(key, f"must be >= 0, got {x}")
                return None
            return x
        if kind == "posint":
            if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
                self.err(key, f"must be a positive integer, got {short(v)}")
                return None
            if v > MAX_COUNTS:
                self.err(key, f"must be at most 2^53 = {MAX_COUNTS}, got {short(v)}")
                return None
            return v
        if kind == "vec3":
            if not isinstance(v, list) or len(v) != 3:
                self.err(key, f"must be a list of 3 numbers, got {short(v)}")
                return None
            xs = [self.number(f"{key}[{i}]", x) for i, x in enumerate(v)]
            return None if any(x is None for x in xs) else tuple(xs)
        if kind == "range":
            if not isinstance(v, list) or len(v) != 2:
                self.err(key, f"must be [lower, upper] (rad), got {short(v)}")
                return None
            xs = [self.number(f"{key}[{i}]", x) for i, x in enumerate(v)]
            if any(x is None for x in xs):
                return None
            if not xs[0] < xs[1]:
                self.err(key, f"lower must be < upper, got {short(v)}")
                return None
            return tuple(xs)
        if kind == "strlist":
            if not isinstance(v, list) or not all(isinstance(s, str) for s in v):
                self.err(key, f"must be a list of strings, got {short(v)}")
                return None
            return list(v)
        if kind == "tablelist":
            if not isinstance(v, list) or not v or not all(isinstance(t, dict) for t in v):
                self.err(key, "must be a non-empty array of tables ([[joint]])")
                return None
            return v
        raise AssertionError(kind)

    def table(self, prefix, data, schema):
        """Check a table against its schema; return dict of converted values (None if bad)."""
        out = {}
        for k in data:
            if k not in schema:
                self.unknown_key(f"{prefix}{k}", k, schema)
        for k, (kind, required, default) in schema.items():
            if k not in data:
                if required:
                    self.err(f"{prefix}{k}", "missing required key")
                    out[k] = None
                else:
                    out[k] = default
                continue
            out[k] = self.value(f"{prefix}{k}", kind, data[k])
        return out


def unit_vector(v) -> tuple[float, ...]:
    """v / |v|, iterated to a fixed point (at most a few ulp away from one division), so
    that normalising the result again changes nothing: an arm file written from an Arm
    (--write-arm, identification) loads to the identical axes."""
    v = [float(x) for x in v]
    for _ in range(4):
        n = math.sqrt(sum(x * x for x in v))
        w = [x / n for x in v]
        if w == v:
            break
        v = w
    return tuple(v)


def inertia_problem(I, definite: bool = True) -> str | None:
    """Why a 3x3 inertia tensor (rows, kg*m^2, any frame) is not physical, or None: it must
    be positive definite (semi-definite when `definite` is False, e.g. a point mass) and its
    principal moments must satisfy the triangle inequality. The one check of arm files,
    URDF links and identified links."""
    import numpy as np  # local: only needed here
    A = np.asarray(I, dtype=float)
    if A.shape != (3, 3) or not np.all(np.isfinite(A)):
        return "must be 3 x 3 and finite"
    a, b, c = (float(x) for x in np.linalg.eigvalsh(0.5 * (A + A.T)))
    tol = 1e-12 * max(abs(a) + abs(b) + abs(c), 1e-300)
    if a < -tol or (definite and a <= tol):
        kind = "positive definite" if definite else "positive semi-definite"
        return f"is not {kind} (principal moments {a:g}, {b:g}, {c:g})"
    if a + b < c - tol:
        return (f"principal moments {a:g}, {b:g}, {c:g} break the triangle inequality "
                "(each must be <= the sum of the other two)")
    return None


def near_names(word: str, choices) -> list:
    """difflib's closest match among at most 1,000 choices (a hint stays cheap)."""
    choices = list(choices)
    return difflib.get_close_matches(word[:100], choices[:1000], n=1) if len(choices) else []
