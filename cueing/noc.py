"""Numerical optimal control (NOC) baseline: the best achievable, non-causal surge cue.

Salisbury & Limebeer, "An algorithm for false cue reduction and prepositioning", section 3.3
and section 5.1. Over a whole, known manoeuvre the platform surge acceleration is chosen to
minimise the perceived specific force error (eq. 12)

.. math:: J = \\int_{t_0}^{t_f} (\\hat a_{ref}(t) - \\hat a_{sim}(t))^2 \\, dt

subject to the platform and vestibular dynamics (eq. 13) and the actuator limits (eq. 14-16),
which here are imposed on every leg through the *nonlinear* hexapod kinematics, not on a
linearised surge axis. It is the reference against which causal algorithms (classical, LQG,
MPC) are compared; the paper's GPOPS-II solution is replaced by a direct method with CasADi and
IPOPT.

Formulation (surge only; sway, heave and the rotations are held at zero)
-----------------------------------------------------------------------
* Control ``u`` = platform surge acceleration ``a_sim`` [m/s^2], piecewise constant over each
  solve interval ``[t_k, t_k + T)`` (as in the paper, where ``u`` is the simulator
  acceleration). Acceleration rather than jerk as the control: the leg acceleration limit is
  then a plain (nonlinear) path constraint on ``u``, the problem has the fewest variables,
  and IPOPT converges in a few tens of iterations without regularisation; a jerk control
  would smooth ``u`` but penalises nothing the paper's cost penalises.
* States ``x = [z_1, z_2, v, s]``: the two otolith states of the simulator driver
  (:func:`cueing.vestibular.otolith_ss` of the surge otolith, input ``f_x = a_sim`` since the
  platform does not tilt), platform surge velocity ``v`` [m/s] and displacement ``s`` [m].
  Perceived ``a_hat_sim = C z`` (strictly proper, ``D = 0``).
* Discretisation: direct multiple shooting on the uniform solve grid (default 100 Hz). The
  dynamics are linear, so the zero-order-hold discretisation ``x_{k+1} = A_d x_k + B_d u_k``
  is *exact* for a piecewise-constant ``u`` (matrix exponential); all nonlinearity is in the
  constraints. The same ZOH convention as :class:`cueing.vestibular.VestibularFilter`, so
  the achieved perception equals what the vestibular model computes from the solved
  acceleration to rounding.
* Reference ``a_hat_ref``: the surge component of :func:`cueing.vestibular.perceived` of the
  car's specific force and angular velocity, on the solve grid.
* Cost: trapezoidal rule on the grid, ``T sum_k c_k (a_hat_ref,k - a_hat_sim,k)^2`` with
  ``c_0 = c_N = 1/2``. With ``cost="switched"`` (section 5.1, eq. 17-18)
  ``J = int beta e^2 w + a_sim^2 (1 - w) dt`` with the smooth switch

  .. math:: w(t) = \\tfrac12 \\left(1 + \\tfrac{2}{\\pi} \\arctan(-k (t - t_s))\\right),

  the ``e^2`` term on the nodes (trapezoid), the ``a_sim^2`` term at the interval midpoints.
  *Correction of the paper*: eq. (18) prints ``w = 1/2 (1 + atan(-k (t - t_0)))``, which
  runs from ``1/2 (1 + pi/2) = 1.29`` to ``1/2 (1 - pi/2) = -0.29`` and so makes the weights
  negative; the text says ``w`` "changes from 1 to 0", which is the normalised form above.
* Actuator limits (eq. 14-16) on every leg ``i`` at every node, with the leg kinematics built
  symbolically from :meth:`cueing.hexapod.Hexapod.leg_lengths_symbolic`: ``l(q)``,
  ``l_dot = J(q) q_dot`` (``casadi.jtimes``) and ``l_ddot = J(q) q_ddot + J_dot(q, q_dot)
  q_dot``::

      min_length <= l_i(q_k) <= max_length                  k = 0 .. N
      |l_dot_i(q_k, q_dot_k)| <= max_velocity               k = 0 .. N
      |l_ddot_i(q_k, q_dot_k, u_k)| <= max_acceleration     k = 0 .. N-1, both ends
      |l_ddot_i(q_{k+1}, q_dot_{k+1}, u_k)| <= max_acceleration  of each interval

  Between nodes the constraints are not imposed (standard for direct methods); with
  ``|u| <= 6 m/s^2`` and ``T = 0.01 s`` a displacement can overshoot its node values by at
  most ``|u| T^2 / 8 < 8e-5 m`` inside an interval, and ``v`` is linear between nodes.
* Boundary conditions (prepositioning, section 4.1): start at rest at the front,
  ``s(t_0) = preposition_fraction * e_+`` with ``e_+`` the positive single-axis surge
  excursion (:meth:`cueing.hexapod.Hexapod.single_axis_excursion`), ``v(t_0) = 0``, otolith
  at rest; end (``end_condition``) at rest at the rear ``s(t_f) = preposition_fraction * e_-``
  (``"rear_at_rest"``, default), at rest anywhere (``"at_rest"``, the paper's remark in 5.1.2
  that dropping the end position reduces the false cue) or free (``"free"``).

After IPOPT returns, the status is checked (:class:`NOCSolverError` otherwise), the velocity
and displacement are re-integrated exactly from the solved acceleration (so that the three
are consistent to rounding) and every leg limit is re-checked with the numpy
:class:`~cueing.hexapod.Hexapod`.

Result files (:meth:`NOCResult.save` / :meth:`NOCResult.load`) are ``.npz`` archives, see
:data:`FILE_FORMAT`; :class:`NOCReplay` replays a result as a :class:`CueingAlgorithm` named
``"noc"`` for the cueing FMU.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time as _time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from .algorithms.base import CueingAlgorithm, Phase, PlatformDemand
from .fileio import atomic_write
from .hexapod import POSE_AXES, Hexapod, default_hexapod
from .perception import cab_stimulus
from .vehicle import VehicleMotion, resample
from .vestibular import (
    CHANNELS,
    REID_NAHON_1985,
    REID_NAHON_1985_THRESHOLDS,
    REST_STIMULUS,
    TILT_RATE_THRESHOLD,
    VestibularParameters,
    perceived,
    vestibular_ss,
)

__all__ = [
    "BRAKING_ONSET",
    "COSTS",
    "END_CONDITIONS",
    "FILE_FORMAT",
    "FILE_VERSION",
    "JOIN_ATTEMPTS",
    "MIN_PIECE",
    "ROTATION_WEIGHT",
    "SINGULARITY_CHECK_TOLERANCE",
    "SINGULARITY_STOP_GAIN",
    "SUCCESS_STATUSES",
    "TILT_RATE_LIMIT",
    "NOCFileError",
    "NOCParameters",
    "NOCReplay",
    "NOCResult",
    "NOCSolverError",
    "channel_costs",
    "channel_weights",
    "noc_cost",
    "singularity_floor",
    "singularity_requirement",
    "solve_noc",
    "switch_weight",
]

FloatArray = NDArray[np.float64]

#: Accepted values of :attr:`NOCParameters.end_condition`.
END_CONDITIONS: tuple[str, ...] = ("rear_at_rest", "at_rest", "free")
#: Accepted values of :attr:`NOCParameters.cost`.
COSTS: tuple[str, ...] = ("tracking", "switched")
#: IPOPT return statuses accepted as a solution. ``Solved_To_Acceptable_Level`` is accepted
#: because the acceptable constraint tolerance is set to the strict one (see
#: :func:`solve_noc`), so it only relaxes the optimality tolerance.
SUCCESS_STATUSES: tuple[str, ...] = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
#: Relative tolerance of the post-solve check ``sigma_min(J) >= floor`` [-]. IPOPT keeps the
#: constraints ``g_k >= 0`` (the leading principal minors of ``J^T J - s^2 I``, each over
#: its neutral value) to its constraint tolerance (1e-6) in ``g``, whose slope in
#: ``sigma_min`` shrinks with the other singular values near a singular pose: measured
#: down to -4.96e-5 of the floor (Monza segment).
#: The lap formulation plans 10 % above the safety layer's floor.
SINGULARITY_CHECK_TOLERANCE = 1e-3
#: ``L`` of the stop-pose term of the singularity constraint [1/m]
#: (:attr:`NOCParameters.singularity_stop_deceleration`): ``sigma (sigma - s) >= L |dl|``.
#: With ``sigma(J(q + dq)) >= sigma(J(q)) - L' |dq|`` and ``|dq| <= |dl| / sigma`` the stop
#: pose of the safety layer's leg brake keeps ``sigma >= s`` if ``L >= L'``; measured at the
#: nodes of three lap-segment plans where that stop pose was below the floor (built-in
#: chicane, Monza, with the floor alone), the largest ``L'`` they imply is 1.20 (Monza);
#: 2 leaves a margin (docs/noc6.md).
SINGULARITY_STOP_GAIN = 2.0
#: ``format`` entry of the metadata of a result file.
FILE_FORMAT = "cueing.noc-trajectory"
#: ``version`` entry of the metadata of a result file (incremented on incompatible changes).
#: Version 2 adds the six-channel perception arrays; version 1 (surge) files still load.
FILE_VERSION = 2
#: File versions :meth:`NOCResult.load` reads.
READABLE_VERSIONS: tuple[int, ...] = (1, 2)

#: Weight of the three rotational (canal) channels in the six-channel cost
#: [(m/s^2)^2 / (rad/s)^2]; the translational (otolith) channels weigh 1. It is the squared
#: ratio of the surge otolith's perception threshold (0.17 m/s^2) to the roll canal's (3 deg/s)
#: in :data:`cueing.vestibular.REID_NAHON_1985_THRESHOLDS`: a perceived error at the
#: threshold costs the same in either channel. About 10.5.
ROTATION_WEIGHT: float = (
    REID_NAHON_1985_THRESHOLDS.specific_force[0] / REID_NAHON_1985_THRESHOLDS.angular_velocity[0]
) ** 2
#: Default bound on the roll and pitch rates (the tilt rate) [rad/s]:
#: :data:`cueing.vestibular.TILT_RATE_THRESHOLD` (3 deg/s, Groen & Bles 2004; Reid & Nahon 1985).
TILT_RATE_LIMIT: float = TILT_RATE_THRESHOLD

_SURGE = 0


# ======================================================================================
# Errors
# ======================================================================================
class NOCSolverError(RuntimeError):
    """IPOPT did not solve the NOC problem (or the solution failed the limit re-check).

    Parameters
    ----------
    status : str
        IPOPT return status (``solver.stats()['return_status']``), or ``"Limit_Check_Failed"``
        when IPOPT reported success but the re-integrated trajectory violates a leg limit.
    iterations : int
        IPOPT iterations performed.
    message : str
        Explanation.

    Attributes
    ----------
    status, iterations
        As given.
    """

    def __init__(self, status: str, iterations: int, message: str) -> None:
        self.status = status
        self.iterations = iterations
        super().__init__(
            f"NOC solve failed: IPOPT status {status!r} after {iterations} iteration(s): {message}"
        )


class NOCFileError(ValueError):
    """A NOC trajectory file is unreadable or invalid; the message names file and field.

    Attributes
    ----------
    path : str
        The file.
    field : str
        The offending entry (array or metadata key), or ``"(file)"``.
    problem : str
        What is wrong and what is expected.
    """

    def __init__(self, path: str | os.PathLike[str], field: str, problem: str) -> None:
        self.path = os.fspath(path)
        self.field = field
        self.problem = problem
        super().__init__(f"{self.path}: field {field!r}: {problem}")


# ======================================================================================
# Parameters
# ======================================================================================
@dataclass(frozen=True)
class NOCParameters:
    """Settings of the NOC problem and of IPOPT.

    Attributes
    ----------
    sample_time : float
        Solve grid step ``T`` [s]; the control is constant over each step. Default 0.01
        (100 Hz).
    preposition_fraction : float
        Start / end surge positions as a fraction of the positive / negative single-axis
        surge excursion of the hexapod [-], in [0, 1). Default 0.95 (front / rear of the
        workspace, section 4.1). 0 starts (and ends) at neutral.
    release_time : float
        Time before which the platform is held at rest at the start position [s], on the
        motion's time axis (the control is fixed to zero on every interval that ends at or
        before it). Default ``-inf``: free from the first sample, so the optimiser may use
        any lead-in of the manoeuvre to pre-move the platform. Set it to the braking onset
        to start the cue "at the front at rest" exactly when the manoeuvre starts.
    end_condition : str
        ``"rear_at_rest"`` (default: ``s(t_f)`` at the rear, ``v(t_f) = 0``), ``"at_rest"``
        (``v(t_f) = 0`` only) or ``"free"``.
    cost : str
        ``"tracking"`` (eq. 12, default) or ``"switched"`` (eq. 17-18).
    error_weight : float
        ``beta`` of eq. (17), weight of the squared perception error before the switch
        [-]. Only for ``cost="switched"``. Default 10.
    switch_time : float
        ``t_s`` of the switch of eq. (18) [s], on the motion's time axis. Only for
        ``cost="switched"``. Default 1.5 (after the velocity limit is reached in the
        default braking manoeuvre, whose braking starts at 1 s).
    switch_sharpness : float
        ``k`` of eq. (18) [1/s]; ``w`` is 0.03 (0.97) at ``10/k`` after (before) the switch.
        Default 50.
    reference_gain : float
        Scale ``k_ref`` on the car's specific force before its perception model [-], >= 0:
        the reference of eq. (12) is ``k_ref a_hat_car`` (a linear otolith model perceives
        ``k_ref f`` as ``k_ref a_hat(f)``). Default 1 (the unscaled car cue). A scale below
        one is the usual motion-cueing practice when the car's cue is far beyond the
        platform (F1 braking: -23 m/s^2 perceived against about 3 m/s^2 of platform
        acceleration); it makes the quadratic cost weigh the false cue against the onset
        in proportion to what the platform can deliver.
    tolerance : float
        IPOPT ``tol`` (scaled NLP optimality) [-]. Default 1e-8.
    constraint_tolerance : float
        IPOPT ``constr_viol_tol`` and ``acceptable_constr_viol_tol`` [m, m/s, m/s^2]; also
        the tolerance of the post-solve leg-limit re-check. Default 1e-6.
    max_iter : int
        IPOPT iteration limit [-]. Default 500.
    verbose : bool
        Print IPOPT's iteration log (``print_level`` 5 instead of 0). Default False.
    freedoms : tuple of str
        The pose freedoms that move, names of :data:`cueing.hexapod.POSE_AXES`; the others
        are held at zero. Default ``("surge",)`` (the paper's surge problem: the six-DOF
        formulation with five freedoms held); all six for a lap.
    tilt_rate_limit : float
        Bound on the roll and pitch rates at every node [rad/s], > 0. Default
        :data:`TILT_RATE_LIMIT` (3 deg/s).
    rotation_weight : float
        Weight of the rotational channels in the cost [(m/s^2)^2 / (rad/s)^2], >= 0; also
        of the rotational accelerations in the switched cost's second term. Default
        :data:`ROTATION_WEIGHT`.
    singularity_margin : float
        Smallest singular value of the leg Jacobian ``J = d l / d pose`` (Euler-angle
        columns, :meth:`cueing.hexapod.Hexapod.jacobian`) kept at every node, as a fraction
        of the neutral pose's, in [0, 1): the quantity and the definition of the safety
        layer's singularity-distance floor (:class:`cueing.safety.SafetyLayer`, default
        :data:`cueing.safety.SINGULARITY_MARGIN`), so that a plan above the layer's margin
        is never held off a near-singular pose by it. Imposed as ``J^T J - s^2 I`` positive
        semidefinite (its six leading principal minors ``>= 0``) per node (see "Singularity
        constraint" in docs/noc6.md) and re-checked after the solve with the exact SVD.
        Default 0 (off: the braking study's surge problem stays
        far from any singular pose, ``sigma_min >= 0.36`` against the layer's 0.149).
    singularity_stop_deceleration : float
        Deceleration of the safety layer's leg brake [m/s^2], > 0 (its ``a_brake``), for the
        layer's second singularity check, at the stop pose of that brake: with a finite
        value the floor at a node rises with the leg travel to a stop ``dl_i = w_i^2 / (2
        a_b)`` (``w = J q_dot``) to ``s_req = (s + sqrt(s^2 + 4 L |dl|)) / 2``, i.e.
        ``sigma (sigma - s) >= L |dl|`` with :data:`SINGULARITY_STOP_GAIN` ``L`` (a
        first-order bound of the stop pose's ``sigma_min``, calibrated on lap segments).
        Default ``inf`` (no stop-pose term). Only with ``singularity_margin > 0``.
    window : float or None
        ``None`` (default): one solve over the whole manoeuvre. Otherwise the length of the
        receding windows [s]: each window is solved from the state at its first node,
        ends at rest (so that the next window is always feasible: the previous plan to
        rest, then at rest, which is also its primal start) and commits its first
        ``window - overlap`` seconds; the next starts at the last committed node from the
        exactly re-integrated state. The last window (up to 1.5 ``window`` - ``overlap``/2
        long) has the end condition.
    overlap : float
        Overlap of consecutive windows [s], ``0 < overlap < window``. Default 5.
    compiled : bool
        Compile the per-node derivative functions to C (CasADi code generation, ``gcc
        -O0``) and cache the shared libraries in ``$CUEING_CACHE_DIR`` (default
        ``~/.cache/cueing/noc``), keyed by a hash of the generated code: about 10x faster
        derivatives, after a one-off compilation of about a minute per problem structure
        (hexapod, vestibular model, freedoms, step, weights). Default False (CasADi's
        virtual machine; no compiler needed).
    rest_points : tuple of float or str
        Times [s] at which the platform is held at rest at the start pose (the prepositioned
        front, no rotation): they split the manoeuvre into independent pieces, each solved
        from rest to rest (by windows if :attr:`window` is set), which :attr:`workers`
        processes solve in parallel. ``"braking"``: the braking onsets of the motion (the car's
        longitudinal specific force falls below :data:`BRAKING_ONSET`), where the paper's
        prepositioning puts the platform at the front at rest anyway. Points closer than
        :data:`MIN_PIECE` to each other or to the ends are dropped. Default ``()`` (one piece).
        The perception is re-simulated over the whole manoeuvre afterwards; each piece was
        optimised with the driver's vestibular state at rest at its start (the loss against
        one solve is measured in docs/noc6.md).
    workers : int
        Processes solving the pieces (or chunks) in parallel (``multiprocessing``
        ``spawn``), >= 1. Default 1 (in this process).
    chunks : int
        Consecutive chunks each piece is cut into for a parallel windowed solve, >= 1 (only
        with :attr:`window`; ignored without): chunk ``j > 0`` starts ``window + overlap``
        before its cut, from the piece's start state (a burn-in); every chunk is solved by
        receding windows in one of :attr:`workers` processes (the first in this one), and
        at each cut ``c`` one join window of length :attr:`window`, from the true state at
        ``c - (window - overlap)``, ends exactly at the next chunk's platform pose and rate
        at ``c + overlap``; the next chunk's controls follow (the perception is re-simulated
        over the whole manoeuvre). A join that fails is tried again after one receding
        window from the true state (:data:`JOIN_ATTEMPTS` in all); then, as for a chunk that
        failed, the rest of that chunk is one chain of windows from the true state. Chunks
        shorter than three windows are merged. Default 1 (one
        chain of windows; the loss of two chunks against it is measured in docs/noc6.md).
    warm_start : bool
        Start each window after the first from the previous window's multipliers over the
        overlap (zero elsewhere), with :data:`WARM_START_OPTIONS`; the primal warm start
        over the overlap is always used. Default False (fewer iterations in some windows,
        more in others on the lap segments tried; no benchmark record, see docs/noc6.md).
    ipopt_options : dict
        Further IPOPT options (names without the ``ipopt.`` prefix, e.g.
        ``{"mu_strategy": "adaptive"}``), applied after the ones :func:`solve_noc` sets.
        Default none.
    """

    sample_time: float = 0.01
    preposition_fraction: float = 0.95
    release_time: float = -math.inf
    end_condition: str = "rear_at_rest"
    cost: str = "tracking"
    error_weight: float = 10.0
    switch_time: float = 1.5
    switch_sharpness: float = 50.0
    reference_gain: float = 1.0
    tolerance: float = 1e-8
    constraint_tolerance: float = 1e-6
    max_iter: int = 500
    verbose: bool = False
    freedoms: tuple[str, ...] = ("surge",)
    tilt_rate_limit: float = TILT_RATE_LIMIT
    rotation_weight: float = ROTATION_WEIGHT
    singularity_margin: float = 0.0
    singularity_stop_deceleration: float = math.inf
    window: float | None = None
    overlap: float = 5.0
    compiled: bool = False
    rest_points: tuple[float, ...] | str = ()
    workers: int = 1
    chunks: int = 1
    warm_start: bool = False
    ipopt_options: dict[str, Any] = field(default_factory=dict, hash=False)

    def __post_init__(self) -> None:
        fr = self.freedoms
        if isinstance(fr, str) or not isinstance(fr, (tuple, list)):
            raise ValueError(
                f"NOCParameters.freedoms: got {fr!r}, expected a list of names from {POSE_AXES}"
            )
        bad = [x for x in fr if x not in POSE_AXES]
        if bad or not fr or len(set(fr)) != len(fr):
            raise ValueError(
                f"NOCParameters.freedoms: got {fr!r}, expected distinct names from {POSE_AXES}"
            )
        object.__setattr__(self, "freedoms", tuple(x for x in POSE_AXES if x in fr))
        rw = self.rotation_weight
        if not (
            isinstance(rw, (int, float))
            and not isinstance(rw, bool)
            and math.isfinite(rw)
            and rw >= 0.0
        ):
            raise ValueError(
                f"NOCParameters.rotation_weight: got {rw!r}, expected a finite number >= 0"
            )
        sm = self.singularity_margin
        if not (
            isinstance(sm, (int, float)) and not isinstance(sm, bool) and 0.0 <= sm < 1.0
        ):
            raise ValueError(
                f"NOCParameters.singularity_margin: got {sm!r}, expected a fraction in [0, 1)"
            )
        sd = self.singularity_stop_deceleration
        if not (
            isinstance(sd, (int, float)) and not isinstance(sd, bool) and not math.isnan(sd)
            and sd > 0.0
        ):
            raise ValueError(
                f"NOCParameters.singularity_stop_deceleration: got {sd!r}, expected a "
                "deceleration > 0 [m/s^2] (inf: none)"
            )
        win = self.window
        if win is not None:
            ok = isinstance(win, (int, float)) and not isinstance(win, bool)
            if not (ok and math.isfinite(win) and win > 0.0):
                raise ValueError(
                    f"NOCParameters.window: got {win!r}, expected None or a time > 0 [s]"
                )

        def positive(name: str, unit: str) -> None:
            v = getattr(self, name)
            ok = isinstance(v, (int, float)) and not isinstance(v, bool)
            if not (ok and math.isfinite(v) and v > 0.0):
                raise ValueError(
                    f"NOCParameters.{name}: got {v!r}, expected a finite number > 0 {unit}"
                )

        for name, unit in (
            ("sample_time", "[s]"),
            ("error_weight", "[-]"),
            ("switch_sharpness", "[1/s]"),
            ("tolerance", "[-]"),
            ("constraint_tolerance", "[m, m/s, m/s^2]"),
            ("tilt_rate_limit", "[rad/s]"),
            ("overlap", "[s]"),
        ):
            positive(name, unit)
        if self.window is not None and not self.overlap < self.window:
            raise ValueError(
                f"NOCParameters.overlap: got {self.overlap!r}, expected less than the "
                f"window {self.window!r} [s]"
            )
        kr = self.reference_gain
        if (
            not (isinstance(kr, (int, float)) and not isinstance(kr, bool) and math.isfinite(kr))
            or kr < 0.0
        ):
            raise ValueError(
                f"NOCParameters.reference_gain: got {kr!r}, expected a finite number >= 0 [-]"
            )
        f = self.preposition_fraction
        if not (isinstance(f, (int, float)) and not isinstance(f, bool) and 0.0 <= f < 1.0):
            raise ValueError(
                f"NOCParameters.preposition_fraction: got {f!r}, expected a number in [0, 1)"
            )
        if self.end_condition not in END_CONDITIONS:
            raise ValueError(
                f"NOCParameters.end_condition: got {self.end_condition!r}, "
                f"expected one of {END_CONDITIONS}"
            )
        if self.cost not in COSTS:
            raise ValueError(f"NOCParameters.cost: got {self.cost!r}, expected one of {COSTS}")
        rt = self.release_time
        if not (
            isinstance(rt, (int, float))
            and not isinstance(rt, bool)
            and not math.isnan(rt)
            and rt < math.inf
        ):
            raise ValueError(
                f"NOCParameters.release_time: got {rt!r}, expected a time [s] (or -inf)"
            )
        ts = self.switch_time
        if not (isinstance(ts, (int, float)) and not isinstance(ts, bool) and math.isfinite(ts)):
            raise ValueError(f"NOCParameters.switch_time: got {ts!r}, expected a finite time [s]")
        mi = self.max_iter
        if not (isinstance(mi, int) and not isinstance(mi, bool) and mi >= 0):
            raise ValueError(f"NOCParameters.max_iter: got {mi!r}, expected an integer >= 0")
        rp = self.rest_points
        if isinstance(rp, str):
            if rp != "braking":
                raise ValueError(
                    f'NOCParameters.rest_points: got {rp!r}, expected "braking" or a list of '
                    "times [s]"
                )
        else:
            ok = isinstance(rp, (tuple, list)) and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                for x in rp
            )
            if not ok:
                raise ValueError(
                    f'NOCParameters.rest_points: got {rp!r}, expected "braking" or a list of '
                    "finite times [s]"
                )
            object.__setattr__(self, "rest_points", tuple(sorted(float(x) for x in rp)))
        wk = self.workers
        if not (isinstance(wk, int) and not isinstance(wk, bool) and wk >= 1):
            raise ValueError(f"NOCParameters.workers: got {wk!r}, expected an integer >= 1")
        ch = self.chunks
        if not (isinstance(ch, int) and not isinstance(ch, bool) and ch >= 1):
            raise ValueError(f"NOCParameters.chunks: got {ch!r}, expected an integer >= 1")
        io = self.ipopt_options
        if not isinstance(io, dict) or not all(
            isinstance(k, str) and isinstance(v, (str, int, float)) for k, v in io.items()
        ):
            raise ValueError(
                f"NOCParameters.ipopt_options: got {io!r}, expected a table of IPOPT option "
                "names (str) to values (str, int or float)"
            )
        object.__setattr__(self, "ipopt_options", dict(io))
        for flag in ("verbose", "compiled", "warm_start"):
            if not isinstance(getattr(self, flag), bool):
                raise ValueError(
                    f"NOCParameters.{flag}: got {getattr(self, flag)!r}, expected a bool"
                )

    def as_dict(self) -> dict[str, Any]:
        """Fields as a JSON-serialisable dict (``-inf`` release time and an infinite stop
        deceleration as ``None``)."""
        d = dataclasses.asdict(self)
        if not math.isfinite(d["release_time"]):
            d["release_time"] = None
        if not math.isfinite(d["singularity_stop_deceleration"]):
            d["singularity_stop_deceleration"] = None
        d["freedoms"] = list(self.freedoms)
        if not isinstance(self.rest_points, str):
            d["rest_points"] = list(self.rest_points)
        return d


def switch_weight(t: FloatArray | float, switch_time: float, sharpness: float) -> Any:
    """Smooth switch ``w(t)`` of eq. (18), normalised to run from 1 to 0.

    ``w(t) = 1/2 (1 + (2/pi) atan(-k (t - t_s)))``: ``w(t_s) = 1/2``, ``w -> 1`` before and
    ``w -> 0`` after the switch (the paper's printed form lacks the ``2/pi`` and does not
    stay in [0, 1]; see the module docstring).

    Parameters
    ----------
    t : float or ndarray
        Time [s].
    switch_time : float
        ``t_s`` [s].
    sharpness : float
        ``k`` [1/s].

    Returns
    -------
    float or ndarray
        ``w`` [-], in (0, 1).
    """
    return 0.5 * (1.0 + (2.0 / math.pi) * np.arctan(-sharpness * (np.asarray(t) - switch_time)))


def channel_weights(rotation_weight: float = ROTATION_WEIGHT) -> FloatArray:
    """Weights of the six perceived channels in :func:`noc_cost`, :data:`CHANNELS` order:
    1 for the otolith channels, `rotation_weight` [(m/s^2)^2 / (rad/s)^2] for the canals."""
    return np.array([1.0, 1.0, 1.0, rotation_weight, rotation_weight, rotation_weight])


def channel_costs(time: ArrayLike, reference: ArrayLike, achieved: ArrayLike) -> FloatArray:
    """Per-channel ``int (y_ref,i - y_sim,i)^2 dt`` (trapezoidal rule), unweighted.

    Parameters
    ----------
    time : array_like, shape (N,)
        Increasing times [s] (need not be uniform).
    reference, achieved : array_like, shape (N, 6)
        Car driver's and simulator driver's perceived specific force [m/s^2] and angular
        velocity [rad/s], :data:`cueing.vestibular.CHANNELS` order.

    Returns
    -------
    ndarray, shape (6,)
        [(m/s^2)^2 s] for the otolith channels, [(rad/s)^2 s] for the canals.
    """
    t = np.asarray(time, dtype=np.float64)
    r = np.asarray(reference, dtype=np.float64)
    a = np.asarray(achieved, dtype=np.float64)
    if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) <= 0.0):
        raise ValueError(f"time: got shape {t.shape}, expected (N,) increasing, N >= 2")
    for name, arr in (("reference", r), ("achieved", a)):
        if arr.shape != (t.size, 6):
            raise ValueError(f"{name}: got shape {arr.shape}, expected ({t.size}, 6)")
    e2 = (r - a) ** 2
    h = np.diff(t)[:, None]
    return np.asarray(np.sum(0.5 * h * (e2[1:] + e2[:-1]), axis=0), dtype=np.float64)


def noc_cost(
    time: ArrayLike,
    reference: ArrayLike,
    achieved: ArrayLike,
    rotation_weight: float = ROTATION_WEIGHT,
) -> float:
    """Eq. (12) generalised to six channels [(m/s^2)^2 s]: the cost the NOC minimises.

    ``J = int sum_i W_i (y_ref,i - y_sim,i)^2 dt`` over the three perceived specific-force
    (otolith) channels (``W = 1``) and the three perceived angular-velocity (canal)
    channels (``W = rotation_weight``, default :data:`ROTATION_WEIGHT`, which makes
    (rad/s)^2 commensurate with (m/s^2)^2 through the perception thresholds), trapezoidal
    rule. With only the surge channel in error it is the paper's eq. (12).

    Parameters
    ----------
    time, reference, achieved
        As :func:`channel_costs`.
    rotation_weight : float
        ``W`` of the canal channels [(m/s^2)^2 / (rad/s)^2].
    """
    return float(channel_weights(rotation_weight) @ channel_costs(time, reference, achieved))


# ======================================================================================
# Result
# ======================================================================================
_ARRAY_FIELDS: tuple[str, ...] = (
    "time",
    "pose",
    "velocity",
    "acceleration",
    "perceived_reference",
    "perceived_achieved",
)
#: Six-channel perception arrays of a result (file version 2; ``None`` for version 1).
_PERCEPTION_FIELDS: tuple[str, ...] = ("reference_perception", "achieved_perception")


@dataclass(frozen=True, eq=False)
class NOCResult:
    """Solved NOC trajectory on the solve grid, in the :class:`PlatformDemand` layout.

    The acceleration is piecewise constant: ``acceleration[k]`` holds on
    ``[time[k], time[k+1])``; the last row is the state after the end (zero when the end
    condition is at rest). ``velocity`` and ``pose`` are its exact integrals at the nodes:
    ``v[k+1] = v[k] + a[k] T``, ``s[k+1] = s[k] + v[k] T + a[k] T^2 / 2``.

    Attributes
    ----------
    time : ndarray, shape (N,)
        Uniform time grid [s] (the motion's time axis).
    pose : ndarray, shape (N, 6)
        Platform pose ``[surge, sway, heave, roll, pitch, yaw]`` [m, rad] (the held
        freedoms zero; surge starts at the prepositioned front position).
    velocity : ndarray, shape (N, 6)
        Pose rate [m/s, rad/s].
    acceleration : ndarray, shape (N, 6)
        Pose acceleration [m/s^2, rad/s^2].
    perceived_reference : ndarray, shape (N,)
        ``a_hat_ref``, the car driver's perceived surge specific force [m/s^2] (column 0
        of :attr:`reference_perception`).
    perceived_achieved : ndarray, shape (N,)
        ``a_hat_sim``, the simulator driver's perceived surge specific force [m/s^2].
    sample_time : float
        Solve grid step ``T`` [s].
    cost : float
        Value of the selected cost (eq. 12 or eq. 17, six channels) [(m/s^2)^2 s].
    tracking_cost : float
        Value of eq. (12) over the six channels, :func:`noc_cost` of the reference and
        achieved perception [(m/s^2)^2 s] (the surge eq. (12) when the other channels
        have no error).
    status : str
        IPOPT return status.
    iterations : int
        IPOPT iterations.
    solve_time : float
        Wall time of the whole :func:`solve_noc` call (problem build + IPOPT) [s].
    parameters : dict
        The :class:`NOCParameters` used, as a dict.
    metadata : dict
        Further JSON-serialisable information (start/end positions [m], freedoms, otolith
        parameters, hexapod limits, IPOPT wall time [s], the windows solved).
    reference_perception, achieved_perception : ndarray, shape (N, 6), or None
        The car driver's and the simulator driver's perceived specific force [m/s^2] and
        angular velocity [rad/s], :data:`cueing.vestibular.CHANNELS` order (``None`` for a
        version-1 file).
    """

    time: FloatArray
    pose: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    perceived_reference: FloatArray
    perceived_achieved: FloatArray
    sample_time: float
    cost: float
    tracking_cost: float
    status: str
    iterations: int
    solve_time: float
    parameters: dict[str, Any] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)
    reference_perception: FloatArray | None = None
    achieved_perception: FloatArray | None = None

    def __post_init__(self) -> None:
        def err(fld: str, problem: str) -> ValueError:
            return ValueError(f"NOCResult.{fld}: {problem}")

        _validate_arrays(
            {name: getattr(self, name) for name in _ARRAY_FIELDS}, self.sample_time, err
        )
        _validate_perception(
            {name: getattr(self, name) for name in _PERCEPTION_FIELDS}, self.time.shape[0], err
        )
        for name in _ARRAY_FIELDS + _PERCEPTION_FIELDS:
            if getattr(self, name) is None:
                continue
            arr = np.array(getattr(self, name), dtype=np.float64)
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    @property
    def surge(self) -> FloatArray:
        """Surge displacement [m], shape (N,)."""
        return self.pose[:, _SURGE]

    @property
    def duration(self) -> float:
        """Length of the trajectory [s]."""
        return float(self.time[-1] - self.time[0])

    @property
    def succeeded(self) -> bool:
        """Whether :attr:`status` is one of :data:`SUCCESS_STATUSES`."""
        return self.status in SUCCESS_STATUSES

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the result to an ``.npz`` file, atomically.

        The archive holds the arrays of :data:`_ARRAY_FIELDS` and a ``metadata`` entry, a
        JSON string with ``format`` (:data:`FILE_FORMAT`), ``version``
        (:data:`FILE_VERSION`), ``sample_time`` [s], ``cost``, ``tracking_cost``,
        ``status``, ``iterations``, ``solve_time``, ``parameters`` and ``metadata``. It is
        written to a temporary file in the same folder that then replaces `path`
        (``os.replace``), so a reader never sees a partial file.

        Parameters
        ----------
        path : str or os.PathLike
            Destination (written exactly there: no ``.npz`` suffix is appended).

        Returns
        -------
        pathlib.Path
            The path written.

        Raises
        ------
        ValueError
            If :attr:`status` is not a success status: a failed solve is never written as a
            trajectory file.
        """
        if not self.succeeded:
            raise ValueError(
                f"NOCResult.save: status {self.status!r} is not a success status "
                f"{SUCCESS_STATUSES}; refusing to write a trajectory file"
            )
        path = Path(path)
        meta = {
            "format": FILE_FORMAT,
            "version": FILE_VERSION,
            "sample_time": self.sample_time,
            "cost": self.cost,
            "tracking_cost": self.tracking_cost,
            "status": self.status,
            "iterations": self.iterations,
            "solve_time": self.solve_time,
            "parameters": self.parameters,
            "metadata": self.metadata,
        }
        arrays = {name: np.asarray(getattr(self, name)) for name in _ARRAY_FIELDS}
        for name in _PERCEPTION_FIELDS:
            if getattr(self, name) is not None:
                arrays[name] = np.asarray(getattr(self, name))
        with atomic_write(path, "wb") as handle:
            payload: dict[str, Any] = {"metadata": np.array(json.dumps(meta)), **arrays}
            np.savez(handle, **payload)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> NOCResult:
        """Read and validate a file written by :meth:`save`.

        Parameters
        ----------
        path : str or os.PathLike
            The file.

        Returns
        -------
        NOCResult

        Raises
        ------
        NOCFileError
            If the file is not a NOC trajectory archive of a supported version, or a field
            is missing, mistyped, of the wrong shape, non-finite, or inconsistent (time grid
            vs ``sample_time``, velocity/pose not the integrals of the acceleration, status
            not a success). The message names the file and the field.
        OSError
            If the file cannot be read.
        """
        path = Path(path)

        def err(fld: str, problem: str) -> NOCFileError:
            return NOCFileError(path, fld, problem)

        try:
            with np.load(path, allow_pickle=False) as archive:
                names = set(archive.files)
                if "metadata" not in names:
                    raise err("metadata", "missing; not a NOC trajectory file")
                try:
                    meta = json.loads(str(archive["metadata"][()]))
                except (ValueError, TypeError) as exc:
                    raise err("metadata", f"not valid JSON ({exc})") from None
                arrays: dict[str, FloatArray] = {}
                for name in _ARRAY_FIELDS:
                    if name not in names:
                        raise err(name, "missing array")
                    raw = archive[name]
                    if raw.dtype.kind not in "fi":
                        raise err(name, f"dtype {raw.dtype}, expected float64")
                    arrays[name] = np.asarray(raw, dtype=np.float64)
                perception: dict[str, FloatArray | None] = {}
                for name in _PERCEPTION_FIELDS:
                    if name not in names:
                        perception[name] = None
                        continue
                    raw = archive[name]
                    if raw.dtype.kind not in "fi":
                        raise err(name, f"dtype {raw.dtype}, expected float64")
                    perception[name] = np.asarray(raw, dtype=np.float64)
        except NOCFileError:
            raise
        except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
            if isinstance(exc, FileNotFoundError):
                raise
            raise err(
                "(file)", f"not a readable .npz archive ({type(exc).__name__}: {exc})"
            ) from None
        if not isinstance(meta, dict):
            raise err("metadata", f"got {type(meta).__name__}, expected a JSON object")
        if meta.get("format") != FILE_FORMAT:
            raise err("format", f"got {meta.get('format')!r}, expected {FILE_FORMAT!r}")
        version = meta.get("version")
        if isinstance(version, bool) or version not in READABLE_VERSIONS:
            raise err(
                "version",
                f"got {version!r}, expected one of {READABLE_VERSIONS} "
                "(file written by an incompatible version)",
            )
        if version >= 2:
            for name in _PERCEPTION_FIELDS:
                if perception[name] is None:
                    raise err(name, "missing array (required from version 2)")
        scalars: dict[str, Any] = {}
        for key, kind in (
            ("sample_time", float),
            ("cost", float),
            ("tracking_cost", float),
            ("solve_time", float),
            ("iterations", int),
            ("status", str),
        ):
            if key not in meta:
                raise err(key, "missing metadata entry")
            value = meta[key]
            if kind is float:
                ok = isinstance(value, (int, float)) and not isinstance(value, bool)
                if not (ok and math.isfinite(value)):
                    raise err(key, f"got {value!r}, expected a finite number")
                value = float(value)
            elif kind is int:
                if not (isinstance(value, int) and not isinstance(value, bool) and value >= 0):
                    raise err(key, f"got {value!r}, expected an integer >= 0")
            elif not isinstance(value, str):
                raise err(key, f"got {value!r}, expected a string")
            scalars[key] = value
        if not scalars["sample_time"] > 0.0:
            raise err("sample_time", f"got {scalars['sample_time']!r}, expected > 0 s")
        if scalars["status"] not in SUCCESS_STATUSES:
            raise err("status", f"got {scalars['status']!r}, expected one of {SUCCESS_STATUSES}")
        for key in ("parameters", "metadata"):
            if not isinstance(meta.get(key, {}), dict):
                raise err(key, f"got {meta.get(key)!r}, expected a JSON object")
        _validate_arrays(arrays, scalars["sample_time"], err)
        _validate_perception(perception, arrays["time"].shape[0], err)
        kwargs: dict[str, Any] = {**arrays, **scalars, **perception}
        return cls(
            **kwargs,
            parameters=dict(meta.get("parameters", {})),
            metadata=dict(meta.get("metadata", {})),
        )


def _validate_perception(arrays: dict[str, Any], n: int, err: Any) -> None:
    """Check the optional six-channel perception arrays: shape (n, 6), finite."""
    for name, value in arrays.items():
        if value is None:
            continue
        a = np.asarray(value, dtype=np.float64)
        if a.shape != (n, 6):
            raise err(name, f"shape {a.shape}, expected {(n, 6)}")
        if not np.isfinite(a).all():
            idx = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
            raise err(name, f"non-finite value at index {idx}")


def _validate_arrays(
    arrays: dict[str, Any], sample_time: float, err: Any, integral_rtol: float = 1e-9
) -> None:
    """Check shapes, finiteness, the time grid and the integral consistency; raise ``err``."""
    if not (
        isinstance(sample_time, (int, float)) and math.isfinite(sample_time) and sample_time > 0.0
    ):
        raise err("sample_time", f"got {sample_time!r}, expected a finite time > 0 s")
    t = np.asarray(arrays["time"], dtype=np.float64)
    if t.ndim != 1 or t.size < 2:
        raise err("time", f"shape {t.shape}, expected (N,) with N >= 2")
    n = t.size
    for name in _ARRAY_FIELDS:
        a = np.asarray(arrays[name], dtype=np.float64)
        expected = (n,) if name in ("time", "perceived_reference", "perceived_achieved") else (n, 6)
        if a.shape != expected:
            raise err(name, f"shape {a.shape}, expected {expected}")
        if not np.isfinite(a).all():
            idx = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
            raise err(name, f"non-finite value at index {idx}")
    T = float(sample_time)
    steps = np.diff(t)
    if np.max(np.abs(steps - T)) > 1e-6 * T:
        raise err(
            "time",
            f"steps from {steps.min()!r} to {steps.max()!r} s, expected a uniform "
            f"grid with the sample time {T!r} s",
        )
    s = np.asarray(arrays["pose"], dtype=np.float64)
    v = np.asarray(arrays["velocity"], dtype=np.float64)
    a = np.asarray(arrays["acceleration"], dtype=np.float64)
    v_pred = v[:-1] + a[:-1] * T
    s_pred = s[:-1] + v[:-1] * T + 0.5 * a[:-1] * T * T
    v_scale = max(1.0, float(np.max(np.abs(v))))
    s_scale = max(1.0, float(np.max(np.abs(s))))
    if np.max(np.abs(v_pred - v[1:])) > integral_rtol * v_scale * n:
        raise err(
            "velocity",
            "not the integral of the piecewise-constant acceleration (v[k+1] = v[k] + a[k] T)",
        )
    if np.max(np.abs(s_pred - s[1:])) > integral_rtol * s_scale * n:
        raise err(
            "pose",
            "not the integral of velocity and acceleration (s[k+1] = s[k] + v[k] T + a[k] T^2 / 2)",
        )


# ======================================================================================
# Problem construction
# ======================================================================================
def _cab_stimulus(q: Any, qd: Any, qdd: Any) -> Any:
    """``[f; omega]`` (6 x 1, CasADi) of :func:`cueing.perception.cab_stimulus` (the
    driver's head at the pose reference point)."""
    import casadi as ca

    f, w = cab_stimulus(q, qd, qdd)
    return ca.vertcat(f, w)


@dataclass(frozen=True)
class _Model:
    """The transcription of one NOC problem (see the module docstring).

    Node state ``x = [z; q_dot_F; q_F]`` (vestibular states of the active channels, rates
    and positions of the free freedoms), control ``u = q_ddot_F``.
    """

    T: float
    free: tuple[int, ...]
    active: tuple[int, ...]
    weights: FloatArray  # (n_active,) channel weights of the active channels
    control_weights: FloatArray  # (nf,) weights of u^2 in the switched cost
    held_stimulus: FloatArray  # (6,) stimulus of the inactive channels (constant)
    dc_gain: FloatArray  # (6,) vestibular DC gain per channel
    Av: FloatArray
    Bv: FloatArray
    Cv: FloatArray  # (n_active, nz)
    A_cont: FloatArray
    B_cont: FloatArray
    leg_ids: tuple[int, ...]
    n_sing: int  # 6 with the singularity constraint (leading minors), else 0
    stage: Any  # (x_k, u_k, x_k+1) -> [defect; l; l_dot; l_ddot-; l_ddot+; sing]
    end: Any  # x -> [l; l_dot; sing]
    dynamics: Any  # (x, u) -> x+
    stimulus: Any  # (x, u) -> the 6 channels' stimulus of the interval

    @property
    def nz(self) -> int:
        return int(self.Av.shape[0])

    @property
    def nf(self) -> int:
        return len(self.free)

    @property
    def nx(self) -> int:
        return self.nz + 2 * self.nf

    def state(self, z: FloatArray, qd: FloatArray, q: FloatArray) -> FloatArray:
        return np.concatenate([z, qd, q])

    def initial_z(self, pose: FloatArray) -> FloatArray:
        """Vestibular states at rest at ``pose`` (steady state of its stimulus)."""
        s0 = self._stimulus_at_rest(pose)[list(self.active)]
        if self.nz == 0:
            return np.zeros(0)
        return np.asarray(-np.linalg.solve(self.A_cont, self.B_cont @ s0), dtype=np.float64)

    def _stimulus_at_rest(self, pose: FloatArray) -> FloatArray:
        x = self.state(np.zeros(self.nz), np.zeros(self.nf), pose[list(self.free)])
        return np.asarray(self.stimulus(x, np.zeros(self.nf)), dtype=np.float64).ravel()


def _full_pose(values: Any, free: tuple[int, ...]) -> Any:
    """6-vector with the free components from `values` and the held ones at zero."""
    import casadi as ca

    comps: list[Any] = [0.0] * 6
    for j, i in enumerate(free):
        comps[i] = values[j]
    return ca.vertcat(*comps)


def _build_model(
    hexapod: Hexapod, vestibular: VestibularParameters, params: NOCParameters
) -> _Model:
    import casadi as ca

    T = float(params.sample_time)
    free = tuple(sorted(POSE_AXES.index(n) for n in params.freedoms))
    nf = len(free)
    qF, qdF, uF = ca.SX.sym("q", nf), ca.SX.sym("qd", nf), ca.SX.sym("u", nf)
    # stimulus of the interval at its midpoint (second order accurate)
    q_mid = qF + (0.5 * T) * qdF + (0.125 * T * T) * uF
    qd_mid = qdF + (0.5 * T) * uF
    stim = _cab_stimulus(_full_pose(q_mid, free), _full_pose(qd_mid, free), _full_pose(uF, free))
    args = ca.vertcat(qF, qdF, uF)
    active = tuple(i for i in range(6) if ca.depends_on(stim[i], args))
    held_fun = ca.Function("held", [args], [stim])
    held = np.asarray(held_fun(np.zeros(3 * nf)), dtype=np.float64).ravel()
    # vestibular model of the active channels, exact ZOH
    dc = np.zeros(6)
    for i in range(6):
        blk = vestibular_ss(vestibular, channels=[i])
        A, B, C = (np.asarray(m, dtype=np.float64) for m in (blk.A, blk.B, blk.C))
        dc[i] = float(-(C @ np.linalg.solve(A, B))[0, 0])
    if active:
        sys = vestibular_ss(vestibular, channels=list(active))
        A, B, C, D = (np.asarray(m, dtype=np.float64) for m in (sys.A, sys.B, sys.C, sys.D))
        if np.any(D != 0.0):
            raise ValueError("vestibular: expected strictly proper channel models (D = 0)")
    else:
        A, B, C = np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0))
    nz = A.shape[0]
    na = len(active)
    M = np.zeros((nz + na, nz + na))
    M[:nz, :nz] = A
    M[:nz, nz:] = B
    E = scipy.linalg.expm(M * T)
    Av, Bv = E[:nz, :nz], E[:nz, nz:]

    # leg kinematics on the full pose; duplicate legs (mirror pairs under the free
    # freedoms) removed by evaluation at random points
    q6, qd6, qdd6 = ca.SX.sym("q6", 6), ca.SX.sym("qd6", 6), ca.SX.sym("qdd6", 6)
    length, rate, acc = _leg_kinematics(hexapod, q6, qd6, qdd6)
    legs6 = ca.Function("legs6", [q6, qd6, qdd6], [length, rate, acc])
    leg_ids = _distinct_legs(legs6, free)
    sub = ca.Function(
        "legs", [q6, qd6, qdd6], [length[list(leg_ids)], rate[list(leg_ids)], acc[list(leg_ids)]]
    )

    def legs(q: Any, qd: Any, u: Any) -> Any:
        return sub(_full_pose(q, free), _full_pose(qd, free), _full_pose(u, free))

    xk, uk, xn = ca.SX.sym("xk", nz + 2 * nf), ca.SX.sym("uk", nf), ca.SX.sym("xn", nz + 2 * nf)
    zk, qdk, qk = xk[:nz], xk[nz : nz + nf], xk[nz + nf :]
    stim_fun = ca.Function("stim", [args], [stim])
    s_k = stim_fun(ca.vertcat(qk, qdk, uk))
    s_act = ca.vertcat(*[s_k[i] for i in active]) if active else ca.SX(0, 1)
    z_next = ca.mtimes(ca.DM(Av), zk) + ca.mtimes(ca.DM(Bv), s_act) if nz else ca.SX(0, 1)
    x_next = ca.vertcat(z_next, qdk + T * uk, qk + T * qdk + (0.5 * T * T) * uk)
    l_k, ld_k, _ = legs(qk, qdk, ca.SX.zeros(nf))
    _, _, acc_left = legs(qk, qdk, uk)
    # at the end of the interval, in terms of the interval's own variables (equal on the
    # dynamics, which are linear): the nonlinear part of the NLP is then block diagonal
    # per node, (q_k, q_dot_k, u_k), which makes its exact Hessian cheap to evaluate
    _, _, acc_right = legs(x_next[nz + nf :], x_next[nz : nz + nf], uk)
    sing_k = ca.SX(0, 1)
    if params.singularity_margin > 0.0:
        sing_k = _singularity_function(
            hexapod, params.singularity_margin, params.singularity_stop_deceleration
        )(_full_pose(qk, free), _full_pose(qdk, free))
    stage = ca.Function(
        "stage",
        [xk, uk, xn],
        [ca.vertcat(xn - x_next, l_k, ld_k, acc_left, acc_right, sing_k)],
    )
    end = ca.Function("end", [xk], [ca.vertcat(l_k, ld_k, sing_k)])
    dynamics = ca.Function("dynamics", [xk, uk], [x_next])
    stimulus = ca.Function("stimulus", [xk, uk], [s_k])

    n_sing = int(sing_k.numel())
    weights = np.array([1.0 if i < 3 else params.rotation_weight for i in active])
    control_weights = np.array([1.0 if i < 3 else params.rotation_weight for i in free])
    return _Model(
        T=T,
        free=free,
        active=active,
        weights=weights,
        control_weights=control_weights,
        held_stimulus=held,
        dc_gain=dc,
        Av=Av,
        Bv=Bv,
        Cv=C,
        A_cont=A,
        B_cont=B,
        leg_ids=leg_ids,
        n_sing=n_sing,
        stage=stage,
        end=end,
        dynamics=dynamics,
        stimulus=stimulus,
    )


def _leg_kinematics(hexapod: Hexapod, q: Any, qd: Any, qdd: Any) -> tuple[Any, Any, Any]:
    """Leg lengths, rates and accelerations (CasADi, 6 x 1 each), in closed form.

    ``L_i = p + R b_i + (h e_z - a_i)`` (the geometry of :meth:`Hexapod.leg_lengths_symbolic`),
    ``L_i' = p' + R (omega x b_i)``, ``L_i'' = p'' + R (alpha x b_i + omega x (omega x b_i))``
    with the body rate ``omega = T eta'`` and acceleration ``alpha = T' eta' + T eta''``;
    ``l = |L|``, ``l' = L . L' / l``, ``l'' = (L' . L' + L . L'' - l'^2) / l``. The same
    quantities as ``jtimes`` of :meth:`Hexapod.leg_lengths_symbolic` (the tests check them
    against the numpy kinematics), with the rotation shared by the six legs: about 20x
    fewer operations in the second derivatives IPOPT needs.
    """
    import casadi as ca

    geo = hexapod.geometry
    b = np.asarray(geo.platform_joints, dtype=np.float64)
    c = np.array([0.0, 0.0, geo.neutral_height]) - np.asarray(geo.base_joints, dtype=np.float64)
    cr, sr = ca.cos(q[3]), ca.sin(q[3])
    cp, sp = ca.cos(q[4]), ca.sin(q[4])
    cy, sy = ca.cos(q[5]), ca.sin(q[5])
    R = ca.vertcat(
        ca.horzcat(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        ca.horzcat(sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        ca.horzcat(-sp, cp * sr, cp * cr),
    )
    dr, dp, dy = qd[3], qd[4], qd[5]
    w = ca.vertcat(dr - sp * dy, cr * dp + sr * cp * dy, -sr * dp + cr * cp * dy)
    ddr, ddp, ddy = qdd[3], qdd[4], qdd[5]
    al = ca.vertcat(
        ddr - sp * ddy - cp * dp * dy,
        cr * ddp + sr * cp * ddy - sr * dr * dp + (cr * cp * dr - sr * sp * dp) * dy,
        -sr * ddp + cr * cp * ddy - cr * dr * dp + (-sr * cp * dr - cr * sp * dp) * dy,
    )
    p, pd, pdd = q[0:3], qd[0:3], qdd[0:3]
    lengths, rates, accs = [], [], []
    for i in range(6):
        bi = ca.DM(b[i])
        wb = ca.cross(w, bi)
        L = p + ca.mtimes(R, bi) + ca.DM(c[i])
        Ld = pd + ca.mtimes(R, wb)
        Ldd = pdd + ca.mtimes(R, ca.cross(al, bi) + ca.cross(w, wb))
        li = ca.sqrt(ca.dot(L, L))
        ldi = ca.dot(L, Ld) / li
        lengths.append(li)
        rates.append(ldi)
        accs.append((ca.dot(Ld, Ld) + ca.dot(L, Ldd) - ldi * ldi) / li)
    return ca.vertcat(*lengths), ca.vertcat(*rates), ca.vertcat(*accs)


def singularity_floor(hexapod: Hexapod, singularity_margin: float) -> float:
    """``singularity_margin * sigma_min(J(0))``: the smallest singular value of the leg
    Jacobian kept at every node (:attr:`NOCParameters.singularity_margin`; the same
    product as :attr:`cueing.safety.SafetyLayer.sigma_min`) [m/m, m/rad]."""
    J0 = hexapod.jacobian(np.zeros(6))
    return float(singularity_margin) * float(np.linalg.svd(J0, compute_uv=False)[-1])


def _leading_minors(M: Any) -> list[Any]:
    """The leading principal minors ``det(M[:k, :k])``, ``k = 1..n``, of a square CasADi
    matrix by Laplace expansion with shared minors (``n 2^(n-1)`` products for ``n x n``; a
    polynomial in the entries, no division): the last is ``det(M)``. By Sylvester's criterion
    a symmetric ``M`` is positive definite exactly when all of them are positive."""
    n = int(M.size1())
    minors: dict[tuple[int, ...], Any] = {(): 1.0}
    leading: list[Any] = []
    for k in range(1, n + 1):  # rows 0..k-1, every k-subset of the columns
        nxt: dict[tuple[int, ...], Any] = {}
        for cols in minors:
            for j in range(n):
                if j in cols:
                    continue
                key = tuple(sorted((*cols, j)))
                if key in nxt:
                    continue
                acc: Any = 0.0
                for idx, c in enumerate(key):
                    rest = key[:idx] + key[idx + 1 :]
                    term = M[k - 1, c] * minors[rest]
                    acc = acc + term if (k - 1 + idx) % 2 == 0 else acc - term
                nxt[key] = acc
        minors = nxt
        leading.append(minors[tuple(range(k))])
    return leading


def singularity_requirement(
    hexapod: Hexapod,
    pose: ArrayLike,
    rate: ArrayLike,
    singularity_margin: float,
    stop_deceleration: float = math.inf,
) -> FloatArray:
    """The floor ``s_req`` of ``sigma_min(J)`` at each pose and rate (numpy; shape (N,)):
    ``s`` at rest, rising with the leg brake's travel ``|dl|`` to a stop
    (:attr:`NOCParameters.singularity_stop_deceleration`)."""
    s = singularity_floor(hexapod, singularity_margin)
    q = np.atleast_2d(np.asarray(pose, dtype=np.float64))
    qd = np.atleast_2d(np.asarray(rate, dtype=np.float64))
    if not math.isfinite(stop_deceleration):
        return np.full(q.shape[0], s)
    w = np.einsum("nij,nj->ni", hexapod.jacobian(q), qd)
    dl = np.sqrt(np.sum((w * w / (2.0 * stop_deceleration)) ** 2, axis=1))
    return np.asarray(0.5 * (s + np.sqrt(s * s + 4.0 * SINGULARITY_STOP_GAIN * dl)))


def _singularity_function(
    hexapod: Hexapod, singularity_margin: float, stop_deceleration: float = math.inf
) -> Any:
    """``(q, q_dot) ->`` the six leading principal minors of ``M = J^T J - s_req^2 I``, each
    divided by its value at neutral and rest (CasADi; ``s = singularity_floor(hexapod,
    singularity_margin)``, ``s_req`` of :func:`singularity_requirement`, ``|dl|`` smoothed as
    ``sqrt(|dl|^2 + e^2) - e``, ``e = 1e-6`` m: below it, never above).

    All six ``>= 0`` where ``sigma_min(J) >= s_req`` (``M`` positive semidefinite), and all
    six ``> 0`` only there (Sylvester's criterion: ``M`` positive definite). The determinant
    alone (the last minor) is blind to two eigenvalues crossing zero together, which the
    symmetric hexapod's paired singular values do (a Monza plan went 51 % below the floor
    with ``det >= 0``); the exact SVD re-check after the solve stays
    (:func:`_check_limits`).
    """
    import casadi as ca

    s = singularity_floor(hexapod, singularity_margin)
    s2 = s * s
    q6, qd6 = ca.SX.sym("q6", 6), ca.SX.sym("qd6", 6)
    length, _, _ = _leg_kinematics(hexapod, q6, ca.SX.zeros(6), ca.SX.zeros(6))
    J = ca.jacobian(length, q6)
    req2: Any = s2
    if math.isfinite(stop_deceleration):
        w = ca.mtimes(J, qd6)
        eps = 1e-6
        dl = ca.sqrt(ca.sumsqr(w * w / (2.0 * stop_deceleration)) + eps * eps) - eps
        req2 = (0.5 * (s + ca.sqrt(s2 + 4.0 * SINGULARITY_STOP_GAIN * dl))) ** 2
    M = ca.mtimes(J.T, J) - req2 * ca.SX.eye(6)
    J0 = hexapod.jacobian(np.zeros(6))
    M0 = J0.T @ J0 - s2 * np.eye(6)
    refs = [float(np.linalg.det(M0[:k, :k])) for k in range(1, 7)]
    minors = _leading_minors(M)
    return ca.Function(
        "singularity", [q6, qd6], [ca.vertcat(*[m / r for m, r in zip(minors, refs, strict=True)])]
    )


def _distinct_legs(legs6: Any, free: tuple[int, ...]) -> tuple[int, ...]:
    """Legs whose kinematics differ when only the freedoms `free` move (one per group).

    Under a surge-only motion leg ``i`` is ``L_i = s e_x + c_i`` and the mirror pairs of a
    symmetric layout have identical lengths and derivatives; their constraints would be
    duplicates (a rank-deficient constraint Jacobian for IPOPT). Legs are compared on
    lengths, rates and accelerations at three random states of the free freedoms (to a
    relative 1e-12); the first of each group is kept.
    """
    rng = np.random.default_rng(12345)
    values = []
    for _ in range(3):
        q, qd, qdd = np.zeros(6), np.zeros(6), np.zeros(6)
        idx = list(free)
        q[idx] = rng.uniform(-0.1, 0.1, len(idx))
        qd[idx] = rng.uniform(-0.3, 0.3, len(idx))
        qdd[idx] = rng.uniform(-3.0, 3.0, len(idx))
        values.append(np.concatenate([np.asarray(v).ravel() for v in legs6(q, qd, qdd)]))
    sig = np.stack([v.reshape(3, 6) for v in values]).transpose(2, 0, 1).reshape(6, -1)
    scale = max(1.0, float(np.max(np.abs(sig))))
    keep: list[int] = []
    for i in range(6):
        if not any(np.max(np.abs(sig[i] - sig[j])) <= 1e-12 * scale for j in keep):
            keep.append(i)
    return tuple(keep)


def _trapezoid_weights(n: int) -> FloatArray:
    w = np.ones(n)
    w[0] = w[-1] = 0.5
    return w


def _bound(x: float) -> float:
    return float(x) if math.isfinite(x) else math.inf


class _WindowSolver:
    """IPOPT solver of the transcription over ``n`` nodes (built once per window length).

    Parameters of the NLP: the reference of the active channels (``n_active x n``), the
    node weights of the error (``n``) and, for the switched cost, the interval weights of
    ``u^2`` (``n - 1``); boundary conditions and held controls are variable bounds.
    """

    def __init__(
        self,
        model: _Model,
        n: int,
        hexapod: Hexapod,
        params: NOCParameters,
        scale: float,
        switched: bool,
        callback: Any = None,
        warm: bool = False,
    ) -> None:
        import casadi as ca

        self.model, self.n, self.switched = model, n, switched
        nx, nf, na, nz = model.nx, model.nf, len(model.active), model.nz
        self.n_w = nx * n + nf * (n - 1)
        w = ca.MX.sym("w", self.n_w)
        X = ca.reshape(w[: nx * n], nx, n)
        U = ca.reshape(w[nx * n :], nf, n - 1)
        self.n_p = na * n + n + (n - 1 if switched else 0)
        p = ca.MX.sym("p", self.n_p)
        ref = ca.reshape(p[: na * n], na, n)
        node_w = ca.reshape(p[na * n : na * n + n], 1, n)
        G = model.stage.map(n - 1)(X[:, :-1], U, X[:, 1:])
        g = ca.vertcat(ca.vec(G), model.end(X[:, n - 1]))
        self.n_g = int(g.numel())
        J: Any = 0.0
        if na:
            err = ref - ca.mtimes(ca.DM(model.Cv), X[:nz, :])
            J = model.T * ca.sum2(node_w * ca.sum1(ca.DM(model.weights) * err**2))
        if switched:
            ctrl_w = ca.reshape(p[na * n + n :], 1, n - 1)
            J = J + model.T * ca.sum2(ctrl_w * ca.sum1(ca.DM(model.control_weights) * U**2))
        lim = hexapod.limits
        nl = len(model.leg_ids)
        vmax, amax = _bound(lim.max_velocity), _bound(lim.max_acceleration)
        stage_lb = np.concatenate(
            [np.zeros(nx), np.full(nl, lim.min_length), np.full(nl, -vmax), np.full(2 * nl, -amax)]
        )
        stage_ub = np.concatenate(
            [np.zeros(nx), np.full(nl, lim.max_length), np.full(nl, vmax), np.full(2 * nl, amax)]
        )
        ns = model.n_sing
        stage_lb = np.concatenate([stage_lb, np.zeros(ns)])
        stage_ub = np.concatenate([stage_ub, np.full(ns, np.inf)])
        end_lb = np.concatenate(
            [np.full(nl, lim.min_length), np.full(nl, -vmax), np.zeros(ns)]
        )
        end_ub = np.concatenate(
            [np.full(nl, lim.max_length), np.full(nl, vmax), np.full(ns, np.inf)]
        )
        self.lbg = np.concatenate([np.tile(stage_lb, n - 1), end_lb])
        self.ubg = np.concatenate([np.tile(stage_ub, n - 1), end_ub])
        opts: dict[str, Any] = {
            "ipopt.tol": params.tolerance,
            "ipopt.constr_viol_tol": params.constraint_tolerance,
            "ipopt.acceptable_constr_viol_tol": params.constraint_tolerance,
            "ipopt.max_iter": params.max_iter,
            "ipopt.linear_solver": "mumps",
            "ipopt.print_level": 5 if params.verbose else 0,
            "ipopt.sb": "yes",
            "print_time": bool(params.verbose),
            "error_on_fail": False,
        }
        if warm:
            opts.update({f"ipopt.{k}": v for k, v in WARM_START_OPTIONS.items()})
        opts.update({f"ipopt.{k}": v for k, v in params.ipopt_options.items()})
        if callback is not None:
            opts["iteration_callback"] = callback(self.n_w, self.n_g)
        #: ``(w, p) -> g``: the window's constraints (for checks of a primal start)
        self.constraints = ca.Function("noc_g", [w, p], [g])
        jac_g, hess_lag = _derivatives(model, n, w, p, g, scale, switched, params.compiled)
        opts["jac_g"] = jac_g
        opts["hess_lag"] = hess_lag
        self.solver = ca.nlpsol("noc", "ipopt", {"x": w, "p": p, "f": scale * J, "g": g}, opts)

    def solve(
        self,
        w0: FloatArray,
        p: FloatArray,
        lbx: FloatArray,
        ubx: FloatArray,
        lam: tuple[FloatArray, FloatArray] | None = None,
    ) -> tuple[FloatArray, str, int, float, bool]:
        t0 = _time.perf_counter()
        kw: dict[str, Any] = {}
        if lam is not None:
            kw = {"lam_x0": lam[0], "lam_g0": lam[1]}
        sol = self.solver(x0=w0, p=p, lbx=lbx, ubx=ubx, lbg=self.lbg, ubg=self.ubg, **kw)
        self.last_lam = (
            np.asarray(sol["lam_x"], dtype=np.float64).ravel(),
            np.asarray(sol["lam_g"], dtype=np.float64).ravel(),
        )
        elapsed = _time.perf_counter() - t0
        stats = self.solver.stats()
        status = str(stats.get("return_status", "unknown"))
        iterations = int(stats.get("iter_count", -1))
        ok = status in SUCCESS_STATUSES and bool(stats.get("success", False))
        return np.asarray(sol["x"], dtype=np.float64).ravel(), status, iterations, elapsed, ok


def _stage_derivatives(model: _Model) -> tuple[Any, Any, Any, Any, Any, Any]:
    """Per-node SX functions of the exact first and second derivatives.

    Returns ``(jac_stage, jac_end, hess_stage, hess_end, sp_jac_stage, sp_jac_end)`` plus
    the local sparsities through the functions' outputs: ``jac_stage(x_k, u_k, x_k+1)`` ->
    the nonzeros of ``d stage / d (x_k, u_k, x_k+1)`` (column-major), ``hess_stage(x_k, u_k,
    lam_k, c_node, c_ctrl)`` -> the nonzeros of the upper triangle of the Hessian over
    ``(x_k, u_k)`` of ``lam_k . stage + c_node sum W_i (C_i z_k)^2 + c_ctrl sum Wu_j u_j^2``
    (the stage is linear in ``x_k+1``, so that block is zero), and the same for the end
    constraints of the last node.
    """
    import casadi as ca

    nx, nf, nz = model.nx, model.nf, model.nz
    xk, uk, xn = ca.SX.sym("xk", nx), ca.SX.sym("uk", nf), ca.SX.sym("xn", nx)
    v = ca.vertcat(xk, uk, xn)
    gk = model.stage(xk, uk, xn)
    Jk = ca.jacobian(gk, v)
    ge = model.end(xk)
    Je = ca.jacobian(ge, xk)
    lam = ca.SX.sym("lam", gk.numel())
    lam_e = ca.SX.sym("lam_e", ge.numel())
    c_node, c_ctrl = ca.SX.sym("c_node"), ca.SX.sym("c_ctrl")
    if nz:
        yz = ca.mtimes(ca.DM(model.Cv), xk[:nz])
        cost_z = c_node * ca.sum1(ca.DM(model.weights) * yz**2)
    else:
        cost_z = ca.SX(0)
    cost_u = c_ctrl * ca.sum1(ca.DM(model.control_weights) * uk**2)
    local = ca.vertcat(xk, uk)
    Hk = ca.triu(ca.hessian(ca.dot(lam, gk) + cost_z + cost_u, local)[0])
    He = ca.triu(ca.hessian(ca.dot(lam_e, ge) + cost_z, xk)[0])

    def nz_fun(name: str, args: list[Any], M: Any) -> Any:
        return ca.Function(name, args, [ca.vertcat(*M.nonzeros()) if M.nnz() else ca.SX(0, 1)])

    return (
        nz_fun("jac_stage", [xk, uk, xn], Jk),
        nz_fun("jac_end", [xk], Je),
        nz_fun("hess_stage", [xk, uk, lam, c_node, c_ctrl], Hk),
        nz_fun("hess_end", [xk, lam_e, c_node], He),
        (Jk.sparsity(), Je.sparsity()),
        (Hk.sparsity(), He.sparsity()),
    )


def _cache_dir() -> Path:
    from ._cache import cache_dir  # private, writable; falls back to a temporary folder

    return cache_dir("noc")


def _compiled(fun: Any) -> Any:
    """`fun` compiled to a shared library (cached by the hash of its C code), loaded with
    ``casadi.external``. Falls back to `fun` itself, with a warning, if the C compiler
    fails."""
    import hashlib
    import subprocess
    import tempfile
    import warnings

    import casadi as ca

    name = fun.name()
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        gen.add(fun)
        src = Path(gen.generate(str(Path(tmp)) + os.sep))
        code = src.read_bytes()
    version = str(getattr(ca, "__version__", ""))
    key = hashlib.sha256(code + version.encode()).hexdigest()[:20]
    folder = _cache_dir()
    lib = folder / f"{name}_{key}.so"
    from ._cache import trusted_file

    if not trusted_file(lib):  # absent, or not this user's alone: compiled anew
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=folder) as tmp:
            c_file = Path(tmp) / f"{name}.c"
            c_file.write_bytes(code)
            out = Path(tmp) / lib.name
            cmd = ["gcc", "-O0", "-fPIC", "-shared", str(c_file), "-o", str(out), "-lm"]
            try:
                subprocess.run(cmd, check=True, capture_output=True)
            except (OSError, subprocess.CalledProcessError) as exc:
                warnings.warn(
                    f"NOC: compiling {name} failed ({exc}); using CasADi's virtual machine",
                    RuntimeWarning,
                    stacklevel=3,
                )
                return fun
            os.replace(out, lib)  # atomic: a reader never loads a partial library
    return ca.external(name, str(lib))


def _assemble(
    nrow: int, ncol: int, rows: NDArray[np.int64], cols: NDArray[np.int64], nz: Any
) -> Any:
    """Sparse MX matrix from triplets whose values are the MX column ``nz`` (same order)."""
    import casadi as ca

    order = np.lexsort((rows, cols))
    r, c = rows[order], cols[order]
    if np.any((np.diff(c) == 0) & (np.diff(r) == 0)):
        raise RuntimeError("duplicate entries in an assembled derivative")
    colind = np.concatenate([[0], np.cumsum(np.bincount(c, minlength=ncol))])
    sp = ca.Sparsity(nrow, ncol, colind.astype(np.int64).tolist(), r.astype(np.int64).tolist())
    return ca.MX(sp, nz[order])


def _derivatives(
    model: _Model,
    n: int,
    w: Any,
    p: Any,
    g: Any,
    scale: float,
    switched: bool,
    compiled: bool,
) -> tuple[Any, Any]:
    """Exact constraint Jacobian and Lagrangian Hessian of a window, assembled from the
    per-node SX derivatives (:func:`_stage_derivatives`) mapped over the nodes.

    CasADi's own MX derivatives of the mapped stage colour the whole NLP (some 50
    directional sweeps of the stage per evaluation in six DOF); the per-node functions are
    one evaluation each, about 20x cheaper here.
    """
    import casadi as ca

    nx, nf = model.nx, model.nf
    na = len(model.active)
    jac_s, jac_e, hess_s, hess_e, (sp_js, sp_je), (sp_hs, sp_he) = _stage_derivatives(model)
    if compiled:
        jac_s, jac_e, hess_s, hess_e = (_compiled(f) for f in (jac_s, jac_e, hess_s, hess_e))
    X = ca.reshape(w[: nx * n], nx, n)
    U = ca.reshape(w[nx * n :], nf, n - 1)
    ng_s = model.stage.size1_out(0)
    n_w = nx * n + nf * (n - 1)
    n_g = int(g.numel())

    def col_map(local: NDArray[np.int64], k: NDArray[np.int64], with_next: bool) -> Any:
        glob = np.where(local < nx, k * nx + local, n * nx + k * nf + (local - nx))
        if with_next:
            nxt = local >= nx + nf
            glob = np.where(nxt, (k + 1) * nx + (local - nx - nf), glob)
        return glob

    # Jacobian
    r_s, c_s = (np.asarray(a, dtype=np.int64) for a in sp_js.get_triplet())
    r_e, c_e = (np.asarray(a, dtype=np.int64) for a in sp_je.get_triplet())
    ks = np.repeat(np.arange(n - 1), r_s.size)
    rows = np.concatenate([np.tile(r_s, n - 1) + ks * ng_s, (n - 1) * ng_s + r_e])
    cols = np.concatenate([col_map(np.tile(c_s, n - 1), ks, True), (n - 1) * nx + c_e])
    nz_j = ca.vertcat(ca.vec(jac_s.map(n - 1)(X[:, :-1], U, X[:, 1:])), jac_e(X[:, n - 1]))
    J = _assemble(n_g, n_w, rows, cols, nz_j)
    jac_g = ca.Function("nlp_jac_g", [w, p], [g, J], ["x", "p"], ["g", "jac_g_x"])

    # Hessian (upper triangle)
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", n_g)
    node_w = ca.reshape(p[na * n : na * n + n], 1, n)
    c_node = lam_f * scale * model.T * node_w
    if switched:
        c_ctrl = lam_f * scale * model.T * ca.reshape(p[na * n + n :], 1, n - 1)
    else:
        c_ctrl = ca.MX.zeros(1, n - 1)
    lam_s = ca.reshape(lam_g[: (n - 1) * ng_s], ng_s, n - 1)
    lam_e = lam_g[(n - 1) * ng_s :]
    r_h, c_h = (np.asarray(a, dtype=np.int64) for a in sp_hs.get_triplet())
    r_he, c_he = (np.asarray(a, dtype=np.int64) for a in sp_he.get_triplet())
    kh = np.repeat(np.arange(n - 1), r_h.size)
    rows_h = np.concatenate([col_map(np.tile(r_h, n - 1), kh, False), (n - 1) * nx + r_he])
    cols_h = np.concatenate([col_map(np.tile(c_h, n - 1), kh, False), (n - 1) * nx + c_he])
    nz_h = ca.vertcat(
        ca.vec(hess_s.map(n - 1)(X[:, :-1], U, lam_s, c_node[:, :-1], c_ctrl)),
        hess_e(X[:, n - 1], lam_e, c_node[:, n - 1]),
    )
    H = _assemble(n_w, n_w, rows_h, cols_h, nz_h)
    hess_lag = ca.Function(
        "nlp_hess_l", [w, p, lam_f, lam_g], [H], ["x", "p", "lam_f", "lam_g"],
        ["hess_gamma_x_x"],
    )  # fmt: skip
    return jac_g, hess_lag


class _ProgressBar:
    """tqdm bar over IPOPT iterations, driven by a CasADi iteration callback."""

    def __init__(self, total: int, desc: str = "NOC (IPOPT)", unit: str = "it") -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=total, desc=desc, unit=unit, leave=True)

    def callback(self, nx: int, ng: int) -> Any:
        import casadi as ca

        owner = self

        class _Callback(ca.Callback):
            def __init__(self) -> None:
                ca.Callback.__init__(self)
                self.construct("noc_progress", {})

            def get_n_in(self) -> int:
                return int(ca.nlpsol_n_out())

            def get_n_out(self) -> int:
                return 1

            def get_name_in(self, i: int) -> str:
                return str(ca.nlpsol_out(i))

            def get_name_out(self, i: int) -> str:
                return "ret"

            def get_sparsity_in(self, i: int) -> Any:
                name = ca.nlpsol_out(i)
                if name == "f":
                    return ca.Sparsity.scalar()
                if name in ("x", "lam_x"):
                    return ca.Sparsity.dense(nx)
                if name in ("g", "lam_g"):
                    return ca.Sparsity.dense(ng)
                return ca.Sparsity(0, 0)

            def eval(self, arg: Any) -> Any:
                owner.bar.update(1)
                owner.bar.set_postfix(objective=f"{float(arg[1]):.6g}", refresh=False)
                return [ca.DM(0)]

        cb = _Callback()
        self._keep = cb  # the callback must outlive the solver call
        return cb

    def window_done(self, t_end: float, iterations: int) -> None:
        """One window solved (ends at `t_end` [s], after `iterations` IPOPT iterations)."""
        self.bar.update(1)
        self.bar.set_postfix(t=f"{t_end:.1f}s", iterations=iterations, refresh=False)

    def close(self, status: str) -> None:
        self.bar.set_postfix_str(status)
        self.bar.close()


# ======================================================================================
# Pieces and windows
# ======================================================================================
#: Car longitudinal specific force below which a braking zone starts [m/s^2] (0.5 g), for
#: ``NOCParameters.rest_points = "braking"``.
BRAKING_ONSET: float = -0.5 * 9.80665
#: Shortest piece of a split manoeuvre [s] (``NOCParameters.rest_points``): rest points
#: closer than this to each other or to the ends are dropped.
MIN_PIECE: float = 2.0

#: IPOPT options of a window warm started from the previous window's multipliers
#: (``NOCParameters.warm_start``): start the barrier at 1e-4 instead of 0.1 and push the
#: warm start only 1e-6 inside its bounds.
WARM_START_OPTIONS: dict[str, Any] = {
    "warm_start_init_point": "yes",
    "mu_init": 1e-4,
    "warm_start_bound_push": 1e-6,
    "warm_start_mult_bound_push": 1e-6,
    "warm_start_slack_bound_push": 1e-6,
}

_MODELS: dict[bytes, _Model] = {}


def _model_for(hexapod: Hexapod, vestibular: VestibularParameters, params: NOCParameters) -> _Model:
    """The transcription of `params` on `hexapod`, built once per process."""
    import pickle

    key = pickle.dumps((hexapod, vestibular, dataclasses.replace(params, window=None)))
    if key not in _MODELS:
        _MODELS[key] = _build_model(hexapod, vestibular, params)
    return _MODELS[key]


def _simulate(model: _Model, x_a: FloatArray, u: FloatArray) -> FloatArray:
    """States (nx, len(u) + 1) from `x_a` under the controls `u` (len(u), nf)."""
    k = u.shape[0]
    if k == 0:
        return np.asarray(x_a, dtype=np.float64)[:, None]
    rest_x = np.asarray(model.dynamics.mapaccum(k)(x_a, u.T), dtype=np.float64)
    return np.hstack([np.asarray(x_a, dtype=np.float64)[:, None], rest_x.reshape(model.nx, k)])


def _rest_nodes(t: FloatArray, motion: VehicleMotion, params: NOCParameters) -> list[int]:
    """Node indices of the rest points of ``params.rest_points`` (see :class:`NOCParameters`)."""
    rp = params.rest_points
    if isinstance(rp, str):  # "braking"
        fx = np.asarray(motion.specific_force, dtype=np.float64)[:, 0]
        braking = fx < BRAKING_ONSET
        times = [float(t[k]) for k in np.flatnonzero(braking[1:] & ~braking[:-1]) + 1]
    else:
        times = sorted(float(x) for x in rp)
    T = float(t[1] - t[0])  # the uniform solve grid
    nodes: list[int] = []
    last = float(t[0])
    for x in times:
        k = round((x - float(t[0])) / T)
        if k <= 0 or k >= t.size - 1:
            continue
        if t[k] - last >= MIN_PIECE - 1e-9 and t[-1] - t[k] >= MIN_PIECE - 1e-9:
            nodes.append(k)
            last = float(t[k])
    return nodes


@dataclass(frozen=True, eq=False)
class _Span:
    """One independent piece of the manoeuvre (picklable, solved in any process): nodes
    ``offset .. offset + len(time) - 1`` of the grid, from the rest state ``x_start``."""

    hexapod: Hexapod
    vestibular: VestibularParameters
    params: NOCParameters
    offset: int
    time: FloatArray
    reference: FloatArray  # (n, n_active)
    node_switch: FloatArray  # (n,) w(t_k)
    mid_switch: FloatArray  # (n - 1,) w at the interval midpoints
    held: NDArray[np.bool_]  # (n - 1,)
    x_start: FloatArray
    end_condition: str
    end_pose: FloatArray
    u_guess: FloatArray  # (n - 1, nf)
    y_rest: FloatArray
    scale: float | None  # objective scale of one solve; None: each window its own
    end_rate: FloatArray | None = None  # (6,) end rate of end_condition "state"

    def window_plan(self) -> tuple[int, int]:
        """``(n_win, commit)``: intervals per window and committed per window."""
        T = float(self.params.sample_time)
        n_int = self.time.size - 1
        w = self.params.window
        if w is None or w >= (n_int - 1e-9) * T:
            return n_int, n_int
        n_win = max(2, round(w / T))
        return n_win, max(1, n_win - round(self.params.overlap / T))

    def n_windows(self) -> int:
        n_win, commit = self.window_plan()
        n_int, a, count = self.time.size - 1, 0, 1
        while n_int - a > n_win + commit // 2:
            a += commit
            count += 1
        return count


@dataclass(frozen=True)
class _SpanOutcome:
    u: FloatArray
    windows: list[dict[str, Any]]
    ipopt_time: float
    iterations: int
    status: str
    ok: bool
    message: str
    n_variables: int
    n_constraints: int


def _solve_span(span: _Span, report: Any = None, callback: Any = None) -> _SpanOutcome:
    """Solve one piece by receding windows (one window if ``params.window`` is None).

    Each window is solved from the exactly re-integrated state at its first node; all but
    the last end at rest and commit their first ``window - overlap`` seconds (the rest warm
    starts the next window). `report(t_end, iterations)` is called after each window.
    """
    params = span.params
    model = _model_for(span.hexapod, span.vestibular, params)
    nx, nf = model.nx, model.nf
    t = span.time
    n_int = t.size - 1
    n_win, commit = span.window_plan()
    windowed = n_win < n_int
    switched = params.cost == "switched"
    solvers: dict[tuple[int, bool], _WindowSolver] = {}
    u_all = np.array(span.u_guess, dtype=np.float64)
    windows: list[dict[str, Any]] = []
    a, x_a = 0, np.asarray(span.x_start, dtype=np.float64)
    ipopt_time, iterations, status = 0.0, 0, "unknown"
    warm: tuple[int, tuple[FloatArray, FloatArray]] | None = None
    while True:
        last = not windowed or n_int - a <= n_win + commit // 2
        b = n_int if last else a + n_win
        n = b - a + 1
        key = (n, warm is not None)
        if key not in solvers:
            solvers[key] = _WindowSolver(
                model, n, span.hexapod, params, 1.0 if span.scale is None else span.scale,
                switched, callback, warm is not None,
            )  # fmt: skip
        solver = solvers[key]
        end_condition = span.end_condition if last else "at_rest"
        lbx, ubx = _window_bounds(
            model, n, x_a, end_condition, span.end_pose, span.held[a:b], params, span.end_rate
        )
        node_w = _trapezoid_weights(n)
        if switched:
            node_w = params.error_weight * node_w * span.node_switch[a : b + 1]
        ref = span.reference[a : b + 1]
        ctrl_w = 1.0 - span.mid_switch[a:b]
        if span.scale is None:  # this window's own conditioning (see solve_noc)
            energy = float(
                model.T * np.sum(node_w * np.sum(model.weights * (ref - span.y_rest) ** 2, axis=1))
            )
            w_scale = 1.0 / energy if energy > 1e-12 else 1.0
            node_w = w_scale * node_w
            ctrl_w = w_scale * ctrl_w
        p_parts = [ref.ravel(), node_w]
        if switched:
            p_parts.append(ctrl_w)
        u0w = u_all[a:b]
        x0w = _simulate(model, x_a, u0w)
        w0 = np.concatenate([x0w.T.ravel(), u0w.ravel()])
        lam0 = None
        if warm is not None:
            lam0 = _shift_duals(model, warm, n, commit)
        sol, status, its, elapsed, ok = solver.solve(
            w0, np.concatenate(p_parts), lbx, ubx, lam0
        )
        if params.warm_start:
            warm = (n, solver.last_lam)
        ipopt_time += elapsed
        iterations += its
        t_a, t_b = float(t[a]), float(t[b])
        windows.append(
            {"start": t_a, "end": t_b, "iterations": its, "status": status, "ipopt_time": elapsed}
        )
        if report is not None:
            report(t_b, its)
        if not ok:
            where = f" in the window [{t_a:.3f}, {t_b:.3f}] s" if windowed or span.offset else ""
            return _SpanOutcome(
                u_all, windows, ipopt_time, iterations, status, False,
                f"no trajectory is returned{where}", solver.n_w, solver.n_g,
            )  # fmt: skip
        u_win = sol[nx * n :].reshape(n - 1, nf)
        u_all[a:b] = u_win  # committed part, and the warm start of the overlap
        if last:
            break
        # the next window's primal start: this plan over the overlap, then at rest (it ends
        # at rest): a feasible start, whatever the initial guess held beyond this window
        # (a guess solved from another state, e.g. the next chunk's controls, is not)
        u_all[b:] = 0.0
        x_a = _simulate(model, x_a, u_win[:commit])[:, -1]
        a += commit
    return _SpanOutcome(
        u_all, windows, ipopt_time, iterations, status, True, "",
        max(s.n_w for s in solvers.values()), max(s.n_g for s in solvers.values()),
    )  # fmt: skip


def _shift_duals(
    model: _Model, warm: tuple[int, tuple[FloatArray, FloatArray]], n: int, shift: int
) -> tuple[FloatArray, FloatArray]:
    """Multipliers of the previous window (``n_prev`` nodes) moved `shift` nodes earlier
    onto a window of `n` nodes (zero where there is none, and on the previous window's end
    conditions)."""
    n_prev, (lam_x, lam_g) = warm
    nx, nf = model.nx, model.nf
    ng_s = model.stage.size1_out(0)
    keep = max(0, min(n_prev - shift, n))  # nodes carried over
    lx = np.zeros(nx * n + nf * (n - 1))
    lg = np.zeros((n - 1) * ng_s + (lam_g.size - (n_prev - 1) * ng_s))
    if keep < 2:
        return lx, lg
    Xp = lam_x[: nx * n_prev].reshape(n_prev, nx)
    Up = lam_x[nx * n_prev :].reshape(n_prev - 1, nf)
    lx[: nx * n].reshape(n, nx)[: keep - 1] = Xp[shift : shift + keep - 1]
    ku = max(0, min(keep - 1, n - 1))
    lx[nx * n :].reshape(n - 1, nf)[:ku] = Up[shift : shift + ku]
    Gp = lam_g[: (n_prev - 1) * ng_s].reshape(n_prev - 1, ng_s)
    lg[: (n - 1) * ng_s].reshape(n - 1, ng_s)[:ku] = Gp[shift : shift + ku]
    return lx, lg


def _span_worker(span: _Span, queue: Any) -> _SpanOutcome:
    """Process-pool entry point: solve `span`, reporting each window on `queue`."""
    return _solve_span(span, report=lambda t_end, its: queue.put((t_end, its)))


def _solve_spans_parallel(
    spans: list[_Span], workers: int, bar: Any, local_first: bool = False
) -> list[_SpanOutcome]:
    """Solve independent pieces in `workers` processes (``spawn``), longest first; with
    `local_first` the first span is solved in this process and the others by ``workers -
    1`` processes meanwhile (one process start fewer)."""
    import concurrent.futures
    import multiprocessing
    import queue as queue_mod

    ctx = multiprocessing.get_context("spawn")
    with ctx.Manager() as manager:
        q = manager.Queue()

        def drain() -> None:
            while True:
                try:
                    t_end, its = q.get_nowait()
                except queue_mod.Empty:
                    break
                if bar is not None:
                    bar.window_done(t_end, its)

        local = 0 if local_first and workers > 1 else None
        remote = [i for i in range(len(spans)) if i != local]
        n_proc = workers - 1 if local is not None else workers
        with concurrent.futures.ProcessPoolExecutor(n_proc, mp_context=ctx) as pool:
            order = sorted(remote, key=lambda i: -spans[i].time.size)
            futures = {i: pool.submit(_span_worker, spans[i], q) for i in order}
            results: dict[int, _SpanOutcome] = {}
            if local is not None:

                def report(t_end: float, its: int) -> None:
                    if bar is not None:
                        bar.window_done(t_end, its)
                    drain()

                try:
                    results[local] = _solve_span(spans[local], report=report)
                except BaseException:
                    # surface the error now: stop the workers instead of waiting for them
                    _stop_pool(pool)
                    raise
            pending = set(futures.values())
            while pending:
                _, pending = concurrent.futures.wait(pending, timeout=0.2)
                drain()
            drain()
            for i, f in futures.items():
                try:
                    results[i] = f.result()
                except concurrent.futures.BrokenExecutor as exc:
                    t = spans[i].time
                    raise NOCSolverError(
                        "Worker_Failed",
                        0,
                        f"the worker process solving nodes {spans[i].offset}-"
                        f"{spans[i].offset + t.size - 1} ({t[0]:.3f}-{t[-1]:.3f} s) ended "
                        f"without a result ({exc}); solve with chunks = 1 or workers = 1",
                    ) from exc
            return [results[i] for i in range(len(spans))]


def _stop_pool(pool: Any) -> None:
    """Cancel the pending futures of a ``ProcessPoolExecutor`` and terminate its running
    worker processes (their results are not wanted)."""
    processes = list(getattr(pool, "_processes", {}).values())  # CPython's executor
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        if proc.is_alive():
            proc.terminate()
    for proc in processes:
        proc.join(timeout=10.0)
        if proc.is_alive():  # still running 10 s after its SIGTERM
            proc.kill()
            proc.join(timeout=10.0)


def _chunk_cuts(span: _Span) -> list[int]:
    """Cut nodes (local to `span`) of its ``params.chunks`` chunks; chunks shorter than three
    windows are merged (``[]``: one chunk)."""
    k = int(span.params.chunks)
    if k <= 1 or span.params.window is None:
        return []
    n_win, _ = span.window_plan()
    n_int = span.time.size - 1
    k = min(k, n_int // (3 * n_win))
    return [round(j * n_int / k) for j in range(1, k)] if k > 1 else []


def _sub_span(
    span: _Span, a: int, b: int, x_start: FloatArray, end_condition: str, u_guess: FloatArray,
    end_pose: FloatArray | None = None, end_rate: FloatArray | None = None,
) -> _Span:
    """Nodes ``a .. b`` (local) of `span` as a span of its own from `x_start`."""
    return dataclasses.replace(
        span,
        offset=span.offset + a,
        time=span.time[a : b + 1],
        reference=span.reference[a : b + 1],
        node_switch=span.node_switch[a : b + 1],
        mid_switch=span.mid_switch[a:b],
        held=span.held[a:b],
        x_start=np.asarray(x_start, dtype=np.float64),
        end_condition=end_condition,
        end_pose=span.end_pose if end_pose is None else end_pose,
        end_rate=end_rate,
        u_guess=np.asarray(u_guess, dtype=np.float64),
        scale=None,
    )


def _chunks_of(span: _Span) -> tuple[list[int], list[_Span]]:
    """``(starts, chunks)``: the chunks of `span` (see :attr:`NOCParameters.chunks`) and
    their first nodes (local): chunk 0 from the span's start, chunk ``j`` from ``window +
    overlap`` before its cut, from the span's start state, each to the next cut (ending at
    rest) or to the span's end (with its end condition)."""
    cuts = _chunk_cuts(span)
    if not cuts:
        return [0], [span]
    n_win, commit = span.window_plan()
    lead = n_win + (n_win - commit)
    n_int = span.time.size - 1
    ends = [*cuts, n_int]
    starts = [0] + [c - lead for c in cuts]
    out = []
    for j, (a, b) in enumerate(zip(starts, ends, strict=True)):
        last = j == len(ends) - 1
        guess = span.u_guess[a:b] if j == 0 else np.zeros_like(span.u_guess[a:b])
        out.append(
            _sub_span(span, a, b, span.x_start, span.end_condition if last else "at_rest", guess)
        )
    return starts, out


def _reach(model: _Model, x_a: FloatArray, u: FloatArray, x_b: FloatArray) -> FloatArray:
    """`u` (m, nf) plus the smallest correction (least squares over the intervals, per
    freedom) that takes the platform from the pose and rate of `x_a` exactly to those of
    `x_b` in m intervals (the exact double-integrator ZOH): a primal start of a join window
    that meets its fixed end state."""
    nz, nf, T = model.nz, model.nf, model.T
    m = u.shape[0]
    q, v = x_a[nz + nf :].copy(), x_a[nz : nz + nf].copy()
    k = np.arange(m)
    G = np.vstack([np.full(m, T), T * T * (m - k - 0.5)])  # d(v_m, q_m) / d u_k
    v_m = v + T * np.sum(u, axis=0)
    q_m = q + m * T * v + G[1] @ u
    e = np.vstack([v_m - x_b[nz : nz + nf], q_m - x_b[nz + nf :]])  # (2, nf)
    return np.asarray(u - G.T @ np.linalg.solve(G @ G.T, e), dtype=np.float64)


#: Join windows tried at each cut of a chunked solve (:func:`_join_chunks`): after a failed
#: join one receding window is committed from the true state and the join is tried again
#: from there (the two plans approach each other); after the last, the rest of the chunk is
#: solved as one chain of windows.
JOIN_ATTEMPTS = 3


def _join_chunks(
    span: _Span, starts: list[int], outcomes: list[_SpanOutcome], report: Any = None
) -> _SpanOutcome:
    """Stitch the solved chunks of `span` (:func:`_chunks_of`) with one join window per cut:
    from the true state (re-simulated from the stitched controls) at ``c - commit`` to the
    next chunk's platform pose and rate one window later (exactly: a fixed end state;
    primal start :func:`_reach`); the next chunk's controls follow. A failed join commits
    one receding window from the true state and tries again from there, up to
    :data:`JOIN_ATTEMPTS` times; then the rest of that chunk is solved as one chain of
    receding windows from the true state. Every window starts from a feasible primal
    guess (a plan that reaches rest). A chunk after the first that IPOPT did not solve
    (``ok`` False) is not joined: it is solved as that chain at once."""
    model = _model_for(span.hexapod, span.vestibular, span.params)
    nz, nf = model.nz, model.nf
    free = list(model.free)
    n_win, commit = span.window_plan()
    ov = n_win - commit
    n_int = span.time.size - 1
    ends = [*[starts[j + 1] + n_win + ov for j in range(len(starts) - 1)], n_int]
    u = np.array(outcomes[0].u, dtype=np.float64)
    u_all = np.zeros((n_int, nf))
    u_all[: u.shape[0]] = u
    if not outcomes[0].ok:
        raise ValueError("_join_chunks: the first chunk was not solved")
    windows = list(outcomes[0].windows)
    ipopt_time = sum(o.ipopt_time for o in outcomes)
    iterations = sum(o.iterations for o in outcomes)
    for o in outcomes[1:]:
        windows.extend(o.windows)
    n_w = max(o.n_variables for o in outcomes)
    n_g = max(o.n_constraints for o in outcomes)
    status = outcomes[-1].status

    def run(sub: _Span, tag: str, rep: Any = None) -> _SpanOutcome:
        nonlocal ipopt_time, iterations
        res = _solve_span(sub, report=rep)
        ipopt_time += res.ipopt_time
        iterations += res.iterations
        windows.extend({**w, tag: True} for w in res.windows)
        return res

    for j in range(1, len(starts)):
        c = ends[j - 1]  # the cut: the previous chunk ends at rest here
        right = outcomes[j].u
        s_j = starts[j]
        e_chunk = ends[j]
        cond = span.end_condition if j == len(starts) - 1 else "at_rest"
        a = c - commit
        x_cur = _simulate(model, span.x_start, u_all[:a])[:, -1]
        u_rest = np.array(u_all[a:c])  # from x_cur to rest: the feasible continuation
        joined = False
        for _ in range(JOIN_ATTEMPTS if outcomes[j].ok else 0):
            b = a + n_win
            if b > e_chunk:
                break
            x_target = _simulate(model, span.x_start, right[: b - s_j])[:, -1]
            pose6, rate6 = np.zeros(6), np.zeros(6)
            pose6[free] = x_target[nz + nf :]
            rate6[free] = x_target[nz : nz + nf]
            guess = _reach(model, x_cur, right[a - s_j : b - s_j], x_target)
            res = run(_sub_span(span, a, b, x_cur, "state", guess, pose6, rate6), "join")
            if report is not None:
                report(float(span.time[b]), res.iterations)
            if res.ok:
                u_all[a:b] = res.u
                u_all[b:e_chunk] = right[b - s_j : e_chunk - s_j]
                joined = True
                status = res.status
                break
            if a + commit + n_win > e_chunk:
                break
            # one receding window from the true state, then the join again from its commit
            guess = np.zeros((n_win, nf))
            guess[: u_rest.shape[0]] = u_rest
            step = run(_sub_span(span, a, a + n_win, x_cur, "at_rest", guess), "rejoin", report)
            if not step.ok:
                return _SpanOutcome(
                    u_all, windows, ipopt_time, iterations, step.status, False, step.message,
                    n_w, n_g,
                )  # fmt: skip
            u_all[a : a + commit] = step.u[:commit]
            x_cur = _simulate(model, x_cur, step.u[:commit])[:, -1]
            u_rest = np.array(step.u[commit:])
            a += commit
        if joined:
            continue
        # the rest of the chunk as one chain of windows from the true state
        guess = np.zeros((e_chunk - a, nf))
        guess[: u_rest.shape[0]] = u_rest
        res = run(_sub_span(span, a, e_chunk, x_cur, cond, guess), "rejoin", report)
        if not res.ok:
            return _SpanOutcome(
                u_all, windows, ipopt_time, iterations, res.status, False, res.message, n_w, n_g
            )  # fmt: skip
        u_all[a:e_chunk] = res.u
        status = res.status
    return _SpanOutcome(u_all, windows, ipopt_time, iterations, status, True, "", n_w, n_g)


# ======================================================================================
# Solve
# ======================================================================================
def solve_noc(
    motion: VehicleMotion,
    hexapod: Hexapod | None = None,
    params: NOCParameters = NOCParameters(),
    progress: bool = False,
    vestibular: VestibularParameters = REID_NAHON_1985,
    initial_guess: NOCResult | None = None,
) -> NOCResult:
    """Solve the NOC cueing problem (eq. 12-16, or eq. 17-18) over a whole manoeuvre.

    Parameters
    ----------
    motion : VehicleMotion
        Car motion; it is linearly resampled onto the grid ``t = k T`` (``T =
        params.sample_time``) within its time span (:func:`cueing.vehicle.resample`).
    hexapod : Hexapod, optional
        Platform; default :func:`cueing.hexapod.default_hexapod`.
    params : NOCParameters, optional
        Problem and solver settings (:attr:`NOCParameters.freedoms`: which of the six
        freedoms move; :attr:`NOCParameters.window`: one solve or overlapping windows).
    progress : bool, optional
        Show a tqdm progress bar (on stderr): over IPOPT iterations for one solve, over
        windows for a windowed solve.
    vestibular : VestibularParameters, optional
        Vestibular model of both drivers. Default :data:`cueing.vestibular.REID_NAHON_1985`.
    initial_guess : NOCResult, optional
        Primal warm start: a previous result on the same time grid (e.g. of a neighbouring
        parameter set). Default: a cosine transfer from the start to the end position.
        With windows (:attr:`NOCParameters.window`) it seeds the first window only: every
        later window starts from the previous window's plan over the overlap, then at rest
        (a start that is feasible by construction).

    Returns
    -------
    NOCResult
        The trajectory on the solve grid, perceived signals, cost and IPOPT statistics.

    Raises
    ------
    NOCSolverError
        If IPOPT does not return a success status (:data:`SUCCESS_STATUSES`; e.g. the
        iteration limit, an infeasible problem) in the solve or in any window, or the
        re-integrated trajectory violates a leg limit or the tilt-rate limit by more than
        ``params.constraint_tolerance``.
    ValueError
        On invalid inputs, or a start/end position that is not inside the stroke.

    Notes
    -----
    IPOPT options: ``tol = params.tolerance``, ``constr_viol_tol`` and
    ``acceptable_constr_viol_tol = params.constraint_tolerance``, ``max_iter`` (per
    window), ``linear_solver = mumps``, exact Hessian, ``print_level`` 0 (5 if
    ``params.verbose``). The primal start is a cosine transfer from the start to the end
    position over the manoeuvre (feasible for the default platform), integrated exactly
    through the dynamics; the objective is divided by the weighted energy of the reference
    about the at-rest perception for conditioning (the reported costs are unscaled; in
    windows and pieces each window by its own). With ``params.rest_points`` the manoeuvre is
    split into independent pieces from rest to rest at the start pose (primal start: at
    rest), solved by ``params.workers`` processes; ``params.ipopt_options`` are applied last.
    """
    wall0 = _time.perf_counter()
    if not isinstance(motion, VehicleMotion):
        raise ValueError(f"motion: got {type(motion).__name__}, expected a VehicleMotion")
    if not isinstance(params, NOCParameters):
        raise ValueError(f"params: got {type(params).__name__}, expected NOCParameters")
    hexa = default_hexapod() if hexapod is None else hexapod
    if not isinstance(hexa, Hexapod):
        raise ValueError(f"hexapod: got {type(hexa).__name__}, expected a Hexapod")
    T = float(params.sample_time)
    m = resample(motion, T)
    t = np.asarray(m.time)
    N = t.size  # nodes; N - 1 intervals

    model = _model_for(hexa, vestibular, params)
    free, nf, nz = model.free, model.nf, model.nz
    active = list(model.active)

    # Reference perception (car driver), six channels, scaled about the at-rest perception.
    f_hat, w_hat = perceived(t, m.specific_force, m.angular_velocity, vestibular)
    rest = model.dc_gain * np.asarray(REST_STIMULUS)
    ref6 = rest + params.reference_gain * (np.hstack([f_hat, w_hat]) - rest)

    # Boundary poses (prepositioning on surge).
    lim = hexa.limits
    surge_free = _SURGE in free
    front = params.preposition_fraction * hexa.single_axis_excursion(_SURGE, +1)
    rear = params.preposition_fraction * hexa.single_axis_excursion(_SURGE, -1)
    if not surge_free:
        front = rear = 0.0
    for name, pos in (("start", front), ("end", rear)):
        lengths = hexa.leg_lengths(np.array([pos, 0, 0, 0, 0, 0]))
        if np.any(lengths <= lim.min_length) or np.any(lengths >= lim.max_length):
            raise ValueError(f"{name} surge position {pos!r} m is outside the stroke")
    start_pose = np.zeros(6)
    start_pose[_SURGE] = front
    end_pose = np.zeros(6)
    end_pose[_SURGE] = rear
    x_start = model.state(model.initial_z(start_pose), np.zeros(nf), start_pose[list(free)])
    y_rest = model.Cv @ x_start[:nz] if nz else np.zeros(0)

    # Cost weights on the whole grid.
    switched = params.cost == "switched"
    wk = switch_weight(t, params.switch_time, params.switch_sharpness)
    wm = switch_weight(t[:-1] + 0.5 * T, params.switch_time, params.switch_sharpness)
    ref_act = np.ascontiguousarray(ref6[:, active])
    ref_energy = float(
        T * np.sum(_trapezoid_weights(N) * np.sum(model.weights * (ref_act - y_rest) ** 2, axis=1))
    )
    scale = 1.0 / ref_energy if ref_energy > 1e-12 else 1.0

    # Controls held at zero before the release time.
    held = t[1:] <= params.release_time + 1e-9 * T

    # Primal start for the controls.
    end_pos = rear if params.end_condition == "rear_at_rest" else front
    if initial_guess is not None:
        if initial_guess.time.shape != t.shape or np.max(np.abs(initial_guess.time - t)) > 1e-9:
            raise ValueError("initial_guess: its time grid differs from the solve grid")
        u_guess = np.array(initial_guess.acceleration[:-1][:, list(free)])
    else:
        u_guess = np.zeros((N - 1, nf))
        if surge_free:
            t_go = float(t[np.argmin(held)]) if not held.all() else float(t[-1])
            t_go = max(t_go, float(t[0]))
            dur = max(float(t[-1]) - t_go, T)
            mid_t = np.clip((t[:-1] + 0.5 * T - t_go) / dur, 0.0, 1.0)
            u0 = (end_pos - front) * 0.5 * (math.pi / dur) ** 2 * np.cos(math.pi * mid_t)
            u_guess[:, free.index(_SURGE)] = u0
    u_guess[held] = 0.0

    # Pieces (independent: each starts and ends at rest at the start pose, at the rest
    # points) and, inside each, receding windows.
    cuts = _rest_nodes(t, m, params)
    bounds_ = [0, *cuts, N - 1]
    spans: list[_Span] = []
    for i in range(len(bounds_) - 1):
        a0, b0 = bounds_[i], bounds_[i + 1]
        last_piece = i == len(bounds_) - 2
        spans.append(
            _Span(
                hexapod=hexa,
                vestibular=vestibular,
                params=params,
                offset=a0,
                time=t[a0 : b0 + 1],
                reference=ref_act[a0 : b0 + 1],
                node_switch=wk[a0 : b0 + 1],
                mid_switch=wm[a0:b0],
                held=held[a0:b0],
                x_start=x_start,
                end_condition=params.end_condition if last_piece else "rear_at_rest",
                end_pose=end_pose if last_piece else start_pose,
                u_guess=(
                    u_guess[a0:b0]
                    if initial_guess is not None or len(bounds_) == 2
                    else np.zeros((b0 - a0, nf))  # at rest: feasible from rest to rest
                ),
                y_rest=y_rest,
                scale=scale if params.window is None and len(bounds_) == 2 else None,
            )
        )
    chunked = [_chunks_of(s) for s in spans]
    n_chunks = sum(len(c) for _, c in chunked)
    n_windows = sum(c.n_windows() for _, cs in chunked for c in cs) + n_chunks - len(spans)
    windowed = n_windows > 1
    bar = None
    if progress:
        bar = (
            _ProgressBar(n_windows, desc="NOC (windows)", unit="window")
            if windowed
            else _ProgressBar(params.max_iter)
        )
    workers = min(params.workers, n_chunks)
    outcomes: list[_SpanOutcome] = []
    try:
        if n_chunks > len(spans):  # chunks of the pieces in parallel, then the joins here
            flat = [c for _, cs in chunked for c in cs]
            if workers <= 1:
                flat_out = [
                    _solve_span(c, report=bar.window_done if bar else None) for c in flat
                ]
            else:
                flat_out = _solve_spans_parallel(flat, workers, bar, local_first=True)
            i = 0
            for span, (starts, cs) in zip(spans, chunked, strict=True):
                part = flat_out[i : i + len(cs)]
                i += len(cs)
                if not part[0].ok and len(cs) > 1:  # the first chunk failed: one chain
                    outcome = _solve_span(span, report=bar.window_done if bar else None)
                    outcomes.append(outcome)
                    if not outcome.ok:
                        break
                    continue
                outcomes.append(
                    _join_chunks(span, starts, part, bar.window_done if bar else None)
                    if len(cs) > 1
                    else part[0]
                )
                if not outcomes[-1].ok:
                    break
        elif workers <= 1:
            for span in spans:
                cb = bar.callback if (bar is not None and not windowed) else None
                outcome = _solve_span(span, report=bar.window_done if windowed and bar else None,
                                      callback=cb)  # fmt: skip
                outcomes.append(outcome)
                if not outcome.ok:
                    break
        else:
            outcomes = _solve_spans_parallel(spans, workers, bar)
    finally:
        if bar is not None:
            bar.close(outcomes[-1].status if outcomes else "unknown")
    u_all = np.zeros((N - 1, nf))
    windows: list[dict[str, Any]] = []
    ipopt_time = 0.0
    iterations = 0
    status = "unknown"
    for span, outcome in zip(spans, outcomes, strict=False):
        windows.extend(outcome.windows)
        ipopt_time += outcome.ipopt_time
        iterations += outcome.iterations
        status = outcome.status
        if not outcome.ok:
            raise NOCSolverError(outcome.status, iterations, outcome.message)
        u_all[span.offset : span.offset + span.time.size - 1] = outcome.u
    if len(outcomes) < len(spans):  # pragma: no cover - a failed piece raised above
        raise NOCSolverError(status, iterations, "a piece was not solved")
    n_variables = max((o.n_variables for o in outcomes), default=0)
    n_constraints = max((o.n_constraints for o in outcomes), default=0)

    # Re-integrate exactly from the solved controls (consistency to rounding).
    acc = np.zeros((N, 6))
    acc[:-1, list(free)] = u_all
    vel = np.zeros((N, 6))
    pose = np.zeros((N, 6))
    pose[0] = start_pose
    for k in range(N - 1):
        vel[k + 1] = vel[k] + acc[k] * T
        pose[k + 1] = pose[k] + vel[k] * T + (0.5 * T * T) * acc[k]
    xs = _simulate(model, x_start, u_all)
    achieved6 = np.tile(model.dc_gain * model.held_stimulus, (N, 1))
    if nz:
        achieved6[:, active] = (model.Cv @ xs[:nz]).T
    if params.end_condition == "free":
        acc[-1] = 0.0  # after the end: held (see NOCReplay)

    sigma_floor = singularity_floor(hexa, params.singularity_margin)
    required = (
        singularity_requirement(
            hexa, pose, vel, params.singularity_margin, params.singularity_stop_deceleration
        )
        if sigma_floor > 0.0
        else 0.0
    )
    sigma_low = _check_limits(
        hexa, pose, vel, acc, params.constraint_tolerance, status, iterations, required
    )
    tilt_excess = float(np.max(np.abs(vel[:, 3:5]))) - params.tilt_rate_limit
    if tilt_excess > params.constraint_tolerance:
        raise NOCSolverError(
            "Limit_Check_Failed",
            iterations,
            f"IPOPT reported {status!r} but the tilt rate exceeds its limit by "
            f"{tilt_excess:.3g} rad/s",
        )

    tracking_cost = noc_cost(t, ref6, achieved6, params.rotation_weight)
    if not switched:
        cost = tracking_cost
    else:
        wch = channel_weights(params.rotation_weight)
        e2 = np.sum(wch * (ref6 - achieved6) ** 2, axis=1)
        wu = np.array([1.0 if i < 3 else params.rotation_weight for i in range(6)])
        u2 = np.sum(wu * acc[:-1] ** 2, axis=1)
        trap_np = _trapezoid_weights(N)
        cost = float(
            T * (np.sum(params.error_weight * trap_np * wk * e2) + np.sum((1.0 - wm) * u2))
        )
    o = vestibular.otolith_x
    metadata = {
        "start_surge": front,
        "end_surge": rear if params.end_condition == "rear_at_rest" else None,
        "freedoms": [POSE_AXES[i] for i in free],
        "active_channels": [CHANNELS[i] for i in active],
        "legs_constrained": list(model.leg_ids),
        "otolith": {
            "gain": o.gain,
            "tau_lead": o.tau_lead,
            "tau_long": o.tau_long,
            "tau_short": o.tau_short,
        },
        "limits": {
            "min_length": lim.min_length,
            "max_length": lim.max_length,
            "max_velocity": _json_float(lim.max_velocity),
            "max_acceleration": _json_float(lim.max_acceleration),
            "tilt_rate": params.tilt_rate_limit,
            "singularity_floor": sigma_floor,
        },
        "min_sigma": sigma_low,
        "ipopt_time": ipopt_time,
        "objective_scale": scale,
        "n_variables": n_variables,
        "n_constraints": n_constraints,
        "windows": windows,
    }
    return NOCResult(
        time=t,
        pose=pose,
        velocity=vel,
        acceleration=acc,
        perceived_reference=ref6[:, 0],
        perceived_achieved=achieved6[:, 0],
        sample_time=T,
        cost=cost,
        tracking_cost=tracking_cost,
        status=status,
        iterations=iterations,
        solve_time=_time.perf_counter() - wall0,
        parameters=params.as_dict(),
        metadata=metadata,
        reference_perception=ref6,
        achieved_perception=achieved6,
    )


def _window_bounds(
    model: _Model,
    n: int,
    x_a: FloatArray,
    end_condition: str,
    end_pose: FloatArray,
    held: NDArray[np.bool_],
    params: NOCParameters,
    end_rate: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Variable bounds of a window of ``n`` nodes: start state, end condition (``"state"``:
    the pose `end_pose` and the rate `end_rate`), tilt rate, held controls."""
    nx, nf, nz = model.nx, model.nf, model.nz
    n_w = nx * n + nf * (n - 1)
    lbx = np.full(n_w, -np.inf)
    ubx = np.full(n_w, np.inf)
    X_lb = lbx[: nx * n].reshape(n, nx)  # views, node-major
    X_ub = ubx[: nx * n].reshape(n, nx)
    for j, i in enumerate(model.free):
        if i in (3, 4):  # roll, pitch: the tilt-rate limit
            X_lb[:, nz + j] = -params.tilt_rate_limit
            X_ub[:, nz + j] = params.tilt_rate_limit
    X_lb[0] = X_ub[0] = x_a
    if end_condition in ("rear_at_rest", "at_rest"):
        X_lb[-1, nz : nz + nf] = X_ub[-1, nz : nz + nf] = 0.0
    if end_condition in ("rear_at_rest", "state"):
        X_lb[-1, nz + nf :] = X_ub[-1, nz + nf :] = end_pose[list(model.free)]
    if end_condition == "state":
        if end_rate is None:
            raise ValueError("end condition 'state': expected an end rate")
        X_lb[-1, nz : nz + nf] = X_ub[-1, nz : nz + nf] = end_rate[list(model.free)]
    U_lb = lbx[nx * n :].reshape(n - 1, nf)
    U_ub = ubx[nx * n :].reshape(n - 1, nf)
    U_lb[held] = 0.0
    U_ub[held] = 0.0
    return lbx, ubx


def _json_float(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _check_limits(
    hexa: Hexapod,
    pose: FloatArray,
    vel: FloatArray,
    acc: FloatArray,
    tol: float,
    status: str,
    iterations: int,
    sigma_floor: float | FloatArray = 0.0,
) -> float:
    """Re-check every leg limit with the numpy kinematics; raise NOCSolverError if violated.

    Leg accelerations are checked with both one-sided limits of the piecewise-constant
    acceleration at each node (``a[k-1]`` and ``a[k]``); with ``sigma_floor > 0`` also
    ``sigma_min(J) >= sigma_floor`` at every node (exact SVD, to
    :data:`SINGULARITY_CHECK_TOLERANCE` relative to the floor). Returns the smallest
    ``sigma_min(J)`` over the nodes.
    """
    sigma = np.linalg.svd(hexa.jacobian(pose), compute_uv=False)[:, -1]
    sigma_low = float(np.min(sigma))
    lim = hexa.limits
    lengths = hexa.leg_lengths(pose)
    rates = hexa.leg_velocities(pose, vel)
    acc_left = np.vstack([acc[:1], acc[:-1]])
    worst = {
        "min_length": float(np.max(lim.min_length - lengths)),
        "max_length": float(np.max(lengths - lim.max_length)),
        "velocity": float(np.max(np.abs(rates)) - lim.max_velocity),
        "acceleration": float(
            max(
                np.max(np.abs(hexa.leg_accelerations(pose, vel, acc))),
                np.max(np.abs(hexa.leg_accelerations(pose, vel, acc_left))),
            )
            - lim.max_acceleration
        ),
    }
    bad = {k: v for k, v in worst.items() if v > tol}
    floor = np.broadcast_to(np.asarray(sigma_floor, dtype=np.float64), sigma.shape)
    sing = float(np.max((floor - sigma) / floor)) if floor.max() > 0.0 else 0.0
    if sing > SINGULARITY_CHECK_TOLERANCE:
        bad["singularity floor (relative)"] = sing
    if bad:
        detail = ", ".join(f"{k} by {v:.3g}" for k, v in bad.items())
        raise NOCSolverError(
            "Limit_Check_Failed",
            iterations,
            f"IPOPT reported {status!r} but the trajectory exceeds {detail} (tolerance {tol:.3g})",
        )
    return sigma_low


# ======================================================================================
# Replay
# ======================================================================================
class NOCReplay(CueingAlgorithm):
    """Replay of a precomputed NOC trajectory as a cueing algorithm (``name = "noc"``).

    The NOC cue is *non-causal*: it was optimised knowing the whole manoeuvre in advance.
    :meth:`step` therefore ignores its inputs (the car's specific force and angular
    velocity are not even checked) and returns the precomputed demand for the current
    sample; it is only meaningful when the simulation replays the manoeuvre it was solved
    for, in sync (sample ``n`` of the replay is time ``time[0] + n dt`` of the result).

    Between solve nodes the trajectory is evaluated exactly as solved: on ``[t_k, t_k+1)``
    the acceleration is the constant ``a_k``, ``v = v_k + a_k tau`` and ``s = s_k + v_k tau
    + a_k tau^2 / 2`` (``tau = t - t_k``), so pose, velocity and acceleration are mutually
    consistent at any ``dt`` (the velocity is continuous, the pose continuously
    differentiable). From the last node on, the final pose is held at rest (velocity and
    acceleration zero).

    Parameters
    ----------
    trajectory : NOCResult or str or os.PathLike
        A result, or a file written by :meth:`NOCResult.save` (loaded and validated).
    dt : float
        Sample time of the loop [s] (e.g. 0.001).

    Attributes
    ----------
    result : NOCResult
        The trajectory replayed.
    initial_pose : ndarray, shape (6,)
        Pose at the first sample [m, rad] (the prepositioned start).
    """

    name = "noc"

    def __init__(self, trajectory: NOCResult | str | os.PathLike[str], dt: float) -> None:
        super().__init__(dt)
        result = trajectory if isinstance(trajectory, NOCResult) else NOCResult.load(trajectory)
        self.result = result
        self._t0 = float(result.time[0])
        self._T = float(result.sample_time)
        self._n_nodes = int(result.time.size)
        self._pose = np.array(result.pose)
        self._vel = np.array(result.velocity)
        self._acc = np.array(result.acceleration)
        self.initial_pose = self._pose[0].copy()
        self._final_pose = self._pose[-1].copy()
        self._sample = 0

    @classmethod
    def from_file(cls, path: str | os.PathLike[str], dt: float) -> NOCReplay:
        """Replay the trajectory file `path` at sample time `dt` [s]."""
        return cls(NOCResult.load(path), dt)

    @property
    def end_time(self) -> float:
        """Time of the last node, relative to the first sample [s]."""
        return (self._n_nodes - 1) * self._T

    def reset(self) -> None:
        """Rewind to the first sample (the prepositioned start pose, at rest)."""
        self._sample = 0

    @property
    def switch_time(self) -> float | None:
        """The switch of eq. (18) on the motion's time axis [s] if the trajectory was solved
        with the switched cost, else ``None``."""
        p = self.result.parameters
        if p.get("cost") != "switched":
            return None
        return float(p["switch_time"])

    @property
    def phase(self) -> Phase:
        """``MISCUE`` from the switch time of a switched-cost trajectory on (the switch is
        built into its cost, eq. 17-18; :meth:`set_phase` cannot move it), else ``ONSET``."""
        ts = self.switch_time
        if ts is not None and self._t0 + self._sample * self.dt >= ts:
            return Phase.MISCUE
        return Phase.ONSET

    def set_phase(self, phase: Phase) -> None:
        """Ignored: a replay's phase is fixed by its cost (:attr:`phase`)."""
        Phase(phase)

    def demand_at(self, t: float) -> PlatformDemand:
        """Demand at time `t` [s] after the first sample (no state change)."""
        x = t / self._T
        k = math.floor(x + 1e-9)
        if t < 0.0:
            raise ValueError(f"t: got {t!r}, expected >= 0 s")
        if k >= self._n_nodes - 1:
            return PlatformDemand(self._final_pose.copy(), np.zeros(6), np.zeros(6))
        tau = max(0.0, t - k * self._T)
        a = self._acc[k]
        v = self._vel[k] + a * tau
        p = self._pose[k] + self._vel[k] * tau + (0.5 * tau * tau) * a
        return PlatformDemand(p, v, a.copy())

    def step(
        self,
        specific_force: NDArray[np.float64] | None = None,
        angular_velocity: NDArray[np.float64] | None = None,
    ) -> PlatformDemand:
        """Return the demand for the current sample and advance (inputs ignored).

        Parameters
        ----------
        specific_force, angular_velocity : ndarray, optional
            Ignored (non-causal replay; see the class docstring).

        Returns
        -------
        PlatformDemand
            Pose [m, rad], rate [m/s, rad/s] and acceleration [m/s^2, rad/s^2] at
            ``n dt`` (fresh arrays).
        """
        demand = self.demand_at(self._sample * self.dt)
        self._sample += 1
        return demand
