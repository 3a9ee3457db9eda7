"""Rendering: the chosen programs -> the text of every generated file, in memory.

`render()` builds one `RenderJob` (backends/job.py) and runs the backends in BACKENDS
order, each rendering the files it declares (`templates_to_render`) with one jinja2
environment rooted at templates/ (free text escaped for the file it lands in:
backends/escape.py); a backend sees the files rendered before it. `check_files()`
compiles the result (the Python, and the C with the strict flags) before anything is
written. Nothing here touches the output folder.
"""
from __future__ import annotations

import importlib.resources
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

from . import GENERATOR_NAME, GENERATOR_VERSION
from .armfile import Arm
from .backends.cflags import C_FLAGS, C_FLOAT_FLAGS
from .manifest import interface
from .selection import build_programs

#: templates/ (package data: derive/templates is a symlink to the top-level folder)
TEMPLATES = Path(str(importlib.resources.files("derive") / "templates"))


def environment():
    """The jinja2 environment every backend renders with: templates/ as its root, strict
    undefined names, trailing newlines kept, the escape filters."""
    import jinja2

    from .backends.escape import FILTERS
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES)),
                             undefined=jinja2.StrictUndefined, keep_trailing_newline=True,
                             trim_blocks=False, lstrip_blocks=False, autoescape=False)
    env.filters.update(FILTERS)
    return env


def backends(job, abi_options: dict) -> list:
    """The backends, in render order: Python, C (header, then source), URDF, C step (reads
    the C header's ABI)."""
    from .backends.c import CBackend
    from .backends.cstep import CStepBackend
    from .backends.python import PythonBackend
    from .backends.urdf import UrdfBackend
    return [PythonBackend(), CBackend(job.module, scalar=job.c_scalar, abi_options=abi_options),
            UrdfBackend(), CStepBackend()]


def render_job(job, abi_options: dict) -> dict:
    """{file name: text} of every backend that applies to the job."""
    env = environment()
    files: dict = {}
    for b in backends(job, abi_options):
        if b.applies(job):
            files.update(b.render(env, job, files))
    return files


def render(arm: Arm, arm_file: str, module: str, symbolic: bool, timings: dict,
           c_route: str = "printer", formulation: str = "auto", progress=None,
           notes: list | None = None, c_scalar: str = "double",
           abi_options: dict | None = None) -> tuple[dict, dict, dict]:
    """Derive and render all files in memory. Returns (files, op counts, interface).

    c_scalar: the C scalar type, "double" or "float" (<PREFIX>_REAL in every C file).
    abi_options: the options that enter the C header's ABI (derive.generate.options)."""
    from .backends.job import RenderJob

    progs, op_table, (param_names, param_values) = build_programs(
        arm, symbolic, formulation, timings, progress, notes)
    for p in progs:
        p.alternatives = op_table[p.fn.name]
    t = time.perf_counter()
    job = RenderJob(arm=arm, arm_file=arm_file, module=module, symbolic=symbolic,
                    formulation=formulation, programs=tuple(progs),
                    param_names=tuple(param_names), param_values=tuple(param_values),
                    c_scalar=c_scalar, c_route=c_route, generator=GENERATOR_NAME,
                    version=GENERATOR_VERSION)
    files = render_job(job, abi_options if abi_options is not None else {})
    timings["codegen"] = time.perf_counter() - t
    return files, job.ops, interface(progs)


def check_files(files: dict, module: str, timings: dict, c_scalar: str = "double") -> bool:
    """Compile-check the rendered code; raise RuntimeError with the compiler's words.
    A float build is also checked with -Wdouble-promotion (no implicit double). Returns
    False when no C compiler was found (the C was then not checked)."""
    compile(files[f"{module}.py"], f"{module}.py", "exec")
    cc = shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")
    if not cc:
        return False
    flags = C_FLAGS + (C_FLOAT_FLAGS if c_scalar == "float" else [])
    with tempfile.TemporaryDirectory() as d:
        for name, text in files.items():
            if name.endswith((".h", ".c")):
                Path(d, name).write_text(text)
        # every translation unit at once (the model and the step take similar times), the
        # first failure in file-name order reported
        procs = [(src, subprocess.Popen([cc, *flags, "-c", src, "-o", src[:-2] + ".o"], cwd=d,
                                        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                        text=True))
                 for src in sorted(n for n in files if n.endswith(".c"))]
        failed = []
        for src, p in procs:
            err = p.communicate()[1]
            if p.returncode != 0:
                failed.append((src, err))
        if failed:
            src, err = failed[0]
            raise RuntimeError(f"generated {src} does not compile cleanly:\n{err}")
    return True


