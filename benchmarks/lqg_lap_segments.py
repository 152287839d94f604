"""Six-channel cueing quality of the coupled LQG (LAP_TUNING) against the classical washout
on cornering segments of the built-in lap, library only (no FMUs), from rest.

Per channel (``x, y, z`` perceived specific force, ``roll, pitch, yaw`` perceived angular
velocity, Reid & Nahon 1985 vestibular model for both drivers): RMS of the perceived error
and Pearson correlation of simulator against car; the largest tilt rate and leg-limit
utilisation. Run: ``python benchmarks/lqg_lap_segments.py [--json FILE]`` (about a minute);
docs/lqg-six-dof.md's table is written from
``--json benchmarks/results/lqg_lap_segments.json`` by ``python -m cueing.doctext --speed``."""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from pathlib import Path

import numpy as np
from results_json import write_results

from cueing.algorithms.classical import ClassicalWashout
from cueing.algorithms.lqg import LAP_TUNING, LQGCueing, LQGParameters
from cueing.hexapod import default_hexapod
from cueing.lap import lap_motion
from cueing.perception import cab_stimulus
from cueing.vestibular import perceived

SEGMENTS = ((33.0, 39.0), (41.0, 46.0), (56.0, 63.0))  # [s] of the built-in lap
CHANNELS = ("x", "y", "z", "roll", "pitch", "yaw")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", type=Path, default=None, help="write the rows here")
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    rows = []
    dt = 0.001
    m = lap_motion(dt=dt)
    hexa = default_hexapod()
    print("| segment | method | " + " | ".join(f"rms {c} / r {c}" for c in CHANNELS)
          + " | max tilt rate [deg/s] | leg utilisation |")  # fmt: skip
    print("|---" * (4 + len(CHANNELS)) + "|")
    for t0, t1 in SEGMENTS:
        k0, k1 = round(t0 / dt), round(t1 / dt)
        f, w = m.specific_force[k0:k1], m.angular_velocity[k0:k1]
        t = m.time[k0:k1] - m.time[k0]
        pc = np.hstack(perceived(t, f, w))
        for name, algo in (
            ("classical", ClassicalWashout(dt)),
            ("LQG (LAP_TUNING)", LQGCueing(dt, LQGParameters(**LAP_TUNING))),
        ):
            pose, vel, acc = algo.simulate(f, w)
            ps = np.hstack(perceived(t, *cab_stimulus(pose, vel, acc)))
            cells = []
            row: dict = {"segment": [t0, t1], "method": name, "channels": {}}
            for j in range(6):
                e = ps[:, j] - pc[:, j]
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    ok = np.ptp(pc[:, j]) > 0 and np.ptp(ps[:, j]) > 0
                    r = float(np.corrcoef(pc[:, j], ps[:, j])[0, 1]) if ok else float("nan")
                cells.append(f"{np.sqrt(np.mean(e * e)):.4g} / {r:+.3f}")
                row["channels"][CHANNELS[j]] = {
                    "rms": float(np.sqrt(np.mean(e * e))),
                    "correlation": r if np.isfinite(r) else None,
                }
            u = hexa.limit_utilisation(
                hexa.leg_lengths(pose),
                hexa.leg_velocities(pose, vel),
                hexa.leg_accelerations(pose, vel, acc),
            )
            rate = np.degrees(np.max(np.abs(vel[:, 3:5])))
            print(f"| {t0:g}-{t1:g} s | {name} | " + " | ".join(cells)
                  + f" | {rate:.2f} | {u.max():.3f} |")  # fmt: skip
            row.update({"max_tilt_rate_deg_s": float(rate), "leg_utilisation": float(u.max())})
            rows.append(row)
    if args.json is not None:
        write_results(args.json, {"rows": rows}, load_before)


if __name__ == "__main__":
    main(sys.argv[1:])
