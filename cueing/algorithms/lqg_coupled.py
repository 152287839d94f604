"""Coupled LQ cueing design: several platform freedoms against several perceived channels.

The six-DOF generalisation of the per-axis design of :func:`cueing.algorithms.lqg.lqg_design`
(Salisbury & Limebeer eq. (1)), in the form of the coupled LQ designs of Sivan, Ish-Shalom &
Huang (1982) and Reid & Nahon (1985) as written out by Telban & Cardullo (2005, NASA
CR-2005-213747, the "optimal algorithm"): a set of platform freedoms (surge and pitch, sway
and roll, heave, yaw) is chosen together against the perceived channels they move (the
otolith of the translation, the canal of the rotation), so that tilt coordination is part of
the optimal filter and not a separate channel.

Design model
    ::

        car stimulus d ─▶ shaping 1/(s + omega_w) ─▶ vestibular ─▶ p_car ─┐
                                                                          (−)─▶ e = p_sim − p_car
        u = dq'' ─▶ platform ∫∫ ─▶ (dq, dq') ─▶ stimulus ─▶ vestibular ─▶ p_sim ┘

    * the channels are a subset of :data:`cueing.vestibular.CHANNELS` (``f_x, f_y, f_z,
      omega_x, omega_y, omega_z``); the car's stimulus deviation (specific force less its
      value at rest, angular velocity) of channel ``j`` is the state ``x_w,j`` of a
      first-order shaping filter with break ``omega_w,j``;
    * both drivers have the vestibular model :func:`cueing.vestibular.vestibular_ss` of the
      chosen channels (otoliths, canals);
    * the simulator stimulus is the linearisation of the cab stimulus
      ``f = R^T (p'' - g_vec)``, ``omega = T eta'`` about the neutral pose at rest,
      ``ds = S_q dq + S_qd dq' + S_qdd dq''`` (:func:`stimulus_jacobians`). At neutral the
      gravity tilt is ``df_x/dtheta = -g`` and ``df_y/dphi = +g`` (a pitch/roll angle times
      g enters the otolith input) and the canals see the tilt rate (``omega = eta'``), so a
      tilt is paid for through the canal error;
    * per freedom ``i`` the platform is a triple integrator: control ``u_i = dq_i''``, states
      ``v_i = dq_i'``, ``s_i = dq_i`` and ``sigma_i = int s_i`` (only if ``R5_i > 0``).

    State ``x = [x_e; x_c]``, exogenous ``x_e = [x_w (n_ch), x_vc]`` (shaping and car
    vestibular states), controlled ``x_c = [x_vs, (v_1, s_1, sigma_1), (v_2, ...)]``.
    The cost is

    .. math:: J = E \\int \\Big(\\sum_j R_{4,j} e_j^2 + \\sum_i (R_{1,i} u_i^2 + R_{2,i}
       v_i^2 + R_{3,i} s_i^2 + R_{5,i} \\sigma_i^2)\\Big) dt

    with ``e = C_v x_vs - C_v x_vc`` strictly proper in ``u`` (the vestibular model has no
    feedthrough), so there is no state-control cross term.

Riccati solution
    ``A`` is block diagonal in ``(x_e, x_c)`` and ``B = [0; B_c]``, so the Riccati equation
    decouples exactly as in the per-axis design: ``P_cc`` solves the CARE of ``(A_c, B_c,
    Q_cc, R)`` (``control.care``), ``P_ce`` the Sylvester equation ``(A_c - B_c K_c)' P_ce +
    P_ce A_e + Q_ce = 0``, and ``u = -K_c x_c - K_e x_e`` with ``K = R^-1 B_c' P``.

Filter
    The closed loop with the car stimulus ``d = x_w`` as its input, states ``[x_vc, x_c]``,
    outputs per freedom ``[s_i, v_i, a_i]`` (the pose deviation, its rate and acceleration
    are the platform states and the control, so they are consistent by construction).

One formulation for 1 and 6 DOF
    With one freedom and its own channel (surge and ``f_x``: the tilt held) the matrices
    are those of :func:`~cueing.algorithms.lqg.lqg_design` in the same order, so the
    paper's per-axis surge design is this design with the pitch freedom held (checked to
    1e-12 by the tests).

Tilt coordination at steady state
    For a sustained car specific force the translation washes out (``R5 > 0``) and the tilt
    settles where the otolith error weight and the tilt-angle weight balance: the tilt's
    gravity component ``g theta`` gives a share of the sustained cue. The tilt *rate* is
    penalised by the canal error (the canal sees ``theta'``) and by the tilt-rate weight
    ``R2`` of the tilt freedom; that it stays below the tilt-rate threshold is a property
    of the tuning checked on the inputs it is tuned for (a linear filter's rate scales with
    its input), see :class:`~cueing.algorithms.lqg.LQGParameters`.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from .. import perception
from ..vestibular import CHANNELS, REID_NAHON_1985, VestibularParameters, vestibular_ss

__all__ = [
    "FREEDOMS",
    "CoupledLQGDesign",
    "coupled_lqg_design",
    "design_channels",
    "stimulus_jacobians",
]

FloatArray = NDArray[np.float64]

#: Pose freedoms in pose-vector order.
FREEDOMS: tuple[str, ...] = ("surge", "sway", "heave", "roll", "pitch", "yaw")


def stimulus_jacobians() -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(S_q, S_qd, S_qdd)``: the cab stimulus linearised about the neutral pose at rest.

    Rows :data:`cueing.vestibular.CHANNELS` (``f_x, f_y, f_z, omega_x, omega_y, omega_z``),
    columns :data:`FREEDOMS`; the head at the pose reference point. The exact Jacobians of
    the shared perception model :func:`cueing.perception.stimulus_jacobians`: at neutral
    ``df_x/dtheta = -g``, ``df_y/dphi = +g``, ``domega/deta' = I``, ``df/dp'' = I``, every
    other entry zero. Computed once (CasADi) and cached.
    """
    s_q, s_qd, s_qdd = _neutral_jacobians()
    return s_q.copy(), s_qd.copy(), s_qdd.copy()


@functools.lru_cache(maxsize=1)
def _neutral_jacobians() -> tuple[FloatArray, FloatArray, FloatArray]:
    _s0, s_q, s_qd, s_qdd = perception.stimulus_jacobians(np.zeros(6))
    # exact zeros stay exact zeros (the AD Jacobian of cos at 0 is -sin(0) = 0.0 already)
    return s_q, s_qd, s_qdd


def design_channels(freedoms: Sequence[str]) -> tuple[str, ...]:
    """The perceived channels that the given freedoms move (in :data:`CHANNELS` order)."""
    idx = [_freedom_index(f) for f in freedoms]
    jac = stimulus_jacobians()
    moved = np.zeros(6, dtype=bool)
    for m in jac:
        moved |= np.any(m[:, idx] != 0.0, axis=1)
    return tuple(c for c, used in zip(CHANNELS, moved, strict=True) if used)


def _freedom_index(name: str) -> int:
    if name not in FREEDOMS:
        raise ValueError(f"freedoms: got {name!r}, expected one of {FREEDOMS}")
    return FREEDOMS.index(name)


@dataclass(frozen=True)
class CoupledLQGDesign:
    """Result of :func:`coupled_lqg_design` (all continuous time).

    Attributes
    ----------
    freedoms, channels : tuple of str
        The free pose coordinates and the perceived channels, in pose / channel order.
    A, B, G : numpy.ndarray
        Design model ``x' = A x + B u + G w``, state ``[x_w (n_ch), x_vc (n_v), x_vs (n_v),
        per freedom (v, s[, sigma])]``.
    Q : numpy.ndarray
        State weight; the control weight is ``R``.
    R : numpy.ndarray
        Diagonal control (pose acceleration) weight, shape (m, m).
    n_vestibular : int
        Vestibular states of one driver ``n_v``.
    platform_slices : tuple of (int, int, int)
        Per freedom, the indices of ``v``, ``s`` and ``sigma`` (-1 if absent) in ``x_c``.
    P_cc, P_ce : numpy.ndarray
        Controlled and coupling blocks of the Riccati solution.
    K : numpy.ndarray
        Optimal gain ``u = -K x``, shape (m, n).
    closed_loop_poles : numpy.ndarray
        Eigenvalues of ``A_c - B_c K_c``.
    filter : control.StateSpace
        Inputs the car stimulus deviations of ``channels`` [m/s^2, rad/s], outputs per
        freedom ``[displacement, velocity, acceleration]`` (3 m rows), states ``[x_vc, x_c]``.
    """

    freedoms: tuple[str, ...]
    channels: tuple[str, ...]
    A: FloatArray
    B: FloatArray
    G: FloatArray
    Q: FloatArray
    R: FloatArray
    n_vestibular: int
    platform_slices: tuple[tuple[int, int, int], ...]
    P_cc: FloatArray
    P_ce: FloatArray
    K: FloatArray
    closed_loop_poles: NDArray[np.complex128]
    filter: control.StateSpace

    @property
    def R1(self) -> float:  # noqa: N802 (the name of the per-axis design)
        """The control weight of a one-freedom design (as :class:`~.lqg.LQGDesign`)."""
        if self.R.shape != (1, 1):
            raise ValueError(f"R1: the design has {self.R.shape[0]} freedoms, expected 1")
        return float(self.R[0, 0])

    @property
    def n_otolith(self) -> int:
        """Vestibular states of one driver (the name of the per-axis design)."""
        return self.n_vestibular


def coupled_lqg_design(
    freedoms: Sequence[str],
    freedom_weights: Sequence[Sequence[float]],
    channel_weights: Sequence[Sequence[float]],
    vestibular: VestibularParameters = REID_NAHON_1985,
    channels: Sequence[str] | None = None,
) -> CoupledLQGDesign:
    """Coupled LQ optimal cueing filter of a set of freedoms (module docstring).

    Parameters
    ----------
    freedoms : sequence of str
        Free pose coordinates (:data:`FREEDOMS` names), in pose order.
    freedom_weights : sequence of (R1, R2, R3, R5)
        Per freedom: weights on the pose acceleration (> 0), rate, pose and pose integral
        (>= 0) [units as :class:`~cueing.algorithms.lqg.LQGParameters`].
    channel_weights : sequence of (R4, omega_w)
        Per channel: weight on the perceived error (>= 0) and break frequency of the shaping
        filter of the car stimulus [rad/s] (>= 0).
    vestibular : VestibularParameters
        Vestibular model of both drivers.
    channels : sequence of str, optional
        Perceived channels; default :func:`design_channels` of ``freedoms``.

    Returns
    -------
    CoupledLQGDesign

    Raises
    ------
    ValueError
        Bad weights, or weights that do not give a stabilising solution.
    """
    names = tuple(freedoms)
    idx = [_freedom_index(f) for f in names]
    if not idx or sorted(idx) != idx or len(set(idx)) != len(idx):
        raise ValueError(f"freedoms: got {names!r}, expected distinct names in pose order")
    chans = design_channels(names) if channels is None else tuple(channels)
    for c in chans:
        if c not in CHANNELS:
            raise ValueError(f"channels: got {c!r}, expected one of {CHANNELS}")
    cidx = [CHANNELS.index(c) for c in chans]
    fw = [tuple(float(v) for v in w) for w in freedom_weights]
    cw = [tuple(float(v) for v in w) for w in channel_weights]
    if len(fw) != len(idx) or any(len(w) != 4 for w in fw):
        raise ValueError(
            f"freedom_weights: got {freedom_weights!r}, expected one (R1, R2, R3, R5) per freedom"
        )
    if len(cw) != len(cidx) or any(len(w) != 2 for w in cw):
        raise ValueError(
            f"channel_weights: got {channel_weights!r}, expected one (R4, omega_w) per channel"
        )
    for name, (r1, r2, r3, r5) in zip(names, fw, strict=True):
        if not (r1 > 0.0 and min(r2, r3, r5) >= 0.0 and np.isfinite([r1, r2, r3, r5]).all()):
            raise ValueError(
                f"{name} weights: got R1, R2, R3, R5 = {r1!r}, {r2!r}, {r3!r}, {r5!r}, "
                "expected R1 > 0 and the others finite and >= 0"
            )
    for name, (r4, wn) in zip(chans, cw, strict=True):
        if not (r4 >= 0.0 and wn >= 0.0 and np.isfinite([r4, wn]).all()):
            raise ValueError(
                f"{name} weights: got R4, omega_w = {r4!r}, {wn!r}, expected finite values >= 0"
            )

    vest = vestibular_ss(vestibular, chans)
    Av, Bv, Cv = (np.asarray(m, dtype=float) for m in (vest.A, vest.B, vest.C))
    nv, nch, m = Av.shape[0], len(cidx), len(idx)
    s_q, s_qd, s_qdd = (j[np.ix_(cidx, idx)] for j in stimulus_jacobians())

    # controlled part x_c = [x_vs, per freedom (v, s[, sigma])]
    slices: list[tuple[int, int, int]] = []
    k = nv
    for _r1, _r2, _r3, r5 in fw:
        if r5 > 0.0:
            slices.append((k, k + 1, k + 2))
            k += 3
        else:  # an unweighted integral would be an undetectable pole at 0
            slices.append((k, k + 1, -1))
            k += 2
    nc = k
    Ac = np.zeros((nc, nc))
    Ac[:nv, :nv] = Av
    Bc = np.zeros((nc, m))
    Bc[:nv] = Bv @ s_qdd
    for i, (iv, i_s, i_sig) in enumerate(slices):
        Ac[:nv, iv] = Bv @ s_qd[:, i]
        Ac[:nv, i_s] = Bv @ s_q[:, i]
        Ac[i_s, iv] = 1.0
        if i_sig >= 0:
            Ac[i_sig, i_s] = 1.0
        Bc[iv, i] = 1.0
    # exogenous part x_e = [x_w (n_ch), x_vc (n_v)]
    ne = nch + nv
    Ae = np.zeros((ne, ne))
    Ae[:nch, :nch] = -np.diag([wn for _r4, wn in cw])
    Ae[nch:, :nch] = Bv
    Ae[nch:, nch:] = Av
    W = np.diag([r4 for r4, _wn in cw])
    Cs = np.zeros((nch, nc))
    Cs[:, :nv] = Cv
    Cx = np.zeros((nch, ne))
    Cx[:, nch:] = Cv
    Qcc = Cs.T @ W @ Cs
    for (_r1, r2, r3, r5), (iv, i_s, i_sig) in zip(fw, slices, strict=True):
        Qcc[iv, iv] += r2
        Qcc[i_s, i_s] += r3
        if i_sig >= 0:
            Qcc[i_sig, i_sig] += r5
    Qce = -(Cs.T @ W @ Cx)
    Qee = Cx.T @ W @ Cx
    r = np.array([w[0] for w in fw])
    R = np.diag(r)

    try:
        P_cc, _, _ = control.care(Ac, Bc, Qcc, R)
    except (ValueError, np.linalg.LinAlgError, ArithmeticError) as exc:
        raise ValueError(
            f"weights of {names}: got {fw!r} and channel weights {cw!r}, expected weights for "
            f"which the Riccati equation is solvable ({exc})"
        ) from exc
    P_cc = np.asarray(P_cc, dtype=float)
    Kc = (Bc.T @ P_cc) / r[:, None]
    Acl = Ac - Bc @ Kc
    poles = np.linalg.eigvals(Acl)
    if not np.all(poles.real < 0.0):
        raise ValueError(
            f"weights of {names}: got closed-loop poles {poles}, expected a stable design"
        )
    P_ce = np.asarray(scipy.linalg.solve_sylvester(Acl.T, Ae, -Qce), dtype=float)
    Ke = (Bc.T @ P_ce) / r[:, None]

    n = ne + nc
    A = scipy.linalg.block_diag(Ae, Ac)
    B = np.vstack([np.zeros((ne, m)), Bc])
    G = np.zeros((n, nch))
    G[:nch, :nch] = np.eye(nch)
    Q = np.block([[Qee, Qce.T], [Qce, Qcc]])
    K = np.hstack([Ke, Kc])

    # filter: input d = x_w, states [x_vc, x_c]
    Kw, Kvc = Ke[:, :nch], Ke[:, nch:]
    nf = nv + nc
    Af = np.zeros((nf, nf))
    Af[:nv, :nv] = Av
    Af[nv:, :nv] = -Bc @ Kvc
    Af[nv:, nv:] = Acl
    Bf = np.zeros((nf, nch))
    Bf[:nv] = Bv
    Bf[nv:] = -Bc @ Kw
    Cf = np.zeros((3 * m, nf))
    Df = np.zeros((3 * m, nch))
    for i, (iv, i_s, _i_sig) in enumerate(slices):
        Cf[3 * i, nv + i_s] = 1.0
        Cf[3 * i + 1, nv + iv] = 1.0
        Cf[3 * i + 2, :nv] = -Kvc[i]
        Cf[3 * i + 2, nv:] = -Kc[i]
        Df[3 * i + 2] = -Kw[i]
    filt = control.ss(Af, Bf, Cf, Df)
    return CoupledLQGDesign(
        names, chans, A, B, G, Q, R, nv, tuple(slices), P_cc, P_ce, K, poles, filt
    )
