"""The FMU chain in a plain C host: no Python process, no environment variables.

``tests/c_host/fmi2_host.c`` is a minimal FMI 2.0 co-simulation master in C. It is
compiled here with the system C compiler and run with an *empty* environment (no
``PYTHONPATH``, ``PYTHONHOME``, ``VIRTUAL_ENV``, ``LD_LIBRARY_PATH``, not even ``PATH``),
so everything the FMUs need comes from the FMUs themselves: the shim binary loads libpython
with global symbol scope, pythonfmu's interpreter starts from the base installation and the
slaves put the build environment's site-packages on ``sys.path``
(``fmu_common.use_build_environment``).

The C host reads a description of the chain of ``scenarios/braking.toml`` written here from
:class:`cueing.cosim.CoSimulation` itself (the same connections, stepping order,
parameter values and value references as our fmpy master, with the same Gauss-Seidel
semantics), writes every output to CSV with ``%.17g`` and is compared with
``CoSimulation.run()`` on the same FMUs. The two masters evaluate the same floating-point
expressions for the communication points (``start + k * h``) and pass the same doubles, and
the FMUs' Python code is the same, so the expected difference is zero; the issue's bound
1e-12 is asserted (absolute, on outputs of order 1..100 in SI units).

The test covers the first 1.5 s (braking onset at 1.0 s, peak deceleration about 1.15 s) so
that it stays a few seconds. Run the whole default scenario by hand with
``python tests/test_c_host.py`` (prints the largest difference).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
HOST_SOURCE = ROOT / "tests" / "c_host" / "fmi2_host.c"
STOP = 1.5  # [s]
TOLERANCE = 1e-12  # issue 5, "matches fmpy within 1e-12"

DOFS = ("surge", "sway", "heave", "roll", "pitch", "yaw")

_KIND = {"Real": "R", "Integer": "I", "Boolean": "B", "String": "S"}


def _value_text(kind: str, value: Any) -> str:
    if kind == "R":
        return repr(float(value))  # shortest round-trip form: strtod reads it exactly
    if kind == "I":
        return str(int(value))
    if kind == "B":
        return "1" if value else "0"
    return str(value)


def write_description(sim: Any, unzipdirs: Mapping[str, Path], path: Path) -> None:
    """The C host's description of ``sim`` (a :class:`cueing.cosim.CoSimulation`)."""
    names = sim.output_names()
    slot = {n: i for i, n in enumerate(names)}
    lines = [f"time {sim.start_time!r} {sim.step_size!r} {sim.n_steps}"]
    for name in sim.order:
        md = sim.instances[name].model_description
        lines.append(f"fmu {name} {unzipdirs[name]} {md.coSimulation.modelIdentifier} {md.guid}")
    for name, values in sim.parameters.items():
        inst = sim.instances[name]
        for pname, value in values.items():
            var = inst.parameters[pname]
            kind = _KIND[var.type]
            lines.append(f"param {name} {kind} {var.valueReference} {_value_text(kind, value)}")
    fed = {(c.target, c.variable) for c in sim.connections}
    for name in sim.order:
        inst = sim.instances[name]
        for n, v in inst.inputs.items():
            if (name, n) in fed and v.type == "Real":
                lines.append(f"input {name} {v.valueReference} {slot[n]}")
        for n, v in inst.outputs.items():
            lines.append(f"output {name} {_KIND[v.type]} {v.valueReference} {slot[n]}")
    lines += [f"column {i} {n}" for i, n in enumerate(names)]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def compile_host(out: Path) -> Path:
    """Compile the C host into ``out`` with the system C compiler (as build_fmu.py finds it)."""
    sys.path.insert(0, str(ROOT))
    try:
        import build_fmu
    finally:
        sys.path.remove(str(ROOT))
    cc = build_fmu.c_compiler()
    if cc is None:
        pytest.skip("no C compiler (cc/gcc or $CC): cannot build the C host")
    exe = out / "fmi2_host"
    cmd = [
        cc,
        "-std=c99",
        "-O2",
        "-Wall",
        "-Werror",
        "-ffp-contract=off",  # the same roundings as Python for start + k*h
        f"-I{build_fmu.fmi2_headers()}",
        "-o",
        str(exe),
        str(HOST_SOURCE),
        "-ldl",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, f"{' '.join(cmd)}\n{proc.stderr}"
    return exe


def scenario_simulation(fmus: Mapping[str, Path], stop: float | None) -> Any:
    """CoSimulation of the default scenario (stop time ``stop``, or the scenario's own)."""
    from fmpy import read_model_description

    from cueing.cosim import CoSimulation
    from cueing.scenario import load_scenario

    scenario = load_scenario(ROOT / "scenarios" / "braking.toml")
    if stop is None:
        stop = scenario.stop_time
    if stop is None:
        stop = read_model_description(str(fmus["Vehicle"])).defaultExperiment.stopTime
    return CoSimulation(
        dict(fmus),
        parameters={k: v for k, v in scenario.parameters.items() if v},
        step_size=scenario.step_size,
        stop_time=float(stop),
        start_time=scenario.start_time,
    )


def run_c_host(
    exe: Path,
    sim: Any,
    fmus: Mapping[str, Path],
    work: Path,
    drop_environment: bool = False,
    move_environment: bool = False,
    env: Mapping[str, str] | None = None,
    extra_lines: list[str] | None = None,
    wrapper: list[str] | None = None,
) -> subprocess.CompletedProcess[str]:
    """Unzip the FMUs, describe ``sim`` and run the C host with an empty environment (or
    ``env``). ``drop_environment``: without the FMUs' record of their build environment;
    ``move_environment``: with a record naming an environment that does not exist (as on
    another machine); ``wrapper``: a command the host runs under (e.g. ``unshare``)."""
    unzipdirs = {}
    for name, fmu in fmus.items():
        d = work / name
        shutil.rmtree(d, ignore_errors=True)
        unzipdirs[name] = _unzip(fmu, d)
        record = d / "resources" / "python_env.json"
        if drop_environment:
            record.unlink()
        if move_environment:
            data = json.loads(record.read_text(encoding="utf-8"))
            data["prefix"] = str(work / "elsewhere")
            data["site_packages"] = [str(work / "elsewhere" / "site-packages")]
            record.write_text(json.dumps(data), encoding="utf-8")
    description = work / "chain.txt"
    write_description(sim, unzipdirs, description)
    if extra_lines:
        with description.open("a", encoding="utf-8") as f:
            f.write("\n".join(extra_lines) + "\n")
    return subprocess.run(
        [*(wrapper or []), str(exe), str(description), str(work / "result.csv")],
        env=dict(env or {}),  # {} is `env -i`: no PYTHONPATH, PYTHONHOME, VIRTUAL_ENV, PATH
        cwd=work,
        capture_output=True,
        text=True,
        timeout=600,
    )


def read_c_result(path: Path) -> tuple[list[str], np.ndarray]:
    with path.open(encoding="utf-8") as f:
        header = [h.strip('"') for h in f.readline().strip().split(",")]
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return header, data


def max_difference(names: list[str], data: np.ndarray, reference: np.ndarray) -> tuple[float, str]:
    worst, where = 0.0, ""
    for i, n in enumerate(names):
        d = float(np.max(np.abs(data[:, i] - reference[n].astype(float))))
        if d > worst or not where:
            worst, where = d, n
    return worst, where


def test_c_host_matches_fmpy(fmus: dict[str, Path], tmp_path: Path) -> None:
    exe = compile_host(tmp_path)
    sim = scenario_simulation(fmus, STOP)
    proc = run_c_host(exe, sim, fmus, tmp_path)
    assert proc.returncode == 0, f"C host failed ({proc.returncode}):\n{proc.stderr[-4000:]}"
    names, data = read_c_result(tmp_path / "result.csv")
    reference = sim.run()
    assert names == list(reference.dtype.names)
    assert data.shape == (sim.n_steps + 1, len(names))
    # Not a trivial comparison: the run has motion in it.
    assert np.max(np.abs(reference["car.specific_force.x"])) > 10.0
    assert np.max(np.abs(reference["platform.pose.surge"])) > 1e-3
    worst, where = max_difference(names, data, reference)
    assert worst <= TOLERANCE, f"C host vs fmpy: max |difference| {worst:g} in {where}"


def test_c_host_direct_step_is_bit_identical(fmus: dict[str, Path], tmp_path: Path) -> None:
    """The C host's chain with the shim's direct doStep (the default) and without it
    (CUEING_FMU_DIRECT_STEP=0, everything else the same): the same result file, byte for
    byte (every value written with %.17g)."""
    exe = compile_host(tmp_path)
    sim = scenario_simulation(fmus, STOP)
    texts = []
    for env in ({}, {"CUEING_FMU_DIRECT_STEP": "0"}):
        work = tmp_path / ("off" if env else "on")
        work.mkdir()
        proc = run_c_host(exe, sim, fmus, work, env=env)
        assert proc.returncode == 0, f"C host failed ({proc.returncode}):\n{proc.stderr[-4000:]}"
        texts.append((work / "result.csv").read_text(encoding="utf-8"))
    names, data = read_c_result(tmp_path / "on" / "result.csv")
    assert np.max(np.abs(data[:, names.index("platform.pose.surge")])) > 1e-3  # it moved
    assert texts[0] == texts[1]


def _unzip(fmu: Path, dest: Path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    for so in (dest / "binaries" / "linux64").glob("*.so"):
        so.chmod(0o755)
    return dest


@pytest.mark.parametrize("logging", ["1", "0"], ids=["logging_on", "logging_off"])
def test_bad_parameter_gives_fmi2_error_in_c_host(
    fmus: dict[str, Path], tmp_path: Path, logging: str
) -> None:
    """A bad parameter fails exitInitializationMode with fmi2Error (3), not fmi2Fatal (4),
    whether the host instantiates with logging on or off (the default of most hosts), and
    the host's logger receives the message naming the parameter and the allowed range
    (a message explaining an Error is passed on whatever the logging setting), without
    pythonfmu's "Fatal py exception" report of the same exception."""
    from cueing.cosim import CoSimulation

    exe = compile_host(tmp_path)
    one = {"Hexapod": fmus["Hexapod"]}
    sim = CoSimulation(one, parameters={"Hexapod": {"dt": -1e-3}}, step_size=1e-3, stop_time=0.01)
    proc = run_c_host(exe, sim, one, tmp_path, env={"FMI2_HOST_LOGGING": logging})
    assert proc.returncode == 2, proc.stderr
    assert "FAILED Hexapod fmi2ExitInitializationMode status=3" in proc.stderr, proc.stderr
    assert "parameter dt: got -0.001, expected a finite value > 0" in proc.stderr, proc.stderr
    assert "Fatal py exception" not in proc.stderr and "status=4" not in proc.stderr


@pytest.mark.parametrize("logging", ["1", "0"], ids=["logging_on", "logging_off"])
def test_fault_burst_runs_to_the_stop_time_in_c_host(
    fmus: dict[str, Path], tmp_path: Path, logging: str
) -> None:
    """A 50 ms NaN burst in ``car.specific_force.x`` (after 1 s of a 3 m/s² surge cue): the
    Cueing FMU enters its fault mode, that doStep returns fmi2Warning (once), the C host
    steps on to the stop time and the demand is back at neutral (triple pole at 0.5 Hz:
    6 s after the fault the pose is within 1e-6 of it, see tests/test_fault_mode.py)."""
    from cueing.cosim import CoSimulation

    exe = compile_host(tmp_path)
    one = {"Cueing": fmus["Cueing"]}
    sim = CoSimulation(one, step_size=1e-3, stop_time=7.5)
    vr = sim.instances["Cueing"].inputs["car.specific_force.x"].valueReference
    n = sim.n_steps
    lines = [
        f"force Cueing {vr} 0 1000 3.0",
        f"force Cueing {vr} 1000 1050 nan",
        f"force Cueing {vr} 1050 {n} 3.0",
    ]
    proc = run_c_host(
        exe, sim, one, tmp_path, env={"FMI2_HOST_LOGGING": logging}, extra_lines=lines
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    warnings = [ln for ln in proc.stderr.splitlines() if ln.startswith("WARNING")]
    assert warnings == ["WARNING Cueing fmi2DoStep t=1"], proc.stderr[-4000:]
    assert "non-finite input" in proc.stderr  # the fault's message, with logging off too
    names, data = read_c_result(tmp_path / "result.csv")
    col = {name: i for i, name in enumerate(names)}
    assert data.shape[0] == n + 1 and data[-1, 0] == pytest.approx(7.5, abs=1e-12)
    before = data[1000, [col[f"demand.pose.{d}"] for d in ("surge", "pitch")]]
    assert np.abs(before).max() > 1e-3  # the platform was away from neutral at the fault
    pose = data[-1, [col[f"demand.pose.{d}"] for d in DOFS]]
    np.testing.assert_allclose(pose, 0.0, atol=1e-6)
    assert data[-1, col["fault.code"]] == 1 and data[-1, col["fault.active"]] == 1


def test_without_the_recorded_environment_the_c_host_fails(
    fmus: dict[str, Path], tmp_path: Path
) -> None:
    """Negative control: without ``resources/python_env.json`` the interpreter started in
    the C host sees only the base installation, which (here) lacks python-control."""
    import sysconfig

    base_purelib = sysconfig.get_path("purelib", vars={"base": sys.base_prefix})
    if any((Path(base_purelib) / m).exists() for m in ("control", "casadi")):
        pytest.skip(f"the base installation {sys.base_prefix} has the FMUs' dependencies")
    from cueing.cosim import CoSimulation

    exe = compile_host(tmp_path)
    one = {"Cueing": fmus["Cueing"]}
    sim = CoSimulation(one, step_size=1e-3, stop_time=0.01)
    proc = run_c_host(exe, sim, one, tmp_path, drop_environment=True)
    assert proc.returncode == 2, proc.stderr
    assert "FAILED Cueing fmi2Instantiate" in proc.stderr, proc.stderr
    assert "this FMU needs the Python package(s) " in proc.stderr, proc.stderr
    assert "-m pip install -r " in proc.stderr and "requirements.txt" in proc.stderr


def test_environment_named_by_the_user_on_another_machine(
    fmus: dict[str, Path], tmp_path: Path
) -> None:
    """The recorded environment is missing (another machine): the FMU fails with the base
    installation alone, and runs once ``CUEING_FMU_PYTHON_ENV`` names an environment."""
    import sysconfig

    from cueing.cosim import CoSimulation

    base_purelib = sysconfig.get_path("purelib", vars={"base": sys.base_prefix})
    if any((Path(base_purelib) / m).exists() for m in ("control", "casadi")):
        pytest.skip(f"the base installation {sys.base_prefix} has the FMUs' dependencies")
    exe = compile_host(tmp_path)
    one = {"Cueing": fmus["Cueing"]}
    sim = CoSimulation(one, step_size=1e-3, stop_time=0.01)
    proc = run_c_host(exe, sim, one, tmp_path, move_environment=True)
    assert proc.returncode == 2, proc.stderr
    assert "this FMU needs the Python package(s) " in proc.stderr, proc.stderr
    reference = sim.run()
    # the search order: the variable naming the environment, then an active virtual
    # environment of the host process (the environment running the tests, in both cases)
    for env in ({"CUEING_FMU_PYTHON_ENV": sys.prefix}, {"VIRTUAL_ENV": sys.prefix}):
        proc = run_c_host(exe, sim, one, tmp_path, move_environment=True, env=env)
        assert proc.returncode == 0, (env, proc.stderr)
        names, data = read_c_result(tmp_path / "result.csv")
        worst, where = max_difference(names, data, reference)
        assert worst == 0.0, f"{env}: max |difference| {worst:g} in {where}"


def test_the_shim_starts_the_base_interpreter_not_the_build_environment(monkeypatch) -> None:
    """The program name compiled into the shim (build_fmu.base_executable) is the base
    installation's interpreter, outside the build's virtual environment, also where
    ``sys._base_executable`` names the environment's own ``bin/python`` (Python 3.10 on
    POSIX). With the environment's interpreter as program name the embedded Python found
    its ``pyvenv.cfg`` and ran inside the build environment whatever ``python_env.json``
    said: the two tests above exited 0 on 3.10 where 2 is expected."""
    sys.path.insert(0, str(ROOT))
    try:
        import build_fmu
    finally:
        sys.path.remove(str(ROOT))
    if sys.prefix == sys.base_prefix:
        pytest.skip("not run in a virtual environment")
    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    for reported in (getattr(sys, "_base_executable", ""), sys.executable, ""):
        monkeypatch.setattr(sys, "_base_executable", reported, raising=False)
        found = build_fmu.base_executable()
        venv = os.path.abspath(sys.prefix)
        assert os.path.commonpath([os.path.abspath(found), venv]) != venv, (reported, found)
        assert os.path.isfile(found), found
        probe = subprocess.run(
            [found, "-c", "import sys; print(sys.prefix == sys.base_prefix, sys.version_info[:2])"],
            capture_output=True, text=True, check=True, env={},
        )  # fmt: skip
        assert probe.stdout.split(None, 1) == ["True", f"({version.replace('.', ', ')})\n"]


def test_python_host_does_not_load_a_second_libpython(fmus: dict[str, Path]) -> None:
    """In a Python host (fmpy, in this process) the shim uses the running interpreter:
    exactly one libpython is mapped after the FMUs ran."""
    from cueing.cosim import CoSimulation

    CoSimulation(dict(fmus), step_size=1e-3, stop_time=0.002).run()
    maps = Path("/proc/self/maps").read_text()
    libs = {line.split()[-1] for line in maps.splitlines() if "libpython" in line.split()[-1]}
    assert len({os.path.realpath(p) for p in libs}) <= 1, libs


def main() -> int:
    """Whole default scenario by hand: build FMUs, run the C host and fmpy, compare."""
    import tempfile

    sys.path.insert(0, str(ROOT))
    import build_fmu

    stop = float(sys.argv[1]) if len(sys.argv) > 1 else None
    with tempfile.TemporaryDirectory(prefix="c_host_") as tmp:
        work = Path(tmp)
        paths = build_fmu.build_all(work / "fmu", quiet=True)
        fmus = {p.stem: p for p in paths}
        exe = compile_host(work)
        sim = scenario_simulation(fmus, stop)
        proc = run_c_host(exe, sim, fmus, work)
        if proc.returncode != 0:
            print(proc.stderr, file=sys.stderr)
            return 1
        names, data = read_c_result(work / "result.csv")
        reference = sim.run()
        worst, where = max_difference(names, data, reference)
        print(
            f"{sim.n_steps} steps to t={sim.stop_time} s, {len(names)} columns: "
            f"max |C host - fmpy| = {worst:g} (in {where})"
        )
    return 0


if __name__ == "__main__":
    os.chdir(ROOT)
    sys.exit(main())
