"""The shim's direct value access (fmu_src/shim/fmi2_shim.c, "Direct value access").

fmi2GetReal/GetInteger/GetBoolean of outputs and inputs and fmi2SetReal of inputs are served
by the FMU's binary shim from the slave's numpy buffers, without entering Python. These
tests run the whole chain twice in one process, once with the fast path and once with
``CUEING_FMU_FAST_IO=0`` (everything through pythonfmu), and require every value read to be
bit-identical: read after setting inputs and before the step, after the step, after a saved
state is restored and after fmi2Reset. They also check, with a profile hook, that the fast
chain really makes no Python call for these functions (and the slow one does).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from test_fmus import Instance

ORDER = ("Vehicle", "Cueing", "Hexapod", "Platform")
PYTHON_IO = {"get_real", "set_real", "get_integer", "get_boolean"}


@contextmanager
def fast_io(on: bool) -> Iterator[None]:
    """CUEING_FMU_FAST_IO for the instances made inside (read at instantiation)."""
    old = os.environ.get("CUEING_FMU_FAST_IO")
    if on:
        os.environ.pop("CUEING_FMU_FAST_IO", None)
    else:
        os.environ["CUEING_FMU_FAST_IO"] = "0"
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("CUEING_FMU_FAST_IO", None)
        else:
            os.environ["CUEING_FMU_FAST_IO"] = old


@contextmanager
def python_io_calls() -> Iterator[list[str]]:
    """Names of the slaves' Python get/set methods called inside (a profile hook)."""
    calls: list[str] = []

    def hook(frame, event, arg):
        if event == "call" and frame.f_code.co_name in PYTHON_IO:
            calls.append(frame.f_code.co_name)

    sys.setprofile(hook)
    try:
        yield calls
    finally:
        sys.setprofile(None)


class Chain:
    """Vehicle -> Cueing -> Hexapod -> Platform, each output read by name."""

    def __init__(self, fmus: dict[str, Path], tag: str, fast: bool) -> None:
        with fast_io(fast):
            self.inst = {n: Instance(fmus[n], f"{n}_{tag}") for n in ORDER}
        self.inst["Vehicle"].set_named({"braking.cruise_time": 0.05})
        md = {n: i.md for n, i in self.inst.items()}
        self.outputs = {
            n: {
                kind: [
                    v.valueReference
                    for v in md[n].modelVariables
                    if v.causality == "output" and v.type == kind
                ]
                for kind in ("Real", "Integer", "Boolean")
            }
            for n in ORDER
        }
        self.inputs = {
            n: [(v.name, v.valueReference) for v in md[n].modelVariables if v.causality == "input"]
            for n in ORDER
        }
        self.source = {n: {v.name: v.valueReference for v in md[n].modelVariables} for n in ORDER}

    def read(self, n: str) -> list[float]:
        fmu, out = self.inst[n].fmu, self.outputs[n]
        values = fmu.getReal(out["Real"]) + fmu.getReal([vr for _, vr in self.inputs[n]])
        values += [float(v) for v in fmu.getInteger(out["Integer"])]
        values += [float(v) for v in fmu.getBoolean(out["Boolean"])]
        return values

    def feed(self, n: str) -> None:
        """Set ``n``'s inputs from the outputs of the FMU before it in the chain."""
        if not self.inputs[n]:
            return
        before = self.inst[ORDER[ORDER.index(n) - 1]]
        vrs = [vr for _, vr in self.inputs[n]]
        values = before.fmu.getReal([before.vr[name] for name, _ in self.inputs[n]])
        self.inst[n].fmu.setReal(vrs, values)

    def init(self) -> list[float]:
        rows: list[float] = []
        for n in ORDER:
            self.feed(n)
            self.inst[n].init()
            rows += self.read(n)
        return rows

    def step(self, k: int) -> list[float]:
        rows: list[float] = []
        for n in ORDER:
            self.feed(n)
            rows += self.read(n)  # inputs set, before the step
            assert self.inst[n].step(k * 1e-3, 1e-3) in (0, 1)
            rows += self.read(n)
        return rows

    def free(self) -> None:
        for i in self.inst.values():
            i.free()


def test_fast_and_python_paths_read_the_same_values(fmus: dict[str, Path]) -> None:
    fast, slow = Chain(fmus, "fast", True), Chain(fmus, "slow", False)
    try:
        assert fast.init() == slow.init()
        a: list[list[float]] = []
        b: list[list[float]] = []
        saved = {}
        with python_io_calls() as calls:
            for k in range(400):
                a.append(fast.step(k))
                if k == 150:
                    saved = {n: i.fmu.getFMUstate() for n, i in fast.inst.items()}
                    at_save = [fast.read(n) for n in ORDER]
        assert calls == [], f"the fast chain called Python for {sorted(set(calls))}"
        with python_io_calls() as calls:
            for k in range(400):
                b.append(slow.step(k))
        assert set(calls) == PYTHON_IO
        # braking happened: the platform moved
        moved = np.array(a)
        assert np.ptp(moved, axis=0).max() > 0.1
        np.testing.assert_array_equal(np.array(a), np.array(b))

        # a restored state: its outputs at once, then the same replay
        for n, i in fast.inst.items():
            i.fmu.setFMUstate(saved[n])
        assert [fast.read(n) for n in ORDER] == at_save
        replay = [fast.step(k) for k in range(151, 400)]
        np.testing.assert_array_equal(np.array(replay), np.array(a[151:]))
    finally:
        fast.free()
        slow.free()


def test_reset_serves_the_new_instance(fmus: dict[str, Path]) -> None:
    with fast_io(True):
        fast = Instance(fmus["Cueing"], "reset_fast")
    with fast_io(False):
        slow = Instance(fmus["Cueing"], "reset_slow")
    try:
        for inst in (fast, slow):
            inst.set(car__specific_force__x=-30.0)
            inst.init()
            for k in range(50):
                inst.step(k * 1e-3, 1e-3)
            inst.fmu.reset()
            inst.fmu.setupExperiment(startTime=0.0)
            inst.set(car__specific_force__x=-20.0)
            inst.init()
        names = ["demand.pose.surge", "demand.acceleration.surge", "car.specific_force.x"]
        with python_io_calls() as calls:
            for k in range(100):
                fast.step(k * 1e-3, 1e-3)
                slow.step(k * 1e-3, 1e-3)
                assert fast.get(*names).tolist() == slow.get(*names).tolist()
        assert calls.count("get_real") == 100  # the slow instance's only
        assert fast.get("car.specific_force.x")[0] == -20.0
    finally:
        fast.free()
        slow.free()


def test_a_value_reference_outside_the_table_goes_to_pythonfmu(fmus: dict[str, Path]) -> None:
    with fast_io(True):
        inst = Instance(fmus["Hexapod"], "outside")
    try:
        inst.init()
        vr = inst.vr["leg_length_demand[1]"]
        with python_io_calls() as calls:
            assert inst.fmu.getReal([vr])[0] > 0.0
        assert calls == []
        # a parameter is not in the table: served by Python, same as before
        with python_io_calls() as calls:
            value = inst.fmu.getReal([vr, inst.vr["hexapod.max_length"]])
        assert calls == ["get_real"] and value[1] > value[0]
        # an unknown value reference is an error with a message, as before
        with pytest.raises(FMICallException):
            inst.fmu.getReal([vr, 99999])
        assert any("99999" in m for _, m in inst.messages)
        # setting an output is refused by the slave (not written by the shim)
        with pytest.raises(FMICallException):
            inst.fmu.setReal([vr], [1.0])
        assert inst.fmu.getReal([vr])[0] != 1.0
    finally:
        inst.free()
