"""The Python side of the configuration rules (runtime.config_rules.CONFIG_RULES).

`check_config(values, n=..., spaces=...)` goes through CONFIG_RULES in table order and
raises `RuntimeConfigError(message, code)` at the first rule broken, exactly where the C
step's `<arm>_step_init` returns the same code; `check_gains(M, B, K)` does the same for
the gain rules (M, K, B), as `<arm>_step_set_impedance` does. Every kind of rule has one
implementation here and one in templates/runtime/step.c.j2, written with the same
floating-point operations in the same order, so both decide alike to the last bit.

Standard library only (this is part of the control path's set-up).
"""
from __future__ import annotations

import math
import numbers

from .config_rules import (CONFIG_CODES, CONFIG_RULES, COUNTS_PER_REV_MAX, FRICTION_LAW_CODES,
                           FRICTION_RULES, GAIN_RULES,
                           MAX_JUMP_COUNTS, PERIOD_MIN, PSD_TOLERANCE)
from .errors import RuntimeConfigError

METHODS = ("pulse_interval", "difference", "single_interval")   # C: 0, 1, 2
MODES = ("impedance", "error_zeroing")                          # C: 0, 1


def real(x):
    """x as a float if it is a real number (bool excluded), else None. Integers too large
    for a double become inf (so that they fail every finiteness rule)."""
    if isinstance(x, bool) or not isinstance(x, numbers.Real):
        return None
    try:
        return float(x)
    except OverflowError:
        return math.inf if x > 0 else -math.inf
    except (TypeError, ValueError):
        return None


def integer(x):
    """x as an int if it is an integer (an int, or a real with an integral value), else None."""
    if isinstance(x, bool):
        return None
    if isinstance(x, numbers.Integral):
        return int(x)
    f = real(x)
    if f is None or not math.isfinite(f) or not f.is_integer():
        return None
    return int(f)


def definite(A, strict):
    """Whether the symmetric part S of a flat row-major 3x3 A is positive definite (strict)
    or positive semidefinite. Every entry must be finite. S is scaled by its largest
    |entry| (no overflow or underflow in the minors); definite: the leading principal
    minors are > 0 (Sylvester); semidefinite: all seven principal minors are >=
    -PSD_TOLERANCE (rounding); the zero matrix is semidefinite, not definite.
    The C step's check_definite() is this function, operation for operation."""
    for x in A:
        if not (x - x == 0.0):
            return False
    s = [0.5 * A[3 * r + c] + 0.5 * A[3 * c + r] for r in range(3) for c in range(3)]
    scale = 0.0
    for x in s:
        ax = abs(x)
        if ax > scale:
            scale = ax
    if scale == 0.0:
        return not strict
    a, b, c = s[0] / scale, s[1] / scale, s[2] / scale
    d, e, f = s[4] / scale, s[5] / scale, s[8] / scale
    m_ad = a * d - b * b
    det = a * (d * f - e * e) - b * (b * f - e * c) + c * (b * e - d * c)
    if strict:
        return a > 0.0 and m_ad > 0.0 and det > 0.0
    tol = -PSD_TOLERANCE
    return (a >= tol and d >= tol and f >= tol and m_ad >= tol and a * f - c * c >= tol
            and d * f - e * e >= tol and det >= tol)


def gain_matrix(name, value, code=0):
    """A 3x3 gain as a flat row-major list of floats: a scalar, 3 diagonal entries, 9
    values or 3x3 nested. Raises RuntimeConfigError(code) for anything else."""
    try:
        v = real(value)
        if v is not None:
            out = [v, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0, v]
        else:
            if isinstance(value, (str, bytes)):
                raise ValueError
            rows = list(value)
            if len(rows) == 3 and all(hasattr(r, "__len__") for r in rows):
                out = [real(x) for r in rows for x in r]
                if len(out) != 9:
                    raise ValueError
            elif len(rows) == 3:
                d = [real(x) for x in rows]
                out = [d[0], 0.0, 0.0, 0.0, d[1], 0.0, 0.0, 0.0, d[2]]
            elif len(rows) == 9:
                out = [real(x) for x in rows]
            else:
                raise ValueError
            if any(x is None for x in out):
                raise ValueError
    except (TypeError, ValueError):
        raise RuntimeConfigError(
            f"{name} must be a scalar, 3 diagonal values, 9 row-major values or a 3x3 nested "
            f"list; got {value!r}", code) from None
    return out


def _fail(code, name, rule, value, detail=""):
    raise RuntimeConfigError(f"{name} must be {rule}, got {value!r}{detail}", code)


def _per_joint(code, name, rule, value, n, conv):
    try:
        if isinstance(value, (str, bytes)):
            raise TypeError
        vals = list(value)
    except TypeError:
        _fail(code, name, rule, value, f" (need {n} values)")
    if len(vals) != n:
        _fail(code, name, rule, value, f" (need {n} values, one per joint)")
    out = []
    for i, x in enumerate(vals):
        y = conv(x)
        if y is None:
            _fail(code, name, rule, value, f" (joint {i}: {x!r})")
        out.append(y)
    return out


# ---------------------------------------------------------------- one function per kind
# Each takes (code, name, rule, value, cfg, ctx) and returns the normalised value; cfg holds
# the values already checked (earlier rules), ctx the arm (n, spaces, arm_name).

def _k_period(code, name, rule, v, cfg, ctx):
    x = real(v)
    if x is None or not (math.isfinite(x) and x >= PERIOD_MIN):
        _fail(code, name, rule, v)
    return x


def _k_finite_positive(code, name, rule, v, cfg, ctx):
    x = real(v)
    if x is None or not (math.isfinite(x) and x > 0.0):
        _fail(code, name, rule, v)
    return x


def _k_finite_nonnegative(code, name, rule, v, cfg, ctx):
    x = real(v)
    if x is None or not (math.isfinite(x) and x >= 0.0):
        _fail(code, name, rule, v)
    return x


def _k_cutoff(code, name, rule, v, cfg, ctx):
    x = real(v)
    fs = 1.0 / cfg["period"]
    if x is None or not (math.isfinite(x) and x > 0.0 and x < fs / 2.0):
        _fail(code, name, rule, v, f" (period {cfg['period']!r} s: 1 / (2 period) = {fs / 2.0:g} Hz)")
    return x


def _count(x):
    c = integer(x)
    return c if c is not None and 1 <= c <= COUNTS_PER_REV_MAX else None


def _k_counts(code, name, rule, v, cfg, ctx):
    if v is not None and not isinstance(v, (str, bytes)):
        try:
            v = list(v)
        except TypeError:
            pass
    if v is None or (isinstance(v, list) and any(c is None for c in v)):
        raise RuntimeConfigError(
            f"counts_per_rev must be {rule}: arm {ctx['arm_name']} has no encoder_counts_per_rev "
            "for every joint; set it in the arm file or pass counts_per_rev=", code)
    return _per_joint(code, name, rule, v, ctx["n"], _count)


def _k_max_speed(code, name, rule, v, cfg, ctx):
    x = real(v)
    if x is None or not (math.isfinite(x) and x > 0.0):
        _fail(code, name, rule, v)
    T = cfg["period"]
    for i, c in enumerate(cfg["counts_per_rev"]):
        a = 2.0 * math.pi / c
        if not (x * T / a <= MAX_JUMP_COUNTS):
            _fail(code, name, rule, v, f" (joint {i}: {x * T / a:g} counts per period)")
    return x


def _k_rate(code, name, rule, v, cfg, ctx):
    if v is None:
        return math.inf
    x = real(v)
    if x is None or not (x > 0.0):
        _fail(code, name, rule, v)
    return x


def _finite_positive(x):
    y = real(x)
    return y if y is not None and math.isfinite(y) and y > 0.0 else None


def _finite(x):
    y = real(x)
    return y if y is not None and math.isfinite(y) else None


def _k_limits(code, name, rule, v, cfg, ctx):
    return _per_joint(code, name, rule, v, ctx["n"], _finite_positive)


def _k_offsets(code, name, rule, v, cfg, ctx):
    if v is None:
        return [0.0] * ctx["n"]
    return _per_joint(code, name, rule, v, ctx["n"], _finite)


def _k_choice(choices, label):
    """A kind whose value must be one of `choices` (the message names it `label`)."""
    def check(code, name, rule, v, cfg, ctx):
        if v not in choices:
            raise RuntimeConfigError(f"{label} must be one of {choices}, got {v!r}", code)
        return v
    return check


_k_method = _k_choice(METHODS, "estimator method")
_k_mode = _k_choice(MODES, "mode")


def _k_real(test):
    """The kind of a real value that must pass `test` (the watchdog's clock bounds)."""
    def check(code, name, rule, v, cfg, ctx):
        x = real(v)
        if x is None or not test(x):
            _fail(code, name, rule, v)
        return x
    return check


_k_clock_min = _k_real(lambda x: 0.0 <= x < 1.0)
_k_clock_max = _k_real(lambda x: x > 1.0)


def _k_below_on(code, name, rule, v, cfg, ctx):
    x = real(v)
    if x is None or not (math.isfinite(x) and x > 0.0 and x < cfg["contact_on"]):
        _fail(code, name, rule, v, f" (contact_on = {cfg['contact_on']!r})")
    return x


def _k_space(code, name, rule, v, cfg, ctx):
    spaces = tuple(ctx["spaces"])
    if not isinstance(v, str) or v not in spaces:
        raise RuntimeConfigError(
            f"space must be {rule}: task space {v!r} is not generated for arm {ctx['arm_name']} "
            f"(available: {', '.join(spaces)})", code)
    return v


def _k_self_motion(code, name, rule, v, cfg, ctx):
    fb = bool(v)
    if ctx["n"] > 3 and fb and not cfg.get("allow_self_motion", False):
        raise RuntimeConfigError(
            f"{ctx['arm_name']} has {ctx['n']} joints for 3 task axes: accel_feedback must be "
            f"{rule}. The self-motion diverges through the lagged acceleration estimate. Use "
            "accel_feedback=False, or allow_self_motion=True if you add a null-space task "
            "yourself", code)
    return fb


def _k_definite(strict):
    def check(code, name, rule, v, cfg, ctx):
        if name == "B" and v is None:
            # critical damping (eq. 13) from the checked M and K
            from .impedance_design import critical_damping
            try:
                v = critical_damping(cfg["M"], cfg["K"])
            except (ArithmeticError, ValueError) as e:
                raise RuntimeConfigError(f"B=None (critical damping from M and K) failed: {e}",
                                         code) from None
        A = gain_matrix(name, v, code)
        if not definite(A, strict):
            _fail(code, name, rule, v)
        return A
    return check


KINDS = {"period": _k_period, "finite_positive": _k_finite_positive,
         "finite_nonnegative": _k_finite_nonnegative, "cutoff": _k_cutoff, "counts": _k_counts,
         "max_speed": _k_max_speed, "rate": _k_rate, "limits": _k_limits, "offsets": _k_offsets,
         "method": _k_method, "mode": _k_mode, "below_contact_on": _k_below_on,
         "space": _k_space, "self_motion": _k_self_motion, "clock_min": _k_clock_min,
         "clock_max": _k_clock_max,
         "positive_definite": _k_definite(True), "positive_semidefinite": _k_definite(False)}

assert {k for _, _, k, _ in CONFIG_RULES} == set(KINDS)


def check_config(values, *, n, spaces, arm_name="arm", rules=CONFIG_RULES):
    """Check a configuration rule by rule in CONFIG_RULES order; returns a dict of the
    normalised values (floats, per-joint lists, flat 3x3 gains, torque_rate_limit None ->
    inf, B None -> critical damping). `values` maps rule names to values, plus
    `allow_self_motion`. Raises RuntimeConfigError with the first broken rule's code."""
    ctx = {"n": int(n), "spaces": tuple(spaces), "arm_name": arm_name}
    cfg = {"allow_self_motion": bool(values.get("allow_self_motion", False)),
           "force_alignment": bool(values.get("force_alignment", True))}
    for code, name, kind, rule in rules:
        cfg[name] = KINDS[kind](code, name, rule, values.get(name), cfg, ctx)
    return cfg


def check_gains(M, B, K):
    """The gain rules (M, K, B, in table order) alone: (M, B, K) as flat lists of floats."""
    cfg = check_config({"M": M, "B": B, "K": K}, n=0, spaces=(), rules=GAIN_RULES)
    return cfg["M"], cfg["B"], cfg["K"]


def check_friction(law, velocity, ratio, n):
    """The friction rules (runtime.config_rules.FRICTION_RULES, in table order, the codes the
    C step returns): (law, velocity, ratio) with velocity None (every joint: 4 counts per
    period) or one rate per joint in rad/s, None where it is 0 (that joint's default)."""
    (c_law, n_law, _, r_law), (c_v, n_v, _, r_v), (c_r, n_r, _, r_r) = FRICTION_RULES
    if not isinstance(law, str) or law not in FRICTION_LAW_CODES:
        _fail(c_law, n_law, r_law, law)
    if velocity is None:
        v = None
    else:
        one = real(velocity)
        vals = [one] * n if one is not None else velocity
        ok = lambda x: None if real(x) is None else (   # noqa: E731
            0.0 if real(x) == 0.0 else _finite_positive(x))
        v = [None if x == 0.0 else x for x in _per_joint(c_v, n_v, r_v, vals, n, ok)]
    r = real(ratio)
    if r is None or not 0.0 < r <= 1.0:
        _fail(c_r, n_r, r_r, ratio)
    return law, v, r


def rule_code(name):
    return CONFIG_CODES[name]


class EncoderMismatchWarning(UserWarning):
    """The controller was given encoder resolutions other than the arm file's."""


def warn_counts_mismatch(mod, given, stacklevel=3):
    """An EncoderMismatchWarning when `given` counts_per_rev disagree with the generated
    module's ENCODER_COUNTS_PER_REV (the arm file's); the controllers call it."""
    why = counts_mismatch(getattr(mod, "ENCODER_COUNTS_PER_REV", None), given,
                          getattr(mod, "ARM_NAME", "arm"))
    if why:
        import warnings
        warnings.warn(why, EncoderMismatchWarning, stacklevel=stacklevel)


def counts_mismatch(arm_counts, given, arm_name="arm"):
    """The one-line warning text when `given` counts_per_rev (an int or one per joint)
    differs from the arm file's `encoder_counts_per_rev` (`arm_counts`, the generated
    ENCODER_COUNTS_PER_REV; None or 0 entries: not in the arm file), else None."""
    if given is None or arm_counts is None:
        return None
    n = len(arm_counts)
    try:
        g = [given] * n if isinstance(given, (int, float)) else list(given)
    except TypeError:
        return None                   # the rule table reports a malformed value
    diff = [(i, a, b) for i, (a, b) in enumerate(zip(arm_counts, g)) if a and b != a]
    if not diff:
        return None
    shown = ", ".join(f"joint {i + 1}: {b} instead of {a}" for i, a, b in diff[:4])
    more = f" and {len(diff) - 4} more" if len(diff) > 4 else ""
    return (f"{arm_name}: counts_per_rev differs from the arm file's encoder_counts_per_rev "
            f"({shown}{more}): the angles are scaled wrongly unless the arm file is out of "
            "date; fix the arm file (and regenerate) or drop counts_per_rev")
