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

#: 2024 Formula 1 qualifying pole laps [s] (shared/data/tracks/README.md).
POLES_2024 = {"Monza": 79.327, "Catalunya": 71.383, "Suzuka": 88.197}
#: 2022 Spanish GP pole (C. Leclerc, 1:18.750), the last on the layout with the turn-14/15
#: chicane, which the database's Catalunya (2021) still has; removed for 2023.
CATALUNYA_CHICANE_POLE = 78.750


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
@pytest.mark.parametrize("circuit", ["Monza", "Suzuka"])
def test_f1_2024_car_laps_within_3_percent_of_the_2024_pole(circuit: str) -> None:
    """The racing-line lap of the 2024 F1 car within 3 % of the 2024 pole (a calibration on
    these two laps, cueing.lap.F1_2024), and insensitive to the smoothing (x0.5, x2 of the
    GCV lam: under 0.05 s)."""
    pts = read_tumftm_csv(DATA / f"{circuit}_raceline.csv")
    t = speed_profile(track_from_points(pts)[0], F1_2024).lap_time
    assert abs(t / POLES_2024[circuit] - 1) < 0.03
    for factor in (0.5, 2.0):
        t_f = speed_profile(track_from_points(pts, factor)[0], F1_2024).lap_time
        assert abs(t_f - t) < 0.05


@needs_data
def test_f1_2024_car_on_catalunya_is_within_3_percent_of_its_layouts_pole() -> None:
    """The database's Catalunya has the turn-14/15 chicane (removed in 2023): within 3 % of
    the 2022 pole on that layout, and (honestly) more than 3 % off the 2024 pole."""
    pts = read_tumftm_csv(DATA / "Catalunya_raceline.csv")
    t = speed_profile(track_from_points(pts)[0], F1_2024).lap_time
    assert abs(t / CATALUNYA_CHICANE_POLE - 1) < 0.03
    assert t / POLES_2024["Catalunya"] - 1 > 0.03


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
