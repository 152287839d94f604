"""Compact terminal summaries of a run and of a comparison (rich tables).

Plain text when the output is not a terminal (rich strips the styling), so the summaries
can be logged and searched. Numbers are those of ``metrics.json`` / ``comparison.csv``; a
delay that was not found (:mod:`cueing.metrics`) is printed as "not found".
"""

from __future__ import annotations

import math
import sys
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = ["print_comparison_summary", "print_run_summary"]

_CHANNELS = (
    ("x", "perceived_specific_force.x", "m/s²"),
    ("y", "perceived_specific_force.y", "m/s²"),
    ("z", "perceived_specific_force.z", "m/s²"),
    ("roll", "perceived_angular_velocity.x", "rad/s"),
    ("pitch", "perceived_angular_velocity.y", "rad/s"),
    ("yaw", "perceived_angular_velocity.z", "rad/s"),
)


def _console() -> Any:
    from rich.console import Console

    # markup off: the units in brackets ("delay [s]", "[m/s²]") are text, not rich styles
    return Console(file=sys.stdout, width=110, highlight=False, soft_wrap=True, markup=False)


#: Values below this magnitude are printed as 0: round-off of a channel the run does not
#: move (e.g. 6e-16 m/s² of sway on a straight braking), not a measurement.
ROUND_OFF = 1e-12


def _num(v: Any, fmt: str = ".3g") -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    if isinstance(v, float) and abs(v) < ROUND_OFF:
        v = 0.0
    return format(v, fmt)


def _delay(m: Mapping[str, Any]) -> str:
    d = m.get("delay")
    if d is None or (isinstance(d, float) and math.isnan(d)):
        corr = m.get("correlation")
        return (
            "—" if corr is None or (isinstance(corr, float) and math.isnan(corr)) else ("not found")
        )
    return f"{d:.3f}"


def print_run_summary(
    metrics: Mapping[str, Any],
    files: Iterable[Path],
    violations: Sequence[Any],
    wall_time: float,
) -> None:
    """The summary of ``cueing run``: the six perceived channels, leg use, safety layer,
    files and limit violations."""
    from rich.table import Table

    con = _console()
    sc = metrics["scenario"]
    con.print(
        f"scenario {sc['name']} ({sc.get('algorithm', '?')}): {sc['n_steps']} steps of "
        f"{sc['step_size'] * 1e3:g} ms, {wall_time:.1f} s wall (FMU build and set-up included)"
    )
    table = Table(
        title="perceived error (simulator - car)", title_justify="left", box=None, pad_edge=False
    )
    for col in ("channel", "RMS", "correlation", "delay [s]", "peak false cue", "unit"):
        table.add_column(col, justify="left" if col in ("channel", "unit") else "right")
    axes = metrics["axes"]
    for name, key, unit in _CHANNELS:
        m = axes.get(key)
        if m is None:
            continue
        table.add_row(
            name,
            _num(m["rms_error"]),
            _num(m["correlation"], ".2f"),
            _delay(m),
            _num(m["peak_false_cue"]),
            unit,
        )
    con.print(table)
    u, ua = metrics["utilisation_demand"], metrics["utilisation_achieved"]
    con.print(
        f"leg use, demand (achieved): stroke {u['stroke']:.0%} ({ua['stroke']:.0%}), "
        f"velocity {u['velocity']:.0%} ({ua['velocity']:.0%}), "
        f"acceleration {u['acceleration']:.0%} ({ua['acceleration']:.0%}); "
        f"end-stop hits {metrics.get('end_stop_hits', 0)}"
    )
    s = metrics.get("safety")
    if s is not None:
        first = (
            "" if s["first_active_time"] is None else f", first at t={s['first_active_time']:.3f} s"
        )
        con.print(
            f"safety layer: active at {s['active_samples']} samples{first}, "
            f"{s['fault_samples']} fault samples, "
            f"largest leg acceleration correction {s['max_leg_correction']:.3g} m/s²"
        )
    tm = metrics.get("timing")
    if tm is not None:
        st = tm["step_time_s"]
        line = (
            f"step time median {st['median'] * 1e3:.3f} ms, p99 {st['p99'] * 1e3:.3f} ms, "
            f"max {st['max'] * 1e3:.3f} ms; real-time factor {tm['real_time_factor']:.2f}"
        )
        if tm.get("realtime"):
            line += (
                f"; real time at {sc['step_size'] * 1e3:g} ms: "
                f"{tm['deadline_misses']} of {tm['n_steps']} deadlines missed, "
                f"worst lateness {tm['lateness_s']['max'] * 1e3:.3f} ms"
            )
        con.print(line)
    for path in files:
        con.print(f"wrote {path}")
    if violations:
        con.print(f"{len(violations)} actuator limit violation(s):")
        for v in violations:
            con.print(
                f"  leg {v.leg} {v.limit}: first at t={v.first_time:.3f} s, worst "
                f"{v.worst_value:.4g} at t={v.worst_time:.3f} s (limit {v.limit_value:.4g}), "
                f"{v.n_samples} samples"
            )
    else:
        con.print("no actuator limit violation")


#: (column of comparison.csv, header, format)
_COMPARISON = (
    ("rms_perceived_error", "RMS error [m/s²]", ".2f"),
    ("correlation", "corr.", ".2f"),
    ("peak_false_cue_perceived", "peak false cue", ".2f"),
    ("peak_miscue", "peak miscue", ".2f"),
    ("noc_cost", "eq. (12) cost", ".1f"),
    ("velocity_utilisation_demand", "leg vel. use", ".2f"),
    ("n_limit_violations", "violations", "d"),
)


def print_comparison_summary(
    rows: Sequence[Mapping[str, Any]], files: Iterable[Path], table_file: Path | None = None
) -> None:
    """The summary of ``cueing compare``: one line per run with a few columns (every column
    is in ``comparison.csv`` / ``comparison.md``)."""
    from rich.table import Table

    con = _console()
    lap = bool(rows) and "rms_perceived_error_y" in rows[0]
    table = Table(
        title=(
            "six-DOF lap comparison (all columns in comparison.csv)"
            if lap
            else "comparison (surge; all columns in comparison.csv)"
        ),
        box=None,
        title_justify="left",
        pad_edge=False,
    )
    table.add_column("run", justify="left")
    cols = [c for c in (_LAP_COMPARISON if lap else _COMPARISON) if rows and c[0] in rows[0]]
    for _, head, _fmt in cols:
        table.add_column(head, justify="right")
    for r in rows:
        label = (
            r["algorithm"]
            if r.get("strategy", "baseline") == "baseline"
            else (f"{r['algorithm']}-{r['strategy']}")
        )
        table.add_row(label, *(_num(r[c], f) for c, _h, f in cols))
    con.print(table)
    if table_file is not None:
        con.print(f"full table with the column legend: {table_file}")
    for path in files:
        con.print(f"wrote {path}")


#: (column of a lap comparison.csv, header, format)
_LAP_COMPARISON = (
    ("rms_perceived_error_x", "RMS f_x [m/s²]", ".2f"),
    ("rms_perceived_error_y", "RMS f_y [m/s²]", ".2f"),
    ("correlation_y", "corr. f_y", ".2f"),
    ("rms_perceived_error_yaw", "RMS ω_z [rad/s]", ".3f"),
    ("correlation_yaw", "corr. ω_z", ".2f"),
    ("noc_cost", "six-channel cost", ".1f"),
    ("n_limit_violations", "violations", "d"),
    ("end_stop_hits", "end-stop hits", "d"),
)
