"""Figures of a run or a comparison (matplotlib, one style for all: :data:`STYLE`).

* :func:`figure1` — the paper's Figure 1 (Salisbury & Limebeer) for one freedom: platform
  acceleration, velocity and displacement, the car driver's perceived specific force and the
  simulator driver's on *its own axis* (the simulator's cue is a fraction of the car's: on a
  shared axis it is a flat line), and the tilt;
* :func:`channels_figure` — one row per channel (x, y, z specific force; roll, pitch, yaw
  angular velocity) for six-DOF runs: what the car driver perceives, what the simulator
  driver perceives (own axis), and the platform's pose in that freedom;
* :func:`leg_figure` — the leg space: each leg's stroke, velocity and acceleration use over
  time as a fraction of its limit (1 = the limit, exact: these are the limits that bind);
* :func:`lap_figure` — speed, longitudinal and lateral acceleration over a lap and the g-g
  diagram.

Every algorithm has one colour in every figure (:func:`algorithm_color`); a limit line is
either exact (leg space) or labelled in the legend as the approximation it is (single-axis
limits at the neutral pose); no panel is scaled to numerical noise (:data:`MIN_SPAN`). All
files are written atomically.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .fileio import atomic_write

__all__ = [
    "ALGORITHM_COLORS",
    "MIN_SPAN",
    "STYLE",
    "AxisLimits",
    "algorithm_color",
    "channels_figure",
    "figure1",
    "lap_comparison_figure",
    "lap_figure",
    "leg_figure",
    "line_style",
]

AxisLimits = Mapping[str, tuple[float, float]]  # "displacement", "velocity", "acceleration"

G = 9.80665

#: matplotlib rc settings shared by every figure of the project.
STYLE: dict[str, Any] = {
    "figure.dpi": 100,
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "lines.linewidth": 1.2,
    "axes.spines.top": False,
    "axes.spines.right": False,
}

#: One colour per algorithm, in every figure (a switched run has its algorithm's colour).
ALGORITHM_COLORS: dict[str, str] = {
    "classical": "#1f77b4",  # blue
    "lqg": "#ff7f0e",  # orange
    "mpc": "#2ca02c",  # green
    "noc": "#9467bd",  # purple
    "mpc-preview": "#17becf",  # cyan
    "none": "#7f7f7f",
}
_SPARE = ("#8c564b", "#e377c2", "#bcbd22", "#d62728")
CAR_COLOR = "black"
#: Colours of the six legs (Okabe-Ito, none of them an algorithm's colour).
LEG_COLORS = ("#e69f00", "#56b4e9", "#009e73", "#f0e442", "#0072b2", "#cc79a7")
LIMIT_COLOR = "#d62728"

#: Smallest y-span of a panel per quantity (units of the plot): a signal that stays inside
#: it is drawn at this scale, not blown up to its round-off. Specific force: about three
#: times the 0.17 m/s² perception threshold; angular velocity: 1 deg/s (below the
#: 2.6-3.6 deg/s thresholds, Reid & Nahon 1985); the rest a small fraction of the platform's
#: range.
MIN_SPAN: dict[str, float] = {
    "specific_force": 0.5,  # m/s²
    "angular_velocity": 1.0,  # deg/s
    "acceleration": 0.5,  # m/s² (and deg/s² for rotations)
    "velocity": 0.05,  # m/s (and deg/s)
    "displacement": 0.02,  # m (and deg)
    "angle": 0.5,  # deg
    "utilisation": 1.1,  # fraction of a limit: always show the limit line
}

_TRANSLATIONS = ("surge", "sway", "heave")
_ROTATIONS = ("roll", "pitch", "yaw")
_AXIS = {"surge": "x", "sway": "y", "heave": "z"}
#: (channel, car column, simulator column, pose freedom, is rotation)
CHANNELS: tuple[tuple[str, str, str, str, bool], ...] = tuple(
    (a, f"car.perceived_specific_force.{a}", f"sim.perceived_specific_force.{a}", dof, False)
    for a, dof in zip("xyz", _TRANSLATIONS, strict=True)
) + tuple(
    (dof, f"car.perceived_angular_velocity.{a}", f"sim.perceived_angular_velocity.{a}", dof, True)
    for a, dof in zip("xyz", _ROTATIONS, strict=True)
)


def algorithm_color(label: str, index: int = 0) -> str:
    """The colour of a run labelled ``label`` (``"lqg"``, ``"lqg-switched"``, ...): the
    algorithm's own colour, or a spare colour by ``index`` for a label we do not know."""
    if label in ALGORITHM_COLORS:
        return ALGORITHM_COLORS[label]
    head = label.split("-")[0]
    if head in ALGORITHM_COLORS:
        return ALGORITHM_COLORS[head]
    return _SPARE[index % len(_SPARE)]


def line_style(label: str) -> str:
    """Solid for a method as it is, dashed for a variant of it (``"lqg-switched"``): the
    variant keeps its algorithm's colour."""
    return "-" if label in ALGORITHM_COLORS or "-" not in label else "--"


@contextmanager
def _pyplot() -> Iterator[Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with plt.rc_context(STYLE):  # type: ignore[arg-type]
        yield plt


#: Largest number of points drawn per line (a figure is ~1000 px wide).
MAX_POINTS = 4000


def thin(x: Any, y: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """At most :data:`MAX_POINTS` points of a line: per bucket the first sample and the
    minimum and maximum (in order, each sample once), so peaks and limit crossings stay."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    n = x.size
    if n <= MAX_POINTS:
        return x, y
    edges = np.linspace(0, n, MAX_POINTS // 3 + 1).astype(int)
    idx = [n - 1]
    for a, b in itertools.pairwise(edges):
        seg = y[a:b]
        if seg.size:
            idx += [a, a + int(np.nanargmin(seg)), a + int(np.nanargmax(seg))]
    sel = np.unique(np.asarray(idx))
    return x[sel], y[sel]


def _plot(ax: Any, x: Any, y: Any, *args: Any, **kwargs: Any) -> Any:
    return ax.plot(*thin(x, y), *args, **kwargs)


def _min_span(ax: Any, span: float) -> None:
    """Widen the y-limits of ``ax`` to at least ``span`` around their centre."""
    lo, hi = ax.get_ylim()
    if hi - lo < span:
        mid = 0.5 * (lo + hi)
        ax.set_ylim(mid - 0.5 * span, mid + 0.5 * span)


def _legend_below_title(fig: Any, handles: list[Any], labels: list[str], ncol: int) -> None:
    """One legend for the whole figure, above the panels (never over a trace)."""
    fig.legend(
        handles, labels, loc="upper center", ncol=ncol, bbox_to_anchor=(0.5, 0.965), frameon=False
    )


def _unique_legend(axes: Sequence[Any]) -> tuple[list[Any], list[str]]:
    seen: dict[str, Any] = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if not lab.startswith("_") and lab not in seen:
                seen[lab] = h
    return list(seen.values()), list(seen)


def figure1(
    runs: Mapping[str, NDArray[np.void]],
    path: str | Path,
    dof: str = "surge",
    limits: AxisLimits | None = None,
    title: str = "",
    baselines: Mapping[str, NDArray[np.void]] | None = None,
    switches: Mapping[str, Sequence[float]] | None = None,
) -> Path:
    """Write a PNG of one translational freedom: one column of panels, every run overlaid.

    ``runs`` maps a label (e.g. the algorithm) to a result array of
    :meth:`cueing.cosim.CoSimulation.run` (with the car's perceived motion,
    :func:`cueing.runner.car_perception`). ``limits`` are the single-axis limits at the
    neutral pose (:meth:`cueing.hexapod.Hexapod.single_axis_envelope` and friends), drawn
    dashed and labelled as that approximation: the binding limits are the legs'
    (:func:`leg_figure`). ``baselines`` (same labels, optional) are drawn thin and dotted
    in the run's colour (the paper's Figure 5: improved miscues against the baseline);
    ``switches`` maps labels to phase-switch times [s], drawn as dashed vertical lines in
    the run's colour. The file is written atomically.
    """
    if dof not in _AXIS:
        raise ValueError(f"dof: got {dof!r}, expected one of {tuple(_AXIS)}")
    axis = _AXIS[dof]
    tilt = "pitch" if axis == "x" else "roll"
    panels: Sequence[tuple[str, str, str]] = (
        ("acceleration", f"platform.acceleration.{dof}", "platform acceleration [m/s²]"),
        ("velocity", f"platform.velocity.{dof}", "platform velocity [m/s]"),
        ("displacement", f"platform.pose.{dof}", "platform displacement [m]"),
    )
    with _pyplot() as plt:
        fig, axes = plt.subplots(6, 1, figsize=(8.5, 13), sharex=True)
        first = next(iter(runs.values()))
        for i, (label, r) in enumerate(runs.items()):
            c = algorithm_color(label, i)
            t = r["time"]
            for ax, (_, name, _) in zip(axes[:3], panels, strict=False):
                _plot(ax, t, r[name], color=c, label=label)
                if baselines and label in baselines:
                    b = baselines[label]
                    _plot(
                        ax, b["time"], b[name], color=c, ls=":", lw=1.0, label=f"{label} (baseline)"
                    )
            for ts in (switches or {}).get(label, ()):
                for j, ax in enumerate(axes):
                    ax.axvline(
                        ts,
                        color=c,
                        ls="--",
                        lw=0.8,
                        label=f"{label}: phase switch" if j == 0 else "_switch",
                    )
            _plot(axes[4], t, r[f"sim.perceived_specific_force.{axis}"], color=c, label=label)
            if baselines and label in baselines:
                b = baselines[label]
                _plot(
                    axes[4],
                    b["time"],
                    b[f"sim.perceived_specific_force.{axis}"],
                    color=c,
                    ls=":",
                    lw=1.0,
                    label=f"{label} (baseline)",
                )
            _plot(axes[5], t, np.degrees(r[f"platform.pose.{tilt}"]), color=c, label=label)
        t0 = first["time"]
        _plot(
            axes[3],
            t0,
            first[f"car.specific_force.{axis}"],
            color="0.6",
            lw=0.8,
            label="car specific force (not perceived)",
        )
        _plot(
            axes[3],
            t0,
            first[f"car.perceived_specific_force.{axis}"],
            color=CAR_COLOR,
            ls="--",
            label="car driver perceives",
        )
        for ax, (key, _, ylabel) in zip(axes[:3], panels, strict=False):
            ax.set_ylabel(ylabel)
            if limits and key in limits:
                for v in limits[key]:
                    ax.axhline(
                        v,
                        color=LIMIT_COLOR,
                        ls="--",
                        lw=0.9,
                        label=f"single-axis {dof} limit at neutral (approximation)",
                    )
            _min_span(ax, MIN_SPAN[key])
        axes[3].set_ylabel(f"car: perceived f_{axis} [m/s²]")
        axes[4].set_ylabel(f"simulator: perceived f_{axis} [m/s²]")
        axes[5].set_ylabel(f"platform {tilt} [deg]")
        _min_span(axes[3], MIN_SPAN["specific_force"])
        _min_span(axes[4], MIN_SPAN["specific_force"])
        _min_span(axes[5], MIN_SPAN["angle"])
        axes[3].legend(loc="best", frameon=False)  # never over the car's curves
        axes[-1].set_xlabel("time [s]")
        handles, labels = _unique_legend([axes[0], axes[1], *axes[4:]])
        ncol = min(4, len(labels))
        _legend_below_title(fig, handles, labels, ncol=ncol)
        fig.suptitle(title or f"Platform {dof}", y=0.995)
        rows = -(-len(labels) // max(ncol, 1))
        fig.tight_layout(rect=(0, 0, 1, 0.962 - 0.013 * rows))
        return _save_png(fig, path, dpi=110)


def channels_figure(
    runs: Mapping[str, NDArray[np.void]], path: str | Path, title: str = ""
) -> Path:
    """Write a PNG with one row per channel (x, y, z perceived specific force; roll, pitch,
    yaw perceived angular velocity) and three columns: the car driver's perceived cue, the
    simulator driver's perceived cue (every run overlaid, own axis), and the platform's pose
    in the freedom of that channel. Written atomically."""
    with _pyplot() as plt:
        fig, axes = plt.subplots(6, 3, figsize=(14, 14), sharex=True)
        first = next(iter(runs.values()))
        t0 = first["time"]
        for row, (ch, car, sim, dof, rot) in enumerate(CHANNELS):
            scale = np.degrees(1.0) if rot else 1.0
            unit = "deg/s" if rot else "m/s²"
            what = "ω" if rot else "f"
            ax_c, ax_s, ax_p = axes[row]
            _plot(ax_c, t0, scale * first[car], color=CAR_COLOR, label="car driver perceives")
            for i, (label, r) in enumerate(runs.items()):
                c = algorithm_color(label, i)
                ls = line_style(label)
                _plot(ax_s, r["time"], scale * r[sim], color=c, ls=ls, label=label)
                _plot(
                    ax_p, r["time"], scale * r[f"platform.pose.{dof}"], color=c, ls=ls, label=label
                )
            key = "angular_velocity" if rot else "specific_force"
            ax_c.set_ylabel(f"{ch}: {what} [{unit}]")
            for ax in (ax_c, ax_s):
                _min_span(ax, MIN_SPAN[key])
            ax_p.set_ylabel(f"{dof} [{'deg' if rot else 'm'}]")
            _min_span(ax_p, MIN_SPAN["angle" if rot else "displacement"])
        axes[0, 0].set_title("car driver: perceived")
        axes[0, 1].set_title("simulator driver: perceived (own axis)")
        axes[0, 2].set_title("platform pose (achieved)")
        for ax in axes[-1]:
            ax.set_xlabel("time [s]")
        handles, labels = _unique_legend([axes[0, 0], axes[0, 1]])
        _legend_below_title(fig, handles, labels, ncol=min(6, len(labels)))
        fig.suptitle(title or "Perceived motion per channel", y=0.995)
        fig.tight_layout(rect=(0, 0, 1, 0.95))
        return _save_png(fig, path, dpi=100)


def lap_comparison_figure(
    runs: Mapping[str, NDArray[np.void]], path: str | Path, title: str = ""
) -> Path:
    """Write a PNG of a six-DOF comparison: one row per channel (perceived specific force
    x, y, z; perceived angular velocity roll, pitch, yaw), three columns: the car driver's
    perceived cue (black), every run's simulator-driver cue on its own axis (on the car's
    axis a 3-4 g corner makes every simulator curve a flat line), and the perceived error,
    car minus simulator, per run. One colour per algorithm (:func:`algorithm_color`).
    Written atomically."""
    with _pyplot() as plt:
        fig, axes = plt.subplots(6, 3, figsize=(16, 14), sharex=True)
        first = next(iter(runs.values()))
        t0 = first["time"]
        for row, (ch, car, sim, _dof, rot) in enumerate(CHANNELS):
            scale = np.degrees(1.0) if rot else 1.0
            unit = "deg/s" if rot else "m/s²"
            what = "ω" if rot else "f"
            ax_c, ax_s, ax_e = axes[row]
            _plot(ax_c, t0, scale * first[car], color=CAR_COLOR, lw=1.6, label="car driver")
            for i, (label, r) in enumerate(runs.items()):
                c = algorithm_color(label, i)
                ls = line_style(label)
                _plot(ax_s, r["time"], scale * r[sim], color=c, ls=ls, label=label)
                _plot(ax_e, r["time"], scale * (r[car] - r[sim]), color=c, ls=ls, label=label)
            key = "angular_velocity" if rot else "specific_force"
            ax_c.set_ylabel(f"{ch}: perceived {what} [{unit}]")
            ax_s.set_ylabel(f"{ch}: perceived {what} [{unit}]")
            ax_e.set_ylabel(f"{ch}: error [{unit}]")
            # the zero line only where 0 is the reference (the error): in the perceived
            # columns it would stretch f_z (about the otolith's 3.9 m/s² of gravity) to 0
            ax_e.axhline(0.0, color="0.8", lw=0.6, zorder=0)
            for ax in (ax_c, ax_s, ax_e):
                _min_span(ax, MIN_SPAN[key])
        axes[0, 0].set_title("car driver: perceived")
        axes[0, 1].set_title("simulator driver: perceived (own axis)")
        axes[0, 2].set_title("perceived error: car - simulator")
        for ax in axes[-1]:
            ax.set_xlabel("time [s]")
        handles, labels = _unique_legend([axes[0, 0], axes[0, 1]])
        _legend_below_title(fig, handles, labels, ncol=min(7, len(labels)))
        fig.suptitle(title or "Perceived motion per channel: car against simulator", y=0.995)
        fig.tight_layout(rect=(0, 0, 1, 0.95))
        return _save_png(fig, path, dpi=100)


def _leg_columns(result: NDArray[np.void], fmt: str) -> NDArray[np.float64]:
    return np.column_stack([np.asarray(result[fmt.format(i)], dtype=float) for i in range(1, 7)])


def leg_utilisation(
    result: NDArray[np.void], limits: Mapping[str, float]
) -> dict[str, NDArray[np.float64]]:
    """Achieved leg use (N, 6) of a run: ``|l - l_mid| / half_stroke``, ``|l'| / v_max``,
    ``|l''| / a_max`` from the Platform's achieved leg signals and ``limits``
    (``min_length``, ``max_length``, ``max_velocity``, ``max_acceleration``, as in
    ``metrics.json``)."""
    mid = 0.5 * (limits["max_length"] + limits["min_length"])
    half = 0.5 * (limits["max_length"] - limits["min_length"])
    return {
        "stroke": np.abs(_leg_columns(result, "platform.leg_length[{}]") - mid) / half,
        "velocity": np.abs(_leg_columns(result, "platform.leg_velocity[{}]"))
        / limits["max_velocity"],
        "acceleration": np.abs(_leg_columns(result, "platform.leg_acceleration[{}]"))
        / limits["max_acceleration"],
    }


def leg_figure(
    runs: Mapping[str, NDArray[np.void]],
    path: str | Path,
    limits: Mapping[str, float],
    title: str = "",
) -> Path:
    """Write a PNG of the leg space: stroke, velocity and acceleration use of the six legs
    over time, as fractions of the leg limits (1 = the limit; exact, pose-dependence
    included, unlike the single-axis lines of :func:`figure1`).

    One run: the demand of each leg (the Hexapod FMU's ``leg_*_utilisation[i]``, what the
    safety layer keeps at or below 1) in :data:`LEG_COLORS` (legs 4-6 dashed), and the
    achieved use (Platform FMU, largest over the legs) as a grey band behind them.
    Several runs: each run's largest
    demand use over the legs, in the run's colour (:func:`line_style`). Written
    atomically."""
    kinds = ("stroke", "velocity", "acceleration")
    with _pyplot() as plt:
        fig, axes = plt.subplots(3, 1, figsize=(8.5, 8), sharex=True)
        single = len(runs) == 1
        for i, (label, r) in enumerate(runs.items()):
            c = algorithm_color(label, i)
            t = r["time"]
            achieved = leg_utilisation(r, limits)
            for ax, kind in zip(axes, kinds, strict=True):
                demand = _leg_columns(r, f"leg_{kind}_utilisation[{{}}]")
                if single:
                    # the achieved use as a wide grey band behind the demands (a thin line
                    # on top hid the leg whose demand it equals); legs 4-6 dashed, so a
                    # symmetric manoeuvre's coinciding pair of legs stays visible
                    _plot(
                        ax,
                        t,
                        achieved[kind].max(axis=1),
                        color="0.6",
                        lw=3.0,
                        alpha=0.5,
                        zorder=1,
                        label="achieved, largest over legs",
                    )
                    for j in range(6):
                        _plot(
                            ax,
                            t,
                            demand[:, j],
                            color=LEG_COLORS[j],
                            lw=1.0,
                            ls="-" if j < 3 else (0, (4, 2)),
                            zorder=2,
                            label=f"leg {j + 1} (demand)",
                        )
                else:
                    _plot(ax, t, demand.max(axis=1), color=c, ls=line_style(label), label=label)
        for ax, kind in zip(axes, kinds, strict=True):
            ax.axhline(1.0, color=LIMIT_COLOR, ls="--", lw=1.0, label="leg limit (exact)")
            ax.set_ylabel(f"leg {kind} / limit" if single else f"{kind}: largest leg / limit")
            ax.set_ylim(bottom=0.0)
            _min_span(ax, MIN_SPAN["utilisation"])
            ax.set_ylim(bottom=0.0)
        axes[-1].set_xlabel("time [s]")
        handles, labels = _unique_legend(list(axes))
        _legend_below_title(fig, handles, labels, ncol=4)
        fig.suptitle(title or ("Leg space" if single else "Leg space: demand"), y=0.995)
        fig.tight_layout(rect=(0, 0, 1, 0.92 if single else 0.94))
        return _save_png(fig, path, dpi=110)


def _save_png(fig: Any, path: str | Path, dpi: int) -> Path:
    """Write ``fig`` as a PNG atomically (creating the folder) and close it."""
    import matplotlib.pyplot as plt

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    try:
        with atomic_write(p, "wb") as handle:
            fig.savefig(handle, dpi=dpi, format="png")
    finally:
        plt.close(fig)
    return p


def lap_figure(
    motion: Any, track_name: str, path: str | Path, schedule: Sequence[float] = ()
) -> Path:
    """Write a PNG of a lap (:func:`cueing.lap.lap_motion`): speed, longitudinal and
    lateral acceleration over the lap distance (first lap), with the miscue phases of a
    track schedule (``schedule``: :func:`cueing.lap.braking_switch_distances`) shaded, and
    the g-g diagram (a scatter of the samples: where the lap spends its time).
    Written atomically."""
    d = np.asarray(motion.lap_distance)
    wrap = np.flatnonzero(np.diff(d) < 0.0)
    end = int(wrap[0]) + 1 if wrap.size else d.size
    d = d[:end]
    fx = motion.specific_force[:end, 0] / G
    fy = motion.specific_force[:end, 1] / G
    c = ALGORITHM_COLORS["classical"]
    with _pyplot() as plt:
        fig = plt.figure(figsize=(12, 6.5))
        grid = fig.add_gridspec(3, 2, width_ratios=(2.0, 1.0))
        ax_v = fig.add_subplot(grid[0, 0])
        ax_x = fig.add_subplot(grid[1, 0], sharex=ax_v)
        ax_y = fig.add_subplot(grid[2, 0], sharex=ax_v)
        ax_gg = fig.add_subplot(grid[:, 1])
        _plot(ax_v, d, motion.speed[:end] * 3.6, color=c)
        ax_v.set_ylabel("speed [km/h]")
        _plot(ax_x, d, fx, color=c)
        ax_x.set_ylabel("longitudinal [g]")
        _plot(ax_y, d, fy, color=c)
        ax_y.set_ylabel("lateral [g]")
        ax_y.set_xlabel("lap distance [m]")
        ax_v.set_xlim(d[0], d[-1])
        for ax in (ax_v, ax_x, ax_y):
            for k, (a, b) in enumerate(zip(schedule[::2], schedule[1::2], strict=False)):
                ax.axvspan(
                    a,
                    b,
                    color=LIMIT_COLOR,
                    alpha=0.15,
                    lw=0,
                    label="miscue phase (track schedule)" if k == 0 else None,
                )
        if schedule:
            ax_v.legend(loc="lower right", frameon=False)
        step = max(1, fx.size // 4000)  # the dots of a 100 Hz lap are dense enough
        ax_gg.scatter(fy[::step], fx[::step], s=3, color=c, alpha=0.5, lw=0, rasterized=True)
        ax_gg.set_xlabel("lateral [g]")
        ax_gg.set_ylabel("longitudinal [g]")
        ax_gg.set_aspect("equal", adjustable="datalim")
        ax_gg.set_title("g-g diagram")
        lap_time = float(motion.time[end - 1] - motion.time[0])
        fig.suptitle(f"{track_name}: lap {lap_time:.2f} s")
        fig.tight_layout()
        return _save_png(fig, path, dpi=100)
