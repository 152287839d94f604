"""Per-leg constraint rows of the coupled MPC: leg lengths, Jacobians and velocity-product
terms along a planned trajectory, in one vectorised pass.

The same kinematics as :meth:`cueing.hexapod.Hexapod.leg_lengths`,
:meth:`~cueing.hexapod.Hexapod.jacobian` and :meth:`~cueing.hexapod.Hexapod.
leg_accelerations` (with zero pose acceleration), which are the reference
(``tests/test_mpc_coupled.py`` checks agreement to 1e-12): the MPC needs all three at the
``Hp + 1`` poses of its plan at every solve, and the three reference calls cost about ten
times this fused pass (they rebuild the rotation and rate matrices per call and per pose).

With ``L_i = p + R b_i + h e_z - a_i`` (inertial), ``r_i = R b_i``, ``u_i = L_i / l_i``,
``omega = R T eta'`` (inertial angular velocity), ``alpha = R T' eta'`` (its rate at zero
``eta''``)::

    J_i = [u_i^T, (r_i x u_i)^T R T]
    c_i = u_i . (alpha x r_i + omega x (omega x r_i)) + (|L_i'|^2 - (u_i . L_i')^2) / l_i,
    L_i' = p' + omega x r_i
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ...hexapod import Hexapod

__all__ = ["leg_rows"]

FloatArray = NDArray[np.float64]


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.stack(
        (
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ),
        axis=-1,
    )


def leg_rows(
    hexapod: Hexapod, pose: FloatArray, pose_rate: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Leg lengths, Jacobians and velocity-product terms at poses along a plan.

    Parameters
    ----------
    hexapod : Hexapod
        The platform (its geometry).
    pose, pose_rate : numpy.ndarray of shape (N, 6)
        Poses [m, rad] and pose rates [m/s, rad/s] (Euler-angle rates).

    Returns
    -------
    lengths : numpy.ndarray of shape (N, 6)
        Leg lengths [m].
    jacobian : numpy.ndarray of shape (N, 6, 6)
        ``d l / d pose`` (legs x pose coordinates).
    velocity_product : numpy.ndarray of shape (N, 6)
        Leg accelerations at zero pose acceleration, ``J' q'`` [m/s^2].
    """
    geo = hexapod.geometry
    q, qd = pose, pose_rate
    cr, sr = np.cos(q[:, 3]), np.sin(q[:, 3])
    cp, sp = np.cos(q[:, 4]), np.sin(q[:, 4])
    cy, sy = np.cos(q[:, 5]), np.sin(q[:, 5])
    n = q.shape[0]
    R = np.empty((n, 3, 3))
    R[:, 0, 0] = cy * cp
    R[:, 0, 1] = cy * sp * sr - sy * cr
    R[:, 0, 2] = cy * sp * cr + sy * sr
    R[:, 1, 0] = sy * cp
    R[:, 1, 1] = sy * sp * sr + cy * cr
    R[:, 1, 2] = sy * sp * cr - cy * sr
    R[:, 2, 0] = -sp
    R[:, 2, 1] = cp * sr
    R[:, 2, 2] = cp * cr
    T = np.zeros((n, 3, 3))
    T[:, 0, 0] = 1.0
    T[:, 0, 2] = -sp
    T[:, 1, 1] = cr
    T[:, 1, 2] = sr * cp
    T[:, 2, 1] = -sr
    T[:, 2, 2] = cr * cp
    rd, pd = qd[:, 3], qd[:, 4]
    Td = np.zeros((n, 3, 3))
    Td[:, 0, 2] = -cp * pd
    Td[:, 1, 1] = -sr * rd
    Td[:, 1, 2] = cr * cp * rd - sr * sp * pd
    Td[:, 2, 1] = -cr * rd
    Td[:, 2, 2] = -sr * cp * rd - cr * sp * pd
    RT = R @ T
    eta_d = qd[:, 3:, None]
    omega = (RT @ eta_d)[:, :, 0]  # (n, 3) inertial
    alpha = (R @ (Td @ eta_d))[:, :, 0]
    r = geo.platform_joints @ R.transpose(0, 2, 1)  # (n, 6, 3): R b_k
    L = q[:, None, :3] + r + (np.array([0.0, 0.0, geo.neutral_height]) - geo.base_joints)
    ln = np.sqrt((L * L).sum(axis=2))
    u = L / ln[..., None]
    jac = np.empty((n, 6, 6))
    jac[:, :, :3] = u
    jac[:, :, 3:] = _cross(r, u) @ RT
    w = np.broadcast_to(omega[:, None, :], r.shape)
    wxr = _cross(w, r)
    Ld = qd[:, None, :3] + wxr
    Ldd = _cross(np.broadcast_to(alpha[:, None, :], r.shape), r) + _cross(w, wxr)
    ld = (u * Ld).sum(axis=2)
    cen = (u * Ldd).sum(axis=2) + ((Ld * Ld).sum(axis=2) - ld * ld) / ln
    return ln, jac, cen
