"""Model predictive cueing, one formulation for 1 and 6 DOF: six perceived channels,
per-leg rows.

The MPC of Salisbury & Limebeer (section 3.2, eq. 2-9) for any subset of the six pose
freedoms (:class:`~.surge.MPCParameters` ``freedoms``; the rest held at ``initial_pose``):
:class:`MPCCueing`. The paper's surge problem is ``freedoms = "surge"`` (the default; see
"Surge alone" below), the cueing FMU's ``mpc.freedoms`` selects the freedoms.

Prediction model
    :func:`cueing.perception.linearise` about ``initial_pose`` at rest for the free
    freedoms ``F``: state ``x = [x_v (15), dq_F, dq'_F]`` (the simulator driver's three
    otoliths and three canals, the pose deviation from ``initial_pose`` and its rate),
    input ``u = q''_F`` (the pose accelerations), outputs the six perceived channels
    ``[f_x, f_y, f_z, omega_x, omega_y, omega_z]``. The cab specific force is
    ``f = R^T (a - g)``: a roll or pitch deviation puts gravity into ``f_y`` / ``f_x``
    (``df_y/dphi = +g``, ``df_x/dtheta = -g``), so *tilt coordination is part of the
    optimisation*, not a separate channel. Zero-order hold at ``T`` (exact for the linear
    model). The linearisation about ``initial_pose`` is valid to ``O(angle^2)``: at the 6 deg
    a 3 deg/s tilt reaches in 2 s, ``sin`` differs from its argument by 0.2 %.

Cost (eq. 2, 4, per channel)::

    J = sum_{k=1..Hp} [ sum_c w_c (p_c,k - r_c,k)^2 + sum_F w_v,F dq'_F,k^2 + w_s,F dq_F,k^2 ]
      + sum_{j<Hu} [ w_u |u_j|^2 + w_du |u_j - u_{j-1}|^2 ]

    w_c    perception_weight (f channels), angular_velocity_error_weight (omega channels)
    w_v,F  velocity_weight (translations), rotation_velocity_weight (rotations)
    w_s,F  displacement_weight, rotation_displacement_weight
    r      the car driver's perceived stimulus, the algorithm's own vestibular model of the
           scaled car motion f_ref = [g_x f_x, g_y f_y, g + g_z (f_z - g)], w_ref = g_w omega
           (reference_gain, lateral_reference_gain, vertical_reference_gain,
           angular_reference_gain); held over the horizon (eq. 5) or previewed
           (:meth:`CoupledMPCCueing.set_preview`, or the lap by lap distance,
           ``preview = "lap"``).

    Move blocking: ``n_move_block`` consecutive MPC samples share one input, so the QP has
    ``nf ceil(Hu / n_move_block)`` variables.

Constraints, per leg ``i`` through the full leg Jacobian ``J_i(q)`` (all free columns),
linearised along the plan (the coupled rows the surge notes call for)::

    l_i(q_bar_k) + J_i(q_bar_k) (q_k - q_bar_k)  in [min_length + m, max_length - m]  (a)
    J_i(q_bar_k) q'_k                            |.| <= f_v max_velocity              (b)
    J_i(q_bar_k) u_j + c_i(q_bar_k, q'_bar_k)    |.| <= f_a max_acceleration  k=j, j'+1
    roll', pitch' (if free)                      |.| <= tilt_rate_limit               (b)

(a) at every sample ``k = 1..Hu`` and at ``Hp`` (the pose is quadratic within an input
block, linear after the control horizon, where the input is zero); (b) the tilt rate at
the ends of the input blocks (it is linear within a block and constant after ``Hu``:
exact), the leg velocity at every sample (``J`` changes along the plan: with rows at the
block ends and after ``Hu`` only, a leg reached 1.11 of its velocity limit on the
cornering test segment, with rows at every other sample 0.999). With the defaults
(``Hp = 30``, ``Hu = 20``, blocks of 4) that is 126 + 180 + 60 + 10 = 376 rows on 30
variables, against 660 with every row at every sample.

(an input block held over samples ``j..j'`` is constrained at the two poses its ends act
at, ``j`` and ``j' + 1``; with blocks of 1, the paper's problem, that is every pose it
acts at. The rows at a block's interior poses (150 rows instead of 60 with the defaults)
were dropped on 2026-12-17 for the solve time: the leg acceleration within a block changes
only with ``J`` and ``c`` along the plan, and the accelerations actually applied are
checked exactly over every sample ("End of sample" below); on the five lap segments,
through the chain, the lateral RMS error moved by at most 0.0002 m/s^2 and the safety
layer stayed idle, ``benchmarks/mpc_decay_sweep.py``), ``c_i = (J' q')_i``, the
velocity-product term (:meth:`~cueing.hexapod.Hexapod.leg_accelerations` at zero pose
acceleration). ``q_bar_k, q'_bar_k`` are the poses and rates the last plan predicted
(shifted by one sample; at the first solve, the current state held): a real-time-iteration
sequential QP, as the surge problem's velocity and acceleration rows; beyond the last
plan's end (its sample Hp, one sample short of the new Hp) the trajectory holds the last
pose or, with the tail's trust region below, coasts on at its last rate, as the shifted
plan does with the input zero. The stroke is
linearised too (no exact interval exists for several freedoms): ``l_i`` is convex, so the
linearised row errs by ``0.5 dq^T H_i dq`` with ``dq = q_k - q_bar_k`` the change of plan
between solves, covered by ``leg_length_margin`` at the plan's slow changes; the safety
layer downstream (:mod:`cueing.safety`) is the guarantee, as for every algorithm.

Trust region of the tail (``plan_change_margin``, with more than one freedom)
    The plan's changes are slow where the input acts (the leg acceleration rows and the
    perceived error bind them), not in the tail: after ``Hu`` the pose coasts, and the
    cost there is nearly flat in the translations (only the small washout weights). Without
    a bound the tail swung between solves from one side of the workspace to the other
    (Monza from 8 s, lap tuning, at every decay time 0.5-1 s: sway +-0.5 m, surge -0.6 m
    at ``Hp``, period two, from 8.48 s), where the rows linearised at the last plan's
    tail no longer describe the legs: the accepted plans' legs went up to 0.69 m beyond
    the stroke (exact kinematics), and from there the linearised rows of the next state
    failed (relaxed retries) and the safety layer acted on two thirds of the segment's
    samples at 0.6-0.8 and 1 s (at 0.9 s, by chance, on none). The stroke rows at ``Hu``
    and ``Hp`` are therefore narrowed to the trust region ``|J_i(q_bar_k) (q_k - q_bar_k)|
    <= plan_change_margin`` (the rows' bounds only, no new row; a leg whose trust interval
    misses the stroke keeps the stroke's): with 10 mm the linearisation error there stays
    below ``leg_length_margin`` (measured on that segment: every plan within 1 mm of the
    stroke bound, no relaxed retry, the layer idle;
    ``tests/test_mpc_coupled.py::test_tail_trust_region_keeps_the_plan_inside_the_stroke_on_monza``).
    A tail that has to move further (a new corner) takes several solves, 10 mm of leg
    length per 40 ms. The paper's surge problem (one freedom) does not use it: there every
    leg's row bounds the one freedom, and with it the default braking planned another
    stopping point (0.77 of the rear excursion instead of 0.60).

Perceived tilt rate (``tilt_perceived_rate_bound``)
    The rate rows above bound the *demanded* roll and pitch (Euler) rates. The simulator
    driver perceives more: the canal is a high pass (after a sustained rate ``r`` a
    reversal is felt as up to ~1.4 r), and the body rates carry the yaw rate's share at
    the tilt (``omega_x = roll' - sin(pitch) yaw'``, ``omega_y = cos(roll) pitch' +
    sin(roll) cos(pitch) yaw'``), which the linear model (``omega = E(q0) q'``) leaves out:
    on the five lap segments (through the chain) the perceived roll/pitch rates exceeded
    3 deg/s on 9 of the 10 MPC runs, up to 5.4 deg/s, with the demanded rates at 3.00.
    With the bound, the perceived roll and pitch rates of the
    prediction are rows at every sample ``k = 1..Hp`` (for the free tilts)::

        |C_w,c (Phi_k x0 + Gamma_k z) + d_c,k| <= tilt_rate_limit      c = omega_x, omega_y

    ``C_w,c Phi_k``, ``C_w,c Gamma_k`` are constant (the linear model's canal outputs);
    ``d_k`` is the canal response to the left-out share ``E(q) q' - E(q0) q'``: of its past
    (a vestibular state driven by it at every MPC sample, mean of the sample's ends) and
    along the linearisation trajectory (the last plan, shifted), through the vestibular
    model at ``T`` (the reference's maps). Each row's bounds are widened to hold the plan
    that brakes the free freedoms over the first block (as the relaxed retry), so these
    rows alone never make the QP infeasible: where the brake plan exceeds the limit (a
    rate already perceived above it), the bound there is the brake plan's value. Sampled
    at ``T`` and linearised along the plan: best effort between samples, not a guarantee.

Reference (no preview)
    Eq. 5 holds the car driver's current perceived motion over the horizon
    (``reference_decay_time = 0``). With ``reference_decay_time = tau_r > 0`` the car's
    current stimulus (the scaled specific-force change and angular velocity) is predicted
    to decay to rest, ``u(t + s) = u(t) exp(-s / tau_r)``, and passed through the car
    driver's vestibular model over the horizon (the preview's maps): a prediction from the
    current motion only, not a lap preview. A held corner makes the MPC keep tilting past
    the corner's peak (the 3 deg/s tilt needs seconds to unwind); a decaying one plans the
    exit of every corner. ``tau_r`` of the lap tuning (``LAP_TUNING``) is chosen by measurement
    (docs/mpc-6dof.md, "Lap tuning").

Solver
    The constraint matrix changes at every solve (the Jacobians along the plan), the
    Hessian only with the horizon pair. DAQP (dense dual active set) is set up per solve
    (a Cholesky factor of the ``nf ceil(Hu/b)`` Hessian and the transformed rows) in one
    workspace per thread (``daqp.Model``, never part of the MPC's state) and warm-started
    from the previous solve's active set (retried cold if the warm start ends in anything
    but a solution or a proof of infeasibility, which no start changes); the relaxed retry
    below keeps the rows, so it updates the bounds only (no new setup) and starts from the
    same active set;
    OSQP (``solver = "osqp"``) is set up per solve too (new matrix values), warm-started
    with the shifted plan. Which to use is measured by ``benchmarks/mpc_solve_time.py``.
    A failed solve (infeasible, typically a linearised stroke row that the state reached
    between solves already violates, e.g. after a disturbance) is retried once with every
    row's bounds widened just enough to hold the plan that brakes the free freedoms to rest
    over the first input block (feasible by construction; counted in
    :attr:`relaxed_solves`). A failure of the retry too (any status but solved, a
    non-finite plan, the time budget ``max_solve_time``) falls back to the last plan
    shifted by one sample *if* it keeps every leg inside the plan's limits and the tilt
    rate inside its limit at every sample of the current horizon from the current state
    (exact kinematics, :meth:`MPCCueing._shifted_plan_if_feasible`; it was proved feasible
    for its own state only), else to braking every free freedom to rest over one sample
    (:attr:`solver_failures`, :attr:`failure_counts`, :attr:`fallback_counts`). DAQP's
    iteration limit is ``n_max_solver_iterations``.

Miscue phase
    The horizons switch to ``n_prediction_miscue`` / ``n_control_miscue``, and with
    ``miscue_cost = "acceleration"`` the cost becomes ``sum |u_j|^2 + |u_j - u_{j-1}|^2``
    (:mod:`.surge`, "Miscue phase").

End of sample
    The accelerations applied over the coming sample (the plan's first input, or a
    fallback's) are checked against the actuator limits at the sample's exact end state
    with the exact kinematics (leg acceleration at the start pose with the start and end
    rates and at the end pose) and scaled down by bisection if they fail
    (:meth:`MPCCueing._limit_sample_accelerations`); from a state already beyond a stroke
    or velocity limit (a disturbance) they are scaled to the acceleration limits alone (a
    brake as hard as the legs allow). The cueing chain's safety layer enforces the leg
    limits on the emitted demand.

Surge alone (``freedoms = "surge"``, the paper's problem)
    The same code path with ``nf = 1``: the state is the 15 vestibular states and surge
    and its rate; the other channels' errors do not depend on the input (same optimum as
    the x otolith alone); per sample six stroke, six velocity and six acceleration rows
    (one per leg, the exact Jacobian along the plan). The separate single-axis formulation
    this replaced intersected the six legs into one row per quantity and sample, with the
    stroke as an exact interval on surge from a 0.5 mm table (a linearisation about one
    fixed pose stopped the platform about 0.2 m short of the rear; linearised along the
    plan, as here, it does not). Measured on the default braking (library, no safety
    layer, no move blocking; ``benchmarks/mpc_surge_formulation.py``, docs/mpc-6dof.md):
    perceived RMS error equal to 0.02 % (default horizons) and to the fourth digit
    (``Hp = Hu = 10``, the comparison's). The paper's problem has no move blocking: the
    comparison (:data:`cueing.compare.COMPARISON_SETTINGS`) sets ``n_move_block = 1``; the
    default blocks of 4 are for six freedoms.
"""

from __future__ import annotations

import collections
import math
import threading
import time
from typing import Any

import daqp
import numpy as np
import osqp
from numpy.typing import ArrayLike, NDArray
from scipy import sparse

from ... import kernels, lap
from ...frames import STANDARD_GRAVITY, euler_rate_matrix
from ...hexapod import Hexapod
from ...io.tracks import load_any_track
from ...perception import linearise
from ...vestibular import REID_NAHON_1985, vestibular_ss
from ..base import Phase, PlatformDemand
from .constraints import leg_rows
from .preview import LapPreview
from .surge import (
    DAQP_STATUS,
    MAX_HORIZON,
    MPCBase,
    MPCParameters,
    MPCSolverError,
    _max_violation,
    _zoh,
    parse_freedoms,
)

__all__ = ["LAP_TUNING", "CoupledMPCCueing", "MPCCueing"]

#: The coupled MPC's tuning of the lap comparison (:data:`cueing.compare.LAP_RUNS`, with
#: and without the lap preview; Cueing FMU ``mpc.<name>``): the library defaults with heave
#: held at ``initial_pose``, the perceived tilt-rate rows and the decaying reference.
#: Planned freely, heave went down by 0.10 m together with surge
#: and pitch on the built-in chicane (MPC + preview: surge -0.14 m, heave -0.10 m, pitch
#: 4.1 deg), the region where the default platform's ``sigma_min(J)`` collapses
#: (:mod:`cueing.safety`, singular at heave -0.12 to -0.13 m): the safety layer then held
#: the demand off the singular pose on 1391 of 6000 samples (perceived roll/pitch rates
#: above the tilt threshold), whereas the lap's vertical cue (``vertical_reference_gain``
#: 0.1 of the small ``f_z - g`` of a flat track) gains little from heave. Measured through
#: the FMU chain on the five lap segments: docs/mpc-6dof.md, "Lap tuning". The perceived
#: tilt-rate rows keep the canals' roll/pitch rates at the 3 deg/s threshold (module notes,
#: "Perceived tilt rate"); without a preview, the reference decays with a 0.5 s time constant
#: (module notes, "Reference"). Chosen in two steps (docs/mpc-6dof.md "Lap tuning"): on the
#: five lap segments through the FMU chain (``benchmarks/mpc_decay_sweep.py``) every value
#: of 0.5-1.0 s beats the classical washout's lateral RMS error and correlation with the
#: safety layer idle since the tail's trust region (``plan_change_margin``; before it the
#: plan's tail left the workspace at every decay time and 0.6-0.8 s and 1 s made the layer
#: act on Monza); on whole laps (``benchmarks/achieved_motion_laps.py --set
#: reference_decay_time=...``) 0.5 s gives the fewest samples with the layer acting on each
#: of the four laps of 0.5 and 0.9 s (near-singular poses the MPC has no row for, see the
#: docs). 0.9 s was the choice before the trust region. The stroke rows keep 20 mm off each
#: end (``leg_length_margin``; default 3 mm): the MPC has no row on the distance to a
#: singular pose, and the default platform's come with legs at full length and a tilt of
#: more than ten degrees in a long corner, where the safety layer then holds the demand;
#: with 20 mm the layer acted on fewer whole-lap samples on each of the four laps, with and
#: without preview (``achieved_motion_laps.py --set leg_length_margin=0.02``), at a cost of
#: at most a few tenths of a percent on the five segments
#: (``mpc_decay_library.py --set leg_length_margin=0.02``; session 9, issue 11 note).
LAP_TUNING: dict[str, Any] = {
    "freedoms": "surge,sway,roll,pitch,yaw",
    "tilt_perceived_rate_bound": True,
    "reference_decay_time": 0.5,
    "leg_length_margin": 0.02,
}

FloatArray = NDArray[np.float64]

_SOLVE_TIME_BUFFER = 200_000
_REST = np.array([0.0, 0.0, STANDARD_GRAVITY, 0.0, 0.0, 0.0])
_ACCEPT_TOL = 1e-3  # relative constraint violation accepted from a solver (as surge)


def _compact(g: FloatArray, nf: int) -> FloatArray:
    """``(m, nf, nb nf)`` map from the QP variables (input of freedom ``f`` over block
    ``k`` at ``k nf + f``) to per-freedom quantities, as ``(m, nf, nb)``: its entries
    ``(f, k nf + f)``. The others are zero (each freedom is its own double integrator);
    checked, exactly."""
    m, _, nvar = g.shape
    g4 = g.reshape(m, nf, nvar // nf, nf)
    out = np.ascontiguousarray(np.diagonal(g4, axis1=1, axis2=3).transpose(0, 2, 1))
    rest = g4.copy()
    for f in range(nf):
        rest[:, f, :, f] = 0.0
    if np.any(rest != 0.0):
        raise AssertionError("coupled MPC: a freedom's pose depends on another's input")
    return out


_DAQP = threading.local()


def _daqp_model() -> tuple[Any, list[Any]]:
    """This thread's DAQP workspace (:class:`daqp.Model`, not picklable: never part of an
    MPC's state) and the Hessian, cost vector and rows it was last set up with."""
    model = getattr(_DAQP, "model", None)
    if model is None:
        model = _DAQP.model = daqp.Model()
        _DAQP.last = [None, None, None]
    return model, _DAQP.last


def _rate_share(pose: FloatArray, rate: FloatArray, e0: FloatArray) -> FloatArray:
    """Body angular velocity the linear model leaves out, ``E(q) q' - E(q0) q'`` (N, 3), of
    full poses and pose rates (N, 6) (:func:`cueing.frames.euler_rate_matrix`): mostly the
    yaw rate's share at a tilt, ``-sin(pitch) yaw'`` in roll and ``sin(roll) cos(pitch)
    yaw'`` in pitch."""
    sr, cr = np.sin(pose[:, 3]), np.cos(pose[:, 3])
    sp, cp = np.sin(pose[:, 4]), np.cos(pose[:, 4])
    dr, dp, dy = rate[:, 3], rate[:, 4], rate[:, 5]
    w = np.column_stack((dr - sp * dy, cr * dp + sr * cp * dy, -sr * dp + cr * cp * dy))
    out: FloatArray = w - rate[:, 3:] @ e0.T
    return out


def _preview_times(hp: int, T: float) -> FloatArray:
    """``(k + 0.5) T``, k = 0..hp-1 (:meth:`MPCCueing._tau`)."""
    tau = np.arange(hp, dtype=float) + 0.5
    tau *= T
    return tau


def _reference_maps_of(
    a: FloatArray, b: FloatArray, c: FloatArray, hp: int
) -> tuple[FloatArray, FloatArray]:
    """``phi``, ``gam`` of ``r = phi x + gam u`` over hp samples for the model (a, b, c)
    (:meth:`MPCCueing._reference_maps`)."""
    n = a.shape[0]
    phi = np.empty((hp * 6, n))
    gam = np.zeros((hp * 6, hp * 6))
    ak = np.eye(n)
    markov = []
    for k in range(hp):
        markov.append(c @ ak @ b)  # C A^k B
        ak = a @ ak
        phi[k * 6 : (k + 1) * 6] = c @ ak  # C A^(k+1)
    for k in range(hp):
        for j in range(k + 1):
            gam[k * 6 : (k + 1) * 6, j * 6 : (j + 1) * 6] = markov[k - j]
    return phi, gam


def _close(have: Any, want: FloatArray) -> bool:
    """``have`` is a float array of ``want``'s shape within 1e-9 of its largest magnitude."""
    return (
        isinstance(have, np.ndarray)
        and have.dtype == want.dtype
        and have.shape == want.shape
        and bool(
            np.all(np.abs(have - want) <= 1e-9 * max(1.0, float(np.max(np.abs(want), initial=0.0))))
        )
    )


class _CoupledQP:
    """Condensed cost matrices for one horizon pair and cost (constant between solves)."""

    def __init__(self, owner: MPCCueing, hp: int, hu: int, cost: str) -> None:
        p = owner.params
        ad, bd = owner._Ad, owner._Bd
        nx, nf = bd.shape
        blk = p.n_move_block
        nb = -(-hu // blk)
        nvar = nb * nf
        # u (hu*nf) = M z (nvar)
        m = np.zeros((hu * nf, nvar))
        for j in range(hu):
            m[j * nf : (j + 1) * nf, (j // blk) * nf : (j // blk + 1) * nf] = np.eye(nf)
        apows = [np.eye(nx)]
        for _ in range(hp):
            apows.append(ad @ apows[-1])
        phi = np.stack(apows[1:])  # (hp, nx, nx)
        gam_u = np.zeros((hp, nx, hu * nf))
        for k in range(1, hp + 1):
            for j in range(min(k, hu)):
                gam_u[k - 1, :, j * nf : (j + 1) * nf] = apows[k - 1 - j] @ bd
        gam = gam_u @ m  # (hp, nx, nvar)
        cz = owner._Cz  # (nz, nx): perceived channels, rates, poses of the freedoms
        if cost == "acceleration":
            wz = np.zeros(cz.shape[0])
            wu, wdu = 1.0, 1.0
        else:
            wz = owner._Wz
            wu, wdu = p.input_weight, p.input_rate_weight
        psi = cz @ phi  # (hp, nz, nx)
        theta = cz @ gam  # (hp, nz, nvar)
        wt = theta * wz[None, :, None]
        h = np.einsum("kzv,kzw->vw", theta, wt)
        d = np.eye(hu) - np.eye(hu, k=-1)
        dd = np.kron(d.T @ d, np.eye(nf))
        h = h + m.T @ (wu * np.eye(hu * nf) + wdu * dd) @ m
        self.hessian = np.ascontiguousarray(0.5 * (h + h.T))
        self.g_x = np.einsum("kzv,kzx->vx", wt, psi)  # (nvar, nx) times x0
        self.g_r = -wt[:, :6, :].transpose(2, 0, 1).reshape(nvar, hp * 6)  # times r (hp*6)
        first = np.zeros((hu * nf, nf))
        first[:nf] = np.eye(nf)
        self.g_uprev = -wdu * (m.T @ first)  # (nvar, nf) times u_{-1}
        nv = owner._n_vest
        iq = slice(nv, nv + nf)
        iv = slice(nv + nf, nv + 2 * nf)
        self.phi_q, self.phi_v = phi[:, iq, :], phi[:, iv, :]
        self.gam_q, self.gam_v = gam[:, iq, :], gam[:, iv, :]
        self.m = m.reshape(hu, nf, nvar)  # u_j = m[j] @ z
        self.m2 = np.ascontiguousarray(m)  # (hu nf, nvar)
        self.gam_q2 = np.ascontiguousarray(self.gam_q.reshape(hp * nf, nvar))
        self.gam_v2 = np.ascontiguousarray(self.gam_v.reshape(hp * nf, nvar))
        # acceleration rows: each input block at the two poses its ends act at (module notes)
        # (an input held over samples j..j' acts at the poses of samples j..j'+1)
        acc_k, acc_b = [], []
        for b in range(nb):
            j0, j1 = b * blk, min((b + 1) * blk, hu)
            for k in (j0, j1):
                acc_k.append(k)
                acc_b.append(b)
        sel = np.zeros((nb, nf, nvar))
        for b in range(nb):
            sel[b, :, b * nf : (b + 1) * nf] = np.eye(nf)
        self.acc_k = np.array(acc_k, dtype=np.intp)
        # Sample indices (1..hp) of the rows (module notes, "Constraints"): tilt rate at the
        # block ends, leg velocity at every sample, stroke at 1..Hu and Hp.
        self.tilt_k = np.array(sorted({min((b + 1) * blk, hu) for b in range(nb)}), np.intp)
        self.rate_k = np.arange(1, hp + 1, dtype=np.intp)
        self.stroke_k = np.array(sorted(set(range(1, hu + 1)) | {hp}), dtype=np.intp)
        # positions in stroke_k of the tail's trust-region samples Hu and Hp
        self.trust_idx = np.searchsorted(self.stroke_k, sorted({hu, hp})).astype(np.intp)
        self.acc_sel = sel[np.array(acc_b, dtype=np.intp)]
        self.hp, self.hu, self.nvar, self.cost = hp, hu, nvar, cost
        # constant parts of the constraint rows (:meth:`CoupledMPCCueing._constraints`):
        # the maps at the row samples, contiguous for the compiled kernel; the tilt-rate
        # rows (constant rows, only their bounds change); the free response map
        self.gam_stroke = _compact(self.gam_q[self.stroke_k - 1], nf)
        self.gam_rate = _compact(self.gam_v[self.rate_k - 1], nf)
        self.acc_compact = _compact(self.acc_sel, nf)
        tilt = owner._tilt_rows
        self.tilt_rows = np.ascontiguousarray(
            self.gam_v[self.tilt_k - 1][:, tilt, :].transpose(1, 0, 2).reshape(-1, nvar)
        )
        # fv.ravel() index of each tilt row's rate: freedom j (tilt_rows order) at tilt_k
        self.tilt_flat = (
            (self.tilt_k[None, :] - 1) * nf + np.array(tilt, dtype=np.intp)[:, None]
        ).ravel()
        self.n_leg_rows = 6 * (self.stroke_k.size + self.rate_k.size + self.acc_k.size)
        self.n_tilt_rows = self.tilt_rows.shape[0]
        # perceived tilt-rate rows (tilt_perceived_rate_bound): the canal outputs of the
        # free tilts (channel omega_x for roll, omega_y for pitch) at every sample 1..hp,
        # sample-major: row k * nc + c, its free response perc_phi @ x0
        ch = owner._perc_channels
        if ch:
            c_perc = owner._C[ch]  # (nc, nx)
            self.perc_rows = np.ascontiguousarray((c_perc @ gam).reshape(-1, nvar))
            self.perc_phi = np.ascontiguousarray((c_perc @ phi).reshape(-1, nx))
        else:
            self.perc_rows = np.zeros((0, nvar))
            self.perc_phi = np.zeros((0, nx))
        self.n_rows = self.n_leg_rows + self.n_tilt_rows + self.perc_rows.shape[0]
        # the coupling state's share of the perceived rows (rows of the channels ch of the
        # car model's condensed response at T, columns of the body-rate share: the rest of
        # the input is zero) and the decaying reference's response to the car's current
        # stimulus (gam_r u with u_k = exp(-tau_k / tau_r) u_now: one (hp 6, 6) map)
        phi_r, gam_r = owner._reference_maps(hp)
        rows = np.array([k * 6 + c for k in range(hp) for c in ch], dtype=np.intp)
        cols = np.array([j * 6 + 3 + i for j in range(hp) for i in range(3)], dtype=np.intp)
        self.perc_couple_phi = np.ascontiguousarray(phi_r[rows])
        self.perc_couple_gam = np.ascontiguousarray(gam_r[rows][:, cols])
        decay = p.reference_decay_time
        if decay > 0.0:
            e = np.exp(-owner._tau(hp) / decay)
            self.ref_decay = np.ascontiguousarray(
                (gam_r.reshape(hp * 6, hp, 6) * e[None, :, None]).sum(axis=1)
            )
        else:
            self.ref_decay = np.zeros((hp * 6, 6))
        self.phi_qv = np.concatenate((self.phi_q, self.phi_v)).reshape(2 * hp * nf, -1)
        self.sense: NDArray[np.intc] | None = None  # DAQP warm start (active set)

    def mismatch(self, reference: _CoupledQP) -> str | None:
        """What in this QP (read from a saved state) differs from ``reference``, the one
        built for the same horizons and cost, or None. Every array: the same shape, dtype
        and layout, integers equal, floats within 1e-9 of the array's largest magnitude
        (the same build on another machine may round differently); every other value
        equal; the DAQP warm start ``sense``: None or one flag per constraint row, 0
        (inactive), 1 (active at the upper bound) or 3 (at the lower). DAQP takes the
        number of variables from the constraint matrix and reads the Hessian and the cost
        vector by it unchecked: a Hessian or cost map of another size would make it read
        out of bounds."""
        mine, ref = vars(self), vars(reference)
        if set(mine) != set(ref):
            return f"attributes {sorted(set(mine) ^ set(ref))} differ from this FMU's QP"
        for name, want in ref.items():
            have = mine[name]
            if name == "sense":
                continue
            if isinstance(want, np.ndarray):
                if not (isinstance(have, np.ndarray) and have.dtype == want.dtype):
                    return f"{name}: not a {want.dtype} array"
                if have.shape != want.shape:
                    return f"{name}: shape {have.shape}, expected {want.shape}"
                if want.flags.c_contiguous and not have.flags.c_contiguous:
                    return f"{name}: not C-contiguous"
                if want.dtype.kind == "f":
                    scale = max(1.0, float(np.max(np.abs(want), initial=0.0)))
                    if not np.all(np.abs(have - want) <= 1e-9 * scale):
                        return f"{name}: other values than this FMU's QP of these horizons"
                elif not np.array_equal(have, want):
                    return f"{name}: other values than this FMU's QP of these horizons"
            elif type(have) is not type(want) or have != want:
                return f"{name}: {have!r}, expected {want!r}"
        sense = mine["sense"]
        if sense is not None and not (
            isinstance(sense, np.ndarray)
            and sense.dtype == np.intc
            and sense.shape == (self.n_rows,)
            and np.all((sense == 0) | (sense == 1) | (sense == 3))
        ):
            return (
                f"sense (DAQP warm start): expected None or {self.n_rows} flags 0, 1 or 3 "
                "(int32)"
            )
        return None


class MPCCueing(MPCBase):
    """Model predictive cueing with per-leg actuator constraints, for any selection of the
    six freedoms (module notes; ``freedoms = "surge"``, the default, is the paper's problem).

    Parameters
    ----------
    dt : float
        Loop sample time [s]; ``params.sample_time`` must be an integer multiple of it.
    params : MPCParameters, optional
        Tuning; the documented defaults (surge) if omitted.
    initial_pose : array_like of shape (6,), optional
        Initial and target pose ``[surge, sway, heave, roll, pitch, yaw]`` [m, rad]; zeros
        if omitted. The held freedoms stay there. Use :func:`~.surge.prepositioned_pose` to
        start at the front of the workspace for braking, as the paper's results do.
    hexapod : Hexapod, optional
        Platform whose actuator limits constrain the plan; the default hexapod if omitted.
    solver : {"daqp", "osqp"}, optional
        QP solver; overrides ``params.solver`` (the cueing FMU's ``mpc.solver``).

    Attributes
    ----------
    freedoms : tuple of int
        Indices of the planned pose coordinates (pose-vector order).
    lap_preview : LapPreview or None
        The lap the reference is previewed from (``preview = "lap"``).
    params : MPCParameters
        The parameters in use.
    initial_pose : numpy.ndarray of shape (6,)
        Initial / target pose [m, rad].
    hexapod : Hexapod
        The platform.
    solver : str
        The QP solver in use (``"daqp"`` or ``"osqp"``).
    n_prediction, n_control : int
        Horizons in use [MPC samples] (:meth:`set_horizons`).
    n_substeps : int
        Loop steps per MPC sample.
    solve_times : collections.deque of float
        Wall time of each MPC update (rows, QP and solve) [s].
    solver_failures : int
        MPC samples at which no acceptable plan was obtained (fallback used).
    inaccurate_solves : int
        Accepted OSQP ``solved inaccurate`` results.
    last_status : str
        Status of the last solve (``"solved"``, ``"solved relaxed (first try: ...)"``, an
        OSQP status, a :data:`~.surge.DAQP_STATUS` string, ``"bounds infeasible"``,
        ``"time budget exceeded (...)"``), ``"not solved"`` before the first.
    fallback_active : bool
        Whether the accelerations applied now come from a fallback.
    last_fallback : str
        The last fallback applied: ``"shifted plan"``, ``"brake"`` or ``"none"`` (never).
    fallback_counts, failure_counts : dict of str to int
        MPC samples per fallback kind and per failure status.
    relaxed_solves : int
        MPC samples whose plan came from the relaxed retry (module notes, "Solver").
    sample_limited : int
        MPC samples whose applied accelerations the end-of-sample check scaled down
        (:meth:`_limit_sample_accelerations`).
    sample_unresolved : int
        MPC samples at which even zero acceleration leaves a leg outside its stroke or
        velocity limit by the sample's end (a state from outside, e.g. a disturbance): the
        accelerations are then scaled to the acceleration limits alone.
    """

    name = "mpc"

    def __init__(
        self,
        dt: float,
        params: MPCParameters | None = None,
        initial_pose: ArrayLike | None = None,
        hexapod: Hexapod | None = None,
        solver: str | None = None,
    ) -> None:
        self._configure(dt, params, initial_pose, hexapod, solver, MPCParameters)
        params, lim = self.params, self.hexapod.limits
        l0 = self.hexapod.leg_lengths(self.initial_pose)
        m = params.leg_length_margin
        if np.any(l0 < lim.min_length + m) or np.any(l0 > lim.max_length - m):
            raise ValueError(
                f"initial_pose: got {self.initial_pose.tolist()!r}, which puts a leg within "
                f"leg_length_margin ({m!r} m) of its stroke end"
            )
        self.freedoms = parse_freedoms(params.freedoms)
        self._build_model()
        self._qp_cache: dict[tuple[int, int, str], _CoupledQP] = {}
        self._preview6: tuple[FloatArray, FloatArray, FloatArray] | None = None
        self._ref_maps6: dict[int, tuple[FloatArray, FloatArray]] = {}
        self._taus: dict[int, FloatArray] = {}
        self.lap_preview: LapPreview | None = None
        if params.preview == "lap":
            try:
                track = (
                    load_any_track(params.preview_track_file)
                    if params.preview_track_file
                    else lap.default_track()
                )
            except (lap.TrackError, OSError, ValueError) as exc:
                raise ValueError(
                    f"preview_track_file: got {params.preview_track_file!r}, expected a "
                    f"readable track TOML or TUMFTM CSV ({exc})"
                ) from None
            car = lap.car_from_spec(params.preview_car)  # valid: MPCParameters checked it
            try:
                self.lap_preview = LapPreview.from_lap(track, car, dt=self.dt)
            except ValueError as exc:  # a car that the lap refuses (e.g. against dt)
                raise ValueError(
                    f"preview_car: got {params.preview_car!r}: no lap of the preview track ({exc})"
                ) from None
        self.lap_distance = 0.0
        self.reset()

    # ------------------------------------------------------------------ construction
    def _build_model(self) -> None:
        p = self.params
        idx = self.freedoms
        nf = len(idx)
        lin = linearise(self.initial_pose, freedoms=idx)
        a, b = np.asarray(lin.sys.A), np.asarray(lin.sys.B)
        c = np.asarray(lin.sys.C)
        nv = lin.n_vestibular
        nx = a.shape[0]
        self._n_vest = nv
        self._Ad, self._Bd = _zoh(a, b, self._T)
        self._C = c  # (6, nx) perceived deviation
        rot = np.array([i >= 3 for i in idx])
        cz = np.zeros((6 + 2 * nf, nx))
        cz[:6] = c
        cz[6 : 6 + nf, nv + nf :] = np.eye(nf)  # rates
        cz[6 + nf :, nv : nv + nf] = np.eye(nf)  # poses
        self._Cz = cz
        self._Wz = np.concatenate(
            (
                np.full(3, p.perception_weight),
                np.full(3, p.angular_velocity_error_weight),
                np.where(rot, p.rotation_velocity_weight, p.velocity_weight),
                np.where(rot, p.rotation_displacement_weight, p.displacement_weight),
            )
        )
        # the car driver's vestibular model (deviation from rest), at dt and at T
        vest = vestibular_ss(REID_NAHON_1985)
        av, bv, cv = np.asarray(vest.A), np.asarray(vest.B), np.asarray(vest.C)
        self._Avc, self._Bvc = _zoh(av, bv, self.dt)
        self._AvT, self._BvT = _zoh(av, bv, self._T)
        self._Cv = cv
        # perceived steady state of the operating stimulus, relative to sitting at rest:
        # subtracted from the reference (module notes)
        dc = -cv @ np.linalg.solve(av, bv)
        self._offset = dc @ (lin.stimulus - _REST)
        self._gains = np.array(
            [
                p.reference_gain,
                p.lateral_reference_gain,
                p.vertical_reference_gain,
                p.angular_reference_gain,
                p.angular_reference_gain,
                p.angular_reference_gain,
            ]
        )
        self._tilt_rows = [j for j, i in enumerate(idx) if i in (3, 4)]
        # perceived channels of the free tilts (roll -> omega_x = channel 3, pitch ->
        # omega_y = channel 4), bounded with tilt_perceived_rate_bound
        self._perc_channels = [i for i in idx if i in (3, 4)] if p.tilt_perceived_rate_bound else []
        # Euler-rate matrix at initial_pose: the linear model's canal input is E0 q'
        self._E0 = euler_rate_matrix(self.initial_pose[3], self.initial_pose[4])
        self._w_in = np.zeros(6)  # [0, 0, 0, delta omega], coupling-state input
        # the compiled row kernel's fixed arguments: free coordinates, leg geometry
        # (platform joints b_i and h e_z - a_i), bounds of the stroke/velocity/acceleration rows
        geo, lim = self.hexapod.geometry, self.hexapod.limits
        self._free = np.array(idx, dtype=np.intp)
        # end-of-sample check (:meth:`_sample_violation`): actuator limits and buffers
        self._limits = np.array(
            [lim.min_length, lim.max_length, lim.max_velocity, lim.max_acceleration]
        )
        self._eos_buf = (*(np.zeros(6) for _ in range(7)), np.empty((3, 6)))
        # zeros, not empty: the buffers are in saved states, which stay deterministic
        self._trust_buf = (np.zeros(6), np.zeros((6, 6)), np.zeros(6))
        # the tail's trust region (plan_change_margin), with more than one freedom
        self._trust = p.plan_change_margin > 0.0 and nf > 1
        self._joints = np.ascontiguousarray(geo.platform_joints, dtype=float)
        self._h_minus_a = np.ascontiguousarray(
            np.array([0.0, 0.0, geo.neutral_height]) - geo.base_joints, dtype=float
        )
        self._row_bounds = np.array(
            [
                lim.min_length + p.leg_length_margin,
                lim.max_length - p.leg_length_margin,
                p.velocity_limit_fraction * lim.max_velocity,
                p.acceleration_limit_fraction * lim.max_acceleration,
            ]
        )
        c_car = -self._Bvc @ (self._gains * _REST)
        self._M_car1 = np.ascontiguousarray(
            np.hstack((self._Avc, self._Bvc * self._gains, c_car[:, None]))
        )
        self._fw1 = np.ones(7)  # [f; w; 1]
        self._no_output = np.empty(0)
        contiguous = list(idx) == list(range(idx[0], idx[-1] + 1))
        self._sel: slice | NDArray[np.intp] = (
            slice(idx[0], idx[-1] + 1) if contiguous else np.array(idx, dtype=np.intp)
        )

    def _qp(self) -> _CoupledQP:
        key = (self.n_prediction, self.n_control, self._cost)
        qp = self._qp_cache.get(key)
        if qp is None:
            qp = _CoupledQP(self, *key)
            self._qp_cache[key] = qp
        return qp

    # ------------------------------------------------------------------ configuration
    def set_preview(
        self,
        time: ArrayLike | None,
        specific_force: ArrayLike | None,
        angular_velocity: ArrayLike | None = None,
    ) -> None:
        """Give the MPC the car's known future motion instead of the constant hold.

        Parameters
        ----------
        time : array_like of shape (M,) or None
            Strictly increasing times on the algorithm's clock (``k dt`` at the k-th step).
            ``None`` (with ``specific_force=None``) removes the preview.
        specific_force : array_like of shape (M, 3) or None
            Car specific force [m/s^2].
        angular_velocity : array_like of shape (M, 3), optional
            Car angular velocity [rad/s]; zero if omitted.
        """
        if time is None and specific_force is None:
            self._preview6 = None
            return
        t = np.array(time, dtype=float)
        f = np.array(specific_force, dtype=float)
        w = np.zeros_like(f) if angular_velocity is None else np.array(angular_velocity, float)
        if t.ndim != 1 or t.size < 2 or f.shape != (t.size, 3) or w.shape != f.shape:
            raise ValueError(
                f"time, specific_force, angular_velocity: got shapes {t.shape}, {f.shape}, "
                f"{w.shape}, expected (M,), (M, 3), (M, 3) with M >= 2"
            )
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(f)) and np.all(np.isfinite(w))):
            raise ValueError("time, specific_force, angular_velocity: expected finite values")
        if np.any(np.diff(t) <= 0.0):
            raise ValueError("time: expected strictly increasing values")
        self._preview6 = (t, f, w)

    def set_lap_distance(self, distance: float) -> None:
        """The car's lap distance at the coming :meth:`step` [m] (for ``preview = "lap"``)."""
        d = float(distance)
        if not math.isfinite(d):
            raise ValueError(f"lap_distance: got {distance!r}, expected a finite value [m]")
        self.lap_distance = d

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Return to the initial state: at ``initial_pose``, at rest, default horizons."""
        p = self.params
        nf = len(self.freedoms)
        self.n_prediction = p.n_prediction
        self.n_control = p.n_control
        self._cost = "perception"
        self._k = 0
        self._q = np.zeros(nf)  # pose deviation of the freedoms from initial_pose
        self._qd = np.zeros(nf)
        self._u = np.zeros(nf)  # acceleration applied over the current MPC sample
        self._x_sim = np.zeros(self._n_vest)
        self._x_car = np.zeros(self._Avc.shape[0])
        # canal response (vestibular state of the car model, at T) to the body-rate share
        # the linear model leaves out (the yaw rate at the tilt; module notes, "Perceived
        # tilt rate")
        self._x_couple = np.zeros(self._AvT.shape[0])
        self._plan: FloatArray | None = None  # (hu, nf) inputs from the sample applied
        self._plan_q: FloatArray | None = None  # (hp, nf) predicted at samples 1..hp
        self._plan_qd: FloatArray | None = None
        self.solve_times: collections.deque[float] = collections.deque(maxlen=_SOLVE_TIME_BUFFER)
        self.solver_failures = 0
        self.inaccurate_solves = 0
        self.relaxed_solves = 0  # solves accepted only after the relaxed retry
        self.last_status = "not solved"
        self.fallback_active = False
        self.last_fallback = "none"
        self.fallback_counts = {"shifted plan": 0, "brake": 0}
        self.sample_limited = 0
        self.sample_unresolved = 0
        self.failure_counts: dict[str, int] = {}
        self.last_solution: FloatArray | None = None
        self._phase = Phase.ONSET
        for qp in getattr(self, "_qp_cache", {}).values():
            qp.sense = None
        self._qp()

    def __getstate__(self) -> dict[str, Any]:
        return self.__dict__.copy()  # no solver objects are kept between solves

    def check_restored(self, running: MPCCueing | None = None) -> None:
        """Check this instance, read from a saved state, before it solves: raise
        ValueError naming what is wrong (:mod:`cueing.state_format` calls it).

        The horizons in use and the key of every cached QP, preview-time vector and
        reference map are one of the two phases' (``params``: onset, miscue); every
        cached QP equals the one built for its key (:meth:`_CoupledQP.mismatch`) by
        ``running`` (the instance the state replaces, set up with the same parameters:
        its own QP of that key if it holds one) or, without it, by this instance's own
        model; the preview times and reference maps equal theirs to the same tolerance;
        the plan has one column per freedom. The cache of a horizon the running
        instance does not hold is checked as fully as one it does."""
        ref = self if running is None else running
        p = ref.params
        nf = len(ref.freedoms)
        phases = {
            (p.n_prediction, p.n_control, "perception"),
            (p.n_prediction_miscue, p.n_control_miscue, p.miscue_cost),
        }
        if max(hp for hp, _hu, _cost in phases) > MAX_HORIZON:
            raise ValueError(
                f"params: prediction horizons {sorted(hp for hp, _, _ in phases)!r}, "
                f"expected <= {MAX_HORIZON} MPC samples"
            )
        now = (self.n_prediction, self.n_control, self._cost)
        if now not in phases:
            raise ValueError(
                f"horizons and cost in use {now!r}, expected one of the phases' "
                f"{sorted(phases)!r}"
            )
        for key, qp in self._qp_cache.items():
            if key not in phases:
                raise ValueError(f"_qp_cache: a QP of {key!r}, not a phase's {sorted(phases)!r}")
            if not isinstance(qp, _CoupledQP):
                raise ValueError(f"_qp_cache[{key!r}]: a {type(qp).__name__}, expected a QP")
            hp, hu, cost = key
            nvar = -(-hu // p.n_move_block) * nf
            h, g_r = getattr(qp, "hessian", None), getattr(qp, "g_r", None)
            if not (
                isinstance(h, np.ndarray)
                and h.shape == (nvar, nvar)
                and isinstance(g_r, np.ndarray)
                and g_r.shape == (nvar, 6 * hp)
            ):
                raise ValueError(
                    f"_qp_cache[{key!r}]: hessian / g_r not of shapes {(nvar, nvar)} / "
                    f"{(nvar, 6 * hp)} ({nf} freedoms, blocks of {p.n_move_block})"
                )
            reference = (running._qp_cache.get(key) if running is not None else None) or (
                _CoupledQP(ref, hp, hu, cost)
            )
            problem = qp.mismatch(reference)
            if problem is not None:
                raise ValueError(f"_qp_cache[{key!r}]: {problem}")
        horizons = {hp for hp, _hu, _cost in phases}
        for hp, tau in self._taus.items():
            want = _preview_times(hp, ref._T) if hp in horizons else None
            if want is None or not _close(tau, want):
                raise ValueError(f"_taus[{hp!r}]: not the preview times of a phase's horizon")
        for hp, maps in self._ref_maps6.items():
            if hp not in horizons or not (isinstance(maps, tuple) and len(maps) == 2):
                raise ValueError(f"_ref_maps6[{hp!r}]: not the maps of a phase's horizon")
            want_maps = (
                running._ref_maps6.get(hp) if running is not None else None
            ) or _reference_maps_of(ref._AvT, ref._BvT, ref._Cv, hp)
            if not all(_close(a, b) for a, b in zip(maps, want_maps, strict=True)):
                raise ValueError(f"_ref_maps6[{hp!r}]: other maps than this FMU's")
        for name in ("_plan", "_plan_q", "_plan_qd", "last_solution"):
            plan = getattr(self, name)
            if plan is not None and not (plan.ndim == 2 and plan.shape[1] == nf):
                raise ValueError(f"{name}: shape {plan.shape}, expected (n, {nf})")

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)

    # ------------------------------------------------------------------ MPC
    def _reference(self, hp: int) -> FloatArray:
        """Car driver's perceived deviation over samples 1..hp, (hp, 6), minus the offset."""
        tau = self._tau(hp)
        if self.lap_preview is None and self._preview6 is None:
            decay = self.params.reference_decay_time
            if decay <= 0.0:
                r_now = self._Cv @ self._x_car - self._offset
                return np.tile(r_now, (hp, 1))
            # reference model (module notes, "Reference"): the car's current stimulus
            # decaying to rest, through the car driver's vestibular model
            u_now = (self._fw1[:6] - _REST) * self._gains
            phi, _gam = self._reference_maps(hp)
            ref_decay = self._qp().ref_decay
            if ref_decay.shape[0] != hp * 6:  # not the horizon in use (not reached)
                raise AssertionError("coupled MPC: reference for another horizon")
            out_d: FloatArray = (phi @ self._x_car + ref_decay @ u_now).reshape(hp, 6)
            return out_d - self._offset
        if self.lap_preview is not None:
            fw = self.lap_preview.stimulus(self.lap_preview.time_at(self.lap_distance) + tau)
        else:
            assert self._preview6 is not None
            t, fp, wp = self._preview6
            ts = self._k * self.dt + tau
            fw = np.column_stack(
                [np.interp(ts, t, fp[:, i]) for i in range(3)]
                + [np.interp(ts, t, wp[:, i]) for i in range(3)]
            )
        u = (fw - _REST) * self._gains  # (hp, 6)
        phi, gam = self._reference_maps(hp)
        out: FloatArray = (phi @ self._x_car + gam @ u.reshape(-1)).reshape(hp, 6)
        return out - self._offset

    def _tau(self, hp: int) -> FloatArray:
        """Preview times ahead, mid-sample: ``(k + 0.5) T``, k = 0..hp-1 (cached per hp)."""
        tau = self._taus.get(hp)
        if tau is None:
            tau = _preview_times(hp, self._T)
            self._taus[hp] = tau
        return tau

    def _reference_maps(self, hp: int) -> tuple[FloatArray, FloatArray]:
        """Condensed car vestibular response at T: ``r = phi x + gam u`` (cached per hp)."""
        maps = self._ref_maps6.get(hp)
        if maps is None:
            maps = _reference_maps_of(self._AvT, self._BvT, self._Cv, hp)
            self._ref_maps6[hp] = maps
        return maps

    def _linearisation_trajectory(self, hp: int) -> tuple[FloatArray, FloatArray]:
        """Full poses and pose rates ``q_bar_k, q'_bar_k``, k = 0..hp, (hp + 1, 6)."""
        pose = np.empty((hp + 1, 6))
        pose[:] = self.initial_pose
        rate = np.zeros((hp + 1, 6))
        sel = self._sel
        # views when the freedoms are contiguous (written in place), copies otherwise
        q = pose[:, sel] if isinstance(sel, slice) else np.empty((hp + 1, len(self.freedoms)))
        qd = rate[:, sel] if isinstance(sel, slice) else np.empty_like(q)
        q[0], qd[0] = self._q, self._qd
        if self._plan_q is None or self._plan_qd is None:
            q[1:], qd[1:] = self._q, self._qd
        else:
            pq, pv = self._plan_q[1:], self._plan_qd[1:]
            m = min(hp, pq.shape[0])
            q[1 : m + 1], qd[1 : m + 1] = pq[:m], pv[:m]
            qd[m + 1 :] = qd[m]
            if self._trust:
                # beyond the last plan's end: its coast (zero input), as the shifted plan
                # goes on (the trust region's centre at Hp; module notes, "Constraints")
                q[m + 1 :] = q[m] + np.arange(1, hp - m + 1)[:, None] * self._T * qd[m]
            else:
                q[m + 1 :] = q[m]
        q += self.initial_pose[sel]  # initial_pose + deviation
        if not isinstance(sel, slice):
            pose[:, sel], rate[:, sel] = q, qd
        return pose, rate

    def _constraints(
        self, qp: _CoupledQP, x0: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """Constraint rows ``A``, ``lower``, ``upper`` of the QP at state ``x0`` (module
        notes, "Constraints"), and the free response ``fq``, ``fv`` (hp, nf) of the pose
        deviation and rate. The per-leg rows come from one compiled kernel
        (:func:`cueing.kernels.mpc_leg_rows`; numpy twin in :mod:`cueing.kernels.reference`),
        the tilt-rate rows are constant (only their bounds change)."""
        p = self.params
        hp, nf = qp.hp, len(self.freedoms)
        free = qp.phi_qv @ x0
        fq, fv = free[: hp * nf].reshape(hp, nf), free[hp * nf :].reshape(hp, nf)
        pose, rate = self._linearisation_trajectory(hp)
        a_mat = np.empty((qp.n_rows, qp.nvar))
        lower, upper = np.empty(qp.n_rows), np.empty(qp.n_rows)
        nl = qp.n_leg_rows
        kernels.mpc_leg_rows(
            pose, rate, self._joints, self._h_minus_a, self._free, self.initial_pose,
            fq, fv, qp.stroke_k, qp.gam_stroke, qp.rate_k, qp.gam_rate, qp.acc_k, qp.acc_compact,
            self._row_bounds, a_mat[:nl], lower[:nl], upper[:nl],
        )  # fmt: skip
        if self._trust and self._plan_q is not None:
            self._trust_tail(qp, pose, rate, lower, upper)
        lim = p.tilt_rate_limit
        nt = nl + qp.n_tilt_rows
        if nl < nt:
            a_mat[nl:nt] = qp.tilt_rows
            ft = fv.ravel()[qp.tilt_flat]
            lower[nl:nt] = -lim - ft
            upper[nl:nt] = lim - ft
        if nt < qp.n_rows:
            # perceived tilt rates (module notes, "Perceived tilt rate"): the linear model's
            # canal outputs plus the canal response to the body-rate share it leaves out,
            # along the linearisation trajectory; widened to hold the braking plan
            share = _rate_share(pose, rate, self._E0)
            mid = 0.5 * (share[:-1] + share[1:])  # (hp, 3): the input over each sample
            a_p = qp.perc_rows
            fp = qp.perc_phi @ x0
            fp += qp.perc_couple_phi @ self._x_couple
            fp += qp.perc_couple_gam @ mid.reshape(-1)
            a_mat[nt:] = a_p
            # the brake plan's value of each row (its input: the first block only)
            ab = a_p[:, :nf] @ (-self._qd / (min(p.n_move_block, qp.hu) * self._T))
            lower[nt:] = np.minimum(-lim - fp, ab)
            upper[nt:] = np.maximum(lim - fp, ab)
        return a_mat, lower, upper, fq, fv

    def _trust_tail(
        self, qp: _CoupledQP, pose: FloatArray, rate: FloatArray, lower: FloatArray,
        upper: FloatArray,
    ) -> None:  # fmt: skip
        """Narrow the stroke rows at samples Hu and Hp, in place, to the trust region of the
        plan's tail (``plan_change_margin``; module notes, "Constraints"): each leg's
        linearised length within the margin of its length at the linearisation pose. A leg
        whose interval does not meet the stroke's (a linearisation pose beyond the stroke by
        more than the margin) keeps the stroke's."""
        m = self.params.plan_change_margin
        lmax = self._row_bounds[1]
        legs, jac, cen = self._trust_buf
        for j in qp.trust_idx:
            k = qp.stroke_k[j]
            kernels.kinematics(pose[k], rate[k], self._joints, self._h_minus_a, legs, jac, cen)
            rows = slice(6 * j, 6 * j + 6)
            lo, hi = lower[rows], upper[rows]  # views
            base = lmax - hi  # the linearised length is base + (row) z
            new_lo = np.maximum(lo, legs - m - base)
            new_hi = np.minimum(hi, legs + m - base)
            ok = new_lo <= new_hi
            lo[ok], hi[ok] = new_lo[ok], new_hi[ok]

    def solve_qp(self, raise_on_failure: bool = False) -> dict[str, Any]:
        """Set up and solve the QP for the current state (no state change besides stats).

        Returns
        -------
        dict
            ``status``, ``accepted``, ``x`` (the plan ``(Hu, nf)`` of pose accelerations or
            None), ``z`` (the QP variables), ``q``/``qd`` predicted deviations of the
            freedoms at samples 1..Hp, and the QP data ``P``, ``g``, ``A``, ``l``, ``u``.
        """
        t0 = time.perf_counter()
        qp = self._qp()
        p = self.params
        hp, hu = qp.hp, qp.hu
        nf = len(self.freedoms)
        x0 = np.concatenate((self._x_sim, self._q, self._qd))
        a_mat, lower, upper, fq, fv = self._constraints(qp, x0)
        r = self._reference(hp)
        g = qp.g_x @ x0 + qp.g_r @ r.reshape(-1) + qp.g_uprev @ self._u
        result: dict[str, Any] = {
            "P": qp.hessian, "g": g, "A": a_mat, "l": lower, "u": upper, "x0": x0,
            "x": None, "z": None, "q": None, "qd": None, "accepted": False,
            "free_q": fq, "free_qd": fv, "reference": r,
        }  # fmt: skip
        status, z = self._solve(qp, g, a_mat, lower, upper)
        if z is None:
            # Relaxed retry: every row's bounds widened just enough to hold the plan that
            # brakes the free freedoms to rest over the first input block (the plan is then
            # feasible by construction, and the optimum no worse than it on any row).
            z_brake = np.zeros(qp.nvar)
            z_brake[:nf] = -self._qd / (min(p.n_move_block, hu) * self._T)
            ab = a_mat @ z_brake
            lower_r, upper_r = np.minimum(lower, ab), np.maximum(upper, ab)
            _status, z = self._solve(qp, g, a_mat, lower_r, upper_r)
            if z is not None:
                self.relaxed_solves += 1
                status = f"solved relaxed (first try: {status})"
                lower, upper = lower_r, upper_r
            result["l"], result["u"] = lower, upper
        elapsed = time.perf_counter() - t0
        if z is not None and p.max_solve_time > 0.0 and elapsed > p.max_solve_time:
            status = (
                f"time budget exceeded ({elapsed * 1e3:.3g} ms > max_solve_time "
                f"{p.max_solve_time * 1e3:.3g} ms, solver: {status})"
            )
            z = None
        if z is not None:
            result["z"] = z
            # as 2-D products (one matrix-vector product each, not one per sample)
            result["x"] = (qp.m2 @ z).reshape(hu, nf)
            result["q"] = fq + (qp.gam_q2 @ z).reshape(hp, nf)
            result["qd"] = fv + (qp.gam_v2 @ z).reshape(hp, nf)
            result["accepted"] = True
        result["status"] = status
        self.last_status = status
        self.solve_times.append(time.perf_counter() - t0)
        if raise_on_failure and not result["accepted"]:
            raise MPCSolverError(status)
        return result

    def _solve(
        self, qp: _CoupledQP, g: FloatArray, a_mat: FloatArray, lower: FloatArray, upper: FloatArray
    ) -> tuple[str, FloatArray | None]:
        if np.any(lower > upper):
            return "bounds infeasible", None
        if self.solver == "daqp":
            return self._solve_daqp6(qp, g, a_mat, lower, upper)
        return self._solve_osqp6(qp, g, a_mat, lower, upper)

    def _solve_daqp6(
        self, qp: _CoupledQP, g: FloatArray, a_mat: FloatArray, lower: FloatArray, upper: FloatArray
    ) -> tuple[str, FloatArray | None]:
        """DAQP on the QP, warm-started from ``qp.sense`` (the last accepted solve's active
        set), retried cold if the warm start ends in anything but a solution or infeasibility
        (a property of the problem, not of the start). One DAQP workspace per thread
        (:func:`_daqp_model`), set up for every solve (the rows change); a second solve
        with the same Hessian, cost vector and rows (the relaxed retry) updates the bounds
        only (no new factorisation or row transformation). Every solve gives DAQP its start
        explicitly, so the result depends on the arguments alone, not on the workspace's
        history (the FMU's state roll-back stays bit for bit)."""
        model, last = _daqp_model()
        same = last[0] is qp.hessian and last[1] is g and last[2] is a_mat
        warm = qp.sense if qp.sense is not None and qp.sense.size == lower.size else None
        starts = [np.zeros(lower.size, dtype=np.intc)]
        if warm is not None:
            starts.insert(0, warm.copy())
        status = "not solved"
        for sense in starts:
            if same:
                flag = int(model.update(bupper=upper, blower=lower, sense=sense))
            else:
                model.settings = {"iter_limit": int(self.params.n_max_solver_iterations)}
                last[:] = [None, None, None]  # a setup that raises leaves no stale match
                flag, _t = model.setup(qp.hessian, g, a_mat, upper, lower, sense)
                flag = int(flag)
                same = flag >= 0
                if same:
                    last[:] = [qp.hessian, g, a_mat]
            if flag >= 0:
                x, _fval, flag, info = model.solve()
                flag = int(flag)
            if flag == 1:
                sol = np.asarray(x, dtype=float)
                ax = a_mat @ sol
                # the relative check (scale >= 1) only where the absolute one fails
                over = float(np.maximum(lower - ax, ax - upper).max())
                if np.all(np.isfinite(sol)) and (
                    over <= _ACCEPT_TOL or _max_violation(ax, lower, upper) <= _ACCEPT_TOL
                ):
                    lam = info["lam"]
                    qp.sense = ((lam != 0.0) + 2 * (lam < 0.0)).astype(np.intc)
                    return "solved", sol.copy()
                status = "solved (constraint check failed)"
            else:
                status = DAQP_STATUS.get(flag, f"unknown daqp exit flag {flag}")
                if flag == -1:  # primal infeasible: so from any start; the active set
                    return status, None  # stays the relaxed retry's warm start
        qp.sense = None
        return status, None

    def _solve_osqp6(
        self, qp: _CoupledQP, g: FloatArray, a_mat: FloatArray, lower: FloatArray, upper: FloatArray
    ) -> tuple[str, FloatArray | None]:
        p = self.params
        solver = osqp.OSQP()
        solver.setup(
            sparse.triu(sparse.csc_matrix(qp.hessian), format="csc"),
            g,
            sparse.csc_matrix(a_mat),
            lower,
            upper,
            warm_starting=True,
            polishing=False,
            eps_abs=p.solver_tolerance,
            eps_rel=p.solver_tolerance,
            max_iter=p.n_max_solver_iterations,
            verbose=False,
        )
        res = solver.solve(raise_error=False)
        status = str(res.info.status)
        sol = None if res.x is None else np.asarray(res.x, dtype=float)
        ok_status = res.info.status_val in (
            osqp.SolverStatus.OSQP_SOLVED,
            osqp.SolverStatus.OSQP_SOLVED_INACCURATE,
        )
        if not ok_status or sol is None or not np.all(np.isfinite(sol)):
            return status, None
        if _max_violation(a_mat @ sol, lower, upper) > _ACCEPT_TOL:
            return status, None
        if res.info.status_val == osqp.SolverStatus.OSQP_SOLVED_INACCURATE:
            self.inaccurate_solves += 1
        return status, sol

    def _mpc_update(self) -> None:
        """At an MPC sample: advance the driver model, solve, choose the accelerations."""
        if self._k > 0:
            nv = self._n_vest
            x = np.concatenate((self._x_sim, self._q_prev, self._qd_prev))
            self._x_sim = (self._Ad @ x + self._Bd @ self._u)[:nv]
            if self._perc_channels:
                # the body-rate share over the past sample (mean of its ends) into the
                # coupling state (module notes, "Perceived tilt rate")
                pose = np.tile(self.initial_pose, (2, 1))
                rate = np.zeros((2, 6))
                pose[0, self._sel] += self._q_prev
                pose[1, self._sel] += self._q
                rate[0, self._sel] = self._qd_prev
                rate[1, self._sel] = self._qd
                w_in = self._w_in
                w_in[3:] = _rate_share(pose, rate, self._E0).mean(axis=0)
                self._x_couple = self._AvT @ self._x_couple + self._BvT @ w_in
        self._q_prev: FloatArray = self._q.copy()
        self._qd_prev: FloatArray = self._qd.copy()
        res = self.solve_qp()
        if res["accepted"]:
            self._plan = res["x"]
            self._plan_q, self._plan_qd = res["q"], res["qd"]
            self.last_solution = res["x"]
            self._u = self._limit_sample_accelerations(np.array(res["x"][0], dtype=float))
            self.fallback_active = False
            return
        self.solver_failures += 1
        self.failure_counts[res["status"]] = self.failure_counts.get(res["status"], 0) + 1
        self.fallback_active = True
        shifted = self._shifted_plan_if_feasible()
        if shifted is not None:
            self._plan, self._plan_q, self._plan_qd = shifted
            self._u = self._plan[0].copy()
            self.last_fallback = "shifted plan"
        else:
            self._plan = self._plan_q = self._plan_qd = None
            self._u = -self._qd / self._T
            self.last_fallback = "brake"
        self.fallback_counts[self.last_fallback] += 1
        self._u = self._limit_sample_accelerations(self._u)

    def _shifted_plan_if_feasible(
        self,
    ) -> tuple[FloatArray, FloatArray, FloatArray] | None:
        """The last accepted plan shifted by one sample, ``(plan, q, q')`` with the
        predicted deviations and rates at samples 1..Hp, if it keeps every leg inside the
        plan's limits (``leg_length_margin`` and the limit fractions) and the tilt rate
        inside ``tilt_rate_limit`` at every sample of the current horizon, from the current
        state, with the exact kinematics (stricter than the QP's linearised rows); None
        otherwise or without a plan.

        It was proved feasible for the state of its own solve only: after a disturbance it
        is not, and braking is safer. The input freed at the end of the control horizon is
        zero (coast) or, if that fails, the one that brings the freedoms to rest over its
        sample: the one extra sample of the horizon is often what breaks the stroke when
        the plan ends moving.
        """
        if self._plan is None or self._plan.shape[0] < 2:
            return None
        hp, hu, nf = self.n_prediction, self.n_control, len(self.freedoms)
        plan = np.zeros((hu, nf))
        rest = self._plan[1:]
        m = min(hu, rest.shape[0])
        plan[:m] = rest[:m]
        out = self._plan_check(plan, hp)
        if out is None and m < hu:
            plan[hu - 1] = self._brake_within_limits(*self._predict(plan[: hu - 1], hu - 1))
            out = self._plan_check(plan, hp)
        return None if out is None else (plan, *out)

    def _brake_within_limits(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """The accelerations that bring the rates ``qd[-1]`` (at the pose ``q[-1]``) to rest
        over one sample, scaled down to the largest fraction whose leg accelerations stay
        inside the plan's limit (``acceleration_limit_fraction``) at the start pose with the
        start rate and at the pose the full brake ends at (at rest there; the exact check
        of the whole plan follows in :meth:`_plan_check`)."""
        T = self._T
        u = -qd[-1] / T
        pose = np.tile(self.initial_pose, (2, 1))
        rate = np.zeros((2, 6))
        pose[0, self._sel] += q[-1]
        pose[1, self._sel] += q[-1] + 0.5 * qd[-1] * T
        rate[0, self._sel] = qd[-1]
        _l, jac, cen = leg_rows(self.hexapod, pose, rate)
        full = np.zeros(6)
        full[self._sel] = u
        amax = self._row_bounds[3]
        scale = 1.0
        for ju, c in ((jac[0] @ full, cen[0]), (jac[1] @ full, np.zeros(6))):
            # |s ju + c| <= amax for s in [0, 1], leg by leg
            for a_leg, c_leg in zip(ju, c, strict=True):
                if abs(c_leg) > amax:
                    return np.zeros_like(u)
                if a_leg != 0.0:
                    scale = min(scale, ((amax if a_leg > 0 else -amax) - c_leg) / a_leg)
        out: FloatArray = max(scale, 0.0) * u
        return out

    def _predict(self, plan: FloatArray, hp: int) -> tuple[FloatArray, FloatArray]:
        """Deviations and rates of the freedoms at samples 0..hp under ``plan`` (zero beyond
        it), exact for inputs held over each sample: (hp + 1, nf) each."""
        T = self._T
        u = np.zeros((hp, plan.shape[1]))
        u[: min(hp, plan.shape[0])] = plan[:hp]
        qd = np.vstack((self._qd, self._qd + np.cumsum(u, axis=0) * T))
        q = np.vstack((self._q, self._q + np.cumsum(qd[:-1] * T + 0.5 * u * T * T, axis=0)))
        return q, qd

    def _plan_check(self, plan: FloatArray, hp: int) -> tuple[FloatArray, FloatArray] | None:
        """``(q, q')`` at samples 1..hp if ``plan`` passes :meth:`_shifted_plan_if_feasible`'s
        check, else None."""
        q, qd = self._predict(plan, hp)
        pose = np.tile(self.initial_pose, (hp + 1, 1))
        rate = np.zeros((hp + 1, 6))
        pose[:, self._sel] += q
        rate[:, self._sel] = qd
        lengths, jac, cen = leg_rows(self.hexapod, pose, rate)
        u = np.zeros((hp + 1, 6))
        u[: min(hp, plan.shape[0]), self._sel] = plan[:hp]
        lo, hi, vmax, amax = self._row_bounds
        acc_start = np.einsum("kij,kj->ki", jac[:-1], u[:-1]) + cen[:-1]
        acc_end = np.einsum("kij,kj->ki", jac[1:], u[:-1]) + cen[1:]  # input k at pose k + 1
        vel = np.einsum("kij,kj->ki", jac, rate)
        checks = [
            (lengths[1:], lo, hi),
            (vel[1:], -vmax, vmax),
            (np.concatenate((acc_start, acc_end)), -amax, amax),
        ]
        tilt = [j for j, i in enumerate(self.freedoms) if i in (3, 4)]
        if tilt:
            lim = self.params.tilt_rate_limit
            checks.append((qd[1:, tilt], -lim, lim))
        for value, low, high in checks:
            v = value.ravel()
            if _max_violation(v, np.full(v.size, low), np.full(v.size, high)) > _ACCEPT_TOL:
                return None
        return q[1:], qd[1:]

    def _sample_violation(self, u: FloatArray, acceleration_only: bool = False) -> float:
        """Largest utilisation of an actuator limit (not the plan's fractions of them) over
        the coming sample with the accelerations ``u`` held, minus 1 (<= 0 inside): every
        leg's length and velocity at the sample's exact end state, its acceleration at the
        start pose with the start and the end rate and at the end pose with the end rate
        (the velocity-product term grows with the rate: the start rate is the larger one
        when braking; exact kinematics, one compiled :func:`cueing.kernels.leg_demand`
        call each). ``acceleration_only``: the accelerations alone."""
        T = self._T
        sel = self._sel
        q0, q1, rate, acc, legs, vel, lacc, util = self._eos_buf
        q0[:] = self.initial_pose  # held freedoms at initial_pose, every call
        q0[sel] += self._q
        q1[:] = self.initial_pose
        q1[sel] += self._q + self._qd * T + 0.5 * u * (T * T)
        acc[sel] = u
        b, hma, limits = self._joints, self._h_minus_a, self._limits
        rate[sel] = self._qd
        kernels.leg_demand(q0, rate, acc, b, hma, limits, legs, vel, lacc, util)
        worst = float(util[2].max())
        rate[sel] = self._qd + u * T
        kernels.leg_demand(q0, rate, acc, b, hma, limits, legs, vel, lacc, util)
        worst = max(worst, float(util[2].max()))
        kernels.leg_demand(q1, rate, acc, b, hma, limits, legs, vel, lacc, util)
        end = float(util[2].max()) if acceleration_only else float(util.max())
        return max(worst, end) - 1.0

    def _limit_sample_accelerations(self, u: FloatArray) -> FloatArray:
        """The applied accelerations, inside the actuator limits over the whole coming
        sample.

        The plan's rows are linearised along the previous plan; the accelerations held
        over the sample are checked at its exact end state (:meth:`_sample_violation`,
        tolerance 1e-9) and, if they fail, scaled towards zero by bisection (30 halvings)
        to the largest fraction that passes, counted in :attr:`sample_limited`. If coasting
        (zero acceleration) fails too, the state itself is beyond a stroke or velocity
        limit by the sample's end (a disturbance from outside; counted in
        :attr:`sample_unresolved`): ``u`` is then scaled in the same way to the
        acceleration limits alone, so that a brake is applied as hard as the legs allow and
        no harder (kept if even zero acceleration exceeds them; the safety layer downstream
        is the guarantee, as for every algorithm). The stored plan is left as solved (the
        next solve re-linearises from the state actually reached).
        """
        tol = 1e-9
        if not self._sample_violation(u) > tol:  # (NaN: not this check's business)
            return u
        only = self._sample_violation(np.zeros_like(u)) > tol
        if only:
            self.sample_unresolved += 1
            if self._sample_violation(np.zeros_like(u), True) > tol:
                return u
            if not self._sample_violation(u, True) > tol:
                return u
        lo, hi = 0.0, 1.0  # feasible, infeasible fraction of u
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            if self._sample_violation(mid * u, only) <= tol:
                lo = mid
            else:
                hi = mid
        if not only:
            self.sample_limited += 1
        out: FloatArray = lo * u
        return out

    # ------------------------------------------------------------------ stepping
    def step(
        self, specific_force: NDArray[np.float64], angular_velocity: NDArray[np.float64]
    ) -> PlatformDemand:
        """Advance one loop sample and return the platform demand for it.

        Parameters
        ----------
        specific_force : numpy.ndarray of shape (3,)
            Car specific force at the driver's head [m/s^2].
        angular_velocity : numpy.ndarray of shape (3,)
            Car body angular velocity [rad/s].

        Returns
        -------
        PlatformDemand
            Pose [m, rad], rate and acceleration: the free freedoms from the MPC (the
            accelerations applied over ``[t_k, t_k + dt)``, exactly integrated), the others
            at ``initial_pose`` with zero rates.
        """
        f = np.asarray(specific_force, dtype=float)
        w = np.asarray(angular_velocity, dtype=float)
        if f.shape != (3,) or w.shape != (3,):
            raise ValueError(
                f"specific_force, angular_velocity: got shapes {f.shape}, {w.shape}, "
                "expected (3,) and (3,)"
            )
        # car driver's vestibular state: x <- A x + B diag(gains) ([f; w] - rest), as
        # [A, B diag(gains), c] [x; f; w; 1] (compiled ss_step, in place)
        fw1 = self._fw1
        fw1[:3] = f
        fw1[3:6] = w
        kernels.ss_step(self._M_car1, self._x_car, fw1, self._x_car, self._no_output)
        if self._k % self.n_substeps == 0:
            self._mpc_update()
        # the demand of this step, then q, q' integrated exactly over dt (compiled)
        demand = PlatformDemand(pose=np.empty(6), velocity=np.empty(6), acceleration=np.empty(6))
        kernels.mpc_advance(
            self._q, self._qd, self._u, self.dt, self._free, self.initial_pose,
            demand.pose, demand.velocity, demand.acceleration,
        )  # fmt: skip
        self._k += 1
        return demand


#: The name of the one formulation before the surge problem was folded into it (2026-12-17).
CoupledMPCCueing = MPCCueing
