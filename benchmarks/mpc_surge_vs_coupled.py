#!/usr/bin/env python
"""The paper's surge MPC against the coupled formulation with five freedoms held.

Usage::

    python benchmarks/mpc_surge_vs_coupled.py

On the default braking manoeuvre (library runs, no safety layer, the default hexapod
prepositioned at the front), :class:`cueing.algorithms.mpc.MPCCueing` (the surge problem,
``cueing/algorithms/mpc/surge.py``) and :class:`cueing.algorithms.mpc.coupled.
CoupledMPCCueing` with ``freedoms = "surge"`` (no move blocking), with the default horizons
and with the comparison study's ``Hp = Hu = 10`` (:data:`cueing.compare.
COMPARISON_SETTINGS`). Prints the perceived surge RMS error of each (both demands through
the exact cab stimulus and the vestibular model, against the car cue scaled by
``reference_gain``, as ``tests/test_mpc_coupled.py`` computes it), their relative
difference, the correlation of the surge accelerations and the largest surge difference:
how far the braking results would move if the surge problem were the coupled one
(docs/mpc-6dof.md).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from cueing.algorithms.mpc import MPCCueing, MPCParameters, prepositioned_pose
from cueing.algorithms.mpc.coupled import CoupledMPCCueing
from cueing.hexapod import default_hexapod
from cueing.perception import cab_stimulus
from cueing.vehicle import braking_manoeuvre
from cueing.vestibular import perceived

DT = 0.001


def main() -> int:
    motion = braking_manoeuvre(dt=DT)
    f, w = motion.specific_force, motion.angular_velocity
    pose0 = prepositioned_pose(default_hexapod())
    gain = MPCParameters().reference_gain
    car = np.column_stack((gain * f[:, 0], np.zeros(len(f)), np.full(len(f), 9.80665)))
    fc, _ = perceived(motion.time, car, np.zeros_like(w))

    def rms(pose: np.ndarray, vel: np.ndarray, acc: np.ndarray) -> float:
        fs, _ = perceived(motion.time, cab_stimulus(pose, vel, acc)[0], np.zeros_like(w))
        return float(np.sqrt(np.mean((fs[:, 0] - fc[:, 0]) ** 2)))

    cases = {
        "default horizons (Hp 30, Hu 20)": MPCParameters(n_move_block=1),
        "comparison (Hp = Hu = 10)": MPCParameters(n_move_block=1, n_prediction=10, n_control=10),
    }
    for label, params in cases.items():
        surge = MPCCueing(DT, params, initial_pose=pose0)
        coupled = CoupledMPCCueing(DT, params, initial_pose=pose0)
        ps, pc = surge.simulate(f, w), coupled.simulate(f, w)
        rs, rc = rms(*ps), rms(*pc)
        corr = float(np.corrcoef(ps[2][:, 0], pc[2][:, 0])[0, 1])
        diff = float(np.abs(ps[0][:, 0] - pc[0][:, 0]).max())
        print(
            f"{label}: perceived RMS error surge {rs:.4f}, coupled {rc:.4f} m/s^2 "
            f"({(rc / rs - 1) * 100:+.2f} %); acceleration correlation {corr:.4f}; "
            f"max surge difference {diff * 1e3:.2f} mm; coupled solver failures "
            f"{coupled.solver_failures}, end-of-sample cuts {coupled.sample_limited}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
