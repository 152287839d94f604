"""Result files: atomic output, and the one writer and reader of a run's results.

:func:`atomic_write` is the pattern every result writer uses: write into a temporary file
in the target's folder, flush it to disk, give it the permissions a normally created file
would have (``0o666`` less the umask; ``tempfile`` makes ``0o600`` files), then
``os.replace``. On any failure the temporary file is removed and the target is left as it
was, so a reader never sees a half-written file that looks complete.

:func:`write_results` and :func:`read_results` write and read a run's recorded outputs
(``results.parquet`` by default, ``results.csv`` on request; ``docs/results.md``).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import IO

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "RESULT_FORMATS",
    "ResultsError",
    "atomic_write",
    "read_results",
    "results_path",
    "write_results",
]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_write(
    path: str | os.PathLike[str], mode: str = "wb", **open_kwargs: object
) -> Iterator[IO]:
    """Context manager yielding an open temporary file that replaces ``path`` on success.

    ``mode`` is ``"wb"`` or ``"w"`` (text; pass ``encoding``/``newline`` in
    ``open_kwargs``).
    """
    target = Path(path)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, mode, **open_kwargs) as handle:  # type: ignore[call-overload]
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp_name, 0o666 & ~_umask())
        os.replace(tmp_name, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp_name)
        raise


# ------------------------------------------------------------------ run results
#: Results file formats: ``parquet`` (default) and ``csv``; file name ``results.<format>``.
RESULT_FORMATS = ("parquet", "csv")
#: Parquet compression of results files. With the byte-stream-split encoding of the float
#: columns a lap's file is ~0.63 of its raw doubles (zstd alone: 1.0; docs/results.md).
PARQUET_COMPRESSION = "zstd"


def results_path(folder: str | os.PathLike[str], fmt: str = "parquet") -> Path:
    """The results file of format ``fmt`` in a run's output ``folder``."""
    if fmt not in RESULT_FORMATS:
        raise ValueError(f"format: got {fmt!r}, expected one of {list(RESULT_FORMATS)}")
    return Path(folder) / f"results.{fmt}"


def write_results(
    path: str | os.PathLike[str],
    result: NDArray[np.void],
    metadata: Mapping[str, str] | None = None,
) -> Path:
    """Write a run's structured array atomically as Parquet or CSV (by ``path``'s suffix).

    Parquet: one column per field with its dtype (``float64``; Integer and Boolean outputs
    ``int32``, Booleans as 0/1), zstd-compressed, float columns byte-stream-split encoded
    and the others dictionary encoded, ``metadata`` in the schema's key-value metadata.
    CSV: the FMI cross-check layout (a header of quoted names, one row per time), every
    value in its shortest round-trip form (``repr``: read back exactly).
    """
    target = Path(path)
    fmt = target.suffix.lstrip(".")
    if fmt not in RESULT_FORMATS:
        raise ValueError(f"{target}: suffix {target.suffix!r}, expected .parquet or .csv")
    names = list(result.dtype.names or ())
    if fmt == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.table({n: np.ascontiguousarray(result[n]) for n in names})
        if metadata:
            table = table.replace_schema_metadata(dict(metadata))
        floats = [n for n in names if result.dtype[n].kind == "f"]
        with atomic_write(target, "wb") as handle:
            pq.write_table(
                table,
                handle,
                compression=PARQUET_COMPRESSION,
                use_byte_stream_split=floats or False,
                use_dictionary=[n for n in names if n not in floats] or False,
            )
        return target
    with atomic_write(target, "w", encoding="utf-8", newline="\n") as handle:
        handle.write(",".join(f'"{n}"' for n in names) + "\n")
        for row in result.tolist():  # Python floats and ints: repr is round-trip exact
            handle.write(",".join(map(repr, row)) + "\n")
    return target


def read_results(path: str | os.PathLike[str]) -> NDArray[np.void]:
    """A results file (``.parquet`` or ``.csv``) as a structured array, ``time`` first.

    ``path`` may be a run's output folder: its ``results.parquet``, else its
    ``results.csv``. Parquet columns keep their stored dtypes; CSV columns (no type
    information) are all ``float64``, as :func:`fmpy.util.read_csv` reads them. This is
    the one reader of run results (and of the cross-check CSVs of
    :mod:`cueing.validate`); a missing or unreadable file raises :class:`ResultsError`
    naming it.
    """
    p = Path(path)
    if p.is_dir():
        for fmt in RESULT_FORMATS:
            if results_path(p, fmt).is_file():
                p = results_path(p, fmt)
                break
        else:
            raise ResultsError(f"{p}: no results.parquet or results.csv in this folder")
    if not p.is_file():
        raise ResultsError(f"{p}: results file not found")
    try:
        if p.suffix == ".parquet":
            import pyarrow.parquet as pq

            table = pq.read_table(p)
            cols = {n: table.column(n).to_numpy() for n in table.column_names}
        else:
            cols = _read_csv_columns(p)
    except ResultsError:
        raise
    except Exception as exc:  # pyarrow/numpy raise several types for a broken file
        raise ResultsError(f"{p}: cannot read results: {exc}") from exc
    out = np.empty(len(next(iter(cols.values()))) if cols else 0,
                   dtype=[(n, c.dtype) for n, c in cols.items()])  # fmt: skip
    for n, c in cols.items():
        out[n] = c
    return out


class ResultsError(ValueError):
    """A results file that is missing or cannot be read."""


def _read_csv_columns(path: Path) -> dict[str, NDArray[np.float64]]:
    import pyarrow as pa
    import pyarrow.csv as pacsv

    with open(path, encoding="utf-8") as handle:
        header = handle.readline()
    names = [n.strip().strip('"') for n in header.rstrip("\n").split(",")]
    if not names or names == [""]:
        raise ResultsError(f"{path}: empty header")
    table = pacsv.read_csv(
        path,
        read_options=pacsv.ReadOptions(column_names=names, skip_rows=1),
        convert_options=pacsv.ConvertOptions(column_types=dict.fromkeys(names, pa.float64())),
    )
    return {n: table.column(n).to_numpy() for n in names}
