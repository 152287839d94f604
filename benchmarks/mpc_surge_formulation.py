#!/usr/bin/env python
"""The paper's surge MPC as the one (coupled) formulation with five freedoms held.

Usage::

    python benchmarks/mpc_surge_formulation.py [--json mpc_surge_formulation]

On the default braking manoeuvre (library runs, no safety layer, the default hexapod
prepositioned at the front), :class:`cueing.algorithms.mpc.MPCCueing` with ``freedoms =
"surge"``, with the default horizons and with the comparison study's ``Hp = Hu = 10``
(:data:`cueing.compare.COMPARISON_SETTINGS`), without move blocking (the paper's problem,
as the comparison runs it) and with the default blocks of 4. Prints and (``--json``)
writes the perceived surge RMS error (the demand through the exact cab stimulus and the
vestibular model, against the car cue scaled by ``reference_gain``), the surge excursion
used towards the rear and the solver statistics; next to them the figures of the separate
single-axis surge formulation this one replaced (exact stroke intervals, one row per
quantity and sample), measured by this script's predecessor
(``benchmarks/mpc_surge_vs_coupled.py``) on main 0b34d87, 2026-12-17 (docs/mpc-6dof.md).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from results_json import write_results

from cueing.algorithms.mpc import MPCCueing, MPCParameters, prepositioned_pose
from cueing.hexapod import default_hexapod
from cueing.perception import cab_stimulus
from cueing.vehicle import braking_manoeuvre
from cueing.vestibular import perceived

DT = 0.001

#: The removed single-axis formulation's perceived RMS error on the same runs [m/s^2]
#: (no move blocking; main 0b34d87, benchmarks/mpc_surge_vs_coupled.py).
SINGLE_AXIS_RMS = {"default": 1.1989, "comparison": 1.2057}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", help="write the figures to benchmarks/results/NAME.json")
    args = ap.parse_args()
    load = os.getloadavg()
    motion = braking_manoeuvre(dt=DT)
    f, w = motion.specific_force, motion.angular_velocity
    hexa = default_hexapod()
    pose0 = prepositioned_pose(hexa)
    rear = hexa.single_axis_excursion(0, -1)
    gain = MPCParameters().reference_gain
    car = np.column_stack((gain * f[:, 0], np.zeros(len(f)), np.full(len(f), 9.80665)))
    fc, _ = perceived(motion.time, car, np.zeros_like(w))

    def rms(pose: np.ndarray, vel: np.ndarray, acc: np.ndarray) -> float:
        fs, _ = perceived(motion.time, cab_stimulus(pose, vel, acc)[0], np.zeros_like(w))
        return float(np.sqrt(np.mean((fs[:, 0] - fc[:, 0]) ** 2)))

    out: dict[str, dict[str, float | int]] = {}
    for horizons, (hp, hu) in (("default", (30, 20)), ("comparison", (10, 10))):
        for block in (1, 4):
            params = MPCParameters(n_prediction=hp, n_control=hu, n_move_block=block)
            alg = MPCCueing(DT, params, initial_pose=pose0, hexapod=hexa)
            pose, vel, acc = alg.simulate(f, w)
            r = rms(pose, vel, acc)
            key = f"{horizons}_block{block}"
            out[key] = {
                "rms": r,
                "rear_excursion_used": float((pose0[0] - pose[:, 0].min()) / (pose0[0] - rear)),
                "solver_failures": alg.solver_failures,
                "relaxed_solves": alg.relaxed_solves,
                "sample_limited": alg.sample_limited,
            }
            if block == 1:
                old = SINGLE_AXIS_RMS[horizons]
                out[key]["single_axis_rms"] = old
                out[key]["change_percent"] = (r / old - 1.0) * 100.0
            print(
                f"Hp {hp}, Hu {hu}, blocks of {block}: perceived RMS error {r:.4f} m/s^2"
                + (
                    f" (single-axis formulation {SINGLE_AXIS_RMS[horizons]:.4f})"
                    if block == 1
                    else ""
                )
                + f", rear excursion used {out[key]['rear_excursion_used']:.3f}, solver failures "
                f"{alg.solver_failures}, relaxed {alg.relaxed_solves}, end-of-sample cuts "
                f"{alg.sample_limited}"
            )
    if args.json:
        write_results(args.json, out, load)
    return 0


if __name__ == "__main__":
    sys.exit(main())
