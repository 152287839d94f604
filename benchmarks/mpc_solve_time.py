#!/usr/bin/env python
"""Solve time of the MPC cueing algorithm on the default braking manoeuvre, per QP solver.

Usage::

    python benchmarks/mpc_solve_time.py [--preview] [--n-prediction 30] [--n-control 20]
                                        [--solver daqp osqp]
    python benchmarks/mpc_solve_time.py --freedoms all [--preview] [--solver daqp osqp]
                                        [--n-move-block 4] [--segment 17.5 6.0]
    python benchmarks/mpc_solve_time.py --lap [--json benchmarks/results/mpc_solve_time.json]

With ``--lap``: the coupled MPC with the lap comparison's tuning
(:data:`cueing.algorithms.mpc.LAP_TUNING`, DAQP, ``Hp = 30 x 40 ms = 1.2 s``) on the five
segments of :data:`cueing.compare.LAP_SEGMENTS` (their track and car, from rest, library
only), without and with the lap preview: median and p99 over all segments of the process
CPU time and the wall time of the 1 kHz steps that solve, against the 2 ms target, and of
the other steps; ``--json PATH`` writes them with the date, commit, load average and
command (``lap.<none|preview>.<figure>``, per segment under ``segments``), the file
written only when the run has finished
(``benchmarks/results_json.py``).

With ``--freedoms`` other than ``surge``: the coupled multi-DOF MPC
(:mod:`cueing.algorithms.mpc.coupled`) over a cornering segment of the built-in flying lap
(start and duration [s], default 17.5 s and 6 s: a straight into a left-hand corner), with
``--preview`` the lap preview by lap distance (``preview = "lap"``). The surge MPC on the
braking manoeuvre is run in the same process first and the coupled figures are printed as
ratios to it too (this VM's timings drift with the other load; the ratio is the stable
figure), with the coupled target: per-solve p99 <= 2 ms with a horizon >= 1 s, judged on
the process CPU time of the 1 kHz steps that solve (wall time on a shared machine includes
the time the process waited for a core; the load average is printed beside it).

Runs :func:`cueing.vehicle.braking_manoeuvre` (1 ms steps) through
:class:`cueing.algorithms.mpc.MPCCueing` with the default hexapod prepositioned at the front,
once per solver (``daqp`` and ``osqp`` by default), and prints for each the horizon, the
per-1-ms-step wall time of ``step()`` (median, p99, max over the whole scenario: solve steps
included, so amortised solves count), the per-MPC-solve wall time
(``MPCCueing.solve_times``: bounds, QP update and solve) and the verdict against the
real-time targets: per-step median <= 0.3 ms and p99 <= 1 ms with a horizon of >= 1 s.
Wall times on a shared machine: the max is the most sensitive to other load.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from cueing.algorithms.mpc import SOLVERS, MPCCueing, MPCParameters, prepositioned_pose
from cueing.hexapod import default_hexapod
from cueing.vehicle import braking_manoeuvre

TARGET_MEDIAN_MS = 0.3
TARGET_P99_MS = 1.0
TARGET_HORIZON_S = 1.0


def run(solver: str, params: MPCParameters, preview: bool) -> bool:
    """Benchmark one solver; print its figures; return whether it meets the targets."""
    motion = braking_manoeuvre()
    hexa = default_hexapod()
    alg = MPCCueing(
        0.001, params, initial_pose=prepositioned_pose(hexa), hexapod=hexa, solver=solver
    )
    if preview:
        alg.set_preview(motion.time, motion.specific_force)
    f, w = motion.specific_force, motion.angular_velocity
    n = len(motion)
    step_t = np.empty(n)
    clock = time.perf_counter
    for k in range(n):
        t0 = clock()
        alg.step(f[k], w[k])
        step_t[k] = clock() - t0
    solve = np.array(alg.solve_times)
    ms = 1e3
    horizon = alg.n_prediction * params.sample_time
    med, p99 = np.median(step_t) * ms, np.percentile(step_t, 99) * ms
    print(f"[{solver}]")
    print(
        f"  horizon: Hp = {alg.n_prediction} x {params.sample_time * ms:.0f} ms = "
        f"{horizon:.2f} s, Hu = {alg.n_control}, preview = {preview}"
    )
    print(
        f"  per step  ({n} steps of 1 ms): median {med:.4f} ms, p99 {p99:.4f} ms, "
        f"max {step_t.max() * ms:.4f} ms"
    )
    print(
        f"  per solve ({solve.size} solves):        median {np.median(solve) * ms:.4f} ms, "
        f"p99 {np.percentile(solve, 99) * ms:.4f} ms, max {solve.max() * ms:.4f} ms"
    )
    print(
        f"  amortised mean per step {step_t.mean() * ms:.4f} ms; solver failures "
        f"{alg.solver_failures}, inaccurate accepted {alg.inaccurate_solves}"
    )
    ok = med <= TARGET_MEDIAN_MS and p99 <= TARGET_P99_MS and horizon >= TARGET_HORIZON_S
    print(
        f"  target (per-step median <= {TARGET_MEDIAN_MS} ms, p99 <= {TARGET_P99_MS} ms, "
        f"horizon >= {TARGET_HORIZON_S} s): {'MET' if ok else 'NOT MET'}"
    )
    return ok


TARGET_COUPLED_SOLVE_P99_MS = 2.0


def run_coupled(
    solver: str, params: MPCParameters, preview: bool, segment: tuple[float, float]
) -> dict[str, float]:
    """Benchmark the coupled MPC on a lap segment; print and return its figures [ms]."""
    from cueing.lap import lap_motion

    motion = lap_motion(dt=0.001)
    k0 = round(segment[0] / 0.001)
    n = round(segment[1] / 0.001)
    sl = slice(k0, k0 + n)
    f, w, d = motion.specific_force[sl], motion.angular_velocity[sl], motion.lap_distance[sl]
    p = dataclasses.replace(params, preview="lap" if preview else "none", solver=solver)
    alg = MPCCueing(0.001, p)
    step_t = np.empty(n)
    step_cpu = np.empty(n)
    clock, cpu = time.perf_counter, time.process_time
    for k in range(n):
        t0, c0 = clock(), cpu()
        alg.set_lap_distance(d[k])  # type: ignore[attr-defined]
        alg.step(f[k], w[k])
        step_t[k] = clock() - t0
        step_cpu[k] = cpu() - c0
    solve = np.array(alg.solve_times) * 1e3
    # CPU time of this process (not wall): excludes the time it waited for a core, which
    # dominates wall-time percentiles on an oversubscribed machine
    solve_cpu = step_cpu[:: alg.n_substeps] * 1e3
    other_cpu = np.delete(step_cpu, np.s_[:: alg.n_substeps]) * 1e3
    step_ms = step_t * 1e3
    horizon = alg.n_prediction * p.sample_time
    out = {
        "solve_median": float(np.median(solve)),
        "solve_p99": float(np.percentile(solve, 99)),
        "step_median": float(np.median(step_ms)),
        "step_p99": float(np.percentile(step_ms, 99)),
        "step_mean": float(step_ms.mean()),
    }
    print(f"[coupled {p.freedoms}, {solver}]")
    print(
        f"  horizon: Hp = {alg.n_prediction} x {p.sample_time * 1e3:.0f} ms = {horizon:.2f} s, "
        f"Hu = {alg.n_control}, move block {p.n_move_block}, preview = {p.preview}"
    )
    print(
        f"  per solve ({solve.size} solves): median {out['solve_median']:.3f} ms, "
        f"p99 {out['solve_p99']:.3f} ms, max {solve.max():.3f} ms"
    )
    print(
        f"  per step  ({n} steps of 1 ms): median {out['step_median']:.4f} ms, "
        f"p99 {out['step_p99']:.3f} ms, mean {out['step_mean']:.4f} ms"
    )
    print(
        f"  CPU time: solve steps median {np.median(solve_cpu):.3f} ms, p99 "
        f"{np.percentile(solve_cpu, 99):.3f} ms; other steps median {np.median(other_cpu):.4f}"
        f" ms, p99 {np.percentile(other_cpu, 99):.4f} ms"
    )
    out["solve_cpu_median"] = float(np.median(solve_cpu))
    out["solve_cpu_p99"] = float(np.percentile(solve_cpu, 99))
    print(
        f"  solver failures {alg.solver_failures}, relaxed retries "
        f"{getattr(alg, 'relaxed_solves', 0)}"
    )
    ok_cpu = out["solve_cpu_p99"] <= TARGET_COUPLED_SOLVE_P99_MS and horizon >= TARGET_HORIZON_S
    ok = out["solve_p99"] <= TARGET_COUPLED_SOLVE_P99_MS and horizon >= TARGET_HORIZON_S
    print(
        f"  target (per-solve p99 <= {TARGET_COUPLED_SOLVE_P99_MS} ms, horizon >= "
        f"{TARGET_HORIZON_S} s): on process CPU time (the 1 kHz step with the solve) "
        f"{'MET' if ok_cpu else 'NOT MET'}; on wall time {'MET' if ok else 'NOT MET'} "
        f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores: wall time "
        "includes waiting for a core)"
    )
    return out


def surge_reference() -> dict[str, float]:
    """Per-solve and per-step figures [ms] of the surge MPC (DAQP) on the braking."""
    motion = braking_manoeuvre()
    hexa = default_hexapod()
    alg = MPCCueing(0.001, MPCParameters(), initial_pose=prepositioned_pose(hexa), hexapod=hexa)
    f, w = motion.specific_force, motion.angular_velocity
    step_t = np.empty(len(motion))
    for k in range(len(motion)):
        t0 = time.perf_counter()
        alg.step(f[k], w[k])
        step_t[k] = time.perf_counter() - t0
    solve = np.array(alg.solve_times) * 1e3
    return {
        "solve_median": float(np.median(solve)),
        "solve_p99": float(np.percentile(solve, 99)),
        "step_median": float(np.median(step_t * 1e3)),
        "step_p99": float(np.percentile(step_t * 1e3, 99)),
        "step_mean": float(np.mean(step_t * 1e3)),
    }


def _lap_segment_motion(name: str) -> tuple[Any, dict[str, Any]]:
    """Motion of a lap segment (1 ms) and the MPC's preview settings for its lap."""
    from cueing.compare import LAP_SEGMENTS
    from cueing.io import track_data_dir
    from cueing.io.tracks import load_any_track
    from cueing.lap import car_from_spec, default_track, lap_motion

    seg = LAP_SEGMENTS[name]
    track_file = ""
    if seg.circuit:
        folder = track_data_dir()
        if folder is None:
            raise SystemExit(f"segment {name}: no circuit folder (set CUEING_TRACK_DATA)")
        track_file = str(folder / f"{seg.circuit}_raceline.csv")
    track = load_any_track(track_file) if track_file else default_track()
    motion = lap_motion(track, car_from_spec(seg.car), laps=1, dt=0.001)
    k0, k1 = round(seg.start / 0.001), round(seg.stop / 0.001)
    sl = slice(k0, k1)
    seg_motion = (motion.specific_force[sl], motion.angular_velocity[sl], motion.lap_distance[sl])
    return seg_motion, {"preview_track_file": track_file, "preview_car": seg.car}


def _percentiles(prefix: str, values_ms: Any) -> dict[str, float]:
    v = np.asarray(values_ms, dtype=float)
    return {
        f"{prefix}median_ms": float(np.median(v)),
        f"{prefix}p99_ms": float(np.percentile(v, 99)),
        f"{prefix}max_ms": float(v.max()),
    }


#: ``--variants`` modes besides ``none`` and ``preview``: label -> (preview, changes to
#: ``LAP_TUNING``).
VARIANTS: dict[str, tuple[bool, dict[str, Any]]] = {
    "none": (False, {}),
    "preview": (True, {}),
    "none_no_perceived_tilt": (False, {"tilt_perceived_rate_bound": False}),
    "preview_no_perceived_tilt": (True, {"tilt_perceived_rate_bound": False}),
}


def run_lap(segments: list[str], modes: list[str] | None = None) -> dict[str, Any]:
    """The coupled MPC with ``LAP_TUNING`` on the lap segments, without and with preview
    (and the other :data:`VARIANTS` in ``modes``): per-step CPU and wall times [ms] of the
    steps that solve, pooled and per segment."""
    from cueing.algorithms.mpc import LAP_TUNING

    motions = {name: _lap_segment_motion(name) for name in segments}
    out: dict[str, Any] = {"lap": {}, "segments": {name: {} for name in segments}}
    clock, cpu = time.perf_counter, time.process_time
    for mode in modes or ["none", "preview"]:
        with_preview, changes = VARIANTS[mode]
        pooled: dict[str, list[float]] = {"cpu": [], "wall": [], "other_cpu": [], "solve": []}
        failures = relaxed = 0
        horizon = math.nan
        for name, ((f, w, d), prev) in motions.items():
            extra = prev if with_preview else {}
            params = MPCParameters(
                **{**LAP_TUNING, **changes}, **extra, preview="lap" if with_preview else "none"
            )
            alg = MPCCueing(0.001, params)
            n = f.shape[0]
            step_w, step_c = np.empty(n), np.empty(n)
            for k in range(n):
                t0, c0 = clock(), cpu()
                if with_preview:
                    alg.set_lap_distance(d[k])  # type: ignore[attr-defined]
                alg.step(f[k], w[k])
                step_w[k] = clock() - t0
                step_c[k] = cpu() - c0
            solving = np.zeros(n, dtype=bool)
            solving[:: alg.n_substeps] = True
            horizon = alg.n_prediction * params.sample_time
            seg = {
                **_percentiles("cpu_", step_c[solving] * 1e3),
                **_percentiles("wall_", step_w[solving] * 1e3),
                **_percentiles("other_cpu_", step_c[~solving] * 1e3),
                "n_solves": int(solving.sum()),
                "solver_failures": int(alg.solver_failures),
                "relaxed_solves": int(getattr(alg, "relaxed_solves", 0)),
            }
            out["segments"][name][mode] = seg
            pooled["cpu"] += list(step_c[solving] * 1e3)
            pooled["wall"] += list(step_w[solving] * 1e3)
            pooled["other_cpu"] += list(step_c[~solving] * 1e3)
            pooled["solve"] += list(np.array(alg.solve_times) * 1e3)
            failures += alg.solver_failures
            relaxed += getattr(alg, "relaxed_solves", 0)
            print(
                f"  {name:10s} {mode:8s} steps with a solve: CPU median {seg['cpu_median_ms']:.3f}"
                f" p99 {seg['cpu_p99_ms']:.3f} ms, wall median {seg['wall_median_ms']:.3f} p99 "
                f"{seg['wall_p99_ms']:.3f} ms ({seg['n_solves']} solves)",
                flush=True,
            )
        lap = {
            **_percentiles("cpu_", pooled["cpu"]),
            **_percentiles("wall_", pooled["wall"]),
            **_percentiles("other_cpu_", pooled["other_cpu"]),
            **_percentiles("solve_wall_", pooled["solve"]),
            "n_solves": len(pooled["cpu"]),
            "solver_failures": failures,
            "relaxed_solves": relaxed,
            "horizon_s": horizon,
            "met_cpu": bool(
                np.percentile(pooled["cpu"], 99) <= TARGET_COUPLED_SOLVE_P99_MS
                and horizon >= TARGET_HORIZON_S
            ),
            "met_wall": bool(
                np.percentile(pooled["wall"], 99) <= TARGET_COUPLED_SOLVE_P99_MS
                and horizon >= TARGET_HORIZON_S
            ),
        }
        out["lap"][mode] = lap
        print(
            f"[lap tuning, preview = {mode}] {lap['n_solves']} solves, horizon {horizon:.2f} s:"
            f" steps with a solve CPU median {lap['cpu_median_ms']:.3f} ms, p99 "
            f"{lap['cpu_p99_ms']:.3f} ms; wall median {lap['wall_median_ms']:.3f} ms, p99 "
            f"{lap['wall_p99_ms']:.3f} ms; other steps CPU median "
            f"{lap['other_cpu_median_ms']:.4f} ms, p99 {lap['other_cpu_p99_ms']:.4f} ms; "
            f"target p99 <= {TARGET_COUPLED_SOLVE_P99_MS} ms: CPU "
            f"{'MET' if lap['met_cpu'] else 'NOT MET'}, wall "
            f"{'MET' if lap['met_wall'] else 'NOT MET'}",
            flush=True,
        )
    return out


def main_lap(segments: list[str], json_path: Path | None, modes: list[str] | None) -> None:
    load0 = os.getloadavg()
    res = run_lap(segments, modes)
    figures = {
        "what": (
            "coupled MPC, LAP_TUNING, DAQP, library, default hexapod, from rest on each "
            "segment; per 1 kHz step that solves (process CPU time and wall time) and the "
            "other steps (CPU), pooled over the segments [ms]"
        ),
        "target_p99_ms": TARGET_COUPLED_SOLVE_P99_MS,
        "target_horizon_s": TARGET_HORIZON_S,
        **res,
    }
    if json_path is not None:
        from results_json import write_results

        write_results(json_path, figures, load_before=load0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--lap", action="store_true", help="lap tuning on the lap segments")
    ap.add_argument("--segments", nargs="+", default=None, help="with --lap: segment names")
    ap.add_argument("--json", type=Path, default=None, help="with --lap: write the figures")
    ap.add_argument(
        "--variants", nargs="+", choices=list(VARIANTS), default=None,
        help="with --lap: the runs (default: none preview)",
    )  # fmt: skip
    ap.add_argument("--preview", action="store_true", help="give the MPC the future f_x")
    ap.add_argument("--n-prediction", type=int, default=None)
    ap.add_argument("--n-control", type=int, default=None)
    ap.add_argument("--solver", nargs="+", choices=SOLVERS, default=list(SOLVERS))
    ap.add_argument("--freedoms", default="surge", help="'surge' (default), 'all' or names")
    ap.add_argument("--n-move-block", type=int, default=None)
    ap.add_argument("--segment", type=float, nargs=2, default=(17.5, 6.0))
    args = ap.parse_args()
    if args.lap:
        from cueing.compare import LAP_SEGMENTS

        main_lap(args.segments or list(LAP_SEGMENTS), args.json, args.variants)
        return
    changes: dict[str, object] = {}
    if args.n_move_block is not None:
        changes["n_move_block"] = args.n_move_block
    if args.n_prediction is not None:
        changes["n_prediction"] = args.n_prediction
    if args.n_control is not None:
        changes["n_control"] = args.n_control
    params = dataclasses.replace(MPCParameters(), **changes)  # type: ignore[arg-type]
    if args.freedoms == "surge":
        for solver in args.solver:
            run(solver, params, args.preview)
        return
    params = dataclasses.replace(params, freedoms=args.freedoms)
    ref = surge_reference()
    print(
        f"[reference: surge MPC, daqp, braking] per solve median {ref['solve_median']:.3f} ms, "
        f"p99 {ref['solve_p99']:.3f} ms; per step median {ref['step_median']:.4f} ms, "
        f"p99 {ref['step_p99']:.3f} ms"
    )
    for solver in args.solver:
        out = run_coupled(solver, params, args.preview, tuple(args.segment))
        print(
            "  ratio to the surge reference: per solve median "
            f"{out['solve_median'] / ref['solve_median']:.2f}x, p99 "
            f"{out['solve_p99'] / ref['solve_p99']:.2f}x; per step median "
            f"{out['step_median'] / ref['step_median']:.2f}x, p99 "
            f"{out['step_p99'] / ref['step_p99']:.2f}x"
        )


if __name__ == "__main__":
    main()
