"""Would a lateral miscue phase help the LQG? (issue 11, item 3: the two-filter strategy in
every channel where it applies.) The coupled LQG (``LAP_TUNING``) on the lap segments of
``cueing.compare.LAP_SEGMENTS`` that start from rest, library only (no FMUs): the baseline
against ``strategy = "switched"`` with only the sway switching to the miscue controller, on
a lateral phase schedule made from the car's lateral specific force the way the track's
braking schedule is made from its braking zones: MISCUE from ``delay`` after ``|f_y|``
rises above ``threshold`` until it falls below it (a corner, after its entry cue).

Prints, per segment and run, the lateral perceived-error RMS [m/s^2], correlation, peak
false cue [m/s^2] and false-cue duration [s] (cueing.metrics.false_cue, threshold 0.17
m/s^2), and where the baseline's peak false cue comes from (sway acceleration or tilt).
Run: ``python benchmarks/lqg_lateral_phases.py [--json FILE]`` (about two minutes);
docs/lqg-six-dof.md's table is written from
``--json benchmarks/results/lqg_lateral_phases.json`` by ``python -m cueing.doctext --speed``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from pathlib import Path

import numpy as np
from results_json import write_results

from cueing.algorithms.base import Phase
from cueing.algorithms.lqg import LAP_TUNING, LQGCueing, LQGParameters
from cueing.compare import LAP_SEGMENTS, noc_motion
from cueing.frames import STANDARD_GRAVITY
from cueing.metrics import false_cue
from cueing.perception import cab_stimulus
from cueing.scenario import load_scenario
from cueing.vestibular import REID_NAHON_1985_THRESHOLDS, perceived

SEGMENTS = ("sweeper", "chicane", "monza", "suzuka")  # Catalunya starts in a corner
SCHEDULES = ((5.0, 0.3), (5.0, 0.6), (10.0, 0.3))  # (threshold [m/s^2], delay [s])
DT = 0.001


def lateral_schedule(fy: np.ndarray, threshold: float, delay: float) -> np.ndarray:
    """True (MISCUE) from ``delay`` after |f_y| exceeds ``threshold`` while it does."""
    miscue = np.zeros(fy.size, dtype=bool)
    since = None
    for k, v in enumerate(np.abs(fy)):
        if v > threshold:
            since = k if since is None else since
            miscue[k] = (k - since) * DT >= delay
        else:
            since = None
    return miscue


def run(params: LQGParameters, f: np.ndarray, w: np.ndarray, miscue: np.ndarray):
    algo = LQGCueing(DT, params)
    n = f.shape[0]
    pose, vel, acc = np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6))
    for k in range(n):
        if params.strategy == "switched":
            want = Phase.MISCUE if miscue[k] else Phase.ONSET
            if algo.phase != want:
                algo.set_phase(want)
        d = algo.step(f[k], w[k])
        pose[k], vel[k], acc[k] = d.pose, d.velocity, d.acceleration
    return pose, vel, acc


def main(argv: list[str] | None = None) -> None:
    import tempfile

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", type=Path, default=None, help="write the rows here")
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    rows: list[dict] = []
    peaks: dict[str, dict] = {}

    thr = REID_NAHON_1985_THRESHOLDS.specific_force[1]
    base = LQGParameters(**LAP_TUNING)  # type: ignore[arg-type]
    sway = dataclasses.replace(base, strategy="switched", miscue_freedoms="sway")
    print("| segment | run | RMS f_y | correlation | peak false cue | false-cue duration |")
    print("|---|---|---|---|---|---|")
    notes = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in SEGMENTS:
            path = Path(tmp) / f"{name}.toml"
            path.write_text(LAP_SEGMENTS[name].scenario_text(name))
            m = noc_motion(load_scenario(path))
            t = np.asarray(m.time) - float(m.time[0])
            f, w = np.asarray(m.specific_force), np.asarray(m.angular_velocity)
            pc = np.hstack(perceived(t, f, w))
            runs = [("baseline", base, np.zeros(t.size, dtype=bool), None)]
            for threshold, delay in SCHEDULES:
                ph = lateral_schedule(f[:, 1], threshold, delay)
                runs.append((f"sway switched, |f_y| > {threshold:g} + {delay:g} s "
                             f"({100 * ph.mean():.0f} % miscue)", sway, ph,
                             (threshold, delay)))  # fmt: skip
            for label, params, ph, schedule in runs:
                pose, vel, acc = run(params, f, w, ph)
                fs, ws = cab_stimulus(pose, vel, acc)
                ps = np.hstack(perceived(t, fs, ws))
                e = ps[:, 1] - pc[:, 1]
                fc = false_cue(pc[:, 1], ps[:, 1], thr)
                r = float(np.corrcoef(pc[:, 1], ps[:, 1])[0, 1])
                print(f"| {name} | {label} | {np.sqrt(np.mean(e * e)):.4f} | {r:+.3f} | "
                      f"{fc.max():.3f} | {np.count_nonzero(fc > thr) * DT:.2f} s |")  # fmt: skip
                rows.append({
                    "segment": name, "schedule": schedule, "miscue_share": float(ph.mean()),
                    "rms": float(np.sqrt(np.mean(e * e))), "correlation": r,
                    "peak_false_cue": float(fc.max()),
                    "false_cue_duration": float(np.count_nonzero(fc > thr) * DT),
                })  # fmt: skip
                if label == "baseline":
                    k = int(np.argmax(fc))
                    peaks[name] = {
                        "time": float(m.time[k]),
                        "sway_acceleration": float(acc[k, 1]),
                        "tilt_specific_force": float(STANDARD_GRAVITY * np.sin(pose[k, 3])),
                    }
                    notes.append(f"{name}: baseline peak false cue at {m.time[k]:.2f} s: sway "
                             f"acceleration {acc[k, 1]:+.2f}, tilt g sin(roll) "
                             f"{STANDARD_GRAVITY * np.sin(pose[k, 3]):+.2f} m/s^2")  # fmt: skip
    print("\n".join(["", *notes]))
    if args.json is not None:
        write_results(args.json, {"rows": rows, "baseline_peak_false_cue": peaks}, load_before)


if __name__ == "__main__":
    main(sys.argv[1:])
