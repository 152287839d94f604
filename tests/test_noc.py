"""Tests of the numerical optimal control (NOC) baseline, cueing/noc.py.

The full default braking manoeuvre at 100 Hz is solved once per module (a few seconds);
the other tests use a 1.1 s manoeuvre. Tolerances: leg limits are checked to IPOPT's
constraint tolerance (``NOCParameters.constraint_tolerance``, 1e-6 m, m/s, m/s^2), which is
what IPOPT certifies; comparisons of costs use a relative 1e-6 (IPOPT's ``tol`` is 1e-8 on
the scaled problem, so the optimum's cost is known to far better than that).
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import trapezoid
from scipy.signal import butter, sosfilt

from cueing.algorithms.base import CueingAlgorithm
from cueing.hexapod import Hexapod, default_hexapod, hexapod_from_parameters
from cueing.noc import (
    FILE_FORMAT,
    FILE_VERSION,
    NOCFileError,
    NOCParameters,
    NOCReplay,
    NOCResult,
    NOCSolverError,
    solve_noc,
    switch_weight,
)
from cueing.vehicle import BrakingManoeuvre, VehicleMotion, braking_manoeuvre
from cueing.vestibular import VestibularFilter, perceived

T = 0.01
TOL = NOCParameters().constraint_tolerance


@pytest.fixture(scope="module")
def hexapod() -> Hexapod:
    return default_hexapod()


@pytest.fixture(scope="module")
def braking() -> VehicleMotion:
    return braking_manoeuvre(dt=T)


@pytest.fixture(scope="module")
def full(braking: VehicleMotion, hexapod: Hexapod) -> NOCResult:
    """The default problem: default braking manoeuvre, default platform, 100 Hz."""
    return solve_noc(braking, hexapod)


@pytest.fixture(scope="module")
def short() -> VehicleMotion:
    """1.1 s manoeuvre: 150 -> 120 km/h, peak -2.3 g."""
    p = BrakingManoeuvre(
        initial_speed=150 / 3.6, final_speed=120 / 3.6, cruise_time=0.2, hold_time=0.3
    )
    return braking_manoeuvre(p, dt=T)


# ------------------------------------------------------------------ independent evaluation
def sim_perceived(acc_surge: np.ndarray) -> np.ndarray:
    """Simulator driver's perceived surge specific force, otolith starting at rest."""
    filt = VestibularFilter(T, channels=("f_x",))
    filt.reset()
    return filt.simulate(acc_surge[:, None])[:, 0]


def tracking_cost(time: np.ndarray, ref: np.ndarray, acc_surge: np.ndarray) -> float:
    """Eq. (12) with the trapezoidal rule, evaluated without any NOC code."""
    return float(trapezoid((ref - sim_perceived(acc_surge)) ** 2, time))


def integrate(front: float, acc_surge: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact velocity and displacement of a piecewise-constant acceleration."""
    v = np.zeros_like(acc_surge)
    s = np.full_like(acc_surge, front)
    for k in range(acc_surge.size - 1):
        v[k + 1] = v[k] + acc_surge[k] * T
        s[k + 1] = s[k] + v[k] * T + 0.5 * acc_surge[k] * T * T
    return v, s


def corrected(acc_surge: np.ndarray, front: float, end: float) -> np.ndarray:
    """Add ``c0 + c1 t`` to the acceleration so that it ends at rest at ``end``."""
    n = acc_surge.size
    tk = np.arange(n) * T

    def final(a: np.ndarray, s0: float) -> np.ndarray:
        v, s = integrate(s0, a)
        return np.array([v[-1], s[-1]])

    basis = [np.where(np.arange(n) < n - 1, b, 0.0) for b in (np.ones(n), tk)]
    M = np.column_stack([final(b, 0.0) for b in basis])
    coef = np.linalg.solve(M, np.array([0.0, end]) - final(acc_surge, front))
    return acc_surge + coef[0] * basis[0] + coef[1] * basis[1]


def worst_excess(hexa: Hexapod, s: np.ndarray, v: np.ndarray, a: np.ndarray) -> float:
    """Largest excess over any leg limit [m, m/s, m/s^2] at the nodes (<= 0: feasible);
    accelerations with both one-sided values of the piecewise-constant acceleration."""
    n = s.size
    pose, vel, acc = np.zeros((n, 6)), np.zeros((n, 6)), np.zeros((n, 6))
    pose[:, 0], vel[:, 0], acc[:, 0] = s, v, a
    acc_left = np.vstack([acc[:1], acc[:-1]])
    lim = hexa.limits
    ln = hexa.leg_lengths(pose)
    ld = hexa.leg_velocities(pose, vel)
    ldd = np.maximum(
        np.abs(hexa.leg_accelerations(pose, vel, acc)),
        np.abs(hexa.leg_accelerations(pose, vel, acc_left)),
    )
    return float(
        max(
            np.max(lim.min_length - ln),
            np.max(ln - lim.max_length),
            np.max(np.abs(ld)) - lim.max_velocity,
            np.max(ldd) - lim.max_acceleration,
        )
    )


# ------------------------------------------------------------------ (1) limits
def test_full_default_satisfies_every_leg_limit(full: NOCResult, hexapod: Hexapod) -> None:
    assert full.status == "Solve_Succeeded"
    assert full.time.size == 647 and full.sample_time == T  # the full manoeuvre at 100 Hz
    excess = worst_excess(hexapod, full.pose[:, 0], full.velocity[:, 0], full.acceleration[:, 0])
    assert excess <= TOL
    # ... and the limits matter: every kind is active somewhere (else the test is vacuous).
    util = hexapod.limit_utilisation(
        hexapod.leg_lengths(full.pose),
        hexapod.leg_velocities(full.pose, full.velocity),
        hexapod.leg_accelerations(full.pose, full.velocity, full.acceleration),
    )
    assert util.stroke.max() > 0.999
    assert util.velocity is not None and util.velocity.max() > 0.999
    assert util.acceleration is not None and util.acceleration.max() > 0.999
    # sway, heave and rotations untouched
    for arr in (full.pose, full.velocity, full.acceleration):
        assert np.all(arr[:, 1:] == 0.0)


# ------------------------------------------------------------------ (2) paper's finding
def test_velocity_limit_reached_before_displacement_limit(
    full: NOCResult, hexapod: Hexapod
) -> None:
    """Section 4.1: the velocity limit, not the displacement, limits the cue."""
    util = hexapod.limit_utilisation(
        hexapod.leg_lengths(full.pose), hexapod.leg_velocities(full.pose, full.velocity)
    )
    assert util.velocity is not None
    vel_u = util.velocity.max(axis=1)
    stroke_u = util.stroke.max(axis=1)
    t = full.time
    assert stroke_u[0] < 0.99  # the prepositioned start is not at the stroke limit
    t_vel = t[np.argmax(vel_u >= 0.99)]
    assert np.any(vel_u >= 0.99)
    t_stroke = t[np.argmax(stroke_u >= 0.99)] if np.any(stroke_u >= 0.99) else math.inf
    assert t_vel < t_stroke
    # Same for the braking cue itself (the rearward move): the leg velocity saturates
    # while moving rearward before the rear stroke limit is reached.
    back = full.velocity[:, 0] < 0.0
    rear = full.pose[:, 0] < 0.0
    t_vel_back = t[np.argmax(back & (vel_u >= 0.99))]
    assert np.any(back & (vel_u >= 0.99))
    at_rear = rear & (stroke_u >= 0.99)
    t_rear = t[np.argmax(at_rear)] if np.any(at_rear) else math.inf
    assert t_vel_back < t_rear


# ------------------------------------------------------------------ (3) boundary conditions
def test_boundary_conditions(full: NOCResult, hexapod: Hexapod) -> None:
    front = 0.95 * hexapod.single_axis_excursion(0, +1)
    rear = 0.95 * hexapod.single_axis_excursion(0, -1)
    assert front > 0.2 and rear < -0.2
    assert full.pose[0, 0] == pytest.approx(front, abs=1e-12)
    assert full.velocity[0, 0] == 0.0
    assert full.perceived_achieved[0] == 0.0  # otolith at rest
    # end: the re-integrated trajectory meets the end constraint to IPOPT's tolerance
    assert full.pose[-1, 0] == pytest.approx(rear, abs=TOL)
    assert full.velocity[-1, 0] == pytest.approx(0.0, abs=TOL)
    assert full.acceleration[-1, 0] == 0.0
    assert full.metadata["start_surge"] == pytest.approx(front)
    assert full.metadata["end_surge"] == pytest.approx(rear)


def test_end_condition_at_rest_drops_the_end_position(
    braking: VehicleMotion, hexapod: Hexapod, full: NOCResult
) -> None:
    res = solve_noc(braking, hexapod, NOCParameters(end_condition="at_rest"))
    assert res.velocity[-1, 0] == pytest.approx(0.0, abs=TOL)
    assert worst_excess(hexapod, res.pose[:, 0], res.velocity[:, 0], res.acceleration[:, 0]) <= TOL
    # fewer constraints: never worse than the rear-at-rest optimum (relative 1e-6)
    assert res.cost <= full.cost * (1 + 1e-6)
    # (4) zero motion (stay at the front at rest) is feasible here: the NOC must beat it
    zero_cost = tracking_cost(res.time, res.perceived_reference, np.zeros(res.time.size))
    assert res.cost < zero_cost


# ------------------------------------------------------------------ (4) optimality sanity
def test_cost_not_above_feasible_alternatives(full: NOCResult, hexapod: Hexapod) -> None:
    t, ref = full.time, full.perceived_reference
    n = t.size
    front, rear = full.pose[0, 0], full.metadata["end_surge"]
    # the reference is recomputed independently from the car motion
    motion = braking_manoeuvre(dt=T)
    ref_indep = perceived(motion.time, motion.specific_force, motion.angular_velocity)[0][:, 0]
    np.testing.assert_allclose(ref, ref_indep, rtol=0, atol=1e-12)
    # the NOC's reported cost is eq. (12) of its own acceleration, evaluated independently
    assert full.cost == pytest.approx(tracking_cost(t, ref, full.acceleration[:, 0]), rel=1e-9)

    # alternative 1: cosine transfer front -> rear over the manoeuvre (the slowest move)
    dur = t[-1] - t[0]
    mid = (t[:-1] + 0.5 * T - t[0]) / dur
    a_transfer = np.zeros(n)
    a_transfer[:-1] = (rear - front) * 0.5 * (math.pi / dur) ** 2 * np.cos(math.pi * mid)
    a_transfer = corrected(a_transfer, front, rear)
    # alternative 2: transfer + a scaled high-passed cue of the car's f_x, corrected to
    # zero net velocity and displacement
    sos = butter(2, 0.5, btype="highpass", fs=1 / T, output="sos")
    cue = np.zeros(n)
    cue[:-1] = sosfilt(sos, motion.specific_force[:, 0])[:-1]
    cue = corrected(cue, 0.0, 0.0)

    alternatives = {"transfer": a_transfer}
    # largest feasible scale of the cue (bisection on feasibility), with a 2 % margin
    lo, hi = 0.0, 1.0
    for _ in range(30):
        mid_scale = 0.5 * (lo + hi)
        a_try = a_transfer + mid_scale * cue
        v, s = integrate(front, a_try)
        lo, hi = (mid_scale, hi) if worst_excess(hexapod, s, v, a_try) <= 0 else (lo, mid_scale)
    assert lo > 1e-4  # a non-trivial cue fits
    alternatives["transfer+highpass"] = a_transfer + 0.98 * lo * cue
    for name, a_alt in alternatives.items():
        v, s = integrate(front, a_alt)
        assert worst_excess(hexapod, s, v, a_alt) <= 0.0, name
        assert s[-1] == pytest.approx(rear, abs=1e-9) and v[-1] == pytest.approx(0, abs=1e-9)
        alt_cost = tracking_cost(t, ref, a_alt)
        assert full.cost <= alt_cost * (1 + 1e-6), name
        assert full.cost < alt_cost, name  # strictly better: the NOC is not a trivial move


# ------------------------------------------------------------------ (5) wide-open platform
def test_wide_open_platform_tracks_reference(short: VehicleMotion) -> None:
    wide = hexapod_from_parameters(
        {"min_length": 1e-3, "max_length": 1e3, "max_velocity": math.inf,
         "max_acceleration": math.inf}
    )  # fmt: skip
    res = solve_noc(short, wide, NOCParameters(preposition_fraction=0.0, end_condition="free"))
    ref_energy = trapezoid(res.perceived_reference**2, res.time)
    assert ref_energy > 10.0  # a real cue to track
    # perfect tracking is feasible (platform acceleration = car f_x), cost 0 up to IPOPT tol
    assert res.cost <= 1e-8 * ref_energy
    np.testing.assert_allclose(
        res.perceived_achieved,
        res.perceived_reference,
        atol=1e-3 * np.abs(res.perceived_reference).max(),
    )


# ------------------------------------------------------------------ (6) non-convergence
def test_max_iter_raises_typed_error_and_writes_nothing(
    short: VehicleMotion, tmp_path: Path
) -> None:
    out = tmp_path / "noc.npz"
    with pytest.raises(NOCSolverError) as info:
        res = solve_noc(short, params=NOCParameters(max_iter=1, end_condition="free"))
        res.save(out)  # never reached
    assert info.value.status == "Maximum_Iterations_Exceeded"
    assert info.value.iterations == 1
    assert "Maximum_Iterations_Exceeded" in str(info.value)
    assert list(tmp_path.iterdir()) == []


def test_infeasible_problem_raises(short: VehicleMotion) -> None:
    # 1.1 s is too short to move 0.48 m from the front to the rear and stop
    with pytest.raises(NOCSolverError) as info:
        solve_noc(short)
    assert info.value.status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level")


# ------------------------------------------------------------------ (7) save / load
@pytest.fixture(scope="module")
def small(short: VehicleMotion) -> NOCResult:
    return solve_noc(short, params=NOCParameters(end_condition="free"))


def test_save_load_round_trip(small: NOCResult, tmp_path: Path) -> None:
    path = small.save(tmp_path / "traj.npz")
    assert [p.name for p in tmp_path.iterdir()] == ["traj.npz"]  # no temp file left
    back = NOCResult.load(path)
    for name in ("time", "pose", "velocity", "acceleration", "perceived_reference",
                 "perceived_achieved"):  # fmt: skip
        np.testing.assert_array_equal(getattr(back, name), getattr(small, name))
    for name in ("sample_time", "cost", "tracking_cost", "status", "iterations", "solve_time",
                 "parameters", "metadata"):  # fmt: skip
        assert getattr(back, name) == getattr(small, name)
    with np.load(path) as z:
        meta = json.loads(str(z["metadata"][()]))
    assert meta["format"] == FILE_FORMAT and meta["version"] == FILE_VERSION


def _rewrite(src: Path, dst: Path, **changes: object) -> Path:
    with np.load(src) as z:
        data = {k: z[k] for k in z.files}
    meta = json.loads(str(data["metadata"][()]))
    for key, value in changes.items():
        if key.startswith("meta_"):
            meta[key[5:]] = value
        elif value is None:
            del data[key]
        else:
            data[key] = value  # type: ignore[assignment]
    data["metadata"] = np.array(json.dumps(meta))
    with dst.open("wb") as f:
        np.savez(f, **data)
    return dst


def test_load_rejects_corrupted_files(small: NOCResult, tmp_path: Path) -> None:
    good = small.save(tmp_path / "good.npz")
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[:200])
    with pytest.raises(NOCFileError, match=r"truncated\.npz") as info:
        NOCResult.load(truncated)
    assert info.value.field == "(file)"

    pose = small.pose.copy()
    pose[3, 0] = np.nan
    vel = small.velocity.copy()
    vel[5, 0] += 1e-3
    time = small.time.copy()
    time[7] += 0.3 * T  # not uniform
    cases = {
        "version": {"meta_version": FILE_VERSION + 1},
        "format": {"meta_format": "something-else"},
        "sample_time": {"meta_sample_time": -0.01},
        "status": {"meta_status": "Maximum_Iterations_Exceeded"},
        "acceleration": {"acceleration": None},
        "pose": {"pose": pose},
        "velocity": {"velocity": vel},
        "time": {"time": time},
    }
    for fld, change in cases.items():
        bad = _rewrite(good, tmp_path / f"bad_{fld}.npz", **change)
        with pytest.raises(NOCFileError) as info:
            NOCResult.load(bad)
        assert info.value.field == fld, (fld, str(info.value))
        assert str(bad) in str(info.value)


def test_failed_result_is_never_saved(small: NOCResult, tmp_path: Path) -> None:
    failed = NOCResult(
        small.time, small.pose, small.velocity, small.acceleration, small.perceived_reference,
        small.perceived_achieved, T, small.cost, small.tracking_cost,
        "Maximum_Iterations_Exceeded", 1, 0.1,
    )  # fmt: skip
    with pytest.raises(ValueError, match="refusing"):
        failed.save(tmp_path / "x.npz")
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ (8) replay
def test_replay_consistent_at_1ms(small: NOCResult, tmp_path: Path) -> None:
    dt = 0.001
    replay = NOCReplay(small.save(tmp_path / "r.npz"), dt)  # from the file
    assert isinstance(replay, CueingAlgorithm) and replay.name == "noc"
    n = round(small.duration / dt) + 200  # 0.2 s past the end
    rng = np.random.default_rng(0)
    out = [replay.step(rng.normal(size=3), rng.normal(size=3)) for _ in range(n)]  # ignored
    s = np.array([d.pose for d in out])
    v = np.array([d.velocity for d in out])
    a = np.array([d.acceleration for d in out])
    # at the solve nodes the replay is the solved trajectory
    ratio = round(T / dt)
    nodes = np.arange(small.time.size - 1) * ratio
    np.testing.assert_allclose(s[nodes], small.pose[:-1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(v[nodes], small.velocity[:-1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(a[nodes], small.acceleration[:-1], rtol=0, atol=0)
    # consistency of the three at 1 ms (exact integrals of the piecewise-constant a)
    end = (small.time.size - 1) * ratio
    np.testing.assert_allclose(v[1:end] - v[: end - 1], a[: end - 1] * dt, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        s[1:end] - s[: end - 1], v[: end - 1] * dt + 0.5 * a[: end - 1] * dt**2, rtol=0,
        atol=1e-12,
    )  # fmt: skip
    # after the end: final pose held at rest
    np.testing.assert_allclose(s[end:], np.tile(small.pose[-1], (n - end, 1)), atol=1e-12)
    assert np.all(v[end:] == 0.0) and np.all(a[end:] == 0.0)
    # reset rewinds; deepcopy is a snapshot
    replay.reset()
    first = replay.step(np.zeros(3), np.zeros(3))
    np.testing.assert_array_equal(first.pose, small.pose[0])
    for _ in range(123):
        replay.step(np.zeros(3), np.zeros(3))
    snap = copy.deepcopy(replay)
    d1 = replay.step(np.zeros(3), np.zeros(3))
    d2 = snap.step(np.zeros(3), np.zeros(3))
    np.testing.assert_array_equal(d1.pose, d2.pose)
    np.testing.assert_array_equal(d1.pose, s[124])


# ------------------------------------------------------------------ switched cost (5.1)
def test_switch_weight_runs_from_one_to_zero() -> None:
    w = switch_weight(np.array([-1e3, 1.0, 1e3]), 1.0, 50.0)
    assert w[0] == pytest.approx(1.0, abs=1e-4) and w[1] == 0.5
    assert w[2] == pytest.approx(0.0, abs=1e-4)
    assert np.all(np.diff(switch_weight(np.linspace(0, 3, 50), 1.0, 5.0)) < 0)


def test_switched_cost_solves_within_limits(braking: VehicleMotion, hexapod: Hexapod) -> None:
    p = NOCParameters(cost="switched")
    res = solve_noc(braking, hexapod, p)
    a = res.acceleration[:, 0]
    assert worst_excess(hexapod, res.pose[:, 0], res.velocity[:, 0], a) <= TOL
    # reported cost = eq. (17) evaluated independently (trapezoid on e^2, midpoint on a^2)
    t = res.time
    e2 = (res.perceived_reference - sim_perceived(a)) ** 2
    w = switch_weight(t, p.switch_time, p.switch_sharpness)
    wm = switch_weight(t[:-1] + 0.5 * T, p.switch_time, p.switch_sharpness)
    j17 = p.error_weight * trapezoid(e2 * w, t) + T * np.sum((1 - wm) * a[:-1] ** 2)
    assert res.cost == pytest.approx(j17, rel=1e-9)
    assert res.tracking_cost == pytest.approx(trapezoid(e2, t), rel=1e-9)


def test_parameters_validation() -> None:
    with pytest.raises(ValueError, match="end_condition"):
        NOCParameters(end_condition="rear")
    with pytest.raises(ValueError, match="preposition_fraction"):
        NOCParameters(preposition_fraction=1.0)
    with pytest.raises(ValueError, match="sample_time"):
        NOCParameters(sample_time=0.0)


def test_reference_gain_scales_the_reference(short: VehicleMotion, small: NOCResult) -> None:
    # the reference is k times the car driver's perception (linear otolith); the optimum of
    # the scaled problem differs, but never costs more than doing nothing, int (k ref)^2
    k = 0.25
    r = solve_noc(short, params=NOCParameters(end_condition="free", reference_gain=k))
    np.testing.assert_allclose(r.perceived_reference, k * small.perceived_reference, rtol=1e-12)
    t = r.time
    idle = float(
        np.sum(
            np.diff(t) * 0.5 * (r.perceived_reference[1:] ** 2 + r.perceived_reference[:-1] ** 2)
        )
    )
    assert r.tracking_cost < idle
    for bad in (-0.1, math.nan, math.inf, True):
        with pytest.raises(ValueError, match="reference_gain: got"):
            NOCParameters(reference_gain=bad)  # type: ignore[arg-type]
