"""Tests of the MPC cueing algorithm (cueing.algorithms.mpc) in the paper's surge problem:
the one formulation (:class:`cueing.algorithms.mpc.MPCCueing`) with ``freedoms = "surge"``
(the default), five freedoms held. Six-freedom tests: tests/test_mpc_coupled.py.

One default braking run with preview and one with the constant-hold reference (eq. 5), both
with the default QP solver (DAQP), and one preview run with OSQP are shared by several
tests (module fixtures, about 1-2 s each on the 2-core machine).
"""

from __future__ import annotations

import copy

import numpy as np
import osqp
import pytest
from scipy import optimize, sparse

from cueing.algorithms.mpc import (
    SOLVERS,
    MPCCueing,
    MPCParameters,
    MPCSolverError,
    prepositioned_pose,
)
from cueing.hexapod import default_hexapod
from cueing.vehicle import braking_manoeuvre

DT = 0.001


@pytest.fixture(scope="module")
def manoeuvre():
    return braking_manoeuvre()


@pytest.fixture(scope="module")
def hexapod():
    return default_hexapod()


def _run(manoeuvre, hexapod, preview: bool, params: MPCParameters | None = None, solver="daqp"):
    alg = MPCCueing(
        DT, params, initial_pose=prepositioned_pose(hexapod), hexapod=hexapod, solver=solver
    )
    if preview:
        alg.set_preview(manoeuvre.time, manoeuvre.specific_force)
    pose, vel, acc = alg.simulate(manoeuvre.specific_force, manoeuvre.angular_velocity)
    return alg, pose, vel, acc


@pytest.fixture(scope="module")
def preview_run(manoeuvre, hexapod):
    return _run(manoeuvre, hexapod, preview=True)


@pytest.fixture(scope="module")
def hold_run(manoeuvre, hexapod):
    return _run(manoeuvre, hexapod, preview=False)


@pytest.fixture(scope="module")
def osqp_preview_run(manoeuvre, hexapod):
    return _run(manoeuvre, hexapod, preview=True, solver="osqp")


def test_default_solver_is_daqp(preview_run):
    assert SOLVERS[0] == "daqp" and MPCCueing(DT).solver == "daqp"
    assert preview_run[0].solver == "daqp"
    with pytest.raises(ValueError, match="solver"):
        MPCCueing(DT, solver="qpoases")


def _leg_utilisation(hexapod, pose, vel, acc):
    lengths = hexapod.leg_lengths(pose)
    return (
        lengths,
        hexapod.leg_velocities(pose, vel),
        hexapod.leg_accelerations(pose, vel, acc),
    )


@pytest.mark.parametrize("which", ["preview_run", "hold_run", "osqp_preview_run"])
def test_every_leg_within_limits_exact_kinematics(which, request, hexapod):
    alg, pose, vel, acc = request.getfixturevalue(which)
    assert alg.solver_failures == 0
    ln, ld, ldd = _leg_utilisation(hexapod, pose, vel, acc)
    lim = hexapod.limits
    # The plan keeps leg_length_margin (3 mm) from the stroke ends and 3 % / 5 % from the
    # velocity / acceleration limits; the linearisation errors (module docstring: < 0.2 mm
    # stroke, c*|v|*T ~ 5 % of l' within a sample at most) stay inside these margins, so
    # the exact kinematics must be within the hard limits with no tolerance at all.
    assert hexapod.violations(ln, ld, ldd) == []
    assert ln.min() >= lim.min_length and ln.max() <= lim.max_length
    assert np.abs(ld).max() <= lim.max_velocity
    assert np.abs(ldd).max() <= lim.max_acceleration
    # other axes held, demands finite and consistent at 1 kHz
    assert np.all(np.isfinite(pose))
    np.testing.assert_array_equal(pose[:, 1:], np.tile(alg.initial_pose[1:], (len(pose), 1)))
    np.testing.assert_allclose(np.diff(pose[:, 0]), DT * vel[:-1, 0] + 0.5 * DT**2 * acc[:-1, 0],
                               atol=1e-12)  # fmt: skip
    np.testing.assert_allclose(np.diff(vel[:, 0]), DT * acc[:-1, 0], atol=1e-12)


def test_preview_uses_nearly_full_stroke(preview_run, hexapod):
    alg, pose, vel, _acc = preview_run
    s0 = alg.initial_pose[0]
    rear = hexapod.single_axis_excursion(0, -1)
    used = (s0 - pose[:, 0].min()) / (s0 - rear)
    assert used > 0.85
    # and the velocity limit of the legs is reached (the paper's limiting factor, 4.1)
    ld = hexapod.leg_velocities(pose, vel)
    assert np.abs(ld).max() > 0.9 * hexapod.limits.max_velocity


def test_preview_anticipates_and_lowers_error(preview_run, hold_run, manoeuvre):
    alg_p, _, _, acc_p = preview_run
    alg_h, _, _, acc_h = hold_run
    onset = int(np.argmax(manoeuvre.specific_force[:, 0] < -0.5))
    first_p = int(np.argmax(np.abs(acc_p[:, 0]) > 0.05))
    first_h = int(np.argmax(np.abs(acc_h[:, 0]) > 0.05))
    # the constant hold (eq. 5) cannot move before the car does; the preview acts before the
    # onset (it prepositions and builds up forward speed; see the module notes)
    assert first_h >= onset
    assert first_p < onset
    rms_p = np.sqrt(np.mean(alg_p.perceived_error(manoeuvre.specific_force, acc_p) ** 2))
    rms_h = np.sqrt(np.mean(alg_h.perceived_error(manoeuvre.specific_force, acc_h) ** 2))
    assert rms_p < rms_h


#: The paper's problem without move blocking: one QP variable per input sample.
UNBLOCKED = MPCParameters(n_move_block=1)


def _mid_braking(manoeuvre, hexapod, n_pred=8, n_ctrl=4, steps=1400, solver="daqp"):
    alg = MPCCueing(
        DT, UNBLOCKED, initial_pose=prepositioned_pose(hexapod), hexapod=hexapod, solver=solver
    )
    for k in range(steps):
        alg.step(manoeuvre.specific_force[k], manoeuvre.angular_velocity[k])
    alg.set_horizons(n_pred, n_ctrl)
    return alg


@pytest.mark.parametrize("solver", SOLVERS)
def test_qp_solution_matches_independent_solver(manoeuvre, hexapod, solver):
    alg = _mid_braking(manoeuvre, hexapod, solver=solver)
    res = alg.solve_qp(raise_on_failure=True)
    P, q, A, lo, hi, x = res["P"], res["g"], res["A"], res["l"], res["u"], res["z"]
    assert x.shape == (4,) and res["x"].shape == (4, 1)

    def f(z):
        return 0.5 * z @ P @ z + q @ z

    cons = [
        {"type": "ineq", "fun": lambda z: A @ z - lo, "jac": lambda z: A},
        {"type": "ineq", "fun": lambda z: hi - A @ z, "jac": lambda z: -A},
    ]
    ref = optimize.minimize(f, np.zeros(4), jac=lambda z: P @ z + q, constraints=cons,
                            method="SLSQP", options={"ftol": 1e-14, "maxiter": 500})  # fmt: skip
    assert ref.success
    # OSQP eps = 1e-4 (abs and rel): the solutions agree to that order in m/s^2 and the
    # optimal costs to a relative 1e-4 (first order in the residuals at the optimum); DAQP
    # solves exactly (active set; primal tolerance 1e-6), so it agrees to SLSQP's accuracy
    tol = 1e-4 if solver == "osqp" else 1e-8
    np.testing.assert_allclose(x, ref.x, atol=5e-3 if solver == "osqp" else 1e-5)
    assert abs(f(x) - ref.fun) <= tol * (1.0 + abs(ref.fun))
    # primal feasibility of the solver's plan
    ax = A @ x
    feas = 1e-3 if solver == "osqp" else 1e-6
    assert np.all(ax >= lo - feas) and np.all(ax <= hi + feas)


def _recorded_qps(manoeuvre, hexapod, solver="daqp"):
    """The QPs (and results) of every MPC sample of the default braking run with preview."""
    alg = MPCCueing(
        DT, UNBLOCKED, initial_pose=prepositioned_pose(hexapod), hexapod=hexapod, solver=solver
    )
    alg.set_preview(manoeuvre.time, manoeuvre.specific_force)
    results = []
    solve_qp = alg.solve_qp

    def record(raise_on_failure=False):
        res = solve_qp(raise_on_failure)
        results.append(res)
        return res

    alg.solve_qp = record  # type: ignore[method-assign]
    alg.simulate(manoeuvre.specific_force, manoeuvre.angular_velocity)
    assert alg.solver_failures == 0
    return results


def _osqp_solve(res, eps, polishing=False):
    s = osqp.OSQP()
    s.setup(sparse.triu(sparse.csc_matrix(res["P"]), format="csc"), res["g"],
            sparse.csc_matrix(res["A"]), res["l"], res["u"], eps_abs=eps, eps_rel=eps,
            max_iter=200_000, polishing=polishing, verbose=False)  # fmt: skip
    out = s.solve(raise_error=False)
    assert out.info.status_val == osqp.SolverStatus.OSQP_SOLVED
    return np.asarray(out.x)


def test_daqp_solution_equals_osqp_on_braking_instances(manoeuvre, hexapod):
    results = _recorded_qps(manoeuvre, hexapod)
    # instances with active constraints (velocity or stroke rows at their bounds): the ones
    # where OSQP needed hundreds of iterations
    picked = []
    for res in results:
        ax = res["A"] @ res["z"]
        n_active = int(np.sum(np.isclose(ax, res["l"], atol=1e-7) |
                              np.isclose(ax, res["u"], atol=1e-7)))  # fmt: skip
        if n_active >= 2:
            picked.append(res)
    assert len(picked) >= 5
    for res in picked[:: max(1, len(picked) // 6)]:
        P, q, x = res["P"], res["g"], res["z"]

        def cost(z, P=P, q=q):
            return 0.5 * z @ P @ z + q @ z

        # at OSQP's own tolerance (the algorithm's eps = 1e-4): the same optimum to first
        # order in the residuals (relative cost within 1e-3: each leg's row is its own,
        # six per quantity and sample, so the residuals add up over more rows; measured
        # 2.3e-4; the iterates of an ADMM stopped at eps may still be 0.1 m/s^2 apart in
        # the inputs, so the inputs are compared below)
        xo = _osqp_solve(res, 1e-4)
        assert abs(cost(x) - cost(xo)) <= 1e-3 * (1.0 + abs(cost(xo)))
        # solved tightly (eps 1e-9, polished), OSQP's inputs equal DAQP's
        xt = _osqp_solve(res, 1e-9, polishing=True)
        np.testing.assert_allclose(x, xt, rtol=0, atol=1e-6)


def test_zero_input_tail_beyond_control_horizon(manoeuvre, hexapod):
    alg = _mid_braking(manoeuvre, hexapod, n_pred=10, n_ctrl=3)
    res = alg.solve_qp(raise_on_failure=True)
    assert res["x"].shape == (3, 1)
    v = res["qd"][:, 0]
    # input zero for samples 3..9: velocity constant over the tail, position linear
    np.testing.assert_allclose(v[2:], v[2], atol=1e-12)
    s = res["q"][:, 0]
    np.testing.assert_allclose(np.diff(s[2:]), v[2] * alg.params.sample_time, atol=1e-12)


def test_set_horizons_at_run_time(manoeuvre, hexapod):
    alg = MPCCueing(DT, initial_pose=prepositioned_pose(hexapod), hexapod=hexapod)
    f, w = manoeuvre.specific_force, manoeuvre.angular_velocity
    for k in range(1300):
        alg.step(f[k], w[k])
    alg.set_horizons(40, 10)
    assert (alg.n_prediction, alg.n_control) == (40, 10)
    for k in range(1300, 1500):
        alg.step(f[k], w[k])
    assert alg.last_solution is not None and alg.last_solution.shape == (10, 1)
    assert alg.solver_failures == 0
    with pytest.raises(ValueError, match="n_control"):
        alg.set_horizons(5, 6)
    with pytest.raises(ValueError, match="n_prediction"):
        alg.set_horizons(0, 0)
    alg.reset()
    assert (alg.n_prediction, alg.n_control) == (alg.params.n_prediction, alg.params.n_control)


def _check_safe(hexapod, pose, vel, acc):
    assert np.all(np.isfinite(pose)) and np.all(np.isfinite(vel)) and np.all(np.isfinite(acc))
    ln, ld, ldd = _leg_utilisation(hexapod, pose, vel, acc)
    assert hexapod.violations(ln, ld, ldd) == []


@pytest.mark.parametrize("solver", SOLVERS)
def test_hard_horizon_change_near_the_rear_stays_safe(manoeuvre, hexapod, solver):
    alg = MPCCueing(DT, initial_pose=prepositioned_pose(hexapod), hexapod=hexapod, solver=solver)
    alg.set_preview(manoeuvre.time, manoeuvre.specific_force)
    f, w = manoeuvre.specific_force, manoeuvre.angular_velocity
    demands = []
    k = 0
    while k < 4000:
        d = alg.step(f[k], w[k])
        demands.append(d)
        k += 1
        if abs(d.velocity[0]) > 0.25 and d.pose[0] < 0.05:
            break
    assert abs(demands[-1].velocity[0]) > 0.25 and alg.solver_failures == 0
    pose = np.array([d.pose for d in demands])
    vel = np.array([d.velocity for d in demands])
    acc = np.array([d.acceleration for d in demands])
    # Hu = 1 near the rear at > 0.25 m/s: one 40 ms input, then a 2.4 s coast within the
    # < 0.25 m of stroke left. Feasible, only just (the exact DAQP plan slows to 0.10 m/s
    # and ends 0.07 mm inside the stroke limit; this test used to assume it infeasible,
    # because OSQP reached its 4000-iteration limit on it). Either way, solved or fallback,
    # every leg stays within its limits.
    alg.set_horizons(60, 1)
    p2, v2, a2 = alg.simulate(f[k : k + 1200], w[k : k + 1200])
    if solver == "daqp":
        assert alg.solver_failures == 0
    _check_safe(hexapod, np.vstack((pose, p2)), np.vstack((vel, v2)), np.vstack((acc, a2)))


@pytest.mark.parametrize("solver", SOLVERS)
def test_infeasible_qp_is_reported_not_swallowed(hexapod, solver, monkeypatch):
    alg = MPCCueing(DT, hexapod=hexapod, solver=solver)
    rest = np.tile([0.0, 0.0, 9.80665], (202, 1))
    alg.simulate(rest[:200], np.zeros((200, 3)))
    assert alg.solver_failures == 0 and alg.last_status == "solved"
    # a state no plan can recover from (as after an external disturbance): -0.7 m/s at
    # mid-stroke, more than the leg velocity limits allow at the next sample and beyond
    # what the acceleration limits can remove within it. The QP is infeasible; the
    # relaxed retry (bounds widened to hold the brake-to-rest plan) solves, and says so.
    alg._qd[0] = -0.7
    res = alg.solve_qp()
    assert res["accepted"] and res["status"].startswith("solved relaxed (first try: ")
    assert "infeasible" in res["status"]
    assert alg.relaxed_solves == 1
    # a solver that fails both tries: reported, raised on request, counted at a step
    monkeypatch.setattr(alg, "_solve", lambda *args: ("maximum iterations reached", None))
    res = alg.solve_qp()
    assert res["status"] == "maximum iterations reached" and not res["accepted"]
    assert res["x"] is None
    with pytest.raises(MPCSolverError, match="maximum iterations reached"):
        alg.solve_qp(raise_on_failure=True)
    alg._k = 200  # the next step is an MPC sample (200 = 5 x 40 steps)
    alg.step(rest[200], np.zeros(3))
    assert alg.solver_failures == 1 and alg.fallback_active
    assert alg.failure_counts == {"maximum iterations reached": 1}


def _leg_acc_utilisation(hexapod, pose, vel, acc):
    return np.abs(hexapod.leg_accelerations(pose, vel, acc)).max() / hexapod.limits.max_acceleration


@pytest.mark.parametrize("solver", SOLVERS)
def test_fallback_from_a_disturbed_state_checks_the_shifted_plan(hexapod, solver, monkeypatch):
    """-0.7 m/s at mid-stroke with the solver failing: the previous plan shifted was
    feasible for the previous state only; the exact check along the horizon rejects it and
    the brake is applied, as hard as the leg acceleration limits allow (not the plan's
    input, not the unclipped -v/T = 17.5 m/s^2)."""
    alg = MPCCueing(DT, hexapod=hexapod, solver=solver)
    rest = np.tile([0.0, 0.0, 9.80665], (2001, 1))
    alg.simulate(rest[:200], np.zeros((200, 3)))
    assert alg._plan is not None and alg.last_fallback == "none"
    assert alg._shifted_plan_if_feasible() is not None  # undisturbed: still feasible
    plan_next = float(alg._plan[1, 0])
    alg._qd[0] = -0.7
    assert alg._shifted_plan_if_feasible() is None
    with monkeypatch.context() as mp:
        mp.setattr(alg, "_solve", lambda *args: ("maximum iterations reached", None))
        d = alg.step(rest[200], np.zeros(3))  # an MPC sample, both tries fail
    assert alg.fallback_active and alg.last_fallback == "brake"
    assert alg.fallback_counts == {"shifted plan": 0, "brake": 1}
    assert alg.sample_unresolved == 1  # coasting leaves a leg above its velocity limit
    assert d.acceleration[0] > 1.0 and d.acceleration[0] != pytest.approx(plan_next)
    assert d.acceleration[0] < 0.7 / alg.params.sample_time
    # the brake at the acceleration limit: at the start pose with the start and the end
    # rate and at the end pose with the end rate, the worst leg is at 1 (to the bisection's
    # resolution)
    q0, v0, a0 = d.pose.copy(), d.velocity.copy(), d.acceleration.copy()
    v_end = v0 + a0 * alg.params.sample_time
    q1 = q0 + v0 * alg.params.sample_time + 0.5 * a0 * alg.params.sample_time**2
    worst = max(
        _leg_acc_utilisation(hexapod, q[None], v[None], a0[None])
        for q, v in ((q0, v0), (q0, v_end), (q1, v_end))
    )
    assert 1.0 - 1e-6 < worst <= 1.0 + 1e-9
    # from there (brake, then solved plans again): the speed only decreases until the
    # platform stops (1.43 s later, measured), then stays below 2 mm/s (the overshoot of
    # the 160 ms input blocks); the only limit ever exceeded is the leg velocity, only
    # while the disturbance's own speed is above it
    out = [d] + [alg.step(r, np.zeros(3)) for r in rest[201:2001]]
    pose = np.array([o.pose for o in out])
    vel = np.array([o.velocity for o in out])
    acc = np.array([o.acceleration for o in out])
    speed = np.abs(vel[:, 0])
    k_rest = int(np.argmax(vel[:, 0] >= 0.0))
    assert k_rest > 0 and np.all(np.diff(speed[:k_rest]) <= 1e-12)
    assert speed[k_rest:].max() < 0.002
    ln, ld, ldd = _leg_utilisation(hexapod, pose, vel, acc)
    viol = hexapod.violations(ln, ld, ldd)
    assert {v.limit for v in viol} == {"velocity"}
    fast = np.flatnonzero(np.abs(hexapod.leg_velocities(pose, vel)).max(axis=1) > 0.2576034333)
    assert max(v.sample for v in viol) <= fast.max() < speed.size
    assert alg.solver_failures == 1  # later solves succeed (relaxed while too fast)


@pytest.mark.parametrize("solver", SOLVERS)
def test_fallback_uses_the_shifted_plan_when_it_is_still_feasible(hexapod, solver, monkeypatch):
    """A solver failure from an undisturbed state: the shifted plan satisfies the current
    limits along the horizon and is applied (its first input), counted as the 'shifted
    plan' fallback."""
    alg = MPCCueing(DT, UNBLOCKED, hexapod=hexapod, solver=solver)
    f = np.tile([0.0, 0.0, 9.80665], (201, 1))
    f[:, 0] = -20.0  # braking from the start: a non-trivial plan
    alg.simulate(f[:200], np.zeros((200, 3)))
    expected = float(alg._plan[1, 0])
    assert expected != pytest.approx(float(alg._plan[0, 0]))
    monkeypatch.setattr(alg, "_solve", lambda *args: ("maximum iterations reached", None))
    d = alg.step(f[200], np.zeros(3))
    assert alg.last_fallback == "shifted plan" and alg.solver_failures == 1
    assert d.acceleration[0] == pytest.approx(expected, abs=1e-12)


def test_time_budget_exceeded_is_a_failure_with_fallback(hexapod):
    """max_solve_time = 1 ns: every update is over budget, reported with the time, and the
    platform is braked (here: kept at rest); 0 (default) means no budget."""
    assert MPCParameters().max_solve_time == 0.0
    alg = MPCCueing(DT, MPCParameters(max_solve_time=1e-9), hexapod=hexapod)
    f = np.tile([-20.0, 0.0, 9.80665], (400, 1))
    _p, v, a = alg.simulate(f, np.zeros((400, 3)))
    assert alg.solver_failures == 10  # every MPC sample (400 / 40)
    assert alg.last_status.startswith("time budget exceeded (")
    assert "max_solve_time 1e-06 ms" in alg.last_status
    assert alg.last_fallback == "brake" and not np.any(a) and not np.any(v)
    with pytest.raises(ValueError, match="max_solve_time"):
        MPCParameters(max_solve_time=-1.0)


@pytest.mark.parametrize(("solver", "n_iter"), [("osqp", 25), ("daqp", 2)])
def test_iteration_limited_solver_sets_flag_and_stays_safe(manoeuvre, hexapod, solver, n_iter):
    # DAQP needs 2 active-set iterations per warm-started solve in the median and up to
    # about 20 (cold, or when limits become active): a limit of 2 fails most solves
    params = MPCParameters(n_max_solver_iterations=n_iter)
    alg, pose, vel, acc = _run(manoeuvre, hexapod, preview=True, params=params, solver=solver)
    assert alg.solver_failures > 0
    failed = [k for k in alg.failure_counts if "maximum iterations" in k]
    assert failed and sum(alg.failure_counts.values()) == alg.solver_failures
    assert sum(alg.fallback_counts.values()) == alg.solver_failures
    _check_safe(hexapod, pose, vel, acc)
    # the platform ends (near) at rest rather than drifting
    assert abs(vel[-1, 0]) < 0.35


@pytest.mark.parametrize("solver", SOLVERS)
def test_deepcopy_is_a_snapshot(manoeuvre, hexapod, solver):
    alg = MPCCueing(DT, initial_pose=prepositioned_pose(hexapod), hexapod=hexapod, solver=solver)
    f, w = manoeuvre.specific_force, manoeuvre.angular_velocity
    alg.simulate(f[:1250], w[:1250])
    snap = copy.deepcopy(alg)
    p1, v1, _a1 = alg.simulate(f[1250:1600], w[1250:1600])
    p2, v2, _a2 = snap.simulate(f[1250:1600], w[1250:1600])
    # no solver object is kept between solves (each is set up from the state, DAQP's warm
    # start is the stored active set): the copy repeats the original bit for bit
    np.testing.assert_array_equal(p2, p1)
    np.testing.assert_array_equal(v2, v1)
    # the snapshot is independent of the original
    assert snap._k == alg._k and snap.solve_times is not alg.solve_times


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("n_control", 40),
        ("perception_weight", 0.0),
        ("velocity_weight", -1.0),
        ("input_weight", -1e-3),
        ("displacement_weight", float("nan")),
        ("velocity_limit_fraction", 1.5),
        ("n_prediction", 0),
        ("sample_time", -0.04),
        ("miscue_cost", "jerk"),
        ("n_control_miscue", 41),
    ],
)
def test_bad_parameters_raise_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        MPCParameters(**{field: value})


def test_sample_time_must_be_a_multiple_of_dt():
    with pytest.raises(ValueError, match="sample_time"):
        MPCCueing(0.003, MPCParameters(sample_time=0.04))


def test_at_rest_stays_at_initial_pose(hexapod):
    alg = MPCCueing(DT, initial_pose=prepositioned_pose(hexapod), hexapod=hexapod)
    f = np.tile([0.0, 0.0, 9.80665], (200, 1))
    pose, _vel, acc = alg.simulate(f, np.zeros((200, 3)))
    np.testing.assert_allclose(pose, np.tile(alg.initial_pose, (200, 1)), atol=1e-6)
    np.testing.assert_allclose(acc, 0.0, atol=1e-3)


def test_horizon_length_trades_onset_against_stroke(manoeuvre, hexapod):
    """Section 4.3: "a longer prediction horizon ... will necessarily also affect the onset
    cue - making it weaker". With the constant reference and the input zero beyond Hu
    (eq. 9), Hp = Hu = 0.4 s (the comparison's MPC) gives a stronger onset and uses more of
    the rearward excursion than the default 1.2 s / 0.8 s (measured 96 % and 60 %)."""
    rear = hexapod.single_axis_excursion(0, -1)
    out = {}
    for name, params in (
        ("short", MPCParameters(n_prediction=10, n_control=10)),
        ("long", MPCParameters()),
    ):
        _alg, pose, _vel, acc = _run(manoeuvre, hexapod, preview=False, params=params)
        s = pose[:, 0]
        onset = (manoeuvre.time >= 1.0) & (manoeuvre.time < 1.5)
        out[name] = ((s[0] - s.min()) / (s[0] - rear), float(acc[onset, 0].min()))
    (used_s, onset_s), (used_l, onset_l) = out["short"], out["long"]
    assert used_s > 0.9 and used_l < 0.7
    assert onset_s < onset_l < 0.0  # stronger (more negative) onset with the short horizon
