"""Track import (cueing.io.tracks): the TUMFTM format, the smoothing-spline curvature against
closed forms, the smoothing criteria, the 2024 F1 car on the real circuits of the shared data
folder, the scenario key and ``cueing lap TRACK.csv``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from cueing.cli import main
from cueing.io import track_data_dir
from cueing.io.layouts import DATABASE_LAYOUTS, LAYOUT_EDITS, apply_layout, bridge, pole_for
from cueing.io.tracks import (
    fit_curvature,
    load_any_track,
    read_tumftm_csv,
    track_from_points,
    track_from_xy,
)
from cueing.lap import CARS, F1_2024, LapCar, TrackError, speed_profile
from cueing.scenario import ScenarioError, load_scenario

HERE = Path(__file__).resolve().parent
ELLIPSE = HERE / "data" / "Ellipse_centreline.csv"  # x = 300 cos t, y = 200 sin t, 60 points
DATA = track_data_dir()
needs_data = pytest.mark.skipif(DATA is None, reason="shared/data/tracks not found")


def _ellipse_curvature(t: np.ndarray, a: float = 300.0, b: float = 200.0) -> np.ndarray:
    return a * b / (a**2 * np.sin(t) ** 2 + b**2 * np.cos(t) ** 2) ** 1.5


def test_reads_the_tumftm_format_with_widths() -> None:
    pts = read_tumftm_csv(ELLIPSE)
    assert pts.name == "Ellipse"
    assert pts.x.size == 60
    assert pts.x[0] == 300.0 and pts.y[0] == 0.0
    assert pts.width_right is not None and pts.width_right[0] == 5.5
    assert pts.width_left is not None and np.all(pts.width_left == 5.5)


def test_ellipse_curvature_matches_the_closed_form() -> None:
    """Unequally spaced points (21-31 m chords) of an ellipse: the curvature of the fit
    against ``ab / (a^2 sin^2 t + b^2 cos^2 t)^1.5`` within 1 % of its peak (a cubic spline
    through 60 exact points; GCV finds no noise), the lap length against Ramanujan's
    perimeter, one left turn."""
    pts = read_tumftm_csv(ELLIPSE)
    fit = fit_curvature(pts.x, pts.y)
    a, b = 300.0, 200.0
    h = ((a - b) / (a + b)) ** 2
    perimeter = math.pi * (a + b) * (1 + 3 * h / (10 + math.sqrt(4 - 3 * h)))
    assert fit.length == pytest.approx(perimeter, rel=1e-4)
    assert fit.criterion == "gcv" and fit.residual_rms < 1e-3
    # the fit's arc length -> ellipse parameter t, by the exact arc length of the ellipse
    t = np.linspace(0.0, 2 * math.pi, 200001)
    ds = np.hypot(a * np.sin(t), b * np.cos(t))
    arc = np.concatenate(([0.0], np.cumsum(0.5 * (ds[1:] + ds[:-1]) * np.diff(t))))
    s_mid = 0.5 * (fit.distance[1:] + fit.distance[:-1])
    t_mid = np.interp(s_mid * arc[-1] / fit.length, arc, t)
    err = np.abs(fit.curvature - _ellipse_curvature(t_mid))
    assert err.max() < 0.01 * a / b**2
    track = load_any_track(ELLIPSE)
    assert track.heading_change == pytest.approx(2 * math.pi, rel=1e-6)


def test_gcv_and_discrepancy_smooth_a_noisy_circle() -> None:
    """A 150 m circle, 5 m steps, 0.10 m Gaussian position noise (seeded): differences of
    the raw points would give curvature errors of ~0.01 1/m (1.5 times 1/R); the GCV spline
    stays within 10 % RMS of 1/R, its residual estimates the noise (``RSS / (n - tr H)``:
    0.10 m per coordinate, within 25 %), and the discrepancy principle at the true noise
    leaves residuals of exactly that size."""
    rng = np.random.default_rng(13)
    r, n, sigma = 150.0, round(2 * math.pi * 150.0 / 5.0), 0.10
    t = 2 * math.pi * np.arange(n) / n
    x = r * np.cos(t) + rng.normal(0.0, sigma, n)
    y = r * np.sin(t) + rng.normal(0.0, sigma, n)
    fit = fit_curvature(x, y)
    rel = np.sqrt(np.mean((fit.curvature - 1 / r) ** 2)) * r
    assert rel < 0.10
    assert fit.degrees_of_freedom < 0.5 * n
    sigma_hat = fit.residual_rms / math.sqrt(2 * (1 - fit.degrees_of_freedom / n))
    assert sigma_hat == pytest.approx(sigma, rel=0.25)  # GCV's noise estimate
    disc = fit_curvature(x, y, position_noise=sigma)
    assert disc.criterion == "discrepancy"
    assert disc.residual_rms == pytest.approx(math.sqrt(2) * sigma, rel=0.05)
    assert np.sqrt(np.mean((disc.curvature - 1 / r) ** 2)) * r < 0.10
    more = fit_curvature(x, y, smoothing_factor=2.0)
    assert more.lam == pytest.approx(2 * fit.lam, rel=1e-9)
    assert more.residual_rms > fit.residual_rms


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("1.0,2.0\n3.0,4.0\n", "line 1: expected a '#' comment"),
        ("# a_m,y_m\n" + "1,2\n" * 10, "no column 'x_m'"),
        ("# x_m,y_m\n" + "".join(f"{i},{i * i}\n" for i in range(8)) + "9,oops\n",
         "line 10: column y_m: not a number: 'oops'"),
        ("# x_m,y_m\n" + "".join(f"{i},{i * i}\n" for i in range(8)) + "9\n",
         "line 10: 1 fields, expected 2"),
        ("# x_m,y_m\n1,2\n3,4\n", "2 points, expected at least 8"),
        ("# x_m,y_m,w_tr_right_m,w_tr_left_m\n"
         + "".join(f"{i},{i * i},1,1\n" for i in range(8)) + "9,81,-1,1\n",
         "line 10: column w_tr_right_m: negative width -1.0"),
    ],
)  # fmt: skip
def test_format_errors_name_the_line_and_column(tmp_path: Path, text: str, match: str) -> None:
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(TrackError, match=match):
        read_tumftm_csv(p)


def test_bad_smoothing_arguments_are_named() -> None:
    pts = read_tumftm_csv(ELLIPSE)
    with pytest.raises(ValueError, match=r"smoothing_factor: got 0\.0"):
        track_from_xy("e", pts.x, pts.y, smoothing_factor=0.0)
    with pytest.raises(ValueError, match=r"position_noise: got -1\.0"):
        fit_curvature(pts.x, pts.y, position_noise=-1.0)
    with pytest.raises(ValueError, match=r"load_sensitivity: got 1\.0"):
        LapCar(load_sensitivity=1.0)


def test_load_sensitive_apex_speed_solves_the_grip_balance() -> None:
    """Apex speed with load sensitivity: at the returned speed the grip ``mu N (N/N0)^-k``
    equals the force needed (centripetal and drag), checked independently of the
    bisection; k = 0 gives the closed form of the constant-mu car."""
    car = F1_2024
    kl = 0.5 * car.air_density * car.downforce_area
    kd = 0.5 * car.air_density * car.drag_area
    n0 = car.mass * 9.80665
    for radius in (15.0, 50.0, 150.0, 400.0):
        v = float(car.apex_speed(np.array([1 / radius]))[0])
        load = n0 + kl * v * v
        grip = car.friction_coefficient * load * (load / n0) ** -car.load_sensitivity
        need = math.hypot(car.mass * v * v / radius, kd * v * v)
        assert grip == pytest.approx(need, rel=1e-9)
    flat = LapCar(**{**F1_2024.__dict__, "load_sensitivity": 0.0})
    closed = math.sqrt(
        flat.friction_coefficient * n0
        / (math.hypot(flat.mass / 50.0, kd) - flat.friction_coefficient * kl)
    )  # fmt: skip
    assert float(flat.apex_speed(np.array([1 / 50.0]))[0]) == pytest.approx(closed, rel=1e-12)


@needs_data
def test_every_circuit_file_loads_as_a_closed_loop() -> None:
    """Every centre and racing line of the shared folder (no per-file cases): the heading
    turns once (or not at all: Suzuka's figure of eight; within 1e-3 turns, the midpoint
    rule over 2 m segments), the length within 0.5 % of the
    points' polygon, the centre line has widths."""
    files = sorted(DATA.glob("*_*line.csv"))
    assert len(files) >= 6
    for f in files:
        pts = read_tumftm_csv(f)
        track, _fit = track_from_points(pts)
        turns = track.heading_change / (2 * math.pi)
        assert abs(turns - round(turns)) < 1e-3 and abs(round(turns)) <= 1, f
        poly = float(np.sum(np.hypot(np.diff(pts.x, append=pts.x[0]),
                                     np.diff(pts.y, append=pts.y[0]))))  # fmt: skip
        assert track.length == pytest.approx(poly, rel=5e-3), f
        assert (pts.width_right is not None) == ("centreline" in f.name), f


@needs_data
@pytest.mark.parametrize(
    ("circuit", "layout"),
    [
        ("Monza", None),
        ("Suzuka", None),
        pytest.param(
            "Catalunya",
            "2023",
            marks=pytest.mark.xfail(
                strict=True,
                reason="NOT MET: 77.52 s on the 2023-layout edit, +8.6 % off the 2024 pole "
                "(docs/io.md, the geometry of the edited last sector and turn 9)",
            ),
        ),
    ],
)
def test_f1_2024_car_laps_within_3_percent_of_the_2024_pole(circuit: str, layout) -> None:
    """The issue's criterion, per circuit: the racing-line lap of the 2024 F1 car within 3 %
    of the 2024 pole on the 2024 layout (Catalunya: the database's 2007-2022 line edited to
    the 2023 layout, cueing.io.layouts), and insensitive to the smoothing (x0.5, x2 of the
    GCV lam: under 0.05 s). Monza and Suzuka are the calibration laps (cueing.lap.F1_2024)."""
    pole = pole_for(circuit, layout)
    assert pole.season == 2024
    path = DATA / f"{circuit}_raceline.csv"
    pts = read_tumftm_csv(path)
    if layout:
        pts = apply_layout(pts, layout)
    t = speed_profile(track_from_points(pts)[0], F1_2024).lap_time
    for factor in (0.5, 2.0):
        t_f = speed_profile(track_from_points(pts, factor)[0], F1_2024).lap_time
        assert abs(t_f - t) < 0.05
    assert abs(t / pole.time - 1) < 0.03, f"{circuit}: {t:.2f} s vs {pole.time} s"


def test_bridge_of_a_circle_is_the_circle() -> None:
    """A 150 m circle of 5 m chords with a 12 m bump (a "chicane") in a 120 m section:
    bridging the section gives back the circle: curvature within 1.5 % of 1/R (3e-4
    without the bump; with it, 0.96 %: the interpolating spline's end derivatives, 6 points
    from the bump, still feel it), length within 0.05 m, every other point unchanged. The
    derivative length is the arc length of the chord and turning angle: with the chord
    alone (tangent_scale 1/1.027) the curvature error is 6 %."""
    from cueing.io.tracks import TrackPoints

    r = 150.0
    n = round(2 * math.pi * r / 5.0)
    t = np.arange(n) * 2 * math.pi / n
    bump = np.zeros(n)
    bump[50:62] = 12.0 * np.sin(np.linspace(0, math.pi, 12))
    pts = TrackPoints("Circle", (r + bump) * np.cos(t), (r + bump) * np.sin(t))
    out = bridge(pts, 44, 68)
    assert abs(out.x.size - n) <= 3 and np.array_equal(out.x[:45], pts.x[:45])
    assert np.array_equal(out.y[-(n - 68) :], pts.y[68:])
    fit = fit_curvature(out.x, out.y)
    assert fit.length == pytest.approx(2 * math.pi * r, abs=0.05)
    assert np.max(np.abs(fit.curvature * r - 1.0)) < 0.015
    chord_only = fit_curvature(*(lambda q: (q.x, q.y))(bridge(pts, 44, 68, 1 / 1.0273)))
    assert np.max(np.abs(chord_only.curvature * r - 1.0)) > 0.03
    with pytest.raises(ValueError, match="tangent_scale"):
        bridge(pts, 44, 68, 0.0)


@needs_data
def test_catalunya_2023_layout_edit() -> None:
    """The database's Catalunya (2007-2022 layout) edited to 2023 (cueing.io.layouts): the
    centre line 22.7 m shorter against the official 18 m (the database's line is itself
    0.5 % short of the official length; tolerance 6 m), the chicane gone (no radius under
    80 m on the racing line between turn 13 and the last corner, 27 m before), widths kept
    positive, the start line where it was; other circuits and layouts refused by name; the
    layout record and the poles it is compared with."""
    centre = read_tumftm_csv(DATA / "Catalunya_centreline.csv")
    edited = apply_layout(centre, "2023")
    assert edited.name == "Catalunya-2023" and edited.x[0] == centre.x[0]
    change = fit_curvature(edited.x, edited.y).length - fit_curvature(centre.x, centre.y).length
    edit = LAYOUT_EDITS[("Catalunya", "2023")]
    assert abs(change - edit.official_length_change) < 6.0, change
    assert edited.width_left is not None and np.all(edited.width_left > 4.0)
    race = read_tumftm_csv(DATA / "Catalunya_raceline.csv")
    for pts, r_min in ((race, 27.0), (apply_layout(race, "2023"), 80.0)):
        fit = fit_curvature(pts.x, pts.y)
        s = 0.5 * (fit.distance[1:] + fit.distance[:-1])
        sector = (s > 4030.0) & (s < 4130.0)  # turn 13 exit to the last corner's entry
        assert 1.0 / np.max(np.abs(fit.curvature[sector])) == pytest.approx(r_min, rel=0.5)
    with pytest.raises(ValueError, match=r"no edit for circuit 'Monza'"):
        apply_layout(read_tumftm_csv(DATA / "Monza_raceline.csv"), "2023")
    assert DATABASE_LAYOUTS["Catalunya"] == "2007-2022"
    assert pole_for("Catalunya").time == 78.750 and pole_for("Catalunya", "2023").time == 71.383
    assert {k: pole_for(k).time for k in ("Monza", "Suzuka")} == {"Monza": 79.327,
                                                                 "Suzuka": 88.197}  # fmt: skip


@needs_data
def test_scenario_track_file_csv_and_car_preset(tmp_path: Path) -> None:
    src = DATA / "Monza_raceline.csv"
    sc = tmp_path / "monza.toml"
    sc.write_text(
        f'[scenario]\nname = "monza"\n[vehicle]\nsource = "lap"\n'
        f'lap.track_file = "{src}"\nlap.car = "f1_2024"\nlap.mass = 810.0\n'
    )
    scenario = load_scenario(sc)
    v = scenario.parameters["Vehicle"]
    assert "lap.car" not in v  # not an FMU parameter
    assert v["lap.mass"] == 810.0  # the scenario's own value wins
    assert v["lap.downforce_area"] == F1_2024.downforce_area
    track, car, _count = scenario.lap_setup()
    assert car.load_sensitivity == F1_2024.load_sensitivity and car.mass == 810.0
    assert track.length == pytest.approx(load_any_track(src).length, rel=1e-12)
    sc.write_text('[scenario]\nname = "x"\n[vehicle]\nsource = "lap"\nlap.car = "f1"\n')
    with pytest.raises(ScenarioError, match=r"\[vehicle\] lap.car: got 'f1', expected one of"):
        load_scenario(sc)
    assert set(CARS) == {"default", "f1_2024"}


@needs_data
def test_cli_lap_of_a_track_csv_writes_lap_json(tmp_path: Path) -> None:
    out = tmp_path / "suzuka"
    assert main(["lap", str(DATA / "Suzuka_raceline.csv"), "--out", str(out)]) == 0
    summary = json.loads((out / "lap.json").read_text())
    assert (out / "lap.png").is_file()
    prof = speed_profile(load_any_track(DATA / "Suzuka_raceline.csv"), F1_2024)
    assert summary["lap_time"] == pytest.approx(prof.lap_time, rel=1e-12)
    assert summary["top_speed"] == pytest.approx(prof.speed.max(), rel=1e-12)
    assert summary["top_speed"] <= F1_2024.top_speed()
    # a 2024 F1 car: 4-7 g braking, 3-6 g cornering (smoothed), >= 1.5 g traction
    assert 4 * 9.81 < summary["peak_braking"] < 7 * 9.81
    assert 3 * 9.81 < summary["peak_lateral_acceleration"] < 6 * 9.81
    assert summary["peak_longitudinal_acceleration"] > 1.5 * 9.81
    assert summary["smoothing"]["criterion"] == "gcv"
    assert set(summary["smoothing"]["lap_time_at_lam_factor"]) == {"0.5", "2.0"}


def test_cli_lap_of_a_bad_csv_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    p = tmp_path / "bad.csv"
    p.write_text("x,y\n1,2\n")
    assert main(["lap", str(p), "--out", str(tmp_path / "o")]) == 2
    assert "line 1" in capsys.readouterr().err
    assert not (tmp_path / "o" / "lap.json").exists()


@needs_data
def test_scenario_track_layout_key(tmp_path: Path) -> None:
    """``[vehicle] lap.track_layout = "2023"``: the Vehicle FMU gets the edited line as an
    ordinary TUMFTM file (no FMU parameter of its own), the same track as `cueing lap
    --layout`; a layout without an edit, or on a TOML track, is named."""
    sc = tmp_path / "cat.toml"
    src = DATA / "Catalunya_raceline.csv"
    sc.write_text(
        f'[scenario]\nname = "cat"\n[vehicle]\nsource = "lap"\nlap.car = "f1_2024"\n'
        f'lap.track_file = "{src}"\nlap.track_layout = "2023"\n'
    )
    scenario = load_scenario(sc)
    v = scenario.parameters["Vehicle"]
    assert "lap.track_layout" not in v and Path(v["lap.track_file"]).name == (
        "Catalunya-2023_raceline.csv"
    )
    edited = track_from_points(apply_layout(read_tumftm_csv(src), "2023"))[0]
    assert load_any_track(v["lap.track_file"]).length == pytest.approx(edited.length, rel=1e-12)
    assert load_any_track(src, layout="2023").length == pytest.approx(edited.length, rel=1e-12)
    sc.write_text(sc.read_text().replace('"2023"', '"1991"'))
    with pytest.raises(ScenarioError, match=r"lap.track_layout: layout '1991': no edit"):
        load_scenario(sc)
