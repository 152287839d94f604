"""The four FMUs in a second FMI master: DNV's libcosim (through ``libcosimpy``).

This proves the FMUs are not tied to our own fmpy master (``cueing/cosim.py``): libcosim
loads them with FMI Library, instantiates them in one process and steps them with its own
fixed-step algorithm. Both masters connect an input to the same-named output of another
FMU; here the connections are derived from the modelDescriptions, never listed by hand.

The two masters have different, documented coupling semantics:

* **cueing.cosim (Gauss-Seidel)**: FMUs are stepped in topological order and an FMU's inputs
  for ``doStep(t_k, h)`` are the outputs its upstream FMUs produced *in the same
  communication step* (their values at ``t_k + h``). The chain vehicle -> cueing ->
  hexapod -> platform therefore has no communication delay.
* **libcosim fixed-step algorithm (Jacobi)**: all slaves are stepped concurrently from
  ``t_k`` and connected values are transferred only after every slave has finished the
  step, so ``doStep(t_k, h)`` sees the upstream outputs at ``t_k``: one step of delay per
  connection.

Unrolling both recursions, an FMU that is ``d`` connections downstream of the Vehicle
receives in libcosim exactly the input sequence it receives in our master, shifted by
``d`` steps (with ``d`` extra leading samples equal to the initial, at-rest values, which
leave an at-rest LTI/causal model at rest). Hence, for every output of every FMU

    libcosim[k] == cueing.cosim[k - d]     (d = 0 Vehicle, 1 Cueing, 2 Hexapod, 3 Platform)

and that is what is asserted, for *all* Real and Integer outputs, with ``d`` computed from
the connection graph. The match is to rounding, not bitwise: the Vehicle FMU samples its
manoeuvre at the master's communication time, which the two masters compute differently
by an ulp (see the comparison test for the measured sizes and the tolerance). A negative
control checks that every other shift fails, so the test does see the coupling semantics
and is not trivially satisfied.

The run covers the first 1.5 s of the braking scenario (``scenarios/braking.toml``, 1 ms
step): braking starts at 1.0 s and the deceleration peaks at about 1.15 s, so the
interesting transient is included while the test stays a few seconds per master.

libcosimpy 0.0.6 quirk worked around below: ``time_series_real_samples`` trims its result
by the number of zero step numbers, so a request that includes step 0 silently loses its
last sample; samples are therefore read from step 1 on.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("libcosimpy", reason="libcosimpy is a test extra: pip install -e '.[test]'")

from fmpy import read_model_description
from libcosimpy.CosimEnums import CosimVariableType
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave

from cueing.cosim import CoSimulation
from cueing.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
STEP_NS = 1_000_000  # libcosim time is an integer number of nanoseconds: 1 ms
STEP = 1e-3
STOP = 1.5  # [s] braking onset at 1.0 s, peak deceleration ~1.15 s
N_STEPS = round(STOP / STEP)
ORDER = ("Vehicle", "Cueing", "Hexapod", "Platform")
DOFS = ("surge", "sway", "heave", "roll", "pitch", "yaw")

_TYPES = {
    "Real": CosimVariableType.REAL,
    "Integer": CosimVariableType.INTEGER,
    "Boolean": CosimVariableType.BOOLEAN,
    "String": CosimVariableType.STRING,
}


def _connections(mds: Mapping[str, Any]) -> list[tuple[str, Any, str, Any]]:
    """(source FMU, output variable, target FMU, input variable) by equal names."""
    producers = {
        v.name: (name, v)
        for name, md in mds.items()
        for v in md.modelVariables
        if v.causality == "output"
    }
    out = []
    for name, md in mds.items():
        for v in md.modelVariables:
            if v.causality == "input" and v.name in producers:
                src, sv = producers[v.name]
                if src != name:
                    out.append((src, sv, name, v))
    return out


def _hops(mds: Mapping[str, Any]) -> dict[str, int]:
    """Connections on the longest path from a source FMU: the libcosim delay in steps."""
    deps = {n: {c[0] for c in _connections(mds) if c[2] == n} for n in mds}
    hops: dict[str, int] = {}
    while len(hops) < len(deps):
        ready = [n for n, d in deps.items() if n not in hops and d <= hops.keys()]
        assert ready, "algebraic loop"
        for n in ready:
            hops[n] = max((hops[d] + 1 for d in deps[n]), default=0)
    return hops


def _set_initial(execution: CosimExecution, index: int, var: Any, value: Any) -> None:
    vr = var.valueReference
    if var.type == "Real":
        ok = execution.real_initial_value(index, vr, float(value))
    elif var.type in ("Integer", "Enumeration"):
        ok = execution.integer_initial_value(index, vr, int(value))
    elif var.type == "Boolean":
        ok = execution.boolean_initial_value(index, vr, bool(value))
    else:
        ok = execution.string_initial_value(index, vr, str(value))
    assert ok, f"libcosim refused {var.name}={value!r}"


def run_libcosim(
    fmus: Mapping[str, Path], parameters: Mapping[str, Mapping[str, Any]], n_steps: int
) -> dict[str, np.ndarray]:
    """Run the FMUs in libcosim; return ``time`` and every Real/Integer output, steps 0..n."""
    mds = {name: read_model_description(str(fmus[name])) for name in ORDER}
    execution = CosimExecution.from_step_size(STEP_NS)
    slaves = []  # keep the local slaves alive as long as the execution
    index: dict[str, int] = {}
    for name in ORDER:
        slave = CosimLocalSlave(fmu_path=str(fmus[name]), instance_name=name)
        slaves.append(slave)
        index[name] = execution.add_local_slave(slave)
        assert index[name] >= 0, f"libcosim could not add {name}"
    assert execution.num_slaves() == len(ORDER)

    for src, out, dst, inp in _connections(mds):
        assert out.type == inp.type == "Real", f"{inp.name}: only Real connections expected"
        rc = execution.connect_real_variables(
            index[src], out.valueReference, index[dst], inp.valueReference
        )
        assert rc == 0, f"connect {src}.{out.name} -> {dst}.{inp.name} failed"

    for name, values in parameters.items():
        by_name = {v.name: v for v in mds[name].modelVariables}
        for pname, value in values.items():
            _set_initial(execution, index[name], by_name[pname], value)

    return observe_outputs(execution, index, mds, n_steps)


def observe_outputs(
    execution: CosimExecution, index: Mapping[str, int], mds: Mapping[str, Any], n_steps: int
) -> dict[str, np.ndarray]:
    """Observe every Real/Integer output of the FMUs ``index`` names (instance -> slave
    index, ``mds`` their model descriptions), run ``n_steps`` steps and return ``time`` and
    each output at steps 0..n."""
    observer = CosimObserver.create_time_series()
    assert execution.add_observer(observer)
    observed = [
        (name, v)
        for name in index
        for v in mds[name].modelVariables
        if v.causality == "output" and v.type in ("Real", "Integer")
    ]
    for name, v in observed:
        assert observer.start_time_series(index[name], v.valueReference, _TYPES[v.type])

    assert execution.step(n_steps), "libcosim execution failed"
    status = execution.status()
    assert status.current_time == n_steps * STEP_NS

    result: dict[str, np.ndarray] = {}
    for name, v in observed:
        read = (
            observer.time_series_real_samples
            if v.type == "Real"
            else observer.time_series_integer_samples
        )
        # step 0 on its own, then steps 1..n (see the module docstring for why)
        t0, s0, x0 = read(index[name], v.valueReference, from_step=0, sample_count=2)
        t, s, x = read(index[name], v.valueReference, from_step=1, sample_count=n_steps)
        assert list(s0) == [0] and list(s) == list(range(1, n_steps + 1)), v.name
        result.setdefault("time", np.array(t0 + t, dtype=np.int64) * 1e-9)
        result[v.name] = np.array(x0 + x, dtype=float)
    return result


@pytest.fixture(scope="module")
def scenario_parameters() -> dict[str, dict[str, Any]]:
    scenario = load_scenario(ROOT / "scenarios" / "braking.toml")
    assert scenario.step_size == STEP
    return {k: v for k, v in scenario.parameters.items() if v}


@pytest.fixture(scope="module")
def model_descriptions(fmus: dict[str, Path]) -> dict[str, Any]:
    return {name: read_model_description(str(fmus[name])) for name in ORDER}


@pytest.fixture(scope="module")
def libcosim_result(fmus, scenario_parameters) -> dict[str, np.ndarray]:
    return run_libcosim(fmus, scenario_parameters, N_STEPS)


@pytest.fixture(scope="module")
def fmpy_result(fmus, scenario_parameters) -> np.ndarray:
    return CoSimulation(fmus, scenario_parameters, step_size=STEP, stop_time=STOP).run()


def test_every_input_is_connected_as_in_our_master(fmus, model_descriptions, scenario_parameters):
    derived = {(s, i.name, d) for s, _, d, i in _connections(model_descriptions)}
    ours = CoSimulation(fmus, scenario_parameters, step_size=STEP, stop_time=STOP)
    assert derived == {(c.source, c.variable, c.target) for c in ours.connections}
    n_inputs = sum(
        v.causality == "input" for md in model_descriptions.values() for v in md.modelVariables
    )
    assert len(derived) == n_inputs  # every input is fed (42 today: 6 car, 18 demand, 18 legs)
    assert _hops(model_descriptions) == {"Vehicle": 0, "Cueing": 1, "Hexapod": 2, "Platform": 3}


def test_libcosim_runs_the_braking_chain(libcosim_result):
    r = libcosim_result
    t = r["time"]
    assert len(t) == N_STEPS + 1
    np.testing.assert_array_equal(np.round(t / STEP).astype(int), np.arange(N_STEPS + 1))

    k = np.arange(N_STEPS + 1)
    cruise = k <= round(1.0 / STEP)  # the brake point of the manoeuvre is t = 1.0 s
    fx = r["car.specific_force.x"]
    assert np.all(fx[cruise] == 0.0)  # constant speed before the brake point
    assert np.all(fx[~cruise] < 0.0)
    assert fx.min() < -30.0  # ~4.5 g peak deceleration of the F1 manoeuvre

    # every stage of the chain responds, the platform really moves
    surge = r["demand.pose.surge"]
    assert np.all(surge[cruise] == 0.0)
    assert surge.min() < -0.05  # [m] forward braking -> platform surges backwards
    legs = r["leg_length_demand[1]"]
    assert np.ptp(legs) > 0.003  # [m] (about 7 mm by t = 1.5 s)
    assert np.all(np.isfinite(legs)) and np.all(legs > 0.0)
    pose = r["platform.pose.surge"]
    assert pose.min() < -0.05
    assert np.abs(r["cab.specific_force.x"]).max() > 0.5  # [m/s2] the cab feels the cue


def test_libcosim_equals_our_master_delayed_one_step_per_connection(
    libcosim_result, fmpy_result, model_descriptions
):
    """libcosim[k] == cueing.cosim[k - d] for all 112 Real/Integer outputs, to rounding.

    Why not bitwise: the Vehicle FMU has no inputs but samples its manoeuvre by linear
    interpolation at the communication time the master passes to ``doStep``
    (``Motion.sample(self.time)``). libcosim passes ``k * 1e6 ns`` converted to seconds,
    our master ``start + k * h``; the two doubles differ by an ulp at some steps, so the
    vehicle outputs differ by ~1e-15 of their magnitude (5e-14 m/s2 on f_x, measured). The
    rest of the chain is time-invariant and bitwise shift-invariant (an extra at-rest step
    leaves the cueing filters exactly at rest), so this ulp perturbation is all that
    propagates; each finite-difference derivative (pose -> velocity -> acceleration, at
    1/dt = 1e3) amplifies it, giving ~1e-15 on poses and leg lengths, ~1e-13 on rates and
    ~1e-12 on accelerations (measured, relative to the signal's peak).

    Tolerance: 1e-9 of the signal's peak magnitude, the bound for an ulp-level input
    perturbation seen through two 1/dt amplifications (1e-15 * 1e3 * 1e3), and ~1e6 times
    smaller than the one-step-shift mismatch of the negative control below (>= 1e-3).
    Signals that are numerically zero in straight-line braking (sway, roll, yaw
    accelerations: ~3e-13 rounding noise) get a magnitude floor of 1e-2 SI units; the
    worst case, platform.acceleration.yaw, is then 3.5e-11, 30x inside the tolerance.
    """
    hops = _hops(model_descriptions)
    lc, ref = libcosim_result, fmpy_result
    worst: dict[str, tuple[float, str]] = {}
    checked = 0
    for name in ORDER:
        d = hops[name]
        for v in model_descriptions[name].modelVariables:
            if v.causality != "output" or v.type not in ("Real", "Integer"):
                continue
            a = lc[v.name][d:]
            b = np.asarray(ref[v.name], dtype=float)[: N_STEPS + 1 - d]
            err = np.abs(a - b).max() / max(np.abs(b).max(), 1e-2)
            worst[name] = max(worst.get(name, (0.0, "")), (err, v.name))
            assert err <= 1e-9, f"{name}.{v.name} (delay {d} steps): relative difference {err:.3g}"
            checked += 1
    assert checked >= 100  # all Real and Integer outputs of the four FMUs (112 today)
    print("libcosim vs cueing.cosim shifted by d steps, worst relative difference:")
    for name, (err, var) in worst.items():
        print(f"  {name} (d={hops[name]}): {err:.3g} ({var})")


@pytest.mark.parametrize(
    ("variable", "delay"),
    [
        ("car.specific_force.x", 0),
        ("demand.pose.surge", 1),
        ("leg_length_demand[1]", 2),
        ("platform.pose.surge", 3),
        ("cab.specific_force.x", 3),
    ],
)
def test_delay_is_exactly_the_number_of_connections(libcosim_result, fmpy_result, variable, delay):
    """Negative control: only the predicted shift matches; the others are clearly off."""
    a = libcosim_result[variable]
    b = np.asarray(fmpy_result[variable], dtype=float)
    scale = np.ptp(b)  # range, not magnitude: leg lengths sit on a 0.247 m offset
    assert scale > 0.0
    errors = {}
    for shift in range(5):
        errors[shift] = np.abs(a[shift:] - b[: len(b) - shift]).max() / scale
    best = min(errors, key=errors.__getitem__)
    assert best == delay, errors
    wrong = min(e for s, e in errors.items() if s != delay)
    # a 1 ms shift of a signal changing on a ~0.1 s time scale is ~1e-2 of its range
    # (measured 3e-3 .. 4e-2), while the right shift matches to rounding (< 1e-9)
    assert wrong > 1e-3, errors
    assert errors[delay] < 1e-9, errors


def test_fault_burst_runs_to_the_stop_time_in_libcosim(fmus: dict[str, Path]) -> None:
    """A 50 ms NaN burst in ``car.specific_force.x`` (set by a libcosim override after 1 s
    of a 3 m/s² surge cue): the Cueing FMU's doStep returns fmi2Warning, libcosim steps on
    to the stop time (a Discard would have ended its execution) and the demand is back at
    neutral (within 1e-6, 6 s after the fault: tests/test_fault_mode.py)."""
    from libcosimpy.CosimManipulator import CosimManipulator

    md = read_model_description(str(fmus["Cueing"]))
    by_name = {v.name: v for v in md.modelVariables}
    execution = CosimExecution.from_step_size(STEP_NS)
    slave = CosimLocalSlave(fmu_path=str(fmus["Cueing"]), instance_name="Cueing")
    index = execution.add_local_slave(slave)
    assert index >= 0
    fx = by_name["car.specific_force.x"].valueReference
    _set_initial(execution, index, by_name["car.specific_force.x"], 3.0)
    manipulator = CosimManipulator.create_override()
    assert execution.add_manipulator(manipulator)
    observer = CosimObserver.create_last_value()
    assert execution.add_observer(observer)
    pose_vrs = [by_name[f"demand.pose.{d}"].valueReference for d in DOFS]

    assert execution.step(1000), "libcosim execution failed before the fault"
    away = observer.last_real_values(index, pose_vrs)
    assert max(abs(x) for x in away) > 1e-3  # the platform is away from neutral
    assert manipulator.slave_real_values(index, [fx], [float("nan")])
    assert execution.step(50), "libcosim stopped at the fault (fmi2Discard or worse)"
    fault = observer.last_integer_values(index, [by_name["fault.code"].valueReference])
    assert fault == [1]
    assert manipulator.slave_real_values(index, [fx], [3.0])
    assert execution.step(6450), "libcosim stopped after the fault"
    assert execution.status().current_time == 7500 * STEP_NS
    np.testing.assert_allclose(observer.last_real_values(index, pose_vrs), 0.0, atol=1e-6)
