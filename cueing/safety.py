"""Final safety layer between a cueing algorithm and the motion platform (leg space).

:class:`SafetyLayer` sits after the cueing algorithm (in the cueing FMU, at the cueing
rate, typically 1 kHz). It owns the platform demand it emits and guarantees, checked with
the exact kinematics of :class:`~cueing.hexapod.Hexapod` at every emitted sample ``k``:

* stroke: ``min_length <= l_k <= max_length`` with ``l_k = leg_lengths(pose_k)``;
* velocity: ``|J(pose_k) pose_rate_k| <= max_velocity`` and, for the leg lengths the
  servo actually receives, ``|(l_k - l_k-1) / dt| <= max_velocity``;
* acceleration: ``|leg_accelerations(pose_k, rate_k, acc_k)| <= max_acceleration`` (the
  exact ``J q_ddot + J_dot q_dot``) and ``|(l_k - 2 l_k-1 + l_k-2) / dt^2| <=
  max_acceleration``;
* stopping: per leg ``w_k^2 <= 2 a_stop d_k`` with ``w_k = (l_k - l_k-1) / dt`` the leg
  velocity of the leg state (the motion the servo is asked for), ``d_k`` the distance to
  the end stop in the direction of motion and ``a_stop = (1 - margin) max_acceleration``
  (the "available" deceleration), so that from every emitted state the braking fallback
  below brings every leg to rest inside its stroke. (The analytic ``J q_dot`` differs
  from ``w_k`` by ``J_dot q_dot dt / 2`` -- the legs' curvature along one straight pose
  step; the finite-difference leg state is used because its one-step model error is
  second order, see (iv) below, while the analytic velocity's is not.)

Integration (the layer's own state)
-----------------------------------
The emitted samples obey the semi-implicit (symplectic) Euler scheme of the platform
servo loop (:mod:`cueing.platform`)::

    rate_k = rate_k-1 + acc_k dt,      pose_k = pose_k-1 + rate_k dt,

i.e. ``acc_k`` is the constant pose acceleration over ``(t_k-1, t_k]`` and ``rate_k`` the
backward difference of the pose. The layer keeps ``(pose_k-1, rate_k-1)`` of the last
*emitted* sample (not of the algorithm), so the emitted stream is consistent by
construction, also while the layer modifies it.

Consistency and pass-through
----------------------------
A demand ``(q_d, qd_d, qdd_d)`` is *consistent with the tracked state* ``(q, qd)`` when
applying its own acceleration to the tracked state reproduces its pose and rate:

    e_v = qd_d - (qd + qdd_d dt),    e_q = q_d - (q + (qd + qdd_d dt) dt),
    max|e_q| <= consistency_tol [m, rad]   and   max|e_v| <= consistency_tol [m/s, rad/s]
    (the same number; default 1e-9, far above round-off and far below anything physical).

A consistent demand whose own sample passes every check above is emitted *unchanged*
(the same numbers, copied) and the tracked state is re-synchronised to it; ``active``
stays False. This is the "changes nothing while the algorithm behaves" property. The
emitted stream therefore satisfies the integration relations to ``consistency_tol`` (and
exactly, to round-off, on every step the layer computes itself).

An inconsistent demand (the algorithm integrates with another scheme, jumps, or the
layer's state lags after an intervention) is *tracked*: the reference pose acceleration is

    a_ref = qdd_d + (1 - p)^2 e_q / dt^2 + 2 p (1 - p) e_v / dt,   p = exp(-2 pi f_t dt),

the feed-forward of the demanded acceleration plus the discrete state feedback that
places a double pole of the pose/rate tracking error at ``z = p`` (critically damped,
bandwidth ``f_t = tracking_bandwidth``). The emitted pose then follows the demanded pose
with a small lag; ``consistent`` is False for such steps and ``n_inconsistent_steps``
counts them, the deviation is reported in ``last_deviation``/``max_deviation``; ``active``
is only set when a limit (or a fault) changed the reference.

Limiting (when the reference is not safe)
-----------------------------------------
From the tracked state, with ``J``, ``c = J_dot q_dot`` (exact, from
:meth:`~cueing.hexapod.Hexapod.leg_accelerations`), leg lengths ``l`` and leg velocities
``v = w_k`` (above) of the last emitted sample, each leg's acceleration ``lam`` is modelled by
the leg-space semi-implicit step ``v' = v + lam dt``, ``l' = l + v' dt`` and confined to
the interval ``[lo_i, hi_i]`` that keeps ``|lam| <= a_plan``, ``|v'| <= v_plan`` and the
stopping condition ``v'^2 <= 2 a_sp d'`` at the next sample, which in closed form is
``-cap_dn <= v' <= cap_up``, ``cap = -a_sp dt + sqrt((a_sp dt)^2 + 2 a_sp D)`` with ``D``
the distance to the (end stop - 1 um) (it implies the stroke at the next sample, since
``v' dt <= D``). Three leg-acceleration vectors are formed:

* brake ``lam_b,i = -sign(v_i) min(a_brake, |v_i| / dt)``: always inside every interval
  (proof below);
* coast ``lam_c = c`` (pose acceleration zero: the current pose rate is kept);
* reference ``lam_ref = J a_ref + c``.

The anchor is first the *pose-space brake* ``a_p = -kappa qd`` (leg acceleration ``c -
kappa J qd``, affine in ``kappa``) with the smallest ``kappa`` in ``[0, 1/dt]`` that is
admissible for every leg (an interval intersection, ``_pose_brake_rate`` of
:mod:`cueing.kernels.reference`): the pose decelerates along its own rate, so limiting adds
no pose motion in a freedom that is not already moving. Only if no such ``kappa`` exists
(or its candidates fail the verification) is the anchor the point farthest from the leg
brake towards the coast that is admissible, ``lam_a = lam_b + t (lam_c - lam_b)``. (The leg
brake decelerates every leg at the same rate, so the legs stop at different times and the
pose turns: riding the stroke boundary with it drifted the pose in heave and pitch into the
singular pose of (iii) -- the former breach, ``tests/test_safety_properties.py::
test_fixed_breach_at_twice_the_default_leg_speed``.) The emitted one is ``lam = lam_a + s
(lam_ref - lam_a)`` with the largest admissible common factor ``s`` in [0, 1]. All three
are affine images of pose accelerations, so in pose space ``a = (1 - t) a_b + s (a_ref -
(1 - t) a_b)``: when coasting is admissible (``t = 1``) the emitted pose acceleration is the
demanded one *scaled* (``s a_ref``, cue direction kept in 6-DOF); per-leg clipping, by
contrast, would rotate it. The candidate is integrated in pose space and verified with the
exact checks listed at the top and the singularity-distance constraint below; if it fails,
the layer backs off along the same path (pose anchor ``s/2``, ``0``; leg anchor ``s``,
``s/2``, ``0``, ``t/2``; brake, then a brake at ``a_max``) and emits the first candidate
that passes (all of it one call of the compiled :func:`cueing.kernels.safety_limit`; its
numpy twin :func:`cueing.kernels.reference.safety_limit` is the readable version, the
Python code this module ran before). ``margin`` reserves ``margin/2 * a_max`` of
acceleration headroom for the difference between this one-step linear leg model (``J``,
``c`` frozen at the previous sample) and the exact kinematics (the ``J_dot q_dot`` /
coupling change over one step and the finite-difference leg acceleration differ from the
model by ``O(dt)``, about 1 % of ``a_max`` for 10 g demands at 1 kHz on the default
platform) and ``margin/2 * a_max`` of extra braking over ``a_stop`` (see below).

Why the brake always exists (argument)
--------------------------------------
Let ``S(l, v)``: ``l_min <= l <= l_max``, ``|v| <= v_max``, ``v^2 <= 2 a_s d`` per leg,
with ``a_s = a_stop`` and brake deceleration ``a_b = a_brake = (1 - margin/2) a_max``,
``a_s < a_b < 2 a_s``. (i) In the leg model, from ``S`` the brake gives ``|v'| <= |v|``,
``|lam| <= a_b <= a_max``, and either ``v' = 0`` or ``v' = v - a_b dt`` (``v > 0``, by
symmetry) with ``v'^2 + 2 a_s dt v' = v^2 - 2 (a_b - a_s) v dt - a_b (2 a_s - a_b) dt^2
<= 2 a_s D - 2 (a_b - a_s) v dt``, i.e. ``S`` holds at the next sample with a slack
*first order* in ``dt``. (ii) Repeating it, each leg decelerates monotonically (never
reverses) and is at rest after ``ceil(|v| / (a_b dt))`` steps, having travelled ``dt
sum_j max(v - j a_b dt, 0) <= v^2 / (2 a_b) < v^2 / (2 a_s) <= d``: inside the stroke.
(iii) The legs are independent actuators; a leg-space trajectory inside the stroke is a
platform motion wherever the forward kinematics is regular, which is assumed for the
stroke box -- and is *false* for the default platform: ``det J`` changes sign between the
poses ``(surge, heave, pitch) = (-0.2754 m, -0.120 m, 0.0905 rad)`` and ``(.., -0.130 m,
..)`` with every leg inside the stroke (``sigma_min(J) = 1.2e-5`` at heave -0.1249 m
against 0.75 at neutral; ``tests/test_safety_properties.py::
test_default_stroke_box_contains_a_singular_pose``). Not checked: an exactly singular
``J`` is caught and treated as a fault, an ill-conditioned one is not. (iv) The exact
emitted state differs from the leg model by ``O(dt^2 |qd| |a| |dJ/dq|)`` in velocity and
``O(dt^3)`` in length -- *second* order -- so for a small enough ``dt`` the brake passes
the exact verification with the first-order slack of (i); it is verified every step, not
assumed. Should even the brakes fail, the ``a_brake`` brake is emitted anyway and counted
in ``n_guarantee_breaches`` (never silent). (iv) fails near a singular pose, where ``|a|
= |J^-1 (lam - c)|`` and ``|qd| = |J^-1 v|`` grow without bound for bounded leg motion
(the former breach: cond J 55 -> 1374, ``J_dot q_dot`` 4.8 ``a_max``); the
singularity-distance constraint below keeps the brake away from there. Inductively,
``S`` holds at every emitted sample, hence the stopping guarantee.

Singular poses (singularity-distance constraint)
------------------------------------------------
Let ``sigma(q) = sigma_min(J(q))``, ``s_c = singularity_margin * sigma(0)`` (default 0.2
of neutral: 0.149 on the default platform; ``sigma_min`` attribute) and ``q_stop(l, w)``
the stop pose of the leg brake from leg state ``(l, w)``: the leg model's stop lengths
(``floor(|w| / (a_b dt))`` steps of ``-a_b dt``, then zero) mapped by Newton forward
kinematics from the current pose (the branch connected to it). Every *ordinary* emitted
sample (pass-through or limited) satisfies

    R1: sigma(q_k) >= s_c,        R2: sigma(q_stop(l_k, w_k)) >= s_c,

and every *brake* sample the floor ``sigma(q_k) >= s_c / 2`` (``sigma_brake``; the
hysteresis: the brake may cross the band that ordinary samples may not, so it is not
rejected by the constraint the ordinary samples keep). A candidate failing R1/R2 is
backed off like any other (``n_singularity_steps`` counts the steps, ``active`` is set).
Why it keeps the guarantee: (v) the brake from ``(l, w)`` reaches the leg state ``(l',
w')`` whose own brake is the remainder of the same leg sequence, so ``q_stop(l', w') =
q_stop(l, w)`` in the leg model (in the exact kinematics up to the second-order model
error of (iv)): R2 is inherited by the brake, and the brake ends at a pose where ``sigma
>= s_c``. (vi) Between the start and the stop pose the brake must stay regular for the
argument of (iii) and for the error bound of (iv), whose constants are then bounded:
``|qd| <= |v| / (s_c/2)``, ``|a| <= |lam - c| / (s_c/2)``. That is checked only at the
endpoints (R1, R2) and at every emitted brake sample (the floor, exact SVD), not proven
along the path: **this step relies on a numerical margin** -- that ``sigma`` does not dip
by more than ``s_c / 2`` between two regular endpoints of one braking path (at most
``v_max^2 / (2 a_b)`` per leg: 12 mm at 0.26 m/s, 63 mm at 0.6 m/s). A Lipschitz bound
would prove it but is useless here: ``||dJ/dq||`` reaches 13 over the stroke box, which
would demand ``sigma >= 0.8``, above neutral's 0.75. A violation of the floor or of any
limit on the brake is counted in ``n_guarantee_breaches`` as before. Measured: zero
breaches and ``sigma >= s_c / 2`` on the fast-platform grid, on demands driven straight
into the singular pose at 0.26 and 0.5 m/s and on the end-stop chases; with ``s_c`` at
0.1 of neutral the pitch end-stop chase at 50 rad/s^2 did breach (cond J 29: the leg
brake's model error near ``s_c`` exceeds the ``margin/2`` slack), hence 0.2.

Cost: R1 uses Weyl's ``sigma(J) >= sigma(J_ref) - ||J - J_ref||_F`` against the last
exactly decomposed ``J_ref`` (one 6x6 difference; the SVD only when the bound falls below
the level needed, then ``J`` becomes ``J_ref``; the SVD is a one-sided Jacobi iteration,
:func:`cueing.kernels.sigma_min`, relatively accurate where LAPACK's is absolutely). R2
needs the forward kinematics (a few Newton steps of the layer's kinematics) and is
evaluated only where it can matter: while limiting (every ordinary candidate of
:meth:`SafetyLayer._limit`, legs moving) and on pass-through only when ``sigma(q_k) <
sigma_check_stop = 2.5 s_c`` (0.37 on the default platform; the normal braking runs stay at
``sigma >= 0.36`` at the deepest surge, so the FK runs there only for a few samples).
Skipping R2 on pass-through above ``sigma_check_stop`` is part of the numerical margin:
measured, a demand from neutral into the singular pose in 1 s at 0.5 m/s is stopped without
breach with the gate at 2.5 ``s_c`` (at 0.1 of neutral a gate of 4 ``s_c`` was too late at
that speed).

Non-finite demands
------------------
A NaN or inf anywhere in the demand is the worst case: the step emits the brake (the
platform comes to rest along each leg's current direction of motion), sets ``fault`` and
counts ``n_fault_steps``. By default the next finite demand is tracked again from the
braked state; with ``latch_faults=True`` the layer keeps braking (and then holds) until
:meth:`SafetyLayer.reset`.

Not guaranteed
--------------
Singularity-freedom of the stroke box (see (iii): not true for the default platform);
the layer keeps ``sigma_min(J) >= s_c / 2`` instead, with the numerical margin of (vi):
a demand that moves faster into a singular pose than measured there could still breach
(counted in ``n_guarantee_breaches``, never silent). Near ``s_c`` the leg brake's pose
acceleration is large (up to 12 m/s^2 heave, 14 rad/s^2 pitch when a demand is stopped
before the singular pose): stopping a pose near a singular one in leg space is not
gentle. That the emitted pose follows an
inconsistent demand exactly (it is tracked with the lag above); motion smoothness (jerk
is not limited: the acceleration may jump by up to ``2 a_max`` between samples when the
layer switches to braking); anything about the servo beyond the demand it is given.
"""

from __future__ import annotations

import math
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import kernels
from .algorithms.base import CueingAlgorithm, PlatformDemand
from .frames import STANDARD_GRAVITY
from .hexapod import Hexapod
from .phases import PhaseSwitcher
from .platform import ServoParameters, servo_tracking_margin

__all__ = [
    "LIMIT_KINDS",
    "MAX_ANGULAR_VELOCITY",
    "MAX_SPECIFIC_FORCE",
    "RETURN_BANDWIDTH",
    "SINGULARITY_MARGIN",
    "FaultCode",
    "SafeCueing",
    "SafetyLayer",
    "check_car_motion",
    "resolve_stroke_margin",
]

FloatArray = NDArray[np.float64]
#: (ok, leg lengths, leg velocities J qd, finite-difference leg velocities, J, J_dot q_dot).
_Parts = tuple[bool, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]

#: Kinds of limit counted per leg in :attr:`SafetyLayer.limit_counts`.
LIMIT_KINDS: tuple[str, ...] = ("acceleration", "velocity", "stroke")

#: Default ``singularity_margin`` of :class:`SafetyLayer` (and of the Cueing FMU's
#: ``safety.singularity_margin``): ``sigma_min(J)`` kept at every ordinary sample, as a
#: fraction of neutral's [-] (see "Singular poses"; 0.1 breached on the pitch end-stop
#: chase). The six-DOF lap NOC plans above it (:attr:`cueing.noc.NOCParameters.
#: singularity_margin`).
SINGULARITY_MARGIN = 0.2

#: Planning tightening of the velocity limit and stopping deceleration [-] (verification
#: uses the untightened values; this only makes the first candidate pass more often).
_PLAN_TIGHTENING = 0.01


#: Distance kept from the end stops by the planner [m] (absorbs round-off of the exact IK).
_PLAN_LENGTH_MARGIN = 1e-6
#: ``sigma_check_stop = _STOP_CHECK_FACTOR * sigma_min`` (see "Singular poses").
_STOP_CHECK_FACTOR = 2.5
#: Newton iterations and leg-length tolerance [m] of the stop-pose forward kinematics.
_FK_MAX_ITER = 8
_FK_TOL = 1e-9


def resolve_stroke_margin(
    stroke_margin: float | None, hexapod: Hexapod, servo: ServoParameters | None = None
) -> float:
    """The stroke margin [m] the safety layer keeps at both ends of every leg.

    ``stroke_margin`` if given (a length in ``[0, stroke / 4)``); ``None`` (or, the FMU
    parameter's convention, any finite negative value) derives it from the motion system's
    servo loop: :func:`cueing.platform.servo_tracking_margin` of ``servo`` (default
    :class:`~cueing.platform.ServoParameters`) and the hexapod's ``max_velocity``.
    ``ValueError`` naming ``stroke_margin`` (or ``servo``) and the value otherwise.
    """
    lim = hexapod.limits
    quarter = 0.25 * (lim.max_length - lim.min_length)
    if servo is not None and not isinstance(servo, ServoParameters):
        raise ValueError(f"servo: got {servo!r}, expected a ServoParameters")
    if stroke_margin is not None and (
        not isinstance(stroke_margin, int | float) or isinstance(stroke_margin, bool)
    ):
        raise ValueError(f"stroke_margin: got {stroke_margin!r}, expected a length in m")
    if stroke_margin is None or (math.isfinite(stroke_margin) and stroke_margin < 0.0):
        derived = servo_tracking_margin(servo or ServoParameters(), lim.max_velocity)
        if not derived < quarter:
            raise ValueError(
                f"stroke_margin: the servo's tracking margin {derived:.6g} m (servo "
                f"bandwidth, damping and hexapod max_velocity) is not below a quarter of "
                f"the stroke, {quarter:.6g} m: set stroke_margin explicitly"
            )
        return float(derived)
    if not (math.isfinite(stroke_margin) and 0.0 <= stroke_margin < quarter):
        raise ValueError(
            f"stroke_margin: got {stroke_margin:.6g}, expected a length in [0, {quarter:.6g}) m "
            "(a quarter of the stroke), or negative for the servo's tracking margin"
        )
    return float(stroke_margin)


class SafetyLayer:
    """Leg-space safety limiter for 6-DOF platform demands (see module docstring).

    Parameters
    ----------
    hexapod : Hexapod
        Platform geometry and actuator limits; ``max_velocity`` and
        ``max_acceleration`` must be finite.
    dt : float
        Sample time [s], finite and > 0.
    margin : float, optional
        Fraction of ``max_acceleration`` [-] in (0, 0.5] not relied on for stopping:
        ``a_stop = (1 - margin) a_max`` is the deceleration of the stopping condition,
        the brake uses ``a_brake = (1 - margin/2) a_max`` and the planner keeps leg
        accelerations within ``a_brake``, leaving ``margin/2 a_max`` for the J_dot q_dot /
        coupling terms the one-step linear model misses. Default 0.1.
    tracking_bandwidth : float, optional
        Bandwidth ``f_t`` [Hz] of the tracking of an inconsistent demand (double pole at
        ``exp(-2 pi f_t dt)``), finite and > 0. Default 4 Hz.
    consistency_tol : float, optional
        Tolerance of the consistency test on the pose [m, rad] and (the same number) on
        the pose rate [m/s, rad/s], finite and >= 0. Default 1e-9.
    latch_faults : bool, optional
        Keep braking after a non-finite demand until :meth:`reset`. Default False.
    initial_pose : array_like, shape (6,), optional
        Pose at rest to start from [m, rad]; default neutral. Must be inside the stroke.
    singularity_margin : float, optional
        ``sigma_min(J)`` kept at ordinary samples and at their leg brake's stop pose, as a
        fraction of the neutral pose's, in [0, 1) (0 switches the constraint off; see
        "Singular poses"). Default :data:`SINGULARITY_MARGIN` (0.2).
    stroke_margin : float, optional
        Length [m] kept free at both ends of every leg's stroke, finite, >= 0 and less than
        a quarter of the stroke: the demand stays inside ``[min_length + stroke_margin,
        max_length - stroke_margin]``, so that the motion system's tracking error does not
        carry a leg into its end stop. Default (None): derived from the servo model,
        :func:`cueing.platform.servo_tracking_margin` of ``servo`` and the hexapod's
        ``max_velocity`` (7.4 mm for the default servo and hexapod), the Cueing FMU's
        default too. 0 uses the whole stroke.
    servo : ServoParameters, optional
        The motion system's servo loop the default ``stroke_margin`` is derived from;
        default :class:`cueing.platform.ServoParameters` (the Platform FMU's default).

    Attributes
    ----------
    active : bool
        The last step changed the reference (limit, back-off, brake or fault).
    fault : bool
        The last step's demand was non-finite (or the kinematics failed).
    consistent : bool
        The last demand was consistent with the tracked state.
    n_steps, n_active_steps, n_fault_steps, n_inconsistent_steps : int
        Step counters.
    n_backoffs : int
        Candidates rejected by the exact verification.
    n_guarantee_breaches : int
        Steps where even the brake failed the exact verification (expected 0).
    n_singularity_steps : int
        Steps where the singularity-distance constraint rejected a candidate (the
        reference was limited to keep away from a singular pose; ``active`` is set).
    limit_counts : dict of str to ndarray of int, shape (6,)
        Per leg, steps where the reference would have broken that limit kind
        (:data:`LIMIT_KINDS`; "stroke" includes the stopping-distance condition).
    last_scale : float
        Common factor ``s`` of the last step (1.0 when not limited).
    last_correction : ndarray, shape (6,)
        Emitted minus demanded pose acceleration of the last step [m/s^2, rad/s^2].
    last_leg_correction : ndarray, shape (6,)
        Emitted minus reference leg acceleration of the last step [m/s^2].
    max_correction : ndarray, shape (6,)
        Largest ``|last_correction|`` so far, per pose axis [m/s^2, rad/s^2].
    max_leg_correction : float
        Largest ``|last_leg_correction|`` so far [m/s^2].
    last_deviation, max_deviation : ndarray, shape (6,)
        Emitted minus demanded pose of the last step / largest magnitude so far [m, rad].
    """

    def __init__(
        self,
        hexapod: Hexapod,
        dt: float,
        margin: float = 0.1,
        tracking_bandwidth: float = 4.0,
        consistency_tol: float = 1e-9,
        latch_faults: bool = False,
        initial_pose: NDArray[np.float64] | None = None,
        singularity_margin: float = SINGULARITY_MARGIN,
        stroke_margin: float | None = None,
        servo: ServoParameters | None = None,
    ) -> None:
        if not isinstance(hexapod, Hexapod):
            raise ValueError(f"hexapod: got {type(hexapod).__name__}, expected a Hexapod")
        lim = hexapod.limits
        for name in ("max_velocity", "max_acceleration"):
            val = getattr(lim, name)
            if not math.isfinite(val):
                raise ValueError(
                    f"hexapod: limits.{name} is {val!r}, expected a finite limit for braking"
                )
        if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt: got {dt!r}, expected a finite sample time > 0 s")
        if not (isinstance(margin, int | float) and 0.0 < margin <= 0.5):
            raise ValueError(f"margin: got {margin!r}, expected a fraction in (0, 0.5]")
        if not (
            isinstance(tracking_bandwidth, int | float)
            and math.isfinite(tracking_bandwidth)
            and tracking_bandwidth > 0.0
        ):
            raise ValueError(
                f"tracking_bandwidth: got {tracking_bandwidth!r}, expected a finite value > 0 Hz"
            )
        if not (
            isinstance(consistency_tol, int | float)
            and math.isfinite(consistency_tol)
            and consistency_tol >= 0.0
        ):
            raise ValueError(
                f"consistency_tol: got {consistency_tol!r}, expected a finite value >= 0 m"
            )
        if not isinstance(latch_faults, bool):
            raise ValueError(f"latch_faults: got {latch_faults!r}, expected a bool")
        if not (
            isinstance(singularity_margin, int | float)
            and not isinstance(singularity_margin, bool)
            and 0.0 <= singularity_margin < 1.0
        ):
            raise ValueError(
                f"singularity_margin: got {singularity_margin!r}, expected a fraction in [0, 1)"
            )
        self.hexapod = hexapod
        self.dt = float(dt)
        self.margin = float(margin)
        self.tracking_bandwidth = float(tracking_bandwidth)
        self.consistency_tol = float(consistency_tol)
        self.latch_faults = latch_faults
        geo = hexapod.geometry
        self._b = np.array(geo.platform_joints, dtype=float)
        self._h_minus_a = np.array([0.0, 0.0, geo.neutral_height]) - geo.base_joints
        stroke_margin = resolve_stroke_margin(stroke_margin, hexapod, servo)
        self.stroke_margin = float(stroke_margin)
        self._l_min = lim.min_length + self.stroke_margin
        self._l_max = lim.max_length - self.stroke_margin
        self._v_max, self._a_max = lim.max_velocity, lim.max_acceleration
        #: Deceleration of the stopping condition ("available" deceleration) [m/s^2].
        self.a_stop = (1.0 - self.margin) * self._a_max
        #: Deceleration of the braking fallback [m/s^2].
        self.a_brake = (1.0 - 0.5 * self.margin) * self._a_max
        self._a_plan = self.a_brake
        self._v_plan = (1.0 - _PLAN_TIGHTENING) * self._v_max
        self._a_sp = (1.0 - _PLAN_TIGHTENING) * self.a_stop
        #: Parameters of the compiled kernels (cueing.kernels.safety_*).
        self._bounds_params = np.array(
            [self.dt, self._l_min, self._l_max, _PLAN_LENGTH_MARGIN, self._a_sp,
             self._v_plan, self._a_plan, self.a_brake]
        )  # fmt: skip
        self._evaluate_params = np.array(
            [self.dt, self._l_min, self._l_max, self._v_max, self._a_max, self.a_stop]
        )
        p = math.exp(-2.0 * math.pi * self.tracking_bandwidth * self.dt)
        self._kq = (1.0 - p) ** 2 / self.dt**2
        self._kv = 2.0 * p * (1.0 - p) / self.dt
        self._track_params = np.array([self.dt, self._kq, self._kv, self.consistency_tol])
        self.singularity_margin = float(singularity_margin)
        _, J0, _ = self._kinematics(np.zeros(6), np.zeros(6))
        sigma0 = float(np.linalg.svd(J0, compute_uv=False)[-1])
        #: Smallest singular value of J allowed at an ordinary emitted pose and at the
        #: stop pose of its leg brake [m/m, m/rad] (``singularity_margin`` x neutral's).
        self.sigma_min = self.singularity_margin * sigma0
        #: Smallest singular value of J accepted for a brake sample (hysteresis) [-].
        self.sigma_brake = 0.5 * self.sigma_min
        #: Below this sigma_min(J) of a candidate, the stop pose of its leg brake is
        #: checked with the exact forward kinematics (see "Singular poses").
        self.sigma_check_stop = _STOP_CHECK_FACTOR * self.sigma_min
        self._sig_ref_J = J0
        self._sig_ref = sigma0
        #: Parameters of cueing.kernels.safety_regular / safety_limit.
        self._regular_params = np.array(
            [self.dt, self.a_brake, self.sigma_min, self.sigma_brake, self.sigma_check_stop,
             _FK_TOL, float(_FK_MAX_ITER)]
        )  # fmt: skip
        self._reset(initial_pose, "initial_pose")

    # ------------------------------------------------------------------ state
    def reset(self, pose: NDArray[np.float64] | None = None) -> None:
        """Put the layer at rest at ``pose`` (default neutral) and clear all counters.

        Parameters
        ----------
        pose : array_like, shape (6,), optional
            Pose [m, rad]; every leg must be inside the stroke.

        Raises
        ------
        ValueError
            If ``pose`` is not 6 finite numbers, a leg is outside the stroke or the pose is
            nearer a singular pose than the layer allows (``sigma_min``).
        """
        self._reset(pose, "pose")

    def _reset(self, pose: NDArray[np.float64] | None, name: str) -> None:
        q = np.zeros(6) if pose is None else np.array(pose, dtype=float)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise ValueError(f"{name}: got {pose!r}, expected 6 finite numbers [m, rad]")
        legs, J, _ = self._kinematics(q, np.zeros(6))
        if np.any(legs < self._l_min) or np.any(legs > self._l_max):
            raise ValueError(
                f"{name}: leg lengths {legs.tolist()!r} m outside the stroke "
                f"[{self._l_min!r}, {self._l_max!r}] m"
            )
        sigma = float(np.linalg.svd(J, compute_uv=False)[-1])
        if sigma < self.sigma_min:
            raise ValueError(
                f"{name}: {q.tolist()!r} is near a singular pose (smallest singular value "
                f"of the leg Jacobian {sigma:.3g}, below the layer's {self.sigma_min:.3g} = "
                f"singularity_margin {self.singularity_margin:g} x neutral's)"
            )
        self._q = q
        self._qd = np.zeros(6)
        self._qdd = np.zeros(6)  # pose acceleration of the last emitted sample
        self._l = legs
        self._v = np.zeros(6)
        self._w = np.zeros(6)  # finite-difference leg velocity of the last step
        self._J = J
        self._c = np.zeros(6)
        self._latched = False
        self.active = False
        self.fault = False
        self.consistent = True
        self.n_steps = 0
        self.n_active_steps = 0
        self.n_fault_steps = 0
        self.n_inconsistent_steps = 0
        self.n_backoffs = 0
        self.n_guarantee_breaches = 0
        self.n_singularity_steps = 0
        self._sing_hit = False
        self._check_stop = False  # stop pose checked at every sigma (set while limiting)
        self.limit_counts: dict[str, NDArray[np.int64]] = {
            k: np.zeros(6, dtype=np.int64) for k in LIMIT_KINDS
        }
        self.last_scale = 1.0
        self.last_correction = np.zeros(6)
        self.last_leg_correction = np.zeros(6)
        self.max_correction = np.zeros(6)
        self.max_leg_correction = 0.0
        self.last_deviation = np.zeros(6)
        self.max_deviation = np.zeros(6)

    @property
    def pose(self) -> FloatArray:
        """Last emitted pose [m, rad] (copy)."""
        return self._q.copy()

    @property
    def pose_rate(self) -> FloatArray:
        """Last emitted pose rate [m/s, rad/s] (copy)."""
        return self._qd.copy()

    @property
    def leg_lengths(self) -> FloatArray:
        """Exact leg lengths of the last emitted pose [m] (copy)."""
        return self._l.copy()

    @property
    def leg_velocities(self) -> FloatArray:
        """Leg velocities of the leg state, ``(l_k - l_k-1) / dt`` of the exact emitted
        lengths [m/s] (copy); what the braking fallback and the stopping condition use."""
        return self._w.copy()

    @property
    def leg_velocities_analytic(self) -> FloatArray:
        """``J(pose_k) pose_rate_k`` of the last emitted sample [m/s] (copy); differs
        from :attr:`leg_velocities` by about ``J_dot q_dot dt / 2``."""
        return self._v.copy()

    def stopping_slack(self) -> FloatArray:
        """Per leg ``2 a_stop d - w^2`` of the last emitted sample [m^2/s^2] (>= 0), with
        ``w`` the leg velocity :attr:`leg_velocities`."""
        d = np.where(self._w >= 0.0, self._l_max - self._l, self._l - self._l_min)
        return np.asarray(2.0 * self.a_stop * d - self._w**2, dtype=float)

    @property
    def counters(self) -> dict[str, object]:
        """Snapshot of the counters and the largest corrections (for logging)."""
        return {
            "n_steps": self.n_steps,
            "n_active_steps": self.n_active_steps,
            "n_fault_steps": self.n_fault_steps,
            "n_inconsistent_steps": self.n_inconsistent_steps,
            "n_backoffs": self.n_backoffs,
            "n_guarantee_breaches": self.n_guarantee_breaches,
            "n_singularity_steps": self.n_singularity_steps,
            "limit_counts": {k: v.copy() for k, v in self.limit_counts.items()},
            "max_correction": self.max_correction.copy(),
            "max_leg_correction": self.max_leg_correction,
            "max_deviation": self.max_deviation.copy(),
        }

    # ------------------------------------------------------------------ kinematics
    def _brake_leg_acc(self, decel: float) -> FloatArray:
        v = self._w
        return np.asarray(-np.sign(v) * np.minimum(decel, np.abs(v) / self.dt), dtype=float)

    def _kinematics(
        self, q: FloatArray, qd: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Exact leg lengths, Jacobian and ``J_dot q_dot`` at one sample.

        The formulas of :meth:`Hexapod.leg_lengths`, :meth:`Hexapod.jacobian` and
        :meth:`Hexapod.leg_accelerations` (zero pose acceleration; see
        :mod:`cueing.hexapod`), specialised to one (6,) sample without input validation:
        the compiled :func:`cueing.kernels.kinematics` (readable numpy twin
        :func:`cueing.kernels.reference.kinematics`); ``tests/test_safety.py`` checks them
        against the Hexapod to 1e-12.
        """
        legs, J, c = np.empty(6), np.empty((6, 6)), np.empty(6)
        kernels.kinematics(
            np.ascontiguousarray(q, dtype=np.float64),
            np.ascontiguousarray(qd, dtype=np.float64),
            self._b,
            self._h_minus_a,
            legs,
            J,
            c,
        )
        return legs, J, c

    def _evaluate(
        self, q: FloatArray, qd: FloatArray, qdd: FloatArray, brake: bool = False
    ) -> _Parts:
        """Exact checks of a candidate sample; returns (ok, l, v, w, J, c).

        Besides the leg limits: ``sigma_min(J) >= sigma_brake`` for a brake sample, and for
        any other sample ``sigma_min(J) >= sigma_min`` and, when ``sigma_min(J) <
        sigma_check_stop``, the same at the stop pose of its leg brake (:meth:`_regular`).
        """
        legs, v, w, J, c = np.empty(6), np.empty(6), np.empty(6), np.empty((6, 6)), np.empty(6)
        # the leg-limit checks, compiled (readable twin: cueing.kernels.reference)
        status = kernels.safety_evaluate(
            q, qd, qdd, self._l, self._w, self._b, self._h_minus_a, self._evaluate_params,
            legs, v, w, J, c,
        )  # fmt: skip
        if status < 0:
            z = np.full(6, np.nan)
            return False, z, z, z, np.full((6, 6), np.nan), z
        ok = status == 1
        if ok and self.sigma_min > 0.0:
            ok = self._regular(q, legs, w, J, brake)
        return ok, legs, v, w, J, c

    def _regular(
        self, q: FloatArray, legs: FloatArray, w: FloatArray, J: FloatArray, brake: bool
    ) -> bool:
        """The singularity-distance constraint of a candidate (see "Singular poses"):
        compiled, :func:`cueing.kernels.safety_regular` (readable twin:
        :func:`cueing.kernels.reference.safety_regular`). ``sigma_min(J)`` from Weyl's
        inequality ``sigma_min(J) >= sigma_min(J_ref) - ||J - J_ref||_F`` against the last
        exactly decomposed ``J_ref`` (``_sig_ref_J``, overwritten in place), the SVD
        (:func:`cueing.kernels.sigma_min`) only when the bound is below the level needed;
        the stop pose of the leg brake by Newton forward kinematics (``_FK_MAX_ITER``
        iterations to ``_FK_TOL``; no convergence counts as singular)."""
        if self._sig_ref_J is self._J:  # a state from before the in-place reference
            self._sig_ref_J = self._J.copy()
        flags, self._sig_ref = kernels.safety_regular(
            q, legs, w, J, int(brake), int(self._check_stop), self._b, self._h_minus_a,
            self._regular_params, self._sig_ref_J, self._sig_ref,
        )  # fmt: skip
        self._sing_hit = self._sing_hit or bool(flags & 2)
        return bool(flags & 1)

    def _commit(
        self,
        q: FloatArray,
        qd: FloatArray,
        qdd: FloatArray,
        parts: _Parts,
    ) -> PlatformDemand:
        _, legs, v, w, J, c = parts
        self._q, self._qd, self._qdd = q, qd, qdd
        self._l, self._v, self._w, self._J, self._c = legs, v, w, J, c
        return PlatformDemand(pose=q.copy(), velocity=qd.copy(), acceleration=qdd.copy())

    def _integrate(self, qdd: FloatArray) -> tuple[FloatArray, FloatArray]:
        qd = self._qd + qdd * self.dt
        return self._q + qd * self.dt, qd

    def _pose_acc(self, leg_acc: FloatArray) -> FloatArray:
        x = np.empty(6)
        if kernels.solve6(self._J, np.ascontiguousarray(leg_acc - self._c), x) != 0:
            raise np.linalg.LinAlgError("Singular matrix: leg Jacobian of the tracked state")
        return x

    def _emit_brake(self) -> PlatformDemand:
        """Try the brake at a_brake, then at a_max; emit the first that verifies."""
        first: tuple[FloatArray, FloatArray, FloatArray, _Parts] | None = None
        for decel in (self.a_brake, self._a_max):
            try:
                qdd = self._pose_acc(self._brake_leg_acc(decel))
            except np.linalg.LinAlgError:
                continue
            q, qd = self._integrate(qdd)
            parts = self._evaluate(q, qd, qdd, brake=True)
            if parts[0]:
                return self._commit(q, qd, qdd, parts)
            self.n_backoffs += 1
            if first is None and np.all(np.isfinite(parts[1])):
                first = (q, qd, qdd, parts)
        self.n_guarantee_breaches += 1
        if first is not None:
            return self._commit(*first)
        # Kinematics unusable (singular J): hold the last pose at rest.
        q = self._q.copy()
        zero = np.zeros(6)
        parts = self._evaluate(q, zero, zero, brake=True)
        return self._commit(q, zero, -self._qd / self.dt, parts)

    # ------------------------------------------------------------------ step
    def brake_step(self) -> PlatformDemand:
        """Emit one sample of the braking fallback (each leg decelerates at ``a_brake``
        along its current direction of motion until at rest, then holds).

        Returns
        -------
        PlatformDemand
            The braking demand [m, rad and derivatives]; ``active`` is set.
        """
        self.n_steps += 1
        self.n_active_steps += 1
        self.active, self.fault, self.consistent = True, False, True
        self.last_scale = 0.0
        return self._emit_brake()

    def return_step(
        self, pose: NDArray[np.float64] | None = None, bandwidth: float = 0.5
    ) -> PlatformDemand:
        """Emit one sample of a smooth return to rest at ``pose`` (the fault response).

        The reference is the triple-pole (critically damped, third-order) path from the
        last emitted state ``(q, qd, qdd)`` to rest at ``q*``: with ``w = 2 pi f_r``,

            jerk = -w^3 (q - q*) - 3 w^2 qd - 3 w qdd,   qdd' = qdd + jerk dt,

        integrated with the layer's semi-implicit scheme, so the demand is consistent with
        the tracked state and passes :meth:`step` unchanged unless it would break a limit
        (then it is limited like any demand). The acceleration is continuous at the start
        (the jerk is bounded), the pose converges without the 4 Hz tracking transient of an
        inconsistent demand; from 0.3 m away the error is below 1 mm after about
        ``10 / w`` (3.2 s at 0.5 Hz).

        Parameters
        ----------
        pose : array_like, shape (6,), optional
            Target pose at rest [m, rad]; default neutral (zeros).
        bandwidth : float, optional
            Return bandwidth ``f_r`` [Hz], finite and > 0. Default 0.5 Hz.

        Returns
        -------
        PlatformDemand
            The emitted demand (as from :meth:`step`).
        """
        if not (isinstance(bandwidth, int | float) and math.isfinite(bandwidth) and bandwidth > 0):
            raise ValueError(f"bandwidth: got {bandwidth!r}, expected a finite value > 0 Hz")
        target = np.zeros(6) if pose is None else np.asarray(pose, dtype=float)
        w = 2.0 * math.pi * float(bandwidth)
        dt = self.dt
        jerk = -(w**3) * (self._q - target) - 3.0 * w * w * self._qd - 3.0 * w * self._qdd
        qdd = self._qdd + jerk * dt
        qd = self._qd + qdd * dt
        return self.step(PlatformDemand(pose=self._q + qd * dt, velocity=qd, acceleration=qdd))

    def step(self, demand: PlatformDemand) -> PlatformDemand:
        """Limit one sample of the algorithm's demand.

        Parameters
        ----------
        demand : PlatformDemand
            Pose [m, rad], pose rate [m/s, rad/s] and pose acceleration [m/s^2,
            rad/s^2], each of shape (6,).

        Returns
        -------
        PlatformDemand
            A new demand satisfying the guarantees of the module docstring; equal to
            ``demand`` when that is consistent with the tracked state and safe.

        Raises
        ------
        ValueError
            If a field of ``demand`` does not have shape (6,).
        """
        qd_d = np.ascontiguousarray(demand.velocity, dtype=np.float64)
        q_d = np.ascontiguousarray(demand.pose, dtype=np.float64)
        qdd_d = np.ascontiguousarray(demand.acceleration, dtype=np.float64)
        for name, arr in (("pose", q_d), ("velocity", qd_d), ("acceleration", qdd_d)):
            if arr.shape != (6,):
                raise ValueError(f"demand.{name}: got shape {arr.shape}, expected (6,)")
        self.n_steps += 1
        self._sing_hit = False
        # consistency test and tracking reference, compiled (cueing.kernels.safety_track)
        a_ref = np.empty(6)
        track = kernels.safety_track(q_d, qd_d, qdd_d, self._q, self._qd, self._track_params, a_ref)
        finite = track >= 0
        if not finite or self._latched:
            self._latched = self._latched or (self.latch_faults and not finite)
            self.active, self.fault, self.consistent = True, not finite, finite
            self.n_active_steps += 1
            self.n_fault_steps += int(not finite)
            self.last_scale = 0.0
            return self._emit_brake()

        self.consistent = track == 1
        self.fault = False
        if self.consistent:
            parts = self._evaluate(q_d, qd_d, qdd_d)
            if parts[0]:
                self.active = False
                self.last_scale = 1.0
                self.last_correction = np.zeros(6)
                self.last_leg_correction = np.zeros(6)
                self.last_deviation = np.zeros(6)
                return self._commit(q_d.copy(), qd_d.copy(), qdd_d.copy(), parts)
        else:
            self.n_inconsistent_steps += 1

        out = self._limit(a_ref, q_d, qdd_d)
        # A consistent demand that failed its own check is a limit intervention too.
        self.active = self.active or self.consistent or self._sing_hit
        if self.active:
            self.n_active_steps += 1
        self.n_singularity_steps += int(self._sing_hit)
        return out

    def _limit(self, a_ref: FloatArray, q_d: FloatArray, qdd_d: FloatArray) -> PlatformDemand:
        """Scale the reference towards the admissible anchor, verify, back off: compiled,
        :func:`cueing.kernels.safety_limit` (the readable twin, the Python code this
        method was: :func:`cueing.kernels.reference.safety_limit`); a fault (singular
        Jacobian) and a guarantee breach (no candidate and no brake verified) are handled
        here."""
        legs0, w0, J, c = self._l, self._w, self._J, self._c
        if self._sig_ref_J is J:  # a state from before the in-place reference
            self._sig_ref_J = J.copy()
        state = np.concatenate((self._q, self._qd, self._l, self._v, self._w, c))
        out, out_J = np.empty((10, 6)), np.empty((6, 6))
        status, hits, within, backoffs, flags, scale, largest, self._sig_ref = (
            kernels.safety_limit(
                a_ref, q_d, qdd_d, state, J, self._b, self._h_minus_a, self._bounds_params,
                self._evaluate_params, self._regular_params, self._sig_ref_J, self._sig_ref,
                self.max_correction, self.max_deviation, out, out_J,
            )
        )  # fmt: skip
        if status == 1:  # the leg brake's pose acceleration: the tracked J is singular
            self.fault = True
            self.active = True
            self.n_fault_steps += 1
            return self._emit_brake()
        self.n_backoffs += backoffs
        self._sing_hit = self._sing_hit or bool(flags & 2)
        if not within:
            # Which limit kinds the reference would break, per leg (reporting only).
            for k, kind in enumerate(LIMIT_KINDS):
                self.limit_counts[kind] += (hits >> _HIT_SHIFTS[k]) & 1
        if status == 0:
            self.active = bool(flags & 1)
            self.last_scale = scale
            q, qd, qdd, legs, v, w, c_new, corr, leg_corr, dev = out
            chosen = self._commit(q, qd, qdd, (True, legs, v, w, out_J, c_new))
            self.last_correction, self.last_leg_correction, self.last_deviation = (
                corr,
                leg_corr,
                dev,
            )
            self.max_leg_correction = max(self.max_leg_correction, largest)
            return chosen
        # a guarantee breach: the brake of _emit_brake (counts it, emits the first finite)
        self.active = True
        self.last_scale = 0.0
        chosen = self._emit_brake()
        lam_ref, lo, hi, lam_b = np.empty(6), np.empty(6), np.empty(6), np.empty(6)
        kernels.safety_bounds(
            legs0, w0, J, c, a_ref, self._bounds_params,
            lam_ref, lo, hi, lam_b,
        )  # fmt: skip
        self.last_correction, self.last_leg_correction = np.empty(6), np.empty(6)
        self.last_deviation = np.empty(6)
        largest = kernels.safety_report(
            chosen.acceleration, chosen.pose, qdd_d, q_d, J, c, lam_ref, self.last_correction,
            self.last_leg_correction, self.last_deviation, self.max_correction,
            self.max_deviation,
        )  # fmt: skip
        self.max_leg_correction = max(self.max_leg_correction, largest)
        return chosen


# ---------------------------------------------------------------------------- fault mode
#: Bit positions of each leg's limit hits in safety_bounds' mask, per limit kind.
_HIT_SHIFTS = tuple(6 * k + np.arange(6) for k in range(3))


class FaultCode(IntEnum):
    """Why :class:`SafeCueing` entered its fault mode (the cueing FMU's ``fault.code``).

    ``NONE`` (0) no fault; ``NONFINITE_INPUT`` (1) NaN or inf in the car specific force or
    angular velocity; ``SPECIFIC_FORCE_RANGE`` (2) ``|f|`` above the plausible bound;
    ``ANGULAR_VELOCITY_RANGE`` (3) ``|w|`` above the plausible bound; ``NONFINITE_DEMAND``
    (4) the algorithm's demand was NaN or inf; ``KINEMATICS`` (5) the safety layer's
    kinematics failed (singular Jacobian).
    """

    NONE = 0
    NONFINITE_INPUT = 1
    SPECIFIC_FORCE_RANGE = 2
    ANGULAR_VELOCITY_RANGE = 3
    NONFINITE_DEMAND = 4
    KINEMATICS = 5


#: Default bound on the car specific force magnitude ``|f|`` [m/s^2]: 20 g. F1 cars
#: sustain about 5-6.5 g in braking and cornering (the default braking manoeuvre of
#: :mod:`cueing.vehicle` peaks at 4.5 g) and kerb strikes give short vertical peaks of the
#: order of 10 g, which must still be cued (the property tests feed 10 g spikes); twice
#: that is a crash impact or a broken signal, not a motion any platform can or should cue
#: (a hexapod renders about +-1 g).
MAX_SPECIFIC_FORCE: float = 20.0 * STANDARD_GRAVITY
#: Default bound on the car angular velocity magnitude ``|w|`` [rad/s]: 10 rad/s
#: (573 deg/s). The yaw rate of a car is its lateral acceleration over its speed, ``a / v``:
#: 6 g at 15 m/s (the tightest F1 hairpin) is 3.9 rad/s, and a spin rarely exceeds that;
#: 10 rad/s is 2.5 times it. A faster rotation is a crash (roll-over) or a broken signal,
#: e.g. an angular velocity sent in deg/s (any rate above 10 deg/s is then flagged).
MAX_ANGULAR_VELOCITY: float = 10.0
#: Default bandwidth of the return to neutral in fault mode [Hz] (:meth:`SafetyLayer.
#: return_step`): a triple pole at 0.5 Hz starts with a jerk of about 9 m/s^3 per 0.3 m
#: of offset and settles to 1 mm in about 3 s.
RETURN_BANDWIDTH: float = 0.5


def check_car_motion(
    specific_force: NDArray[np.float64],
    angular_velocity: NDArray[np.float64],
    max_specific_force: float = MAX_SPECIFIC_FORCE,
    max_angular_velocity: float = MAX_ANGULAR_VELOCITY,
) -> tuple[FaultCode, str]:
    """Check one sample of the car motion (the cueing input).

    Returns
    -------
    (FaultCode, str)
        ``(FaultCode.NONE, "")`` for a finite, plausible sample; otherwise the code and a
        message naming the input and its value.
    """
    f = np.asarray(specific_force, dtype=float)
    w = np.asarray(angular_velocity, dtype=float)
    f2, w2 = float(f.dot(f)), float(w.dot(w))  # NaN or inf if an entry is (the fast path)
    if not (math.isfinite(f2) and math.isfinite(w2)) and not (
        np.isfinite(f).all() and np.isfinite(w).all()  # else: finite, squares overflowed
    ):
        return FaultCode.NONFINITE_INPUT, (
            f"non-finite input: specific_force = {f.tolist()!r} m/s^2, "
            f"angular_velocity = {w.tolist()!r} rad/s"
        )
    nf = math.sqrt(f2)
    if nf > max_specific_force:
        return FaultCode.SPECIFIC_FORCE_RANGE, (
            f"implausible input: |specific_force| = {nf:.6g} m/s^2 "
            f"({nf / STANDARD_GRAVITY:.3g} g) > {max_specific_force:.6g} m/s^2, "
            f"specific_force = {f.tolist()!r}"
        )
    nw = math.sqrt(w2)
    if nw > max_angular_velocity:
        return FaultCode.ANGULAR_VELOCITY_RANGE, (
            f"implausible input: |angular_velocity| = {nw:.6g} rad/s > "
            f"{max_angular_velocity:.6g} rad/s, angular_velocity = {w.tolist()!r}"
        )
    return FaultCode.NONE, ""


class SafeCueing:
    """A cueing algorithm behind its input check and the safety layer, with a fault mode.

    Each :meth:`step` checks the car motion (:func:`check_car_motion`), steps the algorithm
    and passes its demand through ``layer``. The first of these failures enters the
    *fault mode*: a non-finite or implausible input (the algorithm is then not stepped,
    so its state is never poisoned), a non-finite algorithm demand, or a kinematics failure
    of the layer. In fault mode every sample is :meth:`SafetyLayer.return_step` to rest at
    ``neutral_pose`` (smooth, inside every leg limit, checked by the layer like any
    demand); the algorithm is no longer stepped.

    The fault mode *latches* until :meth:`reset`: a platform that carries a person must not
    restart cueing by itself after a protective stop (valid input after garbage says
    nothing about the source being healthy again, and an intermittent fault would otherwise
    shake the platform between cueing and returning). The first fault's code, sample and
    message are kept; later bad samples are only counted.

    Parameters
    ----------
    algorithm : CueingAlgorithm
        The cueing algorithm (stepped with the car motion).
    layer : SafetyLayer
        Its safety layer, at rest at the algorithm's initial pose.
    max_specific_force : float, optional
        Bound on ``|f|`` [m/s^2], > 1 g. Default :data:`MAX_SPECIFIC_FORCE` (20 g).
    max_angular_velocity : float, optional
        Bound on ``|w|`` [rad/s], > 0. Default :data:`MAX_ANGULAR_VELOCITY` (10 rad/s).
    return_bandwidth : float, optional
        Bandwidth of the return to neutral [Hz], > 0. Default :data:`RETURN_BANDWIDTH`.
    neutral_pose : array_like, shape (6,), optional
        Where the fault mode parks the platform [m, rad]; default neutral (zeros).
    switcher : cueing.phases.PhaseSwitcher, optional
        Phase switching (section 5): after each sample outside the fault mode the
        switcher decides the algorithm's phase for the next one (``set_phase``); in fault
        mode the phase is frozen. This is the Cueing FMU's whole per-sample composition.

    Attributes
    ----------
    fault : FaultCode
        ``NONE`` until the fault mode is entered, then the first fault's code.
    fault_message : str
        The first fault's message (empty without a fault).
    fault_step : int
        Index of the sample (0 = the first :meth:`step`) that entered the fault mode, -1
        without a fault.
    fault_entered : bool
        The last :meth:`step` entered the fault mode (the one sample to log and report).
    n_steps, n_fault_steps : int
        Samples stepped, of which in fault mode.
    n_bad_inputs : int
        Samples whose car motion failed :func:`check_car_motion` (also after the first).
    phase : Phase
        The algorithm's phase the last :meth:`step` was computed in.
    """

    def __init__(
        self,
        algorithm: CueingAlgorithm,
        layer: SafetyLayer,
        max_specific_force: float = MAX_SPECIFIC_FORCE,
        max_angular_velocity: float = MAX_ANGULAR_VELOCITY,
        return_bandwidth: float = RETURN_BANDWIDTH,
        neutral_pose: NDArray[np.float64] | None = None,
        switcher: PhaseSwitcher | None = None,
    ) -> None:
        if not isinstance(algorithm, CueingAlgorithm):
            raise ValueError(
                f"algorithm: got {type(algorithm).__name__}, expected a CueingAlgorithm"
            )
        if not isinstance(layer, SafetyLayer):
            raise ValueError(f"layer: got {type(layer).__name__}, expected a SafetyLayer")
        checks = (
            ("max_specific_force", max_specific_force, STANDARD_GRAVITY, "m/s^2 (> 1 g)"),
            ("max_angular_velocity", max_angular_velocity, 0.0, "rad/s"),
            ("return_bandwidth", return_bandwidth, 0.0, "Hz"),
        )
        for name, value, low, unit in checks:
            if not (
                isinstance(value, int | float)
                and not isinstance(value, bool)
                and math.isfinite(value)
                and value > low
            ):
                raise ValueError(f"{name}: got {value!r}, expected a finite value > {low:g} {unit}")
        neutral = np.zeros(6) if neutral_pose is None else np.array(neutral_pose, dtype=float)
        if neutral.shape != (6,) or not np.isfinite(neutral).all():
            raise ValueError(f"neutral_pose: got {neutral_pose!r}, expected 6 finite numbers")
        self.algorithm = algorithm
        self.layer = layer
        self.max_specific_force = float(max_specific_force)
        self.max_angular_velocity = float(max_angular_velocity)
        self.return_bandwidth = float(return_bandwidth)
        self.neutral_pose = neutral
        if switcher is not None and not isinstance(switcher, PhaseSwitcher):
            raise ValueError(f"switcher: got {type(switcher).__name__}, expected PhaseSwitcher")
        self.switcher = switcher
        self._clear()

    def _clear(self) -> None:
        self.phase = self.algorithm.phase
        self.fault = FaultCode.NONE
        self.fault_message = ""
        self.fault_step = -1
        self.fault_entered = False
        self.n_steps = 0
        self.n_fault_steps = 0
        self.n_bad_inputs = 0

    def reset(self) -> None:
        """Leave the fault mode: algorithm, layer and switcher back to their initial state."""
        self.algorithm.reset()
        self.layer.reset(getattr(self.algorithm, "initial_pose", None))
        if self.switcher is not None:
            self.switcher.reset()
        self._clear()

    def _enter(self, code: FaultCode, message: str) -> None:
        self.fault = code
        self.fault_step = self.n_steps
        self.fault_entered = True
        self.fault_message = (
            f"fault {int(code)} ({code.name}) at sample {self.n_steps}: {message}; latched: "
            f"returning to the neutral pose at {self.return_bandwidth:g} Hz until reset"
        )

    def step(
        self,
        specific_force: NDArray[np.float64],
        angular_velocity: NDArray[np.float64],
        time: float | None = None,
        lap_distance: float = 0.0,
    ) -> PlatformDemand:
        """One sample: the limited demand, or the return to neutral in fault mode; then,
        outside the fault mode, the switcher's phase for the next sample.

        Parameters
        ----------
        specific_force : ndarray, shape (3,)
            Car specific force [m/s^2].
        angular_velocity : ndarray, shape (3,)
            Car angular velocity [rad/s].
        time : float, optional
            Time of the sample [s]; required with a switcher (its rules need the clock).
        lap_distance : float
            Lap distance of the sample [m] (for the switcher).

        Returns
        -------
        PlatformDemand
            The demand the layer emitted (inside every leg limit).
        """
        if self.switcher is not None and time is None:
            raise ValueError("time: got None, a SafeCueing with a switcher needs the sample time")
        self.phase = self.algorithm.phase
        out = self._step(specific_force, angular_velocity)
        if self.switcher is not None and self.fault == FaultCode.NONE:
            assert time is not None
            next_phase = self.switcher.update(time, specific_force, out, lap_distance)
            if next_phase != self.phase:  # set_phase is a no-op for the current phase
                self.algorithm.set_phase(next_phase)
        return out

    def simulate(
        self,
        time: ArrayLike,
        specific_force: ArrayLike,
        angular_velocity: ArrayLike,
        lap_distance: ArrayLike | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.int8]]:
        """Run :meth:`step` over an input history, continuing from the current state.

        Parameters
        ----------
        time : array_like, shape (N,)
            Sample times [s].
        specific_force, angular_velocity : array_like, shape (N, 3)
            Car specific force [m/s^2] and angular velocity [rad/s] per sample.
        lap_distance : array_like, shape (N,), optional
            Lap distance per sample [m] (for a switcher's distance rule); default zeros.

        Returns
        -------
        pose, velocity, acceleration : ndarray of shape (N, 6)
            The emitted demands: exactly the results of N calls of :meth:`step`.
        phase : ndarray of shape (N,), int8
            Phase each sample was computed in.
        """
        t = np.asarray(time, dtype=float)
        f = np.asarray(specific_force, dtype=float)
        w = np.asarray(angular_velocity, dtype=float)
        n = t.size
        if t.shape != (n,) or f.shape != (n, 3) or w.shape != (n, 3):
            raise ValueError(
                f"time, specific_force, angular_velocity: got shapes {t.shape}, {f.shape}, "
                f"{w.shape}, expected ({n},), ({n}, 3), ({n}, 3) (one row per time sample)"
            )
        d = np.zeros(n) if lap_distance is None else np.asarray(lap_distance, dtype=float)
        if d.shape != (n,):
            raise ValueError(f"lap_distance: got shape {d.shape}, expected ({n},)")
        pose, vel, acc = np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6))
        phase = np.empty(n, dtype=np.int8)
        for k in range(n):
            out = self.step(f[k], w[k], float(t[k]), float(d[k]))
            phase[k] = int(self.phase)
            pose[k], vel[k], acc[k] = out.pose, out.velocity, out.acceleration
        return pose, vel, acc, phase

    def _step(
        self, specific_force: NDArray[np.float64], angular_velocity: NDArray[np.float64]
    ) -> PlatformDemand:
        self.fault_entered = False
        code, message = check_car_motion(
            specific_force, angular_velocity, self.max_specific_force, self.max_angular_velocity
        )
        if code != FaultCode.NONE:
            self.n_bad_inputs += 1
        if self.fault == FaultCode.NONE:
            if code != FaultCode.NONE:
                self._enter(code, message)
            else:
                demand = self.algorithm.step(specific_force, angular_velocity)
                # every entry finite (compiled: cueing.kernels.all_finite)
                if kernels.all_finite(
                    np.ascontiguousarray(demand.pose, dtype=np.float64),
                    np.ascontiguousarray(demand.velocity, dtype=np.float64),
                    np.ascontiguousarray(demand.acceleration, dtype=np.float64),
                ):
                    out = self.layer.step(demand)
                    if not self.layer.fault:
                        self.n_steps += 1
                        return out
                    # the layer braked this sample; from the next on, return to neutral
                    self._enter(FaultCode.KINEMATICS, "safety layer kinematics failed")
                    self.n_steps += 1
                    self.n_fault_steps += 1
                    return out
                self._enter(
                    FaultCode.NONFINITE_DEMAND,
                    f"{self.algorithm.name or type(self.algorithm).__name__} demand not finite "
                    f"(pose {np.asarray(demand.pose).tolist()!r})",
                )
        self.n_steps += 1
        self.n_fault_steps += 1
        return self.layer.return_step(self.neutral_pose, self.return_bandwidth)
