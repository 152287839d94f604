"""Telemetry import (cueing.io.telemetry): a synthetic lap of known motion, sampled as the
public F1 archives do (irregular 4-10 Hz steps, speed in whole km/h, positions in 1/10 m with
GPS-like noise), reconstructed into the replay's channels; the file formats and their errors;
the command and the scenario's direct use."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from cueing.cli import main
from cueing.io.telemetry import import_telemetry, is_replay_csv, read_raw_telemetry
from cueing.lap import LapCar, default_track, lap_motion
from cueing.scenario import ScenarioError, load_scenario
from cueing.vehicle import TelemetryError, load_telemetry_csv

#: Position noise of the synthetic archive [m] (GPS-like; before the 1/10 m rounding).
SIGMA = 0.3


@pytest.fixture(scope="module")
def truth():
    """The default car's flying lap of the built-in track at 1 ms, with its path (heading
    and position integrated from the yaw rate and speed)."""
    m = lap_motion(default_track(), LapCar(), laps=1, dt=0.001)
    dt = 0.001
    yaw = m.angular_velocity[:, 2]
    psi = np.concatenate(([0.0], np.cumsum(0.5 * (yaw[1:] + yaw[:-1]) * dt)))
    vx, vy = m.speed * np.cos(psi), m.speed * np.sin(psi)
    x = np.concatenate(([0.0], np.cumsum(0.5 * (vx[1:] + vx[:-1]) * dt)))
    y = np.concatenate(([0.0], np.cumsum(0.5 * (vy[1:] + vy[:-1]) * dt)))
    return m, x, y


@pytest.fixture(scope="module")
def archive(truth, tmp_path_factory) -> Path:
    """The lap as an archive JSON: steps uniform in [0.1, 0.25] s (4-10 Hz), speed rounded
    to 1 km/h, x and y with SIGMA of Gaussian noise, rounded to 1/10 m, under "tel"."""
    m, x, y = truth
    rng = np.random.default_rng(2024)
    ts = [0.0]
    while ts[-1] < m.time[-1] - 0.3:
        ts.append(ts[-1] + float(rng.uniform(0.1, 0.25)))
    t = np.array(ts)
    tel = {
        "time": [round(v, 3) for v in t.tolist()],
        "speed": np.round(np.interp(t, m.time, m.speed) * 3.6).tolist(),
        "x": np.round((np.interp(t, m.time, x) + rng.normal(0, SIGMA, t.size)) * 10).tolist(),
        "y": np.round((np.interp(t, m.time, y) + rng.normal(0, SIGMA, t.size)) * 10).tolist(),
        "distance": np.interp(t, m.time, m.lap_distance).tolist(),
    }
    p = tmp_path_factory.mktemp("tel") / "lap.json"
    p.write_text(json.dumps({"tel": tel}))
    return p


@pytest.fixture(scope="module")
def reconstructed(archive):
    return import_telemetry(archive, dt=0.01)


def _errors(truth, imp) -> dict[str, tuple[float, float]]:
    """RMS reconstruction error and RMS of the true signal, per channel, away from the
    first and last second (spline ends)."""
    m, _, _ = truth
    mm = imp.motion
    tt = mm.time + imp.raw.time[0]
    keep = (tt > 1.0) & (tt < tt[-1] - 1.0)
    out = {}
    for name, est, true in (
        ("f_x", mm.specific_force[:, 0], m.specific_force[:, 0]),
        ("f_y", mm.specific_force[:, 1], m.specific_force[:, 1]),
        ("yaw_rate", mm.angular_velocity[:, 2], m.angular_velocity[:, 2]),
    ):
        ref = np.interp(tt, m.time, true)[keep]
        e = est[keep] - ref
        out[name] = (float(np.sqrt(np.mean(e * e))), float(np.sqrt(np.mean(ref * ref))))
    return out


def test_reconstruction_errors_of_a_synthetic_archive_lap(truth, reconstructed) -> None:
    """Reconstruction errors (RMS over the lap; this seed, measured): f_x 1.07 m/s^2 of a
    13.5 m/s^2 signal, f_y 3.26 of 14.8 m/s^2, yaw rate 0.075 of 0.349 rad/s. Bounds: 1.5 m/s^2,
    4 m/s^2, 0.1 rad/s. The error is dominated by what 4-10 Hz samples cannot resolve (the
    3 Hz QSS transitions); the noise estimate of the path spline recovers SIGMA (with the
    1/10 m rounding, 0.03 m RMS) within 10 %, and f_z is g."""
    err = _errors(truth, reconstructed)
    print({k: f"{e:.3f} of {s:.3f}" for k, (e, s) in err.items()})
    assert err["f_x"][0] < 1.5
    assert err["f_y"][0] < 4.0
    assert err["yaw_rate"][0] < 0.1
    noise = math.hypot(SIGMA, 0.1 / math.sqrt(12))
    assert reconstructed.path.noise_rms == pytest.approx(noise, rel=0.1)
    assert np.all(reconstructed.motion.specific_force[:, 2] == pytest.approx(9.80665))
    # the lap distance channel is used when present
    m, _, _ = truth
    d = reconstructed.motion.lap_distance
    t_end = reconstructed.motion.time[-1] + reconstructed.raw.time[0]
    assert d[-1] == pytest.approx(np.interp(t_end, m.time, m.lap_distance), abs=0.1)


def test_reconstruction_without_position_noise_is_closer(truth, archive, tmp_path) -> None:
    """The same lap with exact positions: GCV finds no noise (nearly interpolates) and the
    lateral errors shrink by more than half; the filter adapts to the data."""
    doc = json.loads(archive.read_text())
    m, x, y = truth
    t = np.array(doc["tel"]["time"])
    doc["tel"]["x"] = (np.interp(t, m.time, x) * 10).tolist()
    doc["tel"]["y"] = (np.interp(t, m.time, y) * 10).tolist()
    p = tmp_path / "exact.json"
    p.write_text(json.dumps(doc))
    exact = import_telemetry(p)
    assert exact.path.noise_rms < 0.01
    err = _errors(truth, exact)
    assert err["f_y"][0] < 1.5 and err["yaw_rate"][0] < 0.03


def test_csv_with_units_in_the_header_matches_the_json(archive, reconstructed, tmp_path) -> None:
    """The same samples as a CSV in km/h and dm (and time in ms): the same motion."""
    tel = json.loads(archive.read_text())["tel"]
    p = tmp_path / "lap.csv"
    rows = zip(tel["time"], tel["speed"], tel["x"], tel["y"], tel["distance"], strict=True)
    p.write_text(
        "time [ms],speed [km/h],x [dm],y [dm],distance [m]\n"
        + "".join(f"{t * 1000!r},{v!r},{x!r},{y!r},{d!r}\n" for t, v, x, y, d in rows)
    )
    assert not is_replay_csv(p)
    imp = import_telemetry(p)
    np.testing.assert_allclose(imp.motion.specific_force, reconstructed.motion.specific_force,
                               rtol=1e-6, atol=1e-6)  # fmt: skip


@pytest.mark.parametrize(
    ("header", "rows", "match"),
    [
        ("time [s],speed [furlong/h],x,y", "", r"unit \[furlong/h\] is not accepted for speed"),
        ("time [s],speed,x", "", "missing column"),
        ("time [s],speed,x,y,rpm", "", "unknown column"),
        ("time [s],speed,x,y", "3,1,1,1\n", r"line 10, column 'time': time 3\.0 s does not"),
        ("time [s],speed,x,y", "9,-1,1,1\n", "line 10, column 'speed': negative speed"),
    ],
)
def test_csv_errors_name_the_line_and_column(tmp_path, header, rows, match) -> None:
    p = tmp_path / "t.csv"
    p.write_text(header + "\n" + "".join(f"{i},10,{i},{i * i}\n" for i in range(8)) + rows)
    with pytest.raises(TelemetryError, match=match):
        read_raw_telemetry(p)


def test_json_errors_name_the_array_and_index(tmp_path) -> None:
    p = tmp_path / "t.json"
    base = {"time": list(range(10)), "speed": [100] * 10, "x": [0] * 10, "y": list(range(10))}
    p.write_text(json.dumps({**base, "time": [0, 1, 2, 2, 4, 5, 6, 7, 8, 9]}))
    with pytest.raises(TelemetryError, match=r"'time\[3\]': time 2\.0 s does not increase"):
        read_raw_telemetry(p)
    p.write_text(json.dumps({k: v for k, v in base.items() if k != "x"}))
    with pytest.raises(TelemetryError, match="'x': missing array"):
        read_raw_telemetry(p)
    p.write_text(json.dumps({**base, "speed": [100] * 9 + ["fast"]}))
    with pytest.raises(TelemetryError, match=r"'speed\[9\]': got 'fast'"):
        read_raw_telemetry(p)
    p.write_text(json.dumps({**base, "units": {"x": "furlong"}}))
    with pytest.raises(TelemetryError, match=r"unit \[furlong\] is not accepted"):
        read_raw_telemetry(p)


def test_cli_and_scenario_use_the_import(archive, reconstructed, tmp_path) -> None:
    out = tmp_path / "tel.csv"
    assert main(["telemetry", str(archive), "--out", str(out)]) == 0
    replay = load_telemetry_csv(out)
    np.testing.assert_array_equal(replay.specific_force, reconstructed.motion.specific_force)
    sc = tmp_path / "s.toml"
    sc.write_text(
        f'[scenario]\nname = "tel"\n[vehicle]\nsource = "telemetry"\ntelemetry_file = "{archive}"\n'
    )
    scenario = load_scenario(sc)
    assert scenario.telemetry_file is not None and is_replay_csv(scenario.telemetry_file)
    np.testing.assert_array_equal(
        load_telemetry_csv(scenario.telemetry_file).angular_velocity,
        reconstructed.motion.angular_velocity,
    )
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    sc.write_text(
        f'[scenario]\nname = "tel"\n[vehicle]\nsource = "telemetry"\ntelemetry_file = "{bad}"\n'
    )
    with pytest.raises(ScenarioError, match=r"\[vehicle\] telemetry_file: .*not valid JSON"):
        load_scenario(sc)
