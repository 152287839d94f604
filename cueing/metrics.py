"""Cueing-quality figures and actuator-constraint checks of a run.

The figures are the objective metrics of the motion-cueing literature, computed per channel
(three perceived specific-force axes, three perceived angular-velocity axes, and the cab's
specific force): the root-mean-square error, the Pearson correlation coefficient and the
delay estimated by cross-correlation, as used to rate cueing algorithms objectively by
Casas et al. (2015, "Motion-cuing algorithms: characterization of users' perception",
Human Factors 57(1)), who found the correlation and delay to predict users' ratings best,
and by Grottoli et al. (2019, "Objective evaluation of prediction strategies for
optimization-based motion cueing", Simulation 95(8)); and false-cue measures in the sense of
Salisbury & Limebeer (§4-5: a cue in the wrong direction, e.g. "the miscue achieves a
maximum value of 2 m/s²") with the perception thresholds of Reid & Nahon (1985). (The
citations name the sources of the definitions; the formulas below are ours and are what the
tests check.)

Definitions (per channel; ``c`` = car signal, ``s`` = simulator signal, both sampled on the
same uniform grid of step ``h``, ``N`` samples):

* error ``e = s - c``; ``rms_error = sqrt(mean(e^2))``, ``peak_error = max|e|``,
  ``mean_absolute_error = mean(|e|)``;
* ``correlation``: Pearson correlation coefficient of ``s`` and ``c`` (NaN if either is
  constant). It measures the *shape* only: a simulator cue that is the car's scaled by a
  positive gain has correlation 1. A high-pass (washout) cue of a sustained car input is
  positive at the onset and negative afterwards, while the platform returns: over a long
  sustained braking its correlation with the car is small or negative;
* ``delay`` [s]: the lag ``k h``, ``|k| <= round(max_lag / h)``, maximising the
  cross-correlation ``r(k) = sum_i c0[i] s0[i + k]`` of the mean-removed signals (positive
  when the simulator lags the car, negative when it leads, as a washout's phase lead can).
  A maximum *on the edge* of the window, or a non-positive maximum, is no delay estimate:
  ``delay`` is NaN and ``delay_found`` False ("not found"), never the window edge;
* false cue: the simulator cue where it points the *wrong way*: ``|s|`` where ``s*c < 0``, or
  where the car gives no perceptible cue (``|c| < threshold``) but the simulator does
  (``|s| > threshold``). ``peak_false_cue`` is its maximum, ``false_cue_duration`` [s] the
  time it spends above ``threshold``, ``rms_false_cue`` its root-mean-square over the run.

The paper's figures of false cue are on the platform's specific force; the same definitions
are applied to the perceived (vestibular) signals.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "AxisMetrics",
    "LimitViolation",
    "axis_metrics",
    "check_limits",
    "estimate_delay",
    "false_cue",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class AxisMetrics:
    """Cueing-quality figures of one axis (units of the signal, time in [s])."""

    rms_error: float
    peak_error: float
    correlation: float
    delay: float  # NaN when not found (see delay_found)
    peak_false_cue: float
    false_cue_duration: float
    mean_absolute_error: float = float("nan")
    delay_found: bool = False
    rms_false_cue: float = float("nan")

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


@dataclass(frozen=True)
class LimitViolation:
    """The first and worst excursion of one leg beyond one limit."""

    leg: int  # 1..6
    limit: str  # "stroke_min", "stroke_max", "velocity" or "acceleration"
    limit_value: float
    first_time: float
    worst_time: float
    worst_value: float
    n_samples: int

    def as_dict(self) -> dict[str, float | int | str]:
        return asdict(self)


def false_cue(car: ArrayLike, sim: ArrayLike, threshold: float) -> FloatArray:
    """Magnitude of the simulator's wrong-way cue at each sample (0 where there is none)."""
    c = np.asarray(car, dtype=float)
    s = np.asarray(sim, dtype=float)
    wrong_way = (s * c) < 0.0
    spurious = (np.abs(c) < threshold) & (np.abs(s) > threshold)
    return np.where(wrong_way | spurious, np.abs(s), 0.0)


def axis_metrics(
    car: ArrayLike, sim: ArrayLike, dt: float, threshold: float, max_lag: float = 0.5
) -> AxisMetrics:
    """Cueing-quality figures of one axis; see the module docstring for definitions."""
    c = np.asarray(car, dtype=float)
    s = np.asarray(sim, dtype=float)
    if c.shape != s.shape or c.ndim != 1 or c.size < 2:
        raise ValueError(f"car, sim: got shapes {c.shape}, {s.shape}, expected equal 1-D (N>=2)")
    if not (dt > 0):
        raise ValueError(f"dt: got {dt!r}, expected > 0 s")
    e = s - c
    # "Constant" tested exactly (all samples equal): np.std of a constant such as 0.1 or g
    # is ~1e-17..1e-15, not 0, because the mean is rounded; that gave a correlation of 0.0
    # and a delay chosen from round-off instead of NaN.
    varies = bool(np.ptp(c) > 0 and np.ptp(s) > 0)
    corr = float(np.corrcoef(c, s)[0, 1]) if varies else float("nan")
    n_lag = min(round(max_lag / dt), c.size - 1)
    delay, found = estimate_delay(c, s, n_lag) if varies else (None, False)
    fc = false_cue(c, s, threshold)
    return AxisMetrics(
        rms_error=float(np.sqrt(np.mean(e * e))),
        peak_error=float(np.max(np.abs(e))),
        correlation=corr,
        delay=float("nan") if delay is None else delay * dt,
        peak_false_cue=float(fc.max()),
        false_cue_duration=float(np.count_nonzero(fc > threshold)) * dt,
        mean_absolute_error=float(np.mean(np.abs(e))),
        delay_found=found,
        rms_false_cue=float(np.sqrt(np.mean(fc * fc))),
    )


def estimate_delay(car: ArrayLike, sim: ArrayLike, n_lag: int) -> tuple[int | None, bool]:
    """Lag in samples (``|k| <= n_lag``) maximising the cross-correlation of the
    mean-removed signals, and whether it is an estimate: ``(None, False)`` when the
    maximum lies on the window edge ``|k| = n_lag`` or is not positive (module docstring).
    """
    c = np.asarray(car, dtype=float)
    s = np.asarray(sim, dtype=float)
    n = c.size
    if n_lag < 1:
        raise ValueError(f"n_lag: got {n_lag!r}, expected >= 1 sample")
    c0 = c - c.mean()
    s0 = s - s.mean()
    lags = np.arange(-n_lag, n_lag + 1)
    xc = np.array(
        [np.dot(c0[: n - k], s0[k:]) if k >= 0 else np.dot(c0[-k:], s0[: n + k]) for k in lags]
    )
    i = int(np.argmax(xc))
    if abs(int(lags[i])) == n_lag or not xc[i] > 0.0:
        return None, False
    return int(lags[i]), True


def check_limits(
    time: ArrayLike,
    length: ArrayLike,
    velocity: ArrayLike,
    acceleration: ArrayLike,
    min_length: float,
    max_length: float,
    max_velocity: float,
    max_acceleration: float,
    tolerance: float = 1e-9,
) -> list[LimitViolation]:
    """Every (leg, limit) pair that the leg signals (N, 6) exceed, with first and worst time.

    ``tolerance`` [relative] absorbs round-off of a signal that rides exactly on a limit.
    """
    t = np.asarray(time, dtype=float)
    signals = {
        "stroke_min": (np.asarray(length, dtype=float), min_length, -1.0),
        "stroke_max": (np.asarray(length, dtype=float), max_length, +1.0),
        "velocity": (np.abs(np.asarray(velocity, dtype=float)), max_velocity, +1.0),
        "acceleration": (np.abs(np.asarray(acceleration, dtype=float)), max_acceleration, +1.0),
    }
    out: list[LimitViolation] = []
    for limit, (x, bound, sign) in signals.items():
        if x.ndim != 2 or x.shape[0] != t.size:
            raise ValueError(f"{limit}: got shape {x.shape}, expected ({t.size}, n_legs)")
        excess = sign * (x - bound) - tolerance * abs(bound)
        for j in range(x.shape[1]):
            bad = np.flatnonzero(excess[:, j] > 0)
            if bad.size:
                worst = bad[np.argmax(excess[bad, j])]
                out.append(
                    LimitViolation(
                        leg=j + 1,
                        limit=limit,
                        limit_value=float(bound),
                        first_time=float(t[bad[0]]),
                        worst_time=float(t[worst]),
                        worst_value=float(x[worst, j]),
                        n_samples=int(bad.size),
                    )
                )
    return out
