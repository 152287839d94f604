"""LQG optimal motion cueing (Sivan, Ish-Shalom & Huang 1982; Reid & Nahon 1985).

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

Why no tilt
    ``f_sim = a_s``: the design does not include tilt coordination. Salisbury & Limebeer
    (section 2) note that F1 braking and cornering are too fast for tilt to be useful
    (below the canal threshold the tilt takes seconds), and a tilt channel would couple
    the translational and the rotational designs (pitch changes the perceived surge
    force), which is a different (2-DOF) design.

Rotational axes
    Roll, pitch and yaw are held at ``initial_pose`` (zero rate and acceleration). An
    independent canal-based rotational LQ design would be wrong without the coupling above:
    every platform rotation tilts gravity and produces a specific-force cue (a false cue in
    surge/sway) that the otolith designs do not see. The paper's LQG (and its Figure 1) is
    the longitudinal channel only; the coupled design is left to a later issue.

Prepositioning
    The filter output is added to ``initial_pose``, to which the platform washes out. The
    paper places the LQG platform initially at the front of the workspace before braking
    (section 4.2); pass e.g. ``initial_pose=[0.1, 0, 0, 0, 0, 0]`` for that. Note that the
    hexapod's single-axis velocity limit depends on the pose (about 0.49 m/s at neutral,
    0.33 m/s at +0.2 m surge for :func:`cueing.hexapod.default_hexapod`).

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

import math
import numbers
from dataclasses import dataclass, fields

import control
import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import block_diag

from ..frames import STANDARD_GRAVITY
from ..vestibular import REID_NAHON_1985, OtolithParameters, VestibularParameters, otolith_ss
from .base import CueingAlgorithm, PlatformDemand, initial_pose_array

__all__ = [
    "LQGCueing",
    "LQGDesign",
    "LQGParameters",
    "lqg_design",
]

FloatArray = NDArray[np.float64]

_TRANSLATIONAL_AXES = ("surge", "sway", "heave")
_ROTATIONAL_AXES = ("roll", "pitch", "yaw")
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

    def __post_init__(self) -> None:
        for f in fields(self):
            name = f.name
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ValueError(f"{name}: got {value!r}, expected a real number")
            v = float(value)
            if name.endswith("_acceleration_weight"):
                ok, expected = math.isfinite(v) and v > 0.0, "a finite weight > 0"
            elif name.endswith("_shaping_omega"):
                ok, expected = math.isfinite(v) and v >= 0.0, "a finite frequency >= 0 rad/s"
            elif name.endswith("_reference_gain"):
                ok, expected = math.isfinite(v) and v >= 0.0, "a finite scale >= 0"
            else:
                ok, expected = math.isfinite(v) and v >= 0.0, "a finite weight >= 0"
            if not ok:
                raise ValueError(f"{name}: got {value!r}, expected {expected}")
        for axis in _TRANSLATIONAL_AXES:
            r3 = getattr(self, f"{axis}_displacement_weight")
            r5 = getattr(self, f"{axis}_displacement_integral_weight")
            if not r3 + r5 > 0.0:
                raise ValueError(
                    f"{axis}_displacement_weight, {axis}_displacement_integral_weight: got "
                    f"{r3!r}, {r5!r}, expected at least one > 0 (else the platform position "
                    "is not penalised and the closed loop has a pole at 0)"
                )

    def axis_weights(self, axis: str) -> tuple[float, float, float, float, float, float]:
        """``(R1, R2, R3, R4, R5, shaping_omega)`` of one translational axis."""
        if axis not in _TRANSLATIONAL_AXES:
            raise ValueError(f"axis: got {axis!r}, expected one of {_TRANSLATIONAL_AXES}")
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


class LQGCueing(CueingAlgorithm):
    """LQG optimal cueing (Sivan et al. 1982; Reid & Nahon 1985), surge, sway and heave.

    See the module docstring for the design, the washout and the discretisation.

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
        Otolith models of both drivers (``otolith_x/y/z`` for surge/sway/heave), default
        :data:`cueing.vestibular.REID_NAHON_1985`.

    Attributes
    ----------
    params : LQGParameters
        The parameters in use.
    initial_pose : numpy.ndarray of shape (6,)
        The neutral pose [m, rad].

    Notes
    -----
    Inputs per axis: ``f_x``, ``f_y``, ``f_z - g`` [m/s^2]. All state is one plain numpy
    array, so ``copy.deepcopy`` of an instance is a complete snapshot. A car at rest gives
    exactly ``initial_pose`` with zero rates and accelerations for all time. Rotational
    axes stay at ``initial_pose`` (see the module docstring).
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
        otoliths = (vestibular.otolith_x, vestibular.otolith_y, vestibular.otolith_z)
        self._designs = {
            axis: lqg_design(*params.axis_weights(axis), otolith=oto)
            for axis, oto in zip(_TRANSLATIONAL_AXES, otoliths, strict=True)
        }
        fastest = max(
            float(np.max(np.abs(np.linalg.eigvals(np.asarray(d.filter.A)))))
            for d in self._designs.values()
        )
        nyquist = math.pi / self.dt
        if fastest >= nyquist:
            raise ValueError(
                f"dt: got {self.dt!r} s (Nyquist {nyquist:.4g} rad/s), expected a sample time "
                f"whose Nyquist frequency exceeds the fastest filter pole {fastest:.4g} rad/s"
            )
        self._build_matrices()
        self.reset()

    # ------------------------------------------------------------------ construction
    def _build_matrices(self) -> None:
        """ZOH-discretise each axis filter and assemble one block-diagonal numpy system.

        Inputs ``[f_x, f_y, f_z - g]``; outputs (rows) surge, sway, heave ``[s, v, a]``.
        """
        As, Bs, Cs, Ds = [], [], [], []
        for axis in _TRANSLATIONAL_AXES:
            sysd = control.c2d(self._designs[axis].filter, self.dt, method="zoh")
            As.append(np.asarray(sysd.A, dtype=float))
            Bs.append(np.asarray(sysd.B, dtype=float))
            Cs.append(np.asarray(sysd.C, dtype=float))
            Ds.append(np.asarray(sysd.D, dtype=float))
        self._A: FloatArray = np.ascontiguousarray(block_diag(*As))
        self._B: FloatArray = np.ascontiguousarray(block_diag(*Bs))
        self._C: FloatArray = np.ascontiguousarray(block_diag(*Cs))
        self._D: FloatArray = np.ascontiguousarray(block_diag(*Ds))
        p = self.params
        self._reference_gain: FloatArray = np.array(
            [getattr(p, f"{axis}_reference_gain") for axis in _TRANSLATIONAL_AXES], dtype=float
        )

    def design(self, axis: str) -> LQGDesign:
        """The continuous design of one translational axis (gains, Riccati solution)."""
        if axis not in self._designs:
            raise ValueError(f"axis: got {axis!r}, expected one of {_TRANSLATIONAL_AXES}")
        return self._designs[axis]

    def filter_ss(self, axis: str, outputs: str = "acceleration") -> control.StateSpace:
        """The continuous LQG filter ``F(s)`` of one axis.

        Parameters
        ----------
        axis : {"surge", "sway", "heave"}
            Translational axis (the rotational axes have no filter).
        outputs : {"acceleration", "all"}
            ``"acceleration"``: SISO ``F(s)`` from car specific force [m/s^2] to platform
            acceleration demand [m/s^2]; ``"all"``: outputs ``[displacement [m], velocity
            [m/s], acceleration [m/s^2]]``.

        Returns
        -------
        control.StateSpace
            Continuous-time system (a fresh copy).
        """
        if axis in _ROTATIONAL_AXES:
            raise ValueError(
                f"axis: got {axis!r}, expected one of {_TRANSLATIONAL_AXES} (the rotational "
                "axes are held at the initial pose, see the module docstring)"
            )
        filt = self.design(axis).filter
        A, B, C, D = (np.array(m, dtype=float) for m in (filt.A, filt.B, filt.C, filt.D))
        if outputs == "acceleration":
            return control.ss(A, B, C[2:3], D[2:3])
        if outputs == "all":
            return control.ss(A, B, C, D)
        raise ValueError(f"outputs: got {outputs!r}, expected 'acceleration' or 'all'")

    def discrete_system(self, axis: str) -> control.StateSpace:
        """The discrete system one axis is stepped with (outputs ``[s, v, a]``), for tests."""
        if axis not in _TRANSLATIONAL_AXES:
            raise ValueError(f"axis: got {axis!r}, expected one of {_TRANSLATIONAL_AXES}")
        k = _TRANSLATIONAL_AXES.index(axis)
        nk = self._designs[axis].filter.nstates
        s = slice(k * nk, (k + 1) * nk)
        rows = slice(3 * k, 3 * k + 3)
        return control.ss(
            self._A[s, s], self._B[s, k : k + 1], self._C[rows, s], self._D[rows, k : k + 1],
            self.dt,
        )  # fmt: skip

    # ------------------------------------------------------------------ stepping
    def reset(self) -> None:
        """Return to the initial state: at ``initial_pose``, at rest, filters empty."""
        self._z: FloatArray = np.zeros(self._A.shape[0])

    def _advance(
        self,
        specific_force: ArrayLike,
        pose: FloatArray,
        velocity: FloatArray,
        acceleration: FloatArray,
    ) -> None:
        """One sample: write the demand into the three given (6,) arrays, advance state."""
        f = np.asarray(specific_force, dtype=float)
        if f.shape != (3,):
            raise ValueError(f"specific_force: got shape {f.shape}, expected (3,)")
        u = self._reference_gain * np.array([f[0], f[1], f[2] - STANDARD_GRAVITY])
        z = self._z
        y = self._C @ z + self._D @ u
        self._z = self._A @ z + self._B @ u
        pose[0:3] = self.initial_pose[0:3] + y[0:9:3]
        velocity[0:3] = y[1:9:3]
        acceleration[0:3] = y[2:9:3]
        pose[3:6] = self.initial_pose[3:6]
        velocity[3:6] = 0.0
        acceleration[3:6] = 0.0

    def step(
        self, specific_force: NDArray[np.float64], angular_velocity: NDArray[np.float64]
    ) -> PlatformDemand:
        """Advance one sample and return the platform demand for it.

        Parameters
        ----------
        specific_force : numpy.ndarray of shape (3,)
            Car specific force at the driver's head, vehicle axes [m/s^2].
        angular_velocity : numpy.ndarray of shape (3,)
            Car body angular velocity, vehicle axes [rad/s] (shape checked, not used).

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
        self._advance(specific_force, demand.pose, demand.velocity, demand.acceleration)
        return demand
