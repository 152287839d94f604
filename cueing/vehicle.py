"""Reference motion of the car at the driver's head: built-in manoeuvres and telemetry replay.

A :class:`VehicleMotion` is a time series of the two vestibular inputs, specific force
``f = a - g`` [m/s^2] and angular velocity ``omega`` [rad/s], both in vehicle axes (ISO 8855:
x forward, y left, z up), plus lap distance [m] and speed [m/s] for plotting and scenario
bookkeeping. A car at rest on a level road has ``f = [0, 0, +9.80665]``; braking gives
``f_x < 0``.

Sources of motion:

* :func:`braking_manoeuvre` -- a straight-line braking manoeuvre from a point-mass car
  model (:class:`BrakingManoeuvre`), typical of an F1 car braking from 300 km/h to 80 km/h.
* :func:`load_telemetry_csv` -- replay of logged or externally simulated telemetry in the
  CSV format described there; :func:`write_telemetry_csv` writes the same format.
* :func:`resample` -- put any motion on the uniform grid ``t = k*dt`` of the FMU rate.

:meth:`VehicleMotion.sample` is the per-step accessor used inside the FMU at 1 kHz; it uses
index arithmetic (no search, no scipy objects) when the time grid is uniform.
"""

from __future__ import annotations

import csv
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

from . import kernels
from .fileio import atomic_write
from .frames import STANDARD_GRAVITY

__all__ = [
    "MAX_STEP_RATIO",
    "TELEMETRY_COLUMNS",
    "TELEMETRY_UNITS",
    "BrakingManoeuvre",
    "TelemetryError",
    "VehicleMotion",
    "braking_manoeuvre",
    "load_telemetry_csv",
    "resample",
    "write_telemetry_csv",
]

FloatArray = NDArray[np.float64]

#: Largest allowed time step as a multiple of the median time step [-]. A longer step is a
#: gap in the data (dropped samples), which linear interpolation would silently bridge.
MAX_STEP_RATIO: float = 1.5

#: Relative tolerance [-] (of the mean step) within which a time grid counts as uniform, so
#: that :meth:`VehicleMotion.sample` may locate samples by index arithmetic.
_UNIFORM_RTOL: float = 1e-6


# --------------------------------------------------------------------------------------
# VehicleMotion
# --------------------------------------------------------------------------------------


def _frozen_float_array(name: str, value: ArrayLike, shape: tuple[int, ...]) -> FloatArray:
    try:
        arr = np.array(value, dtype=np.float64)  # always a private copy
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: cannot convert to a float array ({exc})") from None
    if arr.shape != shape:
        raise ValueError(f"{name}: shape {arr.shape}, expected {shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(f"{name}: non-finite value at index {tuple(int(i) for i in bad)}")
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class VehicleMotion:
    """Reference motion of the car at the driver's head, sampled in time.

    Parameters
    ----------
    time : array_like, shape (N,)
        Sample times [s], N >= 2, strictly increasing, with no step longer than
        :data:`MAX_STEP_RATIO` times the median step (no gaps).
    specific_force : array_like, shape (N, 3)
        Specific force ``f = a - g`` at the driver's head in vehicle axes (ISO 8855: x
        forward, y left, z up) [m/s^2]. At rest ``f = [0, 0, +9.80665]``.
    angular_velocity : array_like, shape (N, 3)
        Body angular velocity of the car in vehicle axes [rad/s].
    lap_distance : array_like, shape (N,)
        Distance travelled along the track [m] (may reset at the start/finish line).
    speed : array_like, shape (N,)
        Magnitude of the car's velocity [m/s], >= 0.

    Raises
    ------
    ValueError
        If a shape is wrong, a value is NaN or infinite, speed is negative or the time grid
        is not strictly increasing or has a gap.

    Notes
    -----
    The arrays are stored as read-only copies. Instances compare by identity (``eq=False``);
    compare the arrays to compare two motions.
    """

    time: FloatArray
    specific_force: FloatArray
    angular_velocity: FloatArray
    lap_distance: FloatArray
    speed: FloatArray
    # Per-sample table [f(3), omega(3), lap_distance, speed] and uniform-grid data used by
    # sample(); derived in __post_init__.
    _table: FloatArray = field(init=False, repr=False)
    _t0: float = field(init=False, repr=False)
    _t_end: float = field(init=False, repr=False)
    _step: float = field(init=False, repr=False)
    _uniform: bool = field(init=False, repr=False)

    def __post_init__(self) -> None:
        t_raw = np.asarray(self.time)
        if t_raw.ndim != 1:
            raise ValueError(f"time: shape {t_raw.shape}, expected (N,)")
        n = t_raw.shape[0]
        if n < 2:
            raise ValueError(f"time: {n} sample(s), expected at least 2")
        t = _frozen_float_array("time", self.time, (n,))
        f = _frozen_float_array("specific_force", self.specific_force, (n, 3))
        w = _frozen_float_array("angular_velocity", self.angular_velocity, (n, 3))
        s = _frozen_float_array("lap_distance", self.lap_distance, (n,))
        v = _frozen_float_array("speed", self.speed, (n,))
        steps = np.diff(t)
        if np.any(steps <= 0.0):
            k = int(np.argmax(steps <= 0.0)) + 1
            raise ValueError(
                f"time: not strictly increasing at index {k} "
                f"(t[{k - 1}] = {t[k - 1]!r} s, t[{k}] = {t[k]!r} s)"
            )
        median = float(np.median(steps))
        if np.any(steps > MAX_STEP_RATIO * median):
            k = int(np.argmax(steps > MAX_STEP_RATIO * median)) + 1
            raise ValueError(
                f"time: gap before index {k}: step {steps[k - 1]!r} s is more than "
                f"{MAX_STEP_RATIO} x the median step {median!r} s"
            )
        if np.any(v < 0.0):
            k = int(np.argmax(v < 0.0))
            raise ValueError(f"speed: negative value {v[k]!r} m/s at index {k}")
        table = np.column_stack([f, w, s, v])
        table.flags.writeable = False
        t0, t_end = float(t[0]), float(t[-1])
        step = (t_end - t0) / (n - 1)
        uniform = bool(np.max(np.abs(t - (t0 + step * np.arange(n)))) <= _UNIFORM_RTOL * step)
        for name, value in [
            ("time", t),
            ("specific_force", f),
            ("angular_velocity", w),
            ("lap_distance", s),
            ("speed", v),
            ("_table", table),
            ("_t0", t0),
            ("_t_end", t_end),
            ("_step", step),
            ("_uniform", uniform),
        ]:
            object.__setattr__(self, name, value)

    @property
    def duration(self) -> float:
        """Time from the first to the last sample [s]."""
        return self._t_end - self._t0

    @property
    def is_uniform(self) -> bool:
        """Whether the time grid is uniform (to a relative 1e-6 of the step)."""
        return self._uniform

    def __len__(self) -> int:
        return int(self.time.shape[0])

    def sample(self, t: float) -> tuple[FloatArray, FloatArray, float, float]:
        """Linearly interpolated motion at one time, held at the first/last sample outside.

        Parameters
        ----------
        t : float
            Time [s].

        Returns
        -------
        specific_force : ndarray, shape (3,)
            Specific force [m/s^2] (a new array).
        angular_velocity : ndarray, shape (3,)
            Angular velocity [rad/s] (a new array).
        lap_distance : float
            Lap distance [m].
        speed : float
            Speed [m/s].

        Raises
        ------
        ValueError
            If `t` is not finite.

        Notes
        -----
        O(1) on a uniform grid (index arithmetic), O(log N) otherwise (``searchsorted``).
        """
        row = np.empty(8)
        self.sample_into(t, row)
        return row[0:3], row[3:6], float(row[6]), float(row[7])

    def sample_into(self, t: float, out: FloatArray) -> None:
        """:meth:`sample` written into ``out`` (float64, shape (8,): specific force, angular
        velocity, lap distance, speed) by one compiled call (:func:`cueing.kernels.
        motion_sample`), without allocating.

        Raises
        ------
        ValueError
            If `t` is not finite.
        """
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"t: got {t!r}, expected a finite time [s]")
        kernels.motion_sample(self.time, self._table, t, self._uniform, self._t0, self._step, out)


# --------------------------------------------------------------------------------------
# Braking manoeuvre
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BrakingManoeuvre:
    """Straight-line braking of a point-mass F1 car on a level road.

    Phases: cruise at `initial_speed` for `cruise_time`; brake onset (brake fraction ``b``
    rises 0 -> 1 as a raised cosine over `brake_rise_time`); full braking; brake release
    (``b`` falls 1 -> 0 as a raised cosine over `brake_release_time`), started at the speed
    for which the car reaches exactly `final_speed` at the end of the release; hold at
    `final_speed` for `hold_time`.

    Equation of motion, with ``L = 0.5 rho ClA v^2`` the downforce and
    ``D = 0.5 rho CdA v^2`` the drag::

        m dv/dt = -b(t) * (mu * (m g + L) + D)

    At ``b = 1`` this is full braking with the brakes at the tyres' grip limit and zero
    engine thrust. The engine is assumed to cancel the fraction ``1 - b`` of the drag
    (throttle/brake crossover), so that ``dv/dt = 0`` in cruise and hold (thrust balances
    drag; rolling resistance neglected) and the longitudinal force is continuous.

    Parameters
    ----------
    mass : float
        Car mass including driver and fuel [kg]. Default 850: the FIA 2024 Formula 1
        Technical Regulations (Art. 4.1) minimum mass of 798 kg including the driver, plus
        about 50 kg of fuel (our assumption, mid-race).
    air_density : float
        Air density [kg/m^3]. Default 1.225: ISA sea level, 15 degC (ISO 2533).
    drag_area : float
        Drag area ``C_D * A`` [m^2]. Default 1.1: typical published estimate for a
        medium-downforce F1 car (range about 0.9-1.3 m^2); our assumption.
    downforce_area : float
        Downforce area ``C_L * A`` [m^2], constant (no ride-height or pitch sensitivity).
        Default 3.2: typical published estimate (range about 3-4.5 m^2); our assumption,
        chosen with `friction_coefficient` so that the peak deceleration is 4-5 g.
    friction_coefficient : float
        Longitudinal tyre friction coefficient at the grip limit [-]. Default 1.6: typical
        peak value for F1 slick tyres (about 1.6-1.8); our assumption.
    initial_speed : float
        Speed during cruise [m/s]. Default 300 km/h.
    final_speed : float
        Speed at the end of the brake release and during the hold [m/s], > 0 and below
        `initial_speed`. Default 80 km/h.
    cruise_time : float
        Duration of the constant-speed cruise before braking [s]. Default 1.0.
    brake_rise_time : float
        Duration of the raised-cosine brake onset 0 -> 100 % [s]; 0 gives a step. Default
        0.15: typical F1 brake-pressure rise time of 0.1-0.2 s (our assumption). The 10-90 %
        rise of a raised cosine is 0.59 of this.
    brake_release_time : float
        Duration of the raised-cosine brake release 100 -> 0 % [s]; 0 gives a step.
        Default 0.3 (our assumption: a short trail-braking release at corner entry).
    hold_time : float
        Duration of the constant-speed hold after the release [s]. Default 3.0.

    Raises
    ------
    ValueError
        On a non-finite, non-positive (masses, areas, speeds, mu) or negative (times)
        parameter, or if `final_speed` is not below `initial_speed`.
    """

    mass: float = 850.0
    air_density: float = 1.225
    drag_area: float = 1.1
    downforce_area: float = 3.2
    friction_coefficient: float = 1.6
    initial_speed: float = 300.0 / 3.6
    final_speed: float = 80.0 / 3.6
    cruise_time: float = 1.0
    brake_rise_time: float = 0.15
    brake_release_time: float = 0.3
    hold_time: float = 3.0

    def __post_init__(self) -> None:
        positive = ["mass", "air_density", "friction_coefficient", "initial_speed",
                    "final_speed"]  # fmt: skip
        non_negative = ["drag_area", "downforce_area", "cruise_time", "brake_rise_time",
                        "brake_release_time", "hold_time"]  # fmt: skip
        for name in positive + non_negative:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ValueError(f"{name}: got {value!r}, expected a finite number")
            if name in positive and not value > 0.0:
                raise ValueError(f"{name}: got {value!r}, expected > 0")
            if name in non_negative and not value >= 0.0:
                raise ValueError(f"{name}: got {value!r}, expected >= 0")
        if not self.final_speed < self.initial_speed:
            raise ValueError(
                f"final_speed ({self.final_speed!r} m/s) must be below "
                f"initial_speed ({self.initial_speed!r} m/s)"
            )

    def full_brake_deceleration(self, speed: float) -> float:
        """Deceleration ``(mu (m g + L) + D) / m`` at brake fraction 1 [m/s^2], > 0.

        Parameters
        ----------
        speed : float
            Speed [m/s].
        """
        q = 0.5 * self.air_density * speed * speed
        m = self.mass
        mu = self.friction_coefficient
        return (mu * (m * STANDARD_GRAVITY + q * self.downforce_area) + q * self.drag_area) / m


def _raised_cosine_up(u: float) -> float:
    """0 -> 1 on u in [0, 1], C1-continuous with zero slope at both ends."""
    if u <= 0.0:
        return 0.0
    if u >= 1.0:
        return 1.0
    return 0.5 * (1.0 - math.cos(math.pi * u))


_ODE_OPTIONS: dict[str, object] = {"method": "DOP853", "rtol": 1e-11, "atol": 1e-10}


def braking_manoeuvre(params: BrakingManoeuvre | None = None, dt: float = 0.001) -> VehicleMotion:
    """Straight-line braking manoeuvre of :class:`BrakingManoeuvre`, sampled at ``t = k*dt``.

    Parameters
    ----------
    params : BrakingManoeuvre, optional
        Car and manoeuvre parameters; default ``BrakingManoeuvre()`` (300 -> 80 km/h,
        peak deceleration about 4.6 g).
    dt : float
        Sample time [s] of the output grid ``t_k = k*dt``, ``k = 0 .. N-1``, with the last
        sample at or before the end of the hold.

    Returns
    -------
    VehicleMotion
        ``f = [dv/dt, 0, +g]`` [m/s^2] (level road, straight line), ``omega = 0`` [rad/s]
        (point-mass model: no pitch, roll or yaw), lap distance from 0 [m], speed [m/s].

    Notes
    -----
    The speed and distance are integrated with ``scipy.integrate.solve_ivp`` (DOP853,
    rtol 1e-11) piecewise over the onset, full-braking and release phases (the brake
    fraction is smooth within each). Full braking ends at a terminal event at the release
    start speed, which is found beforehand by integrating the release phase backwards in
    time from `final_speed`. Cruise and hold are exact (constant speed). ``f_x`` is the
    equation of motion evaluated on the dense ODE solution at each grid time.
    """
    p = BrakingManoeuvre() if params is None else params
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt: got {dt!r}, expected a finite sample time > 0 s")
    dt = float(dt)
    v0, v1 = float(p.initial_speed), float(p.final_speed)
    t_on, t_rel = float(p.brake_rise_time), float(p.brake_release_time)
    decel = p.full_brake_deceleration

    def onset_b(t: float) -> float:
        return _raised_cosine_up((t - p.cruise_time) / t_on) if t_on > 0.0 else 1.0

    def release_b(t: float, t_start: float) -> float:
        return 1.0 - _raised_cosine_up((t - t_start) / t_rel) if t_rel > 0.0 else 0.0

    # Release start speed: integrate the release backwards from v1 (b falls 1 -> 0).
    if t_rel > 0.0:
        back = solve_ivp(
            lambda t, y: [-release_b(t, 0.0) * decel(y[0])], (t_rel, 0.0), [v1], **_ODE_OPTIONS
        )
        if not back.success:  # pragma: no cover - DOP853 on a smooth scalar ODE
            raise RuntimeError(f"brake release integration failed: {back.message}")
        v_release = float(back.y[0, -1])
    else:
        v_release = v1
    if not v_release < v0:
        raise ValueError(
            "brake_release_time too long: the release alone would need to start at "
            f"{v_release:.3f} m/s, not below initial_speed {v0:.3f} m/s"
        )

    def release_event(t: float, y: NDArray[np.float64]) -> float:
        return float(y[1]) - v_release

    release_event.terminal = True  # type: ignore[attr-defined]
    release_event.direction = -1.0  # type: ignore[attr-defined]

    # Segments (t_start, t_end, brake fraction function, dense solution or None).
    segments = []
    t_a = p.cruise_time
    y_a = [v0 * t_a, v0]
    if t_on > 0.0:
        onset = solve_ivp(
            lambda t, y: [y[1], -onset_b(t) * decel(y[1])],
            (t_a, t_a + t_on),
            y_a,
            dense_output=True,
            events=release_event,
            **_ODE_OPTIONS,
        )
        if onset.status != 0:
            raise ValueError(
                "final_speed is reached during the brake onset: lower final_speed or "
                "shorten brake_rise_time"
            )
        segments.append((t_a, float(onset.t[-1]), onset_b, onset.sol))
        t_a, y_a = float(onset.t[-1]), [float(onset.y[0, -1]), float(onset.y[1, -1])]
    # Full braking: b = 1; decel >= mu g bounds the time to the event.
    t_max = t_a + (y_a[1] - v_release) / (p.friction_coefficient * STANDARD_GRAVITY) + 1.0
    full = solve_ivp(
        lambda t, y: [y[1], -decel(y[1])],
        (t_a, t_max),
        y_a,
        dense_output=True,
        events=release_event,
        **_ODE_OPTIONS,
    )
    if full.status != 1:  # pragma: no cover - guaranteed by t_max
        raise RuntimeError(f"full-braking integration did not reach the release: {full.message}")
    t_b = float(full.t_events[0][0])
    y_b = [float(full.y_events[0][0, 0]), float(full.y_events[0][0, 1])]

    def full_b(t: float) -> float:
        return 1.0

    segments.append((t_a, t_b, full_b, full.sol))
    t_a, y_a = t_b, y_b
    if t_rel > 0.0:
        t_start = t_a

        def rel_b(t: float) -> float:
            return release_b(t, t_start)

        rel = solve_ivp(
            lambda t, y: [y[1], -rel_b(t) * decel(y[1])],
            (t_a, t_a + t_rel),
            y_a,
            dense_output=True,
            **_ODE_OPTIONS,
        )
        if not rel.success:  # pragma: no cover
            raise RuntimeError(f"brake release integration failed: {rel.message}")
        segments.append((t_a, t_a + t_rel, rel_b, rel.sol))
        t_a, y_a = t_a + t_rel, [float(rel.y[0, -1]), float(rel.y[1, -1])]
    t_hold, x_hold, v_hold = t_a, y_a[0], y_a[1]
    t_end = t_hold + p.hold_time

    n = math.floor(t_end / dt + 1e-9) + 1
    time = np.arange(n, dtype=np.float64) * dt
    speed = np.full(n, v0)
    dist = v0 * time  # cruise; overwritten below for later phases
    fx = np.zeros(n)
    for seg_start, seg_end, b_fun, sol in segments:
        mask = (time > seg_start) & (time <= seg_end)
        if not np.any(mask):
            continue
        ts = time[mask]
        y = sol(ts)
        dist[mask] = y[0]
        speed[mask] = y[1]
        fx[mask] = [-b_fun(float(tk)) * decel(float(vk)) for tk, vk in zip(ts, y[1], strict=True)]
    hold = time > t_hold
    speed[hold] = v_hold
    dist[hold] = x_hold + v_hold * (time[hold] - t_hold)
    fx[hold] = 0.0

    f = np.zeros((n, 3))
    f[:, 0] = fx
    f[:, 2] = STANDARD_GRAVITY
    return VehicleMotion(time, f, np.zeros((n, 3)), dist, speed)


# --------------------------------------------------------------------------------------
# Telemetry CSV
# --------------------------------------------------------------------------------------

#: Column names of the telemetry CSV format, in the order :func:`write_telemetry_csv` uses.
TELEMETRY_COLUMNS: tuple[str, ...] = (
    "time",
    "specific_force_x",
    "specific_force_y",
    "specific_force_z",
    "angular_velocity_x",
    "angular_velocity_y",
    "angular_velocity_z",
    "lap_distance",
    "speed",
)

#: SI unit of each telemetry column, as written in the header (``name [unit]``).
TELEMETRY_UNITS: dict[str, str] = {
    "time": "s",
    "specific_force_x": "m/s^2",
    "specific_force_y": "m/s^2",
    "specific_force_z": "m/s^2",
    "angular_velocity_x": "rad/s",
    "angular_velocity_y": "rad/s",
    "angular_velocity_z": "rad/s",
    "lap_distance": "m",
    "speed": "m/s",
}

# Accepted spellings of each SI unit (compared after removing spaces).
_UNIT_SPELLINGS: dict[str, frozenset[str]] = {
    "s": frozenset({"s"}),
    "m/s^2": frozenset({"m/s^2", "m/s2", "m/s²", "ms^-2", "m*s^-2"}),
    "rad/s": frozenset({"rad/s", "rads^-1", "rad*s^-1"}),
    "m": frozenset({"m"}),
    "m/s": frozenset({"m/s", "ms^-1", "m*s^-1"}),
}

_HEADER_CELL = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(?:\[([^\[\]]*)\])?\s*$")
_MIN_ROWS = 2


class TelemetryError(ValueError):
    """Invalid telemetry file; the message names the file, the line and the column.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    line : int
        1-based line number, as a text editor shows it (the header is line 1).
    column : str
        Column name (or a description such as ``'(header)'``).
    problem : str
        What is wrong and what is expected.

    Attributes
    ----------
    path, line, column, problem
        As given.
    """

    def __init__(self, path: str | os.PathLike[str], line: int, column: str, problem: str):
        self.path = os.fspath(path)
        self.line = line
        self.column = column
        self.problem = problem
        super().__init__(f"{self.path}: line {line}, column {column!r}: {problem}")


def _parse_header(path: Path, cells: list[str]) -> list[str]:
    names: list[str] = []
    for position, cell in enumerate(cells, start=1):
        match = _HEADER_CELL.match(cell)
        if match is None:
            raise TelemetryError(
                path, 1, cell.strip() or f"#{position}",
                "malformed header cell; expected 'name' or 'name [unit]' with one of "
                f"the names {', '.join(TELEMETRY_COLUMNS)}",
            )  # fmt: skip
        name, unit = match.group(1), match.group(2)
        if name not in TELEMETRY_UNITS:
            raise TelemetryError(
                path, 1, name,
                f"unknown column; the format has exactly the columns "
                f"{', '.join(TELEMETRY_COLUMNS)}",
            )  # fmt: skip
        if name in names:
            raise TelemetryError(path, 1, name, "duplicated column")
        expected = TELEMETRY_UNITS[name]
        if unit is not None and unit.replace(" ", "") not in _UNIT_SPELLINGS[expected]:
            raise TelemetryError(
                path, 1, name,
                f"unit [{unit.strip()}] is not accepted; expected SI unit [{expected}]. "
                f"Convert the data to {expected} and write the header as "
                f"'{name} [{expected}]' (or just '{name}')",
            )  # fmt: skip
        names.append(name)
    missing = [name for name in TELEMETRY_COLUMNS if name not in names]
    if missing:
        raise TelemetryError(path, 1, missing[0], f"missing column(s): {', '.join(missing)}")
    return names


def load_telemetry_csv(path: str | os.PathLike[str]) -> VehicleMotion:
    """Load telemetry for replay from a CSV file.

    Format (UTF-8, comma-separated, ``.`` as decimal separator):

    * Line 1 is a header with exactly the nine columns of :data:`TELEMETRY_COLUMNS`, in any
      order: ``time`` [s], ``specific_force_x``, ``specific_force_y``,
      ``specific_force_z`` [m/s^2], ``angular_velocity_x``, ``angular_velocity_y``,
      ``angular_velocity_z`` [rad/s], ``lap_distance`` [m], ``speed`` [m/s]. Vehicle axes
      are ISO 8855 (x forward, y left, z up) and ``f = a - g`` (``f_z = +9.81`` at rest).
    * A header cell may carry its unit in brackets, ``time [s]``; it must then be the SI
      unit above (``m/s2`` and ``m/s²`` are accepted for ``m/s^2``). Other units such as
      ``[g]``, ``[deg/s]`` or ``[km/h]`` are rejected, not converted.
    * Then one row per sample, at least 2, each with nine finite numbers; time strictly
      increasing with no step over :data:`MAX_STEP_RATIO` times the median step; speed
      >= 0. Blank lines are allowed only at the end of the file.

    Parameters
    ----------
    path : str or os.PathLike
        The CSV file.

    Returns
    -------
    VehicleMotion
        The telemetry as stored (use :func:`resample` to put it on the FMU grid).

    Raises
    ------
    TelemetryError
        If the file does not follow the format; the message names the file, the 1-based
        line number and the column.
    OSError
        If the file cannot be read.
    """
    path = Path(path)
    with path.open(newline="", encoding="utf-8-sig") as handle:
        reader = csv.reader(handle)
        records: list[tuple[int, list[str]]] = []
        try:
            for row in reader:
                records.append((reader.line_num, row))
        except csv.Error as exc:
            raise TelemetryError(path, reader.line_num, "(any)", f"CSV syntax: {exc}") from None
    while records and not any(cell.strip() for cell in records[-1][1]):
        records.pop()
    if not records:
        raise TelemetryError(path, 1, "(header)", "empty file; expected a header row")
    names = _parse_header(path, records[0][1])
    rows = records[1:]
    if len(rows) < _MIN_ROWS:
        last_line = rows[-1][0] if rows else records[0][0]
        raise TelemetryError(
            path, last_line + 1, "time",
            f"too few data rows: {len(rows)}, expected at least {_MIN_ROWS}",
        )  # fmt: skip
    data = np.empty((len(rows), len(names)))
    lines = np.empty(len(rows), dtype=np.int64)
    for r, (line, row) in enumerate(rows):
        lines[r] = line
        if len(row) != len(names):
            if not any(cell.strip() for cell in row):
                raise TelemetryError(path, line, "(all)", "blank line inside the data")
            column = names[len(row)] if len(row) < len(names) else "(extra field)"
            raise TelemetryError(
                path, line, column, f"{len(row)} fields, expected {len(names)} (one per column)"
            )
        for c, (name, cell) in enumerate(zip(names, row, strict=True)):
            try:
                value = float(cell)
            except ValueError:
                raise TelemetryError(path, line, name, f"not a number: {cell.strip()!r}") from None
            if not math.isfinite(value):
                raise TelemetryError(
                    path, line, name, f"non-finite value {cell.strip()!r}; expected a finite number"
                )
            data[r, c] = value
    col = {name: data[:, c] for c, name in enumerate(names)}
    t = col["time"]
    steps = np.diff(t)
    if np.any(steps <= 0.0):
        k = int(np.argmax(steps <= 0.0)) + 1
        what = "duplicated" if steps[k - 1] == 0.0 else "decreasing (non-monotonic)"
        raise TelemetryError(
            path, int(lines[k]), "time",
            f"{what} time {t[k]!r} s after {t[k - 1]!r} s on line {int(lines[k - 1])}; "
            "time must be strictly increasing",
        )  # fmt: skip
    median = float(np.median(steps))
    if np.any(steps > MAX_STEP_RATIO * median):
        k = int(np.argmax(steps > MAX_STEP_RATIO * median)) + 1
        raise TelemetryError(
            path, int(lines[k]), "time",
            f"gap: step {steps[k - 1]!r} s from line {int(lines[k - 1])} is more than "
            f"{MAX_STEP_RATIO} x the median step {median!r} s (missing samples?)",
        )  # fmt: skip
    if np.any(col["speed"] < 0.0):
        k = int(np.argmax(col["speed"] < 0.0))
        raise TelemetryError(
            path, int(lines[k]), "speed", f"negative speed {col['speed'][k]!r} m/s"
        )
    return VehicleMotion(
        time=t,
        specific_force=np.column_stack([col[f"specific_force_{a}"] for a in "xyz"]),
        angular_velocity=np.column_stack([col[f"angular_velocity_{a}"] for a in "xyz"]),
        lap_distance=col["lap_distance"],
        speed=col["speed"],
    )


def write_telemetry_csv(motion: VehicleMotion, path: str | os.PathLike[str]) -> None:
    """Write a motion in the :func:`load_telemetry_csv` format, atomically.

    The header carries the SI units (``time [s]``, ...); numbers are written as the
    shortest decimal that reads back to the same float, so the file round-trips exactly.
    The data go to a temporary file in the same folder, which then replaces `path`
    (``os.replace``), so a reader never sees a half-written file.

    Parameters
    ----------
    motion : VehicleMotion
        The motion to write.
    path : str or os.PathLike
        Destination file (overwritten).
    """
    path = Path(path)
    table = np.column_stack(
        [motion.time, motion.specific_force, motion.angular_velocity,
         motion.lap_distance, motion.speed]
    )  # fmt: skip
    with atomic_write(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow([f"{name} [{TELEMETRY_UNITS[name]}]" for name in TELEMETRY_COLUMNS])
        writer.writerows([repr(float(x)) for x in row] for row in table.tolist())


# --------------------------------------------------------------------------------------
# Resampling
# --------------------------------------------------------------------------------------


def resample(motion: VehicleMotion, dt: float) -> VehicleMotion:
    """Linearly interpolate a motion onto the uniform grid ``t = k*dt``.

    Parameters
    ----------
    motion : VehicleMotion
        Source motion.
    dt : float
        Sample time [s] of the new grid, e.g. the FMU step.

    Returns
    -------
    VehicleMotion
        Samples at every ``t_k = k*dt`` (integer ``k``) within ``[time[0], time[-1]]``
        (a relative 1e-9 of a step of slack at each end).

    Raises
    ------
    ValueError
        If `dt` is not a finite positive number or the grid has fewer than 2 points.
    """
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt: got {dt!r}, expected a finite sample time > 0 s")
    dt = float(dt)
    t_src = motion.time
    k0 = math.ceil(float(t_src[0]) / dt - 1e-9)
    k1 = math.floor(float(t_src[-1]) / dt + 1e-9)
    if k1 - k0 + 1 < 2:
        raise ValueError(
            f"dt = {dt!r} s gives fewer than 2 samples over the motion's "
            f"[{t_src[0]!r}, {t_src[-1]!r}] s"
        )
    t = np.arange(k0, k1 + 1, dtype=np.float64) * dt

    def interp(y: FloatArray) -> FloatArray:
        return np.interp(t, t_src, y)

    return VehicleMotion(
        time=t,
        specific_force=np.column_stack([interp(motion.specific_force[:, i]) for i in range(3)]),
        angular_velocity=np.column_stack([interp(motion.angular_velocity[:, i]) for i in range(3)]),
        lap_distance=interp(motion.lap_distance),
        speed=interp(motion.speed),
    )
