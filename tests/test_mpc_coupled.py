"""Tests of the coupled multi-DOF MPC (cueing.algorithms.mpc.coupled).

The cornering segment is a few seconds of the built-in flying lap (cueing.lap): a left-hand
corner entered from a straight at t = 17.5 s of the lap (peak lateral specific force 19 m/s^2).
Perceived motion is computed independently of the MPC's linear model: the exact cab
stimulus of the demanded pose (cueing.perception.cab_stimulus) through the vestibular
model (cueing.vestibular.perceived), against the car's stimulus through the same model;
error and correlation as cueing.metrics defines them (simulator minus car, unscaled).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math

import numpy as np
import pytest

from cueing import lap
from cueing.algorithms import make_algorithm
from cueing.algorithms.classical import ClassicalWashout
from cueing.algorithms.mpc import MPCCueing, MPCParameters, parse_freedoms, prepositioned_pose
from cueing.algorithms.mpc.constraints import leg_rows
from cueing.algorithms.mpc.coupled import CoupledMPCCueing
from cueing.algorithms.mpc.preview import LapPreview
from cueing.hexapod import default_hexapod
from cueing.io import track_data_dir
from cueing.metrics import axis_metrics, check_limits
from cueing.perception import TILT_RATE_THRESHOLD, cab_stimulus
from cueing.safety import SafetyLayer
from cueing.scenario import load_scenario
from cueing.vehicle import braking_manoeuvre
from cueing.vestibular import perceived

DT = 0.001
T0 = 17.5  # segment start in the lap [s]
N = 6000  # segment length [samples]


@functools.lru_cache(maxsize=1)
def _lap() -> lap.VehicleMotion:  # type: ignore[name-defined]
    return lap.lap_motion(dt=DT)


def _segment() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    m = _lap()
    k0 = round(T0 / DT)
    s = slice(k0, k0 + N)
    t = np.arange(N) * DT
    return t, m.specific_force[s], m.angular_velocity[s], m.lap_distance[s]


def _run(alg, f, w, d=None):
    pose, vel, acc = np.empty((len(f), 6)), np.empty((len(f), 6)), np.empty((len(f), 6))
    for k in range(len(f)):
        if d is not None:
            alg.set_lap_distance(d[k])
        out = alg.step(f[k], w[k])
        pose[k], vel[k], acc[k] = out.pose, out.velocity, out.acceleration
    return pose, vel, acc


def _perceived_metrics(t, f, w, pose, vel, acc):
    hx = default_hexapod()
    fc, wc = perceived(t, f, w)
    fs, ws = cab_stimulus(pose, vel, acc)
    fp, wp = perceived(t, fs, ws)
    car, sim = np.hstack((fc, wc)), np.hstack((fp, wp))
    thr = np.array([0.17, 0.17, 0.28, *np.radians([3.0, 3.6, 2.6])])
    return [axis_metrics(car[:, i], sim[:, i], DT, thr[i]) for i in range(6)], hx


def _leg_violations(pose, vel, acc):
    hx = default_hexapod()
    lengths = hx.leg_lengths(pose)
    ld = np.einsum("nij,nj->ni", hx.jacobian(pose), vel)
    ldd = hx.leg_accelerations(pose, vel, acc)
    lim = hx.limits
    t = np.arange(len(pose)) * DT
    return check_limits(
        t, lengths, ld, ldd, lim.min_length, lim.max_length, lim.max_velocity,
        lim.max_acceleration,
    )  # fmt: skip


def test_leg_rows_equal_the_hexapod_kinematics() -> None:
    hx = default_hexapod()
    rng = np.random.default_rng(3)
    pose = rng.uniform(-0.15, 0.15, (40, 6))
    rate = rng.uniform(-0.6, 0.6, (40, 6))
    lengths, jac, cen = leg_rows(hx, pose, rate)
    np.testing.assert_allclose(lengths, hx.leg_lengths(pose), rtol=0, atol=1e-12)
    np.testing.assert_allclose(jac, hx.jacobian(pose), rtol=0, atol=1e-12)
    ref = hx.leg_accelerations(pose, rate, np.zeros_like(rate))
    np.testing.assert_allclose(cen, ref, rtol=0, atol=1e-12)


def test_freedoms_select_the_problem() -> None:
    # one formulation (one class) whatever the freedoms; the old name is the same class
    assert CoupledMPCCueing is MPCCueing
    assert type(MPCCueing(DT)) is MPCCueing and MPCCueing(DT).freedoms == (0,)
    alg = MPCCueing(DT, MPCParameters(freedoms="sway, roll"))
    assert type(alg) is MPCCueing and alg.freedoms == (1, 3)
    with pytest.raises(ValueError, match="freedoms: got 'sway, roll'; perceived_error"):
        alg.perceived_error(np.zeros((2, 3)), np.zeros((2, 6)))
    assert parse_freedoms("all") == tuple(range(6))
    with pytest.raises(ValueError, match="freedoms: got 'twist'"):
        MPCParameters(freedoms="surge,twist")
    with pytest.raises(ValueError, match="preview: got 'road'"):
        MPCParameters(preview="road")
    with pytest.raises(ValueError, match="tilt_rate_limit"):
        MPCParameters(tilt_rate_limit=0.0)


@functools.lru_cache(maxsize=1)
def _cornering():
    t, f, w, d = _segment()
    classical = ClassicalWashout(DT).simulate(f, w)
    mpc = MPCCueing(DT, MPCParameters(freedoms="all", preview="lap"))
    assert mpc.lap_preview is not None
    preview = _run(mpc, f, w, d)
    hold = _run(MPCCueing(DT, MPCParameters(freedoms="all")), f, w)
    return (t, f, w), classical, preview, hold, mpc


def test_cornering_segment_uses_sway_roll_yaw_within_the_legs() -> None:
    (_t, _f, _w), _c, (pose, vel, acc), hold, mpc = _cornering()
    assert mpc.solver_failures == 0
    assert mpc.relaxed_solves <= 2  # measured: 1 of 150 solves (module notes, "Solver")
    # every lateral freedom is used (the issue: they were exactly zero)
    assert np.abs(pose[:, 1]).max() > 0.03  # sway [m]
    assert np.abs(pose[:, 3]).max() > math.radians(5.0)  # roll: tilt coordination [rad]
    assert np.abs(pose[:, 5]).max() > math.radians(1.0)  # yaw [rad]
    # tilt rate within the perception threshold (the plan's bound, exactly integrated)
    assert np.abs(vel[:, 3:5]).max() <= TILT_RATE_THRESHOLD * (1 + 1e-9)
    assert _leg_violations(pose, vel, acc) == []
    assert _leg_violations(*hold) == []


def test_cornering_lateral_cue_beats_the_classical_washout() -> None:
    (t, f, w), classical, preview, hold, _mpc = _cornering()
    mc, _ = _perceived_metrics(t, f, w, *classical)
    mp, _ = _perceived_metrics(t, f, w, *preview)
    mh, _ = _perceived_metrics(t, f, w, *hold)
    # lateral (f_y), measured: classical RMS 7.39 m/s^2, correlation -0.01; MPC with the
    # lap preview 7.06, 0.63 (constant hold, eq. 5: 7.41, -0.14: the 3 deg/s tilt is too
    # slow for a 2 s corner that the MPC does not see coming)
    assert mp[1].rms_error < mc[1].rms_error - 0.1
    assert mp[1].correlation > mc[1].correlation + 0.3
    # yaw: the MPC's canal cue correlates better too (measured 0.95 against 0.09)
    assert mp[5].correlation > mc[5].correlation
    assert np.isfinite(mh[1].rms_error)


def test_copy_continues_bit_for_bit() -> None:
    _t, f, w, d = _segment()
    alg = MPCCueing(DT, MPCParameters(freedoms="all", preview="lap"))
    _run(alg, f[:1500], w[:1500], d[:1500])
    twin = copy.deepcopy(alg)
    a = _run(alg, f[1500:2000], w[1500:2000], d[1500:2000])
    b = _run(twin, f[1500:2000], w[1500:2000], d[1500:2000])
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


def test_lap_preview_matches_the_lap_motion() -> None:
    m = _lap()
    pv = LapPreview.from_lap(dt=DT)
    k = round(30.0 / DT)
    t_at = pv.time_at(m.lap_distance[k])
    assert t_at == pytest.approx(m.time[k], abs=2 * DT)
    f, _w = pv.motion(np.array([m.time[k], m.time[k] + pv.lap_time]))
    np.testing.assert_allclose(f[0], m.specific_force[k], atol=1e-9)
    np.testing.assert_allclose(f[1], m.specific_force[k], atol=1e-6)  # one lap later


@pytest.mark.skipif(track_data_dir() is None, reason="shared/data/tracks not found")
def test_lap_preview_follows_the_scenario_car_and_track(tmp_path) -> None:
    """A lap scenario with another car and a TUMFTM track: the scenario hands both to the
    MPC's preview (``mpc.preview_car``, ``mpc.preview_track_file``), whose lap is then the
    Vehicle FMU's motion sample for sample (before: always the built-in car)."""
    csv = track_data_dir() / "Monza_raceline.csv"  # type: ignore[operator]
    path = tmp_path / "monza.toml"
    path.write_text(
        f'[scenario]\nname = "monza"\n[vehicle]\nsource = "lap"\nlap.track_file = "{csv}"\n'
        'lap.car = "f1_2024"\n[cueing]\nalgorithm = "mpc"\nmpc.freedoms = "all"\n'
        'mpc.preview = "lap"\n'
    )
    scenario = load_scenario(path)
    cue = scenario.parameters["Cueing"]
    assert cue["mpc.preview_car"] == lap.car_spec(lap.F1_2024)
    assert cue["mpc.preview_track_file"] == str(csv.resolve())
    alg = make_algorithm("mpc", DT, {k[4:]: v for k, v in cue.items() if k.startswith("mpc.")})
    setup = scenario.lap_setup()
    assert setup is not None
    track, car, _count = setup
    m = lap.lap_motion(track, car, dt=DT)  # what the Vehicle FMU plays
    pv = alg.lap_preview
    for t in (5.0, 31.0, 62.0):
        k = round(t / DT)
        assert pv.time_at(m.lap_distance[k]) == pytest.approx(m.time[k], abs=2 * DT)
        f, w = pv.motion(np.array([m.time[k]]))
        np.testing.assert_allclose(f[0], m.specific_force[k], atol=1e-9)
        np.testing.assert_allclose(w[0], m.angular_velocity[k], atol=1e-9)
    # the default car laps Monza measurably slower (what the preview used before)
    assert LapPreview.from_lap(track, lap.LapCar(), dt=DT).lap_time > pv.lap_time + 1.0
    assert lap.car_from_spec(lap.car_spec(lap.F1_2024)) == lap.F1_2024  # exact round trip
    assert lap.car_from_spec("f1_2024, mass=810") == dataclasses.replace(lap.F1_2024, mass=810)
    with pytest.raises(ValueError, match="unknown field 'weight'"):
        lap.car_from_spec("f1_2024, weight=810")
    with pytest.raises(ValueError, match="preview_car: got 'mass=-1'"):
        MPCParameters(freedoms="all", preview="lap", preview_car="mass=-1")
    # a [cueing] table that names the preview's car and track keeps them (the track
    # relative to the scenario file)
    (tmp_path / "own.csv").write_bytes(csv.read_bytes())
    path.write_text(
        path.read_text() + 'mpc.preview_car = "default"\nmpc.preview_track_file = "own.csv"\n'
    )
    cue = load_scenario(path).parameters["Cueing"]
    assert cue["mpc.preview_car"] == "default"
    assert cue["mpc.preview_track_file"] == str((tmp_path / "own.csv").resolve())


def test_surge_only_problem_reproduces_the_paper_braking() -> None:
    """The one formulation with surge alone (held freedoms: the other five) on the default
    braking with the comparison's horizons (Hp = Hu = 10, no move blocking): the same cue as
    the separate single-axis formulation it replaced (exact stroke intervals; perceived RMS
    error 1.2057 m/s^2, measured on main 0b34d87 by benchmarks/mpc_surge_vs_coupled.py,
    now benchmarks/mpc_surge_formulation.py) to 0.5 %, no leg limit exceeded."""
    motion = braking_manoeuvre(dt=DT)
    f, w = motion.specific_force, motion.angular_velocity
    pose0 = prepositioned_pose(default_hexapod())
    alg = MPCCueing(
        DT, MPCParameters(n_prediction=10, n_control=10, n_move_block=1), initial_pose=pose0
    )
    assert isinstance(alg, CoupledMPCCueing) and alg.freedoms == (0,)
    p_c, v_c, a_c = alg.simulate(f, w)
    assert np.all(p_c[:, 1:] == pose0[1:])
    # perceived surge error against the scaled car cue (reference_gain 0.1), the demand
    # through the exact cab stimulus and the vestibular model
    car = np.column_stack((0.1 * f[:, 0], np.zeros(len(f)), np.full(len(f), 9.80665)))
    fc, _ = perceived(motion.time, car, np.zeros_like(w))
    fs, _ = perceived(motion.time, cab_stimulus(p_c, v_c, a_c)[0], np.zeros_like(w))
    rms = float(np.sqrt(np.mean((fs[:, 0] - fc[:, 0]) ** 2)))
    assert rms == pytest.approx(1.2057, rel=0.005)
    # and the surge-only error of the algorithm itself is the same computation
    e = alg.perceived_error(f, a_c)
    assert float(np.sqrt(np.mean(e**2))) == pytest.approx(rms, rel=1e-3)
    assert _leg_violations(p_c, v_c, a_c) == []


def test_fmu_equals_library(instance) -> None:
    """The Cueing FMU with ``mpc.freedoms = all`` and the lap preview by
    ``car.lap_distance`` gives the library's demand (safety layer included) to 1e-12; the
    car is the 2024 F1 car (``mpc.preview_car``, the lap the inputs come from)."""
    m = lap.lap_motion(lap.default_track(), lap.F1_2024, dt=DT)
    k0 = round(T0 / DT)
    f, w, d = (x[k0 : k0 + N] for x in (m.specific_force, m.angular_velocity, m.lap_distance))
    n = 1200
    inst = instance("Cueing", "mpc6")
    inst.set_named(
        {
            "algorithm": "mpc",
            "mpc.freedoms": "all",
            "mpc.preview": "lap",
            "mpc.preview_car": "f1_2024",
        }  # default stroke margin, as the library layer below
    )

    def inputs(k: int) -> None:
        values = {f"car.specific_force.{a}": f[k, i] for i, a in enumerate("xyz")}
        values.update({f"car.angular_velocity.{a}": w[k, i] for i, a in enumerate("xyz")})
        values["car.lap_distance"] = d[k]
        inst.set_named(values)

    names = [f"demand.{q}.{x}" for q in ("pose", "velocity", "acceleration")
             for x in ("surge", "sway", "heave", "roll", "pitch", "yaw")]  # fmt: skip
    inputs(0)
    inst.init()
    got = [inst.get(*names)]
    for k in range(1, n):
        inputs(k)
        inst.fmu.doStep((k - 1) * DT, DT)
        got.append(inst.get(*names))
    layer = SafetyLayer(default_hexapod(), DT)
    # the FMU's MPC plans inside the layer's stroke envelope (its stroke_margin)
    alg = MPCCueing(
        DT,
        MPCParameters(freedoms="all", preview="lap", preview_car="f1_2024"),
        hexapod=default_hexapod().with_stroke_margin(layer.stroke_margin),
    )
    assert np.all(alg.initial_pose == 0.0)
    f1_lap = lap.speed_profile(lap.default_track(), lap.F1_2024).lap_time
    assert alg.lap_preview.lap_time == pytest.approx(f1_lap, rel=1e-12)
    want = []
    for k in range(n):
        alg.set_lap_distance(d[k])
        out = layer.step(alg.step(f[k], w[k]))
        want.append(np.concatenate((out.pose, out.velocity, out.acceleration)))
    got_a = np.array(got, dtype=float).reshape(n, 18)
    np.testing.assert_allclose(got_a, np.array(want), rtol=0, atol=1e-12)
    assert np.abs(np.array(want)[:, 3]).max() > 1e-3  # the corner is cued in roll


def test_miscue_phase_switches_horizons_and_cost() -> None:
    """Horizon switching (section 5.2) in the coupled problem, as in the surge one: the
    miscue phase plans with its own horizons and, with ``miscue_cost = "acceleration"``,
    minimises the accelerations only (a smaller demand than the onset plan's)."""
    from cueing.algorithms.base import Phase

    _t, f, w, _d = _segment()
    params = MPCParameters(
        freedoms="all", n_prediction_miscue=35, n_control_miscue=24, miscue_cost="acceleration"
    )
    onset = MPCCueing(DT, params)
    miscue = MPCCueing(DT, params)
    k_switch = 2000  # in the corner
    _run(onset, f[:k_switch], w[:k_switch])
    _run(miscue, f[:k_switch], w[:k_switch])
    miscue.set_phase(Phase.MISCUE)
    assert (miscue.n_prediction, miscue.n_control) == (35, 24)
    a_on = _run(onset, f[k_switch:3000], w[k_switch:3000])[2]
    a_mis = _run(miscue, f[k_switch:3000], w[k_switch:3000])[2]
    assert miscue.solver_failures == 0
    assert np.sqrt(np.mean(a_mis**2)) < np.sqrt(np.mean(a_on**2))
    miscue.set_phase(Phase.ONSET)
    assert (miscue.n_prediction, miscue.n_control) == (params.n_prediction, params.n_control)


def test_end_of_sample_check_scales_an_acceleration_that_breaks_a_leg_limit() -> None:
    """The applied accelerations are checked at the sample's exact end state: a surge
    acceleration that carries a leg past its velocity limit within the 40 ms sample is
    scaled to the largest fraction that keeps every limit (independent check: the
    hexapod's numpy kinematics); a harmless one passes unchanged."""
    alg = CoupledMPCCueing(DT, MPCParameters(freedoms="all"))
    hx = alg.hexapod
    alg._q = np.zeros(6)
    alg._qd = np.array([0.45, 0.0, 0.0, 0.0, 0.0, 0.0])  # fast surge, legs inside limits
    T = alg._T

    def utilisation(u: np.ndarray) -> float:
        q1 = alg.initial_pose + alg._q + alg._qd * T + 0.5 * u * T * T
        v1 = alg._qd + u * T
        start = alg.initial_pose + alg._q
        end = hx.limit_utilisation(
            hx.leg_lengths(q1), hx.leg_velocities(q1, v1), hx.leg_accelerations(q1, v1, u)
        )
        acc0 = hx.limit_utilisation(
            hx.leg_lengths(start), accelerations=hx.leg_accelerations(start, v1, u)
        ).acceleration
        return float(max(end.stroke.max(), end.velocity.max(), end.acceleration.max(), acc0.max()))

    u = np.array([6.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert utilisation(np.zeros(6)) < 1.0 < 1.05 < utilisation(u)
    got = alg._limit_sample_accelerations(u)
    assert (alg.sample_limited, alg.sample_unresolved) == (1, 0)
    scale = got[0] / u[0]
    assert 0.0 < scale < 1.0
    np.testing.assert_array_equal(got, scale * u)
    assert utilisation(got) <= 1.0 + 1e-9
    assert utilisation(got * (1.0 + 1e-6)) > 1.0  # the largest fraction (bisection, 2^-30)
    small = np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert utilisation(small) < 1.0
    assert alg._limit_sample_accelerations(small) is small
    assert alg.sample_limited == 1


def test_planning_inside_the_layers_envelope_keeps_the_layer_idle_on_braking() -> None:
    """The cause of the safety layer's activity on the six-DOF MPC's braking (549 of 3000
    samples, docs/mpc-6dof.md): the plan used the full stroke while the layer keeps its
    stroke_margin (7.4 mm by default). Planned inside the layer's envelope
    (Hexapod.with_stroke_margin, as the Cueing FMU builds it) the layer acts on 11 samples
    (measured; <= 30 asserted), planned to the full stroke on 549 (>= 300 asserted)."""
    motion = braking_manoeuvre(dt=DT)
    f, w = motion.specific_force[:3000], motion.angular_velocity[:3000]
    hx = default_hexapod()
    active = {}
    for label in ("full", "envelope"):
        layer = SafetyLayer(hx, DT)
        assert layer.stroke_margin > 0.007  # the servo's tracking margin (default)
        plan = hx if label == "full" else hx.with_stroke_margin(layer.stroke_margin)
        alg = MPCCueing(DT, MPCParameters(freedoms="all"), hexapod=plan)
        n = 0
        for k in range(len(f)):
            layer.step(alg.step(f[k], w[k]))
            n += bool(layer.active)
        active[label] = n
    assert active["envelope"] <= 30 and active["full"] >= 300, active


def test_with_stroke_margin() -> None:
    hx = default_hexapod()
    assert hx.with_stroke_margin(0.0) is hx
    h2 = hx.with_stroke_margin(0.01)
    lim, lim2 = hx.limits, h2.limits
    assert (lim2.min_length, lim2.max_length) == (lim.min_length + 0.01, lim.max_length - 0.01)
    assert (lim2.max_velocity, lim2.max_acceleration) == (lim.max_velocity, lim.max_acceleration)
    pose = np.full(6, 0.01)
    np.testing.assert_array_equal(h2.leg_lengths(pose), hx.leg_lengths(pose))
    with pytest.raises(ValueError, match=r"margin: got -0\.001"):
        hx.with_stroke_margin(-0.001)


def test_decaying_reference_is_the_car_driver_model_of_the_decaying_stimulus() -> None:
    """``reference_decay_time``: the reference over the horizon is the car driver's
    vestibular model (scipy's exact ZOH simulation, independent of the MPC's condensed maps)
    driven by the history of the car's stimulus and, ahead, that stimulus decaying
    exponentially (held per MPC sample at its mid-sample value); 0 holds the current
    perceived value (eq. 5)."""
    import scipy.signal

    from cueing.frames import STANDARD_GRAVITY
    from cueing.vestibular import vestibular_ss

    tau_r, n_steps = 0.5, 57
    f0, w0 = np.array([3.0, -12.0, 9.3]), np.array([0.01, -0.02, 0.3])
    rest = np.array([0.0, 0.0, STANDARD_GRAVITY, 0.0, 0.0, 0.0])
    res = {}
    for decay in (0.0, tau_r):
        alg = MPCCueing(DT, MPCParameters(freedoms="sway,roll,yaw", reference_decay_time=decay))
        for _ in range(n_steps):
            alg.step(f0, w0)
        res[decay] = alg.solve_qp()["reference"]
    p = alg.params
    gains = np.array([p.reference_gain, p.lateral_reference_gain, p.vertical_reference_gain,
                      *[p.angular_reference_gain] * 3])  # fmt: skip
    u_now = (np.concatenate((f0, w0)) - rest) * gains
    hp, n_sub = alg.n_prediction, alg.n_substeps
    k_ahead = np.arange(hp * n_sub)
    mid = (k_ahead // n_sub + 0.5) * p.sample_time
    u = np.vstack((np.tile(u_now, (n_steps, 1)), np.exp(-mid / tau_r)[:, None] * u_now))
    u = np.vstack((u, u[-1:]))  # lsim reads an input at the last time too
    vest = vestibular_ss()
    sys = scipy.signal.StateSpace(vest.A, vest.B, vest.C, vest.D)
    t = np.arange(u.shape[0]) * DT
    _, y, _ = scipy.signal.lsim(sys, u, t, interp=False)
    expected = y[n_steps + n_sub * np.arange(1, hp + 1)]
    np.testing.assert_allclose(res[tau_r], expected, rtol=0, atol=1e-9)
    # hold: the perceived value now (after n_steps samples), at every sample ahead
    np.testing.assert_allclose(res[0.0], np.tile(y[n_steps], (hp, 1)), rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match="reference_decay_time"):
        MPCParameters(reference_decay_time=-1.0)
    with pytest.raises(ValueError, match="tilt_perceived_rate_bound"):
        MPCParameters(tilt_perceived_rate_bound=1)  # type: ignore[arg-type]


def test_perceived_tilt_rate_bound_keeps_the_canals_below_the_threshold() -> None:
    """``tilt_perceived_rate_bound`` (LAP_TUNING): on the cornering segment the simulator
    driver's perceived roll and pitch rates (exact cab stimulus of the demand through the
    canal model, independent of the MPC's linear model) stay within the 3 deg/s threshold to
    1 % (rows sampled at T = 40 ms and linearised along the plan; through the FMU chain on
    the five lap segments measured at most 3.021 deg/s, docs/mpc-6dof.md), where without
    the bound they exceed it (the demanded Euler rates are within it in both)."""
    from cueing.algorithms.mpc import LAP_TUNING

    t, f, w, _d = _segment()
    peak = {}
    for bound in (True, False):
        p = MPCParameters(**{**LAP_TUNING, "tilt_perceived_rate_bound": bound})
        alg = MPCCueing(DT, p)
        pose, vel, acc = _run(alg, f, w)
        assert alg.solver_failures == 0
        assert np.abs(vel[:, 3:5]).max() <= TILT_RATE_THRESHOLD * (1 + 1e-9)
        _fp, wp = perceived(t, *cab_stimulus(pose, vel, acc))
        peak[bound] = float(np.abs(wp[:, :2]).max())
        assert _leg_violations(pose, vel, acc) == []
    assert peak[True] <= TILT_RATE_THRESHOLD * 1.01, np.degrees(peak[True])
    assert peak[False] > TILT_RATE_THRESHOLD * 1.1, np.degrees(peak[False])


def _monza_braking(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The first ``n`` samples from 8 s of a Monza lap with the 2024 car (the braking into
    the first chicane, where the lap tuning's MPC without preview and with the reference
    decaying with 0.5 s needs the relaxed retry on a run of solves: a leg beyond its
    linearised stroke row)."""
    if track_data_dir() is None:
        pytest.skip("no circuit files (shared/data/tracks or CUEING_TRACK_DATA)")
    from cueing.io.tracks import load_any_track

    track = load_any_track(str(track_data_dir() / "Monza_raceline.csv"))  # type: ignore[operator]
    m = lap.lap_motion(track, lap.car_from_spec("f1_2024"), laps=1, dt=DT)
    k0 = round(8.0 / DT)
    return m.specific_force[k0 : k0 + n], m.angular_velocity[k0 : k0 + n]


#: The lap tuning with the reference decaying with 0.5 s and without the tail's trust region
#: (``plan_change_margin = 0``, the formulation before 2026-12-17): relaxed retries on Monza.
_RELAXING = {"freedoms": "surge,sway,roll,pitch,yaw", "tilt_perceived_rate_bound": True,
             "reference_decay_time": 0.5, "plan_change_margin": 0.0}  # fmt: skip


def test_tail_trust_region_keeps_the_plan_inside_the_stroke_on_monza() -> None:
    """The lap tuning with the reference decaying with 0.6 s, Monza from 8 s (2.5 s), the
    Cueing FMU's composition (the MPC planning inside the safety layer's envelope, the layer
    behind it). Without the trust region of the plan's tail (``plan_change_margin = 0``)
    the tail (samples Hu..Hp, coasting) swings from one side to the other between solves
    (sway +-0.5 m, surge -0.6 m: from 8.48 s, at every decay time 0.5-1 s), where the stroke
    rows linearised at the last plan do not hold (the accepted plans' legs up to 0.62 m
    beyond the stroke, exact kinematics), until relaxed retries from 9.6 s and the layer
    acting on a third of the samples (measured 833 of 2500; 3334 of the 5000 of the lap
    segment through the chain, docs/mpc-6dof.md). With it (the default 10 mm): every
    accepted plan inside the layer's envelope (the MPC's stroke bound plus its 3 mm
    ``leg_length_margin``; measured at most 0.7 mm beyond the bound), no relaxed retry, the
    layer idle (measured 0; asserted <= 1 % of the samples)."""
    from cueing.algorithms.mpc import LAP_TUNING
    from cueing.safety import SafeCueing, resolve_stroke_margin

    f, w = _monza_braking(2500)
    hx = default_hexapod()
    margin = resolve_stroke_margin(None, hx)
    got = {}
    for trust in (0.01, 0.0):
        # the tuning the failure was found in: the 3 mm stroke margin of the library
        # default (the lap tuning's 20 mm keeps this segment's plan off the stroke end)
        params = MPCParameters(**{**LAP_TUNING, "reference_decay_time": 0.6,
                                  "leg_length_margin": 0.003,
                                  "plan_change_margin": trust})  # fmt: skip
        alg = MPCCueing(DT, params, hexapod=hx.with_stroke_margin(margin))
        layer = SafetyLayer(hx, DT, initial_pose=alg.initial_pose, stroke_margin=margin)
        chain = SafeCueing(alg, layer)
        lim = alg.hexapod.limits
        lo = lim.min_length + params.leg_length_margin
        hi = lim.max_length - params.leg_length_margin
        excess = [0.0]
        solve = alg.solve_qp

        def checked(*args, _solve=solve, _alg=alg, _excess=excess, _lo=lo, _hi=hi, **kw):  # type: ignore[no-untyped-def]
            res = _solve(*args, **kw)
            if res["accepted"]:
                pose = np.tile(_alg.initial_pose, (res["q"].shape[0], 1))
                pose[:, list(_alg.freedoms)] += res["q"]
                legs = hx.leg_lengths(pose)
                _excess[0] = max(_excess[0], float(np.max(np.maximum(_lo - legs, legs - _hi))))
            return res

        alg.solve_qp = checked  # type: ignore[method-assign]
        active = 0
        for k in range(len(f)):
            chain.step(f[k], w[k])
            active += layer.active
        got[trust] = (active, excess[0], alg.relaxed_solves)
    active, excess, relaxed = got[0.01]
    assert active <= 0.01 * len(f) and relaxed == 0, got
    assert excess <= params.leg_length_margin, got
    active, excess, relaxed = got[0.0]  # the formulation before
    assert active > 0.1 * len(f) and excess > 0.1 and relaxed > 0, got


def test_daqp_workspace_gives_the_solution_of_a_fresh_solve() -> None:
    """The solve in the thread's DAQP workspace (set up per solve, bounds-only update for
    the relaxed retry, warm start from the last active set) is the QP's optimum, as a cold
    ``daqp.solve`` of the same data finds it, for plain and relaxed solves. Strictly
    convex QP, one optimum; both are active-set solutions within DAQP's primal tolerance
    (1e-6 on the normalised rows), which a warm start can use differently (measured: on
    one solve of 30 here a warm start ended 4.8e-3 away, 7.6e-7 outside a row, with an
    objective 4e-5 lower; the same with the per-call ``daqp.solve`` of before): rows
    held to 1e-5, objective equal to 1e-6 of its scale, and the solutions equal to 1e-9
    on most solves."""
    import daqp

    f, w = _monza_braking(2400)
    alg = MPCCueing(DT, MPCParameters(**_RELAXING))
    close = 0
    seen = {"solved": 0, "relaxed": 0}
    for k in range(len(f)):
        if k % alg.n_substeps == 0 and k >= 1200:
            res = alg.solve_qp()  # the solve the step below repeats (no state change)
            if res["accepted"]:
                n = res["l"].size
                x, _fv, flag, _info = daqp.solve(
                    res["P"], res["g"], res["A"], res["u"], res["l"], np.zeros(n, np.intc)
                )
                assert flag == 1
                z, p_, g = res["z"], res["P"], res["g"]
                az = res["A"] @ z
                assert np.all(az >= res["l"] - 1e-5) and np.all(az <= res["u"] + 1e-5)
                j_mine, j_cold = 0.5 * z @ p_ @ z + g @ z, 0.5 * x @ p_ @ x + g @ x
                assert abs(j_mine - j_cold) <= 1e-6 * (1.0 + abs(j_cold)), (j_mine, j_cold)
                close += bool(np.max(np.abs(z - x)) <= 1e-9)
                seen["relaxed" if "relaxed" in res["status"] else "solved"] += 1
        alg.step(f[k], w[k])
    assert seen["solved"] > 0 and seen["relaxed"] > 0, seen
    assert close >= 0.9 * sum(seen.values()), (close, seen)


def test_interleaved_mpcs_sharing_the_daqp_workspace_are_bit_identical() -> None:
    """Two MPCs stepped in turn in one thread share its DAQP workspace: each gives, bit for
    bit, the demand it gives alone (the workspace carries nothing from one solve to the
    next: every solve sets it up and gives its start explicitly), also through relaxed
    retries."""
    f, w = _monza_braking(2400)
    params = MPCParameters(**_RELAXING)
    alone = _run(MPCCueing(DT, params), f, w)
    a, b = MPCCueing(DT, params), MPCCueing(DT, params, initial_pose=[0.05, 0, 0, 0, 0, 0])
    out_a = np.empty((len(f), 6))
    for k in range(len(f)):
        out_a[k] = a.step(f[k], w[k]).acceleration
        b.step(f[len(f) - 1 - k], w[len(f) - 1 - k])  # another state, other QPs
    assert a.relaxed_solves > 0
    np.testing.assert_array_equal(out_a, alone[2])


def test_horizons_are_bounded_in_parameters_and_in_a_restored_state() -> None:
    """A prediction horizon above cueing.algorithms.mpc.surge.MAX_HORIZON is refused by
    MPCParameters, and by MPCCueing.check_restored when a (crafted) saved state carries it,
    before any QP is built from it (a dense (6 Hp)^2 build could exhaust the host's
    memory; review of session 9)."""
    from cueing.algorithms.mpc.surge import MAX_HORIZON

    with pytest.raises(ValueError, match="n_prediction_miscue: got 1001"):
        MPCParameters(n_prediction_miscue=MAX_HORIZON + 1, n_control_miscue=40)
    alg = MPCCueing(DT, MPCParameters(freedoms="surge,sway"))
    alg.check_restored()  # the instance as built passes
    crafted = copy.copy(alg)
    params = copy.copy(alg.params)
    object.__setattr__(params, "n_prediction_miscue", 10**6)
    crafted.params = params
    assert dataclasses.asdict(crafted.params)["n_prediction_miscue"] == 10**6
    with pytest.raises(ValueError, match="prediction horizons"):
        crafted.check_restored()
