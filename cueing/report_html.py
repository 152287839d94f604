"""Self-contained HTML reports (``report.html``) of a run, a comparison or a sweep.

One page: a title, a metadata table (scenario, algorithm, FMU versions and build hashes,
package version), the metrics tables and interactive plotly plots. plotly.js is inlined,
so the file opens offline and can be mailed or archived as it is.

:func:`write_report` is the generic entry point and takes plain Python data (no pandas):
:class:`Table` and :class:`Plot` (or ready ``plotly.graph_objects.Figure`` objects).
:func:`run_report` and :func:`comparison_report` build those for a run's result array and
metrics, and for a comparison. Long traces are thinned to :data:`MAX_POINTS` points per
trace (a min/max envelope per bucket, so peaks survive) to keep the page light; the metrics
are always computed from every sample.

:func:`cueing.sweep.sweep_report` builds the report of a sweep from these (its table,
``sweep.png`` embedded, one plot per metric against the swept parameter).

The file is written atomically.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import math
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .fileio import atomic_write
from .report import (
    CAR_COLOR,
    CHANNELS,
    LIMIT_COLOR,
    MAX_POINTS,
    MIN_SPAN,
    algorithm_color,
    line_style,
    thin,
)
from .summary import ROUND_OFF

__all__ = [
    "MAX_POINTS",
    "Plot",
    "Table",
    "Trace",
    "comparison_report",
    "fmu_versions",
    "metrics_table",
    "run_report",
    "write_report",
]


@dataclass
class Table:
    """A table: ``columns`` names, ``rows`` of cells (str, int, float, None, bool)."""

    title: str
    columns: Sequence[str]
    rows: Sequence[Sequence[Any]]
    notes: str = ""


@dataclass
class Trace:
    """One line of a :class:`Plot` (``row`` counts from 1 in a plot with subplots)."""

    name: str
    x: ArrayLike
    y: ArrayLike
    color: str | None = None
    dash: str | None = None  # "dash", "dot", ...
    row: int = 1
    show_legend: bool = True
    mode: str = "lines"  # plotly scatter mode: "lines", "markers", "lines+markers"


@dataclass
class Plot:
    """A plot of one or more rows of subplots sharing the x axis."""

    title: str
    traces: Sequence[Trace]
    x_label: str = "time [s]"
    y_labels: Sequence[str] = ("",)
    lines: Sequence[tuple[int, float, str]] = field(default_factory=tuple)  # (row, y, label)
    height: int | None = None
    min_spans: Sequence[float] = ()  # per row: smallest y-span (cueing.report.MIN_SPAN)


def _thin(x: NDArray[np.float64], y: NDArray[np.float64]) -> tuple[list[float], list[float]]:
    """:func:`cueing.report.thin` as lists, for plotly."""
    xs, ys = thin(x, y)
    return xs.tolist(), ys.tolist()


def _figure(plot: Plot) -> Any:
    from plotly.subplots import make_subplots

    n_rows = max([1, *(t.row for t in plot.traces)])
    fig = make_subplots(rows=n_rows, cols=1, shared_xaxes=True, vertical_spacing=0.04)
    ranges: dict[int, tuple[float, float]] = {}
    for t in plot.traces:
        y = np.asarray(t.y, dtype=float)
        finite = y[np.isfinite(y)]
        if finite.size:
            lo, hi = ranges.get(t.row, (math.inf, -math.inf))
            ranges[t.row] = (min(lo, float(finite.min())), max(hi, float(finite.max())))
        xs: list[Any]
        try:
            xs, ys = _thin(np.asarray(t.x, dtype=float), y)
        except ValueError:  # categories (a sweep's algorithms, ...): short, as they are
            xs, ys = [str(v) for v in np.asarray(t.x).tolist()], y.tolist()
        line: dict[str, Any] = {"width": 1.3}
        if t.color:
            line["color"] = t.color
        if t.dash:
            line["dash"] = t.dash
        fig.add_scatter(
            x=xs,
            y=ys,
            name=t.name,
            mode=t.mode,
            line=line,
            row=t.row,
            col=1,
            legendgroup=t.name,
            showlegend=t.show_legend,
        )
    for row, level, label in plot.lines:
        fig.add_hline(
            y=level,
            line={"color": LIMIT_COLOR, "dash": "dash", "width": 1},
            row=row,
            col=1,
            annotation_text=label,
            annotation_position="top left",
        )
    for i in range(n_rows):
        label = plot.y_labels[i] if i < len(plot.y_labels) else ""
        fig.update_yaxes(title_text=label, row=i + 1, col=1)
        span = plot.min_spans[i] if i < len(plot.min_spans) else 0.0
        lo, hi = ranges.get(i + 1, (0.0, 0.0))
        if hi - lo < span:  # never scale a panel to round-off
            mid = 0.5 * (lo + hi)
            fig.update_yaxes(range=[mid - 0.5 * span, mid + 0.5 * span], row=i + 1, col=1)
    fig.update_xaxes(title_text=plot.x_label, row=n_rows, col=1)
    fig.update_layout(
        title={"text": plot.title, "y": 0.98, "yanchor": "top"},
        height=plot.height or 230 * n_rows + 120,
        template="plotly_white",
        margin={"l": 70, "r": 20, "t": 90, "b": 50},
        legend={"orientation": "h", "y": 1.02, "yanchor": "bottom"},
    )
    return fig


def _cell(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if math.isnan(v):
            return "n/a"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return "0" if abs(v) < ROUND_OFF else f"{v:.4g}"
    if isinstance(v, (np.floating, np.integer)):
        return _cell(v.item())
    return str(v)


def _table_html(t: Table) -> str:
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in t.columns)
    thead = f"<thead><tr>{head}</tr></thead>" if any(str(c) for c in t.columns) else ""
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(_cell(v))}</td>" for v in row) + "</tr>"
        for row in t.rows
    )
    notes = f'<p class="notes">{html.escape(t.notes)}</p>' if t.notes else ""
    return (
        f'<h2>{html.escape(t.title)}</h2><div class="scroll"><table>{thead}'
        f"<tbody>{body}</tbody></table></div>{notes}"
    )


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:2em auto;
max-width:1200px;color:#222;padding:0 1em}
h1{font-size:1.5em}h2{font-size:1.15em;margin-top:1.6em}
table{border-collapse:collapse;font-size:.85em;margin:.5em 0}
th,td{border:1px solid #ccc;padding:3px 8px;text-align:right}
th{background:#f3f3f3}td{white-space:nowrap}td:first-child,th:first-child{text-align:left}
.notes{font-size:.8em;color:#555;max-width:1100px}.plot{margin:1em 0}
.scroll{overflow-x:auto;max-width:100%}.figure{max-width:100%;height:auto}
"""


def write_report(
    path: str | Path,
    title: str,
    tables: Sequence[Table],
    figures: Sequence[Any],
    metadata: Mapping[str, Any],
    images: Sequence[tuple[str, str | Path]] = (),
) -> Path:
    """Write a self-contained HTML report and return its path.

    Parameters
    ----------
    path : the ``.html`` file (its folder is created).
    title : page title.
    tables : :class:`Table` objects (or mappings with its fields), in order.
    figures : :class:`Plot` objects (or mappings with its fields, or
        ``plotly.graph_objects.Figure``), in order, after the tables.
    metadata : key → value, shown first (e.g. scenario, FMU versions); a value that is a
        mapping is shown as ``k=v`` pairs.
    images : ``(title, PNG file)`` pairs, embedded in the page (base64) after the tables.
    """
    import plotly
    from plotly.offline import get_plotlyjs

    parts: list[str] = []
    meta_rows = [(k, _meta_value(v)) for k, v in metadata.items()]
    meta_rows.append(
        ("report written", _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"))
    )
    meta_rows.append(("plotly", plotly.__version__))
    parts.append(_table_html(Table("Run", ("", ""), meta_rows)))
    for t in tables:
        parts.append(_table_html(t if isinstance(t, Table) else Table(**t)))
    for caption, png in images:
        data = base64.b64encode(Path(png).read_bytes()).decode("ascii")
        parts.append(
            f"<h2>{html.escape(caption)}</h2>"
            f'<img class="figure" alt="{html.escape(caption)}" src="data:image/png;base64,{data}">'
        )
    for i, f in enumerate(figures):
        if isinstance(f, Mapping):
            f = Plot(
                **{k: v for k, v in f.items() if k != "traces"},
                traces=[tr if isinstance(tr, Trace) else Trace(**tr) for tr in f["traces"]],
            )
        fig = _figure(f) if isinstance(f, Plot) else f
        div = fig.to_html(
            full_html=False,
            include_plotlyjs=False,
            div_id=f"plot{i}",
            config={"displaylogo": False},
        )
        parts.append(f'<div class="plot">{div}</div>')
    page = (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{_CSS}</style>"
        f'<script type="text/javascript">{get_plotlyjs()}</script></head><body>'
        f"<h1>{html.escape(title)}</h1>" + "\n".join(parts) + "</body></html>\n"
    )
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(p, "w") as handle:
        handle.write(page)
    return p


def _meta_value(v: Any) -> str:
    if isinstance(v, Mapping):
        return "; ".join(f"{k}={_meta_value(x)}" for k, x in v.items())
    if isinstance(v, (list, tuple)):
        return ", ".join(_meta_value(x) for x in v)
    return _cell(v)


def fmu_versions(fmus: Mapping[str, str | Path]) -> dict[str, str]:
    """Per FMU: modelDescription ``version``, ``generationTool``, generation date and the
    source hash it was built from (``resources/build_hash.txt``), read from the archive."""
    out: dict[str, str] = {}
    for name, path in fmus.items():
        try:
            with zipfile.ZipFile(path) as z:
                root = ElementTree.fromstring(z.read("modelDescription.xml"))
                try:
                    build = z.read("resources/build_hash.txt").decode().strip()[:12]
                except KeyError:
                    build = "unknown"
        except (OSError, KeyError, zipfile.BadZipFile, ElementTree.ParseError) as exc:
            out[name] = f"unreadable ({exc})"
            continue
        a = root.attrib
        out[name] = (
            f"version {a.get('version', '?')}, {a.get('generationTool', '?')}, "
            f"built {a.get('generationDateAndTime', '?')}, source hash {build}"
        )
    return out


_METRIC_COLUMNS = (
    ("rms_error", "RMS error"),
    ("mean_absolute_error", "mean |error|"),
    ("correlation", "correlation"),
    ("delay", "delay [s]"),
    ("peak_false_cue", "peak false cue"),
    ("rms_false_cue", "RMS false cue"),
    ("false_cue_duration", "false cue [s]"),
)


def _delay_cell(m: Mapping[str, Any]) -> Any:
    d = m.get("delay")
    if d is None or (isinstance(d, float) and math.isnan(d)):
        corr = m.get("correlation")
        finite = corr is not None and not (isinstance(corr, float) and math.isnan(corr))
        return "not found" if finite else None
    return d


def metrics_table(metrics: Mapping[str, Any], title: str = "Cueing metrics per channel") -> Table:
    """The per-channel metrics of ``metrics.json`` (``axes``) as a :class:`Table`."""
    rows = []
    for ch, m in metrics["axes"].items():
        row: list[Any] = [ch]
        for key, _ in _METRIC_COLUMNS:
            row.append(_delay_cell(m) if key == "delay" else m.get(key))
        rows.append(row)
    return Table(
        title,
        ("channel", *(label for _, label in _METRIC_COLUMNS)),
        rows,
        notes=(
            "Units of the channel (m/s² for specific force, rad/s for angular velocity). "
            "Error = simulator - car; correlation: Pearson; delay: lag of the largest "
            "cross-correlation within ±0.5 s ('not found' when it lies on the window edge "
            "or is not positive); false cue: the simulator cue where it points the wrong "
            "way or is perceptible while the car's is not (cueing.metrics). "
            "'n/a': a constant signal (no correlation)."
        ),
    )


def _dash(label: str) -> str | None:
    """plotly dash of a run (:func:`cueing.report.line_style`: variants dashed)."""
    return None if line_style(label) == "-" else "dash"


def _perception_plots(runs: Mapping[str, NDArray[np.void]]) -> list[Plot]:
    first = next(iter(runs.values()))
    plots = []
    for ch, car, sim, dof, rot in CHANNELS:
        scale = math.degrees(1.0) if rot else 1.0
        unit = "deg/s" if rot else "m/s²"
        span = MIN_SPAN["angular_velocity" if rot else "specific_force"]
        traces = [Trace("car driver perceives", first["time"], scale * first[car], CAR_COLOR)]
        traces += [
            Trace(label, r["time"], scale * r[sim], algorithm_color(label, i), _dash(label), row=2)
            for i, (label, r) in enumerate(runs.items())
        ]
        traces += [
            Trace(
                label,
                r["time"],
                scale * r[f"platform.pose.{dof}"],
                algorithm_color(label, i),
                _dash(label),
                row=3,
                show_legend=False,
            )
            for i, (label, r) in enumerate(runs.items())
        ]
        plots.append(
            Plot(
                f"Channel {ch}: perceived by the car driver, by the simulator driver (own axis), "
                f"platform {dof}",
                traces,
                y_labels=(
                    f"car [{unit}]",
                    f"simulator [{unit}]",
                    f"{dof} [{'deg' if rot else 'm'}]",
                ),
                height=600,
                min_spans=(span, span, MIN_SPAN["angle" if rot else "displacement"]),
            )
        )
    return plots


def _leg_plot(runs: Mapping[str, NDArray[np.void]]) -> Plot:
    traces = []
    for i, (label, r) in enumerate(runs.items()):
        c = algorithm_color(label, i)
        for row, kind in enumerate(("stroke", "velocity", "acceleration"), start=1):
            u = np.column_stack([r[f"leg_{kind}_utilisation[{j}]"] for j in range(1, 7)])
            traces.append(
                Trace(
                    f"{label} (demand, largest over legs)",
                    r["time"],
                    u.max(axis=1),
                    c,
                    _dash(label),
                    row=row,
                    show_legend=row == 1,
                )
            )
    return Plot(
        "Leg space: largest use of the six legs' limits (1 = the limit)",
        traces,
        y_labels=("stroke / limit", "velocity / limit", "acceleration / limit"),
        lines=[(k, 1.0, "leg limit (exact)") for k in (1, 2, 3)],
        min_spans=(1.1, 1.1, 1.1),
    )


def run_report(
    path: str | Path,
    result: NDArray[np.void],
    metrics: Mapping[str, Any],
    fmus: Mapping[str, str | Path] | None = None,
    label: str | None = None,
) -> Path:
    """``report.html`` of one run (:func:`cueing.runner.run_scenario`'s result and
    metrics)."""
    sc = metrics.get("scenario", {})
    label = label or str(sc.get("algorithm", "run"))
    meta: dict[str, Any] = {
        "scenario": sc.get("name"),
        "scenario file": sc.get("file"),
        "algorithm": sc.get("algorithm"),
        "step size [s]": sc.get("step_size"),
        "stop time [s]": sc.get("stop_time"),
        "wall time [s]": sc.get("wall_time_s"),
        "cueing package": _package_version(),
    }
    for name, v in fmu_versions(fmus or {}).items():
        meta[f"{name}.fmu"] = v
    tables = [metrics_table(metrics), _limits_table({label: metrics})]
    figures = [*_perception_plots({label: result}), _leg_plot({label: result})]
    return write_report(path, f"{sc.get('name', 'run')}: {label}", tables, figures, meta)


def _limits_table(metrics_of: Mapping[str, Mapping[str, Any]]) -> Table:
    rows = []
    for label, m in metrics_of.items():
        ud, ua = m["utilisation_demand"], m["utilisation_achieved"]
        rows.append(
            [
                label,
                ud["stroke"],
                ud["velocity"],
                ud["acceleration"],
                ua["stroke"],
                ua["velocity"],
                ua["acceleration"],
                m["n_limit_violations"],
                m.get("end_stop_hits"),
            ]
        )
    return Table(
        "Leg limits (largest fraction used over the run and the six legs)",
        (
            "run",
            "stroke (demand)",
            "velocity (demand)",
            "acceleration (demand)",
            "stroke (achieved)",
            "velocity (achieved)",
            "acceleration (achieved)",
            "limit violations (demand)",
            "end-stop hits",
        ),
        rows,
    )


def comparison_report(
    path: str | Path,
    title: str,
    rows: Sequence[Mapping[str, Any]],
    runs: Mapping[str, Any],
    fmus: Mapping[str, str | Path] | None = None,
    scenario_file: str | None = None,
) -> Path:
    """``report.html`` of a comparison: its table (``rows``, as ``comparison.csv``), the
    per-run leg table and the perceived-motion and leg plots of every run overlaid
    (``runs``: label → :class:`cueing.runner.RunResult`)."""
    columns = list(rows[0]) if rows else []
    table = Table(
        "Comparison",
        columns,
        [[_delay_cell(r) if c == "delay" else r[c] for c in columns] for r in rows],
        notes="Columns as in comparison.csv (units and meaning in comparison.md); a delay "
        "'not found' lies on the edge of the ±0.5 s window or has no positive "
        "cross-correlation (cueing.metrics).",
    )
    meta: dict[str, Any] = {
        "scenario file": scenario_file,
        "runs": list(runs),
        "cueing package": _package_version(),
    }
    for name, v in fmu_versions(fmus or {}).items():
        meta[f"{name}.fmu"] = v
    results = {k: r.result for k, r in runs.items()}
    tables = [table, _limits_table({k: r.metrics for k, r in runs.items()})]
    figures = [*_perception_plots(results), _leg_plot(results)]
    return write_report(path, title, tables, figures, meta)


def _package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("cueing")
    except PackageNotFoundError:
        return "not installed"
