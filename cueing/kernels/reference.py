"""Numpy reference of every compiled kernel: same names, same signatures, same results.

This is the readable version of the per-sample arithmetic (the code the models ran before
the kernels were compiled); ``_ckernels.c`` spells the same formulas out in C and
``tests/test_kernels.py`` checks that both agree to 1e-12. The formulas are derived in the
module docstrings of :mod:`cueing.hexapod` (inverse kinematics, Jacobian, leg
accelerations), :mod:`cueing.platform` (servo loop, cab motion) and :mod:`cueing.safety`
(the exact checks of a candidate sample).

Conventions of every kernel: arrays are C-contiguous float64; outputs are written into
arrays the caller allocates (named ``*_out`` or listed last); the geometry is passed as
``b`` (platform joints, (6, 3)) and ``hma`` (``h e_z - a_i``, (6, 3)), the constant part of
the leg vector ``L_i = p + R b_i + (h e_z - a_i)``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..frames import euler_rate_matrix, euler_rate_matrix_derivative, rotation_matrix

FloatArray = NDArray[np.float64]

__all__ = [
    "forward_kinematics",
    "frobenius_distance",
    "kinematics",
    "leg_demand",
    "platform_step",
    "safety_evaluate",
    "solve6",
    "ss_step",
]

_P1 = np.eye(3)[:, [1, 2, 0]]
_P2 = np.eye(3)[:, [2, 0, 1]]


def kinematics(
    q: FloatArray,
    qd: FloatArray,
    b: FloatArray,
    hma: FloatArray,
    legs: FloatArray,
    J: FloatArray,
    c: FloatArray,
) -> None:
    """Exact leg lengths ``legs`` [m], Jacobian ``J`` (6, 6) and ``c = J_dot q_dot`` [m/s^2]
    (the leg accelerations at zero pose acceleration) at pose ``q`` with rate ``qd``.

    Leg velocities are ``J @ qd`` and leg accelerations ``J @ qdd + c``.
    """
    cr, sr = math.cos(q[3]), math.sin(q[3])
    cp, sp = math.cos(q[4]), math.sin(q[4])
    cy, sy = math.cos(q[5]), math.sin(q[5])
    R = np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )
    T = np.array([[1.0, 0.0, -sp], [0.0, cr, sr * cp], [0.0, -sr, cr * cp]])
    L = q[:3] + b @ R.T + hma
    ln = np.sqrt((L * L).sum(axis=1))
    u = L / ln[:, None]
    y = u @ R  # rows R^T u_i
    b1, b2 = b[:, [1, 2, 0]], b[:, [2, 0, 1]]
    rot = (b1 * (y @ _P2) - b2 * (y @ _P1)) @ T  # rows (b_i x R^T u_i)^T T
    rd, pd, yd = float(qd[3]), float(qd[4]), float(qd[5])
    w0, w1, w2 = rd - sp * yd, cr * pd + sr * cp * yd, -sr * pd + cr * cp * yd
    d0 = -cp * pd * yd  # T_dot @ euler_rates
    d1 = -sr * rd * pd + (cr * cp * rd - sr * sp * pd) * yd
    d2 = -cr * rd * pd + (-sr * cp * rd - cr * sp * pd) * yd
    W = np.array([[0.0, -w2, w1], [w2, 0.0, -w0], [-w1, w0, 0.0]])
    Wd = np.array([[0.0, -d2, d1], [d2, 0.0, -d0], [-d1, d0, 0.0]])
    Ld = qd[:3] + b @ (R @ W).T  # p_dot + R (w x b_i)
    Ldd = b @ (R @ (W @ W + Wd)).T  # R (w x (w x b_i) + w_dot x b_i)
    ld = (u * Ld).sum(axis=1)
    legs[:] = ln
    J[:, :3] = u
    J[:, 3:] = rot
    c[:] = (u * Ldd).sum(axis=1) + ((Ld * Ld).sum(axis=1) - ld * ld) / ln


def forward_kinematics(
    target: FloatArray,
    q0: FloatArray,
    b: FloatArray,
    hma: FloatArray,
    tol: float,
    max_iter: int,
    q_out: FloatArray,
) -> tuple[int, float]:
    """Damped Newton-Raphson forward kinematics from ``q0`` (see
    :meth:`cueing.hexapod.Hexapod.forward_kinematics`).

    Returns ``(status, err)``: status 0 converged (``max |l(q_out) - target| = err <=
    tol``), 1 no convergence (``q_out`` the last iterate), 2 singular Jacobian.
    """
    zero = np.zeros(6)
    legs, J, c = np.empty(6), np.empty((6, 6)), np.empty(6)
    q = np.array(q0, dtype=float)
    kinematics(q, zero, b, hma, legs, J, c)
    res = legs - target
    err = float(np.max(np.abs(res)))
    for _ in range(max_iter):
        if err <= tol:
            break
        try:
            step = np.linalg.solve(J, res)
        except np.linalg.LinAlgError:
            q_out[:] = q
            return 2, err
        # Backtracking on the residual norm keeps far-from-solution starts stable.
        alpha = 1.0
        for _ in range(30):
            q_new = q - alpha * step
            J_new, l_new = np.empty((6, 6)), np.empty(6)
            kinematics(q_new, zero, b, hma, l_new, J_new, c)
            res_new = l_new - target
            err_new = float(np.max(np.abs(res_new)))
            if err_new < err or err_new <= tol:
                break
            alpha *= 0.5
        else:
            break
        q, J, res, err = q_new, J_new, res_new, err_new
    q_out[:] = q
    return (0 if err <= tol else 1), err


def leg_demand(
    q: FloatArray,
    qd: FloatArray,
    qdd: FloatArray,
    b: FloatArray,
    hma: FloatArray,
    limits: FloatArray,
    legs: FloatArray,
    vel: FloatArray,
    acc: FloatArray,
    util: FloatArray,
) -> int:
    """Leg lengths, velocities and accelerations of a pose demand, and their utilisation.

    ``limits = (min_length, max_length, max_velocity, max_acceleration)``; ``util`` (3, 6):
    ``|l - l_mid| / half_stroke``, ``|l_dot| / max_velocity``, ``|l_ddot| /
    max_acceleration`` (as :meth:`cueing.hexapod.Hexapod.limit_utilisation`). Returns flags:
    1 every leg output finite, 2 a utilisation above ``1 + 1e-9``, 4 a leg length outside
    ``[min_length, max_length]``. A non-finite input gives non-finite outputs.
    """
    J, c = np.empty((6, 6)), np.empty(6)
    with np.errstate(all="ignore"):
        kinematics(q, qd, b, hma, legs, J, c)
        vel[:] = J @ qd
        acc[:] = J @ qdd + c
        lo, hi, vmax, amax = (float(x) for x in limits)
        util[0] = np.abs(legs - 0.5 * (lo + hi)) / (0.5 * (hi - lo))
        util[1] = np.abs(vel) / vmax
        util[2] = np.abs(acc) / amax
        finite = bool(np.isfinite(legs).all() and np.isfinite(vel).all() and np.isfinite(acc).all())
        over = bool(np.any(util > 1.0 + 1e-9))
        outside = bool(np.any((legs < lo) | (legs > hi)))
    return int(finite) | (int(over) << 1) | (int(outside) << 2)


def platform_step(
    l_d: FloatArray,
    v_d: FloatArray,
    a_d: FloatArray,
    length: FloatArray,
    velocity: FloatArray,
    pose: FloatArray,
    params: FloatArray,
    b: FloatArray,
    hma: FloatArray,
    l_out: FloatArray,
    v_out: FloatArray,
    a_out: FloatArray,
    pose_out: FloatArray,
    rate_out: FloatArray,
    acc_out: FloatArray,
    cab_out: FloatArray,
    sat_out: FloatArray,
) -> tuple[int, int]:
    """One sample of :class:`cueing.platform.MotionSystem` (see its module docstring).

    ``params = (bandwidth, damping, feedforward, dt, min_length, max_length,
    max_velocity, max_acceleration, r_x, r_y, r_z, g)``. Servo loops from the leg state
    ``(length, velocity)`` to the new leg state ``(l_out, v_out, a_out)``, forward
    kinematics from ``pose`` (tolerance 1e-12 m, 50 iterations), the pose rate and
    acceleration from the leg Jacobian, the cab's specific force at the head offset ``r``
    and angular velocity (``cab_out``), ``sat_out`` 1.0 where an actuator saturated.

    Returns ``(status, end_stop_hits)``: status 0 ok, 1 forward kinematics did not
    converge, 2 singular Jacobian in it, 3 singular Jacobian at the new pose (the outputs
    are then undefined).
    """
    bw, zeta, kff, dt, l_min, l_max, v_max, a_max = (float(x) for x in params[:8])
    r, g = params[8:11], float(params[11])
    w = 2.0 * math.pi * bw
    a_cmd = kff * a_d + 2.0 * zeta * w * (kff * v_d - velocity) + w * w * (l_d - length)
    a = np.clip(a_cmd, -a_max, a_max)
    v_new = np.clip(velocity + a * dt, -v_max, v_max)
    l_new = length + v_new * dt
    stop = (l_new < l_min) | (l_new > l_max)
    hits = int(stop.sum())
    if hits:
        l_new = np.clip(l_new, l_min, l_max)
        v_new = np.where(stop, 0.0, v_new)
    sat_out[:] = (np.abs(a_cmd) > a_max) | (np.abs(velocity + a * dt) > v_max) | stop
    a_out[:] = (v_new - velocity) / dt
    v_out[:] = v_new
    l_out[:] = l_new

    status, _ = forward_kinematics(l_out, pose, b, hma, 1e-12, 50, pose_out)
    if status:
        return status, hits
    legs, J, c = np.empty(6), np.empty((6, 6)), np.empty(6)
    kinematics(pose_out, np.zeros(6), b, hma, legs, J, c)
    try:
        rate_out[:] = np.linalg.solve(J, v_out)
        kinematics(pose_out, rate_out, b, hma, legs, np.empty((6, 6)), c)  # c: bias J_dot q_dot
        acc_out[:] = np.linalg.solve(J, a_out - c)
    except np.linalg.LinAlgError:
        return 3, hits

    roll, pitch, yaw = pose_out[3:]
    rates = rate_out[3:]
    T = euler_rate_matrix(roll, pitch)
    T_dot = euler_rate_matrix_derivative(roll, pitch, rates[0], rates[1])
    omega = T @ rates
    alpha = T_dot @ rates + T @ acc_out[3:]
    R = rotation_matrix(roll, pitch, yaw)
    a_head = acc_out[:3] + R @ (np.cross(alpha, r) + np.cross(omega, np.cross(omega, r)))
    cab_out[:3] = R.T @ (a_head + np.array([0.0, 0.0, g]))
    cab_out[3:] = omega
    return 0, hits


def ss_step(M: FloatArray, x: FloatArray, u: FloatArray, x_out: FloatArray, y: FloatArray) -> None:
    """One step of a discrete state-space system: ``[x_out; y] = M @ [x; u]`` with ``M =
    [[A, B], [C, D]]`` of shape ``(n + p, n + m)``."""
    n = x.shape[0]
    z = M @ np.concatenate((x, u))
    x_out[:] = z[:n]
    y[:] = z[n:]


def safety_evaluate(
    q: FloatArray,
    qd: FloatArray,
    qdd: FloatArray,
    l_prev: FloatArray,
    w_prev: FloatArray,
    b: FloatArray,
    hma: FloatArray,
    params: FloatArray,
    legs: FloatArray,
    v: FloatArray,
    w: FloatArray,
    J: FloatArray,
    c: FloatArray,
) -> int:
    """The leg-limit checks of one candidate sample of :class:`cueing.safety.SafetyLayer`.

    ``params = (dt, min_length, max_length, max_velocity, max_acceleration, a_stop)``;
    ``l_prev``, ``w_prev`` the leg lengths and finite-difference leg velocities of the
    last emitted sample. Fills the exact leg lengths, ``v = J qd``, ``w = (legs - l_prev) /
    dt``, ``J`` and ``c = J_dot q_dot``; returns 1 when the sample keeps the stroke, both
    velocity limits, both acceleration limits and the stopping condition, 0 when not, -1
    (outputs untouched) when ``q``, ``qd`` or ``qdd`` is not finite.
    """
    if not (np.isfinite(q).all() and np.isfinite(qd).all() and np.isfinite(qdd).all()):
        return -1
    dt, l_min, l_max, vm, am, a_stop = (float(x) for x in params)
    kinematics(q, qd, b, hma, legs, J, c)
    v[:] = J @ qd
    acc = J @ qdd + c
    w[:] = (legs - l_prev) / dt
    fd_acc = (w - w_prev) / dt
    d = np.where(w >= 0.0, l_max - legs, legs - l_min)
    return int(
        bool(
            legs.min() >= l_min
            and legs.max() <= l_max
            and np.abs(v).max() <= vm
            and np.abs(w).max() <= vm
            and np.abs(acc).max() <= am
            and np.abs(fd_acc).max() <= am
            and (2.0 * a_stop * d - w * w).min() >= 0.0
        )
    )


def frobenius_distance(A: FloatArray, B: FloatArray) -> float:
    """``||A - B||_F`` of two (6, 6) arrays."""
    d = A - B
    return math.sqrt(float(np.einsum("ij,ij->", d, d)))


def solve6(A: FloatArray, b: FloatArray, x: FloatArray) -> int:
    """``x = A^-1 b`` for a (6, 6) ``A``; returns 0, or -1 (``x`` untouched) if ``A`` is
    singular (where :func:`numpy.linalg.solve` raises ``LinAlgError``)."""
    try:
        x[:] = np.linalg.solve(A, b)
    except np.linalg.LinAlgError:
        return -1
    return 0
