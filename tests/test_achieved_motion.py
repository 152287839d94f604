"""The demand keeps a servo-tracking margin inside the stroke (issue 15, item 4).

Library chain of the FMUs (Cueing FMU = SafeCueing(algorithm, SafetyLayer), Hexapod FMU =
leg kinematics, Platform FMU = MotionSystem): the braking manoeuvre (braking from 0.1 s)
with the classical washout at full surge gain drives the demand to the end of the stroke.
Without a margin the servo's tracking error carries legs into their end stops (measured:
2 end-stop hits, achieved leg acceleration 1.91x the limit at t = 2.985 s); with the
default ``stroke_margin`` (the Cueing FMU's and SafetyLayer's: servo_tracking_margin of
the servo, 7.4 mm) none, and the achieved leg acceleration stays within 1.05x the limit
(the servo clips at 1.00x). The leg demands are computed for the whole run at once
(the demand does not depend on the platform): equal to the per-sample Hexapod FMU's to
rounding, far from what the assertions resolve. Laps: benchmarks/achieved_motion_laps.py."""

from __future__ import annotations

import numpy as np
import pytest

from cueing.algorithms import make_algorithm
from cueing.hexapod import default_hexapod
from cueing.platform import MotionSystem, ServoParameters, servo_tracking_margin
from cueing.safety import SafeCueing, SafetyLayer
from cueing.vehicle import BrakingManoeuvre, braking_manoeuvre

DT = 1e-3
T_END = 3.05  # [s] the end-stop hits of the unmargined run are at 2.985 s
MANOEUVRE = BrakingManoeuvre(cruise_time=0.1)


def _chain(margin: float | None) -> tuple[int, float]:
    hx = default_hexapod()
    alg = make_algorithm("classical", DT, {"surge_gain": 1.0})
    layer = SafetyLayer(hx, DT, initial_pose=alg.initial_pose, stroke_margin=margin)
    chain = SafeCueing(alg, layer)
    m = braking_manoeuvre(MANOEUVRE, dt=DT)
    n = round(T_END / DT)
    demand = np.empty((3, n, 6))
    for k in range(n):
        d = chain.step(m.specific_force[k], m.angular_velocity[k])
        demand[:, k] = d.pose, d.velocity, d.acceleration
    legs = (
        hx.leg_lengths(demand[0]),
        hx.leg_velocities(demand[0], demand[1]),
        hx.leg_accelerations(*demand),
    )
    platform = MotionSystem(hx, DT)
    peak = 0.0
    for k in range(n):
        platform.step(legs[0][k], legs[1][k], legs[2][k])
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
    hits, ratio = _chain(None)  # the default margin
    assert hits == 0 and ratio <= 1.05, (hits, ratio)


def test_library_default_margin_is_the_servo_margin() -> None:
    """SafetyLayer's default stroke margin = the Cueing FMU's (the FMU-equals-library
    tests compare both defaults): servo_tracking_margin of the given servo (default the
    Platform FMU's) and the hexapod's max_velocity."""
    hx = default_hexapod()
    v_max = hx.limits.max_velocity
    layer = SafetyLayer(hx, DT)
    assert layer.stroke_margin == servo_tracking_margin(ServoParameters(), v_max)
    slow = ServoParameters(bandwidth=4.0, damping=0.7)
    assert SafetyLayer(hx, DT, servo=slow).stroke_margin == pytest.approx(
        2 * 0.7 * v_max / (2 * np.pi * 4.0), rel=1e-12
    )
    assert SafetyLayer(hx, DT, stroke_margin=0.0, servo=slow).stroke_margin == 0.0
    with pytest.raises(ValueError, match="not below a quarter of the stroke"):
        SafetyLayer(hx, DT, servo=ServoParameters(bandwidth=0.1))


def test_check_fails_on_an_end_stop_hit(fmu_dir, tmp_path, capsys) -> None:
    """Through the FMU chain and ``cueing run --check``: the same braking with
    ``safety.stroke_margin = 0`` keeps the demand inside every limit (no demand violation)
    while the Platform FMU's legs hit their end stops: exit 1, the hits in metrics.json
    and in the summary; with the default margin the same run passes."""
    import json

    from cueing.cli import main

    def run(name: str, margin: str) -> tuple[int, dict, str]:
        scenario = tmp_path / f"{name}.toml"
        scenario.write_text(
            f"[scenario]\nname='{name}'\nstop_time={T_END}\n"
            "[vehicle]\nsource='braking'\nbraking.cruise_time=0.1\n"
            f"[cueing]\nalgorithm='classical'\nclassical.surge_gain=1.0\n{margin}"
        )
        out = tmp_path / name
        code = main(["run", str(scenario), "--out", str(out), "--check",
                     "--fmu-dir", str(fmu_dir), "--quiet"])  # fmt: skip
        text = capsys.readouterr().out
        return code, json.loads((out / "metrics.json").read_text()), text

    code, metrics, text = run("no-margin", "safety.stroke_margin=0.0\n")
    assert metrics["n_limit_violations"] == 0  # the demand is inside the limits
    assert metrics["end_stop_hits"] > 0, metrics["end_stop_hits"]
    assert code == 1, text
    assert f"end-stop hits {metrics['end_stop_hits']}" in text
    code, metrics, text = run("default-margin", "")
    assert (code, metrics["end_stop_hits"], metrics["n_achieved_limit_violations"]) == (0, 0, 0)
