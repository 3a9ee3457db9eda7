"""What every backend renders from, and the protocol a backend follows.

A `RenderJob` is the generator's whole output decision for one arm: the arm, the chosen
(lowered) program of every function, the options. A backend declares the files it renders
from a job (`templates_to_render`: (template under templates/, output file name) pairs, in
the spirit of SymForce's backends) and renders them (`render`); derive/render.py runs the
backends in order, each seeing the files the earlier ones produced (the C step needs the C
header's ABI). Every file opens with the same provenance block (backends/preamble.py).
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RenderJob:
    arm: object               # derive.armfile.Arm
    arm_file: str             # the arm file's path as the headers show it
    module: str               # file and symbol prefix
    symbolic: bool            # link parameters as a runtime vector p
    formulation: str          # what was asked: auto, closed or recursive
    programs: tuple           # lowered programs (derive.program.Program), call order
    param_names: tuple = ()
    param_values: tuple = ()
    c_scalar: str = "double"  # <PREFIX>_REAL
    c_route: str = "printer"  # printer or casadi
    generator: str = ""
    version: str = ""

    @property
    def formulations(self) -> list[str]:
        """The formulations the chosen programs were picked from."""
        return sorted({k for p in self.programs for k in (p.alternatives or {})})

    @property
    def total_ops(self) -> int:
        return sum(p.n_ops for p in self.programs)

    @property
    def ops(self) -> dict:
        return {p.fn.name: p.n_ops for p in self.programs}

    def common(self) -> dict:
        """The template context every backend shares."""
        arm = self.arm
        return {"generator": self.generator, "version": self.version, "arm": arm,
                "arm_file": self.arm_file, "n": arm.n, "symbolic": self.symbolic,
                "module": self.module, "param_names": list(self.param_names),
                "param_values": list(self.param_values), "total_ops": self.total_ops,
                "formulation": self.formulation, "formulations": self.formulations}


class Backend:
    """One target: the files it renders from a job. Subclasses set `name`, implement
    `templates_to_render` and `context`; `render` may be overridden where one file needs
    another's text (the C header's ABI)."""
    name = ""

    def applies(self, job: RenderJob) -> bool:
        """Whether this backend has anything to render for the job."""
        return True

    def templates_to_render(self, job: RenderJob) -> list[tuple[str, str]]:
        raise NotImplementedError

    def context(self, job: RenderJob, files: dict) -> dict:
        raise NotImplementedError

    def render(self, env, job: RenderJob, files: dict) -> dict:
        """{file name: text}; `files` holds what the earlier backends rendered."""
        ctx = self.context(job, files)
        return {name: env.get_template(template).render(**ctx)
                for template, name in self.templates_to_render(job)}
