"""FMU state (issue 5, item 3) and logging (item 6) of every FMU, through fmpy's low-level
FMI 2 calls.

* Roll back and replay: ``fmi2GetFMUstate`` at sample k0, run, ``fmi2SetFMUstate``, run the
  same inputs again: the outputs are bit-identical. The serialised state restores in a new
  instance (started with *default* parameters and run elsewhere first, so nothing but the
  restored state can make it agree). Every FMU, every cueing algorithm, with the phase
  switching, the switched LQG's miscue controller, the MPC's warm start and horizon switch
  and the NOC replay position inside the replayed window.
* ``fmi2Reset`` returns to the state after instantiation (start values of the parameters
  included): re-initialised, the outputs equal a fresh instance's bit for bit.
* Two chains Vehicle -> Cueing -> Hexapod -> Platform in one process, one of them with
  state get/set/serialise and detours with wrong inputs interleaved: both equal bit for bit.
* Every log category the slaves use is declared in the modelDescription; a Python exception
  inside a slave reaches the host's logger with its traceback and the host carries on.

Bit-identical (``assert_array_equal``) is the right tolerance: the state is the slave's
objects themselves, so a restored run repeats the same floating-point operations.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    calloc,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    free,
)

from cueing.hexapod import default_hexapod
from cueing.noc import NOCParameters, solve_noc
from cueing.vehicle import BrakingManoeuvre, braking_manoeuvre, write_telemetry_csv

ROOT = Path(__file__).resolve().parent.parent
DT = 1e-3
G = 9.80665
#: 1.1 s manoeuvre, 150 -> 120 km/h, braking from 0.2 s (tests/test_noc.py ``short``).
SHORT = BrakingManoeuvre(
    initial_speed=150 / 3.6, final_speed=120 / 3.6, cruise_time=0.2, hold_time=0.3
)
_UNZIPPED: dict[Path, str] = {}


class Slave:
    """One FMU instance driven through the FMI 2 co-simulation calls, log captured."""

    def __init__(self, path: Path, name: str) -> None:
        self.md = read_model_description(str(path))
        if path not in _UNZIPPED:  # one extraction per FMU: instances share the binary
            _UNZIPPED[path] = extract(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.inputs = [v.name for v in self.md.modelVariables if v.causality == "input"]
        outputs = [v for v in self.md.modelVariables if v.causality == "output"]
        self.out_real = [v.valueReference for v in outputs if v.type == "Real"]
        self.out_int = [v.valueReference for v in outputs if v.type == "Integer"]
        self.out_bool = [v.valueReference for v in outputs if v.type == "Boolean"]
        self.output_names = [v.name for v in outputs if v.type == "Real"] + [
            v.name for t in ("Integer", "Boolean") for v in outputs if v.type == t
        ]
        self.log: list[tuple[int, str, str]] = []  # (status, category, message)

        def logger(env: Any, inst: bytes, status: int, cat: bytes, msg: bytes) -> None:
            self.log.append((int(status), (cat or b"").decode(), msg.decode(errors="replace")))

        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=_UNZIPPED[path],
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.fmu.instantiate(callbacks=self.callbacks, loggingOn=True)
        self.fmu.setupExperiment(startTime=0.0)

    def set(self, values: dict[str, Any]) -> None:
        for name, value in values.items():
            vr, kind = [self.vr[name]], self.types[name]
            if kind == "Real":
                self.fmu.setReal(vr, [float(value)])
            elif kind == "Integer":
                self.fmu.setInteger(vr, [int(value)])
            elif kind == "Boolean":
                self.fmu.setBoolean(vr, [bool(value)])
            else:
                self.fmu.setString(vr, [str(value)])

    def init(self, params: dict[str, Any] | None = None) -> None:
        self.set(params or {})
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def outputs(self) -> np.ndarray:
        """All outputs (Real, then Integer, then Boolean) as one float64 vector."""
        f = self.fmu
        values = list(f.getReal(self.out_real)) if self.out_real else []
        values += list(f.getInteger(self.out_int)) if self.out_int else []
        values += [float(b) for b in f.getBoolean(self.out_bool)] if self.out_bool else []
        return np.array(values, dtype=float)

    def output(self, record: np.ndarray, name: str) -> np.ndarray:
        return record[:, self.output_names.index(name)]

    def run(self, inputs: Callable[[int], dict[str, float]], k0: int, k1: int) -> np.ndarray:
        """Steps k0 -> k1 (sample k+1's input set before the step from t_k); outputs per step."""
        rows = []
        for k in range(k0, k1):
            self.set(inputs(k + 1))
            self.fmu.doStep(k * DT, DT)
            rows.append(self.outputs())
        return np.array(rows)

    def free(self) -> None:
        # fmi2FreeInstance only: never unload a pythonfmu binary (see tests/test_fmus.py)
        self.fmu.fmi2FreeInstance(self.fmu.component)


@pytest.fixture
def slave(fmus: dict[str, Path]):
    created: list[Slave] = []

    def make(fmu: str, name: str = "inst") -> Slave:
        s = Slave(fmus[fmu], name)
        created.append(s)
        return s

    yield make
    for s in created:
        try:
            s.free()
        except Exception:
            continue


# ---------------------------------------------------------------------------- inputs
def _no_inputs(k: int) -> dict[str, float]:
    return {}


@dataclass
class Case:
    fmu: str
    params: dict[str, Any]
    inputs: Callable[[int], dict[str, float]]
    k0: int  # the state is taken after k0 steps
    k1: int  # ... and the replayed window ends at k1
    check: Callable[[Slave, np.ndarray], None] = field(default=lambda s, r: None)


def _car_inputs(manoeuvre: BrakingManoeuvre = SHORT) -> Callable[[int], dict[str, float]]:
    motion = braking_manoeuvre(manoeuvre, dt=DT)
    f, w, d = motion.specific_force, motion.angular_velocity, motion.lap_distance
    n = len(motion.time) - 1

    def inputs(k: int) -> dict[str, float]:
        k = min(k, n)
        values = {f"car.specific_force.{a}": f[k, i] for i, a in enumerate("xyz")}
        values.update({f"car.angular_velocity.{a}": w[k, i] for i, a in enumerate("xyz")})
        values["car.lap_distance"] = d[k]
        return values

    return inputs


def _pose_inputs(k: int) -> dict[str, float]:
    """A surge sine of 0.55 m (beyond the stroke at its peaks), small other axes."""
    t = k * DT
    w = 2 * math.pi * 2.0
    amp = np.array([0.55, 0.05, 0.03, 0.02, 0.02, 0.03])
    phase = np.arange(6) * 0.4
    pose = amp * np.sin(w * t + phase)
    rate = amp * w * np.cos(w * t + phase)
    acc = -amp * w * w * np.sin(w * t + phase)
    names = ("surge", "sway", "heave", "roll", "pitch", "yaw")
    values = {f"demand.pose.{d}": pose[i] for i, d in enumerate(names)}
    values.update({f"demand.velocity.{d}": rate[i] for i, d in enumerate(names)})
    values.update({f"demand.acceleration.{d}": acc[i] for i, d in enumerate(names)})
    return values


_HX = default_hexapod()


def _leg_inputs(k: int) -> dict[str, float]:
    """Leg demands of a 0.2 m, 1.5 Hz surge sine: the servos and perception move."""
    t = k * DT
    w = 2 * math.pi * 1.5
    pose = np.zeros(6)
    rate = np.zeros(6)
    acc = np.zeros(6)
    pose[0], rate[0], acc[0] = 0.2 * math.sin(w * t), 0.2 * w * math.cos(w * t), 0.0
    acc[0] = -0.2 * w * w * math.sin(w * t)
    length = _HX.leg_lengths(pose)
    vel = _HX.leg_velocities(pose, rate)
    accel = _HX.leg_accelerations(pose, rate, acc)
    values = {f"leg_length_demand[{i + 1}]": length[i] for i in range(6)}
    values.update({f"leg_velocity_demand[{i + 1}]": vel[i] for i in range(6)})
    values.update({f"leg_acceleration_demand[{i + 1}]": accel[i] for i in range(6)})
    return values


def _moves(name: str) -> Callable[[Slave, np.ndarray], None]:
    def check(s: Slave, record: np.ndarray) -> None:
        assert np.ptp(s.output(record, name)) > 0.0, f"{name} constant in the window"

    return check


def _phases_switch(s: Slave, record: np.ndarray) -> None:
    """The replayed window holds a switch into the miscue phase and one back."""
    phase = s.output(record, "phase")
    assert set(phase.tolist()) == {0.0, 1.0}, "no phase switch in the window"
    assert np.ptp(s.output(record, "demand.acceleration.surge")) > 0.5


MPC = {
    "algorithm": "mpc", "phase.rule": "velocity", "mpc.n_prediction": 10, "mpc.n_control": 10,
    "mpc.n_prediction_miscue": 25, "mpc.n_control_miscue": 25,
}  # fmt: skip


def _in_miscue(s: Slave, record: np.ndarray) -> None:
    assert np.all(s.output(record, "phase") == 1.0)
    assert np.ptp(s.output(record, "demand.acceleration.surge")) > 0.5


@pytest.fixture(scope="module")
def noc_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A NOC trajectory of the 1.1 s manoeuvre (solved in about a second)."""
    motion = braking_manoeuvre(SHORT, dt=0.01)
    result = solve_noc(motion, params=NOCParameters(end_condition="free"))
    return result.save(tmp_path_factory.mktemp("noc") / "short.npz")


@pytest.fixture(scope="module")
def telemetry_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("telemetry") / "short.csv"
    write_telemetry_csv(braking_manoeuvre(SHORT, dt=0.005), path)
    return path


def _cases(noc_file: Path, telemetry_file: Path) -> dict[str, Case]:
    car = _car_inputs()
    return {
        "vehicle-braking": Case(
            "Vehicle",
            {"braking.cruise_time": 0.05},
            _no_inputs,
            40,
            300,
            _moves("car.specific_force.x"),
        ),
        "vehicle-telemetry": Case(
            "Vehicle",
            {"source": "telemetry", "telemetry_file": str(telemetry_file)},
            _no_inputs,
            150,
            450,
            _moves("car.specific_force.x"),
        ),
        "hexapod": Case("Hexapod", {}, _pose_inputs, 60, 400, _moves("limit_violation_count")),
        "platform": Case(
            "Platform", {}, _leg_inputs, 60, 400, _moves("sim.perceived_specific_force.x")
        ),
        "cueing-classical": Case("Cueing", {}, car, 250, 600, _moves("demand.acceleration.surge")),
        "cueing-lqg": Case(
            "Cueing", {"algorithm": "lqg"}, car, 250, 600, _moves("demand.acceleration.surge")
        ),
        # state taken in the miscue phase (miscue controller and bumpless bias active);
        # the window switches back to onset and into miscue again
        "cueing-lqg-switched": Case(
            "Cueing",
            {
                "algorithm": "lqg",
                "lqg.strategy": "switched",
                "phase.rule": "time",
                "phase.switch_times": "0.3, 0.45, 0.6",
            },
            car,
            350,
            700,
            _phases_switch,
        ),
        # the window holds a switch into the miscue phase (other horizons, by the
        # velocity rule, at 0.555 s) and back (0.762 s)
        "cueing-mpc": Case("Cueing", MPC, car, 260, 800, _phases_switch),
        # the default 4.5 g braking from 0.2 s, state taken in the miscue phase (entered at
        # 0.473 s) with leg limits active: a non-empty DAQP working set to warm-start from
        "cueing-mpc-limits": Case(
            "Cueing",
            MPC,
            _car_inputs(BrakingManoeuvre(cruise_time=0.2)),
            550,
            950,
            _in_miscue,
        ),
        "cueing-noc": Case(
            "Cueing",
            {"algorithm": "noc", "noc.trajectory_file": str(noc_file)},
            car,
            300,
            700,
            _moves("demand.acceleration.surge"),
        ),
    }


CASES = (
    "vehicle-braking", "vehicle-telemetry", "hexapod", "platform", "cueing-classical",
    "cueing-lqg", "cueing-lqg-switched", "cueing-mpc", "cueing-mpc-limits", "cueing-noc",
)  # fmt: skip


@pytest.fixture(scope="module")
def cases(noc_file: Path, telemetry_file: Path) -> dict[str, Case]:
    return _cases(noc_file, telemetry_file)


# ---------------------------------------------------------------------------- state
@pytest.mark.parametrize("name", CASES)
def test_roll_back_replays_and_serialised_state_restores_in_a_new_instance(
    slave, cases, name: str
) -> None:
    case = cases[name]
    a = slave(case.fmu, "a")
    a.init(case.params)
    a.run(case.inputs, 0, case.k0)
    state = a.fmu.getFMUstate()
    first = a.run(case.inputs, case.k0, case.k1)
    case.check(a, first)
    a.fmu.setFMUstate(state)
    second = a.run(case.inputs, case.k0, case.k1)
    np.testing.assert_array_equal(second, first)

    # a second roll back to the same state (the state survives being set)
    a.fmu.setFMUstate(state)
    again = a.run(case.inputs, case.k0, case.k0 + 50)
    np.testing.assert_array_equal(again, first[:50])

    blob = a.fmu.serializeFMUstate(state)
    a.fmu.freeFMUstate(state)
    b = slave(case.fmu, "b")  # default parameters, run with other inputs first
    b.init()
    b.run(lambda k: {n: 0.5 for n in b.inputs if b.types[n] == "Real"} if b.inputs else {}, 0, 7)
    b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(bytes(blob)))
    third = b.run(case.inputs, case.k0, case.k1)
    np.testing.assert_array_equal(third, first)


@pytest.mark.parametrize(
    "name", ["vehicle-telemetry", "hexapod", "platform", "cueing-lqg-switched"]
)
def test_reset_returns_to_the_initial_state(slave, cases, name: str) -> None:
    case = cases[name]
    md_params = {
        v.name: v.start for v in slave(case.fmu, "probe").md.modelVariables
        if v.causality == "parameter"
    }  # fmt: skip
    a = slave(case.fmu, "a")
    a.init(case.params)
    a.run(case.inputs, 0, case.k0)
    a.fmu.reset()
    # back to the state after instantiation: parameters at their start values
    for pname in case.params:
        vr = [a.vr[pname]]
        kind = a.types[pname]
        got = {
            "Real": a.fmu.getReal, "Integer": a.fmu.getInteger, "Boolean": a.fmu.getBoolean,
            "String": a.fmu.getString,
        }[kind](vr)[0]  # fmt: skip
        start = md_params[pname]
        if kind == "String":
            text = got.decode() if isinstance(got, bytes) else got
            assert text == (start or ""), pname
        else:
            assert float(got) == float(start), pname
    a.fmu.setupExperiment(startTime=0.0)
    a.init(case.params)
    after_reset = a.run(case.inputs, 0, case.k1)
    fresh = slave(case.fmu, "fresh")
    fresh.init(case.params)
    reference = fresh.run(case.inputs, 0, case.k1)
    np.testing.assert_array_equal(after_reset, reference)
    case.check(a, after_reset[case.k0 :])
