#!/usr/bin/env python
"""The MPC's ``reference_decay_time`` (no preview) on the lap segments, against the
classical washout, through the FMU chain.

Usage::

    python benchmarks/mpc_decay_sweep.py OUT [--decay 0.5 1.0] [--segments sweeper ...]
                                         [--json benchmarks/results/mpc_decay_sweep.json]

For every segment of :data:`cueing.compare.LAP_SEGMENTS` (default: all five): the classical
washout once and the coupled MPC without preview with :data:`cueing.algorithms.mpc.
LAP_TUNING` and each ``--decay`` value [s] instead of its ``reference_decay_time``, each run
as the lap comparison runs it (``cueing.compare``, the Cueing FMU in the chain, into
``OUT/<segment>/<run>/``). Per run: the lateral perceived-error RMS [m/s^2] and
correlation, the MPC's RMS against the classical one [%] and its correlation minus the
classical one, the six-channel cost (``cost6``, :func:`cueing.compare.lap_noc_cost`), and
the samples at which the Cueing FMU's safety layer acted. ``--json``
writes them (``segments.<segment>.<classical | decay_<value>>.<figure>``, the decay values
under ``decays``) with their provenance (``benchmarks/results_json.py``), for the docs'
inline figures (docs/mpc-6dof.md, "Lap tuning"). Not a timed benchmark: about 0.5-2 min
wall per run.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from cueing.compare import LAP_SEGMENTS, _lap_row, _lap_settings, _run_one
from cueing.scenario import load_scenario


def decay_key(value: float) -> str:
    """The JSON key of a decay time: ``decay_0p5`` for 0.5 s."""
    return "decay_" + f"{value:g}".replace(".", "p")


def _figures(row: dict[str, Any]) -> dict[str, Any]:
    return {
        "rms_y": float(row["rms_perceived_error_y"]),
        "corr_y": float(row["correlation_y"]),
        "cost6": float(row["noc_cost"]),
        "safety_active_samples": int(row["safety_active_samples"]),
        "n_limit_violations": int(row["n_limit_violations"]),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--decay", type=float, nargs="+", default=[0.5, 0.6, 0.7, 0.8, 0.9, 1.0])
    ap.add_argument("--segments", nargs="+", default=list(LAP_SEGMENTS))
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument(
        "--set", nargs="+", default=[], metavar="NAME=VALUE",
        help="further Cueing FMU parameters of the MPC runs, e.g. mpc.leg_length_margin=0.006",
    )  # fmt: skip
    args = ap.parse_args()
    load0 = os.getloadavg()
    overrides = {k: float(v) for k, v in (item.split("=", 1) for item in args.set)}
    segments: dict[str, Any] = {}
    for name in args.segments:
        seg = LAP_SEGMENTS[name]
        folder = args.out / name
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"{name}.toml"
        path.write_text(seg.scenario_text(f"lap-{name}"))
        scenario = load_scenario(path)
        algorithm, extra = _lap_settings("classical")
        w0 = time.perf_counter()
        run = _run_one(scenario, algorithm, extra, "classical", folder, None, False)
        c = _figures(_lap_row("classical", run.metrics, run.result))
        out: dict[str, Any] = {"classical": c}
        print(f"{name:10s} classical   lateral RMS {c['rms_y']:.4f} corr {c['corr_y']:+.3f} "
              f"({time.perf_counter() - w0:.0f} s)", flush=True)  # fmt: skip
        for tau in args.decay:
            algorithm, extra = _lap_settings("mpc")
            extra["mpc.reference_decay_time"] = tau
            extra.update(overrides)
            label = f"mpc-{decay_key(tau)}"
            w0 = time.perf_counter()
            run = _run_one(scenario, algorithm, extra, label, folder, None, False)
            f = _figures(_lap_row(label, run.metrics, run.result))
            f["rms_y_vs_classical_pct"] = 100.0 * (f["rms_y"] / c["rms_y"] - 1.0)
            f["corr_y_minus_classical"] = f["corr_y"] - c["corr_y"]
            out[decay_key(tau)] = f
            print(
                f"{name:10s} decay {tau:<5g} lateral RMS {f['rms_y']:.4f} "
                f"({f['rms_y_vs_classical_pct']:+.3f} %) corr {f['corr_y']:+.3f} "
                f"({f['corr_y_minus_classical']:+.3f}); safety layer active on "
                f"{f['safety_active_samples']} samples ({time.perf_counter() - w0:.0f} s)",
                flush=True,
            )
        segments[name] = out
    if args.json is not None:
        from results_json import write_results

        write_results(
            args.json, {"decays": list(args.decay), "segments": segments}, load_before=load0
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
