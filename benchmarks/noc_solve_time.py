#!/usr/bin/env python
"""Solve time of the NOC baseline: surge braking, a six-DOF lap, and the window loss.

Usage::

    python benchmarks/noc_solve_time.py [--repeats 3] [--release-time T]   # surge braking
    python benchmarks/noc_solve_time.py --lap [--duration 90]              # six-DOF lap
    python benchmarks/noc_solve_time.py --window-loss [--duration 20]      # windows vs one

Surge braking: per repeat the wall time of :func:`cueing.noc.solve_noc` (problem build +
IPOPT), IPOPT's own wall time and iteration count, then the median and max. Target: <= 5 s.

``--lap``: the lap formulation of ``cueing noc scenarios/lap.toml``
(:func:`cueing.compare.lap_noc_parameters`, six DOF, receding windows, compiled
derivatives) on ``--duration`` seconds of flying laps of the built-in circuit at 100 Hz
(90 s: 9001 nodes). Prints wall and CPU time (``time.process_time``, this process), the
peak resident memory (``getrusage`` ``ru_maxrss``) and the windows. Target: <= 120 s and
<= 8 GiB (aim 60 s). The wall time is only meaningful on an idle machine: the ratio of CPU
to wall time is printed with it.

``--window-loss``: a ``--duration`` s segment (from ``--start``) solved once and with the
lap's windows; prints both six-channel costs and the relative loss.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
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


def lap_benchmark(duration: float) -> None:
    motion = _lap(duration)
    params = lap_noc_parameters()
    wall0, cpu0 = time.perf_counter(), time.process_time()
    res = solve_noc(motion, default_hexapod(), params, progress=True)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # KiB -> GiB
    print(
        f"six-DOF lap: {res.time.size} nodes, {len(res.metadata['windows'])} windows of "
        f"{params.window} s (overlap {params.overlap} s), {res.iterations} IPOPT iterations"
    )
    for w in res.metadata["windows"]:
        print(
            f"  [{w['start']:6.2f}, {w['end']:6.2f}] s: {w['iterations']} it, "
            f"{w['ipopt_time']:.1f} s, {w['status']}"
        )
    print(
        f"wall {wall:.1f} s, CPU {cpu:.1f} s (CPU/wall {cpu / wall:.2f}), "
        f"IPOPT {res.metadata['ipopt_time']:.1f} s, peak RSS {rss:.2f} GiB"
    )
    per = channel_costs(res.time, res.reference_perception, res.achieved_perception)
    print(
        f"six-channel cost {res.cost:.6g} (m/s^2)^2 s; per channel "
        f"{np.array2string(per, precision=4)}"
    )
    print(
        f"target <= 120 s wall: {'met' if wall <= 120 else 'MISSED'}; "
        f"<= 8 GiB: {'met' if rss <= 8 else 'MISSED'}"
    )


def window_loss(duration: float, start: float) -> None:
    motion = _lap(duration, start)
    windowed = lap_noc_parameters()
    full = dataclasses.replace(windowed, window=None)
    rows = []
    for name, p in (("one solve", full), ("windows", windowed)):
        t0 = time.perf_counter()
        res = solve_noc(motion, default_hexapod(), p, progress=True)
        rows.append((name, res.cost, time.perf_counter() - t0, res.iterations))
        print(
            f"{name}: cost {res.cost:.8g}, {time.perf_counter() - t0:.1f} s, "
            f"{res.iterations} iterations",
            flush=True,
        )
    loss = rows[1][1] / rows[0][1] - 1.0
    print(f"segment [{start}, {start + duration}] s: window loss {100 * loss:+.3f} %")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--release-time", type=float, default=-math.inf)
    parser.add_argument("--lap", action="store_true", help="six-DOF lap benchmark")
    parser.add_argument("--window-loss", action="store_true", help="windows against one solve")
    parser.add_argument("--duration", type=float, default=None, help="[s]")
    parser.add_argument("--start", type=float, default=10.0, help="segment start [s]")
    args = parser.parse_args()
    if args.lap:
        lap_benchmark(args.duration or 90.0)
        return
    if args.window_loss:
        window_loss(args.duration or 20.0, args.start)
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
