"""The two-filter LQG with a free tilt (issue 11 item 3): the coupled surge-pitch and
sway-roll blocks of :data:`cueing.algorithms.lqg.LAP_TUNING` with ``strategy = "switched"``.

Scenario: the built-in lap, t = 34-43 s, at 1 ms: a 4 g left-hand corner, then a 5.7 g
braking zone. Phases by lap distance (``phase.rule = "distance"``): the track's schedule
(``braking_switch_distances``: miscue at 40.10 s, onset at 41.42 s) and one more miscue
phase at the corner entry (34.55-36.0 s, the sway past its turn-in peak). The algorithm is
followed by the safety layer as in the Cueing FMU. Surge and sway switch
(``miscue_freedoms``; heave and yaw stay on their filters here, so no H-infinity synthesis
runs). Design under test (module notes of :mod:`cueing.algorithms.lqg`, "Switched strategy
with a free tilt"): the translation switches to the miscue controller on the block's one
filter state, the tilt stays on the optimal filter and its rate limiter, a released bias
keeps the acceleration continuous.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from cueing.algorithms.base import Phase
from cueing.algorithms.lqg import LAP_TUNING, LQGCueing, LQGParameters
from cueing.hexapod import default_hexapod
from cueing.lap import braking_switch_distances, default_track, lap_motion
from cueing.phases import PhaseSchedule, PhaseSwitcher
from cueing.safety import SafetyLayer

DT = 0.001
T0, T1 = 34.0, 43.0
T_CORNER = (34.55, 36.0)  # the extra miscue phase: the sway past its turn-in peak [s]
BASELINE = LQGParameters(**LAP_TUNING)  # type: ignore[arg-type]
SWITCHED = dataclasses.replace(BASELINE, strategy="switched", miscue_freedoms="surge, sway")
HARD = dataclasses.replace(SWITCHED, bumpless=False)


@pytest.fixture(scope="module")
def segment():
    track = default_track()
    m = lap_motion(track, dt=DT)
    corner = tuple(float(m.lap_distance[round(t / DT)]) for t in T_CORNER)
    schedule = tuple(sorted(braking_switch_distances(m, track.length) + corner))
    k = slice(round(T0 / DT), round(T1 / DT))
    return m.time[k], m.specific_force[k], m.angular_velocity[k], m.lap_distance[k], schedule


@pytest.fixture(scope="module")
def switched() -> LQGCueing:
    return LQGCueing(DT, SWITCHED)


def _run(algo: LQGCueing, segment) -> dict[str, np.ndarray]:
    """Algorithm -> safety layer -> track switcher (the composition of
    :class:`cueing.safety.SafeCueing`), logging the algorithm's own demand and its LQG
    filter's outputs too."""
    t, f, w, d, schedule = segment
    hx = default_hexapod()
    a = copy.deepcopy(algo)
    a.reset()
    layer = SafetyLayer(hx, DT, initial_pose=a.initial_pose)
    sw = PhaseSwitcher(PhaseSchedule(rule="distance", switch_distances=schedule), hx)
    n = t.size
    names = ("pose", "velocity", "acceleration")
    out = {k: np.empty((n, 6)) for k in (*names, *(f"raw_{q}" for q in names))}
    out["filter"] = np.empty((n, 6, 3))
    out["phase"] = np.empty(n, dtype=int)
    for k in range(n):
        out["phase"][k] = int(a.phase)
        raw = a.step(f[k], w[k])
        dem = layer.step(raw)
        for q in names:
            out[q][k], out[f"raw_{q}"][k] = getattr(dem, q), getattr(raw, q)
        out["filter"][k] = a.filter_output if a._switched else 0.0
        if a._switched:
            a.set_phase(sw.update(float(t[k]), f[k], dem, float(d[k])))
    return out


@pytest.fixture(scope="module")
def runs(segment, switched):
    return {
        "baseline": _run(LQGCueing(DT, BASELINE), segment),
        "bumpless": _run(switched, segment),
        "hard": _run(LQGCueing(DT, HARD), segment),
    }


def _switch_samples(phase: np.ndarray) -> list[int]:
    return [int(k) for k in np.flatnonzero(np.diff(phase)) + 1]


def _miscue_phases(phase: np.ndarray) -> list[tuple[int, int]]:
    ks = _switch_samples(phase)
    return list(zip(ks[0::2], ks[1::2], strict=True))


def test_design_switches_the_translations_and_keeps_the_tilts(switched) -> None:
    assert switched.freedoms == ("surge", "sway", "heave", "roll", "pitch", "yaw")
    assert switched.switched_freedoms == ("surge", "sway")
    with pytest.raises(ValueError, match=r"^axis: got 'surge', which is in the coupled design"):
        switched.bumpless_design("surge")
    with pytest.raises(ValueError, match=r"^miscue_freedoms: got 'surge, pitch'"):
        dataclasses.replace(SWITCHED, miscue_freedoms="surge, pitch")
    # the miscue-phase system of each coupled block: stable but for the surge's
    # displacement integral (R5 > 0), which only integrates the decaying displacement
    for _st, _nF, _cols, AF, _BF, bu, ca, _da, cM in switched._coupled:
        ev = np.linalg.eigvals(AF + np.outer(bu, cM - ca))
        assert np.sum(np.abs(ev) < 1e-9) <= 1 and np.max(ev.real) < 1e-9
        assert np.max(ev[np.abs(ev) >= 1e-9].real) < -0.03


def test_the_schedule_switches_and_starts_as_the_baseline(runs, segment) -> None:
    t = segment[0]
    ph = runs["bumpless"]["phase"]
    ks = _switch_samples(ph)
    assert [ph[k] for k in ks] == [Phase.MISCUE, Phase.ONSET] * 2
    assert ks == _switch_samples(runs["hard"]["phase"])
    np.testing.assert_allclose(t[ks[:2]], T_CORNER, atol=2 * DT)
    np.testing.assert_allclose(t[ks[2:]], (40.10, 41.42), atol=0.01)
    # until the first switch the demand is the baseline's (to rounding)
    k = ks[0]
    np.testing.assert_allclose(
        runs["bumpless"]["acceleration"][:k], runs["baseline"]["acceleration"][:k],
        rtol=0, atol=1e-9,
    )  # fmt: skip


@pytest.mark.parametrize("freedom", [0, 1, 3, 4])  # surge, sway, roll, pitch
def test_bumpless_transfer_in_the_coupled_blocks(runs, freedom: int) -> None:
    """At each switch the algorithm's acceleration demand continues with its own rate: its
    one-sample change differs from the previous sample's by at most 5 % of the largest
    one-sample change in the 50 ms before (a continuous acceleration with a continuous rate
    changes its per-sample step by O(dt^2)), or by 1e-6 m/s^2 (rad/s^2), 1e-5 of the
    otolith threshold, where the acceleration hardly changes; the hard switch of a
    translation jumps by more than ten times that at one switch at least."""
    r, h = runs["bumpless"], runs["hard"]["raw_acceleration"][:, freedom]
    hard_ratio = 0.0
    for k in _switch_samples(r["phase"]):
        a = r["raw_acceleration"][:, freedom]
        before = float(np.max(np.abs(np.diff(a[k - 50 : k]))))
        second = abs((a[k] - a[k - 1]) - (a[k - 1] - a[k - 2]))
        print(
            f"freedom {freedom} k {k}: step change {second:.3g}, largest step before "
            f"{before:.3g}, hard-switch jump {abs(h[k] - h[k - 1]):.3g} m/s^2 (rad/s^2)"
        )
        assert second <= 0.05 * before + 1e-6
        hard_ratio = max(hard_ratio, abs(h[k] - h[k - 1]) / (before + 1e-6))
        # pose and velocity continuous: the change over one sample is what the rate allows
        s, v = r["raw_pose"][:, freedom], r["raw_velocity"][:, freedom]
        assert abs(s[k] - s[k - 1]) <= 1.01 * DT * max(abs(v[k]), abs(v[k - 1])) + 1e-12
        assert abs(v[k] - v[k - 1]) <= 1.01 * DT * max(abs(a[k]), abs(a[k - 1])) + 1e-12
    if freedom in (0, 1):
        assert hard_ratio > 10.0


@pytest.mark.parametrize("freedom", [0, 1])
def test_miscue_phase_follows_the_miscue_controller(runs, freedom: int) -> None:
    """In each miscue phase the translation is eq. (19) plus the bumpless bias: ``b = a +
    K1 s + K2 v`` is the critically damped release ``b(t) = (b0 + (b0' + wr b0) t)
    e^(-wr t)`` (the closed form, ``b0'`` from the second sample), to 1e-9 of its peak (it
    decays to eq. (19) itself); the LQ filter's displacement and velocity of the freedom are
    the demand's (one shared state, bit for bit)."""
    p = SWITCHED
    r = runs["bumpless"]
    wr = p.miscue_release_omega
    largest = 0.0
    for k_on, k_off in _miscue_phases(r["phase"]):
        s, v, a = (r[f"raw_{q}"][k_on:k_off, freedom] for q in ("pose", "velocity", "acceleration"))
        b = a + p.miscue_position_gain * s + p.miscue_velocity_gain * v
        tau = np.arange(b.size) * DT
        b0 = b[0]
        bd0 = (b[1] * np.exp(wr * DT) - b0) / DT - wr * b0
        ref = (b0 + (bd0 + wr * b0) * tau) * np.exp(-wr * tau)
        print(
            f"freedom {freedom}: b0 {b0:.3f}, max |b - closed form| {np.max(np.abs(b - ref)):.2e}"
        )
        scale = float(np.max(np.abs(b)))
        np.testing.assert_allclose(b, ref, rtol=0, atol=1e-9 * scale + 1e-12)
        filt = r["filter"][k_on:k_off, freedom]
        np.testing.assert_array_equal(filt[:, 0], s)
        np.testing.assert_array_equal(filt[:, 1], v)
        largest = max(largest, float(np.max(np.abs(b))))
    assert largest > 0.1  # the bias had work to do


def test_tilt_stays_on_the_filter_within_the_rate_limit(runs) -> None:
    """The tilts are the optimal filter's, through the limiter, in both phases: rate within
    3 deg/s and acceleration within the limiter's, with the hard switch too (no tilt state
    is reset), and the roll keeps tilting through the corner's miscue phase."""
    p = SWITCHED
    for name in ("bumpless", "hard"):
        r = runs[name]
        rate = r["raw_velocity"][:, 3:5]
        print(f"{name}: peak tilt rate {np.degrees(np.max(np.abs(rate))):.3f} deg/s")
        assert np.max(np.abs(rate)) <= p.tilt_rate_limit + 1e-12
        assert np.max(np.abs(r["raw_acceleration"][:, 3:5])) <= p.tilt_acceleration_limit + 1e-9
    r = runs["bumpless"]
    k_on, k_off = _miscue_phases(r["phase"])[0]
    roll = np.degrees(r["raw_pose"][:, 3])
    base = np.degrees(runs["baseline"]["raw_pose"][:, 3])
    print(f"roll over the corner's miscue phase: {roll[k_on]:.2f} -> {roll[k_off]:.2f} deg "
          f"(baseline {base[k_on]:.2f} -> {base[k_off]:.2f})")  # fmt: skip
    assert abs(roll[k_off]) > abs(roll[k_on]) + 2.0


def test_no_leg_limit_after_the_safety_layer(runs) -> None:
    hx = default_hexapod()
    for name, r in runs.items():
        pose, vel, acc = r["pose"], r["velocity"], r["acceleration"]
        if name == "hard":  # a hard switch steps the velocity: no acceleration to check
            acc = np.zeros_like(acc)
        viol = hx.violations(
            hx.leg_lengths(pose), hx.leg_velocities(pose, vel), hx.leg_accelerations(pose, vel, acc)
        )
        raw = hx.violations(
            hx.leg_lengths(r["raw_pose"]), hx.leg_velocities(r["raw_pose"], r["raw_velocity"]),
            hx.leg_accelerations(r["raw_pose"], r["raw_velocity"], r["raw_acceleration"]),
        )  # fmt: skip
        print(
            f"{name}: (leg, limit, sample) exceeded by the algorithm's demand {len(raw)}, "
            f"largest change by the safety layer {np.max(np.abs(r['pose'] - r['raw_pose'])):.2e}"
        )
        assert viol == [], name
