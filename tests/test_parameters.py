"""Every parameter of every FMU is range-checked at initialisation (issue 6, item 4).

One walk over each FMU's modelDescription: every parameter gets a bad value (NaN for a
Real -- no parameter may accept it --, -1 for an Integer (counts and orders are >= 1),
an unknown name or a missing file for a String) and the FMU must refuse it at
``fmi2ExitInitializationMode`` with a logged message that names the parameter. The
status is fmi2Error or fmi2Fatal (pythonfmu 0.7 turns the exception into fmi2Fatal until
the C shim maps it); the host survives: the walk goes on with new instances.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from test_fmus import Instance

from cueing import algorithms

NAMES = ("Vehicle", "Cueing", "Hexapod", "Platform")
STATS: dict[str, int] = {}

#: Parameters a bad value of which is only read in another mode: set with the mode.
CONTEXT = {
    "telemetry_file": {"source": "telemetry"},
    "lap.track_file": {"source": "lap"},
    "noc.trajectory_file": {"algorithm": "noc"},
    "mpc.preview_track_file": {"algorithm": "mpc", "mpc.freedoms": "all", "mpc.preview": "lap"},
}
#: Booleans have no bad value (none of our FMUs has one today; counted if one appears).
SKIPPED_TYPES = ("Boolean",)


def _bad_value(name: str, kind: str):
    if kind == "Real":
        return math.nan
    if kind == "Integer":
        return -1
    if kind == "String":
        return "/nonexistent/file.csv" if name.endswith("_file") else "bogus"
    return None


@pytest.mark.parametrize("model", NAMES)
def test_every_parameter_is_range_checked(fmus: dict[str, Path], model: str) -> None:
    md = read_model_description(str(fmus[model]))
    params = [v for v in md.modelVariables if v.causality == "parameter"]
    assert params
    failures = []
    n_tried = 0
    for var in params:
        if var.type in SKIPPED_TYPES:
            STATS[f"skipped {var.name}"] = 1
            continue
        bad = _bad_value(var.name, var.type)
        inst = Instance(fmus[model], f"walk_{n_tried}")
        try:
            inst.set_named({**CONTEXT.get(var.name, {}), var.name: bad})
            inst.fmu.enterInitializationMode()
            try:
                inst.fmu.exitInitializationMode()
            except FMICallException as exc:
                status = exc.status
            else:
                status = 0
            logged = " ".join(m for s, m in inst.messages if s >= 3)
            if status not in (3, 4) or f"parameter {var.name}" not in logged:
                failures.append((var.name, bad, status, logged[:300]))
        finally:
            inst.free()
        n_tried += 1
    STATS[model] = n_tried
    assert failures == [], failures


def test_every_algorithm_parameter_is_in_the_cueing_fmu(fmus: dict[str, Path]) -> None:
    names = {v.name for v in read_model_description(str(fmus["Cueing"])).modelVariables}
    for alg in algorithms.ALGORITHMS:
        for p in algorithms.parameter_table(alg):
            assert f"{alg}.{p.name}" in names


def test_report_number_of_parameters_tried(capsys) -> None:
    if not any(k in STATS for k in NAMES):
        pytest.skip("parameter walk not run in this session")
    with capsys.disabled():
        print(f"\nparameter walk: bad values tried per FMU {STATS}")


@pytest.mark.parametrize(
    ("model", "values", "needle"),
    [
        ("Cueing", {"hexapod.max_velocity": -1.0}, "parameter hexapod.max_velocity"),
        ("Hexapod", {"hexapod.max_acceleration": 0.0}, "max_acceleration"),
        ("Platform", {"hexapod.min_length": 2.0}, "min_length"),
        ("Hexapod", {"hexapod.neutral_height": 5.0}, "neutral_height"),  # unreachable
        ("Cueing", {"mpc.n_control": 31}, "parameter mpc.n_control"),  # Hu > Hp = 30
        ("Cueing", {"lqg.surge_error_weight": -1.0}, "parameter lqg.surge_error_weight"),
        ("Cueing", {"mpc.input_weight": -1e-3}, "parameter mpc.input_weight"),
        ("Cueing", {"algorithm": "washout"}, "parameter algorithm"),
        ("Cueing", {"initial_pose.surge": 5.0}, "parameter initial_pose"),
        ("Cueing", {"fault.max_specific_force": 5.0}, "parameter fault.max_specific_force"),
        ("Cueing", {"fault.return_bandwidth": 0.0}, "parameter fault.return_bandwidth"),
        ("Cueing", {"mpc.max_solve_time": -1.0}, "parameter mpc.max_solve_time"),
        ("Cueing", {"mpc.freedoms": "surge,twist"}, "parameter mpc.freedoms"),
        ("Cueing", {"mpc.preview": "road"}, "parameter mpc.preview"),
        (
            "Cueing",
            {
                "algorithm": "mpc",
                "mpc.freedoms": "all",
                "mpc.preview": "lap",
                "mpc.preview_track_file": "/nonexistent/track.toml",
            },
            "parameter mpc.preview_track_file",
        ),
        ("Platform", {"servo.damping": -0.5}, "servo.damping"),
        ("Vehicle", {"source": "telemetry", "braking.mass": -1.0}, "parameter braking.mass"),
        ("Vehicle", {"dt": 0.0}, "parameter dt"),
    ],
)
def test_out_of_range_value_is_refused_naming_it(fmus, model, values, needle) -> None:
    """Range (not only finiteness): limits positive, Hu <= Hp, weights non-negative, known
    names, geometry reachable, fault bounds; the message names the parameter."""
    inst = Instance(fmus[model], "range")
    try:
        inst.set_named(values)
        inst.fmu.enterInitializationMode()
        with pytest.raises(FMICallException) as err:
            inst.fmu.exitInitializationMode()
        assert err.value.status in (3, 4)
        logged = " ".join(m for s, m in inst.messages if s >= 3)
        assert needle in logged and "expected" in logged, inst.messages
    finally:
        inst.free()
