"""Symbolic derivation and code generation for sensorless impedance control.

Data flow: arm file (armfile) -> symbolic model (kinematics, dynamics,
taskspace) -> expression set (expressions) -> straight-line program (program)
-> backends (backends.python, backends.c) -> generated files (generate).
"""
from __future__ import annotations

GENERATOR_NAME = "tachi-impedance derive"
GENERATOR_VERSION = "0.1.0"

CORE_DEPENDENCIES = ("numpy", "scipy", "sympy", "casadi", "jinja2")


def missing_dependency(e: ModuleNotFoundError, prog: str) -> int:
    """One line for a core dependency this interpreter lacks (the CLIs exit 2 with it);
    any other missing module is re-raised."""
    import sys
    name = (e.name or "").split(".")[0]
    if name not in CORE_DEPENDENCIES:
        raise e
    print(f"{prog}: this Python ({sys.executable}) has no {name!r}: run it with the project's "
          f"environment, .venv/bin/python -m {prog} ... (`make derive` creates .venv), or "
          "`pip install .` into this one", file=sys.stderr)
    return 2


def run_cli(prog: str, run, module: str | None = None, memory_hint: str = "") -> int:
    """run() as a command `prog`: Ctrl-C exits 130; a missing core dependency (named for
    `python -m module`), no memory or input nested too deeply give one line on stderr and
    exit 2, never a traceback."""
    import sys
    try:
        return run()
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except ModuleNotFoundError as e:
        return missing_dependency(e, module or prog)
    except MemoryError:
        print(f"error: {prog}: out of memory{memory_hint}", file=sys.stderr)
        return 2
    except RecursionError:
        print(f"error: {prog}: input nested too deeply to process", file=sys.stderr)
        return 2
