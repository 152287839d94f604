"""The comparison study (cueing.compare) and the paper's findings of section 4 as numbers,
on the default braking scenario and the default platform.

One comparison (NOC solve + four 6.5 s FMU-chain runs, about 45 s on 2 cores) is shared by
this module and tests/test_algorithms_fmu.py through :func:`comparison`.
"""

from __future__ import annotations

import csv
import functools
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest

from cueing.compare import (
    COLUMNS,
    COMPARISON_FILES,
    COMPARISON_SETTINGS,
    NOC_LIMIT_MARGINS,
    Comparison,
    run_comparison,
    switched_algorithms,
)
from cueing.hexapod import default_hexapod
from cueing.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
G = 9.80665


@functools.cache
def _comparison(fmu_dir: str) -> tuple[Comparison, Path]:
    out = Path(tempfile.mkdtemp(prefix="compare-"))
    scenario = load_scenario(ROOT / "scenarios" / "braking.toml")
    cmp = run_comparison(scenario, out, fmu_dir=Path(fmu_dir), progress=False, strategy="both")
    return cmp, out


@pytest.fixture(scope="session")
def comparison(fmu_dir: Path) -> tuple[Comparison, Path]:
    return _comparison(str(fmu_dir))


def test_outputs_written(comparison) -> None:
    _cmp, out = comparison
    for name in COMPARISON_FILES:
        assert (out / name).is_file() and (out / name).stat().st_size > 0
    assert not list(out.glob(".compare-*"))
    rows = list(csv.DictReader((out / "comparison.csv").open()))
    switched = list(switched_algorithms())
    assert [(r["algorithm"], r["strategy"]) for r in rows] == [
        *((a, "baseline") for a in ("classical", "lqg", "mpc", "noc")),
        *((a, "switched") for a in switched),
    ]
    assert list(rows[0]) == list(COLUMNS)
    md = (out / "comparison.md").read_text()
    assert md.count("\n| ") == 1 + len(rows)  # header + runs
    for a in ("classical", "lqg", "mpc", "noc", *(f"{a}-switched" for a in switched)):
        assert (out / a / "results.parquet").is_file() and (out / a / "metrics.json").is_file()


# (a) cost and constraints
@pytest.mark.parametrize("algorithm", ["classical", "lqg", "mpc"])
def test_noc_cost_not_above_any_other_method(comparison, algorithm) -> None:
    """Eq. (12) of every run on the same 100 Hz grid; all runs are surge-only (the
    comparison's classical washout has tilt off, COMPARISON_SETTINGS), i.e. inside the
    NOC's feasible set. Measured: NOC 907.7, MPC 918.1, classical 923.7, LQG 923.9."""
    cmp, _ = comparison
    noc = cmp.row("noc")["noc_cost"]
    assert noc <= cmp.row(algorithm)["noc_cost"]
    assert cmp.runs[algorithm].metrics["peak"]["pitch_deg"] < 0.01  # surge only
    # the chain evaluation of the NOC run agrees with the solver's own cost (0.2 %)
    assert noc == pytest.approx(cmp.noc.tracking_cost, rel=2e-3)


def test_comparison_classical_has_tilt_off() -> None:
    assert COMPARISON_SETTINGS["classical"]["classical.enable_tilt"] is False
    # and the whole stroke for every method (the NOC starts at the front stroke limit)
    assert all(s["safety.stroke_margin"] == 0.0 for s in COMPARISON_SETTINGS.values())


# (e) and (a): no actuator limit violation
@pytest.mark.parametrize("algorithm", ["classical", "lqg", "mpc", "noc"])
def test_no_actuator_limit_violation(comparison, algorithm) -> None:
    cmp, _ = comparison
    m = cmp.runs[algorithm].metrics
    assert m["n_limit_violations"] == 0
    assert m["end_stop_hits"] == 0
    assert cmp.row(algorithm)["velocity_utilisation_demand"] <= 1.0


# (b) NOC: the velocity limit, not the displacement, ends the braking cue
def test_noc_velocity_limit_before_rear_stroke_limit(comparison) -> None:
    cmp, _ = comparison
    r = cmp.noc
    hx = default_hexapod()
    u = hx.limit_utilisation(hx.leg_lengths(r.pose), hx.leg_velocities(r.pose, r.velocity))
    assert u.velocity is not None
    vel_u, stroke_u = u.velocity.max(axis=1), u.stroke.max(axis=1)
    t, v, s = r.time, r.velocity[:, 0], r.pose[:, 0]
    # "at the limit" = within 1 % of the limit the NOC was solved against (the platform
    # limit less NOC_LIMIT_MARGINS, which keep the plan inside the safety layer's envelope)
    _, vel_margin, _ = NOC_LIMIT_MARGINS
    back_sat = (v < 0.0) & (vel_u >= 0.99 * (1.0 - vel_margin))
    at_rear = (s < 0.0) & (stroke_u >= 0.99)
    assert back_sat.any() and at_rear.any()
    t_vel, t_rear = t[np.argmax(back_sat)], t[np.argmax(at_rear)]
    assert t_vel < t_rear - 0.5  # measured: 2.60 s and 3.94 s
    # held at the front limit until the onset: no lead-in; the forward top-up at the onset
    # is the last 0.27 mm of stroke (a 20 ms pulse, peak 0.07 m/s; see cueing.compare)
    assert np.all(v[t < 1.0] == 0.0)
    assert s.max() - s[0] < 5e-4


# (c) LQG false cue follows the onset at once
def test_lqg_false_cue_follows_onset_at_once(comparison) -> None:
    cmp, _ = comparison
    r = cmp.runs["lqg"].result
    t, a, fx = r["time"], r["demand.acceleration.surge"], r["car.specific_force.x"]
    k_peak = int(np.argmin(np.where(t < 1.6, a, np.inf)))
    k_sign = k_peak + int(np.argmax(a[k_peak:] > 0.0))
    assert a[k_sign] > 0.0
    assert t[k_sign] - t[k_peak] < 0.3  # measured 0.205 s
    assert fx[k_sign] < -3.0 * G  # the car still brakes hard (measured -3.9 g)


def _slowing_miscue(run, window) -> tuple[float, float]:
    """Peak forward acceleration demand while the platform moves rearward (the "miscue to
    slow the platform" of section 4.1) inside ``window`` (a mask), and its time."""
    r = run.result
    a, v, t = r["demand.acceleration.surge"], r["demand.velocity.surge"], r["time"]
    slowing = window & (a > 0.0) & (v < 0.0)
    if not slowing.any():
        return 0.0, math.nan
    k = int(np.argmax(np.where(slowing, a, -np.inf)))
    return float(a[k]), float(t[k])


def test_false_cue_magnitude_lqg_versus_noc(comparison) -> None:
    """The paper (section 4.2): the LQG miscue "immediately follows the onset cue and is of
    a higher magnitude than the NOC", whose "miscue to slow the platform is delayed until
    the braking acceleration has decreased in magnitude" (4.1). Measured on the demands (as
    the paper's Figure 1): during hard braking (car |f_x| above half its peak, 1.07-2.51 s)
    the LQG slows the platform with 0.53 m/s^2 at 1.61 s, the NOC with 0.32 m/s^2 (the
    tail of its 20 ms top-up at the onset, 1.10 s); the NOC's real slowing comes at the
    brake release, 2.06 m/s^2 at 3.17 s with the car at 0.42 of its peak, and 3.03 m/s^2
    at the rear stop (3.92 s, car at rest). On the cab specific force (servo response
    included) the top-up pulse rings to 0.58 m/s^2 in the hard-braking window, above the
    LQG's 0.53: the NOC's false cues are short and placed where eq. (12) makes them
    cheap, not small everywhere (see peak_false_cue_cab in the table)."""
    cmp, _ = comparison
    fx = cmp.runs["noc"].result["car.specific_force.x"]
    hard = fx < 0.5 * fx.min()
    lqg, t_lqg = _slowing_miscue(cmp.runs["lqg"], hard)
    noc, _ = _slowing_miscue(cmp.runs["noc"], hard)
    assert 0.4 < lqg < 0.7 and t_lqg < 1.8  # 0.53 m/s^2 at 1.61 s
    assert noc < 0.75 * lqg  # 0.32 m/s^2
    # the NOC's slowing is deferred until the braking has decreased
    whole = np.ones_like(hard)
    peak, t_peak = _slowing_miscue(cmp.runs["noc"], whole & ~hard)
    assert peak > 3.0 * lqg and t_peak > 3.0
    assert cmp.runs["noc"].metrics["safety"]["active_samples"] == 0


# (d) MPC stroke use
def test_mpc_uses_nearly_the_full_stroke(comparison) -> None:
    """The comparison's MPC (constant reference of eq. (5), Hp = Hu = 0.4 s) uses 96 % of
    the rearward excursion from its prepositioned start and reaches the velocity limit; the
    library default horizons (1.2 s / 0.8 s) use 60 % (tests/test_mpc.py)."""
    cmp, _ = comparison
    r = cmp.runs["mpc"].result
    s = r["demand.pose.surge"]
    rear = default_hexapod().single_axis_excursion(0, -1)
    used = (s[0] - s.min()) / (s[0] - rear)
    assert 0.9 < used <= 1.0  # measured 0.963
    assert cmp.row("mpc")["velocity_utilisation_demand"] > 0.95
    assert cmp.row("mpc")["stroke_utilisation_demand"] > 0.9
    assert not math.isnan(cmp.row("mpc")["correlation"])


# ------------------------------------------------------------------ issue 4: switched strategy
@pytest.mark.parametrize(("algorithm", "factor"), [("lqg", 0.95), ("mpc", 0.8), ("noc", 0.2)])
def test_switched_strategy_lowers_the_miscue_and_keeps_the_onset(
    comparison, algorithm, factor
) -> None:
    """Section 5 on the default braking, each method against its own baseline: smaller
    peak miscue (measured: LQG 0.53 -> 0.47, MPC 1.99 -> 1.23, NOC 3.03 -> 0.48 m/s^2; the
    switched MPC's peak is its washout back to the front at 5.9 s, its slowing during the
    braking peaks at 0.23 m/s^2), onset RMS error over the first 0.5 s of braking within
    10 % (LQG 10.91 -> 10.91, MPC 10.89 -> 10.91, NOC 11.17 -> 10.89 m/s^2), no limit
    violation."""
    cmp, _ = comparison
    base, sw = cmp.row(algorithm), cmp.row(algorithm, "switched")
    assert sw["peak_miscue"] < factor * base["peak_miscue"]
    assert sw["onset_rms_error"] <= 1.1 * base["onset_rms_error"]
    assert sw["n_limit_violations"] == 0
    assert cmp.run(algorithm, "switched").metrics["end_stop_hits"] == 0
    assert math.isnan(base["first_switch_time"]) and math.isfinite(sw["first_switch_time"])


def test_switched_workspace_use(comparison) -> None:
    """Largest surge excursion over the stroke left from the start. The switched LQG goes
    further back than its baseline (0.87 against 0.81 of the rearward stroke; 0.209 and
    0.195 m from neutral); the NOC uses all of it in both (front to rear limit: it cannot
    use more); the switched MPC 0.99 against 0.96 (the baseline reaches its 0.96 only
    after the braking, 0.86 during it; the switched MPC 0.96 during it). The switched MPC
    needs the acceleration cost in its miscue phase for this: with the paper's unchanged
    cost its 1.0 s miscue horizon stops the platform mid-stroke (0.70, measured; "if the
    prediction horizon is too long during the miscue phase then the platform will not
    fully utilise the workspace"; tests/test_phases.py)."""
    cmp, _ = comparison
    used = {
        (a, st): cmp.row(a, st)["excursion_used"]
        for a in ("lqg", "mpc", "noc")
        for st in ("baseline", "switched")
    }
    assert used["lqg", "switched"] > used["lqg", "baseline"]
    assert used["noc", "switched"] >= used["noc", "baseline"] - 1e-3 > 0.99
    assert used["mpc", "switched"] > used["mpc", "baseline"] > 0.9


def test_switched_noc_false_cue_against_the_kinematic_bound(comparison) -> None:
    """The paper's switched NOC has a false cue of about 2 m/s^2; ours is 0.48 m/s^2 (peak
    deceleration of the rearward platform). The smallest constant deceleration that stops
    the platform inside the stroke from its state at the switch (1.5 s: 0.35 m/s, 0.39 m of
    stroke left) is v^2/(2d) = 0.156 m/s^2; the optimum spends 3.0 times that, because it
    also has to end at rest at the rear and its cost weighs the acceleration, not its
    peak."""
    cmp, _ = comparison
    row = cmp.row("noc", "switched")
    assert row["peak_miscue"] <= 2.0
    t_s = cmp.noc_switched.parameters["switch_time"]  # braking onset (1.005 s) + 0.5 s
    assert row["first_switch_time"] == pytest.approx(t_s, abs=1.5e-3)
    bound = row["miscue_lower_bound"]
    assert 0.1 < bound < row["peak_miscue"] < 4.0 * bound
    # the bound from the NOC solution itself (100 Hz grid) agrees with the chain's
    r = cmp.noc_switched
    k = int(np.argmin(np.abs(r.time - t_s)))
    rear = default_hexapod().single_axis_excursion(0, -1)
    assert r.velocity[k, 0] ** 2 / (2 * (r.pose[k, 0] - rear)) == pytest.approx(bound, rel=0.02)
    assert r.parameters["cost"] == "switched"


def test_comparison_switched_figure_and_phase_output(comparison) -> None:
    cmp, out = comparison
    assert (out / "comparison_switched.png").stat().st_size > 10_000
    phase = cmp.run("mpc", "switched").result["phase"]
    assert set(np.unique(phase)) == {0, 1}
    assert np.all(cmp.run("mpc").result["phase"] == 0)
