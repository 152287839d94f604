"""The coupled (six-freedom) LQG: surge-pitch and sway-roll designs with the tilt inside the
optimal filter, heave and yaw (cueing.algorithms.lqg_coupled, issue 11 item 3).

Checked against independent computations: the Riccati solution of the whole augmented
system by SciPy and python-control, the per-axis design of the paper for the held tilt, the
static optimum of the cost rate for the steady tilt, and the classical washout on a lap
segment."""

from __future__ import annotations

import copy

import control
import numpy as np
import pytest
import scipy.linalg

from cueing.algorithms.classical import ClassicalWashout
from cueing.algorithms.lqg import LAP_TUNING, LQGCueing, LQGParameters, lqg_design
from cueing.algorithms.lqg_coupled import coupled_lqg_design, design_channels
from cueing.frames import STANDARD_GRAVITY as G
from cueing.hexapod import default_hexapod
from cueing.lap import lap_motion
from cueing.perception import TILT_RATE_THRESHOLD, cab_stimulus
from cueing.vestibular import REID_NAHON_1985, perceived

DT = 0.001
LAP = LQGParameters(**LAP_TUNING)


@pytest.fixture(scope="module")
def lap_algo() -> LQGCueing:
    return LQGCueing(DT, LAP)


def _dc(sys: control.StateSpace) -> np.ndarray:
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    return D - C @ np.linalg.solve(A, B)


# ---------------------------------------------------------------- structure
def test_blocks_and_channels() -> None:
    assert design_channels(("surge",)) == ("f_x",)
    assert design_channels(("surge", "pitch")) == ("f_x", "omega_y")
    assert design_channels(("sway", "roll")) == ("f_y", "omega_x")
    assert design_channels(("yaw",)) == ("omega_z",)
    a = LQGCueing(DT)
    assert a.freedoms == ("surge", "sway", "heave", "yaw")  # tilt held by default
    b = LQGCueing(DT, LAP)
    assert b.freedoms == ("surge", "sway", "heave", "roll", "pitch", "yaw")
    assert b.design("roll") is b.design("sway")
    assert b.design("roll").channels == ("f_y", "omega_x")


# ---------------------------------------------------------------- Riccati
@pytest.mark.parametrize("axis", ["sway", "surge", "yaw"])
def test_riccati_solution_against_scipy_and_python_control(lap_algo: LQGCueing, axis) -> None:
    d = lap_algo.design(axis)
    # independent solutions on the whole augmented system (stabilisable: the exogenous
    # part is stable for omega_w > 0)
    P = scipy.linalg.solve_continuous_are(d.A, d.B, d.Q, d.R)
    K = np.linalg.solve(d.R, d.B.T @ P)
    scale = np.max(np.abs(K))
    np.testing.assert_allclose(d.K, K, rtol=1e-6, atol=1e-8 * scale)
    K2, _, E2 = control.lqr(d.A, d.B, d.Q, d.R)
    np.testing.assert_allclose(d.K, np.asarray(K2), rtol=1e-6, atol=1e-8 * scale)
    # the closed loop of the augmented system: the exogenous poles and the design's
    ne = len(d.channels) + d.n_vestibular
    want = np.sort_complex(np.concatenate([np.linalg.eigvals(d.A[:ne, :ne]), d.closed_loop_poles]))
    got = np.sort_complex(np.linalg.eigvals(d.A - d.B @ d.K))
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(np.sort_complex(np.asarray(E2)), want, rtol=1e-6, atol=1e-9)
    assert np.all(d.closed_loop_poles.real < 0.0)


# ---------------------------------------------------------------- one formulation
@pytest.mark.parametrize("axis", ["surge", "sway", "heave"])
def test_held_tilt_is_the_per_axis_design(axis: str) -> None:
    algo = LQGCueing(DT)
    p = algo.params
    oto = getattr(REID_NAHON_1985, f"otolith_{'xyz'[('surge', 'sway', 'heave').index(axis)]}")
    ref = lqg_design(*p.axis_weights(axis), otolith=oto)
    d = algo.design(axis)
    assert d.freedoms == (axis,)
    for name in ("A", "B", "G", "Q", "P_cc", "P_ce", "K"):
        want, got = getattr(ref, name), getattr(d, name)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.max(np.abs(want)))
    for m in "ABCD":
        want, got = np.asarray(getattr(ref.filter, m)), np.asarray(getattr(d.filter, m))
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.max(np.abs(want)))


# ---------------------------------------------------------------- tilt coordination
@pytest.mark.parametrize(
    ("axis", "tilt", "sign"), [("sway", "roll", 1.0), ("surge", "pitch", -1.0)]
)
def test_steady_tilt_is_the_static_optimum_for_a_persistent_input(axis, tilt, sign) -> None:
    # random-walk input model (omega_w = 0): for a sustained car specific force f the
    # translation washes out (R5 > 0) and the tilt settles at the minimum of the cost rate
    # R4 (K (g_tilt - f))^2 + R3 theta^2 over the equilibria (K the otolith's DC gain,
    # g_tilt = +g phi for roll, -g theta for pitch): g theta / f = R4 K^2 g^2 /
    # (R4 K^2 g^2 + R3), independent of the rest of the design
    r4, r3 = 1.0, 10.0
    d = coupled_lqg_design(
        (axis, tilt),
        [(0.003, 0.0, 100.0, 1.0), (10.0, 100.0, r3, 0.0)],
        [(r4, 0.0), (1.0, 300.0)],
    )
    k = REID_NAHON_1985.otolith_y.gain
    share = r4 * k * k * G * G / (r4 * k * k * G * G + r3)
    dc = _dc(d.filter)[:, 0]  # from the specific force
    i = d.freedoms.index(tilt)
    assert sign * G * dc[3 * i] == pytest.approx(share, rel=1e-8)
    assert abs(dc[0]) < 1e-9 and abs(dc[1]) < 1e-9  # the translation washed out
    assert 0.5 < share < 1.0


def test_sustained_lateral_force_tilts_within_the_rate_threshold(lap_algo: LQGCueing) -> None:
    # a sustained 30 m/s^2 (3 g) left turn, ramped in over 0.5 s, held 60 s, at 10 ms steps
    dt = 0.01
    algo = LQGCueing(dt, LAP)
    t = np.arange(round(60.0 / dt)) * dt
    fy = 30.0 * np.clip(t / 0.5, 0.0, 1.0)
    f = np.column_stack([np.zeros_like(t), fy, np.full_like(t, G)])
    pose, vel, _ = algo.simulate(f, np.zeros_like(f))
    roll = pose[:, 3]
    dc = _dc(algo.design("roll").filter)[3, 0] * LAP.sway_reference_gain
    target = dc * 30.0  # continuous DC gain of the design [rad]
    assert target > 0.0  # a left turn tilts right side down: gravity gives +f_y
    assert roll[-1] == pytest.approx(target, rel=0.02)
    assert np.max(np.abs(vel[:, 3])) <= TILT_RATE_THRESHOLD
    # the sway washes out; the sustained cue left is the tilt's share of the scaled force
    assert abs(pose[-1, 1]) < 0.01
    print(f"steady roll {np.degrees(roll[-1]):.2f} deg, share of the scaled cue "
          f"{G * np.sin(roll[-1]) / (LAP.sway_reference_gain * 30.0):.3f}, peak tilt rate "
          f"{np.degrees(np.max(np.abs(vel[:, 3]))):.2f} deg/s")  # fmt: skip


def test_perceived_tilt_rate_bound_against_the_vestibular_model() -> None:
    """A 2.5 g left turn for 4 s, then a 2.5 g right turn, with the car yawing: the tilt
    reverses at the rate limit. The simulator driver's perceived roll and pitch rates
    (cueing.vestibular.perceived of the cab stimulus: the canal model itself, independent
    of the limiter's memory model) exceed 3 deg/s without ``tilt_perceived_rate_bound``
    (measured 4.34 deg/s: the canal's adapted memory of the old rate plus the new one) and
    stay within it with the bound (measured 2.9997 deg/s). Tolerance 0.1 %: the memory
    model is the canal exactly (ZOH of held rates), the rest is the vestibular model's
    own discretisation."""
    import dataclasses

    dt = 0.001
    t = np.arange(round(10.0 / dt)) * dt
    s = np.clip(t - 1.0, 0.0, 0.3) / 0.3 - 2.0 * np.clip(t - 5.0, 0.0, 0.3) / 0.3
    f = np.column_stack([np.zeros_like(t), 25.0 * s, np.full_like(t, G)])
    w = np.column_stack([np.zeros_like(t), np.zeros_like(t), 0.4 * s])
    peak = {}
    for bound in (False, True):
        p = dataclasses.replace(LAP, tilt_perceived_rate_bound=bound)
        pose, vel, acc = LQGCueing(dt, p).simulate(f, w)
        assert np.max(np.abs(vel[:, 3:5])) <= TILT_RATE_THRESHOLD * (1 + 1e-12)
        _, pw = perceived(t, *cab_stimulus(pose, vel, acc))
        peak[bound] = float(np.max(np.abs(pw[:, :2])))
    print(f"peak perceived tilt rate {np.degrees(peak[False]):.3f} deg/s without the bound, "
          f"{np.degrees(peak[True]):.4f} with it")  # fmt: skip
    assert peak[False] > 1.3 * TILT_RATE_THRESHOLD
    assert peak[True] <= TILT_RATE_THRESHOLD * 1.001
    assert peak[True] > 0.95 * TILT_RATE_THRESHOLD  # the bound binds, it does not idle


def test_perceived_tilt_rate_bound_holds_where_the_acceleration_limit_binds() -> None:
    """The bound is on the applied rate, not only on the command: with a slow limiter
    (``tilt_acceleration_limit`` 0.05 rad/s^2) and a faster yaw cue, braking into a 2.5 g
    left turn that flips to the right in 50 ms, the rate cannot follow the perceived-rate
    interval by the acceleration limit alone. Clipping only the command let the perceived
    roll/pitch rate reach 4.76 deg/s here (measured before the change); the applied rate is
    now clipped to the interval at the emitted pose, and the acceleration limit gives way
    on the samples where they conflict (measured 184 samples, up to 0.52 rad/s^2).
    Independent check: cueing.vestibular.perceived of the cab stimulus (the canal model
    itself, not the limiter's memory model); 0.1 % tolerance as in the test above
    (measured 2.9997 deg/s)."""
    import dataclasses

    dt = 0.001
    t = np.arange(round(8.0 / dt)) * dt

    def ramp(t0: float, width: float) -> np.ndarray:
        return np.clip(t - t0, 0.0, width) / width

    turn = ramp(1.0, 0.3) - 2.0 * ramp(4.0, 0.05)
    f = np.column_stack([-20.0 * ramp(0.5, 0.3), 25.0 * turn, np.full_like(t, G)])
    w = np.column_stack([np.zeros_like(t), np.zeros_like(t), 1.0 * turn])
    p = dataclasses.replace(
        LAP,
        tilt_acceleration_limit=0.05,
        yaw_displacement_weight=0.1,
        yaw_displacement_integral_weight=0.01,
    )
    pose, vel, acc = LQGCueing(dt, p).simulate(f, w)
    assert np.max(np.abs(vel[:, 3:5])) <= TILT_RATE_THRESHOLD * (1 + 1e-12)
    _, pw = perceived(t, *cab_stimulus(pose, vel, acc))
    peak = float(np.max(np.abs(pw[:, :2])))
    over = np.abs(acc[:, 3:5]) > p.tilt_acceleration_limit * (1 + 1e-9)
    print(f"peak perceived tilt rate {np.degrees(peak):.4f} deg/s; acceleration limit "
          f"overridden on {int(over.sum())} samples, up to "
          f"{np.max(np.abs(acc[:, 3:5])):.3f} rad/s^2")  # fmt: skip
    assert peak <= TILT_RATE_THRESHOLD * 1.001
    assert peak > 0.95 * TILT_RATE_THRESHOLD  # the bound binds
    assert over.any()  # the case needs the override (else it tests nothing new)


# ---------------------------------------------------------------- lap segment
@pytest.fixture(scope="module")
def segment():
    """A 6 s cornering segment of the built-in lap (t = 33-39 s: a 3.7 s left-hand corner
    at 3.8 g, its entry and exit), run from rest by the classical washout and the LQG."""
    m = lap_motion(dt=DT)
    k0, k1 = round(33.0 / DT), round(39.0 / DT)
    f, w = m.specific_force[k0:k1], m.angular_velocity[k0:k1]
    t = m.time[k0:k1] - m.time[k0]
    pc_f, pc_w = perceived(t, f, w)
    out = {}
    for name, algo in (("classical", ClassicalWashout(DT)), ("lqg", LQGCueing(DT, LAP))):
        pose, vel, acc = algo.simulate(f, w)
        fs, ws = cab_stimulus(pose, vel, acc)
        ps_f, ps_w = perceived(t, fs, ws)
        out[name] = {"pose": pose, "vel": vel, "acc": acc, "f": ps_f, "w": ps_w}
    return pc_f, pc_w, out


def _metrics(car: np.ndarray, sim: np.ndarray) -> tuple[float, float]:
    e = sim - car
    return float(np.sqrt(np.mean(e * e))), float(np.corrcoef(car, sim)[0, 1])


def test_lap_segment_tilts_within_limits_and_beats_classical_laterally(segment) -> None:
    pc_f, pc_w, out = segment
    r = out["lqg"]
    pose, vel, acc = r["pose"], r["vel"], r["acc"]
    assert np.max(np.abs(pose[:, 3])) > np.radians(1.0)  # roll
    assert np.max(np.abs(pose[:, 4])) > np.radians(0.01)  # pitch
    assert np.max(np.abs(vel[:, 3:5])) <= TILT_RATE_THRESHOLD
    hexa = default_hexapod()
    u = hexa.limit_utilisation(
        hexa.leg_lengths(pose),
        hexa.leg_velocities(pose, vel),
        hexa.leg_accelerations(pose, vel, acc),
    )
    assert u.max() < 1.0
    lat = {n: _metrics(pc_f[:, 1], out[n]["f"][:, 1]) for n in out}
    yaw = {n: _metrics(pc_w[:, 2], out[n]["w"][:, 2]) for n in out}
    print(f"lateral rms/correlation {lat}, yaw {yaw}, leg utilisation {u.max():.3f}")
    assert lat["lqg"][0] < lat["classical"][0]
    assert lat["lqg"][1] > lat["classical"][1] + 0.1
    assert yaw["lqg"][1] > yaw["classical"][1]


# ---------------------------------------------------------------- parameters
def test_rest_gives_initial_pose_in_six_freedoms(lap_algo: LQGCueing) -> None:
    a = copy.deepcopy(lap_algo)
    a.reset()
    pose0 = np.array([0.05, 0.0, 0.0, 0.01, 0.02, 0.0])
    b = LQGCueing(DT, LAP, initial_pose=pose0)
    for _ in range(20):
        d = b.step(np.array([0.0, 0.0, G]), np.zeros(3))
    np.testing.assert_array_equal(d.pose, pose0)
    np.testing.assert_array_equal(d.acceleration, np.zeros(6))


def test_limiter_follows_the_filter_below_the_limits(lap_algo: LQGCueing) -> None:
    # a gentle 0.5 m/s^2 lateral ramp (peak filter tilt rate ~0.05 deg/s, far below 3 deg/s):
    # the applied roll is the filter's to within the tracker's O(dt) lag, against an
    # independent simulation of the continuous block filter (python-control, 1 ms steps);
    # measured 2e-4 of the peak (lag ~dt and the two discretisations), tolerance 2e-3
    n = 4000
    t = np.arange(n) * DT
    fy = 0.5 * np.clip(t / 2.0, 0.0, 1.0)
    f = np.column_stack([np.zeros(n), fy, np.full(n, G)])
    a = copy.deepcopy(lap_algo)
    a.reset()
    pose, vel, _ = a.simulate(f, np.zeros_like(f))
    d = a.design("roll")
    u = np.vstack([LAP.sway_reference_gain * fy, np.zeros(n)])
    y = np.asarray(control.forced_response(d.filter, T=t, U=u).outputs)
    roll_filter = y[3 * d.freedoms.index("roll")]
    peak = np.max(np.abs(roll_filter))
    assert peak > 1e-4  # it tilts
    assert np.max(np.abs(vel[:, 3])) < 0.1 * TILT_RATE_THRESHOLD  # the limiter is idle
    np.testing.assert_allclose(pose[:, 3], roll_filter, rtol=0, atol=2e-3 * peak)
