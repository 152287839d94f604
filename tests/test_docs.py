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


#: The plain numbers (decimals, percentages, "Nx" ratios) each page may have outside the
#: generated text: settings and defaults, test bounds, segment bounds, literature and
#: published figures with their sources, versions and paper sections. A result goes into a
#: marker (cueing.doctext: <!--b:FILE:KEY:FMT-->, or a <!-- NAME:begin --> block), not here.
TYPED_NUMBERS_ALLOWED = {
    "README.md": "2.0 3.10 3% 0.4",
    "docs/compare-laps.md": "0.01 33.8 38.3 17.5 23.5 8.0 13.0 7.5 12.5 6.0 10.5 1.5 0.5",
    "docs/comparison.md": "0.4 0.85 0.5",
    "docs/development.md": "1.5",
    "docs/fmu-vendor.md": "2.0 7.5 0.7 3.13 -0.5 1.5x 1.05x 3.10 3.11 3.12 2.5",
    "docs/fmus.md": "0.7 1.5 3.11 1.0 0.3 0.0",
    "docs/index.md": "2.0",
    # the 2024 car's parameters and their sources, test bounds, published poles
    "docs/io.md": "3.0 5% 0.05 0.1 0.25 0.5 4.1 5.1 50% 5.2 0.95 1.15 0.77 1.5 4.5 3.9 1.95 "
    "1.6 2.2 0.2 1.75 1.80 1.40 1.45 0.55 55% 0.083 0.30 3.6 1.8 0.15 0.3 18.750 3% 16.741 "
    "12.272 5.5 4.0 10% 0.03 1.5%",
    "docs/kernels.md": "1.5",
    "docs/known-gaps.md": "0.7 0.0",
    "docs/lqg-six-dof.md": "2.5 1.3x 1.001x 0.95x 0.05 0.8 4.5 5.3 5% 1.5 0.17",
    "docs/metrics.md": "0.5",
    # Reid & Nahon (1985) model constants and thresholds, the servo's
    "docs/models.md": "0.4 13.2 5.33 0.66 6.1 5.3 10.2 0.1 0.17 0.28 3.0 3.6 2.6 0.9",
    "docs/mpc-6dof.md": "0.5 0.3 0.1 0.01 -0.7 17.5 23.5 6x 1.0 0.2 0.25 0.6 0.8 0.7 0.9 33.8 "
    "38.3 7.5 12.5 10.5 0.5%",
    "docs/noc6.md": "3.3 5.1 5% -0.5 0.8 0.25",
    "docs/reports.md": "0.5",
    "docs/running.md": "0.4 3.1 3.2 3.3 5.2 1.0 0.6 0.93",
    "docs/safety.md": "0.2 6.5",
    "docs/scenarios.md": "0.1 0.2 0.25",
}
_PLAIN_NUMBER = re.compile(
    r"(?<![\w.])(?:\d+(?:\.\d+)? ?%|\d+(?:\.\d+)?x\b|[-+]?\d+\.\d+(?:e-?\d+)?)"
)


def _prose(text: str) -> str:
    """``text`` without what is generated or code (line breaks kept): result blocks, inline
    figures, other HTML comments, fenced and inline code."""

    def blank(m: re.Match[str]) -> str:
        return "\n" * m.group().count("\n")

    text = re.sub(r"<!-- (\S+):begin -->.*?<!-- \1:end -->", blank, text, flags=re.S)
    text = re.sub(r"<!--b:.*?<!--/b-->", blank, text, flags=re.S)
    text = re.sub(r"<!--.*?-->", blank, text, flags=re.S)
    text = re.sub(r"```.*?```", blank, text, flags=re.S)
    return re.sub(r"`[^`]*`", blank, text)


def test_no_result_number_is_typed_outside_the_generated_text() -> None:
    """Every decimal, percentage and ratio of the README and docs/ outside the text that
    cueing.doctext (or build_fmu.py, cueing.io.doctext) writes is one the page is allowed
    (TYPED_NUMBERS_ALLOWED: settings, bounds, sources); a new result number must come from a
    run's outputs through a marker."""
    bad, unused = [], []
    for page in [ROOT / "README.md", *sorted(DOCS.glob("*.md"))]:
        name = page.relative_to(ROOT).as_posix()
        allowed = set(TYPED_NUMBERS_ALLOWED.get(name, "").split())
        seen = set()
        for i, line in enumerate(_prose(page.read_text(encoding="utf-8")).splitlines(), 1):
            for m in _PLAIN_NUMBER.finditer(line):
                seen.add(m.group().replace(" %", "%"))
                if m.group().replace(" %", "%") not in allowed:
                    bad.append(f"{name}:{i}: {m.group()!r} in {line.strip()[:100]!r}")
        unused += [f"{name}: {x}" for x in sorted(allowed - seen)]
    assert bad == [], "typed numbers outside markers (generate them, or allow a setting):\n" + (
        "\n".join(bad)
    )
    assert unused == [], "allowed numbers no longer on their page (remove them from the list)"


def test_the_typed_number_check_finds_a_typed_result() -> None:
    """The check above is not blind: a typed figure beside a marker is found, the marker's
    own figure and code are not."""
    text = "cost <!--b:x:cost:.1f-->17399.2<!--/b--> against 1734.5 (`tol 1e-6`, 3.5 %)\n"
    found = [m.group() for m in _PLAIN_NUMBER.finditer(_prose(text))]
    assert found == ["1734.5", "3.5 %"]
