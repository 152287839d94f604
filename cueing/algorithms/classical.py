"""Classical washout motion cueing, all six degrees of freedom.

The classical algorithm of Reid & Nahon (1985), "Flight simulation motion-base drive
algorithms: Part 1", UTIAS Report 296, and Nahon & Reid (1990), "Simulator motion-drive
algorithms: a designer's perspective", J. Guidance 13(2), 356-362 (also known as the
Conrad & Schmidt classical washout). Per sample it takes the car's specific force ``f``
[m/s^2] and angular velocity ``omega`` [rad/s] at the driver's head (ISO 8855 vehicle axes)
and returns the platform pose demand and its first two time derivatives::

    f - [0, 0, g] ─▶ gain ─▶ HP (2nd/3rd order) ─▶ [displacement, velocity, acceleration]
                                                   (surge, sway, heave)
    f_x, f_y ───▶ gain ─▶ LP (2nd order) ─▶ asin(·/g) ─▶ rate + angle limit ─▶ tilt ─┐
                                                                                      ▼
    omega ──────▶ gain ─▶ HP (1st/2nd order) ─▶ T(beta)^-1 ─▶ ∫ ─▶ roll, pitch, yaw ─(+)─▶

Translational channels
    The input of each axis is the specific force minus its value at rest (``f_z - g`` for
    heave), times a gain. Its high-pass filter gives the platform acceleration demand::

        a(s) / u(s) = s^2 / (s^2 + 2 zeta omega_n s + omega_n^2) * s / (s + omega_b)

    and its first and second integrals give the velocity and displacement demands. Why the
    third order: for a sustained step ``u`` of specific force an n-th order high pass on
    acceleration leaves, as t -> inf, zero acceleration for n >= 1, zero velocity for n >= 2
    and zero displacement only for n >= 3. A first-order high pass leaves a constant
    velocity (the platform drifts away); the usual second-order high pass leaves a constant
    displacement ``gain * u / omega_n^2`` (0.26 m for the default surge gain and a sustained
    4.5 g, outside the envelope); the third-order filter, whose acceleration -> displacement
    transfer function ``s / ((s^2 + 2 zeta omega_n s + omega_n^2)(s + omega_b))`` has zero DC
    gain, brings the platform back to neutral. ``omega_b = 0`` selects the second-order
    filter.

    Simplification (stated, as Nahon & Reid discuss): the translational channel treats the
    vehicle-frame specific force difference as the platform's inertial acceleration demand;
    it does *not* rotate the scaled specific force by the current platform attitude before
    filtering, as the full Reid & Nahon algorithm does with ``L_IS``. This keeps the
    translational channel linear and time invariant (so its transfer function is exactly
    the one above) and avoids the translational demand that a tilted platform would
    otherwise produce at rest; the error is second order in the platform angles.

Rotational channels
    The scaled body angular velocity is high-pass filtered (``s / (s + omega_n)`` or
    ``s^2 / (s^2 + 2 zeta omega_n s + omega_n^2)``), converted to Euler-angle rates with
    :func:`~cueing.frames.euler_rates_from_angular_velocity` at the rotational channel's
    own attitude (initial pose + high-pass part), and integrated to Euler angles; the tilt
    is then added to roll and pitch. A first-order filter leaves a residual angle ``gain *
    omega / omega_n`` for a sustained rate; the second order (default) returns to neutral.

    Why not convert at the total attitude (tilt included), as a literal reading of Reid &
    Nahon's ``T_s^-1(beta_s)`` would: with a roll tilt ``phi`` the Euler pitch rate gets
    ``-sin(phi) r_hp`` from the high-passed yaw rate, and in a corner the tilt and the yaw
    rate have a fixed sign relation, so the pitch ratchets every lap (measured on a 1 km
    circuit, consecutive laps: the pitch at the lap start grew by 0.044 rad = 2.5 deg per
    lap, without bound; ``tests/test_safety_properties.py``, lap soak). Converted at its
    own attitude the channel's washout returns a rotation about one axis to the initial
    pose; the coupling left out is second order in the tilt (at most 15 deg) times the
    high-passed rates. A rotation about several axes is not undone by rates whose
    integrals are each zero (rotations do not commute): the attitude settles where the
    high-passed body rates compose to, an offset second order in the angles turned (up
    to 16 mrad after two 0.3 s steps of 2 rad/s on random axes; checked against an
    independent composition in ``tests/test_safety_properties.py``).

Tilt coordination (optional)
    The scaled specific force ``f_x``, ``f_y`` is low-pass filtered (2nd order) and turned
    into the tilt that makes gravity reproduce it, the inverse of
    :func:`~cueing.frames.gravity_specific_force_body`::

        pitch_tilt = -asin(f_x_lp / g)                      (braking -> nose down)
        roll_tilt  = asin(f_y_lp / (g cos(pitch_tilt)))     (left turn -> right side down)

    clipped to ``tilt_angle_limit``. The tilt follows that target at a rate of at most
    ``tilt_rate_limit`` (3 deg/s by default, below the semicircular-canal threshold) and
    an angular acceleration of at most ``tilt_acceleration_limit``: the commanded rate is
    ``sign(e) min(tilt_rate_limit, sqrt(2 a |e|), tilt_tracking_omega |e|)`` for the error
    ``e`` between target and tilt (the square-root branch is the braking curve that stops
    on the target at deceleration ``a``, the linear branch a first-order approach of
    bandwidth ``tilt_tracking_omega`` near it), and the rate moves towards that command by
    at most ``a dt`` per sample. A bare rate limiter would make the tilt rate jump by up to
    twice the limit in one sample whenever the low pass turns (angular acceleration demand
    spikes of up to ``2 * limit / dt``, about 100 rad/s^2 at 1 kHz);
    ``tilt_acceleration_limit = tilt_tracking_omega = inf`` gives that bare rate limiter.
    The tilt adds to the rotational channel's roll and pitch.

Discretisation
    Every linear filter is realised in continuous time in controllable canonical form with
    the displacement, velocity and acceleration (or angle and rate) as outputs of one
    state vector, so that in continuous time the velocity is exactly the derivative of the
    displacement and the acceleration that of the velocity. It is discretised with
    ``control.c2d(sys, dt, method="zoh")``: the zero-order hold is the exact discretisation
    for inputs held constant over each sample, which is what a co-simulation master
    delivers, so the discrete outputs are exact samples of the continuous filter's
    displacement, velocity and acceleration at ``t = k*dt`` (acceleration taken just after
    the input update, so it jumps by ``gain * (u_k - u_k-1)`` at each sample: a numerical
    derivative of the velocity that ignores this sees an O(dt) sawtooth, while the
    trapezoid relations with the jump hold to O(dt^2)); consistency therefore survives
    discretisation, the DC gains (and the zero DC gain of the washout) are preserved
    exactly, and the filter is stable for any ``dt``. Tustin would warp frequencies and its
    outputs would not be exact samples of one continuous trajectory. All channels are
    assembled into one block-diagonal numpy system, so :meth:`ClassicalWashout.step` is
    two small matrix-vector products plus the Euler conversion; no python-control object
    is touched after construction.

    The pose rates of the rotational channels are exact samples of the filtered rate
    converted to Euler rates; the Euler angles are integrated with the exact integral of
    the filtered body rate over each sample, mapped by ``T^-1`` at the midpoint attitude
    predicted from the current Euler rates (exact when ``T`` is constant, second-order
    accurate otherwise). A high pass on angular velocity is biproper, so the continuous
    angular acceleration contains the derivative of the input; the rotational pose
    accelerations (and the tilt rates and accelerations) are therefore backward
    differences of the sampled rates (tilt angles), exactly consistent in discrete time
    and lagging by ``dt/2``.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields

import control
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import block_diag

from .. import kernels
from ..frames import STANDARD_GRAVITY
from .base import CueingAlgorithm, PlatformDemand, initial_pose_array

__all__ = [
    "ClassicalWashout",
    "ClassicalWashoutParameters",
    "rotational_washout_filter",
    "tilt_lowpass_filter",
    "translational_washout_filter",
]

FloatArray = NDArray[np.float64]

_TRANSLATIONAL_AXES = ("surge", "sway", "heave")
_ROTATIONAL_AXES = ("roll", "pitch", "yaw")
_TILT_AXES = ("tilt_surge", "tilt_sway")


@dataclass(frozen=True)
class ClassicalWashoutParameters:
    """Parameters of the classical washout algorithm, validated on construction.

    The defaults are tuned, with a simulation of a synthetic Formula 1 braking manoeuvre
    (-4.5 g for 2.5 s with 0.15 s ramps), to keep a Moog 6DOF2000E-class platform (surge
    +0.259/-0.241 m, +-0.5 m/s, +-0.6 g; pitch +-22 deg) inside its envelope: peak surge
    displacement 0.136 m, velocity 0.40 m/s, acceleration 0.28 g, pitch 9.3 deg. The surge
    velocity limit binds: for a critically damped filter the peak velocity is about
    ``gain * a_step / (e * omega_n)``, so gain and ``omega_n`` trade cue strength against
    cue duration. Higher gains (0.3-0.5) are only feasible with much lower peak
    accelerations or a larger platform.

    Attributes
    ----------
    surge_gain, sway_gain, heave_gain : float
        Scale factor on the specific force difference [-], >= 0 (0 switches the axis off).
    surge_omega_n, sway_omega_n, heave_omega_n : float
        Natural frequency of the second-order high pass [rad/s], > 0.
    surge_zeta, sway_zeta, heave_zeta : float
        Damping ratio of the second-order high pass [-], > 0.
    surge_omega_b, sway_omega_b, heave_omega_b : float
        Break frequency of the extra first-order washout [rad/s], >= 0; 0 gives a
        second-order filter that leaves a displacement offset for sustained inputs.
    roll_gain, pitch_gain, yaw_gain : float
        Scale factor on the body angular velocity [-], >= 0.
    roll_omega_n, pitch_omega_n, yaw_omega_n : float
        Break (order 1) or natural (order 2) frequency of the rotational high pass
        [rad/s], > 0.
    roll_zeta, pitch_zeta, yaw_zeta : float
        Damping ratio of the second-order rotational high pass [-], > 0 (unused for
        order 1).
    roll_order, pitch_order, yaw_order : int
        Order of the rotational high pass [-], 1 or 2.
    enable_tilt : bool
        Whether tilt coordination is on.
    tilt_surge_gain, tilt_sway_gain : float
        Scale factor on ``f_x`` and ``f_y`` feeding the tilt low pass [-], >= 0. Equal to
        the translational gains by default, as in the classical algorithm where one scaled
        specific force feeds both the high pass and the low pass.
    tilt_omega_n : float
        Natural frequency of the second-order tilt low pass [rad/s], > 0.
    tilt_zeta : float
        Damping ratio of the tilt low pass [-], > 0.
    tilt_rate_limit : float
        Maximum tilt rate per axis [rad/s], > 0; default 3 deg/s, below the
        semicircular-canal threshold (Reid & Nahon 1985; Groen & Bles 2004, "How to use
        body tilt for the simulation of linear self motion", J. Vestib. Res. 14(5)).
    tilt_angle_limit : float
        Maximum tilt angle per axis [rad], in (0, pi/2); default 15 deg, leaving about
        6 deg of the +-21/22 deg roll/pitch envelope to the high-pass channel.
    tilt_acceleration_limit : float
        Maximum tilt angular acceleration per axis [rad/s^2], > 0 (inf allowed); default
        1 rad/s^2 (engineering choice: the 3 deg/s rate is reached in 52 ms, and the
        acceleration feed-forward to the actuators stays small).
    tilt_tracking_omega : float
        Bandwidth of the linear approach of the tilt to its target [rad/s], > 0 (inf
        allowed).
    """

    surge_gain: float = 0.15
    surge_omega_n: float = 5.0
    surge_zeta: float = 1.0
    surge_omega_b: float = 1.5
    sway_gain: float = 0.15
    sway_omega_n: float = 5.0
    sway_zeta: float = 1.0
    sway_omega_b: float = 1.5
    heave_gain: float = 0.15
    heave_omega_n: float = 6.0
    heave_zeta: float = 1.0
    heave_omega_b: float = 1.5
    roll_gain: float = 0.5
    roll_omega_n: float = 2.0
    roll_zeta: float = 1.0
    roll_order: int = 2
    pitch_gain: float = 0.5
    pitch_omega_n: float = 2.0
    pitch_zeta: float = 1.0
    pitch_order: int = 2
    yaw_gain: float = 0.5
    yaw_omega_n: float = 1.5
    yaw_zeta: float = 1.0
    yaw_order: int = 2
    enable_tilt: bool = True
    tilt_surge_gain: float = 0.15
    tilt_sway_gain: float = 0.15
    tilt_omega_n: float = 5.0
    tilt_zeta: float = 1.0
    tilt_rate_limit: float = math.radians(3.0)
    tilt_angle_limit: float = math.radians(15.0)
    tilt_acceleration_limit: float = 1.0
    tilt_tracking_omega: float = 20.0

    def __post_init__(self) -> None:
        for f in fields(self):
            name = f.name
            value = getattr(self, name)
            if name == "enable_tilt":
                if not isinstance(value, bool):
                    raise ValueError(f"{name}: got {value!r}, expected True or False")
                continue
            if name.endswith("_order"):
                if isinstance(value, bool) or value not in (1, 2):
                    raise ValueError(f"{name}: got {value!r}, expected 1 or 2")
                continue
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ValueError(f"{name}: got {value!r}, expected a real number")
            v = float(value)
            if name == "tilt_tracking_omega":
                ok, expected = v > 0.0 and not math.isnan(v), "> 0 rad/s (inf allowed)"
            elif name == "tilt_acceleration_limit":
                ok, expected = v > 0.0 and not math.isnan(v), "> 0 rad/s^2 (inf allowed)"
            elif name == "tilt_angle_limit":
                ok, expected = 0.0 < v < math.pi / 2, "an angle in (0, pi/2) rad"
            elif name.endswith("_gain"):
                ok, expected = math.isfinite(v) and v >= 0.0, "a finite gain >= 0"
            elif name.endswith("_omega_b"):
                ok, expected = math.isfinite(v) and v >= 0.0, "a finite frequency >= 0 rad/s"
            elif name.endswith("_zeta"):
                ok, expected = math.isfinite(v) and v > 0.0, "a finite damping ratio > 0"
            elif name == "tilt_rate_limit":
                ok, expected = math.isfinite(v) and v > 0.0, "a finite rate > 0 rad/s"
            else:  # natural frequencies
                ok, expected = math.isfinite(v) and v > 0.0, "a finite frequency > 0 rad/s"
            if not ok:
                raise ValueError(f"{name}: got {value!r}, expected {expected}")

    def max_frequency(self) -> float:
        """Highest filter frequency of the parameter set [rad/s] (for the Nyquist check)."""
        # omega_n and omega_b of every filter; tilt_tracking_omega is discretised exactly
        return max(float(getattr(self, f.name)) for f in fields(self) if "_omega_" in f.name)


def _companion(
    gain: float, denominator: ArrayLike, powers: tuple[int, ...], scale: float = 1.0
) -> control.StateSpace:
    """Controllable canonical realisation of ``scale * s^p * gain / D(s)`` for p in powers.

    ``D`` is monic of degree n (coefficients highest power first); the state is
    ``[w, w', ..., w^(n-1)]`` with ``w = gain * u / D``, so output ``s^p w`` is state p for
    p < n and ``-a . x + gain * u`` for p = n: each output is exactly the time derivative
    of the output with the next lower power.
    """
    den = np.asarray(denominator, dtype=float)
    n = den.size - 1
    a = den[::-1][:n]  # a_0 .. a_{n-1}
    A = np.zeros((n, n))
    A[:-1, 1:] = np.eye(n - 1)
    A[-1, :] = -a
    B = np.zeros((n, 1))
    B[-1, 0] = gain
    C = np.zeros((len(powers), n))
    D = np.zeros((len(powers), 1))
    for row, p in enumerate(powers):
        if not 0 <= p <= n:
            raise ValueError(f"power: got {p}, expected 0..{n}")
        if p < n:
            C[row, p] = scale
        else:
            C[row, :] = -a * scale
            D[row, 0] = gain * scale
    return control.ss(A, B, C, D)


def translational_washout_filter(
    gain: float, omega_n: float, zeta: float, omega_b: float
) -> control.StateSpace:
    """Continuous translational washout filter with outputs displacement, velocity, acceleration.

    Parameters
    ----------
    gain : float
        Scale factor on the input [-].
    omega_n, zeta : float
        Natural frequency [rad/s] and damping ratio [-] of the second-order high pass.
    omega_b : float
        Break frequency of the extra first-order washout [rad/s]; 0 for none.

    Returns
    -------
    control.StateSpace
        One input, the specific force difference [m/s^2]; outputs ``[displacement [m],
        velocity [m/s], acceleration [m/s^2]]`` with ``acceleration / input = gain * s^2 /
        (s^2 + 2 zeta omega_n s + omega_n^2) * s / (s + omega_b)``.
    """
    den = np.array([1.0, 2.0 * zeta * omega_n, omega_n**2])
    if omega_b > 0.0:
        den = np.polymul(den, [1.0, omega_b])
    n = den.size - 1
    return _companion(gain, den, (n - 2, n - 1, n))


def rotational_washout_filter(
    gain: float, omega_n: float, zeta: float, order: int
) -> control.StateSpace:
    """Continuous rotational high pass with outputs its integral and the filtered rate.

    Parameters
    ----------
    gain : float
        Scale factor on the input [-].
    omega_n : float
        Break (order 1) or natural (order 2) frequency [rad/s].
    zeta : float
        Damping ratio [-] (order 2 only).
    order : int
        1 for ``s / (s + omega_n)``, 2 for ``s^2 / (s^2 + 2 zeta omega_n s + omega_n^2)``.

    Returns
    -------
    control.StateSpace
        One input, a body angular velocity component [rad/s]; outputs ``[integral of the
        filtered rate [rad], filtered rate [rad/s]]``.
    """
    if order == 1:
        den = np.array([1.0, omega_n])
    elif order == 2:
        den = np.array([1.0, 2.0 * zeta * omega_n, omega_n**2])
    else:
        raise ValueError(f"order: got {order!r}, expected 1 or 2")
    return _companion(gain, den, (order - 1, order))


def tilt_lowpass_filter(gain: float, omega_n: float, zeta: float) -> control.StateSpace:
    """Continuous tilt low pass ``gain * omega_n^2 / (s^2 + 2 zeta omega_n s + omega_n^2)``.

    Parameters
    ----------
    gain : float
        Scale factor on the input [-].
    omega_n, zeta : float
        Natural frequency [rad/s] and damping ratio [-].

    Returns
    -------
    control.StateSpace
        One input, a specific force component [m/s^2]; one output, the filtered scaled
        specific force [m/s^2].
    """
    den = np.array([1.0, 2.0 * zeta * omega_n, omega_n**2])
    return _companion(gain, den, (0,), scale=omega_n**2)


class ClassicalWashout(CueingAlgorithm):
    """Classical washout cueing algorithm (Reid & Nahon 1985), 6 DOF, with tilt coordination.

    See the module docstring for the structure and the discretisation.

    Parameters
    ----------
    dt : float
        Sample time [s].
    params : ClassicalWashoutParameters, optional
        Filter parameters; the documented defaults if omitted.
    initial_pose : array_like of shape (6,), optional
        Neutral pose ``[surge, sway, heave, roll, pitch, yaw]`` [m, rad] about which the
        demand is generated and to which it washes out; zeros if omitted.

    Attributes
    ----------
    params : ClassicalWashoutParameters
        The parameters in use.
    initial_pose : numpy.ndarray of shape (6,)
        The neutral pose [m, rad].

    Notes
    -----
    All state is held in plain numpy arrays, so ``copy.deepcopy`` of an instance is a
    complete snapshot. A car at rest (``f = [0, 0, g]``, ``omega = 0``, with ``g`` =
    :data:`~cueing.frames.STANDARD_GRAVITY`) gives exactly ``initial_pose`` with zero rates
    and accelerations for all time.
    """

    name = "classical"

    def __init__(
        self,
        dt: float,
        params: ClassicalWashoutParameters | None = None,
        initial_pose: ArrayLike | None = None,
    ) -> None:
        super().__init__(dt)
        if params is None:
            params = ClassicalWashoutParameters()
        if not isinstance(params, ClassicalWashoutParameters):
            raise ValueError(
                f"params: got {type(params).__name__}, expected ClassicalWashoutParameters"
            )
        self.params = params
        nyquist = math.pi / self.dt
        if params.max_frequency() >= nyquist:
            raise ValueError(
                f"dt: got {self.dt!r} s (Nyquist {nyquist:.4g} rad/s), expected a sample "
                f"time whose Nyquist frequency exceeds the highest filter frequency "
                f"{params.max_frequency():.4g} rad/s"
            )
        self.initial_pose = initial_pose_array(initial_pose)
        self._build_matrices()
        self.reset()

    # ------------------------------------------------------------------ construction
    def _channel_filters(self) -> dict[str, control.StateSpace]:
        p = self.params
        systems: dict[str, control.StateSpace] = {}
        for axis in _TRANSLATIONAL_AXES:
            systems[axis] = translational_washout_filter(
                getattr(p, f"{axis}_gain"),
                getattr(p, f"{axis}_omega_n"),
                getattr(p, f"{axis}_zeta"),
                getattr(p, f"{axis}_omega_b"),
            )
        for axis in _ROTATIONAL_AXES:
            systems[axis] = rotational_washout_filter(
                getattr(p, f"{axis}_gain"),
                getattr(p, f"{axis}_omega_n"),
                getattr(p, f"{axis}_zeta"),
                getattr(p, f"{axis}_order"),
            )
        systems["tilt_surge"] = tilt_lowpass_filter(p.tilt_surge_gain, p.tilt_omega_n, p.tilt_zeta)
        systems["tilt_sway"] = tilt_lowpass_filter(p.tilt_sway_gain, p.tilt_omega_n, p.tilt_zeta)
        return systems

    def _build_matrices(self) -> None:
        """Discretise every channel (ZOH) and assemble one block-diagonal numpy system.

        Inputs ``u = [f_x, f_y, f_z - g, omega_x, omega_y, omega_z]``. Outputs (rows of
        ``_C``/``_D``): surge, sway, heave ``[x, v, a]`` (0-8); roll, pitch, yaw filtered
        body rates (9-11); roll, pitch, yaw increments over the coming sample of the
        integrated filtered rate (12-14); tilt low-pass x, y (15-16).
        """
        continuous = self._channel_filters()
        input_of = {
            "surge": 0, "sway": 1, "heave": 2, "roll": 3, "pitch": 4, "yaw": 5,
            "tilt_surge": 0, "tilt_sway": 1,
        }  # fmt: skip
        As, Bs, Cs, Ds = [], [], [], []
        self._slices: dict[str, slice] = {}
        start = 0
        for key, sysc in continuous.items():
            sysd = control.c2d(sysc, self.dt, method="zoh")
            Ad, Bd = np.asarray(sysd.A), np.asarray(sysd.B)
            Cd, Dd = np.asarray(sysd.C), np.asarray(sysd.D)
            n = Ad.shape[0]
            Bfull = np.zeros((n, 6))
            Bfull[:, input_of[key]] = Bd[:, 0]
            As.append(Ad)
            Bs.append(Bfull)
            Cs.append(Cd)
            Ds.append(Dd[:, 0])
            self._slices[key] = slice(start, start + n)
            start += n
        nz = start
        A = block_diag(*As)
        B = np.vstack(Bs)
        C = np.zeros((17, nz))
        D = np.zeros((17, 6))
        # Cs, Ds, As, Bs are in the insertion order of ``continuous``: translational axes
        # 0-2, rotational axes 3-5, tilt axes 6-7.
        for k, axis in enumerate(_TRANSLATIONAL_AXES):
            s = self._slices[axis]
            C[3 * k : 3 * k + 3, s] = Cs[k]
            D[3 * k : 3 * k + 3, k] = Ds[k]
        for i, axis in enumerate(_ROTATIONAL_AXES):
            k = 3 + i
            s = self._slices[axis]
            Ck = Cs[k]
            # filtered rate: second output of the rotational filter
            C[9 + i, s] = Ck[1]
            D[9 + i, k] = Ds[k][1]
            # increment theta_{k+1} - theta_k = C_th (A - I) z_k + C_th B u_k (D_th = 0)
            Ak = As[k]
            C[12 + i, s] = Ck[0] @ (Ak - np.eye(Ak.shape[0]))
            D[12 + i, k] = Ck[0] @ Bs[k][:, k]
        for i, axis in enumerate(_TILT_AXES):
            k = 6 + i
            s = self._slices[axis]
            C[15 + i, s] = Cs[k][0]
            D[15 + i, i] = Ds[k][0]
        self._A, self._B, self._C, self._D = A, B, C, D
        # step: [z_{k+1}; y_k] = M [z_k; u_k], one compiled product (cueing.kernels.ss_step)
        self._M = np.ascontiguousarray(np.block([[A, B], [C, D]]))
        p = self.params
        # linear branch: rate gain alpha/dt with alpha = 1 - exp(-omega dt), so that for a
        # constant target the error decays exactly as exp(-omega t) and never overshoots
        self._tilt_gain = -math.expm1(-p.tilt_tracking_omega * self.dt) / self.dt
        self._tilt_rate_step = p.tilt_acceleration_limit * self.dt
        #: Parameters of the compiled per-sample kernel (cueing.kernels.classical_advance).
        self._advance_params = np.array(
            [self.dt, float(p.enable_tilt), p.tilt_angle_limit, p.tilt_rate_limit,
             self._tilt_gain, self._tilt_rate_step, p.tilt_acceleration_limit,
             STANDARD_GRAVITY, *self.initial_pose]
        )  # fmt: skip

    def discrete_system(self, channel: str) -> control.StateSpace:
        """The discrete-time system one channel is stepped with, rebuilt from the arrays.

        Parameters
        ----------
        channel : str
            ``"surge"``, ``"sway"``, ``"heave"`` (outputs displacement [m], velocity [m/s],
            acceleration [m/s^2]; input specific force difference [m/s^2]), ``"roll"``,
            ``"pitch"``, ``"yaw"`` (output filtered body rate [rad/s]; input body rate
            [rad/s]), ``"tilt_surge"``, ``"tilt_sway"`` (output low-passed scaled specific
            force [m/s^2]; input specific force [m/s^2]).

        Returns
        -------
        control.StateSpace
            Single-input system with sample time ``dt``, sliced from the block-diagonal
            matrices that :meth:`step` uses. For inspection and testing only.
        """
        if channel not in self._slices:
            raise ValueError(f"channel: got {channel!r}, expected one of {list(self._slices)}")
        s = self._slices[channel]
        if channel in _TRANSLATIONAL_AXES:
            k = _TRANSLATIONAL_AXES.index(channel)
            rows, col = list(range(3 * k, 3 * k + 3)), k
        elif channel in _ROTATIONAL_AXES:
            k = _ROTATIONAL_AXES.index(channel)
            rows, col = [9 + k], 3 + k
        else:
            k = _TILT_AXES.index(channel)
            rows, col = [15 + k], k
        return control.ss(
            self._A[s, s],
            self._B[s, col : col + 1],
            self._C[rows, s],
            self._D[rows, col : col + 1],
            self.dt,
        )

    # ------------------------------------------------------------------ stepping
    def reset(self) -> None:
        """Return to the initial state: at ``initial_pose``, at rest, filters empty."""
        self._z = np.zeros(self._A.shape[0])
        # [roll, pitch] tilt [rad] and its rate over the last sample [rad/s], the Euler
        # angles of the high-pass part [rad] and their rates at the last sample [rad/s]
        self._state = np.zeros(10)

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
        w = np.asarray(angular_velocity, dtype=float)
        if f.shape != (3,) or w.shape != (3,):
            raise ValueError(
                f"specific_force, angular_velocity: got shapes {f.shape}, {w.shape}, "
                "expected (3,) and (3,)"
            )
        u = np.array([f[0], f[1], f[2] - STANDARD_GRAVITY, w[0], w[1], w[2]])
        z, y = np.empty(self._z.shape[0]), np.empty(17)
        kernels.ss_step(self._M, self._z, u, z, y)  # y = C z + D u, z' = A z + B u
        self._z = z
        # tilt coordination (rate- and acceleration-limited, towards asin of the low-passed
        # specific force), Euler rates of the rotational channel at its own attitude
        # (initial pose + high-pass part, not the tilt: see the module notes) and their
        # midpoint integration: compiled, cueing.kernels.classical_advance (the readable
        # numpy version: cueing.kernels.reference.classical_advance)
        state = np.empty(10)
        kernels.classical_advance(
            y, self._state, self._advance_params, state, pose, velocity, acceleration
        )
        self._state = state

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
            Pose ``[surge, sway, heave, roll, pitch, yaw]`` [m, rad], its rate [m/s, rad/s]
            and acceleration [m/s^2, rad/s^2] for this sample (fresh arrays).
        """
        demand = PlatformDemand()
        self._advance(
            specific_force, angular_velocity, demand.pose, demand.velocity, demand.acceleration
        )
        return demand
