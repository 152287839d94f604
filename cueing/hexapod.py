"""6-DOF Stewart platform (hexapod): inverse/forward kinematics, Jacobian and limits.

Geometry
--------
Six legs; leg ``i`` joins the base joint ``a_i`` (base frame = inertial frame, origin on the
floor at the centre of the base joint circle, z up) to the platform joint ``b_i`` (platform
frame, origin at the motion reference point). At the neutral pose the platform frame is
parallel to the base frame and its origin is ``neutral_height`` above the base origin.
For a pose ``q = [x, y, z, roll, pitch, yaw]`` [m, rad] relative to neutral,

    L_i = p + R(roll, pitch, yaw) b_i - a_i,   p = [x, y, z + neutral_height],
    l_i = |L_i|,

with ``R`` the body-to-inertial Z-Y-X rotation of :func:`cueing.frames.rotation_matrix`.

Derivatives (exact, no finite differences). With ``u_i = L_i / l_i``, body angular
velocity ``w = T(roll, pitch) e_dot`` (:func:`cueing.frames.euler_rate_matrix`) and
``R_dot = R [w]x``:

    l_dot_i  = u_i . (p_dot + R (w x b_i)) = J_i(q) @ q_dot,
    J_i      = [u_i^T,  (b_i x R^T u_i)^T T],
    l_ddot_i = u_i . L_ddot_i + (|L_dot_i|^2 - l_dot_i^2) / l_i,
    L_ddot_i = p_ddot + R (w x (w x b_i) + w_dot x b_i),  w_dot = T e_ddot + T_dot e_dot.

Semi-regular layout (:meth:`HexapodGeometry.semi_regular`): base joints in three pairs on
a circle of radius ``r_b`` centred at azimuths ``theta_k = offset + k 120 deg`` (k = 0, 1, 2)
and separated by ``+-alpha_b``; platform joints in three pairs on radius ``r_p`` centred
midway, at ``theta_k +- 60 deg``, separated by ``+-alpha_p``. Leg ``2k`` joins the base joint
at ``theta_k - alpha_b`` to the platform joint at ``theta_k - 60 deg + alpha_p``; leg
``2k+1`` joins ``theta_k + alpha_b`` to ``theta_k + 60 deg - alpha_p``. The layout has
3-fold rotational symmetry about z and, for ``offset`` a multiple of 60 deg, mirror
symmetry about the x-z plane. It has no fore-aft mirror symmetry, so the surge and pitch
envelopes are naturally asymmetric.

Default platform
----------------
:func:`default_hexapod` is a look-alike of the Moog 6DOF2000E electric motion base. Moog
does not publish the joint geometry, so the geometry and actuator limits are FITTED
(:func:`fit_default_geometry`) to the published single-axis envelope; see the constants
block ``_MOOG_6DOF2000E_*`` below for what is published, what is fitted and the residuals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import optimize

from . import kernels
from .frames import (
    STANDARD_GRAVITY,
    euler_rate_matrix,
    euler_rate_matrix_derivative,
    rotation_matrix,
)

__all__ = [
    "MOOG_6DOF2000E_PUBLISHED",
    "POSE_AXES",
    "ActuatorLimits",
    "DefaultGeometryFit",
    "ForwardKinematicsError",
    "Hexapod",
    "HexapodGeometry",
    "KinematicsError",
    "LegLengthOutOfRangeError",
    "LimitUtilisation",
    "LimitViolation",
    "default_hexapod",
    "default_parameters",
    "fit_default_geometry",
    "hexapod_from_parameters",
]

FloatArray = NDArray[np.float64]

#: Names of the six pose components, in pose-vector order.
POSE_AXES: tuple[str, ...] = ("surge", "sway", "heave", "roll", "pitch", "yaw")

LimitName = Literal["min_length", "max_length", "velocity", "acceleration"]


# ======================================================================================
# Default platform constants: THE one place where the Moog 6DOF2000E numbers live.
# ======================================================================================
#: PUBLISHED Moog 6DOF2000E single-axis performance (Moog datasheet figures as supplied in
#: the project brief; they could not be re-confirmed from the reference corpus available
#: while writing this module, so treat them as the brief's figures). Excursions are
#: (negative, positive) in [m] / [rad], velocities in [m/s], accelerations in [m/s^2].
#: No leg stroke or actuator data is published.
MOOG_6DOF2000E_PUBLISHED: dict[str, Any] = {
    "excursion": {
        "surge": (-0.241, 0.259),
        "sway": (-0.259, 0.259),
        "heave": (-0.178, 0.178),
        "roll": (-math.radians(21.0), math.radians(21.0)),
        "pitch": (-math.radians(22.0), math.radians(22.0)),
        "yaw": (-math.radians(22.0), math.radians(22.0)),
    },
    "velocity": {"surge": 0.5, "sway": 0.5, "heave": 0.3},
    "acceleration": {"surge": 0.6 * STANDARD_GRAVITY, "sway": 0.6 * STANDARD_GRAVITY},
}

#: FITTED by ``fit_default_geometry()`` (scipy.optimize.least_squares on the relative
#: errors of the 12 single-axis excursions, the surge/sway/heave velocity limits and the
#: surge/sway acceleration limits; multi-start, both fore-aft orientations). NOTHING in
#: this dict is published; all of it is our fit. Lengths [m], angles [rad], leg velocity
#: [m/s], leg acceleration [m/s^2]. Caveat: this is a KINEMATIC equivalent. Matching a
#: +-21 deg roll with only +-0.26 m translation drives the fit to a small machine (joint
#: radii ~0.6 m, neutral leg 0.25 m, stroke 0.29 m); the envelope and rate limits are
#: representative, the absolute joint positions and leg lengths are not the real
#: machine's (Moog publishes neither).
_MOOG_6DOF2000E_FIT: dict[str, float] = {
    "base_radius": 0.6275764296,
    "base_half_angle": 0.3144315128,  # 18.016 deg
    "platform_radius": 0.5820664001,
    "platform_half_angle": 0.5255415214,  # 30.111 deg
    "neutral_height": 0.3133326524,
    "platform_joint_z": -0.1053516822,  # motion reference point 0.105 m above upper joints
    "base_pair_offset": math.pi / 3.0,  # discrete choice (fit tried 0 too): base pair at rear
    "min_length": 0.1363476991,
    "max_length": 0.4254497805,
    "max_velocity": 0.2576034333,
    "max_acceleration": 3.061995567,
}
#: Residuals of the fit above, model minus published (same units as published), with the
#: relative error. Symmetric layout: sway, roll, yaw envelopes are exactly symmetric; the
#: surge and pitch asymmetry comes from the 3-fold layout (no fore-aft mirror). Worst
#: excursion error 10.2 % (heave up), worst velocity/acceleration error 1.9 %.
#: ``tests/test_hexapod.py`` checks these numbers against the constants.
_MOOG_6DOF2000E_FIT_RESIDUALS: dict[str, Any] = {
    "excursion": {
        "surge": (0.0004014, 0.00737),  # -0.2 % / +2.8 %
        "sway": (0.01749, -0.01749),  # -6.8 % / -6.8 %
        "heave": (-0.0001606, 0.01813),  # +0.1 % / +10.2 %
        "roll": (0.03307, -0.03307),  # -9.0 % / -9.0 %   (19.1 deg vs 21 deg)
        "pitch": (0.0008612, -1.381e-05),  # -0.2 % / -0.0 %   (22.0 deg)
        "yaw": (-0.0281, 0.0281),  # +7.3 % / +7.3 %   (23.6 deg vs 22 deg)
    },
    "velocity": {
        "surge": -0.007664,  # -1.5 %
        "sway": -0.002306,  # -0.5 %
        "heave": 0.005803,  # +1.9 %
    },
    "acceleration": {
        "surge": -0.03185,  # -0.5 %
        "sway": 0.03184,  # +0.5 %
    },
}


# ======================================================================================
# Errors
# ======================================================================================
class KinematicsError(ValueError):
    """A kinematics computation failed or its input is outside the platform's reach."""


class ForwardKinematicsError(KinematicsError):
    """Newton-Raphson forward kinematics did not converge."""


class LegLengthOutOfRangeError(KinematicsError):
    """Leg lengths given to forward kinematics are outside the actuator stroke."""


# ======================================================================================
# Input validation helpers
# ======================================================================================
def _as_pose_array(value: ArrayLike, name: str) -> FloatArray:
    """Return ``value`` as a finite float array of shape (6,) or (N, 6)."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: got {value!r}, expected a numeric array") from exc
    if a.ndim not in (1, 2) or a.shape[-1] != 6:
        raise ValueError(f"{name}: got shape {a.shape}, expected (6,) or (N, 6)")
    if not np.isfinite(a).all():
        idx = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
        raise ValueError(f"{name}: got non-finite value {float(a[idx])!r} at index {idx}")
    return a


def _check_same_shape(ref: FloatArray, other: FloatArray, name: str) -> None:
    if other.shape != ref.shape:
        raise ValueError(f"{name}: got shape {other.shape}, expected {ref.shape} (as pose)")


def _as_joint_array(value: ArrayLike, name: str) -> FloatArray:
    a = np.array(value, dtype=float)  # copy: the geometry owns its arrays
    if a.shape != (6, 3):
        raise ValueError(f"{name}: got shape {a.shape}, expected (6, 3)")
    if not np.isfinite(a).all():
        raise ValueError(f"{name}: got non-finite entries {a!r}")
    a.setflags(write=False)
    return a


_I1 = np.array([1, 2, 0])
_I2 = np.array([2, 0, 1])


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Row-wise cross product of (..., 3) arrays (cheaper than np.cross for tiny arrays)."""
    return a[..., _I1] * b[..., _I2] - a[..., _I2] * b[..., _I1]


def _rotations(q: FloatArray) -> FloatArray:
    """Rotation matrices (N, 3, 3) for poses (N, 6).

    :func:`cueing.frames.rotation_matrix` is written with element-wise numpy operations,
    so it broadcasts over arrays of angles (returning (3, 3, N)); its annotation says
    ``float``, hence the ``Any``. ``tests/test_hexapod.py`` checks this against the
    per-sample call.
    """
    roll: Any = q[:, 3]
    pitch: Any = q[:, 4]
    yaw: Any = q[:, 5]
    return np.moveaxis(rotation_matrix(roll, pitch, yaw), -1, 0)


def _rate_matrices(q: FloatArray) -> FloatArray:
    """Euler-rate matrices T (N, 3, 3) for poses (N, 6) (per sample: T has constants)."""
    return np.array([euler_rate_matrix(r, p) for r, p in zip(q[:, 3], q[:, 4], strict=True)])


# ======================================================================================
# Geometry and limits
# ======================================================================================
@dataclass(frozen=True)
class HexapodGeometry:
    """Joint positions of a 6-6 Stewart platform.

    Parameters
    ----------
    base_joints : array_like, shape (6, 3)
        Base joint positions ``a_i`` in the base (inertial) frame [m].
    platform_joints : array_like, shape (6, 3)
        Platform joint positions ``b_i`` in the platform frame [m].
    neutral_height : float
        Height of the platform frame origin above the base frame origin at the neutral
        pose [m], > 0.
    """

    base_joints: FloatArray
    platform_joints: FloatArray
    neutral_height: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "base_joints", _as_joint_array(self.base_joints, "base_joints"))
        object.__setattr__(
            self, "platform_joints", _as_joint_array(self.platform_joints, "platform_joints")
        )
        h = self.neutral_height
        if not (isinstance(h, int | float) and math.isfinite(h) and h > 0.0):
            raise ValueError(f"neutral_height: got {h!r}, expected a finite height > 0 m")
        object.__setattr__(self, "neutral_height", float(h))

    @classmethod
    def semi_regular(
        cls,
        base_radius: float,
        base_half_angle: float,
        platform_radius: float,
        platform_half_angle: float,
        neutral_height: float,
        base_pair_offset: float = 0.0,
        platform_joint_z: float = 0.0,
    ) -> HexapodGeometry:
        """Standard semi-regular hexagon layout (see the module docstring).

        Parameters
        ----------
        base_radius : float
            Radius of the base joint circle [m], > 0.
        base_half_angle : float
            Half the angular separation of a base joint pair [rad], in (0, pi/3).
        platform_radius : float
            Radius of the platform joint circle [m], > 0.
        platform_half_angle : float
            Half the angular separation of a platform joint pair [rad], in (0, pi/3).
        neutral_height : float
            Platform origin above base origin at neutral [m], > 0.
        base_pair_offset : float, optional
            Azimuth of the first base joint pair centre [rad] (0: a base pair straddles
            +x, i.e. is at the front). Multiples of pi/3 keep the x-z mirror symmetry.
        platform_joint_z : float, optional
            z of the platform joints in the platform frame [m] (negative when the motion
            reference point is above the upper joint plane).

        Returns
        -------
        HexapodGeometry
        """
        for name, val in (("base_radius", base_radius), ("platform_radius", platform_radius)):
            if not (math.isfinite(val) and val > 0.0):
                raise ValueError(f"{name}: got {val!r}, expected a finite radius > 0 m")
        for name, val in (
            ("base_half_angle", base_half_angle),
            ("platform_half_angle", platform_half_angle),
        ):
            if not (math.isfinite(val) and 0.0 < val < math.pi / 3):
                raise ValueError(f"{name}: got {val!r}, expected an angle in (0, pi/3) rad")
        for name, val in (
            ("base_pair_offset", base_pair_offset),
            ("platform_joint_z", platform_joint_z),
        ):
            if not math.isfinite(val):
                raise ValueError(f"{name}: got {val!r}, expected a finite number")
        centres = base_pair_offset + np.arange(3) * (2.0 * math.pi / 3.0)
        third = math.pi / 3.0
        base_az = np.column_stack((centres - base_half_angle, centres + base_half_angle))
        plat_az = np.column_stack(
            (centres - third + platform_half_angle, centres + third - platform_half_angle)
        )
        base_az, plat_az = base_az.ravel(), plat_az.ravel()
        base = np.column_stack(
            (base_radius * np.cos(base_az), base_radius * np.sin(base_az), np.zeros(6))
        )
        plat = np.column_stack(
            (
                platform_radius * np.cos(plat_az),
                platform_radius * np.sin(plat_az),
                np.full(6, float(platform_joint_z)),
            )
        )
        return cls(base, plat, neutral_height)


@dataclass(frozen=True)
class ActuatorLimits:
    """Per-leg actuator limits (the same for all six legs).

    Parameters
    ----------
    min_length, max_length : float
        Leg length at full retraction / full extension [m] (joint centre to joint centre);
        ``0 < min_length < max_length``.
    max_velocity : float
        Maximum leg speed ``|l_dot|`` [m/s], > 0 (``math.inf`` for unlimited).
    max_acceleration : float
        Maximum leg acceleration ``|l_ddot|`` [m/s^2], > 0 (``math.inf`` for unlimited).
    """

    min_length: float
    max_length: float
    max_velocity: float
    max_acceleration: float

    def __post_init__(self) -> None:
        for name in ("min_length", "max_length"):
            val = getattr(self, name)
            if not (isinstance(val, int | float) and math.isfinite(val) and val > 0.0):
                raise ValueError(f"{name}: got {val!r}, expected a finite length > 0 m")
        if not self.max_length > self.min_length:
            raise ValueError(
                f"max_length: got {self.max_length!r}, expected > min_length "
                f"({self.min_length!r}) m"
            )
        for name, unit in (("max_velocity", "m/s"), ("max_acceleration", "m/s^2")):
            val = getattr(self, name)
            if not (isinstance(val, int | float) and val > 0.0 and not math.isnan(val)):
                raise ValueError(f"{name}: got {val!r}, expected a limit > 0 {unit}")
        for name in ("min_length", "max_length", "max_velocity", "max_acceleration"):
            object.__setattr__(self, name, float(getattr(self, name)))

    @property
    def stroke(self) -> float:
        """Usable stroke ``max_length - min_length`` [m]."""
        return self.max_length - self.min_length

    @property
    def mid_length(self) -> float:
        """Mid-stroke leg length [m]."""
        return 0.5 * (self.min_length + self.max_length)

    @property
    def half_stroke(self) -> float:
        """Half the usable stroke [m]."""
        return 0.5 * self.stroke


@dataclass(frozen=True)
class LimitUtilisation:
    """Per-leg fractions of the actuator limits (1.0 = at the limit, > 1 = beyond).

    Attributes
    ----------
    stroke : ndarray, shape (6,) or (N, 6)
        ``|l - l_mid| / half_stroke`` [-].
    velocity, acceleration : ndarray or None
        ``|l_dot| / max_velocity`` and ``|l_ddot| / max_acceleration`` [-], or None when
        not given.
    """

    stroke: FloatArray
    velocity: FloatArray | None = None
    acceleration: FloatArray | None = None

    def max(self) -> float:
        """Largest utilisation over legs, samples and limit kinds [-]."""
        parts = [a for a in (self.stroke, self.velocity, self.acceleration) if a is not None]
        return float(max(np.max(a) for a in parts))


@dataclass(frozen=True)
class LimitViolation:
    """One leg beyond one limit.

    Attributes
    ----------
    leg : int
        Leg index 0..5.
    limit : {"min_length", "max_length", "velocity", "acceleration"}
        Which limit.
    value : float
        The offending value [m], [m/s] or [m/s^2] (signed).
    bound : float
        The limit it exceeds, same unit (for velocity/acceleration, the magnitude bound).
    sample : int or None
        Row index for (N, 6) input, None for a single (6,) input.
    """

    leg: int
    limit: LimitName
    value: float
    bound: float
    sample: int | None = None

    def __str__(self) -> str:
        where = "" if self.sample is None else f" at sample {self.sample}"
        return f"leg {self.leg} {self.limit}{where}: {self.value:.6g} beyond {self.bound:.6g}"


# ======================================================================================
# Hexapod
# ======================================================================================
class Hexapod:
    """Kinematics of a Stewart platform with actuator limits.

    Pose-like arguments accept shape (6,) (one pose; light path for 1 kHz loops) or
    (N, 6) (N samples along a leading time axis). Outputs follow: (6,) / (N, 6) for leg
    quantities, (6, 6) / (N, 6, 6) for the Jacobian.

    Parameters
    ----------
    geometry : HexapodGeometry
        Joint positions and neutral height.
    limits : ActuatorLimits
        Leg stroke, velocity and acceleration limits.

    Raises
    ------
    ValueError
        If a neutral leg length is outside the stroke or the neutral pose is singular.
    """

    def __init__(self, geometry: HexapodGeometry, limits: ActuatorLimits) -> None:
        if not isinstance(geometry, HexapodGeometry):
            raise TypeError(f"geometry: got {type(geometry).__name__}, expected HexapodGeometry")
        if not isinstance(limits, ActuatorLimits):
            raise TypeError(f"limits: got {type(limits).__name__}, expected ActuatorLimits")
        self.geometry = geometry
        self.limits = limits
        self._a = geometry.base_joints
        self._b = geometry.platform_joints
        self._h = np.array([0.0, 0.0, geometry.neutral_height])
        # p + R b - a = q[:3] + R b + (h e_z - a): precompute the constant part.
        self._h_minus_a = self._h - self._a
        self._limits_array = np.array(
            [limits.min_length, limits.max_length, limits.max_velocity, limits.max_acceleration]
        )
        self._neutral = self.leg_lengths(np.zeros(6))
        self._neutral.setflags(write=False)
        lo, hi = limits.min_length, limits.max_length
        bad = np.flatnonzero((self._neutral <= lo) | (self._neutral >= hi))
        if bad.size:
            i = int(bad[0])
            raise ValueError(
                f"limits: neutral length of leg {i} is {float(self._neutral[i])!r} m, outside the "
                f"stroke ({lo!r}, {hi!r}) m"
            )
        cond = np.linalg.cond(self.jacobian(np.zeros(6)))
        if not (np.isfinite(cond) and cond < 1e8):
            raise ValueError(f"geometry: singular at the neutral pose (cond(J) = {cond:.3g})")

    def __repr__(self) -> str:
        return f"Hexapod(geometry={self.geometry!r}, limits={self.limits!r})"

    def with_stroke_margin(self, margin: float) -> Hexapod:
        """The same platform with the leg stroke reduced by ``margin`` [m] at each end
        (velocity and acceleration limits unchanged): the envelope a planner must stay
        inside when a safety layer downstream keeps that margin
        (:class:`cueing.safety.SafetyLayer` ``stroke_margin``); ``margin = 0`` returns
        ``self``. ValueError if ``margin`` is negative, not finite, or leaves no stroke
        around the neutral leg lengths."""
        m = float(margin)
        if not (math.isfinite(m) and m >= 0.0):
            raise ValueError(f"margin: got {margin!r}, expected a finite length >= 0 m")
        if m == 0.0:
            return self
        lim = self.limits
        return Hexapod(
            self.geometry,
            ActuatorLimits(
                lim.min_length + m, lim.max_length - m, lim.max_velocity, lim.max_acceleration
            ),
        )

    # ---------------------------------------------------------------- properties
    @property
    def neutral_leg_lengths(self) -> FloatArray:
        """Leg lengths at the neutral pose [m], shape (6,) (read-only)."""
        return self._neutral

    @property
    def neutral_leg_length(self) -> float:
        """Common leg length at the neutral pose [m].

        Raises
        ------
        ValueError
            If the legs differ at neutral (non-symmetric geometry): use
            :attr:`neutral_leg_lengths`.
        """
        spread = float(np.ptp(self._neutral))
        if spread > 1e-9:
            raise ValueError(
                f"neutral_leg_length: legs differ by {spread:.3g} m at neutral; "
                "use neutral_leg_lengths"
            )
        return float(self._neutral.mean())

    # ---------------------------------------------------------------- inverse kinematics
    def leg_vectors(self, pose: ArrayLike) -> FloatArray:
        """Leg vectors ``L_i = p + R b_i - a_i`` in the base frame [m].

        Parameters
        ----------
        pose : array_like, shape (6,) or (N, 6)
            ``[x, y, z, roll, pitch, yaw]`` relative to neutral [m, rad].

        Returns
        -------
        ndarray, shape (6, 3) or (N, 6, 3)
            Vector from base joint to platform joint of each leg [m].
        """
        q = _as_pose_array(pose, "pose")
        return self._leg_vectors(q)[0]

    def _leg_vectors(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        if q.ndim == 1:
            R = rotation_matrix(q[3], q[4], q[5])
            return q[:3] + self._b @ R.T + self._h_minus_a, R
        Rn = _rotations(q)
        L = q[:, None, :3] + np.einsum("nij,kj->nki", Rn, self._b) + self._h_minus_a
        return L, Rn

    def leg_lengths(self, pose: ArrayLike) -> FloatArray:
        """Leg lengths ``l_i = |p + R b_i - a_i|`` (inverse kinematics) [m].

        Parameters
        ----------
        pose : array_like, shape (6,) or (N, 6)
            Pose relative to neutral [m, rad].

        Returns
        -------
        ndarray, shape (6,) or (N, 6)
            Leg lengths [m].
        """
        q = _as_pose_array(pose, "pose")
        L, _ = self._leg_vectors(q)
        return np.sqrt(np.einsum("...i,...i->...", L, L))

    # ---------------------------------------------------------------- differential kinematics
    def _jac_parts(
        self, q: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """Return (J, L, l, u, R) for a validated pose array."""
        L, R = self._leg_vectors(q)
        ln = np.sqrt(np.einsum("...i,...i->...", L, L))
        u = L / ln[..., None]
        if q.ndim == 1:
            T = euler_rate_matrix(q[3], q[4])
            rot = _cross(self._b, u @ R) @ T  # rows (b_i x R^T u_i)^T T
            return np.concatenate((u, rot), axis=1), L, ln, u, R
        Tn = _rate_matrices(q)
        Rtu = np.einsum("nki,nij->nkj", u, R)  # (R^T u_k) for each sample
        rot = np.einsum("nki,nij->nkj", _cross(self._b[None], Rtu), Tn)
        return np.concatenate((u, rot), axis=2), L, ln, u, R

    def jacobian(self, pose: ArrayLike) -> FloatArray:
        """Jacobian ``J = d l / d pose`` so that ``l_dot = J @ pose_rate``.

        Parameters
        ----------
        pose : array_like, shape (6,) or (N, 6)
            Pose relative to neutral [m, rad].

        Returns
        -------
        ndarray, shape (6, 6) or (N, 6, 6)
            Row i, column j: d l_i / d q_j; columns 0-2 in [m/m], 3-5 in [m/rad]
            (Euler-angle rates, not body rates).
        """
        q = _as_pose_array(pose, "pose")
        return self._jac_parts(q)[0]

    def leg_velocities(self, pose: ArrayLike, pose_rate: ArrayLike) -> FloatArray:
        """Leg velocities ``l_dot = J(pose) @ pose_rate`` [m/s].

        Parameters
        ----------
        pose : array_like, shape (6,) or (N, 6)
            Pose [m, rad].
        pose_rate : array_like, same shape as ``pose``
            Time derivative of the pose [m/s, rad/s] (Euler-angle rates).

        Returns
        -------
        ndarray, shape (6,) or (N, 6)
            Leg extension rates [m/s].
        """
        q = _as_pose_array(pose, "pose")
        qd = _as_pose_array(pose_rate, "pose_rate")
        _check_same_shape(q, qd, "pose_rate")
        J = self._jac_parts(q)[0]
        return J @ qd if q.ndim == 1 else np.einsum("nij,nj->ni", J, qd)

    def leg_accelerations(
        self, pose: ArrayLike, pose_rate: ArrayLike, pose_acc: ArrayLike
    ) -> FloatArray:
        """Exact leg accelerations ``l_ddot`` [m/s^2] (analytic, see module docstring).

        Parameters
        ----------
        pose : array_like, shape (6,) or (N, 6)
            Pose [m, rad].
        pose_rate : array_like, same shape
            First time derivative of the pose [m/s, rad/s].
        pose_acc : array_like, same shape
            Second time derivative of the pose [m/s^2, rad/s^2].

        Returns
        -------
        ndarray, shape (6,) or (N, 6)
            Leg accelerations [m/s^2].
        """
        q = _as_pose_array(pose, "pose")
        qd = _as_pose_array(pose_rate, "pose_rate")
        qdd = _as_pose_array(pose_acc, "pose_acc")
        _check_same_shape(q, qd, "pose_rate")
        _check_same_shape(q, qdd, "pose_acc")
        L, R = self._leg_vectors(q)
        ln = np.sqrt(np.einsum("...i,...i->...", L, L))
        u = L / ln[..., None]
        b = self._b
        if q.ndim == 1:
            T = euler_rate_matrix(q[3], q[4])
            Td = euler_rate_matrix_derivative(q[3], q[4], qd[3], qd[4])
            w = T @ qd[3:]
            wd = T @ qdd[3:] + Td @ qd[3:]
            wxb = _cross(np.broadcast_to(w, b.shape), b)
            Ld = qd[:3] + wxb @ R.T
            body_acc = _cross(np.broadcast_to(w, b.shape), wxb) + _cross(
                np.broadcast_to(wd, b.shape), b
            )
            Ldd = qdd[:3] + body_acc @ R.T
        else:
            Tn = _rate_matrices(q)
            Tdn = np.array(
                [
                    euler_rate_matrix_derivative(r, p, rd, pd)
                    for r, p, rd, pd in zip(q[:, 3], q[:, 4], qd[:, 3], qd[:, 4], strict=True)
                ]
            )
            w = np.einsum("nij,nj->ni", Tn, qd[:, 3:])
            wd = np.einsum("nij,nj->ni", Tn, qdd[:, 3:]) + np.einsum("nij,nj->ni", Tdn, qd[:, 3:])
            shape = (q.shape[0], 6, 3)
            wb = np.broadcast_to(w[:, None, :], shape)
            wxb = _cross(wb, np.broadcast_to(b, shape))
            Ld = qd[:, None, :3] + np.einsum("nij,nkj->nki", R, wxb)
            body_acc = _cross(wb, wxb) + _cross(
                np.broadcast_to(wd[:, None, :], shape), np.broadcast_to(b, shape)
            )
            Ldd = qdd[:, None, :3] + np.einsum("nij,nkj->nki", R, body_acc)
        ld = np.einsum("...i,...i->...", u, Ld)
        return (
            np.einsum("...i,...i->...", u, Ldd)
            + (np.einsum("...i,...i->...", Ld, Ld) - ld * ld) / ln
        )

    # ---------------------------------------------------------------- forward kinematics
    def forward_kinematics(
        self,
        leg_lengths: ArrayLike,
        initial_pose: ArrayLike | None = None,
        tol: float = 1e-12,
        max_iter: int = 50,
        check_limits: bool = True,
    ) -> FloatArray:
        """Pose from leg lengths by damped Newton-Raphson on the inverse kinematics.

        Parameters
        ----------
        leg_lengths : array_like, shape (6,)
            Leg lengths [m].
        initial_pose : array_like, shape (6,), optional
            Starting guess [m, rad]; default the neutral pose. Forward kinematics of a
            Stewart platform has several solutions; Newton converges to the one nearest
            the guess (the assembly mode of the neutral pose when starting there). Near a
            singularity two solutions come close and the start decides which one is
            found: in a control loop pass the previous pose.
        tol : float, optional
            Convergence when ``max_i |l_i(pose) - leg_lengths_i| <= tol`` [m].
        max_iter : int, optional
            Maximum Newton iterations.
        check_limits : bool, optional
            Reject lengths outside ``[min_length, max_length]`` before iterating.

        Returns
        -------
        ndarray, shape (6,)
            Pose [m, rad].

        Raises
        ------
        LegLengthOutOfRangeError
            If ``check_limits`` and a length is outside the actuator stroke.
        ForwardKinematicsError
            If the iteration does not converge (e.g. lengths geometrically unreachable or
            a singular Jacobian).
        """
        target = np.asarray(leg_lengths, dtype=float)
        if target.shape != (6,):
            raise ValueError(f"leg_lengths: got shape {target.shape}, expected (6,)")
        if not np.isfinite(target).all():
            raise ValueError(f"leg_lengths: got non-finite values {target.tolist()!r}")
        if not (tol > 0.0):
            raise ValueError(f"tol: got {tol!r}, expected > 0 m")
        if check_limits:
            lo, hi = self.limits.min_length, self.limits.max_length
            bad = np.flatnonzero((target < lo) | (target > hi))
            if bad.size:
                i = int(bad[0])
                raise LegLengthOutOfRangeError(
                    f"leg_lengths: leg {i} length {float(target[i])!r} m is outside the stroke "
                    f"[{lo!r}, {hi!r}] m"
                )
        if np.any(target <= 0.0):
            raise LegLengthOutOfRangeError(
                f"leg_lengths: got non-positive lengths {target.tolist()!r}"
            )
        q = np.zeros(6) if initial_pose is None else _as_pose_array(initial_pose, "initial_pose")
        if q.shape != (6,):
            raise ValueError(f"initial_pose: got shape {q.shape}, expected (6,)")
        q_out = np.empty(6)
        # the damped Newton iteration with backtracking on the residual norm, compiled
        # (cueing.kernels; readable twin: cueing.kernels.reference.forward_kinematics)
        status, err = kernels.forward_kinematics(
            np.ascontiguousarray(target),
            np.ascontiguousarray(q),
            self._b,
            self._h_minus_a,
            float(tol),
            int(max_iter),
            q_out,
        )
        if status == 0:
            return q_out
        if status == 2:
            raise ForwardKinematicsError(
                f"forward_kinematics: singular Jacobian at pose {q_out.tolist()!r}"
            )
        raise ForwardKinematicsError(
            f"forward_kinematics: no convergence for leg_lengths {target.tolist()!r} after "
            f"{max_iter} iterations (max residual {err:.3g} m > tol {tol:.3g} m); lengths may be "
            "geometrically unreachable"
        )

    def leg_demand(
        self, pose: FloatArray, pose_rate: FloatArray, pose_acc: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, int]:
        """Leg lengths, velocities, accelerations and limit utilisation of one pose sample.

        The per-sample call of the Hexapod FMU: one compiled kernel
        (:func:`cueing.kernels.leg_demand`) for what :meth:`leg_lengths`,
        :meth:`leg_velocities`, :meth:`leg_accelerations` and :meth:`limit_utilisation`
        give together. No input validation: a non-finite entry gives non-finite outputs.

        Parameters
        ----------
        pose, pose_rate, pose_acc : ndarray, shape (6,)
            Pose [m, rad], its rate [m/s, rad/s] and acceleration [m/s^2, rad/s^2] (float64).

        Returns
        -------
        tuple
            Leg lengths [m], velocities [m/s], accelerations [m/s^2], each (6,), the
            utilisation (3, 6) of stroke, velocity and acceleration (rows as in
            :class:`LimitUtilisation`) [-], and flags (int): 1 every leg output finite, 2 a
            utilisation above ``1 + 1e-9``, 4 a leg length outside the stroke.
        """
        legs, vel, acc, util = np.empty(6), np.empty(6), np.empty(6), np.empty((3, 6))
        flags = kernels.leg_demand(
            pose, pose_rate, pose_acc, self._b, self._h_minus_a, self._limits_array,
            legs, vel, acc, util,
        )  # fmt: skip
        return legs, vel, acc, util, flags

    # ---------------------------------------------------------------- limits
    def limit_utilisation(
        self,
        lengths: ArrayLike,
        velocities: ArrayLike | None = None,
        accelerations: ArrayLike | None = None,
    ) -> LimitUtilisation:
        """Per-leg fractions of stroke, velocity and acceleration limits.

        Parameters
        ----------
        lengths : array_like, shape (6,) or (N, 6)
            Leg lengths [m].
        velocities : array_like, same shape, optional
            Leg velocities [m/s].
        accelerations : array_like, same shape, optional
            Leg accelerations [m/s^2].

        Returns
        -------
        LimitUtilisation
            ``|l - l_mid| / half_stroke``, ``|l_dot| / max_velocity``,
            ``|l_ddot| / max_acceleration`` [-]; 1 means at the limit.
        """
        lim = self.limits
        ln = _as_pose_array(lengths, "lengths")
        stroke = np.abs(ln - lim.mid_length) / lim.half_stroke
        vel = acc = None
        if velocities is not None:
            v = _as_pose_array(velocities, "velocities")
            _check_same_shape(ln, v, "velocities")
            vel = np.abs(v) / lim.max_velocity
        if accelerations is not None:
            a = _as_pose_array(accelerations, "accelerations")
            _check_same_shape(ln, a, "accelerations")
            acc = np.abs(a) / lim.max_acceleration
        return LimitUtilisation(stroke, vel, acc)

    def violations(
        self,
        lengths: ArrayLike,
        velocities: ArrayLike | None = None,
        accelerations: ArrayLike | None = None,
    ) -> list[LimitViolation]:
        """List every (sample, leg, limit) beyond its limit; empty if all within.

        Parameters
        ----------
        lengths : array_like, shape (6,) or (N, 6)
            Leg lengths [m].
        velocities : array_like, same shape, optional
            Leg velocities [m/s].
        accelerations : array_like, same shape, optional
            Leg accelerations [m/s^2].

        Returns
        -------
        list of LimitViolation
            Ordered by sample, then limit kind, then leg.
        """
        lim = self.limits
        ln = _as_pose_array(lengths, "lengths")
        checks: list[tuple[LimitName, FloatArray, NDArray[np.bool_], float]] = [
            ("min_length", ln, ln < lim.min_length, lim.min_length),
            ("max_length", ln, ln > lim.max_length, lim.max_length),
        ]
        if velocities is not None:
            v = _as_pose_array(velocities, "velocities")
            _check_same_shape(ln, v, "velocities")
            checks.append(("velocity", v, np.abs(v) > lim.max_velocity, lim.max_velocity))
        if accelerations is not None:
            a = _as_pose_array(accelerations, "accelerations")
            _check_same_shape(ln, a, "accelerations")
            checks.append(
                ("acceleration", a, np.abs(a) > lim.max_acceleration, lim.max_acceleration)
            )
        out: list[tuple[int, int, int, LimitViolation]] = []
        for kind_idx, (kind, values, mask, bound) in enumerate(checks):
            for idx in np.argwhere(mask):
                sample = None if ln.ndim == 1 else int(idx[0])
                leg = int(idx[-1])
                viol = LimitViolation(leg, kind, float(values[tuple(idx)]), bound, sample)
                out.append((sample or 0, kind_idx, leg, viol))
        out.sort(key=lambda t: t[:3])
        return [t[3] for t in out]

    # ---------------------------------------------------------------- envelope
    def _stroke_margin(self, q: FloatArray) -> FloatArray:
        """max over legs of (l - max_length, min_length - l) [m]; <= 0 inside the stroke."""
        ln = self.leg_lengths(q)
        lim = self.limits
        return np.maximum(ln - lim.max_length, lim.min_length - ln).max(axis=-1)

    def single_axis_excursion(
        self, axis: int, direction: float, search_range: float | None = None, n_scan: int = 200
    ) -> float:
        """Largest excursion along one pose axis alone before a leg hits its stroke.

        Scans ``direction * s`` for ``s`` in ``[0, search_range]`` on ``n_scan`` points,
        then refines the first exit with Brent's method (to 1e-12).

        Parameters
        ----------
        axis : int
            Pose index 0..5 (surge, sway, heave, roll, pitch, yaw).
        direction : {+1, -1}
            Sign of the excursion.
        search_range : float, optional
            Upper bound of the search [m] or [rad]; default 3 m for translations and
            1.4 rad (80 deg, below the Euler singularity) for rotations.
        n_scan : int, optional
            Number of scan points (guards against skipping a narrow feasible gap).

        Returns
        -------
        float
            Signed excursion [m] or [rad] (sign of ``direction``); ``direction *
            search_range`` if no leg reaches its stroke within the range.
        """
        if axis not in range(6):
            raise ValueError(f"axis: got {axis!r}, expected an integer 0..5")
        if direction not in (1, -1):
            raise ValueError(f"direction: got {direction!r}, expected +1 or -1")
        rng = (3.0 if axis < 3 else 1.4) if search_range is None else float(search_range)
        s = np.linspace(0.0, rng, n_scan + 1)
        poses = np.zeros((s.size, 6))
        poses[:, axis] = direction * s
        margin = self._stroke_margin(poses)
        out = np.flatnonzero(margin >= 0.0)
        if out.size == 0:
            return direction * rng
        k = int(out[0])
        if k == 0:
            return 0.0
        pose = np.zeros(6)

        def g(x: float) -> float:
            pose[axis] = direction * x
            return float(self._stroke_margin(pose))

        root = optimize.brentq(g, s[k - 1], s[k], xtol=1e-12, rtol=4 * np.finfo(float).eps)
        return direction * float(root)

    def single_axis_envelope(self) -> FloatArray:
        """Single-axis excursion envelope (each axis alone, others at neutral).

        Returns
        -------
        ndarray, shape (6, 2)
            Row per pose axis (:data:`POSE_AXES` order), columns (negative, positive)
            excursion [m] for surge/sway/heave and [rad] for roll/pitch/yaw.
        """
        env = np.empty((6, 2))
        for axis in range(6):
            env[axis, 0] = self.single_axis_excursion(axis, -1)
            env[axis, 1] = self.single_axis_excursion(axis, +1)
        return env

    def single_axis_velocity_limits(self, pose: ArrayLike | None = None) -> FloatArray:
        """Largest rate along each pose axis alone before a leg hits ``max_velocity``.

        ``v_j = max_velocity / max_i |J_ij(pose)|``.

        Parameters
        ----------
        pose : array_like, shape (6,), optional
            Pose at which to evaluate [m, rad]; default neutral.

        Returns
        -------
        ndarray, shape (6,)
            [m/s] for surge/sway/heave, [rad/s] for roll/pitch/yaw (Euler rates).
        """
        q = np.zeros(6) if pose is None else _as_pose_array(pose, "pose")
        if q.shape != (6,):
            raise ValueError(f"pose: got shape {q.shape}, expected (6,)")
        return self.limits.max_velocity / np.abs(self.jacobian(q)).max(axis=0)

    def single_axis_acceleration_limits(self, pose: ArrayLike | None = None) -> FloatArray:
        """Largest acceleration along each pose axis alone, at rest, before a leg hits
        ``max_acceleration``: ``a_j = max_acceleration / max_i |J_ij(pose)|``.

        Parameters
        ----------
        pose : array_like, shape (6,), optional
            Pose at which to evaluate (at zero velocity) [m, rad]; default neutral.

        Returns
        -------
        ndarray, shape (6,)
            [m/s^2] for surge/sway/heave, [rad/s^2] for roll/pitch/yaw.
        """
        q = np.zeros(6) if pose is None else _as_pose_array(pose, "pose")
        if q.shape != (6,):
            raise ValueError(f"pose: got shape {q.shape}, expected (6,)")
        return self.limits.max_acceleration / np.abs(self.jacobian(q)).max(axis=0)

    # ---------------------------------------------------------------- symbolic
    def leg_lengths_symbolic(self, pose: Any) -> Any:
        """CasADi expression of the inverse kinematics, for optimisers.

        Same geometry arrays and formula as :meth:`leg_lengths`; the rotation matrix is
        the CasADi twin of :func:`cueing.frames.rotation_matrix` (numpy functions on
        CasADi symbols are not reliable, so it is spelled with ``casadi.cos/sin``; the
        tests check it against the numpy version).

        Parameters
        ----------
        pose : casadi.SX or casadi.MX or casadi.DM, 6 elements
            ``[x, y, z, roll, pitch, yaw]`` [m, rad].

        Returns
        -------
        casadi.SX or casadi.MX or casadi.DM, shape (6, 1)
            Leg lengths [m].
        """
        import casadi as ca  # lazy: the FMUs that use the numpy path need not load CasADi

        if isinstance(pose, list | tuple | np.ndarray):
            pose = ca.DM(np.asarray(pose, dtype=float).reshape(-1))
        if pose.numel() != 6:
            raise ValueError(f"pose: got {pose.numel()} elements, expected 6")
        if pose.shape != (6, 1):
            pose = ca.reshape(pose, 6, 1)
        cr, sr = ca.cos(pose[3]), ca.sin(pose[3])
        cp, sp = ca.cos(pose[4]), ca.sin(pose[4])
        cy, sy = ca.cos(pose[5]), ca.sin(pose[5])
        R = ca.vertcat(
            ca.horzcat(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
            ca.horzcat(sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
            ca.horzcat(-sp, cp * sr, cp * cr),
        )
        p = pose[0:3]
        legs = []
        for i in range(6):
            Li = p + ca.mtimes(R, ca.DM(self._b[i])) + ca.DM(self._h_minus_a[i])
            legs.append(ca.sqrt(ca.sumsqr(Li)))
        return ca.vertcat(*legs)


# ======================================================================================
# Default platform and its fit
# ======================================================================================
def _hexapod_from_parameters(params: dict[str, float]) -> Hexapod:
    geometry = HexapodGeometry.semi_regular(
        params["base_radius"],
        params["base_half_angle"],
        params["platform_radius"],
        params["platform_half_angle"],
        params["neutral_height"],
        base_pair_offset=params["base_pair_offset"],
        platform_joint_z=params.get("platform_joint_z", 0.0),
    )
    limits = ActuatorLimits(
        params["min_length"],
        params["max_length"],
        params["max_velocity"],
        params["max_acceleration"],
    )
    try:
        return Hexapod(geometry, limits)
    except ValueError as exc:
        if not str(exc).startswith("limits: neutral length"):
            raise
        # name the parameters (not the constructor argument): the neutral pose is
        # unreachable with this geometry and stroke
        raise ValueError(
            f"neutral_height (with min_length, max_length and the joint radii): "
            f"{str(exc).removeprefix('limits: ')}; expected a geometry whose neutral leg "
            "lengths lie strictly inside the stroke (an unreachable neutral pose)"
        ) from None


#: Names accepted by :func:`hexapod_from_parameters` (semi-regular geometry and limits).
PARAMETER_NAMES: tuple[str, ...] = (
    "base_radius",
    "base_half_angle",
    "platform_radius",
    "platform_half_angle",
    "neutral_height",
    "base_pair_offset",
    "platform_joint_z",
    "min_length",
    "max_length",
    "max_velocity",
    "max_acceleration",
)


def default_parameters() -> dict[str, float]:
    """The default platform's semi-regular geometry and limits (a new dict)."""
    return {k: float(_MOOG_6DOF2000E_FIT.get(k, 0.0)) for k in PARAMETER_NAMES}


def hexapod_from_parameters(overrides: dict[str, float] | None = None) -> Hexapod:
    """A semi-regular hexapod: the default platform with some parameters overridden.

    Parameters
    ----------
    overrides : dict, optional
        Any of :data:`PARAMETER_NAMES` [m, rad, m/s, m/s^2]; an unknown name raises
        ``ValueError`` naming it.
    """
    params = default_parameters()
    for key, value in (overrides or {}).items():
        if key not in params:
            raise ValueError(f"{key}: unknown hexapod parameter, expected one of {list(params)}")
        params[key] = float(value)
    return _hexapod_from_parameters(params)


def default_hexapod() -> Hexapod:
    """Moog 6DOF2000E look-alike (geometry and limits fitted to its published envelope).

    Returns
    -------
    Hexapod
        Built from the fitted constants ``_MOOG_6DOF2000E_FIT`` of this module; see
        :data:`MOOG_6DOF2000E_PUBLISHED` for the published targets and
        :func:`fit_default_geometry` for how the constants were obtained.
    """
    return _hexapod_from_parameters(_MOOG_6DOF2000E_FIT)


@dataclass(frozen=True)
class DefaultGeometryFit:
    """Result of :func:`fit_default_geometry`.

    Attributes
    ----------
    parameters : dict
        Fitted parameters (keys of ``_MOOG_6DOF2000E_FIT``) [m, rad, m/s, m/s^2].
    envelope : ndarray, shape (6, 2)
        Model single-axis envelope [m, rad].
    velocity_limits, acceleration_limits : ndarray, shape (6,)
        Model single-axis velocity / acceleration limits at neutral.
    residuals : dict
        Model minus published, per published quantity (same units as published).
    relative_residuals : ndarray
        The weighted relative residual vector that was minimised [-].
    cost : float
        ``0.5 * sum(relative_residuals**2)``.
    """

    parameters: dict[str, float]
    envelope: FloatArray
    velocity_limits: FloatArray
    acceleration_limits: FloatArray
    residuals: dict[str, Any]
    relative_residuals: FloatArray
    cost: float = field(default=0.0)


_FIT_KEYS = (
    "base_radius",
    "base_half_angle",
    "platform_radius",
    "platform_half_angle",
    "neutral_height",
    "platform_joint_z",
    "retraction",  # neutral_leg_length - min_length
    "extension",  # max_length - neutral_leg_length
    "max_velocity",
    "max_acceleration",
)


def _fit_params_to_dict(x: ArrayLike, base_pair_offset: float) -> dict[str, float]:
    rb, ab, rp, ap, h, zp, retr, ext, vmax, amax = (float(v) for v in np.asarray(x, dtype=float))
    geometry = HexapodGeometry.semi_regular(rb, ab, rp, ap, h, base_pair_offset, zp)
    d = geometry.platform_joints[0] + np.array([0.0, 0.0, h]) - geometry.base_joints[0]
    l0 = float(np.linalg.norm(d))
    return {
        "base_radius": rb,
        "base_half_angle": ab,
        "platform_radius": rp,
        "platform_half_angle": ap,
        "neutral_height": h,
        "platform_joint_z": zp,
        "base_pair_offset": base_pair_offset,
        "min_length": l0 - retr,
        "max_length": l0 + ext,
        "max_velocity": vmax,
        "max_acceleration": amax,
    }


def _published_arrays() -> tuple[FloatArray, FloatArray, FloatArray]:
    pub = MOOG_6DOF2000E_PUBLISHED
    env = np.array([pub["excursion"][k] for k in POSE_AXES], dtype=float)
    vel = np.array([pub["velocity"][k] for k in ("surge", "sway", "heave")])
    acc = np.array([pub["acceleration"][k] for k in ("surge", "sway")])
    return env, vel, acc


def _fit_evaluate(
    params: dict[str, float],
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Return (relative residuals, envelope, velocity limits, acceleration limits)."""
    hexa = _hexapod_from_parameters(params)
    env = hexa.single_axis_envelope()
    vel = hexa.single_axis_velocity_limits()
    acc = hexa.single_axis_acceleration_limits()
    env_pub, vel_pub, acc_pub = _published_arrays()
    r = np.concatenate(
        (
            (env / env_pub - 1.0).ravel(),
            vel[:3] / vel_pub - 1.0,
            acc[:2] / acc_pub - 1.0,
        )
    )
    return r, env, vel, acc


def fit_default_geometry(verbose: bool = False) -> DefaultGeometryFit:
    """Fit the semi-regular geometry and actuator limits to the Moog 6DOF2000E figures.

    Minimises, with :func:`scipy.optimize.least_squares` (bounded trust-region, finite
    difference Jacobian) from a deterministic set of starting points and both
    fore-aft orientations of the layout (``base_pair_offset`` 0 or 60 deg), the relative
    errors of: the 12 single-axis excursions (:meth:`Hexapod.single_axis_envelope`), the
    surge/sway/heave velocity limits and the surge/sway acceleration limits at neutral.
    Parameters: the radii and half-angles of base and platform joints, the neutral
    height, the height of the platform joints below the motion reference point, the leg
    retraction and extension from neutral (giving min/max leg length) and
    the leg velocity and acceleration limits. Takes about a minute; not run at import.
    Paste ``result.parameters`` into ``_MOOG_6DOF2000E_FIT`` to update the default.

    Parameters
    ----------
    verbose : bool, optional
        Print each start's cost.

    Returns
    -------
    DefaultGeometryFit
    """
    deg = math.radians
    lower = np.array([0.3, deg(2.0), 0.3, deg(2.0), 0.15, -1.0, 0.03, 0.03, 0.05, 0.5])
    upper = np.array([3.0, deg(55.0), 3.0, deg(55.0), 3.0, 1.0, 1.0, 1.0, 2.0, 30.0])
    starts = [
        np.array([1.2, deg(10.0), 0.9, deg(10.0), 1.0, 0.0, 0.2, 0.2, 0.4, 6.0]),
        np.array([1.2, deg(10.0), 0.9, deg(10.0), 1.0, -0.5, 0.2, 0.2, 0.4, 6.0]),
        np.array([2.0, deg(17.0), 1.5, deg(17.0), 1.8, -0.3, 0.3, 0.3, 0.4, 6.0]),
        np.array([1.0, deg(35.0), 0.8, deg(6.0), 0.6, -0.2, 0.2, 0.2, 0.4, 6.0]),
    ]

    best: tuple[float, FloatArray, float] | None = None
    for offset in (0.0, math.pi / 3.0):

        def fun(x: FloatArray, offset: float = offset) -> FloatArray:
            try:
                return _fit_evaluate(_fit_params_to_dict(x, offset))[0]
            except ValueError:  # infeasible geometry (e.g. singular): large residual
                return np.full(17, 10.0)

        for x0 in starts:
            sol = optimize.least_squares(
                fun, x0, bounds=(lower, upper), x_scale="jac", diff_step=1e-6, max_nfev=400
            )
            if verbose:
                start = np.round(x0[:6], 3)
                print(f"offset={math.degrees(offset):4.0f} deg start={start} cost={sol.cost:.3e}")
            if best is None or sol.cost < best[0]:
                best = (float(sol.cost), sol.x, offset)
    assert best is not None
    cost, x, offset = best
    params = _fit_params_to_dict(x, offset)
    r, env, vel, acc = _fit_evaluate(params)
    env_pub, vel_pub, acc_pub = _published_arrays()
    residuals = {
        "excursion": {
            k: (float(env[i, 0] - env_pub[i, 0]), float(env[i, 1] - env_pub[i, 1]))
            for i, k in enumerate(POSE_AXES)
        },
        "velocity": {
            k: float(vel[i] - vel_pub[i]) for i, k in enumerate(("surge", "sway", "heave"))
        },
        "acceleration": {k: float(acc[i] - acc_pub[i]) for i, k in enumerate(("surge", "sway"))},
    }
    return DefaultGeometryFit(params, env, vel, acc, residuals, r, cost)
