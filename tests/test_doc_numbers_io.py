"""The lap-time numbers of docs/io.md (cueing.io.doctext): the text between the ``laps``
markers equals a fresh computation, and the markers can catch a stale number."""

from __future__ import annotations

import pytest

from cueing.io import track_data_dir
from cueing.io.doctext import DOC_FILE, blocks, replace_blocks

pytestmark = pytest.mark.skipif(track_data_dir() is None, reason="shared/data/tracks not found")


def test_docs_io_lap_numbers_match_a_fresh_computation() -> None:
    text = DOC_FILE.read_text(encoding="utf-8")
    new = blocks()
    assert all(f"<!-- laps:{name}:begin -->" in text for name in new)
    assert replace_blocks(text, new) == text, "run `python -m cueing.io.doctext`"
    # a typed number differing from the computation is caught
    stale = text.replace("| Monza | current | 80.87 |", "| Monza | current | 80.80 |")
    assert stale != text and replace_blocks(stale, new) == text
    with pytest.raises(KeyError, match="no such block"):
        replace_blocks("<!-- laps:other:begin -->\nx\n<!-- laps:other:end -->", new)
