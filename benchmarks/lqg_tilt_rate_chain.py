"""The LQG's tilt rate through the FMU chain on the five lap segments of the findings
(:data:`cueing.compare.LAP_SEGMENTS`), with the classical washout beside it.

Per segment, ``classical`` and ``lqg`` (``LAP_TUNING``) of :data:`cueing.compare.LAP_RUNS`
run through the FMU chain (:func:`cueing.compare.run_lap_comparison`, the same runs as the
README's lap findings, without the MPC and NOC). Per run: the largest roll/pitch rate that
leaves the Cueing FMU (``demand.velocity.roll/pitch``, after the safety layer), the largest
roll/pitch rate the simulator driver's canals perceive (``sim.perceived_angular_velocity
.x/y``: the canal model of the platform's achieved motion, the yaw cue's share at a tilt
included), both in deg/s and as a fraction of the 3 deg/s threshold
(:data:`cueing.vestibular.TILT_RATE_THRESHOLD`), the samples on which the safety layer
changed the demand, and the lateral RMS error and correlation::

    python benchmarks/lqg_tilt_rate_chain.py OUT [--segments sweeper ...] [--json FILE]

About 1-2 min of CPU per segment (both runs). docs/lqg-six-dof.md quotes
``--json benchmarks/results/lqg_tilt_rate_chain.json``.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np
from results_json import write_results

from cueing.compare import LAP_SEGMENTS, run_lap_comparison
from cueing.fileio import read_results
from cueing.scenario import load_scenario
from cueing.vestibular import TILT_RATE_THRESHOLD


def tilt_rates(results_file: Path) -> dict[str, float]:
    """Largest demanded and perceived roll/pitch rate of a run [deg/s]."""
    res = read_results(results_file)
    demand = max(float(np.max(np.abs(res[f"demand.velocity.{a}"]))) for a in ("roll", "pitch"))
    perc = max(float(np.max(np.abs(res[f"sim.perceived_angular_velocity.{a}"]))) for a in "xy")
    return {
        "demand_deg_s": math.degrees(demand),
        "perceived_deg_s": math.degrees(perc),
        "demand_ratio": demand / TILT_RATE_THRESHOLD,
        "perceived_ratio": perc / TILT_RATE_THRESHOLD,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", type=Path, help="folder for the runs (OUT/<segment>/)")
    ap.add_argument("--segments", nargs="*", default=list(LAP_SEGMENTS), help="default: all five")
    ap.add_argument("--json", type=Path, default=None, help="write the figures here")
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    segments: dict[str, Any] = {}
    print("| segment | run | demanded [deg/s] | perceived [deg/s] | layer active | "
          "lateral RMS | lateral r |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for name in args.segments:
        d = args.out / name
        d.mkdir(parents=True, exist_ok=True)
        path = d / f"{name}.toml"
        path.write_text(LAP_SEGMENTS[name].scenario_text(f"lap-{name}"))
        comp = run_lap_comparison(load_scenario(path), d, progress=False, runs=("classical", "lqg"))
        seg: dict[str, Any] = {}
        for row in comp.rows:
            run = row["algorithm"]
            fig = tilt_rates(d / run / "results.parquet")
            fig.update(
                safety_active_samples=int(row["safety_active_samples"]),
                rms_y=float(row["rms_perceived_error_y"]),
                correlation_y=float(row["correlation_y"]),
            )
            seg[run] = fig
            print(f"| {name} | {run} | {fig['demand_deg_s']:.4f} | {fig['perceived_deg_s']:.4f} "
                  f"| {fig['safety_active_samples']} | {fig['rms_y']:.5g} "
                  f"| {fig['correlation_y']:+.4f} |", flush=True)  # fmt: skip
        segments[name] = seg
    lqg = [s["lqg"] for s in segments.values()]
    summary = {
        "max_demand_ratio": max(f["demand_ratio"] for f in lqg),
        "max_perceived_ratio": max(f["perceived_ratio"] for f in lqg),
        "max_demand_deg_s": max(f["demand_deg_s"] for f in lqg),
        "max_perceived_deg_s": max(f["perceived_deg_s"] for f in lqg),
    }
    print(f"LQG worst: demanded {summary['max_demand_deg_s']:.4f} deg/s, perceived "
          f"{summary['max_perceived_deg_s']:.4f} deg/s")  # fmt: skip
    if args.json is not None:
        write_results(args.json, {"segments": segments, "lqg": summary}, load_before)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
