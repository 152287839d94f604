"""LQG, MPC and NOC selected through the Cueing FMU's ``algorithm`` parameter give the same
demand as the library objects run directly, followed by the safety layer (the FMU's
composition); bad parameters are named. The FMU runs are those of the comparison study
(tests/test_compare.py, shared)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_compare import _comparison  # shared, cached comparison

from cueing.algorithms import make_algorithm, parameter_table
from cueing.algorithms.mpc import MPCCueing, MPCParameters, prepositioned_pose
from cueing.compare import COMPARISON_SETTINGS
from cueing.cosim import CosimError, CoSimulation
from cueing.hexapod import default_hexapod
from cueing.safety import SafetyLayer


@pytest.fixture(scope="session")
def runs(fmu_dir: Path):
    return _comparison(str(fmu_dir))[0]


def _library(algorithm: str, runs) -> np.ndarray:
    r = runs.runs[algorithm].result
    f = np.column_stack([r[f"car.specific_force.{a}"] for a in "xyz"])
    w = np.column_stack([r[f"car.angular_velocity.{a}"] for a in "xyz"])
    if algorithm == "mpc":
        hp, hu, nb = (
            COMPARISON_SETTINGS["mpc"][f"mpc.{k}"]
            for k in ("n_prediction", "n_control", "n_move_block")
        )
        alg = MPCCueing(
            0.001,
            params=MPCParameters(n_prediction=hp, n_control=hu, n_move_block=nb),
            initial_pose=prepositioned_pose(default_hexapod()),
        )
    elif algorithm == "noc":
        path = runs.runs["noc"].scenario.parameters["Cueing"]["noc.trajectory_file"]
        alg = make_algorithm("noc", 0.001, {"trajectory_file": path})
    else:
        alg = make_algorithm(algorithm, 0.001)
    # the Cueing FMU's composition: the safety layer after the algorithm; the braking
    # comparison's runs use the whole stroke (safety.stroke_margin = 0, cueing.compare:
    # its NOC starts at 0.999 of the front excursion)
    layer = SafetyLayer(default_hexapod(), 0.001, initial_pose=alg.initial_pose, stroke_margin=0.0)
    out = [layer.step(alg.step(f[k], w[k])) for k in range(len(f))]
    return np.array([[d.pose[0], d.velocity[0], d.acceleration[0]] for d in out])


@pytest.mark.parametrize("algorithm", ["lqg", "mpc", "noc"])
def test_fmu_demand_equals_library(runs, algorithm) -> None:
    r = runs.runs[algorithm].result
    fmu = np.column_stack([r[f"demand.{k}.surge"] for k in ("pose", "velocity", "acceleration")])
    np.testing.assert_allclose(fmu, _library(algorithm, runs), rtol=0, atol=1e-12)
    assert np.ptp(fmu[:, 2]) > 1.0  # the cue is not trivially zero


def test_units_of_the_new_parameters() -> None:
    units = {p.name: p.unit for p in parameter_table("lqg")}
    assert units["surge_acceleration_weight"] == "1"
    assert units["surge_velocity_weight"] == "1/s2"
    assert units["surge_displacement_weight"] == "1/s4"
    assert units["surge_displacement_integral_weight"] == "1/s6"
    assert units["surge_shaping_omega"] == "rad/s"
    units = {p.name: p.unit for p in parameter_table("mpc")}
    assert units == {
        "sample_time": "s", "n_prediction": "1", "n_control": "1", "n_prediction_miscue": "1",
        "n_control_miscue": "1", "perception_weight": "1",
        "velocity_weight": "1/s2", "displacement_weight": "1/s4", "input_weight": "1",
        "input_rate_weight": "1", "reference_gain": "1", "leg_length_margin": "m",
        "velocity_limit_fraction": "1", "acceleration_limit_fraction": "1",
        "n_max_solver_iterations": "1", "solver_tolerance": "1", "max_solve_time": "s",
        "solver": "", "miscue_cost": "", "freedoms": "", "lateral_reference_gain": "1",
        "vertical_reference_gain": "1", "angular_reference_gain": "1",
        "angular_velocity_error_weight": "1", "rotation_velocity_weight": "1/s2",
        "rotation_displacement_weight": "1/s4", "tilt_rate_limit": "rad/s",
        "n_move_block": "1", "reference_decay_time": "s", "tilt_perceived_rate_bound": "1",
        "plan_change_margin": "m",
        "preview": "", "preview_track_file": "", "preview_car": "",
    }  # fmt: skip


@pytest.mark.parametrize(
    ("parameters", "named"),
    [
        ({"algorithm": "nope"}, "algorithm"),
        ({"algorithm": "mpc", "mpc.n_control": 40, "mpc.n_prediction": 30}, "mpc.n_control"),
        ({"algorithm": "lqg", "lqg.surge_error_weight": -1.0}, "lqg.surge_error_weight"),
        ({"algorithm": "mpc", "mpc.velocity_weight": -1.0}, "mpc.velocity_weight"),
        (
            {"algorithm": "noc", "noc.trajectory_file": "/nonexistent/noc.npz"},
            "noc.trajectory_file",
        ),
        ({"algorithm": "noc"}, "noc.trajectory_file"),
        ({"phase.rule": "sometimes"}, "phase.rule"),
        ({"phase.rule": "time"}, "phase.switch_times"),
        ({"phase.rule": "time", "phase.switch_times": "2, 1"}, "phase.switch_times"),
        ({"phase.rule": "time", "phase.switch_times": "1.5"}, "phase.rule"),  # classical
        (
            {"algorithm": "mpc", "phase.rule": "velocity", "phase.velocity_fraction": 1.5},
            "phase.velocity_fraction",
        ),
        ({"algorithm": "mpc", "mpc.n_control_miscue": 50}, "mpc.n_control_miscue"),
        ({"algorithm": "mpc", "mpc.solver": "cplex"}, "mpc.solver"),
    ],
)
def test_bad_parameters_are_named(fmus, parameters, named) -> None:
    with pytest.raises(CosimError) as err:
        CoSimulation(fmus, parameters={"Cueing": parameters}, stop_time=0.01).run()
    assert f"parameter {named}" in str(err.value)


def test_corrupt_trajectory_file_is_named(fmus, tmp_path: Path) -> None:
    bad = tmp_path / "bad.npz"
    bad.write_text("not an archive")
    params = {"algorithm": "noc", "noc.trajectory_file": str(bad)}
    with pytest.raises(CosimError) as err:
        CoSimulation(fmus, parameters={"Cueing": params}, stop_time=0.01).run()
    assert "parameter noc.trajectory_file" in str(err.value) and "bad.npz" in str(err.value)


@pytest.mark.parametrize("solver", ["daqp", "osqp"])
def test_mpc_solver_is_an_fmu_parameter(fmus, solver) -> None:
    """``mpc.solver`` selects the QP solver inside the Cueing FMU: its demand equals the
    library MPC with that solver (safety layer included) over the braking onset."""
    from test_fmus import Instance

    from cueing.vehicle import braking_manoeuvre

    n = 1400
    motion = braking_manoeuvre(dt=0.001)
    f = motion.specific_force[: n + 1]
    hx = default_hexapod()
    pose0 = prepositioned_pose(hx)
    inst = Instance(fmus["Cueing"], f"mpc-{solver}")
    try:
        inst.set_named(
            {"algorithm": "mpc", "mpc.solver": solver, "initial_pose.surge": float(pose0[0])}
        )
        inst.set_named({f"car.specific_force.{a}": f[0, i] for i, a in enumerate("xyz")})
        inst.init()
        got = [inst.get("demand.acceleration.surge")[0]]
        for k in range(1, n + 1):
            inst.set_named({f"car.specific_force.{a}": f[k, i] for i, a in enumerate("xyz")})
            inst.fmu.doStep((k - 1) * 0.001, 0.001)
            got.append(inst.get("demand.acceleration.surge")[0])
    finally:
        inst.free()
    layer = SafetyLayer(hx, 0.001, initial_pose=pose0)
    # the FMU's MPC plans inside the layer's stroke envelope (its stroke_margin)
    alg = MPCCueing(
        0.001,
        params=MPCParameters(solver=solver),
        initial_pose=pose0,
        hexapod=hx.with_stroke_margin(layer.stroke_margin),
    )
    assert alg.solver == solver
    want = [layer.step(alg.step(f[k], np.zeros(3))).acceleration[0] for k in range(n + 1)]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert min(want) < -1.0  # the onset is in the window
