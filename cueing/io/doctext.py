"""The lap-time numbers of ``docs/io.md``, computed afresh (:mod:`cueing.doctext` pattern).

Every number of the circuit tables in ``docs/io.md`` (and the README's lap summary) sits
between markers
``<!-- laps:NAME:begin -->`` / ``<!-- laps:NAME:end -->`` and is written by this module from
fast deterministic computations (the QSS laps of the 2024 F1 car on the shared circuit
files, :mod:`cueing.io.tracks`, :mod:`cueing.io.layouts`); ``tests/test_doc_numbers_io.py``
checks that the text in the file equals a fresh computation. Measured figures (wall times of
sweeps, benchmark ratios) are not generated: the text gives them with their date and load.

Usage::

    python -m cueing.io.doctext           # rewrite the blocks of docs/io.md
    python -m cueing.io.doctext --check   # exit 1 if the file's numbers differ
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping
from pathlib import Path

from .. import doctext
from . import track_data_dir
from .layouts import DATABASE_LAYOUTS, LAYOUT_EDITS, apply_layout, pole_for
from .tracks import fit_curvature, read_tumftm_csv, track_from_points

__all__ = ["DOC_FILE", "DOC_FILES", "blocks", "main", "replace_blocks"]

_ROOT = Path(__file__).resolve().parent.parent.parent
DOC_FILE = _ROOT / "docs" / "io.md"
#: Files holding ``laps`` blocks.
DOC_FILES = (DOC_FILE, _ROOT / "README.md")
CIRCUITS = ("Monza", "Catalunya", "Suzuka")
NOISES = (0.1, 0.25, 0.5)  # [m], the discrepancy principle's assumed position noise
FACTORS = (0.5, 1.0, 2.0)  # lam multipliers


def _lap(points: object, factor: float = 1.0, noise: float | None = None) -> float:
    from ..lap import F1_2024, speed_profile

    track = track_from_points(points, factor, noise)[0]  # type: ignore[arg-type]
    return speed_profile(track, F1_2024).lap_time


def _profile(points: object) -> tuple[float, float]:
    from ..lap import F1_2024, speed_profile

    prof = speed_profile(track_from_points(points)[0], F1_2024)  # type: ignore[arg-type]
    return prof.lap_time, float(prof.speed.max()) * 3.6


def _smoothing_table(data: Path) -> str:
    lines = [
        "| circuit | GCV | σ = 0.1 m | σ = 0.25 m | σ = 0.5 m | centre line (GCV) |",  # noqa: RUF001
        "|---|---|---|---|---|---|",
    ]
    for c in CIRCUITS:
        race = read_tumftm_csv(data / f"{c}_raceline.csv")
        centre = read_tumftm_csv(data / f"{c}_centreline.csv")
        cells = [f"{_lap(race):.2f}"]
        for sigma in NOISES:
            cells.append(" / ".join(f"{_lap(race, f, sigma):.2f}" for f in FACTORS))
        cells.append(f"{_lap(centre):.2f}")
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _pole_table(data: Path) -> str:
    lines = [
        "| circuit | file's layout | lap [s] | top speed [km/h] | pole [s] | difference |",
        "|---|---|---|---|---|---|",
    ]
    for c in ("Monza", "Suzuka", "Catalunya"):
        race = read_tumftm_csv(data / f"{c}_raceline.csv")
        t, vmax = _profile(race)
        pole = pole_for(c)
        lines.append(
            f"| {c} | {DATABASE_LAYOUTS[c]} | {t:.2f} | {vmax:.1f} | {pole.season}: "
            f"{pole.time:.3f} | {100 * (t / pole.time - 1):+.1f} % |"
        )
        for (circuit, name), edit in LAYOUT_EDITS.items():
            if circuit != c:
                continue
            t2, v2 = _profile(apply_layout(race, name))
            p2 = pole_for(c, name)
            diff = 100 * (t2 / p2.time - 1)
            mark = "**" if abs(diff) > 3.0 else ""
            lines.append(
                f"| {c} (`--layout {name}`) | {edit.layout} (edited) | {t2:.2f} | {v2:.1f} | "
                f"{p2.season}: {p2.time:.3f} | {mark}{diff:+.1f} %{mark} |"
            )
    return "\n".join(lines) + "\n"


def _catalunya_text(data: Path) -> str:
    race = read_tumftm_csv(data / "Catalunya_raceline.csv")
    centre = read_tumftm_csv(data / "Catalunya_centreline.csv")
    edit = LAYOUT_EDITS[("Catalunya", "2023")]
    before = fit_curvature(centre.x, centre.y).length
    edited = apply_layout(centre, "2023")
    after = fit_curvature(edited.x, edited.y).length
    t_chicane = _lap(race)
    t_2023 = _lap(apply_layout(race, "2023"))
    t_lo = _lap(apply_layout(race, "2023", 0.7))
    t_hi = _lap(apply_layout(race, "2023", 1.4))
    pole = pole_for("Catalunya", "2023")
    return (
        f"The edit shortens the centre line from {before:.1f} m to {after:.1f} m "
        f"({after - before:+.1f} m; officially {edit.official_length_change:+.0f} m, "
        f"4.675 → 4.657 km) and the racing-line lap from {t_chicane:.2f} s to "
        f"{t_2023:.2f} s ({t_2023 - t_chicane:+.2f} s); with the bridge's derivative "
        f"lengths × 0.7 / × 1.4 the lap is {t_lo:.2f} / {t_hi:.2f} s. Against the "  # noqa: RUF001
        f"{pole.season} pole ({pole.time:.3f} s) the edited lap is "
        f"{100 * (t_2023 / pole.time - 1):+.1f} %: the chicane explains "
        f"{t_chicane - t_2023:.1f} s of the model's {t_chicane - pole.time:.1f} s gap.\n"
    )


def blocks(data: Path | None = None) -> dict[str, str]:
    """The text of every block, by name, from the circuit files in ``data`` (default
    :func:`cueing.io.track_data_dir`)."""
    folder = data or track_data_dir()
    if folder is None:
        raise FileNotFoundError("shared/data/tracks not found (set $CUEING_TRACK_DATA)")
    return {
        "smoothing": _smoothing_table(folder),
        "poles": _pole_table(folder),
        "catalunya": _catalunya_text(folder),
        "summary": _summary(folder),
    }


def _summary(data: Path) -> str:
    """The README's line: each circuit's lap against the 2024 pole on the 2024 layout."""
    parts = []
    for c in ("Monza", "Suzuka"):
        t = _lap(read_tumftm_csv(data / f"{c}_raceline.csv"))
        parts.append(f"{c} {t:.2f} s ({100 * (t / pole_for(c).time - 1):+.1f} %)")
    t = _lap(apply_layout(read_tumftm_csv(data / "Catalunya_raceline.csv"), "2023"))
    d = 100 * (t / pole_for("Catalunya", "2023").time - 1)
    verdict = "met" if abs(d) <= 3.0 else "not met"
    return (
        f"{parts[0]}, {parts[1]}, Catalunya {t:.2f} s on the 2023 layout\n"
        f"(`--layout 2023`, the database's chicane removed; {d:+.1f} %: {verdict}).\n"
    )


def replace_blocks(text: str, new: Mapping[str, str]) -> str:
    """``text`` with the body of every ``laps`` block replaced by ``new[name]`` (an unknown
    name raises ``KeyError`` naming the block): :func:`cueing.doctext.replace_blocks`."""
    return doctext.replace_blocks(text, new, marker="laps")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cueing.io.doctext", description=__doc__)
    parser.add_argument("--check", action="store_true", help="exit 1 if the file differs")
    args = parser.parse_args(argv)
    stale = doctext.update_files(DOC_FILES, blocks(), args.check, marker="laps")
    return 1 if (args.check and stale) else 0


if __name__ == "__main__":
    sys.exit(main())
