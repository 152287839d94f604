"""The lap-time numbers of docs/io.md (cueing.io.doctext): the text between the ``laps``
markers equals a fresh computation, and the markers can catch a stale number."""

from __future__ import annotations

import pytest

from cueing.io import track_data_dir
from cueing.io.doctext import DOC_FILE, DOC_FILES, blocks, replace_blocks

pytestmark = pytest.mark.skipif(track_data_dir() is None, reason="shared/data/tracks not found")


def test_docs_io_lap_numbers_match_a_fresh_computation() -> None:
    new = blocks()
    texts = [p.read_text(encoding="utf-8") for p in DOC_FILES]
    assert all(any(f"<!-- laps:{name}:begin -->" in t for t in texts) for name in new)
    for path, t in zip(DOC_FILES, texts, strict=True):
        assert replace_blocks(t, new) == t, f"{path}: run `python -m cueing.io.doctext`"
    text = DOC_FILE.read_text(encoding="utf-8")
    # a typed number differing from the computation is caught
    stale = text.replace("| Monza | current | 80.76 |", "| Monza | current | 80.80 |")
    assert stale != text and replace_blocks(stale, new) == text
    with pytest.raises(KeyError, match="no such block"):
        replace_blocks("<!-- laps:other:begin -->\nx\n<!-- laps:other:end -->", new)
