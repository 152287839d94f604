"""Compiled kernels (cueing/kernels/_ckernels.c) against their numpy reference
(cueing/kernels/reference.py), and the reference against the Hexapod's own numpy methods.

Tolerance 1e-12: both evaluate the same formulas in float64 (the C build without fused
multiply-add), so they differ only by the summation order of a few short sums and by
LAPACK's against our 6x6 elimination (same partial pivoting), i.e. by a few ulp of
quantities of order 1-100; 1e-12 is three orders above that and far below anything
physical (a picometre, a picoradian).
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from cueing import kernels
from cueing.algorithms.classical import ClassicalWashout
from cueing.hexapod import default_hexapod
from cueing.kernels import reference
from cueing.platform import MotionSystem
from cueing.safety import SafetyLayer

compiled = pytest.importorskip("cueing.kernels._ckernels")

TOL = 1e-12
HEX = default_hexapod()
B = np.ascontiguousarray(HEX.geometry.platform_joints)
HMA = np.ascontiguousarray(HEX._h_minus_a)
SCALE = np.array([0.08, 0.08, 0.05, 0.12, 0.12, 0.12])  # inside the default workspace


def _poses(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (n, 6)) * SCALE


def test_backend_is_compiled() -> None:
    """`pip install -e .` builds the extension (CI: a fresh clone with gcc); the models run it."""
    if os.environ.get("CUEING_KERNELS", "").lower() == "numpy":
        pytest.skip("CUEING_KERNELS=numpy asks for the reference")
    assert kernels.BACKEND == "c"


def test_kinematics_matches_reference_and_hexapod() -> None:
    rng = np.random.default_rng(1)
    for q in _poses(200, seed=1):
        qd = rng.normal(0.0, 0.5, 6)
        qdd = rng.normal(0.0, 5.0, 6)
        outs = {}
        for name, impl in (("c", compiled), ("numpy", reference)):
            legs, J, c = np.empty(6), np.empty((6, 6)), np.empty(6)
            impl.kinematics(q, qd, B, HMA, legs, J, c)
            outs[name] = (legs, J, c)
        for a, b in zip(outs["c"], outs["numpy"], strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=TOL)
        legs, J, c = outs["c"]
        # the Hexapod's vectorised numpy methods: an independent spelling of the formulas
        np.testing.assert_allclose(legs, HEX.leg_lengths(q), rtol=0, atol=TOL)
        np.testing.assert_allclose(J, HEX.jacobian(q), rtol=0, atol=TOL)
        np.testing.assert_allclose(J @ qdd + c, HEX.leg_accelerations(q, qd, qdd), atol=TOL)


def test_forward_kinematics_matches_reference() -> None:
    starts = np.vstack([np.zeros(6), _poses(50, seed=2) * 0.5])
    for q, q0 in zip(_poses(51, seed=3), starts, strict=True):
        target = HEX.leg_lengths(q)
        out_c, out_n = np.empty(6), np.empty(6)
        status_c, err_c = compiled.forward_kinematics(target, q0, B, HMA, 1e-12, 50, out_c)
        status_n, err_n = reference.forward_kinematics(target, q0, B, HMA, 1e-12, 50, out_n)
        assert status_c == status_n == 0
        assert err_c <= 1e-12 and err_n <= 1e-12
        np.testing.assert_allclose(out_c, out_n, rtol=0, atol=TOL)
        np.testing.assert_allclose(out_c, q, rtol=0, atol=1e-10)  # the pose it came from


def test_forward_kinematics_reports_no_convergence() -> None:
    # one leg 2 m, five 0.2 m: the joints would be 1.8 m apart on a ~1.2 m wide platform
    target = np.array([0.2, 0.2, 0.2, 0.2, 0.2, 2.0])
    for impl in (compiled, reference):
        status, err = impl.forward_kinematics(target, np.zeros(6), B, HMA, 1e-12, 20, np.empty(6))
        assert status == 1 and err > 1.0


def test_leg_demand_matches_reference_with_flags() -> None:
    lim = HEX.limits
    limits = np.array([lim.min_length, lim.max_length, lim.max_velocity, lim.max_acceleration])
    rng = np.random.default_rng(4)
    poses = np.vstack([_poses(60, seed=4), _poses(20, seed=5) * 4.0])  # some outside
    seen = set()
    for k, q in enumerate(poses):
        size = 0.02 if k % 2 else 0.3  # rates and accelerations inside / beyond the limits
        qd, qdd = rng.normal(0.0, size, 6), rng.normal(0.0, 10 * size, 6)
        res = {}
        for name, impl in (("c", compiled), ("numpy", reference)):
            out = [np.empty(6), np.empty(6), np.empty(6), np.empty((3, 6))]
            flags = impl.leg_demand(q, qd, qdd, B, HMA, limits, *out)
            res[name] = (flags, out)
        assert res["c"][0] == res["numpy"][0]
        seen.add(res["c"][0])
        for a, b in zip(res["c"][1], res["numpy"][1], strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=TOL)
    assert {1, 3, 7} <= seen  # finite; finite with a violation; and outside the stroke
    nan = np.full(6, np.nan)
    out = [np.empty(6), np.empty(6), np.empty(6), np.empty((3, 6))]
    assert compiled.leg_demand(nan, nan, nan, B, HMA, limits, *out) & 1 == 0


def _platform_params(ms: MotionSystem) -> np.ndarray:
    return ms._kernel_params


def test_platform_step_matches_reference_over_a_run() -> None:
    """1200 samples: a fast sine (velocity and acceleration saturate), then a step of every
    leg beyond full extension (the legs run into the end stops and are held there)."""
    ms = MotionSystem(HEX, 1e-3)
    t = np.arange(1200) * 1e-3
    amp = np.array([0.05, -0.04, 0.06, 0.03, -0.05, 0.04])
    lim = HEX.limits
    l0 = HEX.neutral_leg_lengths
    state_l, state_v, pose = l0.copy(), np.zeros(6), np.zeros(6)
    hits_total = 0
    sat_any = False
    for k in range(t.size):
        phase = 2 * np.pi * 1.5 * t[k] + np.arange(6)
        l_d = l0 + amp * np.sin(phase)
        v_d = amp * 2 * np.pi * 1.5 * np.cos(phase)
        a_d = -amp * (2 * np.pi * 1.5) ** 2 * np.sin(phase)
        if k >= 300:
            l_d, v_d, a_d = np.full(6, lim.max_length + 0.02), np.zeros(6), np.zeros(6)
        outs = {}
        for name, impl in (("c", compiled), ("numpy", reference)):
            o = [np.empty(6) for _ in range(8)]
            status, hits = impl.platform_step(
                l_d, v_d, a_d, state_l, state_v, pose, _platform_params(ms), B, HMA, *o
            )
            assert status == 0
            outs[name] = (hits, o)
        assert outs["c"][0] == outs["numpy"][0]
        for a, b in zip(outs["c"][1], outs["numpy"][1], strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=TOL)
        hits, o = outs["c"]
        hits_total += hits
        sat_any = sat_any or bool(o[7].any())
        state_l, state_v, pose = o[0], o[1], o[3]
    assert hits_total > 0 and sat_any  # the run exercised the end stops and saturations
    assert np.all(state_l >= lim.min_length) and np.all(state_l <= lim.max_length)


def test_ss_step_matches_reference() -> None:
    rng = np.random.default_rng(6)
    for n, m, p in ((20, 6, 6), (1, 1, 1), (37, 6, 17)):
        M = rng.normal(size=(n + p, n + m))
        x, u = rng.normal(size=n), rng.normal(size=m)
        xc, yc, xn, yn = np.empty(n), np.empty(p), np.empty(n), np.empty(p)
        compiled.ss_step(M, x, u, xc, yc)
        reference.ss_step(M, x, u, xn, yn)
        np.testing.assert_allclose(xc, xn, rtol=0, atol=TOL)
        np.testing.assert_allclose(yc, yn, rtol=0, atol=TOL)


def test_safety_evaluate_matches_reference() -> None:
    layer = SafetyLayer(HEX, 1e-3)
    rng = np.random.default_rng(7)
    statuses = set()
    for k, q in enumerate(_poses(200, seed=8)):
        qd, qdd = rng.normal(0.0, 0.05, 6), rng.normal(0.0, 1.0 if k % 2 else 6.0, 6)
        # the previous sample one step back along the rate: a candidate that can pass
        l_prev = HEX.leg_lengths(q - qd * 1e-3)
        w_prev = HEX.leg_velocities(q, qd)
        res = {}
        for name, impl in (("c", compiled), ("numpy", reference)):
            out = [np.empty(6), np.empty(6), np.empty(6), np.empty((6, 6)), np.empty(6)]
            status = impl.safety_evaluate(
                q, qd, qdd, l_prev, w_prev, B, HMA, layer._evaluate_params, *out
            )
            res[name] = (status, out)
        assert res["c"][0] == res["numpy"][0]
        statuses.add(res["c"][0])
        for a, b in zip(res["c"][1], res["numpy"][1], strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=TOL)
    assert statuses == {0, 1}
    q, l_prev, w_prev = np.zeros(6), HEX.neutral_leg_lengths, np.zeros(6)
    q[2] = np.inf
    out = [np.empty(6), np.empty(6), np.empty(6), np.empty((6, 6)), np.empty(6)]
    args = (q, np.zeros(6), np.zeros(6), l_prev, w_prev, B, HMA, layer._evaluate_params)
    assert compiled.safety_evaluate(*args, *out) == reference.safety_evaluate(*args, *out) == -1


def test_safety_track_bounds_report_match_reference() -> None:
    layer = SafetyLayer(HEX, 1e-3)
    rng = np.random.default_rng(10)
    within_seen = set()
    for k in range(300):
        q, qd = rng.normal(0.0, 0.02, 6), rng.normal(0.0, 0.1, 6)
        q_d = q + rng.normal(0.0, 1e-9 if k % 3 == 0 else 1e-4, 6)
        qd_d, qdd_d = qd + rng.normal(0.0, 1e-9, 6), rng.normal(0.0, 4.0, 6)
        a = {}
        for name, impl in (("c", compiled), ("numpy", reference)):
            a_ref = np.zeros(6)
            status = impl.safety_track(q_d, qd_d, qdd_d, q, qd, layer._track_params, a_ref)
            legs, J, c = np.empty(6), np.empty((6, 6)), np.empty(6)
            reference.kinematics(q, qd, B, HMA, legs, J, c)
            w = J @ qd
            out = [np.empty(6) for _ in range(4)]
            bounds = impl.safety_bounds(legs, w, J, c, a_ref, layer._bounds_params, *out)
            rep = [np.empty(6) for _ in range(3)] + [np.zeros(6), np.zeros(6)]
            largest = impl.safety_report(qdd_d * 0.5, q, qdd_d, q_d, J, c, out[0], *rep)
            a[name] = (status, a_ref, bounds, out, largest, rep)
        assert a["c"][0] == a["numpy"][0]
        assert a["c"][2] == a["numpy"][2]
        within_seen.add(a["c"][2][0])
        np.testing.assert_allclose(a["c"][1], a["numpy"][1], rtol=0, atol=1e-9)  # ~1e3 m/s^2
        for x, y in zip(a["c"][3] + a["c"][5], a["numpy"][3] + a["numpy"][5], strict=True):
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=TOL)
        assert a["c"][4] == pytest.approx(a["numpy"][4], rel=1e-12, abs=TOL)
    assert within_seen == {0, 1}
    nan = np.full(6, np.nan)
    for impl in (compiled, reference):
        assert impl.safety_track(nan, nan, nan, nan, nan, layer._track_params, np.empty(6)) == -1


def test_safety_bounds_agree_with_reference_on_nan() -> None:
    """A NaN anywhere in the inputs of safety_bounds (leg state, Jacobian, reference,
    parameters) gives the reference's outputs, NaN where numpy's minimum/maximum/sign
    propagate it (the C kernel once clamped a NaN stroke distance to 0 and dropped a NaN
    from its min/max), and the same (within, hits)."""
    layer = SafetyLayer(HEX, 1e-3)
    rng = np.random.default_rng(12)
    q, qd = rng.normal(0.0, 0.02, 6), rng.normal(0.0, 0.1, 6)
    legs, J, c = np.empty(6), np.empty((6, 6)), np.empty(6)
    reference.kinematics(q, qd, B, HMA, legs, J, c)
    base = (legs, J @ qd, J, c, rng.normal(0.0, 4.0, 6), layer._bounds_params)
    cases = [(i, j) for i in range(6) for j in (0, 3, 5)]  # argument, entry set to NaN
    cases += [(5, j) for j in range(8)] + [(2, 7), (2, 30)]
    nan_outputs = 0
    for arg, entry in cases:
        args = [np.array(a, dtype=float) for a in base]
        args[arg].reshape(-1)[entry] = np.nan
        res = {}
        for name, impl in (("c", compiled), ("numpy", reference)):
            out = [np.empty(6) for _ in range(4)]
            res[name] = (impl.safety_bounds(*args, *out), out)
        assert res["c"][0] == res["numpy"][0], (arg, entry)
        for x, y in zip(res["c"][1], res["numpy"][1], strict=True):
            np.testing.assert_array_equal(np.isnan(x), np.isnan(y), err_msg=f"{arg}, {entry}")
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=TOL, equal_nan=True)
        nan_outputs += any(np.isnan(x).any() for x in res["c"][1])
    assert nan_outputs == len(cases)  # every case reaches an output


def test_classical_advance_matches_reference() -> None:
    algo = ClassicalWashout(1e-3, initial_pose=[0.01, 0.0, -0.02, 0.0, 0.01, 0.0])
    rng = np.random.default_rng(11)
    for enable in (1.0, 0.0):
        params = algo._advance_params.copy()
        params[1] = enable
        state_c = state_n = np.zeros(10)
        for k in range(400):
            y = rng.normal(0.0, 0.05, 17)  # translational x, v, a [m, m/s, m/s^2]
            y[9:12] = rng.normal(0.0, 0.5, 3)  # filtered body rates [rad/s]
            y[12:15] = rng.normal(0.0, 5e-4, 3)  # their increments over one sample [rad]
            y[15:17] = rng.normal(0.0, 4.0, 2)  # low-passed specific force [m/s^2]
            if k % 5 == 0:
                y[12:15] = 0.0  # no rotational increment: the midpoint step is skipped
            res = {}
            for name, impl, st in (("c", compiled, state_c), ("numpy", reference, state_n)):
                out = [np.empty(10), np.empty(6), np.empty(6), np.empty(6)]
                impl.classical_advance(y, st, params, *out)
                res[name] = out
            for x, z in zip(res["c"], res["numpy"], strict=True):
                np.testing.assert_allclose(x, z, rtol=1e-12, atol=TOL)
            state_c, state_n = res["c"][0], res["numpy"][0]
        assert (np.abs(state_c[:2]).max() > 1e-3) == bool(enable)  # tilted only if enabled


def test_safety_candidate_and_all_finite() -> None:
    rng = np.random.default_rng(12)
    anchor, a_ref, q, qd = (rng.normal(size=6) for _ in range(4))
    res = {}
    for name, impl in (("c", compiled), ("numpy", reference)):
        out = [np.empty(6), np.empty(6), np.empty(6)]
        impl.safety_candidate(anchor, 0.37, a_ref, q, qd, 1e-3, *out)
        res[name] = out
    for x, y in zip(res["c"], res["numpy"], strict=True):
        np.testing.assert_allclose(x, y, rtol=0, atol=TOL)
    ok, bad = np.ones(6), np.array([0.0, np.inf, 0.0])
    for impl in (compiled, reference):
        assert impl.all_finite(ok, ok, ok) is True
        assert impl.all_finite(ok, bad, ok) is False
        assert impl.all_finite(ok, ok, np.array([np.nan])) is False


def test_frobenius_distance_and_solve6() -> None:
    rng = np.random.default_rng(9)
    A, Bm = rng.normal(size=(6, 6)), rng.normal(size=(6, 6))
    assert compiled.frobenius_distance(A, Bm) == pytest.approx(
        reference.frobenius_distance(A, Bm), rel=1e-14
    )
    b = rng.normal(size=6)
    xc, xn = np.empty(6), np.empty(6)
    assert compiled.solve6(A, b, xc) == reference.solve6(A, b, xn) == 0
    np.testing.assert_allclose(xc, xn, rtol=0, atol=TOL)
    singular = A.copy()
    singular[3] = 0.0
    assert compiled.solve6(singular, b, xc) == reference.solve6(singular, b, xn) == -1


def test_motion_sample_matches_reference() -> None:
    """The Vehicle's table sample: equal to the reference bit for bit (the same three
    operations per entry), on a uniform grid with its off-by-one fix, on a non-uniform
    grid (binary search = searchsorted), at and beyond both ends."""
    from cueing.vehicle import BrakingManoeuvre, braking_manoeuvre

    rng = np.random.default_rng(12)
    m = braking_manoeuvre(BrakingManoeuvre(), dt=1e-3)
    assert m.is_uniform
    t_u = np.concatenate([rng.uniform(-1.0, m.time[-1] + 1.0, 500), m.time[:20], m.time[-3:]])
    t_n = np.sort(rng.uniform(0.0, 10.0, 200))
    t_n[50] = t_n[49]  # a repeated time: searchsorted's side matters
    table_n = rng.normal(size=(200, 8))
    cases = [(m.time, m._table, t, True, m._t0, m._step) for t in t_u]
    cases += [(t_n, table_n, t, False, t_n[0], 0.05) for t in rng.uniform(-1.0, 11.0, 500)]
    cases += [(t_n, table_n, t, False, t_n[0], 0.05) for t in t_n]
    for time, table, t, uniform, t0, step in cases:
        a, b = np.empty(8), np.empty(8)
        compiled.motion_sample(time, table, float(t), uniform, t0, step, a)
        reference.motion_sample(time, table, float(t), uniform, t0, step, b)
        np.testing.assert_array_equal(a, b)
    # Motion.sample_into is the kernel, Motion.sample its copy
    out = np.empty(8)
    m.sample_into(1.2345, out)
    f, w, d, v = m.sample(1.2345)
    np.testing.assert_array_equal(out, np.concatenate([f, w, [d, v]]))
    i = int(np.searchsorted(m.time, 1.2345)) - 1
    expected = m._table[i] + (1.2345 - m.time[i]) / 1e-3 * (m._table[i + 1] - m._table[i])
    np.testing.assert_allclose(out, expected, rtol=1e-12, atol=1e-9)
    with pytest.raises(ValueError, match="t: got nan"):
        m.sample_into(float("nan"), out)


def test_bad_arguments_are_clear_errors() -> None:
    legs, J, c = np.empty(6), np.empty((6, 6)), np.empty(6)
    with pytest.raises(ValueError, match="kinematics: argument 0: expected 6 float64"):
        compiled.kinematics(np.zeros(5), np.zeros(6), B, HMA, legs, J, c)
    with pytest.raises(ValueError, match="argument 1"):
        compiled.kinematics(np.zeros(6), np.zeros(6, dtype=np.int64), B, HMA, legs, J, c)
    read_only = np.empty(6)
    read_only.setflags(write=False)
    with pytest.raises(TypeError, match="argument 4: expected a C-contiguous writable"):
        compiled.kinematics(np.zeros(6), np.zeros(6), B, HMA, read_only, J, c)
    with pytest.raises(TypeError, match="expected 7 arguments"):
        compiled.kinematics(np.zeros(6))


_NAMES = ("kinematics", "forward_kinematics", "leg_demand", "platform_step", "safety_evaluate")
_NAMES += ("safety_track", "safety_bounds", "safety_report", "classical_advance")
_NAMES += ("safety_candidate", "all_finite")
_NAMES += ("frobenius_distance", "solve6", "ss_step", "motion_sample", "mpc_leg_rows")
_NAMES += ("mpc_advance", "sigma_min", "safety_regular", "safety_limit")


def test_sigma_min_matches_numpy_and_exact_singular_values() -> None:
    """The one-sided Jacobi ``sigma_min`` against (a) matrices of known singular values
    ``U diag(s) V^T`` (random orthogonal U, V; the smallest 1 down to 1e-6, the others in [1.5, 3]):
    relative error <= 1e-12 (measured about 1e-15: one-sided Jacobi is relatively
    accurate); (b) numpy's LAPACK SVD on the layer's Jacobians over the workspace and
    along the path into the singular pose of tests/test_safety_properties.py, relative
    1e-12 where ``sigma >= 1e-3``, else absolute ``1e-15 ||J||_2``-scale 1e-13 (LAPACK's
    bidiagonal SVD is only backward stable: its small singular values carry an absolute
    error of order eps ||J||); (c) a non-finite entry gives NaN."""
    rng = np.random.default_rng(31)
    for k in range(200):
        U, _ = np.linalg.qr(rng.normal(size=(6, 6)))
        V, _ = np.linalg.qr(rng.normal(size=(6, 6)))
        s = np.sort(rng.uniform(1.5, 3.0, 6))[::-1]
        s[-1] = 10.0 ** -(k % 7)
        A = np.ascontiguousarray(U @ np.diag(s) @ V.T)
        assert compiled.sigma_min(A) == pytest.approx(s[-1], rel=1e-12)
    poses = np.vstack(
        [_poses(300, seed=32)]
        + [[-0.2754, 0.0, h, 0.0, 0.0905, 0.0] for h in np.linspace(-0.110, -0.135, 251)]
    )
    smallest = np.inf
    for q in poses:
        J = np.ascontiguousarray(HEX.jacobian(q))
        ref = float(np.linalg.svd(J, compute_uv=False)[-1])
        smallest = min(smallest, ref)
        assert reference.sigma_min(J) == ref
        tol = 1e-12 * ref if ref >= 1e-3 else 1e-13
        assert abs(compiled.sigma_min(J) - ref) <= tol, (q, ref)
    assert smallest < 5e-5  # the path crossed the singular pose
    J = np.ascontiguousarray(HEX.jacobian(np.zeros(6)))
    J[2, 3] = np.nan
    assert np.isnan(compiled.sigma_min(J)) and np.isnan(reference.sigma_min(J))


def _limiting_demands() -> list[tuple[str, list]]:
    """Demands that make the layer limit in every way: an aggressive consistent multi-axis
    demand beyond the leg limits (intervals, scaling, back-offs, brakes), the same
    inconsistent (tracking), and the smooth demand into the singular pose of
    tests/test_safety_properties.py (the singularity constraint, stop-pose checks)."""
    from cueing.algorithms.base import PlatformDemand
    from cueing.hexapod import hexapod_from_parameters

    dt, n = 1e-3, 500
    t = np.arange(1, n + 1) * dt
    amp = np.array([9.0, 7.0, 6.0, 5.0, 6.0, 4.0])
    freq = np.array([1.1, 0.7, 1.9, 1.3, 0.9, 1.7])
    acc = amp * np.sin(2.0 * np.pi * freq * t[:, None])
    vel = np.cumsum(acc, axis=0) * dt
    pose = np.cumsum(vel, axis=0) * dt
    aggressive = [
        PlatformDemand(pose=p, velocity=v, acceleration=a)
        for p, v, a in zip(pose, vel, acc, strict=True)
    ]
    jumpy = [
        PlatformDemand(pose=p + 0.02 * np.sin(37.0 * k * dt), velocity=v, acceleration=a)
        for k, (p, v, a) in enumerate(zip(pose, vel, acc, strict=True))
    ]
    target = np.array([-0.2754, 0.0, -0.135, 0.0, 0.0905, 0.0])
    m = 1000
    ts = np.arange(1, m + 1) * dt
    P = np.vstack(
        [0.5 * (1 - np.cos(np.pi * ts / 1.0))[:, None] * target, np.tile(target, (100, 1))]
    )
    V = np.diff(np.vstack([np.zeros(6), P]), axis=0) / dt
    A = np.diff(np.vstack([np.zeros(6), V]), axis=0) / dt
    singular = [
        PlatformDemand(pose=p, velocity=v, acceleration=a) for p, v, a in zip(P, V, A, strict=True)
    ]
    fast = hexapod_from_parameters({"max_velocity": 0.5})
    return [(HEX, aggressive), (HEX, jumpy), (fast, singular)]


def test_safety_limit_and_regular_match_reference_on_limited_runs(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The layer's limiting branch (safety_limit) and its singularity constraint
    (safety_regular) compiled against their numpy twins, the Python code of
    SafetyLayer._limit / _regular they replace: at every call of a layer run on demands
    that limit in every way (_limiting_demands), both get copies of the same inputs;
    status, limit hits, back-offs and flags equal, every output array and the returned
    floats to 1e-12 (relative for the accelerations, up to ~100 m/s^2). Every branch is
    seen: within, scaled, backed off (to the brake too), the singularity constraint hit."""
    seen: dict[str, int] = {}

    def both(name: str, n_out: list[int]):
        c_fn, py_fn = getattr(compiled, name), getattr(reference, name)

        def call(*args):
            a_c = [np.array(x) if isinstance(x, np.ndarray) else x for x in args]
            a_py = [np.array(x) if isinstance(x, np.ndarray) else x for x in args]
            r_c, r_py = c_fn(*a_c), py_fn(*a_py)
            assert r_c[:5] == r_py[:5] if name == "safety_limit" else r_c[0] == r_py[0]
            np.testing.assert_allclose(r_c[-1], r_py[-1], rtol=1e-12, atol=1e-15)  # sig_ref
            if name == "safety_limit":
                assert r_c[5] == pytest.approx(r_py[5], rel=1e-12, abs=1e-15)  # scale
                assert r_c[6] == pytest.approx(r_py[6], rel=1e-12, abs=TOL)  # largest
                status, _, within, backoffs, flags = r_c[:5]
                key = {1: "fault", 2: "breach"}.get(status, "within" if within else "scaled")
                if status == 0 and backoffs:
                    key = "backed_off"  # to a smaller scale, to the anchor or to the brake
                seen[key] = seen.get(key, 0) + 1
                if flags & 2:
                    seen["sing_hit"] = seen.get("sing_hit", 0) + 1
            for i in n_out:
                np.testing.assert_allclose(a_c[i], a_py[i], rtol=1e-12, atol=TOL)
            for i, x in enumerate(args):  # the caller's arrays get the compiled outputs
                if isinstance(x, np.ndarray) and x.flags.writeable:
                    x[...] = a_c[i]
            return r_c

        return call

    monkeypatch.setattr(kernels, "safety_limit", both("safety_limit", [10, 12, 13, 14, 15]))
    monkeypatch.setattr(kernels, "safety_regular", both("safety_regular", [9]))
    for hx, demands in _limiting_demands():
        layer = SafetyLayer(hx, 1e-3)
        for d in demands:
            layer.step(d)
        assert layer.n_guarantee_breaches == 0
    assert {"within", "scaled", "backed_off", "sing_hit"} <= set(seen), seen


def test_every_kernel_has_its_reference_twin() -> None:
    public = {n for n in kernels.__all__ if n not in ("BACKEND", "reference")}
    assert public == set(_NAMES) == set(reference.__all__)
    for name in _NAMES:
        assert callable(getattr(compiled, name))


def _chain(n: int) -> np.ndarray:
    """Classical washout -> safety layer -> platform (vestibular included), n samples."""
    dt = 1e-3
    algo = ClassicalWashout(dt)
    layer = SafetyLayer(HEX, dt)
    ms = MotionSystem(HEX, dt)
    rows = []
    for k in range(n):
        t = k * dt
        f = np.array([6.0 * np.sin(2.0 * t) * (t > 0.1), 3.0 * np.sin(3.1 * t), 9.80665])
        w = np.array([0.2 * np.sin(1.7 * t), 0.1 * np.cos(2.3 * t), 0.3 * np.sin(0.9 * t)])
        demand = layer.step(algo.step(f, w))
        legs = HEX.leg_lengths(demand.pose)
        vel = HEX.leg_velocities(demand.pose, demand.velocity)
        acc = HEX.leg_accelerations(demand.pose, demand.velocity, demand.acceleration)
        ms.step(legs, vel, acc)
        rows.append(np.concatenate([demand.pose, ms.pose, ms.specific_force, ms.perceived]))
    return np.array(rows)


def test_models_agree_with_the_reference_backend(monkeypatch: pytest.MonkeyPatch) -> None:
    """The models run on the compiled kernels give the numbers of the numpy reference.

    1500 chained samples (the state of every model feeds the next sample): measured
    difference 6e-13 on quantities up to 9.9 (the specific force with gravity), hence
    ``rtol = atol = 1e-12``."""
    fast = _chain(1500)
    for name in _NAMES:
        monkeypatch.setattr(kernels, name, getattr(reference, name))
    slow = _chain(1500)
    assert np.abs(fast).max() > 0.01  # it moved
    np.testing.assert_allclose(fast, slow, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(
    ("t", "uniform", "t0", "step"),
    [
        (0.5, True, 1e15, 1.0),  # a grid origin far off (a crafted saved state)
        (0.5, True, -1e15, 1.0),
        (0.5, True, 0.0, 0.0),  # zero, negative and NaN steps
        (0.5, True, 0.0, -0.1),
        (0.5, True, 0.0, float("nan")),
        (float("nan"), True, 0.0, 0.1),  # NaN time: NaN out, no index from it
        (float("nan"), False, 0.0, 0.1),
        (0.55, True, 0.0, 0.1),
    ],
)
def test_motion_sample_index_stays_inside_the_table(t, uniform, t0, step) -> None:
    """The uniform-grid index comes from the object's ``t0`` and ``step``: whatever they
    are (a saved state read back), the kernel reads inside the table (the C kernel read
    ``time[i]`` with a negative or huge ``i`` and crashed the process) and equals its numpy
    twin; a NaN time gives NaN."""
    time = np.linspace(0.0, 1.0, 11)
    table = np.arange(33.0).reshape(11, 3)
    out_c, out_np = np.empty(3), np.empty(3)
    kernels.motion_sample(time, table, t, uniform, t0, step, out_c)
    reference.motion_sample(time, table, t, uniform, t0, step, out_np)
    np.testing.assert_array_equal(out_c, out_np)
    if t != t:
        assert np.isnan(out_c).all()
    elif (t0, step) == (0.0, 0.1):
        np.testing.assert_allclose(out_c, [16.5, 17.5, 18.5], rtol=0, atol=1e-12)
