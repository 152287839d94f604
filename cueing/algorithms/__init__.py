"""Cueing algorithms: one module per method, one shared interface (:mod:`.base`), and the
registry that the cueing FMU and the CLI select them from by name.

Each registered algorithm has a frozen parameter dataclass whose scalar fields are its
tuning; :func:`parameter_table` lists them with their SI units (from the standard field
names: ``*_gain``, ``*_zeta`` [-], ``*_omega*`` [rad/s], ``*_order`` [-], ...), which is how
the cueing FMU exposes them as parameters ``<algorithm>.<field>``.

Registered: ``classical`` (washout filters), ``lqg`` (:mod:`.lqg`), ``mpc`` (:mod:`.mpc`,
which needs the platform: :func:`make_algorithm` takes a ``hexapod``) and ``noc``, the
replay of a precomputed numerical-optimal-control trajectory (:class:`cueing.noc.NOCReplay`,
one string parameter ``trajectory_file``; imported lazily because :mod:`cueing.noc` itself
imports :mod:`.base`).

Units of the weights. The LQG cost (eq. 1) and the MPC cost (eq. 2) are sums of squared
accelerations [(m/s^2)^2] (times s for the LQG integral), so a weight on a squared
acceleration or perceived-force error is [1], on a squared velocity [1/s2], on a squared
displacement [1/s4] and on a squared displacement integral [1/s6]. Rules match either the
suffix (``surge_velocity_weight``) or the whole name (``velocity_weight``).
"""

from __future__ import annotations

import dataclasses
import inspect
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from numpy.typing import ArrayLike

from .base import CueingAlgorithm, Phase, PlatformDemand
from .classical import ClassicalWashout, ClassicalWashoutParameters
from .lqg import LQGCueing, LQGParameters
from .mpc import MPCCueing, MPCParameters

if TYPE_CHECKING:
    from ..hexapod import Hexapod

__all__ = [
    "ALGORITHMS",
    "CueingAlgorithm",
    "NOCReplayParameters",
    "ParameterInfo",
    "Phase",
    "PlatformDemand",
    "make_algorithm",
    "parameter_table",
]


@dataclass(frozen=True)
class NOCReplayParameters:
    """Parameters of the ``noc`` algorithm: replay of a precomputed NOC trajectory.

    The trajectory is solved offline for the manoeuvre being run (``cueing noc``,
    :func:`cueing.noc.solve_noc`) and replayed in sync from the first sample; the cue is
    non-causal (see :class:`cueing.noc.NOCReplay`). The start pose is the trajectory's own
    (its prepositioned start), not ``initial_pose``.

    Attributes
    ----------
    trajectory_file : str
        Absolute path of the trajectory file written by ``cueing noc`` /
        :meth:`cueing.noc.NOCResult.save`.
    """

    trajectory_file: str = ""


class _NOCReplayEntry(CueingAlgorithm):
    """Registry placeholder for :class:`cueing.noc.NOCReplay` (imported on use)."""

    name = "noc"

    def reset(self) -> None:  # pragma: no cover - never instantiated
        raise NotImplementedError

    def step(self, specific_force: Any, angular_velocity: Any) -> PlatformDemand:
        raise NotImplementedError


#: name -> (algorithm class, parameter dataclass). ``noc`` maps to a placeholder class:
#: :func:`make_algorithm` builds a :class:`cueing.noc.NOCReplay`.
ALGORITHMS: dict[str, tuple[type[CueingAlgorithm], type[Any]]] = {
    "classical": (ClassicalWashout, ClassicalWashoutParameters),
    "lqg": (LQGCueing, LQGParameters),
    "mpc": (MPCCueing, MPCParameters),
    "noc": (_NOCReplayEntry, NOCReplayParameters),
}

# Order matters: the first matching rule wins (longer suffixes first).
_UNIT_BY_SUFFIX: tuple[tuple[str, str], ...] = (
    ("_acceleration_weight", "1"),
    ("_error_weight", "1"),
    ("_velocity_weight", "1/s2"),
    ("_displacement_integral_weight", "1/s6"),
    ("_displacement_weight", "1/s4"),
    ("_weight", "1"),
    ("_position_gain", "1/s2"),
    ("_velocity_gain", "1/s"),
    ("_lambda", "1"),
    ("_beta", "1"),
    ("_strategy", ""),
    ("_time", "s"),
    ("_fraction", "1"),
    ("_margin", "m"),
    ("_tolerance", "1"),
    ("_file", ""),
    ("_solver", ""),
    ("_cost", ""),
    ("_freedoms", ""),
    ("_preview", ""),
    ("_car", ""),
    ("_gain", "1"),
    ("_zeta", "1"),
    ("_order", "1"),
    ("_omega_n", "rad/s"),
    ("_omega_b", "rad/s"),
    ("_omega", "rad/s"),
    ("_rate_limit", "rad/s"),
    ("_angle_limit", "rad"),
    ("_acceleration_limit", "rad/s2"),
)


@dataclass(frozen=True)
class ParameterInfo:
    """One tuning parameter of an algorithm."""

    name: str
    type: type
    default: Any
    unit: str
    description: str = ""


def _attribute_docs(cls: type) -> dict[str, str]:
    """First sentence of each entry of a numpydoc ``Attributes`` section, by name."""
    doc = inspect.getdoc(cls) or ""
    m = re.search(r"^Attributes\n-+\n(.*?)(?:\n\S[^\n]*\n-+\n|\Z)", doc, re.S | re.M)
    out: dict[str, str] = {}
    if not m:
        return out
    for names, body in re.findall(r"^(\w[\w, ]*) : [^\n]*\n((?:[ ]+[^\n]*\n?)*)", m.group(1), re.M):
        text = " ".join(body.split())
        first = re.split(r"(?<=[^.]\.)\s|;\s", text, maxsplit=1)[0].rstrip(".")
        for name in names.split(","):
            out[name.strip()] = first
    return out


def _unit(field_name: str, kind: type) -> str:
    """SI unit of a parameter from its name (``""`` for a string, which has none)."""
    if kind is bool:
        return "1"
    if kind is int and field_name.startswith("n_"):
        return "1"  # a count
    for suffix, unit in _UNIT_BY_SUFFIX:
        if field_name.endswith(suffix) or field_name == suffix[1:]:
            if (unit == "") != (kind is str):
                break
            return unit
    raise KeyError(f"no unit rule for parameter {field_name!r}: name it by the conventions")


def parameter_table(algorithm: str) -> list[ParameterInfo]:
    """The tuning parameters of a registered algorithm, with defaults and SI units."""
    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm: got {algorithm!r}, expected one of {sorted(ALGORITHMS)}")
    _, params_cls = ALGORITHMS[algorithm]
    defaults = params_cls()
    docs = _attribute_docs(params_cls)
    out = []
    for f in dataclasses.fields(params_cls):
        if not f.init:
            continue
        value = getattr(defaults, f.name)
        kind = type(value)
        out.append(ParameterInfo(f.name, kind, value, _unit(f.name, kind), docs.get(f.name, "")))
    return out


def make_algorithm(
    algorithm: str,
    dt: float,
    parameters: dict[str, Any] | None = None,
    initial_pose: ArrayLike | None = None,
    hexapod: Hexapod | None = None,
) -> CueingAlgorithm:
    """Build a registered algorithm from its name and a flat dict of its parameters.

    ``hexapod`` is the platform whose actuator limits constrain the ``mpc`` plan (the
    default hexapod if omitted); the other algorithms do not use it. ``noc`` ignores
    ``initial_pose`` (the trajectory starts at its own prepositioned pose).

    Raises ``ValueError`` naming the parameter for an unknown name or a bad value (for
    ``noc``: a missing, unreadable or invalid trajectory file, named in the message).
    """
    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm: got {algorithm!r}, expected one of {sorted(ALGORITHMS)}")
    cls, params_cls = ALGORITHMS[algorithm]
    known = {p.name for p in parameter_table(algorithm)}
    for key in parameters or {}:
        if key not in known:
            raise ValueError(
                f"{algorithm}.{key}: unknown parameter, expected one of {sorted(known)}"
            )
    params = params_cls(**(parameters or {}))
    if algorithm == "noc":
        return _make_noc_replay(params, dt)
    if algorithm == "mpc":
        return MPCCueing(dt, params, initial_pose=initial_pose, hexapod=hexapod)
    algo: CueingAlgorithm = cls(dt, params, initial_pose=initial_pose)  # type: ignore[call-arg]
    return algo


def _make_noc_replay(params: NOCReplayParameters, dt: float) -> CueingAlgorithm:
    from ..noc import NOCReplay

    path = params.trajectory_file
    if not isinstance(path, str) or not path:
        raise ValueError(f"trajectory_file: got {path!r}, expected the path of a NOC trajectory")
    try:
        return NOCReplay(path, dt)
    except FileNotFoundError:
        raise ValueError(f"trajectory_file: file {path!r} not found") from None
    except OSError as exc:
        raise ValueError(f"trajectory_file: cannot read {path!r}: {exc}") from None
    except ValueError as exc:  # NOCFileError names the file and the field
        raise ValueError(f"trajectory_file: {exc}") from None
