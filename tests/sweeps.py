"""How exhaustive the sweeps are: `make test` (CI, <= 5 min on 2 cores) or `make test-all`.

`make test-all` sets TACHI_TEST_ALL=1: tests marked `exhaustive` run, and every property
test takes its full example count. `make test` deselects the `exhaustive` tests and runs
each property test on a fifth of its examples (at least 20): every behaviour keeps its
test in CI, the long sweeps run before every stop.
"""
from __future__ import annotations

import os

TEST_ALL = os.environ.get("TACHI_TEST_ALL", "") == "1"


def examples(n: int) -> int:
    """The hypothesis max_examples for a sweep written for n examples."""
    return n if TEST_ALL or n <= 20 else max(20, n // 5)
