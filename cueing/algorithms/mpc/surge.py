"""Model predictive motion cueing: parameters, solver statuses and the shared base.

The MPC cueing algorithm of Salisbury & Limebeer, "An algorithm for false cue reduction and
prepositioning", section 3.2 (eq. 2-9) and 4.3, after Dagdelen et al. (2009), Baseggio et
al. (2011) and Garrett & Best (2013, "Model predictive driving simulator motion cueing
algorithm with actuator-based constraints", Vehicle System Dynamics 51(8)), has one
formulation for one and for six degrees of freedom: :class:`~.coupled.MPCCueing`
(:mod:`.coupled`: the six perceived channels with the gravity tilt, per-leg rows through
the full leg Jacobian, the tilt-rate limit). The paper's surge problem is that formulation
with ``freedoms = "surge"`` (the default): sway, heave, roll, pitch and yaw held at
``initial_pose``; what the formulation does then is in the :mod:`.coupled` notes
("Surge alone"). This module holds what does not depend on the formulation:
:class:`MPCParameters`, the solver statuses, :func:`prepositioned_pose`,
:func:`parse_freedoms` and :class:`MPCBase` (constructor checks, horizon switching, the
perceived surge error).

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

            J = sum_{j=0..Hu-1} [ |u_j|^2 + |u_j - u_{j-1}|^2 ]

        subject to the same constraints (``u_{-1}`` the acceleration applied at the
        switch, so the change term also smooths the transfer). The platform coasts at its
        velocity limit and is slowed only as much as the stroke ahead needs.

    Why both. With the constant reference of eq. (5) the car's braking cue is held over
    the whole horizon, so a perception cost keeps asking for deceleration the platform
    cannot sustain; a long miscue horizon then stops the platform early, mid-stroke (the
    effect the paper notes: "if the prediction horizon is too long during the miscue phase
    then the platform will not fully utilise the workspace"), and shorter miscue horizons
    give larger miscues. With ``"acceleration"`` the platform, switched at the velocity
    limit, slows over the stroke left and stops near its rear end with a peak slowing
    demand a small multiple of the kinematic bound ``v^2 / (2 d)`` at the switch (surge,
    default braking from the front, onset 0.4 s / miscue 1.0 s horizons: measured and
    asserted in ``tests/test_phases.py``; in the FMU comparison, ``cueing.compare``). The
    paper considered and set aside this reformulation ("at first it seems sensible to make
    adjustments to the MPC cost function to minimise only acceleration"); here it is the
    option that uses the workspace.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

from ...hexapod import Hexapod, default_hexapod
from ...lap import car_from_spec
from ...perception import freedom_indices
from ...vestibular import REID_NAHON_1985, TILT_RATE_THRESHOLD, otolith_ss
from ..base import CueingAlgorithm, Phase, initial_pose_array

__all__ = [
    "DAQP_STATUS",
    "INACCURATE_ACCEPT_TOL",
    "MISCUE_COSTS",
    "PREVIEWS",
    "SOLVERS",
    "MPCBase",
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


#: Largest prediction horizon [MPC samples] of either phase: far beyond a real-time QP
#: (the default is 30), and a bound a saved state's horizons are checked against before
#: anything is built from them (:meth:`cueing.algorithms.mpc.MPCCueing.check_restored`).
MAX_HORIZON = 1000


@dataclass(frozen=True)
class MPCParameters:
    """Parameters of the MPC cueing algorithm, validated on construction.

    Defaults, on the default braking manoeuvre (:func:`cueing.vehicle.braking_manoeuvre`,
    300 -> 80 km/h, 4.5 g) with the default hexapod prepositioned at the front
    (:func:`prepositioned_pose`), horizon 1.2 s: with a preview, most of the rear surge
    excursion is used and a leg reaches its velocity limit (``tests/test_mpc.py``); with the
    constant hold of eq. 5 the platform stops mid-stroke (0.64 of the rear excursion, RMS
    perceived error 1.196 m/s^2: ``benchmarks/mpc_surge_formulation.py``). No leg limit is
    exceeded in either case (``tests/test_mpc.py``).

    Attributes
    ----------
    sample_time : float
        MPC sample time ``T`` [s], > 0; must be a multiple of the loop step ``dt``.
    n_prediction : int
        Prediction horizon ``Hp`` in MPC samples [-], 1 <= ``Hp`` <= 1000 (``MAX_HORIZON``)
        (horizon ``Hp * T`` seconds).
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
        QP solver, ``"daqp"`` (default: dual active set, exact) or ``"osqp"`` (ADMM,
        ``solver_tolerance``); see :mod:`cueing.algorithms.mpc.coupled`, "Solver"
        (``benchmarks/mpc_solve_time.py`` measures both).
    freedoms : str
        Pose freedoms the MPC plans, comma-separated names of ``surge, sway, heave, roll,
        pitch, yaw`` or ``"all"``; the others are held at ``initial_pose``. One formulation
        for every selection (:mod:`cueing.algorithms.mpc.coupled`: six perceived channels
        with the gravity tilt, per-leg rows through the full leg Jacobian, tilt-rate limit);
        ``"surge"`` (default) is the paper's problem. The fields marked "coupled problem"
        below matter when a channel other than surge is free.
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
    plan_change_margin : float
        Coupled problem: trust region of the plan's tail [m], >= 0 (0 switches it off): at
        the end of the control horizon ``Hu`` and of the prediction horizon ``Hp``, every
        leg's linearised length stays within this of its length at the linearisation
        trajectory (the last plan, shifted), so that the linearised stroke rows hold where
        the plan goes (module notes of :mod:`cueing.algorithms.mpc.coupled`,
        "Constraints"). Not used with one freedom (the paper's surge problem).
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
    plan_change_margin: float = 0.01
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
            if getattr(self, hp) > MAX_HORIZON:
                raise ValueError(
                    f"{hp}: got {getattr(self, hp)!r}, expected <= {MAX_HORIZON} MPC samples"
                )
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


class MPCBase(CueingAlgorithm):
    """What the MPC formulation (:class:`~.coupled.MPCCueing`) shares with nothing else:
    the constructor checks, horizon switching and the miscue phase, the perceived surge
    error. Not instantiated on its own."""

    name = "mpc"

    def _configure(
        self,
        dt: float,
        params: MPCParameters | None,
        initial_pose: ArrayLike | None,
        hexapod: Hexapod | None,
        solver: str | None,
        default: type[MPCParameters] | Any,
    ) -> None:
        """The constructor arguments, checked and stored: loop step, ``params``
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

    # ------------------------------------------------------------------ configuration
    def set_horizons(self, n_prediction: int, n_control: int) -> None:
        """Change the prediction and control horizons at run time (section 5.2).

        Takes effect at the next MPC sample. The condensed cost matrices of each horizon pair
        are built once and cached, so switching back and forth between horizon pairs costs
        nothing after the first use of each. The last plan is carried over (truncated or
        held) as linearisation trajectory.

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

    def _qp(self) -> Any:  # pragma: no cover - the formulation's
        raise NotImplementedError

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

    def perceived_error(self, specific_force: ArrayLike, acceleration: ArrayLike) -> FloatArray:
        """Perceived surge error of a surge-only run: otolith(platform) - otolith(gain * car)
        [m/s^2].

        With surge the only free freedom and no rotation in ``initial_pose`` the cab's
        ``f_x`` is the surge acceleration, so the error needs the accelerations alone. For
        other selections compare perceived motion with :func:`cueing.perception.
        cab_stimulus` and :func:`cueing.vestibular.perceived`.

        Parameters
        ----------
        specific_force : array_like of shape (N, 3)
            Car specific force per loop sample [m/s^2].
        acceleration : array_like of shape (N, 6)
            Platform acceleration demands per loop sample (from :meth:`simulate`).

        Returns
        -------
        numpy.ndarray of shape (N,)
            Error per sample, both otoliths started at rest, stepped at ``dt``
            (zero-order hold).

        Raises
        ------
        ValueError
            Naming ``freedoms`` (or ``initial_pose``) where the surge acceleration is not
            the perceived ``f_x``.
        """
        if parse_freedoms(self.params.freedoms) != (0,):
            raise ValueError(
                f"freedoms: got {self.params.freedoms!r}; perceived_error is the surge-only "
                "error (use cueing.perception.cab_stimulus and cueing.vestibular.perceived)"
            )
        if np.any(self.initial_pose[3:] != 0.0):
            raise ValueError(
                f"initial_pose: got {self.initial_pose.tolist()!r}; perceived_error needs "
                "zero rotation (the surge acceleration is then the cab f_x)"
            )
        oto = otolith_ss(REID_NAHON_1985.otolith_x)
        a, b = _zoh(np.asarray(oto.A), np.asarray(oto.B), self.dt)
        c = np.asarray(oto.C)[0]
        fx = np.asarray(specific_force, dtype=float)[:, 0] * self.params.reference_gain
        ax = np.asarray(acceleration, dtype=float)[:, 0]
        n = fx.size
        xa = np.zeros(a.shape[0])
        xb = np.zeros(a.shape[0])
        bv = b[:, 0]
        err = np.empty(n)
        for k in range(n):
            xa = a @ xa + bv * ax[k]
            xb = a @ xb + bv * fx[k]
            err[k] = c @ (xa - xb)
        return err
