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

import ast
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from test_fmus import Instance

from cueing.algorithms.lqg import LAP_TUNING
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


class Slave(Instance):
    """:class:`test_fmus.Instance` with one extraction per FMU, ``set`` taking a dict of
    names, all outputs recorded per step."""

    def __init__(self, path: Path, name: str) -> None:
        if path not in _UNZIPPED:  # one extraction per FMU: instances share the binary
            _UNZIPPED[path] = extract(str(path))
        super().__init__(path, name, unzip=_UNZIPPED[path])
        variables = self.md.modelVariables
        self.inputs = [v.name for v in variables if v.causality == "input"]
        outputs = [v for v in variables if v.causality == "output"]
        self.out_real = [v.valueReference for v in outputs if v.type == "Real"]
        self.out_int = [v.valueReference for v in outputs if v.type == "Integer"]
        self.out_bool = [v.valueReference for v in outputs if v.type == "Boolean"]
        self.output_names = [v.name for v in outputs if v.type == "Real"] + [
            v.name for t in ("Integer", "Boolean") for v in outputs if v.type == t
        ]

    def set(self, values: dict[str, Any]) -> None:  # type: ignore[override]  # dict, not **kw
        self.set_named({n: (str(v) if self.types[n] == "String" else v) for n, v in values.items()})

    def init(self, params: dict[str, Any] | None = None) -> None:  # type: ignore[override]
        self.set(params or {})
        super().init()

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
    """A surge sine of 0.2 m at 2 Hz (inside the stroke, far beyond the leg speed limit:
    limit violations counted; beyond the stroke the fault mode clamps), small other axes."""
    t = k * DT
    w = 2 * math.pi * 2.0
    amp = np.array([0.2, 0.05, 0.03, 0.02, 0.02, 0.03])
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
#: The surge MPC cases: the braking comparison's problem (no move blocking)
MPC_SURGE = {**MPC, "mpc.n_move_block": 1}


def _tilts(s: Slave, record: np.ndarray) -> None:
    """The replayed window cues the braking in surge and in pitch (tilt coordination)."""
    assert np.ptp(s.output(record, "demand.acceleration.surge")) > 0.5
    assert np.ptp(s.output(record, "demand.pose.pitch")) > 1e-3


def _phases_switch_and_tilts(s: Slave, record: np.ndarray) -> None:
    """Phase switches as :func:`_phases_switch`, and the pitch tilts in the window."""
    _phases_switch(s, record)
    assert np.ptp(s.output(record, "demand.pose.pitch")) > 1e-4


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
        # the same with free tilts (LAP_TUNING): the coupled blocks' shared filter state
        # and bumpless bias, the tilt limiter
        "cueing-lqg6-switched": Case(
            "Cueing",
            {
                "algorithm": "lqg",
                **{f"lqg.{k}": v for k, v in LAP_TUNING.items()},
                "lqg.strategy": "switched",
                "phase.rule": "time",
                "phase.switch_times": "0.3, 0.45, 0.6",
            },
            car,
            350,
            700,
            _phases_switch_and_tilts,
        ),
        # the window holds a switch into the miscue phase (other horizons, by the
        # velocity rule, at 0.555 s) and back (0.762 s)
        "cueing-mpc": Case("Cueing", MPC_SURGE, car, 260, 800, _phases_switch),
        # the default 4.5 g braking from 0.2 s, state taken in the miscue phase (entered at
        # 0.473 s) with leg limits active: a non-empty DAQP working set to warm-start from
        "cueing-mpc-limits": Case(
            "Cueing",
            MPC_SURGE,
            _car_inputs(BrakingManoeuvre(cruise_time=0.2)),
            550,
            950,
            _in_miscue,
        ),
        # the coupled MPC (all six freedoms; the braking is cued in surge and pitch tilt),
        # the window switching phases like "cueing-mpc"
        "cueing-mpc6": Case("Cueing", {**MPC, "mpc.freedoms": "all"}, car, 260, 800, _tilts),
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
    "cueing-lqg", "cueing-lqg-switched", "cueing-lqg6-switched", "cueing-mpc",
    "cueing-mpc-limits", "cueing-mpc6", "cueing-noc",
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
    b.run(lambda k: {n: 0.01 for n in b.inputs if b.types[n] == "Real"} if b.inputs else {}, 0, 7)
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


# ---------------------------------------------------------------------------- one process
CHAIN = ("Vehicle", "Cueing", "Hexapod", "Platform")
CHAIN_PARAMS: dict[str, dict[str, Any]] = {
    "Vehicle": {"braking.cruise_time": 0.1},
    "Cueing": {
        "algorithm": "lqg",
        "lqg.strategy": "switched",
        "phase.rule": "time",
        "phase.switch_times": "0.25, 0.4",
    },
}


def _chain_step(chain: list[Slave], k: int, detour: bool = False) -> list[np.ndarray]:
    """One communication step of the chain (each FMU fed by the outputs of the one before
    after its step); a detour adds 3 m/s^2 to the car's surge specific force."""
    values: dict[str, float] = {}
    rows = []
    for s in chain:
        inputs = {n: values[n] for n in s.inputs if n in values}
        if detour and "car.specific_force.x" in inputs:
            inputs["car.specific_force.x"] += 3.0
        s.set(inputs)
        s.fmu.doStep(k * DT, DT)
        row = s.outputs()
        values.update(zip(s.output_names, row.tolist(), strict=True))
        rows.append(row)
    return rows


def test_all_fmus_in_one_process_with_state_calls_interleaved(slave) -> None:
    """Two chains of the four FMUs side by side (two instances of each FMU in the process).
    Chain B takes the state of its FMUs, runs detours with wrong inputs, restores (some
    FMUs from serialised bytes), takes states it never uses: both chains agree exactly."""
    a = [slave(n, f"a.{n}") for n in CHAIN]
    b = [slave(n, f"b.{n}") for n in CHAIN]
    for s in a + b:
        s.init(CHAIN_PARAMS.get(s.md.modelName, {}))
    n = 600
    rec_a, rec_b = [], []
    for k in range(n):
        if k in (120, 260, 410):
            states = [s.fmu.getFMUstate() for s in b]
            for j in range(25):
                _chain_step(b, k + j, detour=True)
            for i, (s, st) in enumerate(zip(b, states, strict=True)):
                if i % 2:  # Cueing and Platform: through the serialised form
                    blob = s.fmu.serializeFMUstate(st)
                    s.fmu.setFMUstate(s.fmu.deSerializeFMUstate(bytes(blob)))
                else:
                    s.fmu.setFMUstate(st)
                s.fmu.freeFMUstate(st)
        if k % 50 == 7:
            for s in b:  # a state taken and dropped changes nothing
                s.fmu.freeFMUstate(s.fmu.getFMUstate())
        rec_a.append(_chain_step(a, k))
        rec_b.append(_chain_step(b, k))
    for i, name in enumerate(CHAIN):
        ra = np.array([r[i] for r in rec_a])
        rb = np.array([r[i] for r in rec_b])
        np.testing.assert_array_equal(rb, ra, err_msg=name)
    cueing = a[1]
    phase = cueing.output(np.array([r[1] for r in rec_a]), "phase")
    assert set(phase.tolist()) == {0.0, 1.0}
    perceived = a[3].output(np.array([r[3] for r in rec_a]), "sim.perceived_specific_force.x")
    assert np.ptp(perceived) > 0.1  # the platform moved: the chain is connected


# ---------------------------------------------------------------------------- logging
def _declared_in_source() -> set[str]:
    """Keys of ``CueingSlave.log_categories`` in fmu_src/fmu_common.py (read, not imported:
    importing it would change how python-control is loaded in this process)."""
    tree = ast.parse((ROOT / "fmu_src" / "fmu_common.py").read_text(encoding="utf-8"))
    constants = {
        t.id: node.value.value
        for node in tree.body
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant)
        for t in node.targets
        if isinstance(t, ast.Name)
    }
    for node in ast.walk(tree):
        if isinstance(node, ast.AnnAssign) and getattr(node.target, "id", "") == "log_categories":
            assert isinstance(node.value, ast.Dict)
            return {
                k.value if isinstance(k, ast.Constant) else constants[k.id]  # type: ignore[union-attr]
                for k in node.value.keys
            }
    raise AssertionError("CueingSlave.log_categories not found")


def _categories_logged_in_source() -> set[str]:
    """The category of every ``.log(...)`` call in the slaves' sources: the explicit one, or
    the one pythonfmu derives from the status (``logStatus<Status>``, else ``logAll``)."""
    found: set[str] = set()
    for path in sorted((ROOT / "fmu_src").glob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        constants = {
            t.id: node.value.value
            for node in tree.body
            if isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant)
            for t in node.targets
            if isinstance(t, ast.Name)
        }
        for node in ast.walk(tree):
            if not (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Attribute)
                and node.func.attr == "log"
            ):
                continue
            args = list(node.args) + [None] * 3
            kw = {k.arg: k.value for k in node.keywords}
            category = kw.get("category", args[2])
            status = kw.get("status", args[1])
            where = f"{path.name}:{node.lineno}"
            if category is not None:
                if isinstance(category, ast.Constant):
                    found.add(category.value)
                else:
                    assert isinstance(category, ast.Name), where
                    found.add(constants.get(category.id, f"<unresolved {category.id}>"))
                continue
            assert isinstance(status, ast.Attribute), f"{where}: status not Fmi2Status.<x>"
            found.add(f"logStatus{status.attr.capitalize()}")
    return found


def test_log_categories_are_declared_in_every_model_description(fmus) -> None:
    declared_src = _declared_in_source()
    used = _categories_logged_in_source()
    assert used, "no log calls found"
    assert used <= declared_src, used - declared_src  # no fallback to logAll
    for name, path in fmus.items():
        md = read_model_description(str(path))
        declared = [c.name for c in md.logCategories]
        assert set(declared) == declared_src, name
        assert all(c.description for c in md.logCategories), name


def test_logged_categories_at_run_time_are_declared(slave, fmus) -> None:
    """The categories the host actually receives (bad parameter, bad step, exception)."""
    declared = {c.name for c in read_model_description(str(fmus["Cueing"])).logCategories}
    bad = slave("Cueing", "bad")
    bad.set({"classical.surge_omega_n": -1.0})
    bad.fmu.enterInitializationMode()
    with pytest.raises(FMICallException):
        bad.fmu.exitInitializationMode()
    step = slave("Vehicle", "step")
    step.init()
    with pytest.raises(FMICallException):
        step.fmu.doStep(0.0, 1.5e-3)
    nan = slave("Hexapod", "nan")
    nan.init()
    nan.set({"demand.pose.surge": float("nan")})
    assert nan.step(0.0, DT) == 1  # fault mode entered: fmi2Warning
    for s in (bad, step, nan):
        assert s.log
        for _status, category, message in s.log:
            if category == "":
                # pythonfmu's own report of an exception that left the slave (its C++
                # layer logs it without a category); our message with the traceback came first
                assert message.startswith("Fatal py exception encountered"), message
                assert any(c in declared for _, c, _ in s.log)
                continue
            assert category in declared, (category, message)


def test_exception_inside_a_slave_is_logged_with_its_traceback(slave) -> None:
    """A non-finite leg demand makes the Platform's forward kinematics raise ValueError in
    doStep (the Platform stand-in has no fault mode; the Hexapod FMU's catches non-finite
    poses, tests/test_fault_mode.py): the host gets the traceback and a failed status, and
    carries on (another instance of the same FMU keeps running; a new one can be made)."""
    ok = slave("Platform", "ok")
    ok.init()
    bad = slave("Platform", "bad")
    bad.init()
    bad.set({"leg_length_demand[1]": float("nan")})
    with pytest.raises(FMICallException) as err:
        bad.fmu.doStep(0.0, DT)
    status = int(str(err.value).split("status ")[1][0])
    assert status in (3, 4)  # fmi2Error or fmi2Fatal
    text = "\n".join(m for s, _, m in bad.log if s >= 3)
    assert "exception in doStep at t=0.0 s" in text
    assert "Traceback (most recent call last)" in text
    assert "ValueError" in text and "non-finite" in text and "forward_kinematics" in text
    assert not ok.log  # nothing reached the other instance's logger

    new = slave("Platform", "new")
    new.init()
    legs = _HX.neutral_leg_lengths
    for s in (ok, new):
        s.set({f"leg_length_demand[{i + 1}]": float(v) for i, v in enumerate(legs)})
        s.fmu.doStep(DT, DT)
        got = np.array(s.fmu.getReal([s.vr[f"platform.pose.{d}"] for d in ("surge", "heave")]))
        np.testing.assert_allclose(got, 0.0, atol=1e-12)


def test_exception_during_initialisation_is_logged_with_its_traceback(slave) -> None:
    """A non-finite initial leg length demand passes the stroke check and fails in the
    library's forward kinematics: an exception (not a ParameterError) at initialisation."""
    s = slave("Platform", "nan")
    s.set({"leg_length_demand[1]": float("nan")})
    s.fmu.enterInitializationMode()
    with pytest.raises(FMICallException):
        s.fmu.exitInitializationMode()
    text = "\n".join(m for st, _, m in s.log if st >= 3)
    assert "exception during initialisation" in text, s.log
    assert "Traceback (most recent call last)" in text


_BAD_CALLS = """
import sys
sys.path.insert(0, {tests!r})
from pathlib import Path
from test_fmu_state import Slave
s = Slave(Path({fmu!r}), "a")
s.init()
calls = (
    lambda: s.fmu.setReal([99999], [1.0]),
    lambda: s.fmu.getReal([99999]),
    lambda: s.fmu.setString([s.vr["demand.pose.surge"]], ["x"]),
)
for call in calls:
    try:
        call()
    except Exception as exc:
        print("failed:", exc)
for status, category, message in s.log:
    print(status, category, message)
s.free()
other = Slave(Path({fmu!r}), "b")
other.init()
for k in range(100):
    other.fmu.doStep(k * 1e-3, 1e-3)
other.free()
import gc
gc.collect()
print("host carried on")
"""


def test_bad_calls_from_the_host_are_logged_and_do_not_crash_it(fmus) -> None:
    """An unknown value reference or a value of the wrong type: each call fails with its
    traceback logged; the host process carries on and exits cleanly (before fmu_common
    guarded these calls, pythonfmu's reference-count bug crashed it at exit)."""
    import subprocess
    import sys

    script = _BAD_CALLS.format(tests=str(ROOT / "tests"), fmu=str(fmus["Hexapod"]))
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    out = done.stdout
    assert out.count("failed:") == 3 and "host carried on" in out
    assert "exception in fmi2SetReal" in out and "exception in fmi2GetReal" in out
    assert "value reference(s) [99999] are not variables of this FMU" in out
    assert "exception in fmi2SetString" in out and "is not of type String" in out
    assert out.count("Traceback (most recent call last)") == 3


def test_library_mpc_copy_and_reset_repeat_the_same_solves() -> None:
    """The root of the MPC's FMU state: a pickled copy taken with leg limits active (a
    non-empty DAQP warm start) repeats the same demands bit for bit, and after ``reset`` the
    MPC repeats a new one's."""
    import pickle

    from cueing.algorithms import make_algorithm

    motion = braking_manoeuvre(BrakingManoeuvre(cruise_time=0.2), dt=DT)
    f, w = motion.specific_force, motion.angular_velocity
    tuning = {"n_prediction": 10, "n_control": 10}
    mpc = make_algorithm("mpc", DT, tuning, initial_pose=np.zeros(6))
    first = [mpc.step(f[k], w[k]).acceleration for k in range(550)]
    copy = pickle.loads(pickle.dumps(mpc))
    ahead = np.array([mpc.step(f[k], w[k]).acceleration for k in range(550, 850)])
    again = np.array([copy.step(f[k], w[k]).acceleration for k in range(550, 850)])
    np.testing.assert_array_equal(again, ahead)
    assert np.ptp(ahead[:, 0]) > 0.5
    mpc.reset()
    restarted = np.array([mpc.step(f[k], w[k]).acceleration for k in range(300)])
    np.testing.assert_array_equal(restarted, np.array(first[:300]))


# ---------------------------------------------------------------------------- saved state is data
_MAGIC = b"CUEING-FMU-STATE\n"


def _split(blob: bytes) -> tuple[dict[str, Any], bytes]:
    import json

    assert blob.startswith(_MAGIC)
    end = blob.index(b"\n", len(_MAGIC))
    return json.loads(blob[len(_MAGIC) : end]), blob[end + 1 :]


def _join(header: dict[str, Any], payload: bytes, reseal: bool = True) -> bytes:
    """A serialised state with ``header``; ``reseal``: size and SHA-256 made to match."""
    import hashlib
    import json

    header = dict(header)
    if reseal:
        header.update(size=len(payload), sha256=hashlib.sha256(payload).hexdigest())
    return _MAGIC + json.dumps(header, sort_keys=True).encode() + b"\n" + payload


class _Payload:
    """A pickle whose loading would call ``os.system`` (creates the marker file)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[Any, ...]:
        import os

        return (os.system, (f"touch {self.marker}",))


def _call(module: str, name: str, arg: Any) -> bytes:
    """A pickle (protocol 4, written opcode by opcode) calling ``module.name(arg)``."""
    text = [m.encode() for m in (module, name)]
    glob = b"".join(b"\x8c" + bytes([len(t)]) + t for t in text) + b"\x93"
    if isinstance(arg, int):
        value = b"\x8a\x08" + arg.to_bytes(8, "little")  # LONG1
    else:
        t = str(arg).encode()
        value = b"X" + len(t).to_bytes(4, "little") + t  # BINUNICODE
    return b"\x80\x04" + glob + value + b"\x85R."  # TUPLE1 REDUCE STOP


def _refused(s: Slave, blob: bytes) -> str:
    """Load ``blob`` into ``s``: fmi2Error (never Fatal), the logged reason returned."""
    n = len(s.log)
    state = s.fmu.deSerializeFMUstate(blob)  # splitting never fails: the checks are at Set
    with pytest.raises(FMICallException) as err:
        s.fmu.setFMUstate(state)
    s.fmu.freeFMUstate(state)
    assert err.value.status == 3, err.value
    new = [(c, m) for st, c, m in s.log[n:] if st >= 3]
    assert len(new) == 1 and new[0][0] == "logStateError", s.log[n:]
    assert "state refused, nothing changed" in new[0][1]
    return new[0][1]


def test_crafted_states_are_refused_and_run_nothing(slave, cases, tmp_path: Path) -> None:
    """A saved state is data: a pickle payload that would run a function (behind a valid
    header, or in the old ``{"__pickle__": ...}`` form), a constructor of one of the FMU's
    own classes called through REDUCE, ``copyreg._reconstructor``, ``bytearray(10**12)``,
    truncated or corrupted data, another FMU's state, a state of another build, another
    format version, wrong shapes, parameter types or attribute kinds and non-finite numbers
    are each refused with fmi2Error and a logged reason; nothing ran, the instance is
    unchanged and still restores a genuine state."""
    import base64
    import json
    import pickle

    case = cases["cueing-classical"]
    a = slave("Cueing", "a")
    a.init(case.params)
    a.run(case.inputs, 0, case.k0)
    genuine = bytes(a.fmu.serializeFMUstate(a.fmu.getFMUstate()))
    header, payload = _split(genuine)
    assert header["format"] == "cueing-fmu-state" and header["version"] == 2
    assert header["model"] == "Cueing" and header["build"].startswith("cueing_")
    reference = a.run(case.inputs, case.k0, case.k0 + 20)
    package = "cueing_" + header["build"]  # the FMU's vendored library

    marker = tmp_path / "payload-ran"
    evil = pickle.dumps(_Payload(marker))
    reasons = {
        "payload": _refused(a, _join(header, evil)),
        "old-format": _refused(
            a, json.dumps({"__pickle__": base64.b64encode(evil).decode()}).encode()
        ),
        "truncated": _refused(a, genuine[:-100]),
        "corrupted": _refused(a, genuine[:-1] + bytes([genuine[-1] ^ 1])),
        "header-cut": _refused(a, genuine[: len(_MAGIC) + 10]),
        "other-build": _refused(a, _join({**header, "build": "cueing_0123456789"}, payload)),
        "version": _refused(a, _join({**header, "version": 1}, payload)),
        # one of the FMU's own classes called through REDUCE: its constructor would run
        # (NOCReplay.__init__ opens the file it is given)
        "constructor": _refused(a, _join(header, _call(f"{package}.noc", "NOCReplay", marker))),
        "reconstructor": _refused(a, _join(header, _call("copyreg", "_reconstructor", marker))),
        "bytearray": _refused(a, _join(header, _call("builtins", "bytearray", 10**12))),
    }
    assert not marker.exists(), "the pickle payload ran"
    assert "posix.system" in reasons["payload"] and "not a type of this FMU" in reasons["payload"]
    assert "not a cueing-fmu-state" in reasons["old-format"]
    assert "truncated" in reasons["truncated"] and "SHA-256" in reasons["corrupted"]
    assert "header" in reasons["header-cut"]
    assert "build 'cueing_0123456789'" in reasons["other-build"]
    assert "version 1" in reasons["version"]
    assert "call of NOCReplay" in reasons["constructor"]
    assert "copyreg._reconstructor, which is not a type" in reasons["reconstructor"]
    assert "builtins.bytearray, which is not a type" in reasons["bytearray"]

    # another FMU's state
    h = slave("Hexapod", "h")
    h.init()
    hexapod_blob = bytes(h.fmu.serializeFMUstate(h.fmu.getFMUstate()))
    assert "a state of the 'Hexapod' FMU" in _refused(a, hexapod_blob)

    # well-formed pickles of our own types with wrong content (the FMU's modules are
    # this interpreter's: fmpy runs the FMU in this process)
    def dumps(x: Any) -> bytes:
        return pickle.dumps(x, protocol=4)

    state = pickle.loads(payload)
    bad_shape = dict(state, f=np.zeros(4))
    assert "f: expected an array float64(3,)" in _refused(a, _join(header, dumps(bad_shape)))
    bad_type = dict(state, params={**state["params"], "dt": "0.001"})
    assert "params['dt']: a str" in _refused(a, _join(header, dumps(bad_type)))
    missing = {k: v for k, v in state.items() if k != "chain"}
    assert "missing ['chain']" in _refused(a, _join(header, dumps(missing)))
    # non-array attributes have their kinds checked: the slave's own and its objects'
    bad_top = dict(state, chain=[1.0])
    assert "chain: holds a list, expected a library object" in _refused(
        a, _join(header, dumps(bad_top))
    )
    bad_deep = pickle.loads(payload)
    bad_deep["chain"].layer.dt = "0.001"
    assert "chain.layer.dt: holds a str, expected a number" in _refused(
        a, _join(header, dumps(bad_deep))
    )
    state["algorithm"].__dict__[next(iter(vars(state["algorithm"])))] = float("nan")
    assert "a non-finite number" in _refused(a, _join(header, dumps(state)))
    function = dumps({"x": braking_manoeuvre})  # a function of the library
    assert "not a type of this FMU" in _refused(a, _join(header, function))
    # the structure of the running instance: an extra attribute, an array of another
    # shape deep in the chain, a class as a value, an object of a class never held
    import importlib

    extra = pickle.loads(payload)
    extra["chain"].layer.extra = 1.0
    assert "chain.layer: a SafetyLayer with other attributes than this FMU's" in _refused(
        a, _join(header, dumps(extra))
    )
    deep = pickle.loads(payload)
    name = next(k for k, v in vars(deep["chain"].layer).items() if isinstance(v, np.ndarray))
    setattr(deep["chain"].layer, name, np.zeros(getattr(deep["chain"].layer, name).size + 1))
    assert f"chain.layer.{name}: holds a array <f8 shape" in _refused(a, _join(header, dumps(deep)))
    library = importlib.import_module(f"{package}.safety")
    as_value = dict(pickle.loads(payload), time=library.SafetyLayer)
    assert "safety.SafetyLayer (a class or function, not data)" in _refused(
        a, _join(header, dumps(as_value))
    )
    unseen = pickle.loads(payload)
    servo = importlib.import_module(f"{package}.platform").ServoParameters()
    unseen["chain"].switcher = servo  # a library object the Cueing FMU never holds
    assert "holds a ServoParameters, which this FMU instance neither holds nor saved" in (
        _refused(a, _join(header, dumps(unseen)))
    )

    # nothing changed: the run goes on as if no load had been tried, and the genuine
    # state still restores
    a.fmu.setFMUstate(a.fmu.deSerializeFMUstate(genuine))
    np.testing.assert_array_equal(a.run(case.inputs, case.k0, case.k0 + 20), reference)
