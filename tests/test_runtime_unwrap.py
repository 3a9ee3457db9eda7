"""runtime.unwrap: wrapping 16/32-bit registers become the unbounded integers step() takes."""
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sweeps import examples  # noqa: E402  (make test: a fifth; make test-all: all)

from runtime.unwrap import ClockUnwrapper, PositionUnwrapper


@settings(max_examples=examples(200), deadline=None)
@given(bits=st.sampled_from([8, 16, 32]), start=st.integers(-10**6, 10**6),
       steps=st.lists(st.floats(-0.49, 0.49), min_size=1, max_size=200))
def test_position_follows_any_walk_slower_than_half_a_wrap(bits, start, steps):
    half = 1 << (bits - 1)
    true = start
    u = PositionUnwrapper(bits)
    u.update(true % (1 << bits))
    offset = true - u.value                  # the first read fixes the offset only
    for s in steps:
        true += int(s * half)
        assert u.update(true % (1 << bits)) + offset == true


@settings(max_examples=examples(200), deadline=None)
@given(bits=st.sampled_from([16, 32]), t0=st.integers(0, 2**40),
       dts=st.lists(st.integers(0, 2**15 - 1), min_size=1, max_size=200),
       age=st.integers(0, 2**15 - 1))
def test_clock_is_monotonic_and_edge_stamps_unwrap(bits, t0, dts, age):
    mod = 1 << bits
    u = ClockUnwrapper(bits)
    t = t0
    base = u.update(t % mod) - t             # offset fixed by the first read
    for dt in dts:
        t += dt
        assert u.update(t % mod) - base == t
    edge = max(t0, t - age)                  # an edge latched up to `age` ticks ago
    assert u.unwrap_past(edge % mod) - base == edge


def test_known_wraps_and_bad_widths():
    p = PositionUnwrapper(16)
    assert [p.update(c) for c in (65530, 65535, 3, 10, 65534)] == [-6, -1, 3, 10, -2]
    c = ClockUnwrapper(32)
    assert [c.update(x) for x in (2**32 - 10, 5)] == [2**32 - 10, 2**32 + 5]
    for bad in (1, 65, 16.0, "16"):
        with pytest.raises(ValueError):
            PositionUnwrapper(bad)
        with pytest.raises(ValueError):
            ClockUnwrapper(bad)
