"""LQG optimal motion cueing in six freedoms (Sivan, Ish-Shalom & Huang 1982; Reid & Nahon 1985).

The linear optimal cueing filter of Salisbury & Limebeer, "An algorithm for false cue
reduction and prepositioning", section 3.1: a linear filter ``F(s)`` from the car's specific
force to the platform acceleration demand, chosen to minimise the cost of their eq. (1),

.. math:: J = E \\int (R_1 a_s^2 + R_2 v_s^2 + R_3 s_s^2 + R_4 e^2) \\, dt,

extended by one term ``R_5 sigma_s^2`` on the integral ``sigma_s`` of the displacement (see
*Washout* below; ``R_5 = 0`` is eq. (1) exactly). ``a_s, v_s, s_s`` are the platform
acceleration [m/s^2], velocity [m/s] and displacement [m] and ``e`` the error between the
specific force perceived by the simulator driver and by the car driver [m/s^2]. One design
per translational axis (surge, sway, heave), each with its own weights.

Design model (one axis)
    ::

        w ─▶ 1/(s + omega_w) ─▶ f_car ─▶ otolith ─▶ p_car ─┐
                                                            (−)─▶ e = p_sim − p_car
        u = a_s ─▶ otolith ─▶ p_sim ───────────────────────┘
        u = a_s ─▶ ∫ ─▶ v_s ─▶ ∫ ─▶ s_s ─▶ ∫ ─▶ sigma_s

    * the car's specific force ``f_car`` (minus its value at rest) is the state ``x_w`` of a
      first-order shaping filter ``x_w' = -omega_w x_w + w`` driven by white noise ``w``
      (``shaping_omega`` [rad/s]);
    * car and simulator driver have the same otolith model,
      :func:`cueing.vestibular.otolith_ss` (Reid & Nahon 1985 by default), with states
      ``x_oc`` (input ``f_car``) and ``x_os`` (input ``f_sim = a_s``);
    * the platform is a triple integrator with control ``u = a_s``.

    The state is ``x = [x_e; x_c]`` with exogenous part ``x_e = [x_w, x_oc]`` (not
    controllable, stable for ``omega_w > 0``) and controlled part ``x_c = [x_os, v_s, s_s,
    sigma_s]``. ``e = C_o x_os - C_o x_oc`` is strictly proper in ``u`` (the otolith has no
    feedthrough), so the cost has no state-control cross term: ``J = E (x' Q x + R_1 u^2)``
    with ``Q = R_4 C_e' C_e + diag(R_2, R_3, R_5)`` on ``(v_s, s_s, sigma_s)``.

Riccati solution
    With ``A`` block diagonal in ``(x_e, x_c)`` and ``B = [0; B_c]``, the Riccati equation
    ``A'P + PA - P B R_1^-1 B' P + Q = 0`` decouples: the controlled block ``P_cc`` solves the
    CARE of ``(A_c, B_c, Q_cc, R_1)`` (``control.care``), and the coupling block ``P_ce``
    solves the Sylvester equation ``(A_c - B_c K_c)' P_ce + P_ce A_e + Q_ce = 0``
    (``scipy.linalg.solve_sylvester``). The optimal control is ``u = -K_c x_c - K_e x_e`` with
    ``K_c = B_c' P_cc / R_1``, ``K_e = B_c' P_ce / R_1``. The exogenous block ``P_ee`` does not
    enter the gain and is not computed. This is the same gain as ``control.lqr`` on the
    augmented system (checked in the tests), and it also exists for ``omega_w = 0`` (a
    random-walk input, for which the augmented system is not stabilisable and ``lqr``
    fails).

Filter
    Since ``x_w = f_car`` is the filter's input, the closed loop of the design model with the
    car input as exogenous input is the filter (7 states ``[x_oc, x_os, v_s, s_s, sigma_s]``;
    6 without ``sigma_s`` when ``R_5 = 0``)::

        x_oc' = A_o x_oc + B_o f
        x_c'  = (A_c - B_c K_c) x_c - B_c (K_w f + K_oc x_oc)
        a_s   = -K_c x_c - K_oc x_oc - K_w f,   v_s, s_s = states

    so the velocity and displacement demands are exactly the first and second integrals of
    the acceleration demand. ``F(s) = a_s / f`` is proper, with feedthrough ``-K_w``.

Washout
    Closed-loop stability needs the double integrator to be seen by the cost: ``R_3 > 0``
    or ``R_5 > 0`` (and ``R_1 > 0``). For a constant input every state derivative vanishes:
    ``u = 0``, ``v_s = 0``, ``x_os = 0``; with ``R_5 > 0`` also ``s_s = 0`` (it is the
    derivative of ``sigma_s``), so the DC gains to velocity and displacement are exactly zero.
    With ``R_5 = 0`` (eq. (1) as printed) the displacement settles at
    ``s_inf = -K_e x_e,inf / K_s``, and ``K_e x_e,inf = -(omega_w / K_s) P_ce[s, w] f``
    (multiply the Sylvester equation by the steady state ``x_e,inf = [f, -A_o^-1 B_o f]``,
    for which ``A_e x_e,inf = [-omega_w f, 0]``): the DC gain to displacement is
    ``omega_w P_ce[s, w] / (R_1 K_s^2)``, zero only for ``omega_w = 0``. The design model
    then expects every car specific force to decay by itself at ``omega_w`` and leaves the
    platform displaced for a sustained one (0.7 m per m/s^2 for ``omega_w = 1 rad/s`` and
    R = (1, 1, 10, 100)). ``omega_w = 0`` is not a usable cure: the random-walk model makes
    the optimal filter's high-frequency gain negative (the platform first moves the wrong
    way). The displacement-integral weight ``R_5`` makes the washout exact for any
    ``omega_w`` (the same device as integral action in a regulator) and is the default.

Six freedoms and tilt coordination
    The per-axis design above is the one-freedom case of the coupled design of
    :mod:`.lqg_coupled` (Sivan et al. 1982; Reid & Nahon 1985; Telban & Cardullo 2005),
    which :class:`LQGCueing` uses for every freedom: four blocks, surge-pitch against
    ``f_x`` and ``omega_y``, sway-roll against ``f_y`` and ``omega_x``, heave against
    ``f_z``, yaw against ``omega_z``. In a block the simulator's specific force is the
    linearised ``f = R^T (a - g)`` (:func:`cueing.perception.stimulus_jacobians`): a pitch
    or roll angle times g enters the otolith input, so tilt coordination is chosen by the
    optimisation, and the canal sees the tilt rate, so tilting is paid for through the canal
    error (and the tilt freedom's rate weight ``R2``). A tilt freedom is free only with
    ``pitch_tilt`` / ``roll_tilt``; held (the defaults) the block is exactly the per-axis
    design with the paper's weights (its braking results are unchanged; Salisbury &
    Limebeer, section 2: F1 braking is too fast for tilt below the canal threshold to
    help). :data:`LAP_TUNING` frees both tilts for laps.

Tilt rate
    A linear filter's tilt rate scales with its input, so a weight alone cannot bound it for
    every input: the applied tilt follows the filter's tilt through a limiter, at most
    ``tilt_rate_limit`` (default :data:`cueing.vestibular.TILT_RATE_THRESHOLD`, 3 deg/s,
    Groen & Bles 2004) and ``tilt_acceleration_limit``; the commanded rate is the filter's
    rate plus ``tilt_tracking_omega`` times the tilt error, clipped, and the rate moves
    towards it by at most ``tilt_acceleration_limit dt`` per sample (tilt acceleration a
    backward difference of the sampled rate, as in the classical washout). Below the limits
    the applied tilt follows the filter's to O(dt). With ``LAP_TUNING``'s weights the
    limiter holds the tilt at the limit through most of a 2-4 g corner.

    The threshold is one of perception, and the canal perceives the body rate through a
    high pass: after a sustained rate ``r`` a reversal to ``-r`` is felt as up to ``~1.4
    r`` (4.09 deg/s on the Catalunya segment of :data:`cueing.compare.LAP_SEGMENTS`), and
    the yaw cue adds ``-sin(pitch) yaw'`` to the roll rate. ``tilt_perceived_rate_bound``
    also keeps the perceived rate within the limit: the canal model
    (:class:`cueing.vestibular.CanalParameters`) is ``LP_S(omega - m)``, ``LP_S`` a unit
    low pass with a positive impulse response and ``m`` the canal's adapted memory
    (:func:`_canal_memory_model`, ZOH, driven by the applied body rate), so bounding
    ``|omega - m| <= tilt_rate_limit`` bounds the perceived rate by it; ``omega`` is the
    body rate of the applied tilt rate and the demand's yaw rate at the pose the sample
    emits, and the bound clips the *applied* tilt rate after the acceleration limit (a hard
    bound: where the two conflict -- a slow ``tilt_acceleration_limit``, a fast change of
    the yaw share -- the acceleration limit gives way for those samples). It is feasible
    unless the yaw share alone exceeds it (``|m - other| > 2 tilt_rate_limit``); then the
    nearest rate within ``tilt_rate_limit``. Through the Cueing FMU the rate leaves the
    safety layer unchanged while the layer passes the demand (it tracks each freedom's
    consistent stream exactly); where the layer limits the demand, its leg limits come
    first and the tilt rate is the layer's.

Yaw
    The yaw block is the per-axis structure with the canal in place of the otolith: the
    canal sees the platform's yaw rate (the state ``v``), the cost weighs the canal error,
    the yaw acceleration, rate, angle and angle integral. At neutral yaw does not tilt
    gravity, so it needs no coupling.

Prepositioning
    The filter output is added to ``initial_pose``, to which the platform washes out. The
    paper places the LQG platform initially at the front of the workspace before braking
    (section 4.2); pass e.g. ``initial_pose=[0.1, 0, 0, 0, 0, 0]`` for that. Note that the
    hexapod's single-axis velocity limit depends on the pose (about 0.49 m/s at neutral,
    0.33 m/s at +0.2 m surge for :func:`cueing.hexapod.default_hexapod`).

Switched strategy (``strategy="switched"``, Salisbury & Limebeer 5.3)
    Two filters: the LQG filter ``F`` for the onset (``Phase.ONSET``) and, in
    ``Phase.MISCUE``, the miscue controller of eq. (19), ``a = -K1 s - K2 v + b`` about
    ``initial_pose`` (the prepositioning target: the LQG filter washes out to it too, so a
    different target would be undone after the next switch), with ``s, v`` its own integrals.
    Bumpless transfer (``bumpless=True``):

    * onset -> miscue: the controller starts from the filter's ``s, v``; its bias ``b`` (the
      role of Figure 3's velocity-tracking term ``K2 K (v_out - v_LQG)`` of eq. 20) starts at
      ``a_F - (-K1 s - K2 v)`` with the filter's jerk, and is released by a critically
      damped second order (``miscue_release_omega``). Eq. (20) with a finite ``K`` only
      makes the controller's *velocity* follow; its term vanishes once the controller is
      active, which leaves the acceleration jump: the bias is that term kept and released.
    * while the controller is active the inactive LQG filter is fed ``f + u``, ``u = Gm
      (a_F - a)``, with the H-infinity filter ``Gm`` of :mod:`.bumpless` (eq. 21-25), so its
      output follows the demand.
    * miscue -> onset: the filter's platform states (``v, s``) take the demand's values (its
      acceleration tracking leaves their integrals a few cm off) and its displacement-
      integral state ``sigma`` is set so that its acceleration continues the demand's last
      increment (the integrator reset of PI bumpless transfer); ``Gm``'s state decays.

    Each phase is one LTI system (filter, ``Gm``, controller) discretised exactly by ZOH.
    Until the first switch the demand is the baseline's (to rounding). ``miscue_freedoms``
    chooses the freedoms that switch (default all: surge, sway, heave, yaw); the others stay
    on their LQG filter in both phases.

Switched strategy with a free tilt (coupled surge-pitch / sway-roll blocks)
    What switches: the translation (surge, sway) goes to the miscue controller of eq. (19)
    in ``Phase.MISCUE``; the tilt stays on the optimal filter and its rate limiter in both
    phases. The miscue phase is where the translation has run out of stroke; the tilt is
    what carries the sustained part of the cue then (the car still brakes or corners), so
    returning it would throw that cue away, and the tilt has its own washout and 3 deg/s
    limiter already.

    One filter state per block: the block's filter ``z = [x_vc, x_vs, (v, s, sigma) per
    freedom]`` is a model of the car driver, of the simulator driver and of the platform,
    shared by the translation and the tilt. It is *conditioned* on the applied translation
    acceleration (the conditioning technique of Hanus, Kinnaert & Henrotte 1987, the
    observer form of Edwards & Postlethwaite's framework [Edw1]): ``z' = A_F z + B_F d +
    b_u (a - a_LQ)``, ``a`` the applied and ``a_LQ = c_a z + d_a d`` the filter's own
    acceleration of the translation, ``b_u`` its control column. In ``Phase.ONSET`` (no
    bias) this is the filter itself; in ``Phase.MISCUE`` the platform states ``s, v`` of
    the translation in ``z`` *are* the miscue controller's (``a = -K1 s - K2 v + b``), so
    there is no second copy of them that could drift, the simulator-otolith model sees the
    miscue as it is, and the tilt is the LQ feedback on the true state (it keeps lowering
    the perceived error that the miscue creates). The car-driver model only ever sees the
    car.

    Why no ``Gm`` here: the paper's ``Gm`` feeds the inactive filter a fictitious car
    input ``u`` (|Gm| of several hundred in the band, module :mod:`.bumpless`); in a
    coupled block that input would drive the tilt, which shares the state. With the state
    conditioned there is nothing left for ``Gm`` to track in ``s, v``: it is exact.

    Bumpless transfer, both directions: a bias ``b`` with ``b'' = -2 wr b' - wr^2 b``
    (``miscue_release_omega``) is added to the translation's acceleration in either phase;
    at a switch from phase P to Q, ``b+ = a - a_Q(z, d)`` and ``b'+ = a' - c_Q z'`` with
    ``a, a'`` the acceleration and rate P would give at this sample, so the applied
    acceleration and its rate are continuous and the filter state is not touched (no jump
    in the tilt either). For onset -> miscue this is the one-freedom rule (``b0 = a_F -
    (-K1 s - K2 v)``, ``b0'`` from the filter's jerk); for miscue -> onset it replaces the
    displacement-integral reset, so the block needs no ``R5 > 0`` (``LAP_TUNING``'s sway
    has ``R5 = 0``). ``bumpless = False`` zeroes the bias at a switch (a hard switch of the
    acceleration only: the state is shared, so displacement and velocity never jump).
    The heave and yaw blocks (and a block whose tilt is held) keep the one-freedom scheme
    with ``Gm`` above.

Discretisation
    Each axis filter is discretised with ``control.c2d(F, dt, method="zoh")``: the
    zero-order hold is exact for inputs held over each sample, which is what a co-simulation
    master delivers, so the discrete displacement, velocity and acceleration are exact
    samples of the continuous filter at ``t = k dt`` (consistency and the zero DC gains
    survive discretisation), and the discrete filter is stable for any ``dt``. The three axes
    are assembled into one block-diagonal numpy system; :meth:`LQGCueing.step` is two small
    matrix-vector products.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import astuple, dataclass, fields

import control
import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import block_diag

from .. import kernels
from ..frames import STANDARD_GRAVITY
from ..vestibular import (
    CHANNELS,
    REID_NAHON_1985,
    TILT_RATE_THRESHOLD,
    CanalParameters,
    OtolithParameters,
    VestibularParameters,
    otolith_ss,
)
from .base import CueingAlgorithm, Phase, PlatformDemand, initial_pose_array
from .bumpless import BumplessDesign, design_bumpless
from .lqg_coupled import FREEDOMS, CoupledLQGDesign, coupled_lqg_design

__all__ = [
    "LAP_TUNING",
    "LQGCueing",
    "LQGDesign",
    "LQGParameters",
    "lqg_design",
    "precompute_bumpless_designs",
]

FloatArray = NDArray[np.float64]

_TRANSLATIONAL_AXES = ("surge", "sway", "heave")
_ROTATIONAL_AXES = ("roll", "pitch", "yaw")
#: The tilt freedoms (free with ``roll_tilt`` / ``pitch_tilt``).
_TILTS = ("roll", "pitch")
#: The freedoms that can switch to the miscue controller.
_MISCUE_FREEDOMS = ("surge", "sway", "heave", "yaw")
#: The coupled designs: freedoms designed together (the tilt freedom only if it is free).
_BLOCKS: tuple[tuple[str, ...], ...] = (("surge", "pitch"), ("sway", "roll"), ("heave",), ("yaw",))
#: The axis whose error weight, shaping filter and reference gain a channel takes.
_CHANNEL_AXIS = dict(zip(CHANNELS, FREEDOMS, strict=True))
_BOOL_FIELDS = ("bumpless", "pitch_tilt", "roll_tilt", "tilt_perceived_rate_bound")
#: Values of :attr:`LQGParameters.strategy`.
STRATEGIES = ("baseline", "switched")
_WEIGHTS = (
    "acceleration_weight",
    "velocity_weight",
    "displacement_weight",
    "error_weight",
    "displacement_integral_weight",
)


@dataclass(frozen=True)
class LQGParameters:
    """Cost weights and shaping filter of the LQG cueing design, per translational axis.

    The cost per axis is ``J = E int (R1 a^2 + R2 v^2 + R3 s^2 + R4 e^2 + R5 sigma^2) dt``
    (Salisbury & Limebeer eq. (1) plus the displacement-integral term ``R5``), with ``J`` in
    (m/s^2)^2 s, hence the units of the weights below. Only the ratios of the weights
    matter.

    The defaults are tuned on :func:`cueing.vehicle.braking_manoeuvre` (300 -> 80 km/h,
    peak -4.5 g at t = 1.15 s) against :func:`cueing.hexapod.default_hexapod` from neutral
    (surge envelope -0.241/+0.266 m, 0.49 m/s, 5.85 m/s^2), keeping 10 % margins: peak surge
    displacement -0.195 m (+0.034 m), velocity -0.330 m/s, acceleration -1.99 m/s^2 at
    1.15 s; leg utilisation 0.73 stroke, 0.88 velocity (the binding limit: the leg velocity
    limit falls as the platform moves back), 0.37 acceleration. As in the paper's LQG
    (section 4.2) the false cue follows the onset at once: the acceleration changes sign
    0.21 s after its peak, while the car still brakes at 4.4 g, peaking at +0.53 m/s^2
    (1.61 s) and +0.57 m/s^2 at the brake release (3.42 s). A large shaping frequency
    (broadband input model) keeps the filter's high-frequency gain positive (no wrong-way
    start); smaller ``R1`` strengthens the onset until the velocity/stroke limits bind.
    Sway uses the surge tuning, heave twice the displacement weight (a 0.74 times smaller
    envelope); neither is tuned on a manoeuvre.

    Attributes
    ----------
    surge_acceleration_weight, sway_acceleration_weight, heave_acceleration_weight : float
        R1, weight on the platform acceleration [-], > 0.
    surge_velocity_weight, sway_velocity_weight, heave_velocity_weight : float
        R2, weight on the platform velocity [1/s2], >= 0.
    surge_displacement_weight, sway_displacement_weight, heave_displacement_weight : float
        R3, weight on the platform displacement [1/s4], >= 0.
    surge_error_weight, sway_error_weight, heave_error_weight : float
        R4, weight on the perceived specific-force error [-], >= 0 (0 switches the axis
        off).
    surge_displacement_integral_weight, sway_displacement_integral_weight, heave_displacement_integral_weight : float
        R5, weight on the time integral of the displacement [1/s6], >= 0; > 0 makes the
        washout exact for any shaping frequency. R3 + R5 must be > 0.
    surge_shaping_omega, sway_shaping_omega, heave_shaping_omega : float
        Break frequency of the first-order shaping filter of the car specific force
        [rad/s], >= 0.
    surge_reference_gain, sway_reference_gain, heave_reference_gain : float
        Scale ``k_ref`` on the car's specific force (less gravity) before the filter [-],
        >= 0: the filter tracks the perception of ``k_ref f_car``. The design is linear, so
        with unchanged weights the demand scales with ``k_ref``; a smaller scale needs
        smaller ``R1``/``R3``/``R5`` to use the same workspace. Default 1.
    strategy : str
        Miscue strategy: "baseline" (one LQG filter) or "switched" (two-filter LQG of
        Salisbury & Limebeer 5.3: the algorithm accepts Phase.MISCUE, see LQGCueing).
    miscue_freedoms : str
        The freedoms that switch to the miscue controller in the miscue phase (switched
        strategy): "all" (every free translation and yaw, default) or a comma-separated
        subset of surge, sway, heave, yaw; the others (and a free tilt, always) stay on the
        LQG filter in both phases.
    miscue_position_gain : float
        K1 of the miscue controller (paper equation 19), a = -K1 s - K2 v about initial_pose [1/s2],
        > 0; default 0.81 (natural frequency 0.9 rad/s).
    miscue_velocity_gain : float
        K2 of the miscue controller [1/s], > 0; default 1.8 (critically damped with K1).
    miscue_release_omega : float
        Natural frequency of the critically damped release of the miscue controller's
        bumpless bias (Figure 3's compensator) after the switch [rad/s], > 0.
    bumpless : bool
        Bumpless transfer on (True) or off (False: a hard switch between the filters).
    bumpless_lambda : float
        Lambda, weight of the tracking error in the H-infinity design of Gm (paper equation 21) [-].
    bumpless_beta : float
        Beta, weight of Gm's output in the H-infinity design (paper equation 21) [-].
    bumpless_band_low_omega, bumpless_band_high_omega : float
        Band of the error weight of the H-infinity design of Gm [rad/s].
    pitch_tilt, roll_tilt : bool
        Free the pitch / roll freedom inside the surge-pitch / sway-roll design (tilt
        coordination); False holds it at initial_pose (the paper's per-axis design, default).
    roll_acceleration_weight, pitch_acceleration_weight, yaw_acceleration_weight : float
        R1, weight on the rotational acceleration [-], > 0 (radians counted as 1).
    roll_velocity_weight, pitch_velocity_weight, yaw_velocity_weight : float
        R2, weight on the rotational rate (for a tilt: the tilt-rate penalty) [1/s2], >= 0.
    roll_displacement_weight, pitch_displacement_weight, yaw_displacement_weight : float
        R3, weight on the rotation angle [1/s4], >= 0 (for a tilt: sets its steady share).
    roll_displacement_integral_weight, pitch_displacement_integral_weight, yaw_displacement_integral_weight : float
        R5, weight on the time integral of the angle [1/s6], >= 0; yaw R3 + R5 > 0.
    roll_error_weight, pitch_error_weight, yaw_error_weight : float
        R4, weight on the perceived angular-velocity (canal) error [-], >= 0.
    roll_shaping_omega, pitch_shaping_omega, yaw_shaping_omega : float
        Break frequency of the shaping filter of the car angular velocity [rad/s], >= 0.
    roll_reference_gain, pitch_reference_gain, yaw_reference_gain : float
        Scale on the car's angular velocity before the filter [-], >= 0.
    tilt_rate_limit : float
        Largest applied tilt rate (roll, pitch) [rad/s], > 0; default 3 deg/s, the tilt
        perception threshold (cueing.vestibular.TILT_RATE_THRESHOLD).
    tilt_acceleration_limit : float
        Largest applied tilt acceleration of the limiter [rad/s^2], > 0 (inf allowed).
    tilt_tracking_omega : float
        Bandwidth with which the applied tilt returns to the filter's after a limit [rad/s].
    tilt_perceived_rate_bound : bool
        Also bound the tilt rate the simulator driver's canals perceive by
        ``tilt_rate_limit`` (module notes, "Tilt rate"): a rate reversal is felt as the
        new rate plus the canal's adapted memory of the old one, up to twice the limit.
    """  # noqa: E501

    surge_acceleration_weight: float = 0.003
    surge_velocity_weight: float = 0.0
    surge_displacement_weight: float = 100.0
    surge_error_weight: float = 1.0
    surge_displacement_integral_weight: float = 1.0
    surge_shaping_omega: float = 300.0
    sway_acceleration_weight: float = 0.003
    sway_velocity_weight: float = 0.0
    sway_displacement_weight: float = 100.0
    sway_error_weight: float = 1.0
    sway_displacement_integral_weight: float = 1.0
    sway_shaping_omega: float = 300.0
    heave_acceleration_weight: float = 0.003
    heave_velocity_weight: float = 0.0
    heave_displacement_weight: float = 200.0
    heave_error_weight: float = 1.0
    heave_displacement_integral_weight: float = 1.0
    heave_shaping_omega: float = 300.0
    surge_reference_gain: float = 1.0
    sway_reference_gain: float = 1.0
    heave_reference_gain: float = 1.0
    pitch_tilt: bool = False
    roll_tilt: bool = False
    pitch_acceleration_weight: float = 10.0
    pitch_velocity_weight: float = 100.0
    pitch_displacement_weight: float = 100.0
    pitch_displacement_integral_weight: float = 0.0
    pitch_error_weight: float = 1.0
    pitch_shaping_omega: float = 300.0
    pitch_reference_gain: float = 1.0
    roll_acceleration_weight: float = 10.0
    roll_velocity_weight: float = 100.0
    roll_displacement_weight: float = 100.0
    roll_displacement_integral_weight: float = 0.0
    roll_error_weight: float = 1.0
    roll_shaping_omega: float = 300.0
    roll_reference_gain: float = 1.0
    yaw_acceleration_weight: float = 0.003
    yaw_velocity_weight: float = 0.0
    yaw_displacement_weight: float = 10.0
    yaw_displacement_integral_weight: float = 1.0
    yaw_error_weight: float = 1.0
    yaw_shaping_omega: float = 300.0
    yaw_reference_gain: float = 1.0
    tilt_rate_limit: float = TILT_RATE_THRESHOLD
    tilt_acceleration_limit: float = 1.0
    tilt_tracking_omega: float = 20.0
    strategy: str = "baseline"
    miscue_freedoms: str = "all"
    miscue_position_gain: float = 0.81
    miscue_velocity_gain: float = 1.8
    miscue_release_omega: float = 8.0
    bumpless: bool = True
    bumpless_lambda: float = 1.0
    bumpless_beta: float = 1e-5
    bumpless_band_low_omega: float = 1.0
    bumpless_band_high_omega: float = 30.0
    tilt_perceived_rate_bound: bool = False

    def __post_init__(self) -> None:
        if self.strategy not in STRATEGIES:
            raise ValueError(f"strategy: got {self.strategy!r}, expected one of {STRATEGIES}")
        self.miscue_freedom_names()  # raises on a bad miscue_freedoms
        for name in _BOOL_FIELDS:
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name}: got {getattr(self, name)!r}, expected True or False")
        for f in fields(self):
            name = f.name
            if name in ("strategy", "miscue_freedoms") or name in _BOOL_FIELDS:
                continue
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ValueError(f"{name}: got {value!r}, expected a real number")
            v = float(value)
            if name == "tilt_rate_limit":
                ok, expected = math.isfinite(v) and v > 0.0, "a finite rate > 0 rad/s"
            elif name in ("tilt_acceleration_limit", "tilt_tracking_omega"):
                ok, expected = v > 0.0 and not math.isnan(v), "a value > 0 (inf allowed)"
            elif name.startswith(("miscue_", "bumpless_")):
                ok, expected = math.isfinite(v) and v > 0.0, "a finite value > 0"
            elif name.endswith("_acceleration_weight"):
                ok, expected = math.isfinite(v) and v > 0.0, "a finite weight > 0"
            elif name.endswith("_shaping_omega"):
                ok, expected = math.isfinite(v) and v >= 0.0, "a finite frequency >= 0 rad/s"
            elif name.endswith("_reference_gain"):
                ok, expected = math.isfinite(v) and v >= 0.0, "a finite scale >= 0"
            else:
                ok, expected = math.isfinite(v) and v >= 0.0, "a finite weight >= 0"
            if not ok:
                raise ValueError(f"{name}: got {value!r}, expected {expected}")
        for axis in (*_TRANSLATIONAL_AXES, "yaw"):
            r3 = getattr(self, f"{axis}_displacement_weight")
            r5 = getattr(self, f"{axis}_displacement_integral_weight")
            if not r3 + r5 > 0.0:
                raise ValueError(
                    f"{axis}_displacement_weight, {axis}_displacement_integral_weight: got "
                    f"{r3!r}, {r5!r}, expected at least one > 0 (else the platform position "
                    "is not penalised and the closed loop has a pole at 0)"
                )
            coupled = (axis == "surge" and self.pitch_tilt) or (axis == "sway" and self.roll_tilt)
            switches = self.strategy == "switched" and axis in self.miscue_freedom_names()
            if switches and not r5 > 0.0 and not coupled:
                raise ValueError(
                    f"{axis}_displacement_integral_weight: got {r5!r}, expected > 0 for the "
                    "switched strategy with the tilt held (the bumpless return to the LQG "
                    "filter sets its displacement-integral state)"
                )
        if self.bumpless_band_high_omega <= self.bumpless_band_low_omega:
            raise ValueError(
                f"bumpless_band_high_omega: got {self.bumpless_band_high_omega!r}, expected "
                f"> bumpless_band_low_omega ({self.bumpless_band_low_omega!r})"
            )

    def miscue_freedom_names(self) -> tuple[str, ...]:
        """The freedoms named by ``miscue_freedoms`` (pose order; "all" gives surge, sway,
        heave, yaw)."""
        value = self.miscue_freedoms
        if not isinstance(value, str):
            raise ValueError(f"miscue_freedoms: got {value!r}, expected a string")
        if value.strip() == "all":
            return _MISCUE_FREEDOMS
        names = [n.strip() for n in value.split(",")]
        if (
            not names
            or any(n not in _MISCUE_FREEDOMS for n in names)
            or len(set(names)) != len(names)
        ):
            raise ValueError(
                f"miscue_freedoms: got {value!r}, expected 'all' or distinct names of "
                f"{list(_MISCUE_FREEDOMS)} separated by commas (a tilt stays on the LQG filter)"
            )
        return tuple(f for f in _MISCUE_FREEDOMS if f in names)

    def free_freedoms(self) -> tuple[str, ...]:
        """The pose freedoms the filter moves (pose order): surge, sway, heave and yaw,
        and pitch / roll if ``pitch_tilt`` / ``roll_tilt``."""
        held = {"pitch": not self.pitch_tilt, "roll": not self.roll_tilt}
        return tuple(f for f in FREEDOMS if not held.get(f, False))

    def freedom_weights(self, axis: str) -> tuple[float, float, float, float]:
        """``(R1, R2, R3, R5)`` of one freedom (the pose acceleration, rate, pose and pose
        integral weights)."""
        if axis not in FREEDOMS:
            raise ValueError(f"axis: got {axis!r}, expected one of {FREEDOMS}")
        r1, r2, r3, _r4, r5 = (float(getattr(self, f"{axis}_{w}")) for w in _WEIGHTS)
        return (r1, r2, r3, r5)

    def channel_weights(self, channel: str) -> tuple[float, float]:
        """``(R4, shaping_omega)`` of one perceived channel (``f_x`` ... ``omega_z``): the
        error weight and the shaping filter of the axis of the same index."""
        axis = _CHANNEL_AXIS[channel]
        return (
            float(getattr(self, f"{axis}_error_weight")),
            float(getattr(self, f"{axis}_shaping_omega")),
        )

    def axis_weights(self, axis: str) -> tuple[float, float, float, float, float, float]:
        """``(R1, R2, R3, R4, R5, shaping_omega)`` of one axis (its freedom and its own
        channel)."""
        if axis not in FREEDOMS:
            raise ValueError(f"axis: got {axis!r}, expected one of {FREEDOMS}")
        values = [float(getattr(self, f"{axis}_{w}")) for w in _WEIGHTS]
        return (*values, float(getattr(self, f"{axis}_shaping_omega")))  # type: ignore[return-value]


@dataclass(frozen=True)
class LQGDesign:
    """Result of :func:`lqg_design` for one axis (all continuous time).

    Attributes
    ----------
    A, B : numpy.ndarray
        Augmented design model ``x' = A x + B u + G w``, state
        ``[x_w, x_oc (n_o), x_os (n_o), v, s, sigma]`` (no ``sigma`` if ``R5 = 0``), shapes
        (n, n) and (n, 1).
    G : numpy.ndarray
        Noise input matrix, shape (n, 1).
    Q : numpy.ndarray
        State weight, shape (n, n); the control weight is ``R1``.
    R1 : float
        Control (acceleration) weight [-].
    n_otolith : int
        Number of otolith states ``n_o``.
    P_cc, P_ce : numpy.ndarray
        Controlled and coupling blocks of the Riccati solution.
    K : numpy.ndarray
        Optimal gain ``u = -K x``, shape (1, n).
    closed_loop_poles : numpy.ndarray
        Eigenvalues of ``A_c - B_c K_c`` (the filter's poles are these and the otolith's).
    filter : control.StateSpace
        ``F``: input car specific force [m/s^2], outputs ``[displacement [m], velocity
        [m/s], acceleration [m/s^2]]``.
    """

    A: FloatArray
    B: FloatArray
    G: FloatArray
    Q: FloatArray
    R1: float
    n_otolith: int
    P_cc: FloatArray
    P_ce: FloatArray
    K: FloatArray
    closed_loop_poles: NDArray[np.complex128]
    filter: control.StateSpace


def lqg_design(
    acceleration_weight: float,
    velocity_weight: float,
    displacement_weight: float,
    error_weight: float,
    displacement_integral_weight: float,
    shaping_omega: float,
    otolith: OtolithParameters = REID_NAHON_1985.otolith_x,
) -> LQGDesign:
    """LQ optimal cueing filter of one translational axis (Salisbury & Limebeer eq. (1)).

    Parameters
    ----------
    acceleration_weight, velocity_weight, displacement_weight, error_weight : float
        R1 [-] (> 0), R2 [1/s^2], R3 [1/s^4], R4 [-] (>= 0).
    displacement_integral_weight : float
        R5 [1/s^6], >= 0; R3 + R5 > 0.
    shaping_omega : float
        Break frequency of the shaping filter of the car specific force [rad/s], >= 0.
    otolith : OtolithParameters
        Otolith model of both drivers.

    Returns
    -------
    LQGDesign
        Design model, Riccati solution blocks, gain, closed-loop poles and the filter.

    Raises
    ------
    ValueError
        If the weights do not give a stabilising solution.
    """
    R1, R2, R3, R4, R5 = (
        float(acceleration_weight),
        float(velocity_weight),
        float(displacement_weight),
        float(error_weight),
        float(displacement_integral_weight),
    )
    wn = float(shaping_omega)
    if not (R1 > 0.0 and min(R2, R3, R4, R5, wn) >= 0.0 and R3 + R5 > 0.0):
        raise ValueError(
            f"weights: got R1..R5 = {R1!r}, {R2!r}, {R3!r}, {R4!r}, {R5!r}, shaping_omega "
            f"{wn!r}, expected R1 > 0, all others >= 0 and R3 + R5 > 0"
        )
    oto = otolith_ss(otolith)
    Ao, Bo, Co = (np.asarray(m, dtype=float) for m in (oto.A, oto.B, oto.C))
    no = Ao.shape[0]
    # controlled part x_c = [x_os, v, s, sigma]; sigma only if R5 > 0 (unweighted it would
    # be an undetectable pole at 0 and the Riccati equation would have no stabilising solution)
    nc = no + 3 if R5 > 0.0 else no + 2
    iv, i_s, i_sig = no, no + 1, no + 2
    Ac = np.zeros((nc, nc))
    Ac[:no, :no] = Ao
    Ac[i_s, iv] = 1.0
    if R5 > 0.0:
        Ac[i_sig, i_s] = 1.0
    Bc = np.zeros((nc, 1))
    Bc[:no] = Bo
    Bc[iv, 0] = 1.0
    # exogenous part x_e = [x_w, x_oc]
    ne = 1 + no
    Ae = np.zeros((ne, ne))
    Ae[0, 0] = -wn
    Ae[1:, 0:1] = Bo
    Ae[1:, 1:] = Ao
    Cs = np.zeros((1, nc))
    Cs[0, :no] = Co[0]
    Cx = np.zeros((1, ne))
    Cx[0, 1:] = Co[0]
    Qcc = R4 * (Cs.T @ Cs)
    Qcc[iv, iv] += R2
    Qcc[i_s, i_s] += R3
    if R5 > 0.0:
        Qcc[i_sig, i_sig] += R5
    Qce = -R4 * (Cs.T @ Cx)
    Qee = R4 * (Cx.T @ Cx)

    try:
        P_cc, _, _ = control.care(Ac, Bc, Qcc, np.array([[R1]]))
    except (ValueError, np.linalg.LinAlgError, ArithmeticError) as exc:
        raise ValueError(
            f"weights: got R1..R5 = {R1!r}, {R2!r}, {R3!r}, {R4!r}, {R5!r}, expected weights "
            f"for which the Riccati equation is solvable ({exc})"
        ) from exc
    P_cc = np.asarray(P_cc, dtype=float)
    Kc = (Bc.T @ P_cc) / R1
    Acl = Ac - Bc @ Kc
    poles = np.linalg.eigvals(Acl)
    if not np.all(poles.real < 0.0):
        raise ValueError(f"weights: got closed-loop poles {poles}, expected a stable design")
    P_ce = np.asarray(scipy.linalg.solve_sylvester(Acl.T, Ae, -Qce), dtype=float)
    Ke = (Bc.T @ P_ce) / R1

    n = ne + nc
    A = block_diag(Ae, Ac)
    B = np.vstack([np.zeros((ne, 1)), Bc])
    G = np.zeros((n, 1))
    G[0, 0] = 1.0
    Q = np.block([[Qee, Qce.T], [Qce, Qcc]])
    K = np.hstack([Ke, Kc])

    # filter: input f = x_w, states [x_oc, x_c]
    nf = no + nc
    Af = np.zeros((nf, nf))
    Af[:no, :no] = Ao
    Af[no:, :no] = -Bc @ Ke[:, 1:]
    Af[no:, no:] = Acl
    Bf = np.zeros((nf, 1))
    Bf[:no] = Bo
    Bf[no:] = -Bc * Ke[0, 0]
    Cf = np.zeros((3, nf))
    Df = np.zeros((3, 1))
    Cf[0, no + i_s] = 1.0
    Cf[1, no + iv] = 1.0
    Cf[2, :no] = -Ke[0, 1:]
    Cf[2, no:] = -Kc[0]
    Df[2, 0] = -Ke[0, 0]
    filt = control.ss(Af, Bf, Cf, Df)
    return LQGDesign(A, B, G, Q, R1, no, P_cc, P_ce, K, poles, filt)


_DEFAULTS = LQGParameters()

#: A six-freedom tuning for F1 laps (both tilts free, the rate limiter at the 3 deg/s
#: threshold, also on the rate the canals perceive), tuned on segments of the built-in lap
#: (:func:`cueing.lap.lap_motion`, t = 33-39, 41-46 and 56-63 s) against
#: :func:`cueing.hexapod.default_hexapod`, then on the lap segments of
#: :data:`cueing.compare.LAP_SEGMENTS` through the FMU chain (docs/lqg-six-dof.md, "Lap
#: tuning, before and after"): the sway's random-walk-like input model
#: (``sway_shaping_omega`` 0.3 rad/s) gives the roll tilt a positive steady share (module
#: notes, "Six freedoms"); ``R5 = 0`` avoids the wrong-way excursion that the integral term
#: forces for a persistent input; the sway reference gain 0.9 and ``R3 = 300`` keep the
#: legs below their limits (0.80 on the 3.9 g sweeper); the tilt-rate weight 2000 lets the
#: tilt run at the limiter through a corner (4000 left it at 2.1 deg/s in the 1.9 g
#: chicane, the classical washout's lateral RMS lower). Surge keeps the paper's braking
#: weights except ``R3 = 300`` (the paper's 100): the 2024 car's 5-6 g braking took the
#: surge to the stroke end (-0.26 m at Monza, leg utilisation 1.37), where the Cueing FMU's
#: safety layer held the whole pose, and the roll cue with it, for up to 1.3 s. The same
#: random-walk model there starts the braking cue the wrong way (correlation -0.76 on the
#: braking at 41-46 s), and with the paper's broadband model (300 rad/s) the steady pitch
#: share is negative (-0.12: a sustained braking would eventually be tilted against; the
#: braking zones of a lap end long before). Use it as ``LQGParameters(**LAP_TUNING)`` or
#: as the scenario keys ``lqg.<name>``. The defaults of :class:`LQGParameters` stay the
#: paper's braking tuning with the tilt held.
#: For ``strategy = "switched"`` with the track's braking-zone schedule
#: (:func:`cueing.lap.braking_switch_distances`) only the surge switches
#: (``miscue_freedoms``): the schedule marks the surge's miscue; switching sway and yaw
#: with it held them through the trail-braking corner entries (yaw correlation 0.19 ->
#: 0.01 on the lap's first 26 s, benchmarks/lqg_switched_lap.py). The miscue controller is
#: critically damped at 1.5 rad/s (K1 = 2.25, K2 = 3.0): the default 0.9 rad/s took the
#: platform 0.31 m back on the 5.7 g braking at 40 s, past the 0.24 m stroke.
LAP_TUNING: dict[str, float | bool | str] = {
    "pitch_tilt": True,
    "roll_tilt": True,
    "sway_shaping_omega": 0.3,
    "sway_acceleration_weight": 0.1,
    "sway_displacement_weight": 300.0,
    "sway_displacement_integral_weight": 0.0,
    "sway_reference_gain": 0.9,
    "surge_displacement_weight": 300.0,
    "pitch_velocity_weight": 4000.0,
    "pitch_displacement_weight": 100.0,
    "roll_velocity_weight": 2000.0,
    "roll_displacement_weight": 100.0,
    "tilt_perceived_rate_bound": True,
    "miscue_freedoms": "surge",
    "miscue_position_gain": 2.25,
    "miscue_velocity_gain": 3.0,
}


def precompute_bumpless_designs(params: LQGParameters | None = None) -> list[BumplessDesign]:
    """The H-infinity designs ``Gm`` of the switched strategy for ``params`` (defaults if
    omitted), one per distinct freedom design: what ``build_fmu.py`` stores in the Cueing
    FMU (:func:`cueing.algorithms.bumpless.write_cache`). Runs ``hinfsyn`` (slycot): call it
    from a normal Python process, never inside an FMU.
    """
    p = dataclasses.replace(params or _DEFAULTS, strategy="switched", bumpless=True)
    algo = LQGCueing(0.001, p)
    designs = {
        algo.bumpless_design(a).key: algo.bumpless_design(a)
        for a in algo.switched_freedoms
        if len(algo.design(a).freedoms) == 1  # a coupled block has no Gm (module notes)
    }
    return list(designs.values())


def _canal_memory_model(
    canal: CanalParameters, dt: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """ZOH model ``(A, B, C)`` of the canal's adapted memory ``m`` of a rate ``r``: the
    canal of :class:`cueing.vestibular.CanalParameters` is ``LP_S(r - m)`` with
    ``LP_S = 1 / (tau_S s + 1)`` and ``m = ((tau_L + tau_a) s + 1) / ((tau_L s + 1)
    (tau_a s + 1)) r`` (``1 - m / r`` is the canal's ``tau_L tau_a s^2 / ((tau_L s + 1)
    (tau_a s + 1))``). ``LP_S`` is a unit-gain low pass with a positive impulse response,
    so ``|r - m| <= L`` at every instant gives a perceived rate of at most ``L``."""
    tl, ta = canal.tau_long, canal.tau_adapt
    # controllable canonical form of (b1 s + 1) / (a2 s^2 + a1 s + 1), states (m, m')
    a2, a1, b1 = tl * ta, tl + ta, tl + ta
    Ac = np.array([[0.0, 1.0], [-1.0 / a2, -a1 / a2]])
    Bc = np.array([[0.0], [1.0 / a2]])
    C = np.array([1.0, b1])
    Ad, Bd = _zoh(Ac, Bc, dt)
    return Ad, Bd, C


def _zoh(A: FloatArray, B: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
    """Exact zero-order-hold discretisation of ``x' = A x + B u``."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A * dt
    M[:n, n:] = B * dt
    E = scipy.linalg.expm(M)
    return E[:n, :n], E[:n, n:]


class LQGCueing(CueingAlgorithm):
    """LQG optimal cueing (Sivan et al. 1982; Reid & Nahon 1985) in six freedoms.

    Four coupled designs (:func:`cueing.algorithms.lqg_coupled.coupled_lqg_design`):
    surge-pitch against ``f_x`` and ``omega_y``, sway-roll against ``f_y`` and ``omega_x``,
    heave against ``f_z`` and yaw against ``omega_z``; a tilt freedom (pitch, roll) is part
    of its design if ``pitch_tilt`` / ``roll_tilt``, else held at ``initial_pose`` (the
    paper's per-axis design). See the module docstring for the washout, the switched
    strategy and the discretisation.

    Parameters
    ----------
    dt : float
        Sample time [s].
    params : LQGParameters, optional
        Weights; the documented defaults if omitted. Parameters are frozen: to change them,
        construct a new object (the filters are designed in the constructor).
    initial_pose : array_like of shape (6,), optional
        Pose ``[surge, sway, heave, roll, pitch, yaw]`` [m, rad] about which the demand is
        generated and to which it washes out (prepositioning); zeros if omitted.
    vestibular : VestibularParameters, optional
        Vestibular models of both drivers, default :data:`cueing.vestibular.REID_NAHON_1985`.

    Attributes
    ----------
    params : LQGParameters
        The parameters in use.
    initial_pose : numpy.ndarray of shape (6,)
        The neutral pose [m, rad].
    freedoms : tuple of str
        The freedoms the filter moves; the others stay at ``initial_pose``.

    Notes
    -----
    Inputs per channel: ``f_x``, ``f_y``, ``f_z - g`` [m/s^2] and ``omega`` [rad/s], each
    times its reference gain. All state is one plain numpy array, so ``copy.deepcopy`` of
    an instance is a complete snapshot. A car at rest gives exactly ``initial_pose`` with
    zero rates and accelerations for all time.
    """

    name = "lqg"

    def __init__(
        self,
        dt: float,
        params: LQGParameters | None = None,
        initial_pose: ArrayLike | None = None,
        vestibular: VestibularParameters = REID_NAHON_1985,
    ) -> None:
        super().__init__(dt)
        if params is None:
            params = LQGParameters()
        if not isinstance(params, LQGParameters):
            raise ValueError(f"params: got {type(params).__name__}, expected LQGParameters")
        if not isinstance(vestibular, VestibularParameters):
            raise ValueError(
                f"vestibular: got {type(vestibular).__name__}, expected VestibularParameters"
            )
        self.params = params
        self.vestibular = vestibular
        self.initial_pose = initial_pose_array(initial_pose)
        self.freedoms: tuple[str, ...] = params.free_freedoms()
        #: one coupled design per block of free freedoms
        self._blocks: list[CoupledLQGDesign] = []
        for block in _BLOCKS:
            free = tuple(f for f in block if f in self.freedoms)
            d = _block_design(free, params, vestibular)
            self._blocks.append(d)
        self._block_of = {f: d for d in self._blocks for f in d.freedoms}
        fastest = max(
            float(np.max(np.abs(np.linalg.eigvals(np.asarray(d.filter.A))))) for d in self._blocks
        )
        nyquist = math.pi / self.dt
        if fastest >= nyquist:
            raise ValueError(
                f"dt: got {self.dt!r} s (Nyquist {nyquist:.4g} rad/s), expected a sample time "
                f"whose Nyquist frequency exceeds the fastest filter pole {fastest:.4g} rad/s"
            )
        self._build_matrices()
        #: free tilt freedoms: (index into the limiter's state, pose index)
        self._tilts = [(i, FREEDOMS.index(f)) for i, f in enumerate(("roll", "pitch"))
                       if f in self.freedoms]  # fmt: skip
        #: the canals' adapted memory of the applied tilt rate (roll, pitch), discretised
        #: by ZOH: (A, B, C) per tilt, for ``tilt_perceived_rate_bound``
        self._canal_memory = [
            _canal_memory_model(c, self.dt)
            for c in (vestibular.canal_roll, vestibular.canal_pitch)
        ]
        self._switched = params.strategy == "switched"
        self.phases = (Phase.ONSET, Phase.MISCUE) if self._switched else (Phase.ONSET,)
        self._bumpless: dict[str, BumplessDesign] = {}
        if self._switched:
            self._build_switched()
        self.reset()

    # ------------------------------------------------------------------ construction
    def _build_matrices(self) -> None:
        """ZOH-discretise each block filter and assemble one block-diagonal numpy system.

        Inputs the six channels ``[f_x, f_y, f_z - g, omega_x, omega_y, omega_z]`` (times
        the reference gains); outputs (rows) per pose freedom ``[s, v, a]`` (zero rows for a
        held freedom).
        """
        n = sum(d.filter.nstates for d in self._blocks)
        A = np.zeros((n, n))
        B = np.zeros((n, 6))
        C = np.zeros((18, n))
        D = np.zeros((18, 6))
        self._block_states: list[slice] = []
        start = 0
        for d in self._blocks:
            sysd = control.c2d(d.filter, self.dt, method="zoh")
            nk = d.filter.nstates
            sl = slice(start, start + nk)
            cols = [CHANNELS.index(c) for c in d.channels]
            rows = [3 * FREEDOMS.index(f) + j for f in d.freedoms for j in range(3)]
            A[sl, sl] = np.asarray(sysd.A, dtype=float)
            B[sl, cols] = np.asarray(sysd.B, dtype=float)
            C[np.ix_(rows, range(sl.start, sl.stop))] = np.asarray(sysd.C, dtype=float)
            D[np.ix_(rows, cols)] = np.asarray(sysd.D, dtype=float)
            self._block_states.append(sl)
            start += nk
        self._A: FloatArray = np.ascontiguousarray(A)
        self._B: FloatArray = np.ascontiguousarray(B)
        self._C: FloatArray = np.ascontiguousarray(C)
        self._D: FloatArray = np.ascontiguousarray(D)
        # per sample: [z'; y] = M [z; u], one compiled product (cueing.kernels.ss_step)
        self._M: FloatArray = np.ascontiguousarray(np.block([[A, B], [C, D]]))
        p = self.params
        self._reference_gain: FloatArray = np.array(
            [getattr(p, f"{_CHANNEL_AXIS[c]}_reference_gain") for c in CHANNELS], dtype=float
        )

    def _check_axis(self, axis: str) -> CoupledLQGDesign:
        if axis not in self._block_of:
            raise ValueError(
                f"axis: got {axis!r}, expected one of {self.freedoms} (the free freedoms; "
                "a held tilt freedom has no filter, see pitch_tilt / roll_tilt)"
            )
        return self._block_of[axis]

    def design(self, axis: str) -> CoupledLQGDesign:
        """The continuous coupled design that moves freedom ``axis`` (gains, Riccati)."""
        return self._check_axis(axis)

    def filter_ss(self, axis: str, outputs: str = "acceleration") -> control.StateSpace:
        """The continuous LQG filter of one freedom, from its own channel.

        Parameters
        ----------
        axis : {"surge", "sway", "heave", "yaw"} or a free tilt freedom
            The freedom; its own channel is the one of the same index (``f_x`` for surge,
            ``omega_y`` for pitch, ...).
        outputs : {"acceleration", "all"}
            ``"acceleration"``: SISO ``F(s)`` from the channel's car stimulus [m/s^2, rad/s]
            to the freedom's acceleration demand [m/s^2, rad/s^2]; ``"all"``: outputs
            ``[displacement, velocity, acceleration]``.

        Returns
        -------
        control.StateSpace
            Continuous-time system (a fresh copy; the states are the whole block's).
        """
        d = self._check_axis(axis)
        i = d.freedoms.index(axis)
        j = d.channels.index(CHANNELS[FREEDOMS.index(axis)])
        filt = d.filter
        A, B, C, D = (np.array(m, dtype=float) for m in (filt.A, filt.B, filt.C, filt.D))
        rows = slice(3 * i, 3 * i + 3)
        if outputs == "acceleration":
            ra = slice(3 * i + 2, 3 * i + 3)
            return control.ss(A, B[:, j : j + 1], C[ra], D[ra, j : j + 1])
        if outputs == "all":
            return control.ss(A, B[:, j : j + 1], C[rows], D[rows, j : j + 1])
        raise ValueError(f"outputs: got {outputs!r}, expected 'acceleration' or 'all'")

    def discrete_system(self, axis: str) -> control.StateSpace:
        """The discrete system one freedom is stepped with (from its own channel, outputs
        ``[s, v, a]``), for tests."""
        d = self._check_axis(axis)
        sl = self._block_states[self._blocks.index(d)]
        c = CHANNELS.index(CHANNELS[FREEDOMS.index(axis)])
        k = FREEDOMS.index(axis)
        rows = slice(3 * k, 3 * k + 3)
        return control.ss(
            self._A[sl, sl], self._B[sl, c : c + 1], self._C[rows, sl], self._D[rows, c : c + 1],
            self.dt,
        )  # fmt: skip

    # ------------------------------------------------------------------ switched strategy
    @property
    def switched_freedoms(self) -> tuple[str, ...]:
        """The freedoms that switch to the miscue controller in ``Phase.MISCUE``: every free
        freedom but a free tilt (which stays on the optimal filter and its rate limiter in
        both phases; module notes, "Switched strategy with a free tilt")."""
        names = self.params.miscue_freedom_names()
        return tuple(f for f in self.freedoms if f in names)

    def bumpless_design(self, axis: str) -> BumplessDesign:
        """The H-infinity bumpless-transfer filter ``Gm`` of one freedom (switched strategy,
        one-freedom design)."""
        d = self._check_axis(axis)
        if not self._switched:
            raise ValueError(
                f"strategy: got {self.params.strategy!r}, expected 'switched' (the baseline "
                "strategy has no bumpless-transfer filter)"
            )
        if len(d.freedoms) > 1:
            raise ValueError(
                f"axis: got {axis!r}, which is in the coupled design {d.freedoms}: its "
                "bumpless transfer is the conditioned filter and a released bias, no Gm "
                "(module notes, 'Switched strategy with a free tilt')"
            )
        return self._bumpless[axis]

    def _build_switched(self) -> None:
        """Bumpless designs and the two discrete systems of the switched strategy.

        One unit per block, in block order. A one-freedom block: state ``X = [z_F (n_F),
        x_G (n_G), m (4)]``, the LQG filter, the H-infinity filter ``Gm`` and the miscue
        controller ``m = [s, v, b, b']`` (platform displacement from ``initial_pose`` and
        velocity, bumpless bias and its rate). A coupled block (free tilt): state ``X = [z
        (n_F), b, b']``, the block's one filter state and the bias of its translational
        freedom (module notes). Outputs per freedom of a unit ``[s, v, a]`` of the demand
        and ``[s_F, v_F, a_F]`` of the LQG filter. Each phase is one LTI system with the car
        input held over a sample, discretised exactly (zero-order hold).
        """
        units: list[tuple[int, list[int], tuple[str, ...], dict[str, tuple[FloatArray, ...]]]]
        units = []
        #: per one-freedom unit: (start, n_F, n_G, v index, s index, sigma index, channel,
        #: output group)
        self._axis_slices: list[tuple[int, int, int, int, int, int, int, int]] = []
        #: per coupled unit: (start, n_F, input columns, A_F, B_F, b_u, c_a, d_a, c_M)
        self._coupled: list[tuple[int, int, list[int], FloatArray, FloatArray, FloatArray,
                                  FloatArray, FloatArray, FloatArray]] = []  # fmt: skip
        #: ("single" | "coupled", index into _axis_slices / _coupled), in block order
        self._units: list[tuple[str, int]] = []
        self._sw_freedoms = self.switched_freedoms
        self._cont: list[tuple[FloatArray, FloatArray, FloatArray, float]] = []
        self._bumpless_cg: list[FloatArray] = []
        start, group = 0, 0
        for d in self._blocks:
            switching = [f for f in d.freedoms if f in self._sw_freedoms]
            if len(d.freedoms) == 1 and switching:
                n, cols, mats = self._single_unit(d.freedoms[0], start, group)
                self._units.append(("single", len(self._axis_slices) - 1))
            else:
                n, cols, mats = self._coupled_unit(d, start)
                if switching:
                    self._units.append(("coupled", len(self._coupled) - 1))
            units.append((n, cols, d.freedoms, mats))
            start += n
            group += len(d.freedoms)
        sw: dict[str, tuple[FloatArray, ...]] = {}
        for key in ("on", "mi"):
            A = block_diag(*[u[3][key][0] for u in units])
            C = block_diag(*[u[3][key][2] for u in units])
            B = np.zeros((A.shape[0], 6))
            D = np.zeros((C.shape[0], 6))
            st, row = 0, 0
            for n, cols, free, mats in units:
                _a, b, _c, dd = mats[key]
                B[st : st + n, cols] = b
                D[row : row + 6 * len(free), cols] = dd
                st += n
                row += 6 * len(free)
            sw[key] = tuple(np.ascontiguousarray(m) for m in (A, B, C, D))
        self._sw = sw
        self._sw_rows = [3 * FREEDOMS.index(f) for u in units for f in u[2]]

    def _single_unit(
        self, axis: str, start: int, group: int
    ) -> tuple[int, list[int], dict[str, tuple[FloatArray, ...]]]:
        """The switched unit of a one-freedom block: both phases' discrete matrices."""
        p = self.params
        k1, k2, wr = p.miscue_position_gain, p.miscue_velocity_gain, p.miscue_release_omega
        use_gm = p.bumpless
        names = "bumpless_lambda, bumpless_beta, bumpless_band_low_omega, bumpless_band_high_omega"
        mats: dict[str, tuple[FloatArray, ...]] = {}
        d = self._block_of[axis]
        F = self.filter_ss(axis, outputs="all")
        AF, BF, CF, DF = (np.asarray(m, dtype=float) for m in (F.A, F.B, F.C, F.D))
        if use_gm:
            w = self.params.axis_weights(axis)
            oto = self.vestibular.channel(FREEDOMS.index(axis))
            oto_values = tuple(float(v) for v in astuple(oto))
            # name the inputs of the design that differ from the defaults (inside the
            # FMU only the defaults' designs are available)
            inputs = [f"{axis}_{n}" for n in (*_WEIGHTS, "shaping_omega")]
            inputs += [n.strip() for n in names.split(",")]
            changed = [n for n in inputs if getattr(p, n) != getattr(_DEFAULTS, n)]
            names_axis = ", ".join(changed) if changed else ", ".join(inputs)
            gm = design_bumpless(
                self.filter_ss(axis), p.bumpless_lambda, p.bumpless_beta,
                p.bumpless_band_low_omega, p.bumpless_band_high_omega,
                key_inputs=_bumpless_key(axis, w, oto_values), parameter_names=names_axis,
            )  # fmt: skip
            self._bumpless[axis] = gm
            AG, BG, CG, DG = gm.A, gm.B, gm.C, gm.D
        else:
            AG, BG, CG, DG = (
                np.zeros((0, 0)),
                np.zeros((0, 1)),
                np.zeros((1, 0)),
                np.zeros((1, 1)),
            )
        nF, nG = AF.shape[0], AG.shape[0]
        n = nF + nG + 4
        iF, iG, iM = slice(0, nF), slice(nF, nF + nG), slice(nF + nG, n)
        ca, da = CF[2:3], float(DF[2, 0])
        # miscue controller: s' = v, v' = a_M = -k1 s - k2 v + b, b'' = -2 wr b' - wr^2 b
        AM = np.array(
            [[0.0, 1.0, 0.0, 0.0], [-k1, -k2, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0],
             [0.0, 0.0, -wr * wr, -2.0 * wr]]
        )  # fmt: skip
        cM = AM[1:2]  # a_M = cM m
        # onset: F active, a_sim = a_F, Gm input 0, u = CG x_G; m frozen
        A = np.zeros((n, n))
        B = np.zeros((n, 1))
        A[iF, iF] = AF
        A[iF, iG] = BF @ CG
        A[iG, iG] = AG
        B[iF] = BF
        C = np.zeros((6, n))
        D = np.zeros((6, 1))
        C[0:3, iF] = CF
        C[0:3, iG] = DF @ CG
        D[0:3] = DF
        C[3:6] = C[0:3]
        D[3:6] = D[0:3]
        mats["on"] = (*_zoh(A, B, self.dt), C, D)
        # miscue: M active; y = a_F - a_M, u = CG x_G + DG y, a_F = ca z + da (f + u)
        g = 1.0 / (1.0 - float(DG[0, 0]) * da)
        # u = g (CG x_G + DG ca z + DG da f - DG cM m)
        Ux = np.zeros((1, n))
        Ux[:, iG] = g * CG
        Ux[:, iF] = g * float(DG[0, 0]) * ca
        Ux[:, iM] = -g * float(DG[0, 0]) * cM
        Uf = g * float(DG[0, 0]) * da
        # y = ca z + da (f + u) - cM m
        Yx = da * Ux
        Yx[:, iF] += ca
        Yx[:, iM] -= cM
        Yf = da * (1.0 + Uf)
        A = np.zeros((n, n))
        B = np.zeros((n, 1))
        A[iF] = BF @ Ux
        A[iF, iF] += AF
        B[iF] = BF * (1.0 + Uf)
        A[iG] = BG @ Yx
        A[iG, iG] += AG
        B[iG] = BG * Yf
        A[iM, iM] = AM
        C = np.zeros((6, n))
        D = np.zeros((6, 1))
        C[0, iM.start] = 1.0
        C[1, iM.start + 1] = 1.0
        C[2, iM] = cM[0]
        C[3:6, iF] = CF
        C[3:6] += DF @ Ux
        D[3:6] = DF * (1.0 + Uf)
        mats["mi"] = (*_zoh(A, B, self.dt), C, D)
        nv = d.n_vestibular
        i = d.freedoms.index(axis)
        iv, i_s, i_sig = (nv + k if k >= 0 else -1 for k in d.platform_slices[i])
        channel = CHANNELS.index(CHANNELS[FREEDOMS.index(axis)])
        self._axis_slices.append((start, nF, nG, iv, i_s, i_sig, channel, group))
        self._cont.append((AF, BF, CF[2], float(DF[2, 0])))
        self._bumpless_cg.append(self._bumpless[axis].C[0] if use_gm else np.zeros(0))
        return n, [channel], mats

    def _coupled_unit(
        self, d: CoupledLQGDesign, start: int
    ) -> tuple[int, list[int], dict[str, tuple[FloatArray, ...]]]:
        """The switched unit of a coupled block (a free tilt): one filter state ``z`` for
        the block, conditioned on the applied acceleration of its translational freedom,
        and that freedom's bumpless bias ``[b, b']`` (module notes)."""
        p = self.params
        k1, k2, wr = p.miscue_position_gain, p.miscue_velocity_gain, p.miscue_release_omega
        sw = [f for f in d.freedoms if f in self._sw_freedoms]
        if len(sw) > 1:  # the blocks are (translation, tilt)
            raise ValueError(f"freedoms: got the coupled design {d.freedoms}, expected one "
                             "translational freedom and its tilt")  # fmt: skip
        filt = d.filter
        AF, BF, CF, DF = (np.asarray(m, dtype=float) for m in (filt.A, filt.B, filt.C, filt.D))
        nF, nch, m = AF.shape[0], len(d.channels), len(d.freedoms)
        if not sw:  # no freedom of the block switches: its LQG filter in both phases
            n = nF + 2
            A = np.zeros((n, n))
            B = np.zeros((n, nch))
            A[:nF, :nF], B[:nF] = AF, BF
            C = np.zeros((6 * m, n))
            D = np.zeros((6 * m, nch))
            for j in range(m):
                for r0 in (6 * j, 6 * j + 3):
                    C[r0 : r0 + 3, :nF] = CF[3 * j : 3 * j + 3]
                    D[r0 : r0 + 3] = DF[3 * j : 3 * j + 3]
            on = (*_zoh(A, B, self.dt), C, D)
            return n, [CHANNELS.index(c) for c in d.channels], {"on": on, "mi": on}
        i = d.freedoms.index(sw[0])
        # the block's control inputs in filter coordinates [x_vc, x_c] (design state minus
        # the shaping states): z' = A_F z + B_F d + B_u (a_applied - a_LQ)
        bu = np.asarray(d.B, dtype=float)[nch:, i]
        nv = d.n_vestibular
        iv, i_s = nv + d.platform_slices[i][0], nv + d.platform_slices[i][1]
        ca, da = CF[3 * i + 2].copy(), DF[3 * i + 2].copy()
        cM = np.zeros(nF)
        cM[i_s], cM[iv] = -k1, -k2
        n = nF + 2
        iz, ib = slice(0, nF), nF
        Ab = np.array([[0.0, 1.0], [-wr * wr, -2.0 * wr]])  # b'' = -2 wr b' - wr^2 b
        mats: dict[str, tuple[FloatArray, ...]] = {}
        for key, c_phase, d_phase in (("on", ca, da), ("mi", cM, np.zeros(nch))):
            # applied a_i = c_phase z + d_phase d + b
            A = np.zeros((n, n))
            B = np.zeros((n, nch))
            A[iz, iz] = AF + np.outer(bu, c_phase - ca)
            A[iz, ib] = bu
            A[ib:, ib:] = Ab
            B[iz] = BF + np.outer(bu, d_phase - da)
            C = np.zeros((6 * m, n))
            D = np.zeros((6 * m, nch))
            for j in range(m):
                rows, frows = slice(6 * j, 6 * j + 3), slice(6 * j + 3, 6 * j + 6)
                C[rows, iz], D[rows] = CF[3 * j : 3 * j + 3], DF[3 * j : 3 * j + 3]
                C[frows, iz], D[frows] = CF[3 * j : 3 * j + 3], DF[3 * j : 3 * j + 3]
                if j == i:  # the demand's acceleration is the applied one
                    C[6 * j + 2, iz], D[6 * j + 2] = c_phase, d_phase
                    C[6 * j + 2, ib] = 1.0
            mats[key] = (*_zoh(A, B, self.dt), C, D)
        cols = [CHANNELS.index(c) for c in d.channels]
        self._coupled.append((start, nF, cols, AF, BF, bu, ca, da, cM))
        return n, cols, mats

    def _enter_phase(self, phase: Phase) -> None:
        """Remember the switch; :meth:`step` does it with the next sample's input."""
        self._pending: Phase | None = phase

    def _transfer(self, phase: Phase, u: FloatArray) -> None:
        """Bumpless transfer of every switched freedom into ``phase`` at the current sample.

        ``u`` is the filter input of this sample (the six channels). Records the
        mismatches the compensation removed in :attr:`last_transfer` (one entry per switched
        freedom; for a coupled block ``da`` is the acceleration step the bias removes and
        ``ds``, ``dv``, ``dsigma`` are 0: its filter state is the platform's).
        """
        record: dict[str, list[float]] = {"ds": [], "dv": [], "da": [], "dsigma": []}
        for kind, k in self._units:
            if kind == "single":
                self._transfer_single(phase, u, k, record)
            else:
                self._transfer_coupled(phase, u, k, record)
        self.last_transfer: dict[str, FloatArray] = {key: np.array(v) for key, v in record.items()}

    def _transfer_coupled(
        self, phase: Phase, u: FloatArray, k: int, record: dict[str, list[float]]
    ) -> None:
        """Coupled block: keep the applied acceleration and its rate continuous through the
        bias, ``b+ = a - c_Q z - d_Q d``, ``b'+ = a' - c_Q z'`` (``Q`` the new phase); the
        filter state is not touched."""
        start, nF, cols, AF, BF, bu, ca, da, cM = self._coupled[k]
        X = self._x
        z = X[start : start + nF]
        d = u[cols]
        b, bdot = float(X[start + nF]), float(X[start + nF + 1])
        a_lq = float(ca @ z) + float(da @ d)
        a_mi = float(cM @ z)
        old_raw, new_raw = (a_mi, a_lq) if phase == Phase.ONSET else (a_lq, a_mi)
        c_old, c_new = (cM, ca) if phase == Phase.ONSET else (ca, cM)
        a = old_raw + b
        zdot = AF @ z + BF @ d + bu * (a - a_lq)
        if self.params.bumpless:
            X[start + nF] = a - new_raw
            X[start + nF + 1] = float(c_old @ zdot) + bdot - float(c_new @ zdot)
        else:
            X[start + nF] = X[start + nF + 1] = 0.0
        record["ds"].append(0.0)
        record["dv"].append(0.0)
        record["da"].append(new_raw - a)
        record["dsigma"].append(0.0)

    def _transfer_single(
        self, phase: Phase, u: FloatArray, k: int, record: dict[str, list[float]]
    ) -> None:
        """One-freedom block (module notes, "Switched strategy")."""
        p = self.params
        k1, k2 = p.miscue_position_gain, p.miscue_velocity_gain
        X = self._x
        start, nF, nG, iv, i_s, i_sig, channel, group = self._axis_slices[k]
        AF, BF, ca, da = self._cont[k]
        z = X[start : start + nF]
        xg = X[start + nF : start + nF + nG]
        m = X[start + nF + nG : start + nF + nG + 4]
        ug = float(self._bumpless_cg[k] @ xg) if nG else 0.0
        uin = u[channel] + ug
        a_f = float(ca @ z) + da * uin
        if phase == Phase.MISCUE:
            # the controller takes over the platform where it is
            s, v = float(z[i_s]), float(z[iv])
            pd = -k1 * s - k2 * v
            if p.bumpless:
                jerk = float(ca @ (AF @ z + BF[:, 0] * uin))
                b, bdot = a_f - pd, jerk + k1 * v + k2 * a_f
            else:
                b, bdot = 0.0, 0.0
            m[:] = (s, v, b, bdot)
            xg[:] = 0.0
            record["ds"].append(0.0)
            record["dv"].append(0.0)
            record["da"].append(pd + b - a_f)
            record["dsigma"].append(0.0)
        else:
            s_m, v_m = float(m[0]), float(m[1])
            a_m = -k1 * s_m - k2 * v_m + float(m[2])
            record["ds"].append(float(z[i_s]) - s_m)
            record["dv"].append(float(z[iv]) - v_m)
            record["da"].append(a_f - a_m)
            if p.bumpless:
                # continue the demand with its last increment
                a_m = 2.0 * self._a_hist[group, 1] - self._a_hist[group, 0]
                # the filter's platform model takes the platform's state; its
                # displacement-integral state absorbs the acceleration mismatch
                z[iv], z[i_s] = v_m, s_m
                a_f = float(ca @ z) + da * uin
                dsig = (a_m - a_f) / float(ca[i_sig])
                z[i_sig] += dsig
                record["dsigma"].append(dsig)
            else:
                record["dsigma"].append(0.0)

    def reset(self) -> None:
        """Return to the initial state: at ``initial_pose``, at rest, filters empty, ONSET."""
        self._z: FloatArray = np.zeros(self._A.shape[0])
        #: applied tilt (roll, pitch) from initial_pose [rad] and its rate [rad/s]
        self._tilt: FloatArray = np.zeros(2)
        self._tilt_rate: FloatArray = np.zeros(2)
        #: states of the canal memory models (roll, pitch)
        self._canal_state: FloatArray = np.zeros((2, 2))
        self._phase = Phase.ONSET
        self._pending = None
        self._ran_phase = Phase.ONSET
        if self._switched:
            self._x: FloatArray = np.zeros(self._sw["on"][0].shape[0])
            self.last_transfer = {}
            #: demand acceleration at k-2, k-1 per output group (freedom of a unit)
            self._a_hist: FloatArray = np.zeros((len(self._sw_rows), 2))
            #: LQG filter outputs ``[s, v, a]`` per pose freedom (rows) at the last sample.
            self.filter_output: FloatArray = np.zeros((6, 3))

    def _advance(
        self,
        specific_force: ArrayLike,
        angular_velocity: ArrayLike,
        pose: FloatArray,
        velocity: FloatArray,
        acceleration: FloatArray,
    ) -> None:
        """One sample: write the demand into the three given (6,) arrays, advance state."""
        f = np.asarray(specific_force, dtype=float)
        if f.shape != (3,):
            raise ValueError(f"specific_force: got shape {f.shape}, expected (3,)")
        w = np.asarray(angular_velocity, dtype=float)
        u = self._reference_gain * np.array([f[0], f[1], f[2] - STANDARD_GRAVITY, *w])
        if self._switched:
            if self._pending is not None:
                if self._pending != self._ran_phase:
                    self._transfer(self._pending, u)
                self._pending = None
            self._ran_phase = self._phase
            A, B, C, D = self._sw["mi" if self._phase == Phase.MISCUE else "on"]
            x = self._x
            yy = (C @ x + D @ u).reshape(-1, 6)
            self._x = A @ x + B @ u
            y = np.zeros(18)
            for k, row in enumerate(self._sw_rows):
                y[row : row + 3] = yy[k, 0:3]
                self.filter_output[row // 3] = yy[k, 3:6]
            self._a_hist[:, 0] = self._a_hist[:, 1]
            self._a_hist[:, 1] = yy[:, 2]
        else:
            z, y = np.empty(self._z.shape[0]), np.empty(self._C.shape[0])
            kernels.ss_step(self._M, self._z, u, z, y)  # y = C z + D u, z' = A z + B u
            self._z = z
        pose[:] = self.initial_pose + y[0::3]
        velocity[:] = y[1::3]
        acceleration[:] = y[2::3]
        if self._tilts:
            self._limit_tilt(y, pose, velocity, acceleration)

    def _limit_tilt(
        self, y: FloatArray, pose: FloatArray, velocity: FloatArray, acceleration: FloatArray
    ) -> None:
        """Tilt-rate limiter: the applied tilt follows the filter's (module notes, "Tilt
        rate") at most at ``tilt_rate_limit`` and ``tilt_acceleration_limit``; with
        ``tilt_perceived_rate_bound`` the applied rate also keeps the canal-perceived rate
        at the emitted pose within ``tilt_rate_limit`` (a hard bound: it overrides the
        acceleration limit when they conflict)."""
        p = self.params
        dt = self.dt
        lim = p.tilt_rate_limit
        dr = p.tilt_acceleration_limit * dt
        rate = self._tilt_rate.copy()
        bound = p.tilt_perceived_rate_bound
        for i, k in self._tilts:
            e = y[3 * k] - self._tilt[i]
            cmd = min(lim, max(-lim, y[3 * k + 1] + p.tilt_tracking_omega * e))
            rate[i] += min(dr, max(-dr, cmd - rate[i]))
        if bound:
            # the interval of each tilt rate that keeps |omega - m| <= lim, at the pose the
            # sample emits (two passes: the interval of one tilt depends on the other's
            # angle; the second pass's change of the angles is O(dt^2))
            yaw_rate = velocity[5]
            mem = [float(C @ self._canal_state[i]) for i, (_A, _B, C) in
                   enumerate(self._canal_memory)]  # fmt: skip
            for _ in range(2):
                new = self._tilt + rate * dt
                gain, other = self._tilt_rate_geometry(new, yaw_rate)
                for i, _k in self._tilts:
                    plo = (mem[i] - lim - other[i]) / gain[i]
                    phi = (mem[i] + lim - other[i]) / gain[i]
                    lo, hi = max(-lim, plo), min(lim, phi)
                    if lo > hi:  # the yaw share alone exceeds it: the nearest rate
                        lo = hi = min(lim, max(-lim, 0.5 * (plo + phi)))
                    rate[i] = min(hi, max(lo, rate[i]))
            new = self._tilt + rate * dt
            gain, other = self._tilt_rate_geometry(new, yaw_rate)
            for i, _k in self._tilts:
                A, B, _C = self._canal_memory[i]
                omega = gain[i] * rate[i] + other[i]
                self._canal_state[i] = A @ self._canal_state[i] + B[:, 0] * omega
        new_tilt = self._tilt + rate * dt
        acc = (rate - self._tilt_rate) / dt
        for i, k in self._tilts:
            pose[k] = self.initial_pose[k] + new_tilt[i]
            velocity[k] = rate[i]
            acceleration[k] = acc[i]
        self._tilt = new_tilt
        self._tilt_rate = rate

    def _tilt_rate_geometry(
        self, tilt: FloatArray, yaw_rate: float
    ) -> tuple[tuple[float, float], tuple[float, float]]:
        """Body roll/pitch rates as ``gain * tilt rate + other`` at the applied tilt:
        ``omega_x = roll' - sin(pitch) yaw'``, ``omega_y = cos(roll) pitch' + sin(roll)
        cos(pitch) yaw'`` (:func:`cueing.frames.euler_rate_matrix`)."""
        roll = self.initial_pose[3] + tilt[0]
        pitch = self.initial_pose[4] + tilt[1]
        gain = (1.0, math.cos(roll))
        other = (-math.sin(pitch) * yaw_rate, math.sin(roll) * math.cos(pitch) * yaw_rate)
        return gain, other

    def step(
        self, specific_force: NDArray[np.float64], angular_velocity: NDArray[np.float64]
    ) -> PlatformDemand:
        """Advance one sample and return the platform demand for it.

        Parameters
        ----------
        specific_force : numpy.ndarray of shape (3,)
            Car specific force at the driver's head, vehicle axes [m/s^2].
        angular_velocity : numpy.ndarray of shape (3,)
            Car body angular velocity, vehicle axes [rad/s].

        Returns
        -------
        PlatformDemand
            Pose [m, rad], rate [m/s, rad/s] and acceleration [m/s^2, rad/s^2] for this
            sample (fresh arrays).
        """
        if np.shape(angular_velocity) != (3,):
            raise ValueError(
                f"angular_velocity: got shape {np.shape(angular_velocity)}, expected (3,)"
            )
        demand = PlatformDemand()
        self._advance(
            specific_force, angular_velocity, demand.pose, demand.velocity, demand.acceleration
        )
        return demand


def _block_design(
    freedoms: tuple[str, ...], params: LQGParameters, vestibular: VestibularParameters
) -> CoupledLQGDesign:
    """The coupled design of one block of free freedoms, weights from ``params``."""
    from .lqg_coupled import design_channels

    channels = design_channels(freedoms)
    try:
        return coupled_lqg_design(
            freedoms,
            [params.freedom_weights(f) for f in freedoms],
            [params.channel_weights(c) for c in channels],
            vestibular,
            channels,
        )
    except ValueError as exc:
        names = ", ".join(f"{f}_*" for f in freedoms)
        raise ValueError(f"{names}: {exc}") from exc


def _bumpless_key(
    axis: str, weights: tuple[float, ...], vestibular_values: tuple[float, ...]
) -> tuple[float | str, ...]:
    """Cache key inputs of a freedom's H-infinity design (the translational axes keep the
    key of the per-axis design: their filter is the same)."""
    if axis in _TRANSLATIONAL_AXES:
        return (*weights, *vestibular_values)
    return (axis, *weights, *vestibular_values)
