"""Tests for cueing.vestibular.

Reference values are computed here, independently of the code under test, straight from the
published transfer functions (Reid & Nahon 1985):

    otolith  H(s) = K (tau_a s + 1) / ((tau_L s + 1)(tau_S s + 1))
    canal    H(s) = tau_L tau_a s^2 / ((tau_L s + 1)(tau_S s + 1)(tau_a s + 1))

evaluated with complex arithmetic, and their step responses by partial fractions.
"""

from __future__ import annotations

import copy
import math
import re

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis_profiles import DERANDOMIZE, examples

from cueing.frames import STANDARD_GRAVITY
from cueing.vestibular import (
    CHANNELS,
    REID_NAHON_1985,
    REID_NAHON_1985_THRESHOLDS,
    REST_STIMULUS,
    CanalParameters,
    OtolithParameters,
    PerceptionThresholds,
    VestibularFilter,
    VestibularParameters,
    canal_ss,
    otolith_ss,
    perceived,
    vestibular_ss,
)

RN = REID_NAHON_1985
CANALS = {"omega_x": RN.canal_roll, "omega_y": RN.canal_pitch, "omega_z": RN.canal_yaw}
OTOLITHS = {"f_x": RN.otolith_x, "f_y": RN.otolith_y, "f_z": RN.otolith_z}
FREQS = np.array([1e-3, 0.03, 0.2, 1.0, 3.0, 10.0, 100.0])  # [rad/s]


# ---- independent reference formulas ---------------------------------------------------


def otolith_tf(s: complex | np.ndarray, p: OtolithParameters) -> np.ndarray:
    return p.gain * (p.tau_lead * s + 1) / ((p.tau_long * s + 1) * (p.tau_short * s + 1))


def canal_tf(s: complex | np.ndarray, p: CanalParameters) -> np.ndarray:
    tl, ts, ta = p.tau_long, p.tau_short, p.tau_adapt
    return tl * ta * s**2 / ((tl * s + 1) * (ts * s + 1) * (ta * s + 1))


def otolith_step(t: np.ndarray, p: OtolithParameters) -> np.ndarray:
    """Unit-step response by partial fractions (distinct tau_L, tau_S)."""
    ta, tl, ts = p.tau_lead, p.tau_long, p.tau_short
    return p.gain * (
        1.0 + (ta - tl) / (tl - ts) * np.exp(-t / tl) + (ta - ts) / (ts - tl) * np.exp(-t / ts)
    )


def canal_step(t: np.ndarray, p: CanalParameters) -> np.ndarray:
    """Unit-step response: sum of residues of H(s)/s at s = -1/tau_i (distinct taus)."""
    taus = [p.tau_long, p.tau_short, p.tau_adapt]
    y = np.zeros_like(t)
    for i, ti in enumerate(taus):
        others = [tj for j, tj in enumerate(taus) if j != i]
        residue = (
            p.tau_long * p.tau_adapt * (-1.0 / ti) / (ti * math.prod(1 - tj / ti for tj in others))
        )
        y = y + residue * np.exp(-t / ti)
    return y


def freq_response(sys: control.StateSpace, w: np.ndarray) -> np.ndarray:
    """C (jwI - A)^-1 B + D from the realisation's matrices, shape (len(w), ny, nu)."""
    n = sys.nstates
    return np.array(
        [sys.C @ np.linalg.solve(1j * wk * np.eye(n) - sys.A, sys.B) + sys.D for wk in w]
    )


# ---- parameter sets --------------------------------------------------------------------


def test_reid_nahon_values_are_the_published_ones() -> None:
    otolith = OtolithParameters(gain=0.4, tau_lead=13.2, tau_long=5.33, tau_short=0.66)
    assert RN.otolith_x == RN.otolith_y == RN.otolith_z == otolith
    assert RN.canal_roll == CanalParameters(tau_long=6.1, tau_short=0.1, tau_adapt=30.0)
    assert RN.canal_pitch == CanalParameters(tau_long=5.3, tau_short=0.1, tau_adapt=30.0)
    assert RN.canal_yaw == CanalParameters(tau_long=10.2, tau_short=0.1, tau_adapt=30.0)
    assert "UTIAS" in RN.source


def test_thresholds_values_and_units() -> None:
    expected = [0.17, 0.17, 0.28, *np.deg2rad([3.0, 3.6, 2.6])]
    np.testing.assert_allclose(REID_NAHON_1985_THRESHOLDS.as_array(), expected, rtol=1e-15)
    assert RN.thresholds is REID_NAHON_1985_THRESHOLDS


@pytest.mark.parametrize(
    ("factory", "field", "value"),
    [
        (lambda v: OtolithParameters(v, 13.2, 5.33, 0.66), "gain", float("nan")),
        (lambda v: OtolithParameters(0.4, v, 5.33, 0.66), "tau_lead", -1.0),
        (lambda v: OtolithParameters(0.4, 13.2, v, 0.66), "tau_long", float("inf")),
        (lambda v: OtolithParameters(0.4, 13.2, 5.33, v), "tau_short", 0.0),
        (lambda v: CanalParameters(v, 0.1, 30.0), "tau_long", float("nan")),
        (lambda v: CanalParameters(6.1, v, 30.0), "tau_short", -0.1),
        (lambda v: CanalParameters(6.1, 0.1, v), "tau_adapt", "30"),
    ],
)
def test_bad_parameters_raise_naming_field_and_value(factory, field: str, value: object) -> None:
    with pytest.raises(ValueError, match=rf"\.{field}: got {value!r}"):
        factory(value)


def test_bad_thresholds_and_parameter_set_raise() -> None:
    with pytest.raises(ValueError, match=r"specific_force: got \(0\.17, 0\.17\)"):
        PerceptionThresholds(specific_force=(0.17, 0.17), angular_velocity=(0.05, 0.06, 0.05))
    with pytest.raises(ValueError, match=r"angular_velocity\[y\]: got nan"):
        PerceptionThresholds((0.17, 0.17, 0.28), (0.05, float("nan"), 0.05))
    with pytest.raises(ValueError, match="canal_pitch: got"):
        VestibularParameters(
            RN.otolith_x, RN.otolith_y, RN.otolith_z,
            RN.canal_roll, RN.otolith_y, RN.canal_yaw, RN.thresholds,
        )  # fmt: skip


# ---- continuous models -----------------------------------------------------------------


def test_dc_gains() -> None:
    # Rounding level only: the DC gain is C A^-1 B evaluated in floating point.
    assert control.dcgain(otolith_ss(RN.otolith_x)) == pytest.approx(0.4, rel=1e-12)
    for p in CANALS.values():
        assert abs(control.dcgain(canal_ss(p))) < 1e-12


def test_poles_and_zeros() -> None:
    o = otolith_ss(RN.otolith_x)
    np.testing.assert_allclose(np.sort(control.poles(o).real), [-1 / 0.66, -1 / 5.33], rtol=1e-12)
    np.testing.assert_allclose(control.zeros(o), [-1 / 13.2], rtol=1e-9)
    for p in CANALS.values():
        c = canal_ss(p)
        poles = control.poles(c)
        assert np.all(poles.imag == 0)
        expected = np.sort([-1 / p.tau_short, -1 / p.tau_long, -1 / p.tau_adapt])
        np.testing.assert_allclose(np.sort(poles.real), expected, rtol=1e-12)
        # Double zero at s = 0. A double root is computed to ~sqrt(eps * |A|) ~ 1e-8, hence
        # the tolerance.
        zeros = control.zeros(c)
        assert zeros.size == 2
        assert np.max(np.abs(zeros)) < 1e-6


@pytest.mark.parametrize("name", CHANNELS)
def test_frequency_response_matches_published_formula(name: str) -> None:
    # Evaluating C (jwI - A)^-1 B with a well-conditioned A costs a few ulps of the passband
    # gain (absolute ~1e-16, i.e. <1e-12 relative at the lowest frequency, where the canal
    # gain is ~2e-4); 1e-10 relative leaves margin while still catching any wrong
    # coefficient or swapped axis (both give O(1) errors).
    i = CHANNELS.index(name)
    sys = vestibular_ss()
    H = freq_response(sys, FREQS)
    s = 1j * FREQS
    expected = otolith_tf(s, OTOLITHS[name]) if name in OTOLITHS else canal_tf(s, CANALS[name])
    np.testing.assert_allclose(H[:, i, i], expected, rtol=1e-10)
    np.testing.assert_allclose(np.abs(H[:, i, i]), np.abs(expected), rtol=1e-10)
    np.testing.assert_allclose(np.angle(H[:, i, i]), np.angle(expected), atol=1e-10)
    off = np.delete(H[:, i, :], i, axis=1)
    assert np.all(off == 0)  # block diagonal: no cross-axis coupling at all


def test_vestibular_ss_structure() -> None:
    sys = vestibular_ss()
    assert (sys.ninputs, sys.noutputs, sys.nstates) == (6, 6, 15)
    assert list(sys.input_labels) == list(CHANNELS)
    assert np.all(sys.D == 0)
    sub = vestibular_ss(channels=["omega_z", "f_x"])
    assert (sub.ninputs, sub.nstates) == (2, 5)
    assert list(sub.input_labels) == ["omega_z", "f_x"]


def _rank(M: np.ndarray) -> int:
    return int(np.linalg.matrix_rank(M))


@pytest.mark.parametrize("name", CHANNELS)
def test_realisations_are_minimal_and_well_conditioned(name: str) -> None:
    p = OTOLITHS.get(name) or CANALS[name]
    sys = otolith_ss(p) if name in OTOLITHS else canal_ss(p)
    n = 2 if name in OTOLITHS else 3  # order of the published transfer function
    assert sys.nstates == n
    assert _rank(control.ctrb(sys.A, sys.B)) == n
    assert _rank(control.obsv(sys.A, sys.C)) == n
    # Eigenvector condition number bounds how much rounding in A is amplified in the modes;
    # a companion form of the canal reaches ~3, the cascade ~1.2.
    assert np.linalg.cond(np.linalg.eig(sys.A)[1]) < 10.0


def test_otolith_pole_zero_cancellation_gives_first_order_minimal_model() -> None:
    p = OtolithParameters(gain=0.4, tau_lead=5.33, tau_long=5.33, tau_short=0.66)
    sys = otolith_ss(p)
    assert sys.nstates == 1
    np.testing.assert_allclose(
        freq_response(sys, FREQS)[:, 0, 0], otolith_tf(1j * FREQS, p), rtol=1e-12
    )


@settings(derandomize=DERANDOMIZE, max_examples=examples(60, long=1000), deadline=None)
@given(
    taus=st.lists(st.floats(0.005, 100.0), min_size=3, max_size=3),
    gain=st.floats(0.05, 5.0),
)
def test_any_valid_parameters_match_formula(taus: list[float], gain: float) -> None:
    # The canal's DC rejection comes from a cancellation of O(1) terms in the high-pass
    # sections, so its absolute error is ~eps times the passband gain (~1) even where |H| is
    # tiny (|H| ~ tau_L tau_a w^2 at low w): hence atol 1e-13 besides rtol 1e-8.
    o = OtolithParameters(gain, *taus)
    c = CanalParameters(*taus)
    s = 1j * FREQS
    np.testing.assert_allclose(
        freq_response(otolith_ss(o), FREQS)[:, 0, 0], otolith_tf(s, o), rtol=1e-8, atol=1e-13
    )
    np.testing.assert_allclose(
        freq_response(canal_ss(c), FREQS)[:, 0, 0], canal_tf(s, c), rtol=1e-8, atol=1e-13
    )


def test_wrong_model_argument_types_raise() -> None:
    with pytest.raises(ValueError, match="expected an OtolithParameters"):
        otolith_ss(RN.canal_roll)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="expected a CanalParameters"):
        canal_ss(RN.otolith_x)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="params: got 'x'"):
        vestibular_ss("x")  # type: ignore[arg-type]


# ---- discrete filter -------------------------------------------------------------------


@pytest.mark.parametrize("dt", [0.001, 0.01])
@pytest.mark.parametrize("name", CHANNELS)
def test_step_response_matches_analytic(name: str, dt: float) -> None:
    # ZOH is exact for a piecewise-constant input, so the samples of the discrete step
    # response equal the continuous one up to rounding: expm() is accurate to ~1e-15 and
    # the stable recursion accumulates at most ~(tau_max/dt) * eps ~ 1e-11. 1e-9 of the
    # step amplitude leaves margin; a Tustin or Euler discretisation would miss by ~1e-4.
    i = CHANNELS.index(name)
    n = int(60.0 / dt)
    u = np.zeros((n, 6))
    u[:, i] = 1.0
    f = VestibularFilter(dt)
    y = f.simulate(u)
    t = dt * np.arange(n)
    expected = otolith_step(t, OTOLITHS[name]) if name in OTOLITHS else canal_step(t, CANALS[name])
    np.testing.assert_allclose(y[:, i], expected, rtol=0, atol=1e-9)
    assert np.all(np.delete(y, i, axis=1) == 0)


@pytest.mark.parametrize("name", ["omega_x", "omega_y", "omega_z"])
def test_sustained_rotation_sensation_decays_with_tau_long(name: str) -> None:
    # Classic result: the sensation of a constant rotation decays with the cupula time
    # constant tau_L. Without adaptation (tau_a -> infinity) the step response is
    # tau_L/(tau_L - tau_S) (exp(-t/tau_L) - exp(-t/tau_S)); past t = 1 s = 10 tau_S the fast
    # term is < 5e-5 of the slow one, so the log-slope gives tau_L to better than 1e-4.
    p = CANALS[name]
    no_adapt = CanalParameters(p.tau_long, p.tau_short, tau_adapt=1e9)
    params = VestibularParameters(
        RN.otolith_x, RN.otolith_y, RN.otolith_z, no_adapt, no_adapt, no_adapt, RN.thresholds
    )
    dt = 0.001
    f = VestibularFilter(dt, params, channels=[name])
    y = f.simulate(np.ones((int(20.0 / dt), 1)))[:, 0]
    t1, t2 = 1.0, 10.0
    tau = (t2 - t1) / math.log(y[int(t1 / dt)] / y[int(t2 / dt)])
    assert tau == pytest.approx(p.tau_long, rel=1e-4)

    # With adaptation (published tau_a = 30 s) the sensation undershoots: it crosses zero at
    # t* = tau_L tau_a ln(tau_a/tau_L)/(tau_a - tau_L) + tau_S (the tau_S lag to first order;
    # the remainder is O(tau_S^2/tau_L) ~ 2 ms), after which the driver feels a reversed
    # rotation.
    f = VestibularFilter(dt, channels=[name])
    y = f.simulate(np.ones((int(40.0 / dt), 1)))[:, 0]
    k = int(np.argmax(y < 0))
    t_zero = dt * (k - 1 + y[k - 1] / (y[k - 1] - y[k]))  # linear interpolation
    tl, ta = p.tau_long, p.tau_adapt
    predicted = tl * ta * math.log(ta / tl) / (ta - tl) + p.tau_short
    assert abs(t_zero - predicted) < 0.01
    assert y[-1] < 0


def test_reset_at_rest_is_steady_state() -> None:
    f = VestibularFilter(0.001)
    f.reset(REST_STIMULUS)
    y = f.simulate(np.tile(REST_STIMULUS, (5000, 1)))
    expected = [0, 0, 0.4 * STANDARD_GRAVITY, 0, 0, 0]
    # The fixed point solves (I - A) x = B u to ~cond * eps; 1e-12 relative is that margin.
    np.testing.assert_allclose(y, np.tile(expected, (5000, 1)), rtol=1e-12, atol=1e-12)
    # Without the steady-state reset the same input produces a start-up transient.
    f.reset()
    assert f.step(REST_STIMULUS)[2] == 0.0
    assert f.step(REST_STIMULUS)[2] < 0.01 * 0.4 * STANDARD_GRAVITY


def test_reset_under_constant_rotation() -> None:
    u0 = [0.0, 0.0, STANDARD_GRAVITY, 0.1, -0.2, 0.5]
    f = VestibularFilter(0.01)
    f.reset(u0)
    y = f.simulate(np.tile(u0, (1000, 1)))
    np.testing.assert_allclose(y[:, 3:], 0.0, atol=1e-12)  # canals: zero DC gain
    np.testing.assert_allclose(y[:, 2], 0.4 * STANDARD_GRAVITY, rtol=1e-12)


def test_discrete_dc_gain_equals_continuous() -> None:
    f = VestibularFilter(0.001)
    dc = f.C @ np.linalg.solve(np.eye(f.n_states) - f.A, f.B) + f.D
    np.testing.assert_allclose(dc, control.dcgain(vestibular_ss()), atol=1e-10)


def _random_input(n: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.asarray(REST_STIMULUS) + rng.normal(scale=[3, 3, 2, 0.3, 0.3, 0.5], size=(n, 6))


@pytest.mark.parametrize("modal", [True, False])
def test_step_and_simulate_agree(modal: bool) -> None:
    # modal=False uses degenerate canals (tau_L == tau_a: repeated pole, not diagonalisable),
    # which forces simulate() onto its state-space recursion path.
    params = RN
    if not modal:
        rep = CanalParameters(tau_long=6.1, tau_short=0.1, tau_adapt=6.1)
        params = VestibularParameters(
            RN.otolith_x, RN.otolith_y, RN.otolith_z, rep, rep, rep, RN.thresholds
        )
    a = VestibularFilter(0.001, params)
    assert (a._modal is not None) == modal
    u = _random_input(3000)
    a.reset(u[0])
    b = copy.deepcopy(a)
    y_batch = np.vstack([a.simulate(u[:1700]), a.simulate(u[1700:])])
    y_step = np.array([b.step(uk) for uk in u])
    # Same model, different summation order (modal form): agreement to rounding.
    np.testing.assert_allclose(y_batch, y_step, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.state, b.state, rtol=1e-12, atol=1e-12)


def test_deepcopy_is_a_snapshot() -> None:
    f = VestibularFilter(0.001)
    f.reset(REST_STIMULUS)
    u = _random_input(600, seed=2)
    for uk in u[:100]:
        f.step(uk)
    assert isinstance(f.state, np.ndarray)
    snap = copy.deepcopy(f)
    saved = snap.state.copy()
    y1 = np.array([f.step(uk) for uk in u[100:]])
    assert not np.allclose(f.state, saved)
    np.testing.assert_array_equal(snap.state, saved)  # snapshot unaffected by stepping f
    restored = copy.deepcopy(snap)
    y2 = np.array([restored.step(uk) for uk in u[100:]])
    np.testing.assert_allclose(y2, y1, rtol=1e-14, atol=1e-14)


def test_channel_subset_matches_full_filter() -> None:
    u = _random_input(500, seed=3)
    full = VestibularFilter(0.002)
    sub = VestibularFilter(0.002, channels=("omega_y", "f_z"))
    assert sub.channels == ("omega_y", "f_z")
    y_full = full.simulate(u)
    y_sub = sub.simulate(u[:, [4, 2]])
    np.testing.assert_allclose(y_sub, y_full[:, [4, 2]], rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("dt", [0.0, -0.001, float("nan"), float("inf"), "0.001", True])
def test_bad_dt_raises(dt: object) -> None:
    with pytest.raises(ValueError, match=rf"dt: got {dt!r}"):
        VestibularFilter(dt)  # type: ignore[arg-type]


@pytest.mark.parametrize("channels", [["f_w"], ["f_x", "f_x"], [], [6], [True], "f_x"])
def test_bad_channels_raise(channels: object) -> None:
    with pytest.raises(ValueError, match="channels"):
        VestibularFilter(0.001, channels=channels)  # type: ignore[arg-type]


def test_bad_inputs_raise() -> None:
    f = VestibularFilter(0.001)
    for bad in (np.zeros(5), np.zeros((6, 1)), np.zeros((2, 3))):
        with pytest.raises(ValueError, match=re.escape(f"u: got shape {bad.shape}")):
            f.step(bad)
    with pytest.raises(ValueError, match=r"u: got .*nan"):
        f.step([0, 0, np.nan, 0, 0, 0])
    with pytest.raises(ValueError, match=r"u: got .*inf"):
        f.step([0, 0, np.inf, 0, 0, 0])
    with pytest.raises(ValueError, match=r"u0: got shape \(3,\)"):
        f.reset([0, 0, 9.81])
    with pytest.raises(ValueError, match=r"u: got shape \(10, 5\)"):
        f.simulate(np.zeros((10, 5)))
    with pytest.raises(ValueError, match=r"u: got shape \(6,\)"):
        f.simulate(np.zeros(6))
    u = np.zeros((10, 6))
    u[3, 4] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        f.simulate(u)
    np.testing.assert_array_equal(f.state, 0.0)  # rejected inputs leave the state alone


# ---- perceived() -----------------------------------------------------------------------


def test_perceived_matches_filter_and_starts_at_steady_state() -> None:
    dt = 0.005
    t = dt * np.arange(2000)
    u = _random_input(t.size, seed=4)
    f_hat, w_hat = perceived(t, u[:, :3], u[:, 3:])
    ref = VestibularFilter(dt)
    ref.reset(u[0])
    y = np.array([ref.step(uk) for uk in u])
    np.testing.assert_allclose(np.hstack([f_hat, w_hat]), y, rtol=1e-12, atol=1e-12)

    rest = np.tile(REST_STIMULUS, (t.size, 1))
    f_hat, w_hat = perceived(t, rest[:, :3], rest[:, 3:])
    np.testing.assert_allclose(f_hat[:, 2], 0.4 * STANDARD_GRAVITY, rtol=1e-12)
    np.testing.assert_allclose(f_hat[:, :2], 0.0, atol=1e-12)
    np.testing.assert_allclose(w_hat, 0.0, atol=1e-12)


def test_perceived_bad_inputs_raise() -> None:
    t = np.array([0.0, 0.01, 0.02, 0.04])
    z = np.zeros((4, 3))
    with pytest.raises(ValueError, match="uniform"):
        perceived(t, z, z)
    with pytest.raises(ValueError, match="uniform"):
        perceived(t[::-1], z, z)
    with pytest.raises(ValueError, match=r"time: got shape \(1,\)"):
        perceived([0.0], z[:1], z[:1])
    t = np.array([0.0, 0.01, 0.02, 0.03])
    with pytest.raises(ValueError, match=r"angular_velocity: got shape \(4, 2\)"):
        perceived(t, z, z[:, :2])
