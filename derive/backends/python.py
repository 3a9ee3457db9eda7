"""Python backend: one dependency-free module (imports only `math`).

Every function takes plain sequences of floats and returns a list, or writes
into `out` (any mutable sequence of the right length) when it is given, so a
control loop can reuse its buffers. Functions with several outputs take
`out_<name>` buffers and return a tuple.
"""
from __future__ import annotations

from ..program import Program
from .base import Printer
from .ops import PY_MATH_NAMES, python_templates


class PythonPrinter(Printer):
    templates = python_templates()
    math_names = PY_MATH_NAMES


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
