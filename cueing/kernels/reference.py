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
    "safety_report",
    "safety_track",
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
