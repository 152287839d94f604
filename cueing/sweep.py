"""Tuning sweeps: many scenario variants through the FMU chain, on Dask.

A sweep file (TOML) names a base scenario and the overrides of each case::

    [sweep]
    name = "tuning"
    scenario = "lap.toml"            # base scenario, relative to this file
    mode = "product"                 # "product" (every combination) or "list"
    figure = { metric = "perceived_specific_force.x.rms_error",
               parameter = "cueing.classical.surge_gain" }   # optional

    [parameters]                     # mode = "product": a list of values per key
    "cueing.algorithm" = ["classical", "lqg"]
    "cueing.classical.surge_gain" = [0.1, 0.2]
    "vehicle.lap.track_file" = ["../../shared/data/tracks/Monza_raceline.csv", "..."]

    [[case]]                         # mode = "list": one table of overrides per case
    "cueing.algorithm" = "mpc"

Keys are dotted scenario keys (``table.key``, :func:`cueing.scenario.load_scenario`
``overrides``); a value whose key ends in ``_file`` is a path relative to the sweep file,
or, starting with ``{tracks}/``, in the shared circuit folder
(:func:`cueing.io.track_data_dir`: ``$CUEING_TRACK_DATA`` or ``shared/data/tracks`` beside
the checkout).

Each case runs in a Dask worker (:func:`run_case`): it loads the base scenario with its
overrides and runs it with :func:`cueing.runner.run_scenario` into ``DIR/cases/<id>``,
building its FMU instances inside the worker (FMU objects are never pickled). The FMU
files are built (or checked) once by the client, and extracted once into ``DIR/.fmus/``
(removed when the sweep ends), before the cases are submitted: every case of every worker
instantiates from those folders, so a worker loads each FMU's binary and imports its
library once, and its later cases pay neither the extraction nor the imports. The lap's
speed profile (:func:`cueing.lap.speed_profile`) and the vestibular models' discretisation
are kept per process, so a worker's later cases on the same circuit skip them too.
Default cluster: a :class:`dask.distributed.LocalCluster` with one worker
process per core and one thread each (pythonfmu runs one Python interpreter per process,
so two FMU instances of one process must not run concurrently); ``scheduler`` (``cueing
sweep --scheduler ADDRESS``) uses an existing cluster, whose workers must see the same
files.

Results: one row per case in ``DIR/sweep.csv`` and ``DIR/sweep.parquet`` (pyarrow): the
case id, its overrides (one column per swept key), ``status`` (``ok`` / ``failed``),
``error`` (the exception of a failed case), the run's metrics flattened
(``perceived_specific_force.x.rms_error``, ``utilisation_demand.stroke``, ...), its wall
time and CPU time [s] (``wall_time``, ``cpu_time``: of the case in its worker). Both
files are rewritten atomically after every finished case, so an
interrupted sweep keeps what it finished; a rerun skips the cases already ``ok`` (the case
id is a hash of its overrides and of the base scenario file) and retries the failed ones.
``DIR/sweep.png``: a metric against a swept parameter, one line per circuit (per
``vehicle.lap.track_file`` or ``vehicle.telemetry_file`` value, else one line).
``DIR/report.html`` (:func:`sweep_report`, self-contained): the sweep, the cases table,
the failed cases' errors, every metric of every case, ``sweep.png``, and interactive plots
of the per-channel RMS error, correlation and peak false cue and of the leg use against
the swept parameter.
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import math
import os
import shutil
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .fileio import atomic_write

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "DEFAULT_METRIC",
    "TRACKS_PLACEHOLDER",
    "Sweep",
    "SweepError",
    "SweepResult",
    "case_id",
    "flatten_metrics",
    "load_sweep",
    "run_case",
    "run_sweep",
    "summary_figure",
    "sweep_report",
]

#: Start of a ``*_file`` value that means the shared circuit folder
#: (:func:`cueing.io.track_data_dir`), wherever the checkout is.
TRACKS_PLACEHOLDER = "{tracks}"

#: Prefix of the folder of ``DIR`` into which the FMUs are extracted once for all cases,
#: removed at the end of :func:`run_sweep`; a new name per sweep (``.fmus-<random>``): a
#: long-lived worker of an external scheduler has the previous sweep's binaries loaded,
#: and ``dlopen`` of the same path would return them instead of the new build's.
UNZIP_FOLDER = ".fmus"

#: Metric of the summary figure unless the sweep names one.
DEFAULT_METRIC = "perceived_specific_force.x.rms_error"
_SWEEP_KEYS = {"name", "scenario", "mode", "figure", "description"}
_CIRCUIT_KEYS = ("vehicle.lap.track_file", "vehicle.telemetry_file")
_TIMES = ("wall_time", "cpu_time")  # [s] per case, measured in the worker


class SweepError(ValueError):
    """A sweep file that cannot be run; the message names the file and the key."""


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: the base scenario and the overrides of each case."""

    name: str
    path: Path
    scenario: Path
    cases: tuple[dict[str, Any], ...]
    keys: tuple[str, ...]
    figure_metric: str = DEFAULT_METRIC
    figure_parameter: str | None = None
    #: SHA-256 of the base scenario file: part of every case id.
    base_digest: str = ""

    def case_id(self, overrides: dict[str, Any]) -> str:
        """:func:`case_id` of a case of this sweep."""
        return case_id(overrides, self.base_digest)


@dataclass
class SweepResult:
    """Rows of a finished sweep (one per case) and the files written."""

    rows: list[dict[str, Any]]
    files: dict[str, Path] = field(default_factory=dict)
    wall_time: float = 0.0
    n_run: int = 0
    n_skipped: int = 0

    @property
    def n_failed(self) -> int:
        return sum(r["status"] != "ok" for r in self.rows)


def _err(path: Path, where: str, msg: str) -> SweepError:
    return SweepError(f"{path}: {where}: {msg}")


def _scalar(path: Path, where: str, v: Any) -> Any:
    if isinstance(v, bool | int | float | str):
        return v
    raise _err(path, where, f"got {v!r}, expected a number, boolean or string")


def _resolve(path: Path, key: str, value: Any) -> Any:
    if key.endswith("_file") and isinstance(value, str) and value:
        if value.startswith(TRACKS_PLACEHOLDER):
            from .io import track_data_dir

            folder = track_data_dir()
            if folder is None:
                raise _err(
                    path, key,
                    f"{value!r}: no shared track folder found (set $CUEING_TRACK_DATA)",
                )  # fmt: skip
            return str(folder / value[len(TRACKS_PLACEHOLDER) :].lstrip("/"))
        return str((path.parent / value).resolve())
    return value


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep file (module docstring)."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise SweepError(f"{p}: cannot read sweep file: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{p}: not valid TOML: {exc}") from exc
    extra = set(data) - {"sweep", "parameters", "case"}
    if extra:
        raise _err(p, f"[{sorted(extra)[0]}]", "unknown table, expected sweep, parameters, case")
    meta = data.get("sweep")
    if not isinstance(meta, dict):
        raise _err(p, "[sweep]", "missing table (it needs name and scenario)")
    for k in meta:
        if k not in _SWEEP_KEYS:
            raise _err(p, f"[sweep] {k}", f"unknown key, expected one of {sorted(_SWEEP_KEYS)}")
    name = meta.get("name")
    if not isinstance(name, str) or not name.strip():
        raise _err(p, "[sweep] name", f"got {name!r}, expected a non-empty string")
    sc = meta.get("scenario")
    if not isinstance(sc, str) or not sc:
        raise _err(p, "[sweep] scenario", f"got {sc!r}, expected a scenario file path")
    scenario = (p.parent / sc).resolve()
    if not scenario.is_file():
        raise _err(p, "[sweep] scenario", f"file {scenario} not found")
    mode = meta.get("mode", "product")
    if mode not in ("product", "list"):
        raise _err(p, "[sweep] mode", f"got {mode!r}, expected 'product' or 'list'")
    cases: list[dict[str, Any]] = []
    if mode == "product":
        params = data.get("parameters")
        if not isinstance(params, dict) or not params:
            raise _err(p, "[parameters]", "missing or empty (mode = 'product' needs lists)")
        if "case" in data:
            raise _err(p, "[[case]]", "given with mode = 'product'; use mode = 'list'")
        keys = list(params)
        lists = []
        for k in keys:
            vals = params[k]
            if not isinstance(vals, list) or not vals:
                raise _err(p, f"[parameters] {k}", f"got {vals!r}, expected a non-empty list")
            lists.append([_resolve(p, k, _scalar(p, f"[parameters] {k}", v)) for v in vals])
        cases = [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*lists)]
    else:
        raw = data.get("case")
        if not isinstance(raw, list) or not raw:
            raise _err(p, "[[case]]", "missing (mode = 'list' needs [[case]] tables)")
        if "parameters" in data:
            raise _err(p, "[parameters]", "given with mode = 'list'; use mode = 'product'")
        keys = []
        for i, c in enumerate(raw, start=1):
            if not isinstance(c, dict):
                raise _err(p, f"[[case]] {i}", "expected a table")
            flat = _flatten(c)
            for k in flat:
                if k not in keys:
                    keys.append(k)
            cases.append(
                {k: _resolve(p, k, _scalar(p, f"[[case]] {i} {k}", v)) for k, v in flat.items()}
            )
    for k in keys:
        if len(k.split(".")) < 2:
            raise _err(p, f"key {k!r}", "expected 'table.key' (e.g. 'cueing.algorithm')")
    ids = [case_id(c) for c in cases]  # unique overrides (the base is common)
    if len(set(ids)) != len(ids):
        raise _err(p, "cases", "two cases have the same overrides")
    fig = meta.get("figure", {})
    if not isinstance(fig, dict) or set(fig) - {"metric", "parameter"}:
        raise _err(p, "[sweep] figure", f"got {fig!r}, expected {{metric = ..., parameter = ...}}")
    parameter = fig.get("parameter")
    if parameter is not None and parameter not in keys:
        raise _err(p, "[sweep] figure.parameter", f"got {parameter!r}, not a swept key {keys}")
    return Sweep(
        name=name,
        path=p.resolve(),
        scenario=scenario,
        cases=tuple(cases),
        keys=tuple(keys),
        figure_metric=str(fig.get("metric", DEFAULT_METRIC)),
        figure_parameter=parameter,
        base_digest=hashlib.sha256(scenario.read_bytes()).hexdigest(),
    )


def _flatten(table: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in table.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def case_id(overrides: dict[str, Any], base_digest: str = "") -> str:
    """A stable id of a case: 12 hex digits of the SHA-256 of its sorted overrides and of
    the base scenario's digest (an edited base scenario makes new cases, not resumed ones;
    files the scenario names are not hashed)."""
    text = json.dumps([base_digest, sorted(overrides.items())], default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def flatten_metrics(metrics: dict[str, Any]) -> dict[str, float]:
    """The scalar comparison metrics of a run (:func:`cueing.runner.compute_metrics`) as
    one flat row: per-axis errors, leg utilisation, violation counts."""
    row: dict[str, float] = {}
    for axis, values in metrics.get("axes", {}).items():
        for k, v in values.items():
            if isinstance(v, int | float) and not isinstance(v, bool):
                row[f"{axis}.{k}"] = float(v)
    for group in ("utilisation_demand", "utilisation_achieved", "peak"):
        for k, v in (metrics.get(group) or {}).items():
            row[f"{group}.{k}"] = float(v)
    for k in ("n_limit_violations", "end_stop_hits"):
        if k in metrics:
            row[k] = float(metrics[k])
    return row


def run_case(
    scenario: str,
    overrides: dict[str, Any],
    out_dir: str,
    fmu_dir: str,
    cid: str = "",
    unzip_dirs: dict[str, str] | None = None,
) -> dict[str, Any]:
    """One case, in a worker: the scenario with its overrides through the FMU chain
    (FMUs instantiated here from ``fmu_dir``, or from the extracted folders
    ``unzip_dirs``: FMU name -> folder, shared by all cases). Never raises: a failure is
    the row's ``status = "failed"`` with the error. ``cid``: the case id (default
    :func:`case_id` of the overrides alone)."""
    from .runner import run_scenario
    from .scenario import load_scenario

    cid = cid or case_id(overrides)
    row: dict[str, Any] = {"case": cid, **overrides}
    t0 = time.perf_counter()
    c0 = time.process_time()
    try:
        sc = load_scenario(scenario, overrides)
        run = run_scenario(
            sc,
            Path(out_dir) / "cases" / cid,
            fmu_dir=Path(fmu_dir),
            progress=False,
            plot=False,
            unzip_dirs={k: Path(v) for k, v in (unzip_dirs or {}).items()},
        )
        row.update(flatten_metrics(run.metrics))
        row["status"] = "ok"
        row["error"] = ""
    except BaseException as exc:  # a case's failure is data, not the sweep's
        if isinstance(exc, KeyboardInterrupt | SystemExit):
            raise
        row["status"] = "failed"
        last = traceback.extract_tb(exc.__traceback__)[-1:] if exc.__traceback__ else []
        where = f" (at {Path(last[0].filename).name}:{last[0].lineno})" if last else ""
        row["error"] = f"{type(exc).__name__}: {exc}{where}"
    row["wall_time"] = time.perf_counter() - t0
    row["cpu_time"] = time.process_time() - c0  # of the worker process, all its threads
    return row


def _read_rows(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    with path.open(newline="", encoding="utf-8") as fh:
        return [dict(r) for r in csv.DictReader(fh)]


def _write_tables(rows: list[dict[str, Any]], keys: tuple[str, ...], out: Path) -> None:
    """sweep.csv and sweep.parquet, atomically; columns: case, overrides, status, error,
    metrics (sorted), wall_time, cpu_time."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    metric_cols = sorted({k for r in rows for k in r} - {"case", "status", "error", *_TIMES, *keys})
    cols = ["case", *keys, "status", "error", *metric_cols, *_TIMES]
    with atomic_write(out / "sweep.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({c: r.get(c, "") for c in cols})

    def column(c: str) -> list[Any]:
        vals = [r.get(c) for r in rows]
        vals = [None if v == "" else v for v in vals]
        if c in metric_cols or c in _TIMES:
            return [None if v is None else float(v) for v in vals]
        if all(isinstance(v, int | float) and not isinstance(v, bool) for v in vals):
            return vals
        return [None if v is None else str(v) for v in vals]

    table = pa.table({c: column(c) for c in cols})
    with atomic_write(out / "sweep.parquet", "wb") as fh:
        pq.write_table(table, fh)


def _typed(row: dict[str, Any], sweep: Sweep) -> dict[str, Any]:
    """A row read back from sweep.csv with its override values typed as in the sweep."""
    cid = row.get("case")
    for c in sweep.cases:
        if sweep.case_id(c) == cid:
            out = dict(row)
            out.update(c)
            return out
    return row


def run_sweep(
    sweep: Sweep,
    out_dir: str | Path,
    scheduler: str | None = None,
    n_workers: int | None = None,
    fmu_dir: Path | None = None,
    progress: bool = True,
) -> SweepResult:
    """Run the cases not yet ``ok`` in ``out_dir/sweep.csv`` on Dask (module docstring)."""
    from dask.distributed import Client, LocalCluster, as_completed

    from .runner import ensure_fmus

    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ids = [sweep.case_id(c) for c in sweep.cases]
    previous = {r["case"]: _typed(r, sweep) for r in _read_rows(out / "sweep.csv")}
    done = {cid for cid, r in previous.items() if r.get("status") == "ok" and cid in ids}
    todo = [c for c, cid in zip(sweep.cases, ids, strict=True) if cid not in done]
    rows: dict[str, dict[str, Any]] = {cid: previous[cid] for cid in done}
    fmus = ensure_fmus(fmu_dir, quiet=not progress)
    folder = str(next(iter(fmus.values())).parent)
    if todo:
        unzipped = Path(tempfile.mkdtemp(prefix=UNZIP_FOLDER + "-", dir=out))
        unzip_dirs = _extract_fmus(fmus, unzipped)
        cluster = None
        if scheduler is None:
            workers = n_workers or os.cpu_count() or 1
            cluster = LocalCluster(
                n_workers=min(workers, len(todo)),
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
            )
        client = Client(cluster if cluster is not None else scheduler)
        bar = None
        try:
            futures = [
                client.submit(
                    run_case, str(sweep.scenario), c, str(out), folder, cid, unzip_dirs,
                    key=f"case-{cid}", pure=False,
                )
                for c, cid in zip(todo, [sweep.case_id(c) for c in todo], strict=True)
            ]  # fmt: skip
            if progress:
                from tqdm import tqdm

                bar = tqdm(total=len(futures), desc=sweep.name, unit="case")
            for fut in as_completed(futures):
                try:
                    row = fut.result()
                except Exception as exc:  # the worker died: the case is recorded as failed
                    cid = str(fut.key).removeprefix("case-")
                    case = next(c for c in todo if sweep.case_id(c) == cid)
                    error = f"{type(exc).__name__}: {exc}"
                    row = {"case": cid, **case, "status": "failed", "error": error}
                    row["wall_time"] = row["cpu_time"] = math.nan
                rows[row["case"]] = row
                _write_tables([rows[i] for i in ids if i in rows], sweep.keys, out)
                if bar is not None:
                    bar.update(1)
        finally:
            if bar is not None:
                bar.close()
            client.close()
            if cluster is not None:
                cluster.close()
            shutil.rmtree(unzipped, ignore_errors=True)
    ordered = [rows[i] for i in ids if i in rows]
    _write_tables(ordered, sweep.keys, out)
    files = {"csv": out / "sweep.csv", "parquet": out / "sweep.parquet"}
    fig = summary_figure(ordered, sweep, out / "sweep.png")
    if fig is not None:
        files["figure"] = fig
    result = SweepResult(
        ordered, files, time.perf_counter() - t0, n_run=len(todo), n_skipped=len(done)
    )
    files["report"] = sweep_report(out / "report.html", sweep, result, fmus)
    return result


def _extract_fmus(fmus: dict[str, Path], folder: Path) -> dict[str, str]:
    """Each FMU extracted once into ``folder/<name>``, for every case and worker of the
    sweep (:class:`cueing.cosim.CoSimulation` ``unzip_dirs``); the client removes the
    folder when the sweep ends."""
    from fmpy import extract

    folder.mkdir(parents=True, exist_ok=True)
    return {n: str(extract(str(p), unzipdir=str(folder / n))) for n, p in fmus.items()}


def _circuit(row: dict[str, Any]) -> str:
    for k in _CIRCUIT_KEYS:
        v = row.get(k)
        if v:
            name = Path(str(v)).stem
            for suffix in ("_raceline", "_centreline", "_centerline"):
                name = name.removesuffix(suffix)
            return name
    return "scenario"


def _series(
    rows: list[dict[str, Any]], sweep: Sweep, metric: str
) -> tuple[str, list[str], dict[str, tuple[list[Any], list[float]]]]:
    """The lines of a metric against the sweep's parameter (the named one, else the first
    swept key with numbers, else the first key): ``(parameter, categories, {label: (x,
    y)})``, one line per circuit and per value of the other swept keys, sorted along the
    parameter; failed cases and cases without the metric are left out. ``categories`` is
    empty for a numeric parameter, else the sorted values (``x`` are then their indices)."""
    ok = [r for r in rows if r.get("status") == "ok" and _finite(r.get(metric))]
    keys = list(sweep.keys)
    param = sweep.figure_parameter
    if param is None:
        numeric = [
            k for k in keys if k not in _CIRCUIT_KEYS
            and all(isinstance(r.get(k), int | float) for r in rows)
        ]  # fmt: skip
        param = numeric[0] if numeric else keys[0]
    others = [k for k in keys if k != param and k not in _CIRCUIT_KEYS]
    categorical = not all(isinstance(r.get(param), int | float) for r in ok)
    cats = sorted({str(r.get(param)) for r in ok}) if categorical else []
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in ok:
        label = _circuit(r) + "".join(f", {k.split('.')[-1]}={r.get(k)}" for k in others)
        groups.setdefault(label, []).append(r)
    lines = {}
    for label, rs in sorted(groups.items()):
        xs = [cats.index(str(r[param])) if categorical else r[param] for r in rs]
        order = sorted(range(len(rs)), key=lambda i: xs[i])
        lines[label] = ([xs[i] for i in order], [float(rs[i][metric]) for i in order])
    return param, cats, lines


def _finite(v: Any) -> bool:
    try:
        return math.isfinite(float(v))
    except (TypeError, ValueError):
        return False


def summary_figure(rows: list[dict[str, Any]], sweep: Sweep, path: Path) -> Path | None:
    """The sweep's metric against its parameter (:func:`_series`: one line per circuit and
    per value of the other swept keys); failed cases left out. None if no case
    succeeded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    param, cats, lines = _series(rows, sweep, sweep.figure_metric)
    if not lines:
        return None
    n_ok = sum(len(x) for x, _ in lines.values())
    from .report import algorithm_color

    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    for i, (label, (xs, ys)) in enumerate(lines.items()):  # colours as in report.html
        ax.plot(xs, ys, "o-", label=label, color=algorithm_color(label, i))
    if cats:
        ax.set_xticks(range(len(cats)), cats)
    ax.set_xlabel(param)
    ax.set_ylabel(sweep.figure_metric)
    ax.set_title(f"sweep {sweep.name}: {n_ok} of {len(rows)} cases")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=110)
    plt.close(fig)
    return path


#: Per-metric plots of the sweep report: (title, metric name suffixes, unit); a panel per
#: metric the rows have (``<axis>.<suffix>`` for the per-channel metrics).
_REPORT_PLOTS: tuple[tuple[str, str], ...] = (
    ("RMS perceived error per channel", "rms_error"),
    ("Correlation of perceived motion per channel", "correlation"),
    ("Peak false cue per channel", "peak_false_cue"),
)
_CHANNEL_LABELS = {
    "perceived_specific_force": ("f", "m/s²"),
    "perceived_angular_velocity": ("ω", "rad/s"),
}
_LEG_METRICS = tuple(f"utilisation_demand.{k}" for k in ("stroke", "velocity", "acceleration"))


def sweep_report(
    path: Path, sweep: Sweep, result: SweepResult, fmus: dict[str, Path] | None = None
) -> Path:
    """``report.html`` of a sweep (:func:`cueing.report_html.write_report`): the sweep, its
    cases (overrides, status, headline metrics, times), the failed cases' errors, every
    metric of every case, ``sweep.png`` embedded, and interactive plots of each metric
    against the swept parameter (one line per circuit, as :func:`summary_figure`)."""
    from .report_html import Table, _package_version, fmu_versions, write_report

    rows = result.rows
    keys = list(sweep.keys)
    metrics = sorted({k for r in rows for k in r} - {"case", "status", "error", *_TIMES, *keys})
    headline = [sweep.figure_metric, *_LEG_METRICS, "n_limit_violations", "end_stop_hits"]
    headline = list(dict.fromkeys(m for m in headline if m in metrics))

    def num(v: Any) -> Any:
        return float(v) if _finite(v) else (None if v in (None, "") else v)

    cases = Table(
        "Cases",
        ["case", *keys, "status", *headline, *_TIMES],
        [
            [
                r["case"],
                *(_short(r.get(k)) for k in keys),
                r.get("status"),
                *(num(r.get(m)) for m in headline),
                *(num(r.get(t)) for t in _TIMES),
            ]
            for r in rows
        ],
        notes="Overrides of each case (file paths by name), its status, the summary metric, "
        "the largest leg use (demand, 1 = limit), limit violations and end-stop hits, and the "
        "case's wall and CPU time in its worker [s]. All metrics: the table below and "
        "sweep.csv / sweep.parquet.",
    )
    tables = [cases]
    failed = [r for r in rows if r.get("status") != "ok"]
    if failed:
        errors = [[r["case"], r["error"]] for r in failed]
        tables.append(Table("Failed cases", ["case", "error"], errors))
    tables.append(
        Table(
            "All metrics (one column per case)",
            ["metric", *(r["case"] for r in rows)],
            [[m, *(num(r.get(m)) for r in rows)] for m in metrics],
            notes="Names as in sweep.csv: <channel>.<metric> (cueing.metrics, units of the "
            "channel), utilisation_* (largest fraction of a leg limit), peak.*.",
        )
    )
    figures = []
    param = ""
    for title, suffix in _REPORT_PLOTS:
        names = [m for m in metrics if m.endswith("." + suffix) and m.count(".") == 2]
        names.sort(key=lambda m: (m.split(".")[0] != "perceived_specific_force", m))  # f first
        plot = _metric_plot(rows, sweep, title, names)
        if plot is not None:
            figures.append(plot)
    leg_metrics = [m for m in _LEG_METRICS if m in metrics]
    legs = _metric_plot(rows, sweep, "Largest leg use (demand; 1 = the limit)", leg_metrics)
    if legs is not None:
        figures.append(legs)
    if figures:
        param = figures[0].x_label
    n_ok = sum(r.get("status") == "ok" for r in rows)
    meta: dict[str, Any] = {
        "sweep": sweep.name,
        "sweep file": str(sweep.path),
        "base scenario": str(sweep.scenario),
        "swept keys": keys,
        "cases": f"{len(rows)} ({n_ok} ok, {len(rows) - n_ok} failed; {result.n_run} run now, "
        f"{result.n_skipped} from an earlier run)",
        "wall time of this run [s]": round(result.wall_time, 1),
        "plotted against": param or None,
        "cueing package": _package_version(),
    }
    for name, v in fmu_versions(fmus or {}).items():
        meta[f"{name}.fmu"] = v
    png = result.files.get("figure")
    images = [(f"sweep.png: {sweep.figure_metric}", png)] if png is not None else []
    return write_report(path, f"sweep {sweep.name}", tables, figures, meta, images=images)


def _short(v: Any) -> Any:
    """A file path as its name (a sweep's table stays readable); other values as given."""
    if isinstance(v, str) and os.sep in v:
        return Path(v).name
    return v


def _panel_label(metric: str) -> str:
    """``perceived_specific_force.x.rms_error`` -> ``f_x [m/s²]``; others as they are."""
    parts = metric.split(".")
    if len(parts) == 3 and parts[0] in _CHANNEL_LABELS:
        symbol, unit = _CHANNEL_LABELS[parts[0]]
        return f"{symbol}_{parts[1]}" + ("" if parts[2] == "correlation" else f" [{unit}]")
    return metric.removeprefix("utilisation_demand.")


def _metric_plot(rows: list[dict[str, Any]], sweep: Sweep, title: str, metrics: list[str]) -> Any:
    """One panel per metric against the swept parameter (:func:`_series`); None if no
    metric has a finite value."""
    from .report import algorithm_color
    from .report_html import Plot, Trace

    traces = []
    y_labels = []
    param, cats = "", list[str]()
    labels: list[str] = []
    for metric in metrics:
        param, cats, lines = _series(rows, sweep, metric)
        if not lines:
            continue
        y_labels.append(_panel_label(metric))
        for label, (xs, ys) in lines.items():
            if label not in labels:
                labels.append(label)
            i = labels.index(label)  # one colour per line in every panel and in sweep.png
            traces.append(
                Trace(
                    label,
                    [cats[x] for x in xs] if cats else xs,
                    ys,
                    algorithm_color(label, i),
                    row=len(y_labels),
                    show_legend=len(y_labels) == 1,
                    mode="lines+markers",
                )
            )
    if not traces:
        return None
    height = 170 * len(y_labels) + 160
    return Plot(f"{title} against {param}", traces, x_label=param, y_labels=y_labels, height=height)
