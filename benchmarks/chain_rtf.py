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
from typing import Any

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
    ap.add_argument(
        "--breakdown",
        action="store_true",
        help="diagnosis: the thread CPU time of each FMU's doStep, of its Python doStep (the "
        "samples its direct step left to Python) and of the master around them, and why the "
        "Cueing FMU's Python samples ran in Python (timers around every call: --json is "
        "refused)",
    )
    ap.add_argument(
        "--breakdown-json",
        type=Path,
        default=None,
        help="with --breakdown: also write its figures here (e.g. "
        "benchmarks/results/chain_breakdown.json)",
    )
    args = ap.parse_args()
    if args.breakdown_json is not None and not args.breakdown:
        ap.error("--breakdown-json: needs --breakdown")
    if args.python_steps and args.json is not None:
        ap.error("--python-steps: the timings of a profiled run are not written (--json)")
    if args.breakdown and args.json is not None:
        ap.error("--breakdown: the timings of an instrumented run are not written (--json)")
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
    runs: dict[str, list[dict[str, Any]]] = {a: [] for a in algorithms}
    for _ in range(args.repeats):
        for algorithm in algorithms:
            params = {k: dict(v) for k, v in base.parameters.items()}
            params.setdefault("Cueing", {})["algorithm"] = algorithm
            scenario = dataclasses.replace(base, parameters=params)
            runs[algorithm].append(
                _run(scenario, algorithm, fmu_dir, args.python_steps, args.breakdown)
            )
    if args.breakdown_json is not None:
        split: dict[str, object] = {
            "scenario": base.name,
            "simulated_s": runs[algorithms[0]][0]["simulated_s"],
            "step_size_s": base.step_size,
            "repeats": args.repeats,
        }
        for algorithm, rows in runs.items():
            split[algorithm] = {"runs": [r["breakdown"] for r in rows]}
        write_results(args.breakdown_json, split, load_before)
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


def _run(
    scenario, algorithm: str, fmu_dir: Path, count: bool = False, breakdown: bool = False
) -> dict[str, Any]:
    """One run of ``scenario`` through the chain; prints and returns its figures (with
    ``count``, also how many doSteps each FMU ran in Python, not in its direct step; with
    ``breakdown``, where the CPU time went, :class:`_Breakdown`)."""
    calls: dict[str, int] = {}
    split = _Breakdown() if breakdown else None

    def hook(frame, event, arg):  # the slaves' Python do_step (fmu_src/fmu_common.py)
        if event == "call" and frame.f_code.co_name == "do_step":
            name = type(frame.f_locals.get("self")).__name__
            calls[name] = calls.get(name, 0) + 1

    with tempfile.TemporaryDirectory() as out:
        if count:
            sys.setprofile(hook)
        c0, w0 = time.process_time(), time.perf_counter()
        try:
            if split is not None:
                split.install()
            run = run_scenario(scenario, out, fmu_dir=fmu_dir, progress=False, plot=False)
        finally:
            sys.setprofile(None)
            if split is not None:
                split.uninstall()
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    if count:
        print(f"  Python do_step calls: {calls}")
    extra: dict[str, object] = {}
    if split is not None:
        extra["breakdown"] = split.report(run.metrics["timing"]["cpu_time_s"])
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
    figures: dict[str, Any] = {
        "simulated_s": sim_time,
        "rtf": tm["real_time_factor"],
        "rtf_cpu": tm["real_time_factor_cpu"],
        "rtf_whole_run": sim_time / wall,
        "step_median_ms": st["median"] * 1e3,
        "step_p99_ms": st["p99"] * 1e3,
        "step_max_ms": st["max"] * 1e3,
        "outside_stepping_s": rest,
        **extra,
    }
    return figures


class _Breakdown:
    """Where a run's stepping CPU time goes (diagnosis of ``--breakdown``).

    Wraps each FMU's ``fmi2DoStep`` in the master (``cueing.cosim._StepPlan``) and each
    FMU slave's Python ``do_step`` (its class, found after instantiation: pythonfmu calls
    the method by name) in thread-CPU timers. Per FMU: the doStep time, of which in its
    Python ``do_step`` (the samples the compiled direct step left to Python; the rest is
    the shim and the direct step), and the master's share (the stepping CPU time minus
    every doStep: the loop, ``fmi2SetReal``/``fmi2GetReal``, recording). For the Cueing
    FMU's Python samples, what the safety layer did in them (a fault, braked, backed off,
    limited, an SVD ran: its singular-value reference changed; else "other"), each sample
    counted once under the first that applies, from the counters the layer keeps. The
    timers (about 1 us a call) inflate the figures a little; the ratios are what this is
    for.
    """

    REASONS = ("first", "fault", "brake", "backoff", "limited", "svd", "other")

    def __init__(self) -> None:
        self.fmu: dict[str, list[float]] = {}  # name: [doStep cpu, Python cpu, n, n Python]
        self.reasons: dict[str, int] = dict.fromkeys(self.REASONS, 0)
        self.reason_cpu: dict[str, float] = dict.fromkeys(self.REASONS, 0.0)
        self._undo: list[tuple[object, str, object]] = []
        self._patched: set[Any] = set()

    def install(self) -> None:
        import gc

        from cueing import cosim

        plan_cls = cosim._StepPlan
        orig_init = plan_cls.__init__
        me = self
        clock = time.thread_time

        def init(plan, sim, inst, *a, **k):
            orig_init(plan, sim, inst, *a, **k)
            acc = me.fmu.setdefault(inst.name, [0.0, 0.0, 0, 0])
            fn = plan.do_step

            def timed(*args):
                t = clock()
                status = fn(*args)
                acc[0] += clock() - t
                acc[2] += 1
                return status

            plan.do_step = timed
            for obj in gc.get_objects():  # the slaves, now instantiated
                cls = type(obj)
                if hasattr(obj, "_direct_ctx") and cls.__name__ == inst.name:
                    me._patch_slave(cls, acc)

        self._undo.append((plan_cls, "__init__", orig_init))
        setattr(plan_cls, "__init__", init)  # noqa: B010

    def _patch_slave(self, cls: Any, acc: list[float]) -> None:
        if cls in self._patched:
            return
        self._patched.add(cls)
        orig = cls.do_step
        me = self
        clock = time.thread_time
        cueing = cls.__name__ == "Cueing"

        def do_step(slave, current_time, step_size):
            if cueing:
                before = me._layer_counts(slave)
            t = clock()
            try:
                return orig(slave, current_time, step_size)
            finally:
                spent = clock() - t
                acc[1] += spent
                acc[3] += 1
                if cueing:
                    reason = me._reason(slave, before)
                    me.reasons[reason] += 1
                    me.reason_cpu[reason] += spent

        self._undo.append((cls, "do_step", orig))
        cls.do_step = do_step

    @staticmethod
    def _layer_counts(slave) -> tuple[float, ...] | None:
        layer = getattr(slave, "layer", None)
        if layer is None:
            return None
        return (layer.n_active_steps, layer.n_fault_steps, layer.n_backoffs, layer._sig_ref)

    def _reason(self, slave, before: tuple[float, ...] | None) -> str:
        layer = getattr(slave, "layer", None)
        after = self._layer_counts(slave)
        if before is None or after is None or layer is None:
            return "first"
        d = [a != b for a, b in zip(after, before, strict=True)]
        chain = slave.chain
        if d[1] or (chain is not None and chain.fault):
            return "fault"
        if layer.active and layer.last_scale == 0.0 and d[2]:
            return "brake"
        if d[2]:
            return "backoff"
        if d[0]:
            return "limited"
        if d[3]:
            return "svd"
        return "other"

    def uninstall(self) -> None:
        for owner, name, value in reversed(self._undo):
            setattr(owner, name, value)
        self._undo.clear()

    def report(self, stepping_cpu: float) -> dict[str, object]:
        """Print the breakdown; return it (CPU seconds, counts) for ``--breakdown-json``."""
        total = sum(v[0] for v in self.fmu.values())
        print(f"  CPU breakdown of the stepping ({stepping_cpu:.2f} s CPU):")
        for name, (cpu, py, n, n_py) in self.fmu.items():
            print(
                f"    {name:10s} doStep {cpu:7.2f} s ({100 * cpu / stepping_cpu:5.1f} %), "
                f"of which Python {py:7.2f} s in {n_py} of {n} steps "
                f"({1e6 * py / max(n_py, 1):.0f} us each); compiled "
                f"{1e6 * (cpu - py) / max(n - n_py, 1):.1f} us a step"
            )
        rest = stepping_cpu - total
        print(f"    master     {rest:7.2f} s ({100 * rest / stepping_cpu:5.1f} %)")
        print("  Cueing Python samples by reason (count, CPU s):")
        for r in self.REASONS:
            if self.reasons[r]:
                print(f"    {r:10s} {self.reasons[r]:6d}  {self.reason_cpu[r]:7.2f} s")
        fmus: dict[str, object] = {
            name: {
                "dostep_cpu_s": cpu,
                "python_cpu_s": py,
                "steps": n,
                "python_steps": n_py,
                "share": cpu / stepping_cpu,
                "compiled_us_per_step": 1e6 * (cpu - py) / max(n - n_py, 1),
            }
            for name, (cpu, py, n, n_py) in self.fmu.items()
        }
        return {
            "stepping_cpu_s": stepping_cpu,
            "fmus": fmus,
            "master_cpu_s": rest,
            "master_share": rest / stepping_cpu,
            "cueing_python_reasons": {r: self.reasons[r] for r in self.REASONS},
        }


if __name__ == "__main__":
    main()
