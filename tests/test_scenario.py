"""Scenario files: validation errors name the file, the table and the key."""

from __future__ import annotations

from pathlib import Path

import pytest

from cueing.scenario import ScenarioError, load_scenario
from cueing.vehicle import braking_manoeuvre, write_telemetry_csv

ROOT = Path(__file__).resolve().parent.parent


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_default_braking_scenario_loads() -> None:
    s = load_scenario(ROOT / "scenarios" / "braking.toml")
    assert s.name == "braking"
    assert s.step_size == 1e-3
    assert s.stop_time is None
    assert s.parameters["Cueing"]["algorithm"] == "classical"
    assert s.check_constraints is True


def test_dotted_keys_become_fmu_parameter_names(tmp_path: Path) -> None:
    p = write(
        tmp_path,
        """
[scenario]
name = "x"
[vehicle]
braking.initial_speed = 70.0
[cueing]
classical.surge_gain = 0.1
[hexapod]
max_velocity = 0.3
[platform]
servo.bandwidth = 8.0
""",
    )
    s = load_scenario(p)
    assert s.parameters["Vehicle"] == {"braking.initial_speed": 70.0}
    # [hexapod] feeds the Cueing FMU too (the MPC plans against the platform's limits), and
    # so does [platform]'s servo loop (the default safety.stroke_margin is derived from it)
    assert s.parameters["Cueing"] == {
        "classical.surge_gain": 0.1,
        "hexapod.max_velocity": 0.3,
        "servo.bandwidth": 8.0,
    }
    # [hexapod] goes to both the kinematic model and the motion-system stand-in
    assert s.parameters["Hexapod"] == {"hexapod.max_velocity": 0.3}
    assert s.parameters["Platform"] == {"hexapod.max_velocity": 0.3, "servo.bandwidth": 8.0}
    assert s.hexapod_parameters == {"max_velocity": 0.3}


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("[scenario]\nname='x'\n[vehicles]\n", "[vehicles]: unknown table"),
        ("[scenario]\nname='x'\nstep=0.001\n", "[scenario] step: unknown key"),
        ("[scenario]\nname=''\n", "[scenario] name"),
        ("[scenario]\nname='x'\nstep_size=-1\n", "[scenario] step_size: got -1"),
        ("[scenario]\nname='x'\nstep_size='fast'\n", "[scenario] step_size: got 'fast'"),
        ("[scenario]\nname='x'\nstop_time=0.0005\n", "[scenario] stop_time"),
        ("[scenario]\nname='x'\n[vehicle]\nsource='replay'\n", "[vehicle] source: got 'replay'"),
        ("[scenario]\nname='x'\n[vehicle]\nsource='telemetry'\n", "[vehicle] telemetry_file"),
        (
            "[scenario]\nname='x'\n[vehicle]\nsource='telemetry'\ntelemetry_file='no.csv'\n",
            "no.csv not found",
        ),
        ("[scenario]\nname='x'\n[checks]\nconstraints='yes'\n", "[checks] constraints"),
        ("[scenario]\nname='x'\n[cueing]\nweights=[1,2]\n", "[cueing] weights"),
        ("[scenario\nname='x'\n", "not valid TOML"),
        ("", "[scenario]: missing table"),
    ],
)
def test_bad_scenario_errors_name_file_and_key(tmp_path: Path, text: str, needle: str) -> None:
    p = write(tmp_path, text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(p)
    msg = str(err.value)
    assert str(p) in msg
    assert needle in msg


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(tmp_path / "nope.toml")


def test_telemetry_path_is_resolved_relative_to_the_scenario(tmp_path: Path) -> None:
    (tmp_path / "data").mkdir()
    write_telemetry_csv(braking_manoeuvre(dt=0.01), tmp_path / "data" / "lap.csv")
    p = write(
        tmp_path,
        "[scenario]\nname='t'\n[vehicle]\nsource='telemetry'\ntelemetry_file='data/lap.csv'\n",
    )
    s = load_scenario(p)
    assert s.telemetry_file == (tmp_path / "data" / "lap.csv").resolve()


def test_noc_table(tmp_path) -> None:
    from cueing.compare import comparison_noc_parameters, noc_motion

    f = tmp_path / "s.toml"
    f.write_text('[scenario]\nname = "x"\n[noc]\ncost = "switched"\nswitch_time = 1.7\n')
    scn = load_scenario(f)
    assert scn.noc == {"cost": "switched", "switch_time": 1.7}
    base = comparison_noc_parameters(noc_motion(scn))
    assert base.cost == "tracking"  # the table is applied by solve_scenario_noc
    f.write_text('[scenario]\nname = "x"\n[noc]\nswitch_tme = 1.7\n')
    with pytest.raises(ScenarioError, match=r"\[noc\] switch_tme: unknown key"):
        load_scenario(f)
    f.write_text('[scenario]\nname = "x"\n[noc]\nreference_gain = -1.0\n')
    with pytest.raises(
        ScenarioError, match=r"\[noc\] reference_gain: NOCParameters.reference_gain"
    ):
        load_scenario(f)


def test_noc_table_reaches_the_solver(tmp_path, monkeypatch) -> None:
    import cueing.noc
    from cueing.compare import solve_scenario_noc

    seen = {}
    monkeypatch.setattr(cueing.noc, "solve_noc", lambda m, h, p, progress: seen.setdefault("p", p))
    f = tmp_path / "s.toml"
    f.write_text('[scenario]\nname = "x"\n[noc]\ncost = "switched"\nswitch_time = 1.7\n')
    solve_scenario_noc(load_scenario(f))
    p = seen["p"]
    assert (p.cost, p.switch_time, p.end_condition) == ("switched", 1.7, "rear_at_rest")
