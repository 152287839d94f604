"""Lap NOC speed-ups (issue 11, item 4): independent pieces between rest points, their
parallel solve, per-window IPOPT options, and the lap's faster IPOPT settings against the
tight reference optimum.

The problems are short (surge-only segments and a 0.6 s six-DOF corner) so that each test
runs in seconds; the lap-scale figures are in docs/noc6.md (benchmarks/noc_solve_time.py).
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest

from cueing.compare import LAP_NOC_IPOPT_OPTIONS, LAP_NOC_TOLERANCE, lap_noc_parameters
from cueing.hexapod import POSE_AXES, default_hexapod
from cueing.lap import lap_motion
from cueing.noc import (
    BRAKING_ONSET,
    MIN_PIECE,
    NOCParameters,
    NOCSolverError,
    _rest_nodes,
    solve_noc,
)
from cueing.vehicle import VehicleMotion, braking_manoeuvre, resample

T = 0.01


def segment(lap: VehicleMotion, t0: float, t1: float) -> VehicleMotion:
    k = (lap.time >= t0 - 1e-9) & (lap.time <= t1 + 1e-9)
    return VehicleMotion(
        lap.time[k] - lap.time[k][0],
        lap.specific_force[k],
        lap.angular_velocity[k],
        lap.lap_distance[k],
        lap.speed[k],
    )


def two_brakings() -> VehicleMotion:
    """Two default braking manoeuvres one after the other (surge only), 100 Hz."""
    one = braking_manoeuvre(dt=T)
    return VehicleMotion(
        np.concatenate([one.time, one.time[-1] + T + one.time]),
        np.vstack([one.specific_force, one.specific_force]),
        np.vstack([one.angular_velocity, one.angular_velocity]),
        np.concatenate([one.lap_distance, one.lap_distance]),
        np.concatenate([one.speed, one.speed]),
    )


def test_rest_points_at_the_braking_onsets() -> None:
    m = two_brakings()
    t = m.time
    nodes = _rest_nodes(t, m, NOCParameters(rest_points="braking"))
    fx = m.specific_force[:, 0]
    # one rest point: the second onset (the first is closer than MIN_PIECE to the start)
    onsets = np.flatnonzero((fx[1:] < BRAKING_ONSET) & (fx[:-1] >= BRAKING_ONSET)) + 1
    assert t[onsets[0]] < MIN_PIECE <= t[onsets[1]]
    assert nodes == [int(onsets[1])]
    # explicit times, rounded to the grid; too close to each other or to the ends: dropped
    assert _rest_nodes(t, m, NOCParameters(rest_points=(3.004, 4.0, t[-1] - 1.0))) == [300]
    assert _rest_nodes(t, m, NOCParameters()) == []


def test_pieces_are_rest_to_rest_and_parallel_equals_serial() -> None:
    """Two pieces (20 Hz grid) split at the second braking onset: the platform is at rest
    at the start pose there, the cost is never below one solve and the loss is small (the
    front-at-rest start is what the paper's prepositioning does anyway); two worker
    processes give bit for bit the serial result."""
    m = two_brakings()
    base = NOCParameters(end_condition="at_rest", sample_time=0.05)
    whole = solve_noc(m, params=base)
    serial = solve_noc(m, params=dataclasses.replace(base, rest_points="braking"))
    (k,) = _rest_nodes(serial.time, resample(m, 0.05), NOCParameters(rest_points="braking"))
    np.testing.assert_allclose(serial.pose[k], serial.pose[0], rtol=0, atol=1e-6)
    np.testing.assert_allclose(serial.velocity[k], 0.0, atol=1e-6)
    assert len(serial.metadata["windows"]) == 2
    assert whole.cost * (1 - 1e-6) <= serial.cost <= 1.05 * whole.cost, (whole.cost, serial.cost)
    parallel = solve_noc(m, params=dataclasses.replace(base, rest_points="braking", workers=2))
    np.testing.assert_array_equal(parallel.acceleration, serial.acceleration)
    assert parallel.cost == serial.cost


def test_ipopt_options_reach_ipopt_and_are_validated() -> None:
    m = braking_manoeuvre(dt=T)
    with pytest.raises(NOCSolverError, match="Maximum_Iterations_Exceeded"):
        solve_noc(m, params=NOCParameters(ipopt_options={"max_iter": 2}))
    for bad in ({1: 2}, {"tol": [1]}, "tol=1"):
        with pytest.raises(ValueError, match="ipopt_options: got"):
            NOCParameters(ipopt_options=bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="rest_points: got"):
        NOCParameters(rest_points="corners")
    with pytest.raises(ValueError, match="rest_points: got"):
        NOCParameters(rest_points=(1.0, float("nan")))
    with pytest.raises(ValueError, match="workers: got"):
        NOCParameters(workers=0)
    d = NOCParameters(rest_points=[2, 1], ipopt_options={"mu_strategy": "adaptive"}).as_dict()
    assert d["rest_points"] == [1.0, 2.0] and d["ipopt_options"] == {"mu_strategy": "adaptive"}


def test_lap_settings_reach_the_tight_optimum_on_a_short_corner() -> None:
    """The lap's IPOPT settings (tolerance 1e-6, MUMPS without scaling, AMF ordering) on a
    0.6 s six-DOF corner against the braking study's tight settings (1e-8, MUMPS defaults):
    within 0.1 % of its cost (measured +0.013 % on a 2 s segment, docs/noc6.md), and both
    within every limit."""
    lap = lap_motion(dt=T)
    fy = np.abs(lap.specific_force[:, 1])
    t0 = float(lap.time[int(np.argmax(fy > 2.0 * 9.80665))]) - 0.2
    seg = segment(lap, t0, t0 + 0.6)
    tight = NOCParameters(freedoms=POSE_AXES, end_condition="at_rest")
    fast = dataclasses.replace(
        tight, tolerance=LAP_NOC_TOLERANCE, ipopt_options=dict(LAP_NOC_IPOPT_OPTIONS)
    )
    ref = solve_noc(seg, default_hexapod(), tight)
    res = solve_noc(seg, default_hexapod(), fast)
    assert res.succeeded and ref.succeeded
    assert abs(res.cost / ref.cost - 1.0) <= 1e-3, (res.cost, ref.cost)
    p = lap_noc_parameters()
    assert p.rest_points == () and p.freedoms == POSE_AXES  # pieces: +9 % (docs/noc6.md)
    assert p.ipopt_options == LAP_NOC_IPOPT_OPTIONS and p.tolerance == LAP_NOC_TOLERANCE


def test_chunks_are_joined_exactly_and_parallel_equals_serial() -> None:
    """Two chunks (``NOCParameters.chunks``, 20 Hz grid, 2 s windows): the second chunk's
    burn-in windows, one join window ending at its platform state, the stitched controls
    within every limit (solve_noc's re-check) and continuous with the second chunk's plan;
    the cost within 1 % of one chain of windows (measured +0.20 %; the lap figure is in
    docs/noc6.md), and two worker processes (the first chunk solved in this one) give bit
    for bit the serial result."""
    m = two_brakings()
    base = NOCParameters(end_condition="at_rest", sample_time=0.05, window=2.0, overlap=0.5)
    chain = solve_noc(m, params=base)
    serial = solve_noc(m, params=dataclasses.replace(base, chunks=2))
    joins = [w for w in serial.metadata["windows"] if w.get("join")]
    assert len(joins) == 1 and joins[0]["status"] == "Solve_Succeeded"
    # the join ends at the cut + overlap: from there on the controls are the second chunk's,
    # which starts from rest at the front 2.5 s before the cut
    t_end = joins[0]["end"]
    assert joins[0]["end"] - joins[0]["start"] == pytest.approx(2.0)
    assert abs(serial.cost / chain.cost - 1.0) <= 0.01, (serial.cost, chain.cost)
    assert serial.cost != chain.cost  # the chunked path was taken
    # a join that missed the second chunk's state by d would carry d to the end: the plan
    # ends at rest (the end condition) only if the join met it exactly
    np.testing.assert_allclose(serial.velocity[-1], 0.0, atol=1e-9)
    burn_in = [w for w in serial.metadata["windows"] if w["start"] < t_end and not w.get("join")]
    assert len(burn_in) >= 4  # the first chunk's windows to the cut and the second's lead
    parallel = solve_noc(m, params=dataclasses.replace(base, chunks=2, workers=2))
    np.testing.assert_array_equal(parallel.acceleration, serial.acceleration)
    assert parallel.cost == serial.cost
    with pytest.raises(ValueError, match="chunks: got"):
        NOCParameters(chunks=0)


def test_a_failed_chunk_falls_back_to_a_chain_from_the_true_state(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A chunk after the first that IPOPT does not solve (forced here: the second chunk's
    own solve reports a failure) does not fail the solve and is not solved again from the
    start: the first chunk is kept, and from its true state one commit before the cut the
    rest is one chain of receding windows (windows marked ``rejoin``, no join); the cost is
    within 1 % of one chain of windows of the whole manoeuvre."""
    import cueing.noc as noc

    m = two_brakings()
    base = NOCParameters(end_condition="at_rest", sample_time=0.05, window=2.0, overlap=0.5)
    chain = solve_noc(m, params=base)
    real = noc._solve_span
    calls: list[tuple[int, int]] = []

    def flaky(span, report=None, callback=None):  # type: ignore[no-untyped-def]
        out = real(span, report=report, callback=callback)
        calls.append((span.offset, span.time.size))
        if span.offset > 0 and len(calls) == 2:  # the second chunk, solved second
            return dataclasses.replace(out, ok=False, status="Maximum_Iterations_Exceeded")
        return out

    # every window of that chain starts from a feasible primal guess (within its bounds
    # and constraints: the previous plan to rest, then at rest); the lap's failed window
    # (issue 11, [46.8, 48.3] s) started from the next chunk's controls, which from another
    # state do not end at rest
    real_solve = noc._WindowSolver.solve
    starts: list[float] = []

    def checked(self, w0, p, lbx, ubx, lam=None):  # type: ignore[no-untyped-def]
        g = np.asarray(self.constraints(w0, p)).ravel()
        viol = max(
            float(np.max(lbx - w0)), float(np.max(w0 - ubx)),
            float(np.max(self.lbg - g)), float(np.max(g - self.ubg)),
        )  # fmt: skip
        if len(calls) == 2:  # solving the chain from the cut
            starts.append(viol)
        return real_solve(self, w0, p, lbx, ubx, lam)

    monkeypatch.setattr(noc, "_solve_span", flaky)
    monkeypatch.setattr(noc._WindowSolver, "solve", checked)
    res = solve_noc(m, params=dataclasses.replace(base, chunks=2))
    assert len(starts) >= 3 and max(starts) <= 1e-5, starts
    assert len(calls) == 3, calls  # chunk 1, chunk 2 (failed), the chain from the cut
    assert calls[2][0] > 0 and calls[2][0] + calls[2][1] == res.time.size  # not from 0
    assert res.succeeded
    w = res.metadata["windows"]
    assert not any(x.get("join") for x in w) and any(x.get("rejoin") for x in w)
    assert abs(res.cost / chain.cost - 1.0) <= 0.01, (res.cost, chain.cost)


def test_warm_started_windows_reach_the_cold_optimum() -> None:
    """``NOCParameters.warm_start``: each window after the first starts from the previous
    window's multipliers (IPOPT's warm start, mu_init 1e-4); on the surge-only two brakings
    (20 Hz, 2 s windows) it reaches the cold windows' cost to 0.1 % and satisfies every
    limit (solve_noc's re-check)."""
    m = two_brakings()
    base = NOCParameters(end_condition="at_rest", sample_time=0.05, window=2.0, overlap=0.5)
    cold = solve_noc(m, params=base)
    warm = solve_noc(m, params=dataclasses.replace(base, warm_start=True))
    assert warm.succeeded
    assert abs(warm.cost / cold.cost - 1.0) <= 1e-3, (warm.cost, cold.cost)
    assert warm.iterations != cold.iterations  # the warm start reached IPOPT
    with pytest.raises(ValueError, match="warm_start: got"):
        NOCParameters(warm_start=1)  # type: ignore[arg-type]


def test_the_join_guess_meets_the_fixed_end_state_exactly() -> None:
    """``_reach``: the join window's primal start (the next chunk's controls plus the
    least-squares correction) takes the platform from the true state exactly to the next
    chunk's pose and rate (the exact ZOH dynamics), and leaves controls that already do so
    unchanged."""
    import cueing.noc as noc
    from cueing.vestibular import REID_NAHON_1985

    params = NOCParameters(freedoms=("surge", "pitch"), sample_time=0.05)
    model = noc._model_for(default_hexapod(), REID_NAHON_1985, params)
    rng = np.random.default_rng(7)
    x_a = rng.normal(0.0, 0.1, model.nx)
    u = rng.normal(0.0, 1.0, (30, model.nf))
    x_b = noc._simulate(model, rng.normal(0.0, 0.1, model.nx), rng.normal(0.0, 1.0, (30, 2)))
    x_b = x_b[:, -1]
    guess = noc._reach(model, x_a, u, x_b)
    end = noc._simulate(model, x_a, guess)[:, -1]
    nz = model.nz
    np.testing.assert_allclose(end[nz:], x_b[nz:], rtol=0, atol=1e-12)
    x_u = noc._simulate(model, x_a, u)[:, -1]
    np.testing.assert_allclose(noc._reach(model, x_a, u, x_u), u, rtol=0, atol=1e-12)


def test_a_raising_local_chunk_stops_the_workers_at_once(monkeypatch: pytest.MonkeyPatch) -> None:
    """An exception in the chunk solved in this process surfaces at once: the worker
    processes still solving the other chunks are terminated (exit by SIGTERM, or SIGKILL
    if one is still running 10 s later), not waited for."""
    import signal

    import cueing.noc as noc

    m = two_brakings()
    params = NOCParameters(
        end_condition="at_rest", sample_time=0.05, window=2.0, overlap=0.5, chunks=2, workers=2
    )

    def boom(span, report=None, callback=None):  # type: ignore[no-untyped-def]
        raise RuntimeError("local chunk failed")

    real_stop = noc._stop_pool
    stopped: list[tuple[int, int | None]] = []

    def spy(pool):  # type: ignore[no-untyped-def]
        procs = list(pool._processes.values())
        real_stop(pool)
        stopped.extend((p.pid, p.exitcode) for p in procs)

    monkeypatch.setattr(noc, "_solve_span", boom)  # this process only (workers are spawned)
    monkeypatch.setattr(noc, "_stop_pool", spy)
    with pytest.raises(RuntimeError, match="local chunk failed"):
        solve_noc(m, params=params)
    assert stopped
    for pid, code in stopped:
        if code is None:
            # reaped first by the executor's own manager thread (its waitpid won the race,
            # so this Process object never saw the status; 1 run in 4 here): gone all the same
            with pytest.raises(ProcessLookupError):
                os.kill(pid, 0)
        else:
            assert code in (-signal.SIGTERM, -signal.SIGKILL), stopped
