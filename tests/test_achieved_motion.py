"""The demand keeps a servo-tracking margin inside the stroke (issue 15, item 4).

Library chain of the FMUs (Cueing FMU = SafeCueing(algorithm, SafetyLayer), Hexapod FMU =
leg kinematics, Platform FMU = MotionSystem): the braking manoeuvre with the classical
washout at full surge gain drives the demand to the end of the stroke. Without a margin
the servo's tracking error carries legs into their end stops (measured: 2 end-stop hits,
achieved leg acceleration 1.91x the limit at t = 3.885 s); with the Cueing FMU's default
``safety.stroke_margin`` (cueing.platform.servo_tracking_margin, 7.4 mm) none, and the
achieved leg acceleration stays within 1.05x the limit (the servo clips at 1.00x)."""

from __future__ import annotations

import numpy as np
import pytest

from cueing.algorithms import make_algorithm
from cueing.hexapod import default_hexapod
from cueing.platform import MotionSystem, ServoParameters, servo_tracking_margin
from cueing.safety import SafeCueing, SafetyLayer
from cueing.vehicle import braking_manoeuvre

DT = 1e-3
T_END = 4.2  # [s] the end-stop hits of the unmargined run are at 3.9 s


def _chain(margin: float) -> tuple[int, float]:
    hx = default_hexapod()
    alg = make_algorithm("classical", DT, {"surge_gain": 1.0})
    layer = SafetyLayer(hx, DT, initial_pose=alg.initial_pose, stroke_margin=margin)
    chain = SafeCueing(alg, layer)
    platform = MotionSystem(hx, DT)
    m = braking_manoeuvre(dt=DT)
    peak = 0.0
    for k in range(round(T_END / DT)):
        d = chain.step(m.specific_force[k], m.angular_velocity[k])
        platform.step(
            hx.leg_lengths(d.pose),
            hx.leg_velocities(d.pose, d.velocity),
            hx.leg_accelerations(d.pose, d.velocity, d.acceleration),
        )
        peak = max(peak, float(np.abs(platform.acceleration).max()))
    return platform.end_stop_hits, peak / hx.limits.max_acceleration


def test_default_margin_follows_from_the_servo_model() -> None:
    v_max = default_hexapod().limits.max_velocity
    assert servo_tracking_margin(ServoParameters(), v_max) == pytest.approx(
        2 * 0.9 * v_max / (2 * np.pi * 10.0), rel=1e-12
    )


def test_stroke_margin_keeps_the_legs_out_of_their_end_stops() -> None:
    hits, ratio = _chain(0.0)
    assert hits > 0 and ratio > 1.5  # the negative control: the case does hit
    margin = servo_tracking_margin(ServoParameters(), default_hexapod().limits.max_velocity)
    hits, ratio = _chain(margin)
    assert hits == 0 and ratio <= 1.05, (hits, ratio)
