#!/usr/bin/env bash
# The hypothesis property tests with the long profile (fresh random examples, each test's
# own long count: tests/hypothesis_profiles.py) instead of CI's few fixed ones: run nightly
# or by hand, not in CI. Only the property tests run (the rest of their files run in CI).
#   benchmarks/property_tests_long.sh                    # the per-test long counts
#   HYPOTHESIS_LONG_EXAMPLES=1000 benchmarks/property_tests_long.sh   # one count for all
# Long counts, chosen from the CPU time per example (measured 2026-12-17, HYPOTHESIS_LONG_
# EXAMPLES=10-300 per test, `time`'s user CPU less pytest's ~5 s start-up) so that the whole
# profile takes about 20 minutes on an idle core: 2000 each for the two delay properties
# (~7 ms an example), 1000 each for the vestibular formula (~15 ms) and the safety layer's
# pass-through (~35 ms), 250 adversarial leg-space sequences (~1.4 s), 200 braking fallbacks
# (~0.9 s) and 150 car inputs through each chain of algorithm + safety layer (classical
# ~1.9 s, LQG ~1.2 s, MPC ~1.2 s): about 1250 s of CPU, 6900 examples.
# Measured: docs/development.md (last run, from its log: examples, failures, wall time, load).
set -euo pipefail
cd "$(dirname "$0")/.."
export HYPOTHESIS_PROFILE=long
# the output is kept in benchmarks/results/ (LOG=... to put it elsewhere); the docs' summary
# of the last run is written from it by `python -m cueing.doctext --speed`
log=${LOG:-benchmarks/results/property_tests_long.log}
mkdir -p "$(dirname "$log")"
start=$(date +%s)
{
echo "long property profile started $(date -u +%Y-%m-%dT%H:%M:%SZ), load average $(cut -d' ' -f1-3 /proc/loadavg), $(nproc) cores"
rc=0
nice pytest -q -p no:cacheprovider --hypothesis-show-statistics \
    "tests/test_metrics.py::test_delay_of_shifted_random_signal" \
    "tests/test_metrics.py::test_delay_against_numpy_correlate" \
    "tests/test_vestibular.py::test_any_valid_parameters_match_formula" \
    "tests/test_safety.py::test_pass_through_property" \
    "tests/test_safety.py::test_adversarial_sequences_stay_within_limits" \
    "tests/test_safety.py::test_braking_fallback_brings_every_leg_to_rest" \
    "tests/test_safety_properties.py::test_any_car_input_stays_in_the_limits_and_recovers" \
    "$@" || rc=$?
echo "long property profile: $(( $(date +%s) - start )) s wall, load average now $(cut -d' ' -f1-3 /proc/loadavg), pytest exit status $rc"
exit $rc
} 2>&1 | tee "$log"
