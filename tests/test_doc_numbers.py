"""Every result number of the README and docs/ is written by cueing.doctext from a run's
outputs: the text in the files must equal what a fresh comparison gives (the comparison of
tests/test_compare.py, shared within the session)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from test_compare import _comparison

from cueing.doctext import (
    DOC_FILES,
    LONG_PROFILE_LOG,
    SPEED_FILES,
    bench_value,
    blocks,
    inline_figures,
    inline_files,
    lap_block,
    long_profile_block,
    model_blocks,
    replace_blocks,
    replace_inline,
    speed_block,
)


def test_result_numbers_match_a_fresh_comparison(fmu_dir: Path) -> None:
    _cmp, out = _comparison(str(fmu_dir))
    new = blocks(out)
    assert set(new) == {"braking", "switched", "correlation", "lap"}
    text_of = {p: p.read_text(encoding="utf-8") for p in DOC_FILES}
    for path, text in text_of.items():
        # the lap findings (all segments) are checked by tests/test_compare_lap.py
        assert replace_blocks(text, new, keep_unknown=True) == text, (
            f"{path.name}: result numbers differ from a fresh run; run "
            "`cueing compare scenarios/braking.toml --out DIR && python -m cueing.doctext DIR`"
        )
    every = "".join(text_of.values())
    for name in (*new, "lap-findings"):
        assert f"<!-- results:{name}:begin -->\n" in every  # each block is shown somewhere
    readme = text_of[DOC_FILES[0]]
    assert "| eq. (12) cost" in readme and "correlates at" in readme


def test_replace_blocks() -> None:
    text = "a\n<!-- results:x:begin -->\nold\n<!-- results:x:end -->\nb\n"
    assert replace_blocks(text, {"x": "new\n"}) == text.replace("old", "new")
    with pytest.raises(KeyError, match="'x'"):
        replace_blocks(text, {"y": ""})


def test_lap_numbers_match_a_fresh_lap() -> None:
    """The lap of scenarios/lap.toml in docs/scenarios.md (no FMU needed: seconds)."""
    text = DOC_FILES[3].read_text(encoding="utf-8")
    assert f"<!-- results:lap:begin -->\n{lap_block()}<!-- results:lap:end -->" in text


def test_model_numbers_match_a_fresh_computation() -> None:
    """docs/models.md (hexapod envelope, braking peak and onset) and docs/safety.md
    (singular pose, fault bounds, fault return) equal :func:`cueing.doctext.model_blocks`
    computed now from the models (no FMU: seconds); a stale number is caught."""
    new = model_blocks()
    text_of = {p: p.read_text(encoding="utf-8") for p in DOC_FILES}
    for path, text in text_of.items():
        assert replace_blocks(text, new, keep_unknown=True) == text, (
            f"{path.name}: model numbers differ; run `python -m cueing.doctext --models`"
        )
    every = "".join(text_of.values())
    for name in new:
        assert f"<!-- results:{name}:begin -->\n" in every, name
    models = (DOC_FILES[0].parent / "docs" / "models.md").read_text(encoding="utf-8")
    assert "4.52 g peak" in new["vehicle"] and "4.52 g peak" in models
    stale = models.replace("4.52 g peak", "4.50 g peak")
    assert replace_blocks(stale, new, keep_unknown=True) == models


def test_benchmark_numbers_match_the_committed_benchmark_files() -> None:
    """The README's speed table and the long property-test summary of docs/development.md
    are written from the committed outputs in ``benchmarks/results/`` (a fresh timing cannot
    match them) and say when and at what load they were measured."""
    for path in (*(p for _c, p in SPEED_FILES), LONG_PROFILE_LOG):
        assert path.is_file(), f"{path}: run the benchmark that writes it"
    new = {"speed": speed_block(), "long-profile": long_profile_block()}
    text_of = {p: p.read_text(encoding="utf-8") for p in DOC_FILES}
    for path, text in text_of.items():
        assert replace_blocks(text, new, keep_unknown=True) == text, (
            f"{path.name}: differs from benchmarks/results/; run `python -m cueing.doctext --speed`"
        )
    assert "<!-- results:speed:begin -->\n" in text_of[DOC_FILES[0]]
    assert any("<!-- results:long-profile:begin -->\n" in t for t in text_of.values())
    assert " UTC, " in new["speed"] and "load average" in new["speed"]
    assert " UTC at load average " in new["long-profile"]


def test_doc_facts_file_matches_a_fresh_computation() -> None:
    """benchmarks/results/doc_facts.json (the constants quoted inline in the prose of
    docs/compare-laps.md, docs/fmu-vendor.md, docs/lqg-six-dof.md) equals
    :func:`cueing.doctext.doc_facts` computed now from the library (seconds); a changed
    constant (e.g. a LAP_TUNING value) is caught."""
    from cueing.doctext import FACTS_FILE, doc_facts

    assert FACTS_FILE.is_file(), "run `python -m cueing.doctext --facts`"
    committed = json.loads(FACTS_FILE.read_text(encoding="utf-8"))
    assert committed.pop("meta")["command"] == "python -m cueing.doctext --facts"
    fresh = doc_facts()
    assert set(committed) == set(fresh), "run `python -m cueing.doctext --facts`"
    for key, value in fresh.items():
        if isinstance(value, float):
            assert committed[key] == pytest.approx(value, rel=1e-12, abs=0.0), key
        else:
            assert committed[key] == value, key


def test_blocks_of_committed_benchmark_outputs() -> None:
    """The tables of docs/lqg-six-dof.md written from benchmarks/results/*.json
    (:data:`cueing.doctext.BENCH_BLOCKS`): every such block shown in a page has its file
    committed and equals what the file gives, with the date, commit and load of the run."""
    from cueing.doctext import BENCH_BLOCKS, BENCH_RESULTS, bench_blocks

    new = bench_blocks()
    text_of = {p: p.read_text(encoding="utf-8") for p in DOC_FILES}
    every = "".join(text_of.values())
    for name, (file, _fn) in BENCH_BLOCKS.items():
        if f"<!-- results:{name}:begin -->" in every:
            assert (BENCH_RESULTS / f"{file}.json").is_file(), f"{name}: run the benchmark"
            assert "Measured " in new[name] and "load average" in new[name], name
    for path, text in text_of.items():
        assert replace_blocks(text, new, keep_unknown=True) == text, (
            f"{path.name}: differs from benchmarks/results/; run `python -m cueing.doctext --speed`"
        )


def test_inline_figures_are_written_from_their_results_file(tmp_path: Path) -> None:
    """An inline figure's text is the value at its key path, formatted by its spec; a missing
    file, key or index is an error naming the figure."""
    (tmp_path / "x.json").write_text(
        json.dumps(
            {
                "meta": {"date_utc": "2026-12-17 07:00"},
                "lap": {"wall_s": 83.25, "runs": [1.5, 2.25]},
                "name": "mumps",
            }
        ),
        encoding="utf-8",
    )
    text = (
        "took <!--b:x:lap.wall_s:.1f-->90.0<!--/b--> s, last "
        "<!--b:x:lap.runs.-1:.2f-->0<!--/b-->, solver <!--b:x:name:-->?<!--/b-->."
    )
    assert replace_inline(text, tmp_path) == (
        "took <!--b:x:lap.wall_s:.1f-->83.2<!--/b--> s, last "
        "<!--b:x:lap.runs.-1:.2f-->2.25<!--/b-->, solver <!--b:x:name:-->mumps<!--/b-->."
    )
    assert inline_figures(text)[0] == ("x", "lap.wall_s", ".1f", "90.0")
    for bad, match in (
        ("<!--b:y:lap.wall_s:.1f-->1<!--/b-->", "no file"),
        ("<!--b:x:lap.cpu_s:.1f-->1<!--/b-->", "no key 'cpu_s'"),
        ("<!--b:x:lap.runs.2:.1f-->1<!--/b-->", "index 2 out of range"),
        ("<!--b:x:lap:.1f-->1<!--/b-->", "a dict, not a value"),
        ("<!--b:x:name:.1f-->1<!--/b-->", "format '.1f'"),
    ):
        with pytest.raises((KeyError, FileNotFoundError, TypeError, ValueError), match=match):
            replace_inline(bad, tmp_path)


def test_inline_figures_match_the_committed_results_files() -> None:
    """Every measured figure quoted inline in README.md and docs/*.md equals its value in
    ``benchmarks/results/`` (run ``python -m cueing.doctext --bench`` after a benchmark), and
    every file quoted says when, on which commit and by which command it was measured."""
    names = set()
    for path in inline_files():
        text = path.read_text(encoding="utf-8")
        assert replace_inline(text) == text, (
            f"{path.name}: inline figures differ from benchmarks/results/; run "
            "`python -m cueing.doctext --bench`"
        )
        assert text.count("<!--b:") == len(inline_figures(text)), (
            f"{path.name}: a malformed inline figure (<!--b:NAME:key:FMT-->text<!--/b-->)"
        )
        names.update(name for name, _k, _f, _t in inline_figures(text))
    for name in sorted(names):
        meta = bench_value(name, "meta")
        assert isinstance(meta, dict), name
        for key in ("date_utc", "commit", "command"):
            assert meta.get(key), f"benchmarks/results/{name}.json: meta.{key} missing"


def test_mpc_lap_decay_time_is_one_the_sweep_supports() -> None:
    """docs/mpc-6dof.md, "Lap tuning": of the decay times swept
    (benchmarks/results/mpc_decay_sweep.json), the lap tuning's is one at which the MPC's
    lateral RMS error is below the classical washout's and its correlation above it on
    every segment with the Cueing FMU's safety layer idle (since the tail's trust region,
    every swept value is; the lap tuning's is then chosen on whole laps)."""
    from cueing.algorithms.mpc import LAP_TUNING

    d = json.loads(
        (
            Path(__file__).parent.parent / "benchmarks" / "results" / "mpc_decay_sweep.json"
        ).read_text(encoding="utf-8")
    )
    keys = {k for seg in d["segments"].values() for k in seg if k.startswith("decay_")}
    ok = {
        k
        for k in keys
        if all(
            seg[k]["rms_y_vs_classical_pct"] < 0
            and seg[k]["corr_y_minus_classical"] > 0
            and seg[k]["safety_active_samples"] == 0
            for seg in d["segments"].values()
        )
    }
    chosen = "decay_" + f"{LAP_TUNING['reference_decay_time']:g}".replace(".", "p")
    assert chosen in keys and chosen in ok, (ok, chosen)


def test_achieved_motion_criterion_holds_in_every_run_of_the_file() -> None:
    """docs/fmu-vendor.md, "Achieved motion": the criterion (no end-stop hit, achieved leg
    acceleration at most 1.05x the limit) is met in every run of
    benchmarks/results/achieved_motion_laps.json, as the text says."""
    d = json.loads(
        (
            Path(__file__).parent.parent / "benchmarks" / "results" / "achieved_motion_laps.json"
        ).read_text(encoding="utf-8")
    )
    assert "1.05x" in d["criterion"]
    runs = [
        r for k, v in d.items() if k not in ("meta", "benchmark", "criterion") for r in v.values()
    ]
    assert len(runs) >= 16
    assert all(r["end_stop_hits"] == 0 and r["acc_ratio"] <= 1.05 for r in runs)


def test_check_alone_checks_everything_that_needs_no_run(capsys) -> None:
    """``python -m cueing.doctext --check`` (no folder, no flag) checks the model blocks, the
    blocks and inline figures of the committed benchmark outputs and the facts file, and
    rewrites nothing: it passes on the committed docs."""
    from cueing.doctext import main

    before = {p: p.read_text(encoding="utf-8") for p in inline_files()}
    assert main(["--check"]) == 0, capsys.readouterr().out
    assert {p: p.read_text(encoding="utf-8") for p in inline_files()} == before
