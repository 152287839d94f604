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
from numpy.typing import NDArray

from .algorithms.base import CueingAlgorithm, Phase, PlatformDemand
from .fileio import atomic_write
from .hexapod import Hexapod, default_hexapod
from .vehicle import VehicleMotion, resample
from .vestibular import REID_NAHON_1985, VestibularParameters, otolith_ss, perceived

__all__ = [
    "COSTS",
    "END_CONDITIONS",
    "FILE_FORMAT",
    "FILE_VERSION",
    "SUCCESS_STATUSES",
    "NOCFileError",
    "NOCParameters",
    "NOCReplay",
    "NOCResult",
    "NOCSolverError",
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
#: ``format`` entry of the metadata of a result file.
FILE_FORMAT = "cueing.noc-trajectory"
#: ``version`` entry of the metadata of a result file (incremented on incompatible changes).
FILE_VERSION = 1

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

    def __post_init__(self) -> None:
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
        ):
            positive(name, unit)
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
        if not isinstance(self.verbose, bool):
            raise ValueError(f"NOCParameters.verbose: got {self.verbose!r}, expected a bool")

    def as_dict(self) -> dict[str, Any]:
        """Fields as a JSON-serialisable dict (``-inf`` release time as ``None``)."""
        d = dataclasses.asdict(self)
        if not math.isfinite(d["release_time"]):
            d["release_time"] = None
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
        Platform pose ``[surge, sway, heave, roll, pitch, yaw]`` [m, rad]; surge filled
        (starting at the prepositioned front position), the others zero.
    velocity : ndarray, shape (N, 6)
        Pose rate [m/s, rad/s].
    acceleration : ndarray, shape (N, 6)
        Pose acceleration [m/s^2, rad/s^2].
    perceived_reference : ndarray, shape (N,)
        ``a_hat_ref``, the car driver's perceived surge specific force [m/s^2].
    perceived_achieved : ndarray, shape (N,)
        ``a_hat_sim``, the simulator driver's perceived surge specific force [m/s^2].
    sample_time : float
        Solve grid step ``T`` [s].
    cost : float
        Value of the selected cost (eq. 12 or eq. 17) [(m/s^2)^2 s].
    tracking_cost : float
        Value of eq. (12), ``int (a_hat_ref - a_hat_sim)^2 dt`` (trapezoid) [(m/s^2)^2 s].
    status : str
        IPOPT return status.
    iterations : int
        IPOPT iterations.
    solve_time : float
        Wall time of the whole :func:`solve_noc` call (problem build + IPOPT) [s].
    parameters : dict
        The :class:`NOCParameters` used, as a dict.
    metadata : dict
        Further JSON-serialisable information (start/end positions [m], otolith
        parameters, hexapod limits, IPOPT wall time [s]).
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

    def __post_init__(self) -> None:
        _validate_arrays(
            {name: getattr(self, name) for name in _ARRAY_FIELDS},
            self.sample_time,
            lambda fld, problem: ValueError(f"NOCResult.{fld}: {problem}"),
        )
        for name in _ARRAY_FIELDS:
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
        if meta.get("version") != FILE_VERSION:
            raise err(
                "version",
                f"got {meta.get('version')!r}, expected {FILE_VERSION} "
                "(file written by an incompatible version)",
            )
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
        kwargs: dict[str, Any] = {**arrays, **scalars}
        return cls(
            **kwargs,
            parameters=dict(meta.get("parameters", {})),
            metadata=dict(meta.get("metadata", {})),
        )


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
def _discrete_model(
    vestibular: VestibularParameters, T: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Exact ZOH model ``x+ = Ad x + Bd u``, ``a_hat = C x`` for ``x = [z1, z2, v, s]``.

    Returns (Ad (4, 4), Bd (4,), C (4,)). Raises ``ValueError`` for a 1-state otolith.
    """
    oto = otolith_ss(vestibular.otolith_x)
    Ao, Bo, Co, Do = (np.asarray(m, dtype=np.float64) for m in (oto.A, oto.B, oto.C, oto.D))
    if Ao.shape != (2, 2) or abs(float(Do.ravel()[0])) > 0.0:
        raise ValueError(
            "vestibular.otolith_x: expected a 2-state strictly proper otolith "
            "model (tau_lead distinct from the lags)"
        )
    A = np.zeros((4, 4))
    B = np.zeros(4)
    A[:2, :2] = Ao
    B[:2] = Bo[:, 0]
    B[2] = 1.0  # v_dot = u
    A[3, 2] = 1.0  # s_dot = v
    M = np.zeros((5, 5))
    M[:4, :4] = A
    M[:4, 4] = B
    E = scipy.linalg.expm(M * T)
    C = np.zeros(4)
    C[:2] = Co[0]
    return E[:4, :4], E[:4, 4].copy(), C


def _distinct_surge_legs(hexapod: Hexapod) -> list[int]:
    """Legs whose kinematics differ under a surge-only motion (one per mirror pair).

    For ``q = [s, 0, 0, 0, 0, 0]`` leg ``i`` is ``L_i = s e_x + c_i`` with ``c_i`` its neutral
    leg vector, so ``l_i`` (and its derivatives) depend only on ``(c_ix, |c_i|^2 - c_ix^2)``;
    legs with equal pairs give identical constraints (the mirror pairs of a symmetric
    layout), and only the first of each is kept.
    """
    c = hexapod.leg_vectors(np.zeros(6))
    keys: list[tuple[float, float]] = []
    keep: list[int] = []
    scale = float(np.max(np.abs(c)))
    for i in range(6):
        key = (float(c[i, 0]), float(c[i, 1] ** 2 + c[i, 2] ** 2))
        if not any(
            abs(key[0] - k0) <= 1e-12 * scale and abs(key[1] - k1) <= 1e-12 * scale**2
            for k0, k1 in keys
        ):
            keys.append(key)
            keep.append(i)
    return keep


def _leg_functions(hexapod: Hexapod, legs: list[int]) -> Any:
    """CasADi function ``(s, v, a) -> (l, l_dot, l_ddot)`` of the legs `legs`, surge only.

    Built on the full 6-DOF pose so that other axes can be added later: ``l(q)`` from
    :meth:`Hexapod.leg_lengths_symbolic`, ``l_dot = jtimes(l, q, q_dot) = J q_dot``,
    ``l_ddot = jtimes(l_dot, q, q_dot) + jtimes(l_dot, q_dot, q_ddot) = J_dot q_dot + J q_ddot``.
    """
    import casadi as ca

    q = ca.SX.sym("q", 6)
    qd = ca.SX.sym("qd", 6)
    qdd = ca.SX.sym("qdd", 6)
    length = hexapod.leg_lengths_symbolic(q)
    rate = ca.jtimes(length, q, qd)
    acc = ca.jtimes(rate, q, qd) + ca.jtimes(rate, qd, qdd)
    s, v, a = ca.SX.sym("s"), ca.SX.sym("v"), ca.SX.sym("a")
    zeros = ca.SX.zeros(5)
    sub = ca.Function("legs6", [q, qd, qdd], [length[legs], rate[legs], acc[legs]])
    out = sub(ca.vertcat(s, zeros), ca.vertcat(v, zeros), ca.vertcat(a, zeros))
    return ca.Function(
        "legs_surge", [s, v, a], list(out), ["s", "v", "a"], ["l", "l_dot", "l_ddot"]
    )


def _stage_function(legs: Any, Ad: FloatArray, Bd: FloatArray) -> Any:
    """Per-interval constraints ``(x_k, u_k, x_k+1) -> [defect; l; l_dot; l_ddot-; l_ddot+]``.

    ``defect = x_k+1 - Ad x_k - Bd u_k`` (4), then at node ``k`` the leg lengths and rates,
    and the leg accelerations at both ends of the interval with the interval's ``u_k``.
    """
    import casadi as ca

    xk = ca.SX.sym("xk", 4)
    uk = ca.SX.sym("uk")
    xn = ca.SX.sym("xn", 4)
    length, rate, _ = legs(xk[3], xk[2], 0.0)
    _, _, acc_left = legs(xk[3], xk[2], uk)
    _, _, acc_right = legs(xn[3], xn[2], uk)
    defect = xn - (ca.mtimes(ca.DM(Ad), xk) + ca.DM(Bd) * uk)
    return ca.Function(
        "stage", [xk, uk, xn], [ca.vertcat(defect, length, rate, acc_left, acc_right)]
    )


def _trapezoid_weights(n: int) -> FloatArray:
    w = np.ones(n)
    w[0] = w[-1] = 0.5
    return w


def _bound(x: float) -> float:
    return float(x) if math.isfinite(x) else math.inf


class _ProgressBar:
    """tqdm bar over IPOPT iterations, driven by a CasADi iteration callback."""

    def __init__(self, nx: int, ng: int, total: int) -> None:
        import casadi as ca
        from tqdm import tqdm

        self.bar = tqdm(total=total, desc="NOC (IPOPT)", unit="it", leave=True)

        class _Callback(ca.Callback):
            def __init__(self, owner: _ProgressBar) -> None:
                ca.Callback.__init__(self)
                self.owner = owner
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
                self.owner.bar.update(1)
                self.owner.bar.set_postfix(objective=f"{float(arg[1]):.6g}", refresh=False)
                return [ca.DM(0)]

        self.callback = _Callback(self)

    def close(self, status: str) -> None:
        self.bar.set_postfix_str(status)
        self.bar.close()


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
    """Solve the NOC surge cueing problem (eq. 12-16, or eq. 17-18) over a whole manoeuvre.

    Parameters
    ----------
    motion : VehicleMotion
        Car motion; it is linearly resampled onto the grid ``t = k T`` (``T =
        params.sample_time``) within its time span (:func:`cueing.vehicle.resample`).
    hexapod : Hexapod, optional
        Platform; default :func:`cueing.hexapod.default_hexapod`.
    params : NOCParameters, optional
        Problem and solver settings.
    progress : bool, optional
        Show a tqdm progress bar over IPOPT iterations (on stderr).
    vestibular : VestibularParameters, optional
        Vestibular model of both drivers; its surge otolith is used. Default
        :data:`cueing.vestibular.REID_NAHON_1985`.
    initial_guess : NOCResult, optional
        Primal warm start: a previous result on the same time grid (e.g. of a neighbouring
        parameter set). Default: a cosine transfer from the start to the end position.

    Returns
    -------
    NOCResult
        The trajectory on the solve grid, perceived signals, cost and IPOPT statistics.

    Raises
    ------
    NOCSolverError
        If IPOPT does not return a success status (:data:`SUCCESS_STATUSES`; e.g. the
        iteration limit, an infeasible problem), or the re-integrated trajectory violates
        a leg limit by more than ``params.constraint_tolerance``.
    ValueError
        On invalid inputs, or a start/end position that is not inside the stroke.

    Notes
    -----
    IPOPT options: ``tol = params.tolerance``, ``constr_viol_tol`` and
    ``acceptable_constr_viol_tol = params.constraint_tolerance``, ``max_iter``,
    ``linear_solver = mumps``, exact Hessian, ``print_level`` 0 (5 if ``params.verbose``).
    The primal start is a cosine transfer from the start to the end position over the
    manoeuvre (feasible for the default platform), which satisfies the dynamics exactly;
    the objective is divided by ``int a_hat_ref^2 dt`` for conditioning (the reported costs
    are unscaled).
    """
    import casadi as ca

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

    # Reference perception (car driver), surge channel.
    f_hat, _ = perceived(t, m.specific_force, m.angular_velocity, vestibular)
    ref = np.ascontiguousarray(params.reference_gain * f_hat[:, 0])

    # Boundary positions.
    lim = hexa.limits
    front = params.preposition_fraction * hexa.single_axis_excursion(_SURGE, +1)
    rear = params.preposition_fraction * hexa.single_axis_excursion(_SURGE, -1)
    for name, pos in (("start", front), ("end", rear)):
        lengths = hexa.leg_lengths(np.array([pos, 0, 0, 0, 0, 0]))
        if np.any(lengths <= lim.min_length) or np.any(lengths >= lim.max_length):
            raise ValueError(f"{name} surge position {pos!r} m is outside the stroke")

    Ad, Bd, Cv = _discrete_model(vestibular, T)
    leg_ids = _distinct_surge_legs(hexa)
    nl = len(leg_ids)
    legs = _leg_functions(hexa, leg_ids)
    stage = _stage_function(legs, Ad, Bd)

    # Decision variables w = [vec(X); U]: states X (4 x N), controls U (1 x N-1). The outer
    # graph is MX with a single mapped SX stage function, so that the derivatives CasADi
    # builds for IPOPT are those of one stage (building the whole NLP in SX takes ~10 s).
    nx = 4 * N + (N - 1)
    w = ca.MX.sym("w", nx)
    X = ca.reshape(w[: 4 * N], 4, N)
    U = ca.reshape(w[4 * N :], 1, N - 1)
    G = stage.map(N - 1)(X[:, :-1], U, X[:, 1:])
    l_end, ld_end, _ = legs(X[3, N - 1], X[2, N - 1], 0.0)
    g = ca.vertcat(ca.vec(G), l_end, ld_end)
    vmax, amax = _bound(lim.max_velocity), _bound(lim.max_acceleration)
    stage_lb = np.concatenate(
        [np.zeros(4), np.full(nl, lim.min_length), np.full(nl, -vmax), np.full(2 * nl, -amax)]
    )
    stage_ub = np.concatenate(
        [np.zeros(4), np.full(nl, lim.max_length), np.full(nl, vmax), np.full(2 * nl, amax)]
    )
    end_lb = np.concatenate([np.full(nl, lim.min_length), np.full(nl, -vmax)])
    end_ub = np.concatenate([np.full(nl, lim.max_length), np.full(nl, vmax)])
    lbg = np.concatenate([np.tile(stage_lb, N - 1), end_lb])
    ubg = np.concatenate([np.tile(stage_ub, N - 1), end_ub])

    # Cost.
    a_hat = ca.mtimes(ca.DM(Cv).T, X)  # 1 x N
    err = ca.DM(ref).T - a_hat
    trap = ca.DM(_trapezoid_weights(N)).T
    if params.cost == "tracking":
        node_w = trap
        ctrl_w = None
    else:
        wk = switch_weight(t, params.switch_time, params.switch_sharpness)
        node_w = ca.DM(params.error_weight * _trapezoid_weights(N) * wk).T
        mid = t[:-1] + 0.5 * T
        ctrl_w = ca.DM(1.0 - switch_weight(mid, params.switch_time, params.switch_sharpness)).T
    J = T * ca.sum2(node_w * err**2)
    if ctrl_w is not None:
        J = J + T * ca.sum2(ctrl_w * U**2)
    ref_energy = float(T * np.sum(_trapezoid_weights(N) * ref**2))
    scale = 1.0 / ref_energy if ref_energy > 1e-12 else 1.0

    # Variable bounds: boundary conditions.
    lbx = np.full(nx, -np.inf)
    ubx = np.full(nx, np.inf)

    def fix(state: int, node: int, value: float) -> None:
        lbx[4 * node + state] = ubx[4 * node + state] = value

    for i, val in enumerate((0.0, 0.0, 0.0, front)):  # otolith at rest, v = 0, s = front
        fix(i, 0, val)
    end_pos = rear
    if params.end_condition in ("rear_at_rest", "at_rest"):
        fix(2, N - 1, 0.0)
    if params.end_condition == "rear_at_rest":
        fix(3, N - 1, rear)
    else:
        end_pos = front

    # Controls held at zero before the release time.
    held = t[1:] <= params.release_time + 1e-9 * T
    lbx[4 * N :][held] = 0.0
    ubx[4 * N :][held] = 0.0

    # Primal start: cosine transfer front -> end position after the release (integrated
    # exactly), or the given initial guess.
    if initial_guess is not None:
        if initial_guess.time.shape != t.shape or np.max(np.abs(initial_guess.time - t)) > 1e-9:
            raise ValueError("initial_guess: its time grid differs from the solve grid")
        u0 = np.array(initial_guess.acceleration[:-1, _SURGE])
    else:
        t_go = float(t[np.argmin(held)]) if not held.all() else float(t[-1])
        t_go = max(t_go, float(t[0]))
        dur = max(float(t[-1]) - t_go, T)
        mid_t = np.clip((t[:-1] + 0.5 * T - t_go) / dur, 0.0, 1.0)
        u0 = (end_pos - front) * 0.5 * (math.pi / dur) ** 2 * np.cos(math.pi * mid_t)
        u0[held] = 0.0
    x0 = np.zeros((4, N))
    x0[3, 0] = front
    for k in range(N - 1):
        x0[:, k + 1] = Ad @ x0[:, k] + Bd * u0[k]
    w0 = np.concatenate([x0.T.ravel(), u0])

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
    bar = _ProgressBar(nx, int(g.numel()), params.max_iter) if progress else None
    if bar is not None:
        opts["iteration_callback"] = bar.callback
    solver = ca.nlpsol("noc", "ipopt", {"x": w, "f": scale * J, "g": g}, opts)
    ipopt0 = _time.perf_counter()
    try:
        sol = solver(x0=w0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    finally:
        ipopt_time = _time.perf_counter() - ipopt0
        stats = solver.stats()
        status = str(stats.get("return_status", "unknown"))
        iterations = int(stats.get("iter_count", -1))
        if bar is not None:
            bar.close(status)
    if status not in SUCCESS_STATUSES or not bool(stats.get("success", False)):
        raise NOCSolverError(status, iterations, "no trajectory is returned")

    # Re-integrate exactly from the solved control (consistency to rounding).
    u = np.asarray(sol["x"][4 * N :], dtype=np.float64).ravel()
    xs = np.zeros((4, N))
    xs[3, 0] = front
    for k in range(N - 1):
        xs[:, k + 1] = Ad @ xs[:, k] + Bd * u[k]
    pose = np.zeros((N, 6))
    vel = np.zeros((N, 6))
    acc = np.zeros((N, 6))
    pose[:, _SURGE] = xs[3]
    vel[:, _SURGE] = xs[2]
    acc[:-1, _SURGE] = u
    achieved = Cv @ xs
    if params.end_condition == "free":
        acc[-1, _SURGE] = 0.0  # after the end: held (see NOCReplay)

    _check_limits(hexa, pose, vel, acc, params.constraint_tolerance, status, iterations)

    trap_np = _trapezoid_weights(N)
    tracking_cost = float(T * np.sum(trap_np * (ref - achieved) ** 2))
    if params.cost == "tracking":
        cost = tracking_cost
    else:
        wk = switch_weight(t, params.switch_time, params.switch_sharpness)
        wm = switch_weight(t[:-1] + 0.5 * T, params.switch_time, params.switch_sharpness)
        cost = float(
            T
            * (
                np.sum(params.error_weight * trap_np * wk * (ref - achieved) ** 2)
                + np.sum((1.0 - wm) * u**2)
            )
        )
    o = vestibular.otolith_x
    metadata = {
        "start_surge": front,
        "end_surge": rear if params.end_condition == "rear_at_rest" else None,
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
        },
        "ipopt_time": ipopt_time,
        "objective_scale": scale,
        "n_variables": nx,
        "n_constraints": int(g.numel()),
    }
    return NOCResult(
        time=t,
        pose=pose,
        velocity=vel,
        acceleration=acc,
        perceived_reference=ref,
        perceived_achieved=achieved,
        sample_time=T,
        cost=cost,
        tracking_cost=tracking_cost,
        status=status,
        iterations=iterations,
        solve_time=_time.perf_counter() - wall0,
        parameters=params.as_dict(),
        metadata=metadata,
    )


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
) -> None:
    """Re-check every leg limit with the numpy kinematics; raise NOCSolverError if violated.

    Leg accelerations are checked with both one-sided limits of the piecewise-constant
    acceleration at each node (``a[k-1]`` and ``a[k]``).
    """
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
    if bad:
        detail = ", ".join(f"{k} by {v:.3g}" for k, v in bad.items())
        raise NOCSolverError(
            "Limit_Check_Failed",
            iterations,
            f"IPOPT reported {status!r} but the trajectory exceeds {detail} (tolerance {tol:.3g})",
        )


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
