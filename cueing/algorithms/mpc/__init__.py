"""Model predictive motion cueing (Salisbury & Limebeer section 3.2), one formulation for 1
and 6 degrees of freedom.

:class:`MPCCueing` (:mod:`.coupled`) plans the freedoms of ``MPCParameters.freedoms``
against the six perceived channels of :mod:`cueing.perception` (gravity tilt included),
with per-leg rows through the full leg Jacobian and the tilt-rate limit; the default
``freedoms="surge"`` (five freedoms held) is the paper's surge problem. :mod:`.surge` holds
the parameters and the shared base, :mod:`.constraints` the leg rows along a plan,
:mod:`.preview` the reference preview from a lap.
"""

from .coupled import LAP_TUNING, MPCCueing
from .surge import (
    DAQP_STATUS,
    INACCURATE_ACCEPT_TOL,
    MISCUE_COSTS,
    PREVIEWS,
    SOLVERS,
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
