"""Human vestibular model: otoliths and semicircular canals as linear state-space systems.

The model maps the motion stimulus at the driver's head to the *perceived* stimulus, one
decoupled SISO channel per axis (vehicle / head axes, ISO 8855: x forward, y left, z up):

* otolith, per axis x, y, z: specific force ``f = a - g`` [m/s^2] -> perceived specific
  force [m/s^2],

  .. math:: \\frac{\\hat f}{f}(s) = K \\frac{\\tau_a s + 1}{(\\tau_L s + 1)(\\tau_S s + 1)}

* semicircular canals, per axis roll, pitch, yaw: body angular velocity ``omega``
  [rad/s] (not Euler-angle rates, see :func:`cueing.frames.angular_velocity_from_euler_rates`)
  -> perceived angular velocity [rad/s],

  .. math:: \\frac{\\hat\\omega}{\\omega}(s) =
     \\frac{\\tau_L \\tau_a s^2}{(\\tau_L s + 1)(\\tau_S s + 1)(\\tau_a s + 1)}

Both forms and the parameter values of :data:`REID_NAHON_1985` are those of Reid & Nahon
(1985), the reference [Rei1] of Salisbury & Limebeer's false-cue paper (section 3.1). The
same model drives the LQG, MPC and NOC cueing designs, so the continuous matrices
(:func:`vestibular_ss`) are the primary product; :class:`VestibularFilter` is their
zero-order-hold discretisation for time-stepping (FMUs, 1 kHz loops) and :func:`perceived`
a one-call wrapper for whole time series.

Conventions: the 6-channel ordering is :data:`CHANNELS` =
``[f_x, f_y, f_z, omega_x, omega_y, omega_z]`` for inputs and the same order, perceived, for
outputs. A person sitting still perceives ``f_z = K * 9.80665 m/s^2`` (the otolith DC gain
``K`` applies to gravity too); the canals perceive nothing at DC.

Parameter provenance (checked with the project's search tool, see each constant):

* Reid & Nahon (1985) time constants and gain: *all* values agree with one public secondary
  implementation (GitHub ``ZiGaMi/StewardPlatformEvaluation``, ``simulation/human_perception.py``,
  whose header says its model follows N. Murgovski, "Vehicle modelling and washout filter
  tuning for the Chalmers Vehicle Simulator", MSc thesis, Chalmers University of Technology).
  Neither that thesis nor the primary report UTIAS 296 was readable through the search, so
  the values are confirmed second-hand only.
* Perception thresholds (:data:`REID_NAHON_1985_THRESHOLDS`): NOT confirmed by any source
  found; they are the values commonly quoted from Reid & Nahon (1985) and must be checked
  against the report before being relied on for a false-cue metric.
* Telban & Cardullo (2005), NASA CR-2005-213747: NOT provided. Its parameter values (and
  whether its models have exactly the structure above, or extra neural-processing terms)
  could not be established from any source available here. The dataclasses below accept any
  values, so the set can be added once checked against the report.
"""

from __future__ import annotations

import copy
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, fields

import control
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import lfilter

from . import kernels
from .frames import STANDARD_GRAVITY

__all__ = [
    "CHANNELS",
    "OUTPUT_NAMES",
    "REID_NAHON_1985",
    "REID_NAHON_1985_THRESHOLDS",
    "REST_STIMULUS",
    "TILT_RATE_THRESHOLD",
    "CanalParameters",
    "OtolithParameters",
    "PerceptionThresholds",
    "VestibularFilter",
    "VestibularParameters",
    "canal_ss",
    "otolith_ss",
    "perceived",
    "vestibular_ss",
]

FloatArray = NDArray[np.float64]

#: Input channel names, in the order of every 6-vector in this module.
CHANNELS: tuple[str, ...] = ("f_x", "f_y", "f_z", "omega_x", "omega_y", "omega_z")
#: Output channel names (perceived quantities), same order as :data:`CHANNELS`.
OUTPUT_NAMES: tuple[str, ...] = tuple(f"{c}_perceived" for c in CHANNELS)
#: Stimulus of a person sitting upright at rest, in :data:`CHANNELS` order [m/s^2, rad/s]:
#: ``f = -g`` expressed in z-up axes. ``VestibularFilter.reset(REST_STIMULUS)`` starts a
#: filter at the perceived steady state ``f_z = K * 9.80665``.
REST_STIMULUS: tuple[float, ...] = (0.0, 0.0, STANDARD_GRAVITY, 0.0, 0.0, 0.0)


def _check_positive(owner: str, name: str, value: float, unit: str) -> None:
    """Raise ``ValueError`` naming the field unless ``value`` is a finite number > 0."""
    ok = isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)
    if not ok or not (math.isfinite(float(value)) and float(value) > 0.0):
        raise ValueError(f"{owner}.{name}: got {value!r}, expected a finite number > 0 {unit}")


# ---------------------------------------------------------------------------------------
# Parameter sets (the only place literature values live)
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class OtolithParameters:
    """Otolith model ``K (tau_lead s + 1) / ((tau_long s + 1)(tau_short s + 1))``.

    Parameters
    ----------
    gain : float
        ``K``, DC gain from specific force to perceived specific force [-].
    tau_lead : float
        ``tau_a``, lead time constant (zero at ``-1/tau_lead``) [s].
    tau_long : float
        ``tau_L``, long (dominant) lag time constant [s].
    tau_short : float
        ``tau_S``, short lag time constant [s].
    """

    gain: float
    tau_lead: float
    tau_long: float
    tau_short: float

    def __post_init__(self) -> None:
        _check_positive("OtolithParameters", "gain", self.gain, "[-]")
        for name in ("tau_lead", "tau_long", "tau_short"):
            _check_positive("OtolithParameters", name, getattr(self, name), "[s]")


@dataclass(frozen=True)
class CanalParameters:
    """Semicircular canal model ``tau_L tau_a s^2 / ((tau_L s+1)(tau_S s+1)(tau_a s+1))``.

    Parameters
    ----------
    tau_long : float
        ``tau_L``, long (cupula) time constant: the decay time of the sensation of a sustained
        rotation [s].
    tau_short : float
        ``tau_S``, short time constant: high-frequency roll-off [s].
    tau_adapt : float
        ``tau_a``, adaptation time constant [s].
    """

    tau_long: float
    tau_short: float
    tau_adapt: float

    def __post_init__(self) -> None:
        for name in ("tau_long", "tau_short", "tau_adapt"):
            _check_positive("CanalParameters", name, getattr(self, name), "[s]")


@dataclass(frozen=True)
class PerceptionThresholds:
    """Vestibular perception thresholds (magnitudes below which motion is not perceived).

    Parameters
    ----------
    specific_force : tuple of 3 float
        Otolith thresholds on perceived specific force for x, y, z [m/s^2].
    angular_velocity : tuple of 3 float
        Canal thresholds on perceived angular velocity for roll, pitch, yaw [rad/s].
    """

    specific_force: tuple[float, float, float]
    angular_velocity: tuple[float, float, float]

    def __post_init__(self) -> None:
        for name, unit in (("specific_force", "[m/s^2]"), ("angular_velocity", "[rad/s]")):
            values = getattr(self, name)
            if not isinstance(values, tuple) or len(values) != 3:
                raise ValueError(
                    f"PerceptionThresholds.{name}: got {values!r}, expected a tuple of 3 values"
                )
            for axis, value in zip("xyz", values, strict=True):
                _check_positive("PerceptionThresholds", f"{name}[{axis}]", value, unit)

    def as_array(self) -> FloatArray:
        """Thresholds as a (6,) array in :data:`CHANNELS` order [m/s^2, rad/s]."""
        return np.array([*self.specific_force, *self.angular_velocity], dtype=np.float64)


@dataclass(frozen=True)
class VestibularParameters:
    """A complete literature parameter set: three otoliths, three canals, thresholds.

    Parameters
    ----------
    otolith_x, otolith_y, otolith_z : OtolithParameters
        Otolith model for specific force along x (surge), y (sway), z (heave).
    canal_roll, canal_pitch, canal_yaw : CanalParameters
        Canal model for angular velocity about x (roll), y (pitch), z (yaw).
    thresholds : PerceptionThresholds
        Perception thresholds of the same source.
    source : str
        Citation of the set.
    """

    otolith_x: OtolithParameters
    otolith_y: OtolithParameters
    otolith_z: OtolithParameters
    canal_roll: CanalParameters
    canal_pitch: CanalParameters
    canal_yaw: CanalParameters
    thresholds: PerceptionThresholds
    source: str = ""

    def __post_init__(self) -> None:
        expected = {
            "otolith_x": OtolithParameters,
            "otolith_y": OtolithParameters,
            "otolith_z": OtolithParameters,
            "canal_roll": CanalParameters,
            "canal_pitch": CanalParameters,
            "canal_yaw": CanalParameters,
            "thresholds": PerceptionThresholds,
        }
        for f in fields(self):
            if f.name in expected and not isinstance(getattr(self, f.name), expected[f.name]):
                raise ValueError(
                    f"VestibularParameters.{f.name}: got {getattr(self, f.name)!r}, expected "
                    f"a {expected[f.name].__name__}"
                )

    def channel(self, index: int) -> OtolithParameters | CanalParameters:
        """Parameters of channel ``index`` (0..5) in :data:`CHANNELS` order."""
        return (
            self.otolith_x,
            self.otolith_y,
            self.otolith_z,
            self.canal_roll,
            self.canal_pitch,
            self.canal_yaw,
        )[index]


# Reid, L.D. & Nahon, M.A. (1985). "Flight simulation motion-base drive algorithms: Part 1 -
# Developing and testing the equations". UTIAS Report No. 296, Institute for Aerospace
# Studies, University of Toronto ([Rei1] in Salisbury & Limebeer).
# Search status: otolith K=0.4, tau_a=13.2 s, tau_L=5.33 s, tau_S=0.66 s (same on x, y, z) and
# canal tau_L = 6.1 / 5.3 / 10.2 s (roll / pitch / yaw), tau_S=0.1 s, tau_a=30 s confirmed
# second-hand only: identical values (and the same transfer-function forms) in
# ZiGaMi/StewardPlatformEvaluation simulation/human_perception.py, which cites Murgovski's
# Chalmers MSc thesis. Not checked against the UTIAS report itself.
_RN_OTOLITH = OtolithParameters(gain=0.4, tau_lead=13.2, tau_long=5.33, tau_short=0.66)

#: Perception thresholds as commonly attributed to Reid & Nahon (1985), UTIAS Report 296:
#: specific force 0.17 (x), 0.17 (y), 0.28 (z) m/s^2; angular velocity 3.0 (roll),
#: 3.6 (pitch), 2.6 (yaw) deg/s. NOT CONFIRMED: no public source stating these values was
#: found by search; verify against the report before using them in a metric.
REID_NAHON_1985_THRESHOLDS = PerceptionThresholds(
    specific_force=(0.17, 0.17, 0.28),
    angular_velocity=(math.radians(3.0), math.radians(3.6), math.radians(2.6)),
)

#: Tilt-rate perception threshold [rad/s]: 3 deg/s. A cab tilted (roll or pitch) at a rate
#: below it is not perceived as a rotation by the semicircular canals, so tilt coordination
#: (gravity in the cab's x-y plane standing in for a sustained acceleration) goes unnoticed.
#: Sources: Groen, E.L. & Bles, W. (2004), "How to use body tilt for the simulation of linear
#: self motion", Journal of Vestibular Research 14(5), 375-385 (tilt rates up to 3 deg/s
#: not noticed); Reid & Nahon (1985), UTIAS Report 296 (the 3 deg/s tilt-rate limit of the
#: classical washout's tilt channel). Second-hand, like the thresholds above: the value is
#: the one commonly quoted from both; neither report was readable through the search.
TILT_RATE_THRESHOLD: float = math.radians(3.0)

#: Reid & Nahon (1985) vestibular model, UTIAS Report 296 ([Rei1]); see comments above for
#: which values were confirmed and how.
REID_NAHON_1985 = VestibularParameters(
    otolith_x=_RN_OTOLITH,
    otolith_y=_RN_OTOLITH,
    otolith_z=_RN_OTOLITH,
    canal_roll=CanalParameters(tau_long=6.1, tau_short=0.1, tau_adapt=30.0),
    canal_pitch=CanalParameters(tau_long=5.3, tau_short=0.1, tau_adapt=30.0),
    canal_yaw=CanalParameters(tau_long=10.2, tau_short=0.1, tau_adapt=30.0),
    thresholds=REID_NAHON_1985_THRESHOLDS,
    source=(
        "Reid L.D., Nahon M.A. (1985). Flight simulation motion-base drive algorithms: "
        "Part 1 - Developing and testing the equations. UTIAS Report 296, University of Toronto."
    ),
)


# ---------------------------------------------------------------------------------------
# Continuous-time models
# ---------------------------------------------------------------------------------------

# Two time constants closer than this (relative) are treated as an exact pole-zero
# cancellation, so that the realisation stays minimal.
_CANCEL_RTOL = 1e-9


def _series(sections: list[control.TransferFunction]) -> control.StateSpace:
    """Realise a product of first-order sections as a cascade of first-order state spaces.

    A cascade keeps the state matrix lower bidiagonal with the poles on its diagonal, which is
    far better conditioned than a companion form of the product polynomial; it is minimal
    whenever no zero of one section cancels a pole of another (the callers ensure that).
    """
    sys = control.ss(sections[0])
    for section in sections[1:]:
        sys = control.series(sys, control.ss(section))
    return sys


def otolith_ss(p: OtolithParameters) -> control.StateSpace:
    """Otolith model as a continuous SISO state space.

    Parameters
    ----------
    p : OtolithParameters
        Gain [-] and time constants [s].

    Returns
    -------
    control.StateSpace
        Minimal realisation (2 states, or 1 if ``tau_lead`` equals ``tau_long`` or
        ``tau_short``) from specific force [m/s^2] to perceived specific force [m/s^2]:
        ``K (tau_lead s + 1) / ((tau_long s + 1)(tau_short s + 1))``, strictly proper.
    """
    if not isinstance(p, OtolithParameters):
        raise ValueError(f"p: got {p!r}, expected an OtolithParameters")
    lags = [p.tau_long, p.tau_short]
    lead: float | None = p.tau_lead
    for tau in list(lags):
        if lead is not None and math.isclose(lead, tau, rel_tol=_CANCEL_RTOL):
            lags.remove(tau)
            lead = None
    sections: list[control.TransferFunction] = []
    if lead is not None:
        # Lead paired with the first lag: proper lead-lag, then the strictly proper lag.
        sections.append(control.tf([p.gain * lead, p.gain], [lags[0], 1.0]))
        sections.append(control.tf([1.0], [lags[1], 1.0]))
    else:
        sections.append(control.tf([p.gain], [lags[0], 1.0]))
    return _series(sections)


def canal_ss(p: CanalParameters) -> control.StateSpace:
    """Semicircular canal model as a continuous SISO state space.

    Parameters
    ----------
    p : CanalParameters
        Time constants [s].

    Returns
    -------
    control.StateSpace
        Minimal 3-state realisation from angular velocity [rad/s] to perceived angular
        velocity [rad/s]: ``tau_L tau_a s^2 / ((tau_L s + 1)(tau_S s + 1)(tau_a s + 1))``,
        realised as cupula high-pass ``tau_L s/(tau_L s+1)``, adaptation high-pass
        ``tau_a s/(tau_a s+1)`` and low-pass ``1/(tau_S s+1)`` in series (the double zero at
        the origin never cancels a pole, so the cascade is always minimal).
    """
    if not isinstance(p, CanalParameters):
        raise ValueError(f"p: got {p!r}, expected a CanalParameters")
    return _series(
        [
            control.tf([p.tau_long, 0.0], [p.tau_long, 1.0]),
            control.tf([p.tau_adapt, 0.0], [p.tau_adapt, 1.0]),
            control.tf([1.0], [p.tau_short, 1.0]),
        ]
    )


def _channel_indices(channels: Sequence[str | int] | None) -> tuple[int, ...]:
    """Validate a channel selection (names from :data:`CHANNELS` or indices 0..5)."""
    if channels is None:
        return tuple(range(len(CHANNELS)))
    if isinstance(channels, (str, bytes)) or not isinstance(channels, Sequence):
        raise ValueError(f"channels: got {channels!r}, expected a sequence of channel names")
    indices: list[int] = []
    for c in channels:
        if isinstance(c, str) and c in CHANNELS:
            index = CHANNELS.index(c)
        elif isinstance(c, (int, np.integer)) and not isinstance(c, bool) and 0 <= c < 6:
            index = int(c)
        else:
            raise ValueError(f"channels: got {c!r}, expected one of {CHANNELS} or 0..5")
        if index in indices:
            raise ValueError(f"channels: {CHANNELS[index]!r} selected twice")
        indices.append(index)
    if not indices:
        raise ValueError("channels: got an empty selection, expected at least one channel")
    return tuple(indices)


def _channel_ss(params: VestibularParameters, index: int) -> control.StateSpace:
    """SISO model of channel ``index`` (0..5, :data:`CHANNELS` order)."""
    p = params.channel(index)
    return otolith_ss(p) if isinstance(p, OtolithParameters) else canal_ss(p)


def vestibular_ss(
    params: VestibularParameters = REID_NAHON_1985,
    channels: Sequence[str | int] | None = None,
) -> control.StateSpace:
    """Block-diagonal vestibular model (otoliths x, y, z and canals roll, pitch, yaw).

    Parameters
    ----------
    params : VestibularParameters
        Literature parameter set, default :data:`REID_NAHON_1985`.
    channels : sequence of str or int, optional
        Subset of :data:`CHANNELS` to include, in the given order; default all six.

    Returns
    -------
    control.StateSpace
        Continuous system, inputs ``[f_x, f_y, f_z, omega_x, omega_y, omega_z]`` [m/s^2,
        rad/s], outputs the perceived quantities in the same order and units. States are
        grouped by channel (2 per otolith, 3 per canal, 15 in total); ``A`` is block
        diagonal, ``D = 0``.
    """
    if not isinstance(params, VestibularParameters):
        raise ValueError(f"params: got {params!r}, expected a VestibularParameters")
    indices = _channel_indices(channels)
    blocks = []
    states: list[str] = []
    for i in indices:
        block = _channel_ss(params, i)
        blocks.append(block)
        states += [f"{CHANNELS[i]}.x{k}" for k in range(block.nstates)]
    sys = control.append(*blocks)
    return control.ss(
        sys.A,
        sys.B,
        sys.C,
        sys.D,
        inputs=[CHANNELS[i] for i in indices],
        outputs=[OUTPUT_NAMES[i] for i in indices],
        states=states,
        name="vestibular",
    )


# ---------------------------------------------------------------------------------------
# Discrete-time stepping
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _ModalBlock:
    """Modal form of one channel of the discrete model (see ``VestibularFilter.simulate``)."""

    states: slice  # the channel's states in the full state vector
    lam: FloatArray  # discrete poles
    V: FloatArray  # eigenvectors: x_j = V q
    b: FloatArray  # V^-1 B_j
    c: FloatArray  # C_j V
    d: float  # D_jj


@dataclass(frozen=True)
class _DiscreteModel:
    """The zero-order-hold discretisation of a channel selection (``_discrete_model``)."""

    A: FloatArray
    B: FloatArray
    C: FloatArray
    D: FloatArray
    steady_state_gain: FloatArray  # x = (I - A)^-1 B u for a constant input u
    M: FloatArray  # [[A, B], [C, D]]
    modal: list[_ModalBlock] | None


@functools.lru_cache(maxsize=32)
def _discrete_model(
    dt: float, params: VestibularParameters, indices: tuple[int, ...]
) -> _DiscreteModel:
    """The discrete model of :class:`VestibularFilter`, computed once per process for each
    ``(dt, params, channels)`` (python-control's realisation and ``c2d`` cost ~0.1-0.3 s,
    paid by every FMU instance and every run otherwise); callers copy the arrays."""
    continuous = vestibular_ss(params, indices)
    discrete = control.c2d(continuous, dt, method="zoh")
    A = np.ascontiguousarray(discrete.A, dtype=np.float64)
    B = np.ascontiguousarray(discrete.B, dtype=np.float64)
    C = np.ascontiguousarray(discrete.C, dtype=np.float64)
    D = np.ascontiguousarray(discrete.D, dtype=np.float64)
    n = B.shape[0]
    # Steady state per unit constant input: x = A x + B u  <=>  x = (I - A)^-1 B u.
    gain = np.asarray(np.linalg.solve(np.eye(n) - A, B), dtype=np.float64)
    M = np.ascontiguousarray(np.block([[A, B], [C, D]]))
    return _DiscreteModel(A, B, C, D, gain, M, _modal_form(A, B, C, D, params, indices))


def _modal_form(
    A: FloatArray,
    B: FloatArray,
    C: FloatArray,
    D: FloatArray,
    params: VestibularParameters,
    indices: tuple[int, ...],
) -> list[_ModalBlock] | None:
    """Per-channel eigen-decompositions ``A_j = V_j diag(lam_j) V_j^-1`` for
    :meth:`VestibularFilter.simulate`.

    The channels are decoupled (``A`` block diagonal, one block per channel) and each is a
    cascade of real first-order sections, so all poles are real. The modal form is used
    only if every block is well conditioned (distinct poles); otherwise ``None`` and
    :meth:`VestibularFilter.simulate` falls back to the state-space recursion.
    """
    blocks: list[_ModalBlock] = []
    start = 0
    for j, i in enumerate(indices):
        size = _channel_ss(params, i).nstates
        sl = slice(start, start + size)
        start += size
        lam, V = np.linalg.eig(A[sl, sl])
        if np.iscomplexobj(lam) or np.iscomplexobj(V):
            # numpy >= 2.5 returns complex eigenpairs even for real ones: real poles
            # (imaginary parts exactly zero) are used as they are
            if np.any(np.imag(lam) != 0.0) or np.any(np.imag(V) != 0.0):
                return None
            lam, V = np.real(lam), np.real(V)
        if np.linalg.cond(V) > 1e6:
            return None
        b = np.linalg.solve(V, B[sl, j])
        c = C[j, sl] @ V
        blocks.append(_ModalBlock(sl, lam, V, b, c, float(D[j, j])))
    return blocks


class VestibularFilter:
    """Discrete-time vestibular model for fixed-step simulation and FMUs.

    The continuous model :func:`vestibular_ss` is discretised once with
    ``control.c2d(..., method="zoh")``; :meth:`step` then costs two small matrix-vector
    products on precomputed numpy arrays (no python-control objects are touched).

    Zero-order hold is used rather than Tustin because (i) co-simulation inputs are
    sample-and-hold signals, constant over a step, for which ZOH is *exact*: the discrete
    states equal the continuous ones at the sample instants (a step response matches the
    analytic one to rounding error); (ii) it maps poles exactly (``z = exp(p dt)``, stable for
    any ``dt``) and keeps the DC gain exact, so the steady state of :meth:`reset` is that of
    the continuous model; (iii) the strictly proper model stays strictly proper (``D = 0``),
    so the filter adds no algebraic loop when its output is fed back, whereas Tustin adds a
    direct feedthrough. For smooth inputs ZOH behaves like a half-sample delay, 0.5 ms at
    1 kHz, negligible against the fastest time constant of the model (0.1 s).

    Timing convention: ``y = step(u_k)`` returns the output at ``t_k`` (``y_k = C x_k + D
    u_k``) and then advances the state to ``t_{k+1}`` holding ``u_k``, as
    :func:`scipy.signal.dlsim` does.

    Parameters
    ----------
    dt : float
        Sample time [s], > 0.
    params : VestibularParameters
        Literature parameter set, default :data:`REID_NAHON_1985`.
    channels : sequence of str or int, optional
        Subset of :data:`CHANNELS` to model, in that order; default all six. Inputs and
        outputs of :meth:`step` / :meth:`simulate` then have ``len(channels)`` columns.

    Attributes
    ----------
    state : numpy.ndarray
        State vector, shape ``(n_states,)``. A plain array, so ``copy.deepcopy`` of the
        filter is a complete snapshot.
    A, B, C, D : numpy.ndarray
        Discrete-time matrices.
    """

    def __init__(
        self,
        dt: float,
        params: VestibularParameters = REID_NAHON_1985,
        channels: Sequence[str | int] | None = None,
    ) -> None:
        if isinstance(dt, bool) or not isinstance(dt, (int, float, np.floating, np.integer)):
            raise ValueError(f"dt: got {dt!r}, expected a finite sample time > 0 s")
        if not (math.isfinite(float(dt)) and float(dt) > 0.0):
            raise ValueError(f"dt: got {dt!r}, expected a finite sample time > 0 s")
        self.dt = float(dt)
        self.params = params
        self._indices = _channel_indices(channels)
        self.channels: tuple[str, ...] = tuple(CHANNELS[i] for i in self._indices)
        d = _discrete_model(self.dt, params, self._indices)
        self.A: FloatArray = d.A.copy()
        self.B: FloatArray = d.B.copy()
        self.C: FloatArray = d.C.copy()
        self.D: FloatArray = d.D.copy()
        self._steady_state_gain: FloatArray = d.steady_state_gain.copy()
        # step(): one matrix-vector product [x_{k+1}; y_k] = [[A, B], [C, D]] [x_k; u_k]
        # (a compiled kernel); that is what keeps the per-sample cost at a microsecond.
        self._M: FloatArray = d.M.copy()
        self._modal = copy.deepcopy(d.modal)
        self.state: FloatArray = np.zeros(self.B.shape[0])

    @property
    def n_states(self) -> int:
        """Number of states."""
        return int(self.A.shape[0])

    @property
    def n_channels(self) -> int:
        """Number of input (= output) channels."""
        return len(self._indices)

    def _check_input(self, u: ArrayLike, name: str) -> FloatArray:
        arr = np.ascontiguousarray(u, dtype=np.float64)
        if arr.shape != (self.n_channels,):
            raise ValueError(
                f"{name}: got shape {arr.shape}, expected ({self.n_channels},) "
                f"for channels {self.channels}"
            )
        # sum() of the 6 floats is NaN or inf iff an entry is (barring overflow past 1e308);
        # much cheaper than np.isfinite(...).all() on such a short vector.
        if not math.isfinite(sum(arr.tolist())):
            raise ValueError(f"{name}: got {arr!r}, expected finite values")
        return arr

    def reset(self, u0: ArrayLike | None = None) -> None:
        """Reset the state.

        Parameters
        ----------
        u0 : array_like, shape (n_channels,), optional
            If given, start at the steady state for this constant input [m/s^2, rad/s], so
            that e.g. ``[0, 0, 9.80665, 0, 0, 0]`` (sitting at rest) is perceived as
            ``f_z = K * 9.80665`` from the first sample, with no start-up transient.
            If omitted, start from the zero state.
        """
        if u0 is None:
            self.state = np.zeros(self.n_states)
        else:
            self.state = self._steady_state_gain @ self._check_input(u0, "u0")

    def step(self, u: ArrayLike) -> FloatArray:
        """Advance one sample.

        Parameters
        ----------
        u : array_like, shape (n_channels,)
            Input at ``t_k``: specific force [m/s^2] and/or angular velocity [rad/s] in
            :attr:`channels` order.

        Returns
        -------
        numpy.ndarray, shape (n_channels,)
            Perceived specific force [m/s^2] / angular velocity [rad/s] at ``t_k``.
        """
        return self.step_unchecked(self._check_input(u, "u"))

    def step_unchecked(self, u: FloatArray) -> FloatArray:
        """:meth:`step` without the input check, for callers whose ``u`` is known to be a
        finite float64 array of shape ``(n_channels,)`` (the Platform's cab motion)."""
        # [x_{k+1}; y_k] = M [x_k; u_k], compiled (cueing.kernels.ss_step)
        state = np.empty(self.state.shape[0])
        y: FloatArray = np.empty(u.shape[0])
        kernels.ss_step(self._M, np.ascontiguousarray(self.state), u, state, y)
        self.state = state
        return y

    def simulate(self, u: ArrayLike) -> FloatArray:
        """Run a batch of samples from the current state (same result as repeated :meth:`step`).

        Uses the modal (diagonalised) form of the discrete system with one C-level
        recursion per state when the poles are distinct, and the plain state-space recursion
        otherwise; both agree with repeated :meth:`step` to rounding error.

        Parameters
        ----------
        u : array_like, shape (N, n_channels)
            Inputs at ``t_k = t_0 + k dt`` [m/s^2, rad/s].

        Returns
        -------
        numpy.ndarray, shape (N, n_channels)
            Perceived quantities at the same instants. The filter state is advanced to
            ``t_N``, as after ``N`` calls of :meth:`step`.
        """
        U = np.asarray(u, dtype=np.float64)
        if U.ndim != 2 or U.shape[1] != self.n_channels:
            raise ValueError(
                f"u: got shape {U.shape}, expected (N, {self.n_channels}) "
                f"for channels {self.channels}"
            )
        if not np.isfinite(U).all():
            raise ValueError("u: got non-finite values, expected finite values")
        if U.shape[0] == 0:
            return np.empty((0, self.n_channels))
        if self._modal is not None:
            # Modal coordinates q = V_j^-1 x_j of each channel j: decoupled scalar recursions
            # q_i[k+1] = lam_i q_i[k] + b_i u_j[k], each run in C by scipy.signal.lfilter.
            Y = np.empty_like(U)
            x_next = np.empty(self.n_states)
            for j, blk in enumerate(self._modal):
                q0 = np.linalg.solve(blk.V, self.state[blk.states])
                q_next = np.empty_like(q0)
                y = blk.d * U[:, j]
                for i in range(q0.size):
                    q, zf = lfilter([0.0, blk.b[i]], [1.0, -blk.lam[i]], U[:, j], zi=q0[i : i + 1])
                    q_next[i] = zf[0]
                    y += blk.c[i] * q
                Y[:, j] = y
                x_next[blk.states] = blk.V @ q_next
            self.state = x_next
            return Y
        n = self.n_states
        X = np.empty((U.shape[0], n + self.n_channels))
        X[:, n:] = U
        M = self._M
        x = self.state
        for k in range(U.shape[0]):
            X[k, :n] = x
            x = M.dot(X[k])[:n]
        self.state = x.copy()
        Y = X @ self._M[n:].T
        return Y


def perceived(
    time: ArrayLike,
    specific_force: ArrayLike,
    angular_velocity: ArrayLike,
    params: VestibularParameters = REID_NAHON_1985,
) -> tuple[FloatArray, FloatArray]:
    """Perceived specific force and angular velocity for a whole time series.

    The model starts at the steady state of the first sample (a driver who has been
    sitting in that condition for a long time) and is stepped with a zero-order-hold
    :class:`VestibularFilter`.

    Parameters
    ----------
    time : array_like, shape (N,)
        Uniform, increasing time grid [s], N >= 2.
    specific_force : array_like, shape (N, 3)
        Specific force ``f = a - g`` at the head, vehicle axes [m/s^2].
    angular_velocity : array_like, shape (N, 3)
        Body angular velocity at the head, vehicle axes [rad/s].
    params : VestibularParameters
        Literature parameter set, default :data:`REID_NAHON_1985`.

    Returns
    -------
    f_perceived : numpy.ndarray, shape (N, 3)
        Perceived specific force [m/s^2].
    omega_perceived : numpy.ndarray, shape (N, 3)
        Perceived angular velocity [rad/s].
    """
    t = np.asarray(time, dtype=np.float64)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"time: got shape {t.shape}, expected (N,) with N >= 2")
    if not np.isfinite(t).all():
        raise ValueError("time: got non-finite values, expected finite values")
    steps = np.diff(t)
    dt = float((t[-1] - t[0]) / (t.size - 1))
    if not dt > 0.0 or np.max(np.abs(steps - dt)) > 1e-6 * dt:
        raise ValueError(
            f"time: got steps from {steps.min()!r} to {steps.max()!r} s, expected a uniform "
            "increasing grid (steps equal within 1e-6 relative)"
        )
    f = np.asarray(specific_force, dtype=np.float64)
    w = np.asarray(angular_velocity, dtype=np.float64)
    for name, arr in (("specific_force", f), ("angular_velocity", w)):
        if arr.shape != (t.size, 3):
            raise ValueError(f"{name}: got shape {arr.shape}, expected ({t.size}, 3)")
    u = np.hstack([f, w])
    filt = VestibularFilter(dt, params)
    filt.reset(u[0])
    y = filt.simulate(u)
    return y[:, :3], y[:, 3:]
