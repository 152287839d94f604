"""Model predictive motion cueing (Salisbury & Limebeer section 3.2), one entry point for 1
and 6 degrees of freedom.

:class:`MPCCueing` with ``MPCParameters(freedoms="surge")`` (the default) is the paper's
surge problem (:mod:`.surge`: exact single-axis stroke, the formulation notes there); any
other ``freedoms`` selection builds a :class:`~.coupled.CoupledMPCCueing`: the coupled
problem with the six perceived channels of :mod:`cueing.perception` (gravity tilt
included), per-leg rows through the full leg Jacobian and the tilt-rate limit
(:mod:`.coupled`). :mod:`.preview` holds the reference preview from a lap.
"""

from . import coupled as _coupled  # noqa: F401 (registers the coupled problem with MPCCueing)
from .coupled import LAP_TUNING
from .surge import (
    DAQP_STATUS,
    INACCURATE_ACCEPT_TOL,
    MISCUE_COSTS,
    PREVIEWS,
    SOLVERS,
    MPCCueing,
    MPCParameters,
    MPCSolverError,
    parse_freedoms,
    prepositioned_pose,
)

__all__ = [
    "DAQP_STATUS",
    "INACCURATE_ACCEPT_TOL",
    "LAP_TUNING",
    "MISCUE_COSTS",
    "PREVIEWS",
    "SOLVERS",
    "MPCCueing",
    "MPCParameters",
    "MPCSolverError",
    "parse_freedoms",
    "prepositioned_pose",
]
