#!/usr/bin/env python
"""Real-time factor of the whole FMU chain on a lap (``cueing run`` end to end).

Usage::

    python benchmarks/chain_rtf.py [--segment 10] [--algorithm classical [lqg ...]]
                                   [--repeats 1] [--scenario scenarios/lap.toml]
                                   [--fmu-dir DIR] [--json FILE]

Runs the scenario (default: the built-in flying lap, 83.6 s, classical washout) through
:func:`cueing.runner.run_scenario` -- Vehicle -> Cueing -> Hexapod -> Platform in the fmpy
master, metrics from every step, ``results.parquet`` at the default 10 ms -- into a
temporary folder. ``--segment T`` stops at ``T`` seconds of the lap (a short check);
without it the whole lap runs. Printed per run, all measured in this run:

* the real-time factor (simulated time over wall time; > 1 is faster than real time) of the
  step loop and of the whole run, and the same with the process CPU time (the steadier
  figure on a loaded machine);
* the chain's step time (all four FMUs and the master) as median, p99 and max, and as
  ratios to the step size (the share of a real-time step's budget it uses);
* the wall time outside the step loop (FMU loading, metrics, results file; no figure).

Several algorithms run in turn, each ``--repeats`` times (interleaved: classical, lqg, ...,
classical, lqg, ...), so that the machine's drift spreads over all of them.

``--json FILE`` also writes the figures (e.g. ``benchmarks/results/chain_rtf.json``, the
source of the numbers in docs/realtime.md and docs/kernels.md) with their provenance
(``meta``: date, commit, load average before and after, command;
``benchmarks/results_json.py``): per algorithm every run's figures and their medians
(``<algorithm>.rtf_median``: the stepping real-time factor, wall; ``rtf_cpu_median`` on
CPU time; ``step_median_ms_median`` ...), written atomically.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

sys.path.insert(0, str(ROOT / "benchmarks"))

from results_json import write_results  # noqa: E402

from cueing.runner import ensure_fmus, run_scenario  # noqa: E402
from cueing.scenario import load_scenario  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "lap.toml")
    ap.add_argument("--segment", type=float, help="stop time [s] (default: the whole lap)")
    ap.add_argument(
        "--algorithm",
        nargs="+",
        default=None,
        help="Cueing algorithm(s) (default: the scenario's); several run interleaved",
    )
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument(
        "--fmu-dir", type=Path, default=None, help="FMUs of another build (default: build them)"
    )
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    ap.add_argument(
        "--python-steps",
        action="store_true",
        help="diagnosis: count the FMUs' Python do_step calls (a profile hook: the timings "
        "are then not meaningful, and --json is refused)",
    )
    args = ap.parse_args()
    if args.python_steps and args.json is not None:
        ap.error("--python-steps: the timings of a profiled run are not written (--json)")
    if args.repeats < 1:
        ap.error(f"--repeats: got {args.repeats}, expected at least 1")

    load_before = os.getloadavg()
    base = load_scenario(args.scenario)
    if args.segment is not None:
        base = dataclasses.replace(base, stop_time=args.segment)
    default = base.parameters.get("Cueing", {}).get("algorithm", "classical")
    algorithms = args.algorithm or [default]
    fmus = ensure_fmus(args.fmu_dir, quiet=True)
    fmu_dir = next(iter(fmus.values())).parent
    runs: dict[str, list[dict[str, float]]] = {a: [] for a in algorithms}
    for _ in range(args.repeats):
        for algorithm in algorithms:
            params = {k: dict(v) for k, v in base.parameters.items()}
            params.setdefault("Cueing", {})["algorithm"] = algorithm
            scenario = dataclasses.replace(base, parameters=params)
            runs[algorithm].append(_run(scenario, algorithm, fmu_dir, args.python_steps))
    if args.json is not None:
        figures: dict[str, object] = {
            "scenario": base.name,
            "simulated_s": runs[algorithms[0]][0]["simulated_s"],
            "step_size_s": base.step_size,
            "repeats": args.repeats,
        }
        for algorithm, rows in runs.items():
            entry: dict[str, object] = {"runs": rows}
            for key in rows[0]:
                if key != "simulated_s":
                    entry[f"{key}_median"] = statistics.median(r[key] for r in rows)
            figures[algorithm] = entry
        write_results(args.json, figures, load_before)


def _run(scenario, algorithm: str, fmu_dir: Path, count: bool = False) -> dict[str, float]:
    """One run of ``scenario`` through the chain; prints and returns its figures (with
    ``count``, also how many doSteps each FMU ran in Python, not in its direct step)."""
    calls: dict[str, int] = {}

    def hook(frame, event, arg):  # the slaves' Python do_step (fmu_src/fmu_common.py)
        if event == "call" and frame.f_code.co_name == "do_step":
            name = type(frame.f_locals.get("self")).__name__
            calls[name] = calls.get(name, 0) + 1

    with tempfile.TemporaryDirectory() as out:
        if count:
            sys.setprofile(hook)
        c0, w0 = time.process_time(), time.perf_counter()
        try:
            run = run_scenario(scenario, out, fmu_dir=fmu_dir, progress=False, plot=False)
        finally:
            sys.setprofile(None)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    if count:
        print(f"  Python do_step calls: {calls}")
    tm = run.metrics["timing"]
    sim_time = run.metrics["scenario"]["stop_time"] - scenario.start_time
    h = scenario.step_size
    st = tm["step_time_s"]
    print(
        f"{scenario.name} ({algorithm}), {sim_time:.3f} s simulated, {tm['n_steps']} steps "
        f"of {h * 1e3:g} ms:"
    )
    print(
        f"  real-time factor: stepping {tm['real_time_factor']:.3f} (wall), "
        f"{tm['real_time_factor_cpu']:.3f} (CPU); whole run {sim_time / wall:.3f} (wall), "
        f"{sim_time / cpu:.3f} (CPU)"
    )
    print(
        f"  chain step time: median {st['median'] * 1e3:.3f} ms ({st['median'] / h:.2f} x h), "
        f"p99 {st['p99'] * 1e3:.3f} ms ({st['p99'] / h:.2f} x h), "
        f"max {st['max'] * 1e3:.3f} ms ({st['max'] / h:.2f} x h)"
    )
    rest = wall - tm["wall_time_s"]
    print(f"  outside the stepping (FMU loading, metrics, file): {rest:.2f} s")
    return {
        "simulated_s": sim_time,
        "rtf": tm["real_time_factor"],
        "rtf_cpu": tm["real_time_factor_cpu"],
        "rtf_whole_run": sim_time / wall,
        "step_median_ms": st["median"] * 1e3,
        "step_p99_ms": st["p99"] * 1e3,
        "step_max_ms": st["max"] * 1e3,
        "outside_stepping_s": rest,
    }


if __name__ == "__main__":
    main()
