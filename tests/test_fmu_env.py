"""``cueing fmu-env DIR --check``: an environment for the FMUs on another machine is checked
for the FMUs' runtime requirements (docs/fmu-vendor.md, "Portable FMUs"). Preparing one
(``cueing fmu-env DIR`` without ``--check``: venv + pip install -r the FMU's
requirements.txt) downloads or builds packages and is left to a manual run."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from cueing.cli import main


def test_check_passes_for_the_environment_running_the_tests(tmp_path: Path, capsys) -> None:
    # no FMU file (a repository's build/fmu may hold FMUs of another Python): the basics
    assert main(["fmu-env", sys.prefix, "--check", "--fmu", str(tmp_path / "none.fmu")]) == 0
    out = capsys.readouterr().out
    assert f"CUEING_FMU_PYTHON_ENV={Path(sys.prefix).resolve()}" in out


def test_check_names_the_missing_packages_and_the_command(tmp_path: Path, capsys) -> None:
    env = tmp_path / "empty"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env)], check=True)
    assert main(["fmu-env", str(env), "--check", "--fmu", str(tmp_path / "none.fmu")]) == 2
    err = capsys.readouterr().err
    assert "missing numpy, scipy, control" in err and f"cueing fmu-env {env}" in err


def test_check_of_a_folder_that_is_no_environment(tmp_path: Path, capsys) -> None:
    assert main(["fmu-env", str(tmp_path), "--check"]) == 2
    assert "not a Python environment" in capsys.readouterr().err


def _fmu_file(tmp_path: Path, requirements: str, python: str) -> Path:
    """A file with what ``cueing fmu-env`` reads of an FMU: its runtime requirements and the
    Python version it is built for (as build_fmu.py writes them)."""
    import json
    import zipfile

    fmu = tmp_path / "Cueing.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("resources/requirements.txt", requirements)
        z.writestr("resources/python_env.json", json.dumps({"python": python}))
    return fmu


def _running() -> str:
    return f"{sys.version_info.major}.{sys.version_info.minor}"


def test_check_covers_every_requirement_of_the_fmu(tmp_path: Path, capsys) -> None:
    """Every distribution of the FMU's requirements.txt is checked (not only numpy, scipy
    and control: a missing CasADi or DAQP failed only at the first MPC instantiation)."""
    fmu = _fmu_file(tmp_path, "numpy>=1.26,<3\nno-such-distribution-x1>=1\n", _running())
    assert main(["fmu-env", sys.prefix, "--check", "--fmu", str(fmu)]) == 2
    assert "missing no-such-distribution-x1;" in capsys.readouterr().err
    fmu = _fmu_file(tmp_path, "numpy>=1.26,<3\ndaqp>=0.11,<1\n# a comment\n", _running())
    assert main(["fmu-env", sys.prefix, "--check", "--fmu", str(fmu)]) == 0


def test_check_and_prepare_need_the_python_the_fmu_is_built_for(tmp_path: Path, capsys) -> None:
    """The environment's Python must be the FMU's build version (its libpython is the one
    the FMU embeds), not the version that runs ``cueing``; preparing one for a version
    that is not on PATH names the version and creates nothing."""
    fmu = _fmu_file(tmp_path, "numpy>=1.26,<3\n", "3.99")
    assert main(["fmu-env", sys.prefix, "--check", "--fmu", str(fmu)]) == 2
    assert f"Python {_running()}, the FMUs are built for 3.99" in capsys.readouterr().err
    env = tmp_path / "new-env"
    assert main(["fmu-env", str(env), "--fmu", str(fmu)]) == 2
    err = capsys.readouterr().err
    assert "is built for Python 3.99" in err and "no python3.99 on PATH" in err
    assert not env.exists()
