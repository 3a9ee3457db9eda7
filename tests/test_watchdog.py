"""The stale-sensor watchdog (issue 24 item 2), Python and C alike.

From one step to the next `now_ticks` must advance by at least clock_min_advance and at most
clock_max_advance periods (runtime.config_rules rules 20-21); a frozen or jumping clock latches
FAULT_CLOCK_STALE (zero torque). Before the watchdog, 240 steps of frozen ticks and counts
(a stuck encoder board, a dead bus, a driver returning its last frame) went unnoticed by
both steps: fault 0 and the torque of the last good sample, every step.
"""
from __future__ import annotations

import math
import random
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from cstep_binding import CStep, compile_shared  # noqa: E402
from runtime_test_support import require_gcc  # noqa: E402
from runtime import faults  # noqa: E402
from runtime.controller import ImpedanceController  # noqa: E402
from runtime.config_rules import CONFIG_DEFAULTS  # noqa: E402
from runtime.model import load_generated  # noqa: E402

ARM = load_generated("tachi_dd3")
T = 0.0035
P = 3500                      # ticks per period at 1 MHz
Q0 = [0.2, 0.6, -1.2]
APC = [2 * math.pi / c for c in ARM.ENCODER_COUNTS_PER_REV]
COUNTS0 = [round(q / a) for q, a in zip(Q0, APC)]


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    require_gcc()
    return compile_shared("tachi_dd3", str(tmp_path_factory.mktemp("watchdog")), opt="-O1")


def pair(lib, **kw):
    """A Python controller and a C step with the same configuration (hold at the start)."""
    py = ImpedanceController(ARM, M=1.0, K=300.0, period=T, warn_passivity=False, **kw)
    c = CStep(lib, "tachi_dd3")
    c.configure(py.M, py.B, py.K, period=T, **kw)
    return py, c


def run_both(py, c, ticks, frozen_from=None):
    """Step both through a list of tick values: joint 0 moves one count every other step
    (its latest edge 100 ticks before the step that first shows the new count), the others
    rest. From index `frozen_from` the samples freeze (ticks and counts: a driver repeating
    its last frame). Per step (py fault, c fault, py tau, c tau)."""
    X = ARM.fk_cartesian(Q0)
    z = [0.0] * 3
    out = []
    edge = -1
    last = None
    for k, now in enumerate(ticks):
        if frozen_from is not None and k >= frozen_from:
            t, now, counts, edges = last
        else:
            if k >= 2 and k % 2 == 0:
                edge = now - 100
            counts = [COUNTS0[0] + k // 2, COUNTS0[1], COUNTS0[2]]
            edges = [edge, -1, -1]
            t = now / 1e6
            last = (t, now, counts, edges)
        tp, _ = py.step(t, now, counts, edges)
        code, tc, _ = c.step(t, now, counts, edges, X, z, z)
        out.append((py.fault, code, list(tp), tc))
    return out


def test_frozen_240_step_stream_latches_clock_stale(lib):
    """The issue's reproduction: 60 good steps, then ticks and counts frozen for 240 steps."""
    py, c = pair(lib)
    out = run_both(py, c, [k * P for k in range(300)], frozen_from=60)
    assert all(p == 0 and q == 0 for p, q, _, _ in out[:60])
    assert any(x != 0.0 for x in out[59][2])              # a torque was commanded
    for p, q, tp, tc in out[60:]:                          # the first frozen sample trips
        assert p == q == faults.FAULT_CLOCK_STALE
        assert tp == [0.0, 0.0, 0.0] and tc == [0.0, 0.0, 0.0]
    assert "froze or jumped" in faults.fault_message(py.fault)


def test_jumping_clock_latches_clock_stale(lib):
    py, c = pair(lib)
    ticks = [k * P for k in range(50)] + [49 * P + 101 * P + k * P for k in range(10)]
    out = run_both(py, c, ticks)
    assert [o[0] for o in out[:50]] == [0] * 50
    assert out[50][0] == out[50][1] == faults.FAULT_CLOCK_STALE


def test_defaults_accept_a_late_step_and_jitter(lib):
    """Missed deadlines (a 2 T gap, here up to 99 T) and +-40 % jitter do not trip."""
    py, c = pair(lib)
    rng = random.Random(3)
    ticks, now = [], 0
    for k in range(400):
        ticks.append(now)
        now += rng.choice([P, P, P, 2 * P, int(0.6 * P), int(1.4 * P), 99 * P])
    out = run_both(py, c, ticks)
    assert all(p == 0 and q == 0 for p, q, _, _ in out)
    assert CONFIG_DEFAULTS["clock_min_advance"] == 0.5
    assert CONFIG_DEFAULTS["clock_max_advance"] == 100.0


@pytest.mark.parametrize("lo,hi", [(0.5, 100.0), (0.9, 1.1), (0.0, math.inf), (0.25, 3.0)])
def test_bounds_agree_at_the_tick(lib, lo, hi):
    """Advances on and next to both bounds, Python and C: the same fault at the same step."""
    edge_cases = [0, 1, P - 1, P, P + 1]
    for bound in (lo, hi):
        if math.isfinite(bound):
            b = bound * T * 1e6
            edge_cases += [math.floor(b) - 1, math.floor(b), math.ceil(b), math.ceil(b) + 1]
    for adv in edge_cases:
        if adv < 0:
            continue
        py, c = pair(lib, clock_min_advance=lo, clock_max_advance=hi)
        ticks = [k * P for k in range(20)] + [19 * P + adv, 19 * P + adv + P]
        out = run_both(py, c, ticks)
        want = faults.FAULT_CLOCK_STALE if not (lo * T * 1e6 <= adv <= hi * T * 1e6) else 0
        assert out[20][0] == out[20][1] == want, (lo, hi, adv, out[20][:2])


def test_watchdog_off_accepts_a_frozen_clock(lib):
    py, c = pair(lib, clock_min_advance=0.0, clock_max_advance=math.inf)
    out = run_both(py, c, [k * P for k in range(80)], frozen_from=40)
    assert all(p == 0 and q == 0 for p, q, _, _ in out)


def test_reset_restarts_the_watchdog(lib):
    """After a stale fault and reset, the first sample only starts the estimators again."""
    py, c = pair(lib)
    run_both(py, c, [k * P for k in range(30)], frozen_from=20)
    assert py.fault == faults.FAULT_CLOCK_STALE
    py.reset()
    c.reset()
    out = run_both(py, c, [10 ** 9 + k * P for k in range(10)])
    assert all(p == 0 and q == 0 for p, q, _, _ in out)


def test_backwards_is_still_backwards(lib):
    py, c = pair(lib)
    out = run_both(py, c, [k * P for k in range(10)] + [8 * P])
    assert out[10][0] == out[10][1] == faults.FAULT_CLOCK_BACKWARDS
