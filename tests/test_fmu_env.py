"""``cueing fmu-env DIR --check``: an environment for the FMUs on another machine is checked
for the FMUs' runtime requirements (docs/fmu-vendor.md, "Portable FMUs"). Preparing one
(``cueing fmu-env DIR`` without ``--check``: venv + pip install -r the FMU's
requirements.txt) downloads or builds packages and is left to a manual run."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from cueing.cli import main


def test_check_passes_for_the_environment_running_the_tests(capsys) -> None:
    assert main(["fmu-env", sys.prefix, "--check"]) == 0
    out = capsys.readouterr().out
    assert f"CUEING_FMU_PYTHON_ENV={Path(sys.prefix).resolve()}" in out


def test_check_names_the_missing_packages_and_the_command(tmp_path: Path, capsys) -> None:
    env = tmp_path / "empty"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env)], check=True)
    assert main(["fmu-env", str(env), "--check"]) == 2
    err = capsys.readouterr().err
    assert "missing numpy, scipy, control" in err and f"cueing fmu-env {env}" in err


def test_check_of_a_folder_that_is_no_environment(tmp_path: Path, capsys) -> None:
    assert main(["fmu-env", str(tmp_path), "--check"]) == 2
    assert "not a Python environment" in capsys.readouterr().err
