"""The whole chain through the fmpy master: the default braking scenario, the CLI, telemetry
replay, and failure paths (bad FMU parameter, bad telemetry) that must leave no output."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from cueing.cli import main
from cueing.cosim import CosimError, CoSimulation
from cueing.fileio import read_results
from cueing.runner import OUTPUT_FILES, RESULT_FILES, run_scenario
from cueing.scenario import load_scenario
from cueing.vehicle import TelemetryError, braking_manoeuvre, write_telemetry_csv

ROOT = Path(__file__).resolve().parent.parent
DOFS = ("surge", "sway", "heave", "roll", "pitch", "yaw")


@pytest.fixture(scope="module")
def braking_run(fmu_dir: Path, tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("braking")
    scenario = load_scenario(ROOT / "scenarios" / "braking.toml")
    return run_scenario(scenario, out, fmu_dir=fmu_dir, progress=False), out


def test_default_scenario_writes_results_metrics_and_plot(braking_run) -> None:
    _run, out = braking_run
    for name in OUTPUT_FILES:
        assert (out / name).is_file() and (out / name).stat().st_size > 0
    assert not list(out.glob(".partial-*"))
    result = read_results(out / "results.parquet")
    # rows every 10 ms (the default output interval) and at the stop time, on the grid
    # t_k = k h, h = 1 ms (the manoeuvre's 6465 steps are not a multiple of 10)
    n = _run.metrics["scenario"]["n_steps"]
    k = np.array([*range(0, n + 1, 10), *([n] if n % 10 else [])])
    np.testing.assert_allclose(result["time"], k * 1e-3, rtol=0, atol=1e-12)
    # the file holds the every-step run at those steps, exactly
    for name in result.dtype.names:
        np.testing.assert_array_equal(result[name], _run.result[name][k], err_msg=name)
    assert math.isclose(result["time"][-1], braking_manoeuvre().time[-1], abs_tol=1e-9)
    # every connected variable is recorded
    for name in (
        "car.specific_force.x",
        "demand.pose.surge",
        "leg_length_demand[1]",
        "platform.pose.surge",
        "sim.perceived_specific_force.x",
        "car.perceived_specific_force.x",
    ):
        assert name in result.dtype.names
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["n_limit_violations"] == 0
    assert metrics["end_stop_hits"] == 0
    assert metrics["scenario"]["algorithm"] == "classical"
    assert 0.0 < metrics["utilisation_demand"]["velocity"] <= 1.0


def test_chain_is_consistent(braking_run) -> None:
    """Cross-layer checks: the car brakes, the cue starts the same way, legs follow."""
    run, _ = braking_run
    r = run.result
    t = r["time"]
    onset = (t > 1.0) & (t < 1.3)
    assert r["car.specific_force.x"][onset].min() < -4.0 * 9.80665
    # the onset cue points the right way: surge acceleration demand and cab f_x negative
    assert r["demand.acceleration.surge"][onset].min() < -1.0
    assert r["cab.specific_force.x"][onset].min() < -1.0
    # the stand-in platform tracks the demand closely with feed-forward (servo error)
    err = np.abs(r["platform.pose.surge"] - r["demand.pose.surge"]).max()
    assert err < 1e-3
    # at rest at the start: cab feels gravity only, perceived f_z = otolith DC gain * g
    assert r["cab.specific_force.z"][0] == pytest.approx(9.80665, abs=1e-9)
    assert r["sim.perceived_specific_force.z"][0] == pytest.approx(0.4 * 9.80665, rel=1e-9)


def test_cli_run_with_check_exits_zero(fmu_dir: Path, tmp_path: Path, capsys) -> None:
    code = main(
        [
            "run",
            str(ROOT / "scenarios" / "braking.toml"),
            "--out",
            str(tmp_path),
            "--check",
            "--fmu-dir",
            str(fmu_dir),
            "--quiet",
        ]
    )
    out = capsys.readouterr().out
    assert code == 0, out
    assert "no actuator limit violation" in out


def test_cli_check_fails_on_a_violation(fmu_dir: Path, tmp_path: Path, capsys) -> None:
    """A hexapod model whose limits are tighter than the cue needs: exit code 1. The Cueing
    FMU's safety layer keeps the demand inside the limits it is given, so the violation
    needs a mismatch: the Cueing FMU is told a faster platform than the checked one.
    (0.4 m/s and a checked limit of 0.05 m/s: the Cueing FMU's demand is then inside its
    own limits and beyond the checked ones.)"""
    scenario = tmp_path / "tight.toml"
    scenario.write_text(
        "[scenario]\nname='tight'\nstop_time=2.0\n"
        "[cueing]\nclassical.surge_gain=0.5\nhexapod.max_velocity=0.4\n"
        "[hexapod]\nmax_velocity=0.05\n"
    )
    code = main(
        [
            "run",
            str(scenario),
            "--out",
            str(tmp_path / "o"),
            "--check",
            "--fmu-dir",
            str(fmu_dir),
            "--quiet",
        ]
    )
    out = capsys.readouterr().out
    assert code == 1
    assert "velocity" in out and "leg" in out
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert metrics["n_limit_violations"] > 0
    v = metrics["limit_violations"][0]
    assert v["limit"] in ("velocity", "acceleration", "stroke_min", "stroke_max")
    assert 1.0 <= v["first_time"] <= 2.0


def test_bad_parameter_fails_cleanly_and_leaves_no_output(
    fmu_dir: Path, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "o"
    out.mkdir()
    (out / "results.csv").write_text("stale")  # from an earlier run: must not survive
    (out / "results.parquet").write_text("stale")
    scenario = tmp_path / "bad.toml"
    scenario.write_text("[scenario]\nname='bad'\n[cueing]\nclassical.surge_zeta=-1.0\n")
    code = main(["run", str(scenario), "--out", str(out), "--fmu-dir", str(fmu_dir), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert "classical.surge_zeta" in err
    assert not any((out / n).exists() for n in (*OUTPUT_FILES, *RESULT_FILES))


def test_unknown_fmu_parameter_is_named(fmus) -> None:
    with pytest.raises(CosimError, match=r"unknown parameter 'classical\.nope'"):
        CoSimulation(fmus, parameters={"Cueing": {"classical.nope": 1.0}}, stop_time=0.01)


@pytest.mark.parametrize(
    ("table", "expected"),
    [
        (
            "[cueing]\nalgorithm = 'washout'\n",
            "{path}: [cueing] algorithm: got 'washout', expected one of "
            "['classical', 'lqg', 'mpc', 'noc']\n",
        ),
        (
            "[cueing]\nclassical.surge_gian = 0.5\n",
            "{path}: [cueing] classical.surge_gian: unknown parameter of the Cueing FMU; "
            "did you mean 'classical.surge_gain'\n",
        ),
        (
            "[cueing]\nalgorithm = 'lqq'\n",
            "{path}: [cueing] algorithm: got 'lqq', expected one of "
            "['classical', 'lqg', 'mpc', 'noc']; did you mean 'lqg'?\n",
        ),
        (
            "[hexapod]\nmax_velocty = 0.5\n",
            "{path}: [hexapod] max_velocty: unknown parameter of the Cueing FMU; "
            "did you mean 'max_velocity'\n",
        ),
        (
            "[hexapod]\nmax_velocity = -0.5\n",
            "{path}: [hexapod] max_velocity: got -0.5, expected a finite value > 0 (the "
            "safety layer brakes within it)\n",
        ),
    ],
    ids=["unknown-choice", "misspelt-key", "close-choice", "misspelt-hexapod", "bad-hexapod"],
)
def test_problems_found_in_an_fmu_are_told_in_the_scenario_files_words(
    fmu_dir: Path, tmp_path: Path, capsys, table: str, expected: str
) -> None:
    """The user's message names the scenario file, table and key (not the FMU's internals,
    no "Fatal py exception", no list of every parameter), unknown names get the closest
    ones, and the failed run leaves no output folder behind."""
    import subprocess
    import sys

    scenario = tmp_path / "x.toml"
    scenario.write_text("[scenario]\nname='x'\nstop_time=0.1\n" + table)
    out = tmp_path / "results" / "x"
    # In a process of its own: a series of in-process FMU instances that failed their
    # initialisation was seen to corrupt the heap of the test process (segfault in a later
    # test; pythonfmu 0.7's exception path, under investigation, see the issue note).
    done = subprocess.run(
        [sys.executable, "-m", "cueing.cli", "run", str(scenario), "--out", str(out),
         "--fmu-dir", str(fmu_dir), "--quiet"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert done.stderr == "error: " + expected.format(path=scenario), done.stderr
    assert not out.exists()


def test_telemetry_replay_matches_the_built_in_manoeuvre(fmu_dir: Path, tmp_path: Path) -> None:
    """The braking manoeuvre written as telemetry and replayed gives the same chain output."""
    csv = tmp_path / "braking.csv"
    write_telemetry_csv(braking_manoeuvre(dt=1e-3), csv)
    scenario = tmp_path / "replay.toml"
    scenario.write_text(
        "[scenario]\nname='replay'\nstop_time=1.5\n"
        "[vehicle]\nsource='telemetry'\ntelemetry_file='braking.csv'\n"
    )
    replay = run_scenario(
        load_scenario(scenario), tmp_path / "r", fmu_dir=fmu_dir, progress=False, plot=False
    )
    builtin = tmp_path / "builtin.toml"
    builtin.write_text("[scenario]\nname='builtin'\nstop_time=1.5\n")
    ref = run_scenario(
        load_scenario(builtin), tmp_path / "b", fmu_dir=fmu_dir, progress=False, plot=False
    )
    # CSV stores 17 significant digits: the replay equals the built-in run to round-off
    np.testing.assert_allclose(
        replay.result["car.specific_force.x"], ref.result["car.specific_force.x"], atol=1e-9
    )
    np.testing.assert_allclose(
        replay.result["platform.pose.surge"], ref.result["platform.pose.surge"], atol=1e-9
    )


def test_bad_telemetry_column_is_named(fmu_dir: Path, tmp_path: Path) -> None:
    csv = tmp_path / "bad.csv"
    csv.write_text("time,specific_force_x\n0,0\n0.001,0\n")
    scenario = tmp_path / "s.toml"
    scenario.write_text(
        "[scenario]\nname='x'\n[vehicle]\nsource='telemetry'\ntelemetry_file='bad.csv'\n"
    )
    with pytest.raises(TelemetryError) as err:
        run_scenario(load_scenario(scenario), tmp_path / "o", fmu_dir=fmu_dir, progress=False)
    assert "bad.csv" in str(err.value)


def test_fault_mode_run_goes_on_records_the_return_and_exits_3(
    fmu_dir: Path, fmus, tmp_path: Path, capsys
) -> None:
    """A Cueing FMU told that more than 2 g is absurd (``fault.max_specific_force``) enters
    its fault mode at the braking onset. ``cueing run`` records the fmi2Warning, steps on to
    the stop time, writes all files with the fault response (the demand back at neutral,
    inside the limits) and exits 3 naming the FMU and the fault; metrics.json lists it. Our
    master without ``continue_on_discard`` records it just the same (a Warning never stops
    a run)."""
    scenario = tmp_path / "fault.toml"
    scenario.write_text(
        "[scenario]\nname='fault'\nstop_time=5.0\n[cueing]\nfault.max_specific_force=19.6133\n"
    )
    out = tmp_path / "o"
    code = main(["run", str(scenario), "--out", str(out), "--fmu-dir", str(fmu_dir), "--quiet"])
    err = capsys.readouterr().err
    assert code == 3
    assert "FMU Cueing entered its fault mode" in err and "specific_force" in err
    assert all((out / n).is_file() for n in OUTPUT_FILES)
    metrics = json.loads((out / "metrics.json").read_text())
    faults = metrics["faults"]
    assert faults["fmi_discards"] == []
    assert [d["fmu"] for d in faults["fmi_warnings"]] == ["Cueing"]
    t_fault = faults["fmi_warnings"][0]["time"]
    assert 1.0 < t_fault < 1.2  # the braking onset is at 1.0 s; 2 g is passed ~10 ms later
    assert faults["cueing_fault_code"] == 2  # specific force too large
    assert faults["cueing_fault_time"] == pytest.approx(t_fault + 1e-3, abs=1.5e-3)
    assert faults["hexapod_fault_samples"] == 0
    assert metrics["n_limit_violations"] == 0
    r = read_results(out)
    assert r["time"][-1] == pytest.approx(5.0)
    assert np.all(r["fault.active"][r["time"] > t_fault + 2e-3] == 1)
    neutral = np.array([r[f"demand.pose.{d}"][0] for d in DOFS])
    end = np.array([r[f"demand.pose.{d}"][-1] for d in DOFS])
    assert np.abs(end - neutral).max() < 1e-3
    sim = CoSimulation(
        fmus, parameters={"Cueing": {"fault.max_specific_force": 19.6133}}, stop_time=1.5
    )
    sim.run()
    assert [(d.time, d.instance, d.status) for d in sim.discards] == [(t_fault, "Cueing", 1)]
    assert "specific_force" in sim.discards[0].message
