"""Fault modes of the Cueing and Hexapod FMUs (issue 6, item 2) and of their library
composition :class:`cueing.safety.SafeCueing`.

Every failure path asserts the FMI status (fmi2Warning = 1 on the call that enters the
fault: the step is computed in full, every host steps on; the FMU's binary shim returns
it, see ``CueingSlave.report_fault``), the one logged message and
the safe output. The Cueing FMU's fault response is compared with the library composition
to 1e-12 (same float path, see tests/test_safety_fmu.py) and checked against the leg
limits with the public Hexapod methods (tolerances of tests/test_safety.py).
"""

from __future__ import annotations

import numpy as np
import pytest
from test_fmus import Instance
from test_safety import limit_violations

from cueing.algorithms import make_algorithm
from cueing.algorithms.base import PlatformDemand
from cueing.frames import STANDARD_GRAVITY
from cueing.hexapod import default_hexapod
from cueing.safety import (
    MAX_ANGULAR_VELOCITY,
    MAX_SPECIFIC_FORCE,
    FaultCode,
    SafeCueing,
    SafetyLayer,
    check_car_motion,
)
from cueing.vehicle import braking_manoeuvre

DT = 1e-3
DOFS = ("surge", "sway", "heave", "roll", "pitch", "yaw")
POSE = [f"demand.pose.{d}" for d in DOFS]
RATE = [f"demand.velocity.{d}" for d in DOFS]
ACC = [f"demand.acceleration.{d}" for d in DOFS]
G = STANDARD_GRAVITY
WARNING = 1
REST_S = 6.0  # triple pole at 0.5 Hz: 1 mm from 0.3 m after ~3.2 s; 6 s leaves margin

# (input f, input w, expected code, words of the message)
BAD_INPUTS = [
    ([np.nan, 0.0, G], [0.0, 0.0, 0.0], FaultCode.NONFINITE_INPUT, "non-finite input"),
    ([0.0, 0.0, G], [0.0, np.inf, 0.0], FaultCode.NONFINITE_INPUT, "non-finite input"),
    ([-25 * G, 0.0, G], [0.0, 0.0, 0.0], FaultCode.SPECIFIC_FORCE_RANGE, "|specific_force|"),
    ([0.0, 0.0, G], [0.0, 0.0, 12.0], FaultCode.ANGULAR_VELOCITY_RANGE, "|angular_velocity|"),
]
BAD_IDS = ["nan_force", "inf_rate", "25g", "12rad_s"]


def _set_input(inst: Instance, f, w) -> None:
    inst.set_named({f"car.specific_force.{a}": f[i] for i, a in enumerate("xyz")})
    inst.set_named({f"car.angular_velocity.{a}": w[i] for i, a in enumerate("xyz")})


def _fault(inst: Instance) -> tuple[bool, int]:
    active = inst.fmu.getBoolean([inst.vr["fault.active"]])[0]
    code = inst.fmu.getInteger([inst.vr["fault.code"]])[0]
    return bool(active), int(code)


def _library(name: str = "classical") -> SafeCueing:
    alg = make_algorithm(name, DT)
    layer = SafetyLayer(default_hexapod(), DT, initial_pose=alg.initial_pose)
    return SafeCueing(alg, layer)


# ------------------------------------------------------------------ library
def test_check_car_motion_bounds() -> None:
    """The bounds are inclusive: 20 g and 10 rad/s pass, just above fails, 10 g passes."""
    assert pytest.approx(196.133) == MAX_SPECIFIC_FORCE  # 20 g
    assert check_car_motion(np.array([10 * G, 0, G]), np.zeros(3))[0] == FaultCode.NONE
    f = np.array([0.0, 0.0, MAX_SPECIFIC_FORCE])
    assert check_car_motion(f, np.zeros(3))[0] == FaultCode.NONE
    assert check_car_motion(f * (1 + 1e-9), np.zeros(3))[0] == FaultCode.SPECIFIC_FORCE_RANGE
    w = np.array([0.0, 0.0, MAX_ANGULAR_VELOCITY])
    assert check_car_motion(np.array([0, 0, G]), w)[0] == FaultCode.NONE
    code, msg = check_car_motion(np.array([0, 0, G]), w * 1.01)
    assert code == FaultCode.ANGULAR_VELOCITY_RANGE and "10.1 rad/s > 10 rad/s" in msg


@pytest.mark.parametrize(("f", "w", "code", "words"), BAD_INPUTS, ids=BAD_IDS)
@pytest.mark.parametrize("algorithm", ["classical", "lqg", "mpc"])
def test_library_fault_mode_returns_to_neutral_and_latches(algorithm, f, w, code, words) -> None:
    """Mid-braking bad input: fault latched, the algorithm no longer stepped, a smooth
    return to rest at neutral inside every leg limit, also when valid input returns."""
    motion = braking_manoeuvre(dt=DT)
    sc = _library(algorithm)
    k0 = 2300  # mid-braking: the platform is moving
    out = [sc.step(motion.specific_force[k], motion.angular_velocity[k]) for k in range(k0)]
    assert sc.fault == FaultCode.NONE and np.abs(out[-1].velocity).max() > 1e-3
    alg_state = sc.algorithm.step  # the algorithm must not be stepped any more
    calls = []
    sc.algorithm.step = lambda *a: calls.append(a) or alg_state(*a)  # type: ignore[method-assign]
    out.append(sc.step(np.array(f), np.array(w)))
    assert sc.fault == code and sc.fault_entered and sc.fault_step == k0
    assert words in sc.fault_message and "latched" in sc.fault_message
    n_rest = round(REST_S / DT)
    for _ in range(n_rest):  # valid input again: stays in fault mode
        out.append(sc.step(motion.specific_force[-1], motion.angular_velocity[-1]))
        assert not sc.fault_entered
    assert calls == [] and sc.fault == code and sc.n_fault_steps == n_rest + 1
    assert limit_violations(out, sc.layer) == 0
    np.testing.assert_allclose(out[-1].pose, 0.0, atol=1e-6)
    np.testing.assert_allclose(out[-1].velocity, 0.0, atol=1e-6)
    # smooth: the acceleration is continuous across the fault (jerk of the return bounded)
    jerk = np.abs(np.diff([d.acceleration for d in out[k0 - 1 :]], axis=0)).max() / DT
    assert jerk < 100.0, jerk
    sc.reset()
    assert sc.fault == FaultCode.NONE and sc.n_steps == 0


def test_library_nonfinite_algorithm_demand_enters_fault_mode() -> None:
    sc = _library()
    for _ in range(10):
        sc.step(np.array([0.0, 0.0, G]), np.zeros(3))
    sc.algorithm.step = lambda f, w: PlatformDemand(pose=np.full(6, np.nan))  # type: ignore[method-assign]
    d = sc.step(np.array([0.0, 0.0, G]), np.zeros(3))
    assert sc.fault == FaultCode.NONFINITE_DEMAND and "demand not finite" in sc.fault_message
    assert np.isfinite(d.pose).all() and not sc.layer.fault


# ------------------------------------------------------------------ Cueing FMU
@pytest.mark.parametrize(("f", "w", "code", "words"), BAD_INPUTS, ids=BAD_IDS)
def test_cueing_fmu_fault_mode(instance, f, w, code, words) -> None:
    """fmi2Warning once, one message, fault outputs, and the library's return to neutral."""
    motion = braking_manoeuvre(dt=DT)
    k0, n_after = 2300, 300
    inst = instance("Cueing")
    _set_input(inst, motion.specific_force[0], motion.angular_velocity[0])
    inst.init()
    lib = _library()
    lib.step(motion.specific_force[0], motion.angular_velocity[0])
    got, want = [], []
    for k in range(1, k0 + n_after):
        if k == k0:
            fk, wk = np.array(f), np.array(w)
        else:
            j = min(k, len(motion.time) - 1)
            fk, wk = motion.specific_force[j], motion.angular_velocity[j]
        _set_input(inst, fk, wk)
        assert inst.step((k - 1) * DT, DT) == (WARNING if k == k0 else 0)
        want.append(lib.step(fk, wk))
        if k >= k0 - 1:
            got.append(inst.get(*POSE, *RATE, *ACC))
        assert _fault(inst) == ((k >= k0), int(code) if k >= k0 else 0)
    msgs = [m for s, m in inst.messages if s >= 1]
    assert len(msgs) == 1, inst.messages
    assert words in msgs[0] and f"fault {int(code)} ({code.name})" in msgs[0]
    assert "t=2.3" in msgs[0] and "latched" in msgs[0]
    ref = np.array([np.concatenate((d.pose, d.velocity, d.acceleration)) for d in want[k0 - 2 :]])
    np.testing.assert_allclose(np.array(got), ref, atol=1e-12)
    assert limit_violations(want, lib.layer) == 0


def test_cueing_fmu_fault_at_initialisation_is_a_warning_of_initialisation(instance) -> None:
    inst = instance("Cueing")
    _set_input(inst, [0.0, 0.0, np.nan], [0.0, 0.0, 0.0])
    inst.fmu.enterInitializationMode()
    # initialisation is computed in full, in fault mode: fmi2Warning with its message
    assert inst.fmu.fmi2ExitInitializationMode(inst.fmu.component) == WARNING
    assert _fault(inst) == (True, 1)
    _set_input(inst, [0.0, 0.0, G], [0.0, 0.0, 0.0])
    assert inst.step(0.0, DT) == 0
    assert inst.step(DT, DT) == 0
    assert len([m for s, m in inst.messages if s >= 1]) == 1
    np.testing.assert_allclose(inst.get(*POSE), 0.0, atol=1e-12)


def test_cueing_fmu_reset_leaves_the_fault_mode(instance) -> None:
    """fmi2Reset re-creates the slave (pythonfmu): the fault is cleared."""
    inst = instance("Cueing")
    inst.init()
    _set_input(inst, [np.inf, 0.0, G], [0.0, 0.0, 0.0])
    assert inst.step(0.0, DT) == WARNING
    assert _fault(inst) == (True, 1)
    inst.fmu.reset()
    inst.fmu.setupExperiment(startTime=0.0)
    inst.init()
    assert _fault(inst) == (False, 0)
    inst.fmu.doStep(0.0, DT)
    assert _fault(inst) == (False, 0)


def test_cueing_fmu_ten_g_spike_is_cued_not_a_fault(instance) -> None:
    inst = instance("Cueing")
    inst.init()
    for k in range(50):
        f = [10 * G, 0.0, G] if 10 <= k < 30 else [0.0, 0.0, G]
        _set_input(inst, f, [0.0, 0.0, 3.0])
        inst.fmu.doStep(k * DT, DT)
    assert _fault(inst) == (False, 0)
    assert inst.messages == []


# ------------------------------------------------------------------ Hexapod FMU
def _hexapod_outputs(inst: Instance) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    legs = [f"leg_{{}}_demand[{i}]" for i in range(1, 7)]
    return tuple(
        inst.get(*[n.format(k) for n in legs]) for k in ("length", "velocity", "acceleration")
    )  # type: ignore[return-value]


def test_hexapod_fmu_nonfinite_demand_holds_the_legs(instance) -> None:
    hx = default_hexapod()
    inst = instance("Hexapod")
    pose = np.array([0.05, 0.0, 0.02, 0.0, 0.03, 0.0])
    inst.set_named(dict(zip(POSE, pose, strict=True)))
    inst.set_named(dict(zip(RATE, [0.1] * 6, strict=True)))
    inst.init()
    held = hx.leg_lengths(pose)
    inst.set_named({"demand.pose.roll": np.nan})
    assert inst.step(0.0, DT) == WARNING
    length, rate, acc = _hexapod_outputs(inst)
    np.testing.assert_array_equal(length, held)
    assert not rate.any() and not acc.any()
    assert inst.fmu.getInteger([inst.vr["leg_demand_fault_code"]])[0] == 1
    assert (
        inst.fmu.getBoolean([inst.vr["leg_demand_fault"], inst.vr["limit_violation"]]) == [True] * 2
    )
    for k in range(1, 5):  # still non-finite: fmi2OK, no new message, counted
        inst.fmu.doStep(k * DT, DT)
    assert inst.fmu.getInteger([inst.vr["leg_demand_fault_count"]])[0] == 5
    msgs = [m for s, m in inst.messages if s >= 1]
    assert len(msgs) == 1 and "non-finite pose demand" in msgs[0] and "held" in msgs[0]
    inst.set_named({"demand.pose.roll": 0.0})  # valid again: passes through (stateless)
    inst.fmu.doStep(5 * DT, DT)
    np.testing.assert_allclose(_hexapod_outputs(inst)[0], held, atol=1e-15)
    assert inst.fmu.getInteger([inst.vr["leg_demand_fault_code"]])[0] == 0


def test_hexapod_fmu_unreachable_pose_is_clamped_to_the_stroke(instance) -> None:
    hx = default_hexapod()
    lim = hx.limits
    inst = instance("Hexapod")
    inst.init()
    pose = np.array([0.35, 0.0, 0.0, 0.0, 0.0, 0.0])  # beyond the front: 4 legs outside
    inst.set_named(dict(zip(POSE, pose, strict=True)))
    inst.set_named(dict(zip(RATE, [0.2, 0, 0, 0, 0, 0], strict=True)))
    assert inst.step(0.0, DT) == WARNING
    raw = hx.leg_lengths(pose)
    outside = (raw < lim.min_length) | (raw > lim.max_length)
    assert outside.any() and not outside.all()
    length, rate, acc = _hexapod_outputs(inst)
    np.testing.assert_array_equal(length, np.clip(raw, lim.min_length, lim.max_length))
    assert not rate[outside].any() and not acc[outside].any()
    np.testing.assert_allclose(
        rate[~outside], hx.leg_velocities(pose, np.array([0.2, 0, 0, 0, 0, 0]))[~outside]
    )
    assert inst.fmu.getInteger([inst.vr["leg_demand_fault_code"]])[0] == 2
    util = inst.get(*[f"leg_stroke_utilisation[{i}]" for i in range(1, 7)])
    assert util.max() > 1.0  # the utilisation reports the demand as received
    msgs = [m for s, m in inst.messages if s >= 1]
    assert len(msgs) == 1 and "outside the stroke" in msgs[0] and "clamped" in msgs[0]


def test_fault_burst_runs_to_the_stop_time_in_fmpy_simulate_fmu(fmus) -> None:
    """``fmpy.simulate_fmu`` alone (as a vendor tool drives an FMU, not our master): a 50 ms
    NaN burst in ``car.specific_force.x`` after 1 s of a 3 m/s² surge cue. The fault's
    doStep returns fmi2Warning with its one message; fmpy steps on to the stop time (a
    Discard ended it at t = 1.001 s) and the demand is back at neutral."""
    import fmpy

    t = np.round(np.arange(0, 7501) * DT, 12)
    signal = np.zeros(t.size, dtype=[("time", "f8"), ("car.specific_force.x", "f8")])
    signal["time"] = t
    signal["car.specific_force.x"] = np.where((t >= 1.0) & (t < 1.05), np.nan, 3.0)
    log: list[tuple[int, str, str]] = []

    def logger(env, instance, status, category, message) -> None:
        log.append((int(status), category.decode(), message.decode()))

    res = fmpy.simulate_fmu(
        str(fmus["Cueing"]),
        stop_time=7.5,
        step_size=DT,
        output_interval=DT,
        input=signal,
        output=[*POSE, "fault.code"],
        logger=logger,
    )
    assert res["time"][-1] == pytest.approx(7.5)
    k_fault = int(np.searchsorted(res["time"], 1.0))
    assert np.abs([res[p][k_fault] for p in POSE]).max() > 1e-3  # away from neutral then
    assert res["fault.code"][-1] == 1
    np.testing.assert_allclose([res[p][-1] for p in POSE], 0.0, atol=1e-6)
    faults = [entry for entry in log if entry[0] >= 1]
    assert len(faults) == 1 and faults[0][:2] == (WARNING, "logFaultWarning"), log
    assert "non-finite input" in faults[0][2]
