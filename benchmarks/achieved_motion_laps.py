"""Achieved platform motion on laps (issue 15, item 4): end-stop hits and the achieved leg
stroke, velocity and acceleration against the limits, for the classical washout, the LQG
and the six-DOF MPC, on the built-in lap and on the circuits of ``shared/data/tracks``.

The chain is the library composition of the FMU chain (Cueing FMU = SafeCueing(algorithm,
SafetyLayer) with the Cueing FMU's default ``safety.stroke_margin``; Hexapod FMU = leg
kinematics; Platform FMU = MotionSystem with the default servo), one sample of 1 ms per
step; the FMUs equal it to 1e-12 (tests/test_safety_fmu.py, tests/test_fmus.py). The runs
use the lap settings of ``cueing compare`` (``cueing.compare.LAP_RUNS``: classical default,
LQG ``LAP_TUNING``, MPC ``mpc.freedoms = "all"``).

Criterion (issue 15): 0 end-stop hits and achieved leg acceleration <= 1.05x the limit.

Run: ``nice python benchmarks/achieved_motion_laps.py [--tracks built-in Monza ...]
[--algorithms classical lqg mpc] [--segment T0 T1] [--margin M]``. Whole laps take from
about a minute (classical) to tens of minutes (MPC) each on this VM; ``--segment`` runs
``[T0, T1]`` s of each lap from rest. One Markdown row per run, printed as it finishes.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

import numpy as np

from cueing.algorithms import make_algorithm
from cueing.compare import LAP_RUNS, _lap_settings
from cueing.hexapod import default_hexapod
from cueing.io import track_data_dir
from cueing.io.tracks import load_any_track
from cueing.lap import Track, default_track, lap_motion
from cueing.platform import MotionSystem
from cueing.safety import SafeCueing, SafetyLayer

DT = 1e-3


def _settings(label: str) -> dict[str, Any]:
    _, extra = _lap_settings(label)  # the lap comparison's, LAP_TUNINGs included
    return {k.split(".", 1)[1]: v for k, v in extra.items()}


def _track(name: str) -> Track:
    if name == "built-in":
        return default_track()
    folder = track_data_dir()
    if folder is None:
        raise SystemExit("no shared/data/tracks folder (set CUEING_TRACK_DATA)")
    return load_any_track(folder / f"{name}_raceline.csv")


def run(track: Track, label: str, segment: tuple[float, float] | None,
        margin: float | None) -> dict[str, float]:  # fmt: skip
    hx = default_hexapod()
    lim = hx.limits
    m = lap_motion(track, dt=DT)
    k0, k1 = 0, m.time.size
    if segment is not None:
        k0, k1 = round(segment[0] / DT), min(m.time.size, round(segment[1] / DT))
    alg = make_algorithm(label.split("-")[0], DT, _settings(label), hexapod=hx)
    extra = {} if margin is None else {"stroke_margin": margin}
    layer = SafetyLayer(hx, DT, initial_pose=alg.initial_pose, **extra)
    chain = SafeCueing(alg, layer)
    platform = MotionSystem(hx, DT)
    platform.reset(hx.leg_lengths(alg.initial_pose))
    half = 0.5 * (lim.max_length - lim.min_length)
    mid = 0.5 * (lim.max_length + lim.min_length)
    peak = np.zeros(3)  # achieved |stroke from mid| / half stroke, |v| / v_max, |a| / a_max
    demand_peak = 0.0
    t0 = time.perf_counter()
    for k in range(k0, k1):
        d = chain.step(m.specific_force[k], m.angular_velocity[k])
        legs = hx.leg_lengths(d.pose)
        demand_peak = max(demand_peak, float(np.abs(legs - mid).max()) / half)
        platform.step(
            legs,
            hx.leg_velocities(d.pose, d.velocity),
            hx.leg_accelerations(d.pose, d.velocity, d.acceleration),
        )
        peak = np.maximum(peak, [
            float(np.abs(platform.length - mid).max()) / half,
            float(np.abs(platform.velocity).max()) / lim.max_velocity,
            float(np.abs(platform.acceleration).max()) / lim.max_acceleration,
        ])  # fmt: skip
    return {
        "duration": (k1 - k0) * DT,
        "end_stop_hits": platform.end_stop_hits,
        "demand_stroke": demand_peak,
        "stroke": peak[0],
        "velocity": peak[1],
        "acceleration": peak[2],
        "margin_mm": 1e3 * layer.stroke_margin,
        "wall": time.perf_counter() - t0,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tracks", nargs="+", default=["built-in", "Monza", "Catalunya", "Suzuka"])
    ap.add_argument("--algorithms", nargs="+", default=["classical", "lqg", "mpc"],
                    choices=sorted(LAP_RUNS))  # fmt: skip
    ap.add_argument("--segment", nargs=2, type=float, metavar=("T0", "T1"), default=None)
    ap.add_argument("--margin", type=float, default=None,
                    help="safety.stroke_margin [m] (default: the FMU's default)")  # fmt: skip
    args = ap.parse_args(argv)
    seg = tuple(args.segment) if args.segment else None
    print("| track | algorithm | simulated [s] | margin [mm] | end-stop hits | demand stroke "
          "| achieved stroke | achieved velocity | achieved acceleration | verdict | wall [s] |")
    print("|---" * 11 + "|")
    failed = 0
    for name in args.tracks:
        track = _track(name)
        for label in args.algorithms:
            r = run(track, label, seg, args.margin)  # type: ignore[arg-type]
            ok = r["end_stop_hits"] == 0 and r["acceleration"] <= 1.05
            failed += not ok
            print(f"| {name} | {label} | {r['duration']:.1f} | {r['margin_mm']:.2f} "
                  f"| {r['end_stop_hits']} | {r['demand_stroke']:.3f} | {r['stroke']:.3f} "
                  f"| {r['velocity']:.3f} | {r['acceleration']:.3f} "
                  f"| {'pass' if ok else 'FAIL'} | {r['wall']:.0f} |", flush=True)  # fmt: skip
    print(f"\n{failed} run(s) outside the criterion (0 end-stop hits, acceleration <= 1.05x)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
