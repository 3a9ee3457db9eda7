"""The engine="c" step's compiled common path (runtime.cstep_call.hot_step, each
controller's `step`) against the class's general step it falls back to: the same outcome,
bit for bit, for well-formed and bad inputs and references, with either estimator; and a
clean step takes the compiled path (never the general one)."""
import math

import numpy as np
import pytest

from runtime import faults
from runtime.controller import ImpedanceController
from runtime.cstep_call import hot_step
from runtime.model import load_generated
from runtime.trajectory import Constant, MinimumJerk
from runtime_test_support import ensure_c_library

PY = load_generated("tachi_dd3", backend="python")
X = PY.fk_cartesian([0.2, 0.6, -1.2])
BIG = 2 ** 1100


@pytest.fixture(scope="module", autouse=True)
def lib():
    return ensure_c_library()


class Ref:
    """MinimumJerk, and from t_bad on a reference value `bad` on axis 1 (or a raise)."""

    def __init__(self, bad=None, t_bad=0.006):
        self.mj = MinimumJerk(X, [X[0] - 0.05, X[1] + 0.05, X[2] + 0.03], 0.5)
        self.bad, self.t_bad = bad, t_bad

    def evaluate(self, t, X0, Xd0, Xdd0):
        self.mj.evaluate(t, X0, Xd0, Xdd0)
        if t >= self.t_bad and self.bad is not None:
            if self.bad == "raise":
                raise ValueError("reference generator crashed")
            X0[1] = self.bad


def good(k, prev=True):
    c = [100 + 3 * k, -50 + k, 20 - 2 * k]
    e = [1000 * k - 7, 1000 * k - 3, 1000 * k - 5]
    return (0.001 * k, 1000 * k, c, e, [x - 400 for x in e] if prev else None)


# the k = 6 step's inputs: well-formed, then everything the common path hands over
INPUTS = [None, ("t", 6), ("t", np.float64(0.006)), ("t", math.nan), ("t", True),
          ("now", 6000.0), ("now", np.int64(6000)), ("now", 2 ** 62), ("now", 2 ** 70),
          ("c", [118, -44, True]), ("c", [118, -44, 8.0]), ("c", [118, -44, 8.5]),
          ("c", np.array([118, -44, 8])), ("c", {0: 118, 1: -44, 2: 8}), ("c", [118, -44]),
          ("c", (118, -44, 8)), ("c", [118, "-44", 8]), ("e", [5993, 5997, -2 ** 62]),
          ("e", [5993, 5997, math.inf]), ("p", None), ("p", [1, 2])]
REFS = [None, math.nan, "0.5", BIG, "raise", 1]


def outcome(c, tau, Fe):
    return (list(tau), list(Fe), c.fault, c.fault_joint, c.fault_message, c.steps,
            c.saturated, c.rate_limited, c.estimator.q, c.estimator.qd, list(c.X0))


def run_pair(method, change=None, bad_ref=None):
    kw = dict(M=1.0, K=300.0, period=0.001, estimator=method, torque_rate_limit=50.0,
              warn_passivity=False)
    hot, gen = (ImpedanceController(PY, engine="c", trajectory=Ref(bad_ref), **kw)
                for _ in range(2))
    prev = method == "single_interval"
    assert hot.step.__func__ is hot_step(3, prev, False) and hot._hot is not None
    for k in range(1, 10):
        args = list(good(k, prev))
        if k == 6 and change is not None:
            args["t now c e p".split().index(change[0])] = change[1]
        a = outcome(hot, *hot.step(*args))
        b = outcome(gen, *type(gen).step(gen, *args))       # the class's general step
        assert a == b, (k, change, bad_ref)
    return a


@pytest.mark.parametrize("method", ["pulse_interval", "single_interval"])
def test_the_compiled_step_is_the_general_step(method):
    faults_seen = set()
    for change in INPUTS:
        if change is not None and change[0] == "p" and method != "single_interval":
            continue
        faults_seen.add(run_pair(method, change)[2])
    for ref in REFS:
        faults_seen.add(run_pair(method, bad_ref=ref)[2])
    assert {0, faults.FAULT_INPUT_INVALID, faults.FAULT_INPUT_RANGE,
            faults.FAULT_INPUT_NONFINITE, faults.FAULT_REFERENCE_NONFINITE,
            faults.FAULT_TORQUE_NONFINITE} <= faults_seen


def test_a_clean_step_takes_the_compiled_path():
    c = ImpedanceController(PY, engine="c", M=1.0, K=300.0, period=0.001, warn_passivity=False)
    general = []
    c._step_general = lambda *a: general.append(a) or type(c).step(c, *a)
    assert c._hot is None                 # hold the first pose: the general step sets it
    c.step(*good(1, False)[:4])
    assert len(general) == 1 and c._hot is not None and c.fault == 0
    for k in range(2, 6):
        c.step(*good(k, False)[:4])
    assert len(general) == 1 and c.fault == 0
    c.step(0.006, 6000, [1, True, 3], [1, 2, 3])       # off the common path: the general step
    assert len(general) == 2 and c.fault == faults.FAULT_INPUT_INVALID
    c.step(*good(7, False)[:4])                        # latched: the general step zeroes
    assert len(general) == 3


def test_the_unrolled_references_are_the_loops_and_differentiate():
    """MinimumJerk / Constant.evaluate (unrolled for the step's sake) give the bits of the
    per-axis loop they replaced, and Xd0, Xdd0 are the finite differences of X0, Xd0."""
    mj, cst = MinimumJerk([0.3, -0.1, 0.2], [0.25, 0.15, 0.23], 0.8, t0=0.1), Constant(X)

    def loop(t):                                   # the loop form, per axis
        D = mj.duration
        s = (t - mj.t0) / D
        s2 = s * s
        p, v, a = ((0.0, 0.0, 0.0) if s <= 0.0 else (1.0, 0.0, 0.0) if s >= 1.0 else
                   (s2 * s * (10.0 - 15.0 * s + 6.0 * s2), s2 * (30.0 - 60.0 * s + 30.0 * s2) / D,
                    s * (60.0 - 180.0 * s + 120.0 * s2) / (D * D)))
        d = [mj.end[i] - mj.start[i] for i in range(3)]
        return ([mj.start[i] + d[i] * p for i in range(3)], [d[i] * v for i in range(3)],
                [d[i] * a for i in range(3)])

    def ev(traj, t):
        out = [[9.0] * 3 for _ in range(3)]
        traj.evaluate(t, *out)
        return out
    h = 1e-6
    for t in (-1.0, 0.1, 0.1234, 0.5, 0.8999, 0.9, 3.0):
        assert ev(mj, t) == [*loop(t)], t
        assert ev(cst, t) == [list(X), [0.0] * 3, [0.0] * 3]
        if 0.1 + h < t < 0.9 - h:
            (xp, vp, _), (xm, vm, _), (_, v, a) = ev(mj, t + h), ev(mj, t - h), ev(mj, t)
            np.testing.assert_allclose([(p - m) / (2 * h) for p, m in zip(xp, xm)], v, atol=1e-7)
            np.testing.assert_allclose([(p - m) / (2 * h) for p, m in zip(vp, vm)], a, atol=1e-6)


def test_the_step_timing_results_have_both_arms_and_every_row():
    """bench/cstep_timing.py's committed run (bench/cstep_results.md): both arms, every row."""
    from pathlib import Path
    text = (Path(__file__).resolve().parent.parent / "bench" / "cstep_results.md").read_text()
    assert "bench/cstep_timing.py" in text.splitlines()[0]
    for arm in ("## tachi_dd3, 3 joints", "## Panda (19-bit encoders), 7 joints"):
        block = text.split(arm)[1].split("\n## ")[0]
        for row in ("bare foreign call of the C step", "step, compiled path, MinimumJerk",
                    "step, general path (before), MinimumJerk", "step, compiled path, Constant"):
            assert f"| {row} | " in block, (arm, row)


def test_a_latched_fault_returns_zeros_whatever_the_caller_did_to_the_lists():
    """As the Python step: every step after a fault writes zeros into the returned lists."""
    for engine in ("python", "c"):
        c = ImpedanceController(PY, engine=engine, M=1.0, K=300.0, period=0.001,
                                warn_passivity=False)
        c.step(*good(1, False)[:4])
        c.trip()
        tau, Fe = c.step(*good(2, False)[:4])
        tau[0], Fe[2] = 5.0, -3.0                      # the caller's own use of the lists
        assert c.step(*good(3, False)[:4]) == ([0.0] * 3, [0.0] * 3), engine
