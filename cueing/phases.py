"""Phase switching of the miscue-reduction strategies (Salisbury & Limebeer section 5).

One mechanism for every cueing algorithm: a :class:`PhaseSwitcher` watches the run (time,
lap distance, the car's specific force and the platform demand) and tells the algorithm,
through :meth:`cueing.algorithms.base.CueingAlgorithm.set_phase`, when to leave the onset
phase (track the car's cue) for the miscue phase (bring the platform back to its
prepositioning target with as small a false cue as it can), and when to return for the next
onset. What an algorithm does in each phase is its own business (MPC: horizon switching,
LQG: the miscue controller with bumpless transfer); the NOC has its switch built into its
cost (eq. 17-18) and only reports it.

Rules (:attr:`PhaseSchedule.rule`)

``"none"``
    Always ``ONSET``: the baseline algorithm.
``"time"``
    Switch at the given times [s], alternately ONSET -> MISCUE -> ONSET -> ...
    (``switch_times``, increasing).
``"distance"``
    The same at lap distances [m] (``switch_distances``, increasing within a lap; the
    schedule restarts when the lap distance decreases, i.e. on a new lap). A track-based
    schedule: the braking points of a lap are known in advance.
``"velocity"``
    Section 5.2: ONSET -> MISCUE once the platform has reached its velocity limit, i.e.
    the largest leg speed of the demand reaches ``velocity_fraction`` of the leg velocity
    limit (the hexapod is given to the switcher) while the car's cue is on (the car's
    specific force differs from rest by more than ``onset_threshold``); MISCUE -> ONSET
    once the platform is back at rest (every leg slower than ``rest_fraction`` of its
    limit) and the manoeuvre is over (the car's cue below ``onset_threshold``) or a new one
    has begun in another direction (the cue reversed against its direction at the
    switch), i.e. ready for the next onset. A cue that only fades (braking with falling
    downforce) keeps the miscue phase. ``min_dwell`` [s] is the shortest time in a phase
    (no chattering).

A switch decided at sample ``k`` (from that sample's input and demand) takes effect from
sample ``k + 1``: the switcher is causal and the demand of a sample never depends on a
decision taken after it.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .algorithms.base import CueingAlgorithm, Phase, PlatformDemand
from .frames import STANDARD_GRAVITY
from .hexapod import Hexapod

__all__ = ["PHASE_RULES", "PhaseSchedule", "PhaseSwitcher", "parse_points", "run_phased"]

#: Rules a :class:`PhaseSchedule` accepts.
PHASE_RULES: tuple[str, ...] = ("none", "time", "distance", "velocity")


def parse_points(text: str, name: str) -> tuple[float, ...]:
    """Switch points from an FMU/scenario string such as ``"1.5, 4.0"`` (empty: none).

    Raises ``ValueError`` naming ``name`` unless the points are finite, increasing numbers.
    """
    parts = [p for p in text.replace(";", ",").split(",") if p.strip()]
    try:
        points = tuple(float(p) for p in parts)
    except ValueError:
        raise ValueError(
            f"{name}: got {text!r}, expected comma-separated numbers, e.g. '1.5, 4.0'"
        ) from None
    _check_points(points, name)
    return points


def _check_points(points: tuple[float, ...], name: str) -> None:
    if not all(math.isfinite(p) for p in points) or any(
        b <= a for a, b in itertools.pairwise(points)
    ):
        raise ValueError(f"{name}: got {points!r}, expected finite, strictly increasing values")


@dataclass(frozen=True)
class PhaseSchedule:
    """When a run switches between ``ONSET`` and ``MISCUE`` (module docstring).

    Attributes
    ----------
    rule : str
        One of :data:`PHASE_RULES`. Default ``"none"``.
    switch_times : tuple of float
        Switch times [s] for ``rule = "time"``.
    switch_distances : tuple of float
        Switch lap distances [m] for ``rule = "distance"``.
    velocity_fraction : float
        ``rule = "velocity"``: fraction of the leg velocity limit that counts as "reached"
        [-], in (0, 1]. Default 0.95.
    rest_fraction : float
        ``rule = "velocity"``: fraction of the leg velocity limit below which the platform
        counts as at rest [-], in (0, velocity_fraction). Default 0.02.
    onset_threshold : float
        ``rule = "velocity"``: change of the car's specific force that counts as a cue
        [m/s^2], > 0. Default 1.
    min_dwell : float
        ``rule = "velocity"``: shortest time in a phase [s], >= 0. Default 0.1.
    """

    rule: str = "none"
    switch_times: tuple[float, ...] = ()
    switch_distances: tuple[float, ...] = ()
    velocity_fraction: float = 0.95
    rest_fraction: float = 0.02
    onset_threshold: float = 1.0
    min_dwell: float = 0.1

    def __post_init__(self) -> None:
        if self.rule not in PHASE_RULES:
            raise ValueError(f"rule: got {self.rule!r}, expected one of {PHASE_RULES}")
        _check_points(tuple(self.switch_times), "switch_times")
        _check_points(tuple(self.switch_distances), "switch_distances")
        if self.rule == "time" and not self.switch_times:
            raise ValueError("switch_times: got none, expected at least one for rule 'time'")
        if self.rule == "distance" and not self.switch_distances:
            raise ValueError(
                "switch_distances: got none, expected at least one for rule 'distance'"
            )
        vf, rf = self.velocity_fraction, self.rest_fraction
        if not (math.isfinite(vf) and 0.0 < vf <= 1.0):
            raise ValueError(f"velocity_fraction: got {vf!r}, expected a fraction in (0, 1]")
        if not (math.isfinite(rf) and 0.0 < rf < vf):
            raise ValueError(
                f"rest_fraction: got {rf!r}, expected a fraction in (0, velocity_fraction)"
            )
        if not (math.isfinite(self.onset_threshold) and self.onset_threshold > 0.0):
            raise ValueError(
                f"onset_threshold: got {self.onset_threshold!r}, expected a finite value > 0 m/s^2"
            )
        if not (math.isfinite(self.min_dwell) and self.min_dwell >= 0.0):
            raise ValueError(f"min_dwell: got {self.min_dwell!r}, expected a time >= 0 s")


class PhaseSwitcher:
    """Decides the phase of a run sample by sample (module docstring).

    Parameters
    ----------
    schedule : PhaseSchedule
        The rule and its settings.
    hexapod : Hexapod, optional
        Needed for ``rule = "velocity"`` (leg speeds of the demand).

    Attributes
    ----------
    phase : Phase
        The phase of the next sample.
    switches : list of (float, Phase)
        Every switch so far: the time of the sample that decided it and the new phase.
    """

    def __init__(self, schedule: PhaseSchedule, hexapod: Hexapod | None = None) -> None:
        if not isinstance(schedule, PhaseSchedule):
            raise ValueError(f"schedule: got {type(schedule).__name__}, expected PhaseSchedule")
        if schedule.rule == "velocity" and hexapod is None:
            raise ValueError("hexapod: got None, the 'velocity' rule needs the platform")
        self.schedule = schedule
        self.hexapod = hexapod
        self.reset()

    def reset(self) -> None:
        """Back to ``ONSET`` at the start of the schedule."""
        self.phase = Phase.ONSET
        self.switches: list[tuple[float, Phase]] = []
        self._next = 0  # index of the next time / distance switch point
        self._last_distance = -math.inf
        self._since = -math.inf  # time of the last switch [s]
        self._f_end_onset: NDArray[np.float64] | None = None

    def _toggle(self, time: float) -> None:
        self.phase = Phase.MISCUE if self.phase == Phase.ONSET else Phase.ONSET
        self.switches.append((time, self.phase))
        self._since = time

    def update(
        self,
        time: float,
        specific_force: ArrayLike,
        demand: PlatformDemand,
        lap_distance: float = 0.0,
    ) -> Phase:
        """Take one sample (its time [s], the car's specific force [m/s^2], the demand
        emitted for it, the lap distance [m]) and return the phase of the next sample."""
        s = self.schedule
        if s.rule == "time":
            while self._next < len(s.switch_times) and time >= s.switch_times[self._next]:
                self._next += 1
                self._toggle(time)
        elif s.rule == "distance":
            if lap_distance < self._last_distance:  # a new lap: restart, in ONSET
                self._next = 0
                if self.phase != Phase.ONSET:
                    self._toggle(time)
            self._last_distance = lap_distance
            pts = s.switch_distances
            while self._next < len(pts) and lap_distance >= pts[self._next]:
                self._next += 1
                self._toggle(time)
        elif s.rule == "velocity":
            self._velocity_rule(time, np.asarray(specific_force, dtype=float), demand)
        return self.phase

    def _velocity_rule(self, time: float, f: NDArray[np.float64], demand: PlatformDemand) -> None:
        s = self.schedule
        if time - self._since < s.min_dwell:
            return
        assert self.hexapod is not None
        hx = self.hexapod
        speed = np.max(np.abs(hx.leg_velocities(demand.pose, demand.velocity)))
        use = float(speed) / hx.limits.max_velocity
        cue = f - np.array([0.0, 0.0, STANDARD_GRAVITY])
        if self.phase == Phase.ONSET:
            if use >= s.velocity_fraction and float(np.max(np.abs(cue))) > s.onset_threshold:
                self._f_end_onset = f.copy()
                self._toggle(time)
        else:
            assert self._f_end_onset is not None
            if use > s.rest_fraction:
                return
            cue0 = self._f_end_onset - np.array([0.0, 0.0, STANDARD_GRAVITY])
            over = float(np.max(np.abs(cue))) < s.onset_threshold
            reversed_ = float(np.dot(cue, cue0)) < 0.0 and (
                float(np.max(np.abs(cue))) > s.onset_threshold
            )
            if over or reversed_:
                self._toggle(time)


def run_phased(
    algorithm: CueingAlgorithm,
    switcher: PhaseSwitcher,
    time: ArrayLike,
    specific_force: ArrayLike,
    angular_velocity: ArrayLike,
    lap_distance: ArrayLike | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.int8]]:
    """Run ``algorithm`` over an input history with ``switcher`` deciding its phase.

    Per sample ``demand = algorithm.step(f, w)`` and ``algorithm.set_phase(switcher.update(t,
    f, demand, d))``. The Cueing FMU's whole composition (input check, algorithm, safety
    layer, fault mode, then the phase of the next sample) is
    :meth:`cueing.safety.SafeCueing.simulate` with the same switcher.

    Returns
    -------
    pose, velocity, acceleration : ndarray of shape (N, 6)
        Demands per sample.
    phase : ndarray of shape (N,), int8
        Phase each sample was computed in.
    """
    t = np.asarray(time, dtype=float)
    f = np.asarray(specific_force, dtype=float)
    w = np.asarray(angular_velocity, dtype=float)
    n = t.size
    if f.shape != (n, 3) or w.shape != (n, 3):
        raise ValueError(
            f"specific_force, angular_velocity: got shapes {f.shape}, {w.shape}, expected "
            f"({n}, 3) each (one row per time sample)"
        )
    d = np.zeros(n) if lap_distance is None else np.asarray(lap_distance, dtype=float)
    pose, vel, acc = np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6))
    phase = np.empty(n, dtype=np.int8)
    for k in range(n):
        phase[k] = int(algorithm.phase)
        out = algorithm.step(f[k], w[k])
        pose[k], vel[k], acc[k] = out.pose, out.velocity, out.acceleration
        algorithm.set_phase(switcher.update(float(t[k]), f[k], out, float(d[k])))
    return pose, vel, acc, phase
