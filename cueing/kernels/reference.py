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

from ..frames import (
    euler_rate_matrix,
    euler_rate_matrix_derivative,
    euler_rates_from_angular_velocity,
    rotation_matrix,
)

FloatArray = NDArray[np.float64]

__all__ = [
    "all_finite",
    "classical_advance",
    "forward_kinematics",
    "frobenius_distance",
    "kinematics",
    "leg_demand",
    "motion_sample",
    "mpc_advance",
    "mpc_leg_rows",
    "platform_step",
    "safety_bounds",
    "safety_candidate",
    "safety_evaluate",
    "safety_limit",
    "safety_regular",
    "safety_report",
    "safety_track",
    "sigma_min",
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


def safety_track(
    q_d: FloatArray,
    qd_d: FloatArray,
    qdd_d: FloatArray,
    q: FloatArray,
    qd: FloatArray,
    params: FloatArray,
    a_ref: FloatArray,
) -> int:
    """Consistency test and tracking reference of :meth:`cueing.safety.SafetyLayer.step`.

    ``params = (dt, kq, kv, consistency_tol)``; ``(q, qd)`` the tracked state. Returns -1
    when the demand is not finite (``a_ref`` untouched), else 1 when it is consistent
    (``max|e_q|, max|e_v| <= tol``) and 0 when not, with ``a_ref = qdd_d + kq e_q + kv e_v``.
    """
    finite = bool(np.all(np.isfinite(q_d)) and np.all(np.isfinite(qd_d)))
    if not (finite and bool(np.all(np.isfinite(qdd_d)))):
        return -1
    dt, kq, kv, tol = (float(x) for x in params)
    qd_pred = qd + qdd_d * dt
    e_v = qd_d - qd_pred
    e_q = q_d - (q + qd_pred * dt)
    a_ref[:] = qdd_d + kq * e_q + kv * e_v
    return int(bool(np.max(np.abs(e_q)) <= tol and np.max(np.abs(e_v)) <= tol))


def safety_bounds(
    legs: FloatArray,
    w: FloatArray,
    J: FloatArray,
    c: FloatArray,
    a_ref: FloatArray,
    params: FloatArray,
    lam_ref: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    lam_b: FloatArray,
) -> tuple[int, int]:
    """Per-leg admissible leg-acceleration interval of :meth:`cueing.safety.SafetyLayer._limit`.

    ``params = (dt, min_length, max_length, length_margin, a_sp, v_plan, a_plan,
    a_brake)``; ``(legs, w)`` the leg state, ``J``, ``c`` its Jacobian and ``J_dot q_dot``.
    Fills ``lam_ref = J a_ref + c``, the interval ``[lo, hi]`` (one-step leg model: ``|lam|
    <= a_plan``, ``|v'| <= v_plan``, stopping distance at the next sample; widened to hold
    the brake) and the leg brake ``lam_b``. Returns ``(within, hits)``: ``within`` 1 when
    ``lam_ref`` is inside the interval; ``hits`` a bit mask of the limit kinds the
    reference breaks (bits 0-5 acceleration, 6-11 velocity, 12-17 stroke, by leg).
    """
    dt, l_min, l_max, margin, a_sp, v_plan, a_plan, a_brake = (float(x) for x in params)
    lam_ref[:] = J @ a_ref + c
    d_up = np.maximum(l_max - margin - legs, 0.0)
    d_dn = np.maximum(legs - l_min - margin, 0.0)
    ad = a_sp * dt
    cap_up = -ad + np.sqrt(ad * ad + 2.0 * a_sp * d_up)
    cap_dn = -ad + np.sqrt(ad * ad + 2.0 * a_sp * d_dn)
    vhi = np.minimum(v_plan, cap_up)
    vlo = np.maximum(-v_plan, -cap_dn)
    lo_ = np.maximum(-a_plan, (vlo - w) / dt)
    hi_ = np.minimum(a_plan, (vhi - w) / dt)
    lam_b[:] = -np.sign(w) * np.minimum(a_brake, np.abs(w) / dt)
    lo[:] = np.minimum(lo_, lam_b)
    hi[:] = np.maximum(hi_, lam_b)
    v_ref = w + lam_ref * dt
    hit_acc = np.abs(lam_ref) > a_plan
    hit_vel = np.abs(v_ref) > v_plan
    hit_str = (v_ref > cap_up) | (v_ref < -cap_dn)
    bits = np.concatenate((hit_acc, hit_vel, hit_str))
    hits = int(sum(1 << i for i in np.flatnonzero(bits)))
    within = bool(np.all(lam_ref >= lo) and np.all(lam_ref <= hi))
    return int(within), hits


def safety_report(
    acc: FloatArray,
    pose: FloatArray,
    qdd_d: FloatArray,
    q_d: FloatArray,
    J: FloatArray,
    c: FloatArray,
    lam_ref: FloatArray,
    corr: FloatArray,
    leg_corr: FloatArray,
    dev: FloatArray,
    max_corr: FloatArray,
    max_dev: FloatArray,
) -> float:
    """Corrections of a limited sample (:meth:`cueing.safety.SafetyLayer._limit`'s report).

    ``corr = acc - qdd_d``, ``leg_corr = J acc + c - lam_ref``, ``dev = pose - q_d``;
    ``max_corr``, ``max_dev`` raised in place to ``|corr|``, ``|dev|``. Returns
    ``max |leg_corr|``.
    """
    corr[:] = acc - qdd_d
    leg_corr[:] = (J @ acc + c) - lam_ref
    dev[:] = pose - q_d
    np.maximum(max_corr, np.abs(corr), out=max_corr)
    np.maximum(max_dev, np.abs(dev), out=max_dev)
    return float(np.max(np.abs(leg_corr)))


def classical_advance(
    y: FloatArray,
    state: FloatArray,
    params: FloatArray,
    state_out: FloatArray,
    pose: FloatArray,
    velocity: FloatArray,
    acceleration: FloatArray,
) -> None:
    """The per-sample part of :class:`cueing.algorithms.classical.ClassicalWashout` after
    the filter product (tilt coordination, Euler-rate conversion, midpoint integration).

    ``y`` (17,) the filter outputs of the sample; ``state = (tilt[2], tilt_rate[2],
    euler_hp[3], euler_rate_hp[3])`` and ``state_out`` the state after it (may be the same
    array); ``params = (dt, enable_tilt, tilt_angle_limit, tilt_rate_limit, tilt_gain,
    tilt_rate_step, tilt_acceleration_limit, g, initial_pose[6])``. Writes the demand.
    """
    dt, enable, lim, rate_limit, gain, rate_step, acc_limit, g = (float(x) for x in params[:8])
    pose0 = np.array(params[8:14])
    old = np.array(state)
    tilt, tilt_rate_old = old[0:2], old[2:4]
    euler_hp, euler_rate_hp = old[4:7], old[7:10]

    # translational: exact samples of x, v, a
    pose[0:3] = pose0[0:3] + y[0:9:3]
    velocity[0:3] = y[1:9:3]
    acceleration[0:3] = y[2:9:3]

    # tilt coordination: target from the low pass (strictly proper: past inputs only)
    if enable:
        pitch_t = -math.asin(min(1.0, max(-1.0, y[15] / g)))
        pitch_t = min(lim, max(-lim, pitch_t))
        roll_t = math.asin(min(1.0, max(-1.0, y[16] / (g * math.cos(pitch_t)))))
        roll_t = min(lim, max(-lim, roll_t))
        tilt_rate = tilt_rate_old.copy()
        for i, target in enumerate((roll_t, pitch_t)):
            e = target - tilt[i]
            cmd = min(rate_limit, gain * abs(e))
            if rate_step < math.inf:
                cmd = min(cmd, math.sqrt(2.0 * acc_limit * abs(e)))
            cmd = math.copysign(cmd, e)
            tilt_rate[i] += min(rate_step, max(-rate_step, cmd - tilt_rate[i]))
        new_tilt = np.clip(tilt + tilt_rate * dt, -lim, lim)
        tilt_rate = (new_tilt - tilt) / dt
        tilt_acc = (tilt_rate - tilt_rate_old) / dt
        tilt = new_tilt
    else:
        tilt_rate_state = tilt_rate_old
        tilt_rate = np.zeros(2)
        tilt_acc = np.zeros(2)

    # rotational: Euler rates at the rotational channel's own attitude (initial pose +
    # high-pass part, not the tilt), midpoint integration
    euler = euler_hp + pose0[3:6]
    rate_hp = euler_rates_from_angular_velocity(euler, y[9:12])
    acc_hp = (rate_hp - euler_rate_hp) / dt
    pose[3:6] = euler
    pose[3:5] += tilt
    velocity[3:6] = rate_hp
    velocity[3:5] += tilt_rate
    acceleration[3:6] = acc_hp
    acceleration[3:5] += tilt_acc
    d_theta = y[12:15]
    if d_theta.any():
        # midpoint attitude predicted with the current Euler rate (O(dt^2) close to the
        # true one, which keeps the update second-order accurate)
        mid = euler + (0.5 * dt) * rate_hp
        euler_hp = euler_hp + euler_rates_from_angular_velocity(mid, d_theta)
    state_out[0:2] = tilt
    state_out[2:4] = tilt_rate if enable else tilt_rate_state
    state_out[4:7] = euler_hp
    state_out[7:10] = rate_hp


def safety_candidate(
    anchor: FloatArray,
    s: float,
    a_ref: FloatArray,
    q: FloatArray,
    qd: FloatArray,
    dt: float,
    qdd_out: FloatArray,
    q_out: FloatArray,
    qd_out: FloatArray,
) -> None:
    """A candidate of :meth:`cueing.safety.SafetyLayer._limit`: ``qdd = anchor + s (a_ref -
    anchor)`` from the tracked state ``(q, qd)``, integrated with the layer's semi-implicit
    scheme (``qd' = qd + qdd dt``, ``q' = q + qd' dt``)."""
    qdd_out[:] = anchor + s * (a_ref - anchor)
    qd_out[:] = qd + qdd_out * dt
    q_out[:] = q + qd_out * dt


def all_finite(a: FloatArray, b: FloatArray, c: FloatArray) -> bool:
    """Every entry of the three float64 arrays finite."""
    return bool(np.isfinite(a).all() and np.isfinite(b).all() and np.isfinite(c).all())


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


def motion_sample(
    time: FloatArray,
    table: FloatArray,
    t: float,
    uniform: bool,
    t0: float,
    step: float,
    out: FloatArray,
) -> None:
    """One row of a motion table (:class:`cueing.vehicle.Motion`) at time ``t`` into
    ``out``: linear interpolation between the samples around ``t``, the first/last row
    outside ``[time[0], time[-1]]``. On a uniform grid (``t0 + k step`` to a relative 1e-6
    of a step) the index is found by arithmetic, else by ``searchsorted``."""
    if t != t:  # NaN: NaN out (no index from it)
        out[:] = np.nan
        return
    if t <= time[0] or t >= time[-1]:
        out[:] = table[0] if t <= time[0] else table[-1]
        return
    last = time.shape[0] - 2
    if uniform:
        # truncation = int(), clamped to [0, last] (t0 and step come from the object:
        # never an index outside the table; a zero or NaN step gives inf / NaN here)
        with np.errstate(all="ignore"):
            k = np.trunc(np.float64(t - t0) / np.float64(step))
        i = last if k >= last else (int(k) if k > 0 else 0)
        # The grid is uniform only to a relative 1e-6 of a step: fix an off-by-one.
        if t < time[i] and i > 0:
            i -= 1
        elif t > time[i + 1] and i < last:
            i += 1
    else:
        i = max(min(int(np.searchsorted(time, t, side="right")) - 1, last), 0)
    t_i = time[i]
    w = (t - t_i) / (time[i + 1] - t_i)
    out[:] = table[i] + w * (table[i + 1] - table[i])


def mpc_leg_rows(
    pose: FloatArray,
    rate: FloatArray,
    b: FloatArray,
    hma: FloatArray,
    free: NDArray[np.intp],
    init: FloatArray,
    fq: FloatArray,
    fv: FloatArray,
    stroke_k: NDArray[np.intp],
    gam_stroke: FloatArray,
    rate_k: NDArray[np.intp],
    gam_rate: FloatArray,
    acc_k: NDArray[np.intp],
    acc_sel: FloatArray,
    bounds: FloatArray,
    A: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
) -> None:
    """Per-leg constraint rows of the coupled MPC (:mod:`cueing.algorithms.mpc.coupled`,
    module notes "Constraints") along its linearisation trajectory, in place.

    ``pose``, ``rate`` (N, 6): the trajectory ``q_bar_k, q'_bar_k`` (k = 0..N-1); ``free``
    (nf,) the planned pose coordinates; ``init`` (6,) the initial pose; ``fq``, ``fv``
    (N-1, nf) the free response of the pose deviation and rate at samples 1..N-1;
    ``stroke_k`` (ns,) with ``gam_stroke`` (ns, nf, nb), ``rate_k`` (nr,) with ``gam_rate``
    (nr, nf, nb): the samples of the stroke and velocity rows and the maps from the QP
    variables to the deviation / rate of each freedom there; ``acc_k`` (na,) with
    ``acc_sel`` (na, nf, nb): the sample each acceleration row block acts at and the map to
    its input; ``bounds`` = (min_length + margin, max_length - margin, velocity limit,
    acceleration limit).

    The maps are compact: the QP variables are ``z[k nf + f]``, the input of freedom ``f``
    over input block ``k`` (``nvar = nb nf``), and freedom ``f`` depends only on its own
    inputs (the pose model is one double integrator per freedom), so ``G[i, f, k]`` is
    the dense map's entry ``(f, k nf + f)``; its other entries are zero.

    Writes ``A`` (6 (ns + nr + na), nvar) and ``lower``, ``upper``: row block by row
    block (stroke, velocity, acceleration), six legs per sample, with ``J`` the leg
    Jacobian's free columns, ``l`` the leg lengths and ``c = J' q'`` at the trajectory::

        stroke        J_s G_s z  in [lmin - base, lmax - base]
                      base = l_s + J_s (init + fq_s - q_bar_s)
        velocity      J_s G_s z  in [-vmax - J_s fv_s, vmax - J_s fv_s]
        acceleration  J_s S_i z  in [-amax - c_s, amax - c_s]
    """
    n = pose.shape[0]
    legs, jac, cen = np.empty((n, 6)), np.empty((n, 6, 6)), np.empty((n, 6))
    for k in range(n):
        kinematics(pose[k], rate[k], b, hma, legs[k], jac[k], cen[k])
    js = jac[:, :, free]
    nf, nvar = free.size, A.shape[1]
    nb = nvar // nf

    def dense(g: FloatArray) -> FloatArray:  # (m, nf, nb) compact -> (m, nf, nvar)
        out = np.zeros((g.shape[0], nf, nb, nf))
        for f in range(nf):
            out[:, f, :, f] = g[:, f, :]
        return out.reshape(g.shape[0], nf, nvar)

    lmin, lmax, vmax, amax = (float(x) for x in bounds)
    ks, kv, ka = stroke_k, rate_k, acc_k
    dq = init[free] + fq[ks - 1] - pose[ks][:, free]
    base = legs[ks] + (js[ks] @ dq[:, :, None])[:, :, 0]
    base_v = (js[kv] @ fv[kv - 1][:, :, None])[:, :, 0]
    base_a = cen[ka]
    rows = np.vstack(
        (
            (js[ks] @ dense(gam_stroke)).reshape(-1, nvar),
            (js[kv] @ dense(gam_rate)).reshape(-1, nvar),
            (js[ka] @ dense(acc_sel)).reshape(-1, nvar),
        )
    )
    A[:] = rows
    lower[:] = np.concatenate(
        ((lmin - base).ravel(), (-vmax - base_v).ravel(), (-amax - base_a).ravel())
    )
    upper[:] = np.concatenate(
        ((lmax - base).ravel(), (vmax - base_v).ravel(), (amax - base_a).ravel())
    )


def mpc_advance(
    q: FloatArray,
    qd: FloatArray,
    u: FloatArray,
    dt: float,
    free: NDArray[np.intp],
    init: FloatArray,
    pose: FloatArray,
    vel: FloatArray,
    acc: FloatArray,
) -> None:
    """One loop step of the coupled MPC between solves, in place: the demand of this step
    (``pose = init`` with ``q`` added at the ``free`` coordinates, ``vel`` = ``qd`` and
    ``acc`` = ``u`` there, zero elsewhere), then the exact integration of the held
    accelerations over ``dt``: ``q += qd dt + u dt^2 / 2``, ``qd += u dt``."""
    pose[:] = init
    pose[free] += q
    vel[:] = 0.0
    vel[free] = qd
    acc[:] = 0.0
    acc[free] = u
    q[:] = q + qd * dt + 0.5 * u * dt * dt
    qd[:] = qd + u * dt


# ---------------------------------------------------------------------------- the layer's limiting
# The limiting branch of cueing.safety.SafetyLayer (its _limit, _regular, _sigma,
# _stop_regular, _pose_brake_rate and the success part of _emit_brake, as they were
# written there), on arrays: the readable version of safety_limit / safety_regular.


def sigma_min(J: FloatArray) -> float:
    """Smallest singular value of a (6, 6) ``J`` (LAPACK's SVD; NaN for a non-finite J)."""
    if not np.isfinite(J).all():
        return math.nan
    return float(np.linalg.svd(J, compute_uv=False)[-1])


def safety_regular(
    q: FloatArray,
    legs: FloatArray,
    w: FloatArray,
    J: FloatArray,
    brake: int,
    check_stop: int,
    b: FloatArray,
    hma: FloatArray,
    params: FloatArray,
    sig_ref_J: FloatArray,
    sig_ref: float,
) -> tuple[int, float]:
    """The singularity-distance constraint of one candidate sample (see "Singular poses"
    in :mod:`cueing.safety`).

    ``params = (dt, a_brake, sigma_min, sigma_brake, sigma_check_stop, fk_tol,
    fk_max_iter)``. ``sigma_min(J)`` from Weyl's bound ``sig_ref - ||J - sig_ref_J||_F``
    against the last exactly decomposed ``sig_ref_J`` when that is above the level, else
    by an SVD (then ``sig_ref_J`` is overwritten with ``J``). A brake sample (``brake``)
    needs ``sigma >= sigma_brake``; any other ``sigma >= sigma_min`` and, when ``sigma <
    sigma_check_stop`` or (``check_stop`` and a leg moves), the same at the exact stop pose
    of its leg brake (Newton forward kinematics from ``q`` of the leg model's stop lengths,
    ``fk_max_iter`` iterations to ``fk_tol``; no convergence counts as singular). Returns
    ``(flags, sig_ref)``: bit 0 regular, bit 1 an ordinary sample failed.
    """
    dt, a_brake, s_min, s_brake, s_check, fk_tol = (float(x) for x in params[:6])
    fk_iter = int(params[6]) if 0.0 <= params[6] <= 1000.0 else 0  # as the C kernel

    def sigma(level: float) -> float:
        nonlocal sig_ref
        bound = sig_ref - frobenius_distance(J, sig_ref_J)
        if bound >= level:
            return bound
        sig = sigma_min(J)
        sig_ref_J[:] = J
        sig_ref = sig
        return sig

    if brake:
        return int(sigma(s_brake) >= s_brake), sig_ref
    sig = sigma(s_check)
    if sig >= s_check and not (check_stop and w.any()):
        return 1, sig_ref
    ok = sig >= s_min and _stop_regular(q, legs, w, J, b, hma, dt, a_brake, s_min, fk_tol, fk_iter)
    return (1 if ok else 2), sig_ref


def _stop_regular(
    q: FloatArray,
    legs: FloatArray,
    w: FloatArray,
    J: FloatArray,
    b: FloatArray,
    hma: FloatArray,
    dt: float,
    a_brake: float,
    s_min: float,
    fk_tol: float,
    fk_iter: int,
) -> bool:
    """Exact stop pose of the leg brake from ``(legs, w)`` regular (sigma >= s_min): the
    leg-model brake stops after ``n = floor(|w| / (a_b dt))`` steps of ``-a_b dt`` and one
    to zero, having moved ``dt (n |w| - a_b dt n (n + 1) / 2)``."""
    a_dt = a_brake * dt
    speed = np.abs(w)
    n = np.floor(speed / a_dt)
    target = legs + np.sign(w) * dt * (n * speed - a_dt * n * (n + 1.0) * 0.5)
    zero = np.zeros(6)
    res = legs - target
    x = q
    Jx = J
    for _ in range(fk_iter):
        try:
            x = x - np.linalg.solve(Jx, res)
        except np.linalg.LinAlgError:
            return False
        lx, Jx, c = np.empty(6), np.empty((6, 6)), np.empty(6)
        kinematics(x, zero, b, hma, lx, Jx, c)
        res = lx - target
        if float(np.abs(res).max()) <= fk_tol:
            return sigma_min(Jx) >= s_min
    return False


def _reach(p: FloatArray, q: FloatArray, lo: FloatArray, hi: FloatArray) -> float:
    """Largest t in [0, 1] with p + t (q - p) inside [lo, hi] (p inside)."""
    dq = q - p
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t_hi = np.where(q > hi, (hi - p) / dq, 1.0)
        t_lo = np.where(q < lo, (lo - p) / dq, 1.0)
    t = float(min(np.min(t_hi), np.min(t_lo), 1.0))
    return max(t, 0.0) if math.isfinite(t) else 0.0


def _pose_brake_rate(
    v: FloatArray, c: FloatArray, lo: FloatArray, hi: FloatArray, dt: float
) -> float | None:
    """Smallest ``kappa`` in [0, 1/dt] with ``c - kappa v`` inside [lo, hi], or None."""
    k_lo, k_hi = 0.0, 1.0 / dt
    with np.errstate(divide="ignore", invalid="ignore"):
        b1 = (c - lo) / v  # v > 0: kappa <= b1 ; v < 0: kappa >= b1
        b2 = (c - hi) / v  # v > 0: kappa >= b2 ; v < 0: kappa <= b2
    pos, neg = v > 0.0, v < 0.0
    zero = ~(pos | neg)
    if np.any(zero & ((c < lo) | (c > hi))):
        return None
    if pos.any():
        k_hi = min(k_hi, float(b1[pos].min()))
        k_lo = max(k_lo, float(b2[pos].max()))
    if neg.any():
        k_hi = min(k_hi, float(b2[neg].min()))
        k_lo = max(k_lo, float(b1[neg].max()))
    return k_lo if k_lo <= k_hi else None


def safety_limit(
    a_ref: FloatArray,
    q_d: FloatArray,
    qdd_d: FloatArray,
    state: FloatArray,
    J: FloatArray,
    b: FloatArray,
    hma: FloatArray,
    bounds_params: FloatArray,
    evaluate_params: FloatArray,
    regular_params: FloatArray,
    sig_ref_J: FloatArray,
    sig_ref: float,
    max_corr: FloatArray,
    max_dev: FloatArray,
    out: FloatArray,
    out_J: FloatArray,
) -> tuple[int, int, int, int, int, float, float, float]:
    """The limiting branch of :meth:`cueing.safety.SafetyLayer.step` (its ``_limit``; see
    "Limiting" in :mod:`cueing.safety`).

    ``state`` (6, 6): rows ``q, qd, l, v, w, c`` of the tracked state, ``J`` its Jacobian;
    ``a_ref`` the tracking reference, ``q_d``, ``qdd_d`` the demand (for the report); the
    parameters of :func:`safety_bounds`, :func:`safety_evaluate` and
    :func:`safety_regular`. The per-leg intervals, then the candidates (the pose-space
    brake anchor scaled towards the reference, ``s/2``, ``0``; the leg anchor ``s``,
    ``s/2``, ``0``, ``t/2``; or the reference alone when it is inside every interval), each
    verified with the exact checks and the singularity-distance constraint, else the leg
    brake at ``a_brake`` then at ``a_max``. Returns ``(status, hits, within, backoffs,
    flags, scale, largest, sig_ref)``: status 0 the emitted sample in ``out`` (rows ``q,
    qd, qdd, legs, v, w, c, corr, leg_corr, dev``) and ``out_J``, ``max_corr``,
    ``max_dev`` and ``sig_ref_J`` updated; 1 the brake's pose acceleration is singular (a
    fault); 2 neither a candidate nor a brake verified (a guarantee breach, ``backoffs``
    the candidates'); on 1 and 2 no array is written. ``flags``: bit 0 the reference was
    changed (``active``), bit 1 the singularity constraint rejected a candidate.
    """
    q, qd, legs, v, w, c = (np.array(r) for r in np.reshape(state, (6, 6)))
    dt = float(bounds_params[0])
    a_max = float(evaluate_params[4])
    lam_ref, lo, hi, lam_b = np.empty(6), np.empty(6), np.empty(6), np.empty(6)
    inside, hits = safety_bounds(legs, w, J, c, a_ref, bounds_params, lam_ref, lo, hi, lam_b)
    within = inside == 1
    a_b = np.empty(6)
    if solve6(J, lam_b - c, a_b) != 0:
        return 1, hits, int(within), 0, 0, 0.0, 0.0, sig_ref
    ref_J = np.array(sig_ref_J)
    sig_ref_in = sig_ref
    sing_hit = False
    candidates: list[tuple[float, FloatArray]] = []
    if within:
        candidates.append((1.0, np.zeros(6)))
    else:
        kappa = _pose_brake_rate(v, c, lo, hi, dt)
        if kappa is not None:
            # pose-space anchor: decelerate along the pose's own rate
            lam_p = c - kappa * v
            a_p = -kappa * qd
            s_p = _reach(lam_p, lam_ref, lo, hi)
            candidates.append((s_p, a_p))
            if s_p > 0.0:
                candidates.append((0.5 * s_p, a_p))
            candidates.append((0.0, a_p))
        t = _reach(lam_b, c, lo, hi)
        lam_a = lam_b + t * (c - lam_b)
        s = _reach(lam_a, lam_ref, lo, hi)
        a_anchor = (1.0 - t) * a_b
        candidates.append((s, a_anchor))
        if s > 0.0:
            candidates += [(0.5 * s, a_anchor), (0.0, a_anchor)]
        if t > 0.0:
            candidates += [(0.0, (1.0 - 0.5 * t) * a_b)]
    active = not within
    backoffs = 0

    def verify(qn: FloatArray, qdn: FloatArray, qddn: FloatArray, brake: bool) -> tuple:
        nonlocal sig_ref, sing_hit
        parts = np.empty(6), np.empty(6), np.empty(6), np.empty((6, 6)), np.empty(6)
        status = safety_evaluate(qn, qdn, qddn, legs, w, b, hma, evaluate_params, *parts)
        ok = status == 1
        if ok and regular_params[2] > 0.0:
            flags, sig_ref = safety_regular(
                qn, parts[0], parts[2], parts[3], int(brake), int(not within), b, hma,
                regular_params, ref_J, sig_ref,
            )  # fmt: skip
            ok = bool(flags & 1)
            sing_hit = sing_hit or bool(flags & 2)
        return ok, parts

    chosen = None
    scale = 0.0
    for k, (sk, anchor) in enumerate(candidates):
        qddn, qn, qdn = np.empty(6), np.empty(6), np.empty(6)
        safety_candidate(anchor, sk, a_ref, q, qd, dt, qddn, qn, qdn)
        ok, parts = verify(qn, qdn, qddn, False)
        if ok:
            active = active or k > 0
            chosen, scale = (qn, qdn, qddn, parts), sk
            break
        backoffs += 1
    if chosen is None:
        active = True
        for decel in (float(bounds_params[7]), a_max):  # the brake at a_brake, then a_max
            lam = -np.sign(w) * np.minimum(decel, np.abs(w) / dt)
            qddn = np.empty(6)
            if solve6(J, lam - c, qddn) != 0:
                continue
            qdn = qd + qddn * dt
            qn = q + qdn * dt
            ok, parts = verify(qn, qdn, qddn, True)
            if ok:
                chosen = (qn, qdn, qddn, parts)
                break
            backoffs += 1
        if chosen is None:
            flags = int(active) | (int(sing_hit) << 1)
            return 2, hits, int(within), len(candidates), flags, 0.0, 0.0, sig_ref_in
    qn, qdn, qddn, (ln, vn, wn, Jn, cn) = chosen
    corr, leg_corr, dev = np.empty(6), np.empty(6), np.empty(6)
    largest = safety_report(
        qddn, qn, qdd_d, q_d, J, c, lam_ref, corr, leg_corr, dev, max_corr, max_dev
    )
    out_rows = np.reshape(out, (10, 6))
    for k, row in enumerate((qn, qdn, qddn, ln, vn, wn, cn, corr, leg_corr, dev)):
        out_rows[k] = row
    np.reshape(out_J, (6, 6))[:] = Jn
    sig_ref_J[:] = ref_J
    flags = int(active) | (int(sing_hit) << 1)
    return 0, hits, int(within), backoffs, flags, scale, largest, sig_ref
