"""The ``cueing`` command's help: every argument of every command has a help text, and the
default of every argument that has one is shown."""

from __future__ import annotations

import argparse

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


def test_out_defaults_to_results_of_the_scenario() -> None:
    """--out is optional for every command that takes a scenario; its help names the
    default folder."""
    for command, p in _subparsers().items():
        outs = [a for a in p._actions if "--out" in a.option_strings]
        if not outs or command == "build":
            continue
        assert not outs[0].required, command
        assert "results/<scenario name>" in (outs[0].help or ""), command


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
        print_comparison_summary(rows, [tmp_path / "report.html"], tmp_path / "comparison.md")
        out = capsys.readouterr().out
        lines = out.splitlines()
        assert "|" not in out, out
        run_lines = [line for line in lines if line.split()[:1] in (["classical"], ["lqg"])]
        assert all(len(line) <= 110 for line in run_lines), out
        assert len(run_lines) == 2 and len(run_lines[0].split()) == 1 + len(cols) <= 9, out
        assert "0.12" in run_lines[0] and "0.123456" not in out
        assert f"full table with the column legend: {tmp_path / 'comparison.md'}" in out
