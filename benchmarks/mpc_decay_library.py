#!/usr/bin/env python
"""The MPC's ``reference_decay_time`` on the lap segments through the library chain: the
safety layer's activity, the lateral cue and the six-channel cost, in seconds of CPU.

Usage::

    python benchmarks/mpc_decay_library.py [--decay 0.5 1.0] [--segments monza ...]
                                           [--set plan_change_margin=0] [--json PATH]

The library composition of the Cueing FMU (as ``benchmarks/achieved_motion_laps.py``: the
algorithm planning inside the safety layer's envelope, ``SafeCueing(algorithm,
SafetyLayer)`` with the FMU's default ``safety.stroke_margin``, 1 ms steps; the FMU equals
it to 1e-12), each segment of :data:`cueing.compare.LAP_SEGMENTS` from rest at its start:
the classical washout once and the coupled MPC with :data:`cueing.algorithms.mpc.
LAP_TUNING` and each ``--decay`` value [s] instead of its ``reference_decay_time``
(``--set``: further MPC parameters). The perception is the emitted *demand*'s (the cab
stimulus of the demanded pose, rate and acceleration through the vestibular model), not
the Platform FMU's achieved motion as in ``benchmarks/mpc_decay_sweep.py`` (which runs the
FMU chain at 0.5-2 min per run, minutes here in all): lateral perceived-error RMS [m/s^2]
and correlation against the car driver's perception of the car motion, the MPC's RMS
against the classical one [%] and its correlation minus the classical one, the six-channel
cost (``cost6``, :func:`cueing.noc.noc_cost` on a 10 ms grid, as
:func:`cueing.compare.lap_noc_cost`), the samples at which the layer acted, and the MPC's
relaxed retries. ``--json`` writes them (``segments.<segment>.<classical |
decay_<value>>.<figure>``) with their provenance (``benchmarks/results_json.py``).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from achieved_motion_laps import DT, _settings, _track
from mpc_decay_sweep import decay_key

from cueing.algorithms import make_algorithm
from cueing.compare import COST_SAMPLE_TIME, LAP_SEGMENTS
from cueing.hexapod import default_hexapod
from cueing.lap import lap_motion
from cueing.noc import noc_cost
from cueing.perception import cab_stimulus
from cueing.safety import SafeCueing, SafetyLayer, resolve_stroke_margin
from cueing.vestibular import perceived


def run(
    algorithm: str, settings: dict[str, Any], f: np.ndarray, w: np.ndarray
) -> tuple[np.ndarray, int, int]:
    """Emitted demand (3, N, 6) of the chain, samples with the layer active, relaxed solves."""
    hx = default_hexapod()
    margin = resolve_stroke_margin(None, hx)
    alg = make_algorithm(algorithm, DT, settings, hexapod=hx.with_stroke_margin(margin))
    layer = SafetyLayer(hx, DT, initial_pose=alg.initial_pose, stroke_margin=margin)
    chain = SafeCueing(alg, layer)
    demand = np.empty((3, len(f), 6))
    active = 0
    for i in range(len(f)):
        d = chain.step(f[i], w[i])
        demand[:, i] = d.pose, d.velocity, d.acceleration
        active += layer.active
    return demand, active, int(getattr(alg, "relaxed_solves", 0))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--decay", type=float, nargs="+", default=[0.5, 0.6, 0.7, 0.8, 0.9, 1.0])
    ap.add_argument("--segments", nargs="+", default=list(LAP_SEGMENTS))
    ap.add_argument("--set", nargs="+", default=[], metavar="NAME=VALUE")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    load0 = os.getloadavg()
    overrides = {k: float(v) for k, v in (item.split("=", 1) for item in args.set)}
    stride = round(COST_SAMPLE_TIME / DT)
    motions: dict[str, Any] = {}
    segments: dict[str, Any] = {}
    for name in args.segments:
        seg = LAP_SEGMENTS[name]
        circuit = seg.circuit or "built-in"
        if circuit not in motions:
            motions[circuit] = lap_motion(*_track(circuit), dt=DT)
        m = motions[circuit]
        k0, k1 = round(seg.start / DT), round(seg.stop / DT)
        t = np.arange(k1 - k0) * DT
        f, w = m.specific_force[k0:k1], m.angular_velocity[k0:k1]
        f_car, w_car = perceived(t, f, w)
        ref6 = np.hstack((f_car, w_car))[::stride]
        runs = [("classical", "classical", {})]
        for tau in args.decay:
            s = {**_settings("mpc"), "reference_decay_time": tau, **overrides}
            runs.append((decay_key(tau), "mpc", s))
        out: dict[str, Any] = {}
        for key, algorithm, settings in runs:
            c0 = time.process_time()
            demand, active, relaxed = run(algorithm, settings, f, w)
            f_sim, w_sim = perceived(t, *cab_stimulus(*demand))
            err = f_car[:, 1] - f_sim[:, 1]
            r: dict[str, Any] = {
                "rms_y": float(np.sqrt(np.mean(err**2))),
                "corr_y": float(np.corrcoef(f_car[:, 1], f_sim[:, 1])[0, 1]),
                "cost6": noc_cost(t[::stride], ref6, np.hstack((f_sim, w_sim))[::stride]),
                "safety_active_samples": int(active),
                "relaxed_solves": relaxed,
                "samples": int(k1 - k0),
            }
            if key != "classical":
                c = out["classical"]
                r["rms_y_vs_classical_pct"] = 100.0 * (r["rms_y"] / c["rms_y"] - 1.0)
                r["corr_y_minus_classical"] = r["corr_y"] - c["corr_y"]
                r["cost6_vs_classical_pct"] = 100.0 * (r["cost6"] / c["cost6"] - 1.0)
            out[key] = r
            print(
                f"{name:10s} {key:10s} lateral RMS {r['rms_y']:.4f} corr {r['corr_y']:+.3f} "
                f"cost6 {r['cost6']:.2f}; layer active on {active} of {k1 - k0} samples, "
                f"{relaxed} relaxed solves ({time.process_time() - c0:.1f} s CPU)",
                flush=True,
            )
        segments[name] = out
    if args.json is not None:
        from results_json import write_results

        doc = {"decays": list(args.decay), "settings": overrides, "segments": segments}
        write_results(args.json, doc, load_before=load0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
