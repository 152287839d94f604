"""Each FMU in isolation: modelDescription contract, results against the library it wraps,
bad parameters, state save/restore, communication step checks."""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.validation import validate_fmu

from cueing.algorithms.classical import ClassicalWashout
from cueing.hexapod import default_hexapod
from cueing.safety import SafetyLayer
from cueing.vehicle import braking_manoeuvre

NAMES = ("Vehicle", "Cueing", "Hexapod", "Platform")


class Instance:
    """One FMU instance driven through the FMI 2 co-simulation calls, logging captured.

    ``unzip``: an extraction of the FMU to share (instances of one FMU share its binary);
    by default the FMU is extracted for this instance.
    """

    def __init__(self, path: Path, name: str = "inst", unzip: str | None = None) -> None:
        from fmpy.fmi2 import calloc, free

        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.unzip = unzip or extract(str(path))
        self.messages: list[tuple[int, str]] = []  # (status, message)
        self.log: list[tuple[int, str, str]] = []  # (status, category, message)

        def logger(env: Any, inst: bytes, status: int, cat: bytes, msg: bytes) -> None:
            text = msg.decode(errors="replace")
            self.messages.append((int(status), text))
            self.log.append((int(status), (cat or b"").decode(), text))

        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self.unzip,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.fmu.instantiate(callbacks=self.callbacks, loggingOn=True)
        self.fmu.setupExperiment(startTime=0.0)

    def set(self, **values: Any) -> None:
        self.set_named({key.replace("__", "."): value for key, value in values.items()})

    def set_named(self, values: dict[str, Any]) -> None:
        for name, value in values.items():
            vr = [self.vr[name]]
            kind = self.types[name]
            if kind == "Real":
                self.fmu.setReal(vr, [float(value)])
            elif kind == "Integer":
                self.fmu.setInteger(vr, [int(value)])
            elif kind == "Boolean":
                self.fmu.setBoolean(vr, [bool(value)])
            else:
                self.fmu.setString(vr, [value])

    def init(self) -> None:
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def step(self, t: float, h: float) -> int:
        """``fmi2DoStep(t, h)``; returns its status (fmpy's ``doStep`` drops a Warning)."""
        return int(self.fmu.fmi2DoStep(self.fmu.component, t, h, 1))

    def get(self, *names: str) -> np.ndarray:
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    def free(self) -> None:
        # fmi2FreeInstance only: unloading a pythonfmu binary (fmpy's freeLibrary) while
        # the interpreter lives on leaves Python objects whose code was unloaded (see
        # cueing.cosim).
        self.fmu.fmi2FreeInstance(self.fmu.component)


# ---------------------------------------------------------------------------- contract
@pytest.mark.parametrize("name", NAMES)
def test_validate_fmu_is_empty(fmus: dict[str, Path], name: str) -> None:
    assert validate_fmu(str(fmus[name])) == []


@pytest.mark.parametrize("name", NAMES)
def test_model_description_contract(fmus: dict[str, Path], name: str) -> None:
    md = read_model_description(str(fmus[name]))
    declared = {u.name for u in md.unitDefinitions}
    assert md.defaultExperiment is not None and float(md.defaultExperiment.stepSize) == 1e-3
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    for v in md.modelVariables:
        assert v.description, f"{name}: {v.name} has no description"
        if v.type == "Real":
            assert v.unit in declared, f"{name}: {v.name} has no declared unit"
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert {u.variable.name for u in md.outputs} == {v.name for v in outputs}
    assert {u.variable.name for u in md.initialUnknowns} == {v.name for v in outputs}
    with zipfile.ZipFile(fmus[name]) as z:
        req = z.read("resources/requirements.txt").decode()
        module = z.read("resources/slavemodule.txt").decode().strip()
    for dep in ("numpy", "scipy", "control"):
        assert dep in req
    # module names carry the model name and source hash: no clash between FMUs in a process
    assert name.lower() in module


def test_connected_names_match_on_both_ends(fmus: dict[str, Path]) -> None:
    """Every input of the chain is fed by an output of the same name and type."""
    mds = {n: read_model_description(str(p)) for n, p in fmus.items()}
    outputs = {
        v.name: v for md in mds.values() for v in md.modelVariables if v.causality == "output"
    }
    for name, md in mds.items():
        if name == "Vehicle":
            continue
        for v in md.modelVariables:
            if v.causality == "input":
                assert v.name in outputs, f"{name}.{v.name} has no producer"
                assert outputs[v.name].type == v.type
                assert outputs[v.name].unit == v.unit


# ---------------------------------------------------------------------------- behaviour
def test_vehicle_plays_the_library_braking_manoeuvre(instance) -> None:
    inst = instance("Vehicle")
    inst.init()
    motion = braking_manoeuvre(dt=1e-3)
    got = []
    for k in range(1500):
        inst.fmu.doStep(k * 1e-3, 1e-3)
        got.append(inst.get("car.specific_force.x", "car.speed")[0])
    np.testing.assert_allclose(got, motion.specific_force[1:1501, 0], rtol=0, atol=1e-9)
    assert min(got) < -4.0 * 9.80665


def test_cueing_matches_the_library_algorithm(instance) -> None:
    """The FMU's demand is the library composition: safety layer after the algorithm."""
    inst = instance("Cueing")
    inst.init()
    n = 800
    f = np.zeros((n + 1, 3))
    f[:, 2] = 9.80665
    f[100:, 0] = -30.0  # a braking step
    w = np.zeros((n + 1, 3))
    ref = ClassicalWashout(1e-3)
    layer = SafetyLayer(default_hexapod(), 1e-3, initial_pose=ref.initial_pose)
    out = [layer.step(ref.step(f[k], w[k])) for k in range(n + 1)]
    pose_ref = np.array([d.pose for d in out])
    acc_ref = np.array([d.acceleration for d in out])
    got_pose, got_acc = [], []
    for k in range(1, n + 1):
        inst.set(car__specific_force__x=f[k, 0])
        inst.fmu.doStep((k - 1) * 1e-3, 1e-3)
        got_pose.append(inst.get("demand.pose.surge", "demand.pose.pitch"))
        got_acc.append(inst.get("demand.acceleration.surge")[0])
    got_pose_a = np.array(got_pose)
    np.testing.assert_allclose(got_pose_a[:, 0], pose_ref[1:, 0], atol=1e-12)
    np.testing.assert_allclose(got_pose_a[:, 1], pose_ref[1:, 4], atol=1e-12)
    np.testing.assert_allclose(got_acc, acc_ref[1:, 0], atol=1e-12)
    assert min(got_acc) < -1.0  # the braking onset is cued


def test_hexapod_inverse_kinematics_and_limit_flag(instance) -> None:
    inst = instance("Hexapod")
    pose = np.array([0.05, -0.02, 0.03, 0.02, -0.03, 0.04])
    inst.set_named(
        {
            f"demand.pose.{d}": pose[i]
            for i, d in enumerate(("surge", "sway", "heave", "roll", "pitch", "yaw"))
        }
    )
    inst.init()
    lengths = inst.get(*[f"leg_length_demand[{i}]" for i in range(1, 7)])
    np.testing.assert_allclose(lengths, default_hexapod().leg_lengths(pose), atol=1e-14)
    assert not inst.fmu.getBoolean([inst.vr["limit_violation"]])[0]
    # a surge far beyond the envelope raises the flag and a stroke utilisation > 1 (and
    # enters the FMU's fault mode: fmi2Warning, legs clamped, see tests/test_fault_mode.py)
    inst.set(demand__pose__surge=0.6)
    assert inst.step(0.0, 1e-3) == 1
    assert inst.fmu.getBoolean([inst.vr["limit_violation"]])[0]
    util = inst.get(*[f"leg_stroke_utilisation[{i}]" for i in range(1, 7)])
    assert util.max() > 1.0
    assert inst.fmu.getInteger([inst.vr["limit_violation_count"]])[0] == 1


def test_platform_at_rest_feels_gravity(instance) -> None:
    inst = instance("Platform")
    n0 = default_hexapod().neutral_leg_length
    inst.set_named({f"leg_length_demand[{i}]": n0 for i in range(1, 7)})
    inst.init()
    for k in range(50):
        inst.fmu.doStep(k * 1e-3, 1e-3)
    f = inst.get("cab.specific_force.x", "cab.specific_force.y", "cab.specific_force.z")
    np.testing.assert_allclose(f, [0.0, 0.0, 9.80665], atol=1e-9)
    pose = inst.get(*[f"platform.pose.{d}" for d in ("surge", "sway", "heave")])
    np.testing.assert_allclose(pose, 0.0, atol=1e-12)


def test_platform_with_unset_inputs_starts_at_its_own_neutral(instance) -> None:
    """SSP readers leave connected inputs at their start values (the default platform's
    neutral legs) through initialisation; a platform of another geometry must still start
    at its own neutral pose (found with fmpy's SSP runner and libcosim: 6.7 mm low)."""
    from cueing.hexapod import hexapod_from_parameters

    inst = instance("Platform")
    inst.set_named({"hexapod.neutral_height": 0.32})
    inst.init()
    legs = hexapod_from_parameters({"neutral_height": 0.32}).neutral_leg_lengths
    inst.set_named({f"leg_length_demand[{i + 1}]": float(v) for i, v in enumerate(legs)})
    for k in range(20):
        inst.fmu.doStep(k * 1e-3, 1e-3)
    pose = inst.get(*[f"platform.pose.{d}" for d in ("surge", "sway", "heave")])
    np.testing.assert_allclose(pose, 0.0, atol=1e-9)


# ---------------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    ("fmu", "values", "needle"),
    [
        ("Cueing", {"algorithm": "bogus"}, "parameter algorithm"),
        ("Cueing", {"classical.surge_omega_n": -1.0}, "classical.surge_omega_n"),
        ("Vehicle", {"braking.mass": -5.0}, "braking.mass"),
        ("Vehicle", {"source": "telemetry"}, "telemetry_file"),
        ("Hexapod", {"hexapod.max_length": 0.1}, "max_length"),
        ("Platform", {"servo.bandwidth": 0.0}, "servo.bandwidth"),
        ("Vehicle", {"dt": -1e-3}, "parameter dt"),
    ],
)
def test_bad_parameter_is_reported_with_its_name(instance, fmu, values, needle) -> None:
    inst = instance(fmu)
    inst.set_named(values)
    inst.fmu.enterInitializationMode()
    with pytest.raises(FMICallException) as err:
        inst.fmu.exitInitializationMode()
    assert "status 3" in str(err.value), err.value  # fmi2Error (the shim maps pythonfmu's Fatal)
    logged = " ".join(m for s, m in inst.messages if s >= 3)
    assert needle in logged, inst.messages


def test_step_that_is_not_a_multiple_of_dt_is_refused(instance) -> None:
    inst = instance("Vehicle")
    inst.init()
    with pytest.raises(FMICallException):
        inst.fmu.doStep(0.0, 1.5e-3)
    assert any("not a positive integer multiple" in m for _, m in inst.messages)


def test_step_of_several_internal_samples(instance, fmus) -> None:
    """A 10 ms communication step advances ten 1 ms samples: same result as ten steps."""
    a = instance("Cueing", "a")
    b = instance("Cueing", "b")
    for inst in (a, b):
        inst.set(car__specific_force__x=-20.0)
        inst.init()
    a.fmu.doStep(0.0, 10e-3)
    for k in range(10):
        b.fmu.doStep(k * 1e-3, 1e-3)
    np.testing.assert_array_equal(a.get("demand.pose.surge"), b.get("demand.pose.surge"))


# ---------------------------------------------------------------------------- state
def test_state_roll_back_replays_bit_identically(instance) -> None:
    inst = instance("Cueing")
    inst.set(car__specific_force__x=-25.0)
    inst.init()
    for k in range(100):
        inst.fmu.doStep(k * 1e-3, 1e-3)
    state = inst.fmu.getFMUstate()
    first = []
    for k in range(100, 300):
        inst.fmu.doStep(k * 1e-3, 1e-3)
        first.append(inst.get("demand.pose.surge", "demand.pose.pitch"))
    inst.fmu.setFMUstate(state)
    second = []
    for k in range(100, 300):
        inst.fmu.doStep(k * 1e-3, 1e-3)
        second.append(inst.get("demand.pose.surge", "demand.pose.pitch"))
    np.testing.assert_array_equal(first, second)

    # serialised state restores in a new instance
    blob = inst.fmu.serializeFMUstate(state)
    other = instance("Cueing", "other")
    other.set(car__specific_force__x=-25.0)
    other.init()
    other.fmu.setFMUstate(other.fmu.deSerializeFMUstate(blob))
    third = []
    for k in range(100, 300):
        other.fmu.doStep(k * 1e-3, 1e-3)
        third.append(other.get("demand.pose.surge", "demand.pose.pitch"))
    np.testing.assert_array_equal(first, third)


def test_two_instances_do_not_interfere(instance) -> None:
    a = instance("Cueing", "a")
    b = instance("Cueing", "b")
    a.set(car__specific_force__x=-30.0)
    b.set(car__specific_force__x=0.0)
    a.init()
    b.init()
    for k in range(200):
        a.fmu.doStep(k * 1e-3, 1e-3)
        b.fmu.doStep(k * 1e-3, 1e-3)
    assert a.get("demand.pose.surge")[0] < -1e-3
    assert b.get("demand.pose.surge")[0] == 0.0
