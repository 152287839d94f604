"""Model predictive motion cueing with actuator-based constraints: the surge problem.

The MPC cueing algorithm of Salisbury & Limebeer, "An algorithm for false cue reduction and
prepositioning", section 3.2 (eq. 2-9) and 4.3, after Dagdelen et al. (2009), Baseggio et
al. (2011) and Garrett & Best (2013, "Model predictive driving simulator motion cueing
algorithm with actuator-based constraints", Vehicle System Dynamics 51(8)). Every
``sample_time`` (``T``, default 40 ms, a multiple of the 1 ms loop step ``dt``) a quadratic
programme (QP) plans the platform surge acceleration over the next ``n_prediction`` samples;
the first planned acceleration is applied (held) until the next solve.

Prediction model (eq. 3)
    State ``x = [x_o (2), v, s]``: the two states of the simulator driver's otolith
    (:func:`cueing.vestibular.otolith_ss` with :data:`~cueing.vestibular.REID_NAHON_1985`,
    x axis), the platform surge velocity ``v`` [m/s] and position ``s`` [m] (absolute pose
    coordinate, not relative to the neutral point). Input ``u``: the platform surge
    acceleration [m/s^2], which is also the surge specific force the simulator driver feels
    (no tilt). The continuous system ``x' = A x + B u`` is discretised with a zero-order
    hold at ``T`` (exact, because :meth:`MPCCueing.step` holds ``u`` over each sample).

Cost (eq. 2, 4)::

    J = sum_{k=1..Hp} [ w_e (p_k - r_k)^2 + w_v v_k^2 + w_s (s_k - s_target)^2 ]
      + sum_{j=0..Hu-1} [ w_u u_j^2 + w_du (u_j - u_{j-1})^2 ]

    p_k  perceived specific force of the simulator driver, C_o x_o,k [m/s^2]
    r_k  perceived specific force of the car driver: the algorithm's own otolith model of
         the car input f_x (times ``reference_gain``); held constant over the horizon at
         its current value (eq. 5), or, with a preview (:meth:`MPCCueing.set_preview`),
         the otolith response to the previewed future f_x
    s_target  surge of ``initial_pose`` (the neutral / prepositioning target)

with ``w_e, w_v, w_s, w_u, w_du`` = ``perception_weight, velocity_weight,
displacement_weight, input_weight, input_rate_weight``. The input is free for
``j < Hu = n_control`` and zero for ``Hu <= j < Hp`` (eq. 9).

Constraints (eq. 6-8): actuator limits through the leg kinematics
    The limits are those of the six actuators (:class:`cueing.hexapod.ActuatorLimits`), not
    a box on surge. For the surge problem (other pose coordinates held at ``initial_pose``)
    leg ``i`` obeys, linearised about a pose ``s_bar`` with ``g_i = J_i0(s_bar)`` the surge
    column of the Jacobian :meth:`~cueing.hexapod.Hexapod.jacobian`::

        l_i   ~ l_i(s_bar) + g_i (s - s_bar)   in [min_length + m, max_length - m]   (8)
        l_i'  = g_i v                           |.| <= f_v max_velocity               (7)
        l_i'' = g_i u + c_i v^2                 |.| <= f_a max_acceleration           (6)

    ``m`` = ``leg_length_margin``, ``f_v, f_a`` = ``velocity_limit_fraction``,
    ``acceleration_limit_fraction``. Each leg gives an interval on ``s``, ``v`` or ``u``;
    for one degree of freedom the six per-leg rows are exactly equivalent to their
    intersection, which is what enters the QP (one row per quantity and sample), so the QP
    constraint matrix is constant and only its bounds change from solve to solve (no
    refactorisation).

    Stroke (8): exact, not linearised. With the other coordinates held, each leg's stroke
    limits are an exact interval on surge, computed once from
    :meth:`~cueing.hexapod.Hexapod.leg_lengths` on a 0.5 mm grid (refined linearly) and
    intersected over the legs. The linearisation ``l(q0) + J(q0)(q - q0)`` was tried first
    and rejected: ``l_i(s)`` is convex (norm of an affine function) and the default
    platform's surge column changes from -0.87 to +0.83 across its stroke, so linearised
    about the front the ``min_length`` rows stop the platform about 0.2 m short of the rear.
    For a coupled multi-DOF problem the linearised rows would be needed, with the
    linearisation points below.

    Linearisation point (velocity and acceleration rows). Each horizon sample ``k`` is
    linearised about the pose predicted for it by the previous solve (shifted by one
    sample; at the first solve, the current pose): ``s_bar_0`` is the current pose (exact),
    ``s_bar_k`` for ``k >= 1`` the last plan (a real-time-iteration sequential QP).

    Velocity-product term. The exact leg acceleration is ``J q'' + J' q'``; the second
    term is not neglected but evaluated, for pure surge, as ``c_i v^2`` with
    ``c_i = (1 - u_x,i^2) / l_i >= 0`` (from :meth:`~cueing.hexapod.Hexapod.
    leg_accelerations` at unit surge rate), with ``v`` the predicted velocity. It is up to
    ``v^2 / min_length``: 0.66 m/s^2, 22 % of the default platform's 3.06 m/s^2, at the
    0.30 m/s surge the legs allow near the rear, so neglecting it would be unsafe. Each
    input ``u_j`` is constrained at both ends of its sample (``k = j, j+1``).

    Between samples. Velocity is linear in time within a sample, so its extremes are at the
    samples; displacement is quadratic and can overshoot a sample value by at most
    ``|u| T^2 / 8`` (0.6 mm at 3 m/s^2 and 40 ms); leg-Jacobian changes within a sample
    change ``l'`` and ``l''`` by about ``c_i |v| T`` relative; the margins cover these.
    The tables of ``l_i, g_i, c_i`` along surge are computed once from the exact
    kinematics on a 0.5 mm grid and interpolated linearly.

Miscue phase (section 5, :mod:`cueing.phases`)
    The MPC has an onset and a miscue phase (:meth:`~cueing.algorithms.base.
    CueingAlgorithm.set_phase`; typically switched when a leg reaches its speed limit, the
    ``velocity`` rule). In the miscue phase the plan uses ``n_prediction_miscue`` /
    ``n_control_miscue`` and the cost ``miscue_cost``:

    ``"perception"`` (default)
        The paper's section 5.2: the cost is the one above, only the horizons change (a
        longer prediction horizon sees the stroke end earlier and slows the platform
        with a smaller false cue).
    ``"acceleration"``
        The second phase of the switched NOC cost (eq. 17, after the switch the perception
        error is ignored and the platform acceleration minimised), over the horizon::

            J = sum_{j=0..Hu-1} [ u_j^2 + (u_j - u_{j-1})^2 ]

        subject to the same constraints (``u_{-1}`` the acceleration applied at the
        switch, so the change term also smooths the transfer). The platform coasts at its
        velocity limit and is slowed only as much as the stroke ahead needs.

    Why both. With the constant reference of eq. (5) the car's braking cue is held over
    the whole horizon, so a perception cost keeps asking for deceleration the platform
    cannot sustain; a long miscue horizon then stops the platform early, mid-stroke
    (measured on the default braking from the front, onset 0.4 s / miscue 1.0 s
    horizons: the platform stops 0.54 of the way to the rear during the braking, with a
    peak slowing demand of 1.17 m/s^2), the effect the paper notes ("if the prediction
    horizon is too long during the miscue phase then the platform will not fully
    utilise the workspace"), and shorter miscue horizons give larger miscues (2.8 m/s^2 at
    0.8 s). With ``"acceleration"`` and the same horizons the platform, switched at 1.235 s
    at 0.30 m/s with 0.47 m of stroke behind it, slows over 2.7 s and stops 5 mm before
    the rear end of the single-axis stroke (0.96 of the way) with a peak of 0.23 m/s^2
    (the kinematic bound ``v^2 / (2 d)`` at the switch is 0.097 m/s^2), and the onset RMS
    error is 1.6 % above that of the paper's miscue cost (library runs,
    ``tests/test_phases.py``; in the FMU comparison against the unswitched baseline, 10.89
    -> 10.91 m/s^2, ``cueing.compare``). The paper considered and set aside this reformulation ("at
    first it seems sensible to make adjustments to the MPC cost function to minimise only
    acceleration"); here it is the option that uses the workspace.

Solver
    Condensed (input-only) QP with ``Hu`` variables and ``Hu + 2 Hp`` constraint rows (the
    ``Hu`` input rows are simple bounds), the Hessian and constraint matrix fixed per horizon
    pair, only ``q``, ``l``, ``u`` changing from solve to solve. Two solvers (the
    ``solver`` field of :class:`MPCParameters`, the cueing FMU's ``mpc.solver``):

    ``"daqp"`` (default)
        DAQP (dual active-set, for small dense MPC QPs). The workspace is set up once per
        horizon pair (Cholesky factor of the constant Hessian and the transformed constraint
        matrix); each solve updates ``q, l, u`` and is warm-started from the previous
        solve's active set (the constraints with a non-zero multiplier, passed to DAQP
        explicitly, so that the warm start is part of the algorithm's state and a copied or
        unpickled MPC repeats the same solves bit for bit; after a failed solve the next
        one starts cold). An exact active-set solution (primal tolerance 1e-6,
        DAQP's default; ``solver_tolerance`` is not used), typically 2 iterations and at most
        about 20 on the default braking manoeuvre, where OSQP needs 400-1250 when the
        velocity or stroke limits are active. Iteration limit ``n_max_solver_iterations``.
    ``"osqp"``
        OSQP (1.x, ADMM), tolerance ``solver_tolerance``, warm-started with the previous
        plan shifted by one sample (primal and dual), no polishing.

    Status handling (never swallowed):

    * ``solved``: the plan is accepted (for DAQP: exit flag 1, finite, and satisfying every
      QP constraint to within :data:`INACCURATE_ACCEPT_TOL`, a check that never fails for a
      correct solve; if it does, the status is ``"solved (constraint check failed)"`` and
      the solve is a failure).
    * ``solved inaccurate`` (OSQP only): accepted only if the returned plan satisfies every
      QP constraint to within :data:`INACCURATE_ACCEPT_TOL` (0.1 % of the bound scale);
      counted in :attr:`MPCCueing.inaccurate_solves`; otherwise treated as a failure.
    * anything else (infeasible, maximum iterations, any other DAQP exit flag, see
      :data:`DAQP_STATUS`), or inconsistent bounds (a lower bound above an upper one, e.g.
      after a horizon change while moving fast): a failure. :attr:`MPCCueing.solver_failures`
      is incremented, :attr:`MPCCueing.last_status` records the status and the safe fallback
      is applied for that sample: the last accepted plan shifted by one sample, *if* it
      satisfies every constraint of the current problem (it was proved feasible for the
      previous state only; after a disturbance, e.g. -0.7 m/s at mid-stroke, it is not);
      otherwise a brake-to-rest acceleration ``-v / T`` clipped to the per-leg acceleration
      limits at the current pose (:attr:`MPCCueing.last_fallback`,
      :attr:`MPCCueing.fallback_counts`). The applied acceleration is always clipped to the
      per-leg acceleration limits at the current pose and velocity.
    * ``max_solve_time`` (off by default): an update over the wall-time budget is a
      failure too (status ``"time budget exceeded (...)"``), with the same fallback.

Other axes
    In this (surge) problem sway, heave, roll, pitch and yaw are held at ``initial_pose``
    (zero rate and acceleration). ``MPCParameters(freedoms=...)`` with any other selection
    builds the coupled problem of :mod:`.coupled` instead (``MPCCueing`` returns a
    :class:`~.coupled.CoupledMPCCueing`): the per-leg rows ``J_i(q_bar) q`` of all free axes
    in one QP, linearised along the plan, the six perceived channels with the gravity tilt
    of :mod:`cueing.perception`, and the tilt-rate limit.
"""

from __future__ import annotations

import collections
import math
import numbers
import time
from dataclasses import dataclass, fields
from typing import Any

import daqp
import numpy as np
import osqp
from numpy.typing import ArrayLike, NDArray
from scipy import sparse
from scipy.linalg import expm

from ...hexapod import Hexapod, default_hexapod
from ...lap import car_from_spec
from ...perception import freedom_indices
from ...vestibular import REID_NAHON_1985, TILT_RATE_THRESHOLD, otolith_ss
from ..base import CueingAlgorithm, Phase, PlatformDemand, initial_pose_array

__all__ = [
    "DAQP_STATUS",
    "INACCURATE_ACCEPT_TOL",
    "MISCUE_COSTS",
    "PREVIEWS",
    "SOLVERS",
    "MPCCueing",
    "MPCParameters",
    "MPCSolverError",
    "parse_freedoms",
    "prepositioned_pose",
]

FloatArray = NDArray[np.float64]

#: Relative constraint-violation tolerance for accepting an OSQP ``solved inaccurate``
#: result [-] (times ``1 + |bound|``).
INACCURATE_ACCEPT_TOL = 1e-3

#: QP solvers :class:`MPCParameters` accepts (its ``solver`` field); the first is the default.
SOLVERS: tuple[str, ...] = ("daqp", "osqp")

#: Costs of the miscue phase (:class:`MPCParameters` ``miscue_cost``); the first is the
#: default. See the module notes, "Miscue phase".
MISCUE_COSTS: tuple[str, ...] = ("perception", "acceleration")

#: Reference previews :class:`MPCParameters` accepts (its ``preview`` field).
PREVIEWS: tuple[str, ...] = ("none", "lap")


def parse_freedoms(text: str) -> tuple[int, ...]:
    """Pose indices of an ``MPCParameters.freedoms`` string (``"all"`` or names, commas).

    Raises ``ValueError`` naming ``freedoms`` for an unknown or repeated name.
    """
    if not isinstance(text, str):
        raise ValueError(f"freedoms: got {text!r}, expected a string such as 'surge' or 'all'")
    if text.strip() == "all":
        return tuple(range(6))
    names = [t.strip() for t in text.split(",")]
    try:
        return freedom_indices(names)
    except ValueError as exc:
        raise ValueError(f"{exc} (in {text!r})") from None


#: DAQP exit flag -> status string (:attr:`MPCCueing.last_status`); only 1 is accepted.
#: Flag 2 (optimal with relaxed soft constraints) cannot occur (no soft constraints) and is
#: a failure if it does.
DAQP_STATUS: dict[int, str] = {
    1: "solved",
    2: "solved with soft constraints relaxed",
    -1: "primal infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "maximum iterations reached",
    -5: "nonconvex",
    -6: "overdetermined initial active set",
    -7: "time limit reached",
    -8: "unsupported problem",
}

_BIG = 1e20  # "no bound" for OSQP and DAQP (both treat it as a finite, never-active bound)
_GRID_STEP = 5e-4  # surge grid of the leg tables [m]
_SOLVE_TIME_BUFFER = 200_000  # ring buffer length of solve_times


class MPCSolverError(RuntimeError):
    """An MPC solve did not produce an acceptable plan.

    Not raised by :meth:`MPCCueing.step` (which falls back to a safe action and records the
    failure); raised by :meth:`MPCCueing.solve_qp` with ``raise_on_failure=True``.

    Attributes
    ----------
    status : str
        Solver status string (OSQP's, or :data:`DAQP_STATUS`), or ``"bounds infeasible"``.
    """

    def __init__(self, status: str) -> None:
        super().__init__(f"MPC solve failed: {status}")
        self.status = status


@dataclass(frozen=True)
class MPCParameters:
    """Parameters of the MPC cueing algorithm, validated on construction.

    Defaults, on the default braking manoeuvre (:func:`cueing.vehicle.braking_manoeuvre`,
    300 -> 80 km/h, 4.5 g) with the default hexapod prepositioned at the front
    (:func:`prepositioned_pose`), horizon 1.2 s: with a preview, 99 % of the rear surge
    excursion is used, leg velocity 97 % and acceleration 50 % of the limits, perceived RMS
    error 1.14 m/s^2; with the constant hold of eq. 5, only 61 % of the excursion (the
    platform stops mid-stroke), RMS 1.20 m/s^2. No leg limit is exceeded in either case
    (``tests/test_mpc.py``).

    Attributes
    ----------
    sample_time : float
        MPC sample time ``T`` [s], > 0; must be a multiple of the loop step ``dt``.
    n_prediction : int
        Prediction horizon ``Hp`` in MPC samples [-], >= 1 (horizon ``Hp * T`` seconds).
    n_control : int
        Control horizon ``Hu`` in MPC samples [-], 1 <= ``Hu`` <= ``Hp``; the input is zero
        beyond it (eq. 9).
    n_prediction_miscue : int
        Prediction horizon in the miscue phase (section 5.2) [-], >= 1: after the platform
        has reached its velocity limit (:mod:`cueing.phases`), a longer horizon sees the
        stroke end earlier and slows the platform with a smaller false cue.
    n_control_miscue : int
        Control horizon in the miscue phase [-], 1 <= ``n_control_miscue`` <=
        ``n_prediction_miscue``.
    perception_weight : float
        Weight ``w_e`` on the squared perceived specific-force error [1] (the cost is in
        (m/s^2)^2), > 0.
    velocity_weight : float
        Weight ``w_v`` on the squared platform surge velocity [1/s2], >= 0.
    displacement_weight : float
        Weight ``w_s`` on the squared surge displacement from the target [1/s4], >= 0.
    input_weight : float
        Weight ``w_u`` on the squared platform acceleration [1], >= 0.
    input_rate_weight : float
        Weight ``w_du`` on the squared change of acceleration between MPC samples [1],
        >= 0; ``w_u + w_du`` must be > 0 unless ``w_e`` alone makes the QP
        strictly convex (it always does here, but a positive value keeps it well posed).
    reference_gain : float
        Scale on the car specific force before its perception model [-], >= 0.
    leg_length_margin : float
        Back-off from each end of the leg stroke [m], >= 0, less than half the stroke.
    velocity_limit_fraction : float
        Fraction of the leg velocity limit the plan may use [-], in (0, 1].
    acceleration_limit_fraction : float
        Fraction of the leg acceleration limit the plan may use [-], in (0, 1].
    n_max_solver_iterations : int
        OSQP iteration limit per solve [-], >= 1. Also DAQP's active-set iteration limit.
    solver_tolerance : float
        OSQP absolute and relative tolerance [-], > 0. Not used by DAQP (exact active-set
        solution to its primal tolerance 1e-6).
    max_solve_time : float
        Wall-time budget of one MPC update [s], >= 0; 0 (default) disables it. An update
        that takes longer counts as a failed solve (status ``"time budget exceeded"``) and
        the fallback is applied for that sample. Off by default because it makes results
        depend on the machine's load; for a real-time deployment set it below
        ``sample_time`` (e.g. 5 ms: DAQP needs well under 1 ms on the default problem).
    miscue_cost : str
        Cost of the miscue phase, ``"perception"`` (default: the paper's section 5.2, the
        cost is unchanged and only the horizons switch) or ``"acceleration"`` (the switched
        NOC's second phase, eq. 17: the platform acceleration and its change only, with unit
        weights: ``input_weight`` and ``input_rate_weight`` are the onset phase's); see the
        module notes, "Miscue phase".
    solver : str
        QP solver, ``"daqp"`` (default: dual active set, exact, per-step p99 0.16 ms on the
        default problem) or ``"osqp"`` (ADMM, ``solver_tolerance``, p99 0.76 ms); see the
        module notes, "Solver".
    freedoms : str
        Pose freedoms the MPC plans, comma-separated names of ``surge, sway, heave, roll,
        pitch, yaw`` or ``"all"``; the others are held at ``initial_pose``. ``"surge"``
        (default) is the paper's problem (this module); any other selection is the coupled
        problem of :mod:`cueing.algorithms.mpc.coupled` (six perceived channels with the
        gravity tilt, per-leg rows through the full leg Jacobian, tilt-rate limit).
    lateral_reference_gain : float
        Coupled problem: scale on the car's lateral specific force ``f_y`` before its
        perception model [-], >= 0 (``reference_gain`` scales ``f_x``).
    vertical_reference_gain : float
        Coupled problem: scale on the car's vertical specific force change ``f_z - g``
        [-], >= 0.
    angular_reference_gain : float
        Coupled problem: scale on the car's angular velocity before its canal model [-],
        >= 0.
    angular_velocity_error_weight : float
        Coupled problem: weight on the squared perceived angular-velocity error of each
        canal channel [1] (the cost is then in (m/s^2)^2 + weight (rad/s)^2), >= 0.
    rotation_velocity_weight : float
        Coupled problem: weight on the squared Euler-angle rates of the free rotations
        [1/s2], >= 0; the washout term of eq. (4) for the rotations.
    rotation_displacement_weight : float
        Coupled problem: weight on the squared angles of the free rotations from
        ``initial_pose`` [1/s4], >= 0.
    tilt_rate_limit : float
        Coupled problem: bound on the roll and pitch rates of the plan [rad/s], > 0;
        default :data:`cueing.vestibular.TILT_RATE_THRESHOLD` (3 deg/s), so that tilt
        coordination stays below the canals' perception threshold.
    n_move_block : int
        Coupled problem: MPC samples that share one planned input (move blocking) [-],
        >= 1; the QP has ``ceil(n_control / n_move_block)`` inputs per freedom.
    tilt_perceived_rate_bound : bool
        Coupled problem: also bound the simulator driver's *perceived* roll and pitch rates
        (canal model of the planned body rates, with the yaw rate's share at the planned
        tilt) by ``tilt_rate_limit`` at every prediction sample (linear rows on the state;
        module notes of :mod:`cueing.algorithms.mpc.coupled`, "Perceived tilt rate").
        Default False; on in the lap tuning.
    reference_decay_time : float
        Coupled problem, without a preview: time constant [s] of the reference model over
        the horizon, >= 0. 0 (default): the current perceived car motion held (eq. 5); > 0:
        the car's current stimulus (specific force change and angular velocity) predicted
        to decay exponentially to rest with this time constant, through the car driver's
        vestibular model (module notes of :mod:`cueing.algorithms.mpc.coupled`,
        "Reference").
    preview : str
        Coupled problem: reference over the horizon, ``"none"`` (default) or ``"lap"``
        (the flying lap of ``preview_track_file`` looked up by ``car.lap_distance``).
        ``"none"``: the current perceived car motion held (eq. 5), or a time series given
        by :meth:`set_preview`; ``"lap"``: the future car motion of the flying lap of
        ``preview_track_file`` with ``preview_car``
        (:class:`cueing.algorithms.mpc.preview.LapPreview`), at the car's lap distance
        (:meth:`set_lap_distance`, the cueing FMU's ``car.lap_distance``). A scenario with
        ``source = "lap"`` sets both to its own track and car (:mod:`cueing.scenario`).
    preview_track_file : str
        Track of the lap preview (absolute path): a track TOML or a TUMFTM centre/racing
        line CSV (:func:`cueing.io.tracks.load_any_track`, as the Vehicle FMU's
        ``lap.track_file``); empty: the built-in track.
    preview_car : str
        Car of the lap preview: empty (the :class:`cueing.lap.LapCar` defaults), a name of
        :data:`cueing.lap.CARS` and/or ``field=value`` entries
        (:func:`cueing.lap.car_from_spec`; the Vehicle FMU's ``lap.<field>`` values as
        :func:`cueing.lap.car_spec` writes them).
    """

    sample_time: float = 0.04
    n_prediction: int = 30
    n_control: int = 20
    n_prediction_miscue: int = 40
    n_control_miscue: int = 40
    perception_weight: float = 1.0
    velocity_weight: float = 0.01
    displacement_weight: float = 0.01
    input_weight: float = 1e-3
    input_rate_weight: float = 1e-3
    reference_gain: float = 0.1
    leg_length_margin: float = 0.003
    velocity_limit_fraction: float = 0.97
    acceleration_limit_fraction: float = 0.95
    n_max_solver_iterations: int = 4000
    solver_tolerance: float = 1e-4
    max_solve_time: float = 0.0
    solver: str = "daqp"
    miscue_cost: str = "perception"
    freedoms: str = "surge"
    lateral_reference_gain: float = 0.3
    vertical_reference_gain: float = 0.1
    angular_reference_gain: float = 0.5
    angular_velocity_error_weight: float = 10.0
    rotation_velocity_weight: float = 0.01
    rotation_displacement_weight: float = 0.01
    tilt_rate_limit: float = TILT_RATE_THRESHOLD
    n_move_block: int = 4
    tilt_perceived_rate_bound: bool = False
    reference_decay_time: float = 0.0
    preview: str = "none"
    preview_track_file: str = ""
    preview_car: str = ""

    def __post_init__(self) -> None:
        if self.solver not in SOLVERS:
            raise ValueError(f"solver: got {self.solver!r}, expected one of {list(SOLVERS)}")
        if self.miscue_cost not in MISCUE_COSTS:
            raise ValueError(
                f"miscue_cost: got {self.miscue_cost!r}, expected one of {list(MISCUE_COSTS)}"
            )
        for f in fields(self):
            name = f.name
            value = getattr(self, name)
            if name in ("solver", "miscue_cost", "preview_track_file"):
                continue
            if name == "preview_car":
                try:
                    car_from_spec(value)
                except ValueError as exc:
                    raise ValueError(f"preview_car: got {value!r}: {exc}") from None
                continue
            if name == "freedoms":
                parse_freedoms(value)
                continue
            if name == "tilt_perceived_rate_bound":
                if not isinstance(value, bool):
                    raise ValueError(f"{name}: got {value!r}, expected a bool")
                continue
            if name == "preview":
                if value not in PREVIEWS:
                    raise ValueError(f"preview: got {value!r}, expected one of {list(PREVIEWS)}")
                continue
            if name.startswith("n_"):
                if isinstance(value, bool) or not isinstance(value, numbers.Integral):
                    raise ValueError(f"{name}: got {value!r}, expected an integer >= 1")
                if value < 1:
                    raise ValueError(f"{name}: got {value!r}, expected an integer >= 1")
                continue
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ValueError(f"{name}: got {value!r}, expected a real number")
            v = float(value)
            if not math.isfinite(v):
                raise ValueError(f"{name}: got {value!r}, expected a finite number")
            if name in ("sample_time", "perception_weight", "solver_tolerance", "tilt_rate_limit"):
                ok, expected = v > 0.0, "> 0"
            elif name.endswith("_fraction"):
                ok, expected = 0.0 < v <= 1.0, "in (0, 1]"
            else:
                ok, expected = v >= 0.0, ">= 0"
            if not ok:
                raise ValueError(f"{name}: got {value!r}, expected {expected}")
        for hu, hp in (("n_control", "n_prediction"), ("n_control_miscue", "n_prediction_miscue")):
            if getattr(self, hu) > getattr(self, hp):
                raise ValueError(
                    f"{hu}: got {getattr(self, hu)!r}, expected <= {hp} ({getattr(self, hp)!r})"
                )


def prepositioned_pose(
    hexapod: Hexapod | None = None, direction: int = 1, fraction: float = 0.95
) -> FloatArray:
    """Pose prepositioned along surge towards one end of the workspace.

    Parameters
    ----------
    hexapod : Hexapod, optional
        Platform; :func:`~cueing.hexapod.default_hexapod` if omitted.
    direction : {+1, -1}
        +1 for the front (ready for braking), -1 for the rear (ready for acceleration).
    fraction : float
        Fraction of the single-axis surge excursion in that direction [-], in [0, 1).

    Returns
    -------
    numpy.ndarray of shape (6,)
        ``[surge, 0, 0, 0, 0, 0]`` [m, rad]. With the defaults and the default hexapod,
        surge = 0.253 m (0.95 of the 0.266 m front excursion).
    """
    if direction not in (1, -1):
        raise ValueError(f"direction: got {direction!r}, expected +1 or -1")
    if not 0.0 <= fraction < 1.0:
        raise ValueError(f"fraction: got {fraction!r}, expected a value in [0, 1)")
    hexa = default_hexapod() if hexapod is None else hexapod
    pose = np.zeros(6)
    pose[0] = fraction * hexa.single_axis_excursion(0, direction)
    return pose


def _max_violation(ax: FloatArray, lower: FloatArray, upper: FloatArray) -> float:
    """Largest constraint violation of ``lower <= ax <= upper``, relative to ``1 + |bound|``."""
    scale = 1.0 + np.minimum(np.abs(lower), np.abs(upper))
    return float((np.maximum(lower - ax, ax - upper) / scale).max())


def _zoh(a: FloatArray, b: FloatArray, t: float) -> tuple[FloatArray, FloatArray]:
    """Exact zero-order-hold discretisation of ``x' = a x + b u`` at sample time ``t``."""
    n, m = a.shape[0], b.shape[1]
    big = np.zeros((n + m, n + m))
    big[:n, :n] = a
    big[:n, n:] = b
    e = expm(big * t)
    return e[:n, :n], e[:n, n:]


class _QPData:
    """Condensed matrices for one pair of horizons and the solver object built from them."""

    def __init__(self, owner: MPCCueing, hp: int, hu: int, cost: str = "perception") -> None:
        p = owner.params
        ad, bd = owner._Ad, owner._Bd
        nx = ad.shape[0]
        # x_k = A^k x0 + sum_{j<k} A^{k-1-j} B u_j, k = 1..hp
        phi = np.zeros((hp, nx, nx))
        gam = np.zeros((hp, nx, hu))
        ak = np.eye(nx)
        apows = [np.eye(nx)]
        for _k in range(hp):
            ak = ad @ ak
            apows.append(ak)
        for k in range(1, hp + 1):
            phi[k - 1] = apows[k]
            for j in range(min(k, hu)):
                gam[k - 1, :, j] = (apows[k - 1 - j] @ bd)[:, 0]
        c_p = owner._Cp  # (nx,) perceived row
        self.phi_p = phi @ c_p
        self.gam_p = np.einsum("i,kij->kj", c_p, gam)
        self.phi_v, self.gam_v = phi[:, 2, :], gam[:, 2, :]
        self.phi_s, self.gam_s = phi[:, 3, :], gam[:, 3, :]
        if cost == "acceleration":  # miscue phase, eq. (17) after the switch: a^2 only
            we, wv, ws, wu, wdu = 0.0, 0.0, 0.0, 1.0, 1.0
        else:
            we, wv, ws = p.perception_weight, p.velocity_weight, p.displacement_weight
            wu, wdu = p.input_weight, p.input_rate_weight
        d = np.eye(hu) - np.eye(hu, k=-1)  # (u_j - u_{j-1}), u_{-1} enters the linear term
        h = (
            we * self.gam_p.T @ self.gam_p
            + wv * self.gam_v.T @ self.gam_v
            + ws * self.gam_s.T @ self.gam_s
            + wu * np.eye(hu)
            + wdu * d.T @ d
        )
        self.hessian = 0.5 * (h + h.T)
        self.q_x = (
            we * self.gam_p.T @ self.phi_p
            + wv * self.gam_v.T @ self.phi_v
            + ws * self.gam_s.T @ self.phi_s
        )  # (hu, nx)
        self.q_r = -we * self.gam_p.T  # (hu, hp)
        self.q_target = -ws * self.gam_s.sum(axis=0)  # (hu,) times s_target
        self.q_uprev = np.zeros(hu)
        self.q_uprev[0] = -wdu  # times u_{-1}
        self.a_dense = np.vstack((np.eye(hu), self.gam_v, self.gam_s))
        self.hp, self.hu, self.cost = hp, hu, cost
        self.solver: Any = None
        self.kind = ""  # "osqp" or "daqp": the kind of ``solver``
        self.daqp_cold = True  # the next DAQP solve starts from an empty active set
        self.daqp_sense: NDArray[np.intc] | None = None  # else: the working set to start from

    def build_solver(self, p: MPCParameters, kind: str) -> Any:
        self.kind = kind
        if kind == "daqp":
            return self._build_daqp(p)
        hu, hp = self.hu, self.hp
        solver = osqp.OSQP()
        ncon = hu + 2 * hp
        solver.setup(
            sparse.triu(sparse.csc_matrix(self.hessian), format="csc"),
            np.zeros(hu),
            sparse.csc_matrix(self.a_dense),
            -np.ones(ncon),
            np.ones(ncon),
            warm_starting=True,
            polishing=False,
            eps_abs=p.solver_tolerance,
            eps_rel=p.solver_tolerance,
            max_iter=p.n_max_solver_iterations,
            verbose=False,
        )
        self.solver = solver
        return solver

    def _build_daqp(self, p: MPCParameters) -> Any:
        hu, hp = self.hu, self.hp
        ncon = hu + 2 * hp
        model = daqp.Model()
        # the first hu rows (identity) are passed as DAQP simple bounds
        self.cold_sense = np.zeros(ncon, dtype=np.intc)
        flag, _setup_time = model.setup(
            np.ascontiguousarray(self.hessian),
            np.zeros(hu),
            np.ascontiguousarray(self.a_dense[hu:]),
            np.ones(ncon),
            -np.ones(ncon),
            self.cold_sense,
        )
        if flag < 0:
            raise MPCSolverError(
                f"DAQP setup failed (exit flag {flag}: {DAQP_STATUS.get(flag, 'unknown')})"
            )
        model.settings = {"iter_limit": int(p.n_max_solver_iterations)}
        self.solver = model  # a rebuilt (unpickled) solver keeps daqp_cold and daqp_sense
        return model


#: The class :class:`MPCCueing` builds when its parameters select more freedoms than surge:
#: :class:`~.coupled.CoupledMPCCueing`, registered by :mod:`.coupled` (which the package
#: imports), so that this module does not import it back.
COUPLED_CLASS: list[type] = []


class MPCCueing(CueingAlgorithm):
    """Model predictive cueing (surge) with per-leg actuator constraints.

    See the module docstring for the formulation (eq. 2-9 of Salisbury & Limebeer).

    Parameters
    ----------
    dt : float
        Loop sample time [s]; ``params.sample_time`` must be an integer multiple of it.
    params : MPCParameters, optional
        Tuning; the documented defaults if omitted.
    initial_pose : array_like of shape (6,), optional
        Initial and target pose ``[surge, sway, heave, roll, pitch, yaw]`` [m, rad]; zeros
        if omitted. Its surge is the displacement target of the cost, the other
        coordinates are held. Use :func:`prepositioned_pose` to start at the front of the
        workspace for braking, as the paper's NOC and LQG results do.
    hexapod : Hexapod, optional
        Platform whose actuator limits constrain the plan; the default hexapod if omitted.
    solver : {"daqp", "osqp"}, optional
        QP solver (module notes, "Solver"); overrides ``params.solver`` (the cueing FMU's
        ``mpc.solver``) when given.

    Attributes
    ----------
    params : MPCParameters
        The parameters in use.
    initial_pose : numpy.ndarray of shape (6,)
        Initial / target pose [m, rad].
    hexapod : Hexapod
        The platform.
    solver : str
        The QP solver in use (``"daqp"`` or ``"osqp"``).
    n_prediction, n_control : int
        Horizons in use [MPC samples] (see :meth:`set_horizons`).
    n_substeps : int
        Loop steps per MPC sample.
    solve_times : collections.deque of float
        Wall time of each MPC update (bounds, QP update and solve) [s].
    solver_failures : int
        Number of MPC samples at which no acceptable plan was obtained (fallback used).
    inaccurate_solves : int
        Number of accepted ``solved inaccurate`` results.
    last_status : str
        Status of the last solve (``"solved"``, ``"solved inaccurate"``, an OSQP failure
        status, a :data:`DAQP_STATUS` string, ``"bounds infeasible"``) or ``"not solved"``
        before the first.
    fallback_active : bool
        Whether the acceleration applied now comes from the fallback.
    last_fallback : str
        The last fallback applied: ``"shifted plan"``, ``"brake"`` or ``"none"`` (never).
    fallback_counts : dict of str to int
        MPC samples per fallback kind (``"shifted plan"``, ``"brake"``).
    failure_counts : dict of str to int
        MPC samples per failure status (the keys are :attr:`last_status` strings).
    sample_limited : int
        MPC samples whose applied acceleration was cut to keep the leg limits over the
        whole sample (:meth:`_limit_sample_acceleration`).
    """

    name = "mpc"

    def __new__(cls, *args: Any, **kwargs: Any) -> MPCCueing:
        """An :class:`~cueing.algorithms.mpc.coupled.CoupledMPCCueing` when ``params``
        selects more freedoms than surge (one entry point for 1 and 6 DOF)."""
        params = kwargs.get("params", args[1] if len(args) > 1 else None)
        if (
            cls is MPCCueing
            and isinstance(params, MPCParameters)
            and parse_freedoms(params.freedoms) != (0,)
        ):
            if not COUPLED_CLASS:  # pragma: no cover - the package imports .coupled
                raise RuntimeError("the coupled MPC is not registered: import its package")
            return super().__new__(COUPLED_CLASS[0])
        return super().__new__(cls)

    def __init__(
        self,
        dt: float,
        params: MPCParameters | None = None,
        initial_pose: ArrayLike | None = None,
        hexapod: Hexapod | None = None,
        solver: str | None = None,
    ) -> None:
        self._configure(dt, params, initial_pose, hexapod, solver, MPCParameters)
        self._build_models()
        self._build_leg_tables()
        self._qp_cache: dict[tuple[int, int, str], _QPData] = {}
        self._preview: tuple[FloatArray, FloatArray] | None = None
        self._ref_maps: dict[int, tuple[FloatArray, FloatArray]] = {}
        self.reset()

    def _configure(
        self,
        dt: float,
        params: MPCParameters | None,
        initial_pose: ArrayLike | None,
        hexapod: Hexapod | None,
        solver: str | None,
        default: type[MPCParameters] | Any,
    ) -> None:
        """The constructor arguments, checked and stored; shared by the surge and the
        coupled problem (:class:`~.coupled.CoupledMPCCueing`): loop step, ``params``
        (``default()`` if None), solver, MPC sample as a whole number of loop steps,
        initial pose, hexapod, and a leg margin smaller than half the stroke."""
        CueingAlgorithm.__init__(self, dt)
        if params is None:
            params = default()
        if not isinstance(params, MPCParameters):
            raise ValueError(f"params: got {type(params).__name__}, expected MPCParameters")
        if solver is None:
            solver = params.solver
        if solver not in SOLVERS:
            raise ValueError(f"solver: got {solver!r}, expected one of {list(SOLVERS)}")
        self.solver = solver
        self.params = params
        n_sub = round(params.sample_time / self.dt)
        if n_sub < 1 or abs(n_sub * self.dt - params.sample_time) > 1e-9 * params.sample_time:
            raise ValueError(
                f"sample_time: got {params.sample_time!r} s, expected an integer multiple "
                f"of dt = {self.dt!r} s"
            )
        self.n_substeps = int(n_sub)
        self._T = n_sub * self.dt
        self.initial_pose = initial_pose_array(initial_pose)
        if hexapod is None:
            hexapod = default_hexapod()
        if not isinstance(hexapod, Hexapod):
            raise ValueError(f"hexapod: got {type(hexapod).__name__}, expected Hexapod")
        self.hexapod = hexapod
        lim = hexapod.limits
        if not params.leg_length_margin < lim.half_stroke:
            raise ValueError(
                f"leg_length_margin: got {params.leg_length_margin!r} m, expected less than "
                f"half the stroke ({lim.half_stroke:.4g} m)"
            )

    # ------------------------------------------------------------------ construction
    def _build_models(self) -> None:
        oto = otolith_ss(REID_NAHON_1985.otolith_x)
        ao, bo, co = np.asarray(oto.A), np.asarray(oto.B), np.asarray(oto.C)
        if np.any(np.asarray(oto.D)):
            raise ValueError("otolith model must be strictly proper")
        no = ao.shape[0]
        nx = no + 2
        a = np.zeros((nx, nx))
        b = np.zeros((nx, 1))
        a[:no, :no] = ao
        b[:no, 0] = bo[:, 0]
        a[no + 1, no] = 1.0  # s' = v
        b[no, 0] = 1.0  # v' = u
        self._Ad, self._Bd = _zoh(a, b, self._T)
        self._Cp = np.zeros(nx)
        self._Cp[:no] = co[0]
        self._Cp_oto = co[0].copy()
        # car driver's otolith: at dt for the 1 kHz input, at T for the preview
        self._Aoc, boc = _zoh(ao, bo, self.dt)
        self._Boc = boc[:, 0]
        self._AoT, boT = _zoh(ao, bo, self._T)
        self._BoT = boT[:, 0]
        self._n_oto = no

    def _build_leg_tables(self) -> None:
        """Exact l_i, surge column g_i and velocity-product coefficient c_i along surge."""
        hexa = self.hexapod
        s_lo = hexa.single_axis_excursion(0, -1) - 0.05
        s_hi = hexa.single_axis_excursion(0, +1) + 0.05
        n = math.ceil((s_hi - s_lo) / _GRID_STEP) + 1
        grid = np.linspace(s_lo, s_hi, n)
        poses = np.tile(self.initial_pose, (n, 1))
        poses[:, 0] = grid
        unit = np.zeros((n, 6))
        unit[:, 0] = 1.0
        lengths = hexa.leg_lengths(poses)
        jac = hexa.jacobian(poses)[:, :, 0]
        cen = hexa.leg_accelerations(poses, unit, np.zeros((n, 6)))
        self._grid0 = float(grid[0])
        self._grid_h = float(grid[1] - grid[0])
        self._grid_n = n
        self._table = np.hstack((lengths, jac, cen))  # (n, 18)
        # stroke: margin of the tightest leg, > 0 inside; exact per-leg limits along surge
        lim = hexa.limits
        m = self.params.leg_length_margin
        margin = np.minimum(lengths - (lim.min_length + m), (lim.max_length - m) - lengths)
        margin = margin.min(axis=1)
        s0 = float(self.initial_pose[0])
        i0 = int(np.clip(round((s0 - grid[0]) / self._grid_h), 0, n - 1))
        if margin[i0] <= 0.0:
            raise ValueError(
                f"initial_pose: surge {s0!r} m puts a leg within leg_length_margin "
                f"({m!r} m) of its stroke end"
            )
        out_lo = np.flatnonzero(margin[:i0] <= 0.0)
        out_hi = np.flatnonzero(margin[i0:] <= 0.0)
        if out_lo.size == 0 or out_hi.size == 0:
            raise ValueError("hexapod: surge stroke not bounded within the table range")
        a = int(out_lo[-1])  # margin[a] <= 0 < margin[a + 1]
        b = i0 + int(out_hi[0])  # margin[b - 1] > 0 >= margin[b]
        self._s_min = float(
            grid[a] + (grid[a + 1] - grid[a]) * margin[a] / (margin[a] - margin[a + 1])
        )
        self._s_max = float(
            grid[b - 1] + (grid[b] - grid[b - 1]) * margin[b - 1] / (margin[b - 1] - margin[b])
        )

    def _legs_at(self, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        x = (s - self._grid0) / self._grid_h
        i = np.clip(np.floor(x).astype(np.intp), 0, self._grid_n - 2)
        w = (x - i)[:, None]
        t = self._table
        row = t[i] * (1.0 - w) + t[i + 1] * w
        return row[:, 0:6], row[:, 6:12], row[:, 12:18]

    def _qp(self) -> _QPData:
        key = (self.n_prediction, self.n_control, self._cost)
        qp = self._qp_cache.get(key)
        if qp is None:
            qp = _QPData(self, *key)
            self._qp_cache[key] = qp
        if qp.solver is None:
            qp.build_solver(self.params, self.solver)
        return qp

    # ------------------------------------------------------------------ configuration
    def set_horizons(self, n_prediction: int, n_control: int) -> None:
        """Change the prediction and control horizons at run time (section 5.2).

        Takes effect at the next MPC sample. The condensed matrices and the solver object of
        each horizon pair are built once and cached, so switching back and forth between
        horizon pairs costs nothing after the first use of each (a first use of a pair costs
        one matrix build and solver setup, about 1-3 ms). The last plan is carried over
        (truncated or zero-padded) as warm start and linearisation trajectory.

        Parameters
        ----------
        n_prediction : int
            Prediction horizon ``Hp`` [MPC samples], >= 1.
        n_control : int
            Control horizon ``Hu`` [MPC samples], 1 <= ``Hu`` <= ``Hp``.

        Raises
        ------
        ValueError
            Naming the offending argument.
        """
        for name, value in (("n_prediction", n_prediction), ("n_control", n_control)):
            if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
                raise ValueError(f"{name}: got {value!r}, expected an integer >= 1")
        if n_control > n_prediction:
            raise ValueError(
                f"n_control: got {n_control!r}, expected <= n_prediction ({n_prediction!r})"
            )
        self.n_prediction = int(n_prediction)
        self.n_control = int(n_control)
        self._qp()

    def set_preview(self, time: ArrayLike | None, specific_force: ArrayLike | None) -> None:
        """Give the MPC a known future car specific force instead of the constant hold.

        The reference over the horizon is then the response of the algorithm's car otolith
        model, from its current state, to the previewed ``f_x`` (sampled at the middle of
        each MPC sample, zero-order hold), instead of eq. 5's constant value.

        Parameters
        ----------
        time : array_like of shape (M,) or None
            Strictly increasing times [s] on the algorithm's clock (``k * dt`` at the k-th
            :meth:`step` after :meth:`reset`). Outside the range the end values are held.
            ``None`` (with ``specific_force=None``) removes the preview.
        specific_force : array_like of shape (M,) or (M, 3) or None
            Car specific force ``f_x`` (or the full vector, of which ``f_x`` is used)
            [m/s^2].
        """
        if time is None and specific_force is None:
            self._preview = None
            return
        t = np.array(time, dtype=float)
        f = np.array(specific_force, dtype=float)
        if f.ndim == 2 and f.shape[1] == 3:
            f = f[:, 0].copy()
        if t.ndim != 1 or t.size < 2 or f.shape != t.shape:
            raise ValueError(
                f"time, specific_force: got shapes {t.shape}, {f.shape}, expected (M,) and "
                "(M,) or (M, 3) with M >= 2"
            )
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(f))):
            raise ValueError("time, specific_force: expected finite values")
        if np.any(np.diff(t) <= 0.0):
            raise ValueError("time: expected strictly increasing values")
        self._preview = (t, f)

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Return to the initial state: at ``initial_pose``, at rest, default horizons.

        The preview (configuration, not state) is kept; the solve statistics restart.
        """
        p = self.params
        self.n_prediction = p.n_prediction
        self.n_control = p.n_control
        self._cost = "perception"  # the cost of the current phase (MISCUE_COSTS)
        self._k = 0  # loop steps since reset
        self._s = float(self.initial_pose[0])
        self._v = 0.0
        self._a = 0.0  # acceleration applied over the current MPC sample
        self._x_sim = np.zeros(self._n_oto)  # simulator driver's otolith state at last solve
        self._x_car = np.zeros(self._n_oto)  # car driver's otolith state (1 kHz)
        self._plan: FloatArray | None = None  # last accepted inputs, from the sample applied
        self._plan_pos = 0  # index into _plan of the input applied now
        self._plan_s: FloatArray | None = None  # predicted s at samples 1..Hp of that plan
        self._plan_v: FloatArray | None = None
        self._plan_y: FloatArray | None = None  # duals, for the warm start
        self.solve_times: collections.deque[float] = collections.deque(maxlen=_SOLVE_TIME_BUFFER)
        self.solver_failures = 0
        self.inaccurate_solves = 0
        self.last_status = "not solved"
        self.fallback_active = False
        self.last_fallback = "none"
        self.fallback_counts = {"shifted plan": 0, "brake": 0}
        self.sample_limited = 0  # MPC samples whose input _limit_sample_acceleration cut
        self.failure_counts: dict[str, int] = {}
        self.last_solution: FloatArray | None = None
        self._phase = Phase.ONSET
        for qp in getattr(self, "_qp_cache", {}).values():
            qp.daqp_cold, qp.daqp_sense = True, None  # as a new MPC: no warm start
        self._qp()

    #: Onset and miscue phases: the miscue phase plans with its own horizons (section 5.2).
    phases = (Phase.ONSET, Phase.MISCUE)

    def _enter_phase(self, phase: Phase) -> None:
        """Horizon switching (section 5.2): the phase's horizon pair from the next MPC
        sample on (:meth:`set_horizons`; the last plan carries over as warm start)."""
        p = self.params
        if phase == Phase.MISCUE:
            self._cost = p.miscue_cost
            self.set_horizons(p.n_prediction_miscue, p.n_control_miscue)
        else:
            self._cost = "perception"
            self.set_horizons(p.n_prediction, p.n_control)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        # OSQP and DAQP objects cannot be copied or pickled: drop them, rebuilt on demand.
        # DAQP's warm start (daqp_sense) is kept: the copy repeats the same solves. OSQP's
        # internal iterates and adapted rho are lost: a copy's solves differ within the
        # solver tolerance.
        cache = {}
        for key, qp in self._qp_cache.items():
            clone = object.__new__(_QPData)
            clone.__dict__.update(qp.__dict__)
            clone.solver = None
            if qp.kind != "daqp":
                clone.daqp_cold = True
            cache[key] = clone
        state["_qp_cache"] = cache
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)

    # ------------------------------------------------------------------ MPC
    def _linearisation_trajectory(self, hp: int) -> tuple[FloatArray, FloatArray]:
        """Poses and velocities ``s_bar_k, v_bar_k``, k = 0..hp, to linearise about."""
        s_bar = np.empty(hp + 1)
        v_bar = np.empty(hp + 1)
        s_bar[0], v_bar[0] = self._s, self._v
        if self._plan_s is None or self._plan_v is None:
            s_bar[1:] = self._s
            v_bar[1:] = self._v
            return s_bar, v_bar
        # the stored plan predicted samples 1..Hp_old from the sample before the current
        # one; samples 2.. of it are samples 1.. now
        ps, pv = self._plan_s[1:], self._plan_v[1:]
        m = min(hp, ps.size)
        s_bar[1 : m + 1] = ps[:m]
        v_bar[1 : m + 1] = pv[:m]
        if m < hp:
            last_s = s_bar[m]
            last_v = v_bar[m]
            s_bar[m + 1 :] = last_s
            v_bar[m + 1 :] = last_v
        return s_bar, v_bar

    def _bounds(
        self, s_bar: FloatArray, v_bar: FloatArray, fractions: tuple[float, float] | None = None
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """Per-leg bounds, intersected: (a_lo, a_hi) for k=0..hp-1 ends, v, s for 1..hp.

        ``fractions``: (velocity, acceleration) fractions of the leg limits; default the
        plan's ``velocity_limit_fraction``, ``acceleration_limit_fraction``."""
        p = self.params
        lim = self.hexapod.limits
        f_v, f_a = (
            (p.velocity_limit_fraction, p.acceleration_limit_fraction)
            if fractions is None
            else fractions
        )
        _ln, g, c = self._legs_at(s_bar)
        eps = 1e-9
        pos = g > eps
        neg = g < -eps
        safe_g = np.where(pos | neg, g, 1.0)
        # stroke (8): exact per-leg interval along surge (see _build_leg_tables)
        s_lo = np.full(s_bar.shape, self._s_min)
        s_hi = np.full(s_bar.shape, self._s_max)
        # velocity (7)
        vmax = f_v * lim.max_velocity / np.abs(g).max(axis=1)
        # acceleration (6): g u + c v^2 in [-A, A]
        amax = f_a * lim.max_acceleration
        cv2 = c * (v_bar * v_bar)[:, None]
        q1 = (-amax - cv2) / safe_g
        q2 = (amax - cv2) / safe_g
        a_lo = np.where(pos, q1, np.where(neg, q2, -_BIG)).max(axis=1)
        a_hi = np.where(pos, q2, np.where(neg, q1, _BIG)).min(axis=1)
        return a_lo, a_hi, -vmax, vmax, s_lo, s_hi

    def _reference(self, hp: int) -> FloatArray:
        """Car driver's perceived surge specific force over samples 1..hp [m/s^2]."""
        if self._preview is None:
            return np.full(hp, float(self._Cp_oto @ self._x_car))
        t_now = self._k * self.dt
        t, f = self._preview
        tau = t_now + (np.arange(hp) + 0.5) * self._T
        u = self.params.reference_gain * np.interp(tau, t, f)
        phi, gam = self._reference_maps(hp)
        out: FloatArray = phi @ self._x_car + gam @ u
        return out

    def _reference_maps(self, hp: int) -> tuple[FloatArray, FloatArray]:
        """Condensed car-otolith response over samples 1..hp: ``r = phi x + gam u``.

        ``phi[k] = C A^(k+1)``, ``gam[k, j] = C A^(k-j) B`` for ``j <= k`` (zero-order hold
        at ``T``); built once per ``hp`` and cached.
        """
        maps = self._ref_maps.get(hp)
        if maps is None:
            no = self._n_oto
            phi = np.empty((hp, no))
            row = self._Cp_oto.copy()  # C A^k, k = 0..
            markov = np.empty(hp)  # C A^k B
            for k in range(hp):
                markov[k] = row @ self._BoT
                row = row @ self._AoT
                phi[k] = row
            idx = np.arange(hp)
            lag = idx[:, None] - idx[None, :]
            gam = np.where(lag >= 0, markov[np.clip(lag, 0, hp - 1)], 0.0)
            maps = (phi, gam)
            self._ref_maps[hp] = maps
        return maps

    def solve_qp(self, raise_on_failure: bool = False) -> dict[str, Any]:
        """Set up and solve the QP for the current state (no state change besides stats).

        Intended for inspection and testing; :meth:`step` calls the same code.

        Parameters
        ----------
        raise_on_failure : bool
            Raise :class:`MPCSolverError` instead of returning a failed result.

        Returns
        -------
        dict
            ``status`` (str), ``accepted`` (bool), ``x`` (planned inputs ``u_0..u_{Hu-1}``
            [m/s^2], or None), ``y`` (duals), and the QP data ``P`` (dense Hessian), ``q``,
            ``A`` (dense), ``l``, ``u``, the state ``x0`` and the predicted ``s``, ``v``
            over samples 1..Hp (None on failure).
        """
        t0 = time.perf_counter()
        qp = self._qp()
        hp, hu = qp.hp, qp.hu
        x0 = np.concatenate((self._x_sim, [self._v, self._s]))
        s_bar, v_bar = self._linearisation_trajectory(hp)
        a_lo, a_hi, v_lo, v_hi, s_lo, s_hi = self._bounds(s_bar, v_bar)
        # input j spans samples j..j+1: constrain at both ends
        u_lo = np.maximum(a_lo[:hu], a_lo[1 : hu + 1])
        u_hi = np.minimum(a_hi[:hu], a_hi[1 : hu + 1])
        pv = qp.phi_v @ x0
        ps = qp.phi_s @ x0
        lower = np.concatenate((u_lo, v_lo[1:] - pv, s_lo[1:] - ps))
        upper = np.concatenate((u_hi, v_hi[1:] - pv, s_hi[1:] - ps))
        r = self._reference(hp)
        q = (
            qp.q_x @ x0
            + qp.q_r @ r
            + qp.q_target * float(self.initial_pose[0])
            + qp.q_uprev * self._a
        )
        result: dict[str, Any] = {
            "P": qp.hessian, "q": q, "A": qp.a_dense, "l": lower, "u": upper, "x0": x0,
            "x": None, "y": None, "s": None, "v": None, "accepted": False,
            "free_s": ps, "free_v": pv,
        }  # fmt: skip
        if np.any(lower > upper):
            status = "bounds infeasible"
            qp.daqp_cold = True
        else:
            if qp.kind == "daqp":
                status, sol, y = self._solve_daqp(qp, q, lower, upper)
            else:
                status, sol, y = self._solve_osqp(qp, q, lower, upper)
            elapsed = time.perf_counter() - t0
            budget = self.params.max_solve_time
            if sol is not None and budget > 0.0 and elapsed > budget:
                status = (
                    f"time budget exceeded ({elapsed * 1e3:.3g} ms > max_solve_time "
                    f"{budget * 1e3:.3g} ms, solver: {status})"
                )
                sol = None
            if sol is not None and y is not None:
                result["x"] = sol
                result["y"] = y
                result["v"] = pv + qp.gam_v @ sol
                result["s"] = ps + qp.gam_s @ sol
                result["accepted"] = True
        result["status"] = status
        self.last_status = status
        self.solve_times.append(time.perf_counter() - t0)
        if raise_on_failure and not result["accepted"]:
            raise MPCSolverError(status)
        return result

    def _solve_osqp(
        self, qp: _QPData, q: FloatArray, lower: FloatArray, upper: FloatArray
    ) -> tuple[str, FloatArray | None, FloatArray | None]:
        """OSQP solve: (status, plan, duals), plan and duals None unless accepted."""
        solver = qp.solver
        solver.update(q=q, l=lower, u=upper)
        ws = self._warm_start(qp.hu, lower.size)
        if ws is not None:
            solver.warm_start(x=ws[0], y=ws[1])
        res = solver.solve(raise_error=False)
        status = str(res.info.status)
        sol = None if res.x is None else np.asarray(res.x, dtype=float)
        ok = False
        if res.info.status_val == osqp.SolverStatus.OSQP_SOLVED and sol is not None:
            ok = bool(np.all(np.isfinite(sol)))
        elif (
            res.info.status_val == osqp.SolverStatus.OSQP_SOLVED_INACCURATE
            and sol is not None
            and np.all(np.isfinite(sol))
        ):
            ok = _max_violation(qp.a_dense @ sol, lower, upper) <= INACCURATE_ACCEPT_TOL
            if ok:
                self.inaccurate_solves += 1
        if not ok or sol is None:
            return status, None, None
        return status, sol, np.asarray(res.y, dtype=float)

    def _solve_daqp(
        self, qp: _QPData, q: FloatArray, lower: FloatArray, upper: FloatArray
    ) -> tuple[str, FloatArray | None, FloatArray | None]:
        """DAQP solve: (status, plan, duals), plan and duals None unless accepted.

        Warm start: the working set of the last accepted solve (``qp.daqp_sense``, from its
        multipliers) is passed as ``sense``, a cold start passes an all-inactive one. DAQP's
        own kept working set is never used: it is not part of the picklable state, and a
        restored copy would solve differently (in the last bits).
        """
        model = qp.solver
        # The working set always passed explicitly (never DAQP's internal one): a solve
        # depends only on data that is part of the MPC's (picklable) state.
        sense = qp.cold_sense if qp.daqp_cold or qp.daqp_sense is None else qp.daqp_sense
        flag = model.update(f=q, bupper=upper, blower=lower, sense=sense)
        if flag < 0:
            qp.daqp_cold = True
            return f"daqp update failed (exit flag {flag})", None, None
        x, _fval, flag, info = model.solve()
        flag = int(flag)
        status = DAQP_STATUS.get(flag, f"unknown daqp exit flag {flag}")
        sol = np.array(x, dtype=float)
        ok = flag == 1 and bool(np.all(np.isfinite(sol)))
        if ok and _max_violation(qp.a_dense @ sol, lower, upper) > INACCURATE_ACCEPT_TOL:
            status = "solved (constraint check failed)"
            ok = False
        qp.daqp_cold = not ok
        if not ok:
            return status, None, None
        lam = np.array(info["lam"], dtype=float)
        # warm start of the next solve: active (1) upper, active and lower (1 | 2) lower
        qp.daqp_sense = np.where(lam > 0.0, 1, np.where(lam < 0.0, 3, 0)).astype(np.intc)
        return status, sol, lam

    def _warm_start(self, hu: int, ncon: int) -> tuple[FloatArray, FloatArray] | None:
        if self._plan is None:
            return None
        x = np.zeros(hu)
        rest = self._plan[self._plan_pos + 1 :]
        m = min(hu, rest.size)
        x[:m] = rest[:m]
        y = np.zeros(ncon)
        if self._plan_y is not None and self._plan_y.size == ncon and self._plan_pos == 0:
            # shift the duals of each block by one sample
            yp = self._plan_y
            hp = (ncon - hu) // 2
            y[: hu - 1] = yp[1:hu]
            y[hu : hu + hp - 1] = yp[hu + 1 : hu + hp]
            y[hu + hp : ncon - 1] = yp[hu + hp + 1 :]
        return x, y

    def _accel_limits_now(self) -> tuple[float, float]:
        """Per-leg acceleration bounds valid over the coming sample.

        Intersection of the bounds at the current pose and at the pose reached after one
        sample of coasting, each with the current velocity and with zero velocity: the
        velocity-product term ``c v^2`` lies between these for any acceleration that does
        not increase ``|v|``, and changes by O(T) otherwise (covered by the margin).
        """
        s, v = self._s, self._v
        s_end = s + v * self._T
        a_lo, a_hi, *_ = self._bounds(np.array([s, s, s_end, s_end]), np.array([v, 0.0, v, 0.0]))
        return float(a_lo.max()), float(a_hi.min())

    def _sample_feasible(self, a: float) -> bool:
        """Whether holding ``a`` (which grows ``|v|``) over the coming sample keeps every
        leg inside its actuator limits (not the plan's fractions of them): the
        acceleration at the start and end poses with the end velocity (the larger
        velocity-product term), the velocity at the exact end state."""
        s, v, T = self._s, self._v, self._T
        v_end = v + a * T
        s_end = s + v * T + 0.5 * a * T * T
        a_lo, a_hi, v_lo, v_hi, *_ = self._bounds(
            np.array([s, s_end]), np.array([v_end, v_end]), fractions=(1.0, 1.0)
        )
        tol = 1e-9
        return bool(
            a_lo.max() - tol <= a <= a_hi.min() + tol and v_lo[1] - tol <= v_end <= v_hi[1] + tol
        )

    def _limit_sample_acceleration(self, a: float, a_lo: float, a_hi: float) -> float:
        """The applied acceleration, inside the leg limits over the whole coming sample.

        ``[a_lo, a_hi]`` (:meth:`_accel_limits_now`) is exact for accelerations that do not
        increase ``|v|``. One that does (the plan jumped, e.g. after a phase switch: its
        rows were linearised about the previous plan, which predicted another velocity)
        grows the velocity-product term ``c v^2`` over the sample: measured on a lap, a
        -5.8 m/s^2 onset plan from -0.42 m/s reached 3.61 m/s^2 on a 3.06 m/s^2 leg. Such an
        ``a`` is checked against the actuator limits at the sample's exact end state (the
        plan's fractions of them are what the QP aims at; a slight excess of a fraction is
        left alone) and, if it fails, bisected towards the acceleration nearest zero in
        ``[a_lo, a_hi]`` (which does not increase ``|v|`` unless that interval excludes
        it), counted in :attr:`sample_limited`. The stored plan is left as solved (the next
        solve re-linearises from the state actually reached).
        """
        if a_lo > a_hi:
            return a
        a = min(a_hi, max(a_lo, a))
        if abs(self._v + a * self._T) <= abs(self._v) or self._sample_feasible(a):
            return a
        safe = min(a_hi, max(a_lo, 0.0))
        if not self._sample_feasible(safe):
            self.sample_limited += 1
            return safe
        lo_t, hi_t = 0.0, 1.0  # feasible, infeasible fraction of the way from safe to a
        for _ in range(30):
            mid = 0.5 * (lo_t + hi_t)
            if self._sample_feasible(safe + mid * (a - safe)):
                lo_t = mid
            else:
                hi_t = mid
        self.sample_limited += 1
        return safe + lo_t * (a - safe)

    def _mpc_update(self) -> None:
        """At an MPC sample: advance the driver model, solve, choose the acceleration."""
        if self._k > 0:
            self._x_sim = self._AoT @ self._x_sim + self._BoT * self._a
        res = self.solve_qp()
        a_lo, a_hi = self._accel_limits_now()
        if res["accepted"]:
            self._plan = res["x"]
            self._plan_pos = 0
            self._plan_s, self._plan_v, self._plan_y = res["s"], res["v"], res["y"]
            self.last_solution = res["x"]
            a = float(res["x"][0])
            self.fallback_active = False
        else:
            self.solver_failures += 1
            self.failure_counts[res["status"]] = self.failure_counts.get(res["status"], 0) + 1
            self.fallback_active = True
            self._plan_y = None
            shifted = self._shifted_plan_if_feasible(res)
            if shifted is not None:
                # the previous plan shifted, checked against *this* problem's constraints
                # (it was proved feasible for the previous state only)
                self._plan, self._plan_pos = shifted, 0
                qp = self._qp()
                self._plan_s = res["free_s"] + qp.gam_s @ shifted
                self._plan_v = res["free_v"] + qp.gam_v @ shifted
                a = float(shifted[0])
                self.last_fallback = "shifted plan"
            else:
                # brake to rest within one sample, within the leg acceleration limits
                self._plan = None
                self._plan_s = self._plan_v = None
                a = -self._v / self._T
                self.last_fallback = "brake"
            self.fallback_counts[self.last_fallback] += 1
        self._a = self._limit_sample_acceleration(a, a_lo, a_hi)

    def _shifted_plan_if_feasible(self, res: dict[str, Any]) -> FloatArray | None:
        """The last accepted plan shifted by one sample if it satisfies every constraint
        of the failed problem ``res`` (current state and bounds) to
        :data:`INACCURATE_ACCEPT_TOL`; None otherwise or without a plan.

        The input freed at the end of the control horizon is padded with zero (coast) or,
        if that fails, with the input that brings the predicted velocity to rest over its
        sample (within its bounds): the one extra sample of the horizon is often what
        breaks the stroke rows when the plan ends moving.
        """
        if self._plan is None or self._plan_pos + 1 >= self._plan.size:
            return None
        a_mat, lower, upper = res["A"], res["l"], res["u"]
        if np.any(lower > upper):
            return None
        hu = a_mat.shape[1]
        x = np.zeros(hu)
        rest = self._plan[self._plan_pos + 1 :]
        m = min(hu, rest.size)
        x[:m] = rest[:m]
        if _max_violation(a_mat @ x, lower, upper) <= INACCURATE_ACCEPT_TOL:
            return x
        if m < hu:
            qp = self._qp()
            # velocity at sample hu - 1 (row of the v block: hu + k - 1 for sample k)
            v_before = float(res["free_v"][hu - 2] + qp.gam_v[hu - 2] @ x) if hu >= 2 else self._v
            x[hu - 1] = min(upper[hu - 1], max(lower[hu - 1], -v_before / self._T))
            if _max_violation(a_mat @ x, lower, upper) <= INACCURATE_ACCEPT_TOL:
                return x
        return None

    # ------------------------------------------------------------------ stepping
    def _advance(self, fx: float) -> tuple[float, float, float]:
        self._x_car = self._Aoc @ self._x_car + self._Boc * (self.params.reference_gain * fx)
        if self._k % self.n_substeps == 0:
            self._mpc_update()
        s, v, a = self._s, self._v, self._a
        dt = self.dt
        self._s = s + v * dt + 0.5 * a * dt * dt
        self._v = v + a * dt
        self._k += 1
        return s, v, a

    def step(
        self, specific_force: NDArray[np.float64], angular_velocity: NDArray[np.float64]
    ) -> PlatformDemand:
        """Advance one loop sample and return the platform demand for it.

        Parameters
        ----------
        specific_force : numpy.ndarray of shape (3,)
            Car specific force at the driver's head, vehicle axes [m/s^2]; only ``f_x`` is
            used.
        angular_velocity : numpy.ndarray of shape (3,)
            Car body angular velocity [rad/s]; unused (rotations held, see module notes).

        Returns
        -------
        PlatformDemand
            Pose [m, rad], rate and acceleration at this sample: surge from the MPC (the
            acceleration applied over ``[t_k, t_k + dt)``, exactly integrated), the other
            coordinates at ``initial_pose`` with zero rates.
        """
        f = np.asarray(specific_force, dtype=float)
        w = np.asarray(angular_velocity, dtype=float)
        if f.shape != (3,) or w.shape != (3,):
            raise ValueError(
                f"specific_force, angular_velocity: got shapes {f.shape}, {w.shape}, "
                "expected (3,) and (3,)"
            )
        s, v, a = self._advance(float(f[0]))
        demand = PlatformDemand(pose=self.initial_pose.copy())
        demand.pose[0] = s
        demand.velocity[0] = v
        demand.acceleration[0] = a
        return demand

    def perceived_error(self, specific_force: ArrayLike, acceleration: ArrayLike) -> FloatArray:
        """Perceived surge error of a run: otolith(platform) - otolith(gain * car) [m/s^2].

        Parameters
        ----------
        specific_force : array_like of shape (N, 3)
            Car specific force per loop sample [m/s^2].
        acceleration : array_like of shape (N, 6)
            Platform acceleration demands per loop sample (from :meth:`simulate`).

        Returns
        -------
        numpy.ndarray of shape (N,)
            Error per sample, both otoliths started at rest, stepped at ``dt``.
        """
        fx = np.asarray(specific_force, dtype=float)[:, 0] * self.params.reference_gain
        ax = np.asarray(acceleration, dtype=float)[:, 0]
        n = fx.size
        xa = np.zeros(self._n_oto)
        xb = np.zeros(self._n_oto)
        err = np.empty(n)
        for k in range(n):
            xa = self._Aoc @ xa + self._Boc * ax[k]
            xb = self._Aoc @ xb + self._Boc * fx[k]
            err[k] = self._Cp_oto @ (xa - xb)
        return err
