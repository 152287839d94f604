"""Portable FMUs (issue 15, item 2): the FMUs built in one environment run, bit for bit,
on an environment prepared from nothing but their ``resources/requirements.txt`` with
``cueing fmu-env DIR --fmu Cueing.fmu``, while the build environment is unreachable.

Steps: the session's FMUs are built in the test environment (A); ``cueing fmu-env`` makes a
fresh virtual environment (B) from the base interpreter and pip-installs the FMU's
requirements into it (from the machine's package index/cache), plus fmpy as the host
tool; every host then runs in a private mount namespace (``unshare -m``) in which A's
folder is an empty tmpfs, so neither its packages nor its recorded path can be used:

* the C host (tests/c_host/fmi2_host.c, empty environment) runs the default scenario's
  chain with ``CUEING_FMU_PYTHON_ENV`` = B and equals ``CoSimulation.run()`` in A, to 0;
* ``fmpy.simulate_fmu`` run by B's interpreter (tests/portable/fmpy_chain.py, each FMU
  alone, the previous one's outputs as its inputs) equals the same script run by A's
  interpreter, to 0.

Marked slow: preparing B installs numpy, scipy, python-control, slycot, CasADi, OSQP and
DAQP (measured by hand with the same commands on this 2-core VM at load 20: 18 min for
``cueing fmu-env``, 2 min per fmpy chain run; on an idle machine a few minutes). Run
with ``pytest -m slow tests/test_portable_fmus.py``. Needs Linux
with ``unshare`` and mount namespaces (root or user namespaces), else skipped.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_c_host import compile_host, max_difference, read_c_result, run_c_host, scenario_simulation

from cueing.cli import main

ROOT = Path(__file__).resolve().parent.parent
STOP = 1.5  # [s] as tests/test_c_host.py: braking onset at 1.0 s
BUILD_ENV = Path(sys.prefix)

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(sys.prefix == sys.base_prefix, reason="the tests run in no venv"),
    pytest.mark.skipif(shutil.which("unshare") is None, reason="no unshare(1)"),
]


def _hidden(command: list[str]) -> list[str]:
    """``command`` in a private mount namespace where the build environment is empty."""
    mount = shutil.which("mount") or "/bin/mount"
    script = f'{mount} -t tmpfs tmpfs "{BUILD_ENV}" && exec "$@"'
    return [shutil.which("unshare") or "unshare", "-m", "--propagation", "private",
            "/bin/sh", "-c", script, "sh", *command]  # fmt: skip


@pytest.fixture(scope="module")
def prepared(fmus: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    probe = subprocess.run(_hidden(["/bin/true"]), capture_output=True, text=True)
    if probe.returncode != 0:
        pytest.skip(f"no private mount namespace here: {probe.stderr.strip()}")
    env = tmp_path_factory.mktemp("fmu-env") / "env"
    assert main(["fmu-env", str(env), "--fmu", str(fmus["Cueing"])]) == 0
    assert main(["fmu-env", str(env), "--check", "--fmu", str(fmus["Cueing"])]) == 0
    from importlib.metadata import version

    fmpy = subprocess.run(
        [str(env / "bin" / "python"), "-m", "pip", "install", "-q", f"fmpy=={version('fmpy')}"],
        capture_output=True,
        text=True,
    )
    assert fmpy.returncode == 0, fmpy.stderr
    return env


def test_the_prepared_environment_holds_the_requirements_only(prepared: Path) -> None:
    python = str(prepared / "bin" / "python")
    names = ["cueing", "pythonfmu", "numpy", "casadi", "control"]
    code = f"import importlib.util as u; print([u.find_spec(m) is not None for m in {names!r}])"
    # run outside the source tree: ``python -c`` puts the working folder on sys.path
    out = subprocess.run(
        _hidden([python, "-c", code]), capture_output=True, text=True, cwd=prepared
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[False, False, True, True, True]"  # FMUs vendor the rest


def test_c_host_on_the_prepared_environment_is_bit_identical(
    fmus: dict[str, Path], prepared: Path, tmp_path: Path
) -> None:
    exe = compile_host(tmp_path)
    sim = scenario_simulation(fmus, STOP)
    reference = sim.run()
    env = {"CUEING_FMU_PYTHON_ENV": str(prepared)}
    proc = run_c_host(exe, sim, fmus, tmp_path, env=env, wrapper=_hidden([]))
    assert proc.returncode == 0, proc.stderr[-4000:]
    names, data = read_c_result(tmp_path / "result.csv")
    assert np.max(np.abs(reference["platform.pose.surge"])) > 1e-3  # motion in the run
    worst, where = max_difference(names, data, reference)
    assert worst == 0.0, f"max |difference| {worst:g} in {where}"
    # negative control: without the variable the hidden build environment is not found
    proc = run_c_host(exe, sim, fmus, tmp_path, wrapper=_hidden([]))
    assert proc.returncode == 2 and "this FMU needs the Python package(s) " in proc.stderr


def test_fmpy_on_the_prepared_environment_is_bit_identical(
    fmus: dict[str, Path], prepared: Path, tmp_path: Path
) -> None:
    script = str(ROOT / "tests" / "portable" / "fmpy_chain.py")
    order = [str(fmus[m]) for m in ("Vehicle", "Cueing", "Hexapod", "Platform")]
    runs = {}
    for label, python, hide in (("build", sys.executable, False),
                                ("prepared", str(prepared / "bin" / "python"), True)):  # fmt: skip
        out = tmp_path / f"{label}.npz"
        cmd = [python, script, *order, str(out), str(STOP)]
        proc = subprocess.run(_hidden(cmd) if hide else cmd, capture_output=True, text=True,
                              env={"PATH": "/usr/bin:/bin"}, timeout=1200)  # fmt: skip
        assert proc.returncode == 0, (label, proc.stderr[-4000:])
        runs[label] = dict(np.load(out))
    assert runs["build"].keys() == runs["prepared"].keys()
    assert np.max(np.abs(runs["build"]["Platform.platform.pose.surge"])) > 1e-3
    for name, values in runs["build"].items():
        np.testing.assert_array_equal(runs["prepared"][name], values, err_msg=name)
