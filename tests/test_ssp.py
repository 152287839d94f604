"""The ``.ssp`` of the FMU chain (``cueing ssp``) in two SSP readers: fmpy and libcosim.

One archive, written by :func:`cueing.ssp.write_ssp` for a braking scenario with
non-default parameters of every type and every FMU (Real, Integer, Boolean; the
``[hexapod]`` table feeds three FMUs), is run by

* fmpy's SSP runner (``fmpy.ssp.simulation.simulate_ssp``, through
  :func:`cueing.ssp.simulate_ssp_fmpy`, which passes the external ``.ssv`` as fmpy parses
  it: fmpy applies no binding of the SSD by itself), and
* libcosim (``libcosimpy.CosimExecution.from_ssp_file``: the SSD's connections, the
  components' inline parameter sets and the OSP step-size annotation),

and both are compared with our master (:class:`cueing.cosim.CoSimulation`, which takes
the scenario's parameters directly, not from the ``.ssp``).

Coupling semantics (read from fmpy 0.3.32's ``fmpy/ssp/simulation.py`` and libcosim's
fixed-step algorithm; see also ``tests/test_libcosim.py``):

* **our master**: Gauss-Seidel, Vehicle -> Cueing -> Hexapod -> Platform in one step, no
  delay.
* **libcosim**: Jacobi: every FMU steps from the upstream outputs at ``t_k``; one step of
  delay per connection; connected inputs start at the upstream initial outputs.
* **fmpy SSP**: Jacobi as well, but every connection value starts at ``0.0`` (the
  connectors are initialised to ``0.0`` and inputs are not set before the first step),
  so in the first step the Cueing FMU sees no gravity (``car.specific_force.z`` = 0
  instead of 9.80665 m/s²) and the Platform a leg demand of 0 m instead of 0.247 m: a
  real transient (heave, leg lengths), not a round-off effect. fmpy also labels the row
  of step ``k`` with the step's start time ``t_k`` although it holds the outputs at
  ``t_{k+1}``, and has no row for the initial state.

So each reader is compared at its own semantics, which our master reproduces
(``coupling="jacobi"`` / ``"jacobi-zero-start"``), to round-off; and libcosim is
compared with our default (Gauss-Seidel) run through the exact one-step-per-connection
shift of ``tests/test_libcosim.py``. A negative control shows that fmpy's zero start
really changes the results (so the zero-start comparison is not trivially satisfied).

Stop time 1.5 s with braking from 0.5 s: the onset and peak deceleration are inside.
"""

from __future__ import annotations

import io
import os
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cueing.cli import main
from cueing.cosim import CoSimulation
from cueing.scenario import Scenario, load_scenario
from cueing.ssp import (
    NS,
    fmpy_parameter_set,
    read_default_experiment,
    simulate_ssp_fmpy,
    write_ssp,
)

ROOT = Path(__file__).resolve().parent.parent
ORDER = ("Vehicle", "Cueing", "Hexapod", "Platform")
STEP = 1e-3
STOP = 1.5
N_STEPS = round(STOP / STEP)

SCENARIO_TOML = """\
[scenario]
name = "braking_ssp"
description = "Braking with non-default parameters of every type, for the SSP test"
step_size = 0.001
stop_time = 1.5

[vehicle]
source = "braking"
braking.initial_speed = 75.0   # Real
braking.cruise_time = 0.5

[cueing]
algorithm = "classical"
classical.surge_gain = 0.2
classical.enable_tilt = false  # Boolean (fmpy: passed as 0.0)
classical.pitch_order = 1      # Integer (no pitch rate in straight braking: applied, unseen)

[hexapod]
neutral_height = 0.32          # Cueing, Hexapod and Platform

[platform]
servo.bandwidth = 8.0
"""


def _params(scenario: Scenario) -> dict[str, dict[str, Any]]:
    return {k: v for k, v in scenario.parameters.items() if v}


@pytest.fixture(scope="module")
def scenario(tmp_path_factory: pytest.TempPathFactory) -> Scenario:
    path = tmp_path_factory.mktemp("scenario") / "braking_ssp.toml"
    path.write_text(SCENARIO_TOML)
    return load_scenario(path)


@pytest.fixture(scope="module")
def ssp(scenario, fmus, tmp_path_factory) -> Path:
    return write_ssp(scenario, fmus, tmp_path_factory.mktemp("ssp") / "braking_ssp.ssp")


def _ours(fmus, scenario, coupling: str) -> np.ndarray:
    sim = CoSimulation(fmus, _params(scenario), step_size=STEP, stop_time=STOP, coupling=coupling)
    return sim.run()


@pytest.fixture(scope="module")
def ours(fmus, scenario) -> dict[str, np.ndarray]:
    """Our master at its own and at the two readers' coupling semantics."""
    return {c: _ours(fmus, scenario, c) for c in ("gauss-seidel", "jacobi", "jacobi-zero-start")}


# ---------------------------------------------------------------- libcosim
@contextmanager
def _stderr_to(path: Path) -> Iterator[None]:
    """Redirect file descriptor 2 (libcosim logs from C++) into ``path``."""
    saved = os.dup(2)
    with open(path, "wb") as f:
        os.dup2(f.fileno(), 2)
    try:
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def run_libcosim_ssp(ssp: Path, log: Path) -> dict[str, np.ndarray]:
    """Load the .ssp in libcosim with its DefaultExperiment step; all Real/Integer outputs."""
    pytest.importorskip("libcosimpy", reason="libcosimpy is a test extra")
    from fmpy import read_model_description
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from test_libcosim import observe_outputs

    with zipfile.ZipFile(ssp) as zf:
        mds = {n: read_model_description(io.BytesIO(zf.read(f"resources/{n}.fmu"))) for n in ORDER}
    log_output_level(CosimLogLevel.WARNING)
    with _stderr_to(log):
        execution = CosimExecution.from_ssp_file(str(ssp))  # step from the OSP annotation
        assert execution.num_slaves() == len(ORDER)
        index = {n: execution.slave_index_from_instance_name(n) for n in ORDER}
        result = observe_outputs(execution, index, mds, N_STEPS)
        # Free the execution (it unloads the FMU binaries) while this interpreter is
        # fully alive: left to interpreter shutdown, the unload corrupts the heap.
        del execution
    return result


@pytest.fixture(scope="module")
def libcosim_result(ssp, tmp_path_factory) -> tuple[dict[str, np.ndarray], str]:
    log = tmp_path_factory.mktemp("libcosim") / "stderr.txt"
    result = run_libcosim_ssp(ssp, log)
    return result, log.read_text(errors="replace")


@pytest.fixture(scope="module")
def fmpy_result(ssp) -> np.ndarray:
    return simulate_ssp_fmpy(ssp)


# ---------------------------------------------------------------- structure
def _ssd(ssp: Path) -> ET.Element:
    with zipfile.ZipFile(ssp) as zf:
        return ET.fromstring(zf.read("SystemStructure.ssd"))


def test_ssd_has_what_both_readers_need(ssp, fmus, scenario):
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(ssp), validate=True)  # fmpy validates against the SSP 1.0 schema
    assert [c.name for c in ssd.system.elements] == list(ORDER)

    root = _ssd(ssp)
    system = root.find("ssd:System", NS)
    assert system is not None
    sim = CoSimulation(fmus, _params(scenario), step_size=STEP, stop_time=STOP)
    # every connection of our master, and each with the four attributes libcosim requires
    conns = system.findall("ssd:Connections/ssd:Connection", NS)
    keys = ("startElement", "startConnector", "endElement", "endConnector")
    assert all(all(c.get(k) for k in keys) for c in conns)
    listed = [tuple(c.get(k) for k in keys) for c in conns]
    assert listed == [(c.source, c.variable, c.target, c.variable) for c in sim.connections]
    # every FMU input is fed (7 car signals, 18 demand signals, 18 leg demands today)
    assert len(listed) == sum(len(i.inputs) for i in sim.instances.values()) == 43

    types = {f"{{{NS['ssc']}}}{t}" for t in ("Real", "Integer", "Boolean", "String")}
    fed = {(c[2], c[3]) for c in listed}
    for comp in system.findall("ssd:Elements/ssd:Component", NS):
        name = comp.get("name")
        assert comp.get("source") == f"resources/{name}.fmu"
        connectors = comp.findall("ssd:Connectors/ssd:Connector", NS)
        for c in connectors:
            # libcosim: every connector typed; fmpy: every input connector connected
            assert len(c) == 1 and c[0].tag in types, (name, c.get("name"))
            if c.get("kind") == "input":
                assert (name, c.get("name")) in fed
        outputs = {c.get("name") for c in connectors if c.get("kind") == "output"}
        assert outputs == set(sim.instances[name].outputs)

    exp = read_default_experiment(ssp)
    assert (exp.start_time, exp.stop_time, exp.step_size) == (0.0, STOP, STEP)
    with zipfile.ZipFile(ssp) as zf:
        names = zf.namelist()
        for n in ORDER:  # the archived FMUs are the very files given
            assert zf.read(f"resources/{n}.fmu") == Path(fmus[n]).read_bytes()
    assert "resources/braking_ssp.ssv" in names


def test_inline_and_external_parameter_bindings_agree(ssp, scenario):
    """The components' inline sets (libcosim) and the system's external .ssv (fmpy) carry
    exactly the scenario's parameters, with round-trip exact values."""
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(ssp))
    external = {
        p.name: (p.type, p.value)
        for b in ssd.system.parameterBindings
        for s in b.parameterValues
        for p in s.parameters
    }
    inline = {
        f"{c.name}.{p.name}": (p.type, p.value)
        for c in ssd.system.elements
        for b in c.parameterBindings
        for s in b.parameterValues
        for p in s.parameters
    }
    assert inline == external
    expected = {f"{c}.{k}": v for c, values in _params(scenario).items() for k, v in values.items()}
    assert set(external) == set(expected)
    for name, value in expected.items():
        vtype, text = external[name]
        if isinstance(value, bool):
            assert (vtype, text) == ("Boolean", "true" if value else "false")
        elif isinstance(value, str):
            assert (vtype, text) == ("String", value)
        elif vtype == "Integer":
            assert int(text) == value
        else:
            assert vtype == "Real" and float(text) == value  # bit-identical after parsing
    assert external["Hexapod.hexapod.neutral_height"] == ("Real", "0.32")
    assert external["Platform.hexapod.neutral_height"] == ("Real", "0.32")

    # what fmpy's runner gets: Strings equal to the FMU start values are left out (fmpy
    # cannot set Strings), Booleans become 0.0/1.0 (fmpy tests ``value != 0.0``)
    fmpy_set = {p.name: p.value for p in fmpy_parameter_set(ssp).parameters}
    assert "Vehicle.source" not in fmpy_set and "Cueing.algorithm" not in fmpy_set
    assert fmpy_set["Cueing.classical.enable_tilt"] == 0.0
    assert float(fmpy_set["Platform.servo.bandwidth"]) == 8.0


def test_fmpy_runner_refuses_a_string_it_cannot_set(scenario, fmus, tmp_path):
    from cueing.ssp import SSPError

    params = {k: dict(v) for k, v in scenario.parameters.items()}
    params["Cueing"]["algorithm"] = "lqg"
    changed = Scenario(name="lqg", path=None, step_size=STEP, stop_time=STOP, parameters=params)
    ssp = write_ssp(changed, fmus, tmp_path / "lqg.ssp")
    with pytest.raises(SSPError, match=r"Cueing\.algorithm = 'lqg'.*String"):
        fmpy_parameter_set(ssp)


def test_bad_parameter_value_is_named(scenario, fmus, tmp_path):
    from cueing.ssp import SSPError

    params = {k: dict(v) for k, v in scenario.parameters.items()}
    params["Platform"]["servo.bandwidth"] = "fast"
    bad = Scenario(name="bad", path=None, step_size=STEP, stop_time=STOP, parameters=params)
    with pytest.raises(SSPError, match=r"Platform\.servo\.bandwidth: got 'fast'"):
        write_ssp(bad, fmus, tmp_path / "bad.ssp")
    assert not (tmp_path / "bad.ssp").exists()


def test_cli_writes_the_default_scenario_ssp(fmu_dir, tmp_path):
    out = tmp_path / "braking.ssp"
    assert main(["ssp", "--out", str(out), "--fmu-dir", str(fmu_dir)]) == 0
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(out), validate=True)
    assert ssd.name == "braking"
    exp = read_default_experiment(out)
    assert exp.step_size == 1e-3 and exp.stop_time == pytest.approx(6.465)  # Vehicle default
    # reproducible archive: the same inputs give the same bytes
    again = tmp_path / "again.ssp"
    assert main(["ssp", "--out", str(again), "--fmu-dir", str(fmu_dir)]) == 0
    assert again.read_bytes() == out.read_bytes()


# ---------------------------------------------------------------- results
def _rel(a: np.ndarray, b: np.ndarray) -> float:
    """Largest difference relative to the signal's peak (floor 1e-2 SI units, as in
    test_libcosim.py, for signals that are numerically zero in straight-line braking)."""
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-2))


def _outputs(result: Mapping[str, Any] | np.ndarray, fmus) -> list[tuple[str, str]]:
    from fmpy import read_model_description

    out = []
    for n in ORDER:
        for v in read_model_description(str(fmus[n])).modelVariables:
            if v.causality == "output" and v.type in ("Real", "Integer"):
                out.append((n, v.name))
    return out


def test_fmpy_ssp_equals_our_master_at_fmpys_semantics(fmpy_result, ours, fmus):
    """fmpy SSP row k == our jacobi-zero-start row k + 1, for every output.

    Measured: bit-identical for all 117 Real/Integer outputs. Asserted to 1e-12 of
    the peak: fmpy passes the accumulated ``time += h`` to ``doStep`` where we pass
    ``k*h`` (they differ by up to ~1e-13 s by t = 1.5 s); the FMUs step on their own
    ``dt`` sub-step clock, so this does not show, but the tolerance leaves room for it.
    """
    f = fmpy_result
    ref = ours["jacobi-zero-start"]
    assert len(f) == N_STEPS  # no row for the initial state
    np.testing.assert_allclose(f["time"], ref["time"][:-1], rtol=0, atol=1e-12)  # t_k labels
    worst, same = (0.0, ""), 0
    for comp, var in _outputs(f, fmus):
        a = np.asarray(f[f"{comp}.{var}"], dtype=float)
        b = np.asarray(ref[var], dtype=float)[1:]
        err = _rel(a, b)
        worst = max(worst, (err, var))
        same += bool(np.array_equal(a, b))
        assert err <= 1e-12, f"{comp}.{var}: {err:.3g}"
    print(f"fmpy SSP vs cueing.cosim(jacobi-zero-start): worst {worst[0]:.3g}, {same} bitwise")


def test_fmpys_zero_start_is_a_real_difference(fmpy_result, ours):
    """Negative control: against our Jacobi run with proper initial inputs (libcosim's
    semantics) fmpy's result is clearly off, first of all in heave (no gravity in the
    first step) and in the platform legs (0 m leg demand in the first step)."""
    ref = ours["jacobi"]
    heave = _rel(
        fmpy_result["Cueing.demand.acceleration.heave"], ref["demand.acceleration.heave"][1:]
    )
    legs = _rel(fmpy_result["Platform.platform.leg_length[1]"], ref["platform.leg_length[1]"][1:])
    assert heave > 1e-2 and legs > 1e-4, (heave, legs)


def test_libcosim_ssp_equals_our_master_at_libcosims_semantics(libcosim_result, ours, fmus):
    """libcosim (from the .ssp) == our jacobi run, every output, every step.

    Measured: bit-identical for all 117 outputs. Asserted to 1e-12 of the peak, room for
    the ulp-level difference of the communication times that test_libcosim.py measured
    (libcosim: integer nanoseconds converted to seconds, ours ``k*h``).
    """
    lc, log = libcosim_result
    assert "SSP parameter set" not in log, log  # libcosim only warns if a binding fails
    ref = ours["jacobi"]
    worst, same = (0.0, ""), 0
    for _, var in _outputs(lc, fmus):
        err = _rel(lc[var], np.asarray(ref[var], dtype=float))
        worst = max(worst, (err, var))
        same += bool(np.array_equal(lc[var], np.asarray(ref[var], dtype=float)))
        assert err <= 1e-12, f"{var}: {err:.3g}"
    print(f"libcosim SSP vs cueing.cosim(jacobi): worst {worst[0]:.3g}, {same} bitwise")


def test_libcosim_ssp_equals_our_runner_delayed_one_step_per_connection(
    libcosim_result, ours, fmus
):
    """libcosim[k] == our Gauss-Seidel run[k - d], d = connections from the Vehicle
    (0, 1, 2), to 1e-9 of the peak: the relation and tolerance of test_libcosim.py, here
    with the parameters coming from the .ssp's bindings.

    Not for the Platform with this scenario: it sets its servo state at
    ``exitInitializationMode`` from its leg-demand inputs, which libcosim (like fmpy's
    runner) does not set during initialisation, so they hold their modelDescription start
    values, the neutral leg lengths of the *default* geometry (0.2469 m), while our master
    passes the Hexapod's neutral legs of the scenario's geometry (0.2525 m with
    ``neutral_height = 0.32``): the Platform then starts at its own neutral pose (it started
    6.7 mm low before that fix), but its first samples see other inputs. With the default
    geometry (tests/test_libcosim.py) the two
    coincide. The Platform's libcosim run is checked exactly against our master at
    libcosim's semantics in the test above.
    """
    lc, _ = libcosim_result
    ref = ours["gauss-seidel"]
    hops = {"Vehicle": 0, "Cueing": 1, "Hexapod": 2}
    worst, same = (0.0, ""), 0
    for comp, var in _outputs(lc, fmus):
        if comp not in hops:
            continue
        d = hops[comp]
        a, b = lc[var][d:], np.asarray(ref[var], dtype=float)[: N_STEPS + 1 - d]
        err = _rel(a, b)
        worst = max(worst, (err, var))
        same += bool(np.array_equal(a, b))
        assert err <= 1e-9, f"{comp}.{var} (delay {d}): {err:.3g}"
    print(f"libcosim SSP vs cueing.cosim (shift d): worst {worst[0]:.3g}, {same} bitwise")
    # the Platform's initial-state difference described above, measured
    start = lc["platform.pose.heave"][0]
    assert ref["platform.pose.heave"][0] == 0.0
    # starts at its own neutral pose although libcosim leaves its leg inputs at their start
    # values through initialisation (fixed in platform_slave; it was 6.7 mm low: the default
    # minus the scenario's neutral height)
    assert start == pytest.approx(0.0, abs=1e-12)


def test_the_bound_parameters_take_effect(libcosim_result, fmpy_result, fmus):
    """The readers' agreement with our master (which takes the parameters directly) means
    the bindings were applied only if the parameters change the results: check that."""
    lc, _ = libcosim_result
    assert lc["car.speed"][0] == 75.0  # braking.initial_speed (default 83.33 m/s)
    assert fmpy_result["Vehicle.car.speed"][0] == 75.0
    assert np.all(lc["car.specific_force.x"][: round(0.5 / STEP) + 1] == 0.0)  # cruise 0.5 s
    assert lc["car.specific_force.x"][round(0.6 / STEP)] < -5.0
    default = CoSimulation(
        fmus,
        {"Vehicle": {"braking.initial_speed": 75.0, "braking.cruise_time": 0.5}},
        step_size=STEP,
        stop_time=STOP,
        coupling="jacobi",
    ).run()
    # with tilt the sustained deceleration is held by a sustained pitch (2.8 deg by 1.5 s);
    # without it only a transient remains that has washed out by then
    assert default["demand.pose.pitch"][-1] > 0.04
    assert abs(lc["demand.pose.pitch"][-1]) < 1e-6
    # neutral_height 0.32 m (default 0.3133 m) lengthens the legs at rest
    assert lc["leg_length_demand[1]"][0] > default["leg_length_demand[1]"][0] + 5e-3
    # the Platform applies it too: it starts at the default legs (see the shift test) but
    # settles about the scenario's neutral pose (heave 0 about 0.32 m, not +6.7 mm)
    assert lc["platform.leg_length[1]"][-1] > default["platform.leg_length[1]"][-1] + 4e-3
    assert abs(lc["platform.pose.heave"][-1]) < 1e-4
    # surge_gain 0.2 (default 0.15) scales the surge demand
    assert np.abs(lc["demand.pose.surge"]).max() > 1.2 * np.abs(default["demand.pose.surge"]).max()

    # servo.bandwidth (8 Hz) and pitch_order (1) have no effect that this check could
    # separate from the others; that they were applied (not only parsed) is covered by the
    # exact agreement above and by libcosim's log (it warns when it cannot apply a
    # parameter) and fmpy's setReal/setInteger status (it raises).


def test_ssp_log_is_clean(libcosim_result):
    _, log = libcosim_result
    assert "error" not in log.lower(), log


def test_unknown_coupling_is_refused(fmus):
    from cueing.cosim import CosimError

    with pytest.raises(CosimError, match=r"coupling: got 'gauss'"):
        CoSimulation(fmus, coupling="gauss")
