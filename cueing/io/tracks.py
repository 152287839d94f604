"""Circuits as users have them: x, y centre lines and racing lines (TUMFTM format).

The TUMFTM racetrack-database (github.com/TUMFTM/racetrack-database, LGPL-3.0; 25 F1 and
DTM circuits) stores a closed loop of points, one per line, ~5 m apart:

* ``<Circuit>_centreline.csv``: ``# x_m,y_m,w_tr_right_m,w_tr_left_m`` (position [m], track
  width to the right and to the left of the centre line [m]);
* ``<Circuit>_raceline.csv``: ``# x_m,y_m``.

The first line is a ``#`` comment naming the columns; the loop closes from the last point
back to the first (a repeated first point at the end is accepted and dropped).

Curvature
---------
The lap needs the curvature ``kappa(s)`` along the lap distance, a second derivative of the
positions: differences of noisy points give nonsense (a 0.1 m position error over 5 m
steps is a curvature error of ~0.01 1/m, a 100 m radius). Each coordinate is fitted by the
**periodic cubic smoothing spline** (Reinsch 1967, Numer. Math. 10, 177-183; Green &
Silverman 1994, "Nonparametric Regression and Generalized Linear Models", ch. 2) in the
chord-length parameter ``u``: the closed curve minimising

    sum_i |r_i - r(u_i)|^2 + lam * integral |r''(u)|^2 du,

and ``kappa = (x' y'' - y' x'') / (x'^2 + y'^2)^(3/2)`` (> 0 turning left). On equally
spaced knots (step ``h``; points further from uniform than :data:`UNIFORM_TOLERANCE` are
first interpolated, without smoothing, onto a uniform chord-length grid) the problem is
circulant: the fitted values are the data's discrete Fourier coefficients times
``1 / (1 + lam K_j)``, ``K_j = 48 sin^4(pi j / n) / (h^3 (2 + cos(2 pi j / n)))`` (the
eigenvalues of ``Q R^-1 Q^T``, Green & Silverman eq. 2.3), and the spline is the periodic
cubic interpolant of the fitted values (their Theorem 2.1). Exact, O(n log n), no end
effects.

**Smoothing criterion** (no magic constant): by default ``lam`` minimises the generalised
cross-validation score ``V = n RSS / (n - tr H)^2`` (Craven & Wahba 1979, Numer. Math. 31,
377-403), ``tr H = sum_j 1 / (1 + lam K_j)``, jointly for ``x`` and ``y`` (isotropic
position noise), over ``lam h^-3`` in [1e-4, 1e8]. GCV estimates the noise from the data
themselves. The database's lines are already smooth (optimiser output, smoothed GPS
traces), and GCV finds almost no white noise in them: it nearly interpolates (RMS
residual below 1 cm). When the position noise ``sigma`` of a source is known, the
**discrepancy principle** (Morozov 1966) is the alternative: the largest ``lam`` whose
RMS residual per coordinate is ``sigma`` (``position_noise``). ``smoothing_factor``
multiplies the chosen ``lam``: ``cueing lap`` reports the lap time at x0.5 and x2 (the
sensitivity), and :func:`fit_curvature` reports ``lam``, the equivalent degrees of
freedom ``tr H`` and the residual.

The smoothed curve is resampled at :data:`SEGMENT_STEP` of arc length into a
:class:`cueing.lap.Track` of that many constant-curvature segments (curvature at each
segment's middle), so that everything accepting a track accepts an imported one.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq, minimize_scalar

from ..lap import Track, TrackError, TrackSegment, load_track
from .layouts import apply_layout
from .points import TrackPoints

__all__ = [
    "SEGMENT_STEP",
    "UNIFORM_TOLERANCE",
    "CurvatureFit",
    "TrackPoints",
    "fit_curvature",
    "load_any_track",
    "read_tumftm_csv",
    "track_from_points",
    "track_from_xy",
    "write_tumftm_csv",
]

FloatArray = NDArray[np.float64]

#: Arc-length step of the imported track's constant-curvature segments [m]. Four times the
#: QSS step (cueing.lap.PROFILE_STEP); finer than any corner's curvature change.
SEGMENT_STEP = 2.0

#: Largest relative deviation of a chord step from the mean step for the points to count as
#: equally spaced [-] (the database: 5.00 +- 0.04 m, under 2 %).
UNIFORM_TOLERANCE = 0.05

#: Search range of log10(lam / h^3) [-]: from interpolation (1e-4: residuals ~1e-5 of the
#: point scatter) to a near-circle (1e8).
_LOG_LAM_RANGE = (-4.0, 8.0)

_X_NAMES = ("x_m", "x")
_Y_NAMES = ("y_m", "y")
_WR_NAMES = ("w_tr_right_m",)
_WL_NAMES = ("w_tr_left_m",)


@dataclass(frozen=True, eq=False)
class CurvatureFit:
    """A smoothing-spline fit of a closed loop.

    Attributes
    ----------
    distance : ndarray, shape (M + 1,)
        Arc length of the smoothed curve from the first point, 0 to the lap length [m].
    curvature : ndarray, shape (M,)
        Curvature at the middle of each :data:`SEGMENT_STEP` interval [1/m].
    lam : float
        Smoothing parameter used [m^3] (the criterion's choice times the factor).
    criterion : str
        ``"gcv"`` or ``"discrepancy"``.
    smoothing_factor : float
        The factor applied to the criterion's choice [-].
    degrees_of_freedom : float
        Equivalent degrees of freedom ``tr H`` per coordinate [-] (the point count for
        interpolation).
    residual_rms : float
        RMS distance between the points and the smoothed curve [m].
    """

    distance: FloatArray
    curvature: FloatArray
    lam: float
    criterion: str
    smoothing_factor: float
    degrees_of_freedom: float
    residual_rms: float

    @property
    def length(self) -> float:
        return float(self.distance[-1])


def read_tumftm_csv(path: str | os.PathLike[str]) -> TrackPoints:
    """Read a TUMFTM-format track CSV (module docstring).

    The header comment must name ``x_m`` and ``y_m``; ``w_tr_right_m`` and ``w_tr_left_m``
    are read when present, other columns are ignored. Raises :class:`cueing.lap.TrackError`
    naming the file, the line and the column.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise TrackError(f"{p}: cannot read track file: {exc}") from exc
    lines = text.splitlines()
    if not lines or not lines[0].lstrip().startswith("#"):
        raise TrackError(
            f"{p}: line 1: expected a '#' comment naming the columns (e.g. '# x_m,y_m'), "
            f"got {lines[0][:60]!r}"
            if lines
            else f"{p}: empty file"
        )
    names = [c.strip() for c in lines[0].lstrip()[1:].split(",")]

    def column(candidates: tuple[str, ...], required: bool) -> int | None:
        for c in candidates:
            if c in names:
                return names.index(c)
        if required:
            raise TrackError(f"{p}: line 1: no column {candidates[0]!r} in the header {names}")
        return None

    ix, iy = column(_X_NAMES, True), column(_Y_NAMES, True)
    iwr, iwl = column(_WR_NAMES, False), column(_WL_NAMES, False)
    rows: list[list[float]] = []
    for lineno, line in enumerate(lines[1:], start=2):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        cells = line.split(",")
        if len(cells) != len(names):
            raise TrackError(
                f"{p}: line {lineno}: {len(cells)} fields, expected {len(names)} ({names})"
            )
        row = []
        for name, cell in zip(names, cells, strict=True):
            try:
                v = float(cell)
            except ValueError:
                raise TrackError(
                    f"{p}: line {lineno}: column {name}: not a number: {cell.strip()!r}"
                ) from None
            if not math.isfinite(v):
                raise TrackError(f"{p}: line {lineno}: column {name}: non-finite value {v!r}")
            row.append(v)
        rows.append(row)
    if len(rows) < 2 * 4:
        raise TrackError(f"{p}: {len(rows)} points, expected at least 8 for a closed loop")
    data = np.array(rows)
    x, y = data[:, ix], data[:, iy]
    if math.hypot(x[-1] - x[0], y[-1] - y[0]) < 1e-6:  # repeated first point
        data, x, y = data[:-1], x[:-1], y[:-1]
    step = np.hypot(np.diff(x, append=x[0]), np.diff(y, append=y[0]))
    if np.any(step <= 0.0):
        k = int(np.flatnonzero(step <= 0.0)[0])
        raise TrackError(f"{p}: line {k + 2}: point repeated at the next line (zero step)")
    name = p.stem
    for suffix in ("_centreline", "_centerline", "_raceline"):
        name = name.removesuffix(suffix)
    wr = data[:, iwr] if iwr is not None else None
    wl = data[:, iwl] if iwl is not None else None
    for label, w in (("w_tr_right_m", wr), ("w_tr_left_m", wl)):
        if w is not None and np.any(w < 0.0):
            k = int(np.flatnonzero(w < 0.0)[0])
            raise TrackError(f"{p}: line {k + 2}: column {label}: negative width {float(w[k])!r}")
    return TrackPoints(name, x.copy(), y.copy(), wr, wl)


def write_tumftm_csv(points: TrackPoints, path: str | os.PathLike[str]) -> Path:
    """Write ``points`` as a TUMFTM-format CSV (the columns :func:`read_tumftm_csv` reads,
    widths when the points have them; every value exact, ``repr``), atomically."""
    from ..fileio import atomic_write

    cols = [points.x, points.y]
    header = "# x_m,y_m"
    if points.width_right is not None and points.width_left is not None:
        cols += [points.width_right, points.width_left]
        header += ",w_tr_right_m,w_tr_left_m"
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(p, "w", encoding="utf-8") as fh:
        fh.write(header + "\n")
        for row in zip(*(c.tolist() for c in cols), strict=True):
            fh.write(",".join(repr(float(v)) for v in row) + "\n")
    return p


def fit_curvature(
    x: FloatArray,
    y: FloatArray,
    smoothing_factor: float = 1.0,
    position_noise: float | None = None,
    step: float = SEGMENT_STEP,
) -> CurvatureFit:
    """Curvature of the closed loop through ``(x, y)`` by the periodic cubic smoothing
    spline (module docstring): ``lam`` by GCV, or by the discrepancy principle if
    ``position_noise`` [m] is given, then multiplied by ``smoothing_factor``."""
    if not (math.isfinite(smoothing_factor) and smoothing_factor > 0.0):
        raise ValueError(f"smoothing_factor: got {smoothing_factor!r}, expected a finite value > 0")
    if position_noise is not None and not (math.isfinite(position_noise) and position_noise > 0.0):
        raise ValueError(
            f"position_noise: got {position_noise!r}, expected a finite value > 0 m or None"
        )
    x, y = _uniform_loop(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    n = x.size
    chord = np.hypot(np.diff(x, append=x[0]), np.diff(y, append=y[0]))
    h = float(chord.mean())
    theta = 2.0 * np.pi * np.arange(n) / n
    K = 48.0 * np.sin(0.5 * theta) ** 4 / (2.0 + np.cos(theta))  # times h^-3: lam in h^3
    X, Y = np.fft.fft(x), np.fft.fft(y)
    power = (np.abs(X) ** 2 + np.abs(Y) ** 2) / n  # Parseval: sums of squares over i

    def rss(lam_n: float) -> float:
        damp = lam_n * K / (1.0 + lam_n * K)
        return float(np.sum(power * damp * damp))

    def gcv(log_lam: float) -> float:
        lam_n = 10.0**log_lam
        tr = float(np.sum(1.0 / (1.0 + lam_n * K)))
        return 2 * n * rss(lam_n) / (2 * n - 2 * tr) ** 2

    lo, hi = _LOG_LAM_RANGE
    if position_noise is None:
        grid = np.linspace(lo, hi, 121)
        scores = np.array([gcv(v) for v in grid])
        k = int(np.argmin(scores))
        a, b = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
        best = minimize_scalar(gcv, bounds=(a, b), method="bounded", options={"xatol": 1e-4})
        log_lam = float(best.x) if best.fun <= scores[k] else float(grid[k])
        criterion = "gcv"
    else:
        target = 2 * n * position_noise**2  # both coordinates
        if rss(10.0**hi) <= target:
            log_lam = hi
        elif rss(10.0**lo) >= target:
            log_lam = lo
        else:
            log_lam = float(brentq(lambda v: rss(10.0**v) - target, lo, hi, xtol=1e-6))
        criterion = "discrepancy"
    lam_n = 10.0**log_lam * smoothing_factor
    damp = 1.0 / (1.0 + lam_n * K)
    xs = np.real(np.fft.ifft(X * damp))
    ys = np.real(np.fft.ifft(Y * damp))
    u = np.concatenate(([0.0], np.cumsum(chord)))
    sx = CubicSpline(u, np.append(xs, xs[0]), bc_type="periodic")
    sy = CubicSpline(u, np.append(ys, ys[0]), bc_type="periodic")
    # arc length of the smoothed curve (the spline's parameter is the raw chord length)
    fine = np.linspace(0.0, float(u[-1]), 8 * n + 1)
    speed = np.hypot(sx(fine, 1), sy(fine, 1))
    arc = np.concatenate(([0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(fine))))
    length = float(arc[-1])
    m = max(4, round(length / step))
    s_edges = np.linspace(0.0, length, m + 1)
    u_mid = np.interp(0.5 * (s_edges[1:] + s_edges[:-1]), arc, fine)
    dx, dy = sx(u_mid, 1), sy(u_mid, 1)
    ddx, ddy = sx(u_mid, 2), sy(u_mid, 2)
    kappa = (dx * ddy - dy * ddx) / np.power(dx * dx + dy * dy, 1.5)
    res = np.hypot(xs - x, ys - y)
    return CurvatureFit(
        distance=s_edges,
        curvature=np.asarray(kappa, dtype=float),
        lam=float(lam_n * h**3),
        criterion=criterion,
        smoothing_factor=float(smoothing_factor),
        degrees_of_freedom=float(np.sum(damp)),
        residual_rms=float(np.sqrt(np.mean(res * res))),
    )


def _uniform_loop(x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The loop itself if its chord steps are within :data:`UNIFORM_TOLERANCE` of their
    mean, else its periodic cubic interpolant at equal chord-length steps (same count)."""
    chord = np.hypot(np.diff(x, append=x[0]), np.diff(y, append=y[0]))
    if np.max(np.abs(chord / chord.mean() - 1.0)) <= UNIFORM_TOLERANCE:
        return x, y
    u = np.concatenate(([0.0], np.cumsum(chord)))
    sx = CubicSpline(u, np.append(x, x[0]), bc_type="periodic")
    sy = CubicSpline(u, np.append(y, y[0]), bc_type="periodic")
    uu = np.linspace(0.0, float(u[-1]), x.size + 1)[:-1]
    return np.asarray(sx(uu), dtype=float), np.asarray(sy(uu), dtype=float)


def track_from_xy(
    name: str,
    x: FloatArray,
    y: FloatArray,
    smoothing_factor: float = 1.0,
    position_noise: float | None = None,
) -> tuple[Track, CurvatureFit]:
    """A :class:`cueing.lap.Track` from a closed loop of points, and its curvature fit
    (:func:`fit_curvature`)."""
    fit = fit_curvature(x, y, smoothing_factor, position_noise)
    seg = np.diff(fit.distance)
    segments = zip(seg, fit.curvature, strict=True)
    track = Track(name, tuple(TrackSegment(float(ds), float(k)) for ds, k in segments))
    return track, fit


def track_from_points(
    points: TrackPoints, smoothing_factor: float = 1.0, position_noise: float | None = None
) -> tuple[Track, CurvatureFit]:
    """:func:`track_from_xy` of points read by :func:`read_tumftm_csv`."""
    return track_from_xy(points.name, points.x, points.y, smoothing_factor, position_noise)


def load_any_track(
    path: str | os.PathLike[str], smoothing_factor: float = 1.0, layout: str | None = None
) -> Track:
    """A track from a file: a track TOML (:func:`cueing.lap.load_track`) or, for a ``.csv``
    suffix, a TUMFTM centre or racing line (:func:`read_tumftm_csv`, curvature by
    :func:`fit_curvature`), edited to ``layout`` if given
    (:func:`cueing.io.layouts.apply_layout`: ``"2023"`` removes Catalunya's chicane)."""
    p = Path(path)
    if p.suffix.lower() == ".csv":
        points = read_tumftm_csv(p)
        if layout:
            try:
                points = apply_layout(points, layout)
            except ValueError as exc:
                raise TrackError(f"{p}: {exc}") from exc
        return track_from_points(points, smoothing_factor)[0]
    if layout:
        raise TrackError(f"{p}: layout {layout!r}: layouts edit TUMFTM .csv lines only")
    return load_track(p)
