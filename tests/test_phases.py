"""Phase switching (cueing.phases) and its use by the MPC (horizon switching) and the Cueing
FMU (``phase.*`` parameters, ``phase`` output)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_fmus import Instance

from cueing.algorithms import Phase, make_algorithm
from cueing.algorithms.mpc import MPCCueing, MPCParameters, prepositioned_pose
from cueing.hexapod import default_hexapod
from cueing.phases import PhaseSchedule, PhaseSwitcher, parse_points, run_phased
from cueing.safety import SafeCueing, SafetyLayer
from cueing.vehicle import braking_manoeuvre

DT = 1e-3
G = 9.80665
DOFS = ("surge", "sway", "heave", "roll", "pitch", "yaw")
DEMANDS = [f"demand.{k}.{d}" for k in ("pose", "velocity", "acceleration") for d in DOFS]


@pytest.fixture(scope="module")
def hexapod():
    return default_hexapod()


@pytest.fixture(scope="module")
def braking():
    return braking_manoeuvre(dt=DT)


class _Recorder(MPCCueing):
    """An MPC that records the horizons it plans with at every sample."""

    def step(self, f, w):  # type: ignore[override]
        self.horizons.append((self.n_prediction, self.n_control))
        return super().step(f, w)


def test_time_rule_alternates_at_the_given_times(hexapod, braking) -> None:
    alg = make_algorithm("mpc", DT, {}, initial_pose=prepositioned_pose(hexapod))
    sw = PhaseSwitcher(PhaseSchedule(rule="time", switch_times=(1.5, 4.0)))
    t = braking.time[:5000]
    *_, phase = run_phased(
        alg, sw, t, braking.specific_force[:5000], braking.angular_velocity[:5000]
    )
    # decided at the sample at the switch time, effective from the next sample
    k1, k2 = np.searchsorted(t, 1.5), np.searchsorted(t, 4.0)
    assert np.all(phase[: k1 + 1] == Phase.ONSET)
    assert np.all(phase[k1 + 1 : k2 + 1] == Phase.MISCUE)
    assert np.all(phase[k2 + 1 :] == Phase.ONSET)
    assert [p for _, p in sw.switches] == [Phase.MISCUE, Phase.ONSET]


def test_distance_rule_restarts_every_lap() -> None:
    sw = PhaseSwitcher(PhaseSchedule(rule="distance", switch_distances=(100.0, 300.0)))
    d = np.concatenate([np.arange(0.0, 500.0, 10.0)] * 2)  # two laps of 500 m
    demand = make_algorithm("classical", DT).step(np.array([0, 0, G]), np.zeros(3))
    phases = [sw.update(0.01 * k, np.array([0, 0, G]), demand, float(x)) for k, x in enumerate(d)]
    phases = np.array(phases)
    lap = d.size // 2
    for start in (0, lap):
        x = d[start : start + lap]
        p = phases[start : start + lap]
        assert np.all(p[(x >= 100.0) & (x < 300.0)] == Phase.MISCUE)
        assert np.all(p[(x < 100.0) | (x >= 300.0)] == Phase.ONSET)
    assert len(sw.switches) == 4


#: The MPC runs here are the braking comparison's (cueing.compare: the paper's surge
#: problem, Hp = Hu = 10, no move blocking).


def test_velocity_rule_switches_at_the_velocity_limit(hexapod, braking) -> None:
    """Onset -> miscue at the first sample at which a leg reaches 95 % of its velocity limit
    while the car brakes; back to onset only once the platform is at rest and the braking
    is over (not while the braking merely fades)."""
    p = MPCParameters(
        n_prediction=10, n_control=10, n_move_block=1, n_prediction_miscue=25, n_control_miscue=25
    )
    alg = _Recorder(DT, p, initial_pose=prepositioned_pose(hexapod), hexapod=hexapod)
    alg.horizons = []
    sw = PhaseSwitcher(PhaseSchedule(rule="velocity"), hexapod)
    pose, vel, _acc, phase = run_phased(
        alg, sw, braking.time, braking.specific_force, braking.angular_velocity
    )
    use = np.max(np.abs(hexapod.leg_velocities(pose, vel)), axis=1) / hexapod.limits.max_velocity
    k_sw = int(np.argmax(use >= 0.95))
    assert phase[k_sw] == Phase.ONSET and phase[k_sw + 1] == Phase.MISCUE
    assert 1.1 < braking.time[k_sw] < 1.4  # measured 1.234 s
    (_t1, p1), (t2, p2) = sw.switches  # one miscue phase in the manoeuvre
    assert p1 == Phase.MISCUE and p2 == Phase.ONSET
    k2 = int(np.searchsorted(braking.time, t2))
    assert abs(braking.specific_force[k2, 0]) < 1.0 and use[k2] <= 0.02
    # the MPC planned with the miscue horizons exactly in the miscue phase
    hor = np.array(alg.horizons)
    assert np.all(hor[phase == Phase.MISCUE] == (25, 25))
    assert np.all(hor[phase == Phase.ONSET] == (10, 10))
    alg.reset()
    assert alg.phase == Phase.ONSET and (alg.n_prediction, alg.n_control) == (10, 10)


def test_schedule_validation() -> None:
    with pytest.raises(ValueError, match="rule: got 'soon'"):
        PhaseSchedule(rule="soon")
    with pytest.raises(ValueError, match="switch_times: got none"):
        PhaseSchedule(rule="time")
    with pytest.raises(ValueError, match="switch_distances: got"):
        PhaseSchedule(rule="distance", switch_distances=(5.0, 5.0))
    with pytest.raises(ValueError, match=r"velocity_fraction: got 0\.0"):
        PhaseSchedule(velocity_fraction=0.0)
    with pytest.raises(ValueError, match=r"rest_fraction: got 0\.99"):
        PhaseSchedule(rest_fraction=0.99)
    with pytest.raises(ValueError, match="hexapod: got None"):
        PhaseSwitcher(PhaseSchedule(rule="velocity"))
    assert parse_points(" 1.5, 4;7 ", "switch_times") == (1.5, 4.0, 7.0)
    assert parse_points("", "switch_times") == ()
    with pytest.raises(ValueError, match=r"^switch_times: got 'a, 2'"):
        parse_points("a, 2", "switch_times")
    with pytest.raises(ValueError, match="phase: got MISCUE"):
        make_algorithm("classical", DT).set_phase(Phase.MISCUE)


@pytest.mark.parametrize("miscue_cost", ["perception", "acceleration"])
def test_cueing_fmu_phase_output_is_the_library_composition(
    fmus: dict[str, Path], braking, miscue_cost: str
) -> None:
    """The FMU with mpc + phase.rule = velocity gives the library's run_phased composition
    (algorithm -> safety layer -> switcher) to round-off, and outputs the phase; with
    either miscue cost."""
    n = 2500
    f, w, t = braking.specific_force[: n + 1], braking.angular_velocity[: n + 1], braking.time
    hx = default_hexapod()
    pose0 = prepositioned_pose(hx)
    inst = Instance(fmus["Cueing"], "phased")
    try:
        inst.set_named(
            {
                "algorithm": "mpc",
                "mpc.n_prediction": 10,
                "mpc.n_control": 10,
                "mpc.n_move_block": 1,
                "mpc.n_prediction_miscue": 25,
                "mpc.n_control_miscue": 25,
                "mpc.miscue_cost": miscue_cost,
                "phase.rule": "velocity",
                "initial_pose.surge": float(pose0[0]),
            }
        )
        inst.set_named({f"car.specific_force.{a}": f[0, i] for i, a in enumerate("xyz")})
        inst.init()
        got, phase = [], []
        for k in range(n + 1):
            if k > 0:
                inst.set_named({f"car.specific_force.{a}": f[k, i] for i, a in enumerate("xyz")})
                inst.fmu.doStep((k - 1) * DT, DT)
            got.append(inst.get(*DEMANDS))
            phase.append(inst.fmu.getInteger([inst.vr["phase"]])[0])
        n_switch = inst.fmu.getInteger([inst.vr["phase.switch_count"]])[0]
    finally:
        inst.free()
    p = MPCParameters(
        n_prediction=10, n_control=10, n_move_block=1, n_prediction_miscue=25, n_control_miscue=25,
        miscue_cost=miscue_cost,
    )  # fmt: skip
    layer = SafetyLayer(hx, DT, initial_pose=pose0)
    # the FMU's MPC plans inside the layer's stroke envelope (its stroke_margin)
    alg = MPCCueing(DT, p, initial_pose=pose0, hexapod=hx.with_stroke_margin(layer.stroke_margin))
    sw = PhaseSwitcher(PhaseSchedule(rule="velocity"), hx)
    q, qd, qdd, want_phase = SafeCueing(alg, layer, switcher=sw).simulate(t[: n + 1], f, w)
    np.testing.assert_allclose(np.array(got), np.hstack([q, qd, qdd]), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(np.array(phase), want_phase)
    assert n_switch == len(sw.switches) == 1 and np.any(want_phase == Phase.MISCUE)


def test_acceleration_miscue_cost_is_the_switched_noc_second_phase(hexapod) -> None:
    """``miscue_cost = "acceleration"``: in the miscue phase the QP is eq. (17) after the
    switch, sum u_j^2 + (u_j - u_{j-1})^2 (built here independently: Hessian I + D'D, linear
    term -u_{-1} on the first input, no reference or state term), with the same constraint
    rows; the onset phase keeps the perception cost."""
    p = MPCParameters(
        n_prediction=10, n_control=10, n_move_block=1, n_prediction_miscue=25, n_control_miscue=20,
        miscue_cost="acceleration",
    )  # fmt: skip
    alg = MPCCueing(DT, p, initial_pose=prepositioned_pose(hexapod), hexapod=hexapod)
    f = np.array([-30.0, 0.0, G])
    for _ in range(200):  # brake for 0.2 s: non-zero state, reference and last input
        alg.step(f, np.zeros(3))
    onset = alg.solve_qp()
    alg.set_phase(Phase.MISCUE)
    alg.step(f, np.zeros(3))
    res = alg.solve_qp()
    hu = 20
    d = np.eye(hu) - np.eye(hu, k=-1)
    np.testing.assert_allclose(res["P"], np.eye(hu) + d.T @ d, rtol=0, atol=1e-12)
    q = np.zeros(hu)
    q[0] = -alg._u[0]
    np.testing.assert_allclose(res["g"], q, rtol=0, atol=1e-12)
    assert alg._u[0] != 0.0 and res["accepted"]
    # the constraint rows of the 25/20 problem: per leg, stroke at samples 1..20 and 25,
    # velocity at 1..25, acceleration of each input at both ends of its sample
    assert res["A"].shape == (6 * (21 + 25 + 2 * hu), hu)
    # before and after, the onset phase's QP is the perception cost: another Hessian, and
    # a state/reference term on every input (not only the first)
    d10 = np.eye(10) - np.eye(10, k=-1)
    alg.set_phase(Phase.ONSET)
    alg.step(f, np.zeros(3))
    back = alg.solve_qp()
    for r in (onset, back):
        assert r["P"].shape == (10, 10) and np.abs(r["P"] - np.eye(10) - d10.T @ d10).max() > 0.1
        assert np.abs(r["g"][1:]).min() > 1e-3


def test_acceleration_miscue_cost_slows_the_platform_over_the_stroke(hexapod, braking) -> None:
    """Default braking from the front, onset 0.4 s horizons, switched at the velocity limit
    to 1.0 s horizons. The paper's miscue (cost unchanged, horizons only) stops the platform
    early: 0.54 of the rear stroke used during the braking, peak slowing demand 1.17 m/s^2
    (measured). With the acceleration cost it uses 0.96 of it and the peak is 0.23 m/s^2;
    it cannot be below the kinematic bound v^2/(2d) at the switch (0.097 m/s^2: the
    smallest constant deceleration that stops in the stroke left), and it is within 3x of
    it. The onset (first 0.5 s of braking) changes by < 3 % in RMS perceived error."""
    rear = hexapod.single_axis_envelope()[0, 0]
    pose0 = prepositioned_pose(hexapod)
    t, f, w = braking.time, braking.specific_force, braking.angular_velocity
    braking_end = int(np.flatnonzero(np.abs(f[:, 0]) > 1.0)[-1])
    onset = int(np.flatnonzero(np.abs(f[:, 0]) > 0.1)[0])
    out = {}
    for cost in ("perception", "acceleration"):
        p = MPCParameters(
            n_prediction=10, n_control=10, n_move_block=1, n_prediction_miscue=25,
            n_control_miscue=25, miscue_cost=cost,
        )  # fmt: skip
        alg = MPCCueing(DT, p, initial_pose=pose0, hexapod=hexapod)
        sw = PhaseSwitcher(PhaseSchedule(rule="velocity"), hexapod)
        pose, vel, acc, phase = run_phased(alg, sw, t, f, w)
        x, v, a = pose[:braking_end, 0], vel[:braking_end, 0], acc[:braking_end, 0]
        k = int(np.argmax(phase == Phase.MISCUE))
        e = alg.perceived_error(f, acc)[onset : onset + 500]
        out[cost] = {
            "used": (x[0] - x.min()) / (x[0] - rear),
            "peak": float(np.max(np.abs(a[a * v < 0.0]))),
            "bound": vel[k, 0] ** 2 / (2.0 * (pose[k, 0] - rear)),
            "onset_rms": float(np.sqrt(np.mean(e**2))),
            "violations": hexapod.violations(
                hexapod.leg_lengths(pose),
                hexapod.leg_velocities(pose, vel),
                hexapod.leg_accelerations(pose, vel, acc),
            ),
        }
    base, accel = out["perception"], out["acceleration"]
    assert base["used"] < 0.6 and base["peak"] > 1.0
    assert accel["used"] > 0.93
    assert accel["bound"] <= accel["peak"] < 3.0 * accel["bound"]
    assert accel["peak"] < 0.25 * base["peak"]
    assert accel["onset_rms"] < 1.03 * base["onset_rms"]
    assert base["violations"] == [] and accel["violations"] == []


def test_cueing_fmu_equals_the_library_through_a_fault(fmus: dict[str, Path], braking) -> None:
    """One composition in the library and the FMU (cueing.safety.SafeCueing with the
    switcher): a NaN car input after the switch to the miscue phase enters the fault mode
    in both, the phase freezes, and the return to neutral is the same to 1e-12."""
    n, k_nan = 2500, 1500
    f = braking.specific_force[: n + 1].copy()
    w, t = braking.angular_velocity[: n + 1], braking.time
    f[k_nan] = np.nan
    hx = default_hexapod()
    pose0 = prepositioned_pose(hx)
    settings = {
        "algorithm": "mpc", "mpc.n_prediction": 10, "mpc.n_control": 10, "mpc.n_move_block": 1,
        "mpc.n_prediction_miscue": 25, "mpc.n_control_miscue": 25,
        "mpc.miscue_cost": "acceleration", "phase.rule": "velocity",
        "initial_pose.surge": float(pose0[0]),
    }  # fmt: skip
    inst = Instance(fmus["Cueing"], "fault")
    statuses = []
    try:
        inst.set_named(settings)
        inst.set_named({f"car.specific_force.{a}": f[0, i] for i, a in enumerate("xyz")})
        inst.init()
        got, phase = [], []
        for k in range(n + 1):
            if k > 0:
                inst.set_named({f"car.specific_force.{a}": f[k, i] for i, a in enumerate("xyz")})
                status = inst.step((k - 1) * DT, DT)
                if status:
                    statuses.append((k, status))
            got.append(inst.get(*DEMANDS))
            phase.append(inst.fmu.getInteger([inst.vr["phase"]])[0])
        fault_code = inst.fmu.getInteger([inst.vr["fault.code"]])[0]
    finally:
        inst.free()
    p = MPCParameters(
        n_prediction=10, n_control=10, n_move_block=1, n_prediction_miscue=25, n_control_miscue=25,
        miscue_cost="acceleration",
    )  # fmt: skip
    layer = SafetyLayer(hx, DT, initial_pose=pose0)
    # the FMU's MPC plans inside the layer's stroke envelope (its stroke_margin)
    alg = MPCCueing(DT, p, initial_pose=pose0, hexapod=hx.with_stroke_margin(layer.stroke_margin))
    sw = PhaseSwitcher(PhaseSchedule(rule="velocity"), hx)
    q, qd, qdd, want_phase = SafeCueing(alg, layer, switcher=sw).simulate(t[: n + 1], f, w)
    assert statuses == [(k_nan, 1)] and fault_code == 1  # one Warning, non-finite input
    np.testing.assert_allclose(np.array(got), np.hstack([q, qd, qdd]), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(np.array(phase), want_phase)
    assert want_phase[k_nan - 1] == Phase.MISCUE and np.all(want_phase[k_nan:] == Phase.MISCUE)
    assert np.abs(qd[-1]).max() < np.abs(qd[k_nan]).max() + 1e-9  # returning, not cueing
