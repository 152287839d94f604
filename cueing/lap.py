"""Full laps: a quasi-steady-state lap of a point-mass F1 car over a track.

A track is a sequence of straights and constant-radius corners (its curvature along the
lap distance; positions are not needed). The car is the point mass of
:class:`cueing.vehicle.BrakingManoeuvre` (mass, drag and downforce areas, tyre friction)
with an engine power limit. The lap is the classical quasi-steady-state (QSS) lap-time
simulation (e.g. Brayshaw & Harrison 2005, "A quasi steady state approach to race car lap
simulation in order to understand the effects of racing line and centre of gravity
location", Proc. IMechE D 219(6); the method of OptimumLap and of most F1 teams' first
lap-time tools):

1. Apex speed at every point: the steady speed at which the tyre grip holds the car on
   the curvature ``kappa`` and overcomes the drag: ``(m v^2 kappa)^2 + D^2 = (mu N)^2``
   with ``N = m g + L``, ``L = 0.5 rho ClA v^2``, ``D = 0.5 rho CdA v^2``, i.e. ``v^2 = mu
   m g / (sqrt((m kappa)^2 + (0.5 rho CdA)^2) - 0.5 mu rho ClA)`` (unbounded if the
   denominator is not positive: downforce grows as fast as the need). With tyre load
   sensitivity (``LapCar.load_sensitivity`` ``k > 0``) the grip is ``mu N (N/(m g))^-k``
   instead of ``mu N`` and the apex speed is the root of the (concave) grip surplus,
   found by bisection.
2. Forward pass (acceleration): ``m dv/dt = min(P / v, F_grip) - D``, with ``F_grip =
   mu N sqrt(1 - (a_y / a_y,max)^2)`` the grip left by the lateral acceleration ``a_y = v^2
   kappa`` (friction circle, isotropic ``mu``), ``N = m g + L``, ``D = 0.5 rho CdA v^2``;
   ``v`` capped by the apex speed. A rear-wheel-drive car (``LapCar.driven_load_fraction
   r < 1``) puts down at most the driven axle's share of that grip, ``F <= mu_e (r N +
   (h/L)(F - D))`` with ``mu_e = F_grip / N`` (load transfer ``h/L``,
   ``LapCar.cg_height_ratio``).
3. Backward pass (braking): ``m dv/dt = -(F_grip + D)`` integrated backwards from each
   apex, the brakes at the grip limit (as the braking manoeuvre's full braking).
4. The speed is the smaller of the two; the lap is periodic (a flying lap): solved over
   three copies of the track, the middle one kept.

The steps use ``v^2`` as the state over ``ds`` (``d(v^2)/ds = 2 a``, exact for constant
``a`` over the step). The QSS profile has acceleration steps where the car switches from
braking to cornering to accelerating (infinite jerk: a real driver needs 0.1-0.2 s to
build brake pressure, :class:`~cueing.vehicle.BrakingManoeuvre` ``brake_rise_time``), so
the time histories are low-pass filtered (zero phase, second-order Butterworth applied
forwards and backwards, ``smoothing_frequency``), periodically extended so the lap joins
itself. The specific force at the driver's head is that of the point mass on a level
road: ``f = [dv/dt, v^2 kappa, g]`` in vehicle axes (x forward, y left, z up; a left turn
has ``kappa > 0``), the angular velocity ``[0, 0, v kappa]`` (yaw rate); no pitch, roll,
heave, kerbs or gear shifts.

:func:`braking_switch_distances` pre-processes a lap into a phase schedule for the
miscue-reduction strategies (paper, section 6: "additional pre-processing of the track to
estimate when the respective filters or horizons should be used"): the lap distances at
which each braking zone's onset cue is over, and where the zone ends, for
``phase.rule = "distance"``.
"""

from __future__ import annotations

import hashlib
import math
import os
import sys
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import signal

from .frames import STANDARD_GRAVITY
from .vehicle import BrakingManoeuvre, VehicleMotion

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "CARS",
    "F1_2024",
    "LapCar",
    "LapProfile",
    "Track",
    "TrackError",
    "TrackSegment",
    "braking_switch_distances",
    "car_from_spec",
    "car_spec",
    "default_track",
    "lap_motion",
    "load_track",
    "speed_profile",
]

FloatArray = NDArray[np.float64]

#: Distance step of the QSS passes [m].
PROFILE_STEP = 0.5


class TrackError(ValueError):
    """A track that cannot be used; the message names the file, segment and key."""


@dataclass(frozen=True)
class TrackSegment:
    """A straight (``curvature`` 0) or a constant-radius corner of a track.

    Attributes
    ----------
    length : float
        Length along the racing line [m], > 0.
    curvature : float
        ``1 / radius`` [1/m]; > 0 turning left, < 0 turning right, 0 straight.
    """

    length: float
    curvature: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.length) and self.length > 0.0):
            raise TrackError(f"length: got {self.length!r}, expected a finite value > 0 m")
        if not math.isfinite(self.curvature):
            raise TrackError(f"curvature: got {self.curvature!r}, expected a finite value")


@dataclass(frozen=True)
class Track:
    """A closed track as its curvature along the lap distance."""

    name: str
    segments: tuple[TrackSegment, ...]

    def __post_init__(self) -> None:
        if not self.segments:
            raise TrackError(f"track {self.name!r}: no segments")

    @property
    def length(self) -> float:
        """Lap length [m]."""
        return float(sum(s.length for s in self.segments))

    @property
    def heading_change(self) -> float:
        """Net heading change over a lap [rad] (+-2 pi for a closed, non-crossing track)."""
        return float(sum(s.length * s.curvature for s in self.segments))

    def curvature(self, distance: FloatArray) -> FloatArray:
        """Curvature [1/m] at lap distances [m] (taken modulo the lap length)."""
        ends = np.cumsum([s.length for s in self.segments])
        kappa = np.array([s.curvature for s in self.segments])
        d = np.mod(np.asarray(distance, dtype=float), ends[-1])
        idx = np.minimum(np.searchsorted(ends, d, side="right"), len(ends) - 1)
        out: FloatArray = kappa[idx]
        return out


def default_track() -> Track:
    """A fictional 5.3 km circuit ("Cueing Park"): a 1 km main straight into an 18 m
    hairpin, a 45 m chicane, a 250 m sweeper, medium corners and a long 120 m right-hander
    onto the final straight; heading closes to one turn. Its lap at the default car: 83.6 s,
    up to 365 km/h, 6.2 g braking (5.7 g smoothed), 4.1 g cornering (tests/test_lap.py)."""
    s, c = _straight, _corner
    return Track(
        "Cueing Park",
        (
            s(1000.0), c(18.0, 170.0, "right"), s(180.0), c(45.0, 70.0, "left"), s(120.0),
            c(45.0, 75.0, "right"), s(650.0), c(250.0, 80.0, "right"), s(300.0),
            c(90.0, 110.0, "left"), s(250.0), c(60.0, 90.0, "right"), s(500.0),
            c(140.0, 60.0, "right"), s(200.0), c(30.0, 95.0, "left"), s(400.0),
            c(120.0, 160.0, "right"), s(350.0),
        ),
    )  # fmt: skip


def _straight(length: float) -> TrackSegment:
    return TrackSegment(length, 0.0)


def _corner(radius: float, angle_deg: float, turn: str) -> TrackSegment:
    sign = 1.0 if turn == "left" else -1.0
    return TrackSegment(radius * math.radians(angle_deg), sign / radius)


def load_track(path: str | os.PathLike[str]) -> Track:
    """Read a track TOML file::

        name = "My circuit"          # optional, default: the file name
        [[segment]]
        length = 1000.0              # a straight [m]
        [[segment]]
        radius = 18.0                # a corner: radius [m], > 0
        angle = 170.0                # turned angle [deg], > 0
        turn = "right"               # "left" or "right"

    Raises :class:`TrackError` naming the file, the segment (1-based) and the key.
    """
    p = Path(path)
    try:
        with p.open("rb") as fh:
            data = tomllib.load(fh)
    except OSError as exc:
        raise TrackError(f"{p}: cannot read track file: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise TrackError(f"{p}: not valid TOML: {exc}") from exc
    extra = set(data) - {"name", "segment"}
    if extra:
        raise TrackError(f"{p}: unknown key(s) {sorted(extra)}, expected 'name', 'segment'")
    name = data.get("name", p.stem)
    if not isinstance(name, str):
        raise TrackError(f"{p}: name: got {name!r}, expected a string")
    raw = data.get("segment")
    if not isinstance(raw, list) or not raw:
        raise TrackError(f"{p}: no [[segment]] tables")
    segments = []
    for i, seg in enumerate(raw, start=1):
        where = f"{p}: segment {i}"
        if not isinstance(seg, dict):
            raise TrackError(f"{where}: expected a table")
        keys = set(seg)
        if keys == {"length"}:
            segments.append(_track_segment(where, "length", seg["length"], None, None))
        elif keys == {"radius", "angle", "turn"}:
            turn = seg["turn"]
            if turn not in ("left", "right"):
                raise TrackError(f"{where}: turn: got {turn!r}, expected 'left' or 'right'")
            segments.append(_track_segment(where, "radius", seg["radius"], seg["angle"], turn))
        else:
            raise TrackError(
                f"{where}: keys {sorted(keys)}, expected either 'length' (a straight) or "
                "'radius', 'angle' and 'turn' (a corner)"
            )
    return Track(name, tuple(segments))


def _track_segment(where: str, key: str, value: Any, angle: Any, turn: str | None) -> TrackSegment:
    for k, v in ((key, value), ("angle", angle)):
        if k == "angle" and turn is None:
            continue
        if (
            isinstance(v, bool)
            or not isinstance(v, int | float)
            or not (math.isfinite(v) and v > 0.0)
        ):
            unit = "deg" if k == "angle" else "m"
            raise TrackError(f"{where}: {k}: got {v!r}, expected a finite value > 0 {unit}")
    if turn is None:
        return _straight(float(value))
    return _corner(float(value), float(angle), turn)


_CAR_DEFAULTS = BrakingManoeuvre()


@dataclass(frozen=True)
class LapCar:
    """The lap's car: the point mass of :class:`~cueing.vehicle.BrakingManoeuvre` (same
    defaults, one place for them) with an engine power limit.

    Attributes
    ----------
    mass, air_density, drag_area, downforce_area, friction_coefficient : float
        As :class:`~cueing.vehicle.BrakingManoeuvre` [kg, kg/m^3, m^2, m^2, -];
        ``friction_coefficient`` applies in every direction (friction circle).
    power : float
        Power at the wheels [W], > 0. Default 735 kW (about 1000 hp: a 2022-2025 F1 power
        unit with full electrical deployment; our assumption, no deployment limits).
    smoothing_frequency : float
        Cut-off of the zero-phase low-pass filter of the QSS time histories [Hz], > 0.
        Default 3 Hz: a 0.15 s step response, the braking manoeuvre's brake rise time.
    load_sensitivity : float
        Tyre load sensitivity ``k`` [-], in [0, 1): the grip force is ``mu N (N / (m
        g))^(-k)`` at a normal load ``N`` (:meth:`grip`), so ``friction_coefficient``
        holds at the static load and falls as downforce adds load (a power law, the same
        per tyre as for the whole car). Default 0: constant ``mu``.
    driven_load_fraction : float
        Share ``r`` of the normal load (weight and downforce) on the driven wheels [-], in
        (0, 1]. The drive force is limited by the driven axle's grip: the grip per unit
        load of the whole car times the driven axle's load ``r N + (h/L) m a`` (the
        longitudinal load transfer of an acceleration ``a``), times the same share of its
        friction circle left by the cornering as the car's. Default 1: every wheel driven
        (the drive may use the whole grip).
    cg_height_ratio : float
        Centre-of-mass height over wheelbase ``h/L`` [-], >= 0: the load transfer onto
        the driven (rear) axle under acceleration. Default 0.
    """

    mass: float = _CAR_DEFAULTS.mass
    air_density: float = _CAR_DEFAULTS.air_density
    drag_area: float = _CAR_DEFAULTS.drag_area
    downforce_area: float = _CAR_DEFAULTS.downforce_area
    friction_coefficient: float = _CAR_DEFAULTS.friction_coefficient
    power: float = 735e3
    smoothing_frequency: float = 3.0
    load_sensitivity: float = 0.0
    driven_load_fraction: float = 1.0
    cg_height_ratio: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            non_negative = f.name in (
                "drag_area", "downforce_area", "load_sensitivity", "cg_height_ratio"
            )  # fmt: skip
            ok = (
                not isinstance(v, bool)
                and isinstance(v, int | float)
                and math.isfinite(v)
                and (v >= 0.0 if non_negative else v > 0.0)
            )
            if not ok:
                op = ">=" if non_negative else ">"
                raise ValueError(f"{f.name}: got {v!r}, expected a finite value {op} 0")
        if not self.load_sensitivity < 1.0:
            raise ValueError(
                f"load_sensitivity: got {self.load_sensitivity!r}, expected a value in [0, 1) "
                "(at 1 the grip would not grow with the load)"
            )
        if not self.driven_load_fraction <= 1.0:
            raise ValueError(
                f"driven_load_fraction: got {self.driven_load_fraction!r}, expected a value "
                "in (0, 1] (a share of the normal load)"
            )

    def grip(self, normal_load: FloatArray | float) -> FloatArray:
        """Tyre grip force at a total normal load [N]: ``mu N (N / (m g))^(-k)``, ``k`` the
        ``load_sensitivity`` (``mu`` holds at the static load ``m g``)."""
        n = np.asarray(normal_load, dtype=float)
        mu, k = self.friction_coefficient, self.load_sensitivity
        if k == 0.0:
            out: FloatArray = mu * n
            return out
        n0 = self.mass * STANDARD_GRAVITY
        out = mu * n0 * np.power(np.maximum(n, 0.0) / n0, 1.0 - k)
        return out

    def _aero(self) -> tuple[float, float]:
        """Downforce and drag per v^2 [N s^2/m^2]."""
        q = 0.5 * self.air_density
        return q * self.downforce_area, q * self.drag_area

    def apex_speed(self, curvature: FloatArray) -> FloatArray:
        """Steady cornering speed on a curvature, the grip holding the car and overcoming
        the drag (module docstring) [m/s]; inf where the grip never runs out."""
        kl, kd = self._aero()
        m, mu = self.mass, self.friction_coefficient
        need = np.hypot(m * np.asarray(curvature, dtype=float), kd)  # force per v^2
        if self.load_sensitivity == 0.0:
            den = need - mu * kl
            safe = np.where(den > 0.0, den, 1.0)
            v2 = np.where(den > 0.0, mu * m * STANDARD_GRAVITY / safe, np.inf)
            out: FloatArray = np.sqrt(v2)
            return out
        # grip(m g + kl u) - need u is concave in u = v^2 and positive at u = 0: one root,
        # found by bisection below the speed at which even a straight runs out of grip
        # against the drag (or a bound far above any car's top speed without drag)
        g0 = m * STANDARD_GRAVITY

        def h(u: FloatArray) -> FloatArray:
            out_h: FloatArray = self.grip(g0 + kl * u) - need * u
            return out_h

        u_hi = np.full(need.shape, 1e6)  # (1000 m/s)^2
        unbounded = h(u_hi) >= 0.0
        lo = np.zeros(need.shape)
        hi = u_hi.copy()
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            pos = h(mid) >= 0.0
            lo = np.where(pos, mid, lo)
            hi = np.where(pos, hi, mid)
        out = np.where(unbounded, np.inf, np.sqrt(lo))
        return out

    def top_speed(self) -> float:
        """Straight-line speed at which the power equals the drag power [m/s]."""
        _, kd = self._aero()
        return math.inf if kd == 0.0 else float((self.power / kd) ** (1.0 / 3.0))


#: A 2024 Formula 1 car in qualifying trim, for laps of real circuits (README, "Real
#: circuits"). Each value, its source or derivation:
#:
#: * ``mass`` 805 kg: the FIA 2024 Formula 1 Technical Regulations (Art. 4.1) minimum mass
#:   of 798 kg with the driver, plus ~7 kg of fuel for a qualifying run (our assumption).
#: * ``power`` 684 kW at the wheels: the fuel-flow limit of 100 kg/h (Art. 5.1.4) times the
#:   fuel's lower heating value, ~43 MJ/kg, times a ~50 % brake thermal efficiency (as
#:   claimed by the power-unit makers since 2017): 600 kW from the engine; plus the 120 kW
#:   MGU-K limit (Art. 5.2.2); times ~0.95 for the gearbox (our assumption). The 4 MJ per
#:   lap MGU-K deployment limit is not modelled (full deployment everywhere).
#: * ``drag_area`` 1.15 m^2, ``downforce_area`` 4.5 m^2: ``C_D = 0.77`` and ``C_L = 3.0``
#:   on a ~1.5 m^2 frontal area, in the range Katz (2006, "Aerodynamics of race cars",
#:   Annu. Rev. Fluid Mech. 38, 27-63) gives for F1 cars (lift-to-drag ratio about 3-4); one
#:   medium-downforce setting for every circuit (teams trim Monza lower, Suzuka higher).
#:   Top speed 357 km/h.
#: * ``friction_coefficient`` 1.95 at the static load, ``load_sensitivity`` 0.2 (grip
#:   ``~ N^0.8``): slick racing tyres (mu about 1.6-2.2; the friction coefficient falls with
#:   the load, Milliken & Milliken 1995, "Race Car Vehicle Dynamics", ch. 2; the F1 tyre of
#:   Perantoni & Limebeer 2014, "Optimal control for a Formula One car with variable
#:   parameters", Vehicle System Dynamics 52(5), has mu 1.75-1.80 at 2 kN per tyre and
#:   1.40-1.45 at 6 kN, i.e. ``k`` about 0.2); our assumption, no tyre data are published.
#: * ``driven_load_fraction`` 0.55, ``cg_height_ratio`` 0.083: only the rear wheels are
#:   driven (Technical Regulations); ~55 % of the load on the rear axle (our assumption;
#:   F1 cars run ~45 % on the front), a 0.30 m centre of mass on the 3.6 m maximum
#:   wheelbase (the 2022-2025 regulations' limit; 0.30 m is the value fitted to a 2022
#:   qualifying lap in the fastest-lap project's ferrari-2022-australia car). This limits
#:   the traction to 1.7 g at low speed (2.3 g when every wheel could drive).
#:
#: **Calibration, honestly**: the aerodynamic and tyre values were chosen on a coarse grid
#: (``downforce_area`` 4-5, ``friction_coefficient`` 1.8-2.2, ``load_sensitivity``
#: 0.15-0.3) against the 2024 pole laps of Monza and Suzuka on the TUMFTM racing lines; they
#: are therefore fitted to the same laps they are compared with, within physically
#: plausible ranges. Catalunya is not met (docs/io.md, "Why Catalunya is not met"): it stays
#: 5-8 % slower than Monza and Suzuka relative to their poles for every car of that grid,
#: a geometry problem of the 2007-2022 racing line, not of the car.
F1_2024 = LapCar(
    mass=805.0,
    power=684e3,
    drag_area=1.15,
    downforce_area=4.5,
    friction_coefficient=1.95,
    load_sensitivity=0.2,
    driven_load_fraction=0.55,
    cg_height_ratio=0.3 / 3.6,
)

#: Named cars of the scenario key ``lap.car`` and ``cueing lap --car``.
CARS: dict[str, LapCar] = {"default": LapCar(), "f1_2024": F1_2024}


def car_spec(car: LapCar) -> str:
    """``car`` as a one-line text that :func:`car_from_spec` turns back into the same car
    (every field as ``name=value``, exact: ``repr`` of each float); the form a lap car takes
    as one FMU string parameter (the Cueing FMU's ``mpc.preview_car``)."""
    return ",".join(f"{f.name}={float(getattr(car, f.name))!r}" for f in fields(car))


def car_from_spec(text: str) -> LapCar:
    """A :class:`LapCar` from a text: empty (the defaults), a name of :data:`CARS`, and/or
    comma-separated ``field=value`` entries over it (``"f1_2024"``, ``"f1_2024, mass=810"``,
    ``"mass=810, power=7e5"``; :func:`car_spec` writes the last form).

    Raises ``ValueError`` naming the entry: an unknown car or field, a value that is not a
    number, or a value the car refuses (:class:`LapCar`'s own message).
    """
    if not isinstance(text, str):
        raise ValueError(f"got {text!r}, expected a text (a car name and/or field=value)")
    entries = [e.strip() for e in text.split(",") if e.strip()]
    base = LapCar()
    if entries and "=" not in entries[0]:
        name = entries.pop(0)
        if name not in CARS:
            raise ValueError(f"car {name!r} is not one of {sorted(CARS)}")
        base = CARS[name]
    names = {f.name for f in fields(LapCar)}
    values: dict[str, float] = {}
    for entry in entries:
        key, sep, value = (x.strip() for x in entry.partition("="))
        if not sep:
            raise ValueError(f"entry {entry!r}: expected field=value (a car name comes first)")
        if key not in names:
            raise ValueError(f"entry {entry!r}: unknown field {key!r}, expected one of "
                             f"{sorted(names)}")  # fmt: skip
        try:
            values[key] = float(value)
        except ValueError:
            raise ValueError(f"entry {entry!r}: {value!r} is not a number") from None
    kwargs = {f.name: getattr(base, f.name) for f in fields(LapCar)}
    kwargs.update(values)
    return LapCar(**kwargs)


@dataclass(frozen=True)
class LapProfile:
    """The QSS solution on the distance grid of one lap.

    Attributes
    ----------
    distance, speed, time : ndarray, shape (N + 1,)
        Lap distance [m] from 0 to the lap length, speed [m/s], time from the start [s].
    acceleration : ndarray, shape (N,)
        Longitudinal acceleration over each step [m/s^2].
    curvature : ndarray, shape (N,)
        Curvature of each step [1/m].
    """

    distance: FloatArray
    speed: FloatArray
    time: FloatArray
    acceleration: FloatArray
    curvature: FloatArray

    @property
    def lap_time(self) -> float:
        """[s]"""
        return float(self.time[-1])


def speed_profile(
    track: Track, car: LapCar | None = None, step: float = PROFILE_STEP
) -> LapProfile:
    """The QSS speed profile of a flying lap (module docstring), on a ``step`` grid."""
    car = LapCar() if car is None else car
    if not (math.isfinite(step) and step > 0.0):
        raise ValueError(f"step: got {step!r}, expected a finite value > 0 m")
    length = track.length
    n = max(1, round(length / step))
    ds = length / n
    mid = (np.arange(3 * n, dtype=float) + 0.5) * ds  # three laps, step midpoints
    kappa = np.ascontiguousarray(track.curvature(mid), dtype=np.float64)
    # The profile is a function of the curvature samples, the grid and the car alone: kept
    # per process (a sweep's worker or an FMU's process runs one circuit many times)
    key = (hashlib.blake2b(kappa.tobytes(), digest_size=20).digest(), n, ds, car)
    hit = _PROFILE_CACHE.get(key)
    if hit is None:
        hit = _qss_profile(kappa, n, ds, car, track.name)
        _PROFILE_CACHE[key] = hit
        while len(_PROFILE_CACHE) > _PROFILE_CACHE_SIZE:
            _PROFILE_CACHE.pop(next(iter(_PROFILE_CACHE)))
    return LapProfile(*(a.copy() for a in hit))


#: Speed profiles computed in this process (:func:`speed_profile`), oldest first.
_PROFILE_CACHE: dict[tuple[Any, ...], tuple[FloatArray, ...]] = {}
_PROFILE_CACHE_SIZE = 8


def _qss_profile(
    kappa: FloatArray, n: int, ds: float, car: LapCar, name: str
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """The QSS passes of :func:`speed_profile` on three laps of step curvatures ``kappa``
    (``3 n`` steps of ``ds``): distance, speed, time, acceleration, curvature of the
    middle lap."""
    v_apex = np.minimum(car.apex_speed(kappa), car.top_speed())
    kl, kd = car._aero()
    m, mu, g, power = car.mass, car.friction_coefficient, STANDARD_GRAVITY, car.power

    sens = car.load_sensitivity
    driven, hl = car.driven_load_fraction, car.cg_height_ratio
    n0 = m * g
    expo = 1.0 - sens
    mu_n0 = mu * n0
    # The passes are scalar recurrences: Python floats from lists (not numpy scalars) and
    # the grip left by the lateral acceleration (friction circle) written out inline,
    # ``sqrt(max(F_grip^2 - (m v^2 |kappa|)^2, 0))``, keep them ~3x faster; the arithmetic
    # is the same operation for operation.
    abs_k = np.abs(kappa).tolist()
    cap2 = (np.minimum(v_apex, 1e9) ** 2).tolist()  # per step, finite
    n3 = 3 * n
    sqrt = math.sqrt
    # forward (acceleration) pass over the three laps, starting at the first apex speed
    fwd = [0.0] * (n3 + 1)
    v2 = cap2[0]
    fwd[0] = v2
    for i in range(n3):
        load = n0 + kl * v2
        grip = mu * load if sens == 0.0 else mu_n0 * (load / n0) ** expo
        lat = m * v2 * abs_k[i]
        left = sqrt(max(grip * grip - lat * lat, 0.0))
        v = sqrt(v2)
        drag = kd * v2
        if driven < 1.0:
            # driven axle: load r N + (h/L)(F - D) at the car's grip per unit load and its
            # share of the friction circle, F = mu_e (r N + hl (F - D)) solved for F
            mu_e = left / load
            den = 1.0 - mu_e * hl
            if den > 0.0:
                left = min(left, max(mu_e * (driven * load - hl * drag) / den, 0.0))
        drive = left if v == 0.0 else min(power / v, left)
        a = (drive - drag) / m
        nxt = max(v2 + 2.0 * a * ds, 0.0)
        c = cap2[i]
        v2 = min(nxt, c, cap2[i + 1] if i + 1 < n3 else c)
        fwd[i + 1] = v2
    # backward (braking) pass
    bwd = [0.0] * (n3 + 1)
    v2 = fwd[-1]
    bwd[-1] = v2
    for i in range(n3 - 1, -1, -1):
        load = n0 + kl * v2
        grip = mu * load if sens == 0.0 else mu_n0 * (load / n0) ** expo
        lat = m * v2 * abs_k[i]
        left = sqrt(max(grip * grip - lat * lat, 0.0))
        a = (left + kd * v2) / m
        c = cap2[i]
        v2 = min(v2 + 2.0 * a * ds, c, cap2[i - 1] if i > 0 else c)
        bwd[i] = v2
    v2 = np.minimum(np.array(fwd), np.array(bwd))[n : 2 * n + 1]
    if not np.all(v2 < 1e16):  # the 1e9 m/s cap: nothing limits the speed
        raise ValueError(
            f"track {name!r}: the car's speed is unbounded (no corner limits it and "
            f"drag_area = {car.drag_area!r} gives no top speed)"
        )
    speed = np.sqrt(v2)
    acc = np.diff(v2) / (2.0 * ds)
    dt = 2.0 * ds / (speed[:-1] + speed[1:])
    time = np.concatenate(([0.0], np.cumsum(dt)))
    grid = np.arange(n + 1, dtype=float) * ds
    return grid, speed, time, acc, kappa[n : 2 * n].copy()


def lap_motion(
    track: Track | None = None,
    car: LapCar | None = None,
    laps: int = 1,
    dt: float = 0.001,
) -> VehicleMotion:
    """Car motion of ``laps`` consecutive flying laps, sampled at ``t = k dt``.

    Returns
    -------
    VehicleMotion
        ``f = [dv/dt, v^2 kappa, g]``, ``omega = [0, 0, v kappa]`` (module docstring),
        ``lap_distance`` restarting from 0 at each lap, ``speed``; smoothed with
        ``car.smoothing_frequency``. The last sample is at or before ``laps`` lap times.
    """
    track = default_track() if track is None else track
    car = LapCar() if car is None else car
    if isinstance(laps, bool) or not isinstance(laps, int) or laps < 1:
        raise ValueError(f"laps: got {laps!r}, expected an integer >= 1")
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt: got {dt!r}, expected a finite sample time > 0 s")
    if not car.smoothing_frequency < 0.5 / dt:
        raise ValueError(
            f"smoothing_frequency: got {car.smoothing_frequency!r} Hz, expected below the "
            f"Nyquist frequency {0.5 / dt:g} Hz of dt = {dt:g} s"
        )
    prof = speed_profile(track, car)
    t_lap = prof.lap_time
    # laps + 2 periodic copies on the time grid; the filter's transients fall outside
    n_lap = laps + 2
    t = np.arange(math.floor(n_lap * t_lap / dt) + 1) * dt
    tl = np.mod(t, t_lap)
    v = np.interp(tl, prof.time, prof.speed)
    d = np.interp(tl, prof.time, prof.distance)
    kappa = track.curvature(d)
    b, a = signal.butter(2, car.smoothing_frequency, fs=1.0 / dt)
    v_f = signal.filtfilt(b, a, v)
    k_f = signal.filtfilt(b, a, kappa)
    keep = (t >= t_lap) & (t <= (laps + 1) * t_lap + 1e-12)
    t_out = t[keep] - t[keep][0]
    v_out = v_f[keep]
    k_out = k_f[keep]
    ax = np.gradient(v_f, dt)[keep]
    dist = np.mod(d[keep], track.length)  # of the unsmoothed profile at the same time
    f = np.column_stack((ax, v_out * v_out * k_out, np.full(t_out.size, STANDARD_GRAVITY)))
    w = np.column_stack((np.zeros(t_out.size), np.zeros(t_out.size), v_out * k_out))
    return VehicleMotion(t_out, f, w, dist, v_out)


def braking_switch_distances(
    motion: VehicleMotion,
    lap_length: float,
    onset_duration: float = 0.25,
    threshold: float = 5.0,
) -> tuple[float, ...]:
    """A track phase schedule for ``phase.rule = "distance"`` from one lap's motion.

    For each braking zone (``f_x < -threshold``, m/s^2): the lap distance ``onset_duration``
    seconds after the zone starts (onset cue over: switch to the miscue phase) and the
    distance at which the zone ends (back to onset). Zones shorter than ``onset_duration``
    give no switch. Distances are from the first lap of ``motion``, increasing, in ``[0,
    lap_length)``. Default 0.25 s: the MPC of the comparison reaches its velocity limit
    0.23 s after the braking onset (``cueing.compare``). A zone across the start/finish
    line: its part before the line gives the miscue switch only (the ``distance`` rule
    returns to onset at each new lap), its part after the line nothing.
    """
    for name, value in (("onset_duration", onset_duration), ("threshold", threshold)):
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{name}: got {value!r}, expected a finite value > 0")
    t, d = motion.time, motion.lap_distance
    first = np.flatnonzero(np.diff(d) < -0.5 * lap_length)
    end = int(first[0]) + 1 if first.size else t.size
    braking = motion.specific_force[:end, 0] < -threshold
    edges = np.diff(braking.astype(np.int8))
    starts = [int(k) for k in np.flatnonzero(edges == 1) + 1]
    stops = [int(k) for k in np.flatnonzero(edges == -1) + 1]
    if braking[0]:
        stops.pop(0)  # the rest of a zone that began before the line: no switch
    across = bool(braking[-1])
    if across:
        stops.append(end - 1)
    out: list[float] = []
    for i, (k0, k1) in enumerate(zip(starts, stops, strict=True)):
        ks = int(np.searchsorted(t, t[k0] + onset_duration))
        if ks >= k1:
            continue
        out.append(float(d[ks]))
        if not (across and i == len(starts) - 1):
            out.append(float(d[k1]))
    return tuple(out)
