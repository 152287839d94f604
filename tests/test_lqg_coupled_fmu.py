"""The coupled six-freedom LQG inside the Cueing FMU (parameters ``lqg.pitch_tilt``,
``lqg.roll_tilt``, the rotational weights and the tilt limiter) equals the library followed
by the safety layer, in all six freedoms, on a cornering segment of the built-in lap."""

from __future__ import annotations

import numpy as np

from cueing.algorithms.lqg import LAP_TUNING, LQGCueing, LQGParameters
from cueing.hexapod import default_hexapod
from cueing.lap import lap_motion
from cueing.safety import SafetyLayer

DOF = ("surge", "sway", "heave", "roll", "pitch", "yaw")


def test_fmu_six_freedom_lqg_equals_library(instance) -> None:
    dt = 0.001
    m = lap_motion(dt=dt)
    k0, n = round(34.0 / dt), 1500  # the entry of a 3.8 g left-hand corner
    f, w = m.specific_force[k0 : k0 + n], m.angular_velocity[k0 : k0 + n]
    inst = instance("Cueing", "lqg6")
    params: dict[str, object] = {"algorithm": "lqg"}
    params.update({f"lqg.{k}": v for k, v in LAP_TUNING.items()})
    inst.set_named(params)

    def inputs(k: int) -> None:
        inst.set_named({f"car.specific_force.{a}": f[k, i] for i, a in enumerate("xyz")})
        inst.set_named({f"car.angular_velocity.{a}": w[k, i] for i, a in enumerate("xyz")})

    names = [f"demand.{q}.{d}" for q in ("pose", "velocity", "acceleration") for d in DOF]
    inputs(0)
    inst.init()
    got = [inst.get(*names)]
    for k in range(1, n):
        inputs(k)
        inst.fmu.doStep((k - 1) * dt, dt)
        got.append(inst.get(*names))
    fmu = np.array(got)
    alg = LQGCueing(dt, LQGParameters(**LAP_TUNING))
    layer = SafetyLayer(default_hexapod(), dt, initial_pose=alg.initial_pose)
    out = [layer.step(alg.step(f[k], w[k])) for k in range(n)]
    lib = np.array([np.concatenate([d.pose, d.velocity, d.acceleration]) for d in out])
    np.testing.assert_allclose(fmu, lib, rtol=0, atol=1e-12)
    assert np.max(np.abs(lib[:, 3])) > 1e-3 and np.max(np.abs(lib[:, 4])) > 1e-5  # roll, pitch
    assert np.max(np.abs(lib[:, 1])) > 1e-3 and np.max(np.abs(lib[:, 5])) > 1e-3  # sway, yaw


def test_fmu_switched_lqg_with_tilt_and_track_schedule_equals_library(instance) -> None:
    """LAP_TUNING + ``strategy = "switched"`` with the track's phase schedule
    (``phase.rule = "distance"``) on a braking zone out of a corner (t = 39-43 s): the FMU's
    demand and phase equal the library composition (algorithm -> safety layer -> switcher,
    :class:`cueing.safety.SafeCueing`) to 1e-12; one miscue phase; no leg limit exceeded."""
    from cueing.lap import braking_switch_distances, default_track
    from cueing.phases import PhaseSchedule, PhaseSwitcher
    from cueing.safety import SafeCueing

    dt = 0.001
    track = default_track()
    m = lap_motion(track, dt=dt)
    schedule = braking_switch_distances(m, track.length)
    k0, n = round(39.0 / dt), 4000
    f, w = m.specific_force[k0 : k0 + n], m.angular_velocity[k0 : k0 + n]
    dist, t = m.lap_distance[k0 : k0 + n], m.time[:n]
    inst = instance("Cueing", "lqg6sw")
    params: dict[str, object] = {"algorithm": "lqg", "lqg.strategy": "switched"}
    params.update({f"lqg.{k}": v for k, v in LAP_TUNING.items()})
    params.update({"phase.rule": "distance", "safety.stroke_margin": 0.0})
    params["phase.switch_distances"] = ", ".join(repr(d) for d in schedule)
    inst.set_named(params)

    def inputs(k: int) -> None:
        inst.set_named({f"car.specific_force.{a}": f[k, i] for i, a in enumerate("xyz")})
        inst.set_named({f"car.angular_velocity.{a}": w[k, i] for i, a in enumerate("xyz")})
        inst.set_named({"car.lap_distance": dist[k]})

    names = [f"demand.{q}.{d}" for q in ("pose", "velocity", "acceleration") for d in DOF]
    inputs(0)
    inst.init()
    got, phase = [inst.get(*names)], [inst.fmu.getInteger([inst.vr["phase"]])[0]]
    for k in range(1, n):
        inputs(k)
        inst.fmu.doStep((k - 1) * dt, dt)
        got.append(inst.get(*names))
        phase.append(inst.fmu.getInteger([inst.vr["phase"]])[0])
    fmu = np.array(got)
    hx = default_hexapod()
    alg = LQGCueing(dt, LQGParameters(**LAP_TUNING, strategy="switched"))  # type: ignore[arg-type]
    layer = SafetyLayer(hx, dt, initial_pose=alg.initial_pose)
    sw = PhaseSwitcher(PhaseSchedule(rule="distance", switch_distances=schedule), hx)
    q, qd, qdd, want = SafeCueing(alg, layer, switcher=sw).simulate(t, f, w, dist)
    np.testing.assert_allclose(fmu, np.hstack([q, qd, qdd]), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(np.array(phase), want)
    assert int(np.sum(np.diff(want) != 0)) == 2 and np.any(want == 1)
    assert hx.violations(hx.leg_lengths(q), hx.leg_velocities(q, qd),
                         hx.leg_accelerations(q, qd, qdd)) == []  # fmt: skip
    assert np.max(np.abs(qd[:, 3:5])) <= alg.params.tilt_rate_limit + 1e-12
