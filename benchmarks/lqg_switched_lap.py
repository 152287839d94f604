"""The two-filter LQG with free tilts on a lap segment, through the FMU chain: baseline
``LAP_TUNING`` against ``LAP_TUNING`` + ``strategy = "switched"`` with the track's phase
schedule (``cueing.lap.braking_switch_distances``: miscue 0.25 s into each braking zone,
onset at its end; ``phase.rule = "distance"``).

Per channel (``x, y, z`` perceived specific force, ``roll, pitch, yaw`` perceived angular
velocity) the metrics of the lap comparison (:mod:`cueing.compare`, the same row builder as
``cueing compare`` on a lap): RMS perceived error, correlation and peak false cue; leg-limit
violations and end-stop hits of the run; the six-channel cost.

Run: ``python benchmarks/lqg_switched_lap.py [--stop-time 26] [--out DIR]
[--variant NAME:KEY=VALUE,...]`` (two chain runs of 26 s at 1 ms, plus one per variant:
3-8 min each on the loaded 2-core machine). docs/lqg-six-dof.md quotes its table, run with
``--variant all:lqg.miscue_freedoms=all --variant
all-paper-gains:lqg.miscue_freedoms=all,lqg.miscue_position_gain=0.81,lqg.miscue_velocity_gain=1.8``.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path
from typing import Any

from cueing.algorithms.lqg import LAP_TUNING
from cueing.compare import LAP_CHANNELS, _lap_row, _scenario_for
from cueing.lap import braking_switch_distances, default_track, lap_motion
from cueing.runner import run_scenario
from cueing.scenario import load_scenario

SEGMENT = """[scenario]
name = "lqg-switched-segment"
step_size = 0.001
stop_time = {stop}
[vehicle]
source = "lap"
lap.count = 1
[cueing]
[hexapod]
[platform]
"""


def _value(text: str) -> Any:
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text.lower(), text)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--stop-time", type=float, default=26.0, help="segment end [s] (from 0)")
    ap.add_argument("--out", type=Path, default=None, help="output folder (default: temp)")
    ap.add_argument(
        "--variant",
        action="append",
        default=[],
        help="extra switched run NAME:lqg.KEY=VALUE,... on top of the switched settings",
    )
    args = ap.parse_args()
    track = default_track()
    schedule = braking_switch_distances(lap_motion(track), track.length)
    out = args.out or Path(tempfile.mkdtemp(prefix="lqg-switched-"))
    out.mkdir(parents=True, exist_ok=True)
    path = out / "segment.toml"
    path.write_text(SEGMENT.format(stop=args.stop_time))
    scenario = load_scenario(path)
    base = {f"lqg.{k}": v for k, v in LAP_TUNING.items()}
    switched = {
        **base,
        "lqg.strategy": "switched",
        "phase.rule": "distance",
        "phase.switch_distances": ", ".join(repr(d) for d in schedule),
    }
    runs: dict[str, dict[str, Any]] = {"lqg": base, "lqg-switched": switched}
    for v in args.variant:
        name, _, body = v.partition(":")
        extra = dict(switched)
        for item in filter(None, body.split(",")):
            key, _, val = item.partition("=")
            extra[key.strip()] = _value(val.strip())
        runs[name] = extra
    rows = []
    for label, extra in runs.items():
        scn = dataclasses.replace(
            _scenario_for(scenario, "lqg", extra), name=f"{scenario.name}-{label}"
        )
        run = run_scenario(scn, out / label, progress=False, plot=False)
        row = _lap_row(label, run.metrics, run.result)
        rows.append(row)
        print(f"{label}: {run.wall_time:.0f} s wall", flush=True)
    print(f"\nbuilt-in lap 0-{args.stop_time:g} s, 1 ms, FMU chain; output in {out}\n")
    cols = ["rms_perceived_error", "peak_false_cue", "correlation"]
    print("| run | channel | " + " | ".join(cols) + " |")
    print("|---|---|" + "---|" * len(cols))
    for r in rows:
        for ch in LAP_CHANNELS:
            cells = [f"{float(r[f'{c}_{ch}']):.4g}" for c in cols]
            print(f"| {r['algorithm']} | {ch} | " + " | ".join(cells) + " |")
    print("\n| run | leg-limit violations | end-stop hits | six-channel cost |")
    print("|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['algorithm']} | {r['n_limit_violations']} | {r['end_stop_hits']} | "
            f"{float(r['noc_cost']):.4g} |"
        )


if __name__ == "__main__":
    main()
