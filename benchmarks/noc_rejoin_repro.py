#!/usr/bin/env python
"""Reproduce the whole-lap NOC's failed join and fallback of session 7 (issue 11, item 4).

Usage (each step saves its result in DIR; chunk1 and chunk2 may run at the same time)::

    python benchmarks/noc_rejoin_repro.py capture DIR   # the lap's piece and chunks
    python benchmarks/noc_rejoin_repro.py chunk1 DIR    # chunk 1, [0, 41.8] s (~270 s CPU)
    python benchmarks/noc_rejoin_repro.py chunk2 DIR    # chunk 2 from 39.8 s, cut at 52 s
    python benchmarks/noc_rejoin_repro.py diagnose DIR  # see below

``capture`` builds exactly the problem of ``cueing noc scenarios/lap.toml`` with the two
chunks of session 7 (``chunks = 2``; it intercepts the parallel solve). ``diagnose`` prints
the largest constraint and bound violation of the primal start of the first window of the
fallback chain as session 7 built it (the second chunk's controls, solved from another
state) and as now (the first chunk's plan to rest, then rest), the roll the first join must
cover against the tilt-rate limit in one window, and then runs the current
``cueing.noc._join_chunks`` on the two chunks, one line per window (stop it once the chain
is past 48.3 s: it goes on to the end of the lap). Session 8's output:
``benchmarks/results/noc_rejoin.log``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import pickle
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import cueing.noc as noc  # noqa: E402
from cueing.compare import lap_noc_parameters, lap_safety_layer, solve_scenario_noc  # noqa: E402
from cueing.scenario import load_scenario  # noqa: E402


class _CapturedError(Exception):
    """Raised to stop the solve once the chunks are built."""


def _save(path: Path, obj: Any) -> None:
    with open(path, "wb") as f:
        pickle.dump(obj, f)


def _load(path: Path) -> Any:
    with open(path, "rb") as f:
        return pickle.load(f)


def capture(d: Path) -> None:
    sc = load_scenario(ROOT / "scenarios" / "lap.toml")
    got: dict[str, Any] = {}
    real_chunks = noc._chunks_of

    def chunks_of(span: Any) -> Any:
        got.setdefault("span", span)
        out = real_chunks(span)
        got["starts"] = out[0]
        return out

    def parallel(spans: Any, workers: Any, bar: Any, local_first: bool = False) -> Any:
        got["chunks"] = spans
        raise _CapturedError

    noc._chunks_of = chunks_of  # type: ignore[assignment]
    noc._solve_spans_parallel = parallel  # type: ignore[assignment]
    params = dataclasses.replace(
        lap_noc_parameters(lap_safety_layer(sc)), chunks=2, workers=2, **sc.noc
    )
    with contextlib.suppress(_CapturedError):
        solve_scenario_noc(sc, params)
    _save(d / "spans.pkl", got)
    print("chunk starts (nodes)", got["starts"], [c.time[[0, -1]] for c in got["chunks"]])


def main() -> None:
    step, d = sys.argv[1], Path(sys.argv[2])
    d.mkdir(parents=True, exist_ok=True)
    if step == "capture":
        capture(d)
        return
    g = _load(d / "spans.pkl")
    span, starts = g["span"], g["starts"]
    t0, c0 = time.perf_counter(), time.process_time()
    if step == "chunk1":
        _save(d / "chunk1.pkl", noc._solve_span(g["chunks"][0]))
    elif step == "chunk2":
        nb = round((52.0 - float(g["chunks"][1].time[0])) / span.params.sample_time)
        s = starts[1]
        nf = g["chunks"][1].u_guess.shape[1]
        sub = noc._sub_span(span, s, s + nb, span.x_start, "at_rest", np.zeros((nb, nf)))
        _save(d / "chunk2.pkl", noc._solve_span(sub))
    elif step == "diagnose":
        diagnose(d, g)
    print(f"{step}: wall {time.perf_counter() - t0:.1f} s, CPU {time.process_time() - c0:.1f} s")


def diagnose(d: Path, g: dict[str, Any]) -> None:
    span, starts = g["span"], g["starts"]
    o1, o2 = _load(d / "chunk1.pkl"), _load(d / "chunk2.pkl")
    model = noc._model_for(span.hexapod, span.vestibular, span.params)
    nz, nf, T = model.nz, model.nf, model.T
    n_win, commit = span.window_plan()
    s_j = starts[1]
    c = s_j + n_win + (n_win - commit)  # the cut
    a = c - commit
    u2 = np.zeros_like(g["chunks"][1].u_guess)
    u2[: o2.u.shape[0]] = o2.u
    o2 = dataclasses.replace(o2, u=u2)
    u1 = np.zeros((span.time.size - 1, nf))
    u1[: o1.u.shape[0]] = o1.u
    x_true = noc._simulate(model, span.x_start, u1[:a])[:, -1]
    solver = noc._WindowSolver(model, n_win + 1, span.hexapod, span.params, 1.0, False)
    lbx, ubx = noc._window_bounds(
        model, n_win + 1, x_true, "at_rest", span.end_pose, span.held[a : a + n_win], span.params
    )
    nl = len(model.leg_ids)
    rows = ["defect"] * model.nx + ["length"] * nl + ["leg rate"] * nl
    rows += ["leg acc (left)"] * nl + ["leg acc (right)"] * nl + ["minor"] * model.n_sing

    def violation(u: Any) -> str:
        x = noc._simulate(model, x_true, u)
        w0 = np.concatenate([x.T.ravel(), u.ravel()])
        gv = np.asarray(solver.constraints(w0, np.zeros(solver.n_p))).ravel()
        vg = np.maximum(solver.lbg - gv, gv - solver.ubg)
        vx = np.maximum(lbx - w0, w0 - ubx)
        node, row = divmod(int(np.argmax(vg)), len(rows))
        what = rows[row] if node < n_win else "end node"
        return (
            f"constraints {vg.max():.4g} ({what}, node {node}), bounds {vx.max():.4g} "
            f"(variable {int(np.argmax(vx))})"
        )

    old = u2[a - s_j : a - s_j + n_win]
    new = np.zeros((n_win, nf))
    new[:commit] = u1[a:c]
    print(f"fallback chain from {a * T:.1f} s (cut {c * T:.1f} s), first window's primal start:")
    print(f"  session 7 (the second chunk's controls): largest violation of {violation(old)}")
    print(f"  now (the first chunk's plan to rest, then rest): {violation(new)}")
    pose, rate = np.zeros(6), np.zeros(6)
    pose[list(model.free)] = x_true[nz + nf :]
    rate[list(model.free)] = x_true[nz : nz + nf]
    p = span.params
    req = noc.singularity_requirement(
        span.hexapod, pose, rate, p.singularity_margin, p.singularity_stop_deceleration
    )[0]
    sig = np.linalg.svd(span.hexapod.jacobian(pose), compute_uv=False)[-1]
    print(
        f"  its start state: sigma_min {sig:.5f}, floor with the stop term {req:.5f}, plain "
        f"floor {noc.singularity_floor(span.hexapod, p.singularity_margin):.5f}"
    )
    X1 = noc._simulate(model, span.x_start, o1.u)
    X2 = noc._simulate(model, span.x_start, o2.u)
    lim = p.tilt_rate_limit
    b = a + n_win
    q1, q2 = X1[nz + nf :, a], X2[nz + nf :, b - s_j]
    print(
        f"first join {a * T:.1f} -> {b * T:.1f} s: roll {q1[3]:+.4f} -> {q2[3]:+.4f} rad "
        f"(change {abs(q2[3] - q1[3]):.4f}), pitch {q1[4]:+.4f} -> {q2[4]:+.4f} rad (change "
        f"{abs(q2[4] - q1[4]):.4f}); the tilt-rate limit {lim:.5f} rad/s allows at most "
        f"{n_win * T * lim:.4f} rad in the {n_win * T:.1f} s window"
    )
    for t in (43.3, 44.3):
        k = round(t / T) - s_j
        print(
            f"  second chunk at {t} s: roll {X2[nz + nf + 3, k]:+.4f} rad, roll rate "
            f"{X2[nz + 3, k]:+.4f} rad/s"
        )
    print("current _join_chunks on the two chunks:", flush=True)

    def report(t_end: float, its: int) -> None:
        print(f"  window to {t_end:.2f} s: {its} iterations", flush=True)

    res = noc._join_chunks(span, starts, [o1, o2], report=report)
    print("joined" if res.ok else f"failed: {res.message}")


if __name__ == "__main__":
    main()
