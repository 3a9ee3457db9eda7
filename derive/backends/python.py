"""Python backend: one dependency-free module (imports only `math`).

Every function takes plain sequences of floats and returns a list, or writes
into `out` (any mutable sequence of the right length) when it is given, so a
control loop can reuse its buffers. Functions with several outputs take
`out_<name>` buffers and return a tuple.
"""
from __future__ import annotations

from ..program import Program
from .base import Printer
from .job import Backend, RenderJob
from .ops import PY_MATH_NAMES, python_templates
from .preamble import preamble


class PythonPrinter(Printer):
    templates = python_templates()
    math_names = PY_MATH_NAMES


class PythonBackend(Backend):
    """Config and rendering for the Python target: <module>.py."""
    name = "python"

    def __init__(self):
        self.printer = PythonPrinter()

    def templates_to_render(self, job: RenderJob) -> list[tuple[str, str]]:
        return [("python/module.py.j2", f"{job.module}.py")]

    def context(self, job: RenderJob, files: dict) -> dict:
        fns = [self.function_context(p) for p in job.programs]
        return dict(job.common(), functions=fns,
                    math_names=self.used_math([f["body"] for f in fns]),
                    preamble=preamble(job, "py", table=True))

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
