"""The coupled MPC's compiled constraint assembly against the assembly it replaced.

``CoupledMPCCueing._constraints`` builds the per-leg rows with one compiled kernel
(``cueing.kernels.mpc_leg_rows``, numpy twin ``cueing.kernels.reference.mpc_leg_rows``).
``_reference_rows`` below is the numpy assembly the MPC ran before the kernel (batched
``leg_rows`` of ``cueing.algorithms.mpc.constraints`` -- itself checked against the
hexapod's kinematics in tests/test_mpc_coupled.py -- and fancy-indexed matrix products),
kept here as the independent reference: both backends must give its rows and bounds to
1e-12 on random states and plans.
"""

from __future__ import annotations

import numpy as np
import pytest

from cueing import kernels
from cueing.algorithms.mpc import MPCCueing, MPCParameters
from cueing.algorithms.mpc import coupled as coupled_module
from cueing.algorithms.mpc.constraints import leg_rows
from cueing.algorithms.mpc.coupled import CoupledMPCCueing
from cueing.kernels import reference

DT = 0.001


def _reference_rows(alg, qp, x0):
    """The previous assembly of solve_qp (numpy, fancy indexing), verbatim in substance."""
    p = alg.params
    hp = qp.hp
    idx = list(alg.freedoms)
    lim = alg.hexapod.limits
    pose, rate = alg._linearisation_trajectory(hp)
    lengths, jac_full, cen = leg_rows(alg.hexapod, pose, rate)
    jac = jac_full[:, :, idx]
    fq = qp.phi_q @ x0
    fv = qp.phi_v @ x0
    ks, kv = qp.stroke_k, qp.rate_k
    mlen = p.leg_length_margin
    js = jac[ks]
    dq = alg.initial_pose[idx] + fq[ks - 1] - pose[ks][:, idx]
    base = lengths[ks] + (js @ dq[:, :, None])[:, :, 0]
    a_s = js @ qp.gam_q[ks - 1]
    jv = jac[kv]
    base_v = (jv @ fv[kv - 1][:, :, None])[:, :, 0]
    a_v = jv @ qp.gam_v[kv - 1]
    a_a = jac[qp.acc_k] @ qp.acc_sel
    base_a = cen[qp.acc_k]
    vmax = p.velocity_limit_fraction * lim.max_velocity
    amax = p.acceleration_limit_fraction * lim.max_acceleration
    rows = [a_s.reshape(-1, qp.nvar), a_v.reshape(-1, qp.nvar), a_a.reshape(-1, qp.nvar)]
    lo = [(lim.min_length + mlen - base).ravel(), (-vmax - base_v).ravel(),
          (-amax - base_a).ravel()]  # fmt: skip
    hi = [(lim.max_length - mlen - base).ravel(), (vmax - base_v).ravel(),
          (amax - base_a).ravel()]  # fmt: skip
    if p.plan_change_margin > 0.0 and len(idx) > 1 and alg._plan_q is not None:
        # the tail's trust region: the linearised length (base + row z) at samples Hu and
        # Hp within the margin of the length at the linearisation pose, where that meets
        # the stroke interval
        s_lo, s_hi = lo[0].reshape(-1, 6), hi[0].reshape(-1, 6)
        for i in np.flatnonzero(np.isin(ks, [qp.hu, qp.hp])):
            t_lo = np.maximum(s_lo[i], lengths[ks[i]] - p.plan_change_margin - base[i])
            t_hi = np.minimum(s_hi[i], lengths[ks[i]] + p.plan_change_margin - base[i])
            meet = t_lo <= t_hi
            s_lo[i, meet], s_hi[i, meet] = t_lo[meet], t_hi[meet]
    kt = qp.tilt_k
    for j in alg._tilt_rows:
        rows.append(qp.gam_v[kt - 1, j, :])
        lo.append(-p.tilt_rate_limit - fv[kt - 1, j])
        hi.append(p.tilt_rate_limit - fv[kt - 1, j])
    return np.vstack(rows), np.concatenate(lo), np.concatenate(hi), fq, fv


def _random_state(alg, rng, with_plan: bool) -> None:
    """A random driver state, pose deviation, rate and (optionally) previous plan."""
    nf = len(alg.freedoms)
    hp = alg.n_prediction
    scale = np.where(np.array(alg.freedoms) < 3, 0.1, 0.08)
    alg._x_sim = rng.normal(size=alg._x_sim.size)
    alg._q = rng.uniform(-1, 1, nf) * scale
    alg._qd = rng.uniform(-1, 1, nf) * scale * 3
    alg._u = rng.normal(size=nf)
    if with_plan:
        alg._plan_q = alg._q + rng.uniform(-1, 1, (hp, nf)) * scale
        alg._plan_qd = rng.uniform(-1, 1, (hp, nf)) * scale * 3
    else:
        alg._plan_q = alg._plan_qd = None


@pytest.mark.parametrize("freedoms", ["all", "surge,pitch", "sway,roll,yaw", "heave", "surge"])
@pytest.mark.parametrize("backend", ["compiled", "numpy"])
def test_constraint_rows_equal_the_previous_assembly(freedoms, backend, monkeypatch) -> None:
    if backend == "numpy":
        monkeypatch.setattr(coupled_module.kernels, "mpc_leg_rows", reference.mpc_leg_rows)
    else:
        assert kernels.BACKEND == "c"
    rng = np.random.default_rng(11)
    params = MPCParameters(freedoms=freedoms, n_prediction_miscue=35, n_control_miscue=24)
    alg = CoupledMPCCueing(DT, params)  # also for "surge" alone (the coupled problem)
    for trial in range(12):
        if trial == 6:  # the other horizon pair (miscue phase)
            alg.n_prediction, alg.n_control = 35, 24
        _random_state(alg, rng, with_plan=trial % 3 != 0)
        qp = alg._qp()
        x0 = np.concatenate((alg._x_sim, alg._q, alg._qd))
        got = alg._constraints(qp, x0)
        want = _reference_rows(alg, qp, x0)
        for g, w in zip(got, want, strict=True):
            assert g.shape == w.shape
            np.testing.assert_allclose(g, w, rtol=0, atol=1e-12)


def test_compiled_rows_equal_the_numpy_twin() -> None:
    """Kernel against its twin directly, with rows in a non-default order and samples
    repeated (the kernel must not assume the MPC's layout)."""
    rng = np.random.default_rng(3)
    alg = MPCCueing(DT, MPCParameters(freedoms="all"))
    n, nf, nb = 9, 6, 4
    nvar = nf * nb
    pose = np.tile(alg.initial_pose, (n, 1)) + rng.uniform(-0.05, 0.05, (n, 6))
    rate = rng.uniform(-0.3, 0.3, (n, 6))
    free = np.array([5, 0, 3, 1, 4, 2], dtype=np.intp)
    fq, fv = rng.normal(size=(n - 1, nf)) * 0.05, rng.normal(size=(n - 1, nf))
    ks = np.array([3, 1, 8, 3], dtype=np.intp)
    kv = np.array([2, 5], dtype=np.intp)
    ka = np.array([0, 0, 7], dtype=np.intp)
    gs, gv, ga = (rng.normal(size=(k.size, nf, nb)) for k in (ks, kv, ka))
    bounds = np.array([1.1, 1.6, 0.4, 3.0])
    rows = 6 * (ks.size + kv.size + ka.size)
    out = []
    for impl in (kernels, reference):
        a, lo, hi = np.empty((rows, nvar)), np.empty(rows), np.empty(rows)
        impl.mpc_leg_rows(pose, rate, alg._joints, alg._h_minus_a, free, alg.initial_pose,
                          fq, fv, ks, gs, kv, gv, ka, ga, bounds, a, lo, hi)  # fmt: skip
        out.append((a, lo, hi))
    for c, r in zip(*out, strict=True):
        np.testing.assert_allclose(c, r, rtol=0, atol=1e-12)


def test_kernel_refuses_inconsistent_arguments() -> None:
    alg = MPCCueing(DT, MPCParameters(freedoms="all"))
    n, nb = 4, 3
    nvar = 6 * nb
    pose, rate = np.tile(alg.initial_pose, (n, 1)), np.zeros((n, 6))
    free = np.arange(6, dtype=np.intp)
    fq = fv = np.zeros((n - 1, 6))
    k = np.array([1], dtype=np.intp)
    g = np.zeros((1, 6, nb))
    a, lo, hi = np.empty((18, nvar)), np.empty(18), np.empty(18)
    args = [pose, rate, alg._joints, alg._h_minus_a, free, alg.initial_pose, fq, fv,
            k, g, k, g, k, g, np.zeros(4), a, lo, hi]  # fmt: skip
    kernels.mpc_leg_rows(*args)  # consistent: accepted
    bad = list(args)
    bad[8] = np.array([n], dtype=np.intp)  # a sample beyond the trajectory
    with pytest.raises(ValueError, match="mpc_leg_rows: sample index 4 outside"):
        kernels.mpc_leg_rows(*bad)
    bad = list(args)
    bad[15] = np.empty((17, nvar))
    with pytest.raises(ValueError, match="mpc_leg_rows: inconsistent array sizes"):
        kernels.mpc_leg_rows(*bad)
    bad = list(args)
    bad[4] = free.astype(float)
    with pytest.raises(ValueError, match="argument 4: expected int64"):
        kernels.mpc_leg_rows(*bad)


def test_advance_equals_the_numpy_twin() -> None:
    rng = np.random.default_rng(5)
    init = rng.normal(size=6) * 0.1
    free = np.array([4, 0, 2], dtype=np.intp)
    q0, qd0, u = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    out = []
    for impl in (kernels, reference):
        q, qd = q0.copy(), qd0.copy()
        pose, vel, acc = np.full(6, np.nan), np.full(6, np.nan), np.full(6, np.nan)
        impl.mpc_advance(q, qd, u, 0.001, free, init, pose, vel, acc)
        out.append((q, qd, pose, vel, acc))
    for c, r in zip(*out, strict=True):
        np.testing.assert_allclose(c, r, rtol=0, atol=1e-15)
    q, qd, pose, vel, acc = out[0]
    want_pose = init.copy()
    want_pose[free] += q0
    np.testing.assert_array_equal(pose, want_pose)  # the demand of the step: before it
    np.testing.assert_array_equal(vel[[1, 3, 5]], 0.0)
    np.testing.assert_array_equal(acc[free], u)
    np.testing.assert_allclose(q, q0 + qd0 * 0.001 + 0.5 * u * 1e-6, rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match="mpc_advance: 3 pose deviations for 2 free"):
        kernels.mpc_advance(q, qd, u, 0.001, free[:2], init, pose, vel, acc)


def test_coupled_run_equals_the_numpy_backend(monkeypatch) -> None:
    """600 loop steps (15 solves) of the six-freedom MPC on the lap's cornering segment,
    compiled kernels against their numpy twins (the MPC's own state feeds every solve):
    the same demands to 1e-12."""
    from cueing import lap

    m = lap.lap_motion(dt=DT)
    k0 = 18_500
    f, w = m.specific_force[k0 : k0 + 600], m.angular_velocity[k0 : k0 + 600]

    def run() -> np.ndarray:
        alg = MPCCueing(DT, MPCParameters(freedoms="all"))
        rows = []
        for k in range(len(f)):
            d = alg.step(f[k], w[k])
            rows.append(np.concatenate((d.pose, d.velocity, d.acceleration)))
        return np.array(rows)

    compiled = run()
    for name in ("mpc_leg_rows", "mpc_advance", "ss_step", "leg_demand"):
        monkeypatch.setattr(coupled_module.kernels, name, getattr(reference, name))
    twin = run()
    assert np.abs(compiled[:, 3]).max() > 1e-3  # the corner is cued in roll
    np.testing.assert_allclose(compiled, twin, rtol=0, atol=1e-12)
