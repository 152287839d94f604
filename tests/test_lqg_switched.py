"""Tests of the two-filter LQG with bumpless transfer (Salisbury & Limebeer 5.3; issue 4).

Scenario: the default braking manoeuvre at 1 ms; the switched LQG starts as the baseline
LQG, switches to the miscue controller when the platform's surge velocity peaks (the onset
acceleration crosses zero, t = 1.36 s) and back to the LQG filter at t = 4.0 s (after the
brake release at 3.4 s, while the miscue controller still moves the platform).
"""

from __future__ import annotations

import copy
import dataclasses

import control
import numpy as np
import pytest

import cueing.algorithms.bumpless as bumpless
from cueing.algorithms import make_algorithm, parameter_table
from cueing.algorithms.base import Phase
from cueing.algorithms.lqg import LQGCueing, LQGParameters
from cueing.hexapod import default_hexapod
from cueing.metrics import false_cue
from cueing.vehicle import braking_manoeuvre
from cueing.vestibular import REID_NAHON_1985

DT = 0.001
T_MISCUE, T_ONSET = 1.36, 4.0
SWITCHED = LQGParameters(strategy="switched")
HARD = dataclasses.replace(SWITCHED, bumpless=False)


@pytest.fixture(scope="module")
def braking():
    return braking_manoeuvre(dt=DT)


@pytest.fixture(scope="module")
def switched() -> LQGCueing:
    return LQGCueing(DT, SWITCHED)  # two hinfsyn designs (sway = surge), a few seconds


def _run(algo: LQGCueing, braking, switches: dict[int, Phase]) -> dict[str, np.ndarray]:
    """Run the manoeuvre, switching phase before the samples given; log the filter too."""
    a = copy.deepcopy(algo)
    a.reset()
    n = braking.time.size
    out = {k: np.empty((n, 6)) for k in ("pose", "velocity", "acceleration")}
    out["filter_acceleration"] = np.empty(n)
    out["phase"] = np.empty(n, dtype=int)
    transfers = {}
    for k in range(n):
        if k in switches:
            a.set_phase(switches[k])
        d = a.step(braking.specific_force[k], braking.angular_velocity[k])
        out["pose"][k], out["velocity"][k], out["acceleration"][k] = (
            d.pose,
            d.velocity,
            d.acceleration,
        )
        out["filter_acceleration"][k] = a.filter_output[0, 2]
        out["phase"][k] = int(a.phase)
        if k in switches:
            transfers[k] = a.last_transfer
    out["transfers"] = transfers  # type: ignore[assignment]
    return out


def _switches() -> dict[int, Phase]:
    return {round(T_MISCUE / DT): Phase.MISCUE, round(T_ONSET / DT): Phase.ONSET}


@pytest.fixture(scope="module")
def runs(braking, switched):
    base = LQGCueing(DT)
    pose, vel, acc = base.simulate(braking.specific_force, braking.angular_velocity)
    return {
        "baseline": {"pose": pose, "velocity": vel, "acceleration": acc},
        "bumpless": _run(switched, braking, _switches()),
        "hard": _run(LQGCueing(DT, HARD), braking, _switches()),
    }


# ---------------------------------------------------------------- H-infinity design
def _closed_loop_peak(P: control.StateSpace, G: control.StateSpace, w: np.ndarray) -> float:
    """max over w of the largest singular value of the LFT Fl(P, Gm) (positive feedback)."""
    peak = 0.0
    for wk in w:
        Pw = np.asarray(P(1j * wk))
        Gw = complex(np.squeeze(G(1j * wk)))
        P11, P12, P21, P22 = Pw[:2, :2], Pw[:2, 2:], Pw[2:, :2], Pw[2:, 2:]
        T = P11 + P12 * Gw @ np.linalg.inv(np.eye(1) - P22 * Gw) @ P21
        peak = max(peak, float(np.linalg.svd(T, compute_uv=False)[0]))
    return peak


@pytest.mark.parametrize("axis", ["surge", "heave"])
def test_hinf_design_stable_and_gamma_matches_frequency_sweep(switched, axis: str) -> None:
    p = switched.params
    gm = switched.bumpless_design(axis)
    G = gm.ss()
    P = bumpless.generalized_plant(
        switched.filter_ss(axis), p.bumpless_lambda, p.bumpless_beta,
        p.bumpless_band_low_omega, p.bumpless_band_high_omega,
    )  # fmt: skip
    # Gm itself stable (it runs with zero input while the LQG filter is active) ...
    assert np.all(np.linalg.eigvals(gm.A).real < 0.0)
    # ... and the closed loop of P and Gm (u = Gm y) internally stable
    n, ng = P.nstates, G.nstates
    A, B2, C2, D22 = P.A, P.B[:, 2:], P.C[2:], P.D[2:, 2:]
    Ag, Bg, Cg, Dg = gm.A, gm.B, gm.C, gm.D
    assert abs(float(Dg[0, 0] * D22[0, 0])) < 1.0  # well-posed
    r = 1.0 / (1.0 - float(Dg[0, 0] * D22[0, 0]))
    Acl = np.block(
        [[A + B2 @ Dg @ C2 * r, B2 @ Cg * r], [Bg @ C2 * r, Ag + Bg @ D22 @ Cg * r]]
    )  # fmt: skip
    assert Acl.shape == (n + ng, n + ng)
    assert np.max(np.linalg.eigvals(Acl).real) < 0.0
    # gamma finite, and the closed-loop H-inf norm by an independent frequency sweep: the
    # central controller achieves a norm below gamma; the sweep (1200 points, 1e-3 to 1e5
    # rad/s) can only miss a peak from below, and a 2 % grid-miss budget is ample for
    # peaks of the width of the 1-30 rad/s weight; the upper tolerance is rounding
    assert np.isfinite(gm.gamma) and 0.0 < gm.gamma < p.bumpless_lambda
    peak = _closed_loop_peak(P, G, np.logspace(-3, 5, 1200))
    assert peak <= gm.gamma * (1.0 + 1e-4)  # Gm has entries ~1e8: evaluation rounding
    assert peak >= 0.98 * gm.gamma
    print(f"{axis}: gamma = {gm.gamma:.4f}, swept closed-loop peak = {peak:.4f}")


def test_sensitivity_in_band_bounded_by_gamma(switched) -> None:
    # |lambda W S| <= gamma, so in the band (|W| >= 0.9 on [3, 10] rad/s) the tracking
    # sensitivity |1 / (1 - F Gm)| is at most gamma / (0.9 lambda): the inactive filter
    # follows the active one to within ~19 % there, against 100 % without Gm
    F = switched.filter_ss("surge")
    G = switched.bumpless_design("surge").ss()
    p = switched.params
    for w in np.linspace(3.0, 10.0, 8):
        Fw, Gw = complex(np.squeeze(F(1j * w))), complex(np.squeeze(G(1j * w)))
        wl, wh = p.bumpless_band_low_omega, p.bumpless_band_high_omega
        W = abs(wh * 1j * w / ((1j * w + wl) * (1j * w + wh)))
        assert W >= 0.9
        assert abs(1.0 / (1.0 - Fw * Gw)) <= switched.bumpless_design("surge").gamma / (
            W * p.bumpless_lambda
        ) * (1.0 + 1e-6)


def test_unweighted_paper_problem_is_degenerate(switched) -> None:
    # Eq. (25) with constant lambda: F(0) = 0 pins ||T_zw|| at lambda; hinfsyn's Gm does
    # not track (|S| ~ 1 in the band) - the reason for the band-pass error weight.
    F = switched.filter_ss("surge")
    A, B, C, D = (np.asarray(m) for m in (F.A, F.B, F.C, F.D))
    n, d = A.shape[0], float(D[0, 0])
    lam, beta = 1.0, 1e-2
    P = control.ss(
        A, np.hstack([B, np.zeros((n, 1)), B]), np.vstack([lam * C, np.zeros((1, n)), C]),
        np.array([[lam * d, -lam, lam * d], [0.0, 0.0, beta], [d, -1.0, d]]),
    )  # fmt: skip
    K, _, gam, _ = control.hinfsyn(P, 1, 1)
    assert gam == pytest.approx(lam, rel=1e-3)
    for w in (1.0, 3.0, 10.0):
        Fw, Kw = complex(np.squeeze(F(1j * w))), complex(np.squeeze(K(1j * w)))
        assert abs(1.0 / (1.0 - Fw * Kw)) > 0.9


# ---------------------------------------------------------------- tracking
def test_inactive_filter_tracks_the_miscue_controller(runs, braking) -> None:
    t = braking.time
    # after a few time constants of the tracking loop (slowest in-band ~1 rad/s: 1 s)
    window = (t > T_MISCUE + 1.0) & (t < T_ONSET)
    err = {}
    for name in ("bumpless", "hard"):
        r = runs[name]
        e = r["filter_acceleration"][window] - r["acceleration"][window, 0]
        err[name] = float(np.sqrt(np.mean(e * e)))
    print(f"tracking rms: with Gm {err['bumpless']:.4f}, without {err['hard']:.4f} m/s^2")
    assert err["bumpless"] < 0.25 * err["hard"]
    assert err["bumpless"] < 0.05


# ---------------------------------------------------------------- bumpless transfer
@pytest.mark.parametrize("switch", ["miscue", "onset"])
def test_bumpless_transfer_shown(runs, switch: str) -> None:
    k = round((T_MISCUE if switch == "miscue" else T_ONSET) / DT)
    jumps = {}
    for name in ("bumpless", "hard"):
        a = runs[name]["acceleration"][:, 0]
        jumps[name] = abs(a[k] - a[k - 1])
    a = runs["bumpless"]["acceleration"][:, 0]
    before = float(np.max(np.abs(np.diff(a[k - 50 : k]))))  # the 50 ms before the switch
    print(
        f"{switch}: jump with compensation {jumps['bumpless']:.3g}, without "
        f"{jumps['hard']:.3g}, largest change in the 50 ms before {before:.3g} m/s^2"
    )
    assert jumps["bumpless"] <= before
    assert jumps["hard"] > 10.0 * before  # the test discriminates
    # pose and velocity continuous (exact samples of a smooth trajectory: the change over
    # one sample is what its rate allows, to 1 %)
    r = runs["bumpless"]
    s, v = r["pose"][:, 0], r["velocity"][:, 0]
    assert abs(s[k] - s[k - 1]) <= 1.01 * DT * max(abs(v[k]), abs(v[k - 1])) + 1e-12
    assert abs(v[k] - v[k - 1]) <= 1.01 * DT * max(abs(a[k]), abs(a[k - 1])) + 1e-12


def test_phase_output_and_return_to_onset(runs) -> None:
    ph = runs["bumpless"]["phase"]
    k1, k2 = round(T_MISCUE / DT), round(T_ONSET / DT)
    assert np.all(ph[:k1] == 0) and np.all(ph[k1:k2] == 1) and np.all(ph[k2:] == 0)
    # the transfer into onset reconciled the filter (the mismatch it removed is recorded)
    rec = runs["bumpless"]["transfers"][k2]
    assert abs(rec["ds"][0]) > 1e-3 and abs(rec["dsigma"][0]) > 0.0


# ---------------------------------------------------------------- the cue
def test_switched_lowers_false_cue_keeps_onset_and_limits(runs, braking) -> None:
    t, fx = braking.time, braking.specific_force[:, 0]
    thr = REID_NAHON_1985.thresholds.specific_force[0]
    peak = {n: float(false_cue(fx, runs[n]["acceleration"][:, 0], thr).max()) for n in runs}
    onset = t < T_MISCUE
    rms = {
        n: float(np.sqrt(np.mean((runs[n]["acceleration"][onset, 0] - fx[onset]) ** 2)))
        for n in runs
    }
    print(f"peak false cue: {peak}; onset rms error: {rms}")
    assert peak["bumpless"] < 0.9 * peak["baseline"]
    assert abs(rms["bumpless"] - rms["baseline"]) <= 0.1 * rms["baseline"]
    hexa = default_hexapod()
    for name in ("bumpless", "hard"):
        r = runs[name]
        pose, vel, acc = r["pose"], r["velocity"], r["acceleration"]
        if name == "hard":  # a hard switch steps the velocity: no acceleration to check
            acc = np.zeros_like(acc)
        u = hexa.limit_utilisation(
            hexa.leg_lengths(pose), hexa.leg_velocities(pose, vel),
            hexa.leg_accelerations(pose, vel, acc),
        )  # fmt: skip
        if name == "bumpless":
            print(f"leg utilisation max {u.max():.3f}")
            assert u.max() < 1.0
    # it uses more of the stroke than the baseline
    assert runs["bumpless"]["pose"][:, 0].min() < runs["baseline"]["pose"][:, 0].min()


# ---------------------------------------------------------------- mechanics
def test_never_switched_equals_baseline(braking, switched) -> None:
    f, w = braking.specific_force[:2000], braking.angular_velocity[:2000]
    a = copy.deepcopy(switched)
    a.reset()
    got = a.simulate(f, w)
    ref = LQGCueing(DT).simulate(f, w)
    for g, r in zip(got, ref, strict=True):
        np.testing.assert_allclose(g, r, rtol=0, atol=1e-9 * np.max(np.abs(r)) + 1e-15)


def test_repeated_cycles_and_reset(braking, switched) -> None:
    a = copy.deepcopy(switched)
    a.reset()
    f, w = braking.specific_force, braking.angular_velocity
    last = None
    for k in range(4000):
        if k % 500 == 250:
            a.set_phase(Phase.MISCUE if a.phase == Phase.ONSET else Phase.ONSET)
        d = a.step(f[k], w[k])
        if last is not None:
            # bumpless at every switch: never a step bigger than the cue's own rate allows
            assert abs(d.acceleration[0] - last) < 0.05
        last = d.acceleration[0]
        assert np.all(np.isfinite(d.pose))
    # MISCUE then ONSET between two steps is no switch at all
    b = copy.deepcopy(a)
    a.set_phase(Phase.MISCUE if a.phase == Phase.ONSET else Phase.ONSET)
    a.set_phase(Phase.MISCUE if a.phase == Phase.ONSET else Phase.ONSET)
    np.testing.assert_array_equal(a.step(f[4000], w[4000]).pose, b.step(f[4000], w[4000]).pose)
    a.reset()
    assert a.phase == Phase.ONSET
    ref = copy.deepcopy(switched)
    ref.reset()
    np.testing.assert_array_equal(
        a.simulate(f[:300], w[:300])[0], ref.simulate(f[:300], w[:300])[0]
    )


def test_baseline_strategy_has_no_miscue_phase() -> None:
    a = LQGCueing(DT)
    assert a.phases == (Phase.ONSET,)
    with pytest.raises(ValueError, match="phase: got MISCUE"):
        a.set_phase(Phase.MISCUE)


def test_parameters_in_table_with_units() -> None:
    table = {p.name: p for p in parameter_table("lqg")}
    assert table["strategy"].unit == "" and table["strategy"].default == "baseline"
    assert table["miscue_position_gain"].unit == "1/s2"
    assert table["miscue_velocity_gain"].unit == "1/s"
    assert table["miscue_release_omega"].unit == "rad/s"
    assert table["bumpless"].type is bool
    assert table["bumpless_lambda"].unit == "1" and table["bumpless_beta"].unit == "1"
    # the default miscue controller is critically damped
    k1, k2 = table["miscue_position_gain"].default, table["miscue_velocity_gain"].default
    assert k2 == pytest.approx(2.0 * k1**0.5)


@pytest.mark.parametrize(
    ("field", "value"),
    [("strategy", "both"), ("miscue_position_gain", 0.0), ("bumpless_beta", -1.0),
     ("bumpless", 1), ("bumpless_band_high_omega", 0.5)],
)  # fmt: skip
def test_bad_parameters_name_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=rf"^{field}: got"):
        LQGParameters(**{"strategy": "switched", field: value})  # type: ignore[arg-type]


def test_switched_needs_displacement_integral() -> None:
    with pytest.raises(ValueError, match=r"^surge_displacement_integral_weight: got 0\.0"):
        LQGParameters(strategy="switched", surge_displacement_integral_weight=0.0)


# ---------------------------------------------------------------- FMU: no synthesis
def test_cache_roundtrip_and_no_synthesis_error(tmp_path, monkeypatch, switched) -> None:
    designs = [switched.bumpless_design(a) for a in ("surge", "heave")]
    path = bumpless.write_cache(designs, tmp_path / "designs.npz")
    loaded = bumpless.load_cache(path)
    for d in designs:
        e = loaded[d.key]
        assert e.gamma == d.gamma
        for m in "ABCD":
            np.testing.assert_array_equal(getattr(e, m), getattr(d, m))
    # as inside the FMU: cached designs only, no hinfsyn; defaults are served from memory
    monkeypatch.setattr(bumpless, "SYNTHESIS_ALLOWED", False)
    make_algorithm("lqg", DT, {"strategy": "switched"})
    # a value read back from a 16-digit text form finds the same design
    make_algorithm(
        "lqg",
        DT,
        {
            "strategy": "switched",
            "miscue_position_gain": 0.81,
            "bumpless_beta": 1e-05 * (1.0 + 1e-15),
        },
    )
    with pytest.raises(ValueError, match=r"^bumpless_lambda: the H-infinity .* not precomputed"):
        make_algorithm("lqg", DT, {"strategy": "switched", "bumpless_lambda": 2.0})
