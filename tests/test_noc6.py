"""Six-DOF NOC (cueing/noc.py with all six freedoms) on short corner segments of the
built-in lap (issue 11, item 4).

Everything the NOC reports is re-evaluated here without NOC code: leg limits with the numpy
kinematics (:class:`cueing.hexapod.Hexapod`), the perceived signals with
:func:`cueing.perception.cab_stimulus` and :class:`cueing.vestibular.VestibularFilter`, and
the six-channel cost with the trapezoidal rule. Tolerances: leg and tilt-rate limits to
IPOPT's constraint tolerance (1e-6, what it certifies); perception to 1e-9 (the same
arithmetic in a different order over a few hundred steps).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from cueing.algorithms.classical import ClassicalWashout
from cueing.hexapod import POSE_AXES, Hexapod, default_hexapod
from cueing.lap import lap_motion
from cueing.noc import (
    ROTATION_WEIGHT,
    NOCParameters,
    NOCReplay,
    NOCResult,
    channel_costs,
    noc_cost,
    solve_noc,
)
from cueing.perception import cab_stimulus
from cueing.vehicle import VehicleMotion, braking_manoeuvre
from cueing.vestibular import REID_NAHON_1985_THRESHOLDS, TILT_RATE_THRESHOLD, VestibularFilter

T = 0.01
TOL = NOCParameters().constraint_tolerance
SIX = NOCParameters(freedoms=POSE_AXES, end_condition="at_rest")


@pytest.fixture(scope="module")
def lap() -> VehicleMotion:
    return lap_motion(dt=T)


def segment(lap: VehicleMotion, t0: float, t1: float) -> VehicleMotion:
    k = (lap.time >= t0 - 1e-9) & (lap.time <= t1 + 1e-9)
    return VehicleMotion(
        lap.time[k] - lap.time[k][0],
        lap.specific_force[k],
        lap.angular_velocity[k],
        lap.lap_distance[k],
        lap.speed[k],
    )


@pytest.fixture(scope="module")
def corner(lap: VehicleMotion) -> VehicleMotion:
    """2 s around the turn-in of the first corner with more than 2 g lateral."""
    fy = np.abs(lap.specific_force[:, 1])
    k = int(np.argmax(fy > 2.0 * 9.80665))
    t0 = float(lap.time[k]) - 1.0
    seg = segment(lap, t0, t0 + 2.0)
    assert np.abs(seg.specific_force[:, 1]).max() > 2.0 * 9.80665
    assert np.abs(seg.angular_velocity[:, 2]).max() > 0.3  # a real yaw cue to give
    return seg


@pytest.fixture(scope="module")
def six(corner: VehicleMotion) -> NOCResult:
    return solve_noc(corner, params=SIX)


def sim_perception(res: NOCResult) -> np.ndarray:
    """The simulator driver's perception of the solved motion, independently: the cab
    stimulus at each interval's midpoint (the NOC's transcription), a ZOH vestibular
    filter at the solve step starting at rest at the first pose."""
    tau = 0.5 * T
    a = res.acceleration[:-1]
    q_mid = res.pose[:-1] + res.velocity[:-1] * tau + 0.5 * a * tau**2
    qd_mid = res.velocity[:-1] + a * tau
    f, w = cab_stimulus(q_mid, qd_mid, a)
    stim = np.hstack([f, w])
    f0, w0 = cab_stimulus(res.pose[0], np.zeros(6), np.zeros(6))
    filt = VestibularFilter(T)
    filt.reset(np.concatenate([f0, w0]))
    y = filt.simulate(np.vstack([stim, stim[-1:]]))
    return y


def worst_excess(hexa: Hexapod, res: NOCResult) -> float:
    lim = hexa.limits
    acc_left = np.vstack([res.acceleration[:1], res.acceleration[:-1]])
    ln = hexa.leg_lengths(res.pose)
    ld = hexa.leg_velocities(res.pose, res.velocity)
    ldd = np.maximum(
        np.abs(hexa.leg_accelerations(res.pose, res.velocity, res.acceleration)),
        np.abs(hexa.leg_accelerations(res.pose, res.velocity, acc_left)),
    )
    return float(
        max(
            np.max(lim.min_length - ln),
            np.max(ln - lim.max_length),
            np.max(np.abs(ld)) - lim.max_velocity,
            np.max(ldd) - lim.max_acceleration,
        )
    )


def test_six_dof_within_every_limit_and_uses_the_freedoms(six: NOCResult) -> None:
    hexa = default_hexapod()
    assert six.succeeded
    assert worst_excess(hexa, six) <= TOL
    assert np.max(np.abs(six.velocity[:, 3:5])) <= TILT_RATE_THRESHOLD + TOL
    assert math.isclose(TILT_RATE_THRESHOLD, math.radians(3.0))
    # the corner is cued: sway, roll (tilt) and yaw move, and the tilt rate limit binds
    assert np.abs(six.pose[:, 1]).max() > 0.01
    assert np.abs(six.pose[:, 3]).max() > math.radians(1.0)
    assert np.abs(six.pose[:, 5]).max() > math.radians(1.0)
    assert np.max(np.abs(six.velocity[:, 3])) > 0.99 * TILT_RATE_THRESHOLD
    assert six.velocity[-1] == pytest.approx(np.zeros(6), abs=TOL)  # at rest at the end


def test_six_dof_perception_and_cost_independently(six: NOCResult) -> None:
    y = sim_perception(six)
    np.testing.assert_allclose(six.achieved_perception, y, rtol=0, atol=1e-9)
    t = six.time
    e2 = (six.reference_perception - y) ** 2
    w = np.array([1, 1, 1, ROTATION_WEIGHT, ROTATION_WEIGHT, ROTATION_WEIGHT])
    j = float(np.sum(w * np.sum(0.5 * np.diff(t)[:, None] * (e2[1:] + e2[:-1]), axis=0)))
    assert six.cost == pytest.approx(j, rel=1e-9)
    assert six.tracking_cost == six.cost


def test_six_dof_beats_doing_nothing_and_the_classical_washout(
    six: NOCResult, corner: VehicleMotion
) -> None:
    t = six.time
    ref = six.reference_perception
    # doing nothing: at rest at the start pose
    idle = np.tile(sim_perception(six)[0], (t.size, 1))
    j_idle = noc_cost(t, ref, idle)
    # the classical washout on the same segment at the same step, neutral start
    cw = ClassicalWashout(T)
    demands = [
        cw.step(f, w) for f, w in zip(corner.specific_force, corner.angular_velocity, strict=True)
    ]
    pose = np.array([d.pose for d in demands])
    vel = np.array([d.velocity for d in demands])
    acc = np.array([d.acceleration for d in demands])
    f, w = cab_stimulus(pose, vel, acc)
    filt = VestibularFilter(T)
    filt.reset(np.concatenate(cab_stimulus(pose[0], vel[0], acc[0])))
    j_classical = noc_cost(t, ref, filt.simulate(np.hstack([f, w])))
    assert six.cost < 0.9 * j_idle, (six.cost, j_idle)
    assert six.cost < j_classical, (six.cost, j_classical)


def test_surge_special_case_reproduces_the_surge_solve() -> None:
    """The default (surge only) problem is the six-DOF one with five freedoms held: same
    cost as the surge-only code before the six-DOF generalisation (903.21385514153..., the
    default braking manoeuvre, measured at commit f15fe7c), only the surge otolith in the
    NLP, the other five freedoms exactly zero."""
    res = solve_noc(braking_manoeuvre(dt=T))
    assert res.cost == pytest.approx(903.2138551415362, rel=1e-9)
    assert res.metadata["active_channels"] == ["f_x"]
    assert res.metadata["freedoms"] == ["surge"]
    assert np.all(res.pose[:, 1:] == 0.0) and np.all(res.acceleration[:, 1:] == 0.0)


def test_windowed_equals_full_within_the_measured_loss(lap: VehicleMotion) -> None:
    """Receding windows (0.8 s, 0.3 s overlap) on a 1.2 s corner segment against one
    solve: never below the one-solve optimum, and within 5 % of it (the loss measured on
    this segment is in docs/noc6.md)."""
    fy = np.abs(lap.specific_force[:, 1])
    t0 = float(lap.time[int(np.argmax(fy > 2.0 * 9.80665))]) - 0.5
    seg = segment(lap, t0, t0 + 1.2)
    full = solve_noc(seg, params=SIX)
    win = solve_noc(seg, params=dataclasses.replace(SIX, window=0.8, overlap=0.3))
    assert len(win.metadata["windows"]) == 2 and len(full.metadata["windows"]) == 1
    assert worst_excess(default_hexapod(), win) <= TOL
    print(f"window loss {100 * (win.cost / full.cost - 1):+.4f} % ({full.cost!r}, {win.cost!r})")
    assert full.cost * (1 - 1e-6) <= win.cost <= 1.05 * full.cost, (full.cost, win.cost)


def test_noc_cost_channels_and_weight() -> None:
    t = np.linspace(0.0, 2.0, 201)
    ref = np.zeros((t.size, 6))
    ach = np.zeros((t.size, 6))
    ref[:, 1] = 2.0  # 2 m/s^2 sway error for 2 s: 8 (m/s^2)^2 s
    ach[:, 5] = 0.1  # 0.1 rad/s yaw error for 2 s: 0.02 (rad/s)^2 s
    np.testing.assert_allclose(channel_costs(t, ref, ach), [0, 8.0, 0, 0, 0, 0.02], rtol=1e-12)
    assert noc_cost(t, ref, ach) == pytest.approx(8.0 + 0.02 * ROTATION_WEIGHT, rel=1e-12)
    th = REID_NAHON_1985_THRESHOLDS
    assert pytest.approx((th.specific_force[0] / th.angular_velocity[0]) ** 2) == ROTATION_WEIGHT
    assert 10.0 < ROTATION_WEIGHT < 11.0
    with pytest.raises(ValueError, match="reference: got shape"):
        noc_cost(t, ref[:, :3], ach)


def test_six_dof_file_round_trip_replay_and_version_1(six: NOCResult, tmp_path: Path) -> None:
    path = six.save(tmp_path / "six.npz")
    back = NOCResult.load(path)
    np.testing.assert_array_equal(back.reference_perception, six.reference_perception)
    replay = NOCReplay(path, 0.001)
    demands = [replay.step() for _ in range(round(six.duration / 0.001))]
    np.testing.assert_allclose(
        np.array([d.pose for d in demands[::10]]), six.pose[:-1], rtol=0, atol=1e-12
    )
    # a version-1 (surge) file without the six-channel arrays still loads and replays
    with np.load(path) as z:
        data = {k: z[k] for k in z.files if k not in ("reference_perception",
                                                       "achieved_perception")}  # fmt: skip
    meta = json.loads(str(data["metadata"][()]))
    meta["version"] = 1
    data["metadata"] = np.array(json.dumps(meta))
    v1 = tmp_path / "v1.npz"
    with v1.open("wb") as fh:
        np.savez(fh, **data)
    old = NOCResult.load(v1)
    assert old.reference_perception is None
    np.testing.assert_array_equal(NOCReplay(v1, 0.001).step().pose, six.pose[0])


def test_freedoms_validation() -> None:
    with pytest.raises(ValueError, match="freedoms: got"):
        NOCParameters(freedoms=("surge", "spin"))
    with pytest.raises(ValueError, match="freedoms: got"):
        NOCParameters(freedoms="surge")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="overlap"):
        NOCParameters(window=1.0, overlap=1.0)
    assert NOCParameters(freedoms=["yaw", "surge"]).freedoms == ("surge", "yaw")


def _sigma_min(hexa: Hexapod, pose: np.ndarray) -> np.ndarray:
    return np.linalg.svd(hexa.jacobian(pose), compute_uv=False)[..., -1]


def test_singularity_floor_is_the_safety_layers() -> None:
    """The NOC's floor is the safety layer's ``sigma_min`` (same quantity, same margin)."""
    from cueing.noc import singularity_floor
    from cueing.safety import SINGULARITY_MARGIN, SafetyLayer

    hexa = default_hexapod()
    for margin in (SINGULARITY_MARGIN, 0.5):
        layer = SafetyLayer(hexa, 0.001, singularity_margin=margin)
        assert singularity_floor(hexa, margin) == pytest.approx(layer.sigma_min, rel=1e-12)


def test_singularity_function_against_numpy() -> None:
    """The six leading principal minors of ``M = J^T J - s^2 I`` over their neutral values
    (CasADi, closed-form legs, Laplace expansion) equal numpy's on random poses to 1e-9
    relative, and along a straight path from neutral into the default platform's singular
    pose (:mod:`cueing.safety`, (iii)) their minimum has the sign of ``sigma_min(J) - s``
    everywhere (Sylvester's criterion), also on the last part of the path where a second
    singular value is below ``s`` and the determinant alone is positive again (its blind
    spot, which let a Monza plan 51 % below the floor through)."""
    from cueing.noc import _singularity_function, singularity_floor

    hexa = default_hexapod()
    s = singularity_floor(hexa, 0.2)
    f = _singularity_function(hexa, 0.2)
    J0 = hexa.jacobian(np.zeros(6))
    M0 = J0.T @ J0 - s * s * np.eye(6)
    refs = np.array([np.linalg.det(M0[:k, :k]) for k in range(1, 7)])
    assert np.all(refs > 0)
    rng = np.random.default_rng(7)
    for q in rng.uniform(-1, 1, (20, 6)) * np.array([0.2, 0.2, 0.1, 0.15, 0.15, 0.2]):
        J = hexa.jacobian(q)
        M = J.T @ J - s * s * np.eye(6)
        want = np.array([np.linalg.det(M[:k, :k]) for k in range(1, 7)]) / refs
        got = np.asarray(f(q, np.zeros(6))).ravel()
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
    singular = np.array([-0.2754, 0.0, -0.1249, 0.0, 0.0905, 0.0])
    path = np.linspace(0.0, 1.0, 201)[:, None] * singular
    sv = np.linalg.svd(hexa.jacobian(path), compute_uv=False)
    sig, second = sv[:, -1], sv[:, -2]
    assert sig[0] > s > sig[-1]  # the path crosses the floor
    g = np.array([np.asarray(f(q, np.zeros(6))).ravel() for q in path])
    away = np.abs(sig - s) > 1e-6
    np.testing.assert_array_equal((g.min(axis=1) >= 0)[away], (sig >= s)[away])
    assert second[-1] < s and g[-1, -1] > 0  # two below: the determinant alone is blind
    assert g[-1].min() < 0  # the minors are not


def test_singularity_margin_keeps_sigma_min_above_the_floor() -> None:
    """With ``singularity_margin`` the plan keeps ``sigma_min(J) >= margin x neutral's`` at
    every node (exact SVD, to 1e-6 relative): on the 1.1 s braking from neutral the free
    plan surges to 0.152 m (sigma_min 0.553), below a floor of 0.8 x 0.746 = 0.597; with
    the floor it stops on it (active to 1e-4), costs more, and keeps every leg limit."""
    from cueing.noc import singularity_floor
    from cueing.vehicle import BrakingManoeuvre

    hexa = default_hexapod()
    p = BrakingManoeuvre(
        initial_speed=150 / 3.6, final_speed=120 / 3.6, cruise_time=0.2, hold_time=0.3
    )
    motion = braking_manoeuvre(p, dt=T)
    base = NOCParameters(preposition_fraction=0.0, end_condition="at_rest")
    free = solve_noc(motion, hexa, base)
    con = solve_noc(motion, hexa, dataclasses.replace(base, singularity_margin=0.8))
    floor = singularity_floor(hexa, 0.8)
    assert con.metadata["limits"]["singularity_floor"] == pytest.approx(floor, rel=1e-12)
    assert _sigma_min(hexa, free.pose).min() < 0.95 * floor
    low = _sigma_min(hexa, con.pose).min()
    assert con.metadata["min_sigma"] == pytest.approx(low, rel=1e-12)
    assert floor * (1 - 1e-6) <= low <= floor * (1 + 1e-4)
    assert con.cost > free.cost * (1 + 1e-3)
    assert worst_excess(hexa, con) <= TOL
    with pytest.raises(ValueError, match=r"singularity_margin: got 1\.0"):
        NOCParameters(singularity_margin=1.0)


def test_singularity_stop_term_against_numpy() -> None:
    """With the leg brake's deceleration the floor rises with the legs' stopping travel:
    ``s_req = (s + sqrt(s^2 + 4 L |dl|)) / 2``, ``dl_i = w_i^2 / (2 a_b)``, ``w = J q_dot``
    (numpy, :func:`cueing.noc.singularity_requirement`), ``s`` at rest; the CasADi
    constraint is ``det(J^T J - s_req^2 I)`` (its ``|dl|`` smoothed by 1e-6 m: 1e-3
    relative)."""
    from cueing.noc import (
        SINGULARITY_STOP_GAIN,
        _singularity_function,
        singularity_floor,
        singularity_requirement,
    )

    hexa = default_hexapod()
    a_b = 2.9
    s = singularity_floor(hexa, 0.22)
    f = _singularity_function(hexa, 0.22, a_b)
    J0 = hexa.jacobian(np.zeros(6))
    ref = np.linalg.det(J0.T @ J0 - s * s * np.eye(6))
    rng = np.random.default_rng(11)
    q = rng.uniform(-1, 1, (10, 6)) * np.array([0.2, 0.2, 0.1, 0.15, 0.15, 0.2])
    qd = rng.uniform(-1, 1, (10, 6)) * np.array([0.3, 0.3, 0.2, 0.05, 0.05, 0.3])
    req = singularity_requirement(hexa, q, qd, 0.22, a_b)
    assert np.all(singularity_requirement(hexa, q, 0 * qd, 0.22, a_b) == s)
    for k in range(10):
        J = hexa.jacobian(q[k])
        w = J @ qd[k]
        dl = np.linalg.norm(w * w / (2 * a_b))
        assert req[k] == pytest.approx(
            0.5 * (s + math.sqrt(s * s + 4 * SINGULARITY_STOP_GAIN * dl)), rel=1e-12
        )
        assert req[k] > s
        want = np.linalg.det(J.T @ J - req[k] ** 2 * np.eye(6)) / ref  # the last minor
        assert float(np.asarray(f(q[k], qd[k])).ravel()[-1]) == pytest.approx(
            want, rel=1e-3, abs=1e-9
        )
