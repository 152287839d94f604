#!/usr/bin/env python
"""The whole-lap NOC exactly as a user runs it: ``cueing noc scenarios/lap.toml --out FILE``.

Usage::

    nice python benchmarks/noc_lap.py [--scenario scenarios/lap.toml] \
        [--json benchmarks/results/noc_lap.json]

Runs the command in a child process (``nice`` is inherited: run this script under ``nice``
on a shared machine) and reports its wall time, CPU time (user and system, the command and
its worker processes, ``getrusage(RUSAGE_CHILDREN)``), peak resident memory (``ru_maxrss``:
the largest single process; with two processes their sum is at most twice it), the load
average before and after (``os.getloadavg``), and from the written trajectory file the
nodes, windows, IPOPT iterations, six-channel cost and the post-check outcome (the command
exits 2 and writes no file when IPOPT or the post-solve re-check, including the exact SVD
singularity check, refuses the result). Target (issue 11, item 4): <= 120 s wall and
<= 8 GiB on this 2-core machine, aim <= 60 s. The wall time is only meaningful with the load
average beside it (other processes share the two cores).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from results_json import commit, write_results  # noqa: E402

from cueing.noc import NOCResult, channel_costs  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "lap.toml")
    parser.add_argument("--json", type=Path, default=None, help="write the figures here")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "noc.npz"
        cmd = [
            sys.executable, "-c", "import sys; from cueing.cli import entry; sys.exit(entry())",
            "noc", str(args.scenario), "--out", str(out),
        ]  # fmt: skip
        shown = f"cueing noc {os.path.relpath(args.scenario, ROOT)} --out noc.npz"
        started = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
        source = commit()  # the code that runs (meta.commit is taken when the file is written)
        load0 = os.getloadavg()
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=ROOT, stdout=subprocess.PIPE, text=True)
        wall = time.perf_counter() - t0
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        load1 = os.getloadavg()
        print(proc.stdout, end="")
        passed = proc.returncode == 0 and out.is_file()
        fig: dict = {
            "benchmark": "benchmarks/noc_lap.py",
            "measured_command": shown,
            "started_utc": started,
            "commit_at_start": source,
            "load_average_before": list(load0),
            "load_average_after": list(load1),
            "exit_code": proc.returncode,
            "post_check_passed": passed,
            "wall_s": wall,
            "cpu_user_s": r1.ru_utime - r0.ru_utime,
            "cpu_sys_s": r1.ru_stime - r0.ru_stime,
            "peak_rss_gib": r1.ru_maxrss / 2**20,  # KiB
            "target_wall_s": 120.0,
            "aim_wall_s": 60.0,
            "target_rss_gib": 8.0,
        }
        fig["cpu_s"] = fig["cpu_user_s"] + fig["cpu_sys_s"]
        if passed:
            res = NOCResult.load(out)
            windows = res.metadata["windows"]
            params = res.parameters
            per_channel = channel_costs(
                res.time, res.reference_perception, res.achieved_perception
            )
            fig.update(
                nodes=int(res.time.size),
                duration_s=float(res.time[-1] - res.time[0]),
                windows=len(windows),
                join_windows=sum(1 for w in windows if w.get("join")),
                iterations=int(res.iterations),
                ipopt_time_s=float(res.metadata["ipopt_time"]),
                cost=float(res.cost),
                tracking_cost=float(res.tracking_cost),
                channel_costs=[float(c) for c in per_channel],
                min_sigma=res.metadata.get("min_sigma"),
                window_s=params.get("window"),
                overlap_s=params.get("overlap"),
                chunks=params.get("chunks", 1),
                workers=params.get("workers", 1),
                status=res.status,
            )
    fig["met_wall"] = bool(passed and fig["wall_s"] <= fig["target_wall_s"])
    fig["met_rss"] = bool(fig["peak_rss_gib"] * max(1, int(fig.get("workers", 1))) <= 8.0)
    print(
        f"{shown}: exit {proc.returncode}, post-check {'PASSED' if passed else 'FAILED'}; "
        f"wall {wall:.1f} s, CPU {fig['cpu_user_s']:.1f} s user + {fig['cpu_sys_s']:.1f} s sys, "
        f"peak RSS {fig['peak_rss_gib']:.2f} GiB (largest process); load average "
        f"{load0[0]:.1f} -> {load1[0]:.1f} on {os.cpu_count()} cores"
    )
    if passed:
        print(
            f"  {fig['nodes']} nodes, {fig['windows']} windows ({fig['join_windows']} joins, "
            f"{fig['chunks']} chunks on {fig['workers']} workers), {fig['iterations']} IPOPT "
            f"iterations, six-channel cost {fig['cost']:.6g} (m/s^2)^2 s, min sigma "
            f"{fig['min_sigma']}"
        )
    print(
        f"target <= 120 s wall: {'met' if fig['met_wall'] else 'MISSED'}; <= 8 GiB: "
        f"{'met' if fig['met_rss'] else 'MISSED'}"
    )
    if args.json is not None:
        written = write_results(args.json, fig, load0)
        print(f"  wrote {written}")
    return 0 if passed else 1


if __name__ == "__main__":
    raise SystemExit(main())
