"""Plots of a run, in the style of the paper's Figure 1 (Salisbury & Limebeer): platform
acceleration, velocity and displacement with their limits, and the specific force perceived
by the car driver and by the simulator driver. Angles are shown in degrees."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .fileio import atomic_write

__all__ = ["AxisLimits", "figure1"]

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

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        with atomic_write(path, "wb") as handle:
            fig.savefig(handle, dpi=110, format="png")
    finally:
        plt.close(fig)
    return path
