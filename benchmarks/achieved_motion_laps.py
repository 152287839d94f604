"""Achieved platform motion on laps (issue 15, item 4): end-stop hits and the achieved leg
stroke, velocity and acceleration against the limits, for the classical washout, the LQG
and the six-DOF MPC, on the built-in lap and on the circuits of ``shared/data/tracks``.

The chain is the library composition of the FMU chain (Cueing FMU = SafeCueing(algorithm,
SafetyLayer) with the Cueing FMU's default ``safety.stroke_margin``; Hexapod FMU = leg
kinematics; Platform FMU = MotionSystem with the default servo), one sample of 1 ms per
step; the FMUs equal it to 1e-12 (tests/test_safety_fmu.py, tests/test_fmus.py). The runs
use the lap settings of ``cueing compare`` (``cueing.compare.LAP_RUNS``: classical default,
LQG and MPC with their ``LAP_TUNING``; ``mpc-surge``: the MPC's defaults, surge
only, as a scenario with ``algorithm = "mpc"`` runs it).

Criterion (issue 15): 0 end-stop hits and achieved leg acceleration <= 1.05x the limit.

Run: ``nice python benchmarks/achieved_motion_laps.py [--tracks built-in Monza ...]
[--algorithms classical lqg mpc mpc-preview] [--segment T0 T1] [--margin M] [--json
PATH]``. Whole laps take from about 10 s (classical) to about a minute (MPC) each on this VM
at a low load; ``--segment`` runs ``[T0, T1]`` s of each lap from rest. One Markdown row per
run, printed as it finishes.

Whole laps with the default margin are recorded in ``--json`` (default
``benchmarks/results/achieved_motion_laps.json``; segments and other margins only with an
explicit ``--json``): ``{track: {algorithm: {...}}}`` with track keys ``builtin``,
``monza``, ``catalunya``, ``suzuka`` and algorithm keys ``classical``, ``lqg``, ``mpc``,
``mpc_preview`` (:func:`key`); each run holds its end-stop hits, the achieved leg
stroke/velocity/acceleration peaks as ratios to the limits (``stroke_ratio``,
``velocity_ratio``, ``acc_ratio``), the demand's (``demand_stroke_ratio``, ...), the lap
time, wall and CPU time, the date, commit, load average and command of its run. The file is
updated run by run (read, merged, replaced atomically), so laps run one at a time in
separate invocations accumulate; a run that fails writes nothing.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import results_json  # benchmarks/results_json.py (this script's folder): the provenance

from cueing.algorithms import make_algorithm
from cueing.compare import LAP_RUNS, _lap_settings
from cueing.fileio import atomic_write
from cueing.hexapod import default_hexapod
from cueing.io import track_data_dir
from cueing.io.tracks import load_any_track
from cueing.lap import LapCar, Track, car_from_spec, default_track, lap_motion
from cueing.platform import MotionSystem
from cueing.safety import SafeCueing, SafetyLayer, resolve_stroke_margin

DT = 1e-3
ROOT = Path(__file__).resolve().parent.parent
JSON = ROOT / "benchmarks" / "results" / "achieved_motion_laps.json"


#: The runs: ``cueing compare``'s lap settings, and the surge-only MPC (the default
#: ``mpc.freedoms``) as a scenario with ``algorithm = "mpc"`` runs it.
RUNS: dict[str, tuple[str, dict[str, Any]]] = {**LAP_RUNS, "mpc-surge": ("mpc", {})}


def _settings(label: str) -> dict[str, Any]:
    if label == "mpc-surge":
        return {}
    _, extra = _lap_settings(label)  # the lap comparison's, LAP_TUNINGs included
    return {k.split(".", 1)[1]: v for k, v in extra.items()}


def _track(name: str) -> tuple[Track, LapCar]:
    """The lap: the built-in track with the default car, a circuit with the 2024 F1 car
    (as ``cueing.compare.LAP_SEGMENTS`` runs the circuits)."""
    if name == "built-in":
        return default_track(), LapCar()
    folder = track_data_dir()
    if folder is None:
        raise SystemExit("no shared/data/tracks folder (set CUEING_TRACK_DATA)")
    return load_any_track(folder / f"{name}_raceline.csv"), car_from_spec("f1_2024")


def run(track: Track, car: LapCar, label: str, segment: tuple[float, float] | None,
        margin: float | None,
        overrides: dict[str, Any] | None = None) -> dict[str, float]:  # fmt: skip
    hx = default_hexapod()
    lim = hx.limits
    m = lap_motion(track, car, dt=DT)
    k0, k1 = 0, m.time.size
    if segment is not None:
        k0, k1 = round(segment[0] / DT), min(m.time.size, round(segment[1] / DT))
    # as the Cueing FMU composes them: the algorithm plans inside the layer's envelope
    stroke_margin = resolve_stroke_margin(margin, hx)
    settings = {**_settings(label), **(overrides or {})}
    alg = make_algorithm(RUNS[label][0], DT, settings, hexapod=hx.with_stroke_margin(stroke_margin))
    layer = SafetyLayer(hx, DT, initial_pose=alg.initial_pose, stroke_margin=stroke_margin)
    chain = SafeCueing(alg, layer)
    platform = MotionSystem(hx, DT)
    platform.reset(hx.leg_lengths(alg.initial_pose))
    half = 0.5 * (lim.max_length - lim.min_length)
    mid = 0.5 * (lim.max_length + lim.min_length)
    t0, c0 = time.perf_counter(), time.process_time()
    n = k1 - k0
    demand = np.empty((3, n, 6))  # pose, velocity, acceleration of every sample
    for i, k in enumerate(range(k0, k1)):
        d = chain.step(m.specific_force[k], m.angular_velocity[k])
        demand[:, i] = d.pose, d.velocity, d.acceleration
    # the legs of the whole run at once (the demand does not depend on the platform; as
    # the per-sample Hexapod FMU's to rounding, tests/test_achieved_motion.py)
    legs = (
        hx.leg_lengths(demand[0]),
        hx.leg_velocities(demand[0], demand[1]),
        hx.leg_accelerations(*demand),
    )
    demand_peak = [
        float(np.abs(legs[0] - mid).max()) / half,
        float(np.abs(legs[1]).max()) / lim.max_velocity,
        float(np.abs(legs[2]).max()) / lim.max_acceleration,
    ]
    stroke = velocity = acceleration = 0.0  # achieved peaks over legs and samples
    for i in range(n):
        platform.step(legs[0][i], legs[1][i], legs[2][i])
        stroke = max(stroke, float(np.abs(platform.length - mid).max()))
        velocity = max(velocity, float(np.abs(platform.velocity).max()))
        acceleration = max(acceleration, float(np.abs(platform.acceleration).max()))
    peak = [stroke / half, velocity / lim.max_velocity, acceleration / lim.max_acceleration]
    return {
        "duration": (k1 - k0) * DT,
        "end_stop_hits": platform.end_stop_hits,
        "demand_stroke": demand_peak[0],
        "demand_velocity": demand_peak[1],
        "demand_acceleration": demand_peak[2],
        "stroke": peak[0],
        "velocity": peak[1],
        "acceleration": peak[2],
        "margin_mm": 1e3 * layer.stroke_margin,
        "layer_active": layer.n_active_steps,
        "layer_singularity": layer.n_singularity_steps,
        "wall": time.perf_counter() - t0,
        "cpu": time.process_time() - c0,
    }


def key(name: str) -> str:
    """The JSON key of a track or run label: ``built-in`` -> ``builtin``, ``Monza`` ->
    ``monza``, ``mpc-preview`` -> ``mpc_preview`` (dot-separated key paths of
    ``cueing.doctext`` stay plain identifiers)."""
    return name.lower().replace("built-in", "builtin").replace("-", "_")


def record(path: Path, track: str, label: str, r: dict[str, Any], meta: dict[str, Any]) -> None:
    """Merge one run into the JSON file at ``path`` (replaced atomically)."""
    doc: dict[str, Any] = json.loads(path.read_text()) if path.exists() else {}
    doc["benchmark"] = "benchmarks/achieved_motion_laps.py"
    doc["criterion"] = "0 end-stop hits and achieved leg acceleration <= 1.05x the limit"
    doc.setdefault(key(track), {})[key(label)] = {
        "end_stop_hits": int(r["end_stop_hits"]),
        "stroke_ratio": r["stroke"],
        "velocity_ratio": r["velocity"],
        "acc_ratio": r["acceleration"],
        "demand_stroke_ratio": r["demand_stroke"],
        "demand_velocity_ratio": r["demand_velocity"],
        "demand_acc_ratio": r["demand_acceleration"],
        "lap_time_s": r["duration"],
        "safety_active_samples": int(r["layer_active"]),
        "safety_active_fraction": r["layer_active"] / max(1, round(r["duration"] / DT)),
        "safety_singularity_samples": int(r["layer_singularity"]),
        "stroke_margin_mm": r["margin_mm"],
        "wall_s": r["wall"],
        "cpu_s": r["cpu"],
        "passed": bool(r["end_stop_hits"] == 0 and r["acceleration"] <= 1.05),
        **meta,
        "load_average_after": [round(x, 2) for x in os.getloadavg()],
    }
    # the file's provenance (benchmarks/results_json.py): that of the run recorded last;
    # each run keeps its own (date, commit, load, command) next to its figures
    doc["meta"] = {**results_json.meta(tuple(meta["load_average_before"])), "updated_by": [
        key(track), key(label)]}  # fmt: skip
    doc = {k: doc[k] for k in sorted(doc, key=lambda k: (k != "meta", isinstance(doc[k], dict), k))}
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path, "w", encoding="utf-8") as f:
        f.write(json.dumps(doc, indent=1, allow_nan=False) + "\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tracks", nargs="+", default=["built-in", "Monza", "Catalunya", "Suzuka"])
    ap.add_argument("--algorithms", nargs="+", default=["classical", "lqg", "mpc", "mpc-preview"],
                    choices=sorted(RUNS))  # fmt: skip
    ap.add_argument("--segment", nargs=2, type=float, metavar=("T0", "T1"), default=None)
    ap.add_argument("--margin", type=float, default=None,
                    help="safety.stroke_margin [m] (default: the FMU's default)")  # fmt: skip
    ap.add_argument(
        "--json",
        type=Path,
        default=None,
        help=f"results file (default for whole laps at the default margin: {JSON})",
    )
    ap.add_argument("--no-json", action="store_true", help="write no results file")
    ap.add_argument("--set", nargs="*", default=[], metavar="NAME=VALUE",
                    help="algorithm parameters over the lap settings, e.g. "
                    "reference_decay_time=0.5 (numbers as float; default: none; no results "
                    "file unless --json)")  # fmt: skip
    args = ap.parse_args(argv)
    overrides: dict[str, Any] = {}
    for item in args.set:
        name, _, value = item.partition("=")
        try:
            overrides[name] = float(value)
        except ValueError:
            overrides[name] = value
    seg = tuple(args.segment) if args.segment else None
    out = args.json
    if out is None and seg is None and args.margin is None and not overrides and not args.no_json:
        out = JSON
    if args.no_json:
        out = None
    command = shlex.join(["python", "benchmarks/achieved_motion_laps.py",
                          *(sys.argv[1:] if argv is None else argv)])  # fmt: skip
    commit = results_json.commit()
    print(
        "| track | algorithm | simulated [s] | margin [mm] | end-stop hits | demand stroke "
        "| achieved stroke | achieved velocity | achieved acceleration | verdict "
        "| layer active [samples] | wall [s] | CPU [s] |"
    )
    print("|---" * 13 + "|")
    failed = 0
    for name in args.tracks:
        track, car = _track(name)
        for label in args.algorithms:
            meta = {
                "date_utc": datetime.datetime.now(datetime.timezone.utc).strftime(
                    "%Y-%m-%dT%H:%M:%SZ"
                ),
                "commit": commit,
                "load_average_before": [round(x, 2) for x in os.getloadavg()],
                "command": command,
                "segment_s": list(seg) if seg else None,
            }
            r = run(track, car, label, seg, args.margin, overrides)  # type: ignore[arg-type]
            ok = r["end_stop_hits"] == 0 and r["acceleration"] <= 1.05
            failed += not ok
            print(f"| {name} | {label} | {r['duration']:.1f} | {r['margin_mm']:.2f} "
                  f"| {r['end_stop_hits']} | {r['demand_stroke']:.3f} | {r['stroke']:.3f} "
                  f"| {r['velocity']:.3f} | {r['acceleration']:.3f} "
                  f"| {'pass' if ok else 'FAIL'} | {r['layer_active']} "
                  f"| {r['wall']:.0f} | {r['cpu']:.0f} |",
                  flush=True)  # fmt: skip
            if out is not None:
                record(out, name, label, r, meta)
    print(f"\n{failed} run(s) outside the criterion (0 end-stop hits, acceleration <= 1.05x)")
    if out is not None:
        print(f"wrote {out}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
