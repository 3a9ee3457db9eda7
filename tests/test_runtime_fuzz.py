"""Property-based and sanitizer tests of the control step, Python and C.

Every generated input either works or gives the documented fault: never a traceback, a
NaN torque, or a torque above its limit; the C step agrees with the Python step on every
input both can take; every configuration is accepted or refused alike by both.

* hypothesis: arbitrary inputs into the Python step (any type, any size); int64 inputs
  into Python and C side by side; arbitrary configurations into both.
* AddressSanitizer + UndefinedBehaviorSanitizer: the generated model and step compiled
  with -fsanitize=address,undefined -fno-sanitize-recover=all (and float-cast-overflow)
  into a small driver that replays a fuzzed trace (configurations valid and not, counts
  and ticks near the 64-bit limit, NaN and huge references, resets, trips, gain changes);
  no report, and its outputs equal the Python controller's on the same trace.
"""
from __future__ import annotations

import math
import os
import random
import subprocess

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sweeps import examples  # noqa: E402  (make test: a fifth; make test-all: all)

from runtime import faults
from runtime_test_support import ensure_c_library
from runtime.config_rules import CONFIG_DEFAULTS, FRICTION_DEFAULTS
from runtime.config import gain_matrix
from runtime.controller import ImpedanceController
from cstep_binding import CONFIG_FIELDS, CStep, compile_shared, write_step
from runtime.config_rules import CONFIG_RULES
from runtime.errors import RuntimeConfigError
from runtime.model import load_generated
from runtime_test_support import c_config, require_gcc
from derive.backends.cflags import C_FLAGS  # the one definition of the warning flags

ARM = load_generated("tachi_dd3")
N = ARM.N_JOINTS
Q0 = [0.2, 0.6, -1.2]
X_0 = ARM.fk_cartesian(Q0)
T = 0.0035
L = faults.INPUT_LIMIT
LIMITS = list(ARM.TORQUE_LIMITS)
CPR = list(ARM.ENCODER_COUNTS_PER_REV)
STEP_FAULTS = {v for k, v in vars(faults).items() if k.startswith("FAULT_") and isinstance(v, int)} - {
    faults.FAULT_LOOP_STOPPED, faults.FAULT_LOOP_EXCEPTION}
RULE_CODES = {r[0] for r in CONFIG_RULES}
SETTINGS = dict(deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


class Replay:
    """A trajectory that returns whatever the test puts in `ref` (X0, Xd0, Xdd0)."""

    def __init__(self):
        self.ref = (list(X_0), [0.0] * 3, [0.0] * 3)

    def evaluate(self, t, X0, Xd0, Xdd0):
        X0[:], Xd0[:], Xdd0[:] = self.ref


def check_output(ctrl, tau, Fe, prev):
    """The step's promise for any input."""
    assert ctrl.fault in STEP_FAULTS
    assert len(tau) == N and len(Fe) == 3
    assert all(isinstance(x, float) and math.isfinite(x) for x in list(tau) + list(Fe)), (tau, Fe)
    assert all(abs(x) <= lim for x, lim in zip(tau, ctrl.torque_limits)), tau
    if ctrl.fault:
        assert list(tau) == [0.0] * N and list(Fe) == [0.0] * 3
    elif prev is not None:
        dmax = ctrl.torque_rate_limit * ctrl.period
        assert all(abs(a - b) <= dmax * (1 + 1e-12) + 1e-12 for a, b in zip(tau, prev))


# ------------------------------------------------------------------ strategies
near_limit = st.sampled_from([L, -L, L - 1, -L + 1, L + 1, -L - 1, 2 ** 62, 2 ** 63 - 1, -2 ** 63,
                              2 ** 63, 2 ** 64, 2 ** 1100, -2 ** 1100])
int64 = st.one_of(st.integers(-2 ** 63, 2 ** 63 - 1), st.sampled_from([L, -L, L + 1, -L - 1,
                                                                      2 ** 63 - 1, -2 ** 63]))
weird = st.one_of(st.floats(allow_nan=True, allow_infinity=True), near_limit, st.integers(),
                  st.none(), st.text(max_size=3), st.booleans(), st.just([1, 2]))
floats_any = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                       st.sampled_from([0.0, 1e300, -1e300, 1.7e308, 5e-324]))


@st.composite
def readings(draw, perturb, max_steps=30):
    """A plausible encoder sequence (counts change with a new edge inside the period), with
    some values replaced by `perturb` draws, lists of the wrong length, resets and trips."""
    big = draw(st.booleans())
    now = draw(st.integers(L - 10 ** 9, L - 10 ** 8)) if big else draw(st.integers(-10 ** 6, 10 ** 6))
    counts = [draw(st.integers(L - 10 ** 6, L - 10 ** 5)) if big else int(Q0[i] * CPR[i] / 6.283)
              for i in range(N)]
    edges = [now - 1] * N
    out = []
    for k in range(draw(st.integers(1, max_steps))):
        dt = draw(st.sampled_from([3500, 3500, 3500, 3499, 3501, 0, 7000, 1]))
        now += dt
        for i in range(N):
            dn = draw(st.sampled_from([0, 0, 0, 1, -1, 2, -3, 5, 30]))
            if dn:
                counts[i] += dn
                edges[i] = now - draw(st.integers(0, max(dt - 1, 0)))
        t, n_, c, e = k * T, now, list(counts), list(edges)
        action = draw(st.sampled_from(["step"] * 12 + ["perturb", "short", "long", "reset", "trip",
                                                          "ref"]))
        ref = None
        if action == "perturb":
            where = draw(st.sampled_from(["t", "now", "count", "edge"]))
            v = draw(perturb)
            if where == "t":
                t = v
            elif where == "now":
                n_ = v
            elif where == "count":
                c[draw(st.integers(0, N - 1))] = v
            else:
                e[draw(st.integers(0, N - 1))] = v
        elif action == "short":
            c = c[:-1]
        elif action == "long":
            e = e + [0]
        elif action == "ref":
            ref = (draw(st.lists(floats_any, min_size=3, max_size=3)),
                   draw(st.lists(floats_any, min_size=3, max_size=3)),
                   draw(st.lists(floats_any, min_size=3, max_size=3)))
        out.append((action, t, n_, c, e, ref))
    return out


def new_controller(engine="python", **kw):
    traj = Replay()
    cfg = dict(M=1.0, B=40.0, K=300.0, trajectory=traj, warn_passivity=False, engine=engine)
    cfg.update(kw)
    return ImpedanceController(ARM, **cfg), traj


@pytest.mark.parametrize("engine", ["python", "c"])   # "c": ImpedanceController(engine="c")
@settings(max_examples=examples(300), **SETTINGS)
@given(seq=readings(weird), cfg=st.sampled_from([
    {}, {"estimator": "difference"}, {"space": "cylindrical", "M": [1.0, 0.3, 1.0]},
    {"torque_rate_limit": None, "K": 5e4, "B": 500.0}, {"accel_feedback": False, "blend_time": 0.0},
    {"period": 1e-4, "velocity_cutoff": 400.0, "accel_cutoff": 200.0}]))
def test_python_step_any_input_works_or_faults(engine, seq, cfg):
    if engine == "c":
        ensure_c_library()
    ctrl, traj = new_controller(engine, **cfg)
    prev = None
    for action, t, now, c, e, ref in seq:
        if action == "reset":
            ctrl.reset()
            prev = [0.0] * N
            continue
        if action == "trip":
            ctrl.trip(0)
            assert ctrl.fault == faults.FAULT_EXTERNAL
            continue
        traj.ref = ref or (list(X_0), [0.0] * 3, [0.0] * 3)
        was = ctrl.fault
        tau, Fe = ctrl.step(t, now, c, e)
        check_output(ctrl, tau, Fe, None if was else prev)
        if ctrl.fault and not was:
            assert ctrl.fault_message and len(ctrl.fault_message) < 400
        prev = list(tau)


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    require_gcc()
    return compile_shared("tachi_dd3", str(tmp_path_factory.mktemp("fuzz")), opt="-O2")


def close(a, b):
    return all(x == y or abs(x - y) <= 1e-7 * max(abs(x), abs(y)) + 1e-6 for x, y in zip(a, b))


@settings(max_examples=examples(250), **SETTINGS)
@given(seq=readings(int64), cfg=st.sampled_from([
    {}, {"estimator": "difference"}, {"space": "cylindrical", "M": [1.0, 0.3, 1.0]},
    {"torque_rate_limit": None, "K": 5e4, "B": 500.0}, {"accel_feedback": False},
    {"max_speed": 1e4, "f_clock": 1e9}]),
    gains=st.lists(st.tuples(st.sampled_from([1.0, 0.5, -1.0, 0.0, [1.0, 2.0, 0.5]]),
                             st.sampled_from([40.0, 0.0, -5.0, 1e5]),
                             st.sampled_from([300.0, -300.0, 1e4, [100.0, 0.0, 50.0]])),
                   max_size=2))
def test_c_step_matches_python_on_every_int64_input(lib, seq, cfg, gains):
    ctrl, traj = new_controller(**cfg)
    c = CStep(lib, "tachi_dd3")
    s, g = c_config(c, dict(dict(M=1.0, B=40.0, K=300.0), **cfg))
    assert c.init(s, *g) == 0
    z = [0.0] * 3
    for j, (action, t, now, cc, e, ref) in enumerate(seq):
        if action == "reset":
            ctrl.reset()
            c.reset()
            continue
        if action == "trip":
            ctrl.trip(0)
            c.trip(0)
            continue
        if action in ("short", "long"):
            continue                               # C takes fixed-size arrays
        if j % 7 == 3 and gains:
            M, B, K = gains[j % len(gains)]
            try:
                ctrl.set_impedance(M=M, B=B, K=K)
                py_rc = 0
            except RuntimeConfigError as err:
                py_rc = err.code
            assert c._set(c.state, *(c.D9(*gain_matrix("X", v)) for v in (M, B, K))) == py_rc
        if not isinstance(t, float):
            t = float(t) if isinstance(t, int) and abs(t) < 2 ** 1000 else math.nan
        traj.ref = ref or (list(X_0), z, z)
        tau, Fe = ctrl.step(t, now, cc, e)
        check_output(ctrl, tau, Fe, None)
        code, ctau, cFe = c.step(t, now, cc, e, *traj.ref)
        if huge(traj.ref):                         # invariants only, then both restart
            assert code in STEP_FAULTS and all(abs(x) <= m for x, m in zip(ctau, LIMITS))
            assert all(math.isfinite(x) for x in ctau + cFe)
            ctrl.reset()
            c.reset()
            continue
        assert code == ctrl.fault, (code, ctrl.fault_message)
        assert close(ctau, tau) and close(cFe, Fe), (ctau, tau, cFe, Fe)
        st_ = c.estimates()[3]
        assert (st_.fault_joint, st_.saturated) == (ctrl.fault_joint, ctrl.saturated)


# ------------------------------------------------------------------ configurations
def pool(valid, *invalid):
    return st.one_of(st.sampled_from(valid), st.sampled_from(invalid),
                     st.floats(allow_nan=True, allow_infinity=True))


CONFIG_POOLS = {
    "period": pool([T, 1e-3, 1e-4], 0.0, -T, 1e-12, math.inf),
    "f_clock": pool([1e6, 1e7], 0.0, -1.0, math.inf),
    "velocity_cutoff": pool([40.0, 100.0], 0.0, 1e4, math.nan),
    "accel_cutoff": pool([20.0, 60.0], 0.0, 1e4, -1.0),
    "decay_tau": pool([0.01, 0.1], 0.0, math.inf),
    "max_speed": pool([50.0, 1e3], 0.0, 1e17, math.inf),
    "torque_rate_limit": st.one_of(pool([5000.0, math.inf], 0.0, -1.0), st.none()),
    "blend_time": pool([0.1, 0.0], -0.1, math.inf),
}
GAIN_POOL = st.one_of(st.sampled_from([1.0, 300.0, 0.0, -1.0, [1.0, 0.0, 2.0], [[1.0, 2.0, 0.0],
                                       [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]], [[2.0, 0.5, 0.0],
                                       [0.5, 1.0, 0.1], [0.0, 0.1, 3.0]]]),
                      st.floats(allow_nan=True, allow_infinity=True),
                      st.lists(st.floats(-1e6, 1e6), min_size=9, max_size=9))


@st.composite
def configurations(draw):
    cfg = {k: draw(v) for k, v in CONFIG_POOLS.items()}
    cfg["counts_per_rev"] = draw(st.lists(st.sampled_from([163840, 8192, 1, 0, -3, 2 ** 53,
                                                           2 ** 53 + 1]), min_size=N, max_size=N))
    cfg["torque_limits"] = draw(st.lists(pool([80.0, 1.0], 0.0, math.inf), min_size=N, max_size=N))
    cfg["offsets"] = draw(st.lists(pool([0.0, 1.0], math.inf, math.nan), min_size=N, max_size=N))
    cfg["estimator"] = draw(st.sampled_from(["pulse_interval", "difference", "kalman"]))
    cfg["space"] = draw(st.sampled_from(["cartesian", "cylindrical", "polar"]))
    cfg["accel_feedback"] = draw(st.booleans())
    for g in ("M", "B", "K"):
        cfg[g] = draw(GAIN_POOL)
    return cfg


@settings(max_examples=examples(400), **SETTINGS)
@given(cfg=configurations())
def test_any_configuration_is_judged_alike_by_python_and_c(lib, cfg):
    try:
        ctrl = ImpedanceController(ARM, warn_passivity=False, **cfg)
        py_rc = 0
    except RuntimeConfigError as e:
        py_rc = e.code
        assert py_rc in RULE_CODES
    c = CStep(lib, "tachi_dd3")
    s, g = c_config(c, cfg)
    assert c.init(s, *g) == py_rc, (py_rc, c.config_message(c.init(s, *g)))
    if py_rc == 0:                                 # an accepted configuration runs safely
        z = [0.0] * 3
        prev = None
        for k in range(6):
            counts = [100 + k, 200 - k, 300]
            edges = [k * 3000 + 10, k * 3000 + 20, -1] if k else [-1, -1, -1]
            tau, Fe = ctrl.step(k * ctrl.period, k * 3500, counts, edges)
            check_output(ctrl, tau, Fe, prev)
            code, ctau, cFe = c.step(k * ctrl.period, k * 3500, counts, edges, ctrl.X0, ctrl.Xd0,
                                     ctrl.Xdd0)
            if not huge(g):
                assert code == ctrl.fault and close(ctau, tau)
            prev = list(tau)


# ------------------------------------------------------------------ sanitizers
DRIVER = r"""
/* Replays a trace through the generated C step (built with sanitizers by the test). */
#include <stdio.h>
#include <stdlib.h>
#include "%(m)s_step.h"
#define N_ %(M)s_STEP_N

static FILE *in;
static char tok[128];
static const char *next(void) { if (fscanf(in, "%%127s", tok) != 1) exit(3); return tok; }
static double d(void) { return strtod(next(), NULL); }
static long long ll(void) { return strtoll(next(), NULL, 10); }
static void gains(double g[27]) { int i; for (i = 0; i < 27; ++i) g[i] = d(); }

int main(int argc, char **argv)
{
    %(m)s_step_config cfg;
    %(m)s_step_state st;
    %(m)s_step_status status;
    double g[27], X0[3], Xd0[3], Xdd0[3], tau[N_], Fe[3], q[N_], qd[N_], qdd[N_];
    long long counts[N_], edges[N_], now;
    int i, ready = 0;
    if (argc != 2 || !(in = fopen(argv[1], "r"))) return 2;
    while (fscanf(in, "%%127s", tok) == 1) {
        char c = tok[0];
        if (c == 'C') {
%(read_config)s
            gains(g);
            i = %(m)s_step_init(&st, &cfg, g, g + 9, g + 18);
            ready = i == 0;
            printf("C %%d\n", i);
        } else if (c == 'S') {
            double t = d();
            now = ll();
            for (i = 0; i < N_; ++i) counts[i] = ll();
            for (i = 0; i < N_; ++i) edges[i] = ll();
            for (i = 0; i < 3; ++i) X0[i] = d();
            for (i = 0; i < 3; ++i) Xd0[i] = d();
            for (i = 0; i < 3; ++i) Xdd0[i] = d();
            if (!ready) { printf("-\n"); continue; }
            i = %(m)s_step(&st, t, now, counts, edges, NULL, X0, Xd0, Xdd0, tau, Fe);
            %(m)s_step_get(&st, q, qd, qdd, &status);
            printf("S %%d %%d %%llu", i, status.fault_joint, status.saturated);
            for (i = 0; i < N_; ++i) printf(" %%a", tau[i]);
            for (i = 0; i < 3; ++i) printf(" %%a", Fe[i]);
            for (i = 0; i < N_; ++i) printf(" %%a %%a %%a", q[i], qd[i], qdd[i]);
            printf("\n");
        } else if (c == 'G') {
            gains(g);
            printf("G %%d\n", ready ? %(m)s_step_set_impedance(&st, g, g + 9, g + 18) : -1);
        } else if (c == 'R') {
            if (ready) %(m)s_step_reset(&st);
            printf("R\n");
        } else if (c == 'T') {
            i = (int)ll();
            if (ready) %(m)s_step_trip(&st, i);
            printf("T\n");
        } else {
            return 4;
        }
    }
    printf("%%s %%s\n", %(m)s_step_config_message(%(M)s_CONFIG_K), %(m)s_step_fault_message(1));
    return 0;
}
"""
SAN = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fsanitize=float-cast-overflow",
       "-fno-omit-frame-pointer", "-g", "-O1"]
SAN_ENV = {"ASAN_OPTIONS": "detect_leaks=0:halt_on_error=1:abort_on_error=0",
           "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"}


def huge(values):
    """A reference or gain far outside any physical range (finite, |x| > 1e6). The torque
    is then dominated by rounding noise times that value (terms such as sin q0 cos q0 -
    cos q0 sin q0 times 1e300; the C sincos kernel and libm differ by an ulp), saturated in
    both steps but not always with the same sign. Such steps are checked for the
    invariants only (finite, within the limits, a documented fault)."""
    return any(math.isfinite(x) and abs(x) > 1e6 for r in values for x in r)


def _num(x):
    if isinstance(x, float):
        return x.hex() if math.isfinite(x) else repr(x)
    return str(int(x))


def fuzz_trace(seed, episodes=14, steps=220):
    """Commands for the driver and the Python replay: (kind, payload)."""
    rng = random.Random(seed)
    out = []
    for ep in range(episodes):
        cfg = {"period": rng.choice([T, T, 1e-3, 2e-4]), "f_clock": rng.choice([1e6, 1e6, 1e8]),
               "velocity_cutoff": 40.0, "accel_cutoff": 20.0, "decay_tau": rng.choice([0.01, 1e-4]),
               "max_speed": rng.choice([50.0, 50.0, 1e4]),
               "torque_rate_limit": rng.choice([5000.0, math.inf, 1e9]),
               "blend_time": rng.choice([0.1, 0.0]), "torque_limits": LIMITS,
               "offsets": [rng.choice([0.0, 1e5, -3.0]) for _ in range(N)], "counts_per_rev": CPR,
               "estimator": rng.choice(["pulse_interval", "difference"]),
               "space": rng.choice(ARM.TASK_SPACES), "accel_feedback": rng.random() < 0.7,
               "M": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
               "B": [40.0, 0.0, 0.0, 0.0, 40.0, 0.0, 0.0, 0.0, 40.0],
               "K": [300.0, 0.0, 0.0, 0.0, 300.0, 0.0, 0.0, 0.0, 300.0]}
        if cfg["space"] == "cylindrical":
            cfg["M"] = [1.0, 0, 0, 0, 0.3, 0, 0, 0, 1.0]
        if cfg["period"] != T:
            cfg["velocity_cutoff"], cfg["accel_cutoff"] = 100.0, 50.0
        Tk = int(cfg["period"] * cfg["f_clock"])          # ticks per period
        Tp = cfg["period"]
        if rng.random() < 0.25:                 # an invalid configuration
            k = rng.choice(["period", "f_clock", "max_speed", "torque_rate_limit", "decay_tau", "K",
                            "B", "M", "offsets"])
            bad = {"period": rng.choice([0.0, math.inf, math.nan, -1.0]),
                   "f_clock": math.inf, "max_speed": rng.choice([math.inf, 1e17, 0.0]),
                   "torque_rate_limit": 0.0, "decay_tau": -1.0,
                   "K": [-300.0, 0, 0, 0, 300.0, 0, 0, 0, 300.0],
                   "B": [-5.0, 0, 0, 0, 40.0, 0, 0, 0, 40.0], "M": [0.0] * 9,
                   "offsets": [0.0, math.inf, 0.0]}[k]
            cfg[k] = bad
        out.append(("C", cfg))
        big = rng.random() < 0.4
        now = L - rng.randrange(10 ** 9) if big else rng.randrange(-10 ** 6, 10 ** 6)
        now -= steps * 4000 if big else 0
        base = [int(q * c / (2 * math.pi)) for q, c in zip(Q0, CPR)]
        counts = [L - 10 ** 6 + b if big else b for b in base]
        edges = [now - 1] * N
        X = ARM.fk_cartesian(Q0) if cfg["space"] == "cartesian" else ARM.fk_cylindrical(Q0)
        for k in range(steps):
            now += Tk
            for i in range(N):
                dn = rng.choice([0, 0, 0, 1, -1, 2, -2, 4])
                if dn:
                    counts[i] += dn
                    edges[i] = now - rng.randrange(max(Tk, 1))
            t = k * Tp
            n_, c, e = now, list(counts), list(edges)
            ref = [[X[0] + 0.01 * math.sin(t), X[1], X[2] - 0.01], [0.0] * 3, [0.0] * 3]
            r = rng.random()
            if r < 0.03:
                c[rng.randrange(N)] = rng.choice([L, -L, L + 1, -L - 1, 2 ** 63 - 1, -2 ** 63,
                                                  c[0] + 10 ** 9])
            elif r < 0.05:
                e[rng.randrange(N)] = rng.choice([L + 1, 2 ** 63 - 1, -2 ** 63, now + 10, -L])
            elif r < 0.06:
                n_ = rng.choice([L + 1, 2 ** 63 - 1, -2 ** 63, L, -L, now - 10 ** 6])
            elif r < 0.07:
                t = rng.choice([math.nan, math.inf, -math.inf, 1e300, -1e300])
            elif r < 0.09:
                ref[rng.randrange(3)][rng.randrange(3)] = rng.choice([math.nan, math.inf, 1e300,
                                                                      -1e300, 1.7e308])
            out.append(("S", (t, n_, c, e, ref)))
            if huge(ref):
                out.append(("R", None))
            r = rng.random()
            if r < 0.05:
                out.append(("R", None))
            elif r < 0.06:
                out.append(("T", rng.choice([0, -1, 5, faults.FAULT_EXTERNAL])))
            elif r < 0.08:
                g = [list(cfg["M"]), list(cfg["B"]), list(cfg["K"])]
                which = rng.randrange(3)
                g[which][0] = rng.choice([-1.0, 0.0, math.nan, 2.0 * g[which][0] + 1.0, 1e308])
                out.append(("G", g))
    return out


def trace_text(cmds):
    lines = []
    c_fields = [f[0] for f in CONFIG_FIELDS]
    for kind, p in cmds:
        if kind == "C":
            vals = []
            for f in c_fields:
                if f == "method":
                    vals.append(str({"pulse_interval": 0, "difference": 1}[p["estimator"]]))
                elif f == "space":
                    vals.append(str(ARM.TASK_SPACES.index(p["space"])))
                elif f == "accel_feedback":
                    vals.append(str(int(p["accel_feedback"])))
                elif f == "allow_self_motion":
                    vals.append("0")
                elif f == "force_alignment":
                    vals.append(str(int(p.get("force_alignment", True))))
                elif f == "mode":
                    vals.append("0")
                elif f in ("torque_limits", "offsets", "counts_per_rev"):
                    vals += [_num(x) for x in p[f]]
                elif f == "friction_law":
                    vals.append("0")            # model (the Python default)
                elif f == "friction_velocity":
                    vals += ["0"] * N           # the default band
                elif f == "friction_ratio":
                    vals.append(_num(FRICTION_DEFAULTS["friction_ratio"]))
                else:
                    vals.append(_num(float(p.get(f, CONFIG_DEFAULTS[f]))))
            vals += [_num(float(x)) for g in ("M", "B", "K") for x in p[g]]
            lines.append("C " + " ".join(vals))
        elif kind == "S":
            t, n_, c, e, ref = p
            lines.append("S " + " ".join([_num(float(t)), _num(n_)] + [_num(x) for x in c + e]
                                         + [_num(float(x)) for r in ref for x in r]))
        elif kind == "G":
            lines.append("G " + " ".join(_num(float(x)) for g in p for x in g))
        elif kind == "R":
            lines.append("R")
        else:
            lines.append(f"T {p}")
    return "\n".join(lines) + "\n"


def read_config_c(module):
    out = []
    for name, ctype, per_joint, _ in CONFIG_FIELDS:
        fn = "ll()" if ctype == "long long" else ("(int)ll()" if ctype == "int" else "d()")
        if per_joint:
            out.append(f"            for (i = 0; i < N_; ++i) cfg.{name}[i] = {fn};")
        else:
            out.append(f"            cfg.{name} = {fn};")
    return "\n".join(out)


def python_replay(cmds):
    """The Python controller on the same trace: the lines the driver should print."""
    lines = []
    ctrl = traj = None
    for kind, p in cmds:
        if kind == "C":
            kw = {k: v for k, v in p.items()}
            traj = Replay()
            physical = True
            try:
                ctrl = ImpedanceController(ARM, trajectory=traj, warn_passivity=False, **kw)
                lines.append(("C", 0))
            except RuntimeConfigError as e:
                ctrl = None
                lines.append(("C", e.code))
        elif kind == "S":
            if ctrl is None:
                lines.append(("-",))
                continue
            t, n_, c, e, ref = p
            traj.ref = ref
            tau, Fe = ctrl.step(t, n_, c, e)
            est = ctrl.estimator
            lines.append(("S", ctrl.fault, ctrl.fault_joint, ctrl.saturated, list(tau), list(Fe),
                          [x for i in range(N) for x in (est.q[i], est.qd[i], est.qdd[i])],
                          physical and not huge(ref)))
        elif kind == "G":
            if ctrl is None:
                lines.append(("G", -1))
                continue
            try:
                ctrl.set_impedance(M=p[0], B=p[1], K=p[2])
                lines.append(("G", 0))
                physical = physical and not huge(p)
            except RuntimeConfigError as e:
                lines.append(("G", e.code))
        elif kind == "R":
            if ctrl is not None:
                ctrl.reset()
            lines.append(("R",))
        else:
            if ctrl is not None:
                ctrl.trip(p)
            lines.append(("T",))
    return lines


def _f(s):
    try:
        return float.fromhex(s)
    except ValueError:
        return float(s)


def test_sanitizer_build_replays_a_fuzzed_trace(tmp_path):
    cc = require_gcc()
    # the toolchain really reports: a canary with a signed overflow must abort
    (tmp_path / "canary.c").write_text(
        "#include <stdio.h>\nint main(int c, char **v) { long long x = 9223372036854775807LL;"
        " (void)v; x += c; printf(\"%lld\\n\", x); return 0; }\n")
    r = subprocess.run([cc, *SAN, "-o", str(tmp_path / "canary"), str(tmp_path / "canary.c")],
                       capture_output=True, text=True)
    if r.returncode != 0:
        msg = f"the sanitizer build does not work here: {r.stderr[-400:]}"
        if os.environ.get("CI"):
            pytest.fail(msg)
        pytest.skip(msg)
    r = subprocess.run([str(tmp_path / "canary")], capture_output=True, text=True,
                       env=dict(os.environ, **SAN_ENV))
    assert r.returncode != 0 and "runtime error" in r.stderr, "UBSan did not catch the canary"
    # the generated model and step, with the replay driver
    d = tmp_path / "san"
    write_step("tachi_dd3", str(d))
    (d / "driver.c").write_text(DRIVER % {"m": "tachi_dd3", "M": "TACHI_DD3",
                                          "read_config": read_config_c("tachi_dd3")})
    exe = d / "driver"
    r = subprocess.run([cc, *C_FLAGS, *SAN, "-o",
                        str(exe), "driver.c", "tachi_dd3_step.c", "tachi_dd3.c", "-lm"],
                       cwd=d, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    cmds = []
    for seed in range(1, 6):
        cmds += fuzz_trace(seed)
    (d / "trace.txt").write_text(trace_text(cmds))
    r = subprocess.run([str(exe), str(d / "trace.txt")], capture_output=True, text=True,
                       env=dict(os.environ, **SAN_ENV), timeout=120)
    assert r.returncode == 0 and not r.stderr, f"sanitizer report:\n{r.stderr[-3000:]}"
    got = r.stdout.splitlines()
    assert "K must be" in got[-1]
    want = python_replay(cmds)
    assert len(got) - 1 == len(want)
    kinds = {"steps": 0, "faults": set(), "configs_refused": 0, "range": 0, "compared": 0}
    for k, (line, w) in enumerate(zip(got, want)):
        f = line.split()
        assert f[0] == w[0], (k, line, w)
        if w[0] in ("C", "G"):
            assert int(f[1]) == w[1], (k, line, w, cmds[k])
            kinds["configs_refused"] += w[0] == "C" and w[1] != 0
        elif w[0] == "S":
            code, joint, sat = int(f[1]), int(f[2]), int(f[3])
            vals = [_f(x) for x in f[4:]]
            tau, Fe, est = vals[:N], vals[N:N + 3], vals[N + 3:]
            if w[7]:
                assert (code, joint) == (w[1], w[2]), (k, line, w)
                assert close(tau, w[4]) and close(Fe, w[5]) and close(est, w[6]), (k, line, w)
            assert code in STEP_FAULTS and all(abs(x) <= lim for x, lim in zip(w[4], LIMITS))
            assert all(math.isfinite(x) for x in tau + Fe)
            assert all(abs(x) <= lim for x, lim in zip(tau, LIMITS))
            kinds["steps"] += code == 0
            kinds["compared"] += w[7]
            kinds["faults"].add(code)
            kinds["range"] += code == faults.FAULT_INPUT_RANGE
    # the trace covered healthy steps, the range fault, other faults and refused configs
    assert kinds["steps"] > 500 and kinds["range"] > 0 and kinds["configs_refused"] > 0
    assert kinds["compared"] > 0.8 * sum(w[0] == "S" for w in want)
    assert len(kinds["faults"]) >= 5, kinds
