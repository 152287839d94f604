"""Example counts of the hypothesis property tests.

By default (CI, ``pytest``) each property test runs its own small, derandomised number of
examples, so the suite stays fast and deterministic. ``HYPOTHESIS_PROFILE=long`` (run by
``benchmarks/property_tests_long.sh``, e.g. nightly) raises every count to at least
``HYPOTHESIS_LONG_EXAMPLES`` (default 300) and draws fresh random examples each run.
"""

from __future__ import annotations

import os

LONG = os.environ.get("HYPOTHESIS_PROFILE", "") == "long"
LONG_EXAMPLES = int(os.environ.get("HYPOTHESIS_LONG_EXAMPLES", "300"))
#: derandomize= of the property tests: fixed examples in CI, fresh ones in the long profile
DERANDOMIZE = not LONG


def examples(n: int) -> int:
    """``n`` examples normally, at least :data:`LONG_EXAMPLES` in the long profile."""
    return max(n, LONG_EXAMPLES) if LONG else n
