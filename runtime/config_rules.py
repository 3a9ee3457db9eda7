"""The configuration schema of the control step: its rules, codes and defaults (data only).

`CONFIG_RULES` is the one table of configuration rules. The Python controller
(runtime/config.py) and the generated C step (templates/runtime/step.c.j2, rendered by
derive/backends/cstep.py) both check them in this order and report the first rule broken by its
code: `RuntimeConfigError.code` in Python, the return value of `<arm>_step_init` and
`<arm>_step_set_impedance` in C (`<ARM>_CONFIG_<NAME>`; 0 = valid). Each kind has one
implementation per language; tests/test_safety_runtime.py feeds the same table of invalid
configurations to both and a property test fuzzes configurations through both.
"""

# Numbers used by the rules (also written into the C step).
PERIOD_MIN = 1e-9               # s; the control period must be >= this (1 / period is finite)
COUNTS_PER_REV_MAX = 2 ** 53    # counts per revolution: integers up to 2^53 (exact in double)
MAX_JUMP_COUNTS = 2.0 ** 52     # max_speed * period in counts must not exceed this
PSD_TOLERANCE = 1e-12           # semidefinite: scaled principal minors >= -PSD_TOLERANCE

# (code, name, kind, rule). `name` is the configuration field (or gain) the rule is about;
# `kind` selects the check (one implementation in runtime/config.py, one in step.c.j2);
# `rule` completes "<name> must be ...". Codes are the C return values.
CONFIG_RULES = (
    (1, "period", "period", "a finite number of seconds >= 1e-9"),
    (2, "f_clock", "finite_positive", "a finite number of Hz > 0"),
    (3, "velocity_cutoff", "cutoff", "a finite cut-off in Hz with 0 < fc < 1 / (2 period)"),
    (4, "accel_cutoff", "cutoff", "a finite cut-off in Hz with 0 < fc < 1 / (2 period)"),
    (5, "decay_tau", "finite_positive", "a finite number of seconds > 0"),
    (6, "counts_per_rev", "counts", "an integer in 1 .. 2^53 for every joint"),
    (7, "max_speed", "max_speed",
     "a finite number of rad/s > 0 with max_speed * period <= 2^52 counts for every joint"),
    (8, "torque_rate_limit", "rate", "a number of N*m/s > 0 (+inf, None in Python: no limit)"),
    (9, "blend_time", "finite_nonnegative", "a finite number of seconds >= 0"),
    (10, "torque_limits", "limits", "a finite number of N*m > 0 for every joint"),
    (11, "offsets", "offsets", "a finite angle in rad for every joint"),
    (12, "method", "method", "pulse_interval (0), difference (1) or single_interval (2)"),
    (13, "space", "space", "a task space the arm was generated for"),
    (14, "accel_feedback", "self_motion",
     "off on an arm with more than 3 joints, unless allow_self_motion (eq. 8 with "
     "acceleration feedback cancels the arm's inertia in the null space of J)"),
    (15, "contact_on", "finite_positive", "a finite force in N > 0"),
    (16, "contact_off", "below_contact_on",
     "a finite force in N with 0 < contact_off < contact_on (hysteresis)"),
    (17, "onset_time", "finite_nonnegative", "a finite number of seconds >= 0"),
    (18, "release_time", "finite_nonnegative", "a finite number of seconds >= 0"),
    (19, "mode", "mode", "impedance (0, eq. 8) or error_zeroing (1, eq. 29)"),
    (20, "clock_min_advance", "clock_min", "in [0, 1) periods"),
    (21, "clock_max_advance", "clock_max", "> 1 period (inf: none)"),
    (22, "M", "positive_definite", "finite, with a positive definite symmetric part"),
    (23, "K", "positive_definite", "finite, with a positive definite symmetric part"),
    (24, "B", "positive_semidefinite", "finite, with a positive semidefinite symmetric part"),
)

# Defaults (Python keyword defaults and the C step's <arm>_step_config_default). The torque
# limits and counts per revolution default to the arm file's, offsets to 0, space to the
# first generated task space.
CONFIG_DEFAULTS = {"period": 0.0035, "f_clock": 1e6, "velocity_cutoff": 40.0,
                   "accel_cutoff": 20.0, "decay_tau": 0.01, "max_speed": 50.0,
                   "torque_rate_limit": 5000.0, "blend_time": 0.1, "method": "pulse_interval",
                   "accel_feedback": True, "allow_self_motion": False,
                   "force_alignment": True, "contact_on": 2.5, "contact_off": 1.25,
                   "onset_time": 0.01, "release_time": 0.05, "mode": "impedance",
                   "clock_min_advance": 0.5, "clock_max_advance": 100.0}

# The stale-sensor watchdog (rules 20-21): from one step to the next, now_ticks must advance
# by at least clock_min_advance * T * f_clock and at most clock_max_advance * T * f_clock
# ticks. A frozen clock (a stuck encoder board, a dead bus, a driver returning its last
# frame) or a jump latches FAULT_CLOCK_STALE. The defaults accept the missed deadlines of a
# loaded machine (a late step is a 2 T gap) and catch a frozen clock at its first repeated
# sample.

# Settings of the unified strategy (runtime.unified; the C step's <arm>_step_unified_default).
# phase_margin None: UNIFIED_PHASE_MARGIN; compute_delay None: one control period.
UNIFIED_DEFAULTS = {"window": 1.0, "forgetting": 0.999, "confidence": 0.05, "min_samples": 20,
                    "retune_change": 0.1, "B_min": 0.0, "compute_delay": None,
                    "phase_margin": None, "prior_sd": (5.0, 300.0, 1e5, 50.0)}
UNIFIED_PHASE_MARGIN = 1.0471975511965976   # rad, pi / 3 (runtime.unified explains why)

# Rules of the pose space only (runtime/pose.py, runtime/nullspace.py; in C the pose step's
# <arm>_step_pose_init, _pose_set_q_null and _pose_check_reference, runtime/c/step_pose.c):
# values that are not fields of the configuration struct. Same (code, name, kind, rule).
POSE_RULES = (
    (25, "X_hold", "pose_reference",
     "a pose [p (m), R]: p finite, R a rotation (orthonormal, det +1, to 1e-6)"),
    (26, "q_null", "posture", "one finite angle in rad per joint"),
    (27, "nullspace", "posture_gains",
     "a finite stiffness (N*m/rad) and damping (N*m*s/rad) >= 0 per joint"),
)

# The Coulomb-friction compensation (runtime/friction.py, the `friction=` setting, checked by
# runtime.config.check_friction; in C the configuration's friction_law, friction_velocity and
# friction_ratio, checked by check_config after CONFIG_RULES but the gains, in
# <arm>_step_init and _pose_init). Same (code, name, kind, rule).
FRICTION_RULES = (
    (28, "friction", "friction_law",
     "one of model (0), sign (1), none (2), deadband (3), tanh (4), hybrid (5)"),
    (29, "friction_velocity", "friction_velocity",
     "a finite rate in rad/s > 0 for every joint (scalar in Python), or 0 / None: "
     "4 counts per period"),
    (30, "friction_ratio", "friction_ratio", "a number in (0, 1]"),
)
FRICTION_LAW_CODES = {"model": 0, "sign": 1, "none": 2, "deadband": 3, "tanh": 4, "hybrid": 5}
FRICTION_DEFAULTS = {"friction": "model", "friction_velocity": None, "friction_ratio": 0.1}

CONFIG_OK = 0
CONFIG_CODES = {name: code for code, name, _, _ in CONFIG_RULES + POSE_RULES + FRICTION_RULES}
GAIN_RULES = tuple(r for r in CONFIG_RULES if r[1] in ("M", "K", "B"))   # M, K, B


def config_rule_message(code: int) -> str:
    """'<name> must be <rule>' for a rule code ('' for 0)."""
    for c, name, _, rule in CONFIG_RULES + POSE_RULES + FRICTION_RULES:
        if c == code:
            return f"{name} must be {rule}"
    return "" if code == CONFIG_OK else f"unknown configuration error {code}"
