"""Real telemetry into the replay's channels: speed and path in, specific force and yaw out.

Logged car telemetry rarely carries the vestibular inputs. Public Formula 1 archives give,
per lap, arrays of time [s], speed [km/h] and position x, y [1/10 m] at 4-10 Hz with
irregular steps (and sometimes ``acc_x/acc_y/acc_z`` and ``distance``). This module turns
them into a :class:`cueing.vehicle.VehicleMotion` on a uniform grid:

* **Inputs.** :func:`read_raw_telemetry` reads either

  - a CSV whose header names the columns with their units in brackets,
    ``time [s], speed [km/h], x [m], y [m]`` (required), ``acc_x, acc_y, acc_z``,
    ``distance`` (optional); accepted units in :data:`UNITS` (e.g. ``km/h``, ``mph``,
    ``dm``, ``g``), a cell without a unit is SI; or
  - a JSON object with the arrays ``time`` [s], ``speed`` [km/h], ``x``, ``y`` [1/10 m]
    and optional ``acc_x/acc_y/acc_z`` [m/s^2], ``distance`` [m], at the top level or under
    ``"tel"`` (the layout of the public archives), with an optional ``"units"`` object
    overriding those units per array.

  Time must increase strictly; the steps may be irregular (they are not refused).
* **Smoothing.** Each channel is a function of time fitted by a cubic smoothing spline on
  the irregular samples (``scipy.interpolate.make_smoothing_spline``: Reinsch 1967), its
  ``lam`` chosen by generalised cross-validation (Craven & Wahba 1979), with the exact trace
  of the hat matrix: the speed ``v(t)`` alone, the path ``x(t), y(t)`` jointly (one
  ``lam``, isotropic position noise). GCV estimates each channel's noise from the data: no
  cut-off frequency to tune.
* **Channels** (vehicle axes, ISO 8855; the car on a level road):

  - ``f_x = dv/dt`` from the speed spline (the speed channel is far less noisy than
    differentiated positions);
  - path curvature ``kappa = (x' y'' - y' x'') / |r'|^3`` from the path spline (> 0
    turning left; 0 below :data:`STANDSTILL_SPEED`), lateral ``f_y = v^2 kappa`` and yaw
    rate ``omega_z = v kappa`` with ``v`` from the speed spline; ``f_z = g``; no roll or
    pitch rate;
  - lap distance: the ``distance`` channel if present (linearly interpolated), else the
    integral of the smoothed speed.

  The ``acc_*`` channels of the archives are themselves derived from the same speed and
  position data by other filters; they are read and checked but not used.
* **Grid.** The result is sampled at ``t = t_0 + k dt`` (default 0.01 s), within the
  logged span, and written by :func:`cueing.vehicle.write_telemetry_csv` (``cueing
  telemetry FILE --out tel.csv``); the Vehicle FMU resamples it to its step.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import make_smoothing_spline
from scipy.optimize import minimize_scalar

from ..frames import STANDARD_GRAVITY
from ..vehicle import TELEMETRY_COLUMNS, TelemetryError, VehicleMotion

__all__ = [
    "JSON_UNITS",
    "STANDSTILL_SPEED",
    "UNITS",
    "RawTelemetry",
    "SmoothedChannel",
    "TelemetryImport",
    "import_telemetry",
    "is_replay_csv",
    "motion_from_raw",
    "read_raw_telemetry",
    "smooth_gcv",
]

FloatArray = NDArray[np.float64]

#: Accepted units per quantity: factor to SI.
UNITS: dict[str, dict[str, float]] = {
    "time": {"s": 1.0, "ms": 1e-3},
    "speed": {"m/s": 1.0, "km/h": 1 / 3.6, "kph": 1 / 3.6, "mph": 0.44704},
    "length": {"m": 1.0, "dm": 0.1, "1/10 m": 0.1, "cm": 0.01, "mm": 1e-3, "km": 1e3},
    "acceleration": {"m/s2": 1.0, "m/s^2": 1.0, "m/s²": 1.0, "g": STANDARD_GRAVITY},
}
_QUANTITY = {
    "time": "time", "speed": "speed", "x": "length", "y": "length", "distance": "length",
    "acc_x": "acceleration", "acc_y": "acceleration", "acc_z": "acceleration",
}  # fmt: skip
_REQUIRED = ("time", "speed", "x", "y")
#: Units of the JSON layout of the public F1 telemetry archives.
JSON_UNITS = {
    "time": "s", "speed": "km/h", "x": "dm", "y": "dm", "distance": "m",
    "acc_x": "m/s2", "acc_y": "m/s2", "acc_z": "m/s2",
}  # fmt: skip
_HEADER = re.compile(r"^\s*([A-Za-z_]+)\s*(?:\[([^\]]*)\])?\s*$")
#: Path speed below which the curvature is taken as 0 [m/s]: a car at a standstill (pit
#: stop, grid) has no defined path direction, and ``|r'|^3`` in the denominator would turn
#: position noise into any curvature.
STANDSTILL_SPEED = 0.5

#: Search range of log10(lam / h^3), h the median step [-].
_LOG_LAM_RANGE = (-4.0, 10.0)


@dataclass(frozen=True, eq=False)
class RawTelemetry:
    """Telemetry as logged, converted to SI units (time [s], speed [m/s], x, y, distance
    [m], accelerations [m/s^2]); ``channels`` holds the optional ones present."""

    source: str
    time: FloatArray
    speed: FloatArray
    x: FloatArray
    y: FloatArray
    channels: dict[str, FloatArray]


@dataclass(frozen=True, eq=False)
class SmoothedChannel:
    """A GCV smoothing spline of one or more channels against time."""

    spline: Any
    lam: float
    degrees_of_freedom: float
    noise_rms: float


@dataclass(frozen=True, eq=False)
class TelemetryImport:
    """The reconstructed motion and its smoothing."""

    motion: VehicleMotion
    speed: SmoothedChannel
    path: SmoothedChannel
    raw: RawTelemetry


def _unit_factor(source: str, name: str, unit: str | None, where: str) -> float:
    quantity = _QUANTITY[name]
    if unit is None or not unit.strip():
        return 1.0
    u = unit.strip()
    table = UNITS[quantity]
    if u not in table and u.replace(" ", "") not in table:
        raise TelemetryError(
            Path(source), 1, name,
            f"{where}unit [{u}] is not accepted for {quantity}; expected one of "
            f"{', '.join(table)}",
        )  # fmt: skip
    return table.get(u, table.get(u.replace(" ", ""), 1.0))


def is_replay_csv(path: str | os.PathLike[str]) -> bool:
    """Whether a CSV's header is that of the replay format (:func:`cueing.vehicle.
    load_telemetry_csv`): all of its nine column names."""
    p = Path(path)
    if p.suffix.lower() == ".json":
        return False
    with p.open(newline="", encoding="utf-8-sig") as fh:
        header = next(csv.reader(fh), [])
    names = {m.group(1) for c in header if (m := _HEADER.match(c))}
    return set(TELEMETRY_COLUMNS) <= names


def read_raw_telemetry(path: str | os.PathLike[str]) -> RawTelemetry:
    """Read a telemetry CSV with units in the header, or an archive JSON (module
    docstring). Raises :class:`cueing.vehicle.TelemetryError` naming the file, the line
    (CSV; the array index for JSON) and the column."""
    p = Path(path)
    if p.suffix.lower() == ".json":
        return _read_json(p)
    return _read_csv(p)


def _read_csv(p: Path) -> RawTelemetry:
    with p.open(newline="", encoding="utf-8-sig") as fh:
        rows = list(csv.reader(fh))
    while rows and not any(c.strip() for c in rows[-1]):
        rows.pop()
    if not rows:
        raise TelemetryError(p, 1, "(header)", "empty file; expected a header row")
    names: list[str] = []
    factors: list[float] = []
    for pos, cell in enumerate(rows[0], start=1):
        m = _HEADER.match(cell)
        if m is None or m.group(1) not in _QUANTITY:
            raise TelemetryError(
                p, 1, cell.strip() or f"#{pos}",
                f"unknown column; expected 'name [unit]' with a name among "
                f"{', '.join(_QUANTITY)}",
            )  # fmt: skip
        name = m.group(1)
        if name in names:
            raise TelemetryError(p, 1, name, "duplicated column")
        names.append(name)
        factors.append(_unit_factor(str(p), name, m.group(2), ""))
    missing = [n for n in _REQUIRED if n not in names]
    if missing:
        raise TelemetryError(p, 1, missing[0], f"missing column(s): {', '.join(missing)}")
    data = np.empty((len(rows) - 1, len(names)))
    for r, row in enumerate(rows[1:]):
        line = r + 2
        if len(row) != len(names):
            raise TelemetryError(p, line, "(all)", f"{len(row)} fields, expected {len(names)}")
        for c, cell in enumerate(row):
            try:
                v = float(cell)
            except ValueError:
                raise TelemetryError(p, line, names[c], f"not a number: {cell.strip()!r}") from None
            if not math.isfinite(v):
                raise TelemetryError(p, line, names[c], f"non-finite value {cell.strip()!r}")
            data[r, c] = v * factors[c]
    cols = {n: data[:, i] for i, n in enumerate(names)}
    return _checked(p, cols, lambda i: i + 2)


def _read_json(p: Path) -> RawTelemetry:
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise TelemetryError(p, 1, "(file)", f"not valid JSON: {exc}") from None
    if isinstance(doc, dict) and isinstance(doc.get("tel"), dict):
        units_over = doc.get("units", doc["tel"].get("units", {}))
        doc = doc["tel"]
    else:
        units_over = doc.get("units", {}) if isinstance(doc, dict) else {}
    if not isinstance(doc, dict):
        raise TelemetryError(p, 1, "(file)", "expected a JSON object of arrays")
    if not isinstance(units_over, dict):
        raise TelemetryError(p, 1, "units", f"got {units_over!r}, expected an object")
    cols: dict[str, FloatArray] = {}
    for name in _QUANTITY:
        if name not in doc:
            if name in _REQUIRED:
                raise TelemetryError(p, 1, name, "missing array")
            continue
        arr = doc[name]
        if not isinstance(arr, list):
            raise TelemetryError(p, 1, name, f"expected an array, got {type(arr).__name__}")
        unit = units_over.get(name, JSON_UNITS[name])
        factor = _unit_factor(str(p), name, unit, "'units': ")
        values = np.empty(len(arr))
        for i, v in enumerate(arr):
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise TelemetryError(p, 1, f"{name}[{i}]", f"got {v!r}, expected a finite number")
            values[i] = float(v) * factor
        cols[name] = values
    return _checked(p, cols, lambda i: 1, index_label=True)


def _checked(
    p: Path, cols: dict[str, FloatArray], line_of: Any, index_label: bool = False
) -> RawTelemetry:
    n = cols["time"].size
    for name, arr in cols.items():
        if arr.size != n:
            raise TelemetryError(p, 1, name, f"{arr.size} values, expected {n} (as time)")
    if n < 8:
        raise TelemetryError(p, line_of(n), "time", f"{n} samples, expected at least 8")

    def where(name: str, i: int) -> tuple[int, str]:
        return line_of(i), (f"{name}[{i}]" if index_label else name)

    steps = np.diff(cols["time"])
    if np.any(steps <= 0.0):
        k = int(np.flatnonzero(steps <= 0.0)[0]) + 1
        line, col = where("time", k)
        raise TelemetryError(
            p, line, col,
            f"time {float(cols['time'][k])!r} s does not increase (previous "
            f"{float(cols['time'][k - 1])!r} s)",
        )  # fmt: skip
    if np.any(cols["speed"] < 0.0):
        k = int(np.flatnonzero(cols["speed"] < 0.0)[0])
        line, col = where("speed", k)
        raise TelemetryError(p, line, col, f"negative speed {float(cols['speed'][k])!r} m/s")
    extra = {k: v for k, v in cols.items() if k not in _REQUIRED}
    return RawTelemetry(str(p), cols["time"], cols["speed"], cols["x"], cols["y"], extra)


def smooth_gcv(t: FloatArray, values: FloatArray) -> SmoothedChannel:
    """Cubic smoothing spline of ``values`` (shape (n,) or (n, k): k channels sharing one
    ``lam``) on the irregular times ``t``, ``lam`` minimising the GCV score
    ``n k RSS / (k (n - tr H))^2`` with the exact trace of the hat matrix ``H`` (columns of
    ``H`` from the fit of unit vectors, in blocks)."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(values, dtype=float)
    y2 = y.reshape(t.size, -1)
    n, k = y2.shape
    h = float(np.median(np.diff(t)))
    block = 2048  # columns of the identity per solve (memory n x block)

    def fit_and_trace(lam: float) -> tuple[FloatArray, float]:
        """Residuals of the fit and tr H: the data and the first identity block in one
        solve (one banded system, many right-hand sides)."""
        res = np.empty_like(y2)
        tr = 0.0
        for a in range(0, n, block):
            b = min(a + block, n)
            e = np.zeros((n, b - a))
            e[np.arange(a, b), np.arange(b - a)] = 1.0
            rhs = np.column_stack((y2, e)) if a == 0 else e
            fit = make_smoothing_spline(t, rhs, lam=lam)(t)
            if a == 0:
                res = fit[:, :k] - y2
                fit = fit[:, k:]
            tr += float(np.sum(fit[np.arange(a, b), np.arange(b - a)]))
        return res, tr

    def gcv(log_lam: float) -> float:
        res, tr = fit_and_trace(10.0**log_lam * h**3)
        return n * k * float(np.sum(res * res)) / (k * (n - tr)) ** 2

    lo, hi = _LOG_LAM_RANGE
    grid = np.linspace(lo, hi, 15)
    scores = np.array([gcv(v) for v in grid])
    i = int(np.argmin(scores))
    best = minimize_scalar(
        gcv, bounds=(grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]), method="bounded",
        options={"xatol": 1e-3},
    )  # fmt: skip
    log_lam = float(best.x) if best.fun <= scores[i] else float(grid[i])
    lam = 10.0**log_lam * h**3
    spl = make_smoothing_spline(t, y2 if k > 1 else y2[:, 0], lam=lam)
    res, tr = fit_and_trace(lam)
    noise = math.sqrt(float(np.sum(res * res)) / (k * max(n - tr, 1.0)))
    return SmoothedChannel(spl, float(lam), float(tr), noise)


def motion_from_raw(raw: RawTelemetry, dt: float = 0.01) -> TelemetryImport:
    """The replay's channels from raw telemetry (module docstring), at ``t_0 + k dt``."""
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt: got {dt!r}, expected a finite sample time > 0 s")
    t = raw.time
    sp = smooth_gcv(t, raw.speed)
    path = smooth_gcv(t, np.column_stack((raw.x, raw.y)))
    n_out = math.floor((t[-1] - t[0]) / dt + 1e-9) + 1
    if n_out < 2:
        raise ValueError(f"dt = {dt!r} s gives fewer than 2 samples over the telemetry")
    tt = t[0] + np.arange(n_out) * dt
    v = np.maximum(np.asarray(sp.spline(tt), dtype=float), 0.0)
    ax = np.asarray(sp.spline(tt, 1), dtype=float)
    d1 = np.asarray(path.spline(tt, 1), dtype=float)
    d2 = np.asarray(path.spline(tt, 2), dtype=float)
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    ground = np.hypot(d1[:, 0], d1[:, 1])
    # curvature of the path; at a standstill (no path speed) none
    slow = STANDSTILL_SPEED
    kappa = np.where(ground > slow, cross / np.maximum(ground, slow) ** 3, 0.0)
    if "distance" in raw.channels:
        dist = np.interp(tt, t, raw.channels["distance"])
    else:
        dist = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * dt)))
    f = np.column_stack((ax, v * v * kappa, np.full(n_out, STANDARD_GRAVITY)))
    w = np.column_stack((np.zeros(n_out), np.zeros(n_out), v * kappa))
    motion = VehicleMotion(tt - tt[0], f, w, dist, v)
    return TelemetryImport(motion, sp, path, raw)


def import_telemetry(path: str | os.PathLike[str], dt: float = 0.01) -> TelemetryImport:
    """:func:`motion_from_raw` of :func:`read_raw_telemetry`."""
    return motion_from_raw(read_raw_telemetry(path), dt)
