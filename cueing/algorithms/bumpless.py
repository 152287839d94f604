"""H-infinity bumpless-transfer filter ``Gm(s)`` of the two-filter LQG (Salisbury & Limebeer 5.3).

While the miscue controller drives the platform, the inactive LQG filter ``F(s)`` is fed
back through ``Gm``: its input becomes ``a_ref + u`` with ``u = Gm (a_out - a_sim)``, where
``a_out`` is the filter's acceleration output and ``a_sim`` the simulator acceleration demand
(the active controller's). The paper's generalised regulator (eq. 21-25) is

.. math::

    z = \\begin{bmatrix} \\lambda (a_{out} - a_{sim}) \\\\ \\beta u \\end{bmatrix},\\quad
    y = a_{out} - a_{sim},\\quad w = \\begin{bmatrix} a_{ref} \\\\ a_{sim} \\end{bmatrix},\\quad
    P = \\begin{bmatrix} \\lambda F & -\\lambda & \\lambda F \\\\ 0 & 0 & \\beta \\\\
    F & -1 & F \\end{bmatrix}.

Error weight
    The paper's constant ``lambda`` makes the problem degenerate for a washout filter:
    ``F(0) = 0`` (a cueing filter has no DC acceleration gain) and ``F(j inf)`` is tiny
    (the feedthrough), so at both ends of the frequency axis the closed loop from ``a_sim``
    to ``z_1`` is ``-lambda`` whatever ``Gm`` is. The H-infinity norm is then pinned at
    ``lambda`` and every ``Gm`` that does not amplify is optimal: ``hinfsyn`` returns
    ``gamma = lambda`` and a ``Gm`` that does not track at all (measured for the default
    filter: ``|1/(1 - F Gm)| = 1.000`` from 0.1 to 50 rad/s, see the tests). The error is
    therefore weighted by ``lambda W(s)`` with the band-pass
    ``W(s) = omega_h s / ((s + omega_l)(s + omega_h))`` (gain 1 in the band
    ``[omega_l, omega_h]`` where the miscue acceleration has its energy): the tracking the
    filter physically can do (where ``|F|`` is not negligible) is what ``gamma`` measures.
    ``beta`` weighs the (fictitious) car specific force ``u`` the filter is fed: ``|F|`` is
    0.007 at 1 rad/s for the default surge filter, so tracking needs ``|Gm|`` of several
    hundred and ``beta`` must be small (default 1e-5). Above the band tracking is worthless,
    and a constant ``beta`` that small leaves ``Gm`` unconstrained there: ``hinfsyn`` then
    returns ``Gm`` with poles near 1e7 rad/s, for the heave filter an unstable one. The
    control weight is therefore ``beta Wu(s)``, ``Wu(s) = (s/omega_h + 1)/(s/(100 omega_h) +
    1)``: ``beta`` in the band, rising to ``100 beta`` above it (this also makes ``sb10ad``
    about ten times faster, 0.2 s per design).

Synthesis and the FMUs
    :func:`design_bumpless` synthesises with python-control's ``hinfsyn`` (SLICOT ``sb10ad``
    through slycot), a few seconds per design. Slycot must never be loaded inside an FMU (its
    libgfortran corrupts the host's heap), so the designs are cached by their inputs (the
    LQG weights of the axis, the otolith model and the four H-infinity parameters): in
    memory, and in the file :data:`CACHE_FILE` next to this module, which ``build_fmu.py``
    writes into the Cueing FMU for the default parameters (:func:`write_cache`). The Cueing
    FMU sets :data:`SYNTHESIS_ALLOWED` to ``False``; a design that is not cached then raises
    :class:`BumplessDesignUnavailableError` (a ``ValueError`` naming the parameters).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import control
import numpy as np
from numpy.typing import NDArray

__all__ = [
    "CACHE_FILE",
    "SYNTHESIS_ALLOWED",
    "BumplessDesign",
    "BumplessDesignUnavailableError",
    "design_bumpless",
    "generalized_plant",
    "load_cache",
    "write_cache",
]

FloatArray = NDArray[np.float64]

#: Precomputed designs shipped with the library copy inside the Cueing FMU.
CACHE_FILE = Path(__file__).with_name("bumpless_designs.npz")

#: False inside the FMUs: never call ``hinfsyn`` (it loads slycot), use cached designs only.
SYNTHESIS_ALLOWED = True

_U_WEIGHT_RATIO = 100.0
_MEMORY: dict[str, BumplessDesign] = {}


class BumplessDesignUnavailableError(ValueError):
    """The H-infinity design is neither cached nor synthesisable in this process."""


@dataclass(frozen=True)
class BumplessDesign:
    """An H-infinity bumpless-transfer filter ``Gm`` and its certificate.

    Attributes
    ----------
    A, B, C, D : numpy.ndarray
        Continuous-time state space of ``Gm``: input ``a_out - a_sim`` [m/s^2], output ``u``
        [m/s^2] (added to the filter's car specific-force input).
    gamma : float
        H-infinity norm of the weighted closed loop ``w -> z`` achieved by ``hinfsyn``.
    key : str
        The design inputs (cache key).
    """

    A: FloatArray
    B: FloatArray
    C: FloatArray
    D: FloatArray
    gamma: float
    key: str

    def ss(self) -> control.StateSpace:
        return control.ss(self.A, self.B, self.C, self.D)


def _check(name: str, value: float, lower_open: float = 0.0) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > lower_open):
        raise ValueError(f"{name}: got {value!r}, expected a finite value > {lower_open:g}")
    return v


def generalized_plant(
    F: control.StateSpace, lam: float, beta: float, omega_low: float, omega_high: float
) -> control.StateSpace:
    """The generalised regulator ``P`` of eq. (25) with the band-pass error weight.

    Inputs ``[a_ref, a_sim, u]``, outputs ``[z1, z2, y]``; states ``[x_F (n_F), x_W (2),
    x_u (1)]`` (error weight, control-weight roll-up).
    ``F`` is the SISO LQG filter (car specific force -> platform acceleration).
    """
    lam = _check("bumpless_lambda", lam)
    beta = _check("bumpless_beta", beta)
    wl = _check("bumpless_band_low_omega", omega_low)
    wh = _check("bumpless_band_high_omega", omega_high)
    if not wh > wl:
        raise ValueError(
            f"bumpless_band_high_omega: got {omega_high!r}, expected > bumpless_band_low_omega "
            f"({omega_low!r})"
        )
    A, B, C, D = (np.asarray(m, dtype=float) for m in (F.A, F.B, F.C, F.D))
    if B.shape[1] != 1 or C.shape[0] != 1:
        raise ValueError(f"F: got {C.shape[0]} outputs, {B.shape[1]} inputs, expected SISO")
    n = A.shape[0]
    d = float(D[0, 0])
    # W(s) = wh s / ((s + wl)(s + wh)) in controllable form: xw1' = xw2, xw2' = -wl wh xw1 -
    # (wl + wh) xw2 + e, W e = wh xw2
    Aw = np.array([[0.0, 1.0], [-wl * wh, -(wl + wh)]])
    Bw = np.array([[0.0], [1.0]])
    Cw = np.array([[0.0, wh]])
    # e = y = C x + [d, -1, d] [a_ref, a_sim, u]
    Dy = np.array([[d, -1.0, d]])
    By = np.hstack([B, np.zeros((n, 1)), B])
    # beta Wu(s) u, Wu(s) = (s/wh + 1) / (s/wp + 1), wp = 100 wh: xu' = -wp xu + u,
    # Wu u = (wp/wh) u + wp (1 - wp/wh) xu
    wp = _U_WEIGHT_RATIO * wh
    Ap = np.zeros((n + 3, n + 3))
    Ap[:n, :n] = A
    Ap[n : n + 2, :n] = Bw @ C
    Ap[n : n + 2, n : n + 2] = Aw
    Ap[n + 2, n + 2] = -wp
    Bp = np.zeros((n + 3, 3))
    Bp[:n] = By
    Bp[n : n + 2] = Bw @ Dy
    Bp[n + 2, 2] = 1.0
    Cp = np.zeros((3, n + 3))
    Cp[0, n : n + 2] = lam * Cw[0]
    Cp[1, n + 2] = beta * wp * (1.0 - wp / wh)
    Cp[2, :n] = C[0]
    Dp = np.vstack([np.zeros((1, 3)), [[0.0, 0.0, beta * wp / wh]], Dy])
    return control.ss(Ap, Bp, Cp, Dp)


def _key(inputs: tuple[Any, ...]) -> str:
    # 12 significant digits: a value that went through a 16-digit text form (e.g. a
    # modelDescription start value, 0.81 -> "0.8100000000000001") keeps its key
    return (
        "(" + ", ".join(v if isinstance(v, str) else format(float(v), ".12g") for v in inputs) + ")"
    )


def load_cache(path: Path = CACHE_FILE) -> dict[str, BumplessDesign]:
    """The designs stored in ``path`` (empty if there is no file)."""
    if not path.is_file():
        return {}
    out: dict[str, BumplessDesign] = {}
    with np.load(path, allow_pickle=False) as z:
        keys = [str(k) for k in z["keys"]]
        for i, key in enumerate(keys):
            out[key] = BumplessDesign(
                z[f"A{i}"], z[f"B{i}"], z[f"C{i}"], z[f"D{i}"], float(z[f"gamma{i}"]), key
            )
    return out


def write_cache(designs: list[BumplessDesign], path: Path = CACHE_FILE) -> Path:
    """Store ``designs`` in ``path`` (an ``.npz``), readable by :func:`load_cache`."""
    arrays: dict[str, Any] = {"keys": np.array([d.key for d in designs])}
    for i, d in enumerate(designs):
        arrays.update({f"A{i}": d.A, f"B{i}": d.B, f"C{i}": d.C, f"D{i}": d.D})
        arrays[f"gamma{i}"] = np.float64(d.gamma)
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
    return path


def design_bumpless(
    F: control.StateSpace,
    lam: float,
    beta: float,
    omega_low: float,
    omega_high: float,
    key_inputs: tuple[Any, ...],
    parameter_names: str = "bumpless_lambda, bumpless_beta",
) -> BumplessDesign:
    """H-infinity bumpless-transfer filter ``Gm`` for the LQG filter ``F`` (eq. 21-25).

    Parameters
    ----------
    F : control.StateSpace
        SISO LQG filter: car specific force [m/s^2] -> platform acceleration [m/s^2].
    lam, beta : float
        Weights on the tracking error and on ``Gm``'s output (> 0).
    omega_low, omega_high : float
        Band of the error weight ``W(s)`` [rad/s], ``0 < omega_low < omega_high``.
    key_inputs : tuple of float
        The numbers ``F`` was designed from (the cache key together with the four weights).
    parameter_names : str
        Parameters named in the error raised when the design is unavailable.

    Returns
    -------
    BumplessDesign
        ``Gm`` and the achieved ``gamma``.

    Raises
    ------
    BumplessDesignUnavailableError
        If the design is not cached and synthesis is not allowed (inside an FMU).
    ValueError
        If ``hinfsyn`` fails or returns a ``Gm`` that is not stable (it runs open loop, with
        zero input, while the LQG filter is active, so it must decay by itself).
    """
    key = _key((*key_inputs, lam, beta, omega_low, omega_high))
    if key in _MEMORY:
        return _MEMORY[key]
    if not SYNTHESIS_ALLOWED:
        raise BumplessDesignUnavailableError(
            f"{parameter_names}: the H-infinity bumpless-transfer design for these values is "
            "not precomputed here (this FMU holds the designs for its default parameters and "
            "cannot run hinfsyn); keep the defaults, or run the switched LQG with the library "
            f"(cueing.algorithms) in a normal Python process"
        )
    P = generalized_plant(F, lam, beta, omega_low, omega_high)
    try:
        K, _CL, gam, _rcond = control.hinfsyn(P, 1, 1)
    except Exception as exc:  # slycot raises its own error types
        raise ValueError(
            f"{parameter_names}: got {lam!r}, {beta!r}, H-infinity synthesis failed ({exc})"
        ) from exc
    Ak, Bk, Ck, Dk = (np.array(m, dtype=float) for m in (K.A, K.B, K.C, K.D))
    design = BumplessDesign(Ak, Bk, Ck, Dk, float(gam), key)
    poles = np.linalg.eigvals(design.A) if design.A.size else np.zeros(0)
    if not (math.isfinite(design.gamma) and np.all(poles.real < 0.0)):
        raise ValueError(
            f"{parameter_names}: got {lam!r}, {beta!r}, hinfsyn returned gamma "
            f"{design.gamma!r} and Gm poles with max real part "
            f"{float(np.max(poles.real)) if poles.size else 0.0!r}, expected a finite gamma "
            "and a stable Gm"
        )
    _MEMORY[key] = design
    return design


# Read now, while this module loads: inside an FMU the library's folder may be gone later (a
# host that deletes the unpacked FMU after a run keeps the imported module for the next one).
_MEMORY.update(load_cache(CACHE_FILE))
