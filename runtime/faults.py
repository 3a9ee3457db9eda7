"""Fault codes shared by the Python and C control steps (same numbers in both).

While a fault is latched the step outputs zero torque on every joint (the documented safe
value: a free direct-drive arm, no stored controller energy) and Fe = 0 until reset.
"""

FAULT_NONE = 0
FAULT_INPUT_NONFINITE = 1       # a NaN or infinite time, count or edge time stamp
FAULT_CLOCK_BACKWARDS = 2       # the sample clock (ticks) went backwards
FAULT_EDGE_BACKWARDS = 3        # an edge time stamp went backwards
FAULT_EDGE_IN_FUTURE = 4        # an edge time stamp later than the sample time
FAULT_COUNT_WITHOUT_EDGE = 5    # the count changed but the edge time stamp did not
FAULT_ENCODER_JUMP = 6          # more counts in one period than max_speed allows
FAULT_REFERENCE_NONFINITE = 7   # the reference trajectory returned NaN/inf
FAULT_TORQUE_NONFINITE = 8      # eq. 8 or the force estimate produced NaN/inf
FAULT_EXTERNAL = 9              # raised by the user (trip())
FAULT_INPUT_RANGE = 10          # a count or tick outside +-INPUT_LIMIT (or a time beyond a double)
FAULT_INPUT_INVALID = 11        # Python only: wrong number of values, a fractional count, not a number
FAULT_LOOP_STOPPED = 12         # runtime.loop: run() returned; zero torque was written
FAULT_LOOP_EXCEPTION = 13       # runtime.loop: an exception (or Ctrl-C) ended the loop
FAULT_ESTIMATE_NONFINITE = 14   # the unified strategy's object estimate became NaN/inf
FAULT_CLOCK_STALE = 15          # now_ticks advanced by less than clock_min_advance or more
                                # than clock_max_advance periods (a frozen or jumping clock)

# Counts, now_ticks and edge_ticks must lie in [-INPUT_LIMIT, INPUT_LIMIT]: then every
# difference the estimator forms fits a signed 64-bit integer (the C step's long long).
INPUT_LIMIT = 2 ** 62 - 1

FAULT_MESSAGES = {
    FAULT_NONE: "no fault",
    FAULT_INPUT_NONFINITE: "non-finite input (NaN or inf in time, counts or edge time stamps)",
    FAULT_CLOCK_BACKWARDS: "sample clock went backwards",
    FAULT_EDGE_BACKWARDS: "encoder edge time stamp went backwards",
    FAULT_EDGE_IN_FUTURE: "encoder edge time stamp is later than the sample time",
    FAULT_COUNT_WITHOUT_EDGE: "encoder count changed without a new edge time stamp",
    FAULT_ENCODER_JUMP: "encoder count jumped by more than max_speed allows in one period",
    FAULT_REFERENCE_NONFINITE: "reference trajectory returned a non-finite value",
    FAULT_TORQUE_NONFINITE: "eq. 8 torque or force estimate is non-finite",
    FAULT_EXTERNAL: "tripped externally",
    FAULT_INPUT_RANGE: "input out of range (a count or clock tick beyond +-(2^62 - 1))",
    FAULT_INPUT_INVALID: "invalid input (wrong number of values, a non-integer count or tick, "
                         "or a time that is not a number)",
    FAULT_LOOP_STOPPED: "control loop ended; zero torque written",
    FAULT_LOOP_EXCEPTION: "control loop stopped by an exception; zero torque written",
    FAULT_ESTIMATE_NONFINITE: "object impedance estimate (unified strategy) is non-finite",
    FAULT_CLOCK_STALE: "sample clock froze or jumped",
}


def fault_message(code: int) -> str:
    return FAULT_MESSAGES.get(code, f"unknown fault {code}")
