"""Property and soak tests of algorithm + safety layer + fault mode (issue 6, item 5).

Library level (:class:`cueing.safety.SafeCueing`, which the Cueing FMU runs): random and
adversarial *car* motion -- steps, chirps, noise, spikes up to 10 g, implausible 30 g
spikes, NaN/inf mixed in -- through the classical washout, the LQG and the MPC. Asserted
for every sample: no leg limit exceeded (stroke, velocity and acceleration, analytic and
finite-difference, and the stopping condition; checked with the public Hexapod methods by
``tests/test_safety.py::limit_violations``), every output finite; the fault mode enters
exactly when the input itself is implausible (a non-finite value, or ``|f|`` or ``|omega|``
above the layer's bounds: overlapping kerb spikes can add up to 20 g and more); and after
the input returns to rest (4 s), the platform is back at rest at its neutral pose
(``RECOVERY_TOL``: 1 mm for the MPC, 1 cm for the LQG, whose washout is slower), or, after
a fault, by the fault mode's return (triple pole at 0.5 Hz: 0.1 mm left of a 0.3 m offset
after 4 s). The classical washout is checked against an independent computation of where
its linear filters put it after the rest (``classical_rest_state``): its translation and
every rate within the tail of its slowest pole, and its attitude at the rotation that its
high-passed body rates compose to -- not neutral in general, since rotations about
different axes do not commute (measured up to 16 mrad after two 2 rad/s steps).

The MPC runs with washout weights (``displacement_weight = velocity_weight = 5``): its
default tuning (0.01 each, chosen for the braking cue) washes out by design slowly -- 0.17
m from neutral 12 s after 0.8 s of 3 g noise -- and is covered for limits and finiteness by
the soak test. NOC replay is a fixed trajectory (no input), not tested here.

Counts of inputs tried and samples checked are printed by the last test.
"""

from __future__ import annotations

import gc
import itertools
import sys
import tracemalloc

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis_profiles import DERANDOMIZE, examples
from test_safety import limit_violations, limit_violations_of

from cueing.algorithms import make_algorithm
from cueing.frames import STANDARD_GRAVITY
from cueing.hexapod import default_hexapod
from cueing.safety import FaultCode, SafeCueing, SafetyLayer
from cueing.vehicle import BrakingManoeuvre, braking_manoeuvre

DT = 1e-3
G = STANDARD_GRAVITY
SEG = 300  # samples per input segment
REST = 4000  # samples of rest input after the segments
TUNING = {"classical": {}, "lqg": {}, "mpc": {"displacement_weight": 5.0, "velocity_weight": 5.0}}
#: After 4 s of rest input: back at the neutral pose and at rest to [m, rad, m/s, rad/s].
#: The LQG's washout (default weights) has a slow, lightly damped mode: after a 5 g step
#: held 0.6 s it overshoots to 8 mm at 4 s, still returning (the MPC with washout weights
#: is within 1 mm; the fault mode's return within 0.1 mm). The classical washout: see
#: :func:`classical_rest_state` (the fault mode's return: 1 mm as well).
RECOVERY_TOL = {"classical": 1e-3, "lqg": 1e-2, "mpc": 1e-3}
#: The classical chain's last sample against :func:`classical_rest_state` [m, rad, m/s,
#: rad/s]: the translation is an exact (ZOH) sample of the same linear filter (agrees to
#: 1e-12); the attitude composes the per-sample rotations of the high-passed rates
#: (first-order products per sample: the algorithm's midpoint Euler integration agrees to
#: 2e-7 rad in the measured worst cases), once the safety layer passes the demand through.
CLASSICAL_REST_TOL = 1e-5
KINDS = st.sampled_from(["step", "chirp", "noise", "spike", "nonfinite", "absurd"])
STATS: dict[str, int] = {"sequences": 0, "samples": 0, "violations": 0, "faults": 0}


def car_sequence(kinds: list[str], amps: list[float], seed: int):
    """Car specific force / angular velocity (N, 3) from segments, then REST at rest."""
    rng = np.random.default_rng(seed)
    t = np.arange(SEG) * DT
    F, W = [], []
    for kind, amp in zip(kinds, amps, strict=True):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        e = rng.normal(size=3)
        e /= np.linalg.norm(e)
        f = np.tile([0.0, 0.0, G], (SEG, 1))
        w = np.zeros((SEG, 3))
        if kind == "step":  # up to 5 g and 2 rad/s, held
            f += 5.0 * G * amp * d
            w += 2.0 * amp * e
        elif kind == "chirp":  # 0.1 -> 20 Hz
            s = np.sin(2 * np.pi * (0.1 * t + 0.5 * 19.9 * t**2 / t[-1]))[:, None]
            f += 5.0 * G * amp * s * d
            w += 2.0 * amp * s * e
        elif kind == "noise":
            f += 3.0 * G * amp * rng.normal(size=(SEG, 3))
            w += 1.0 * amp * rng.normal(size=(SEG, 3))
        elif kind == "spike":  # kerb strikes: 10 g for 5-20 ms, both signs (overlaps add)
            for k in rng.integers(0, SEG - 20, size=4):
                f[k : k + rng.integers(5, 21)] += 10.0 * G * rng.choice([-1, 1]) * d
        elif kind == "nonfinite":  # NaN / inf in 2 % of the values
            f += 2.0 * G * amp * rng.normal(size=(SEG, 3))
            mask = rng.random((SEG, 3)) < 0.02
            mask[rng.integers(0, SEG), rng.integers(0, 3)] = True
            f[mask] = rng.choice([np.nan, np.inf, -np.inf], size=int(mask.sum()))
        else:  # "absurd": one 30 g spike (a crash or a broken signal)
            k = rng.integers(0, SEG - 5)
            f[k : k + 5] += 30.0 * G * d
        F.append(f)
        W.append(w)
    F.append(np.tile([0.0, 0.0, G], (REST, 1)))
    W.append(np.zeros((REST, 3)))
    return np.vstack(F), np.vstack(W)


def classical_rest_state(f: np.ndarray, w: np.ndarray):
    """Where the classical washout's linear filters (default parameters) leave the platform
    at the last sample of ``f``, ``w``, computed without the algorithm's code (scipy):
    ``(pose, velocity, body_rates, pose_bound, velocity_bound)``.

    Translation: the ZOH-discretised high pass of the module docstring of
    :mod:`cueing.algorithms.classical`, ``gain s / ((s^2 + 2 zeta omega_n s + omega_n^2)
    (s + omega_b))`` from the specific-force difference to displacement (times ``s`` for the
    velocity). Rotation: the body rates high-passed by ``gain s^2 / (s^2 + 2 zeta omega_n s
    + omega_n^2)``, their per-sample integrals composed as rotations (the attitude
    kinematics ``R_dot = R [omega]x`` that the algorithm's Euler-rate integration solves),
    read as roll, pitch, yaw of ``Rz Ry Rx`` (:func:`cueing.frames.rotation_matrix`); the
    Euler rates from the last high-passed rate. A zero-DC high pass brings each body-rate
    integral back to zero, but the composed rotation of a path that turned about several
    axes is not the identity (second order in the angles: Magnus' expansion), so the
    attitude settles away from neutral.

    ``pose_bound`` [m] (translation only) and ``velocity_bound`` [m/s, rad/s] bound, per
    component, the translation, its rate and the high-passed body rates (whose Euler rates
    mix the axes by the attitude) still left after the rest: the input's
    largest magnitude times the sum of the discrete channel's absolute impulse response
    over the lags the input segments lie at (``REST`` to ``REST + 2 SEG`` samples; the
    input is at rest after them). The slowest poles set it: ``omega_b = 1.5`` rad/s in
    translation and the double pole of the yaw high pass at 1.5 rad/s (``e^-6 = 0.25 %``
    after 4 s, times ``a (a t - 2) = 6`` /s for the rate's impulse response
    ``a e^-at (a t - 2)``).
    """
    from scipy import signal
    from scipy.spatial.transform import Rotation

    from cueing.algorithms.classical import ClassicalWashoutParameters
    from cueing.frames import euler_rates_from_angular_velocity

    p = ClassicalWashoutParameters()
    u = np.column_stack([f[:, 0], f[:, 1], f[:, 2] - G, w])
    impulse = np.zeros(len(f))
    impulse[0] = 1.0
    pose, vel, pose_bound, vel_bound = np.zeros(6), np.zeros(6), np.zeros(3), np.zeros(6)

    def run(num, den, x):  # the ZOH-discretised filter (exact samples for held inputs)
        bd, ad = signal.ss2tf(*signal.cont2discrete(signal.tf2ss(num, den), DT, "zoh")[:4])
        return signal.lfilter(bd[0], ad, x)

    def tail(num, den, x):  # max |input| x sum of |impulse response| over the input's lags
        return float(np.abs(x).max()) * float(np.abs(run(num, den, impulse)[REST:]).sum())

    increments = np.zeros((len(f), 3))
    rates = np.zeros(3)
    for i, ax in enumerate(("surge", "sway", "heave", "roll", "pitch", "yaw")):
        g, wn, z = (getattr(p, f"{ax}_{k}") for k in ("gain", "omega_n", "zeta"))
        den = np.array([1.0, 2 * z * wn, wn**2])
        if i < 3:
            den = np.polymul(den, [1.0, getattr(p, f"{ax}_omega_b")])
            pose[i] = run([g, 0.0], den, u[:, i])[-1]
            vel[i] = run([g, 0.0, 0.0], den, u[:, i])[-1]
            pose_bound[i] = tail([g, 0.0], den, u[:, i])
            vel_bound[i] = tail([g, 0.0, 0.0], den, u[:, i])
        else:
            angle = run([g, 0.0], den, u[:, i])
            increments[:, i - 3] = np.diff(angle, prepend=0.0)
            rates[i - 3] = run([g, 0.0, 0.0], den, u[:, i])[-1]
            vel_bound[i] = tail([g, 0.0, 0.0], den, u[:, i])
    attitude = np.eye(3)
    for step in Rotation.from_rotvec(increments).as_matrix():
        attitude = attitude @ step
    yaw, pitch, roll = Rotation.from_matrix(attitude).as_euler("ZYX")
    pose[3:] = roll, pitch, yaw
    vel[3:] = euler_rates_from_angular_velocity(pose[3:], rates)
    return pose, vel, rates, pose_bound, vel_bound


def run_chain(algorithm: str, f: np.ndarray, w: np.ndarray):
    alg = make_algorithm(algorithm, DT, TUNING[algorithm])
    layer = SafetyLayer(default_hexapod(), DT, initial_pose=alg.initial_pose)
    chain = SafeCueing(alg, layer)
    return chain, [chain.step(f[k], w[k]) for k in range(len(f))]


@pytest.mark.parametrize("algorithm", ["classical", "lqg", "mpc"])
@settings(
    max_examples=examples(5, long=150),
    derandomize=DERANDOMIZE,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(
    kinds=st.lists(KINDS, min_size=2, max_size=2),
    amps=st.lists(st.floats(0.1, 1.0), min_size=2, max_size=2),
    seed=st.integers(0, 2**31 - 1),
)
def test_any_car_input_stays_in_the_limits_and_recovers(algorithm, kinds, amps, seed) -> None:
    f, w = car_sequence(kinds, amps, seed)
    chain, out = run_chain(algorithm, f, w)
    n_viol = limit_violations(out, chain.layer)
    STATS["sequences"] += 1
    STATS["samples"] += len(out)
    STATS["violations"] += n_viol
    # implausible input, judged on the input itself against the layer's documented bounds
    with np.errstate(invalid="ignore"):
        bad = bool(
            not (np.isfinite(f).all() and np.isfinite(w).all())
            or (np.linalg.norm(f, axis=1) > chain.max_specific_force).any()
            or (np.linalg.norm(w, axis=1) > chain.max_angular_velocity).any()
        )
    STATS["faults"] += int(chain.fault != FaultCode.NONE)
    assert n_viol == 0
    assert chain.layer.n_guarantee_breaches == 0
    assert (chain.fault != FaultCode.NONE) == bad, (chain.fault, chain.fault_message)
    last = out[-1]  # neutral = the initial pose here
    if algorithm == "classical" and not bad:
        pose, vel, rates, pose_bound, vel_bound = classical_rest_state(f, w)
        err = max(np.abs(last.pose - pose).max(), np.abs(last.velocity - vel).max())
        STATS["max_classical_rest_error_nm"] = max(
            STATS.get("max_classical_rest_error_nm", 0), round(float(err) * 1e9)
        )
        assert err < CLASSICAL_REST_TOL, (err, last, pose, vel)
        assert (np.abs(pose[:3]) <= pose_bound).all(), (pose, pose_bound)
        assert (np.abs(np.concatenate([vel[:3], rates])) <= vel_bound).all(), (vel, vel_bound)
        return
    residual = max(float(np.abs(last.pose).max()), float(np.abs(last.velocity).max()))
    key = f"max_residual_{algorithm}_um"
    STATS[key] = max(STATS.get(key, 0), round(residual * 1e6))
    assert residual < RECOVERY_TOL[algorithm], (residual, last)


@pytest.mark.parametrize("algorithm", ["classical", "lqg", "mpc"])
def test_soak_repeated_braking_no_drift_no_memory_growth(algorithm) -> None:
    """Four braking manoeuvres back to back (300 -> 80 km/h at 4.5 g, 3.5 s, then 2 s of
    rest; default tunings), no limit exceeded, no fault.

    Drift: the pose at the end of each rest converges instead of creeping. The classical
    washout is back at the same rest pose every time (to 1e-6); the LQG and the MPC have
    not finished washing out after 2 s (measured: LQG 34, 55, 68, 75 mm; MPC 72, 65,
    63, 62 mm from neutral), so successive rest poses approach a periodic steady state
    geometrically: each change is at most 0.75 times the previous one, and all stay
    within a quarter of the surge stroke.

    Memory: traced (tracemalloc) over the last two manoeuvres, the memory still allocated
    after the 4th is less than 64 kB above that after the 3rd (the MPC's solve-time ring
    buffer keeps 138 floats per manoeuvre, about 4 kB, up to its 200 000 entries).
    """
    motion = braking_manoeuvre(BrakingManoeuvre(cruise_time=0.5, hold_time=0.5), dt=DT)
    rest = round(2.0 / DT)
    f = np.vstack([motion.specific_force, np.tile([0.0, 0.0, G], (rest, 1))])
    w = np.vstack([motion.angular_velocity, np.zeros((rest, 3))])
    # the MPC as the paper's unblocked problem (n_move_block = 1), where the figures above
    # were measured; blocks of 4 (the library default) converge more slowly
    alg = make_algorithm(algorithm, DT, {"n_move_block": 1} if algorithm == "mpc" else None)
    layer = SafetyLayer(default_hexapod(), DT, initial_pose=alg.initial_pose)
    chain = SafeCueing(alg, layer)
    rest_poses, memory, n_viol = [], [], 0
    l_prev, w_prev = None, None
    try:
        for i in range(4):
            if i == 2:
                tracemalloc.start(1)
            out = [chain.step(f[k], w[k]) for k in range(len(f))]
            if i >= 2:
                memory.append(tracemalloc.get_traced_memory()[0])
            n_viol += limit_violations(out, layer, l_prev, w_prev)
            hx = layer.hexapod
            l_prev = hx.leg_lengths(out[-1].pose)
            w_prev = (l_prev - hx.leg_lengths(out[-2].pose)) / DT
            rest_poses.append(out[-1].pose.copy())
    finally:
        tracemalloc.stop()
    STATS["soak_samples"] = STATS.get("soak_samples", 0) + 4 * len(f)
    STATS["violations"] += n_viol
    assert n_viol == 0 and chain.fault == FaultCode.NONE
    assert layer.n_guarantee_breaches == 0
    change = [float(np.abs(b - a).max()) for a, b in itertools.pairwise(rest_poses)]
    STATS[f"soak_rest_pose_change_{algorithm}_um"] = round(change[-1] * 1e6)
    if algorithm == "classical":
        assert max(change[1:]) < 1e-6, change
    else:
        assert all(b <= 0.75 * a for a, b in itertools.pairwise(change)), change
    assert max(float(np.abs(p).max()) for p in rest_poses) < 0.25 * 0.48, rest_poses
    assert memory[1] - memory[0] < 64_000, memory


def test_default_stroke_box_contains_a_singular_pose() -> None:
    """The assumption (iii) of the layer's stopping argument (the forward kinematics is
    regular inside the stroke box) is false for the default platform: ``det J`` has the
    sign of the neutral pose at heave -0.120 m and the opposite sign at -0.130 m (surge
    -0.2754 m, pitch 0.0905 rad), with every leg inside the stroke, by at least 0.8 mm, at
    11 poses along that segment; by continuity ``J`` is singular at a pose inside the stroke
    (``sigma_min = 1.2e-5`` at heave -0.1249 m). This is where the breach below happens."""
    hx = default_hexapod()
    lim = hx.limits
    neutral_sign = np.sign(np.linalg.det(hx.jacobian(np.zeros(6))))
    heave = np.linspace(-0.120, -0.130, 11)
    poses = np.array([[-0.2754, 0.0, h, 0.0, 0.0905, 0.0] for h in heave])
    legs = hx.leg_lengths(poses)
    assert legs.min() > lim.min_length + 8e-4 and legs.max() < lim.max_length - 8e-4
    dets = np.linalg.det(hx.jacobian(poses))
    assert np.sign(dets[0]) == neutral_sign and np.sign(dets[-1]) == -neutral_sign


def _fast_platform_run(algorithm: str, max_velocity: float, params: dict, n: int):
    """Default braking through ``algorithm`` and a layer on the default platform with
    ``max_velocity``; returns (layer, poses, rates, accelerations)."""
    from cueing.hexapod import hexapod_from_parameters

    hx = hexapod_from_parameters({"max_velocity": max_velocity})
    motion = braking_manoeuvre(dt=DT)
    alg = make_algorithm(algorithm, DT, params)
    layer = SafetyLayer(hx, DT, initial_pose=alg.initial_pose)
    out = [
        layer.step(alg.step(motion.specific_force[k], motion.angular_velocity[k])) for k in range(n)
    ]
    P = np.array([o.pose for o in out])
    V = np.array([o.velocity for o in out])
    A = np.array([o.acceleration for o in out])
    return layer, P, V, A


def test_fixed_breach_at_twice_the_default_leg_speed() -> None:
    """Formerly a known breach (issue 6 item 1), fixed by the pose-space anchor and the
    singularity-distance constraint of ``cueing.safety`` ("Singular poses").

    Diagnosis (before the fix): with ``max_velocity = 0.5`` m/s (twice the default
    platform's 0.26 m/s) the classical washout at ``surge_gain = 0.5`` on the default
    braking gave 466 ``n_guarantee_breaches`` in 2 s, an emitted leg 1.1 mm beyond the
    stroke and a 24 mm heave jump in one sample at t = 1.552 s. The demand surged beyond
    the stroke (demanded surge -0.39 m, heave 0); from t = 1.22 s the legs 1 and 4 rode
    their velocity and then stopping limits, the common factor was ``s = 0`` and the layer
    emitted only its brake-to-coast anchor. That leg-space motion was not a pure surge: the
    *leg* brake decelerates every leg at the same rate, so legs stop at different times and
    the pose drifted in heave and pitch (heave -0.11 m, pitch 0.08 rad by 1.53 s while the
    demand had neither) along the stroke boundary into the singular pose of
    ``test_default_stroke_box_contains_a_singular_pose``. ``cond J`` rose from 2.8 to 55 at
    the first breach (1374 at 1.551 s); the legs were slow but the pose fast along the weak
    singular vector, ``J_dot q_dot`` was 4.8 ``a_max``, the one-step model error of (iv)
    exceeded the ``margin/2 a_max`` slack, both brakes failed the analytic acceleration
    check, and the frozen-J brake finally jumped 24 mm in heave past the stroke.

    What fixed it: (1) when the reference is limited, the anchor is first the *pose-space*
    brake ``-kappa q_dot`` (the smallest admissible ``kappa``: the pose keeps its direction,
    no leg-space mixing, no drift into heave/pitch); the leg brake-to-coast anchor is only a
    back-off. (2) Every ordinary sample keeps ``sigma_min(J) >= sigma_min`` and, near
    singular poses or while limiting, so does the exact stop pose of its leg brake, so the
    leg brake never has to act near a singular pose. Asserted here over the 2 s that
    matter: no breach, no leg beyond the stroke, no leg limit exceeded, no heave at all
    (the demand has none) and the pitch rate within 0.4 rad/s (demanded: 0.05 rad/s; the
    rest is the 4 Hz tracking of the tilt the layer held back)."""
    layer, P, V, A = _fast_platform_run("classical", 0.5, {"surge_gain": 0.5}, 2001)
    assert layer.n_guarantee_breaches == 0
    assert limit_violations_of(P, V, A, layer) == 0
    assert np.abs(P[:, 2]).max() < 1e-9 and np.abs(V[:, 2]).max() < 1e-9
    assert np.abs(V[:, 4]).max() < 0.4


#: Grid of the breach diagnosis: platform leg speed [m/s] x classical surge gain [-]. The
#: test runs the region that breached before the fix (>= 0.45 m/s, every gain) and the
#: two cells that came closest below it (0.26 x 1.0: the layer's return phase; 0.4 x 0.5:
#: cond J 56); the whole 6 x 4 grid (0.26, 0.3, 0.4 too) was run once after the merge of
#: the fix: 0 breaches, 0 violations in all 24 cells (155,184 samples).
GRID_CELLS = [(v, g) for v in (0.45, 0.5, 0.6) for g in (0.3, 0.5, 0.7, 1.0)] + [
    (0.26, 1.0),
    (0.4, 0.5),
]
#: Samples per grid cell: the whole default braking (6466 samples, about 2.5 s per cell
#: here). Not shortened: the layer limits from 1.04 s until up to 5.0 s (the washout's
#: return also hits the limits; measured at 0.26 x 1.0), so a shorter window would skip
#: part of what is tested.
GRID_SAMPLES = 6466
GRID_STATS: dict[str, float] = {"cells": 0, "samples": 0, "max_rate": 0.0, "max_acc": 0.0}


@pytest.mark.parametrize(("max_velocity", "surge_gain"), GRID_CELLS)
def test_grid_fast_platform_no_breach(max_velocity, surge_gain) -> None:
    """Zero breaches and zero leg-limit violations over the grid, bounded pose motion.

    Before the fix (full braking, cells with breaches): 0.45 x 0.5: 4891; 0.5 x 0.5 /
    0.7 / 1.0: 4931 / 4924 / 1; 0.6 x 0.5 / 0.7 / 1.0: about 4980 each; pose rates up to
    24 m/s heave and 38 rad/s pitch. The bounds asserted here are what a braking cue
    needs, not the measured maxima (1.0 m/s > surge rate 0.81 at 0.6 m/s; 7 m/s^2 >
    surge acceleration 5.5; 0.5 rad/s and 10 rad/s^2 > pitch 0.45 and 8.9 from the
    tracking of the tilt channel after the layer held it back). Heave (none demanded):
    below 1 cm (measured 4.6 mm, only at 0.26 x 1.0 in the return phase after 3.7 s,
    where the leg brake-to-coast back-off is used; 0 elsewhere; 0.16 m before the fix)."""
    layer, P, V, A = _fast_platform_run(
        "classical", max_velocity, {"surge_gain": surge_gain}, GRID_SAMPLES
    )
    assert layer.n_guarantee_breaches == 0
    assert limit_violations_of(P, V, A, layer) == 0
    assert np.abs(P[:, 2]).max() < 1e-2
    assert np.abs(V[:, 0]).max() < 1.0 and np.abs(A[:, 0]).max() < 7.0
    assert np.abs(V[:, 4]).max() < 0.5 and np.abs(A[:, 4]).max() < 10.0
    GRID_STATS["cells"] += 1
    GRID_STATS["samples"] += len(P)
    GRID_STATS["max_rate"] = max(GRID_STATS["max_rate"], float(np.abs(V).max()))
    GRID_STATS["max_acc"] = max(GRID_STATS["max_acc"], float(np.abs(A).max()))


@pytest.mark.parametrize("algorithm", ["lqg", "mpc"])
def test_lqg_mpc_on_the_fastest_platform(algorithm) -> None:
    """The LQG and the MPC (default tunings) through the layer on the 0.6 m/s platform:
    no breach, no leg limit exceeded (their demand stays within the default platform,
    so the layer passes it through)."""
    layer, P, V, A = _fast_platform_run(algorithm, 0.6, {}, GRID_SAMPLES)
    assert layer.n_guarantee_breaches == 0 and layer.n_singularity_steps == 0
    assert layer.n_active_steps == 0
    assert limit_violations_of(P, V, A, layer) == 0


@pytest.mark.parametrize("duration", [1.0, 3.0])
@pytest.mark.parametrize("max_velocity", [0.26, 0.5])
def test_demand_straight_into_the_singular_pose_is_stopped(duration, max_velocity) -> None:
    """A smooth, consistent demand (within every leg limit) from neutral to just past the
    singular pose of ``test_default_stroke_box_contains_a_singular_pose`` in ``duration``:
    before the fix the layer passed it through (``sigma_min(J)`` down to 1e-5: a platform
    without stiffness along the weak direction). Now the emitted pose stops where
    ``sigma_min(J)`` reaches the brake floor, without a breach, and the constraint is
    reported (``n_singularity_steps``, ``active``). Measured pose motion while stopping:
    up to 12 m/s^2 heave and 14 rad/s^2 pitch (the leg brake near ``sigma_min``)."""
    from cueing.algorithms.base import PlatformDemand
    from cueing.hexapod import hexapod_from_parameters

    hx = hexapod_from_parameters({"max_velocity": max_velocity})
    target = np.array([-0.2754, 0.0, -0.135, 0.0, 0.0905, 0.0])
    n = round(duration / DT)
    t = np.arange(1, n + 1) * DT
    P = np.vstack(
        [0.5 * (1 - np.cos(np.pi * t / duration))[:, None] * target, np.tile(target, (500, 1))]
    )
    V = np.diff(np.vstack([np.zeros(6), P]), axis=0) / DT
    A = np.diff(np.vstack([np.zeros(6), V]), axis=0) / DT
    assert np.linalg.svd(hx.jacobian(P), compute_uv=False)[:, -1].min() < 1e-3
    layer = SafetyLayer(hx, DT)
    out = [
        layer.step(PlatformDemand(pose=p, velocity=v, acceleration=a))
        for p, v, a in zip(P, V, A, strict=True)
    ]
    Q = np.array([o.pose for o in out])
    Qd = np.array([o.velocity for o in out])
    Qa = np.array([o.acceleration for o in out])
    sig = np.linalg.svd(hx.jacobian(Q), compute_uv=False)[:, -1]
    assert sig.min() >= layer.sigma_brake
    assert layer.n_guarantee_breaches == 0 and layer.n_singularity_steps > 0
    assert limit_violations_of(Q, Qd, Qa, layer) == 0
    assert np.abs(Qa).max() < 20.0


def test_report_number_of_inputs(capsys) -> None:
    """Runs last (file order); prints what was tried."""
    if STATS["sequences"] == 0:
        pytest.skip("property tests not run in this session")
    with capsys.disabled():
        print(f"\nalgorithm + safety layer property inputs: {STATS}")
        if GRID_STATS["cells"]:
            print(f"fast-platform grid: {GRID_STATS}")
    assert STATS["violations"] == 0


def test_layer_refuses_to_start_near_the_singular_pose() -> None:
    """A start pose inside the stroke but at the singular pose (sigma_min(J) 1e-5, below
    the layer's 0.149) is refused naming it; with ``singularity_margin = 0`` the old
    behaviour (accepted) remains available. The whole stroke is used (stroke_margin 0):
    the pose is inside it but not inside the default margin's stroke."""
    hx = default_hexapod()
    singular = np.array([-0.2754, 0.0, -0.125, 0.0, 0.0905, 0.0])
    legs = hx.leg_lengths(singular)
    assert legs.min() > hx.limits.min_length and legs.max() < hx.limits.max_length
    with pytest.raises(ValueError, match=r"^initial_pose: .* near a singular pose"):
        SafetyLayer(hx, DT, initial_pose=singular, stroke_margin=0.0)
    layer = SafetyLayer(hx, DT, stroke_margin=0.0)
    with pytest.raises(ValueError, match=r"^pose: .* near a singular pose"):
        layer.reset(singular)
    SafetyLayer(hx, DT, initial_pose=singular, singularity_margin=0.0, stroke_margin=0.0)


def test_soak_consecutive_laps_no_drift_no_memory_growth() -> None:
    """Three consecutive flying laps of a small circuit (cueing.lap: 0.42 km, a 20 m
    hairpin and a 50 m right-hander; about 3 g braking and 2 g lateral, so surge, sway,
    roll/pitch tilt and yaw are all cued) through the classical washout, the layer and the
    fault check: no leg limit exceeded, no fault, no breach; the demand at each lap start is
    the same (periodic: the 2nd and 3rd lap starts agree to 1e-9 after a start transient of
    7e-9), and the 3rd lap leaves fewer than 500 more Python memory blocks allocated than
    the 2nd (``sys.getallocatedblocks``, after ``gc.collect``: tracemalloc made a lap 6x
    slower). Before the rotational channel converted its
    rates at its own attitude (cueing.algorithms.classical), the roll tilt coupled the
    high-passed yaw rate into pitch: +0.044 rad per lap on a 1 km circuit."""
    from cueing.lap import Track, TrackSegment, lap_motion

    track = Track(
        "mini",
        (
            TrackSegment(150.0), TrackSegment(np.pi * 20.0, -1 / 20.0),
            TrackSegment(50.0), TrackSegment(np.pi * 50.0, -1 / 50.0),
        ),
    )  # fmt: skip
    assert track.heading_change == pytest.approx(-2 * np.pi)
    m = lap_motion(track, laps=1, dt=DT)
    f, w = m.specific_force, m.angular_velocity
    assert f[:, 0].min() < -2.5 * G and np.abs(f[:, 1]).max() > 1.8 * G
    alg = make_algorithm("classical", DT)
    layer = SafetyLayer(default_hexapod(), DT, initial_pose=alg.initial_pose)
    chain = SafeCueing(alg, layer)
    starts, n_viol = [], 0
    l_prev, w_prev = None, None
    blocks = []
    for _ in range(3):
        out = [chain.step(f[k], w[k]) for k in range(len(f))]
        n_viol += limit_violations(out, layer, l_prev, w_prev)
        hx = layer.hexapod
        l_prev = hx.leg_lengths(out[-1].pose)
        w_prev = (l_prev - hx.leg_lengths(out[-2].pose)) / DT
        starts.append(np.concatenate([out[-1].pose, out[-1].velocity]))
        del out  # the test's own record of the lap
        gc.collect()
        blocks.append(sys.getallocatedblocks())
    STATS["soak_samples"] = STATS.get("soak_samples", 0) + 3 * len(f)
    STATS["violations"] += n_viol
    assert n_viol == 0 and chain.fault == FaultCode.NONE
    assert layer.n_guarantee_breaches == 0
    change = [float(np.abs(b - a).max()) for a, b in itertools.pairwise(starts)]
    STATS["soak_lap_start_change_classical_um"] = round(change[-1] * 1e6)
    assert change[0] < 1e-6 and change[1] < 1e-9, change  # the start transient, then none
    assert blocks[2] - blocks[1] < 500, blocks


def test_safe_cueing_with_a_switcher_needs_the_time() -> None:
    from cueing.phases import PhaseSchedule, PhaseSwitcher

    alg = make_algorithm("lqg", DT, {"strategy": "switched"})
    layer = SafetyLayer(default_hexapod(), DT)
    sw = PhaseSwitcher(PhaseSchedule(rule="time", switch_times=(1.0,)))
    chain = SafeCueing(alg, layer, switcher=sw)
    with pytest.raises(ValueError, match=r"^time: got None"):
        chain.step(np.array([0.0, 0.0, G]), np.zeros(3))
    chain.step(np.array([0.0, 0.0, G]), np.zeros(3), 0.0)
