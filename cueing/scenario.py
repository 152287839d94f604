"""Scenario files: TOML, validated with errors that name the file, the table and the key.

A scenario names the run's timing and the parameters of each FMU of the chain::

    [scenario]
    name = "braking"                 # required: used in result files
    description = "..."              # optional
    step_size = 0.001                # communication step [s], default 0.001
    stop_time = 7.0                  # [s]; default: the telemetry's duration, or the
                                     # Vehicle FMU's DefaultExperiment stop time
    start_time = 0.0                 # [s], default 0

    [vehicle]                        # parameters of the Vehicle FMU, by FMU name
    source = "braking"               # "braking" (built-in manoeuvre), "lap" or "telemetry"
    telemetry_file = "laps/x.csv"    # for source = "telemetry"; relative to this file: a
                                     # replay CSV, or raw telemetry (CSV with units in the
                                     # header, archive JSON) imported by cueing.io.telemetry
    lap.track_file = "track.toml"    # for source = "lap": a track TOML (cueing.lap.load_track)
                                     # or a TUMFTM centre/racing line CSV (cueing.io.tracks);
                                     # relative to this file; default: the built-in track
    lap.car = "f1_2024"              # a named car (cueing.lap.CARS) as the defaults of the
                                     # lap.<field> keys; default: the LapCar defaults
    lap.count = 3                    # flying laps; stop_time default: their duration
                                     # (source = "lap" also sets the Cueing FMU's
                                     # mpc.preview_car and mpc.preview_track_file to this
                                     # car and track unless [cueing] sets them)

    [cueing]                         # parameters of the Cueing FMU
    algorithm = "classical"

    [hexapod]                        # parameters of the Hexapod FMU
    [platform]                       # parameters of the Platform FMU
    [noc]                            # the NOC problem of `cueing noc` / `cueing compare`:
    cost = "switched"                # any cueing.noc.NOCParameters field, over the
    switch_time = 1.5                # comparison formulation (compare.comparison_noc_parameters)
    [checks]
    constraints = true               # `cueing run --check` fails on a limit violation

FMU parameter names are checked against the FMUs' modelDescriptions when the run starts
(:class:`cueing.cosim.CoSimulation`); everything else is checked here.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["FMU_SECTIONS", "Scenario", "ScenarioError", "load_scenario"]

#: Scenario table -> FMU instance name.
FMU_SECTIONS: dict[str, str] = {
    "vehicle": "Vehicle",
    "cueing": "Cueing",
    "hexapod": "Hexapod",
    "platform": "Platform",
}
_SCENARIO_KEYS = {"name", "description", "step_size", "stop_time", "start_time"}
_CHECK_KEYS = {"constraints"}
_VEHICLE_SOURCES = ("braking", "lap", "telemetry")


class ScenarioError(ValueError):
    """A scenario file that cannot be run; the message names the file and the key."""


@dataclass(frozen=True)
class Scenario:
    """A validated scenario."""

    name: str
    path: Path | None
    step_size: float = 1e-3
    stop_time: float | None = None
    start_time: float = 0.0
    description: str = ""
    parameters: dict[str, dict[str, Any]] = field(default_factory=dict)
    check_constraints: bool = True
    #: ``[noc]`` table: NOCParameters fields overriding the comparison formulation.
    noc: dict[str, Any] = field(default_factory=dict)

    @property
    def hexapod_parameters(self) -> dict[str, float]:
        """The ``[hexapod]`` table: geometry and limit overrides of the default platform."""
        prefix = "hexapod."
        return {
            k[len(prefix) :]: v
            for k, v in self.parameters.get("Hexapod", {}).items()
            if k.startswith(prefix)
        }

    @property
    def telemetry_file(self) -> Path | None:
        value = self.parameters.get("Vehicle", {}).get("telemetry_file")
        return Path(value) if value else None

    def lap_setup(self) -> tuple[Any, Any, int] | None:
        """``(track, car, count)`` of a ``source = "lap"`` scenario (:mod:`cueing.lap`), the
        Vehicle FMU's inputs to :func:`cueing.lap.lap_motion`; None for other sources."""
        v = self.parameters.get("Vehicle", {})
        if v.get("source") != "lap":
            return None
        return _lap_setup(self.path or Path("<scenario>"), v)


#: [platform] keys the Cueing FMU takes as well (its default safety.stroke_margin).
_SERVO_OF_CUEING = ("servo.bandwidth", "servo.damping")


def _flatten(table: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": 1}}`` -> ``{"a.b": 1}`` (TOML dotted keys are FMU variable names)."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def _lap_setup(path: Path, vehicle: dict[str, Any]) -> tuple[Any, Any, int]:
    from dataclasses import fields

    from .io.tracks import load_any_track
    from .lap import LapCar, TrackError, default_track

    names = {f.name for f in fields(LapCar)}
    kwargs = {k[4:]: v for k, v in vehicle.items() if k.startswith("lap.") and k[4:] in names}
    try:
        car = LapCar(**kwargs)
    except ValueError as exc:
        raise _err(path, "[vehicle] lap." + str(exc).split(":")[0], str(exc)) from exc
    count = vehicle.get("lap.count", 1)
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise _err(path, "[vehicle] lap.count", f"got {count!r}, expected an integer >= 1")
    tf = vehicle.get("lap.track_file", "")
    try:
        track = load_any_track(tf) if tf else default_track()
    except (TrackError, ValueError) as exc:
        raise _err(path, "[vehicle] lap.track_file", str(exc)) from exc
    return track, car, count


def _edited_track(path: Path, track_file: Any, layout: Any) -> Path:
    """The TUMFTM file ``track_file`` edited to ``layout`` (:func:`cueing.io.layouts.
    apply_layout`), written once into a cache folder (``$TMPDIR/cueing-tracks/<hash>/``, the
    hash of the file, the layout and its edit) as a TUMFTM file the FMUs read as any other."""
    import hashlib
    import tempfile

    from .io.layouts import LAYOUT_EDITS
    from .io.tracks import load_any_track, read_tumftm_csv, write_tumftm_csv
    from .lap import TrackError

    key = "[vehicle] lap.track_layout"
    if not isinstance(layout, str) or not layout:
        raise _err(path, key, f"got {layout!r}, expected a layout name (e.g. '2023')")
    if not isinstance(track_file, str) or not track_file.lower().endswith(".csv"):
        raise _err(path, key, f"{layout!r} needs a TUMFTM .csv lap.track_file, got {track_file!r}")
    src = Path(track_file)
    try:
        points = read_tumftm_csv(src)
        edit = LAYOUT_EDITS.get((points.name, layout))
        digest = hashlib.sha256(src.read_bytes() + repr((layout, edit)).encode()).hexdigest()
        kind = src.stem.removeprefix(points.name)  # "_raceline", "_centreline", ...
        out = Path(tempfile.gettempdir()) / "cueing-tracks" / digest[:24]
        out = out / f"{points.name}-{layout}{kind}.csv"
        if not out.is_file():
            from .io.layouts import apply_layout

            write_tumftm_csv(apply_layout(points, layout), out)
        load_any_track(out)  # errors of the edited line now
    except (TrackError, ValueError) as exc:
        raise _err(path, key, str(exc)) from exc
    return out


def _replay_telemetry(path: Path, tpath: Path) -> Path:
    """``tpath`` itself if it is a replay CSV, else its import (:mod:`cueing.io.telemetry`:
    raw CSV with units, archive JSON) written once as a replay CSV into a cache folder
    (``$TMPDIR/cueing-telemetry``, named by the file's content hash)."""
    import hashlib
    import tempfile

    from .io.telemetry import import_telemetry, is_replay_csv
    from .vehicle import TelemetryError, write_telemetry_csv

    try:
        if is_replay_csv(tpath):
            return tpath
        digest = hashlib.sha256(tpath.read_bytes()).hexdigest()[:24]
        cache = Path(tempfile.gettempdir()) / "cueing-telemetry"
        out = cache / f"{tpath.stem}-{digest}.csv"
        if not out.is_file():
            cache.mkdir(parents=True, exist_ok=True)
            write_telemetry_csv(import_telemetry(tpath).motion, out)
    except (TelemetryError, OSError, UnicodeDecodeError, ValueError) as exc:
        raise _err(path, "[vehicle] telemetry_file", str(exc)) from exc
    return out


def _lap_car_preset(path: Path, vehicle: dict[str, Any]) -> None:
    """Expand ``lap.car = NAME`` (:data:`cueing.lap.CARS`) into the ``lap.<field>`` values
    the scenario does not set itself; the key itself is not an FMU parameter."""
    from dataclasses import fields

    from .lap import CARS

    name = vehicle.pop("lap.car", None)
    if name is None:
        return
    if name not in CARS:
        raise _err(path, "[vehicle] lap.car", f"got {name!r}, expected one of {sorted(CARS)}")
    car = CARS[name]
    for f in fields(car):
        vehicle.setdefault(f"lap.{f.name}", getattr(car, f.name))


def _override(path: Path, data: dict[str, Any], key: str, value: Any) -> None:
    """Set ``data[a][b][c] = value`` for ``key = "a.b.c"`` (TOML dotted keys)."""
    parts = key.split(".")
    if len(parts) < 2 or not all(parts):
        raise _err(path, f"override {key!r}", "expected 'table.key' (e.g. 'cueing.algorithm')")
    node = data
    for part in parts[:-1]:
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise _err(path, f"override {key!r}", f"{part!r} is a value, not a table")
        node = child
    node[parts[-1]] = value


def _err(path: Path | str, where: str, msg: str) -> ScenarioError:
    return ScenarioError(f"{path}: {where}: {msg}")


def _number(path: Path, table: str, key: str, value: Any, positive: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _err(path, f"[{table}] {key}", f"got {value!r}, expected a number")
    v = float(value)
    if not math.isfinite(v) or (positive and v <= 0) or (not positive and v < 0):
        raise _err(
            path,
            f"[{table}] {key}",
            f"got {value!r}, expected a finite number " + ("> 0" if positive else ">= 0"),
        )
    return v


def load_scenario(path: str | Path, overrides: dict[str, Any] | None = None) -> Scenario:
    """Read and validate a scenario file.

    ``overrides`` (as :mod:`cueing.sweep` uses them) maps dotted keys ``"table.key"`` (e.g.
    ``"cueing.algorithm"``, ``"vehicle.lap.track_file"``, ``"scenario.stop_time"``) to
    values that replace the file's before validation; a relative path among them is
    relative to the scenario file, as the file's own."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"{path}: scenario file not found")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not a UTF-8 text file: {exc}") from exc
    for key, value in (overrides or {}).items():
        _override(path, data, key, value)

    known = {"scenario", "checks", "noc", *FMU_SECTIONS}
    for key in data:
        if key not in known:
            raise _err(path, f"[{key}]", f"unknown table, expected one of {sorted(known)}")
    meta = data.get("scenario")
    if not isinstance(meta, dict):
        raise _err(path, "[scenario]", 'missing table (it needs at least name = "...")')
    for key in meta:
        if key not in _SCENARIO_KEYS:
            raise _err(
                path, f"[scenario] {key}", f"unknown key, expected one of {sorted(_SCENARIO_KEYS)}"
            )
    name = meta.get("name")
    if not isinstance(name, str) or not name.strip():
        raise _err(path, "[scenario] name", f"got {name!r}, expected a non-empty string")
    description = meta.get("description", "")
    if not isinstance(description, str):
        raise _err(path, "[scenario] description", f"got {description!r}, expected a string")
    step = _number(path, "scenario", "step_size", meta.get("step_size", 1e-3), positive=True)
    start = _number(path, "scenario", "start_time", meta.get("start_time", 0.0), positive=False)
    stop = None
    if "stop_time" in meta:
        stop = _number(path, "scenario", "stop_time", meta["stop_time"], positive=True)
        if stop <= start + step:
            raise _err(
                path, "[scenario] stop_time", f"got {stop!r}, expected > start_time + step_size"
            )

    tables: dict[str, dict[str, Any]] = {}
    for table in FMU_SECTIONS:
        values = data.get(table, {})
        if not isinstance(values, dict):
            raise _err(path, f"[{table}]", f"got {values!r}, expected a table of FMU parameters")
        flat = _flatten(values)
        for key, value in flat.items():
            if isinstance(value, list):
                raise _err(
                    path, f"[{table}] {key}", f"got {value!r}, expected a number, boolean or string"
                )
        tables[table] = flat
    # [hexapod] holds the platform geometry and actuator limits: the Hexapod FMU (the
    # kinematic model), the Platform FMU (the stand-in motion system) and the Cueing FMU
    # (the MPC plans against the actuator limits) all take them.
    geometry = {f"hexapod.{k}": v for k, v in tables["hexapod"].items()}
    # The servo loop of [platform] also sets the Cueing FMU's default stroke margin
    # (safety.stroke_margin, cueing.platform.servo_tracking_margin).
    servo = {k: v for k, v in tables["platform"].items() if k in _SERVO_OF_CUEING}
    parameters: dict[str, dict[str, Any]] = {
        "Vehicle": tables["vehicle"],
        "Cueing": {**geometry, **servo, **tables["cueing"]},
        "Hexapod": dict(geometry),
        "Platform": {**geometry, **tables["platform"]},
    }

    vehicle = parameters["Vehicle"]
    source = vehicle.get("source", "braking")
    if source not in _VEHICLE_SOURCES:
        raise _err(
            path, "[vehicle] source", f"got {source!r}, expected one of {list(_VEHICLE_SOURCES)}"
        )
    if source == "telemetry":
        tf = vehicle.get("telemetry_file")
        if not isinstance(tf, str) or not tf:
            raise _err(
                path, "[vehicle] telemetry_file", 'missing; source = "telemetry" needs a CSV file'
            )
        tpath = (path.parent / tf).resolve()
        if not tpath.is_file():
            raise _err(path, "[vehicle] telemetry_file", f"file {tpath} not found")
        vehicle["telemetry_file"] = str(_replay_telemetry(path, tpath))
    if source == "lap":
        tf = vehicle.get("lap.track_file")
        if tf is not None:
            if not isinstance(tf, str):
                raise _err(path, "[vehicle] lap.track_file", f"got {tf!r}, expected a path")
            if tf:
                tpath = (path.parent / tf).resolve()
                if not tpath.is_file():
                    raise _err(path, "[vehicle] lap.track_file", f"file {tpath} not found")
                vehicle["lap.track_file"] = str(tpath)
        layout = vehicle.pop("lap.track_layout", None)  # not an FMU parameter
        if layout is not None:
            edited = _edited_track(path, vehicle.get("lap.track_file"), layout)
            vehicle["lap.track_file"] = str(edited)
        _lap_car_preset(path, vehicle)
        lap_car = _lap_setup(path, vehicle)[1]  # track and car errors now, file and key named

    cueing = parameters["Cueing"]
    preview_track = cueing.get("mpc.preview_track_file")
    if isinstance(preview_track, str) and preview_track:  # relative to the scenario file
        cueing["mpc.preview_track_file"] = str((path.parent / preview_track).resolve())
    if source == "lap":
        # the MPC's lap preview (mpc.preview = "lap") looks ahead on the scenario's own lap:
        # its track and car, unless the [cueing] table names others
        from .lap import car_spec

        cueing.setdefault("mpc.preview_car", car_spec(lap_car))
        if vehicle.get("lap.track_file"):
            cueing.setdefault("mpc.preview_track_file", vehicle["lap.track_file"])
    noc_file = cueing.get("noc.trajectory_file")
    if noc_file is not None:
        if not isinstance(noc_file, str) or not noc_file:
            raise _err(path, "[cueing] noc.trajectory_file", f"got {noc_file!r}, expected a path")
        # relative to the scenario file, like telemetry_file; existence is checked by the
        # Cueing FMU (the file may be written by `cueing noc` after the scenario is loaded)
        cueing["noc.trajectory_file"] = str((path.parent / noc_file).resolve())

    checks = data.get("checks", {})
    if not isinstance(checks, dict):
        raise _err(path, "[checks]", f"got {checks!r}, expected a table")
    for key in checks:
        if key not in _CHECK_KEYS:
            raise _err(
                path, f"[checks] {key}", f"unknown key, expected one of {sorted(_CHECK_KEYS)}"
            )
    check_constraints = checks.get("constraints", True)
    if not isinstance(check_constraints, bool):
        raise _err(
            path, "[checks] constraints", f"got {check_constraints!r}, expected true or false"
        )

    noc = _noc_table(path, data.get("noc", {}))

    return Scenario(
        noc=noc,
        name=name,
        path=path,
        step_size=step,
        stop_time=stop,
        start_time=start,
        description=description,
        parameters=parameters,
        check_constraints=check_constraints,
    )


def _noc_table(path: Path, table: Any) -> dict[str, Any]:
    """The ``[noc]`` table, checked against :class:`cueing.noc.NOCParameters` (names and
    values; a value error names the key)."""
    import dataclasses

    from .noc import NOCParameters

    if not isinstance(table, dict):
        raise _err(path, "[noc]", f"got {table!r}, expected a table")
    fields = {f.name for f in dataclasses.fields(NOCParameters)}
    for key in table:
        if key not in fields:
            raise _err(path, f"[noc] {key}", f"unknown key, expected one of {sorted(fields)}")
    try:
        NOCParameters(**table)
    except (TypeError, ValueError) as exc:
        key = next((k for k in table if k in str(exc)), "")
        raise _err(path, f"[noc] {key}".rstrip(), str(exc)) from exc
    return dict(table)
