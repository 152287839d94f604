#!/usr/bin/env python
"""Solve time of the NOC baseline: surge braking, a six-DOF lap, and the window loss.

Usage::

    python benchmarks/noc_solve_time.py [--repeats 3] [--release-time T]   # surge braking
    python benchmarks/noc_solve_time.py --lap [--start 0] [--duration 90]  # six-DOF lap
    python benchmarks/noc_solve_time.py --lap --scenario scenarios/lap.toml  # = cueing noc
    python benchmarks/noc_solve_time.py --window-loss [--start 10] [--duration 20]

Surge braking: per repeat the wall time of :func:`cueing.noc.solve_noc` (problem build +
IPOPT), IPOPT's own wall time and iteration count, then the median and max. Target: <= 5 s.

``--lap``: the lap formulation of ``cueing noc scenarios/lap.toml``
(:func:`cueing.compare.lap_noc_parameters`, six DOF, receding windows, compiled derivatives,
the lap's IPOPT settings; with ``--pieces`` also independent pieces between the braking
onsets solved by two worker processes) on ``--duration`` seconds of flying laps of the
built-in circuit from ``--start`` at 100 Hz (90 s: 9001 nodes). Prints wall time, CPU time
(this process and its workers, ``getrusage``), the peak resident memory (``ru_maxrss`` of
this process and of the largest worker; their sum with two workers bounds the total), the
load average (``os.getloadavg``) and every window's iterations. Target: <= 120 s and <= 8
GiB (aim 60 s). With ``--scenario`` the problem is exactly that of ``cueing noc SCENARIO``
(:func:`cueing.compare.solve_scenario_noc`: the scenario's motion, its platform tightened by
the comparison's limit margins and the Cueing FMU's stroke margin). The wall time is only
meaningful on an idle machine: CPU time and load are printed with it.

``--window-loss``: a ``--duration`` s segment (from ``--start``) solved with the lap's
settings and with the reference settings (one solve, no rest points, tolerance 1e-8,
adaptive barrier, up to 3000 iterations); prints both six-channel costs, iterations and
the relative loss.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import resource
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from cueing.compare import lap_noc_parameters  # noqa: E402
from cueing.hexapod import default_hexapod  # noqa: E402
from cueing.lap import lap_motion  # noqa: E402
from cueing.noc import NOCParameters, channel_costs, solve_noc  # noqa: E402
from cueing.vehicle import VehicleMotion, braking_manoeuvre  # noqa: E402


def _lap(duration: float, start: float = 0.0) -> VehicleMotion:
    lap = lap_motion(laps=max(1, math.ceil((start + duration) / 80.0)), dt=0.01)
    k = (lap.time >= start - 1e-9) & (lap.time <= start + duration + 1e-9)
    return VehicleMotion(
        lap.time[k] - lap.time[k][0],
        lap.specific_force[k],
        lap.angular_velocity[k],
        lap.lap_distance[k],
        lap.speed[k],
    )


def _cpu() -> tuple[float, float]:
    me = resource.getrusage(resource.RUSAGE_SELF)
    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime, ch.ru_utime + ch.ru_stime


def _lap_params(pieces: bool) -> NOCParameters:
    p = lap_noc_parameters()
    return dataclasses.replace(p, rest_points="braking", workers=2) if pieces else p


def lap_benchmark(duration: float, start: float, pieces: bool, scenario: Path | None) -> None:
    params = _lap_params(pieces)
    load0 = os.getloadavg()[0]
    wall0, (cpu0, ch0) = time.perf_counter(), _cpu()
    if scenario is not None:
        from cueing.compare import solve_scenario_noc
        from cueing.scenario import load_scenario

        sc = load_scenario(scenario)
        params = dataclasses.replace(params, **sc.noc)
        res = solve_scenario_noc(sc, params, progress=True)
        start, duration = float(res.time[0]), float(res.time[-1] - res.time[0])
    else:
        res = solve_noc(_lap(duration, start), default_hexapod(), params, progress=True)
    wall = time.perf_counter() - wall0
    cpu1, ch1 = _cpu()
    cpu, cpu_ch = cpu1 - cpu0, ch1 - ch0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # KiB -> GiB
    rss_ch = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 2**20
    its = [w["iterations"] for w in res.metadata["windows"]]
    print(
        f"six-DOF lap [{start}, {start + duration}] s: {res.time.size} nodes, "
        f"{len(its)} windows (rest points {params.rest_points!r}, windows of {params.window} s "
        f"overlapping by {params.overlap} s), {params.workers} worker(s), "
        f"{res.iterations} IPOPT iterations (per window {its})"
    )
    for w in res.metadata["windows"]:
        print(
            f"  [{w['start']:6.2f}, {w['end']:6.2f}] s: {w['iterations']} it, "
            f"IPOPT {w['ipopt_time']:.1f} s wall, {w['status']}"
        )
    print(
        f"wall {wall:.1f} s; CPU {cpu + cpu_ch:.1f} s (this process {cpu:.1f}, workers "
        f"{cpu_ch:.1f}); load average {load0:.1f} -> {os.getloadavg()[0]:.1f} on "
        f"{os.cpu_count()} cores; peak RSS {rss:.2f} GiB here, {rss_ch:.2f} GiB the largest "
        f"worker"
    )
    per = channel_costs(res.time, res.reference_perception, res.achieved_perception)
    print(
        f"six-channel cost {res.cost:.6g} (m/s^2)^2 s; per channel "
        f"{np.array2string(per, precision=4)}"
    )
    print(
        f"target <= 120 s wall: {'met' if wall <= 120 else 'MISSED'}; "
        f"<= 8 GiB: {'met' if rss + params.workers * rss_ch <= 8 else 'MISSED'}"
    )


def window_loss(duration: float, start: float, pieces: bool) -> None:
    motion = _lap(duration, start)
    fast = _lap_params(pieces)
    # IPOPT's defaults with tolerance 1e-8 did not converge in 500 iterations on [6.5, 11] s
    # (docs/noc6.md): the reference is tight but has the adaptive barrier and 3000 iterations
    reference = NOCParameters(
        freedoms=fast.freedoms, end_condition=fast.end_condition, compiled=True,
        max_iter=3000, ipopt_options={"mu_strategy": "adaptive"},
    )  # fmt: skip
    rows = []
    for name, p in (("reference (one solve, tol 1e-8)", reference), ("lap settings", fast)):
        t0 = time.perf_counter()
        c0 = sum(_cpu())
        res = solve_noc(motion, default_hexapod(), p, progress=True)
        wall, cpu = time.perf_counter() - t0, sum(_cpu()) - c0
        rows.append(res.cost)
        print(
            f"{name}: cost {res.cost:.8g}, wall {wall:.1f} s, CPU {cpu:.1f} s, "
            f"{res.iterations} iterations "
            f"{[w['iterations'] for w in res.metadata['windows']]}, load "
            f"{os.getloadavg()[0]:.1f}",
            flush=True,
        )
    loss = rows[1] / rows[0] - 1.0
    print(f"segment [{start}, {start + duration}] s: loss of the lap settings {100 * loss:+.3f} %")


def chunk_loss(duration: float, start: float, chunks: int, json_path: Path | None) -> None:
    """The lap settings with one chain of windows against `chunks` chunks on two workers,
    on the same segment in the same run (the chain first, then the chunks)."""
    motion = _lap(duration, start)
    seq = dataclasses.replace(lap_noc_parameters(), chunks=1, workers=1)
    par = dataclasses.replace(seq, chunks=chunks, workers=2)
    rows: dict[str, dict[str, object]] = {}
    load_first = os.getloadavg()
    for key, name, p in (
        ("chain", "one chain of windows", seq),
        ("chunks", f"{chunks} chunks, 2 workers", par),
    ):
        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        (me0, ch0) = _cpu()
        res = solve_noc(motion, default_hexapod(), p, progress=True)
        wall = time.perf_counter() - t0
        me1, ch1 = _cpu()
        windows = res.metadata["windows"]
        rows[key] = {
            "cost": float(res.cost),
            "wall_s": wall,
            "cpu_s": (me1 - me0) + (ch1 - ch0),
            "cpu_this_process_s": me1 - me0,
            "cpu_workers_s": ch1 - ch0,
            "iterations": int(res.iterations),
            "windows": len(windows),
            "join_windows": sum(1 for w in windows if w.get("join")),
            "rejoin_windows": sum(1 for w in windows if w.get("rejoin")),
            "load_before": load0,
            "load_after": os.getloadavg()[0],
        }
        r = rows[key]
        print(
            f"{name}: cost {res.cost:.8g}, wall {wall:.1f} s, CPU {r['cpu_s']:.1f} s "
            f"(this process {r['cpu_this_process_s']:.1f}), {res.iterations} iterations in "
            f"{len(windows)} windows ({r['join_windows']} joins, {r['rejoin_windows']} rejoin), "
            f"load {load0:.1f} -> {r['load_after']:.1f}",
            flush=True,
        )
    c, k = rows["chain"], rows["chunks"]
    fig = {
        "segment_s": [start, start + duration],
        "chunks": chunks,
        "chain": c,
        "chunked": k,
        "cost_ratio": float(k["cost"]) / float(c["cost"]),  # type: ignore[arg-type]
        "loss_percent": 100.0 * (float(k["cost"]) / float(c["cost"]) - 1.0),  # type: ignore[arg-type]
        "wall_ratio": float(k["wall_s"]) / float(c["wall_s"]),  # type: ignore[arg-type]
        "cpu_ratio": float(k["cpu_s"]) / float(c["cpu_s"]),  # type: ignore[arg-type]
    }
    print(
        f"segment [{start}, {start + duration}] s: {chunks} chunks against one chain: cost "
        f"{100 * (fig['cost_ratio'] - 1):+.3f} %, wall x{fig['wall_ratio']:.2f}, CPU "
        f"x{fig['cpu_ratio']:.2f}"
    )
    if json_path is not None:
        from results_json import write_results

        print(f"  wrote {write_results(json_path, fig, load_first)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--release-time", type=float, default=-math.inf)
    parser.add_argument("--lap", action="store_true", help="six-DOF lap benchmark")
    parser.add_argument("--window-loss", action="store_true", help="windows against one solve")
    parser.add_argument(
        "--pieces", action="store_true", help="pieces at the braking onsets on two workers"
    )
    parser.add_argument(
        "--chunk-loss", type=int, default=0, metavar="K",
        help="one chain of windows against K chunks on two workers",
    )  # fmt: skip
    parser.add_argument("--duration", type=float, default=None, help="[s]")
    parser.add_argument(
        "--scenario", type=Path, default=None, help="with --lap: the problem of `cueing noc`"
    )
    parser.add_argument("--start", type=float, default=10.0, help="segment start [s]")
    parser.add_argument("--json", type=Path, default=None, help="with --chunk-loss: figures")
    args = parser.parse_args()
    args.start_given = any(a.startswith("--start") for a in sys.argv[1:])
    if args.lap:
        lap_benchmark(
            args.duration or 90.0,
            args.start if args.start_given else 0.0,
            args.pieces,
            args.scenario,
        )
        return
    if args.chunk_loss:
        chunk_loss(args.duration or 12.0, args.start, args.chunk_loss, args.json)
        return
    if args.window_loss:
        window_loss(args.duration or 20.0, args.start, args.pieces)
        return
    motion = braking_manoeuvre()
    hexapod = default_hexapod()
    params = NOCParameters(release_time=args.release_time)
    walls, ipopt, iters = [], [], []
    for i in range(args.repeats):
        t0 = time.perf_counter()
        res = solve_noc(motion, hexapod, params)
        walls.append(time.perf_counter() - t0)
        ipopt.append(res.metadata["ipopt_time"])
        iters.append(res.iterations)
        print(
            f"run {i}: {walls[-1]:.2f} s total, IPOPT {ipopt[-1]:.2f} s, "
            f"{res.iterations} iterations, status {res.status}, cost {res.cost:.4f}"
        )
    n = res.time.size
    print(
        f"default braking manoeuvre, {n} nodes at {1 / params.sample_time:.0f} Hz, "
        f"{res.metadata['n_variables']} variables, {res.metadata['n_constraints']} constraints"
    )
    print(
        f"solve time: median {statistics.median(walls):.2f} s, max {max(walls):.2f} s "
        f"(IPOPT median {statistics.median(ipopt):.2f} s); iterations {sorted(set(iters))}"
    )
    print(f"target <= 5 s: {'met' if max(walls) <= 5.0 else 'MISSED'}")


if __name__ == "__main__":
    main()
