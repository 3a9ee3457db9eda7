"""Exception types of the runtime. User-input problems raise these with a clear message."""


class RuntimeConfigError(ValueError):
    """An invalid configuration value (gain, period, cut-off, ...). The message names it."""


class ModelLoadError(RuntimeError):
    """The generated arm module could not be found or lacks the expected API."""
