"""The points of a closed track line as read from a file (:class:`TrackPoints`), shared
by the importer (:mod:`.tracks`) and the layout edits (:mod:`.layouts`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class TrackPoints:
    """The points of a closed loop as read (no repeated end point).

    Attributes
    ----------
    name : str
        The circuit name (the file name without ``_centreline``/``_raceline``).
    x, y : ndarray, shape (N,)
        Positions [m].
    width_right, width_left : ndarray, shape (N,) or None
        Track width to the right and to the left [m] (centre lines only).
    """

    name: str
    x: FloatArray
    y: FloatArray
    width_right: FloatArray | None = None
    width_left: FloatArray | None = None
