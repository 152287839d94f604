"""The result numbers of the README and ``docs/``, written from a comparison's outputs.

Every number of the braking results in ``README.md`` and ``docs/comparison.md`` sits between
markers ``<!-- results:NAME:begin -->`` / ``<!-- results:NAME:end -->`` and is written by
this module from the files of ``cueing compare scenarios/braking.toml`` (``comparison.csv``
and the classical run's results file, on a 10 ms grid); ``tests/test_doc_numbers.py``
checks that the text in the files equals what a fresh comparison gives.

Usage::

    python -m cueing.doctext DIR            # DIR: output folder of `cueing compare` (both)
    python -m cueing.doctext DIR --check    # exit 1 if a file's numbers differ
    python -m cueing.doctext --laps LAPS    # the six-DOF lap findings (README), from the
                                            # lap comparisons of benchmarks/lap_findings.py
    python -m cueing.doctext --models       # docs/models.md, docs/safety.md: from the
                                            # models alone (seconds, no FMU)
    python -m cueing.doctext --speed        # the README's speed table, from the committed
                                            # benchmarks/results/fmu_step_cost_*.json, and
                                            # the last long property-test run (its log)
    python -m cueing.doctext --bench        # every inline figure <!--b:...--> of README.md
                                            # and docs/*.md, from benchmarks/results/*.json
    python -m cueing.doctext --facts        # benchmarks/results/doc_facts.json: constants
                                            # the library gives, quoted inline (before --bench)
    python -m cueing.doctext --models --speed --bench --check   # tests/test_doc_numbers.py
    python -m cueing.doctext --check        # the same, and --facts: all that needs no run

Inline figures: ``<!--b:NAME:key.path:FMT-->text<!--/b-->`` in the README or any page of
``docs/`` stands for the value at ``key.path`` (dot-separated; integers index lists) of
``benchmarks/results/NAME.json``, formatted with the format spec ``FMT`` (``.2f``, ``.0f``,
``d``, ``.1%``, or empty for ``str``); ``--bench`` rewrites ``text`` from the file. Those
files are written by the benchmark scripts (``benchmarks/results_json.py``), with the date,
commit, load and command of the measurement in their ``meta``.

The model blocks are checked against a fresh computation
(``tests/test_doc_numbers.py``); the speed table against the committed benchmark files
(timings of a fresh run cannot match them): after re-running
``benchmarks/fmu_step_cost.py --json`` for both ``--calls``, run ``--speed``.
"""

from __future__ import annotations

import argparse
import csv
import math
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "DOC_FILES",
    "bench_blocks",
    "bench_value",
    "blocks",
    "doc_facts",
    "inline_figures",
    "lap_findings_block",
    "lap_nothing_cost",
    "main",
    "model_blocks",
    "replace_blocks",
    "replace_inline",
    "speed_block",
]

ROOT = Path(__file__).resolve().parent.parent
#: Files holding result blocks.
DOC_FILES = (
    ROOT / "README.md",
    ROOT / "docs" / "comparison.md",
    ROOT / "docs" / "metrics.md",
    ROOT / "docs" / "scenarios.md",
    ROOT / "docs" / "models.md",
    ROOT / "docs" / "safety.md",
    ROOT / "docs" / "development.md",
    ROOT / "docs" / "lqg-six-dof.md",
    ROOT / "docs" / "compare-laps.md",
    ROOT / "docs" / "fmu-vendor.md",
)
SURGE_THRESHOLD = 0.17  # m/s^2, Reid & Nahon (1985) as in cueing.vestibular


def _read_rows(folder: str | Path) -> list[dict[str, float | str]]:
    """The rows of ``folder/comparison.csv``, numbers as floats, the rest as text."""
    out: list[dict[str, float | str]] = []
    with (Path(folder) / "comparison.csv").open(newline="") as f:
        for r in csv.DictReader(f):
            row: dict[str, float | str] = {}
            for k, v in r.items():
                try:
                    row[k] = float(v)
                except ValueError:
                    row[k] = v
            out.append(row)
    return out


def _rows(folder: Path) -> dict[tuple[str, str], dict[str, float | str]]:
    return {(str(r["algorithm"]), str(r["strategy"])): r for r in _read_rows(folder)}


#: Grid of every number computed from a results file [s]: the comparison's 100 Hz cost grid,
#: which every results file holds whatever its output interval (a multiple of it).
GRID = 0.01


def _columns(folder: Path, names: Sequence[str]) -> dict[str, np.ndarray]:
    """Columns of a run's results file (:func:`cueing.fileio.read_results`) on the
    :data:`GRID` (rows at whole multiples of it), so that the text does not depend on the
    run's output interval."""
    from .fileio import read_results

    r = read_results(folder)
    t = np.asarray(r["time"], dtype=float)
    k = np.round(t / GRID)
    on_grid = np.abs(t - k * GRID) <= 1e-9
    return {n: np.asarray(r[n], dtype=float)[on_grid] for n in names}


_NAMES = {"classical": "classical washout", "lqg": "LQG", "mpc": "MPC", "noc": "NOC"}


def _f(v: float | str, fmt: str) -> str:
    if isinstance(v, str):
        return v
    if not math.isfinite(v):
        return "not found" if fmt == "delay" else "—"
    if fmt == "delay":
        return f"{v:.3f} s"
    if fmt == "%":
        return f"{100 * v:.0f} %"
    return format(v, fmt)


def _doing_nothing_cost(folder: Path) -> float:
    """Eq. (12) with the simulator at rest (perceived surge 0), on the comparison's grid."""
    from .compare import perceived_cost

    cols = _columns(folder / "classical", ("time", "car.perceived_specific_force.x"))
    r = np.zeros(
        cols["time"].size,
        dtype=[
            (n, "f8")
            for n in ("time", "car.perceived_specific_force.x", "sim.perceived_specific_force.x")
        ],
    )
    r["time"] = cols["time"]
    r["car.perceived_specific_force.x"] = cols["car.perceived_specific_force.x"]
    return perceived_cost(r)


def _braking_table(
    rows: Mapping[tuple[str, str], Mapping[str, float | str]], nothing: float
) -> str:
    methods = [m for m in ("classical", "lqg", "mpc", "noc") if (m, "baseline") in rows]
    spec = (
        ("eq. (12) cost [(m/s²)² s]", "noc_cost", ".1f"),
        ("RMS perceived surge error [m/s²]", "rms_perceived_error", ".2f"),
        ("correlation, perceived surge", "correlation", ".3f"),
        ("delay, perceived surge", "delay", "delay"),
        ("peak slowing miscue, demand [m/s²]", "peak_miscue", ".2f"),
        ("peak false cue, perceived [m/s²]", "peak_false_cue_perceived", ".2f"),
        ("peak false cue, cab [m/s²]", "peak_false_cue_cab", ".2f"),
        ("rearward excursion used", "excursion_used", "%"),
        ("leg velocity use (demand)", "velocity_utilisation_demand", ".2f"),
        ("actuator limit violations", "n_limit_violations", ".0f"),
    )
    head = "| | " + " | ".join(m if m != "lqg" else "LQG" for m in methods) + " |"
    head = head.replace("mpc", "MPC").replace("noc", "NOC")
    lines = [head, "|---" * (len(methods) + 1) + "|"]
    for label, col, fmt in spec:
        cells = [_f(rows[(m, "baseline")][col], fmt) for m in methods]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    worse = [m for m in methods if float(rows[(m, "baseline")]["noc_cost"]) > nothing]
    worse_text = ""
    if worse:
        names = " and ".join(_NAMES[m] for m in worse)
        costs = " and ".join(f"{float(rows[(m, 'baseline')]['noc_cost']):.1f}" for m in worse)
        worse_text = (
            f" The {names} cost{'s' if len(worse) == 1 else ''} more than that ({costs}): "
            "the wrong-way cue after the onset adds more perceived error than the onset "
            "cue removes, the same effect as the negative correlation."
        )
    lines.append("")
    lines.append(
        f"Eq. (12) cost of doing nothing (simulator at rest): {nothing:.1f} (m/s²)² s."
        f"{worse_text} "
        "Delay: lag of the largest cross-correlation within ±0.5 s, 'not found' when it "
        "lies on the window edge (cueing.metrics)."
    )
    return "\n".join(lines) + "\n"


def _switched_table(rows: Mapping[tuple[str, str], Mapping[str, float | str]]) -> str:
    lines = [
        "| | peak miscue [m/s²] | onset RMS error [m/s²] | excursion used | first switch |",
        "|---|---|---|---|---|",
    ]
    for m in ("lqg", "mpc", "noc"):
        for st in ("baseline", "switched"):
            if (m, st) not in rows:
                continue
            r = rows[(m, st)]
            sw = r["first_switch_time"]
            lines.append(
                f"| {m.upper()} {st} | {_f(r['peak_miscue'], '.2f')} | "
                f"{_f(r['onset_rms_error'], '.2f')} | {_f(r['excursion_used'], '.2f')} | "
                f"{'—' if not math.isfinite(float(sw)) else f'{float(sw):.3f} s'} |"
            )
    return "\n".join(lines) + "\n"


Rows = Mapping[tuple[str, str], Mapping[str, float | str]]


def _correlation_text(folder: Path, rows: Rows) -> str:
    r = rows[("classical", "baseline")]
    cols = _columns(
        folder / "classical",
        ("time", "car.perceived_specific_force.x", "sim.perceived_specific_force.x"),
    )
    t = cols["time"]
    car = cols["car.perceived_specific_force.x"]
    sim = cols["sim.perceived_specific_force.x"]
    h = float(t[1] - t[0])
    braking = car < -SURGE_THRESHOLD
    wrong = braking & (sim > SURGE_THRESHOLD)
    k_min = int(np.argmin(sim))
    k_max = int(np.argmax(np.where(braking, sim, -np.inf)))
    corr = float(r["correlation"])
    n_lag = round(0.5 / h)
    c0, s0 = car - car.mean(), sim - sim.mean()
    xc = [
        float(np.dot(c0[: car.size - k], s0[k:]))
        if k >= 0
        else float(np.dot(c0[-k:], s0[: car.size + k]))
        for k in range(-n_lag, n_lag + 1)
    ]
    if math.isfinite(float(r["delay"])):
        delay = f"The delay is {float(r['delay']):.3f} s."
    elif max(xc) <= 0.0:
        delay = (
            "The delay is not found: the cross-correlation is negative at every lag within "
            "±0.5 s, so no lag can be read from it."
        )
    else:
        delay = (
            "The delay is not found: the cross-correlation within ±0.5 s is largest on the "
            "window's edge, so no lag can be read from it."
        )
    return (
        f"The classical washout's perceived surge cue correlates at {corr:.3f} with the "
        f"car's (Pearson, whole run). This is what a washout does to a sustained input: "
        f"it answers the braking onset (the simulator driver perceives {sim[k_min]:.2f} m/s² "
        f"at {t[k_min]:.2f} s) and then its high-pass filters bring the platform back while "
        f"the car still brakes: of the {np.count_nonzero(braking) * h:.2f} s in which the car "
        f"driver perceives braking (beyond the {SURGE_THRESHOLD} m/s² threshold), the "
        f"simulator driver perceives a *forward* push for "
        f"{np.count_nonzero(braking & (sim > 0.0)) * h:.2f} s, above the threshold for "
        f"{np.count_nonzero(wrong) * h:.2f} s (up to {sim[k_max]:.2f} m/s² at "
        f"{t[k_max]:.2f} s), while the car's cue is at its largest. The correlation weighs "
        f"that long sustained part, not the onset, hence its sign. {delay}\n"
    )


def lap_block(scenario: str | Path = ROOT / "scenarios" / "lap.toml") -> str:
    """The lap figures of ``docs/scenarios.md``: the lap of ``scenario`` as ``cueing lap``
    computes it (:func:`cueing.lap.speed_profile`, :func:`cueing.lap.lap_motion`)."""
    from .lap import lap_motion, speed_profile
    from .scenario import load_scenario

    sc = load_scenario(scenario)
    setup = sc.lap_setup()
    if setup is None:
        raise ValueError(f"{scenario}: not a source = 'lap' scenario")
    track, car, _count = setup
    prof = speed_profile(track, car)
    motion = lap_motion(track, car, laps=1, dt=sc.step_size)
    g = 9.80665
    f = motion.specific_force
    return (
        f"{track.length / 1000:.2f} km, lap {prof.lap_time:.2f} s, "
        f"{prof.speed.min() * 3.6:.1f} to {prof.speed.max() * 3.6:.1f} km/h, up to "
        f"{-f[:, 0].min() / g:.2f} g braking, {f[:, 0].max() / g:.2f} g acceleration and "
        f"{np.abs(f[:, 1]).max() / g:.2f} g cornering after smoothing\n"
    )


def hexapod_block() -> str:
    """The default hexapod of ``docs/models.md``: the published Moog 6DOF2000E targets
    (:data:`cueing.hexapod.MOOG_6DOF2000E_PUBLISHED`) and what the fitted geometry gives
    (:func:`cueing.hexapod.default_hexapod`: single-axis envelope, rate and acceleration
    limits at neutral)."""
    from .hexapod import MOOG_6DOF2000E_PUBLISHED as PUB
    from .hexapod import default_hexapod, default_parameters

    g = 9.80665
    h = default_hexapod()
    par = default_parameters()
    env = h.single_axis_envelope()
    vel = h.single_axis_velocity_limits()
    acc = h.single_axis_acceleration_limits()
    ex = PUB["excursion"]

    def pm(pair: Sequence[float], fmt: str, scale: float = 1.0, unit: str = "") -> str:
        a, b = pair[0] * scale, pair[1] * scale
        if format(-a, fmt) == format(b, fmt):
            return f"±{b:{fmt}}{unit}"
        return f"-{-a:{fmt}}/+{b:{fmt}}{unit}"

    deg = math.degrees(1.0)
    published = (
        f"surge {pm(ex['surge'], fmt='.3f', unit=' m')}, "
        f"sway {pm(ex['sway'], fmt='.3f', unit=' m')}, "
        f"heave {pm(ex['heave'], fmt='.3f', unit=' m')}, "
        f"roll {pm(ex['roll'], fmt='.0f', scale=deg, unit='°')}, "
        f"pitch {pm(ex['pitch'], fmt='.0f', scale=deg, unit='°')}, "
        f"yaw {pm(ex['yaw'], fmt='.0f', scale=deg, unit='°')}, "
        f"±{PUB['velocity']['surge']:g} m/s surge/sway, ±{PUB['velocity']['heave']:g} m/s "
        f"heave, ±{PUB['acceleration']['surge'] / g:g} g surge/sway"
    )
    fit = (
        f"joint radii {par['base_radius']:.3f}/{par['platform_radius']:.3f} m, legs "
        f"{par['min_length']:.3f}-{par['max_length']:.3f} m, leg speed "
        f"{par['max_velocity']:.3f} m/s, leg acceleration {par['max_acceleration']:.2f} m/s², "
        f"giving surge {pm(env[0], '.3f', unit=' m')}, sway "
        f"{pm(env[1], '.3f', unit=' m')}, heave "
        f"{pm(env[2], '.3f', unit=' m')}, roll "
        f"{pm(env[3], '.1f', deg, '°')}, pitch "
        f"{pm(env[4], '.1f', deg, '°')}, yaw "
        f"{pm(env[5], '.1f', deg, '°')}, {vel[0]:.2f}/{vel[1]:.2f}/{vel[2]:.2f} "
        f"m/s, {acc[0]:.2f}/{acc[1]:.2f} m/s²"
    )
    return (
        f"*Published* (targets): {published}. *Our fit* (Moog publishes no joint geometry "
        f"or actuator data): {fit} (single-axis, the other freedoms at neutral).\n"
    )


def vehicle_block() -> str:
    """The default braking of ``docs/models.md`` (:class:`cueing.vehicle.BrakingManoeuvre`,
    :func:`cueing.vehicle.braking_manoeuvre`): the car's constants, its peak deceleration
    and the 10-90 % onset time of the braking specific force."""
    from .vehicle import BrakingManoeuvre, braking_manoeuvre

    p = BrakingManoeuvre()
    m = braking_manoeuvre(p)
    b = -np.asarray(m.specific_force)[:, 0]
    t = np.asarray(m.time)
    peak = float(b.max())
    onset = float(t[np.argmax(b >= 0.9 * peak)] - t[np.argmax(b >= 0.1 * peak)])
    return (
        f"{p.mass:g} kg, C_D·A = {p.drag_area:g} m², C_L·A = {p.downforce_area:g} m², "
        f"μ = {p.friction_coefficient:g}, brake rise {p.brake_rise_time:g} s, "
        f"{p.initial_speed * 3.6:.0f} → {p.final_speed * 3.6:.0f} km/h; it gives a "
        f"{peak / 9.80665:.2f} g peak and a 10-90 % onset in {onset:.3f} s\n"
    )


def safety_blocks() -> dict[str, str]:
    """The numbers of ``docs/safety.md``, from :mod:`cueing.safety` and the default
    hexapod: the singular pose inside the default stroke box (bisection on heave for the
    sign change of ``det J`` at the surge and pitch of
    ``tests/test_safety_properties.py``), the yaw-rate arithmetic behind
    ``fault.max_angular_velocity`` and the fault-mode return to neutral (the layer's
    :meth:`~cueing.safety.SafetyLayer.return_step` from a 0.2 m surge offset at rest, 1 ms
    steps)."""
    from .hexapod import default_hexapod
    from .safety import MAX_ANGULAR_VELOCITY, MAX_SPECIFIC_FORCE, RETURN_BANDWIDTH, SafetyLayer

    g = 9.80665
    hx = default_hexapod()
    surge, pitch = -0.2754, 0.0905  # the pose of test_default_stroke_box_contains_a_singular_pose

    def det(heave: float) -> float:
        return float(np.linalg.det(hx.jacobian(np.array([surge, 0.0, heave, 0.0, pitch, 0.0]))))

    lo, hi = -0.120, -0.130
    if np.sign(det(lo)) == np.sign(det(hi)):
        raise ValueError("no sign change of det J on the heave segment [-0.130, -0.120] m")
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if np.sign(det(mid)) == np.sign(det(lo)) else (lo, mid)
    heave = 0.5 * (lo + hi)
    q = np.array([surge, 0.0, heave, 0.0, pitch, 0.0])
    sigma = float(np.linalg.svd(hx.jacobian(q), compute_uv=False)[-1])
    legs = hx.leg_lengths(q)
    if not (sigma < 1e-9 and hx.limits.min_length < legs.min() < legs.max() < hx.limits.max_length):
        raise ValueError(f"heave {heave}: sigma_min(J) {sigma:.3g}, legs {legs}: not singular")
    singular = (
        f"(the default stroke box contains one: at surge {surge:.4f} m, heave {heave:.4f} m, "
        f"pitch {pitch:.4f} rad, every leg inside the stroke, det J changes sign, "
        f"sigma_min(J) < 1e-9; `tests/test_safety_properties.py`):"
    )
    # yaw rate a / v of 6 g at 15 m/s (the tightest F1 hairpin)
    hairpin = 6.0 * g / 15.0
    fault_limits = (
        f"a specific force above `fault.max_specific_force` (default "
        f"{MAX_SPECIFIC_FORCE / g:.0f} g) or an angular velocity above "
        f"`fault.max_angular_velocity` (default {MAX_ANGULAR_VELOCITY:g} rad/s: "
        f"{MAX_ANGULAR_VELOCITY / hairpin:.1f} times the yaw rate a/v = {hairpin:.1f} rad/s "
        f"of 6 g in a 15 m/s hairpin;"
    )
    dt = 0.001
    offset = 0.2  # inside the default stroke (surge envelope +0.266 m)
    start = np.array([offset, 0.0, 0.0, 0.0, 0.0, 0.0])
    layer = SafetyLayer(hx, dt, initial_pose=start)
    t_end = 4.0
    for _ in range(round(t_end / dt)):
        out = layer.return_step(None, RETURN_BANDWIDTH)
    left = float(np.abs(out.pose).max())
    ret = (
        f"(third-order, critically damped, `fault.return_bandwidth` = {RETURN_BANDWIDTH:g} Hz: "
        f"continuous acceleration, {left * 1e3:.1f} mm left of a {offset:g} m surge offset "
        f"after {t_end:g} s)"
    )
    return {
        "singular-pose": singular + "\n",
        "fault-limits": fault_limits + "\n",
        "fault-return": ret + "\n",
    }


#: The committed outputs of ``benchmarks/fmu_step_cost.py --json`` behind the README's speed
#: table: (calls, file). Timings cannot match a fresh run (this VM drifts 1.6x), so the
#: text is checked against these files, and says when and at what load they were measured.
SPEED_FILES = (
    ("fmpy", ROOT / "benchmarks" / "results" / "fmu_step_cost_fmpy.json"),
    ("master", ROOT / "benchmarks" / "results" / "fmu_step_cost_master.json"),
)


def speed_block(files: Sequence[tuple[str, Path]] = SPEED_FILES) -> str:
    """The README's speed table (issue 12) from the JSON files of
    ``benchmarks/fmu_step_cost.py --json`` (one with ``--calls fmpy``, one with
    ``--calls master``): per FMU the median ratio to the empty FMU of the same run (the
    MPC rows: the mean ratio, their target), the target, and when, at what load and with how
    many steps each file was measured."""
    import json

    runs = {calls: json.loads(Path(path).read_text(encoding="utf-8")) for calls, path in files}
    rows = (
        ("Vehicle", ("Vehicle",), "median_ratio"),
        ("Cueing, classical / LQG", ("Cueing", "Cueing/lqg"), "median_ratio"),
        ("Cueing, MPC surge / six-DOF (mean)", ("Cueing/mpc", "Cueing/mpc6"), "mean_ratio"),
        ("Hexapod", ("Hexapod",), "median_ratio"),
        ("Platform", ("Platform",), "median_ratio"),
    )
    calls = list(runs)
    lines = [
        "| FMU | " + " | ".join(f"ratio ({c} calls)" for c in calls) + " | target | met |",
        "|---" * (len(calls) + 3) + "|",
    ]
    unmet = []
    for label, names, key in rows:
        cells = [" / ".join(f"{runs[c]['fmus'][n][key]:.2f}x" for n in names) for c in calls]
        target = runs[calls[0]]["fmus"][names[0]]["target"]
        met = [bool(runs[calls[0]]["fmus"][n]["met"]) for n in names]
        unmet += [n for n, ok in zip(names, met, strict=True) if not ok]
        tgt = target.replace("m", "mean ≤ ") if target.startswith("m") else f"≤ {target}"
        ok = " / ".join("yes" if m else "no" for m in met)
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {tgt} | {ok} |")
    when = "; ".join(
        f"{c} calls: {r['started_utc'].replace('T', ' ').removesuffix('Z')} UTC, "
        f"{r['steps']} steps, load average {r['load_average_before'][0]:.1f} before and "
        f"{r['load_average_after'][0]:.1f} after on {r['cpus']} cores"
        for c, r in runs.items()
    )
    chain = runs[calls[-1]]["chain_median_sum_us"]
    floor = runs[calls[0]]["fmus"].get("floor/Hexapod")
    floor_text = (
        ""
        if floor is None
        else f" fmpy's own wrappers with the Hexapod's 18 Real inputs and 36 Real outputs, "
        f"on no-op functions in place of the FMU's (row `floor/Hexapod`), cost "
        f"{floor['median_ratio']:.2f}x the empty FMU in the same run: a lower bound of any "
        f"FMU with that interface through fmpy."
    )
    lines += [
        "",
        f"Measured ({when}) by `python benchmarks/fmu_step_cost.py --no-scenario "
        f"--calls C --json benchmarks/results/fmu_step_cost_C.json`; "
        f"'met' is judged on the {calls[0]} calls. "
        + (f"Not met: {', '.join(unmet)}. " if unmet else "Every target met. ")
        + f"The four FMUs' median step costs ({calls[-1]} calls) sum to {chain:.0f} µs per "
        f"1 ms step: at most {1000.0 / chain:.1f}x real time before the master's own work "
        "(chain runs: docs/realtime.md)." + floor_text,
    ]
    return "\n".join(lines) + "\n"


#: The kept output of ``benchmarks/property_tests_long.sh`` (its last run).
LONG_PROFILE_LOG = ROOT / "benchmarks" / "results" / "property_tests_long.log"


def long_profile_block(log: str | Path = LONG_PROFILE_LOG) -> str:
    """The summary of the last long property-test run (``docs/development.md``) from its
    kept output: when and at what load it started, the property tests, their passing,
    failing and invalid examples (hypothesis' statistics), the wall time and pytest's exit
    status."""
    text = Path(log).read_text(encoding="utf-8")
    start = re.search(r"long property profile started (\S+), load average (\S+)", text)
    end = re.search(
        r"long property profile: (\d+) s wall, load average now (\S+) .*exit status (\d+)",
        text,
    )
    stats = re.findall(r"(\d+) passing, (\d+) failing, and (\d+) invalid", text)
    if start is None or end is None or not stats:
        raise ValueError(f"{log}: not the complete output of benchmarks/property_tests_long.sh")
    passing, failing, invalid = (sum(int(x[i]) for x in stats) for i in range(3))
    n_tests = len(re.findall(r"^tests/\S+::\S+:$", text, re.M))
    failed = re.findall(r"^FAILED (\S+)", text, re.M)
    names = (": " + ", ".join(f.split("::")[-1] for f in failed)) if failed else ""
    wall = int(end.group(1))
    return (
        f"Last run: started {start.group(1).replace('T', ' ').removesuffix('Z')} UTC at load "
        f"average {start.group(2)} (2 cores, shared), {n_tests} property tests "
        f"({len(failed)} failed{names}), "
        f"{passing} examples passed, {failing} failed ({invalid} invalid draws; hypothesis' "
        f"statistics summed over its phases, shrinking included), "
        f"{wall} s wall ({wall / 60:.1f} min), pytest exit status {end.group(3)} "
        f"(its output: `benchmarks/results/property_tests_long.log`).\n"
    )


#: Blocks of docs/models.md and docs/safety.md computed from the library alone (no FMU,
#: seconds): ``python -m cueing.doctext --models``.
def model_blocks() -> dict[str, str]:
    """Every block computed from the models alone (no run's outputs needed)."""
    return {"hexapod": hexapod_block(), "vehicle": vehicle_block(), **safety_blocks()}


#: Runs of the lap findings, in table order, with their names in the text.
LAP_NAMES = {
    "classical": "classical",
    "lqg": "LQG",
    "mpc": "MPC",
    "mpc-preview": "MPC + preview",
    "noc": "NOC",
}
#: MPC with preview within this factor of the NOC's cost (issue 11, item 6).
PREVIEW_FACTOR = 1.2


def lap_rows(folder: str | Path) -> dict[str, dict[str, float | str]]:
    """The rows of a lap comparison's ``comparison.csv``, by run label."""
    return {str(r["algorithm"]): r for r in _read_rows(folder)}


def lap_nothing_cost(folder: str | Path) -> float:
    """Six-channel cost of doing nothing (simulator at rest at neutral: its perceived
    motion the at-rest perception, f = [0, 0, g] steady) on a lap comparison's segment, on
    the comparison's 100 Hz grid (:func:`cueing.compare.lap_noc_cost`)."""
    from .compare import lap_noc_cost
    from .vestibular import perceived

    names = [f"perceived_specific_force.{a}" for a in "xyz"]
    names += [f"perceived_angular_velocity.{a}" for a in "xyz"]
    cols = _columns(Path(folder) / "classical", ["time", *(f"car.{n}" for n in names)])
    t = cols["time"]
    at_rest = np.hstack(
        perceived(t, np.tile([0.0, 0.0, 9.80665], (t.size, 1)), np.zeros((t.size, 3)))
    )
    r = np.zeros(
        t.size, dtype=[("time", "f8")] + [(p + n, "f8") for p in ("car.", "sim.") for n in names]
    )
    r["time"] = t
    for i, n in enumerate(names):
        r[f"car.{n}"] = cols[f"car.{n}"]
        r[f"sim.{n}"] = at_rest[:, i]
    return lap_noc_cost(r)


def _lap_table_rows(
    name: str, rows: Mapping[str, Mapping[str, float | str]], nothing: float
) -> tuple[str, str]:
    from .compare import LAP_SEGMENTS

    seg = LAP_SEGMENTS[name]
    label = f"{seg.what}, {seg.start:g}-{seg.stop:g} s"
    runs = [r for r in LAP_NAMES if r in rows]
    cost = [float(rows[r]["noc_cost"]) for r in runs]
    ratio = (
        _f(float(rows["mpc-preview"]["noc_cost"]) / float(rows["noc"]["noc_cost"]), ".3f")
        if "noc" in rows and "mpc-preview" in rows
        else "—"
    )
    row1 = f"| {label} | {nothing:.1f} | " + " | ".join(f"{c:.1f}" for c in cost) + f" | {ratio} |"
    causal = [r for r in runs if r != "noc"]
    rms = [_f(rows[r]["rms_perceived_error_y"], ".3f") for r in causal]
    corr = [_f(rows[r]["correlation_y"], ".3f") for r in causal]
    bad = sum(
        int(rows[r][k])
        for r in runs
        for k in ("n_limit_violations", "n_achieved_limit_violations", "end_stop_hits")
    )
    row2 = f"| {label} | " + " | ".join(rms) + " | " + " | ".join(corr) + f" | {bad} |"
    return row1, row2


def lap_findings_block(folders: Mapping[str, str | Path]) -> str:
    """The six-DOF lap findings of the README: two tables (six-channel cost; lateral
    perceived error) with one row per segment (:data:`cueing.compare.LAP_SEGMENTS`, the
    output folders of their lap comparisons in ``folders``) and one sentence per finding of
    issue 11 item 6 saying on which segments it holds and, where not, the numbers."""
    tables = {n: lap_rows(f) for n, f in folders.items()}
    nothing = {n: lap_nothing_cost(f) for n, f in folders.items()}
    head1 = (
        "| segment | doing nothing | " + " | ".join(LAP_NAMES.values()) + " | MPC + preview / NOC |"
    )
    causal = [v for k, v in LAP_NAMES.items() if k != "noc"]
    head2 = (
        "| segment | "
        + " | ".join(f"RMS f_y error, {v} [m/s²]" for v in causal)
        + " | "
        + " | ".join(f"f_y correlation, {v}" for v in causal)
        + " | limit violations + end-stop hits |"
    )
    rows = {n: _lap_table_rows(n, tables[n], nothing[n]) for n in tables}
    lines = [
        "Six-channel cost [(m/s²)² s] (`noc_cost`):",
        "",
        head1,
        "|---" * (len(LAP_NAMES) + 3) + "|",
    ]
    lines += [r[0] for r in rows.values()]
    lines += [
        "",
        "Lateral perceived specific force (f_y):",
        "",
        head2,
        "|---" * (2 * len(causal) + 2) + "|",
    ]
    lines += [r[1] for r in rows.values()]
    lines += ["", *lap_findings_text(tables, nothing)]
    return "\n".join(lines) + "\n"


def _where(ok: Mapping[str, bool]) -> str:
    n = sum(ok.values())
    return "on every segment" if n == len(ok) else f"on {n} of {len(ok)} segments"


def lap_findings_text(
    tables: Mapping[str, Mapping[str, Mapping[str, float | str]]], nothing: Mapping[str, float]
) -> list[str]:
    """One line per finding of issue 11 item 6, with the numbers where it does not hold."""

    def v(n: str, run: str, col: str) -> float:
        return float(tables[n][run][col])

    out = []
    lowest = {n: min(t, key=lambda r: float(t[r]["noc_cost"])) == "noc" for n, t in tables.items()}
    miss = [
        f"{n}: {LAP_NAMES[min(t, key=lambda r: float(t[r]['noc_cost']))]} "
        f"{min(float(r['noc_cost']) for r in t.values()):.1f} against the NOC's "
        f"{v(n, 'noc', 'noc_cost'):.1f}"
        for n, t in tables.items()
        if not lowest[n]
    ]
    out.append(
        f"- The NOC has the lowest six-channel cost {_where(lowest)}"
        + (f" (not on {'; '.join(miss)})." if miss else ".")
    )
    planned = {
        n: v(n, "noc", "planned_cost")
        for n, t in tables.items()
        if math.isfinite(v(n, "noc", "planned_cost"))
    }
    causal_best = {n: min(v(n, r, "noc_cost") for r in tables[n] if r != "noc") for n in planned}
    if planned:
        out.append(
            "- The NOC as planned (its own solution, before the FMU chain) costs "
            + ", ".join(
                f"{n} {c:.1f} (lowest: {'yes' if c < causal_best[n] else 'no'})"
                for n, c in planned.items()
            )
            + "; through the chain the Cueing FMU's safety layer acted at "
            + ", ".join(
                f"{n} {int(v(n, 'noc', 'safety_active_samples'))} samples "
                f"({int(v(n, 'noc', 'safety_singularity_samples'))} for the singularity margin)"
                for n in planned
            )
            + " of the NOC replay (the NOC plans at sigma_min(J) >= 1.1 x the layer's "
            "singularity floor, LAP_NOC_SINGULARITY_FACTOR; without that constraint its "
            "plan passed near-singular poses and the layer held the replay there, "
            "docs/noc6.md)."
        )
    ratio = {n: v(n, "mpc-preview", "noc_cost") / v(n, "noc", "noc_cost") for n in tables}

    def best_noc(n: str) -> float:  # the NOC's plan where known, else its replay
        p = v(n, "noc", "planned_cost")
        return p if math.isfinite(p) else v(n, "noc", "noc_cost")

    to_plan = {n: v(n, "mpc-preview", "noc_cost") / best_noc(n) for n in tables}
    share = {
        n: (nothing[n] - v(n, "mpc-preview", "noc_cost")) / (nothing[n] - best_noc(n))
        for n in tables
    }
    within = {n: r <= PREVIEW_FACTOR for n, r in ratio.items()}
    out.append(
        f"- The MPC with preview is within {PREVIEW_FACTOR}x of the NOC's cost through the "
        f"chain {_where(within)} ({', '.join(f'{n} {r:.3f}x' for n, r in ratio.items())}; "
        f"of the NOC's plan: {', '.join(f'{n} {r:.3f}x' for n, r in to_plan.items())}). "
        "The cost is dominated by the sustained cornering no platform can give, so every "
        "ratio is close to 1; of the reduction from doing nothing that the NOC's plan "
        "achieves, the MPC with preview achieves "
        f"{', '.join(f'{n} {100 * s:.0f} %' for n, s in share.items())}."
    )
    for run in ("mpc", "lqg"):
        both = {}
        bad = []
        for n in tables:
            rms = v(n, run, "rms_perceived_error_y") < v(n, "classical", "rms_perceived_error_y")
            corr = v(n, run, "correlation_y") > v(n, "classical", "correlation_y")
            both[n] = rms and corr
            if not rms:
                bad.append(
                    f"{n}: RMS {v(n, run, 'rms_perceived_error_y'):.3f} against "
                    f"{v(n, 'classical', 'rms_perceived_error_y'):.3f}"
                )
            if not corr:
                bad.append(
                    f"{n}: correlation {v(n, run, 'correlation_y'):.3f} against "
                    f"{v(n, 'classical', 'correlation_y'):.3f}"
                )
        out.append(
            f"- The {'MPC without preview' if run == 'mpc' else 'LQG'} beats the classical "
            "washout's lateral "
            f"RMS error and correlation {_where(both)}"
            + (f"; not on {'; '.join(bad)}." if bad else ".")
        )
    hits = {
        n: sum(
            int(float(r[k]))
            for r in t.values()
            for k in ("n_limit_violations", "n_achieved_limit_violations", "end_stop_hits")
        )
        for n, t in tables.items()
    }
    clean = {n: h == 0 for n, h in hits.items()}
    out.append(
        f"- No leg-limit violation (demand or achieved) and no end-stop hit {_where(clean)}"
        + (
            " (" + ", ".join(f"{n}: {h}" for n, h in hits.items() if h) + ")."
            if not all(clean.values())
            else "."
        )
    )
    return out


def blocks(folder: str | Path) -> dict[str, str]:
    """The text of every result block, from the outputs of ``cueing compare`` in ``folder``
    (and the built-in lap, :func:`lap_block`)."""
    folder = Path(folder)
    rows = _rows(folder)
    out = {
        "lap": lap_block(),
        "braking": _braking_table(rows, _doing_nothing_cost(folder)),
        "correlation": _correlation_text(folder, rows),
    }
    if any(st == "switched" for _, st in rows):
        out["switched"] = _switched_table(rows)
    return out


def _block_pattern(marker: str) -> re.Pattern[str]:
    return re.compile(
        rf"(<!-- {marker}:(?P<name>[a-z-]+):begin -->\n)(?P<body>.*?)"
        rf"(<!-- {marker}:(?P=name):end -->)",
        re.S,
    )


def replace_blocks(
    text: str, new: Mapping[str, str], keep_unknown: bool = False, marker: str = "results"
) -> str:
    """``text`` with the body of every block marked ``<!-- MARKER:NAME:begin -->`` ...
    ``<!-- MARKER:NAME:end -->`` replaced by ``new[NAME]`` (a block not in ``new`` raises
    ``KeyError`` naming it, or is kept as it is with ``keep_unknown``)."""

    def sub(m: re.Match[str]) -> str:
        name = m.group("name")
        if name not in new and keep_unknown:
            return m.group(0)
        if name not in new:
            raise KeyError(f"{marker} block {name!r}: no such block (have {sorted(new)})")
        return m.group(1) + new[name] + m.group(4)

    return _block_pattern(marker).sub(sub, text)


def update_files(
    paths: Sequence[Path],
    new: Mapping[str, str],
    check: bool,
    keep_unknown: bool = False,
    marker: str = "results",
) -> list[Path]:
    """:func:`replace_blocks` in every file of ``paths``, each rewritten atomically unless
    ``check``; prints and returns the files that differed."""
    return _rewrite(paths, lambda text: replace_blocks(text, new, keep_unknown, marker), check)


def _rewrite(paths: Sequence[Path], rewrite: Callable[[str], str], check: bool) -> list[Path]:
    """``rewrite`` applied to every file of ``paths``, each written atomically unless
    ``check``; prints and returns the files that differed."""
    from .fileio import atomic_write

    stale = []
    for path in paths:
        text = path.read_text(encoding="utf-8")
        updated = rewrite(text)
        if updated != text:
            stale.append(path)
            if not check:
                with atomic_write(path, "w", encoding="utf-8") as fh:
                    fh.write(updated)
    for p in stale:
        print(f"{'stale' if check else 'updated'}: {p}")
    return stale


BENCH_RESULTS = ROOT / "benchmarks" / "results"
#: An inline figure: ``<!--b:NAME:key.path:FMT-->text<!--/b-->``.
INLINE = re.compile(
    r"<!--b:(?P<file>[A-Za-z0-9_.-]+):(?P<key>[A-Za-z0-9_.+/-]+):(?P<fmt>[^:>]*)-->"
    r"(?P<text>[^<]*)<!--/b-->"
)


def inline_files() -> list[Path]:
    """The files that may hold inline figures: README.md and every page of docs/."""
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def bench_value(name: str, key: str, results: Path = BENCH_RESULTS) -> object:
    """The value at the dot-separated ``key`` of ``results/<name>.json`` (integers index
    lists); ``KeyError``/``FileNotFoundError`` naming the file and the key otherwise."""
    path = results / f"{name}.json"
    if not path.is_file():
        raise FileNotFoundError(f"inline figure {name}:{key}: no file {path}")
    import json

    value: object = json.loads(path.read_text(encoding="utf-8"))
    for part in key.split("."):
        if isinstance(value, list) and part.lstrip("-").isdigit():
            idx = int(part)
            if not -len(value) <= idx < len(value):
                raise KeyError(f"inline figure {name}:{key}: index {part} out of range")
            value = value[idx]
        elif isinstance(value, dict) and part in value:
            value = value[part]
        else:
            raise KeyError(f"inline figure {name}:{key}: {path.name} has no key {part!r}")
    return value


def _format_inline(name: str, key: str, fmt: str, results: Path) -> str:
    value = bench_value(name, key, results)
    if isinstance(value, (dict, list)):
        raise TypeError(f"inline figure {name}:{key}: a {type(value).__name__}, not a value")
    try:
        return format(value, fmt)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"inline figure {name}:{key}: format {fmt!r} of {value!r}: {exc}") from exc


def inline_figures(text: str) -> list[tuple[str, str, str, str]]:
    """Every inline figure of ``text`` as ``(name, key, fmt, text)``."""
    return [(m["file"], m["key"], m["fmt"], m["text"]) for m in INLINE.finditer(text)]


def replace_inline(text: str, results: Path = BENCH_RESULTS) -> str:
    """``text`` with every inline figure's text written from ``results/<name>.json``."""

    def sub(m: re.Match[str]) -> str:
        new = _format_inline(m["file"], m["key"], m["fmt"], results)
        return f"<!--b:{m['file']}:{m['key']}:{m['fmt']}-->{new}<!--/b-->"

    return INLINE.sub(sub, text)


def update_inline(check: bool, results: Path = BENCH_RESULTS) -> list[Path]:
    """:func:`replace_inline` in every file of :func:`inline_files`, rewritten atomically
    unless ``check``; prints and returns the files that differed."""
    return _rewrite(inline_files(), lambda text: replace_inline(text, results), check)


def _bench_json(name: str) -> dict:
    import json

    return json.loads((BENCH_RESULTS / f"{name}.json").read_text(encoding="utf-8"))


def _measured(d: Mapping[str, Any]) -> str:
    m = d["meta"]
    load = m.get("load_average_before") or [float("nan")]
    after = m.get("load_average_after") or [float("nan")]
    return (
        f"Measured {m['date_utc']} UTC (commit {m['commit']}, load average {load[0]:.1f} "
        f"before and {after[0]:.1f} after on {m.get('cpus')} cores) by `{m['command']}`."
    )


def lqg_lap_segments_block() -> str:
    """docs/lqg-six-dof.md: the table of ``benchmarks/lqg_lap_segments.py`` (library, from
    rest; RMS of the perceived error / correlation per channel) from its committed JSON, and
    what it shows, LQG against the classical washout per segment."""
    d = _bench_json("lqg_lap_segments")
    lines = [
        "| segment | method | x | y | yaw | max tilt rate [deg/s] | leg utilisation |",
        "|---|---|---|---|---|---|---|",
    ]
    by: dict[tuple[float, float], dict[str, Mapping]] = {}
    for r in d["rows"]:
        seg = (float(r["segment"][0]), float(r["segment"][1]))
        method = "LQG" if str(r["method"]).startswith("LQG") else "classical"
        by.setdefault(seg, {})[method] = r
        cells = []
        for ch in ("x", "y", "yaw"):
            c = r["channels"][ch]
            corr = "—" if c["correlation"] is None else f"{c['correlation']:+.3f}"
            cells.append(f"{c['rms']:.4g} / {corr}")
        lines.append(
            f"| {seg[0]:g}-{seg[1]:g} s | {method} | "
            + " | ".join(cells)
            + f" | {r['max_tilt_rate_deg_s']:.2f} | {r['leg_utilisation']:.3f} |"
        )

    def cmp(ch: str, key: str, better: str) -> str:
        wins, pairs = 0, []
        for seg, m in by.items():
            a, b = m["LQG"]["channels"][ch][key], m["classical"]["channels"][ch][key]
            wins += (a < b) if better == "lower" else (a > b)
            fmt = ".3f" if key == "correlation" else ".4g"
            pairs.append(f"{seg[0]:g}-{seg[1]:g} s: {a:{fmt}} against {b:{fmt}}")
        return f"on {wins} of {len(by)} segments ({'; '.join(pairs)})"

    util = [float(m["LQG"]["leg_utilisation"]) for m in by.values()]
    util_c = [float(m["classical"]["leg_utilisation"]) for m in by.values()]
    lines += [
        "",
        "LQG against the classical washout (RMS: lower is better; correlation: higher):",
        "",
        f"* lateral RMS lower {cmp('y', 'rms', 'lower')};",
        f"* lateral correlation higher {cmp('y', 'correlation', 'higher')};",
        f"* yaw correlation higher {cmp('yaw', 'correlation', 'higher')};",
        f"* longitudinal RMS lower {cmp('x', 'rms', 'lower')}, correlation higher "
        f"{cmp('x', 'correlation', 'higher')};",
        f"* leg utilisation of the demand before the safety layer: LQG {min(util):.3f}-"
        f"{max(util):.3f}, classical {min(util_c):.3f}-{max(util_c):.3f} (above 1 the "
        "Cueing FMU's safety layer holds the demand).",
        "",
        _measured(d),
    ]
    return "\n".join(lines) + "\n"


def lqg_lateral_phases_block() -> str:
    """docs/lqg-six-dof.md: the table of ``benchmarks/lqg_lateral_phases.py`` (a lateral
    miscue phase for the LQG's sway) from its committed JSON, and how the peak lateral false
    cue changes against the baseline."""
    d = _bench_json("lqg_lateral_phases")
    scheds: list = []
    table: dict[str, dict] = {}
    for r in d["rows"]:
        key = None if r["schedule"] is None else tuple(r["schedule"])
        if key not in scheds:
            scheds.append(key)
        table.setdefault(r["segment"], {})[key] = r

    def head(k: tuple | None) -> str:
        return "baseline" if k is None else f"f_y beyond ±{k[0]:g} m/s², +{k[1]:g} s"

    lines = [
        "| segment | " + " | ".join(head(k) for k in scheds) + " |",
        "|---" * (len(scheds) + 1) + "|",
    ]
    change = []
    for seg, runs in table.items():
        cells = [
            f"{runs[k]['rms']:.3f} / {runs[k]['correlation']:.3f} / {runs[k]['peak_false_cue']:.3f}"
            for k in scheds
        ]
        lines.append(f"| {seg} | " + " | ".join(cells) + " |")
        base = runs[None]["peak_false_cue"]
        change += [100 * (runs[k]["peak_false_cue"] / base - 1) for k in scheds if k is not None]
    rms_up = sum(
        any(runs[k]["rms"] > runs[None]["rms"] for k in scheds if k is not None)
        for runs in table.values()
    )
    src = []
    for seg, pk in d["baseline_peak_false_cue"].items():
        src.append(
            f"{seg} at {pk['time']:.2f} s: sway acceleration {pk['sway_acceleration']:+.2f} "
            f"m/s², tilt g sin(roll) {pk['tilt_specific_force']:+.2f} m/s²"
        )
    lines += [
        "",
        f"Peak lateral false cue against the baseline: from {min(change):+.1f} % to "
        f"{max(change):+.1f} %; the RMS rises with some schedule on {rms_up} of "
        f"{len(table)} segments. Where the baseline's peak false cue comes from: "
        + "; ".join(src)
        + ".",
        "",
        _measured(d),
    ]
    return "\n".join(lines) + "\n"


#: Blocks written from committed benchmark outputs (``--speed``), by the file they need.
BENCH_BLOCKS = {
    "lqg-lap-segments": ("lqg_lap_segments", lqg_lap_segments_block),
    "lqg-lateral-phases": ("lqg_lateral_phases", lqg_lateral_phases_block),
}


def bench_blocks() -> dict[str, str]:
    """Every block of :data:`BENCH_BLOCKS` whose benchmark file is committed."""
    return {
        name: fn()
        for name, (file, fn) in BENCH_BLOCKS.items()
        if (BENCH_RESULTS / f"{file}.json").is_file()
    }


#: Cheap numbers of the docs' prose (seconds, no FMU), written by ``--facts`` and quoted
#: inline with ``<!--b:doc_facts:KEY:FMT-->`` (``--bench``); tests/test_doc_numbers.py
#: checks the file against a fresh :func:`doc_facts`.
FACTS_FILE = ROOT / "benchmarks" / "results" / "doc_facts.json"


def doc_facts() -> dict[str, float | int]:
    """Numbers quoted in the prose of docs/compare-laps.md, docs/fmu-vendor.md and
    docs/lqg-six-dof.md that the library gives directly (constants derived from the models,
    counts of tables): the Cueing FMU's default stroke margin
    (:func:`cueing.platform.servo_tracking_margin` of the default servo and hexapod), the
    six-channel cost's rotation weight (:data:`cueing.noc.ROTATION_WEIGHT`), the number of
    classes a saved state may hold (:data:`cueing.state_format.STATE_TYPES`), the LQG
    ``LAP_TUNING`` values the text names; for docs/noc6.md and docs/mpc-6dof.md the lap
    NOC's settings (:data:`cueing.compare.LAP_NOC_WINDOW` ...), the default safety layer's
    singularity floor and leg brake and the leg travel of that brake from 0.25 m/s, the
    tilt-rate threshold and the MPC's lap decay time; for the README the default braking's
    speeds and peak deceleration."""
    from .algorithms.lqg import LAP_TUNING
    from .algorithms.mpc import LAP_TUNING as MPC_LAP_TUNING
    from .compare import (
        LAP_NOC_OVERLAP,
        LAP_NOC_SINGULARITY_FACTOR,
        LAP_NOC_TOLERANCE,
        LAP_NOC_WINDOW,
    )
    from .hexapod import default_hexapod
    from .noc import JOIN_ATTEMPTS, ROTATION_WEIGHT, SINGULARITY_STOP_GAIN
    from .platform import ServoParameters, servo_tracking_margin
    from .safety import SINGULARITY_MARGIN, SafetyLayer
    from .state_format import STATE_TYPES
    from .vestibular import TILT_RATE_THRESHOLD

    servo = ServoParameters()
    v_max = float(default_hexapod().limits.max_velocity)
    out: dict[str, float | int] = {
        "stroke_margin_mm": 1e3 * servo_tracking_margin(servo, v_max),
        "servo_bandwidth_hz": float(servo.bandwidth),
        "servo_damping": float(servo.damping),
        "max_leg_velocity": v_max,
        "rotation_weight": float(ROTATION_WEIGHT),
        "state_types": len(STATE_TYPES),
    }
    layer = SafetyLayer(default_hexapod(), 1e-3)
    out |= {
        "noc_lap_window_s": float(LAP_NOC_WINDOW),
        "noc_lap_overlap_s": float(LAP_NOC_OVERLAP),
        "noc_lap_tolerance": float(LAP_NOC_TOLERANCE),
        "noc_lap_singularity_factor": float(LAP_NOC_SINGULARITY_FACTOR),
        "noc_join_attempts": int(JOIN_ATTEMPTS),
        "singularity_stop_gain": float(SINGULARITY_STOP_GAIN),
        "safety_singularity_margin": float(SINGULARITY_MARGIN),
        "safety_sigma_floor": float(layer.sigma_min),
        "safety_a_brake": float(layer.a_brake),
        "stop_travel_mm_at_0p25": 1e3 * 0.25**2 / (2 * float(layer.a_brake)),
        "tilt_rate_threshold_deg_s": math.degrees(float(TILT_RATE_THRESHOLD)),
        "mpc_lap_reference_decay_time_s": float(MPC_LAP_TUNING["reference_decay_time"]),
    }
    from .vehicle import BrakingManoeuvre, braking_manoeuvre

    braking = BrakingManoeuvre()
    out |= {  # the default braking's figures of the README (as docs/models.md's block)
        "braking_peak_g": float(-np.min(braking_manoeuvre(braking).specific_force[:, 0]))
        / 9.80665,
        "braking_initial_kmh": 3.6 * float(braking.initial_speed),
        "braking_final_kmh": 3.6 * float(braking.final_speed),
    }
    for k, v in LAP_TUNING.items():
        if isinstance(v, int | float) and not isinstance(v, bool):
            out[f"lqg_lap_{k}"] = float(v)
    return out


def write_facts(path: Path = FACTS_FILE, check: bool = False) -> bool:
    """Write :func:`doc_facts` to ``path`` (atomically, with a ``meta`` of when, on which
    commit and by which command) unless ``check`` or the figures are unchanged; True if the
    figures differed."""
    import datetime
    import json
    import subprocess

    from .fileio import atomic_write

    fresh = doc_facts()
    old = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
    old.pop("meta", None)
    if old == fresh:
        return False
    print(f"{'stale' if check else 'updated'}: {path}")
    if not check:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
        ).stdout.strip()
        meta = {
            "date_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M"),
            "commit": commit or "unknown",
            "command": "python -m cueing.doctext --facts",
        }
        with atomic_write(path, "w", encoding="utf-8") as fh:
            fh.write(json.dumps({"meta": meta, **fresh}, indent=1, sort_keys=True) + "\n")
    return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cueing.doctext", description=__doc__)
    parser.add_argument(
        "folder", type=Path, nargs="?", help="output folder of `cueing compare` (braking)"
    )
    parser.add_argument(
        "--laps",
        type=Path,
        help="folder holding one lap comparison per segment of cueing.compare.LAP_SEGMENTS, "
        "in <folder>/<segment> (benchmarks/lap_findings.py): the README's lap findings",
    )
    parser.add_argument(
        "--models",
        action="store_true",
        help="the blocks computed from the models alone (docs/models.md, docs/safety.md)",
    )
    parser.add_argument(
        "--speed",
        action="store_true",
        help="the blocks from the committed benchmark outputs in benchmarks/results/: the "
        "README's speed table (fmu_step_cost_*.json), the last long property-test run",
    )
    parser.add_argument(
        "--facts",
        action="store_true",
        help="benchmarks/results/doc_facts.json: numbers of the docs' prose from the library "
        "(run before --bench)",
    )
    parser.add_argument(
        "--bench",
        action="store_true",
        help="the inline figures <!--b:NAME:key:FMT-->...<!--/b--> of README.md and docs/*.md, "
        "from benchmarks/results/NAME.json",
    )
    parser.add_argument(
        "--check",
        action="store_true",
        help="exit 1 if a file differs, rewrite nothing (alone: --models --speed --bench --facts)",
    )
    args = parser.parse_args(argv)
    nothing = args.folder is None and args.laps is None
    if args.check and nothing and not (args.models or args.speed or args.bench or args.facts):
        # --check alone: everything that needs no run (the models, the committed benchmark
        # outputs and the library's facts), as tests/test_doc_numbers.py checks it
        args.models = args.speed = args.bench = args.facts = True
    facts_stale = write_facts(check=args.check) if args.facts else False
    if args.folder is None and args.laps is None and not (args.models or args.speed or args.bench):
        if args.facts:
            return 1 if (args.check and facts_stale) else 0
        parser.error(
            "give a comparison folder, --laps FOLDER, --models, --speed, --bench or --facts"
        )
    new = blocks(args.folder) if args.folder is not None else {}
    if args.models:
        new.update(model_blocks())
    if args.speed:
        new["speed"] = speed_block()
        new["long-profile"] = long_profile_block()
        new.update(bench_blocks())
    if args.laps is not None:
        from .compare import LAP_SEGMENTS

        missing = [n for n in LAP_SEGMENTS if not (args.laps / n / "comparison.csv").is_file()]
        if missing:
            parser.error(f"--laps {args.laps}: no comparison.csv for segment(s) {missing}")
        new["lap-findings"] = lap_findings_block({n: args.laps / n for n in LAP_SEGMENTS})
    stale = update_files(DOC_FILES, new, args.check, keep_unknown=True) if new else []
    if args.bench:
        stale += update_inline(args.check)
    return 1 if (args.check and (stale or facts_stale)) else 0


if __name__ == "__main__":
    sys.exit(main())
