"""manifest.json: what was generated, from which inputs, and the machine-readable interface.

The interface lists every generated function with its ports in call order (name, size,
unit, meaning: the ports carry their unit from where they are defined, derive/ports.py),
its op count and breakdown, and the formulation chosen. The tests, the bench and the
runtime's C binding read it instead of parsing generated text.
"""
from __future__ import annotations

import hashlib
import json

from . import GENERATOR_NAME, GENERATOR_VERSION
from .armfile import Arm
from .ports import function_space

OP_KINDS = ("add", "mul", "div", "trig", "sqrt", "other")


def interface(progs) -> dict:
    """The machine-readable interface of the generated functions: for each function its
    ports (name, size, unit, meaning) in call order, op count and formulation. Matrices are
    row-major; all values SI."""
    out = {}
    for p in progs:
        fn = p.fn
        space = function_space(fn.name)
        ports = lambda ps: [{"name": x.name, "size": x.size, "unit": x.unit,   # noqa: E731
                             "doc": x.doc} for x in ps]
        out[fn.name] = {"doc": fn.doc, "inputs": ports(fn.inputs), "outputs": ports(fn.outputs),
                        "ops": p.n_ops, "op_breakdown": {k: p.ops.get(k, 0) for k in OP_KINDS},
                        "formulation": getattr(p, "formulation", None),
                        "alternatives": dict(sorted(getattr(p, "alternatives", {}).items())),
                        "space": space,
                        # C return value: the forward dynamics report a failed factorisation
                        "c_returns": "int <PREFIX>_FD_*" if fn.name.startswith("forward_dynamics")
                        else "void"}
    return out


def manifest_text(arm: Arm, arm_file: str, module: str, opts: dict, files: dict, ops: dict,
                  functions: dict | None = None) -> str:
    """manifest.json: what was generated, from which inputs, and the interface (read by the
    tests, the bench and the C-step binding instead of parsing generated text). The source
    fingerprint is not in it (see STAMP), so it changes only when an artefact changes."""
    data = {
        "generator": GENERATOR_NAME, "version": GENERATOR_VERSION, "module": module,
        "arm": arm.name, "arm_file": arm_file, "arm_sha256": arm.sha256,
        "options": opts, "n_joints": arm.n, "task_spaces": list(arm.task_spaces),
        "c_scalar": opts.get("c_scalar", "double"),
        "joints": [{"name": j.name, "torque_limit": j.torque_limit,
                    "encoder_counts_per_rev": j.encoder_counts_per_rev} for j in arm.joints],
        "functions": functions or {},
        "ops": ops, "files": {k: hashlib.sha256(v.encode()).hexdigest()
                              for k, v in sorted(files.items())},
    }
    return json.dumps(data, indent=2, sort_keys=True) + "\n"


