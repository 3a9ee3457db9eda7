"""Exception types of the runtime. A RuntimeConfigError carries the code of the configuration
rule it breaks (runtime/config_rules.py: the same number the C step returns)."""
from .config_rules import CONFIG_RULES, FRICTION_RULES, POSE_RULES


class RuntimeConfigError(ValueError):
    """An invalid configuration value (gain, period, cut-off, ...). The message names it.

    `code` is the CONFIG_RULES code of the rule broken (the C step returns the same number
    for the same configuration), 0 for checks that exist only in Python (trajectory,
    physical damping, loop settings); `rule` is the rule's name or None."""

    def __init__(self, message, code=0):
        super().__init__(message)
        self.code = code
        self.rule = next((name for c, name, _, _ in CONFIG_RULES + POSE_RULES + FRICTION_RULES
                          if c == code),
                         None)


class ModelLoadError(RuntimeError):
    """The generated arm module could not be found or lacks the expected API."""
