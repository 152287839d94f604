"""What the simulator driver perceives, in six channels, from the platform's motion.

The one perception model every optimal cueing method (MPC, LQG, NOC) plans against: the
platform pose, pose rate and pose acceleration give the motion stimulus at the driver's head
(the cab specific force and angular velocity), and the vestibular model
(:mod:`cueing.vestibular`: three otoliths, three canals) turns it into the perceived
specific force and angular velocity that are compared with the car driver's.

Cab stimulus (:func:`cab_stimulus`)
    Pose ``q = [x, y, z, phi, theta, psi]`` [m, rad] (ISO 8855 axes, Z-Y-X Euler angles of
    :mod:`cueing.frames`), pose rate ``q'`` (the Euler-angle *rates*, not body rates) and
    pose acceleration ``q''``. With ``R = R(phi, theta, psi)`` (body to inertial) and the
    Euler-rate matrix ``T(phi, theta)``::

        omega = T eta'                              body angular velocity [rad/s]
        alpha = T' eta' + T eta''                   body angular acceleration [rad/s^2]
        f     = R^T (p'' + [0, 0, g]) + alpha x r + omega x (omega x r)

    ``eta = [phi, theta, psi]``, ``p = [x, y, z]``, ``r`` the head offset from the pose
    reference point in the cab frame [m], ``g`` = :data:`~cueing.frames.STANDARD_GRAVITY`.
    ``f = R^T (a - g_vec)`` with ``g_vec = [0, 0, -g]`` is the specific force of DESIGN.md
    (``f_z = +g`` at rest), expressed in cab axes: the gravity term ``R^T [0, 0, g]`` is the
    *tilt*. A platform pitched by ``theta`` (nose down for ``theta > 0``, ISO 8855) and held
    there gives ``f_x = -g sin(theta)``, the sign of braking; rolled by ``phi`` (right side
    down), ``f_y = +g sin(phi) cos(theta)``, the sign of a left turn
    (:func:`cueing.frames.gravity_specific_force_body`). Because the tilt is inside ``f``,
    an optimiser that minimises the perceived-``f`` error finds tilt coordination by itself;
    the tilt *rate* it may use is bounded by :data:`TILT_RATE_THRESHOLD`.

    The same formula as :meth:`cueing.platform.MotionSystem._update_cab` (the platform
    model's cab outputs; the tests check the two agree), written once on scalar
    components so that it evaluates on numpy arrays (shape ``(6,)`` or ``(N, 6)``) and on
    CasADi symbols (``SX``/``MX``/``DM`` with 6 elements) alike, for the NOC's transcription.

Linearisation (:func:`linearise`)
    About an operating point ``(q0, q0', q0'')`` (by default at rest at ``q0``), for a chosen
    subset of the pose freedoms (the others held at ``q0``), the stimulus is
    ``s = s0 + S_q dq + S_qd dq' + S_qdd dq''`` with the Jacobians from CasADi's algorithmic
    differentiation of :func:`cab_stimulus` (exact, no finite differences). Put in series
    with the vestibular model of the chosen perceived channels
    (:func:`cueing.vestibular.vestibular_ss`), it is the linear state-space model::

        states  [vestibular states of the channels, dq_F, dq'_F]
        inputs  dq''_F                                    (pose accelerations of the freedoms)
        outputs perceived stimulus deviation, the channels in :data:`~cueing.vestibular.
                CHANNELS` order given

        d/dt x_v = A_v x_v + B_v (S_q dq + S_qd dq' + S_qdd dq'')
        d/dt dq  = dq',  d/dt dq' = dq''
        y        = C_v x_v                                (D = 0: the model is strictly proper)

    in deviation variables; the operating stimulus ``s0`` (gravity at the tilt of ``q0``
    among others) is returned beside it (:class:`LinearPerception`): the vestibular model
    being linear, the perceived stimulus is ``y`` plus the vestibular response to ``s0``.
    At rest, the gravity tilt appears in ``S_q`` (the columns of roll and pitch: ``df_y /
    dphi = +g``, ``df_x / dtheta = -g`` about the level pose), and ``S_qdd`` holds ``R^T`` for the
    translations and the lever arm ``-[r]x T`` plus ``T`` (canals) for the rotations.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import control
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .frames import STANDARD_GRAVITY
from .hexapod import POSE_AXES
from .vestibular import (
    CHANNELS,
    OUTPUT_NAMES,
    REID_NAHON_1985,
    TILT_RATE_THRESHOLD,
    VestibularParameters,
    vestibular_ss,
)

__all__ = [
    "CHANNELS",
    "FREEDOMS",
    "TILT_RATE_THRESHOLD",
    "LinearPerception",
    "cab_stimulus",
    "freedom_indices",
    "linearise",
    "stimulus_jacobians",
]

FloatArray = NDArray[np.float64]

#: Pose freedoms in pose-vector order (:data:`cueing.hexapod.POSE_AXES`).
FREEDOMS: tuple[str, ...] = POSE_AXES


def _is_casadi(x: Any) -> bool:
    return type(x).__module__.startswith("casadi")


def _components(v: Any, name: str, casadi: bool) -> list[Any]:
    """The six components of a pose-like vector (numpy: last axis; CasADi: elements)."""
    if casadi:
        if v.numel() != 6:
            raise ValueError(f"{name}: got {v.numel()} elements, expected 6")
        return [v[i] for i in range(6)]
    if v.shape[-1:] != (6,):
        raise ValueError(f"{name}: got shape {v.shape}, expected (6,) or (N, 6)")
    return [v[..., i] for i in range(6)]


def cab_stimulus(
    pose: Any, pose_rate: Any, pose_acceleration: Any, head_offset: ArrayLike | None = None
) -> tuple[Any, Any]:
    """Cab specific force and body angular velocity at the driver's head.

    See the module notes, "Cab stimulus", for the formula and sign conventions.

    Parameters
    ----------
    pose, pose_rate, pose_acceleration : array_like of shape (6,) or (N, 6), or CasADi
        ``[x, y, z, roll, pitch, yaw]`` [m, rad], its rate [m/s, rad/s] (Euler-angle rates)
        and acceleration [m/s^2, rad/s^2]. numpy arrays (any leading shape) or CasADi
        ``SX``/``MX``/``DM`` of 6 elements (all three of the same kind).
    head_offset : array_like of shape (3,), optional
        Driver's head from the pose reference point, cab frame [m]; zero if omitted.

    Returns
    -------
    specific_force, angular_velocity
        numpy arrays of shape ``(..., 3)`` [m/s^2], [rad/s], or CasADi ``(3, 1)``
        expressions.
    """
    casadi = any(_is_casadi(v) for v in (pose, pose_rate, pose_acceleration))
    if casadi:
        import casadi as ca  # lazy: the FMUs that only use numpy need not load CasADi

        def as_ca(v: Any) -> Any:
            if _is_casadi(v):
                return v
            return ca.DM(np.asarray(v, dtype=float).reshape(-1))

        pose, pose_rate, pose_acceleration = (
            as_ca(v) for v in (pose, pose_rate, pose_acceleration)
        )
        sin: Any = ca.sin
        cos: Any = ca.cos
    else:
        pose, pose_rate, pose_acceleration = (
            np.asarray(v, dtype=float) for v in (pose, pose_rate, pose_acceleration)
        )
        sin, cos = np.sin, np.cos
    q = _components(pose, "pose", casadi)
    qd = _components(pose_rate, "pose_rate", casadi)
    qdd = _components(pose_acceleration, "pose_acceleration", casadi)
    if head_offset is None:
        r = (0.0, 0.0, 0.0)
    else:
        ra = np.asarray(head_offset, dtype=float)
        if ra.shape != (3,) or not np.all(np.isfinite(ra)):
            raise ValueError(f"head_offset: got {head_offset!r}, expected 3 finite values [m]")
        r = (float(ra[0]), float(ra[1]), float(ra[2]))

    cr, sr = cos(q[3]), sin(q[3])
    cp, sp = cos(q[4]), sin(q[4])
    cy, sy = cos(q[5]), sin(q[5])
    dr, dp, dy = qd[3], qd[4], qd[5]
    # omega = T eta' (cueing.frames.euler_rate_matrix)
    wx = dr - sp * dy
    wy = cr * dp + sr * cp * dy
    wz = -sr * dp + cr * cp * dy
    # alpha = T' eta' + T eta'' (cueing.frames.euler_rate_matrix_derivative)
    ddr, ddp, ddy = qdd[3], qdd[4], qdd[5]
    ax_ = ddr - sp * ddy - cp * dp * dy
    ay_ = cr * ddp + sr * cp * ddy - sr * dr * dp + (cr * cp * dr - sr * sp * dp) * dy
    az_ = -sr * ddp + cr * cp * ddy - cr * dr * dp + (-sr * cp * dr - cr * sp * dp) * dy
    # R^T (p'' + [0, 0, g]), R = Rz Ry Rx (cueing.frames.rotation_matrix)
    vx, vy, vz = qdd[0], qdd[1], qdd[2] + STANDARD_GRAVITY
    r11, r12, r13 = cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr
    r21, r22, r23 = sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr
    r31, r32, r33 = -sp, cp * sr, cp * cr
    fx = r11 * vx + r21 * vy + r31 * vz
    fy = r12 * vx + r22 * vy + r32 * vz
    fz = r13 * vx + r23 * vy + r33 * vz
    if r != (0.0, 0.0, 0.0):
        rx, ry, rz = r
        # alpha x r
        fx = fx + (ay_ * rz - az_ * ry)
        fy = fy + (az_ * rx - ax_ * rz)
        fz = fz + (ax_ * ry - ay_ * rx)
        # omega x (omega x r) = omega (omega . r) - r |omega|^2
        wr = wx * rx + wy * ry + wz * rz
        w2 = wx * wx + wy * wy + wz * wz
        fx = fx + (wx * wr - rx * w2)
        fy = fy + (wy * wr - ry * w2)
        fz = fz + (wz * wr - rz * w2)
    if casadi:
        return ca.vertcat(fx, fy, fz), ca.vertcat(wx, wy, wz)
    zero = np.zeros(np.shape(q[0]))  # the components broadcast to the leading shape

    def stack(a: Any, b: Any, c: Any) -> FloatArray:
        return np.stack([a + zero, b + zero, c + zero], axis=-1)

    return stack(fx, fy, fz), stack(wx, wy, wz)


def freedom_indices(freedoms: Sequence[str | int] | None) -> tuple[int, ...]:
    """Validate a selection of pose freedoms (names of :data:`FREEDOMS` or indices 0..5).

    ``None`` selects all six. Returned in pose-vector order, without repeats.
    """
    if freedoms is None:
        return tuple(range(6))
    if isinstance(freedoms, (str, bytes)) or not isinstance(freedoms, Sequence):
        raise ValueError(f"freedoms: got {freedoms!r}, expected a sequence of {FREEDOMS}")
    out: list[int] = []
    for f in freedoms:
        if isinstance(f, str) and f in FREEDOMS:
            i = FREEDOMS.index(f)
        elif isinstance(f, (int, np.integer)) and not isinstance(f, bool) and 0 <= f < 6:
            i = int(f)
        else:
            raise ValueError(f"freedoms: got {f!r}, expected one of {FREEDOMS} or 0..5")
        if i in out:
            raise ValueError(f"freedoms: {FREEDOMS[i]!r} selected twice")
        out.append(i)
    if not out:
        raise ValueError("freedoms: got an empty selection, expected at least one freedom")
    return tuple(sorted(out))


@functools.lru_cache(maxsize=16)
def _jacobian_function(head_offset: tuple[float, float, float]) -> Any:
    """CasADi function (q, q', q'') -> (s, ds/dq, ds/dq', ds/dq''), s = [f; omega]."""
    import casadi as ca

    q, qd, qdd = ca.SX.sym("q", 6), ca.SX.sym("qd", 6), ca.SX.sym("qdd", 6)
    f, w = cab_stimulus(q, qd, qdd, np.array(head_offset))
    s = ca.vertcat(f, w)
    return ca.Function(
        "cab_stimulus_jacobians",
        [q, qd, qdd],
        [s, ca.jacobian(s, q), ca.jacobian(s, qd), ca.jacobian(s, qdd)],
    )


def _head_tuple(head_offset: ArrayLike | None) -> tuple[float, float, float]:
    if head_offset is None:
        return (0.0, 0.0, 0.0)
    r = np.asarray(head_offset, dtype=float)
    if r.shape != (3,) or not np.all(np.isfinite(r)):
        raise ValueError(f"head_offset: got {head_offset!r}, expected 3 finite values [m]")
    return (float(r[0]), float(r[1]), float(r[2]))


def _point(value: ArrayLike | None, name: str) -> FloatArray:
    if value is None:
        return np.zeros(6)
    v = np.asarray(value, dtype=float)
    if v.shape != (6,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name}: got {value!r}, expected 6 finite numbers")
    return v


def stimulus_jacobians(
    pose: ArrayLike,
    pose_rate: ArrayLike | None = None,
    pose_acceleration: ArrayLike | None = None,
    head_offset: ArrayLike | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Cab stimulus and its exact Jacobians at one operating point.

    Parameters
    ----------
    pose : array_like of shape (6,)
        Operating pose [m, rad].
    pose_rate, pose_acceleration : array_like of shape (6,), optional
        Operating pose rate and acceleration; zero (at rest) if omitted.
    head_offset : array_like of shape (3,), optional
        Driver's head from the pose reference point, cab frame [m].

    Returns
    -------
    s0 : numpy.ndarray of shape (6,)
        Stimulus ``[f_x, f_y, f_z, omega_x, omega_y, omega_z]`` [m/s^2, rad/s].
    S_q, S_qd, S_qdd : numpy.ndarray of shape (6, 6)
        ``ds/dq``, ``ds/dq'``, ``ds/dq''`` (rows: stimulus channels, columns: freedoms).
    """
    fun = _jacobian_function(_head_tuple(head_offset))
    out = fun(
        _point(pose, "pose"),
        _point(pose_rate, "pose_rate"),
        _point(pose_acceleration, "pose_acceleration"),
    )
    s0, sq, sqd, sqdd = (np.array(o, dtype=float) for o in out)
    return s0.reshape(6), sq, sqd, sqdd


@dataclass(frozen=True)
class LinearPerception:
    """A linearised perception model (see :func:`linearise`).

    Attributes
    ----------
    sys : control.StateSpace
        Continuous model in deviation variables: inputs the pose accelerations of
        ``freedoms`` (named ``"<freedom>_acc"``), states the vestibular states of
        ``channels`` then ``"<freedom>"`` (pose deviation) and ``"<freedom>_rate"`` for each
        freedom, outputs the perceived channels (``"f_x_perceived"`` ...).
    freedoms : tuple of str
        The free pose coordinates, pose-vector order; the others are held at ``pose``.
    channels : tuple of str
        The perceived channels (:data:`~cueing.vestibular.CHANNELS` names).
    pose, pose_rate, pose_acceleration : numpy.ndarray of shape (6,)
        The operating point [m, rad, ...].
    stimulus : numpy.ndarray of shape (6,)
        Cab stimulus at the operating point, all six channels [m/s^2, rad/s].
    n_vestibular : int
        Number of vestibular states (the first states of ``sys``).
    """

    sys: control.StateSpace
    freedoms: tuple[str, ...]
    channels: tuple[str, ...]
    pose: FloatArray
    pose_rate: FloatArray
    pose_acceleration: FloatArray
    stimulus: FloatArray
    n_vestibular: int


def linearise(
    pose: ArrayLike | None = None,
    freedoms: Sequence[str | int] | None = None,
    channels: Sequence[str | int] | None = None,
    pose_rate: ArrayLike | None = None,
    pose_acceleration: ArrayLike | None = None,
    head_offset: ArrayLike | None = None,
    params: VestibularParameters = REID_NAHON_1985,
) -> LinearPerception:
    """Linear model from pose accelerations to perceived motion, about an operating point.

    See the module notes, "Linearisation".

    Parameters
    ----------
    pose : array_like of shape (6,), optional
        Operating pose [m, rad]; neutral (zeros) if omitted.
    freedoms : sequence of str or int, optional
        Free pose coordinates (:data:`FREEDOMS` names or indices); default all six.
    channels : sequence of str or int, optional
        Perceived channels (:data:`~cueing.vestibular.CHANNELS` names or indices), in that
        order; default all six.
    pose_rate, pose_acceleration : array_like of shape (6,), optional
        Operating rate and acceleration; zero (at rest) if omitted.
    head_offset : array_like of shape (3,), optional
        Driver's head from the pose reference point, cab frame [m].
    params : VestibularParameters
        Vestibular parameter set, default :data:`~cueing.vestibular.REID_NAHON_1985`.

    Returns
    -------
    LinearPerception
    """
    q0 = _point(pose, "pose")
    qd0 = _point(pose_rate, "pose_rate")
    qdd0 = _point(pose_acceleration, "pose_acceleration")
    idx = freedom_indices(freedoms)
    vest = vestibular_ss(params, channels)
    ch = tuple(CHANNELS.index(name) for name in vest.input_labels)
    s0, sq, sqd, sqdd = stimulus_jacobians(q0, qd0, qdd0, head_offset)
    rows = list(ch)
    cols = list(idx)
    av, bv, cv = np.asarray(vest.A), np.asarray(vest.B), np.asarray(vest.C)
    nv, nf = av.shape[0], len(idx)
    n = nv + 2 * nf
    a = np.zeros((n, n))
    b = np.zeros((n, nf))
    c = np.zeros((len(ch), n))
    a[:nv, :nv] = av
    a[:nv, nv : nv + nf] = bv @ sq[np.ix_(rows, cols)]
    a[:nv, nv + nf :] = bv @ sqd[np.ix_(rows, cols)]
    a[nv : nv + nf, nv + nf :] = np.eye(nf)
    b[:nv] = bv @ sqdd[np.ix_(rows, cols)]
    b[nv + nf :] = np.eye(nf)
    c[:, :nv] = cv
    names = [FREEDOMS[i] for i in idx]
    sys = control.ss(
        a,
        b,
        c,
        np.zeros((len(ch), nf)),
        inputs=[f"{f}_acc" for f in names],
        outputs=[OUTPUT_NAMES[i] for i in ch],
        states=list(vest.state_labels) + names + [f"{f}_rate" for f in names],
        name="perception",
    )
    return LinearPerception(
        sys=sys,
        freedoms=tuple(names),
        channels=tuple(CHANNELS[i] for i in ch),
        pose=q0,
        pose_rate=qd0,
        pose_acceleration=qdd0,
        stimulus=s0,
        n_vestibular=nv,
    )
