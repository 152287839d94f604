"""Write a benchmark's figures to ``benchmarks/results/<name>.json`` with their provenance.

The documentation quotes measured figures only from these files (inline markers
``<!--b:NAME:key.path:FMT-->text<!--/b-->``, rewritten by ``python -m cueing.doctext
--bench`` and checked by ``tests/test_doc_numbers.py``): every file says when, on which
commit, at what load and by which command its figures were measured (``meta``).

Use from a script in ``benchmarks/`` (run as ``python benchmarks/x.py``)::

    from results_json import write_results
    write_results(args.json, {"lap": {"wall_s": 83.2}})
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

from cueing.fileio import atomic_write

RESULTS = Path(__file__).resolve().parent / "results"


def commit() -> str:
    """The commit of the source tree, ``+dirty`` with uncommitted changes."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return out + ("+dirty" if dirty else "")


def meta(load_before: tuple[float, float, float] | None = None) -> dict[str, Any]:
    """Provenance of a measurement made now: date (UTC), commit, load averages, command."""
    return {
        "date_utc": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M"),
        "commit": commit(),
        "load_average_before": list(load_before) if load_before else None,
        "load_average_after": list(os.getloadavg()),
        "cpus": os.cpu_count(),
        "machine": platform.machine(),
        "python": platform.python_version(),
        "command": " ".join([Path(sys.argv[0]).as_posix(), *sys.argv[1:]]),
    }


def write_results(
    path: str | Path,
    figures: dict[str, Any],
    load_before: tuple[float, float, float] | None = None,
) -> Path:
    """Write ``figures`` plus ``meta`` (:func:`meta`) atomically to ``path`` (a bare name
    means ``benchmarks/results/<name>.json``); returns the path."""
    path = Path(path)
    if path.suffix != ".json" and path.parent == Path("."):
        path = RESULTS / f"{path}.json"
    if "meta" in figures:
        raise ValueError("figures: the key 'meta' is reserved for the provenance")
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"meta": meta(load_before), **figures}
    with atomic_write(path, "w", encoding="utf-8") as fh:
        fh.write(json.dumps(doc, indent=1, allow_nan=False) + "\n")
    print(f"wrote {path}")
    return path
