"""Run a scenario through the FMU chain: build missing FMUs, co-simulate, record, check the
actuator limits, compute cueing metrics, write ``results.parquet`` (or ``results.csv``),
``metrics.json`` and the plot.

The metrics and limit checks use every communication step (the master keeps every step of
every output in memory for them); the results file holds the rows at the output interval
(:data:`DEFAULT_OUTPUT_INTERVAL`, or every step). Output files are written into a hidden
staging folder and moved into place only when the run has succeeded; earlier outputs of
the same names (both results formats) are removed at the start, so a failed or
interrupted run never leaves a file that looks complete. ``docs/results.md`` describes the
files, ``docs/realtime.md`` the real-time mode.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import shutil
import sys
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .cosim import CosimError, CoSimulation, Discard
from .fileio import RESULT_FORMATS, results_path, write_results
from .metrics import LimitViolation, axis_metrics, check_limits
from .scenario import Scenario, ScenarioError

__all__ = [
    "DEFAULT_OUTPUT_INTERVAL",
    "OUTPUT_FILES",
    "REPO_ROOT",
    "RESULT_FILES",
    "RunResult",
    "car_perception",
    "default_fmu_dir",
    "ensure_fmus",
    "fault_metrics",
    "run_scenario",
    "safety_metrics",
    "write_run_figures",
]

REPO_ROOT = Path(__file__).resolve().parent.parent
#: The files of a run with the default results format.
#: Figures and report of a run (docs/reports.md).
FIGURE_FILES = ("figure1.png", "channels.png", "legs.png", "report.html")
OUTPUT_FILES = ("results.parquet", "metrics.json", *FIGURE_FILES)
#: Results files of every format (all removed when a run starts).
RESULT_FILES = tuple(f"results.{fmt}" for fmt in RESULT_FORMATS)
#: Default interval of the rows of a results file [s]: at 100 Hz the built-in 83.6 s lap's
#: results.parquet is 5.7 MB (every 1 ms step: 53 MB; docs/results.md); the metrics use
#: every step anyway. The interval used is the smallest multiple of the step size not below.
DEFAULT_OUTPUT_INTERVAL = 0.01
FMU_NAMES = ("Vehicle", "Cueing", "Hexapod", "Platform")


def default_fmu_dir() -> Path:
    return REPO_ROOT / "build" / "fmu"


def _build_module() -> Any:
    """``build_fmu.py`` of the checkout this package runs from."""
    path = REPO_ROOT / "build_fmu.py"
    if not path.is_file():
        raise CosimError(
            f"FMUs are missing and {path} is not there to build them: install the project "
            "from a checkout (pip install -e .) or pass --fmu-dir with built FMUs"
        )
    spec = importlib.util.spec_from_file_location("_cueing_build_fmu", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def ensure_fmus(fmu_dir: Path | None = None, quiet: bool = False) -> dict[str, Path]:
    """Paths of the four FMUs, building those that are missing or out of date.

    A user-given ``fmu_dir`` is used as it is (only checked for presence).
    """
    if fmu_dir is not None:
        paths = {n: Path(fmu_dir) / f"{n}.fmu" for n in FMU_NAMES}
        missing = [str(p) for p in paths.values() if not p.is_file()]
        if missing:
            raise CosimError(f"FMU file(s) not found: {', '.join(missing)}")
        return paths
    build = _build_module()
    out = default_fmu_dir()
    built = build.build_all(out, quiet=quiet)
    return {p.stem: p for p in built}


def car_perception(result: NDArray[np.void]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Perceived specific force and angular velocity of the *car* driver (N,3 each)."""
    from .vestibular import perceived

    t = result["time"]
    f = np.column_stack([result[f"car.specific_force.{a}"] for a in "xyz"])
    w = np.column_stack([result[f"car.angular_velocity.{a}"] for a in "xyz"])
    pf, pw = perceived(t, f, w)
    return pf, pw


@dataclass
class RunResult:
    """A finished run: ``result`` has every communication step (what the metrics used),
    ``recorded`` the rows at the output interval (what the results file holds)."""

    scenario: Scenario
    result: NDArray[np.void]
    metrics: dict[str, Any]
    violations: list[LimitViolation]
    files: dict[str, Path] = field(default_factory=dict)
    wall_time: float = 0.0
    recorded: NDArray[np.void] | None = None


def _columns(result: NDArray[np.void], fmt: str) -> NDArray[np.float64]:
    return np.column_stack([result[fmt.format(i)] for i in range(1, 7)])


def compute_metrics(
    result: NDArray[np.void], hexapod_params: dict[str, Any]
) -> tuple[dict[str, Any], list[LimitViolation]]:
    """Metrics dictionary and limit violations of a recorded run."""
    from .hexapod import hexapod_from_parameters
    from .vestibular import REID_NAHON_1985

    hx = hexapod_from_parameters(hexapod_params)
    lim = hx.limits
    t = result["time"]
    dt = float(t[1] - t[0])
    axes = ("x", "y", "z")
    per_axis: dict[str, Any] = {}
    thresholds = REID_NAHON_1985.thresholds
    for i, a in enumerate(axes):
        per_axis[f"perceived_specific_force.{a}"] = axis_metrics(
            result[f"car.perceived_specific_force.{a}"],
            result[f"sim.perceived_specific_force.{a}"],
            dt,
            thresholds.specific_force[i],
        ).as_dict()
        per_axis[f"specific_force.{a}"] = axis_metrics(
            result[f"car.specific_force.{a}"],
            result[f"cab.specific_force.{a}"],
            dt,
            thresholds.specific_force[i],
        ).as_dict()
    for i, a in enumerate(axes):
        per_axis[f"perceived_angular_velocity.{a}"] = axis_metrics(
            result[f"car.perceived_angular_velocity.{a}"],
            result[f"sim.perceived_angular_velocity.{a}"],
            dt,
            thresholds.angular_velocity[i],
        ).as_dict()
    demand_v = check_limits(
        t,
        _columns(result, "leg_length_demand[{}]"),
        _columns(result, "leg_velocity_demand[{}]"),
        _columns(result, "leg_acceleration_demand[{}]"),
        lim.min_length,
        lim.max_length,
        lim.max_velocity,
        lim.max_acceleration,
    )
    length = _columns(result, "platform.leg_length[{}]")
    # The achieved motion (the Platform FMU's legs), against the same limits: a leg in its
    # end stop shows as an end-stop hit (the stop clamps the length to the limit) and as an
    # acceleration far above the limit (the stop zeroes the velocity in one sample).
    achieved_v = check_limits(
        t,
        length,
        _columns(result, "platform.leg_velocity[{}]"),
        _columns(result, "platform.leg_acceleration[{}]"),
        lim.min_length,
        lim.max_length,
        lim.max_velocity,
        lim.max_acceleration,
    )
    half = 0.5 * (lim.max_length - lim.min_length)
    mid = 0.5 * (lim.max_length + lim.min_length)
    utilisation = {
        "stroke": float(np.max(np.abs(length - mid)) / half),
        "velocity": float(
            np.max(np.abs(_columns(result, "platform.leg_velocity[{}]"))) / lim.max_velocity
        ),
        "acceleration": float(
            np.max(np.abs(_columns(result, "platform.leg_acceleration[{}]"))) / lim.max_acceleration
        ),
    }
    demand_util = {
        k: float(np.max(_columns(result, f"leg_{k}_utilisation[{{}}]")))
        for k in ("stroke", "velocity", "acceleration")
    }
    metrics = {
        "axes": per_axis,
        "safety": safety_metrics(result),
        "utilisation_achieved": utilisation,
        "utilisation_demand": demand_util,
        "limit_violations": [v.as_dict() for v in demand_v],
        "n_limit_violations": len(demand_v),
        "end_stop_hits": int(result["platform.end_stop_hits"][-1]),
        "achieved_limit_violations": [v.as_dict() for v in achieved_v],
        "n_achieved_limit_violations": len(achieved_v),
        "limits": {
            "min_length": lim.min_length,
            "max_length": lim.max_length,
            "max_velocity": lim.max_velocity,
            "max_acceleration": lim.max_acceleration,
        },
        "peak": {
            "surge_displacement": float(np.max(np.abs(result["platform.pose.surge"]))),
            "surge_velocity": float(np.max(np.abs(result["platform.velocity.surge"]))),
            "surge_acceleration": float(np.max(np.abs(result["platform.acceleration.surge"]))),
            "pitch_deg": float(np.degrees(np.max(np.abs(result["platform.pose.pitch"])))),
        },
    }
    return metrics, demand_v


def safety_metrics(result: NDArray[np.void]) -> dict[str, Any] | None:
    """The Cueing FMU's safety-layer activity of a recorded run (None without its outputs).

    ``active_samples``, ``fault_samples`` and ``singularity_samples`` (the layer kept the
    pose away from a singular pose) are the FMU's counters at the end of the run
    (every internal sample, the initialisation sample included, whatever the communication
    step), ``max_leg_correction`` [m/s^2] the largest change of a leg acceleration the
    layer made, ``first_active_time`` [s] the first recorded sample with ``safety.active``
    (None if there is none).
    """
    names = result.dtype.names or ()
    needed = ("safety.active", "safety.active_count", "safety.fault_count")
    if not all(n in names for n in (*needed, "safety.max_leg_correction")):
        return None
    active = np.flatnonzero(result["safety.active"])
    return {
        "active_samples": int(result["safety.active_count"][-1]),
        "fault_samples": int(result["safety.fault_count"][-1]),
        "max_leg_correction": float(result["safety.max_leg_correction"][-1]),
        "singularity_samples": (
            int(result["safety.singularity_count"][-1])
            if "safety.singularity_count" in names
            else None
        ),
        "first_active_time": float(result["time"][active[0]]) if active.size else None,
    }


def fault_metrics(result: NDArray[np.void], discards: list[Discard]) -> dict[str, Any]:
    """The fault modes a run entered (docs/safety.md).

    ``fmi_warnings``: every ``fmi2Warning`` of ``doStep`` or ``exitInitializationMode``
    (time, FMU, its message: the call that entered a fault mode, our FMUs' status for it);
    ``fmi_discards``: every ``fmi2Discard`` of ``doStep`` the master went on from (same
    fields; a third-party FMU's Discard); ``cueing_fault_code`` and
    ``cueing_fault_time``: the Cueing FMU's ``fault.code`` at the end and the first recorded
    time with ``fault.active`` (None if none); ``hexapod_fault_samples``: the Hexapod FMU's
    ``leg_demand_fault_count`` at the end (samples with a non-finite or unreachable pose
    demand). Missing outputs give None.
    """
    names = result.dtype.names or ()
    out: dict[str, Any] = {
        "fmi_discards": [
            {"time": d.time, "fmu": d.instance, "message": d.message}
            for d in discards
            if d.status == 2
        ],
        "fmi_warnings": [
            {"time": d.time, "fmu": d.instance, "message": d.message}
            for d in discards
            if d.status == 1
        ],
        "cueing_fault_code": None,
        "cueing_fault_time": None,
        "hexapod_fault_samples": None,
    }
    if "fault.code" in names and "fault.active" in names:
        out["cueing_fault_code"] = int(result["fault.code"][-1])
        active = np.flatnonzero(result["fault.active"])
        out["cueing_fault_time"] = float(result["time"][active[0]]) if active.size else None
    if "leg_demand_fault_count" in names:
        out["hexapod_fault_samples"] = int(result["leg_demand_fault_count"][-1])
    return out


def _add_car_perception(
    result: NDArray[np.void], pf: NDArray[np.float64], pw: NDArray[np.float64]
) -> NDArray[np.void]:
    """``result`` with the car driver's perceived specific force and angular velocity."""
    extra = [(f"car.perceived_specific_force.{a}", "f8") for a in "xyz"]
    extra += [(f"car.perceived_angular_velocity.{a}", "f8") for a in "xyz"]
    assert result.dtype.descr is not None
    out = np.empty(result.shape, dtype=result.dtype.descr + extra)
    for name in result.dtype.names or ():
        out[name] = result[name]
    for i, a in enumerate("xyz"):
        out[f"car.perceived_specific_force.{a}"] = pf[:, i]
        out[f"car.perceived_angular_velocity.{a}"] = pw[:, i]
    return out


def _json_default(x: Any) -> Any:
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    raise TypeError(type(x))


def _sanitize(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _sanitize(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_sanitize(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _instances(fmus: dict[str, Path]) -> dict[str, Any]:
    """FMU instance -> an object with ``parameters`` (its parameter names), from the
    modelDescriptions (only read when a scenario names an unknown parameter)."""
    from types import SimpleNamespace

    from fmpy import read_model_description

    return {
        name: SimpleNamespace(
            parameters=[
                v.name
                for v in read_model_description(str(path)).modelVariables
                if v.causality == "parameter"
            ]
        )
        for name, path in fmus.items()
    }


def write_run_figures(
    folder: Path,
    result: NDArray[np.void],
    metrics: dict[str, Any],
    scenario: Scenario,
    fmus: dict[str, Path] | None = None,
) -> None:
    """``figure1.png`` (surge, paper's Figure 1), ``channels.png`` (the six perceived
    channels), ``legs.png`` (leg space) and ``report.html`` of a run, into ``folder``."""
    from .hexapod import hexapod_from_parameters
    from .report import channels_figure, figure1, leg_figure
    from .report_html import run_report

    algorithm = metrics["scenario"]["algorithm"]
    title = f"{scenario.name}: {algorithm}"
    hx = hexapod_from_parameters(scenario.hexapod_parameters)
    env = hx.single_axis_envelope()
    vel = hx.single_axis_velocity_limits()
    acc = hx.single_axis_acceleration_limits()
    figure1(
        {algorithm: result},
        folder / "figure1.png",
        limits={
            "displacement": (float(env[0, 0]), float(env[0, 1])),
            "velocity": (-float(vel[0]), float(vel[0])),
            "acceleration": (-float(acc[0]), float(acc[0])),
        },
        title=title,
    )
    channels_figure({algorithm: result}, folder / "channels.png", title=title)
    leg_figure({algorithm: result}, folder / "legs.png", metrics["limits"], title=title)
    run_report(folder / "report.html", result, metrics, fmus)


def run_scenario(
    scenario: Scenario,
    out_dir: str | Path,
    fmu_dir: Path | None = None,
    progress: bool = True,
    plot: bool = True,
    output_interval: float | None = DEFAULT_OUTPUT_INTERVAL,
    results_format: str = "parquet",
    realtime: bool = False,
    unzip_dirs: dict[str, Path] | None = None,
) -> RunResult:
    """Run ``scenario`` and write its outputs into ``out_dir`` (see module docstring).

    ``output_interval`` [s]: interval of the results file's rows (rounded up to a multiple
    of the step size; ``None``: every step). ``results_format``: ``"parquet"`` or
    ``"csv"``. ``realtime``: pace the chain to the wall clock at its step
    (:meth:`cueing.cosim.CoSimulation.run`); ``metrics["timing"]`` has the step-time
    distribution, and the deadline misses in real-time mode. ``unzip_dirs``: FMU name ->
    a folder with that FMU already extracted (:class:`cueing.cosim.CoSimulation`), e.g. a
    sweep's worker reusing one extraction for all its cases.
    """
    from fmpy import read_model_description

    if results_format not in RESULT_FORMATS:
        raise ScenarioError(
            f"results format: got {results_format!r}, expected one of {list(RESULT_FORMATS)}"
        )
    if output_interval is not None and not (math.isfinite(output_interval) and output_interval > 0):
        raise ScenarioError(
            f"output interval: got {output_interval!r} s, expected a finite value > 0 s"
        )
    out = Path(out_dir)
    for name in (*OUTPUT_FILES, *RESULT_FILES):  # no stale result survives a failed run
        (out / name).unlink(missing_ok=True)

    t_start = _time.perf_counter()
    stop = scenario.stop_time
    if scenario.telemetry_file is not None:
        # Check the file before any FMU work: its errors name file, line and column.
        from .vehicle import load_telemetry_csv

        motion = load_telemetry_csv(scenario.telemetry_file)
        if stop is None:
            stop = float(motion.time[-1])
    setup = scenario.lap_setup() if stop is None else None  # (the track loaded only if needed)
    if setup is not None:
        from .lap import speed_profile

        track, car, count = setup
        try:
            lap_time = speed_profile(track, car).lap_time
        except ValueError as exc:
            raise ScenarioError(f"{scenario.path}: [vehicle] lap: {exc}") from exc
        n = math.floor(count * lap_time / scenario.step_size)
        stop = n * scenario.step_size  # absolute, as the laps start at t = 0 (cf. telemetry)
    fmus = ensure_fmus(fmu_dir, quiet=not progress)
    if stop is None:
        de = read_model_description(str(fmus["Vehicle"])).defaultExperiment
        if de is None or de.stopTime is None:
            raise ScenarioError(f"{scenario.path}: [scenario] stop_time missing and no default")
        stop = float(de.stopTime)

    from .fmu_messages import check_parameter_names, parameter_problem

    try:
        sim = CoSimulation(
            fmus,
            parameters={k: v for k, v in scenario.parameters.items() if v},
            step_size=scenario.step_size,
            stop_time=stop,
            start_time=scenario.start_time,
            continue_on_discard=True,  # our FMUs' Discard: a fault mode entered, step computed
            unzip_dirs=unzip_dirs,
        )
    except CosimError as exc:  # an unknown key: named in the file's words, nearest names
        known = {n: list(inst.parameters) for n, inst in _instances(fmus).items()}
        unknown = check_parameter_names(scenario.parameters, known, scenario.path)
        if unknown is not None:
            raise ScenarioError(unknown) from exc
        raise
    bar = None
    callback = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=sim.n_steps, desc=f"{scenario.name}", unit="step", mininterval=0.5)

        def callback(k: int, n: int) -> None:
            assert bar is not None
            bar.update(k - bar.n)

    interval = None
    if output_interval is not None:
        interval = max(1, math.ceil(output_interval / sim.step_size - 1e-9)) * sim.step_size
    try:
        rows = sim.run(
            progress=callback,
            output_interval=interval,
            every_step=sim.output_names(),  # the metrics read every step of these
            realtime=realtime,
        )
    except CosimError as exc:
        problem = parameter_problem(exc.instance or "", exc.fmu_log, scenario.path)
        if problem is not None:  # the FMU found a bad value: say it in the file's words
            raise ScenarioError(problem) from exc
        raise
    finally:
        if bar is not None:
            bar.close()
    assert sim.every_step_result is not None
    # The car driver's perception is a filter: computed from every step, then recorded.
    pf, pw = car_perception(sim.every_step_result)
    result = _add_car_perception(sim.every_step_result, pf, pw)
    k = sim.recorded_steps(interval)
    recorded = _add_car_perception(rows, pf[k], pw[k])
    metrics, violations = compute_metrics(result, scenario.hexapod_parameters)
    metrics["faults"] = fault_metrics(result, sim.discards)
    wall = _time.perf_counter() - t_start
    metrics["scenario"] = {
        "name": scenario.name,
        "file": str(scenario.path) if scenario.path else None,
        "step_size": scenario.step_size,
        "stop_time": sim.stop_time,
        "n_steps": sim.n_steps,
        "wall_time_s": wall,
        "algorithm": scenario.parameters.get("Cueing", {}).get("algorithm", "classical"),
        "output_interval": interval if interval is not None else sim.step_size,
        "results_format": results_format,
    }
    metrics["timing"] = sim.timing

    out.mkdir(parents=True, exist_ok=True)  # only now: a run that failed leaves no folder
    stage = Path(out) / f".partial-{os.getpid()}"
    shutil.rmtree(stage, ignore_errors=True)
    stage.mkdir()
    files: dict[str, Path] = {}
    try:
        results_name = results_path(stage, results_format).name
        write_results(
            stage / results_name,
            recorded,
            metadata={
                "cueing.scenario": scenario.name,
                "cueing.step_size": repr(scenario.step_size),
                "cueing.output_interval": repr(metrics["scenario"]["output_interval"]),
            },
        )
        (stage / "metrics.json").write_text(
            json.dumps(_sanitize(metrics), indent=2, default=_json_default) + "\n"
        )
        if plot:
            write_run_figures(stage, result, metrics, scenario, fmus)
        for name in (results_name, "metrics.json", *FIGURE_FILES):
            src = stage / name
            if src.exists():
                os.replace(src, out / name)
                files[name] = out / name
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return RunResult(scenario, result, metrics, violations, files, wall, recorded)
