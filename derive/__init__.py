"""Symbolic derivation and code generation for sensorless impedance control.

Data flow: arm file (armfile) -> symbolic model (kinematics, dynamics,
taskspace) -> expression set (expressions) -> straight-line program (program)
-> backends (backends.python, backends.c) -> generated files (generate).
"""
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
