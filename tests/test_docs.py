"""The documentation: the FMU reference (docs/fmus.md) documents what the FMUs really
declare, the README's set-up commands are the ones CI runs, the README stays short, and
every docs page builds (mkdocs --strict is run by .ci/run; here the links between pages)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"


def test_fmu_tables_match_the_built_fmus(build_module, fmu_dir: Path) -> None:
    paths = [fmu_dir / f"{s.model}.fmu" for s in build_module.FMUS]
    doc = (DOCS / "fmus.md").read_text(encoding="utf-8")
    expected = build_module.doc_with_tables(doc, build_module.tables_markdown(paths))
    assert doc == expected, (
        "docs/fmus.md FMU tables are stale: run python build_fmu.py --update-docs"
    )


def test_ci_runs_the_readme_test_command() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert 'pip install -e ".[test]" && pytest' in readme
    assert "pip install -e . && cueing run" in readme
    assert '-e ".[test]"' in ci and "\npytest\n" in ci
    assert "mkdocs build --strict" in ci


def test_readme_is_short() -> None:
    """About 250 lines at most: what it is, the two commands, one figure, the results,
    links; the reference is in docs/."""
    n = len((ROOT / "README.md").read_text(encoding="utf-8").splitlines())
    assert n <= 250, f"README.md has {n} lines"


def test_readme_links_resolve() -> None:
    """Every relative link of the README points to a file of the repository."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    links = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", readme)
    local = [x for x in links if "://" not in x]
    assert local, "the README links to the docs"
    missing = [x for x in local if not (ROOT / x).exists()]
    assert missing == []


def test_words_match_what_is_asserted() -> None:
    """'bit-identical' only where a test compares bit for bit (the FMU state roll-back and
    replay tests) or where the text says it is a one-off measurement ("measured",
    "compared"); the SSP comparisons are asserted to 1e-12 and must not be called so."""
    for page in [ROOT / "README.md", *DOCS.glob("*.md")]:
        text = page.read_text(encoding="utf-8")
        for m in re.finditer(r"bit-identical", text):
            context = text[max(0, m.start() - 300) : m.end() + 200]
            ok = ("roll-back", "replay", "measured", "Measured", "compared")
            assert any(w in context for w in ok), (
                f"{page.name}: 'bit-identical' outside the bit-for-bit tested claims"
            )
