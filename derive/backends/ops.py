"""The one operator table of the printers: op -> (Python form, C form).

Both forms are `str.format` templates over the printed arguments. The C form is written
once for every scalar type with two markers that `c_templates(scalar)` resolves:

* `@f` after a <math.h> function name: nothing for double, `f` for float (sinf, sqrtf, ...);
* `@L` after a literal: nothing for double, `f` for float (`2.0f`), so a float build
  never promotes to double implicitly (-Wdouble-promotion clean);
* `@S` the scalar type in a cast (double, float).
"""
from __future__ import annotations

OPS = {
    "add": ("({} + {})", "({} + {})"),
    "sub": ("({} - {})", "({} - {})"),
    "mul": ("({} * {})", "({} * {})"),
    "div": ("({} / {})", "({} / {})"),
    "neg": ("(-{})", "(-{})"),
    "sq": ("({0} * {0})", "({0} * {0})"),
    "twice": ("(2.0 * {})", "(2.0@L * {})"),
    "inv": ("(1.0 / {})", "(1.0@L / {})"),
    "sin": ("sin({})", "sin@f({})"),
    "cos": ("cos({})", "cos@f({})"),
    "tan": ("tan({})", "tan@f({})"),
    "atan2": ("atan2({}, {})", "atan2@f({}, {})"),
    "atan": ("atan({})", "atan@f({})"),
    "asin": ("asin({})", "asin@f({})"),
    "acos": ("acos({})", "acos@f({})"),
    "tanh": ("tanh({})", "tanh@f({})"),
    "exp": ("exp({})", "exp@f({})"),
    "log": ("log({})", "log@f({})"),
    "sqrt": ("sqrt({})", "sqrt@f({})"),
    "fabs": ("abs({})", "fabs@f({})"),
    "sign": ("(1.0 if {0} > 0.0 else (-1.0 if {0} < 0.0 else 0.0))",
             "((@S)(({0} > 0.0@L) - ({0} < 0.0@L)))"),
    "fmax": ("max({}, {})", "fmax@f({}, {})"),
    "fmin": ("min({}, {})", "fmin@f({}, {})"),
    "lt": ("(1.0 if {} < {} else 0.0)", "(({} < {}) ? 1.0@L : 0.0@L)"),
    "le": ("(1.0 if {} <= {} else 0.0)", "(({} <= {}) ? 1.0@L : 0.0@L)"),
    "if_else_zero": ("({1} if {0} else 0.0)", "(({0} != 0.0@L) ? {1} : 0.0@L)"),
    "remainder": ("remainder({}, {})", "remainder@f({}, {})"),
    "floor": ("float(floor({}))", "floor@f({})"),
    "pow": ("({} ** {})", "pow@f({}, {})"),
    "copysign": ("copysign({}, {})", "copysign@f({}, {})"),
    "hypot": ("hypot({}, {})", "hypot@f({}, {})"),
}

# the `math` names the Python forms may call (imported by the generated module as used)
PY_MATH_NAMES = ("sin", "cos", "tan", "atan2", "atan", "asin", "acos", "tanh", "exp", "log",
                 "sqrt", "remainder", "floor", "copysign", "hypot")

C_SCALARS = ("double", "float")


def c_suffix(scalar: str) -> str:
    """The <math.h> function and literal suffix of a C scalar type."""
    if scalar not in C_SCALARS:
        raise ValueError(f"C scalar must be one of {C_SCALARS}, got {scalar!r}")
    return "f" if scalar == "float" else ""


def resolve_c(form: str, scalar: str) -> str:
    sfx = c_suffix(scalar)
    return form.replace("@f", sfx).replace("@L", sfx).replace("@S", scalar)


def python_templates() -> dict:
    return {op: py for op, (py, _) in OPS.items()}


def c_templates(scalar: str = "double") -> dict:
    return {op: resolve_c(c, scalar) for op, (_, c) in OPS.items()}
