"""Tests for cueing.safety (the leg-space safety layer).

Tolerance notes. Every emitted sample is checked with the public, input-validating
:class:`~cueing.hexapod.Hexapod` methods (an independent float path from the layer's own
specialised kinematics, which agree with them to ~1e-14, see
``test_kinematics_matches_hexapod``):

* stroke: lengths O(0.4 m) carry rounding ~1e-16 m; ``TOL_L = 1e-12`` m.
* analytic leg velocity/acceleration: a few dozen operations on O(1) numbers, error
  ~1e-14; ``TOL_V = 1e-9`` m/s and ``TOL_A = 1e-6`` m/s^2.
* finite differences of the emitted lengths at dt = 1 ms: a rounding of 1e-16 m in a
  length becomes 1e-13 m/s in the first and 4e-10 m/s^2 in the second difference, so the
  same ``TOL_V``/``TOL_A`` hold with >1000x margin while being 4e-9 / 3e-7 of the limits
  (i.e. the limits are checked essentially exactly, no slack for the layer).
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis_profiles import DERANDOMIZE, examples

from cueing.algorithms.base import PlatformDemand
from cueing.frames import STANDARD_GRAVITY
from cueing.hexapod import ActuatorLimits, Hexapod, default_hexapod
from cueing.safety import LIMIT_KINDS, SafetyLayer, resolve_stroke_margin

DT = 1e-3
HX = default_hexapod()
LIM = HX.limits
TOL_L, TOL_V, TOL_A = 1e-12, 1e-9, 1e-6
# The brake is planned with a one-step linear leg model whose velocity error is
# O(dt^2 |q_dot| |q_ddot| |dJ/dq|) ~ 1e-6 * 0.3 * 3 * 3 ~ 3e-6 m/s; a leg brought to rest
# can be nudged by that much before the next step zeroes it again.
TOL_REVERSE = 1e-5
REST_STEPS = 2500  # return to neutral took <= 2040 steps in the worst case seen (1 rad steps)
STATS = {"sequences": 0, "samples": 0, "violations": 0, "brake_runs": 0}


# ----------------------------------------------------------------------------- helpers
def run(layer: SafetyLayer, poses, rates, accs) -> list[PlatformDemand]:
    return [
        layer.step(PlatformDemand(pose=p, velocity=v, acceleration=a))
        for p, v, a in zip(poses, rates, accs, strict=True)
    ]


def consistent_demand(acc: np.ndarray, q0=None, qd0=None):
    """Pose/rate from the pose acceleration (N, 6) by the layer's semi-implicit Euler."""
    q = np.zeros(6) if q0 is None else np.array(q0, dtype=float)
    qd = np.zeros(6) if qd0 is None else np.array(qd0, dtype=float)
    poses, rates = [], []
    for a in acc:
        qd = qd + a * DT
        q = q + qd * DT
        poses.append(q)
        rates.append(qd)
    return np.array(poses), np.array(rates), np.asarray(acc, dtype=float)


def limit_violations(out: list[PlatformDemand], layer: SafetyLayer, l_prev=None, w_prev=None):
    """Count every (sample, leg, check) beyond its limit, with the Hexapod's own methods."""
    P = np.array([d.pose for d in out])
    V = np.array([d.velocity for d in out])
    A = np.array([d.acceleration for d in out])
    return limit_violations_of(P, V, A, layer, l_prev, w_prev)


def limit_violations_of(P, V, A, layer: SafetyLayer, l_prev=None, w_prev=None) -> int:
    """:func:`limit_violations` of pose, rate and acceleration arrays (N, 6), against the
    limits of the layer's own platform."""
    HX, LIM = layer.hexapod, layer.hexapod.limits
    if not (np.isfinite(P).all() and np.isfinite(V).all() and np.isfinite(A).all()):
        return 10**9
    L = HX.leg_lengths(P)
    LV = HX.leg_velocities(P, V)
    LA = HX.leg_accelerations(P, V, A)
    l0 = HX.neutral_leg_lengths if l_prev is None else l_prev
    w = np.diff(np.vstack([l0, L]), axis=0) / DT
    w0 = np.zeros(6) if w_prev is None else w_prev
    fd_acc = np.diff(np.vstack([w0, w]), axis=0) / DT
    d = np.where(w >= 0.0, LIM.max_length - L, L - LIM.min_length)
    bad = (
        (L - LIM.min_length < -TOL_L)
        | (L - LIM.max_length > TOL_L)
        | (np.abs(LV) > LIM.max_velocity + TOL_V)
        | (np.abs(w) > LIM.max_velocity + TOL_V)
        | (np.abs(LA) > LIM.max_acceleration + TOL_A)
        | (np.abs(fd_acc) > LIM.max_acceleration + TOL_A)
        | (w**2 - 2.0 * layer.a_stop * d > 2.0 * LIM.max_velocity * TOL_V)
    )
    return int(bad.sum())


def adversarial_sequence(kinds: list[str], amps: list[float], seed: int, seg: int):
    """Demand (pose, rate, acc) (N, 6) from segments of steps/chirps/noise/spikes/NaN."""
    rng = np.random.default_rng(seed)
    g = STANDARD_GRAVITY
    scale = np.array([g, g, g, 20.0, 20.0, 20.0])  # per unit amplitude [m/s^2, rad/s^2]
    P, V, A = [], [], []
    t = np.arange(seg) * DT
    for kind, amp in zip(kinds, amps, strict=True):
        direction = rng.normal(size=6)
        direction /= np.abs(direction).max()
        if kind == "step":  # pose step of up to 0.5 m / 1 rad, zero rates
            p = np.tile(amp * 0.5 * direction * np.array([1, 1, 1, 2, 2, 2]), (seg, 1))
            v, a = np.zeros((seg, 6)), np.zeros((seg, 6))
        elif kind == "chirp":  # consistent chirp 0.5 -> 20 Hz, accel up to 10 g
            ph = 2 * np.pi * (0.5 * t + 0.5 * 19.5 * t**2 / t[-1])
            a = 10.0 * amp * np.sin(ph)[:, None] * direction * scale
            p, v, a = consistent_demand(a)
        elif kind == "noise":  # white noise on every channel (inconsistent)
            p = rng.normal(size=(seg, 6)) * 0.3 * amp
            v = rng.normal(size=(seg, 6)) * 2.0 * amp
            a = rng.normal(size=(seg, 6)) * 10.0 * amp * scale
        elif kind == "spike":  # consistent 10 g / 200 rad/s^2 acceleration spikes
            a = np.zeros((seg, 6))
            for k in rng.integers(0, seg, size=4):
                a[k : k + 20] = 10.0 * amp * direction * scale * rng.choice([-1, 1])
            p, v, a = consistent_demand(a)
        elif kind == "nonfinite":  # NaN/inf sprinkled over a noisy demand
            p = rng.normal(size=(seg, 6)) * 0.1
            v = np.zeros((seg, 6))
            a = rng.normal(size=(seg, 6)) * amp * scale
            mask = rng.random((seg, 6)) < 0.05
            p[mask] = rng.choice([np.nan, np.inf, -np.inf], size=int(mask.sum()))
        else:  # "hold": a large constant pose (up to 1 rad) with its rates zero
            p = np.tile(amp * direction * np.array([0.6, 0.6, 0.6, 1.0, 1.0, 1.0]), (seg, 1))
            v, a = np.zeros((seg, 6)), np.zeros((seg, 6))
        P.append(p)
        V.append(v)
        A.append(a)
    return np.vstack(P), np.vstack(V), np.vstack(A)


def brake_to_rest(layer: SafetyLayer):
    """Simulate the braking fallback from the layer's state; return (violations, steps)."""
    layer = copy.deepcopy(layer)
    l0, w0 = layer.leg_lengths, layer._w.copy()
    v0 = np.abs(layer.leg_velocities)
    bound = math.ceil(v0.max() / (layer.a_brake * DT)) + 3
    out, speeds = [], [v0]
    for _ in range(bound + 50):
        out.append(layer.brake_step())
        speeds.append(np.abs(layer.leg_velocities))
        if speeds[-1].max() <= 1e-9:
            break
    viol = limit_violations(out, layer, l0, w0)
    s = np.array(speeds)
    # each leg's speed never grows while braking (no reversal), up to TOL_REVERSE
    viol += int((np.diff(s, axis=0) > TOL_REVERSE).sum())
    L = np.array([layer.hexapod.leg_lengths(d.pose) for d in out])
    return viol, len(out), bound, L


# ----------------------------------------------------------------------------- kinematics
def test_kinematics_matches_hexapod():
    layer = SafetyLayer(HX, DT)
    rng = np.random.default_rng(0)
    for _ in range(100):
        q = rng.uniform(-1, 1, 6) * np.array([0.2, 0.2, 0.1, 0.3, 0.3, 0.3])
        qd = rng.normal(size=6)
        legs, J, c = layer._kinematics(q, qd)
        np.testing.assert_allclose(legs, HX.leg_lengths(q), rtol=0, atol=1e-13)
        np.testing.assert_allclose(J, HX.jacobian(q), rtol=0, atol=1e-13)
        c_ref = HX.leg_accelerations(q, qd, np.zeros(6))
        np.testing.assert_allclose(c, c_ref, rtol=0, atol=1e-12)


# ----------------------------------------------------------------------------- (1) pass-through
def smooth_small_demand(n: int, seed: int = 0, q0=None):
    """A smooth small demand, consistent by construction: pose ``q0 + c (1 - cos(w t))``
    (0.2..2 Hz, <= 30 mm / 30 mrad, <= 0.5 m/s^2 or rad/s^2), its rate and acceleration
    the backward differences (= the semi-implicit Euler relations, to round-off)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    w = 2 * np.pi * rng.uniform(0.2, 2.0, 6)
    amp = np.minimum(0.03, 0.5 / w**2) * rng.choice([-1.0, 1.0], 6)
    base = np.zeros(6) if q0 is None else np.asarray(q0, dtype=float)
    P = base + amp * (1.0 - np.cos(w * t[:, None]))
    V = np.diff(np.vstack([base, P]), axis=0) / DT
    A = np.diff(np.vstack([np.zeros(6), V]), axis=0) / DT
    return P, V, A


def test_pass_through_smooth_small_demand():
    layer = SafetyLayer(HX, DT)
    P, V, A = smooth_small_demand(2000)
    assert np.abs(P).max() <= 0.06  # genuinely "well inside"
    for p, v, a in zip(P, V, A, strict=True):
        d = PlatformDemand(pose=p, velocity=v, acceleration=a)
        out = layer.step(d)
        assert not layer.active and layer.consistent and not layer.fault
        np.testing.assert_allclose(out.pose, p, rtol=0, atol=1e-12)
        np.testing.assert_allclose(out.velocity, v, rtol=0, atol=1e-12)
        np.testing.assert_allclose(out.acceleration, a, rtol=0, atol=1e-12)
        assert out.pose is not d.pose  # a new demand, not the caller's arrays
    assert layer.n_active_steps == 0 and layer.n_inconsistent_steps == 0
    assert all(c.sum() == 0 for c in layer.limit_counts.values())
    assert layer.max_leg_correction == 0.0 and np.all(layer.max_correction == 0.0)


@settings(
    max_examples=examples(8, long=1000), derandomize=DERANDOMIZE, deadline=None, database=None
)
@given(seed=st.integers(0, 10**6), q0=st.lists(st.floats(-0.05, 0.05), min_size=6, max_size=6))
def test_pass_through_property(seed, q0):
    """Consistent + safe => emitted == demanded, from any start pose at rest.

    *Safe* is checked here independently of the layer, and cases that are not are
    discarded (``assume``): every leg of every sample inside the layer's stroke
    ``[min_length + stroke_margin, max_length - stroke_margin]`` by at least its stopping
    distance ``v^2 / (2 a_stop)`` at the layer's braking deceleration (``a_stop = 0.9
    a_max``), in the direction it moves. The long profile found the two cases this rules
    out: a start pose of -0.047 in five freedoms with a leg outside that stroke (refused
    at construction, as documented), and a demand passing 1.6 mm inside it while still
    moving towards it (limited, as it must be)."""
    P, V, A = smooth_small_demand(300, seed, q0=q0)
    legs = HX.leg_lengths(np.vstack([np.asarray(q0, dtype=float), P]))
    rates = np.diff(legs, axis=0) / DT
    stop = rates**2 / (2.0 * 0.9 * HX.limits.max_acceleration)
    margin = SafetyLayer(HX, DT).stroke_margin
    lo, hi = HX.limits.min_length + margin, HX.limits.max_length - margin
    assume(legs[0].min() > lo and legs[0].max() < hi)
    assume(np.all(legs[1:] - np.where(rates < 0, stop, 0.0) > lo))
    assume(np.all(legs[1:] + np.where(rates > 0, stop, 0.0) < hi))
    layer = SafetyLayer(HX, DT, initial_pose=np.array(q0))
    out = run(layer, P, V, A)
    assert layer.n_active_steps == 0 and layer.n_inconsistent_steps == 0
    assert np.array_equal(np.array([o.pose for o in out]), P)
    assert np.array_equal(np.array([o.acceleration for o in out]), A)


def test_inconsistent_demand_is_tracked_and_reported():
    """Consistency is the tested boundary: a 1e-6 m pose offset is not round-off."""
    layer = SafetyLayer(HX, DT)
    P, V, A = smooth_small_demand(2000)
    P = P + 1e-6  # pose no longer the integral of the rates
    out = run(layer, P, V, A)
    assert layer.n_inconsistent_steps > 0 and layer.n_active_steps == 0
    dev = np.array([o.pose for o in out]) - P
    assert np.abs(dev).max() <= 1.1e-6 and np.abs(dev[-1]).max() < 1e-8  # tracked
    assert np.all(layer.max_deviation > 0.0)
    # the emitted stream itself is consistent (semi-implicit Euler) to consistency_tol
    # (re-synchronisation to a demand within tolerance) and to round-off otherwise
    Q = np.array([o.pose for o in out])
    Qd = np.array([o.velocity for o in out])
    Qdd = np.array([o.acceleration for o in out])
    tol = layer.consistency_tol
    np.testing.assert_allclose(np.diff(Qd, axis=0), Qdd[1:] * DT, rtol=0, atol=tol)
    np.testing.assert_allclose(np.diff(Q, axis=0), Qd[1:] * DT, rtol=0, atol=tol)
    assert limit_violations(out, layer) == 0


# ----------------------------------------------------------------------------- (2) properties
KINDS = st.sampled_from(["step", "chirp", "noise", "spike", "nonfinite", "hold"])


@settings(
    max_examples=examples(10, long=250),
    derandomize=DERANDOMIZE,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    kinds=st.lists(KINDS, min_size=2, max_size=3),
    amps=st.lists(st.floats(0.05, 1.0), min_size=3, max_size=3),
    seed=st.integers(0, 2**31 - 1),
)
def test_adversarial_sequences_stay_within_limits(kinds, amps, seed):
    layer = SafetyLayer(HX, DT)
    P, V, A = adversarial_sequence(kinds, amps[: len(kinds)], seed, seg=200)
    rest = np.zeros((REST_STEPS, 6))
    out = run(layer, np.vstack([P, rest]), np.vstack([V, rest]), np.vstack([A, rest]))
    viol = limit_violations(out, layer)
    STATS["sequences"] += 1
    STATS["samples"] += len(out)
    STATS["violations"] += viol
    assert viol == 0
    assert layer.n_guarantee_breaches == 0
    emitted = np.array([[*o.pose, *o.velocity, *o.acceleration] for o in out])
    assert np.isfinite(emitted).all()
    # back at neutral, at rest, and passing the (now consistent) rest demand through
    assert np.abs(out[-1].pose).max() < 1e-9 and np.abs(out[-1].velocity).max() < 1e-9
    assert not layer.active
    # the emitted stream is consistent (semi-implicit Euler) throughout
    Q, Qd, Qdd = emitted[:, :6], emitted[:, 6:12], emitted[:, 12:]
    tol = layer.consistency_tol + 1e-13
    assert np.abs(np.diff(Qd, axis=0) - Qdd[1:] * DT).max() <= tol
    assert np.abs(np.diff(Q, axis=0) - Qd[1:] * DT).max() <= tol


@pytest.mark.parametrize("stroke_margin", [0.0, None], ids=["whole-stroke", "default-margin"])
def test_end_stop_chase_at_full_speed(stroke_margin):
    """A consistent demand driving every axis hard into the end stops (worst case for
    the stopping condition): legs reach the stroke boundary region and never pass it;
    with the default stroke margin (the servo's, 7.4 mm) the boundary is the margin's."""
    for axis in range(6):
        for sign in (-1.0, 1.0):
            layer = SafetyLayer(HX, DT, stroke_margin=stroke_margin)
            acc = np.zeros((800, 6))
            acc[:, axis] = sign * (10 * STANDARD_GRAVITY if axis < 3 else 50.0)
            P, V, A = consistent_demand(acc)
            out = run(layer, P, V, A)
            assert limit_violations(out, layer) == 0
            assert layer.n_guarantee_breaches == 0
            L = HX.leg_lengths(np.array([o.pose for o in out]))
            margin = np.minimum(L - LIM.min_length, LIM.max_length - L).min()
            assert margin >= layer.stroke_margin - 1e-9  # never inside the kept margin
            # it did get to the end stop region (not trivially safe)
            assert margin - layer.stroke_margin < 1e-3


# ----------------------------------------------------------------------------- (3) stopping
@settings(max_examples=examples(6, long=200), derandomize=DERANDOMIZE, deadline=None, database=None)
@given(seed=st.integers(0, 2**31 - 1), amp=st.floats(0.3, 1.0))
def test_braking_fallback_brings_every_leg_to_rest(seed, amp):
    layer = SafetyLayer(HX, DT)
    P, V, A = adversarial_sequence(["spike", "chirp", "noise"], [amp] * 3, seed, seg=150)
    n_states = 0
    for k, (p, v, a) in enumerate(zip(P, V, A, strict=True)):
        layer.step(PlatformDemand(pose=p, velocity=v, acceleration=a))
        if k % 75 == 40:
            viol, steps, bound, L = brake_to_rest(layer)
            STATS["brake_runs"] += 1
            n_states += 1
            assert viol == 0
            assert steps <= bound  # at rest within ceil(v/(a_brake dt)) + 3 samples
            assert L.min() >= LIM.min_length and L.max() <= LIM.max_length
    assert n_states == 6


def test_braking_from_full_speed_next_to_end_stop():
    """The tightest emitted states: at the velocity limit heading into an end stop."""
    for axis in (0, 2, 3):
        layer = SafetyLayer(HX, DT)
        acc = np.zeros((800, 6))
        acc[:, axis] = 10 * STANDARD_GRAVITY if axis < 3 else 50.0
        P, V, A = consistent_demand(acc)
        worst = None
        for p, v, a in zip(P, V, A, strict=True):
            layer.step(PlatformDemand(pose=p, velocity=v, acceleration=a))
            slack = layer.stopping_slack().min()
            assert slack >= 0.0
            if np.abs(layer.leg_velocities).max() > 0.5 * LIM.max_velocity and (
                worst is None or slack < worst[0]
            ):
                worst = (slack, copy.deepcopy(layer))
        assert worst is not None
        viol, steps, bound, _ = brake_to_rest(worst[1])
        assert viol == 0 and steps <= bound


def test_nonfinite_demand_brakes_and_flags_fault():
    layer = SafetyLayer(HX, DT)
    P, V, A = consistent_demand(np.tile([3.0, 0, 0, 0, 0, 0], (150, 1)))
    run(layer, P, V, A)
    v_before = np.abs(layer.leg_velocities)
    assert v_before.max() > 0.1
    bad = PlatformDemand(pose=np.full(6, np.nan), velocity=np.zeros(6), acceleration=np.zeros(6))
    out = [layer.step(bad)]
    assert layer.fault and layer.active and layer.n_fault_steps == 1
    while np.abs(layer.leg_velocities).max() > 1e-9 and len(out) < 500:
        out.append(layer.step(bad))
    assert np.abs(layer.leg_velocities).max() <= 1e-9
    assert len(out) <= math.ceil(v_before.max() / (layer.a_brake * DT)) + 3
    assert all(np.isfinite(o.pose).all() for o in out)
    assert layer.n_fault_steps == len(out)


# ----------------------------------------------------------------------------- (4) counters
def test_counters_and_flags_count_what_happened():
    layer = SafetyLayer(HX, DT)
    P, V, A = smooth_small_demand(200)
    run(layer, P, V, A)
    assert layer.counters["n_active_steps"] == 0 and layer.n_steps == 200
    # a 10 g surge spike: the acceleration limit must act
    acc = np.zeros((100, 6))
    acc[:10, 0] = 10 * STANDARD_GRAVITY
    P2, V2, A2 = consistent_demand(acc, q0=P[-1], qd0=V[-1])
    flags, inconsistent, scales = [], [], []
    for p, v, a in zip(P2, V2, A2, strict=True):
        out = layer.step(PlatformDemand(pose=p, velocity=v, acceleration=a))
        flags.append(layer.active)
        inconsistent.append(not layer.consistent)
        scales.append(layer.last_scale)
    assert flags[0] and scales[0] < 0.2  # 10 g scaled to below the ~0.3 g leg limit
    assert layer.n_active_steps == sum(flags) and layer.n_steps == 300
    assert layer.n_inconsistent_steps == sum(inconsistent)
    assert layer.limit_counts["acceleration"].sum() >= 1
    assert set(layer.limit_counts) == set(LIMIT_KINDS)
    assert layer.max_leg_correction > 5.0  # > 10 g demand vs < 3.1 m/s^2 emitted
    assert layer.max_correction[0] > 0.8 * 10 * STANDARD_GRAVITY - LIM.max_acceleration
    # a direction-preserving scale: the surge-only spike disturbs the other axes little
    assert np.abs(out.pose[1:] - P2[-1, 1:]).max() < 1e-3
    # faults
    n_fault = layer.n_fault_steps
    layer.step(PlatformDemand(pose=np.zeros(6), velocity=np.array([np.inf, 0, 0, 0, 0, 0])))
    assert layer.fault and layer.n_fault_steps == n_fault + 1
    layer.step(PlatformDemand())
    assert not layer.fault
    layer.reset()
    assert layer.n_steps == 0 and layer.n_active_steps == 0 and layer.max_leg_correction == 0
    assert all(c.sum() == 0 for c in layer.limit_counts.values())


def test_latched_fault_holds_until_reset():
    layer = SafetyLayer(HX, DT, latch_faults=True)
    layer.step(PlatformDemand(pose=np.full(6, np.nan)))
    for _ in range(5):
        out = layer.step(PlatformDemand(pose=np.full(6, 0.01)))
        assert layer.active and not layer.fault
        assert np.array_equal(out.pose, np.zeros(6))  # holds at rest, ignores the demand
    layer.reset()
    P, V, A = smooth_small_demand(10)
    run(layer, P, V, A)
    assert layer.n_active_steps == 0


# ----------------------------------------------------------------------------- (5) arguments
@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"hexapod": "moog"}, "hexapod"),
        ({"dt": 0.0}, "dt"),
        ({"dt": -1e-3}, "dt"),
        ({"dt": math.nan}, "dt"),
        ({"dt": math.inf}, "dt"),
        ({"margin": 0.0}, "margin"),
        ({"margin": 0.6}, "margin"),
        ({"margin": math.nan}, "margin"),
        ({"tracking_bandwidth": 0.0}, "tracking_bandwidth"),
        ({"tracking_bandwidth": math.inf}, "tracking_bandwidth"),
        ({"consistency_tol": -1e-9}, "consistency_tol"),
        ({"consistency_tol": math.nan}, "consistency_tol"),
        ({"latch_faults": "yes"}, "latch_faults"),
        ({"initial_pose": np.array([0.0, 0, 5.0, 0, 0, 0])}, "initial_pose"),
        ({"initial_pose": np.zeros(5)}, "initial_pose"),
        ({"initial_pose": np.full(6, np.nan)}, "initial_pose"),
    ],
)
def test_bad_arguments_raise_naming_the_field(kwargs, field):
    args = {"hexapod": HX, "dt": DT, **kwargs}
    with pytest.raises(ValueError, match=rf"^{field}:"):
        SafetyLayer(**args)


def test_unbounded_limits_and_bad_demand_rejected():
    geo = HX.geometry
    lim = ActuatorLimits(LIM.min_length, LIM.max_length, LIM.max_velocity, math.inf)
    with pytest.raises(ValueError, match=r"^hexapod:.*max_acceleration"):
        SafetyLayer(Hexapod(geo, lim), DT)
    layer = SafetyLayer(HX, DT)
    with pytest.raises(ValueError, match=r"^demand\.velocity:"):
        layer.step(PlatformDemand(velocity=np.zeros(5)))
    with pytest.raises(ValueError, match=r"^pose:"):
        layer.reset(np.array([0.0, 0, 5.0, 0, 0, 0]))


# ----------------------------------------------------------------------------- summary
def test_report_number_of_inputs(capsys):
    """Runs last (file order); prints what was tried."""
    if STATS["sequences"] == 0:
        pytest.skip("property tests not run in this session")
    with capsys.disabled():
        print(f"\nsafety property inputs: {STATS}")
    assert STATS["violations"] == 0 and STATS["sequences"] >= 10 and STATS["brake_runs"] >= 36


def test_stroke_margin_is_resolved_in_one_place() -> None:
    """The layer, the Cueing FMU and the lap comparison take the stroke margin from
    ``resolve_stroke_margin``: None or negative derives the servo's tracking margin
    (independently: ``servo_tracking_margin`` of the default servo), a length in
    [0, stroke/4) is kept, NaN / infinite / too large are refused naming the field."""
    from cueing.platform import ServoParameters, servo_tracking_margin

    hexapod = default_hexapod()
    lim = hexapod.limits
    derived = servo_tracking_margin(ServoParameters(), lim.max_velocity)
    assert resolve_stroke_margin(None, hexapod) == derived
    assert resolve_stroke_margin(-1.0, hexapod) == derived
    assert SafetyLayer(hexapod, 1e-3).stroke_margin == derived
    assert resolve_stroke_margin(0.002, hexapod) == 0.002
    quarter = 0.25 * (lim.max_length - lim.min_length)
    for bad in (math.nan, math.inf, -math.inf, quarter, True):
        with pytest.raises(ValueError, match="stroke_margin: got"):
            resolve_stroke_margin(bad, hexapod)
