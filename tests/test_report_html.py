"""The HTML report (cueing.report_html) and the figures (cueing.report) on a synthetic run.

The report is rendered in headless Chromium (Debian's ``chromium``; ``.ci/run`` installs it
and sets ``CUEING_REQUIRE_CHROMIUM=1``, so there the test cannot skip): the page must load
without a script error (Chromium's console log on stderr), every plot must be drawn (its SVG
with line paths in the rendered DOM), and a screenshot must not be blank. The checks are
themselves checked on a page with a script error and on a blank page.
"""

from __future__ import annotations

import itertools
import math
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from cueing.metrics import axis_metrics
from cueing.report import (
    ALGORITHM_COLORS,
    MIN_SPAN,
    _min_span,
    algorithm_color,
    channels_figure,
    figure1,
    leg_figure,
)
from cueing.report_html import MAX_POINTS, _thin, run_report, write_report

CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--hide-scrollbars",
    "--enable-logging=stderr",
    "--v=0",
    "--virtual-time-budget=20000",
)
LIMITS = {
    "min_length": 0.136,
    "max_length": 0.425,
    "max_velocity": 0.2576,
    "max_acceleration": 3.06,
}


def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        if os.environ.get("CUEING_REQUIRE_CHROMIUM") == "1":
            pytest.fail("chromium is required (CUEING_REQUIRE_CHROMIUM=1) but not installed")
        pytest.skip("chromium not installed (apt-get install -y chromium; .ci/run does)")
    return exe


def render(page: Path, tmp: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    """Run headless Chromium on ``page`` with a fresh profile; stdout, stderr captured."""
    profile = tmp / f"profile-{len(list(tmp.glob('profile-*')))}"
    return subprocess.run(
        [_chromium(), *CHROMIUM_FLAGS, f"--user-data-dir={profile}", *extra, page.as_uri()],
        capture_output=True,
        text=True,
        timeout=180,
    )


def console_errors(stderr: str) -> list[str]:
    """Chromium's console messages on stderr that are script errors."""
    lines = [ln for ln in stderr.splitlines() if ":CONSOLE" in ln]
    return [ln for ln in lines if re.search(r"Uncaught|Error|error", ln)]


def drawn_plots(dom: str, n: int) -> list[int]:
    """Indices of the plots ``plot0 .. plot{n-1}`` whose rendered DOM holds an SVG with at
    least one drawn line path."""
    out = []
    for i in range(n):
        start = dom.find(f'id="plot{i}"')
        if start < 0:
            continue
        end = dom.find('id="plot', start + 10)
        seg = dom[start : end if end > 0 else len(dom)]
        if 'class="main-svg"' in seg and re.search(r'class="js-line"[^>]*d="M', seg):
            out.append(i)
    return out


def non_blank(png: Path) -> float:
    """Fraction of the screenshot's pixels that are not the page background."""
    import matplotlib.image

    img = matplotlib.image.imread(str(png))[..., :3]
    background = img[0, -1]  # top-right corner: page background
    return float(np.mean(np.any(np.abs(img - background) > 0.02, axis=-1)))


def assert_renders(page: Path, tmp: Path, n_plots: int, height: int) -> None:
    """One load in headless Chromium: exit 0, no script error in the console log, plots
    ``plot0 .. plot{n_plots-1}`` drawn in the DOM, a screenshot that is not blank."""
    shot = tmp / f"shot-{page.stem}.png"
    res = render(page, tmp, f"--window-size=1200,{height}", f"--screenshot={shot}", "--dump-dom")
    assert res.returncode == 0, res.stderr[-2000:]
    assert console_errors(res.stderr) == []
    assert drawn_plots(res.stdout, n_plots) == list(range(n_plots))
    assert shot.is_file() and non_blank(shot) > 0.05


def synthetic_run(n: int = 3000, dt: float = 0.002) -> tuple[np.ndarray, dict]:
    """A result array with the columns a report reads, and its metrics."""
    t = np.arange(n) * dt
    names = ["time"]
    names += [f"{w}.perceived_specific_force.{a}" for w in ("car", "sim") for a in "xyz"]
    names += [f"{w}.perceived_angular_velocity.{a}" for w in ("car", "sim") for a in "xyz"]
    names += [
        f"platform.{q}.{d}"
        for q in ("pose", "velocity", "acceleration")
        for d in ("surge", "sway", "heave", "roll", "pitch", "yaw")
    ]
    names += [f"car.specific_force.{a}" for a in "xyz"]
    names += [
        f"leg_{k}_utilisation[{i}]"
        for k in ("stroke", "velocity", "acceleration")
        for i in range(1, 7)
    ]
    names += [
        f"platform.leg_{k}[{i}]"
        for k in ("length", "velocity", "acceleration")
        for i in range(1, 7)
    ]
    r = np.zeros(n, dtype=[(x, "f8") for x in names])
    r["time"] = t
    brake = -20.0 * np.exp(-(((t - 2.0) / 0.8) ** 2))
    r["car.specific_force.x"] = brake
    r["car.perceived_specific_force.x"] = 0.6 * brake
    r["sim.perceived_specific_force.x"] = 0.05 * np.gradient(brake, dt)
    r["car.perceived_specific_force.z"] = r["sim.perceived_specific_force.z"] = 3.92
    r["car.perceived_angular_velocity.z"] = 0.3 * np.sin(t)
    r["sim.perceived_angular_velocity.z"] = 0.1 * np.sin(t - 0.1)
    r["platform.pose.surge"] = -0.1 * np.exp(-(((t - 2.2) / 0.8) ** 2))
    r["platform.pose.sway"] = 1e-16 * np.sin(50 * t)  # round-off: must not fill a panel
    for i in range(1, 7):
        r[f"leg_stroke_utilisation[{i}]"] = 0.3 + 0.05 * i * np.abs(np.sin(t))
        r[f"leg_velocity_utilisation[{i}]"] = 0.15 * i * np.abs(np.sin(2 * t))
        r[f"leg_acceleration_utilisation[{i}]"] = 0.1 * i * np.abs(np.cos(2 * t))
        r[f"platform.leg_length[{i}]"] = 0.28 + 0.01 * np.sin(t)
    axes = {}
    for kind in ("perceived_specific_force", "perceived_angular_velocity"):
        for a in "xyz":
            axes[f"{kind}.{a}"] = axis_metrics(
                r[f"car.{kind}.{a}"], r[f"sim.{kind}.{a}"], dt, 0.17
            ).as_dict()
    util = {"stroke": 0.6, "velocity": 0.9, "acceleration": 0.6}
    metrics = {
        "axes": axes,
        "utilisation_demand": util,
        "utilisation_achieved": util,
        "n_limit_violations": 0,
        "end_stop_hits": 0,
        "limits": LIMITS,
        "scenario": {
            "name": "synthetic",
            "algorithm": "lqg",
            "step_size": dt,
            "stop_time": float(t[-1]),
            "file": None,
            "wall_time_s": 1.0,
        },
    }
    return r, metrics


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    r, metrics = synthetic_run()
    return run_report(tmp_path_factory.mktemp("report") / "report.html", r, metrics)


def test_report_is_self_contained(report: Path) -> None:
    text = report.read_text(encoding="utf-8")
    assert "<script src=" not in text and "cdn.plot.ly" not in text.split("</head>")[1]
    assert "Plotly.newPlot" in text  # plotly.js inlined, the plots created from it
    assert text.count('class="plot"') == 7  # six channels and the leg space
    # the metrics table: the delay of the x channel is not found (window edge), said so
    assert "not found" in text and "perceived_specific_force.x" in text


def test_report_renders_in_headless_chromium(report: Path, tmp_path: Path) -> None:
    """One load: the rendered DOM, the console log and a screenshot."""
    assert_renders(report, tmp_path, 7, 2400)


def test_the_render_checks_can_fail(tmp_path: Path) -> None:
    """A page with a script error and nothing drawn: each check reports it."""
    bad = tmp_path / "bad.html"
    bad.write_text('<html><body><script>throw new Error("boom")</script></body></html>')
    shot = tmp_path / "bad.png"
    res = render(bad, tmp_path, "--window-size=800,600", f"--screenshot={shot}", "--dump-dom")
    assert any("boom" in e for e in console_errors(res.stderr))
    assert drawn_plots(res.stdout, 1) == []
    assert non_blank(shot) == 0.0


def test_write_report_takes_plain_data(tmp_path: Path) -> None:
    """The sweep's entry point: lists, dicts and numbers, no pandas."""
    p = write_report(
        tmp_path / "r.html",
        "sweep",
        [{"title": "cases", "columns": ["case", "rms"], "rows": [["a", 1.5], ["b", math.nan]]}],
        [
            {
                "title": "rms against gain",
                "x_label": "gain",
                "traces": [{"name": "monza", "x": [0.1, 0.2], "y": [1.0, 0.8]}],
            }
        ],
        {"sweep": "sweep.toml", "cases": 2},
    )
    text = p.read_text(encoding="utf-8")
    assert "<td>1.5</td>" in text and "<td>n/a</td>" in text and "sweep.toml" in text
    assert text.count('class="plot"') == 1


def test_thinning_keeps_the_extremes() -> None:
    x = np.arange(100_000, dtype=float)
    y = np.sin(x / 900.0)
    y[54_321] = 7.0
    xs, ys = _thin(x, y)
    assert len(xs) <= MAX_POINTS + 1 and max(ys) == 7.0 and xs[0] == 0.0
    assert xs[-1] == x[-1] and min(ys) == pytest.approx(-1.0, abs=1e-6)
    assert all(b > a for a, b in itertools.pairwise(xs))


def test_one_colour_per_algorithm() -> None:
    assert algorithm_color("lqg-switched") == algorithm_color("lqg") == ALGORITHM_COLORS["lqg"]
    assert len(set(ALGORITHM_COLORS.values())) == len(ALGORITHM_COLORS)
    assert algorithm_color("unknown", 0) not in ALGORITHM_COLORS.values()


def test_min_span_of_a_noise_panel() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([0, 1], [0.0, 1.5e-7])
    _min_span(ax, MIN_SPAN["angle"])
    lo, hi = ax.get_ylim()
    plt.close(fig)
    assert hi - lo == pytest.approx(MIN_SPAN["angle"])


def test_figures_are_written(tmp_path: Path) -> None:
    r, _metrics = synthetic_run()
    runs = {"classical": r, "lqg-switched": r}
    for path in (
        figure1(runs, tmp_path / "f1.png", limits={"velocity": (-0.5, 0.5)}),
        channels_figure(runs, tmp_path / "ch.png"),
        leg_figure({"lqg": r}, tmp_path / "legs.png", LIMITS),
        leg_figure(runs, tmp_path / "legs2.png", LIMITS),
    ):
        assert path.stat().st_size > 20_000
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _sweep_rows(tmp: Path, parameter: str, values: list) -> tuple:
    """A sweep file over ``parameter`` x two circuits and its rows: the metrics of the
    synthetic run with the simulator's surge cue scaled per case (cueing.sweep.flatten_
    metrics of cueing.metrics.axis_metrics, as a worker computes them), one case failed."""
    from cueing.sweep import SweepResult, flatten_metrics, load_sweep, summary_figure

    (tmp / "base.toml").write_text('[scenario]\nname = "b"\n')
    circuits = [str(tmp / "Monza_raceline.csv"), str(tmp / "Suzuka_raceline.csv")]
    text = ", ".join(repr(v) if isinstance(v, str) else str(v) for v in values)
    (tmp / "s.toml").write_text(
        '[sweep]\nname = "gains"\nscenario = "base.toml"\n[parameters]\n'
        f'"{parameter}" = [{text.replace(chr(39), chr(34))}]\n'
        f'"vehicle.lap.track_file" = ["{circuits[0]}", "{circuits[1]}"]\n'
    )
    sweep = load_sweep(tmp / "s.toml")
    r, metrics = synthetic_run()
    dt = float(r["time"][1] - r["time"][0])
    rows = []
    for k, case in enumerate(sweep.cases):
        scale = 0.5 + 0.4 * k
        m = dict(metrics)
        m["axes"] = dict(metrics["axes"])
        m["axes"]["perceived_specific_force.x"] = axis_metrics(
            r["car.perceived_specific_force.x"], scale * r["sim.perceived_specific_force.x"],
            dt, 0.17,
        ).as_dict()  # fmt: skip
        row = {"case": sweep.case_id(case), **case, "status": "ok", "error": ""}
        row.update(flatten_metrics(m))
        row.update(wall_time=2.0 + k, cpu_time=0.5 + 0.1 * k)
        rows.append(row)
    rows[-1] = {"case": rows[-1]["case"], **sweep.cases[-1], "status": "failed",
                "error": "ScenarioError: surge_gain: got -1.0", "wall_time": 0.1,
                "cpu_time": 0.1}  # fmt: skip
    png = summary_figure(rows, sweep, tmp / "sweep.png")
    result = SweepResult(rows, {"figure": png}, wall_time=12.5, n_run=len(rows))
    return sweep, result


def test_sweep_report_renders_in_headless_chromium(tmp_path: Path) -> None:
    """The sweep's report.html: the cases table (overrides by file name, the failed case
    and its error), sweep.png embedded, four metric plots (RMS error, correlation, peak
    false cue per channel; leg use) drawn with no script error, the page not blank."""
    import base64

    from cueing.sweep import sweep_report

    sweep, result = _sweep_rows(tmp_path, "cueing.classical.surge_gain", [0.1, 0.2, 0.3])
    page = sweep_report(tmp_path / "report.html", sweep, result)
    text = page.read_text(encoding="utf-8")
    assert "<td>Monza_raceline.csv</td>" in text and "<td>failed</td>" in text
    assert "ScenarioError: surge_gain: got -1.0" in text
    data = re.search(r'<img class="figure"[^>]*src="data:image/png;base64,([^"]+)"', text)
    assert data and base64.b64decode(data.group(1)) == (tmp_path / "sweep.png").read_bytes()
    assert text.count('class="plot"') == 4
    assert_renders(page, tmp_path, 4, 3000)


def test_sweep_report_of_a_categorical_parameter(tmp_path: Path) -> None:
    """Algorithms as the swept parameter: categories on the x axis, in the plots' data."""
    from cueing.sweep import _series, sweep_report

    sweep, result = _sweep_rows(tmp_path, "cueing.algorithm", ["classical", "lqg", "mpc"])
    param, cats, lines = _series(result.rows, sweep, "perceived_specific_force.x.rms_error")
    assert param == "cueing.algorithm" and cats == ["classical", "lqg", "mpc"]
    assert lines["Monza"][0] == [0, 1, 2] and lines["Suzuka"][0] == [0, 1]  # one failed
    text = sweep_report(tmp_path / "report.html", sweep, result).read_text(encoding="utf-8")
    assert '"x":["classical","lqg","mpc"]' in text


def test_round_off_cells_print_zero() -> None:
    """A channel the run does not move (6.3e-16 m/s² of sway on a straight braking) is
    round-off, printed 0 in the tables (as in the terminal summary), not 6.307e-16; small
    real values keep their digits."""
    from cueing.report_html import _cell

    assert _cell(6.307e-16) == "0" and _cell(-6.5e-14) == "0"
    assert _cell(1e-9) == "1e-09" and _cell(0.3658) == "0.3658"
