"""Circuit layouts: which season's layout a database file is, edits to another season's
layout, and the qualifying poles to compare a lap with.

A circuit changes over the years while a database file stays as it was measured. The
TUMFTM racetrack-database (2021) has Barcelona-Catalunya with the turn-14/15 chicane that
was used from 2007 to 2022 and removed for 2023 (the circuit's announcement of 27 February
2023: back to the original last two corners, 4.657 km, 18 m shorter than the 4.675 km
chicane layout). A lap of that file must be compared with a pole on the same layout; or the
file must be edited to the layout of the pole. Both are here, explicitly:

* :data:`DATABASE_LAYOUTS`: the layout (seasons) each database circuit file has.
* :data:`POLES`: qualifying pole laps [s] with their season, layout and source.
* :data:`LAYOUT_EDITS` and :func:`apply_layout`: a documented geometry edit that turns a
  database file into another layout (``cueing lap TRACK.csv --layout 2023``, a scenario's
  ``[vehicle] lap.track_layout = "2023"``). No per-circuit correction factor exists: a lap
  of an edited file is the same model on a different geometry.

**The edit** (:func:`bridge`): the points strictly between two given positions (the nearest
points of the line to ``start`` and ``end``) are replaced by a quintic Hermite curve that
matches the line's position, tangent and curvature vector at both ends (G2: no jump in
curvature, so the QSS lap sees no artificial apex), with end-derivative lengths equal to
the length of the circular arc with the ends' chord and turning angle (so that a bridge
over part of a circle is that circle) times ``tangent_scale``, resampled at the line's own point
spacing; centre-line widths are interpolated linearly along the bridge. The geometry of a
removed-and-rebuilt section is not in the database, so the bridge is an approximation of
the real tarmac. It is checked against what is published: the length change of the
Catalunya edit on the centre line is -22.7 m against the official -18 m (the database's
centre line is itself 24 m, 0.5 %, shorter than the official 4.675 km), and its effect on
the lap is reported with ``tangent_scale`` 0.7 and 1.4 (docs/io.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline

from .points import TrackPoints

__all__ = [
    "DATABASE_LAYOUTS",
    "LAYOUT_EDITS",
    "POLES",
    "LayoutEdit",
    "Pole",
    "apply_layout",
    "bridge",
    "pole_for",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Pole:
    """A qualifying pole lap."""

    circuit: str
    season: int
    layout: str  # a key of the circuit's layouts ("2007-2022", "2023-", "current")
    time: float  # [s]
    driver: str
    source: str


@dataclass(frozen=True)
class LayoutEdit:
    """A geometry edit from a database file's layout to another season's layout."""

    circuit: str
    layout: str  # the resulting layout (the name a user gives: "2023")
    description: str
    start: tuple[float, float]  # [m], database frame: the section starts at the nearest point
    end: tuple[float, float]  # [m]: and ends at the nearest point to this
    official_length_change: float  # [m], published
    source: str


#: The layout of each circuit file of the TUMFTM racetrack-database (commit e59595d, 2021)
#: that this project uses, by circuit name.
DATABASE_LAYOUTS: dict[str, str] = {
    "Monza": "current",  # unchanged since the 2000 first-chicane rebuild
    "Suzuka": "current",  # unchanged since 2003 (130R, casio chicane)
    "Catalunya": "2007-2022",  # with the turn-14/15 chicane (introduced 2007, removed 2023)
}

#: Qualifying poles [s] the laps are compared with (shared/data/tracks/README.md for 2024).
POLES: tuple[Pole, ...] = (
    Pole("Monza", 2024, "current", 79.327, "L. Norris", "shared/data/tracks/README.md"),
    Pole("Suzuka", 2024, "current", 88.197, "M. Verstappen", "shared/data/tracks/README.md"),
    Pole("Catalunya", 2024, "2023-", 71.383, "L. Norris", "shared/data/tracks/README.md"),
    Pole(
        "Catalunya",
        2022,
        "2007-2022",
        78.750,
        "C. Leclerc",
        "formula1.com qualifying report, 21 May 2022; motorsport.com results",
    ),
)

#: Layout edits by (circuit, layout name).
LAYOUT_EDITS: dict[tuple[str, str], LayoutEdit] = {
    ("Catalunya", "2023"): LayoutEdit(
        circuit="Catalunya",
        layout="2023-",
        description="the turn-14/15 chicane removed: from the exit of turn 13 to the entry "
        "of the last corner (New Holland) as one G2 curve, the original last two corners "
        "used again from 2023",
        start=(-60.0, 382.0),
        end=(101.0, 326.0),
        official_length_change=-18.0,
        source="Circuit de Barcelona-Catalunya announcement, 27 Feb 2023 (4.657 km, 18 m "
        "shorter than the 4.675 km chicane layout)",
    ),
}


def pole_for(circuit: str, layout: str | None = None, season: int | None = None) -> Pole:
    """The pole of ``circuit`` on ``layout`` (default: the database file's) in ``season``
    (default: the latest on that layout). ``ValueError`` naming what was asked if none."""
    layout = DATABASE_LAYOUTS.get(circuit) if layout is None else _layout_name(circuit, layout)
    found = [
        p
        for p in POLES
        if p.circuit == circuit and p.layout == layout and season in (None, p.season)
    ]
    if not found:
        raise ValueError(f"no pole of {circuit!r} on layout {layout!r} (season {season})")
    return max(found, key=lambda p: p.season)


def _layout_name(circuit: str, layout: str) -> str:
    edit = LAYOUT_EDITS.get((circuit, layout))
    return edit.layout if edit is not None else layout


def apply_layout(points: TrackPoints, layout: str, tangent_scale: float = 1.0) -> TrackPoints:
    """``points`` (a database centre or racing line) edited to ``layout``
    (:data:`LAYOUT_EDITS`); the name becomes ``<circuit>-<layout>``. ``ValueError`` naming
    the layout and the known edits if there is none for this circuit."""
    edit = LAYOUT_EDITS.get((points.name, layout))
    if edit is None:
        known = ", ".join(f"{c} {lay!r}" for c, lay in LAYOUT_EDITS) or "none"
        raise ValueError(
            f"layout {layout!r}: no edit for circuit {points.name!r} (known edits: {known})"
        )
    i0 = _nearest(points, edit.start)
    i1 = _nearest(points, edit.end)
    out = bridge(points, i0, i1, tangent_scale)
    return replace(out, name=f"{points.name}-{layout}")


def _nearest(points: TrackPoints, at: tuple[float, float]) -> int:
    return int(np.argmin(np.hypot(points.x - at[0], points.y - at[1])))


def _loop_derivatives(x: FloatArray, y: FloatArray, i: int) -> tuple[FloatArray, FloatArray]:
    """Unit tangent and curvature vector (d/ds, d2/ds2 of the position) of the closed loop's
    periodic cubic interpolant in chord length at point ``i``."""
    chord = np.hypot(np.diff(x, append=x[0]), np.diff(y, append=y[0]))
    u = np.concatenate(([0.0], np.cumsum(chord)))
    sx = CubicSpline(u, np.append(x, x[0]), bc_type="periodic")
    sy = CubicSpline(u, np.append(y, y[0]), bc_type="periodic")
    d1 = np.array([float(sx(u[i], 1)), float(sy(u[i], 1))])
    d2 = np.array([float(sx(u[i], 2)), float(sy(u[i], 2))])
    speed = float(np.hypot(*d1))
    tangent = d1 / speed
    # curvature vector of the curve: the normal part of d2 over speed^2
    curv = (d2 - np.dot(d2, tangent) * tangent) / speed**2
    return tangent, curv


def bridge(points: TrackPoints, i0: int, i1: int, tangent_scale: float = 1.0) -> TrackPoints:
    """The loop with its points strictly between ``i0`` and ``i1`` (in the direction of
    travel, across the start if ``i1 < i0``) replaced by a G2 quintic Hermite curve from
    point ``i0`` to point ``i1`` (module docstring), resampled at the mean spacing of the
    removed section. The loop is rotated so that it still starts at its first point when
    that point is kept."""
    n = points.x.size
    if not (0 <= i0 < n and 0 <= i1 < n) or i0 == i1:
        raise ValueError(f"bridge: got points {i0} and {i1}, expected two points of 0..{n - 1}")
    if not (math.isfinite(tangent_scale) and tangent_scale > 0.0):
        raise ValueError(f"tangent_scale: got {tangent_scale!r}, expected a finite value > 0")
    shift = -i0  # work on the loop rotated to start at i0
    x = np.roll(points.x, shift)
    y = np.roll(points.y, shift)
    j1 = (i1 - i0) % n
    t0, k0 = _loop_derivatives(x, y, 0)
    t1, k1 = _loop_derivatives(x, y, j1)
    p0 = np.array([x[0], y[0]])
    p1 = np.array([x[j1], y[j1]])
    # derivative length: the length of the circular arc with this chord and turning angle
    # (a quintic Hermite then reproduces a circular arc to ~1e-3 in curvature; tested)
    theta = abs(math.atan2(t0[0] * t1[1] - t0[1] * t1[0], float(np.dot(t0, t1))))
    arc_factor = 1.0 if theta < 1e-9 else (theta / 2.0) / math.sin(theta / 2.0)
    d = tangent_scale * arc_factor * float(np.hypot(*(p1 - p0)))
    t = np.linspace(0.0, 1.0, 4001)[:, None]
    h00 = 1 - 10 * t**3 + 15 * t**4 - 6 * t**5
    h10 = t - 6 * t**3 + 8 * t**4 - 3 * t**5
    h20 = 0.5 * t**2 - 1.5 * t**3 + 1.5 * t**4 - 0.5 * t**5
    h01 = 10 * t**3 - 15 * t**4 + 6 * t**5
    h11 = -4 * t**3 + 7 * t**4 - 3 * t**5
    h21 = 0.5 * t**3 - t**4 + 0.5 * t**5
    curve = (
        h00 * p0 + h10 * (t0 * d) + h20 * (k0 * d * d)
        + h01 * p1 + h11 * (t1 * d) + h21 * (k1 * d * d)
    )  # fmt: skip
    arc = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(curve, axis=0).T))))
    removed = float(np.sum(np.hypot(np.diff(x[: j1 + 1]), np.diff(y[: j1 + 1]))))
    m = max(2, round(arc[-1] / (removed / j1)))
    s = np.linspace(0.0, float(arc[-1]), m + 1)[1:-1]  # new interior points
    bx = np.interp(s, arc, curve[:, 0])
    by = np.interp(s, arc, curve[:, 1])

    def spliced(a: FloatArray, inner: FloatArray) -> FloatArray:
        rolled = np.roll(a, shift)
        out = np.concatenate((rolled[:1], inner, rolled[j1:]))
        # back to the original start when it is kept (it lies outside the removed section)
        keep_start = (0 - i0) % n
        if keep_start == 0 or keep_start >= j1:
            idx = keep_start if keep_start == 0 else keep_start - j1 + 1 + inner.size
            out = np.roll(out, -idx)
        return out

    def widths(w: FloatArray | None) -> FloatArray | None:
        if w is None:
            return None
        rolled = np.roll(w, shift)
        inner = rolled[0] + (rolled[j1] - rolled[0]) * s / arc[-1]
        return spliced(w, inner)

    return TrackPoints(
        points.name,
        spliced(points.x, bx),
        spliced(points.y, by),
        widths(points.width_right),
        widths(points.width_left),
    )
