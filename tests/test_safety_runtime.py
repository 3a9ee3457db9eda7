"""Safety of the runtime (the safety review, "Runtime and C step").

* LoopRunner: every exit from run() -- a driver raising in read() or write(), step(), the
  on_step callback, Ctrl-C, and the normal end -- writes zero torque once, latches a fault
  naming the cause and re-raises.
* The configuration rule table (runtime.config_rules.CONFIG_RULES): the same table of invalid
  configurations is refused by the Python controller and by the C step's init /
  set_impedance with the same code; _step_trip(s, 0) cannot clear a fault.
* SimulatedArm on a real clock starts at the clock's current time.
* step() on invalid input (wrong lengths, fractional counts, 2**1100, ...) latches a fault
  with a clear message, never raises, never returns NaN or a torque above its limit.
"""
from __future__ import annotations

import math
import signal

import pytest

from runtime import faults
from runtime.config import gain_matrix
from runtime.controller import ImpedanceController
from cstep_binding import CStep, compile_shared, step_sources
from runtime.config_rules import CONFIG_CODES, CONFIG_RULES
from runtime.errors import RuntimeConfigError
from runtime.loop import EncoderReading, LoopRunner, VirtualClock
from runtime.model import load_generated
from runtime.fake_hardware import SimulatedArm
from runtime_test_support import c_config, ensure_c_library, require_gcc

ARM = load_generated("tachi_dd3")
Q0 = [0.2, 0.6, -1.2]
T = 0.0035
LIMITS = list(ARM.TORQUE_LIMITS)


@pytest.fixture(params=["python", "c"])
def engine(request):
    """The loop and bad-input tests run on both engines (engine="c": the generated C step)."""
    if request.param == "c":
        ensure_c_library()
    return request.param


# ------------------------------------------------------------------------------ the loop
class Driver:
    """The simulated arm behind a driver that records every write and can fail on cue."""

    def __init__(self, clk, fail_read=None, fail_write=None, sigint_read=None,
                 sigint_on_zero_write=False):
        self.sim = SimulatedArm(ARM, Q0, period=T, clock=clk)
        self.reads = 0
        self.writes = []
        self.fail_read, self.fail_write = fail_read, fail_write
        self.sigint_read, self.sigint_on_zero_write = sigint_read, sigint_on_zero_write

    def read(self, rd):
        self.reads += 1
        if self.reads == self.sigint_read:
            signal.raise_signal(signal.SIGINT)       # a real Ctrl-C
        if self.reads == self.fail_read:
            raise OSError("encoder bus timeout")
        self.sim.read(rd)

    def write(self, tau):
        self.writes.append(list(tau))
        if len(self.writes) == self.fail_write:
            raise OSError("amplifier link down")
        if self.sigint_on_zero_write and all(x == 0.0 for x in tau) and len(self.writes) > 5:
            self.sigint_on_zero_write = False
            signal.raise_signal(signal.SIGINT)       # Ctrl-C again while stopping
        self.sim.write(tau)


def run_loop(engine, steps=300, on_step=None, **driver_kw):
    clk = VirtualClock()
    drv = Driver(clk, **driver_kw)
    ctrl = ImpedanceController(ARM, M=1.0, K=300.0, period=T, engine=engine)
    assert getattr(ctrl, "engine", "python") == engine
    runner = LoopRunner(ctrl, drv, clock=clk, on_step=on_step)
    return ctrl, drv, runner, (lambda: runner.run(steps=steps))


def zero_written_once_at_the_end(drv):
    """The last write is zero torque and it is the only all-zero write after torque was
    commanded (the controller commands gravity compensation from the first step)."""
    assert drv.writes[-1] == [0.0, 0.0, 0.0]
    assert all(any(x != 0.0 for x in w) for w in drv.writes[:-1])
    assert drv.sim.tau == [0.0, 0.0, 0.0]


def test_driver_raising_on_its_100th_read_ends_at_zero_torque(engine):
    ctrl, drv, runner, run = run_loop(engine, fail_read=100)
    with pytest.raises(OSError, match="encoder bus timeout"):
        run()
    assert len(drv.writes) == 99 + 1               # 99 steps, then zero torque once
    zero_written_once_at_the_end(drv)
    assert ctrl.fault == faults.FAULT_LOOP_EXCEPTION
    msg = ctrl.fault_message
    assert "hardware.read()" in msg and "step 99" in msg and "OSError" in msg, msg
    assert ctrl.step(1.0, 10 ** 6, [0, 0, 0], [-1, -1, -1])[0] == [0.0, 0.0, 0.0]   # latched
    assert runner.stats.steps == 99


def test_ctrl_c_ends_at_zero_torque_and_is_reraised(default_sigint, engine):
    ctrl, drv, runner, run = run_loop(engine, sigint_read=40)
    with pytest.raises(KeyboardInterrupt):
        run()
    zero_written_once_at_the_end(drv)
    assert ctrl.fault == faults.FAULT_LOOP_EXCEPTION and "Ctrl-C" in ctrl.fault_message


def test_raising_on_step_ends_at_zero_torque(engine):
    def on_step(k, rd, tau, Fe):
        if k == 57:
            raise ValueError("logger full")

    ctrl, drv, runner, run = run_loop(engine, on_step=on_step)
    with pytest.raises(ValueError, match="logger full"):
        run()
    assert len(drv.writes) == 58 + 1
    zero_written_once_at_the_end(drv)
    assert "on_step()" in ctrl.fault_message and "step 57" in ctrl.fault_message


def test_raising_write_and_raising_step_end_at_zero_torque(engine):
    ctrl, drv, runner, run = run_loop(engine, fail_write=20)
    with pytest.raises(OSError, match="amplifier link down"):
        run()
    zero_written_once_at_the_end(drv)
    assert len(drv.writes) == 21 and "hardware.write()" in ctrl.fault_message

    # a controller whose step() raises (a trajectory that raises no longer does: it
    # latches FAULT_REFERENCE_NONFINITE, tests/test_hostile_runtime.py)
    class RaisingStep(ImpedanceController):
        def step(self, *args):
            if self.steps > 20:
                raise RuntimeError("controller crashed")
            return super().step(*args)

    clk = VirtualClock()
    drv = Driver(clk)
    ctrl = RaisingStep(ARM, M=1.0, K=300.0, period=T)
    with pytest.raises(RuntimeError, match="crashed"):
        LoopRunner(ctrl, drv, clock=clk).run(steps=100)
    zero_written_once_at_the_end(drv)
    assert "controller.step()" in ctrl.fault_message


def test_normal_end_writes_zero_once_and_latches(engine):
    ctrl, drv, runner, run = run_loop(engine, steps=50)
    stats = run()
    assert stats.steps == 50 and len(drv.writes) == 51
    zero_written_once_at_the_end(drv)
    assert ctrl.fault == faults.FAULT_LOOP_STOPPED and "completed 50 steps" in ctrl.fault_message


def test_second_ctrl_c_while_stopping_does_not_skip_the_zero_write(default_sigint, engine):
    ctrl, drv, runner, run = run_loop(engine, fail_read=30, sigint_on_zero_write=True)
    with pytest.raises(OSError) as info:
        run()
    zero_written_once_at_the_end(drv)
    assert any("held back" in n for n in getattr(info.value, "__notes__", []))
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_fault_before_the_exception_is_kept_in_the_message(engine):
    def on_step(k, rd, tau, Fe):
        if k == 10:
            ctrl.trip(faults.FAULT_EXTERNAL)
        if k == 12:
            raise ValueError("after the trip")

    ctrl, drv, runner, run = run_loop(engine, on_step=on_step)
    with pytest.raises(ValueError):
        run()
    assert "tripped externally" in ctrl.fault_message and "after the trip" in ctrl.fault_message


# ------------------------------------------------------------------------------ config rules
@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    require_gcc()
    return compile_shared("tachi_dd3", str(tmp_path_factory.mktemp("safety")), opt="-O1")


VALID = dict(period=T, f_clock=1e6, velocity_cutoff=40.0, accel_cutoff=20.0, decay_tau=0.01,
             max_speed=50.0, torque_rate_limit=5000.0, blend_time=0.1, torque_limits=LIMITS,
             offsets=[0.0, 0.0, 0.0], counts_per_rev=list(ARM.ENCODER_COUNTS_PER_REV),
             estimator="pulse_interval", space="cartesian", accel_feedback=True,
             M=1.0, B=40.0, K=300.0)
INDEFINITE = [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
# (rule expected, the fields changed from VALID). The first rule broken in table order wins.
INVALID = [
    ("period", dict(period=0.0)), ("period", dict(period=-T)), ("period", dict(period=math.inf)),
    ("period", dict(period=math.nan)), ("period", dict(period=1e-12)),
    ("f_clock", dict(f_clock=0.0)), ("f_clock", dict(f_clock=math.inf)),
    ("f_clock", dict(f_clock=-1e6)),
    ("velocity_cutoff", dict(velocity_cutoff=1000.0)), ("velocity_cutoff", dict(velocity_cutoff=0.0)),
    ("velocity_cutoff", dict(velocity_cutoff=1 / (2 * T))),
    ("accel_cutoff", dict(accel_cutoff=math.nan)), ("accel_cutoff", dict(accel_cutoff=-20.0)),
    ("decay_tau", dict(decay_tau=0.0)), ("decay_tau", dict(decay_tau=math.inf)),
    ("counts_per_rev", dict(counts_per_rev=[163840, 0, 163840])),
    ("counts_per_rev", dict(counts_per_rev=[-8, 163840, 163840])),
    ("counts_per_rev", dict(counts_per_rev=[163840, 163840, 2 ** 53 + 1])),
    ("max_speed", dict(max_speed=math.inf)), ("max_speed", dict(max_speed=1e17)),
    ("max_speed", dict(max_speed=0.0)), ("max_speed", dict(max_speed=math.nan)),
    ("max_speed", dict(max_speed=1e8, counts_per_rev=[2 ** 53] * 3)),
    ("torque_rate_limit", dict(torque_rate_limit=0.0)),
    ("torque_rate_limit", dict(torque_rate_limit=-1.0)),
    ("torque_rate_limit", dict(torque_rate_limit=math.nan)),
    ("blend_time", dict(blend_time=-0.1)), ("blend_time", dict(blend_time=math.inf)),
    ("torque_limits", dict(torque_limits=[80.0, math.inf, 30.0])),
    ("torque_limits", dict(torque_limits=[80.0, 0.0, 30.0])),
    ("torque_limits", dict(torque_limits=[math.nan, 60.0, 30.0])),
    ("offsets", dict(offsets=[0.0, math.inf, 0.0])), ("offsets", dict(offsets=[math.nan, 0.0, 0.0])),
    ("method", dict(estimator="kalman")), ("space", dict(space="polar")),
    ("contact_on", dict(contact_on=0.0)), ("contact_on", dict(contact_on=math.inf)),
    ("contact_off", dict(contact_off=3.0)), ("contact_off", dict(contact_off=2.5)),
    ("contact_off", dict(contact_off=-1.0)), ("contact_off", dict(contact_off=math.nan)),
    ("onset_time", dict(onset_time=-0.01)), ("release_time", dict(release_time=math.inf)),
    ("mode", dict(mode="hybrid")),
    ("clock_min_advance", dict(clock_min_advance=1.0)),
    ("clock_min_advance", dict(clock_min_advance=-0.1)),
    ("clock_min_advance", dict(clock_min_advance=math.nan)),
    ("clock_max_advance", dict(clock_max_advance=1.0)),
    ("clock_max_advance", dict(clock_max_advance=math.nan)),
    ("clock_max_advance", dict(clock_max_advance=-math.inf)),
    ("M", dict(M=0.0)), ("M", dict(M=-1.0)), ("M", dict(M=[1.0, -1.0, 1.0])),
    ("M", dict(M=INDEFINITE)), ("M", dict(M=math.inf)), ("M", dict(M=[1.0, math.nan, 1.0])),
    ("K", dict(K=-300.0)), ("K", dict(K=0.0)), ("K", dict(K=[300.0, 300.0, 0.0])),
    ("K", dict(K=INDEFINITE)), ("K", dict(K=1e309)),
    ("B", dict(B=-5.0)), ("B", dict(B=[40.0, -1e-3, 40.0])), ("B", dict(B=INDEFINITE)),
    ("B", dict(B=[40.0, math.nan, 40.0])),
    # the first rule broken, in table order
    ("period", dict(period=0.0, K=-300.0, B=-5.0)), ("K", dict(K=-300.0, B=-5.0)),
    ("M", dict(M=-1.0, K=-300.0)), ("max_speed", dict(max_speed=math.inf, torque_limits=[0, 0, 0])),
]
# valid corner cases both accept: no rate limit, no blending, zero and semidefinite damping
ACCEPTED = [dict(torque_rate_limit=None), dict(torque_rate_limit=math.inf), dict(blend_time=0.0),
            dict(B=0.0), dict(B=[40.0, 0.0, 40.0]), dict(offsets=[1e6, -1e6, 3.0]),
            dict(max_speed=1e5), dict(period=1e-9, velocity_cutoff=4e7, accel_cutoff=1e7),
            dict(estimator="difference", space="cylindrical"), dict(accel_feedback=False),
            dict(estimator="single_interval"), dict(onset_time=0.0, release_time=0.0),
            dict(contact_on=10.0, contact_off=9.999), dict(force_alignment=False),
            dict(clock_min_advance=0.0, clock_max_advance=math.inf),
            dict(clock_min_advance=0.999, clock_max_advance=1.001)]


def python_code(cfg):
    try:
        ImpedanceController(ARM, warn_passivity=False, **cfg)
    except RuntimeConfigError as e:
        return e.code
    return 0


def c_code(lib, cfg):
    c = CStep(lib, "tachi_dd3")
    s, gains = c_config(c, cfg)
    return c.init(s, *gains), c


@pytest.mark.parametrize("rule,change", INVALID, ids=[f"{r}-{i}" for i, (r, _) in enumerate(INVALID)])
def test_invalid_configuration_refused_alike_by_python_and_c(lib, rule, change):
    cfg = dict(VALID, **change)
    py = python_code(cfg)
    c, step = c_code(lib, cfg)
    assert py == c == CONFIG_CODES[rule], (py, c, rule)
    assert rule in step.config_message(c)


@pytest.mark.parametrize("change", ACCEPTED)
def test_valid_corner_cases_accepted_by_both(lib, change):
    cfg = dict(VALID, **change)
    assert python_code(cfg) == 0
    assert c_code(lib, cfg)[0] == 0


def test_issue_examples():
    """K = -300 and B = -5 used to be accepted (the arm reached 20 rad/s within 1 s)."""
    for kw, rule in ((dict(K=-300.0), "K"), (dict(B=-5.0), "B"), (dict(M=0.0), "M"),
                     (dict(M=-1.0), "M"), (dict(max_speed=math.inf), "max_speed"),
                     (dict(f_clock=math.inf), "f_clock"),
                     (dict(torque_limits=[math.inf] * 3), "torque_limits")):
        with pytest.raises(RuntimeConfigError, match=rule) as info:
            ImpedanceController(ARM, warn_passivity=False, **kw)
        assert info.value.code == CONFIG_CODES[rule] and info.value.rule == rule
    with pytest.raises(RuntimeConfigError, match="torque_rate_limit"):
        ImpedanceController(ARM, torque_rate_limit=0.0)
    assert ImpedanceController(ARM, torque_rate_limit=None).torque_rate_limit == math.inf


def test_rule_table_is_complete_and_ordered():
    codes = [r[0] for r in CONFIG_RULES]
    assert codes == list(range(1, len(CONFIG_RULES) + 1))
    assert {r for r, _ in INVALID} == {r[1] for r in CONFIG_RULES} - {"accel_feedback"}
    h = step_sources("tachi_dd3")[0]
    for code, name, _, _ in CONFIG_RULES:
        assert f"#define TACHI_DD3_CONFIG_{name.upper()} {code}\n" in h


def test_set_impedance_refuses_invalid_gains_alike_and_changes_nothing(lib):
    py = ImpedanceController(ARM, M=1.0, B=40.0, K=300.0, warn_passivity=False, blend_time=0.0)
    c = CStep(lib, "tachi_dd3")
    c.configure(py.M, py.B, py.K, blend_time=0.0)
    for M, B, K, rule in ((1.0, 40.0, -300.0, "K"), (1.0, -5.0, 300.0, "B"), (0.0, 40.0, 300.0, "M"),
                          (INDEFINITE, 40.0, 300.0, "M"), (1.0, 40.0, math.nan, "K"),
                          (-1.0, -5.0, -300.0, "M"), (1.0, -5.0, -300.0, "K")):
        with pytest.raises(RuntimeConfigError) as a:
            py.set_impedance(M=M, B=B, K=K)
        with pytest.raises(RuntimeConfigError) as b:
            c.set_impedance(*(gain_matrix(g, v) for g, v in (("M", M), ("B", B), ("K", K))))
        assert a.value.code == b.value.code == CONFIG_CODES[rule]
    assert py.K[0] == 300.0 and py.B[0] == 40.0
    z = [0.0] * 3
    X = ARM.fk_cartesian(Q0)
    for k in range(3):
        tau, _ = py.step(k * T, k * 3500, [100, 200, 300], [-1, -1, -1])
        code, ctau, _ = c.step(k * T, k * 3500, [100, 200, 300], [-1, -1, -1], X if k == 0 else py.X0, z, z)
    assert code == 0 and ctau == pytest.approx(tau, abs=1e-9)


def test_trip_with_code_zero_cannot_clear_a_fault(lib):
    c = CStep(lib, "tachi_dd3")
    eye = gain_matrix("M", 1.0)
    c.configure(eye, gain_matrix("B", 40.0), gain_matrix("K", 300.0))
    z = [0.0] * 3
    X = ARM.fk_cartesian(Q0)
    assert c.step(0.0, 0, [1, 2, 3], [-1, -1, -1], X, z, z)[0] == 0
    assert c.step(T, 3500, [1, 2, 10 ** 6], [-1, -1, 3000], X, z, z)[0] == faults.FAULT_ENCODER_JUMP
    c.trip(0)
    code, tau, _ = c.step(2 * T, 7000, [1, 2, 10 ** 6], [-1, -1, 3000], X, z, z)
    assert code != 0 and tau == [0.0, 0.0, 0.0]
    c.reset()
    c.trip(0)            # on a healthy step, 0 latches FAULT_EXTERNAL
    assert c.step(3 * T, 10500, [1, 2, 3], [-1, -1, -1], X, z, z)[0] == faults.FAULT_EXTERNAL
    c.reset()
    c.trip(-4)
    assert c.estimates()[3].fault == faults.FAULT_EXTERNAL
    assert "tripped" in c.fault_message(faults.FAULT_EXTERNAL)
    py = ImpedanceController(ARM, K=300.0)
    py.trip(0)
    assert py.fault == faults.FAULT_EXTERNAL


def test_c_status_has_named_fields(lib):
    c = CStep(lib, "tachi_dd3")
    c.configure(gain_matrix("M", 1.0), gain_matrix("B", 40.0), gain_matrix("K", 5e4),
                torque_rate_limit=None)
    z = [0.0] * 3
    c.step(0.0, 0, [1, 2, 3], [-1, -1, -1], [0.2, -0.5, 0.9], z, z)
    st = c.estimates()[3]
    assert st.fault == 0 and st.fault_joint == -1 and st.steps == 1
    assert st.saturated == 0b111 and st.rate_limited == 0 and st.damped in (0, 1)
    assert st.manipulability > 0 and set(st.as_dict()) >= {"fault", "saturated", "steps"}


# ------------------------------------------------------------------------------ simulated arm
def test_simulated_arm_on_a_real_clock_starts_at_the_clock_time():
    now = [51.0]                                   # e.g. time.perf_counter() after 51 s
    clock = lambda: now[0]                         # noqa: E731
    sim = SimulatedArm(ARM, Q0, period=T, clock=clock)
    rd = EncoderReading(3)
    now[0] += T
    sim.read(rd)
    assert sim.t == pytest.approx(51.0 + T)
    assert rd.now_ticks == math.floor((51.0 + T) * 1e6)
    assert max(abs(a - b) for a, b in zip(sim.q, Q0)) < 1e-3     # one period of free fall
    late = SimulatedArm(ARM, Q0, period=T)
    late.clock = clock                             # set before the first read: same rule
    now[0] += T
    late.read(rd)
    assert late.t == pytest.approx(51.0 + 2 * T) and max(abs(a - b) for a, b in zip(late.q, Q0)) < 1e-3


# ------------------------------------------------------------------------------ step() inputs
BAD_INPUTS = [
    # (t, now, counts, edges), fault, joint, words in the message
    ((T, 3500, [1, 2, 3, 4], [-1, -1, -1]), faults.FAULT_INPUT_INVALID, -1, "counts has 4 values"),
    ((T, 3500, [1, 2], [-1, -1, -1]), faults.FAULT_INPUT_INVALID, -1, "counts has 2 values"),
    ((T, 3500, [1, 2, 3], [-1, -1]), faults.FAULT_INPUT_INVALID, -1, "edge_ticks has 2"),
    ((T, 3500, [1, 2.5, 3], [-1, -1, -1]), faults.FAULT_INPUT_INVALID, 1, "not an integer"),
    ((T, 3500, [1, 2, 2 ** 1100], [-1, -1, -1]), faults.FAULT_INPUT_RANGE, 2, "outside"),
    ((T, 3500, [1, 2, 3], [-1, -(2 ** 63), -1]), faults.FAULT_INPUT_RANGE, 1, "edge_ticks[1]"),
    ((T, 2 ** 62, [1, 2, 3], [-1, -1, -1]), faults.FAULT_INPUT_RANGE, -1, "now_ticks"),
    ((T, 3500.5, [1, 2, 3], [-1, -1, -1]), faults.FAULT_INPUT_INVALID, -1, "now_ticks"),
    ((T, 3500, [1, "2", 3], [-1, -1, -1]), faults.FAULT_INPUT_INVALID, 1, "'2'"),
    ((T, 3500, [1, None, 3], [-1, -1, -1]), faults.FAULT_INPUT_INVALID, 1, "None"),
    ((T, 3500, None, [-1, -1, -1]), faults.FAULT_INPUT_INVALID, -1, "not a sequence"),
    ((T, 3500, {0: 1, 1: 2, 7: 3}, [-1, -1, -1]), faults.FAULT_INPUT_INVALID, 2, "cannot be read"),
    (("0.0035", 3500, [1, 2, 3], [-1, -1, -1]), faults.FAULT_INPUT_INVALID, -1, "t = '0.0035'"),
    ((2 ** 1100, 3500, [1, 2, 3], [-1, -1, -1]), faults.FAULT_INPUT_RANGE, -1, "beyond a double"),
    ((math.inf, 3500, [1, 2, 3], [-1, -1, -1]), faults.FAULT_INPUT_NONFINITE, -1, "t = inf"),
    ((T, 3500, [1, math.nan, 3], [-1, -1, -1]), faults.FAULT_INPUT_NONFINITE, 1, "not finite"),
]


@pytest.mark.parametrize("args,fault,joint,words", BAD_INPUTS,
                         ids=[w for _, _, _, w in BAD_INPUTS])
def test_invalid_step_input_latches_a_clear_fault(args, fault, joint, words, engine):
    c = ImpedanceController(ARM, K=300.0, engine=engine)
    tau, Fe = c.step(0.0, 0, [1, 2, 3], [-1, -1, -1])
    assert c.fault == 0 and any(x != 0.0 for x in tau)
    tau, Fe = c.step(*args)                      # never raises
    assert (c.fault, c.fault_joint) == (fault, joint), c.fault_message
    assert words in c.fault_message and len(c.fault_message) < 300
    assert tau == [0.0, 0.0, 0.0] and Fe == [0.0, 0.0, 0.0]


def test_integral_floats_and_numpy_integers_are_accepted(engine):
    import numpy as np       # a core dependency: never skipped
    a = ImpedanceController(ARM, K=300.0, engine=engine)
    b = ImpedanceController(ARM, K=300.0, engine=engine)
    for k in range(5):
        ra = a.step(k * T, k * 3500, [100 + k, 200, 300], [k * 3500 - 7, -1, -1])[0]
        rb = b.step(np.float64(k * T), np.int64(k * 3500),
                    np.array([100 + k, 200, 300], dtype=np.int64), [float(k * 3500 - 7), -1.0, -1])[0]
        assert a.fault == b.fault == 0 and ra == rb


def test_counts_near_the_64_bit_limit_in_python_and_c(lib):
    """Within +-(2^62 - 1) the estimator's arithmetic fits a long long: both steps run and
    agree; beyond it both latch FAULT_INPUT_RANGE (2^63 - 1 used to overflow in C)."""
    L = faults.INPUT_LIMIT
    py = ImpedanceController(ARM, M=1.0, B=40.0, K=300.0, X_hold=ARM.fk_cartesian(Q0),
                             warn_passivity=False)
    c = CStep(lib, "tachi_dd3")
    c.configure(py.M, py.B, py.K)
    z = [0.0] * 3
    base = [L - 20, -L + 20, L - 5]
    t0 = L - 10 ** 7
    moved = 0.0
    for k in range(40):
        now = t0 + k * 3500
        # joint 0 gains a count every 3rd period, joint 1 loses one every 4th (edge 100 and
        # 200 ticks before the sample), joint 2 stands still
        k0, k1 = 3 * (k // 3), 4 * (k // 4)
        counts = [base[0] + k // 3, base[1] - k // 4, base[2]]
        edges = [t0 + k0 * 3500 - 100 if k0 else t0 - 1, t0 + k1 * 3500 - 200 if k1 else t0 - 1,
                 t0 - 1]
        tau, Fe = py.step(k * T, now, counts, edges)
        code, ctau, cFe = c.step(k * T, now, counts, edges, py.X0, py.Xd0, py.Xdd0)
        assert code == py.fault == 0, py.fault_message
        assert ctau == pytest.approx(tau, rel=1e-9, abs=1e-9)
        assert cFe == pytest.approx(Fe, rel=1e-9, abs=1e-9)
        assert all(abs(x) <= lim for x, lim in zip(tau, LIMITS))
        moved = max(moved, max(abs(x) for x in tau))
    assert py.estimator.qd[0] > 0 > py.estimator.qd[1] and moved > 1.0
    for bad in (L + 1, 2 ** 63 - 1, -(2 ** 63)):
        py.reset()
        c.reset()
        py.step(0.0, 0, [0, 0, 0], [-1, -1, -1])
        c.step(0.0, 0, [0, 0, 0], [-1, -1, -1], py.X0, z, z)
        py.step(T, 3500, [0, bad, 0], [-1, 3000, -1])
        code, ctau, _ = c.step(T, 3500, [0, bad, 0], [-1, 3000, -1], py.X0, z, z)
        assert code == py.fault == faults.FAULT_INPUT_RANGE and c.estimates()[3].fault_joint == 1
        assert ctau == [0.0, 0.0, 0.0]


def _four_joint_arm(tmp):
    """The default arm with a wrist joint added (a redundant arm: 4 joints, 3 task axes)."""
    import re
    from derive.generate import ROOT, generate
    base = (ROOT / "arms" / "tachi_dd3.toml").read_text()
    i = base.index('[[joint]]\nname = "elbow"')
    j = base.index("[end_effector]")
    wrist = (base[i:j].replace('name = "elbow"', 'name = "wrist"')
             .replace("origin_xyz = [0.4, 0.0, 0.0]", "origin_xyz = [0.35, 0.0, 0.0]")
             .replace("axis = [0.0, -1.0, 0.0]", "axis = [1.0, 0.0, 0.0]"))
    text = re.sub(r'name = "tachi_dd3"', 'name = "safety4"', base[:j] + wrist + base[j:])
    (tmp / "safety4.toml").write_text(text.replace('point = [0.35, 0.0, 0.0]', 'point = [0.1, 0.0, 0.05]'))
    res = generate(tmp / "safety4.toml", out_root=tmp / "gen", force=True)
    return load_generated(str(res.out_dir)), res


def test_self_motion_rule_alike_on_a_redundant_arm(tmp_path):
    require_gcc()
    mod, res = _four_joint_arm(tmp_path)
    so = compile_shared(str(res.out_dir), str(tmp_path / "lib"), opt="-O1")
    c = CStep(so, res.module, spaces=mod.TASK_SPACES, n=4)
    X = mod.fk_cartesian([0.1] * 4)
    for fb, allow, want in ((True, False, CONFIG_CODES["accel_feedback"]), (True, True, 0),
                            (False, False, 0)):
        try:
            ImpedanceController(mod, M=1.0, B=40.0, K=300.0, X_hold=X, accel_feedback=fb,
                                allow_self_motion=allow, warn_passivity=False)
            py = 0
        except RuntimeConfigError as e:
            py = e.code
            assert "null space" in str(e)
        s, g = c_config(c, dict(M=1.0, B=40.0, K=300.0, accel_feedback=fb, allow_self_motion=allow))
        assert py == c.init(s, *g) == want
