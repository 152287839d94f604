#!/usr/bin/env bash
# The hypothesis property tests with the long profile (hundreds of fresh random examples
# per property instead of CI's few fixed ones): run nightly or by hand, not in CI.
#   benchmarks/property_tests_long.sh            # 300 examples per property
#   HYPOTHESIS_LONG_EXAMPLES=1000 benchmarks/property_tests_long.sh
# The safety-chain properties run a 6 s car sequence through three algorithms per
# example: expect tens of minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
export HYPOTHESIS_PROFILE=long
start=$(date +%s)
nice pytest -q -p no:cacheprovider --hypothesis-show-statistics \
    tests/test_metrics.py tests/test_vestibular.py tests/test_safety.py \
    tests/test_safety_properties.py "$@"
echo "long property profile: $(( $(date +%s) - start )) s wall, ${HYPOTHESIS_LONG_EXAMPLES:-300} examples per property"
