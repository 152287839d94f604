"""Full laps (cueing.lap): the quasi-steady-state lap against closed-form results of the
point-mass model, the track files, the phase schedule from the track, the Vehicle FMU's
``lap`` source and the lap scenario."""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from test_fmus import Instance

from cueing.frames import STANDARD_GRAVITY as G
from cueing.lap import (
    PROFILE_STEP,
    LapCar,
    Track,
    TrackError,
    TrackSegment,
    braking_switch_distances,
    default_track,
    lap_motion,
    load_track,
    speed_profile,
)
from cueing.phases import PhaseSchedule
from cueing.scenario import ScenarioError, load_scenario

ROOT = Path(__file__).resolve().parent.parent
CAR = LapCar()
KL = 0.5 * CAR.air_density * CAR.downforce_area  # downforce per v^2 [N s^2/m^2]
KD = 0.5 * CAR.air_density * CAR.drag_area


def _apex(radius: float) -> float:
    """Steady cornering: (m v^2 / R)^2 + (KD v^2)^2 = (mu (m g + KL v^2))^2, solved for v
    (u = v^2: sqrt((m/R)^2 + KD^2) u = mu (m g + KL u)); independent of LapCar."""
    m, mu = CAR.mass, CAR.friction_coefficient
    return math.sqrt(mu * m * G / (math.hypot(m / radius, KD) - mu * KL))


def _long_straight_track() -> Track:
    """A 20 km straight and a 20 m hairpin, closed by a second hairpin."""
    return Track(
        "long straight",
        (
            TrackSegment(20000.0),
            TrackSegment(math.pi * 20.0, -1 / 20.0),
            TrackSegment(20000.0),
            TrackSegment(math.pi * 20.0, -1 / 20.0),
        ),
    )


@pytest.fixture(scope="module")
def default_lap():
    return speed_profile(default_track())


def test_constant_radius_circle_runs_at_the_apex_speed() -> None:
    """On a circle the whole lap is at the steady speed where the tyre force (centripetal
    and drag) equals the grip with downforce, and the acceleration is zero."""
    r = 100.0
    prof = speed_profile(Track("circle", (TrackSegment(2 * math.pi * r, 1.0 / r),)))
    np.testing.assert_allclose(prof.speed, _apex(r), rtol=1e-12)
    np.testing.assert_allclose(prof.acceleration, 0.0, atol=1e-9)
    assert prof.lap_time == pytest.approx(2 * math.pi * r / _apex(r), rel=1e-12)


def test_long_straight_reaches_the_power_limited_top_speed() -> None:
    """Top speed where the power equals the drag power, P = KD v^3; while power-limited the
    acceleration of each step is exactly (P/v - KD v^2)/m at its start (explicit step)."""
    prof = speed_profile(_long_straight_track())
    v_top = (CAR.power / KD) ** (1 / 3)
    assert prof.speed.max() == pytest.approx(v_top, rel=2e-3)
    assert prof.speed.max() <= v_top * (1 + 1e-12)
    v = prof.speed[:-1]
    power_limited = (prof.acceleration > 0) & (v > 60.0) & (prof.curvature == 0.0)
    assert power_limited.sum() > 1000
    want = (CAR.power / v - KD * v * v) / CAR.mass
    np.testing.assert_allclose(
        prof.acceleration[power_limited], want[power_limited], rtol=1e-9, atol=1e-9
    )  # atol: at the top speed both are round-off (1e-12)


def test_braking_distance_into_the_hairpin_matches_the_closed_form() -> None:
    """Braking on the straight at the grip limit: d(v^2)/ds = -2 (mu g + c v^2) with
    c = (mu KL + KD)/m, so the distance from v1 to v2 is ln((mu g + c v1^2) /
    (mu g + c v2^2)) / (2c). The QSS step is first order in ds (0.5 m): within 1 m."""
    track = _long_straight_track()
    prof = speed_profile(track)
    mu, m = CAR.friction_coefficient, CAR.mass
    c = (mu * KL + KD) / m
    entry = 20000.0  # start of the first hairpin
    k_entry = round(entry / PROFILE_STEP)
    braking = np.flatnonzero(prof.acceleration[:k_entry] < 0.0)
    k0 = int(braking[0])
    assert np.all(np.diff(braking) == 1)  # one contiguous braking zone
    v1, v2 = prof.speed[k0], prof.speed[k_entry]
    assert v2 == pytest.approx(_apex(20.0), rel=1e-9)
    d = math.log((mu * G + c * v1 * v1) / (mu * G + c * v2 * v2)) / (2 * c)
    assert entry - prof.distance[k0] == pytest.approx(d, abs=1.0)
    # the deceleration of each step is the grip limit plus drag at the step's end speed
    # (the backward pass is explicit from the end); the first step joins the passes
    v = prof.speed[k0 + 2 : k_entry + 1]
    np.testing.assert_allclose(-prof.acceleration[k0 + 1 : k_entry], mu * G + c * v * v, rtol=1e-9)


def test_default_lap_stays_inside_the_friction_circle(default_lap) -> None:
    """Every step: the tyre force the step needs, sqrt((m a + D)^2 + (m v^2 kappa)^2), does
    not exceed mu N (both evaluated at the step's start and end speed, the larger)."""
    p = default_lap
    m, mu = CAR.mass, CAR.friction_coefficient
    worst = 0.0
    for v in (p.speed[:-1], p.speed[1:]):
        tyre = np.hypot(m * p.acceleration + KD * v * v, m * v * v * p.curvature)
        grip = mu * (m * G + KL * v * v)
        worst = max(worst, float(np.max(tyre / grip)))
    assert worst <= 1.0 + 0.02  # 2 %: the change of v over one 0.5 m step
    # and the grip is used: the car is at the limit somewhere (braking and apexes)
    assert worst > 0.99


def test_default_lap_figures(default_lap) -> None:
    """The built-in circuit at the default car: closed heading, periodic flying lap, an F1
    envelope (measured: 83.6 s, 62.6-364.7 km/h, 6.2 g peak QSS braking)."""
    track = default_track()
    p = default_lap
    assert track.heading_change == pytest.approx(-2 * math.pi, abs=1e-12)
    assert p.speed[0] == pytest.approx(p.speed[-1], rel=1e-9)  # flying lap joins itself
    assert 75.0 < p.lap_time < 95.0
    assert p.speed.min() == pytest.approx(_apex(18.0), rel=1e-6)  # the hairpin
    assert 350 / 3.6 < p.speed.max() <= (CAR.power / KD) ** (1 / 3)
    assert -7.0 * G < p.acceleration.min() < -5.0 * G
    assert 0.0 < p.acceleration.max() < 2.5 * G


def test_speed_profile_cache_returns_independent_equal_profiles() -> None:
    """speed_profile keeps its results per process (cueing.lap._PROFILE_CACHE): a repeat is
    the same profile in fresh arrays (mutating one changes no later result), and a changed
    car or track is computed anew, not served from the cache."""
    import cueing.lap as lap

    track = default_track()
    lap._PROFILE_CACHE.clear()
    first = speed_profile(track, CAR)
    assert len(lap._PROFILE_CACHE) == 1
    first.speed[:] = 0.0
    again = speed_profile(track, CAR)
    assert len(lap._PROFILE_CACHE) == 1 and again.speed.min() > 0.0
    lap._PROFILE_CACHE.clear()
    fresh = speed_profile(track, CAR)
    for f in ("distance", "speed", "time", "acceleration", "curvature"):
        np.testing.assert_array_equal(getattr(again, f), getattr(fresh, f))
    heavier = speed_profile(track, LapCar(mass=CAR.mass + 50.0))
    assert heavier.lap_time > fresh.lap_time and len(lap._PROFILE_CACHE) == 2
    i = next(k for k, seg in enumerate(track.segments) if seg.curvature != 0.0)
    seg = track.segments[i]
    bent = TrackSegment(seg.length, 1.1 * seg.curvature)  # same name, a tighter corner
    tighter = Track(track.name, (*track.segments[:i], bent, *track.segments[i + 1 :]))
    assert speed_profile(tighter, CAR).lap_time != fresh.lap_time
    for i in range(2 * lap._PROFILE_CACHE_SIZE):  # bounded
        speed_profile(track, LapCar(mass=700.0 + i))
    assert len(lap._PROFILE_CACHE) == lap._PROFILE_CACHE_SIZE


def test_lap_motion_signals_are_consistent() -> None:
    """Two laps at 1 kHz: lap distance restarts once, speed integrates to twice the lap
    length, f_y = v r (lateral acceleration = speed x yaw rate), f_z = g, the smoothed f_x
    is the derivative of the smoothed speed, and the smoothing keeps the peaks within 10 %
    of the QSS ones (it only removes the steps)."""
    track = default_track()
    m = lap_motion(track, laps=2)
    prof = speed_profile(track)
    assert np.count_nonzero(np.diff(m.lap_distance) < -0.5 * track.length) == 1
    assert np.trapezoid(m.speed, m.time) == pytest.approx(2 * track.length, rel=1e-3)
    assert m.time[-1] == pytest.approx(2 * prof.lap_time, abs=1e-3)
    f, w = m.specific_force, m.angular_velocity
    np.testing.assert_allclose(f[:, 1], m.speed * w[:, 2], rtol=1e-12)
    np.testing.assert_allclose(m.specific_force[:, 2], G)
    np.testing.assert_allclose(m.angular_velocity[:, :2], 0.0)
    dv = np.gradient(m.speed, m.time)
    np.testing.assert_allclose(m.specific_force[1:-1, 0], dv[1:-1], atol=1e-6)
    assert m.specific_force[:, 0].min() > 1.1 * prof.acceleration.min()
    assert m.specific_force[:, 0].min() < 0.9 * prof.acceleration.min()
    # the second lap repeats the first
    n = m.time.size // 2
    np.testing.assert_allclose(m.speed[n : 2 * n - 10], m.speed[: n - 10], atol=0.05)


def test_track_file_and_its_errors(tmp_path: Path) -> None:
    good = tmp_path / "t.toml"
    good.write_text(
        'name = "oval"\n[[segment]]\nlength = 500.0\n'
        '[[segment]]\nradius = 50.0\nangle = 180\nturn = "left"\n'
        "[[segment]]\nlength = 500.0\n"
        '[[segment]]\nradius = 50.0\nangle = 180.0\nturn = "left"\n'
    )
    t = load_track(good)
    assert t.name == "oval" and len(t.segments) == 4
    assert t.length == pytest.approx(1000 + 100 * math.pi)
    assert t.heading_change == pytest.approx(2 * math.pi)
    cases = {
        '[[segment]]\nlength = -5.0\n': r"segment 1: length: got -5\.0",
        '[[segment]]\nlength = 5.0\n[[segment]]\nradius = 5\nangle = 9\nturn = "up"\n':
            r"segment 2: turn: got 'up'",
        '[[segment]]\nradius = 5.0\nangle = 90\n': r"segment 1: keys \['angle', 'radius'\]",
        '[[segment]]\nradius = 0\nangle = 90\nturn = "left"\n': r"segment 1: radius: got 0",
        'title = "x"\n': r"unknown key\(s\) \['title'\]",
        "": r"no \[\[segment\]\] tables",
    }  # fmt: skip
    for text, message in cases.items():
        bad = tmp_path / "bad.toml"
        bad.write_text(text)
        with pytest.raises(TrackError, match=message) as err:
            load_track(bad)
        assert str(bad) in str(err.value)
    with pytest.raises(TrackError, match="cannot read"):
        load_track(tmp_path / "missing.toml")


def test_lap_car_validation() -> None:
    with pytest.raises(ValueError, match=r"^power: got -1\.0"):
        LapCar(power=-1.0)
    with pytest.raises(ValueError, match=r"^drag_area: got nan"):
        LapCar(drag_area=math.nan)
    assert LapCar().mass == 850.0  # the braking manoeuvre's car
    with pytest.raises(ValueError, match="laps: got 0"):
        lap_motion(laps=0)


def test_rear_wheel_drive_traction_is_the_driven_axles_grip() -> None:
    """Out of a hairpin onto a straight, a rear-wheel-drive car (driven_load_fraction r,
    cg_height_ratio h/L) accelerates at the driven axle's grip: F = mu_e (r N + (h/L)(F -
    D)) solved for F, mu_e the grip per unit load (independent closed form per step, to
    1e-9); every wheel driven (r = 1) is the old car, bit for bit; bad values are named."""
    from cueing.lap import F1_2024, Track, TrackSegment

    hairpin = TrackSegment(15.0 * math.pi, 1 / 15.0)
    track = Track("hairpins", (TrackSegment(800.0), hairpin, TrackSegment(800.0), hairpin))
    car = F1_2024
    prof = speed_profile(track, car)
    kl = 0.5 * car.air_density * car.downforce_area
    kd = 0.5 * car.air_density * car.drag_area
    n0 = car.mass * 9.80665
    start = int(np.searchsorted(prof.distance, 15.0 * math.pi + 1.0))
    checked = 0
    for i in range(start, start + 200):
        v2 = prof.speed[i] ** 2
        if car.power / math.sqrt(v2) < car.friction_coefficient * n0 or prof.acceleration[i] <= 0:
            continue  # power-limited or not accelerating
        load = n0 + kl * v2
        mu_e = car.friction_coefficient * (load / n0) ** -car.load_sensitivity
        hl, r = car.cg_height_ratio, car.driven_load_fraction
        force = mu_e * (r * load - hl * kd * v2) / (1 - mu_e * hl)
        assert prof.acceleration[i] == pytest.approx((force - kd * v2) / car.mass, rel=1e-9)
        checked += 1
    assert checked >= 10  # until the power limit takes over (~8 m)
    assert 1.5 < prof.acceleration.max() / 9.80665 < 2.0  # 2.3 g when all wheels drive
    awd = dataclasses.replace(car, driven_load_fraction=1.0, cg_height_ratio=0.0)
    assert speed_profile(track, awd).acceleration.max() / 9.80665 > 2.2
    old = speed_profile(default_track(), LapCar())
    assert LapCar().driven_load_fraction == 1.0 and old.lap_time == pytest.approx(83.6, abs=0.05)
    with pytest.raises(ValueError, match=r"^driven_load_fraction: got 1\.5"):
        LapCar(driven_load_fraction=1.5)
    with pytest.raises(ValueError, match=r"^cg_height_ratio: got -0\.1"):
        LapCar(cg_height_ratio=-0.1)


def test_braking_switch_distances_from_the_track() -> None:
    """The schedule from the track (paper, section 6): one (miscue, onset) pair per braking
    zone longer than the onset duration, the miscue switch 0.25 s into the zone, the
    return at its end; a valid ``distance`` schedule."""
    track = default_track()
    m = lap_motion(track)
    d = braking_switch_distances(m, track.length)
    assert len(d) % 2 == 0 and len(d) >= 10
    assert all(a < b for a, b in itertools.pairwise(d))
    assert d[0] >= 0.0 and d[-1] < track.length
    for start, end in zip(d[::2], d[1::2], strict=True):
        k0, k1 = np.searchsorted(m.lap_distance, [start, end])
        assert np.all(m.specific_force[k0:k1, 0] < -5.0)  # inside a braking zone
        assert m.specific_force[k1 + 5, 0] >= -5.0  # it ends there
        t_in = m.time[k0] - m.time[np.flatnonzero(m.specific_force[:k0, 0] >= -5.0)[-1]]
        assert t_in == pytest.approx(0.25, abs=2e-3)
    PhaseSchedule(rule="distance", switch_distances=d)  # accepted as a schedule


def test_vehicle_fmu_lap_source_equals_the_library(fmus: dict[str, Path], tmp_path: Path) -> None:
    track_file = tmp_path / "oval.toml"
    track_file.write_text(
        "[[segment]]\nlength = 300.0\n[[segment]]\nradius = 40.0\nangle = 180\nturn = 'left'\n"
        "[[segment]]\nlength = 300.0\n[[segment]]\nradius = 40.0\nangle = 180\nturn = 'left'\n"
    )
    car = LapCar(power=500e3)
    want = lap_motion(load_track(track_file), car, laps=2)
    inst = Instance(fmus["Vehicle"], "lap")
    try:
        inst.set_named({"source": "lap", "lap.track_file": str(track_file), "lap.count": 2,
                        "lap.power": 500e3})  # fmt: skip
        inst.init()
        names = ["car.specific_force.x", "car.specific_force.y", "car.angular_velocity.z",
                 "car.lap_distance", "car.speed"]  # fmt: skip
        got = []
        for k in range(3000):
            if k > 0:
                inst.fmu.doStep((k - 1) * 1e-3, 1e-3)
            got.append(inst.get(*names))
    finally:
        inst.free()
    got_a = np.array(got)
    ref = np.column_stack(
        (want.specific_force[:3000, :2], want.angular_velocity[:3000, 2],
         want.lap_distance[:3000], want.speed[:3000])
    )  # fmt: skip
    np.testing.assert_allclose(got_a, ref, rtol=0, atol=1e-9)


def test_lap_scenario_loads_and_names_bad_keys(tmp_path: Path) -> None:
    s = load_scenario(ROOT / "scenarios" / "lap.toml")
    track, car, count = s.lap_setup()
    assert track.name == "Cueing Park" and count == 1 and car == LapCar()
    bad = tmp_path / "bad.toml"
    bad.write_text("[scenario]\nname='x'\n[vehicle]\nsource='lap'\nlap.power=-3.0\n")
    with pytest.raises(ScenarioError, match=r"\[vehicle\] lap\.power: power: got -3\.0"):
        load_scenario(bad)
    bad.write_text("[scenario]\nname='x'\n[vehicle]\nsource='lap'\nlap.track_file='no.toml'\n")
    with pytest.raises(ScenarioError, match=r"\[vehicle\] lap\.track_file: file .*no\.toml"):
        load_scenario(bad)
    bad.write_text("[scenario]\nname='x'\n[vehicle]\nsource='lap'\nlap.count=0\n")
    with pytest.raises(ScenarioError, match=r"\[vehicle\] lap\.count: got 0"):
        load_scenario(bad)


def test_short_lap_scenario_through_the_chain(fmu_dir: Path, tmp_path: Path) -> None:
    """`cueing run` of a lap scenario on a small oval (one lap, 13 s): the default stop
    time is the lap's duration, sway and yaw are cued, the demand stays inside the leg
    limits."""
    from cueing.runner import run_scenario

    (tmp_path / "oval.toml").write_text(
        "[[segment]]\nlength = 100.0\n[[segment]]\nradius = 35.0\nangle = 180\nturn = 'left'\n"
        "[[segment]]\nlength = 100.0\n[[segment]]\nradius = 35.0\nangle = 180\nturn = 'left'\n"
    )
    scn = tmp_path / "oval_lap.toml"
    scn.write_text(
        "[scenario]\nname='oval'\n[vehicle]\nsource='lap'\nlap.count=1\n"
        "lap.track_file='oval.toml'\n[cueing]\nalgorithm='classical'\n"
    )
    s = load_scenario(scn)
    track, car, count = s.lap_setup()
    t_laps = count * speed_profile(track, car).lap_time
    run = run_scenario(s, tmp_path / "out", fmu_dir=fmu_dir, progress=False, plot=False)
    r = run.result
    assert r["time"][-1] == pytest.approx(t_laps, abs=1e-3)
    assert np.abs(r["car.specific_force.y"]).max() > 1.5 * G  # the corners' lateral load
    assert np.abs(r["demand.pose.sway"]).max() > 0.01 and np.abs(r["demand.pose.yaw"]).max() > 0
    assert run.metrics["n_limit_violations"] == 0
    assert run.metrics["faults"]["fmi_discards"] == []


def test_cueing_lap_command_writes_the_figure_schedule_and_telemetry(
    tmp_path: Path, capsys
) -> None:
    """`cueing lap`: the lap figure, the track schedule printed as a ready
    ``phase.switch_distances`` value (equal to braking_switch_distances), and the lap as a
    telemetry CSV that the telemetry reader accepts and that replays the same motion."""
    from cueing.cli import main
    from cueing.vehicle import load_telemetry_csv

    code = main(["lap", str(ROOT / "scenarios" / "lap.toml"), "--out", str(tmp_path), "--csv"])
    out = capsys.readouterr().out
    assert code == 0
    assert (tmp_path / "lap.png").stat().st_size > 20_000
    m = lap_motion()
    want = braking_switch_distances(m, default_track().length)
    line = next(x for x in out.splitlines() if "phase.switch_distances" in x)
    printed = tuple(float(v) for v in line.split('"')[1].split(","))
    np.testing.assert_allclose(printed, want, atol=0.051)  # printed to 0.1 m
    back = load_telemetry_csv(tmp_path / "lap_telemetry.csv")
    np.testing.assert_allclose(back.specific_force, m.specific_force, rtol=0, atol=1e-9)
    np.testing.assert_allclose(back.lap_distance, m.lap_distance, rtol=0, atol=1e-6)
    # a scenario of another source is refused, naming the key
    code = main(["lap", str(ROOT / "scenarios" / "braking.toml"), "--out", str(tmp_path)])
    assert code == 2
    assert "[vehicle] source: got 'braking', expected 'lap'" in capsys.readouterr().err


def test_switched_mpc_over_a_lap_with_the_track_schedule() -> None:
    """The switched MPC (acceleration miscue cost) over a full lap of the built-in track,
    its phases scheduled from the track (``distance`` rule, 8 braking zones): 16 switches,
    no solver failure and no leg limit exceeded, with no safety layer behind it. The return
    to the onset phase at a zone's end (moving at -0.42 m/s) used to give an onset plan
    linearised about the miscue plan whose -5.8 m/s^2 grew the velocity-product term past
    the actuator's limit (42 samples, 3.61 m/s^2 on a 3.06 m/s^2 leg); the MPC's
    end-of-sample check (``MPCCueing.sample_limited``) cuts it now."""
    from cueing.algorithms.mpc import MPCCueing, MPCParameters, prepositioned_pose
    from cueing.hexapod import default_hexapod
    from cueing.phases import PhaseSwitcher, run_phased

    hx = default_hexapod()
    track = default_track()
    m = lap_motion(track)
    schedule = braking_switch_distances(m, track.length)
    p = MPCParameters(
        n_prediction=10, n_control=10, n_prediction_miscue=25, n_control_miscue=25,
        miscue_cost="acceleration", n_move_block=1,  # the paper's (unblocked) problem
    )  # fmt: skip
    alg = MPCCueing(1e-3, p, initial_pose=prepositioned_pose(hx), hexapod=hx)
    sw = PhaseSwitcher(PhaseSchedule(rule="distance", switch_distances=schedule), hx)
    pose, vel, acc, phase = run_phased(
        alg, sw, m.time, m.specific_force, m.angular_velocity, m.lap_distance
    )
    assert len(sw.switches) == len(schedule) == 16
    assert alg.solver_failures == 0 and alg.sample_limited >= 1
    legs = hx.leg_lengths(pose)
    assert (
        hx.violations(legs, hx.leg_velocities(pose, vel), hx.leg_accelerations(pose, vel, acc))
        == []
    )
    # the miscue phases are the braking zones' ends, 12 % of the lap
    assert 0.08 < float(np.mean(phase == 1)) < 0.16


def test_lap_errors_name_the_field() -> None:
    """A smoothing cut-off at or above the Nyquist frequency of dt, and a car whose speed
    nothing limits (no corner, no drag), are named errors, not solver failures."""
    with pytest.raises(ValueError, match=r"^smoothing_frequency: got 600\.0 Hz.*500 Hz"):
        lap_motion(car=LapCar(smoothing_frequency=600.0), dt=1e-3)
    straight = Track("drag strip", (TrackSegment(1000.0),))
    with pytest.raises(ValueError, match=r"^track 'drag strip': the car's speed is unbounded"):
        speed_profile(straight, LapCar(drag_area=0.0))


def test_braking_zone_across_the_start_line() -> None:
    """The built-in track started 50 m before its hairpin (inside the braking zone): the
    zone's part before the line (the lap's end) gives its miscue switch and no return (the
    distance rule returns to onset at each lap), its part after the line no switch; the
    other zones are those of the built-in track, shifted by the new start."""
    base = default_track().segments
    first = TrackSegment(base[0].length - 50.0)
    rotated = Track("rotated", (TrackSegment(50.0), *base[1:], first))
    m = lap_motion(rotated)
    assert m.specific_force[0, 0] < -5.0  # the lap starts braking
    d = braking_switch_distances(m, rotated.length)
    assert len(d) % 2 == 1  # the last zone's return is the lap restart
    k = int(np.searchsorted(m.lap_distance[: len(m.time) - 1], d[-1]))
    assert m.specific_force[k:-1, 0].max() < -5.0  # braking from the switch to the line
    ref = braking_switch_distances(lap_motion(), default_track().length)
    np.testing.assert_allclose(
        np.array(d[:-1]), np.array(ref[2:]) + 50.0 - base[0].length, atol=0.5
    )
    PhaseSchedule(rule="distance", switch_distances=d)


def test_vehicle_fmu_names_a_bad_lap_parameter(fmus: dict[str, Path]) -> None:
    from fmpy.fmi1 import FMICallException

    inst = Instance(fmus["Vehicle"], "badlap")
    try:
        inst.set_named({"source": "lap", "lap.smoothing_frequency": 600.0})
        inst.fmu.enterInitializationMode()
        with pytest.raises(FMICallException) as err:
            inst.fmu.exitInitializationMode()
        assert err.value.status == 3  # fmi2Error (the shim's mapping of a ParameterError)
        logged = " ".join(m for s, m in inst.messages if s >= 3)
        assert "parameter lap.smoothing_frequency: got 600.0 Hz" in logged
    finally:
        inst.free()
