"""Example counts of the hypothesis property tests.

By default (CI, ``pytest``) each property test runs its own small, derandomised number of
examples, so the suite stays fast and deterministic. ``HYPOTHESIS_PROFILE=long`` (run by
``benchmarks/property_tests_long.sh``, e.g. nightly) runs each property test's own long
count (``examples(n, long=N)``: thousands for the cheap properties, 150-250 for the
safety-chain ones that cost 1-2 s of CPU per example, chosen so that the whole profile
takes about 20 minutes on an idle core: benchmarks/property_tests_long.sh lists the
measured costs; the script prints the time it took) and draws fresh random examples each
run.
``HYPOTHESIS_LONG_EXAMPLES=N`` overrides every long count with ``N``.
"""

from __future__ import annotations

import os

LONG = os.environ.get("HYPOTHESIS_PROFILE", "") == "long"
_OVERRIDE = os.environ.get("HYPOTHESIS_LONG_EXAMPLES")
#: Long count of a property test that names none.
LONG_EXAMPLES = 300
#: derandomize= of the property tests: fixed examples in CI, fresh ones in the long profile
DERANDOMIZE = not LONG


def examples(n: int, long: int = LONG_EXAMPLES) -> int:
    """``n`` examples normally; in the long profile ``long`` (at least ``n``), or
    ``HYPOTHESIS_LONG_EXAMPLES`` when set."""
    if not LONG:
        return n
    if _OVERRIDE is not None:
        return int(_OVERRIDE)
    return max(n, long)
