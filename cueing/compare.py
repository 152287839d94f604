"""The comparison study of Salisbury & Limebeer section 4: classical, LQG, MPC and NOC cueing
run through the FMU chain on one scenario, with one table and one Figure-1 style plot.

What each method is in the comparison (the choices are deliberate; see the report in
``comparison.md`` and ``tests/test_compare.py`` for what they give):

``classical``
    The documented default tuning from the neutral pose, with tilt coordination off
    (:data:`COMPARISON_SETTINGS`): the study is the paper's, in the longitudinal freedom
    (surge only, section 4), so that every run is inside the NOC's feasible set and eq. (12)
    compares like with like. With tilt (the library default) the classical washout's
    cost is lower than the surge-only NOC's (893.1 against 907.7 (m/s^2)^2 s measured): the
    pitch gives a sustained perceived force no surge motion can, which says that the NOC
    optimum is over the surge freedom, not that it is beaten.
``lqg``
    The documented default tuning, from the neutral pose (the LQG defaults are tuned there;
    prepositioned at the front, the default LQG overshoots the front stroke limit by its
    +0.034 m forward excursion, so it would need retuning, which the paper did by trial and
    error).
``mpc``
    The constant reference of eq. (5) (causal, what the FMU can do), prepositioned at 0.95
    of the front excursion (:func:`cueing.algorithms.mpc.prepositioned_pose`), with the
    control horizon equal to the prediction horizon as in the paper (section 4.3), both 10
    samples of 40 ms (0.4 s). The paper's 20 ms is not used: at 0.33 m/s the platform
    needs about 0.1 s to stop within the acceleration limit, so a 20 ms horizon cannot see
    the stroke end in time and the stroke constraint becomes infeasible. The library
    default (1.2 s / 0.8 s, the horizon of the speed benchmark) is the paper's compromise
    the other way: with the input zero beyond ``Hu`` (eq. 9) the plan must be slow at
    ``Hu`` to coast within the stroke, and a long horizon spreads the onset (section 4.3:
    "a longer prediction horizon ... will necessarily also affect the onset cue - making
    it weaker"); it uses 60 % of the rearward excursion, 0.4 s / 0.4 s uses 96 %.
``noc``
    Solved first for the scenario's vehicle motion (:func:`noc_motion`) with
    :func:`comparison_noc_parameters`, written as a trajectory file and replayed through
    the cueing FMU. Formulation: start at rest at the front stroke limit itself (0.999 of
    the front excursion, 0.27 mm from it; the paper: "constrained to begin the manoeuvre
    at the front of the workspace"), held at rest until the braking onset, end at rest at
    0.999 of the rear excursion (prepositioning, section 4.1), leg limits tightened by
    :data:`NOC_LIMIT_MARGINS`. Why not the library defaults (default braking, default
    platform, costs in (m/s^2)^2 s): with the free lead-in (``release_time = -inf``,
    903.2) the optimiser uses the 1 s cruise to run forward at full leg speed and reverse
    before braking, so "the velocity limit is reached first" holds trivially; released at
    the onset from 0.95 of the excursion (906.9) it spends a 3.6 m/s^2 wrong-way pulse at
    the onset on a 13 mm forward top-up to the front stroke limit, which then is the first
    limit touched. From the front limit itself (907.6) the lead-in is gone and the top-up
    shrinks to the last 0.27 mm, but it is still bought with a 20 ms wrong-way pulse of
    about 3.5 m/s^2 at the onset (a fraction of 1.0 is rejected by NOCParameters).

Cost (column ``noc_cost``): eq. (12), ``int (a_hat_car - a_hat_sim)^2 dt`` of the surge
perceived specific force of the car driver (``car.perceived_specific_force.x``) and the
simulator driver (``sim.perceived_specific_force.x``, from the achieved platform motion),
sampled from each run at the NOC solve grid (100 Hz, every 10th 1 ms sample) and
integrated with the trapezoidal rule: the same evaluation for every run, NOC included.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .scenario import Scenario, ScenarioError

__all__ = [
    "COLUMNS",
    "COMPARISON_ALGORITHMS",
    "COMPARISON_FILES",
    "COMPARISON_SETTINGS",
    "LAP_COLUMNS",
    "LAP_COMPARISON_FILES",
    "LAP_RUNS",
    "LAP_SEGMENTS",
    "NOC_LIMIT_MARGINS",
    "STRATEGIES",
    "SWITCHED_SETTINGS",
    "Comparison",
    "LapSegment",
    "braking_onset",
    "comparison_noc_parameters",
    "lap_noc_cost",
    "lap_stroke_margin",
    "noc_motion",
    "perceived_cost",
    "run_comparison",
    "solve_scenario_noc",
    "switched_algorithms",
]

COMPARISON_ALGORITHMS: tuple[str, ...] = ("classical", "lqg", "mpc", "noc")
#: Files of a study; ``comparison.png`` (Figure 1 style, baseline runs) needs the baseline
#: strategy, ``comparison_switched.png`` (Figure 5 style) the switched one.
COMPARISON_FILES: tuple[str, ...] = (
    "comparison.csv",
    "comparison.md",
    "comparison.png",
    "comparison_switched.png",
    "comparison_channels.png",
    "comparison_legs.png",
    "comparison.html",
)
#: ``strategy`` choices of :func:`run_comparison`.
STRATEGIES: tuple[str, ...] = ("baseline", "switched", "both")
#: Length of the onset window after the braking onset for ``onset_rms_error`` [s].
ONSET_WINDOW = 0.5
#: Switch time of the switched NOC (eq. 18) after the braking onset [s]: 1.5 s on the
#: default braking, after the onset cue (the causal methods switch at the velocity limit,
#: 1.23 s for the MPC).
NOC_SWITCH_DELAY = 0.5
#: NOC solve grid step and the grid all runs' costs are evaluated on [s].
COST_SAMPLE_TIME = 0.01
#: Margins of the NOC solve inside the platform's limits: (stroke [m] at each end, velocity
#: and acceleration fractions [-]). Two reasons: (1) the NOC imposes the leg limits at its
#: 100 Hz nodes only; replayed at 1 kHz, the convex leg length and the pose-dependent leg
#: velocity overshoot between nodes (default braking: by 29 um and 0.07 % without margins);
#: (2) the cueing FMU's safety layer (cueing.safety, margin 0.1) plans within 99 % of the
#: leg speed and requires every leg to be able to stop within the stroke at 90 % of the
#: leg acceleration limit; a trajectory planned closer to the limits is braked by it (seen
#: with 0.2 % margins: 1354 active samples, the braking adding up to 28 mm heave and 1.3 deg
#: pitch). The NOC is the best achievable cue *through our safety envelope*.
NOC_LIMIT_MARGINS: tuple[float, float, float] = (1e-4, 0.02, 0.12)
#: Cueing FMU parameters of each method in the comparison (module docstring), on top of
#: the scenario's ``[cueing]`` table.
#: ``safety.stroke_margin = 0`` in every run: the paper's study uses the whole stroke (the
#: NOC starts at 0.999 of the front excursion, inside the servo-tracking margin the
#: safety layer keeps by default), so that its numbers stay those of section 4.
_FULL_STROKE: dict[str, Any] = {"safety.stroke_margin": 0.0}
COMPARISON_SETTINGS: dict[str, dict[str, Any]] = {
    "classical": {"classical.enable_tilt": False, **_FULL_STROKE},
    "lqg": {**_FULL_STROKE},
    # the paper's surge problem: no move blocking (the MPC default of 4 is for six freedoms)
    "mpc": {"mpc.n_prediction": 10, "mpc.n_control": 10, "mpc.n_move_block": 1, **_FULL_STROKE},
    "noc": {**_FULL_STROKE},
}
#: Extra Cueing FMU parameters of the switched strategy (section 5), per causal method:
#: phase switching at the velocity limit (cueing.phases), and the method's miscue setting
#: (MPC: longer horizons for the miscue phase, 1.0 s instead of 0.4 s, and the
#: acceleration cost of the switched NOC's second phase: with the paper's unchanged cost
#: the 1.0 s horizon stops the platform mid-stroke, see cueing.algorithms.mpc, "Miscue
#: phase"). The switched NOC
#: is a different solve (cost eq. 17-18, :data:`NOC_SWITCH_DELAY`).
SWITCHED_SETTINGS: dict[str, dict[str, Any]] = {
    # the default LQG peaks at 0.88 of the leg speed: "reached" is 0.85 of it for the LQG
    "lqg": {"lqg.strategy": "switched", "phase.rule": "velocity", "phase.velocity_fraction": 0.85},
    "mpc": {
        "phase.rule": "velocity",
        "mpc.n_prediction_miscue": 25,
        "mpc.n_control_miscue": 25,
        "mpc.miscue_cost": "acceleration",
    },
    "noc": {},
}
#: Window and overlap of the lap NOC's receding windows [s] (:func:`lap_noc_parameters`):
#: the lap segments' (:data:`SEGMENT_NOC`). Measured on the sweeper segment (4.5 s): +0.37 %
#: six-channel cost against one solve (2622.61 against 2612.86) at a quarter of its CPU
#: (15.6 against 63.4 s); 10 s windows / 3 s overlap needed 100-250 iterations per window
#: of 1001 nodes (docs/noc6.md).
LAP_NOC_WINDOW = 1.5
LAP_NOC_OVERLAP = 0.5
#: Chunks of the lap NOC solved in parallel, one process each (``NOCParameters.chunks``,
#: ``workers``): 1, one chain of windows. Measured (docs/noc6.md, benchmarks/results/
#: noc_chunk_loss.json): on a 12 s segment two chunks gain wall time for a small loss, but
#: on the whole lap the join at the cut (41.8 s) fails on every attempt (the two plans'
#: tilts differ by more than the tilt-rate limit allows in a window), so the second chunk's
#: work is wasted and the rest is one chain anyway. Only manoeuvres of at least three
#: windows per chunk (9 s) are cut, so the lap segments (<= 6 s) never are.
LAP_NOC_CHUNKS = 1
#: IPOPT optimality tolerance of the lap NOC (scaled per window): 1e-6 instead of the
#: braking study's 1e-8 cut the iterations of a 2 s lap segment from 114 to 28 for +0.013 %
#: of its six-channel cost (docs/noc6.md).
LAP_NOC_TOLERANCE = 1e-6
#: IPOPT settings of the lap NOC: no MUMPS scaling and the approximate-minimum-fill
#: ordering (on a 2 s six-DOF segment they cut IPOPT's linear-system time per iteration
#: about 5x against the defaults, with the same iterates) and the adaptive barrier update
#: (fewer iterations and a slightly lower cost than the monotone one on both segments
#: measured). Figures: docs/noc6.md.
LAP_NOC_IPOPT_OPTIONS: dict[str, Any] = {
    "mumps_scaling": 0,
    "mumps_permuting_scaling": 0,
    "mumps_pivot_order": 2,
    "mu_strategy": "adaptive",
}
#: The lap NOC keeps ``sigma_min(J)`` at this multiple of the Cueing FMU's safety-layer floor
#: (``safety.singularity_margin``, default :data:`cueing.safety.SINGULARITY_MARGIN`) [-]:
#: the margin above it is for the layer's second check, at the stop pose of its leg brake
#: (R2 in :mod:`cueing.safety`) has its own term (:attr:`cueing.noc.NOCParameters.
#: singularity_stop_deceleration`); the 10 % are for the 1 kHz replay between the nodes.
#: With the floor alone (no stop term) the chicane segment's replay was held for R2 at
#: nodes up to sigma_min 0.200 (4235 samples), the sweeper's at none (3251 of 4500 samples
#: without any constraint); docs/noc6.md.
LAP_NOC_SINGULARITY_FACTOR = 1.1
#: Start/end of the comparison's NOC as a fraction of the single-axis excursions [-].
NOC_PREPOSITION_FRACTION = 0.999
#: |f_x| above which the car is braking, for the braking onset [m/s^2].
ONSET_THRESHOLD = 0.1

#: Table columns: name -> (unit, description).
COLUMNS: dict[str, tuple[str, str]] = {
    "algorithm": ("", "cueing algorithm"),
    "strategy": ("", "baseline, or switched (miscue reduction, section 5)"),
    "rms_perceived_error": ("m/s2", "RMS perceived surge specific-force error"),
    "peak_perceived_error": ("m/s2", "peak perceived surge specific-force error"),
    "correlation": ("1", "correlation of perceived surge, simulator vs car"),
    "delay": ("s", "lag of the perceived surge cue behind the car's (n/a: not found)"),
    "peak_false_cue_perceived": ("m/s2", "peak wrong-way perceived surge cue"),
    "peak_false_cue_cab": ("m/s2", "peak wrong-way cab surge specific force"),
    "false_cue_duration": ("s", "time the perceived false cue is above the threshold"),
    "stroke_utilisation_demand": ("1", "max leg stroke use, demand"),
    "velocity_utilisation_demand": ("1", "max leg velocity use, demand"),
    "acceleration_utilisation_demand": ("1", "max leg acceleration use, demand"),
    "stroke_utilisation_achieved": ("1", "max leg stroke use, achieved"),
    "velocity_utilisation_achieved": ("1", "max leg velocity use, achieved"),
    "acceleration_utilisation_achieved": ("1", "max leg acceleration use, achieved"),
    "n_limit_violations": ("1", "(leg, limit) pairs exceeded by the demand"),
    "noc_cost": ("(m/s2)2 s", "eq. (12) of the run, 100 Hz grid"),
    "onset_rms_error": ("m/s2", "RMS perceived surge error over the first 0.5 s of braking"),
    "peak_miscue": ("m/s2", "peak surge acceleration demand that slows the platform"),
    "excursion_used": ("1", "largest surge excursion from the start over the stroke left"),
    "first_switch_time": ("s", "first onset -> miscue switch (phase output)"),
    "miscue_lower_bound": ("m/s2", "v^2/(2d) at the first switch: speed v, stroke d left"),
}


@dataclass
class Comparison:
    """Result of :func:`run_comparison`."""

    rows: list[dict[str, Any]]
    runs: dict[str, Any]  # algorithm -> cueing.runner.RunResult
    noc: Any  # cueing.noc.NOCResult (baseline)
    files: dict[str, Path] = field(default_factory=dict)
    noc_switched: Any = None  # cueing.noc.NOCResult of the switched cost

    def row(self, algorithm: str, strategy: str = "baseline") -> dict[str, Any]:
        return next(
            r for r in self.rows if r["algorithm"] == algorithm and r["strategy"] == strategy
        )

    def run(self, algorithm: str, strategy: str = "baseline") -> Any:
        """The run (:class:`cueing.runner.RunResult`) of one algorithm and strategy."""
        return self.runs[_label(algorithm, strategy)]


# ------------------------------------------------------------------ NOC preparation
def noc_motion(scenario: Scenario) -> Any:
    """The scenario's car motion built with the library (not the Vehicle FMU).

    ``source = "braking"``: :func:`cueing.vehicle.braking_manoeuvre` with the scenario's
    ``braking.*`` parameters, at the Vehicle FMU's ``dt``; ``"telemetry"``:
    :func:`cueing.vehicle.load_telemetry_csv`; ``"lap"``: :func:`cueing.lap.lap_motion` of
    the scenario's track, car and lap count (:meth:`Scenario.lap_setup`).
    """
    from . import vehicle

    table = scenario.parameters.get("Vehicle", {})
    setup = scenario.lap_setup()
    if setup is not None:
        from .lap import lap_motion

        track, car, count = setup
        motion = lap_motion(track, car, laps=count, dt=float(table.get("dt", 1e-3)))
        t = np.asarray(motion.time)
        stop = math.inf if scenario.stop_time is None else scenario.stop_time
        if scenario.start_time > float(t[0]) or stop < float(t[-1]):
            # a lap segment [start_time, stop_time] (the FMU chain's time span)
            k = (t >= scenario.start_time - 1e-9) & (t <= stop + 1e-9)
            motion = vehicle.VehicleMotion(
                np.asarray(motion.time)[k],
                np.asarray(motion.specific_force)[k],
                np.asarray(motion.angular_velocity)[k],
                np.asarray(motion.lap_distance)[k],
                np.asarray(motion.speed)[k],
            )
        return motion
    if table.get("source", "braking") == "telemetry":
        assert scenario.telemetry_file is not None
        return vehicle.load_telemetry_csv(scenario.telemetry_file)
    known = {f.name for f in dataclasses.fields(vehicle.BrakingManoeuvre)}
    kwargs: dict[str, float] = {}
    for key, value in table.items():
        if key.startswith("braking."):
            name = key[len("braking.") :]
            if name not in known:
                raise ScenarioError(
                    f"{scenario.path}: [vehicle] {key}: unknown parameter, expected one of "
                    f"{sorted('braking.' + k for k in known)}"
                )
            kwargs[name] = value
    try:
        params = vehicle.BrakingManoeuvre(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"{scenario.path}: [vehicle] braking.{exc}") from exc
    return vehicle.braking_manoeuvre(params, dt=float(table.get("dt", 1e-3)))


def braking_onset(motion: Any) -> float:
    """Time of the first sample at which the car's |f_x| exceeds :data:`ONSET_THRESHOLD`."""
    fx = np.abs(np.asarray(motion.specific_force)[:, 0])
    above = np.flatnonzero(fx > ONSET_THRESHOLD)
    if above.size == 0:
        return float(motion.time[0])
    return float(motion.time[above[0]])


def comparison_noc_parameters(motion: Any) -> Any:
    """NOC formulation of the comparison (module docstring): at rest at the front stroke
    limit until the braking onset, end at rest at the rear, 100 Hz."""
    from .noc import NOCParameters

    onset = braking_onset(motion)
    # hold on every interval that ends at or before the last 100 Hz node before the onset
    release = math.floor(onset / COST_SAMPLE_TIME + 1e-9) * COST_SAMPLE_TIME
    return NOCParameters(
        sample_time=COST_SAMPLE_TIME,
        preposition_fraction=NOC_PREPOSITION_FRACTION,
        release_time=release if release > float(motion.time[0]) else -math.inf,
        end_condition="rear_at_rest",
    )


def lap_safety_layer(scenario: Scenario | None = None) -> Any:
    """The safety layer of the scenario's Cueing FMU (its hexapod, step, ``safety.margin``,
    ``safety.singularity_margin`` and stroke margin; the defaults without a scenario), whose
    singularity floor and leg brake the lap NOC plans against."""
    from .hexapod import default_hexapod, hexapod_from_parameters
    from .safety import SINGULARITY_MARGIN, SafetyLayer

    if scenario is None:
        return SafetyLayer(default_hexapod(), 0.001, singularity_margin=SINGULARITY_MARGIN)
    cueing = scenario.parameters.get("Cueing", {})
    return SafetyLayer(
        hexapod_from_parameters(scenario.hexapod_parameters),
        float(scenario.step_size),
        margin=float(cueing.get("safety.margin", 0.1)),
        singularity_margin=float(cueing.get("safety.singularity_margin", SINGULARITY_MARGIN)),
        stroke_margin=lap_stroke_margin(scenario),
    )


def lap_noc_parameters(layer: Any = None) -> Any:
    """NOC formulation of a lap (``source = "lap"``): all six freedoms, the tilt-rate limit,
    ``sigma_min(J)`` at :data:`LAP_NOC_SINGULARITY_FACTOR` times the floor of the safety
    layer `layer` (default :func:`lap_safety_layer` without a scenario) and above it at the
    stop pose of its leg brake (``singularity_stop_deceleration = layer.a_brake``),
    at rest at the front stroke at the start (prepositioning), at rest at the end, 100 Hz,
    receding windows of :data:`LAP_NOC_WINDOW` s overlapping by :data:`LAP_NOC_OVERLAP` s,
    :data:`LAP_NOC_TOLERANCE`, :data:`LAP_NOC_IPOPT_OPTIONS`, compiled derivatives, and
    :data:`LAP_NOC_CHUNKS` chunks on as many processes (the losses of each choice against
    one tight solve: docs/noc6.md). Independent pieces at the
    braking onsets on two processes (``rest_points = "braking"``, ``workers = 2`` in a
    scenario's ``[noc]`` table) halve the wall time but cost +9 % on the segment measured,
    so they are not the default."""
    from .hexapod import POSE_AXES
    from .noc import NOCParameters

    layer = lap_safety_layer() if layer is None else layer
    return NOCParameters(
        sample_time=COST_SAMPLE_TIME,
        freedoms=POSE_AXES,
        singularity_margin=min(LAP_NOC_SINGULARITY_FACTOR * layer.singularity_margin, 0.99),
        singularity_stop_deceleration=float(layer.a_brake),
        end_condition="at_rest",
        window=LAP_NOC_WINDOW,
        overlap=LAP_NOC_OVERLAP,
        chunks=LAP_NOC_CHUNKS,
        workers=LAP_NOC_CHUNKS,
        compiled=True,
        tolerance=LAP_NOC_TOLERANCE,
        ipopt_options=dict(LAP_NOC_IPOPT_OPTIONS),
    )


def lap_stroke_margin(scenario: Scenario) -> float:
    """The stroke margin [m] of the scenario's Cueing FMU, as the FMU derives it: its
    ``safety.stroke_margin`` if >= 0, else (the default, -1) the servo's tracking margin
    (:func:`cueing.platform.servo_tracking_margin`) of the scenario's ``servo.bandwidth``,
    ``servo.damping`` and hexapod ``max_velocity`` (7.4 mm for the defaults)."""
    from .hexapod import hexapod_from_parameters
    from .platform import ServoParameters
    from .safety import resolve_stroke_margin

    cueing = scenario.parameters.get("Cueing", {})
    defaults = ServoParameters()
    servo = ServoParameters(
        bandwidth=float(cueing.get("servo.bandwidth", defaults.bandwidth)),
        damping=float(cueing.get("servo.damping", defaults.damping)),
    )
    value = cueing.get("safety.stroke_margin")
    platform = hexapod_from_parameters(scenario.hexapod_parameters)
    return resolve_stroke_margin(None if value is None else float(value), platform, servo)


def solve_scenario_noc(scenario: Scenario, params: Any = None, progress: bool = False) -> Any:
    """Solve the NOC for the scenario's motion and platform (``[hexapod]`` table).

    Raises :class:`cueing.noc.NOCSolverError` if IPOPT does not converge.
    """
    from .hexapod import hexapod_from_parameters
    from .noc import solve_noc

    if scenario.start_time != 0.0 and scenario.lap_setup() is None:
        raise ScenarioError(
            f"{scenario.path}: [scenario] start_time: got {scenario.start_time!r}, the NOC "
            "replay starts at the motion's first sample and needs start_time = 0 (a lap "
            "segment may start later: its motion is cut at start_time)"
        )
    if scenario.lap_setup() is not None:
        k = scenario.start_time / COST_SAMPLE_TIME
        if abs(k - round(k)) > 1e-6:
            raise ScenarioError(
                f"{scenario.path}: [scenario] start_time: got {scenario.start_time!r}, a lap "
                f"segment's NOC needs a multiple of its {COST_SAMPLE_TIME} s grid (the replay "
                "starts at the first node)"
            )
    motion = noc_motion(scenario)
    if params is None:
        base = (
            lap_noc_parameters(lap_safety_layer(scenario))
            if scenario.lap_setup() is not None
            else comparison_noc_parameters(motion)
        )
        params = dataclasses.replace(base, **scenario.noc)
    try:
        hexapod = hexapod_from_parameters(scenario.hexapod_parameters)
        lim = hexapod.limits
        stroke_m, vel_f, acc_f = NOC_LIMIT_MARGINS
        if scenario.lap_setup() is not None:
            # a lap runs with the Cueing FMU's stroke margin (the comparison's causal runs
            # keep it): the NOC plans inside the same envelope
            stroke_m = max(stroke_m, lap_stroke_margin(scenario))
        tightened = hexapod_from_parameters(
            {
                **scenario.hexapod_parameters,
                "min_length": lim.min_length + stroke_m,
                "max_length": lim.max_length - stroke_m,
                "max_velocity": lim.max_velocity * (1.0 - vel_f),
                "max_acceleration": lim.max_acceleration * (1.0 - acc_f),
            }
        )
    except ValueError as exc:
        raise ScenarioError(f"{scenario.path}: [hexapod] {exc}") from exc
    return solve_noc(motion, tightened, params, progress=progress)


# ------------------------------------------------------------------ metrics
def perceived_cost(result: NDArray[np.void], sample_time: float = COST_SAMPLE_TIME) -> float:
    """Eq. (12) of a recorded run on the grid ``t = k sample_time`` (trapezoid) [(m/s^2)^2 s].

    The run's samples at multiples of ``sample_time`` are used (the run's step must divide
    it).
    """
    t = np.asarray(result["time"], dtype=float)
    h = float(t[1] - t[0])
    stride = round(sample_time / h)
    if stride < 1 or not math.isclose(stride * h, sample_time, rel_tol=1e-9):
        raise ValueError(
            f"sample_time: got {sample_time!r} s, expected a multiple of the run's step {h!r} s"
        )
    e = result["car.perceived_specific_force.x"] - result["sim.perceived_specific_force.x"]
    e2 = np.asarray(e[::stride], dtype=float) ** 2
    if e2.size < 2:
        return 0.0
    return float(sample_time * (e2.sum() - 0.5 * (e2[0] + e2[-1])))


def _label(algorithm: str, strategy: str) -> str:
    """Key of a run in :attr:`Comparison.runs` and its output subfolder."""
    return algorithm if strategy == "baseline" else f"{algorithm}-{strategy}"


def switched_algorithms() -> tuple[str, ...]:
    """Comparison methods with a switched strategy (:data:`SWITCHED_SETTINGS`): the LQG's
    two filters, the MPC's horizon switching and the NOC's switched cost."""
    return tuple(SWITCHED_SETTINGS)


def miscue_metrics(result: NDArray[np.void], hexapod: Any, onset: float) -> dict[str, float]:
    """The miscue-reduction columns of one run (:data:`COLUMNS`).

    ``onset_rms_error``: RMS of the perceived surge error over ``[onset, onset +
    ONSET_WINDOW)``; ``peak_miscue``: largest surge acceleration demand opposing the demand
    velocity (the platform being slowed, section 4.1); ``excursion_used``: the largest
    surge excursion of the demand from its start, over the single-axis surge stroke left
    from the start in that direction (1: the cue took the platform to the end of the
    workspace); ``first_switch_time``: first sample
    computed in the miscue phase (``phase`` output), NaN if none; ``miscue_lower_bound``:
    ``v^2 / (2 d)`` with the demand speed ``v`` and the stroke ``d`` left before the
    single-axis surge excursion in the direction of motion at that sample: the smallest
    constant deceleration that stops the platform inside the stroke.
    """
    t = np.asarray(result["time"], dtype=float)
    e = result["car.perceived_specific_force.x"] - result["sim.perceived_specific_force.x"]
    win = (t >= onset) & (t < onset + ONSET_WINDOW)
    a = np.asarray(result["demand.acceleration.surge"], dtype=float)
    v = np.asarray(result["demand.velocity.surge"], dtype=float)
    x = np.asarray(result["demand.pose.surge"], dtype=float)
    slowing = a * v < 0.0
    env = hexapod.single_axis_envelope()
    lo, hi = float(env[0, 0]), float(env[0, 1])
    out = {
        "onset_rms_error": float(np.sqrt(np.mean(np.square(e[win])))) if win.any() else math.nan,
        "peak_miscue": float(np.max(np.abs(a[slowing]))) if slowing.any() else 0.0,
        "excursion_used": _excursion_used(x, lo, hi),
        "first_switch_time": math.nan,
        "miscue_lower_bound": math.nan,
    }
    if "phase" in (result.dtype.names or ()):
        miscue = np.flatnonzero(np.asarray(result["phase"]) == 1)
        if miscue.size:
            k = int(miscue[0])
            out["first_switch_time"] = float(t[k])
            d = (hi - x[k]) if v[k] > 0.0 else (x[k] - lo)
            out["miscue_lower_bound"] = float(v[k] ** 2 / (2.0 * d)) if d > 0.0 else math.inf
    return out


def _excursion_used(x: NDArray[np.float64], lo: float, hi: float) -> float:
    k = int(np.argmax(np.abs(x - x[0])))
    dx = float(x[k] - x[0])
    room = (hi - float(x[0])) if dx > 0.0 else (float(x[0]) - lo)
    return abs(dx) / room if room > 0.0 else math.nan


def _row(
    algorithm: str,
    strategy: str,
    metrics: dict[str, Any],
    result: NDArray[np.void],
    hexapod: Any,
    onset: float,
) -> dict[str, Any]:
    p = metrics["axes"]["perceived_specific_force.x"]
    cab = metrics["axes"]["specific_force.x"]
    ud, ua = metrics["utilisation_demand"], metrics["utilisation_achieved"]
    row: dict[str, Any] = {
        "algorithm": algorithm,
        "strategy": strategy,
        "rms_perceived_error": p["rms_error"],
        "peak_perceived_error": p["peak_error"],
        "correlation": p["correlation"],
        "delay": p["delay"],
        "peak_false_cue_perceived": p["peak_false_cue"],
        "peak_false_cue_cab": cab["peak_false_cue"],
        "false_cue_duration": p["false_cue_duration"],
        "n_limit_violations": int(metrics["n_limit_violations"]),
        "noc_cost": perceived_cost(result),
        **miscue_metrics(result, hexapod, onset),
    }
    for k in ("stroke", "velocity", "acceleration"):
        row[f"{k}_utilisation_demand"] = ud[k]
        row[f"{k}_utilisation_achieved"] = ua[k]
    return {c: row[c] for c in COLUMNS}


def _csv_text(rows: Sequence[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(COLUMNS), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue()


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        if not math.isfinite(v):
            return "n/a"
        return f"{v:.4g}"
    return str(v)


def markdown_table(rows: Sequence[dict[str, Any]], title: str = "") -> str:
    """The comparison as a markdown table (one row per run) with a legend of the columns."""
    head = [f"{c} [{u}]" if u else c for c, (u, _) in COLUMNS.items()]
    lines = [f"# {title}\n"] if title else []
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" * len(head))
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r[c]) for c in COLUMNS) + " |")
    lines.append("")
    for c, (u, d) in COLUMNS.items():
        lines.append(f"- `{c}`{f' [{u}]' if u else ''}: {d}")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ the study
def _scenario_for(scenario: Scenario, algorithm: str, extra: dict[str, Any]) -> Scenario:
    params = {k: dict(v) for k, v in scenario.parameters.items()}
    # the scenario's [cueing] table (tuning, dt, hexapod.*) with the algorithm selected
    params.setdefault("Cueing", {}).update(algorithm=algorithm, **extra)
    return dataclasses.replace(scenario, name=f"{scenario.name}-{algorithm}", parameters=params)


@contextlib.contextmanager
def _staged(out: Path) -> Iterator[tuple[Path, list[str]]]:
    """A staging folder inside ``out`` for a comparison's files and the list of their names
    to publish: on success each named file is moved into ``out`` (atomic renames), so a
    failed comparison leaves no half-written set; the folder is removed either way.
    Append each name once its file is complete in the folder."""
    stage = Path(tempfile.mkdtemp(prefix=".compare-", dir=out))
    names: list[str] = []
    try:
        yield stage, names
        for name in names:
            os.replace(stage / name, out / name)
    finally:
        with contextlib.suppress(OSError):
            shutil.rmtree(stage)


def _checked_fmu_dir(fmu_dir: Path | None, progress: bool) -> Path:
    """The FMUs' folder for every run of a comparison, built or checked once here (at most
    one line of output), so that each run only checks that the files are present."""
    from .runner import ensure_fmus

    return ensure_fmus(fmu_dir, quiet=not progress)["Cueing"].parent


def _run_one(
    scenario: Scenario,
    algorithm: str,
    extra: dict[str, Any],
    label: str,
    out: Path,
    fmu_dir: Path | None,
    progress: bool,
) -> Any:
    """One comparison run, ``label``, through the FMU chain into ``out/label``; a run that
    entered a fault mode raises :class:`ScenarioError` (no comparison from a faulted run)."""
    from .runner import run_scenario

    scn = _scenario_for(scenario, algorithm, extra)
    scn = dataclasses.replace(scn, name=f"{scenario.name}-{label}")
    run = run_scenario(scn, out / label, fmu_dir=fmu_dir, progress=progress, plot=False)
    faulted = run.metrics["faults"]["fmi_warnings"] + run.metrics["faults"]["fmi_discards"]
    if faulted:
        d = faulted[0]
        raise ScenarioError(
            f"comparison run {label} entered a fault mode at t = {d['time']:.6g} s "
            f"(FMU {d['fmu']}: {d['message']}): no comparison from a faulted run"
        )
    return run


def _channels_legs_report(
    stage: Path,
    runs: dict[str, Any],
    rows: Sequence[dict[str, Any]],
    scenario: Scenario,
    fmu_dir: Path | None,
    *,
    channels_title: str,
    legs_title: str,
    report_title: str,
) -> list[str]:
    """The files every comparison writes into ``stage`` (braking and lap alike): the
    per-channel figure, the leg-space figure and ``comparison.html``; returns their names."""
    from .report import channels_figure, leg_figure
    from .report_html import comparison_report
    from .runner import ensure_fmus

    results = {label: r.result for label, r in runs.items()}
    channels_figure(results, stage / "comparison_channels.png", title=channels_title)
    leg_figure(
        results,
        stage / "comparison_legs.png",
        next(iter(runs.values())).metrics["limits"],
        title=legs_title,
    )
    comparison_report(
        stage / "comparison.html",
        report_title,
        rows,
        runs,
        fmus=ensure_fmus(fmu_dir, quiet=True),
        scenario_file=str(scenario.path) if scenario.path else None,
    )
    return ["comparison_channels.png", "comparison_legs.png", "comparison.html"]


def run_comparison(
    scenario: Scenario,
    out_dir: str | Path,
    fmu_dir: Path | None = None,
    progress: bool = True,
    algorithms: Sequence[str] = COMPARISON_ALGORITHMS,
    noc_result: Any = None,
    log: Callable[[str], None] | None = None,
    strategy: str = "baseline",
) -> Comparison:
    """Run the comparison study and write its outputs into ``out_dir``.

    ``strategy``: ``"baseline"`` (section 4: each method as it is), ``"switched"`` (section
    5: the miscue-reduction strategy of each method that has one, :func:`switched_algorithms`)
    or ``"both"``; the table has one row per (algorithm, strategy).

    Writes ``<algorithm>[-switched]/results.parquet`` and ``metrics.json`` per run,
    ``noc_trajectory.npz`` / ``noc_switched_trajectory.npz`` (when ``noc`` is compared), and
    ``comparison.csv``, ``comparison.md``, ``comparison.png`` (baseline runs, Figure 1
    style) and ``comparison_switched.png`` (switched runs over their baselines, dotted, with
    the switch times, Figure 5 style). The comparison files are removed at the start and
    staged in a hidden folder, moved into place only when every run has succeeded, so a
    failed study never leaves a table that looks complete.

    ``noc_result``: a solved baseline :class:`cueing.noc.NOCResult` for this scenario to
    reuse (otherwise it is solved with :func:`comparison_noc_parameters`).
    """
    from .algorithms.mpc import prepositioned_pose
    from .hexapod import hexapod_from_parameters
    from .report import figure1

    if scenario.lap_setup() is not None:  # a lap: the six-DOF comparison
        if strategy != "baseline":
            raise ValueError(
                f"strategy: got {strategy!r}, a lap comparison has the baseline strategy only"
            )
        return run_lap_comparison(scenario, out_dir, fmu_dir, progress, log=log)
    say = log or (lambda _msg: None)
    unknown = [a for a in algorithms if a not in COMPARISON_ALGORITHMS]
    if unknown:
        raise ValueError(f"algorithms: got {unknown}, expected any of {COMPARISON_ALGORITHMS}")
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy: got {strategy!r}, expected one of {STRATEGIES}")
    strategies = ("baseline", "switched") if strategy == "both" else (strategy,)
    plan = [(a, "baseline") for a in algorithms if "baseline" in strategies]
    if "switched" in strategies:
        plan += [(a, "switched") for a in algorithms if a in switched_algorithms()]
        if not any(st == "switched" for _, st in plan):
            raise ValueError(
                f"algorithms: got {list(algorithms)}, none has a switched strategy "
                f"(expected any of {switched_algorithms()})"
            )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for name in COMPARISON_FILES:
        (out / name).unlink(missing_ok=True)
    fmu_dir = _checked_fmu_dir(fmu_dir, progress)
    try:
        hexapod = hexapod_from_parameters(scenario.hexapod_parameters)
    except ValueError as exc:
        raise ScenarioError(f"{scenario.path}: [hexapod] {exc}") from exc
    motion = noc_motion(scenario)
    onset = braking_onset(motion)

    nocs: dict[str, Any] = {}
    files_of = {"baseline": "noc_trajectory.npz", "switched": "noc_switched_trajectory.npz"}
    for st in strategies:
        if ("noc", st) not in plan:
            continue
        if st == "baseline" and noc_result is not None:
            result = noc_result
        else:
            params = dataclasses.replace(comparison_noc_parameters(motion), **scenario.noc)
            if st == "switched":
                params = dataclasses.replace(
                    params, cost="switched", switch_time=onset + NOC_SWITCH_DELAY
                )
            say(f"solving the {st} NOC problem ...")
            result = solve_scenario_noc(scenario, params, progress=progress)
        result.save(out / files_of[st])
        nocs[st] = result
        say(
            f"NOC ({st}): {result.status}, {result.iterations} iterations, tracking cost "
            f"{result.tracking_cost:.4g} (m/s^2)^2 s, wrote {out / files_of[st]}"
        )

    runs: dict[str, Any] = {}
    rows: list[dict[str, Any]] = []
    for algorithm, st in plan:
        extra = dict(COMPARISON_SETTINGS[algorithm])
        if st == "switched":
            extra.update(SWITCHED_SETTINGS[algorithm])
        if algorithm == "mpc":
            extra["initial_pose.surge"] = float(prepositioned_pose(hexapod)[0])
        if algorithm == "noc":
            extra["noc.trajectory_file"] = str((out / files_of[st]).resolve())
        label = _label(algorithm, st)
        run = _run_one(scenario, algorithm, extra, label, out, fmu_dir, progress)
        runs[label] = run
        rows.append(_row(algorithm, st, run.metrics, run.result, hexapod, onset))
        say(f"{label}: done in {run.wall_time:.1f} s")

    env = hexapod.single_axis_envelope()
    vel = hexapod.single_axis_velocity_limits()
    acc = hexapod.single_axis_acceleration_limits()
    limits = {
        "displacement": (float(env[0, 0]), float(env[0, 1])),
        "velocity": (-float(vel[0]), float(vel[0])),
        "acceleration": (-float(acc[0]), float(acc[0])),
    }
    with _staged(out) as (stage, names):
        (stage / "comparison.csv").write_text(_csv_text(rows))
        (stage / "comparison.md").write_text(
            markdown_table(rows, f"Cueing comparison: {scenario.name}")
        )
        written = ["comparison.csv", "comparison.md"]
        base = [a for a, st in plan if st == "baseline"]
        if base:
            figure1(
                {a: runs[a].result for a in base},
                stage / "comparison.png",
                limits=limits,
                title=f"{scenario.name}: {', '.join(base)}",
            )
            written.append("comparison.png")
        switched = [a for a, st in plan if st == "switched"]
        if switched:
            first = {
                r["algorithm"]: r["first_switch_time"] for r in rows if r["strategy"] == "switched"
            }
            figure1(
                {a: runs[_label(a, "switched")].result for a in switched},
                stage / "comparison_switched.png",
                limits=limits,
                title=(
                    f"{scenario.name}: improved miscues (switched strategy; baseline dotted, "
                    "first switch dashed)"
                ),
                baselines={a: runs[a].result for a in switched if a in runs},
                switches={a: [first[a]] for a in switched if math.isfinite(first[a])},
            )
            written.append("comparison_switched.png")
        written += _channels_legs_report(
            stage,
            runs,
            rows,
            scenario,
            fmu_dir,
            channels_title=f"{scenario.name}: perceived motion per channel, every run",
            legs_title=f"{scenario.name}: leg space, every run",
            report_title=f"Cueing comparison: {scenario.name}",
        )
        names.extend(written)
    files = {name: out / name for name in names}
    return Comparison(rows, runs, nocs.get("baseline"), files, nocs.get("switched"))


# ------------------------------------------------------------------ laps (six DOF)
#: The lap comparison's runs: label -> (Cueing FMU algorithm, extra FMU parameters).
#: Classical with tilt coordination (library default), LQG with the coupled six-freedom
#: ``LAP_TUNING`` (docs/lqg-six-dof.md), the coupled MPC with its ``LAP_TUNING`` (heave
#: held, :data:`cueing.algorithms.mpc.LAP_TUNING`) with the constant reference (eq. 5) and
#: with the lap preview (docs/mpc-6dof.md), the six-DOF NOC.
LAP_RUNS: dict[str, tuple[str, dict[str, Any]]] = {
    "classical": ("classical", {}),
    "lqg": ("lqg", {}),  # LAP_TUNING added in _lap_settings
    "mpc": ("mpc", {}),  # LAP_TUNING added in _lap_settings
    "mpc-preview": ("mpc", {"mpc.preview": "lap"}),
    "noc": ("noc", {}),
}
#: Perceived channels of the lap table: name -> metrics axis (cueing.runner metrics).
LAP_CHANNELS: dict[str, str] = {
    "x": "perceived_specific_force.x",
    "y": "perceived_specific_force.y",
    "z": "perceived_specific_force.z",
    "roll": "perceived_angular_velocity.x",
    "pitch": "perceived_angular_velocity.y",
    "yaw": "perceived_angular_velocity.z",
}
LAP_COLUMNS: dict[str, tuple[str, str]] = {
    "algorithm": ("", "cueing run (mpc-preview: MPC with the lap preview)"),
    **{
        k: v
        for ch, axis in LAP_CHANNELS.items()
        for k, v in (
            (
                f"rms_perceived_error_{ch}",
                ("m/s2" if ch in "xyz" else "rad/s", f"RMS error of {axis}"),
            ),
            (f"correlation_{ch}", ("1", f"correlation of {axis}, simulator vs car")),
            (
                f"peak_false_cue_{ch}",
                ("m/s2" if ch in "xyz" else "rad/s", f"peak wrong-way {axis}"),
            ),
        )
    },
    "n_limit_violations": ("1", "(leg, limit) pairs exceeded by the demand"),
    "n_achieved_limit_violations": ("1", "(leg, limit) pairs exceeded by the achieved motion"),
    "end_stop_hits": ("1", "platform end-stop hits"),
    "stroke_utilisation_achieved": ("1", "max leg stroke use, achieved"),
    "safety_active_samples": ("1", "samples at which the Cueing FMU's safety layer acted"),
    "safety_singularity_samples": (
        "1",
        "of those, samples held off a near-singular pose (safety.singularity_margin)",
    ),
    "noc_cost": (
        "(m/s2)2 s",
        "six-channel eq. (12), cueing.noc.noc_cost: weight 1 on x, y, z, ROTATION_WEIGHT "
        "= 10.54 (m/s2)2/(rad/s)2 on roll, pitch, yaw; 100 Hz grid",
    ),
    "planned_cost": (
        "(m/s2)2 s",
        "noc row: the same cost of the NOC's own solution (its perception of the planned "
        "motion, before the FMU chain and its safety layer); n/a for the causal runs",
    ),
}


#: Files of a lap comparison (:func:`run_lap_comparison`), beside each run's folder.
LAP_COMPARISON_FILES: tuple[str, ...] = (
    "comparison.csv",
    "comparison.md",
    "comparison_lap.png",
    "comparison_channels.png",
    "comparison_legs.png",
    "comparison.html",
)


def _span(runs: dict[str, Any]) -> str:
    t = next(iter(runs.values())).result["time"]
    return f"{float(t[0]):.2f}-{float(t[-1]):.2f} s"


@dataclass(frozen=True)
class LapSegment:
    """A lap segment of the six-DOF findings (:data:`LAP_SEGMENTS`): ``[start, stop]`` s of
    the first flying lap of a circuit, chosen to start on a straight (car and simulator
    driver both at rest in the perception's steady state) and to hold real cornering."""

    circuit: str  # "" = the built-in track; else a racing line <circuit>_raceline.csv
    start: float  # [s], a multiple of the NOC grid
    stop: float  # [s]
    what: str
    car: str = ""  # a cueing.lap.CARS name; "" = the LapCar defaults

    def scenario_text(self, name: str, noc: dict[str, Any] | None = None) -> str:
        """The segment as a scenario file (TOML); a real circuit's racing line is found in
        :func:`cueing.io.track_data_dir` (ScenarioError if there is none)."""
        from .io import track_data_dir

        lines = [
            "[scenario]",
            f'name = "{name}"',
            "step_size = 0.001",
            f"start_time = {self.start!r}",
            f"stop_time = {self.stop!r}",
            "[vehicle]",
            'source = "lap"',
            "lap.count = 1",
        ]
        if self.car:
            lines.append(f'lap.car = "{self.car}"')
        if self.circuit:
            folder = track_data_dir()
            path = None if folder is None else folder / f"{self.circuit}_raceline.csv"
            if path is None or not path.is_file():
                raise ScenarioError(
                    f"lap segment {name}: no racing line {self.circuit}_raceline.csv "
                    "(set CUEING_TRACK_DATA to the folder of the circuit files)"
                )
            lines.append(f"lap.track_file = {str(path)!r}".replace("'", '"'))
        lines += ["[cueing]", "[hexapod]", "[platform]"]
        if noc:
            lines.append("[noc]")
            lines += [f"{k} = {v!r}" for k, v in noc.items()]
        return "\n".join(lines) + "\n"


#: The segments of the six-DOF findings (README, tests/test_compare_lap.py): the built-in
#: lap's sweeper and chicane, and the first braking-and-cornering sequence of each real
#: circuit (TUMFTM racing lines, the 2024 F1 car). Times on the lap of cueing.lap.lap_motion.
LAP_SEGMENTS: dict[str, LapSegment] = {
    "sweeper": LapSegment("", 33.8, 38.3, "built-in lap: 250 m sweeper"),
    "chicane": LapSegment("", 17.5, 23.5, "built-in lap: braking into the chicane"),
    "monza": LapSegment("Monza", 8.0, 13.0, "Monza: braking into the first chicane", "f1_2024"),
    "catalunya": LapSegment("Catalunya", 7.5, 12.5, "Catalunya: turns 1-3", "f1_2024"),
    "suzuka": LapSegment("Suzuka", 6.0, 10.5, "Suzuka: turns 1-2", "f1_2024"),
}
#: NOC settings of the findings' segments (the scenario's ``[noc]`` table): receding
#: windows of 1.5 s overlapping by 0.5 s, IPOPT tolerance 1e-6. Measured on the sweeper
#: (library, default hexapod): tolerance 1e-8 took 857 IPOPT iterations / 129 s CPU for a
#: cost of 2618.59, 1e-6 took 225 / 31 s for 2622.16 (+0.14 %).
SEGMENT_NOC: dict[str, Any] = {"window": 1.5, "overlap": 0.5, "tolerance": 1e-6}


def lap_noc_cost(result: NDArray[np.void], sample_time: float = COST_SAMPLE_TIME) -> float:
    """Six-channel eq. (12) of a recorded run (:func:`cueing.noc.noc_cost`, its channel
    weights) on the run's samples at multiples of ``sample_time``."""
    from .noc import noc_cost

    t = np.asarray(result["time"], dtype=float)
    stride = round(sample_time / float(t[1] - t[0]))
    if stride < 1:
        raise ValueError(f"sample_time: got {sample_time!r} s, shorter than the run's step")
    names = [f"perceived_specific_force.{a}" for a in "xyz"]
    names += [f"perceived_angular_velocity.{a}" for a in "xyz"]
    ref = np.column_stack([result[f"car.{n}"] for n in names])[::stride]
    ach = np.column_stack([result[f"sim.{n}"] for n in names])[::stride]
    return noc_cost(t[::stride], ref, ach)


def _lap_row(label: str, metrics: dict[str, Any], result: NDArray[np.void]) -> dict[str, Any]:
    row: dict[str, Any] = {"algorithm": label}
    for ch, axis in LAP_CHANNELS.items():
        m = metrics["axes"][axis]
        row[f"rms_perceived_error_{ch}"] = m["rms_error"]
        row[f"correlation_{ch}"] = m["correlation"]
        row[f"peak_false_cue_{ch}"] = m["peak_false_cue"]
    row["n_limit_violations"] = int(metrics["n_limit_violations"])
    row["n_achieved_limit_violations"] = int(metrics["n_achieved_limit_violations"])
    row["end_stop_hits"] = int(metrics["end_stop_hits"])
    row["stroke_utilisation_achieved"] = metrics["utilisation_achieved"]["stroke"]
    safety = metrics.get("safety") or {}  # None without the safety outputs (older FMUs)
    row["safety_active_samples"] = int(safety.get("active_samples") or 0)
    row["safety_singularity_samples"] = int(safety.get("singularity_samples") or 0)
    row["noc_cost"] = lap_noc_cost(result)
    row["planned_cost"] = math.nan
    return row


def noc_planned_cost(noc: Any) -> float:
    """The six-channel cost (:func:`cueing.noc.noc_cost`) of a NOC solution as planned: its
    reference and achieved perception on its own grid."""
    from .noc import noc_cost

    if noc.reference_perception is None or noc.achieved_perception is None:
        return math.nan  # a file of format v1 holds no six-channel perception
    return noc_cost(noc.time, noc.reference_perception, noc.achieved_perception)


def _lap_settings(label: str) -> tuple[str, dict[str, Any]]:
    from .algorithms.lqg import LAP_TUNING
    from .algorithms.mpc import LAP_TUNING as MPC_LAP_TUNING

    algorithm, extra = LAP_RUNS[label]
    extra = dict(extra)
    if label == "lqg":
        extra.update({f"lqg.{k}": v for k, v in LAP_TUNING.items()})
    if algorithm == "mpc":
        extra.update({f"mpc.{k}": v for k, v in MPC_LAP_TUNING.items()})
    return algorithm, extra


def run_lap_comparison(
    scenario: Scenario,
    out_dir: str | Path,
    fmu_dir: Path | None = None,
    progress: bool = True,
    runs: Sequence[str] = tuple(LAP_RUNS),
    log: Callable[[str], None] | None = None,
) -> Comparison:
    """The six-DOF comparison on a lap scenario (``source = "lap"``; a segment ``[0,
    stop_time]`` if ``stop_time`` is set): :data:`LAP_RUNS` through the FMU chain, one row
    per run with :data:`LAP_COLUMNS`; writes ``<run>/results.parquet``, ``metrics.json``,
    ``noc_trajectory.npz``, ``comparison.csv`` and ``comparison.md`` (moved into place only
    when every run has succeeded), with the figures ``comparison_lap.png`` (each channel:
    the car driver's perceived cue against every run's, and the error),
    ``comparison_channels.png``, ``comparison_legs.png`` and ``comparison.html``
    (:data:`LAP_COMPARISON_FILES`)."""
    from .report import lap_comparison_figure

    say = log or (lambda _msg: None)
    unknown = [r for r in runs if r not in LAP_RUNS]
    if unknown:
        raise ValueError(f"runs: got {unknown}, expected any of {tuple(LAP_RUNS)}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for name in (*COMPARISON_FILES, *LAP_COMPARISON_FILES):
        (out / name).unlink(missing_ok=True)
    fmu_dir = _checked_fmu_dir(fmu_dir, progress)
    noc = None
    if "noc" in runs:
        say("solving the six-DOF lap NOC problem ...")
        noc = solve_scenario_noc(scenario, progress=progress)
        noc.save(out / "noc_trajectory.npz")
        say(f"NOC: {noc.status}, cost {noc.tracking_cost:.4g}")
    results: dict[str, Any] = {}
    rows: list[dict[str, Any]] = []
    for label in runs:
        algorithm, extra = _lap_settings(label)
        if label == "noc":
            extra["noc.trajectory_file"] = str((out / "noc_trajectory.npz").resolve())
        run = _run_one(scenario, algorithm, extra, label, out, fmu_dir, progress)
        results[label] = run
        rows.append(_lap_row(label, run.metrics, run.result))
        if label == "noc":
            rows[-1]["planned_cost"] = noc_planned_cost(noc)
        say(f"{label}: done in {run.wall_time:.1f} s")
    with _staged(out) as (stage, names):
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(LAP_COLUMNS), lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
        (stage / "comparison.csv").write_text(buf.getvalue())
        head = [f"{c} [{u}]" if u else c for c, (u, _) in LAP_COLUMNS.items()]
        lines = [f"# Six-DOF lap comparison: {scenario.name}\n", "| " + " | ".join(head) + " |"]
        lines.append("|" + "---|" * len(head))
        lines += ["| " + " | ".join(_fmt(r[c]) for c in LAP_COLUMNS) + " |" for r in rows]
        lines.append("")
        lines += [f"- `{c}`{f' [{u}]' if u else ''}: {d}" for c, (u, d) in LAP_COLUMNS.items()]
        (stage / "comparison.md").write_text("\n".join(lines) + "\n")
        recorded = {label: r.result for label, r in results.items()}
        segment = f"{scenario.name} ({_span(results)})"
        lap_comparison_figure(
            recorded,
            stage / "comparison_lap.png",
            title=f"{segment}: perceived motion, car driver against each method",
        )
        _channels_legs_report(
            stage,
            results,
            rows,
            scenario,
            fmu_dir,
            channels_title=f"{segment}: perceived motion and platform pose per channel",
            legs_title=f"{segment}: leg space, every run",
            report_title=f"Six-DOF lap comparison: {segment}",
        )
        names.extend(LAP_COMPARISON_FILES)
    return Comparison(rows, results, noc, {name: out / name for name in names})
