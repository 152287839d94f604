"""Every result number of the README and docs/ is written by cueing.doctext from a run's
outputs: the text in the files must equal what a fresh comparison gives (the comparison of
tests/test_compare.py, shared within the session)."""

from __future__ import annotations

from pathlib import Path

import pytest
from test_compare import _comparison

from cueing.doctext import DOC_FILES, blocks, lap_block, replace_blocks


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
