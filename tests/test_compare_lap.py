"""The six-DOF comparison on lap segments (issue 11, items 5 and 6): ``cueing compare`` on a
``source = "lap"`` scenario runs classical (tilt), LQG (six DOF), MPC with and without the
lap preview (six DOF) and the six-DOF NOC through the FMU chain.

The fast test runs the built-in lap's sweeper (:data:`cueing.compare.LAP_SEGMENTS`,
4.5 s: straight, 3.9 g corner, straight) with the segments' short NOC windows; the others
(the built-in chicane and the three real circuits) are marked slow. The findings of item 6
are asserted per segment with margins, as they were measured: a finding that does not hold
on a segment is asserted not to hold (the README says so with the numbers, written by
:func:`cueing.doctext.lap_findings_block`).
"""

from __future__ import annotations

import csv
import functools
import math
import tempfile
from pathlib import Path

import pytest

from cueing.compare import (
    LAP_CHANNELS,
    LAP_COMPARISON_FILES,
    LAP_RUNS,
    LAP_SEGMENTS,
    SEGMENT_NOC,
    run_comparison,
)
from cueing.doctext import DOC_FILES, PREVIEW_FACTOR, lap_findings_block, lap_nothing_cost
from cueing.io import track_data_dir
from cueing.scenario import load_scenario

#: Relative margins of the findings' comparisons [-]: a finding holds when it holds by at
#: least this much, fails when it fails by at least this much; closer is a test failure
#: (too close to call on this segment: say so instead).
#: The lateral RMS errors of all methods are within about 1 % of each other (a 3-4 g corner
#: is mostly beyond any platform), hence the small RMS margin.
#: The LQG (LAP_TUNING) against the classical washout, through the chain, as measured
#: (docs/lqg-six-dof.md, "Lap tuning, before and after"): RMS lower by 0.30 % (sweeper),
#: 0.48 % (chicane), 1.1 % (Monza), 1.6 % (Catalunya), 0.07 % (Suzuka: both tilt at the
#: 3 deg/s limit to ~12 deg through the 3.9 g corner); correlation higher by 0.048 to 0.37.
#: Both are causal filters without a solver, so their chain results repeat exactly; the
#: margins guard against a change of either, not against run-to-run noise.
COST_MARGIN = 0.002
RMS_MARGIN = 0.0005
CORR_MARGIN = 0.01
#: Tolerance on the tilt rate of the LQG and the MPC through the chain [-]: the demand's
#: rate is the LQG's limiter's / the MPC's rate rows' (<= 3 deg/s to rounding, the safety
#: layer idle); the perceived roll and pitch rates of the achieved motion (canal model of
#: the platform's servo-tracked pose and the yaw cue's share) measured at most 3.000 deg/s
#: for the LQG with its perceived-rate bound (4.09 without it on Catalunya) and 3.021 for
#: the MPC with its perceived tilt-rate rows (Monza; 5.38 without them: rows sampled every
#: 40 ms), 1 % for the servo's tracking and the sampling.
TILT_RATE_TOLERANCE = 0.01

#: The findings as measured on each segment (True: holds; False: does not, see README).
#: Keys: NOC lowest cost through the chain, the NOC's plan (its own solution) lower than
#: every causal run, MPC + preview within 1.2x of the NOC, MPC beats the classical lateral
#: RMS, MPC beats its lateral correlation, same for the LQG.
#: The MPC rows are those of its ``LAP_TUNING`` (heave held, perceived tilt-rate rows,
#: reference decaying without preview, the tail's trust region; docs/mpc-6dof.md, "Lap
#: tuning"), planned inside the Cueing FMU's stroke envelope. With the held reference
#: (eq. 5) the MPC beat the classical washout in both only on Catalunya; before the tail's
#: trust region only a decay of 0.9 s beat it on every segment with the layer idle; with
#: the trust region every decay time of 0.5-1 s does (benchmarks/results/
#: mpc_decay_sweep.json), the margins are in the README block.
#: ``noc_lowest`` was None (not reproducible) before the NOC's singularity constraint: its
#: plan passed near-singular poses and the safety layer's holds of two solves' replays
#: differed (sweeper: 2630.0 and 2721.2 through the chain). With the constraint (six
#: leading minors, docs/noc6.md) the layer holds no sample for the singularity margin and
#: the chain delivers the plan; measured at the end of the session on all five segments
#: (benchmarks/lap_findings.py, the README block; every assertion below held): NOC through
#: the chain / MPC + preview sweeper 2623.6 / 2643.0, chicane 1086.9 / 1094.9, Monza
#: 1801.3 / 1822.4, Catalunya 2180.4 / 2216.3, Suzuka 2760.0 / 2796.5.
EXPECTED: dict[str, dict[str, bool | None]] = {
    "sweeper": {
        "noc_lowest": True,
        "noc_planned_lowest": True,
        "preview_within": True,
        "mpc_rms": True,
        "mpc_corr": True,
        "lqg_rms": True,
        "lqg_corr": True,
    },
    "chicane": {
        "noc_lowest": True,
        "noc_planned_lowest": True,
        "preview_within": True,
        "mpc_rms": True,
        "mpc_corr": True,
        "lqg_rms": True,
        "lqg_corr": True,
    },
    "monza": {
        "noc_lowest": True,
        "noc_planned_lowest": True,
        "preview_within": True,
        "mpc_rms": True,
        "mpc_corr": True,
        "lqg_rms": True,
        "lqg_corr": True,
    },
    "catalunya": {
        "noc_lowest": True,
        "noc_planned_lowest": True,
        "preview_within": True,
        "mpc_rms": True,
        "mpc_corr": True,
        "lqg_rms": True,
        "lqg_corr": True,
    },
    "suzuka": {
        "noc_lowest": True,
        "noc_planned_lowest": True,
        "preview_within": True,
        "mpc_rms": True,
        "mpc_corr": True,
        "lqg_rms": True,
        "lqg_corr": True,
    },
}


@functools.cache
def lap_study(name: str, fmu_dir: str) -> Path:
    """The lap comparison of segment ``name`` (once per session), its output folder."""
    seg = LAP_SEGMENTS[name]
    if seg.circuit and track_data_dir() is None:
        pytest.skip("no circuit files (shared/data/tracks or CUEING_TRACK_DATA)")
    d = Path(tempfile.mkdtemp(prefix=f"lapcmp-{name}-"))
    path = d / f"{name}.toml"
    path.write_text(seg.scenario_text(f"lap-{name}", SEGMENT_NOC))
    run_comparison(load_scenario(path), d / "out", fmu_dir=Path(fmu_dir), progress=False)
    return d / "out"


@pytest.fixture(scope="module")
def sweeper(fmu_dir: Path) -> Path:
    return lap_study("sweeper", str(fmu_dir))


def _rows(out: Path) -> dict[str, dict[str, str]]:
    with open(out / "comparison.csv") as fh:
        return {r["algorithm"]: r for r in csv.DictReader(fh)}


def test_lap_outputs(sweeper: Path) -> None:
    out = sweeper
    for name in LAP_COMPARISON_FILES:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert not list(out.glob(".compare-*"))
    rows = _rows(out)
    assert list(rows) == list(LAP_RUNS)
    for label, r in rows.items():
        for ch in LAP_CHANNELS:
            for k in ("rms_perceived_error", "peak_false_cue"):
                assert math.isfinite(float(r[f"{k}_{ch}"])), (label, k, ch)
        for ch in ("x", "y", "yaw"):  # roll/pitch: the lap car does not roll or pitch
            assert math.isfinite(float(r[f"correlation_{ch}"])), (label, ch)
        assert math.isfinite(float(r["noc_cost"]))
    html = (out / "comparison.html").read_text()
    for label in LAP_RUNS:
        assert label in html
    # the segment is the scenario's time span, not the lap's start
    t0 = LAP_SEGMENTS["sweeper"].start
    assert f"{t0:.2f}" in (out / "comparison.html").read_text()


def _check_findings(name: str, out: Path) -> None:
    rows = _rows(out)

    def v(run: str, col: str) -> float:
        return float(rows[run][col])

    exp = EXPECTED[name]
    cost = {r: v(r, "noc_cost") for r in rows}
    others = min(c for r, c in cost.items() if r != "noc")
    # NOC lowest six-channel cost, by the margin (or the other way)
    if exp["noc_lowest"] is True:
        assert cost["noc"] < (1 - COST_MARGIN) * others, cost
    elif exp["noc_lowest"] is False:
        assert cost["noc"] > (1 + COST_MARGIN) * others, cost
    planned = v("noc", "planned_cost")
    if exp["noc_planned_lowest"]:
        assert planned < (1 - COST_MARGIN) * others, (planned, cost)
    else:
        assert planned > (1 + COST_MARGIN) * others, (planned, cost)
    ratio = cost["mpc-preview"] / cost["noc"]
    assert (ratio <= PREVIEW_FACTOR * (1 - COST_MARGIN)) == exp["preview_within"], ratio
    # the NOC's plan does better than doing nothing (the idle platform's cost)
    assert planned < lap_nothing_cost(out)
    for run in ("mpc", "lqg"):
        rms, rms_c = v(run, "rms_perceived_error_y"), v("classical", "rms_perceived_error_y")
        if exp[f"{run}_rms"] is True:
            assert rms < (1 - RMS_MARGIN) * rms_c, (run, rms, rms_c)
        elif exp[f"{run}_rms"] is False:
            assert rms > (1 + RMS_MARGIN) * rms_c, (run, rms, rms_c)
        corr, corr_c = v(run, "correlation_y"), v("classical", "correlation_y")
        if exp[f"{run}_corr"] is True:
            assert corr > corr_c + CORR_MARGIN, (run, corr, corr_c)
        elif exp[f"{run}_corr"] is False:
            assert corr < corr_c - CORR_MARGIN, (run, corr, corr_c)
    # the MPC plans inside the safety layer's envelope (stroke margin, heave held off the
    # singular poses): the layer never changes its demand (before: 444-4596 samples)
    for run in ("mpc", "mpc-preview"):
        assert int(rows[run]["safety_active_samples"]) == 0, run
    # the NOC's replay is never held off a near-singular pose (its singularity constraint)
    assert int(rows["noc"]["safety_singularity_samples"]) == 0
    for run, r in rows.items():
        assert int(r["n_limit_violations"]) == 0, run
        assert int(r["n_achieved_limit_violations"]) == 0, run
        assert int(r["end_stop_hits"]) == 0, run
    for run in ("lqg", "mpc", "mpc-preview"):
        _check_tilt_rate(out, run)


def _check_tilt_rate(out: Path, run: str) -> None:
    """A run's tilt rate through the chain: demanded within the 3 deg/s threshold, and
    perceived by the simulator driver (canals) within it (TILT_RATE_TOLERANCE)."""
    import numpy as np

    from cueing.fileio import read_results
    from cueing.vestibular import TILT_RATE_THRESHOLD

    res = read_results(out / run / "results.parquet")
    demand = max(float(np.max(np.abs(res[f"demand.velocity.{a}"]))) for a in ("roll", "pitch"))
    perceived = max(float(np.max(np.abs(res[f"sim.perceived_angular_velocity.{a}"]))) for a in "xy")
    assert demand <= TILT_RATE_THRESHOLD * (1 + 1e-9), (run, np.degrees(demand))
    assert perceived <= TILT_RATE_THRESHOLD * (1 + TILT_RATE_TOLERANCE), (
        run,
        np.degrees(perceived),
    )


def test_lap_findings_sweeper(sweeper: Path) -> None:
    _check_findings("sweeper", sweeper)


def test_lap_findings_rows_in_readme(sweeper: Path) -> None:
    """The sweeper's rows of the README's findings tables are those of a fresh run (the
    whole block, all segments: tests marked slow)."""
    block = lap_findings_block({"sweeper": sweeper})
    readme = DOC_FILES[0].read_text(encoding="utf-8")
    mine = [line for line in block.splitlines() if line.startswith("| built-in lap: 250 m")]
    theirs = [line for line in readme.splitlines() if line.startswith("| built-in lap: 250 m")]
    assert len(mine) == len(theirs) == 2
    # the cost table's NOC cells (its cost through the chain, MPC + preview / NOC) vary
    # between solves (EXPECTED): compared without them
    assert _without_noc(mine[0]) == _without_noc(theirs[0]), (mine[0], theirs[0])
    assert mine[1] == theirs[1], "README lap findings row differs from a fresh run"


def _without_noc(cost_row: str) -> list[str]:
    cells = cost_row.split("|")
    return cells[:-3] + cells[-1:]


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in LAP_SEGMENTS if n != "sweeper"])
def test_lap_findings_slow(name: str, fmu_dir: Path) -> None:
    _check_findings(name, lap_study(name, str(fmu_dir)))


@pytest.mark.slow
def test_lap_findings_block_in_readme(fmu_dir: Path) -> None:
    from cueing.doctext import replace_blocks

    block = lap_findings_block({n: lap_study(n, str(fmu_dir)) for n in LAP_SEGMENTS})
    readme = DOC_FILES[0].read_text(encoding="utf-8")
    fresh = replace_blocks(readme, {"lap-findings": block}, keep_unknown=True)
    # the lateral table and every causal number equal; the NOC's vary between solves
    table = [ln for ln in block.splitlines() if ln.startswith("| ") and "RMS" not in ln]
    for line in table:
        if line.count("|") == 9:  # the cost table
            assert any(_without_noc(line) == _without_noc(r) for r in readme.splitlines())
        else:
            assert line in readme, line
    assert fresh.count("\n") == readme.count("\n")


def test_segment_motion_is_the_chain_span(tmp_path: Path) -> None:
    """A lap segment's NOC motion is the lap cut at [start_time, stop_time] (what the
    Vehicle FMU gives the chain over that span); a start off the NOC grid is refused."""
    import numpy as np

    from cueing.compare import noc_motion, solve_scenario_noc
    from cueing.lap import default_track, lap_motion
    from cueing.scenario import ScenarioError

    seg = LAP_SEGMENTS["sweeper"]
    path = tmp_path / "seg.toml"
    path.write_text(seg.scenario_text("seg"))
    m = noc_motion(load_scenario(path))
    assert m.time[0] == pytest.approx(seg.start, abs=1e-9)
    assert m.time[-1] == pytest.approx(seg.stop, abs=1e-9)
    full = lap_motion(default_track(), load_scenario(path).lap_setup()[1], laps=1, dt=0.001)
    k = int(np.argmin(np.abs(np.asarray(full.time) - seg.start)))
    np.testing.assert_array_equal(m.specific_force[0], full.specific_force[k])
    path.write_text(seg.scenario_text("seg").replace("start_time = 33.8", "start_time = 33.805"))
    with pytest.raises(ScenarioError, match=r"start_time: got 33\.805"):
        solve_scenario_noc(load_scenario(path))


def test_scenario_file_is_the_ci_segment() -> None:
    """scenarios/lap_segment.toml (the README's figure) is the sweeper of the findings."""
    s = load_scenario(Path(__file__).resolve().parent.parent / "scenarios" / "lap_segment.toml")
    seg = LAP_SEGMENTS["sweeper"]
    assert (s.start_time, s.stop_time, s.noc) == (seg.start, seg.stop, SEGMENT_NOC)
    assert s.lap_setup() is not None and not s.parameters["Vehicle"].get("lap.track_file")
