"""The interface every cueing algorithm implements.

An algorithm is a discrete-time system sampled at ``dt`` [s]. Each call of
:meth:`CueingAlgorithm.step` takes the car's specific force [m/s^2] and angular velocity
[rad/s] at the driver's head (vehicle axes, ISO 8855) for the current sample and returns the
6-DOF platform demand for the same sample: pose ``[surge, sway, heave, roll, pitch, yaw]``
[m, rad] relative to the neutral point, and its first and second time derivatives.
The algorithm owns all of its state; :meth:`reset` returns it to the initial state, and
``copy.deepcopy`` of an algorithm is a complete snapshot of it (FMU state save/restore).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["CueingAlgorithm", "Phase", "PlatformDemand", "initial_pose_array"]


def _zeros6() -> NDArray[np.float64]:
    return np.zeros(6)


def initial_pose_array(initial_pose: ArrayLike | None) -> NDArray[np.float64]:
    """The validated initial (prepositioned) pose of an algorithm; ``None`` is neutral.

    Raises ``ValueError`` naming ``initial_pose`` unless it is 6 finite numbers
    ``[surge, sway, heave, roll, pitch, yaw]`` [m, rad].
    """
    if initial_pose is None:
        return np.zeros(6)
    pose0 = np.array(initial_pose, dtype=float)
    if pose0.shape != (6,) or not np.all(np.isfinite(pose0)):
        raise ValueError(
            f"initial_pose: got {initial_pose!r}, expected 6 finite numbers "
            "[surge, sway, heave, roll, pitch, yaw] in [m, rad]"
        )
    return pose0


class Phase(IntEnum):
    """Cueing phase of the miscue-reduction strategy (Salisbury & Limebeer section 5).

    ``ONSET``: the algorithm tracks the car's cue (the baseline behaviour). ``MISCUE``: the
    false-cue phase after the platform has spent its velocity, in which the algorithm brings
    the platform back to its prepositioning target with as small a false cue as it can.
    The value is the Cueing FMU's ``phase`` output.
    """

    ONSET = 0
    MISCUE = 1


@dataclass
class PlatformDemand:
    """6-DOF platform demand: pose [m, rad], pose rate [m/s, rad/s], pose acceleration."""

    pose: NDArray[np.float64] = field(default_factory=_zeros6)
    velocity: NDArray[np.float64] = field(default_factory=_zeros6)
    acceleration: NDArray[np.float64] = field(default_factory=_zeros6)


class CueingAlgorithm(ABC):
    """Base class: a causal, discrete-time cueing algorithm with sample time ``dt`` [s]."""

    #: Name used by the cueing FMU's ``algorithm`` parameter and in result files.
    name: str = ""

    def __init__(self, dt: float) -> None:
        if not (dt > 0.0 and np.isfinite(dt)):
            raise ValueError(f"dt: got {dt!r}, expected a finite sample time > 0 s")
        self.dt = float(dt)

    #: Phases :meth:`set_phase` accepts; an algorithm without a miscue strategy has only
    #: ``ONSET`` (its baseline behaviour).
    phases: tuple[Phase, ...] = (Phase.ONSET,)

    @property
    def phase(self) -> Phase:
        """The current phase (``ONSET`` until :meth:`set_phase` changes it)."""
        return getattr(self, "_phase", Phase.ONSET)

    def set_phase(self, phase: Phase) -> None:
        """Switch to ``phase`` from the next :meth:`step` on (no-op if already in it).

        Algorithms with a miscue strategy override :meth:`_enter_phase` to do the switch
        (bumpless transfer); :meth:`reset` returns to ``ONSET``.
        """
        phase = Phase(phase)
        if phase not in self.phases:
            raise ValueError(
                f"phase: got {phase.name}, expected one of {[p.name for p in self.phases]} "
                f"for the {self.name or type(self).__name__} algorithm"
            )
        if phase != self.phase:
            self._enter_phase(phase)
            self._phase = phase

    def _enter_phase(self, phase: Phase) -> None:
        """Hook called by :meth:`set_phase` before the phase changes to ``phase``."""
        return None

    @abstractmethod
    def reset(self) -> None:
        """Return to the initial state (platform at its initial pose, at rest)."""

    @abstractmethod
    def step(
        self, specific_force: NDArray[np.float64], angular_velocity: NDArray[np.float64]
    ) -> PlatformDemand:
        """Advance one sample and return the platform demand for it."""

    def simulate(
        self, specific_force: ArrayLike, angular_velocity: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Run :meth:`step` over a whole input history, continuing from the current state.

        Parameters
        ----------
        specific_force : array_like of shape (N, 3)
            Car specific force per sample [m/s^2].
        angular_velocity : array_like of shape (N, 3)
            Car body angular velocity per sample [rad/s].

        Returns
        -------
        pose, velocity, acceleration : numpy.ndarray of shape (N, 6)
            Demands per sample [m, rad], [m/s, rad/s], [m/s^2, rad/s^2]: exactly the
            results of N calls of :meth:`step`; the state is left after the last sample.
        """
        f = np.asarray(specific_force, dtype=float)
        w = np.asarray(angular_velocity, dtype=float)
        if f.ndim != 2 or f.shape[1] != 3 or w.shape != f.shape:
            raise ValueError(
                f"specific_force, angular_velocity: got shapes {f.shape}, {w.shape}, "
                "expected two arrays of shape (N, 3)"
            )
        n = f.shape[0]
        pose = np.empty((n, 6))
        velocity = np.empty((n, 6))
        acceleration = np.empty((n, 6))
        for k in range(n):
            demand = self.step(f[k], w[k])
            pose[k], velocity[k], acceleration[k] = (
                demand.pose,
                demand.velocity,
                demand.acceleration,
            )
        return pose, velocity, acceleration
