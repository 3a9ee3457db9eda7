"""C backend of the control step: <module>_step.h / <module>_step.c from templates/runtime.

The algorithms (encoder estimators, eq. 8, force estimate, saturation, rate limit, gain
blending, fault latch, the unified strategy, the pose step) are the hand-written C core
runtime/c/ (step_core.h and the parts CORE_PARTS, POSE_PARTS), which this backend copies
verbatim into the two files (docs/runtime.md, "The C step core");
the templates add only what depends on the arm: sizes, defaults, the model calls and the
rows of the configuration rule table. The fault codes (runtime/faults.py) and the
configuration rules (runtime/config_rules.py CONFIG_RULES) are read from those two data-only
modules, so C and Python cannot drift apart. No generated file is read back: the generator
passes the arm's metadata (`StepMeta`) from what it has in memory.

CONFIG_FIELDS and STATUS_FIELDS describe the structs shared with the caller (declared in
runtime/c/step_core.h): the defaults come from CONFIG_FIELDS, tests/cstep_binding.py builds
ctypes layouts from both, and tests/test_step_core.py checks them against the C layout,
offset by offset. Type "real" is <PREFIX>_REAL, the scalar chosen by --c-scalar.
"""
from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass, field
from importlib import resources

from .c import c_literal
from .job import Backend, RenderJob
from .ops import c_suffix
from .preamble import preamble

# (name, C type, per joint, comment); config defaults come from runtime.config_rules.CONFIG_DEFAULTS
CONFIG_FIELDS = (
    ("period", "real", False, "s, control period (paper: 0.0035)"),
    ("f_clock", "real", False, "Hz, edge time-stamp clock (1e6)"),
    ("velocity_cutoff", "real", False, "Hz, 0 < fc < 1/(2 period)"),
    ("accel_cutoff", "real", False, "Hz, 0 < fc < 1/(2 period)"),
    ("decay_tau", "real", False, "s, decay of an overdue pulse-interval estimate"),
    ("max_speed", "real", False, "rad/s, larger count jumps are faults"),
    ("torque_rate_limit", "real", False, "N*m/s, > 0; HUGE_VAL (inf) = no limit"),
    ("blend_time", "real", False, "s, gain blending; 0 = immediate"),
    ("torque_limits", "real", True, "N*m, finite, > 0"),
    ("offsets", "real", True, "rad, q = count * angle_per_count + offset"),
    ("counts_per_rev", "long long", True, "encoder counts per revolution, 1 .. 2^53"),
    ("method", "int", False, "METHOD_PULSE_INTERVAL, _DIFFERENCE or _SINGLE_INTERVAL"),
    ("space", "int", False, "SPACE_*"),
    ("accel_feedback", "int", False, "0: the qdd term of eq. 8 is omitted"),
    ("allow_self_motion", "int", False, "more than 3 joints: 1 accepts accel_feedback"),
    ("force_alignment", "int", False, "1: tau through the acceleration filter for Fe"),
    ("contact_on", "real", False, "N, contact starts above this |Fe_i|"),
    ("contact_off", "real", False, "N, contact ends below this |Fe_i| (< contact_on)"),
    ("onset_time", "real", False, "s, |Fe_i| > contact_on this long starts contact"),
    ("release_time", "real", False, "s, |Fe_i| < contact_off this long ends contact"),
    ("mode", "int", False, "MODE_IMPEDANCE (eq. 8) or MODE_ERROR_ZEROING (eq. 29)"),
    ("clock_min_advance", "real", False, "periods, [0, 1): least tick advance per step"),
    ("clock_max_advance", "real", False, "periods, > 1: largest tick advance per step"),
    ("friction_law", "int", False, "FRICTION_MODEL (0) .. FRICTION_HYBRID (5): runtime/friction.py"),
    ("friction_velocity", "real", True, "rad/s, > 0: the laws' rate band; 0: 4 counts per period"),
    ("friction_ratio", "real", False, "(0, 1]: the hybrid law's share of the band"),
)

# (name, C type, the state field <arm>_step_get reports, comment)
STATUS_FIELDS = (
    ("fault", "int", "s->fault", "latched fault code (FAULT_*), 0 = none"),
    ("fault_joint", "int", "s->fault_joint", "joint of a per-joint fault, else -1"),
    ("damped", "int", "s->fe_damped", "1: the force estimate's damping is active"),
    ("manipulability", "real", "s->fe_manipulability", "w of the force estimate (units of det J)"),
    ("saturated", "unsigned long long", "s->saturated", "bit i: joint i at its torque limit"),
    ("rate_limited", "unsigned long long", "s->rate_limited", "bit i: joint i rate limited"),
    ("steps", "long long", "s->steps", "steps since init"),
)

C_RULE_KINDS = ("period", "finite_positive", "finite_nonnegative", "cutoff", "counts",
                "max_speed", "rate", "limits", "offsets", "method", "space", "self_motion",
                "below_contact_on", "mode", "clock_min", "clock_max", "positive_definite",
                "positive_semidefinite", "friction_law", "friction_velocity", "friction_ratio")
METHOD_CODES = {"pulse_interval": 0, "difference": 1, "single_interval": 2}
MODE_CODES = {"impedance": 0, "error_zeroing": 1}

# float: the scaled principal minors of a semidefinite gain carry rounding of ~1e-7, so the
# float step accepts minors >= -1e-6 (the double step: runtime.config_rules.PSD_TOLERANCE)
FLOAT_PSD_TOLERANCE = 1e-6
# the pose step's test of a reference rotation (R^T R - 1 and det R - 1): double as
# runtime.pose.ROTATION_TOLERANCE; float: the rounding of a float rotation is ~1e-7
ROTATION_TOLERANCE = {"double": 1e-6, "float": 1e-5}


@dataclass
class StepMeta:
    """What the step needs to know about the generated model (from the expression set)."""
    module: str
    n: int
    torque_limits: list
    counts_per_rev: list
    task_spaces: list
    scalar: str = "double"
    provenance: dict = field(default_factory=dict)   # ops, abi
    preamble: str = ""        # the provenance comment's opening lines (backends/preamble.py)


class StepRenderError(ValueError):
    """The arm cannot have a C step (a joint without encoder_counts_per_rev, ...)."""


def _contract():
    """The runtime's data-only contract tables: fault codes and configuration rules."""
    from runtime import config_rules, faults
    return config_rules, faults


_LIT = re.compile(r"STEP_LIT\((\d+(?:\.\d*)?(?:e-?\d+)?)\)")


# The hand-written step core's parts (runtime/c/), in the order the generated <arm>_step.c
# pastes them, one translation unit (runtime/c/step_internal.h describes them); the pose
# space's parts follow for an arm generated with it. step_core.h goes into <arm>_step.h.
CORE_PARTS = ("step_internal.h", "step_filters.c", "step_gains.c", "step_state.c",
              "step_unified.c", "step_estimate.c", "step_friction.c", "step_core.c")
POSE_PARTS = ("step_posture.c", "step_pose.c")


def core_sources() -> dict:
    """The hand-written step core: {file name: text} for step_core.h and every part of
    CORE_PARTS and POSE_PARTS (package data of the runtime package, runtime/c/)."""
    base = resources.files("runtime").joinpath("c")
    return {name: base.joinpath(name).read_text(encoding="utf-8")
            for name in ("step_core.h", *CORE_PARTS, *POSE_PARTS)}


def _parts(core: dict, names, scalar: str) -> list:
    """The parts as the template pastes them: name, instantiated text, sha256 of the source."""
    return [{"name": name, "text": instantiate_core(core[name], scalar),
             "sha256": hashlib.sha256(core[name].encode()).hexdigest()} for name in names]


def instantiate_core(text: str, scalar: str) -> str:
    """The core's text as copied into the generated files: verbatim but for one substitution,
    each literal STEP_LIT(1.0) written out in the scalar (1.0 or 1.0f), so that a float
    build's text holds no double literal. tests/test_step_core.py checks that the
    preprocessed token streams of the source and of the copy are the same."""
    suffix = c_suffix(scalar)
    return _LIT.sub(lambda m: m.group(1) + suffix, text)


def _c_string(text):
    return text.replace("\\", "\\\\").replace('"', '\\"')


def _default_literal(ctype, value, scalar):
    if ctype == "real":
        return c_literal(value, scalar)
    if ctype == "long long":
        return f"{int(value)}LL"
    return str(int(value))


def render_context(meta: StepMeta) -> dict:
    schema, faults = _contract()
    if any(c is None for c in meta.counts_per_rev):
        raise StepRenderError(f"{meta.module}: every joint needs encoder_counts_per_rev "
                              "for the C step")
    module, n, scalar = meta.module, int(meta.n), meta.scalar
    PREFIX = module.upper()
    lit = lambda v: c_literal(v, scalar)   # noqa: E731
    d = schema.CONFIG_DEFAULTS
    defaults = dict(d, method=METHOD_CODES[d["method"]], mode=MODE_CODES[d["mode"]],
                    accel_feedback=int(d["accel_feedback"]),
                    force_alignment=int(d["force_alignment"]),
                    allow_self_motion=int(d["allow_self_motion"]), space=0,
                    friction_law=schema.FRICTION_LAW_CODES[schema.FRICTION_DEFAULTS["friction"]],
                    friction_ratio=schema.FRICTION_DEFAULTS["friction_ratio"])
    per_joint_default = {"torque_limits": "default_limits[i]", "offsets": lit(0.0),
                         "counts_per_rev": "default_counts[i]", "friction_velocity": lit(0.0)}
    config_fields = [{"name": name, "per_joint": per_joint,
                      "default": (per_joint_default[name] if per_joint
                                  else _default_literal(ctype, defaults[name], scalar))}
                     for name, ctype, per_joint, _ in CONFIG_FIELDS]
    rules = []
    for code, name, kind, rule in schema.CONFIG_RULES + schema.FRICTION_RULES:
        if kind not in C_RULE_KINDS:
            raise StepRenderError(f"configuration rule {name}: kind {kind!r} has no C check")
        rules.append({"code": code, "name": name, "kind": kind, "rule": rule,
                      "macro": f"{PREFIX}_CONFIG_{name.upper()}",
                      "message": _c_string(schema.config_rule_message(code))})
    gain_names = {r[1] for r in schema.GAIN_RULES}
    if [(r[1], r[2]) for r in schema.GAIN_RULES] != [
            ("M", "positive_definite"), ("K", "positive_definite"), ("B", "positive_semidefinite")]:
        raise StepRenderError("runtime/config_rules.py GAIN_RULES changed: the step core's "
                              "check_gains (runtime/c/step_gains.c) checks M, K, B in that order")
    pose = "pose" in meta.task_spaces
    pose_rules = [{"code": code, "name": name, "kind": kind, "rule": rule,
                   "macro": f"{PREFIX}_CONFIG_{name.upper()}",
                   "message": _c_string(schema.config_rule_message(code))}
                  for code, name, kind, rule in schema.POSE_RULES] if pose else []
    core = core_sources()
    fault_list = [(k, v) for k, v in vars(faults).items()
                  if k.startswith("FAULT_") and isinstance(v, int)]
    psd = schema.PSD_TOLERANCE if scalar == "double" else FLOAT_PSD_TOLERANCE
    return {"module": module, "prefix": module, "PREFIX": PREFIX, "n": n,
            "guard": f"{PREFIX}_STEP_H", "scalar": scalar, "R": f"{PREFIX}_REAL",
            "f": c_suffix(scalar), "lit": lit,
            "torque_limits": [lit(x) for x in meta.torque_limits],
            "counts_per_rev": [f"{int(c)}LL" for c in meta.counts_per_rev],
            "spaces": list(meta.task_spaces), "faults": fault_list,
            "fault_messages": [(k, v, _c_string(faults.fault_message(v))) for k, v in fault_list],
            "config_fields": config_fields, "rules": rules,
            "config_rules": [r for r in rules if r["name"] not in gain_names],
            "friction_laws": [(k.upper(), v) for k, v in schema.FRICTION_LAW_CODES.items()],
            "core_h": instantiate_core(core["step_core.h"], scalar),
            "core_h_sha256": hashlib.sha256(core["step_core.h"].encode()).hexdigest(),
            "core_parts": _parts(core, CORE_PARTS, scalar),
            "pose": pose, "pose_rules": pose_rules,
            "pose_parts": _parts(core, POSE_PARTS, scalar) if pose else [],
            "rotation_tolerance": lit(ROTATION_TOLERANCE[scalar]),
            "input_limit": f"{faults.INPUT_LIMIT}LL",
            "period_min": lit(schema.PERIOD_MIN),
            "counts_max": f"{int(schema.COUNTS_PER_REV_MAX)}LL",
            "max_jump": lit(schema.MAX_JUMP_COUNTS),
            "psd_tolerance": lit(psd),
            "unified_defaults": _unified_defaults(),
            "abi": meta.provenance.get("abi", "0x0UL"), "provenance": meta.provenance,
            "preamble": meta.preamble}


def _unified_defaults():
    """The unified strategy's default settings (runtime.config_rules.UNIFIED_DEFAULTS, data only;
    phase_margin None -> UNIFIED_PHASE_MARGIN)."""
    from types import SimpleNamespace
    schema, _ = _contract()
    d = dict(schema.UNIFIED_DEFAULTS)
    if d["phase_margin"] is None:
        d["phase_margin"] = schema.UNIFIED_PHASE_MARGIN
    return SimpleNamespace(**d)


def step_spaces(arm) -> list[str]:
    """The task spaces the C step runs: every space of the arm (pose: runtime/c/step_pose.c)."""
    return list(arm.task_spaces)


class CStepBackend(Backend):
    """<module>_step.h / _step.c: the whole control step in C, for an arm with baked
    parameters whose every joint has encoder_counts_per_rev; after the C backend (its
    header's ABI)."""
    name = "c-step"

    def applies(self, job: RenderJob) -> bool:
        arm = job.arm
        return (not job.symbolic and all(j.encoder_counts_per_rev for j in arm.joints)
                and bool(step_spaces(arm)))

    def templates_to_render(self, job: RenderJob) -> list[tuple[str, str]]:
        return [("runtime/step.h.j2", f"{job.module}_step.h"),
                ("runtime/step.c.j2", f"{job.module}_step.c")]

    def meta(self, job: RenderJob, abi: str) -> StepMeta:
        arm, m, ops = job.arm, job.module, job.ops
        spaces = step_spaces(arm)
        per_step = "; ".join(f"{m}_impedance_torque_{s} {ops[f'impedance_torque_{s}']} + "
                             f"{m}_force_estimate_{s} {ops[f'force_estimate_{s}']}"
                             for s in spaces)
        pre = preamble(job, "c", label="C step backend", see=f"{m}.h", extra=(
            f"Operations per step: {per_step} (one space per step), plus the estimator, "
            "filter and safety logic of the step core (not counted).",))
        return StepMeta(m, arm.n, [j.torque_limit for j in arm.joints],
                        [j.encoder_counts_per_rev for j in arm.joints], spaces,
                        scalar=job.c_scalar, provenance={"ops": ops, "abi": abi},
                        preamble=pre)

    def render(self, env, job: RenderJob, files: dict) -> dict:
        header = files[f"{job.module}.h"]
        key = f"#define {job.module.upper()}_ABI "
        abi = header[header.index(key) + len(key):].split("\n", 1)[0].strip()
        cenv = env.overlay()
        ctx = render_context(self.meta(job, abi))
        return {name: cenv.get_template(t).render(**ctx)
                for t, name in self.templates_to_render(job)}


def render_step(env, meta: StepMeta) -> tuple[str, str]:
    """(header, source) of <module>_step.h / .c for a StepMeta (tests and tools that have
    no RenderJob), rendered with the generator's jinja2 environment."""
    ctx = render_context(meta)
    return (env.get_template("runtime/step.h.j2").render(**ctx),
            env.get_template("runtime/step.c.j2").render(**ctx))
