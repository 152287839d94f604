"""Vehicle FMU (stand-in): the car's motion at the driver's head.

Plays the built-in braking manoeuvre (:func:`cueing.vehicle.braking_manoeuvre`), flying
laps of a track (:func:`cueing.lap.lap_motion`) or replays a telemetry CSV
(:func:`cueing.vehicle.load_telemetry_csv`). Thin slave: all physics is in
:mod:`cueing.vehicle` and :mod:`cueing.lap`.
"""

from __future__ import annotations

# isort: off
import fmu_common as _first  # noqa: F401  (first: imports python-control without slycot)

# isort: on

import dataclasses

import numpy as np
from fmu_common import (
    CueingSlave,
    ParameterError,
    car_angular_velocity,
    car_specific_force,
    hold_module_namespace,
)
from pythonfmu.default_experiment import DefaultExperiment

import cueing.lap as lap
import cueing.vehicle as vehicle
from cueing.io.tracks import load_any_track

# Units of the BrakingManoeuvre fields exposed as FMU parameters "braking.<field>".
hold_module_namespace(globals())  # pythonfmu 0.7 refcount bug, see fmu_common

_BRAKING_UNITS = {
    "mass": "kg",
    "air_density": "kg/m3",
    "drag_area": "m2",
    "downforce_area": "m2",
    "friction_coefficient": "1",
    "initial_speed": "m/s",
    "final_speed": "m/s",
    "cruise_time": "s",
    "brake_rise_time": "s",
    "brake_release_time": "s",
    "hold_time": "s",
}
_SOURCES = ("braking", "lap", "telemetry")
# Units of the LapCar fields exposed as FMU parameters "lap.<field>".
_LAP_UNITS = {
    **{k: _BRAKING_UNITS[k] for k in ("mass", "air_density", "drag_area", "downforce_area")},
    "friction_coefficient": "1",
    "power": "W",
    "smoothing_frequency": "Hz",
    "load_sensitivity": "1",
    "driven_load_fraction": "1",
    "cg_height_ratio": "1",
}


class Vehicle(CueingSlave):
    description = (
        "Stand-in vehicle: built-in F1 braking manoeuvre, flying laps of a track, or "
        "telemetry CSV replay"
    )
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_string_parameter(
            "source", "Motion source: 'braking', 'lap' or 'telemetry'", "braking"
        )
        self.add_string_parameter(
            "telemetry_file", "Telemetry CSV (absolute path) for source='telemetry'", ""
        )
        self._add_fields("braking", vehicle.BrakingManoeuvre, _BRAKING_UNITS, "Braking manoeuvre")
        self.add_string_parameter(
            "lap.track_file",
            "Track TOML or TUMFTM CSV (absolute path) for source='lap'; empty: the built-in track",
            "",
        )
        self.add_int_parameter("lap.count", "Number of consecutive flying laps", 1)
        self._add_fields("lap", lap.LapCar, _LAP_UNITS, "Lap car")
        self.motion = None
        # this sample's specific force, angular velocity, lap distance and speed (written
        # in place by Motion.sample_into)
        self.row = np.array([0.0, 0.0, 9.80665, 0.0, 0.0, 0.0, 0.0, 0.0])
        row = self.row
        self.add_vector_outputs(
            car_specific_force(),
            "row",
            "m/s2",
            "Car specific force f = a - g at the driver's head",
            index=slice(0, 3),
        )
        self.add_vector_outputs(
            car_angular_velocity(),
            "row",
            "rad/s",
            "Car angular velocity, vehicle axes",
            index=slice(3, 6),
        )
        from pythonfmu import Fmi2Causality

        self.add_real(
            "car.lap_distance",
            Fmi2Causality.output,
            "m",
            "Distance along the track",
            getter=lambda: row[6],
        )
        self.add_real("car.speed", Fmi2Causality.output, "m/s", "Car speed", getter=lambda: row[7])

    def _add_fields(self, prefix: str, cls: type, units: dict[str, str], label: str) -> None:
        """One Real parameter ``<prefix>.<field>`` per field of the dataclass ``cls``."""
        defaults = cls()
        for f in dataclasses.fields(cls):
            self.add_parameter(
                f"{prefix}.{f.name}",
                units[f.name],
                f"{label}: {f.name.replace('_', ' ')}",
                getattr(defaults, f.name),
            )

    def _from_fields(self, prefix: str, cls: type):
        """``cls`` from the ``<prefix>.<field>`` parameters; its ValueError, named."""
        kwargs = {f.name: self.params[f"{prefix}.{f.name}"] for f in dataclasses.fields(cls)}
        try:
            return cls(**kwargs)
        except ValueError as exc:
            raise ParameterError(f"parameter {prefix}.{exc}") from exc

    def to_xml(self, model_options=None):
        # Default experiment = the default braking manoeuvre's duration (computed at build).
        motion = vehicle.braking_manoeuvre(vehicle.BrakingManoeuvre(), dt=0.001)
        type(self).default_experiment = DefaultExperiment(
            start_time=0.0, stop_time=float(motion.time[-1]), step_size=0.001
        )
        return super().to_xml(model_options)

    def initialise(self) -> None:
        source = self.params["source"]
        self.require_choice("source", list(_SOURCES))
        # braking.* are range-checked whatever the source
        params = self._from_fields("braking", vehicle.BrakingManoeuvre)
        car = self._from_fields("lap", lap.LapCar)  # lap.* too, whatever the source
        count = self.params["lap.count"]
        self.require("lap.count", count >= 1, "an integer >= 1")
        if source == "braking":
            self.motion = vehicle.braking_manoeuvre(params, dt=self.dt)
        elif source == "lap":
            path = self.params["lap.track_file"]
            try:
                track = load_any_track(path) if path else lap.default_track()
            except lap.TrackError as exc:
                raise ParameterError(f"parameter lap.track_file: {exc}") from exc
            try:
                self.motion = lap.lap_motion(track, car, laps=int(count), dt=self.dt)
            except ValueError as exc:  # a LapCar field against dt, or the track
                msg = str(exc)
                where = "lap.track_file: " if msg.startswith("track") else "lap."
                raise ParameterError(f"parameter {where}{msg}") from exc
        else:
            path = self.params["telemetry_file"]
            self.require("telemetry_file", bool(path), "a CSV file path for source='telemetry'")
            try:
                self.motion = vehicle.resample(vehicle.load_telemetry_csv(path), self.dt)
            except (OSError, ValueError) as exc:
                raise ParameterError(f"parameter telemetry_file: {exc}") from exc
        self._sample()

    def _sample(self) -> None:
        self.motion.sample_into(self.time, self.row)

    def sample(self) -> None:
        self.motion.sample_into(self.time, self.row)
