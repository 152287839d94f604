"""Size of a run's results file per output interval and format (docs/results.md).

Runs ``--scenario`` (default: the built-in flying lap, ``scenarios/lap.toml``) once through
the FMU chain recording every step (``output_interval=None``), then writes its rows at
each interval of ``INTERVALS`` the way the runner keeps them (every ``S / h``-th step and
the final step) with :func:`cueing.fileio.write_results`, Parquet and CSV, and records the
file sizes, the size of Parquet with zstd alone (no byte-stream-split encoding) and of the
raw doubles at every step, the master's in-memory record per step (8 bytes per column),
and the CPU time of writing the default (10 ms) files. Run::

    python benchmarks/results_file_sizes.py --json benchmarks/results/results_file_sizes.json
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from results_json import write_results

from cueing.fileio import PARQUET_COMPRESSION, read_results
from cueing.fileio import write_results as write_results_file
from cueing.runner import run_scenario
from cueing.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
INTERVALS = (0.001, 0.002, 0.005, 0.01)  # [s]
CSV_INTERVALS = (0.001, 0.005, 0.01)


def _rows(n: int, every: int) -> np.ndarray:
    keep = np.arange(0, n, every)
    return keep if keep[-1] == n - 1 else np.append(keep, n - 1)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "lap.toml")
    ap.add_argument("--json", type=Path, default=None, help="write the figures here")
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    sc = load_scenario(args.scenario)
    with tempfile.TemporaryDirectory() as tmp:
        run_scenario(sc, Path(tmp) / "run", progress=False, plot=False, output_interval=None)
        rec = read_results(Path(tmp) / "run" / "results.parquet")
        h = float(sc.step_size)
        n = rec.size
        sizes: dict[str, dict[str, float]] = {}
        write_cpu: dict[str, float] = {}
        for interval in INTERVALS:
            every = max(1, round(interval / h))
            part = rec[_rows(n, every)]
            key = f"{1e3 * interval:g}ms"
            sizes[key] = {}
            for fmt in ("parquet", "csv"):
                if fmt == "csv" and interval not in CSV_INTERVALS:
                    continue
                path = Path(tmp) / f"{key}.{fmt}"
                c0 = time.process_time()
                write_results_file(path, part)
                cpu = time.process_time() - c0
                sizes[key][f"{fmt}_MB"] = path.stat().st_size / 1e6
                if interval == 0.01:
                    write_cpu[fmt] = cpu
        import pyarrow as pa
        import pyarrow.parquet as pq

        plain = Path(tmp) / "plain.parquet"
        names = list(rec.dtype.names or ())
        pq.write_table(
            pa.table({k: np.ascontiguousarray(rec[k]) for k in names}),
            plain,
            compression=PARQUET_COMPRESSION,
        )
        n_columns = len(names)
        figures = {
            "scenario": str(args.scenario.relative_to(ROOT)),
            "duration_s": float(rec["time"][-1] - rec["time"][0]),
            "step_s": h,
            "columns": n_columns,
            "sizes": sizes,
            "parquet_zstd_only_every_step_MB": plain.stat().st_size / 1e6,
            "raw_doubles_every_step_MB": n * n_columns * 8 / 1e6,
            "memory_per_step_kB": n_columns * 8 / 1e3,
            "memory_whole_run_MB": n * n_columns * 8 / 1e6,
            "write_cpu_10ms_s": write_cpu,
        }
    print(figures)
    if args.json is not None:
        write_results(args.json, figures, load_before)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
