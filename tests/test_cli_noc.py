"""``cueing noc`` on problems that do not converge (issue 6, item 3): exit status 2,
IPOPT's status in the message, and no trajectory file that looks valid (none written, a
stale one from an earlier run removed, no temporary file left)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

import cueing.compare as compare
from cueing.cli import main

# 1.1 s braking, 150 -> 120 km/h: too short to move from the front of the stroke to the
# rear and stop there (the comparison formulation), see tests/test_noc.py
SHORT = """[scenario]
name = "short"
[vehicle]
source = "braking"
braking.initial_speed = 41.667
braking.final_speed = 33.333
braking.cruise_time = 0.2
braking.hold_time = 0.3
"""


@pytest.fixture
def scenario(tmp_path: Path) -> Path:
    path = tmp_path / "short.toml"
    path.write_text(SHORT)
    return path


def _run(scenario: Path, out: Path, capsys) -> tuple[int, str]:
    code = main(["noc", str(scenario), "--out", str(out), "--quiet"])
    captured = capsys.readouterr()
    assert captured.out == ""  # nothing that reads like a success
    return code, captured.err


def test_infeasible_noc_exits_2_with_the_ipopt_status(scenario, tmp_path, capsys) -> None:
    out = tmp_path / "res" / "noc.npz"
    code, err = _run(scenario, out, capsys)
    assert code == 2
    assert "IPOPT status 'Infeasible_Problem_Detected'" in err
    assert "no trajectory written" in err
    assert not out.parent.exists()  # nothing created at all


def test_max_iter_noc_removes_a_stale_trajectory(scenario, tmp_path, capsys, monkeypatch):
    real = compare.comparison_noc_parameters
    monkeypatch.setattr(
        compare,
        "comparison_noc_parameters",
        lambda motion: dataclasses.replace(real(motion), max_iter=2),
    )
    out = tmp_path / "noc.npz"
    out.write_bytes(b"stale trajectory of an earlier run")
    code, err = _run(scenario, out, capsys)
    assert code == 2
    assert "IPOPT status 'Maximum_Iterations_Exceeded' after 2 iteration(s)" in err
    assert f"removed the stale {out}" in err
    assert list(tmp_path.iterdir()) == [scenario]  # no trajectory, no temporary file
