"""The safety layer inside the Cueing FMU: its demand is the library composition
``SafetyLayer(...).step(make_algorithm(...).step(f, w))``; an aggressive tuning whose raw
demand breaks the leg limits reaches the Hexapod FMU inside them; the layer's state is part
of the FMU state; the ``safety`` section of metrics.json."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_compare import _comparison  # shared, cached comparison (default braking)
from test_fmus import Instance

from cueing.algorithms import make_algorithm
from cueing.cosim import CosimError, CoSimulation
from cueing.hexapod import default_hexapod
from cueing.metrics import check_limits
from cueing.safety import SafetyLayer
from cueing.vehicle import braking_manoeuvre

DT = 1e-3
DOFS = ("surge", "sway", "heave", "roll", "pitch", "yaw")
DEMANDS = [f"demand.{k}.{d}" for k in ("pose", "velocity", "acceleration") for d in DOFS]
AGGRESSIVE = {"surge_gain": 1.0}  # classical washout with the car's full surge force


def _safety(inst: Instance) -> tuple[bool, bool, int, int, int, float]:
    fmu, vr = inst.fmu, inst.vr
    active, fault = fmu.getBoolean([vr["safety.active"], vr["safety.fault"]])
    n_active, n_fault, n_sing = fmu.getInteger(
        [vr["safety.active_count"], vr["safety.fault_count"], vr["safety.singularity_count"]]
    )
    correction = inst.get("safety.max_leg_correction")[0]
    return bool(active), bool(fault), n_active, n_fault, n_sing, correction


def _leg_violations(legs, rates, accs, t):
    lim = default_hexapod().limits
    return check_limits(
        t,
        legs,
        rates,
        accs,
        lim.min_length,
        lim.max_length,
        lim.max_velocity,
        lim.max_acceleration,
    )


@pytest.mark.parametrize(
    ("tuning", "max_velocity", "bandwidth"),
    [
        ({}, None, None),
        (AGGRESSIVE, None, None),
        ({"surge_gain": 0.5}, 0.5, None),
        (AGGRESSIVE, None, 4.0),
    ],
    ids=["default", "aggressive", "fast-platform", "slow-servo"],
)
def test_cueing_fmu_is_the_library_composition(instance, tuning, max_velocity, bandwidth) -> None:
    """Demand and safety outputs (``safety.singularity_count`` too) equal the library's
    algorithm -> layer, over braking, also on the 0.5 m/s platform that breached the
    guarantee before the singular-pose fix (there the pose-space anchor alone keeps it
    away: the singularity counter stays 0 in these 1.6 s). Both use their default stroke
    margin, derived from the configured servo and ``max_velocity`` (a 4 Hz servo: 2.5x the
    default margin)."""
    from cueing.hexapod import hexapod_from_parameters
    from cueing.platform import ServoParameters

    n = 1600
    motion = braking_manoeuvre(dt=DT)
    f, w = motion.specific_force[: n + 1], motion.angular_velocity[: n + 1]
    inst = instance("Cueing")
    inst.set_named({f"classical.{k}": v for k, v in tuning.items()})
    if bandwidth is not None:
        inst.set_named({"servo.bandwidth": bandwidth})
    if max_velocity is not None:
        inst.set_named({"hexapod.max_velocity": max_velocity})
    hx = hexapod_from_parameters({} if max_velocity is None else {"max_velocity": max_velocity})
    inst.set_named({f"car.specific_force.{a}": f[0, i] for i, a in enumerate("xyz")})
    inst.set_named({f"car.angular_velocity.{a}": w[0, i] for i, a in enumerate("xyz")})
    inst.init()
    alg = make_algorithm("classical", DT, tuning)
    servo = None if bandwidth is None else ServoParameters(bandwidth=bandwidth)
    layer = SafetyLayer(hx, DT, initial_pose=alg.initial_pose, servo=servo)
    assert layer.stroke_margin == pytest.approx(
        2 * 0.9 * hx.limits.max_velocity / (2 * np.pi * (bandwidth or 10.0)), rel=1e-12
    )
    got, want, n_active = [], [], 0
    for k in range(n + 1):
        if k > 0:
            inst.set_named({f"car.specific_force.{a}": f[k, i] for i, a in enumerate("xyz")})
            inst.set_named({f"car.angular_velocity.{a}": w[k, i] for i, a in enumerate("xyz")})
            inst.fmu.doStep((k - 1) * DT, DT)
        d = layer.step(alg.step(f[k], w[k]))
        n_active += layer.active
        got.append(inst.get(*DEMANDS))
        want.append(np.concatenate([d.pose, d.velocity, d.acceleration]))
        assert _safety(inst) == (
            layer.active,
            layer.fault,
            layer.n_active_steps,
            layer.n_fault_steps,
            layer.n_singularity_steps,
            layer.max_leg_correction,
        ), k
    np.testing.assert_allclose(np.array(got), np.array(want), rtol=0, atol=1e-12)
    assert layer.n_active_steps == n_active
    assert (n_active > 0) == bool(tuning)  # the default washout is never limited here
    assert layer.n_guarantee_breaches == 0  # from 1.535 s on before the singular-pose fix
    assert layer.n_singularity_steps == 0


def test_aggressive_tuning_reaches_the_hexapod_inside_the_leg_limits(fmus) -> None:
    stop = 2.0
    # the library algorithm alone breaks the leg limits ...
    motion = braking_manoeuvre(dt=DT)
    n = round(stop / DT) + 1
    alg = make_algorithm("classical", DT, AGGRESSIVE)
    raw = [alg.step(motion.specific_force[k], motion.angular_velocity[k]) for k in range(n)]
    q, qd, qdd = (
        np.array([getattr(d, a) for d in raw]) for a in ("pose", "velocity", "acceleration")
    )
    hx = default_hexapod()
    raw_violations = _leg_violations(
        hx.leg_lengths(q),
        hx.leg_velocities(q, qd),
        hx.leg_accelerations(q, qd, qdd),
        motion.time[:n],
    )
    assert {v.limit for v in raw_violations} >= {"stroke_max", "velocity"}

    # ... the chain through the Cueing FMU (with its safety layer) does not
    three = {k: fmus[k] for k in ("Vehicle", "Cueing", "Hexapod")}
    params = {"Cueing": {f"classical.{k}": v for k, v in AGGRESSIVE.items()}}
    r = CoSimulation(three, parameters=params, step_size=DT, stop_time=stop).run()

    def cols(fmt: str) -> np.ndarray:
        return np.column_stack([r[fmt.format(i)] for i in range(1, 7)])

    violations = _leg_violations(
        cols("leg_length_demand[{}]"),
        cols("leg_velocity_demand[{}]"),
        cols("leg_acceleration_demand[{}]"),
        r["time"],
    )
    assert violations == []
    assert r["limit_violation_count"][-1] == 0  # the Hexapod FMU's own check agrees
    active = r["safety.active"].astype(bool)
    assert active.any() and not active[r["time"] < 1.0].any()  # from the braking onset
    # the counter counts every active sample (one sample per communication step here)
    np.testing.assert_array_equal(r["safety.active_count"], np.cumsum(active))
    assert not r["safety.fault"].any() and r["safety.fault_count"][-1] == 0
    assert r["safety.max_leg_correction"][-1] > 1.0  # m/s^2: a real intervention
    assert np.all(np.diff(r["safety.max_leg_correction"]) >= 0.0)


def test_roll_back_with_the_layer_active_replays_bit_identically(instance) -> None:
    inst = instance("Cueing")
    inst.set_named({"classical.surge_gain": 1.0, "car.specific_force.x": -45.0})
    inst.init()
    for k in range(100):
        inst.fmu.doStep(k * DT, DT)
    state = inst.fmu.getFMUstate()

    def replay() -> list:
        out = []
        for k in range(100, 400):
            inst.fmu.doStep(k * DT, DT)
            out.append((*inst.get(*DEMANDS), *_safety(inst)))
        return out

    first = replay()
    n_active = first[-1][len(DEMANDS) + 2]  # _safety: active, fault, n_active, ...
    assert n_active > 0  # the layer has limited after the roll-back point
    inst.fmu.setFMUstate(state)
    assert replay() == first


@pytest.mark.parametrize(
    ("values", "needle"),
    [
        ({"safety.margin": 0.0}, "parameter safety.margin"),
        ({"safety.margin": 0.6}, "parameter safety.margin"),
        ({"hexapod.max_acceleration": float("inf")}, "parameter hexapod.max_acceleration"),
        ({"initial_pose.surge": 0.5}, "parameter initial_pose"),
        ({"safety.singularity_margin": 1.0}, "parameter safety.singularity_margin"),
        (  # inside the stroke, but at the singular pose of the default platform
            {
                "initial_pose.surge": -0.2754,
                "initial_pose.heave": -0.125,
                "initial_pose.pitch": 0.0905,
                "safety.stroke_margin": 0.0,  # inside the whole stroke, not the margin's
            },
            r"parameter initial_pose.surge, initial_pose.heave, initial_pose.pitch: .* near "
            "a singular pose",
        ),
    ],
)
def test_bad_safety_parameter_is_named(fmus, values, needle) -> None:
    with pytest.raises(CosimError, match=needle):
        CoSimulation(
            {"Cueing": fmus["Cueing"]}, parameters={"Cueing": values}, stop_time=0.01
        ).run()


@pytest.mark.parametrize("algorithm", ["classical", "lqg", "mpc", "noc"])
def test_default_braking_has_no_violation_and_reports_the_layer(fmu_dir, algorithm) -> None:
    _cmp, out = _comparison(str(fmu_dir))
    metrics = json.loads((out / algorithm / "metrics.json").read_text())
    assert metrics["n_limit_violations"] == 0
    safety = metrics["safety"]
    assert set(safety) == {
        "active_samples",
        "fault_samples",
        "singularity_samples",
        "max_leg_correction",
        "first_active_time",
    }
    assert 0 <= safety["singularity_samples"] <= safety["active_samples"]
    assert safety["fault_samples"] == 0
    assert (safety["active_samples"] == 0) == (safety["first_active_time"] is None)
    assert (safety["active_samples"] == 0) == (safety["max_leg_correction"] == 0.0)
