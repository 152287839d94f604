"""Tests for cueing.metrics.

Expected values are computed independently: by hand on short hand-made sequences, or with
numpy / scipy.stats on synthetic signals. Tolerances: the figures are sums of O(1) numbers
over N <= 2000 samples, so round-off is ~N eps ~ 1e-13 relative; ``rel=1e-12`` is used for
floating comparisons, and exact equality where the result is a count times dt.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis_profiles import DERANDOMIZE, examples
from scipy import stats

from cueing.metrics import AxisMetrics, LimitViolation, axis_metrics, check_limits, false_cue

DT = 0.01


def pulse(n: int = 300, centre: float = 1.2, width: float = 0.1) -> np.ndarray:
    """Gaussian pulse on a 0.01 s grid, zero (to < 1e-60) at both ends."""
    t = np.arange(n) * DT
    return np.exp(-(((t - centre) / width) ** 2))


def delayed(x: np.ndarray, k: int) -> np.ndarray:
    """x shifted later by k samples (k > 0: lags), zero-filled."""
    out = np.zeros_like(x)
    if k >= 0:
        out[k:] = x[: x.size - k]
    else:
        out[:k] = x[-k:]
    return out


# ---------------------------------------------------------------------------------- basics
def test_hand_computed_rms_peak() -> None:
    c = np.array([0.0, 1.0, 2.0, 3.0])
    s = np.array([1.0, 1.0, 1.0, 1.0])
    m = axis_metrics(c, s, DT, threshold=10.0)
    # e = s - c = [1, 0, -1, -2]: mean(e^2) = 6/4, max|e| = 2
    assert m.rms_error == pytest.approx(math.sqrt(1.5), rel=1e-15)
    assert m.peak_error == 2.0
    assert math.isnan(m.correlation)  # s is constant


def test_rms_peak_correlation_against_numpy_scipy() -> None:
    rng = np.random.default_rng(12345)
    t = np.arange(2000) * DT
    c = np.sin(2 * np.pi * 0.3 * t) + 0.3 * np.sin(2 * np.pi * 1.1 * t)
    s = 0.7 * c + 0.2 * rng.standard_normal(t.size) + 0.05
    m = axis_metrics(c, s, DT, threshold=0.1)
    e = s - c
    assert m.rms_error == pytest.approx(np.linalg.norm(e) / math.sqrt(e.size), rel=1e-12)
    assert m.peak_error == pytest.approx(np.linalg.norm(e, ord=np.inf), rel=1e-15)
    r = stats.pearsonr(c, s).statistic
    assert m.correlation == pytest.approx(float(r), rel=1e-12)
    assert 0.8 < m.correlation < 1.0  # a meaningful value, not a trivial one
    # symmetric in its arguments, invariant to offset and positive scaling, flips with sign
    assert axis_metrics(s, c, DT, 0.1).correlation == pytest.approx(m.correlation, rel=1e-12)
    m2 = axis_metrics(c, 3.0 * s - 7.0, DT, 0.1)
    assert m2.correlation == pytest.approx(m.correlation, rel=1e-12)
    assert axis_metrics(c, -s, DT, 0.1).correlation == pytest.approx(-m.correlation, rel=1e-12)
    # perfect tracking
    p = axis_metrics(c, c.copy(), DT, 0.1)
    assert p.rms_error == 0.0 and p.peak_error == 0.0
    assert p.correlation == pytest.approx(1.0, rel=1e-14)
    assert p.delay == 0.0
    assert p.peak_false_cue == 0.0 and p.false_cue_duration == 0.0


@pytest.mark.parametrize("value", [0.0, 0.1, 0.3, 9.80665, 0.4 * 9.80665, -1.7])
def test_constant_signal_gives_nan_correlation_and_delay(value: float) -> None:
    """Constant signals (e.g. f_z = g at rest, or its perceived 0.4 g) have no correlation.
    Values like 0.1 or g were the regression: np.std of np.full(n, 0.1) is 1.4e-17, not 0."""
    t = np.arange(200) * DT
    varying = np.sin(2 * np.pi * t)
    const = np.full(t.size, value)
    for c, s in ((const, varying), (varying, const), (const, const.copy())):
        m = axis_metrics(c, s, DT, threshold=0.1)
        assert math.isnan(m.correlation)
        assert math.isnan(m.delay)
        assert m.rms_error == pytest.approx(float(np.sqrt(np.mean((s - c) ** 2))), rel=1e-12)


# ---------------------------------------------------------------------------------- delay
@pytest.mark.parametrize("k", [0, 1, 7, 23, 49])
def test_delay_of_shifted_copy_is_exact(k: int) -> None:
    c = pulse()
    s = delayed(c, k)
    m = axis_metrics(c, s, DT, threshold=0.05, max_lag=0.5)  # max lag 50 samples
    assert m.delay == k * DT


@settings(max_examples=examples(25, long=2000), derandomize=DERANDOMIZE, deadline=None)
@given(k=st.integers(0, 40), seed=st.integers(0, 2**32 - 1))
def test_delay_of_shifted_random_signal(k: int, seed: int) -> None:
    """Low-pass random signal (moving average of white noise), a copy delayed by k samples,
    compared over the common part only (no zero fill): delay is exactly k dt."""
    rng = np.random.default_rng(seed)
    x = np.convolve(rng.standard_normal(700), np.ones(15) / 15, mode="valid")  # 686 samples
    c = x[100 : 100 + 500]
    s = x[100 - k : 100 - k + 500]  # s[i] = c[i - k]
    m = axis_metrics(c, s, DT, threshold=0.1, max_lag=0.5)
    assert m.delay == k * DT


def test_delay_on_the_window_edge_is_not_found() -> None:
    """A best lag on the edge of [-max_lag, max_lag] is no estimate (the issue: 0.5 s, the
    edge, was reported as the delay of every axis): NaN and delay_found False."""
    c = pulse()
    # lag beyond max_lag (80 samples vs 50): the maximum sits on the edge, not found
    m = axis_metrics(c, delayed(c, 80), DT, 0.05, max_lag=0.5)
    assert math.isnan(m.delay) and not m.delay_found
    # a wider window finds it
    m = axis_metrics(c, delayed(c, 80), DT, 0.05, max_lag=1.0)
    assert m.delay == 80 * DT and m.delay_found
    # a simulator that leads has a negative delay
    assert axis_metrics(c, delayed(c, -12), DT, 0.05).delay == -12 * DT
    # an inverted cue (correlation -1): the cross-correlation is nowhere positive
    m = axis_metrics(c, -c, DT, 0.05)
    assert math.isnan(m.delay) and not m.delay_found
    assert m.correlation == pytest.approx(-1.0, rel=1e-14)
    # max_lag longer than the record: clamped to N - 1 samples, still correct
    short = pulse(n=40, centre=0.15, width=0.03)
    assert axis_metrics(short, delayed(short, 5), DT, 0.05, max_lag=10.0).delay == 5 * DT


@settings(max_examples=examples(25, long=2000), derandomize=DERANDOMIZE, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(-30, 30))
def test_delay_against_numpy_correlate(seed: int, k: int) -> None:
    """Independent computation: numpy.correlate of the mean-removed signals (full mode),
    restricted to |lag| <= 40, argmax, edge -> not found."""
    rng = np.random.default_rng(seed)
    x = np.convolve(rng.standard_normal(800), np.ones(25) / 25, mode="valid")
    c = x[100:600]
    s = 0.6 * x[100 - k : 600 - k] + 0.02 * rng.standard_normal(500)
    m = axis_metrics(c, s, DT, threshold=0.1, max_lag=0.4)  # 40 samples
    full = np.correlate(s - s.mean(), c - c.mean(), mode="full")  # lag -(N-1) .. N-1
    lags = np.arange(-(c.size - 1), c.size)
    inside = np.abs(lags) <= 40
    best = int(lags[inside][np.argmax(full[inside])])
    if abs(best) == 40 or full[inside].max() <= 0:
        assert not m.delay_found and math.isnan(m.delay)
    else:
        assert m.delay_found and m.delay == pytest.approx(best * DT, abs=1e-15)
        assert abs(best - k) <= 1  # and it is the true lag (noise 3 % of the signal)


def test_mean_absolute_error_and_rms_false_cue_by_hand() -> None:
    c = np.array([1.0, 1.0, -2.0, 0.0])
    s = np.array([0.5, -1.0, -2.0, 2.0])
    m = axis_metrics(c, s, DT, threshold=0.5)
    # |e| = [0.5, 2, 0, 2]; false cue = [0, 1 (wrong way), 0, 2 (spurious)]
    assert m.mean_absolute_error == pytest.approx(4.5 / 4, rel=1e-15)
    assert m.rms_false_cue == pytest.approx(math.sqrt(5.0 / 4), rel=1e-15)
    assert m.peak_false_cue == 2.0 and m.false_cue_duration == 2 * DT


# ---------------------------------------------------------------------------------- false cue
# threshold 0.5; the expected false cue of each sample, worked out by hand:
FC_CAR = [1.0, 1.0, -2.0, 0.0, 0.2, 0.0, 1.0, -0.3, 0.0, 0.6, 0.5, 0.49, 1.0]
FC_SIM = [0.8, -0.3, 1.5, 0.9, -0.7, 0.4, 0.0, 0.2, 0.5, -0.6, 0.9, 0.51, -0.5]
FC_EXPECTED = [
    0.0,  # same sign, car cue perceptible: fine
    0.3,  # wrong way (below threshold: counts in the peak, not in the duration)
    1.5,  # wrong way
    0.9,  # spurious: car 0 (< 0.5), sim 0.9 (> 0.5)
    0.7,  # wrong way (and spurious)
    0.0,  # car 0, sim 0.4 below threshold: not perceptible, no false cue
    0.0,  # missing cue (sim 0, car 1) is not a false cue
    0.2,  # wrong way, small
    0.0,  # sim exactly at threshold: |s| > threshold is false
    0.6,  # wrong way
    0.0,  # car exactly at threshold is perceptible -> not spurious; same sign
    0.51,  # spurious: car 0.49 < 0.5, sim 0.51 > 0.5
    0.5,  # wrong way exactly at threshold: in the peak, not in the duration (> threshold)
]


def test_false_cue_hand_made() -> None:
    fc = false_cue(FC_CAR, FC_SIM, threshold=0.5)
    np.testing.assert_array_equal(fc, FC_EXPECTED)
    m = axis_metrics(FC_CAR, FC_SIM, DT, threshold=0.5)
    assert m.peak_false_cue == 1.5
    # samples above 0.5: 1.5, 0.9, 0.7, 0.6, 0.51 -> 5 samples (not the final 0.5)
    assert m.false_cue_duration == 5 * DT


def test_false_cue_none_and_sign_symmetry() -> None:
    c = np.array([0.0, 0.3, 1.0, -1.0, -0.2])
    s = np.array([0.1, 0.4, 2.0, -0.5, -0.4])  # same sign, or both below threshold
    m = axis_metrics(c, s, DT, threshold=0.5)
    assert m.peak_false_cue == 0.0 and m.false_cue_duration == 0.0
    # flipping both signals changes nothing; flipping one makes every nonzero pair wrong-way
    np.testing.assert_array_equal(false_cue(-c, -s, 0.5), false_cue(c, s, 0.5))
    np.testing.assert_array_equal(false_cue(c, -s, 0.5), [0.0, 0.4, 2.0, 0.5, 0.4])
    # as defined, a perceptible simulator cue where the car's is imperceptible is false even
    # in the same direction (an over-scaled sub-threshold cue)
    np.testing.assert_array_equal(false_cue([-0.2, 0.3], [-0.6, 0.7], 0.5), [0.6, 0.7])


# ---------------------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    ("car", "sim"),
    [
        (np.zeros(5), np.zeros(6)),
        (np.zeros((5, 2)), np.zeros((5, 2))),
        (np.zeros(1), np.zeros(1)),
        (np.zeros(0), np.zeros(0)),
    ],
)
def test_bad_shapes_raise(car: np.ndarray, sim: np.ndarray) -> None:
    with pytest.raises(ValueError, match="car, sim"):
        axis_metrics(car, sim, DT, 0.1)


@pytest.mark.parametrize("dt", [0.0, -0.01, math.nan])
def test_bad_dt_raises(dt: float) -> None:
    with pytest.raises(ValueError, match="dt"):
        axis_metrics(np.zeros(5), np.ones(5), dt, 0.1)


def test_as_dict() -> None:
    m = axis_metrics(FC_CAR, FC_SIM, DT, threshold=0.5)
    d = m.as_dict()
    assert set(d) == {f.name for f in AxisMetrics.__dataclass_fields__.values()}
    assert d["peak_false_cue"] == 1.5


# ---------------------------------------------------------------------------------- limits
L_MIN, L_MAX, V_MAX, A_MAX = 0.2, 0.6, 0.3, 4.0


def quiet(n: int = 100) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Time from 2.0 s (so times differ from indices), legs at mid stroke, at rest."""
    t = 2.0 + np.arange(n) * DT
    return t, np.full((n, 6), 0.4), np.zeros((n, 6)), np.zeros((n, 6))


def limits(t, length, velocity, acceleration, **kw) -> list[LimitViolation]:
    return check_limits(t, length, velocity, acceleration, L_MIN, L_MAX, V_MAX, A_MAX, **kw)


def test_no_violation_inside_and_on_the_limits() -> None:
    t, length, v, a = quiet()
    assert limits(t, length, v, a) == []
    # exactly on every limit, both signs for the rates
    length[:50] = L_MAX
    length[50:] = L_MIN
    v[::2], v[1::2] = V_MAX, -V_MAX
    a[::2], a[1::2] = -A_MAX, A_MAX
    assert limits(t, length, v, a) == []
    assert limits(t, length, v, a, tolerance=0.0) == []  # excess exactly 0 is not > 0


def test_known_excursions() -> None:
    t, length, v, a = quiet()
    # leg 3 beyond max stroke at samples 10..14, worst at 12
    length[10:15, 2] = [0.61, 0.62, 0.65, 0.63, 0.6001]
    # leg 5 below min stroke at samples 40, 41, worst at 41
    length[40:42, 4] = [0.19, 0.15]
    # leg 1 velocity: +1.1 V_MAX at 60, -1.2 V_MAX at 70 (the magnitude decides the worst)
    v[60, 0], v[70, 0] = 1.1 * V_MAX, -1.2 * V_MAX
    # leg 6 acceleration ramp over the limit from sample 90 to the end, worst at 99
    a[90:, 5] = A_MAX * np.linspace(1.01, 1.5, 10)
    # leg 2 acceleration: negative excursion, single sample
    a[5, 1] = -5.0
    got = limits(t, length, v, a)
    expected = [
        LimitViolation(5, "stroke_min", L_MIN, t[40], t[41], 0.15, 2),
        LimitViolation(3, "stroke_max", L_MAX, t[10], t[12], 0.65, 5),
        LimitViolation(1, "velocity", V_MAX, t[60], t[70], 1.2 * V_MAX, 2),
        LimitViolation(2, "acceleration", A_MAX, t[5], t[5], 5.0, 1),
        LimitViolation(6, "acceleration", A_MAX, t[90], t[99], 1.5 * A_MAX, 10),
    ]
    assert got == expected
    assert got[1].as_dict()["leg"] == 3 and got[1].as_dict()["limit"] == "stroke_max"


def test_tolerance_at_the_limit() -> None:
    t, length, v, a = quiet(4)
    # default tolerance 1e-9 relative: 0.5e-9 above passes, 2e-9 above is a violation
    length[1, 0] = L_MAX * (1 + 0.5e-9)
    v[2, 3] = -V_MAX * (1 + 0.5e-9)
    assert limits(t, length, v, a) == []
    length[1, 0] = L_MAX * (1 + 2e-9)
    v[2, 3] = -V_MAX * (1 + 2e-9)
    got = limits(t, length, v, a)
    assert [(x.leg, x.limit, x.first_time) for x in got] == [
        (1, "stroke_max", t[1]),
        (4, "velocity", t[2]),
    ]
    # tolerance 0: one ulp beyond is a violation, on the limit is not
    t, length, v, a = quiet(4)
    length[0, 0] = L_MAX
    length[3, 1] = np.nextafter(L_MIN, -np.inf)
    got = limits(t, length, v, a, tolerance=0.0)
    assert [(x.leg, x.limit, x.n_samples) for x in got] == [(2, "stroke_min", 1)]
    # a large tolerance (10 %) hides a 5 % excursion
    t, length, v, a = quiet(4)
    a[2, 2] = 1.05 * A_MAX
    assert limits(t, length, v, a, tolerance=0.1) == []
    assert len(limits(t, length, v, a, tolerance=0.01)) == 1


def test_unlimited_rates() -> None:
    t, length, v, a = quiet(5)
    v[:] = 1e6
    a[:] = -1e9
    assert check_limits(t, length, v, a, L_MIN, L_MAX, math.inf, math.inf) == []


@pytest.mark.parametrize("which", ["length", "velocity", "acceleration"])
def test_bad_shapes_raise_naming_the_signal(which: str) -> None:
    t, length, v, a = quiet(10)
    signals = {"length": length, "velocity": v, "acceleration": a}
    signals[which] = signals[which][:-1]  # one row short
    with pytest.raises(ValueError, match="expected \\(10, n_legs\\)"):
        limits(t, signals["length"], signals["velocity"], signals["acceleration"])
    signals[which] = np.zeros(10)  # 1-D
    with pytest.raises(ValueError, match="got shape \\(10,\\)"):
        limits(t, signals["length"], signals["velocity"], signals["acceleration"])
