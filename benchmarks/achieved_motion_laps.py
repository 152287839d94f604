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
[--algorithms classical lqg mpc] [--segment T0 T1] [--margin M]``. Whole laps take from
about a minute (classical) to tens of minutes (MPC) each on this VM; ``--segment`` runs
``[T0, T1]`` s of each lap from rest. One Markdown row per run, printed as it finishes.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from results_json import write_results

from cueing.algorithms import make_algorithm
from cueing.compare import LAP_RUNS, _lap_settings
from cueing.hexapod import default_hexapod
from cueing.io import track_data_dir
from cueing.io.tracks import load_any_track
from cueing.lap import LapCar, Track, car_from_spec, default_track, lap_motion
from cueing.platform import MotionSystem
from cueing.safety import SafeCueing, SafetyLayer

DT = 1e-3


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
        margin: float | None) -> dict[str, float]:  # fmt: skip
    hx = default_hexapod()
    lim = hx.limits
    m = lap_motion(track, car, dt=DT)
    k0, k1 = 0, m.time.size
    if segment is not None:
        k0, k1 = round(segment[0] / DT), min(m.time.size, round(segment[1] / DT))
    extra = {} if margin is None else {"stroke_margin": margin}
    # as the Cueing FMU composes them: the algorithm plans inside the layer's envelope
    stroke_margin = SafetyLayer(hx, DT, **extra).stroke_margin
    alg = make_algorithm(
        RUNS[label][0], DT, _settings(label), hexapod=hx.with_stroke_margin(stroke_margin)
    )
    layer = SafetyLayer(hx, DT, initial_pose=alg.initial_pose, **extra)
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
    demand_peak = float(np.abs(legs[0] - mid).max()) / half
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
        "demand_stroke": demand_peak,
        "stroke": peak[0],
        "velocity": peak[1],
        "acceleration": peak[2],
        "margin_mm": 1e3 * layer.stroke_margin,
        "wall": time.perf_counter() - t0,
        "cpu": time.process_time() - c0,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tracks", nargs="+", default=["built-in", "Monza", "Catalunya", "Suzuka"])
    ap.add_argument("--algorithms", nargs="+", default=["classical", "lqg", "mpc"],
                    choices=sorted(RUNS))  # fmt: skip
    ap.add_argument("--segment", nargs=2, type=float, metavar=("T0", "T1"), default=None)
    ap.add_argument("--margin", type=float, default=None,
                    help="safety.stroke_margin [m] (default: the FMU's default)")  # fmt: skip
    ap.add_argument("--json", type=Path, default=None,
                    help="write the rows here, with date, commit, load and command")  # fmt: skip
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    rows = []
    seg = tuple(args.segment) if args.segment else None
    print("| track | algorithm | simulated [s] | margin [mm] | end-stop hits | demand stroke "
          "| achieved stroke | achieved velocity | achieved acceleration | verdict | wall [s] "
          "| CPU [s] |")
    print("|---" * 12 + "|")
    failed = 0
    for name in args.tracks:
        track, car = _track(name)
        for label in args.algorithms:
            r = run(track, car, label, seg, args.margin)  # type: ignore[arg-type]
            ok = r["end_stop_hits"] == 0 and r["acceleration"] <= 1.05
            failed += not ok
            rows.append({"track": name, "algorithm": label, "pass": ok, **r})
            print(f"| {name} | {label} | {r['duration']:.1f} | {r['margin_mm']:.2f} "
                  f"| {r['end_stop_hits']} | {r['demand_stroke']:.3f} | {r['stroke']:.3f} "
                  f"| {r['velocity']:.3f} | {r['acceleration']:.3f} "
                  f"| {'pass' if ok else 'FAIL'} | {r['wall']:.0f} | {r['cpu']:.0f} |",
                  flush=True)  # fmt: skip
    print(f"\n{failed} run(s) outside the criterion (0 end-stop hits, acceleration <= 1.05x)")
    if args.json is not None:
        write_results(args.json, {"runs": rows}, load_before)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
