"""Plots of a run, in the style of the paper's Figure 1 (Salisbury & Limebeer): platform
acceleration, velocity and displacement with their limits, and the specific force perceived
by the car driver and by the simulator driver. Angles are shown in degrees."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .fileio import atomic_write

__all__ = ["AxisLimits", "figure1", "lap_figure"]

AxisLimits = Mapping[str, tuple[float, float]]  # "displacement", "velocity", "acceleration"

_AXIS = {"surge": "x", "sway": "y", "heave": "z"}


def figure1(
    runs: Mapping[str, NDArray[np.void]],
    path: str | Path,
    dof: str = "surge",
    limits: AxisLimits | None = None,
    title: str = "",
    baselines: Mapping[str, NDArray[np.void]] | None = None,
    switches: Mapping[str, Sequence[float]] | None = None,
) -> Path:
    """Write a PNG: one column of panels, every run in ``runs`` overlaid.

    ``runs`` maps a label (e.g. the algorithm) to a result array of
    :meth:`cueing.cosim.CoSimulation.run`. ``baselines`` (same labels, optional) are drawn
    thin and dotted in the run's colour (the paper's Figure 5: improved miscues against the
    baseline); ``switches`` maps labels to phase-switch times [s], drawn as dashed vertical
    lines in the run's colour. The file is written atomically.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    axis = _AXIS[dof]
    fig, axes = plt.subplots(5, 1, figsize=(8.5, 12), sharex=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    panels: Sequence[tuple[str, str, str]] = (
        ("acceleration", f"platform.acceleration.{dof}", "acceleration [m/s²]"),
        ("velocity", f"platform.velocity.{dof}", "velocity [m/s]"),
        ("displacement", f"platform.pose.{dof}", "displacement [m]"),
    )
    first = next(iter(runs.values()))
    t0 = first["time"]
    for i, (label, r) in enumerate(runs.items()):
        c = colors[i % len(colors)]
        t = r["time"]
        for ax, (_, name, _) in zip(axes[:3], panels, strict=False):
            ax.plot(t, r[name], color=c, label=label)
            if baselines and label in baselines:
                b = baselines[label]
                ax.plot(b["time"], b[name], color=c, ls=":", lw=1.0, label=f"{label} (baseline)")
        for ts in (switches or {}).get(label, ()):
            for ax in axes:
                ax.axvline(ts, color=c, ls="--", lw=0.8)
        axes[3].plot(
            t, r[f"sim.perceived_specific_force.{axis}"], color=c, label=f"simulator ({label})"
        )
        axes[4].plot(
            t,
            np.degrees(r["platform.pose.pitch" if axis == "x" else "platform.pose.roll"]),
            color=c,
            label=label,
        )
    axes[3].plot(t0, first[f"car.perceived_specific_force.{axis}"], "k--", label="car")
    axes[3].plot(
        t0, first[f"car.specific_force.{axis}"], color="0.6", lw=0.8, label="car (not perceived)"
    )
    for ax, (key, _, ylabel) in zip(axes[:3], panels, strict=False):
        ax.set_ylabel(ylabel)
        if limits and key in limits:
            lo, hi = limits[key]
            for v in (lo, hi):
                ax.axhline(v, color="r", ls=":", lw=1)
    axes[3].set_ylabel(f"perceived f_{axis} [m/s²]")
    axes[4].set_ylabel("pitch [deg]" if axis == "x" else "roll [deg]")
    axes[-1].set_xlabel("time [s]")
    axes[0].legend(loc="best", fontsize=8)
    axes[3].legend(loc="best", fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(title or f"Platform {dof}: demand limits dotted red")
    fig.tight_layout()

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
    the g-g diagram. Written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = 9.80665
    d = np.asarray(motion.lap_distance)
    wrap = np.flatnonzero(np.diff(d) < 0.0)
    end = int(wrap[0]) + 1 if wrap.size else d.size
    d = d[:end]
    fx = motion.specific_force[:end, 0] / g
    fy = motion.specific_force[:end, 1] / g
    fig = plt.figure(figsize=(11, 8))
    grid = fig.add_gridspec(3, 2, width_ratios=(2.2, 1.0))
    ax_v = fig.add_subplot(grid[0, 0])
    ax_x = fig.add_subplot(grid[1, 0], sharex=ax_v)
    ax_y = fig.add_subplot(grid[2, 0], sharex=ax_v)
    ax_gg = fig.add_subplot(grid[:, 1])
    ax_v.plot(d, motion.speed[:end] * 3.6)
    ax_v.set_ylabel("speed [km/h]")
    ax_x.plot(d, fx)
    ax_x.set_ylabel("longitudinal [g]")
    ax_y.plot(d, fy)
    ax_y.set_ylabel("lateral [g]")
    ax_y.set_xlabel("lap distance [m]")
    for ax in (ax_v, ax_x, ax_y):
        ax.grid(alpha=0.3)
        for a, b in zip(schedule[::2], schedule[1::2], strict=False):
            ax.axvspan(a, b, color="tab:red", alpha=0.15, lw=0)
    ax_gg.plot(fy, fx, lw=0.8)
    ax_gg.set_xlabel("lateral [g]")
    ax_gg.set_ylabel("longitudinal [g]")
    ax_gg.set_aspect("equal")
    ax_gg.grid(alpha=0.3)
    ax_gg.set_title("g-g diagram")
    lap_time = float(motion.time[end - 1])
    shaded = ", miscue phases of the track schedule shaded" if schedule else ""
    fig.suptitle(f"{track_name}: lap {lap_time:.2f} s{shaded}")
    fig.tight_layout()
    return _save_png(fig, path, dpi=100)
