"""Stand-in for the motion system: six actuator servo loops, forward kinematics, and the
motion the driver in the cab actually receives (and perceives).

This is what a vendor's platform model provides; ours lets the chain run on its own.

Actuator servo loop (one per leg, identical), a position loop with velocity and
acceleration feed-forward of the demand, followed by the actuator's physical saturations::

    a_cmd = k_ff * a_d + 2 zeta w (k_ff * v_d - v) + w^2 (l_d - l)
    a     = clip(a_cmd, ±a_max)        (force / current limit)
    v    <- clip(v + a dt, ±v_max)     (velocity limit)
    l    <- l + v dt                   (semi-implicit Euler; end stops clamp l, zero v)

with ``w = 2 pi f_bw``. Default bandwidth 10 Hz and damping 0.9 are *our assumption*,
typical of the position loop of electric hexapod actuators (no vendor figure is published
for the 6DOF2000E servo loop); with feed-forward (``k_ff = 1``) a demand inside the limits
is tracked with a lag far below one sample of the cueing loop.

From the achieved leg lengths the platform pose follows by forward kinematics (Newton
iteration from the previous pose), its rates by the leg Jacobian, its accelerations from
the exact leg accelerations. The cab specific force at the driver's head, at offset
``r`` in the platform frame from the pose reference point, is::

    f_cab = R^T (p_ddot + R (alpha x r + w x (w x r)) + [0, 0, g])

and the body angular velocity is ``w_b = T(roll, pitch) * euler_rates``. The perceived
values come from the same vestibular model as the car driver's (:mod:`cueing.vestibular`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import kernels
from .frames import (
    STANDARD_GRAVITY,
    euler_rate_matrix,
    euler_rate_matrix_derivative,
    rotation_matrix,
)
from .hexapod import ForwardKinematicsError, Hexapod
from .vestibular import VestibularFilter

__all__ = ["MotionSystem", "ServoParameters", "servo_tracking_margin"]

FloatArray = NDArray[np.float64]


def _zeros3() -> FloatArray:
    return np.zeros(3)


@dataclass(frozen=True)
class ServoParameters:
    """Actuator position-loop parameters (our assumption, see module docstring).

    Attributes
    ----------
    bandwidth
        Natural frequency of the position loop [Hz].
    damping
        Damping ratio of the position loop [-].
    feedforward
        Gain of the velocity and acceleration feed-forward of the demand [-] (0..1).
    head_offset
        Driver's head relative to the pose reference point, platform frame [m].
    """

    bandwidth: float = 10.0
    damping: float = 0.9
    feedforward: float = 1.0
    head_offset: FloatArray = field(default_factory=_zeros3)

    def __post_init__(self) -> None:
        for name in ("bandwidth", "damping"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: got {value!r}, expected a finite value > 0")
        if not (0.0 <= self.feedforward <= 1.0):
            raise ValueError(f"feedforward: got {self.feedforward!r}, expected 0..1")
        r = np.asarray(self.head_offset, dtype=float)
        if r.shape != (3,) or not np.all(np.isfinite(r)):
            raise ValueError(f"head_offset: got {self.head_offset!r}, expected 3 finite values [m]")
        object.__setattr__(self, "head_offset", r)


def servo_tracking_margin(servo: ServoParameters, max_velocity: float) -> float:
    """Stroke length [m] to keep free at each end so that the servo's tracking error does
    not carry a leg into its end stop: the lag ``2 zeta v_max / w`` of the position loop
    at the largest leg speed ``v_max`` with its feed-forward lost (saturated acceleration:
    near an end the demand brakes at almost ``a_max`` and leaves the loop no headroom),
    the steady-state error of a type-1 loop ``w^2 / (s^2 + 2 zeta w s)`` to a ramp.
    Default servo and hexapod: 2 * 0.9 * 0.2576 / (2 pi 10) = 7.4 mm of 289 mm stroke.
    """
    if not (math.isfinite(max_velocity) and max_velocity > 0):
        raise ValueError(f"max_velocity: got {max_velocity!r}, expected a finite value > 0")
    w = 2.0 * math.pi * servo.bandwidth
    return 2.0 * servo.damping * max_velocity / w


class MotionSystem:
    """The motion platform: leg servos, forward kinematics, cab motion, perception.

    Parameters
    ----------
    hexapod
        Geometry and actuator limits.
    dt
        Sample time [s].
    servo
        Servo-loop parameters.
    """

    def __init__(self, hexapod: Hexapod, dt: float, servo: ServoParameters | None = None) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt: got {dt!r}, expected a finite sample time > 0 s")
        self.hexapod = hexapod
        self.dt = float(dt)
        self.servo = servo or ServoParameters()
        lim = hexapod.limits
        self._l_min, self._l_max = lim.min_length, lim.max_length
        self._v_max, self._a_max = lim.max_velocity, lim.max_acceleration
        r = self.servo.head_offset
        s = self.servo
        #: Parameters of the compiled step (cueing.kernels.platform_step).
        self._kernel_params = np.array(
            [s.bandwidth, s.damping, s.feedforward, self.dt, self._l_min, self._l_max,
             self._v_max, self._a_max, r[0], r[1], r[2], STANDARD_GRAVITY]
        )  # fmt: skip
        self.vestibular = VestibularFilter(dt)
        #: End-stop hits so far (int64 array of one: a compiled caller can advance it).
        self._hits = np.zeros(1, dtype=np.int64)
        self.reset(np.full(6, hexapod.neutral_leg_length))

    @property
    def end_stop_hits(self) -> int:
        """Leg-samples that hit an end stop since :meth:`reset`."""
        return int(self._hits[0])

    @end_stop_hits.setter
    def end_stop_hits(self, value: int) -> None:
        self._hits[0] = value

    def reset(self, leg_lengths: ArrayLike, initial_pose: ArrayLike | None = None) -> None:
        """Put the platform at rest with the given leg lengths [m]."""
        self.length = np.array(leg_lengths, dtype=float)
        self.velocity = np.zeros(6)
        self.acceleration = np.zeros(6)
        guess = None if initial_pose is None else np.asarray(initial_pose, dtype=float)
        self.pose = self.hexapod.forward_kinematics(self.length, guess)
        self.pose_rate = np.zeros(6)
        self.pose_acc = np.zeros(6)
        self.end_stop_hits = 0
        self.saturated = np.zeros(6, dtype=bool)
        self._update_cab()
        self.vestibular.reset(np.concatenate([self.specific_force, self.angular_velocity]))
        self.perceived = self.vestibular.step(
            np.concatenate([self.specific_force, self.angular_velocity])
        )

    def step(
        self, length_d: FloatArray, velocity_d: FloatArray, acceleration_d: FloatArray
    ) -> None:
        """Advance one sample following the leg demands [m, m/s, m/s^2].

        One compiled kernel (:func:`cueing.kernels.platform_step`; its numpy twin
        :func:`cueing.kernels.reference.platform_step` is the readable version): the servo
        loops, forward kinematics from the previous pose, pose rate and acceleration from
        the leg Jacobian, cab motion; then the vestibular model.

        Raises
        ------
        ValueError
            If a leg demand is not finite (the state is left unchanged).
        ForwardKinematicsError
            If the forward kinematics does not converge (the state is left unchanged).
        numpy.linalg.LinAlgError
            If the leg Jacobian is singular at the new pose (the state is left unchanged).
        """
        buf = np.empty(48)  # one allocation, eight views: the new state and the cab motion
        length, velocity, acceleration = buf[0:6], buf[6:12], buf[12:18]
        pose, pose_rate, pose_acc, cab, saturated = (
            buf[18:24], buf[24:30], buf[30:36], buf[36:42], buf[42:48]
        )  # fmt: skip
        hx = self.hexapod
        status, hits = kernels.platform_step(
            np.ascontiguousarray(length_d, dtype=np.float64),
            np.ascontiguousarray(velocity_d, dtype=np.float64),
            np.ascontiguousarray(acceleration_d, dtype=np.float64),
            self.length, self.velocity, self.pose, self._kernel_params,
            hx._b, hx._h_minus_a,
            length, velocity, acceleration, pose, pose_rate, pose_acc, cab, saturated,
        )  # fmt: skip
        if status and not np.isfinite(length).all():
            raise ValueError(
                f"forward_kinematics: leg_lengths: got non-finite values {length.tolist()!r} "
                "(from non-finite leg demands)"
            )
        if status in (1, 2):
            why = "did not converge" if status == 1 else "met a singular Jacobian"
            raise ForwardKinematicsError(
                f"forward_kinematics: {why} for leg lengths {length.tolist()!r} from pose "
                f"{self.pose.tolist()!r}"
            )
        if status == 3:
            raise np.linalg.LinAlgError(f"Singular matrix: leg Jacobian at pose {pose.tolist()!r}")
        self.end_stop_hits += hits
        self.saturated = saturated != 0.0
        self.length, self.velocity, self.acceleration = length, velocity, acceleration
        self.pose, self.pose_rate, self.pose_acc = pose, pose_rate, pose_acc
        self.specific_force, self.angular_velocity = cab[:3], cab[3:]
        self.perceived = self.vestibular.step_unchecked(cab)

    def _update_cab(self) -> None:
        """Cab motion of the current state (at reset; :meth:`step` computes it compiled)."""
        roll, pitch, yaw = self.pose[3:]
        rates = self.pose_rate[3:]
        T = euler_rate_matrix(roll, pitch)
        T_dot = euler_rate_matrix_derivative(roll, pitch, rates[0], rates[1])
        omega = T @ rates
        alpha = T_dot @ rates + T @ self.pose_acc[3:]
        R = rotation_matrix(roll, pitch, yaw)
        r = self.servo.head_offset
        a_head = self.pose_acc[:3] + R @ (np.cross(alpha, r) + np.cross(omega, np.cross(omega, r)))
        self.specific_force = R.T @ (a_head + np.array([0.0, 0.0, STANDARD_GRAVITY]))
        self.angular_velocity = omega
