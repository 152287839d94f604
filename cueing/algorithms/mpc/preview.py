"""Preview of the car's future motion for the MPC reference: a flying lap by lap distance.

On a circuit the car's motion ahead is known from the lap profile: at lap distance ``d`` the
car is at time ``t(d)`` into its flying lap, and its specific force and angular velocity
over the horizon are those of the lap at ``t(d) + tau`` (periodic over the lap time). The
lap is the one :func:`cueing.lap.lap_motion` computes, i.e. exactly the motion the Vehicle
FMU's ``source = "lap"`` produces from the same track and car (one flying lap, sampled at
the loop step), so the preview matches the vehicle sample for sample.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ... import lap

__all__ = ["LapPreview"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class LapPreview:
    """One flying lap's car motion, looked up by lap distance and time ahead.

    Attributes
    ----------
    time : numpy.ndarray of shape (M,)
        Time into the lap [s], from 0.
    specific_force, angular_velocity : numpy.ndarray of shape (M, 3)
        Car motion at the driver's head [m/s^2], [rad/s].
    lap_distance : numpy.ndarray of shape (M,)
        Lap distance at each sample [m], increasing.
    lap_time : float
        Period of the motion [s].
    lap_length : float
        Track length [m].
    """

    time: FloatArray
    specific_force: FloatArray
    angular_velocity: FloatArray
    lap_distance: FloatArray
    lap_time: float
    lap_length: float

    @classmethod
    def from_lap(
        cls, track: lap.Track | None = None, car: lap.LapCar | None = None, dt: float = 0.001
    ) -> LapPreview:
        """The preview of a flying lap of ``track`` with ``car`` (defaults: built-in)."""
        track = lap.default_track() if track is None else track
        car = lap.LapCar() if car is None else car
        motion = lap.lap_motion(track, car, laps=1, dt=dt)
        lap_time = lap.speed_profile(track, car).lap_time
        d = np.asarray(motion.lap_distance, dtype=float)
        # keep the increasing part (the last sample may have wrapped to the next lap)
        wrap = np.flatnonzero(np.diff(d) < 0.0)
        end = int(wrap[0]) + 1 if wrap.size else d.size
        keep = slice(0, end)
        return cls(
            time=np.asarray(motion.time, dtype=float)[keep].copy(),
            specific_force=np.asarray(motion.specific_force, dtype=float)[keep].copy(),
            angular_velocity=np.asarray(motion.angular_velocity, dtype=float)[keep].copy(),
            lap_distance=d[keep].copy(),
            lap_time=float(lap_time),
            lap_length=float(track.length),
        )

    def __deepcopy__(self, memo: dict[int, object]) -> LapPreview:
        """Shared, not copied: immutable data (a few MB for a lap at 1 ms), so that an FMU
        state save of the MPC does not copy the lap."""
        return self

    def time_at(self, distance: float) -> float:
        """Time into the lap [s] at which the car passes ``distance`` [m] (mod the lap)."""
        return float(np.interp(distance % self.lap_length, self.lap_distance, self.time))

    def motion(self, times: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Specific force and angular velocity (N, 3) at times into the lap (periodic).

        Linear interpolation; between the lap's last sample and ``lap_time`` towards the
        first sample (the next lap's start).
        """
        out = self.stimulus(np.asarray(times, dtype=float))
        return out[:, :3], out[:, 3:]

    def stimulus(self, times: FloatArray) -> FloatArray:
        """``[f, omega]`` (N, 6) at the times (float array, N,) into the lap: :meth:`motion`
        in one array, with as few array operations as the per-solve lookup allows."""
        t, y, dy, inv = self._closed
        tau = np.mod(times, self.lap_time)
        i = np.minimum(np.searchsorted(t, tau, side="right") - 1, t.size - 2)
        s = (tau - t[i]) * inv[i]
        out: FloatArray = y[i] + dy[i] * s[:, None]
        return out

    @functools.cached_property
    def _closed(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Samples with the first appended at ``lap_time`` (one period, closed), their
        differences and the inverse time steps."""
        y = np.hstack((self.specific_force, self.angular_velocity))
        t = np.append(self.time, self.lap_time)
        y = np.vstack((y, y[:1]))
        return t, y, np.diff(y, axis=0), 1.0 / np.diff(t)
