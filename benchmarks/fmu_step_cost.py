#!/usr/bin/env python
"""Per-step cost of each FMU as a ratio to an empty pythonfmu FMU, and the issue-12 targets.

Usage::

    python benchmarks/fmu_step_cost.py [--steps 3000] [--repeats 1] [--no-scenario]
                                       [--calls fmpy|master] [--baseline-fmu-dir DIR]
                                       [--json FILE]

Each FMU is driven on its own with the inputs it receives in the default braking scenario
(recorded once through the full chain), timing ``setReal(inputs) + doStep +
getReal(outputs)`` per communication step (1 ms), which is what the master pays per FMU and
step. An *empty* pythonfmu FMU (one parameter, no inputs or outputs, ``do_step`` returns at
once; built here with pythonfmu) is the yardstick: what any pythonfmu slave costs through
fmpy before doing any work. All slaves are instantiated together and stepped in turn, step
by step (empty, Vehicle, Cueing with classical washout, with LQG, with the MPC in surge and
in six freedoms, Hexapod, Platform, empty, ...), so that the machine's speed drift (1.6x
on this VM) moves every figure alike.
Prints, per FMU, the median, p99 and max [us], the ratios ``median / median(empty)`` and
``p99 / p99(empty)``, the issue-12 target on the median ratio and whether it is met, and
the instantiation time (the first instance of an FMU imports its Python modules) and the
ratio of the means (the Cueing FMU with the MPC, rows ``Cueing/mpc`` and ``Cueing/mpc6``,
is judged on it: target ``m6x``, a solve every 40 steps), and the ratio of the mean process
CPU times (every FMU runs in this process; on a loaded machine the wall time includes the
waits for a core, the CPU time does not); then the
median and max wall time of the whole default scenario over ``--repeats`` runs
(instantiation included, FMU build excluded), unless ``--no-scenario`` (which then records
the inputs with one run).

``--calls fmpy`` (default; the issue-12 definition of the targets): fmpy's ``setReal``,
``doStep`` and ``getReal`` wrappers (which convert Python lists to ctypes arrays on every
call). ``--calls master``: the calls as :mod:`cueing.cosim` makes them, the C functions with
ctypes arguments made once, and with ``fmi2GetInteger``/``fmi2GetBoolean`` of the Integer and
Boolean outputs as well (the master reads them every step).

``--json FILE``: also write the figures as JSON (per FMU: median, p99, mean [us], their
ratios to the empty FMU, target, met; the date, the load average before and after, the
machine, the calls, the steps), e.g. ``benchmarks/results/fmu_step_cost_fmpy.json``: the
README's speed table is written from those files by ``python -m cueing.doctext --speed``.

With ``--calls fmpy`` a last row ``floor/Hexapod`` times fmpy's own ``setReal``,
``doStep`` and ``getReal`` code with the Hexapod FMU's value references (18 Real inputs, 36
Real outputs) on no-op Python callables in place of the FMU's C functions: fmpy's wrappers
and their ctypes array conversions without the foreign calls, a lower bound of what any FMU
with that interface costs through fmpy (the Hexapod's own row minus it is at most what the
FMU, the shim and the three foreign calls add).

``--baseline-fmu-dir DIR``: FMUs of another build (e.g. the previous commit's, built with
its ``build_fmu.py``) stepped in the same loop, printed as ``old <name>``: old and new
measured in the same run.
"""

from __future__ import annotations

import argparse
import ctypes
import datetime
import os
import platform
import statistics
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

# Before any FMU is loaded: an FMU's resources folder (on sys.path while it instantiates)
# holds a copy of pythonfmu without its binaries, which must not be the one imported here.
from pythonfmu.builder import FmuBuilder

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

sys.path.insert(0, str(ROOT / "benchmarks"))

from results_json import write_results  # noqa: E402

from cueing.runner import ensure_fmus, run_scenario  # noqa: E402
from cueing.scenario import load_scenario  # noqa: E402

#: Issue 12 targets: per-step median cost as a multiple of the empty pythonfmu FMU's.
TARGETS: dict[str, float] = {
    "Vehicle": 1.5,
    "Cueing": 3.0,
    "Cueing/lqg": 3.0,
    "Hexapod": 2.0,
    "Platform": 3.0,
}
#: Issue 12 target of the Cueing FMU with the MPC, on the *mean* per-step cost (a solve
#: every 40 steps, the other steps only integrate the held plan): <= 6x the empty FMU's mean.
#: ``Cueing/mpc`` is the paper's surge problem, ``Cueing/mpc6`` the coupled six-freedom one
#: (``mpc.freedoms = "all"``, no preview: the braking inputs carry no lap distance).
MEAN_TARGETS: dict[str, float] = {"Cueing/mpc": 6.0, "Cueing/mpc6": 6.0}

_EMPTY_SLAVE = textwrap.dedent(
    '''
    from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


    class Empty(Fmi2Slave):
        """One parameter (the schema needs a variable), no inputs or outputs; doStep
        returns at once (the yardstick of the benchmark)."""

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.p = 0.0
            self.register_variable(
                Real("p", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
            )

        def do_step(self, current_time, step_size):
            return True
    '''
)


def build_empty_fmu(folder: Path) -> Path:
    """Build the empty pythonfmu FMU (the yardstick) into ``folder``."""
    script = folder / "empty_slave.py"
    script.write_text(_EMPTY_SLAVE)
    return Path(FmuBuilder.build_FMU(script, dest=folder))


class Driven:
    """One FMU instance fed with recorded inputs, timing one communication step at a time."""

    def __init__(
        self,
        fmu: Path,
        recorded: np.ndarray | None,
        name: str,
        strings: dict[str, str],
        calls: str = "fmpy",
    ) -> None:
        md = read_model_description(str(fmu))
        by_name = {v.name: v for v in md.modelVariables}
        inputs = [v for v in md.modelVariables if v.causality == "input"]
        outputs = [v for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
        self.in_vr = [v.valueReference for v in inputs]
        self.out_vr = [v.valueReference for v in outputs]
        self.discrete = {
            kind: [
                v.valueReference
                for v in md.modelVariables
                if v.causality == "output" and v.type == kind
            ]
            for kind in ("Integer", "Boolean")
        }
        self.calls = calls
        self.values = (
            np.column_stack([recorded[v.name] for v in inputs])
            if inputs and recorded is not None
            else None
        )
        self.name = name
        self.cpu: list[float] = []  # process CPU time per step [s] (the FMU runs in-process)
        self.slave = FMU2Slave(
            guid=md.guid,
            unzipDirectory=extract(str(fmu)),
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name.replace("/", "_"),
        )
        t0 = time.perf_counter()
        self.slave.instantiate()
        self.instantiate_time = time.perf_counter() - t0
        self.slave.setupExperiment(startTime=0.0)
        for key, value in strings.items():
            self.slave.setString([by_name[key].valueReference], [value])
        if self.values is not None:
            self.slave.setReal(self.in_vr, self.values[0].tolist())
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()
        if calls == "master":
            self._master_calls()

    def _master_calls(self) -> None:
        """The C functions and their ctypes arguments, made once (as cueing.cosim does)."""
        dll, c_uint, c_double, c_int = self.slave.dll, ctypes.c_uint, ctypes.c_double, ctypes.c_int
        comp = ctypes.c_void_p(self.slave.component)

        def fn(name: str):
            f = dll[name]
            f.restype = c_int
            return f

        def vrs(refs: list[int]) -> ctypes.Array:
            return (c_uint * max(len(refs), 1))(*refs)

        self._in_c = (c_double * max(len(self.in_vr), 1))()
        self._in_np = np.ctypeslib.as_array(self._in_c)[: len(self.in_vr)]
        self._t_c, self._h_c = c_double(0.0), c_double(1e-3)
        calls = []
        if self.in_vr:
            calls.append((fn("fmi2SetReal"), (comp, vrs(self.in_vr), len(self.in_vr), self._in_c)))
        calls.append((fn("fmi2DoStep"), (comp, self._t_c, self._h_c, c_int(1))))
        out = (c_double * max(len(self.out_vr), 1))()
        calls.append((fn("fmi2GetReal"), (comp, vrs(self.out_vr), len(self.out_vr), out)))
        for kind, refs in self.discrete.items():
            if refs:
                buf = (c_int * len(refs))()
                calls.append((fn(f"fmi2Get{kind}"), (comp, vrs(refs), len(refs), buf)))
        self._calls = calls
        self._keep = (out,)

    def step(self, k: int) -> float:
        if self.calls == "master":
            return self._master_step(k)
        return self._fmpy_step(k)

    def _master_step(self, k: int) -> float:
        if self.values is not None:
            self._in_np[:] = self.values[min(k + 1, len(self.values) - 1)]
        self._t_c.value = k * 1e-3
        c0 = time.process_time()
        t0 = time.perf_counter()
        for f, args in self._calls:
            if f(*args) > 1:
                raise RuntimeError(f"{self.name}: an FMI call failed at step {k}")
        wall = time.perf_counter() - t0
        self.cpu.append(time.process_time() - c0)
        return wall

    def _fmpy_step(self, k: int) -> float:
        row = None if self.values is None else self.values[min(k + 1, len(self.values) - 1)]
        rowlist = None if row is None else row.tolist()
        s = self.slave
        c0 = time.process_time()
        t0 = time.perf_counter()
        if rowlist is not None:
            s.setReal(self.in_vr, rowlist)
        s.doStep(k * 1e-3, 1e-3)
        s.getReal(self.out_vr)
        wall = time.perf_counter() - t0
        self.cpu.append(time.process_time() - c0)
        return wall

    def free(self) -> None:
        self.slave.terminate()
        # fmi2FreeInstance only, no dlclose (fmpy's freeInstance also unloads the library):
        # unloading a pythonfmu binary runs its destructor, which tears down interpreter
        # state while this interpreter lives on, and can corrupt the heap ("corrupted
        # double-linked list" at exit; cueing.cosim frees its FMUs the same way).
        self.slave.fmi2FreeInstance(self.slave.component)


class Floor:
    """fmpy's setReal/doStep/getReal bodies on no-op callables, with the value references
    of ``like`` (a :class:`Driven` with ``--calls fmpy``): the cost of fmpy's wrappers and
    their ctypes conversions alone (see the module notes)."""

    def __init__(self, like: Driven) -> None:
        self.name = f"floor/{like.name}"
        self.in_vr, self.out_vr, self.values = like.in_vr, like.out_vr, like.values
        self.instantiate_time = 0.0
        self.cpu: list[float] = []
        self.component = ctypes.c_void_p(0)

    @staticmethod
    def fmi2SetReal(*args: object) -> None:  # noqa: N802 (fmpy's attribute names)
        return None

    fmi2GetReal = fmi2SetReal  # noqa: N815
    fmi2DoStep = fmi2SetReal  # noqa: N815

    def step(self, k: int) -> float:
        row = None if self.values is None else self.values[min(k + 1, len(self.values) - 1)]
        rowlist = None if row is None else row.tolist()
        c0 = time.process_time()
        t0 = time.perf_counter()
        if rowlist is not None:
            FMU2Slave.setReal(self, self.in_vr, rowlist)
        FMU2Slave.doStep(self, k * 1e-3, 1e-3)
        FMU2Slave.getReal(self, self.out_vr)
        wall = time.perf_counter() - t0
        self.cpu.append(time.process_time() - c0)
        return wall

    def free(self) -> None:
        pass


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--no-scenario", action="store_true", help="skip the wall-time runs")
    parser.add_argument(
        "--calls",
        choices=("fmpy", "master"),
        default="fmpy",
        help="fmpy's wrappers (the targets' definition) or the master's direct C calls",
    )
    parser.add_argument(
        "--baseline-fmu-dir",
        type=Path,
        default=None,
        help="FMUs of another build, stepped in the same loop as 'old <name>'",
    )
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = parser.parse_args()
    load_before = os.getloadavg()
    started = datetime.datetime.now(datetime.UTC)

    fmus = ensure_fmus(quiet=True)
    scenario = load_scenario(ROOT / "scenarios" / "braking.toml")
    walls = []
    recorded = None
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(1 if args.no_scenario else args.repeats):
            t0 = time.perf_counter()
            run = run_scenario(scenario, Path(tmp) / str(i), progress=False, plot=False)
            walls.append(time.perf_counter() - t0)
            recorded = run.result
        assert recorded is not None
        empty = build_empty_fmu(Path(tmp))
        n_steps = min(args.steps, recorded.size - 1)
        c = args.calls
        driven: list[Driven | Floor] = [Driven(empty, None, "empty", {}, c)]
        sets = [("", fmus)]
        if args.baseline_fmu_dir is not None:
            sets.append(("old ", ensure_fmus(args.baseline_fmu_dir)))
        for prefix, paths in sets:
            driven += [Driven(paths["Vehicle"], recorded, prefix + "Vehicle", {}, c)]
            driven += [Driven(paths["Cueing"], recorded, prefix + "Cueing", {}, c)]
            lqg = {"algorithm": "lqg"}
            driven += [Driven(paths["Cueing"], recorded, prefix + "Cueing/lqg", lqg, c)]
            mpc = {"algorithm": "mpc"}
            driven += [Driven(paths["Cueing"], recorded, prefix + "Cueing/mpc", mpc, c)]
            mpc6 = {"algorithm": "mpc", "mpc.freedoms": "all"}
            driven += [Driven(paths["Cueing"], recorded, prefix + "Cueing/mpc6", mpc6, c)]
            driven += [
                Driven(paths[n], recorded, prefix + n, {}, c) for n in ("Hexapod", "Platform")
            ]
        if c == "fmpy":
            driven.append(
                Floor(next(d for d in driven if isinstance(d, Driven) and d.name == "Hexapod"))
            )
        cost = np.empty((len(driven), n_steps))
        for k in range(n_steps):
            for j, d in enumerate(driven):
                cost[j, k] = d.step(k)
        for d in driven:
            d.free()
    cost *= 1e6
    med0, p990 = float(np.median(cost[0])), float(np.percentile(cost[0], 99))
    how = (
        "setReal + doStep + getReal through fmpy's wrappers"
        if args.calls == "fmpy"
        else "setReal + doStep + getReal/Integer/Boolean as the master calls them"
    )
    mean0 = float(np.mean(cost[0]))
    cpu_mean0 = float(np.mean(driven[0].cpu))
    print(
        f"per-step cost ({how}), {n_steps} steps of 1 ms, braking inputs, all FMUs stepped in turn"
    )
    head = (
        f"{'FMU':<15} {'median':>8} {'p99':>8} {'max':>8}  {'median/empty':>12} "
        f"{'p99/empty':>10}  {'target':>6}  {'met':>3}  {'1st load [s]':>12}  "
        f"{'mean/empty':>10}  {'CPU mean/empty':>14}"
    )
    print(head)
    print(f"{'':<15} {'[us]':>8} {'[us]':>8} {'[us]':>8}")
    sum_median = 0.0
    table: dict[str, dict[str, float | str | bool | None]] = {}
    for j, d in enumerate(driven):
        c = cost[j]
        med, p99 = float(np.median(c)), float(np.percentile(c, 99))
        if d.name in ("Vehicle", "Cueing", "Hexapod", "Platform"):
            sum_median += med
        target = TARGETS.get(d.name)
        mean_ratio = float(np.mean(c)) / mean0
        met = "" if target is None else ("yes" if med / med0 <= target else "no")
        tgt = "" if target is None else f"{target:.1f}x"
        mean_target = MEAN_TARGETS.get(d.name)
        if mean_target is not None:  # judged on the mean (module notes)
            met = "yes" if mean_ratio <= mean_target else "no"
            tgt = f"m{mean_target:.0f}x"
        table[d.name] = {
            "median_us": med,
            "p99_us": p99,
            "mean_us": float(np.mean(c)),
            "median_ratio": med / med0,
            "p99_ratio": p99 / p990,
            "mean_ratio": mean_ratio,
            "cpu_mean_ratio": float(np.mean(d.cpu)) / cpu_mean0,
            "target": tgt,
            "met": met == "yes" if met else None,
        }
        print(
            f"{d.name:<15} {med:8.1f} {p99:8.1f} {c.max():8.0f}  {med / med0:11.2f}x "
            f"{p99 / p990:9.2f}x  {tgt:>6}  {met:>3}  {d.instantiate_time:12.3f}  "
            f"{mean_ratio:9.2f}x  {float(np.mean(d.cpu)) / cpu_mean0:13.2f}x"
        )
    print(
        f"chain (Vehicle + Cueing + Hexapod + Platform) median sum "
        f"{sum_median:.0f} us per 1 ms step ({sum_median / med0:.1f} x empty)"
    )
    if not args.no_scenario:
        print(
            f"default scenario ({recorded.size - 1} steps): wall time median "
            f"{statistics.median(walls):.2f} s, max {max(walls):.2f} s over {len(walls)} runs"
        )
    if args.json is not None:
        doc = {
            "benchmark": "benchmarks/fmu_step_cost.py",
            "started_utc": started.strftime("%Y-%m-%dT%H:%M:%SZ"),
            "load_average_before": list(load_before),
            "load_average_after": list(os.getloadavg()),
            "cpus": os.cpu_count(),
            "machine": f"{platform.system()} {platform.machine()}",
            "python": platform.python_version(),
            "calls": args.calls,
            "steps": n_steps,
            "fmus": table,
            "chain_median_sum_us": sum_median,
        }
        write_results(args.json, doc, load_before)  # with "meta": date, commit, command
    return 0


if __name__ == "__main__":
    sys.exit(main())
