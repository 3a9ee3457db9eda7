"""Python backend: one dependency-free module (imports only `math`).

Every function takes plain sequences of floats and returns a list, or writes
into `out` (any mutable sequence of the right length) when it is given, so a
control loop can reuse its buffers. Functions with several outputs take
`out_<name>` buffers and return a tuple.
"""
from __future__ import annotations

from ..program import Program
from .base import Printer


class PythonPrinter(Printer):
    templates = {
        "add": "({} + {})", "sub": "({} - {})", "mul": "({} * {})", "div": "({} / {})",
        "neg": "(-{})", "sq": "({0} * {0})", "twice": "(2.0 * {})", "inv": "(1.0 / {})",
        "sin": "sin({})", "cos": "cos({})", "tan": "tan({})", "atan2": "atan2({}, {})",
        "atan": "atan({})", "asin": "asin({})", "acos": "acos({})", "tanh": "tanh({})",
        "exp": "exp({})", "log": "log({})", "sqrt": "sqrt({})", "fabs": "abs({})",
        "sign": "(1.0 if {0} > 0.0 else (-1.0 if {0} < 0.0 else 0.0))", "fmax": "max({}, {})",
        "fmin": "min({}, {})", "lt": "(1.0 if {} < {} else 0.0)",
        "le": "(1.0 if {} <= {} else 0.0)", "if_else_zero": "({1} if {0} else 0.0)",
        "remainder": "remainder({}, {})", "floor": "float(floor({}))", "pow": "({} ** {})",
        "copysign": "copysign({}, {})", "hypot": "hypot({}, {})",
    }
    math_names = ("sin", "cos", "tan", "atan2", "atan", "asin", "acos", "tanh", "exp", "log",
                  "sqrt", "remainder", "floor", "copysign", "hypot")


class PythonBackend:
    """Config and rendering for the Python target."""
    name = "python"
    template = "python/module.py.j2"

    def __init__(self):
        self.printer = PythonPrinter()

    def file_names(self, module: str) -> list[str]:
        return [f"{module}.py"]

    def function_context(self, prog: Program) -> dict:
        body = self.printer.body(prog)
        fn = prog.fn
        outs = [(p.name, p.size) for p in fn.outputs]
        return {"name": fn.name, "doc": fn.doc, "inputs": fn.inputs, "outputs": fn.outputs,
                "body": body, "ops": prog.ops, "n_ops": prog.n_ops,
                "formulation": prog.formulation, "alternatives": prog.alternatives, "multi": len(outs) > 1}

    def used_math(self, bodies) -> list[str]:
        names = set()
        for b in bodies:
            text = " ".join(e for _, e in b.statements) + " ".join(
                x for port in b.outputs for x in port)
            for m in self.printer.math_names:
                if m + "(" in text:
                    names.add(m)
        return sorted(names)
