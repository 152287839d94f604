"""The ``cueing`` command's help: every argument of every command has a help text, and the
default of every argument that has one is shown."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from cueing.cli import build_parser


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


@pytest.mark.parametrize("command", sorted(_subparsers()))
def test_every_argument_has_help_and_shows_its_default(command: str) -> None:
    p = _subparsers()[command]
    text = p.format_help()
    for action in p._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        assert action.help, f"cueing {command} {action.dest}: no help text"
        d = action.default
        if d not in (None, False, argparse.SUPPRESS):
            assert "(default" in p._get_formatter()._get_help_string(action), action.dest
    assert "(default: None)" not in text and "(default: False)" not in text
    assert not re.search(r"\(default(?!:)", text), f"cueing {command}: write '(default: X)'"


def test_out_defaults_to_results_of_the_scenario() -> None:
    """--out is optional for every command that takes a scenario; its help names the
    default folder."""
    for command, p in _subparsers().items():
        outs = [a for a in p._actions if "--out" in a.option_strings]
        if not outs or command == "build":
            continue
        assert not outs[0].required, command
        assert "results/<scenario name>" in (outs[0].help or ""), command


def test_run_and_compare_share_the_default_folder_without_clobbering() -> None:
    """``cueing run`` and ``cueing compare`` of one scenario both default to
    results/<scenario name>/: no file name of a comparison (which it deletes before it
    starts and then writes) is one of a run's, and a comparison's runs are in subfolders
    named after the run, none of which is a run's file."""
    from cueing.compare import (
        COMPARISON_ALGORITHMS,
        COMPARISON_FILES,
        LAP_COMPARISON_FILES,
        LAP_RUNS,
    )
    from cueing.runner import OUTPUT_FILES, RESULT_FILES

    run_files = {*OUTPUT_FILES, *RESULT_FILES}
    compare_files = {*COMPARISON_FILES, *LAP_COMPARISON_FILES}
    assert "report.html" in run_files and "comparison.html" in compare_files
    assert run_files.isdisjoint(compare_files)
    subfolders = {*COMPARISON_ALGORITHMS, *(f"{a}-switched" for a in COMPARISON_ALGORITHMS)}
    assert run_files.isdisjoint({*subfolders, *LAP_RUNS})


def test_compare_prints_a_compact_summary_not_the_markdown_table(capsys, tmp_path) -> None:
    """``cueing compare`` prints one short line per run (rich table, no markdown pipes, at
    most 8 columns, each line within 110 characters); the full table is only in
    comparison.md."""
    from cueing.summary import _COMPARISON, _LAP_COMPARISON, print_comparison_summary

    for cols, extra in ((_COMPARISON, {"strategy": "baseline"}), (_LAP_COMPARISON, {})):
        rows = [
            {"algorithm": a, **extra, **{c: (3 if f == "d" else 0.123456) for c, _h, f in cols}}
            for a in ("classical", "lqg", "mpc", "noc")
        ]
        print_comparison_summary(rows, [tmp_path / "comparison.html"], tmp_path / "comparison.md")
        out = capsys.readouterr().out
        lines = out.splitlines()
        assert "|" not in out, out
        run_lines = [line for line in lines if line.split()[:1] in (["classical"], ["lqg"])]
        assert all(len(line) <= 110 for line in run_lines), out
        assert len(run_lines) == 2 and len(run_lines[0].split()) == 1 + len(cols) <= 9, out
        assert "0.12" in run_lines[0] and "0.123456" not in out
        assert f"full table with the column legend: {tmp_path / 'comparison.md'}" in out


def test_summaries_keep_the_units_and_print_round_off_as_zero(capsys, tmp_path) -> None:
    """The bracketed units of the headers are text, not rich markup (which ate "[s]" and
    "[m/s²]"), and a channel that the run does not move (round-off, 6e-16 m/s² of sway on
    a straight braking) prints 0, not 6.31e-16."""
    from cueing.summary import _LAP_COMPARISON, print_comparison_summary, print_run_summary

    rows = [{"algorithm": "lqg", **{c: (3 if f == "d" else 0.5) for c, _h, f in _LAP_COMPARISON}}]
    print_comparison_summary(rows, [], None)
    out = capsys.readouterr().out
    assert "[m/s²]" in out and "[rad/s]" in out, out  # (headers wrap: unit below)
    axis = {"rms_error": 0.5, "correlation": 0.25, "delay": None, "peak_false_cue": 0.1}
    tiny = {"rms_error": 6.31e-16, "correlation": None, "delay": None, "peak_false_cue": 0.0}
    metrics = {
        "scenario": {"name": "s", "algorithm": "lqg", "n_steps": 10, "step_size": 0.001},
        "axes": {"perceived_specific_force.x": axis, "perceived_specific_force.y": tiny},
        "utilisation_demand": {"stroke": 0.5, "velocity": 0.5, "acceleration": 0.5},
        "utilisation_achieved": {"stroke": 0.5, "velocity": 0.5, "acceleration": 0.5},
    }
    print_run_summary(metrics, [], [], 1.0)
    out = capsys.readouterr().out
    assert "delay [s]" in out, out
    assert "e-16" not in out, out
    y = next(line for line in out.splitlines() if line.startswith("y "))
    assert y.split()[1] == "0", y
    assert "not found" in next(line for line in out.splitlines() if line.startswith("x "))


def test_fmus_up_to_date_is_one_line(build_module, fmu_dir: Path, capsys) -> None:
    """With every FMU current, the build check that every run and comparison does prints
    one line, not one per FMU (a comparison does it once for all its runs,
    cueing.compare._checked_fmu_dir)."""
    build_module.build_all(fmu_dir)
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 1 and lines[0].startswith("FMUs up to date in "), lines
    assert all(s.model in lines[0] for s in build_module.FMUS)
