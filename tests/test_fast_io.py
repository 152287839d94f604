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

import math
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


# ---------------------------------------------------------------------------- direct doStep
# fmi2DoStep of the Vehicle, Hexapod and Platform FMUs runs a compiled step on the slave's
# buffers (fmu_src/shim/fmi2_shim.c, "Direct doStep") once the slave's Python do_step has
# armed it; CUEING_FMU_DIRECT_STEP=0 switches that off. Every value must be bit-identical
# with and without it, and the Python do_step must run exactly where the policy says.
DIRECT = ("Vehicle", "Hexapod", "Platform")


@contextmanager
def direct_step(on: bool) -> Iterator[None]:
    """CUEING_FMU_DIRECT_STEP for the instances made inside (read at instantiation)."""
    old = os.environ.pop("CUEING_FMU_DIRECT_STEP", None)
    if not on:
        os.environ["CUEING_FMU_DIRECT_STEP"] = "0"
    try:
        yield
    finally:
        os.environ.pop("CUEING_FMU_DIRECT_STEP", None)
        if old is not None:
            os.environ["CUEING_FMU_DIRECT_STEP"] = old


@contextmanager
def python_steps() -> Iterator[list[str]]:
    """Class names of the slaves whose Python do_step ran inside (a profile hook)."""
    calls: list[str] = []

    def hook(frame, event, arg):
        if event == "call" and frame.f_code.co_name == "do_step":
            calls.append(type(frame.f_locals.get("self")).__name__)

    sys.setprofile(hook)
    try:
        yield calls
    finally:
        sys.setprofile(None)


def test_direct_step_chain_is_bit_identical_and_skips_python(fmus: dict[str, Path]) -> None:
    """The chain with the direct step (fast I/O on) against the same chain with it off:
    every value read equal, also after a restored state, and the three FMUs' Python
    do_step ran only for the first step and the first step after the restore."""
    with direct_step(True):
        on = Chain(fmus, "direct_on", True)
    with direct_step(False):
        off = Chain(fmus, "direct_off", True)
    try:
        assert on.init() == off.init()
        a, b = [], []
        with python_steps() as calls:
            for k in range(300):
                a.append(on.step(k))
                if k == 100:
                    saved = {n: i.fmu.getFMUstate() for n, i in on.inst.items()}
        for n in DIRECT:
            assert calls.count(n) == 1, (n, calls.count(n))
        # the Cueing FMU's direct step leaves a few samples to Python (e.g. an SVD)
        assert 1 <= calls.count("Cueing") <= 10, calls.count("Cueing")
        with python_steps() as calls:
            for k in range(300):
                b.append(off.step(k))
        assert all(calls.count(n) == 300 for n in ORDER)
        assert np.ptp(np.array(a), axis=0).max() > 0.1  # the platform moved
        np.testing.assert_array_equal(np.array(a), np.array(b))
        for n, i in on.inst.items():
            i.fmu.setFMUstate(saved[n])
        with python_steps() as calls:
            replay = [on.step(k) for k in range(101, 300)]
        assert all(calls.count(n) == 1 for n in DIRECT)
        np.testing.assert_array_equal(np.array(replay), np.array(a[101:]))
    finally:
        on.free()
        off.free()


def test_a_state_saved_without_the_direct_step_restores_into_one_with_it(
    fmus: dict[str, Path],
) -> None:
    """A serialised state of the chain run with the direct step off, restored into a chain
    with it on (after that chain has armed it): the continuation equals the saved run's,
    bit for bit (review: the saved clock arrays were stale without the direct step, and a
    restored Vehicle restarted its manoeuvre at t = 1 ms)."""
    with direct_step(False):
        off = Chain(fmus, "saved_off", True)
    with direct_step(True):
        on = Chain(fmus, "restored_on", True)
    try:
        assert on.init() == off.init()
        for k in range(150):
            off.step(k)
        blobs = {n: i.fmu.serializeFMUstate(i.fmu.getFMUstate()) for n, i in off.inst.items()}
        want = [off.step(k) for k in range(150, 300)]
        for k in range(20):  # armed: the next steps would run in C
            on.step(k)
        for n, i in on.inst.items():
            i.fmu.setFMUstate(i.fmu.deSerializeFMUstate(blobs[n]))
        got = [on.step(k) for k in range(150, 300)]
        assert np.ptp(np.array(want), axis=0).max() > 0.1  # the platform moved
        np.testing.assert_array_equal(np.array(got), np.array(want))
    finally:
        on.free()
        off.free()


def test_direct_step_falls_back_on_faults_and_step_changes(fmus: dict[str, Path]) -> None:
    """Hexapod with non-finite and unreachable pose demands (faults 1 and 2, which the C
    step leaves to Python), a 2 ms step (two internal samples: Python) and a restored
    state: bit-identical with the direct step off, Python do_step exactly where due."""
    with direct_step(True):
        on = Instance(fmus["Hexapod"], "hx_direct_on")
    with direct_step(False):
        off = Instance(fmus["Hexapod"], "hx_direct_off")
    names = [v.name for v in on.md.modelVariables if v.causality == "output"]
    ints = [on.vr[n] for n in names if on.types[n] == "Integer"]
    bools = [on.vr[n] for n in names if on.types[n] == "Boolean"]
    reals = [on.vr[n] for n in names if on.types[n] == "Real"]

    def pose(k: int) -> list[float]:
        surge = 0.05 * np.sin(0.02 * k)
        if 40 <= k < 43:
            return [math.nan, 0, 0, 0, 0, 0]
        if 60 <= k < 62:
            return [5.0, 0, 0, 0, 0, 0]  # 5 m: far outside the stroke
        return [surge, 0.01, 0.0, 0.0, 0.02 * surge, 0.0]

    def run(inst: Instance, steps: list[tuple[int, float]]) -> list[list[float]]:
        rows = []
        for k, h in steps:
            inst.set_named(dict(zip(demand_pose, pose(k), strict=True)))
            status = inst.step(k * 1e-3, h)
            rows.append(
                [float(status)]
                + inst.fmu.getReal(reals)
                + [float(v) for v in inst.fmu.getInteger(ints)]
                + [float(v) for v in inst.fmu.getBoolean(bools)]
            )
        return rows

    demand_pose = [f"demand.pose.{d}" for d in ("surge", "sway", "heave", "roll", "pitch", "yaw")]
    steps = [(k, 1e-3) for k in range(80)] + [(k, 2e-3) for k in range(80, 85)]
    steps += [(k, 1e-3) for k in range(85, 100)]
    try:
        for inst in (on, off):
            inst.init()
        with python_steps() as calls:
            a = run(on, steps[:50])
            saved = on.fmu.getFMUstate()
            a += run(on, steps[50:])
        # first step, 3 non-finite, 2 unreachable, 5 of 2 ms, the next 1 ms step
        assert len(calls) == 1 + 3 + 2 + 5 + 1, calls
        b = run(off, steps)
        np.testing.assert_array_equal(np.array(a), np.array(b))
        assert {row[0] for row in a} == {0.0, 1.0}  # OK, and Warning for the fault samples
        on.fmu.setFMUstate(saved)
        with python_steps() as calls:
            replay = run(on, steps[50:])
        assert len(calls) == 1 + 2 + 5 + 1
        np.testing.assert_array_equal(np.array(replay), np.array(a[50:]))
    finally:
        on.free()
        off.free()


@pytest.mark.parametrize("algorithm", ["classical", "lqg", "mpc"])
def test_cueing_direct_step_falls_back_where_python_must_decide(
    fmus: dict[str, Path], algorithm: str
) -> None:
    """Cueing FMU (classical washout; the default LQG; the default MPC, with a lap distance
    that changes every sample) with car inputs that make the safety
    layer limit (+-3 g surge steps), a 2 ms step, a restored state and a non-finite input
    (fault mode):
    every output equal bit for bit with the direct step off; a sample that entered or ran
    in the fault mode and a 2 ms step always ran in Python, the direct step did most of
    the rest, also most samples the layer limited (safety.active: its candidates,
    back-offs and brake are compiled, cueing.kernels.safety_limit); the MPC's solve
    samples (every n_substeps = 40th of its samples) always ran in Python."""
    with direct_step(True):
        on = Instance(fmus["Cueing"], "cue_direct_on")
    with direct_step(False):
        off = Instance(fmus["Cueing"], "cue_direct_off")
    names = [v.name for v in on.md.modelVariables if v.causality == "output"]
    ints = [on.vr[n] for n in names if on.types[n] == "Integer"]
    bools = [on.vr[n] for n in names if on.types[n] == "Boolean"]
    reals = [on.vr[n] for n in names if on.types[n] == "Real"]
    active = bools.index(on.vr["safety.active"])
    fault = bools.index(on.vr["fault.active"])
    g = 9.80665

    def car(k: int) -> dict[str, float]:
        surge = 3.0 * g * (1.0 if (k // 150) % 2 else -1.0) if 100 <= k < 700 else 0.0
        f = "car.specific_force."
        values = {f + "x": surge, f + "y": 4.0 * np.sin(0.01 * k), f + "z": g}
        w = "car.angular_velocity."
        values |= {w + "x": 0.0, w + "y": 0.0, w + "z": 0.3 * np.sin(0.004 * k)}
        if k == 760:
            values[f + "y"] = math.nan
        if algorithm == "mpc":
            values["car.lap_distance"] = 0.07 * k
        return values

    def run(inst: Instance, steps: list[tuple[int, float]]) -> tuple[list[list[float]], list[int]]:
        rows, python = [], []
        for k, h in steps:
            inst.fmu.setReal([inst.vr[n] for n in car(k)], list(car(k).values()))
            with python_steps() as calls:
                status = inst.step(k * 1e-3, h)
            python.append(len(calls))
            rows.append(
                [float(status)]
                + inst.fmu.getReal(reals)
                + [float(v) for v in inst.fmu.getInteger(ints)]
                + [float(v) for v in inst.fmu.getBoolean(bools)]
            )
        return rows, python

    steps = [(k, 1e-3) for k in range(400)] + [(k, 2e-3) for k in range(400, 405)]
    steps += [(k, 1e-3) for k in range(405, 800)]
    try:
        for inst in (on, off):
            inst.set_named({"algorithm": algorithm})
            inst.init()
        a, python = run(on, steps[:300])
        saved = on.fmu.getFMUstate()
        rows, more = run(on, steps[300:])
        a, python = a + rows, python + more
        b, python_off = run(off, steps)
        np.testing.assert_array_equal(np.array(a), np.array(b))
        assert all(python_off)
        rows_a = np.array(a)
        acted = rows_a[:, 1 + len(reals) + len(ints) + active] == 1.0
        faulted = rows_a[:, 1 + len(reals) + len(ints) + fault] == 1.0
        ran = np.array(python) == 1
        # the layer limited (the classical washout; the LQG's demand stays inside the
        # layer's envelope with these inputs), the fault came
        assert (acted.sum() > 50 or algorithm != "classical") and faulted.sum() > 10
        assert ran[faulted].all()
        assert ran[[i for i, (_, h) in enumerate(steps) if h == 2e-3]].all()
        if algorithm == "mpc":  # its samples 0 (initialisation), 40, 80, ... solve
            n = [round(h / 1e-3) for _, h in steps]  # samples per step (2 ms: two)
            ends = 1 + np.cumsum(n)
            span = zip(ends - n, ends, strict=True)
            solves = np.array([any(j % 40 == 0 for j in range(a, b)) for a, b in span])
            assert solves.sum() == 20
            assert ran[solves].all()
        # the usual samples and the layer's limiting (safety.active): in C
        assert (~ran).sum() > 0.9 * (~faulted).sum()
        assert (~ran[acted & ~faulted]).sum() >= 0.9 * (acted & ~faulted).sum()
        on.fmu.setFMUstate(saved)
        replay, _ = run(on, steps[300:])
        np.testing.assert_array_equal(np.array(replay), np.array(a[300:]))
    finally:
        on.free()
        off.free()


def test_direct_step_in_fmpy_simulate_fmu(fmus: dict[str, Path]) -> None:
    """fmpy.simulate_fmu of the Platform FMU following sinusoidal leg demands, and of the
    Vehicle FMU: the same result with the direct step on and off."""
    from fmpy import simulate_fmu

    t = np.arange(0.0, 1.0005, 1e-3)
    kinds = ("length", "velocity", "acceleration")
    fields = [("time", np.float64)]
    fields += [(f"leg_{q}_demand[{i}]", np.float64) for q in kinds for i in range(1, 7)]
    signal = np.zeros(t.size, dtype=fields)
    signal["time"] = t
    for i in range(1, 7):
        w = 2 * np.pi * (1 + 0.2 * i)  # [rad/s]; 2 cm about the neutral length 0.2469 m
        signal[f"leg_length_demand[{i}]"] = 0.2469 + 0.02 * np.sin(w * t)
        signal[f"leg_velocity_demand[{i}]"] = 0.02 * w * np.cos(w * t)
        signal[f"leg_acceleration_demand[{i}]"] = -0.02 * w * w * np.sin(w * t)
    for name, inputs in (("Platform", signal), ("Vehicle", None)):
        results, python = [], []
        for on in (True, False):
            with direct_step(on), python_steps() as calls:
                results.append(
                    simulate_fmu(
                        str(fmus[name]),
                        stop_time=1.0,
                        step_size=1e-3,
                        input=inputs,
                        output_interval=1e-3,
                    )
                )
            python.append(len(calls))
        assert python == [1, t.size - 1], python  # direct: only the first step in Python
        a, b = results
        assert a.dtype.names == b.dtype.names and a.size == b.size == t.size
        real = [n for n in a.dtype.names[1:] if a.dtype[n] == np.float64]
        assert max(float(np.ptp(a[n])) for n in real) > 1e-3  # it moved
        for n in a.dtype.names:
            np.testing.assert_array_equal(a[n], b[n], err_msg=f"{name} {n}")


def _state_values(blob: bytes) -> object:
    """The attributes a serialised Cueing FMU state holds, decoded by the FMU's own copy of
    cueing.state_format (its classes are the FMU's vendored library: the test process's
    ``cueing`` refuses their names; the FMU runs in this process, so its modules are here)."""
    import json

    magic = b"CUEING-FMU-STATE\n"
    assert blob.startswith(magic)
    header, payload = blob[len(magic) :].split(b"\n", 1)
    build = json.loads(header)["build"]
    package = "cueing" if build == "source" else f"cueing_{build}"
    return sys.modules[f"{package}.state_format"].load_state(payload)


def _differences(a: object, b: object, where: str = "state") -> Iterator[str]:
    """Every place where two decoded states differ, value by value and bit for bit
    (floats and arrays by their bytes: a NaN equals the same NaN, -0.0 differs from 0.0)."""
    import collections
    import enum
    import re
    import struct

    if type(a) is not type(b):
        yield f"{where}: {type(a).__name__} vs {type(b).__name__}"
    elif isinstance(a, np.ndarray):
        if a.dtype != b.dtype or a.shape != b.shape or a.tobytes() != b.tobytes():
            yield f"{where}: arrays differ"
    elif isinstance(a, np.generic):
        if a.tobytes() != b.tobytes():
            yield f"{where}: {a!r} vs {b!r}"
    elif isinstance(a, float):
        if struct.pack("<d", a) != struct.pack("<d", b):
            yield f"{where}: {a!r} vs {b!r}"
    elif isinstance(a, dict):
        if list(a) != list(b):
            yield f"{where}: keys {sorted(map(str, a))} vs {sorted(map(str, b))}"
        else:
            for k in a:
                yield from _differences(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, list | tuple | collections.deque):
        if len(a) != len(b):
            yield f"{where}: lengths {len(a)} vs {len(b)}"
        for i, (x, y) in enumerate(zip(a, b, strict=False)):
            yield from _differences(x, y, f"{where}[{i}]")
    elif isinstance(a, str) and re.fullmatch(r"sys\[\d+\]", a):
        if not re.fullmatch(r"sys\[\d+\]", b):  # python-control's automatic system names
            yield f"{where}: {a!r} vs {b!r}"  # (a process-wide counter: not a state value)
    elif isinstance(a, int | str | bytes | bool | complex | set | frozenset | enum.Enum | slice):
        if a != b:
            yield f"{where}: {a!r} vs {b!r}"
    elif a is None:
        pass
    elif hasattr(a, "__dict__"):
        yield from _differences(vars(a), vars(b), f"{where}.{type(a).__name__}")
    else:
        yield f"{where}: cannot compare a {type(a).__name__}"


def _count_values(x: object) -> int:
    if isinstance(x, dict):
        return sum(_count_values(v) for v in x.values())
    if isinstance(x, list | tuple):
        return sum(_count_values(v) for v in x)
    if isinstance(x, np.ndarray):
        return x.size
    if hasattr(x, "__dict__") and not isinstance(x, type):
        return _count_values(vars(x))
    return 1


@pytest.mark.parametrize("algorithm", ["classical", "lqg", "mpc"])
def test_saved_states_with_the_direct_step_on_and_off_hold_equal_values(
    fmus: dict[str, Path], algorithm: str
) -> None:
    """The Cueing FMU run with the direct step on and off on car inputs that make the
    layer limit (+-3 g surge steps, as above): the saved states (fmi2GetFMUstate +
    fmi2SerializeFMUstate) decoded with the FMU's state format hold the same attributes
    with the same values, every float and array bit for bit, after the limiting and after
    a 2 ms step (the bytes differ: pickle's memo of two instances), while the direct step
    ran most samples."""
    g = 9.80665
    with direct_step(True):
        on = Instance(fmus["Cueing"], "state_direct_on")
    with direct_step(False):
        off = Instance(fmus["Cueing"], "state_direct_off")
    try:
        python = []
        for inst in (on, off):
            inst.set_named({"algorithm": algorithm})
            inst.init()
            with python_steps() as calls:
                for k in range(700):
                    surge = 3.0 * g * (1.0 if (k // 150) % 2 else -1.0) if k >= 100 else 0.0
                    f, w = "car.specific_force.", "car.angular_velocity."
                    values = {f + "x": surge, f + "y": 4.0 * np.sin(0.01 * k), f + "z": g}
                    values[w + "z"] = 0.3 * np.sin(0.004 * k)
                    if algorithm == "mpc":
                        values["car.lap_distance"] = 0.07 * k
                    inst.fmu.setReal([inst.vr[n] for n in values], list(values.values()))
                    assert inst.step(k * 1e-3, 2e-3 if k == 600 else 1e-3) == 0
            python.append(len(calls))
        # (the MPC: its 18 solve samples too)
        assert python[0] < 30 + (18 if algorithm == "mpc" else 0) and python[1] == 700, python
        (active_count,) = on.fmu.getInteger([on.vr["safety.active_count"]])
        assert active_count > 50 or algorithm != "classical"
        states = [
            _state_values(bytes(i.fmu.serializeFMUstate(i.fmu.getFMUstate()))) for i in (on, off)
        ]
        assert _count_values(states[0]) > 500
        differences = list(_differences(*states))
        # the MPC's solve_times are wall-clock measurements of its solves (their number
        # must agree: a length difference is reported without the index)
        differences = [d for d in differences if "['solve_times'][" not in d]
        assert differences == [], "\n".join(differences)
    finally:
        on.free()
        off.free()
