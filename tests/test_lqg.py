"""Tests of the LQG optimal cueing filter (cueing.algorithms.lqg)."""

from __future__ import annotations

import copy
import dataclasses
import math

import control
import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from cueing.algorithms.base import CueingAlgorithm
from cueing.algorithms.lqg import LQGCueing, LQGParameters, lqg_design
from cueing.frames import STANDARD_GRAVITY
from cueing.hexapod import default_hexapod
from cueing.vehicle import braking_manoeuvre

DT = 0.001
REST = np.array([0.0, 0.0, STANDARD_GRAVITY])


@pytest.fixture(scope="module")
def algo() -> LQGCueing:
    return LQGCueing(DT)


@pytest.fixture(scope="module")
def braking():
    return braking_manoeuvre(dt=DT)


@pytest.fixture(scope="module")
def braking_run(braking):
    return LQGCueing(DT).simulate(braking.specific_force, braking.angular_velocity)


def _freq(sys: control.StateSpace, w: np.ndarray) -> np.ndarray:
    return np.array([complex(np.squeeze(sys(1j * wk))) for wk in w])


# ---------------------------------------------------------------- (1) perfect tracking
def test_cheap_platform_motion_gives_perfect_tracking(algo: LQGCueing) -> None:
    # Platform weights R2, R3, R5 -> 0 against R4 = 1 (R1 = 1e-6 only bounds the loop
    # bandwidth, ~1.5e3 rad/s, below the 1 kHz Nyquist frequency): at 0.5 rad/s the
    # displacement penalty relative to the error penalty, R3 / (w^4 |O|^2), is ~2e-11, so the
    # optimum is F = 1 up to the causal deficit, which shrinks with the platform weights
    # (observed max |F - 1| 0.062 at 1e-10 and 0.027 at 1e-12 on [0.5, 10] rad/s, largest
    # at the low end). The shaping break omega_w = 1000 rad/s keeps input power in the band.
    w = np.linspace(0.5, 10.0, 40)
    errors = []
    for eps in (1e-10, 1e-12):
        cheap = lqg_design(1e-6, eps, eps, 1.0, eps, 1000.0)
        errors.append(np.max(np.abs(_freq(cheap.filter[2, 0], w) - 1.0)))
    assert errors[1] < 0.05
    assert errors[1] < 0.6 * errors[0]  # and it converges as the weights go to 0
    # the default (workspace-limited) filter is far from 1, so the test discriminates
    assert np.max(np.abs(_freq(algo.filter_ss("surge"), w) - 1.0)) > 0.5


# ---------------------------------------------------------------- (2) washout
@pytest.mark.parametrize("axis", ["surge", "sway", "heave"])
def test_zero_dc_gain_to_displacement_and_velocity(algo: LQGCueing, axis: str) -> None:
    F = algo.filter_ss(axis, outputs="all")
    dc = np.asarray(F.dcgain(), dtype=float).ravel()
    # DC gains are solves with cond(A) ~ 1e3: rounding level is ~1e-13 m per m/s^2
    assert abs(dc[0]) < 1e-10 and abs(dc[1]) < 1e-10 and abs(dc[2]) < 1e-10


def test_step_returns_displacement_to_zero(algo: LQGCueing) -> None:
    # slowest closed-loop pole ~0.1 rad/s: after 150 s its mode decays by exp(-15) ~ 3e-7
    F = algo.filter_ss("surge", outputs="all")
    t = np.linspace(0.0, 150.0, 15001)
    y = np.asarray(control.step_response(F, T=t).outputs)
    s = y[0, 0] if y.ndim == 3 else y[0]
    assert np.max(np.abs(s)) > 1e-3  # it does move (a 1 m/s^2 step)
    assert abs(s[-1]) < 1e-5 * np.max(np.abs(s)) + 1e-9


def test_residual_displacement_without_integral_weight() -> None:
    # R5 = 0 (eq. (1) as printed): DC displacement gain = omega_w P_ce[s, w] / (R1 K_s^2)
    r1, wn = 1.0, 1.0
    d = lqg_design(r1, 1.0, 10.0, 100.0, 0.0, wn)
    no = d.n_otolith
    i_s = no + 1  # index of s in the controlled state [x_os, v, s, sigma]
    k_s = d.K[0, 1 + no + i_s]
    expected = wn * d.P_ce[i_s, 0] / (r1 * k_s**2)
    dc = float(np.asarray(d.filter.dcgain()).ravel()[0])
    assert abs(expected) > 0.1  # a real offset ...
    assert dc == pytest.approx(expected, rel=1e-8)  # ... as derived
    # and it vanishes for the random-walk model omega_w = 0
    d0 = lqg_design(r1, 1.0, 10.0, 100.0, 0.0, 0.0)
    assert abs(float(np.asarray(d0.filter.dcgain()).ravel()[0])) < 1e-10


# ---------------------------------------------------------------- (3) stability
@pytest.mark.parametrize(
    "weights",
    [(0.003, 0.0, 100.0, 1.0, 1.0, 300.0), (1.0, 1.0, 10.0, 100.0, 0.0, 1.0),
     (1.0, 0.0, 0.0, 1.0, 1.0, 0.0), (1e-8, 1e-8, 1e-8, 1.0, 1e-8, 100.0)],
)  # fmt: skip
def test_closed_loop_stable(weights: tuple[float, ...]) -> None:
    d = lqg_design(*weights)
    assert np.all(d.closed_loop_poles.real < 0.0)
    assert np.all(np.linalg.eigvals(np.asarray(d.filter.A)).real < 0.0)


# ---------------------------------------------------------------- (4) Riccati
def test_riccati_solution_matches_scipy_and_satisfies_care(algo: LQGCueing) -> None:
    d = algo.design("surge")
    # independent solution on the whole augmented system (stabilisable for omega_w > 0)
    P = scipy.linalg.solve_continuous_are(d.A, d.B, d.Q, np.array([[d.R1]]))
    K = d.B.T @ P / d.R1
    np.testing.assert_allclose(d.K, K, rtol=1e-6, atol=1e-9 * np.max(np.abs(K)))
    residual = d.A.T @ P + P @ d.A - P @ d.B @ d.B.T @ P / d.R1 + d.Q
    assert np.max(np.abs(residual)) < 1e-8 * np.max(np.abs(d.Q))
    # the design's controlled block satisfies its own CARE to rounding
    ne = 1 + d.n_otolith
    Ac, Bc, Qc = d.A[ne:, ne:], d.B[ne:], d.Q[ne:, ne:]
    Pc = d.P_cc
    res_c = Ac.T @ Pc + Pc @ Ac - Pc @ Bc @ Bc.T @ Pc / d.R1 + Qc
    assert np.max(np.abs(res_c)) < 1e-8 * np.max(np.abs(Qc))


def test_random_walk_design_is_the_limit_of_lqr() -> None:
    # omega_w = 0 is not stabilisable (control.lqr fails); the gain is continuous in omega_w
    d0 = lqg_design(1.0, 1.0, 10.0, 1.0, 1.0, 0.0)
    d1 = lqg_design(1.0, 1.0, 10.0, 1.0, 1.0, 1e-7)
    K1, _, _ = control.lqr(d1.A, d1.B, d1.Q, np.array([[d1.R1]]))
    np.testing.assert_allclose(d0.K, np.asarray(K1), rtol=1e-5, atol=1e-8)


# ---------------------------------------------------------------- (5) discretisation
def test_discrete_step_matches_continuous(algo: LQGCueing) -> None:
    # For a step input (constant over every sample) the zero-order hold is exact, so the
    # discrete samples equal the continuous response up to rounding in expm.
    n = 3000
    f = np.tile(REST, (n, 1))
    f[:, 0] += -10.0
    a = copy.deepcopy(algo)
    a.reset()
    pose, vel, acc = a.simulate(f, np.zeros((n, 3)))
    t = np.arange(n) * DT
    F = algo.filter_ss("surge", outputs="all")
    y = np.asarray(control.forced_response(F, T=t, U=-10.0 * np.ones(n)).outputs)
    scale = np.max(np.abs(y), axis=1)
    np.testing.assert_allclose(pose[:, 0], y[0], atol=1e-9 * scale[0] + 1e-12)
    np.testing.assert_allclose(vel[:, 0], y[1], atol=1e-9 * scale[1] + 1e-12)
    np.testing.assert_allclose(acc[:, 0], y[2], atol=1e-9 * scale[2] + 1e-12)


def test_discrete_system_is_c2d_of_filter(algo: LQGCueing) -> None:
    ref = control.c2d(algo.filter_ss("sway", outputs="all"), DT, method="zoh")
    sysd = algo.discrete_system("sway")
    for m in ("A", "B", "C", "D"):
        np.testing.assert_allclose(getattr(sysd, m), getattr(ref, m), rtol=1e-12, atol=1e-15)


def test_velocity_is_derivative_of_displacement(braking_run) -> None:
    pose, vel, _ = braking_run
    # trapezoid rule on exact samples of a C1 trajectory: error O(dt^2 * jerk-ish), < 1e-6 m
    ds = np.diff(pose[:, 0])
    trap = 0.5 * DT * (vel[1:, 0] + vel[:-1, 0])
    assert np.max(np.abs(ds - trap)) < 1e-6


# ---------------------------------------------------------------- (6) braking manoeuvre
def test_braking_stays_inside_limits_with_margin(braking, braking_run) -> None:
    pose, vel, acc = braking_run
    hexa = default_hexapod()
    env = hexa.single_axis_envelope()[0]
    vlim = hexa.single_axis_velocity_limits()[0]
    alim = hexa.single_axis_acceleration_limits()[0]
    s, v, a = pose[:, 0], vel[:, 0], acc[:, 0]
    assert 0.9 * env[0] < s.min() and s.max() < 0.9 * env[1]
    assert np.max(np.abs(v)) < 0.9 * vlim
    assert np.max(np.abs(a)) < 0.9 * alim
    # leg level (the velocity limit falls with the surge displacement)
    u = hexa.limit_utilisation(
        hexa.leg_lengths(pose), hexa.leg_velocities(pose, vel),
        hexa.leg_accelerations(pose, vel, acc),
    )  # fmt: skip
    assert u.max() < 0.9
    # the cue uses the workspace: velocity well towards its limit, a strong onset
    assert np.max(np.abs(v)) > 0.6 * vlim
    assert a.min() < -1.5
    # other axes untouched
    assert np.all(pose[:, 1:] == 0.0)


def test_braking_false_cue_follows_onset_immediately(braking, braking_run) -> None:
    _, _, acc = braking_run
    t = braking.time
    fx = braking.specific_force[:, 0]
    a = acc[:, 0]
    onset = t[np.flatnonzero(fx < -0.01)[0]]
    brake_end = t[np.flatnonzero(fx < -0.01)[-1]]
    k_peak = int(np.argmin(a))
    k_sign = k_peak + int(np.flatnonzero(a[k_peak:] > 0.0)[0])
    # onset cue right after the brake onset (correct sign from the start)
    assert onset < t[k_peak] < onset + 0.3
    assert np.max(a[(t >= onset) & (t <= t[k_peak])]) <= 1e-3 * abs(a[k_peak])
    # false cue immediately after the onset (paper section 4.2), while the car still brakes
    assert t[k_sign] - t[k_peak] < 0.4
    assert t[k_sign] < brake_end
    assert fx[k_sign] < -30.0
    assert np.max(a[k_sign:]) > 0.1


# ---------------------------------------------------------------- (7) state and params
def test_is_cueing_algorithm_and_rest_gives_initial_pose() -> None:
    pose0 = [0.1, 0.0, 0.0, 0.0, 0.0, 0.02]
    a = LQGCueing(DT, initial_pose=pose0)
    assert isinstance(a, CueingAlgorithm) and a.name == "lqg"
    for _ in range(50):
        d = a.step(REST, np.zeros(3))
    np.testing.assert_array_equal(d.pose, pose0)
    np.testing.assert_array_equal(d.velocity, np.zeros(6))
    np.testing.assert_array_equal(d.acceleration, np.zeros(6))


def test_simulate_equals_step_and_deepcopy_is_snapshot(braking) -> None:
    f = braking.specific_force[900:1400]
    w = braking.angular_velocity[900:1400]
    a = LQGCueing(DT, initial_pose=[0.05, 0, 0, 0, 0, 0])
    a.simulate(f[:200], w[:200])
    snap = copy.deepcopy(a)
    pose, vel, acc = a.simulate(f[200:], w[200:])
    for k in range(300):
        d = snap.step(f[200 + k], w[200 + k])
        np.testing.assert_array_equal(d.pose, pose[k])
        np.testing.assert_array_equal(d.velocity, vel[k])
        np.testing.assert_array_equal(d.acceleration, acc[k])
    a.reset()
    fresh = LQGCueing(DT, initial_pose=[0.05, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(a.simulate(f, w)[0], fresh.simulate(f, w)[0])


def test_weight_change_rebuilds_filter(algo: LQGCueing) -> None:
    p = dataclasses.replace(LQGParameters(), surge_acceleration_weight=0.03)
    b = LQGCueing(DT, p)
    w = np.array([1.0, 3.0])
    assert np.all(
        np.abs(_freq(b.filter_ss("surge"), w)) < np.abs(_freq(algo.filter_ss("surge"), w))
    )
    np.testing.assert_array_equal(b.filter_ss("sway").A, algo.filter_ss("sway").A)


@pytest.mark.parametrize(
    ("field", "value"),
    [("surge_acceleration_weight", 0.0), ("sway_velocity_weight", -1.0),
     ("heave_error_weight", math.nan), ("surge_displacement_weight", math.inf),
     ("sway_shaping_omega", -0.1), ("heave_displacement_integral_weight", True),
     ("surge_error_weight", "1")],
)  # fmt: skip
def test_bad_parameters_raise_naming_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=rf"^{field}: got .*, expected"):
        LQGParameters(**{field: value})  # type: ignore[arg-type]


def test_position_must_be_penalised() -> None:
    with pytest.raises(ValueError, match=r"surge_displacement_weight.*expected"):
        LQGParameters(surge_displacement_weight=0.0, surge_displacement_integral_weight=0.0)


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="initial_pose: got"):
        LQGCueing(DT, initial_pose=[0.0] * 5)
    with pytest.raises(ValueError, match="dt: got"):
        LQGCueing(0.2)  # Nyquist 15.7 rad/s below the fastest filter pole, 26.6 rad/s
    with pytest.raises(ValueError, match="params: got"):
        LQGCueing(DT, params={"surge_acceleration_weight": 1.0})  # type: ignore[arg-type]
    a = LQGCueing(DT)
    with pytest.raises(ValueError, match="axis: got 'pitch'"):
        a.filter_ss("pitch")
    with pytest.raises(ValueError, match="specific_force: got shape"):
        a.step(np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError, match="expected two arrays"):
        a.simulate(np.zeros((4, 3)), np.zeros((3, 3)))


def test_scipy_lsim_agrees_on_braking(braking, braking_run) -> None:
    # independent simulator of the continuous filter with the same hold (scipy.signal.lsim
    # with linear interpolation differs by O(dt) from ZOH: 1 % of the peak is ample here)
    pose, vel, acc = braking_run
    F = LQGCueing(DT).filter_ss("surge", outputs="all")
    sys = scipy.signal.StateSpace(F.A, F.B, F.C, F.D)
    _, y, _ = scipy.signal.lsim(sys, braking.specific_force[:, 0], braking.time)
    for k, arr in enumerate((pose[:, 0], vel[:, 0], acc[:, 0])):
        assert np.max(np.abs(arr - y[:, k])) < 0.01 * np.max(np.abs(y[:, k]))


def test_reference_gain_scales_the_demand_exactly(braking) -> None:
    # the design is linear and the gain multiplies the input: the demand of k f with gain 1
    # equals the demand of f with gain k (to round-off), per axis
    f, w = braking.specific_force[:2000], braking.angular_velocity[:2000]
    scaled = LQGCueing(DT, LQGParameters(surge_reference_gain=0.25, heave_reference_gain=0.5))
    pose, vel, acc = scaled.simulate(f, w)
    g = np.array([0.25, 1.0, 0.5])
    rest = np.array([0.0, 0.0, STANDARD_GRAVITY])
    f_k = rest + g * (f - rest)
    ref_pose, ref_vel, ref_acc = LQGCueing(DT).simulate(f_k, w)
    for got, want in ((pose, ref_pose), (vel, ref_vel), (acc, ref_acc)):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)
    assert np.ptp(acc[:, 0]) > 0.1
    with pytest.raises(ValueError, match=r"^sway_reference_gain: got -0.1, expected"):
        LQGParameters(sway_reference_gain=-0.1)
