#!/usr/bin/env python
"""The coupled MPC's figures on the lap segments, from a run of ``benchmarks/lap_findings.py``.

Usage::

    python benchmarks/lap_findings.py DIR --no-update
    python benchmarks/mpc_lap_summary.py DIR [--json benchmarks/results/mpc_lap.json]

For every segment of :data:`cueing.compare.LAP_SEGMENTS` found in ``DIR`` and each of the
runs ``classical``, ``mpc``, ``mpc-preview`` (through the FMU chain): the largest demanded
roll/pitch rate (``demand.velocity``), the largest roll/pitch rate perceived by the
simulator driver (``sim.perceived_angular_velocity.x/y``, the canal model of the achieved
motion) [deg/s], the lateral and longitudinal perceived-error RMS [m/s^2] and correlation,
the six-channel cost and the safety layer's samples; and the MPC's lateral RMS against the
classical washout's [%] and its correlation minus the classical one. ``--json`` writes them
(``segments.<segment>.<run>.<figure>``) with their provenance (``benchmarks/results_json.py``)
for the docs' inline figures (``python -m cueing.doctext --bench``).
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from cueing.compare import LAP_SEGMENTS
from cueing.fileio import read_results

RUNS = ("classical", "mpc", "mpc-preview")


def summarise(folder: Path) -> dict[str, Any]:
    """Figures of every segment found in ``folder`` (module notes)."""
    out: dict[str, Any] = {}
    for name in LAP_SEGMENTS:
        table = folder / name / "comparison.csv"
        if not table.is_file():
            continue
        with table.open(encoding="utf-8") as fh:
            rows = {r["algorithm"]: r for r in csv.DictReader(fh)}
        seg: dict[str, Any] = {}
        for run in RUNS:
            if run not in rows:
                continue
            r = rows[run]
            res = read_results(folder / name / run / "results.parquet")
            dem = max(float(np.max(np.abs(res[f"demand.velocity.{a}"]))) for a in ("roll", "pitch"))
            per = max(
                float(np.max(np.abs(res[f"sim.perceived_angular_velocity.{a}"]))) for a in "xy"
            )
            seg[run] = {
                "tilt_rate_demand_deg_s": math.degrees(dem),
                "tilt_rate_perceived_deg_s": math.degrees(per),
                "rms_y": float(r["rms_perceived_error_y"]),
                "corr_y": float(r["correlation_y"]),
                "rms_x": float(r["rms_perceived_error_x"]),
                "corr_x": float(r["correlation_x"]),
                "cost": float(r["noc_cost"]),
                "safety_active_samples": int(r["safety_active_samples"]),
            }
        c = seg.get("classical")
        for run in ("mpc", "mpc-preview"):
            if c is not None and run in seg:
                seg[run]["rms_y_vs_classical_pct"] = 100.0 * (seg[run]["rms_y"] / c["rms_y"] - 1)
                seg[run]["corr_y_minus_classical"] = seg[run]["corr_y"] - c["corr_y"]
        out[name] = seg
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path, help="output folder of benchmarks/lap_findings.py")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    segs = summarise(args.folder)
    if not segs:
        print(f"no lap segment found in {args.folder}", file=sys.stderr)
        return 2
    for name, seg in segs.items():
        for run, f in seg.items():
            extra = ""
            if "rms_y_vs_classical_pct" in f:
                extra = (
                    f"  vs classical: RMS {f['rms_y_vs_classical_pct']:+.3f} %, "
                    f"corr {f['corr_y_minus_classical']:+.3f}"
                )
            print(
                f"{name:10s} {run:12s} tilt rate demanded {f['tilt_rate_demand_deg_s']:.3f}, "
                f"perceived {f['tilt_rate_perceived_deg_s']:.3f} deg/s; lateral RMS "
                f"{f['rms_y']:.4f} corr {f['corr_y']:+.3f}; cost {f['cost']:.1f}{extra}"
            )
    if args.json is not None:
        from results_json import write_results

        write_results(args.json, {"source": str(args.folder), "segments": segs})
    return 0


if __name__ == "__main__":
    sys.exit(main())
