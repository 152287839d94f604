"""Importers: real circuits and real telemetry into the library's types.

As pvlib's ``iotools``: one module per source format, each returning the library's own
objects (:class:`cueing.lap.Track`, :class:`cueing.vehicle.VehicleMotion`).

* :mod:`cueing.io.tracks` -- x, y centre lines and racing lines in the TUMFTM
  racetrack-database format; curvature from GCV smoothing splines.
* :mod:`cueing.io.telemetry` -- logged telemetry (CSV with units in the header, the JSON
  layout of public F1 telemetry archives) into the replay's channels.
* :func:`track_data_dir` -- where the circuits of the shared data folder are.
"""

from __future__ import annotations

import os
from pathlib import Path

from .tracks import (
    CurvatureFit,
    TrackPoints,
    fit_curvature,
    load_any_track,
    read_tumftm_csv,
    track_from_points,
    track_from_xy,
)

__all__ = [
    "TRACK_DATA_ENV",
    "CurvatureFit",
    "TrackPoints",
    "fit_curvature",
    "load_any_track",
    "read_tumftm_csv",
    "track_data_dir",
    "track_from_points",
    "track_from_xy",
]

#: Environment variable naming a folder of TUMFTM track files (overrides the search).
TRACK_DATA_ENV = "CUEING_TRACK_DATA"


def track_data_dir() -> Path | None:
    """The folder of the shared circuit files, or None if there is none.

    In order: ``$CUEING_TRACK_DATA``; then ``shared/data/tracks`` in the folder holding the
    ``cueing`` package's repository or in the nearest of its parents (``<repo>/../shared``:
    a clone with the shared folder beside it, as in CI; a git worktree deeper down).
    """
    env = os.environ.get(TRACK_DATA_ENV)
    if env:
        p = Path(env)
        return p if p.is_dir() else None
    repo = Path(__file__).resolve().parent.parent.parent
    for folder in (repo, *repo.parents):
        cand = folder / "shared" / "data" / "tracks"
        if cand.is_dir():
            return cand
    return None
