"""C backend: a C99 header and source, every symbol prefixed by the arm name.

Functions take `const double` arrays and write caller-owned output arrays.
No malloc, no static mutable state: reentrant and safe in a real-time thread.
Only <math.h> is used (link with -lm).
"""
from __future__ import annotations

from ..program import Program
from .base import Printer


class CPrinter(Printer):
    templates = {
        "add": "({} + {})", "sub": "({} - {})", "mul": "({} * {})", "div": "({} / {})",
        "neg": "(-{})", "sq": "({0} * {0})", "twice": "(2.0 * {})", "inv": "(1.0 / {})",
        "sin": "sin({})", "cos": "cos({})", "tan": "tan({})", "atan2": "atan2({}, {})",
        "atan": "atan({})", "asin": "asin({})", "acos": "acos({})", "tanh": "tanh({})",
        "exp": "exp({})", "log": "log({})", "sqrt": "sqrt({})", "fabs": "fabs({})",
        "sign": "((double)(({0} > 0.0) - ({0} < 0.0)))", "fmax": "fmax({}, {})",
        "fmin": "fmin({}, {})", "lt": "(({} < {}) ? 1.0 : 0.0)",
        "le": "(({} <= {}) ? 1.0 : 0.0)", "if_else_zero": "(({0} != 0.0) ? {1} : 0.0)",
        "remainder": "remainder({}, {})", "floor": "floor({})", "pow": "pow({}, {})",
        "copysign": "copysign({}, {})", "hypot": "hypot({}, {})",
    }

    def literal(self, v: float) -> str:
        r = super().literal(v)
        return r if any(ch in r for ch in ".e") else r + ".0"


class CBackend:
    """Config and rendering for the C target."""
    name = "c"
    templates = ("c/header.h.j2", "c/source.c.j2")

    def __init__(self):
        self.printer = CPrinter()

    def file_names(self, module: str) -> list[str]:
        return [f"{module}.h", f"{module}.c"]

    def function_context(self, prog: Program) -> dict:
        fn = prog.fn
        return {"name": fn.name, "doc": fn.doc, "inputs": fn.inputs, "outputs": fn.outputs,
                "body": self.printer.body(prog), "ops": prog.ops, "n_ops": prog.n_ops}
