"""The ``cueing`` command.

``cueing run [SCENARIO] [--out DIR] [--check] [--format F] [--output-interval S] [--realtime]``
    Run a scenario file through the FMU chain (default ``scenarios/braking.toml``): results
    (Parquet, or CSV with ``--format csv``; rows every ``--output-interval`` seconds),
    ``metrics.json`` (from every step), ``figure1.png``; ``--realtime`` paces the chain to
    the wall clock and reports its deadline misses. Exit status: 0 success, 1 constraint
    violation with ``--check``, 2 error, 3 a fault mode entered.
``cueing noc [SCENARIO] [--out FILE]``
    Precompute the NOC trajectory for the scenario's vehicle motion and platform (the
    formulation of :func:`cueing.compare.comparison_noc_parameters`) and write it
    atomically (default ``results/<name>/noc_trajectory.npz``); replay it with
    ``[cueing] algorithm = "noc"`` and ``noc.trajectory_file``. Exit 2 (and no file: a stale one
    at the output path is removed) if the solver does not converge, with IPOPT's status.
``cueing compare [SCENARIO] [--out DIR]``
    Classical, LQG, MPC and NOC on one scenario through the FMU chain (default
    ``results/<name>/``): ``comparison.csv``, ``comparison.md``, the figures,
    ``comparison.html`` and one subfolder per run (no name shared with ``cueing run``'s
    files, so both can use ``results/<name>/``); a compact summary on the terminal. Exit 2
    on an error.
``cueing ssp [SCENARIO] [--out FILE] [--stop-time T]``
    Write the scenario's FMU chain as an SSP 1.0 archive for other masters (fmpy's SSP
    runner, libcosim; see :mod:`cueing.ssp`), default ``results/<name>/<name>.ssp``.
``cueing fmu-env DIR [--check] [--fmu FILE]``
    Prepare (``python -m venv`` and ``pip install -r`` the FMU's ``resources/requirements.txt``)
    or check a Python environment for the FMUs on this machine; select it with
    ``CUEING_FMU_PYTHON_ENV=DIR`` (docs/fmu-vendor.md, "Portable FMUs"). Exit 2 naming what
    is missing.
``cueing build [--force]``
    Build (or rebuild) the FMUs into ``build/fmu``.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from pathlib import Path

from .fileio import RESULT_FORMATS
from .runner import DEFAULT_OUTPUT_INTERVAL, REPO_ROOT

__all__ = ["build_parser", "main"]

DEFAULT_SCENARIO = REPO_ROOT / "scenarios" / "braking.toml"
LAP_SCENARIO = REPO_ROOT / "scenarios" / "lap.toml"


def _error(exc: BaseException) -> int:
    """A command's failure: the message on stderr, exit status 2."""
    print(f"error: {exc}", file=sys.stderr)
    return 2


def _add_fmu_dir(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--fmu-dir", type=Path, help="use the FMUs in this folder (default: build/fmu, built)"
    )


def _add_quiet(parser: argparse.ArgumentParser, what: str = "no progress bar") -> None:
    parser.add_argument("--quiet", action="store_true", help=what)


def _cmd_run(args: argparse.Namespace) -> int:
    from .cosim import CosimError
    from .runner import run_scenario
    from .scenario import ScenarioError, load_scenario
    from .vehicle import TelemetryError

    try:
        scenario = load_scenario(args.scenario)
        out = args.out or Path("results") / scenario.name
        run = run_scenario(
            scenario,
            out,
            fmu_dir=args.fmu_dir,
            progress=not args.quiet,
            output_interval=args.output_interval or None,
            results_format=args.format,
            realtime=args.realtime,
        )
    except (ScenarioError, TelemetryError, CosimError, OSError) as exc:
        return _error(exc)
    from .summary import print_run_summary

    m = run.metrics
    print_run_summary(m, run.files.values(), run.violations, run.wall_time)
    for v in m["achieved_limit_violations"]:
        print(
            f"    achieved leg {v['leg']} {v['limit']}: first at t={v['first_time']:.3f} s, "
            f"worst {v['worst_value']:.4g} at t={v['worst_time']:.3f} s "
            f"(limit {v['limit_value']:.4g}), {v['n_samples']} samples"
        )
    achieved_bad = m["end_stop_hits"] > 0 or m["n_achieved_limit_violations"] > 0
    faults = m["faults"]
    for kind in ("fmi_warnings", "fmi_discards"):
        for d in faults.get(kind, []):
            print(
                f"fault: FMU {d['fmu']} entered its fault mode at t={d['time']:.6g} s "
                f"(fmi2{'Warning' if kind == 'fmi_warnings' else 'Discard'}; the run went "
                f"on and recorded the fault response): {d['message']}",
                file=sys.stderr,
            )
    if faults["fmi_discards"] or faults.get("fmi_warnings"):
        return 3
    if (run.violations or achieved_bad) and args.check and scenario.check_constraints:
        return 1
    return 0


def _cmd_noc(args: argparse.Namespace) -> int:
    from .compare import solve_scenario_noc
    from .noc import NOCSolverError
    from .scenario import ScenarioError, load_scenario
    from .vehicle import TelemetryError

    try:
        scenario = load_scenario(args.scenario)
        out = args.out or Path("results") / scenario.name / "noc_trajectory.npz"
        result = solve_scenario_noc(scenario, progress=not args.quiet)
        out.parent.mkdir(parents=True, exist_ok=True)
        result.save(out)
    except NOCSolverError as exc:
        stale = ""
        if out.is_file():  # from an earlier run: must not pass for this scenario's result
            out.unlink()
            stale = f"; removed the stale {out}"
        print(f"error: {exc}; no trajectory written{stale}", file=sys.stderr)
        return 2
    except (ScenarioError, TelemetryError, OSError, ValueError) as exc:
        return _error(exc)
    print(
        f"NOC {scenario.name}: {result.status} after {result.iterations} iterations in "
        f"{result.solve_time:.1f} s, cost {result.tracking_cost:.4g} (m/s²)² s"
    )
    print(f"  wrote {out}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from .compare import run_comparison
    from .cosim import CosimError
    from .noc import NOCSolverError
    from .scenario import ScenarioError, load_scenario
    from .vehicle import TelemetryError

    def log(msg: str) -> None:
        if not args.quiet:
            print(msg, flush=True)

    try:
        scenario = load_scenario(args.scenario)
        out = args.out or Path("results") / scenario.name
        cmp = run_comparison(
            scenario,
            out,
            fmu_dir=args.fmu_dir,
            progress=not args.quiet,
            log=log,
            strategy=args.strategy or ("baseline" if scenario.lap_setup() else "both"),
        )
    except (ScenarioError, TelemetryError, CosimError, NOCSolverError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from .summary import print_comparison_summary

    print_comparison_summary(cmp.rows, cmp.files.values(), out / "comparison.md")
    return 0


def _cmd_ssp(args: argparse.Namespace) -> int:
    from .cosim import CosimError
    from .runner import ensure_fmus
    from .scenario import ScenarioError, load_scenario
    from .ssp import SSPError, write_ssp
    from .vehicle import TelemetryError

    try:
        scenario = load_scenario(args.scenario)
        out = args.out or Path("results") / scenario.name / f"{scenario.name}.ssp"
        fmus = ensure_fmus(args.fmu_dir, quiet=True)
        write_ssp(scenario, fmus, out, stop_time=args.stop_time)
    except (ScenarioError, TelemetryError, CosimError, SSPError, OSError) as exc:
        return _error(exc)
    print(f"wrote {out}")
    return 0


def _cmd_build(args: argparse.Namespace) -> int:
    from .runner import _build_module, default_fmu_dir

    build = _build_module()
    try:
        build.build_all(args.out or default_fmu_dir(), force=args.force)
    except build.BuildError as exc:
        return _error(exc)
    return 0


def _cmd_validate(args: argparse.Namespace) -> int:
    from .validate import ValidationError, validate_folder

    start_values: dict[str, object] = {}
    for item in args.set or []:
        name, sep, value = item.partition("=")
        if not sep:
            print(f"error: --set {item!r}: expected NAME=VALUE", file=sys.stderr)
            return 2
        try:
            start_values[name] = float(value)
        except ValueError:
            start_values[name] = value
    try:
        verdicts = validate_folder(args.path, start_values)
    except (ValidationError, OSError) as exc:
        return _error(exc)
    failed = [v for v in verdicts if not v.passed]
    for v in verdicts:
        if args.verbose or not v.passed:
            verdict = "ok  " if v.passed else "FAIL"
            print(
                f"{verdict} {v.model}: {v.variable}  outside band {v.outside_fraction:.1%}, "
                f"max |error| {v.max_abs_error:.3g}"
            )
    models = sorted({v.model for v in verdicts})
    print(
        f"{len(verdicts) - len(failed)}/{len(verdicts)} signals within their bands "
        f"({', '.join(models)})"
    )
    return 1 if failed else 0


def _cmd_lap(args: argparse.Namespace) -> int:
    from .lap import braking_switch_distances, lap_motion, speed_profile
    from .report import lap_figure
    from .scenario import ScenarioError, load_scenario
    from .vehicle import write_telemetry_csv

    if args.scenario.suffix.lower() == ".csv":
        return _cmd_lap_track_file(args)
    if args.layout:
        print(
            "error: --layout edits a track CSV; a scenario sets [vehicle] lap.track_layout",
            file=sys.stderr,
        )
        return 2
    try:
        scenario = load_scenario(args.scenario)
        setup = scenario.lap_setup()
        if setup is None:
            raise ScenarioError(
                f"{args.scenario}: [vehicle] source: got "
                f"{scenario.parameters.get('Vehicle', {}).get('source', 'braking')!r}, "
                "expected 'lap' for `cueing lap`"
            )
        track, car, count = setup
        prof = speed_profile(track, car)
        motion = lap_motion(track, car, laps=count, dt=scenario.step_size)
        schedule = braking_switch_distances(motion, track.length, args.onset_duration)
        out = args.out or Path("results") / scenario.name
        out.mkdir(parents=True, exist_ok=True)
        fig = lap_figure(motion, track.name, out / "lap.png", schedule)
        written = [fig]
        if args.csv:
            write_telemetry_csv(motion, out / "lap_telemetry.csv")
            written.append(out / "lap_telemetry.csv")
    except (ScenarioError, OSError, ValueError) as exc:
        return _error(exc)
    g = 9.80665
    f = motion.specific_force
    print(
        f"track {track.name}: {track.length:.1f} m, {len(track.segments)} segments; "
        f"lap {prof.lap_time:.3f} s x {count}"
    )
    print(
        f"  speed {prof.speed.min() * 3.6:.1f}-{prof.speed.max() * 3.6:.1f} km/h; peak braking "
        f"{-f[:, 0].min() / g:.2f} g, acceleration {f[:, 0].max() / g:.2f} g, lateral "
        f"{abs(f[:, 1]).max() / g:.2f} g (smoothed at {car.smoothing_frequency:g} Hz)"
    )
    text = ", ".join(f"{x:.1f}" for x in schedule)
    print(
        f'  track schedule ({len(schedule) // 2} braking zones): phase.switch_distances = "{text}"'
    )
    for p in written:
        print(f"  wrote {p}")
    return 0


#: Distributions checked by ``cueing fmu-env --check`` when no FMU file is at hand (an FMU's
#: own ``resources/requirements.txt`` otherwise).
_FMU_REQUIREMENTS = ("numpy", "scipy", "control")


def _fmu_runtime(fmu: Path) -> tuple[list[str], str]:
    """The requirement lines of an FMU file and the Python version (``X.Y``) it is built
    for (``resources/requirements.txt``, ``resources/python_env.json``); raise OSError,
    KeyError, ValueError or zipfile.BadZipFile."""
    import json
    import zipfile

    with zipfile.ZipFile(fmu) as z:
        lines = z.read("resources/requirements.txt").decode().splitlines()
        python = str(json.loads(z.read("resources/python_env.json"))["python"])
    return [ln.strip() for ln in lines if ln.strip() and not ln.lstrip().startswith("#")], python


def _cmd_fmu_env(args: argparse.Namespace) -> int:
    """Prepare (``python -m venv`` + ``pip install -r``) or check (``--check``) a Python
    environment for the FMUs on this machine; prints the variable that selects it. The
    environment must have the Python version the FMU is built for (its
    ``resources/python_env.json``) and every distribution of its requirements."""
    import json
    import re
    import shutil
    import subprocess
    import zipfile

    env = Path(args.dir).resolve()
    fmu = args.fmu or REPO_ROOT / "build" / "fmu" / "Cueing.fmu"
    python = env / ("Scripts/python.exe" if os.name == "nt" else "bin/python")  # venv layout
    running = f"{sys.version_info.major}.{sys.version_info.minor}"
    try:
        requirements, built_for = _fmu_runtime(fmu)
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as exc:
        if not args.check:
            print(
                f"error: {fmu}: no resources/requirements.txt and python_env.json ({exc}); "
                "build the FMUs (cueing build) or name one with --fmu",
                file=sys.stderr,
            )
            return 2
        requirements, built_for = list(_FMU_REQUIREMENTS), running  # no FMU: the basics
    if not args.check:
        if not python.is_file():
            base = sys.executable if built_for == running else shutil.which(f"python{built_for}")
            if base is None:
                print(
                    f"error: {fmu} is built for Python {built_for}, this is {running} and "
                    f"there is no python{built_for} on PATH: create {env} with a Python "
                    f"{built_for} (`python{built_for} -m venv {env}`) and run this again",
                    file=sys.stderr,
                )
                return 2
            subprocess.run([base, "-m", "venv", str(env)], check=True)
        req = env / "fmu-requirements.txt"
        req.write_text("\n".join(requirements) + "\n", encoding="utf-8")
        done = subprocess.run([str(python), "-m", "pip", "install", "-q", "-r", str(req)])
        if done.returncode != 0:
            print(f"error: pip install -r {req} failed in {env}", file=sys.stderr)
            return 2
    if not python.is_file():
        print(f"error: {env}: not a Python environment (no bin/python)", file=sys.stderr)
        return 2
    names = [re.split(r"[<>=!~;\[ ]", r, maxsplit=1)[0] for r in requirements]
    probe = (
        "import importlib.metadata as m, json, sys\n"
        "def have(n):\n"
        "    try:\n        m.version(n)\n        return True\n"
        "    except m.PackageNotFoundError:\n        return False\n"
        f"print(json.dumps(['%d.%d' % sys.version_info[:2], [n for n in {names!r} "
        "if not have(n)]]))"
    )
    out = subprocess.run([str(python), "-c", probe], capture_output=True, text=True)
    try:
        version, missing = json.loads(out.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        print(f"error: {env}: its Python does not run ({out.stderr.strip()[-300:]})",
              file=sys.stderr)  # fmt: skip
        return 2
    if missing or version != built_for:
        what = (
            f"missing {', '.join(missing)}"
            if missing
            else f"Python {version}, the FMUs are built for {built_for}"
        )
        print(
            f"error: {env}: {what}; prepare it with `cueing fmu-env {args.dir}` "
            f"(pip install -r the FMU's resources/requirements.txt, in a Python {built_for})",
            file=sys.stderr,
        )
        return 2
    print(f"{env}: the FMUs' requirements are installed (Python {version}); use it with")
    print(f"  CUEING_FMU_PYTHON_ENV={env}")
    return 0


def _seconds(text: str) -> float:
    """A time of the command line [s]: finite and >= 0."""
    import math

    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"got {text!r}, expected a time >= 0 in seconds")
    return value


def _cmd_lap_track_file(args: argparse.Namespace) -> int:
    """``cueing lap TRACK.csv``: the lap of a TUMFTM centre or racing line, ``lap.json``."""
    import json

    from .fileio import atomic_write
    from .io.layouts import DATABASE_LAYOUTS, apply_layout, pole_for
    from .io.tracks import read_tumftm_csv, track_from_points
    from .lap import CARS, TrackError, braking_switch_distances, lap_motion, speed_profile
    from .report import lap_figure

    car = CARS[args.car]
    try:
        points = read_tumftm_csv(args.scenario)
        circuit = points.name
        if args.layout:
            points = apply_layout(points, args.layout)
        track, fit = track_from_points(points, position_noise=args.position_noise)
        prof = speed_profile(track, car)
        motion = lap_motion(track, car, laps=1, dt=0.001)
        schedule = braking_switch_distances(motion, track.length, args.onset_duration)
        sensitivity = {
            str(factor): speed_profile(
                track_from_points(points, factor, args.position_noise)[0], car
            ).lap_time
            for factor in (0.5, 2.0)
        }
        out = args.out or Path("results") / track.name
        out.mkdir(parents=True, exist_ok=True)
        fig = lap_figure(motion, track.name, out / "lap.png", schedule)
        f = motion.specific_force
        summary = {
            "track": track.name,
            "track_file": str(Path(args.scenario).resolve()),
            "car": args.car,
            "length": track.length,
            "lap_time": prof.lap_time,
            "top_speed": float(prof.speed.max()),
            "min_speed": float(prof.speed.min()),
            "peak_braking": float(-f[:, 0].min()),
            "peak_longitudinal_acceleration": float(f[:, 0].max()),
            "peak_lateral_acceleration": float(abs(f[:, 1]).max()),
            "units": {
                "lap_time": "s", "length": "m", "top_speed": "m/s", "min_speed": "m/s",
                "peak_braking": "m/s2", "peak_longitudinal_acceleration": "m/s2",
                "peak_lateral_acceleration": "m/s2",
            },
            "accelerations": f"of the lap motion smoothed at {car.smoothing_frequency:g} Hz",
            "smoothing": {
                "criterion": fit.criterion,
                "lam": fit.lam,
                "degrees_of_freedom": fit.degrees_of_freedom,
                "points": int(points.x.size),
                "residual_rms": fit.residual_rms,
                "lap_time_at_lam_factor": sensitivity,
            },
            "switch_distances": list(schedule),
        }  # fmt: skip
        layout = args.layout or DATABASE_LAYOUTS.get(circuit)
        summary["layout"] = layout
        try:  # the pole on the same layout, where cueing.io.layouts knows one
            pole = pole_for(circuit, layout)
            summary["pole"] = {
                "season": pole.season, "layout": pole.layout, "time": pole.time,
                "driver": pole.driver, "difference": prof.lap_time / pole.time - 1.0,
            }  # fmt: skip
        except ValueError:
            summary["pole"] = None
        with atomic_write(out / "lap.json", "w", encoding="utf-8") as fh:
            json.dump(summary, fh, indent=2)
            fh.write("\n")
        written = [fig, out / "lap.json"]
        if args.csv:
            from .vehicle import write_telemetry_csv

            write_telemetry_csv(motion, out / "lap_telemetry.csv")
            written.append(out / "lap_telemetry.csv")
    except (TrackError, OSError, ValueError) as exc:
        return _error(exc)
    g = 9.80665
    print(
        f"track {track.name}: {track.length:.1f} m; car {args.car}: lap {prof.lap_time:.3f} s, "
        f"top speed {prof.speed.max() * 3.6:.1f} km/h"
    )
    print(
        f"  peak braking {summary['peak_braking'] / g:.2f} g, acceleration "
        f"{summary['peak_longitudinal_acceleration'] / g:.2f} g, lateral "
        f"{summary['peak_lateral_acceleration'] / g:.2f} g (smoothed at "
        f"{car.smoothing_frequency:g} Hz)"
    )
    pole = summary["pole"]
    if pole is not None:
        print(
            f"  layout {summary['layout']}: {pole['season']} pole {pole['time']:.3f} s "
            f"({pole['driver']}), lap {100 * pole['difference']:+.1f} %"
        )
    print(
        f"  curvature: {fit.criterion} smoothing spline, lam {fit.lam:.3g} m^3, "
        f"{fit.degrees_of_freedom:.0f} dof of {points.x.size} points, residual "
        f"{fit.residual_rms:.3g} m; lap at lam x0.5 {sensitivity['0.5']:.3f} s, "
        f"x2 {sensitivity['2.0']:.3f} s"
    )
    for p in written:
        print(f"  wrote {p}")
    return 0


def _cmd_telemetry(args: argparse.Namespace) -> int:
    """``cueing telemetry FILE --out tel.csv``: raw telemetry into the replay CSV."""
    from .io.telemetry import import_telemetry
    from .vehicle import TelemetryError, write_telemetry_csv

    out = args.out or Path("results") / Path(args.file).stem / "telemetry.csv"
    try:
        imp = import_telemetry(args.file, dt=args.dt)
        out.parent.mkdir(parents=True, exist_ok=True)
        write_telemetry_csv(imp.motion, out)
    except (TelemetryError, OSError, ValueError) as exc:
        return _error(exc)
    m, g = imp.motion, 9.80665
    raw = imp.raw
    steps = [float(s) for s in (raw.time[1:] - raw.time[:-1])]
    print(
        f"{args.file}: {raw.time.size} samples over {raw.time[-1] - raw.time[0]:.2f} s, steps "
        f"{min(steps):.3g}-{max(steps):.3g} s; resampled at {args.dt:g} s"
    )
    print(
        f"  speed spline: GCV lam {imp.speed.lam:.3g} s^3, {imp.speed.degrees_of_freedom:.0f} "
        f"dof, noise {imp.speed.noise_rms:.3g} m/s; path spline: lam {imp.path.lam:.3g} s^3, "
        f"{imp.path.degrees_of_freedom:.0f} dof, noise {imp.path.noise_rms:.3g} m"
    )
    f = m.specific_force
    print(
        f"  peak braking {-f[:, 0].min() / g:.2f} g, acceleration {f[:, 0].max() / g:.2f} g, "
        f"lateral {abs(f[:, 1]).max() / g:.2f} g, yaw rate "
        f"{abs(m.angular_velocity[:, 2]).max():.3f} rad/s"
    )
    print(f"  wrote {out}")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    """``cueing sweep SWEEP.toml --out DIR``: the cases on Dask, one row each."""
    from .cosim import CosimError
    from .sweep import SweepError, load_sweep, run_sweep

    try:
        sweep = load_sweep(args.sweep)
        out = args.out or Path("results") / sweep.name
        result = run_sweep(
            sweep,
            out,
            scheduler=args.scheduler,
            n_workers=args.workers,
            fmu_dir=args.fmu_dir,
            progress=not args.quiet,
        )
    except (SweepError, CosimError, OSError) as exc:
        return _error(exc)
    print(
        f"sweep {sweep.name}: {len(result.rows)} cases ({result.n_run} run, "
        f"{result.n_skipped} already done), {result.n_failed} failed, "
        f"{result.wall_time:.1f} s"
    )
    for r in result.rows:
        if r["status"] != "ok":
            print(f"  case {r['case']} failed: {r['error']}", file=sys.stderr)
    for path in result.files.values():
        print(f"  wrote {path}")
    return 1 if result.n_failed else 0


class _HelpFormatter(argparse.HelpFormatter):
    """Shows "(default: X)" for every argument with a default that its help does not
    already state (flags and "no default" are left out); paths relative to the checkout."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        d = action.default
        if "(default" in text or d is None or d is False or d is argparse.SUPPRESS:
            return text
        if isinstance(d, Path):
            with contextlib.suppress(ValueError):
                d = d.relative_to(REPO_ROOT)
        return f"{text} (default: {d})"


def build_parser() -> argparse.ArgumentParser:
    """The ``cueing`` argument parser (every argument has a help text)."""
    fmt = _HelpFormatter
    parser = argparse.ArgumentParser(
        prog="cueing", description="Motion cueing toolkit", formatter_class=fmt
    )
    sub = parser.add_subparsers(dest="command", required=True)
    scenario_help = "scenario TOML file (docs/scenarios.md)"

    run = sub.add_parser("run", help="run a scenario through the FMU chain", formatter_class=fmt)
    run.add_argument("scenario", nargs="?", type=Path, default=DEFAULT_SCENARIO, help=scenario_help)
    run.add_argument("--out", type=Path, help="output folder (default: results/<scenario name>)")
    run.add_argument("--check", action="store_true", help="exit 1 on an actuator limit violation")
    _add_fmu_dir(run)
    _add_quiet(run)
    run.add_argument(
        "--format",
        choices=RESULT_FORMATS,
        default="parquet",
        help="results file format: results.parquet or results.csv (default: parquet)",
    )
    run.add_argument(
        "--output-interval",
        type=_seconds,
        default=DEFAULT_OUTPUT_INTERVAL,
        metavar="S",
        help=f"time between the results file's rows [s], rounded up to a multiple of the step "
        f"(default: {DEFAULT_OUTPUT_INTERVAL:g}; 0: every step); the metrics use every step",
    )
    run.add_argument(
        "--realtime",
        action="store_true",
        help="pace the chain to the wall clock at its step; metrics.json reports the "
        "deadline misses and the step-time distribution",
    )
    run.set_defaults(func=_cmd_run)

    noc = sub.add_parser(
        "noc", help="precompute the NOC trajectory of a scenario", formatter_class=fmt
    )
    noc.add_argument("scenario", nargs="?", type=Path, default=DEFAULT_SCENARIO, help=scenario_help)
    noc.add_argument(
        "--out",
        type=Path,
        help="trajectory file (default: results/<scenario name>/noc_trajectory.npz)",
    )
    _add_quiet(noc)
    noc.set_defaults(func=_cmd_noc)

    cmp = sub.add_parser(
        "compare", help="compare classical, LQG, MPC and NOC on a scenario", formatter_class=fmt
    )
    cmp.add_argument("scenario", nargs="?", type=Path, default=DEFAULT_SCENARIO, help=scenario_help)
    cmp.add_argument("--out", type=Path, help="output folder (default: results/<scenario name>)")
    _add_fmu_dir(cmp)
    _add_quiet(cmp, "no progress output")
    cmp.add_argument(
        "--strategy",
        choices=("baseline", "switched", "both"),
        default=None,
        help="section 4 baseline runs, section 5 miscue-reduction (switched) runs, or both "
        "(default: both; a lap scenario has the baseline runs only)",
    )
    cmp.set_defaults(func=_cmd_compare)

    val = sub.add_parser(
        "validate",
        help="re-simulate FMUs and compare with their cross-check references",
        formatter_class=fmt,
    )
    val.add_argument("path", type=Path, help="an .fmu in a cross-check folder, or such folders")
    val.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="start value for a parameter (e.g. to check the check); repeatable",
    )
    val.add_argument("--verbose", action="store_true", help="print passing signals too")
    val.set_defaults(func=_cmd_validate)

    ssp = sub.add_parser(
        "ssp", help="write the scenario's FMU chain as an .ssp archive", formatter_class=fmt
    )
    ssp.add_argument("scenario", nargs="?", type=Path, default=DEFAULT_SCENARIO, help=scenario_help)
    ssp.add_argument(
        "--out", type=Path, help="the .ssp file (default: results/<scenario name>/<name>.ssp)"
    )
    ssp.add_argument(
        "--stop-time", type=float, help="DefaultExperiment stop time [s] (default: the scenario's)"
    )
    _add_fmu_dir(ssp)
    ssp.set_defaults(func=_cmd_ssp)

    lp = sub.add_parser(
        "lap",
        formatter_class=fmt,
        help="the lap of a source = 'lap' scenario or of a TUMFTM track CSV: figures, "
        "schedule (and lap.json for a CSV)",
    )
    lp.add_argument(
        "scenario", nargs="?", type=Path, default=LAP_SCENARIO, help="scenario TOML or track CSV"
    )
    lp.add_argument(
        "--car",
        choices=("f1_2024", "default"),
        default="f1_2024",
        help="car of a track CSV's lap (cueing.lap.CARS)",
    )
    lp.add_argument(
        "--position-noise",
        type=float,
        help="track CSV: position noise [m] for the discrepancy principle (default: GCV)",
    )
    lp.add_argument(
        "--out",
        type=Path,
        help="output folder (default: results/<scenario name>; a track CSV: results/<track name>)",
    )
    lp.add_argument(
        "--layout",
        help="track CSV: edit the database line to another season's layout "
        "(cueing.io.layouts: '2023' removes Catalunya's turn-14/15 chicane)",
    )
    lp.add_argument(
        "--csv", action="store_true", help="also write it as a telemetry CSV (lap_telemetry.csv)"
    )
    lp.add_argument(
        "--onset-duration",
        type=float,
        default=0.25,
        help="time into each braking zone of the miscue switch [s]",
    )
    lp.set_defaults(func=_cmd_lap)

    fenv = sub.add_parser(
        "fmu-env",
        help="prepare or check a Python environment for the FMUs on this machine",
        formatter_class=fmt,
    )
    fenv.add_argument("dir", type=Path, help="the environment (created if missing)")
    fenv.add_argument("--check", action="store_true", help="only check, install nothing")
    fenv.add_argument(
        "--fmu", type=Path, help="FMU whose requirements to install (default: build/fmu/Cueing.fmu)"
    )
    fenv.set_defaults(func=_cmd_fmu_env)

    tel = sub.add_parser(
        "telemetry",
        formatter_class=fmt,
        help="raw telemetry (CSV with units, archive JSON) into a replay telemetry CSV",
    )
    tel.add_argument("file", type=Path, help="telemetry CSV (units in the header) or JSON")
    tel.add_argument(
        "--out",
        type=Path,
        help="the replay CSV to write (default: results/<scenario name>/telemetry.csv, "
        "the name being the file's stem)",
    )
    tel.add_argument("--dt", type=float, default=0.01, help="output sample time [s]")
    tel.set_defaults(func=_cmd_telemetry)

    sw = sub.add_parser(
        "sweep", help="run a sweep of scenario overrides on Dask", formatter_class=fmt
    )
    sw.add_argument("sweep", type=Path, help="sweep TOML (see cueing.sweep)")
    sw.add_argument(
        "--out",
        type=Path,
        help="output folder (default: results/<scenario name>, the sweep's name)",
    )
    sw.add_argument(
        "--scheduler", help="address of a running Dask scheduler (default: a LocalCluster)"
    )
    sw.add_argument(
        "--workers", type=int, help="LocalCluster worker processes (default: one per core)"
    )
    _add_fmu_dir(sw)
    _add_quiet(sw)
    sw.set_defaults(func=_cmd_sweep)

    build = sub.add_parser("build", help="build the FMUs", formatter_class=fmt)
    build.add_argument("--out", type=Path, help="output folder (default: build/fmu)")
    build.add_argument(
        "--force", action="store_true", help="rebuild even if the FMUs are up to date"
    )
    build.set_defaults(func=_cmd_build)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    return int(args.func(args))


def entry() -> None:
    """The ``cueing`` command: :func:`main`, then exit without interpreter finalisation.

    An FMU run loads pythonfmu binaries into this process; their library destructors at
    normal interpreter exit can corrupt the heap (docs/known-gaps.md). The exit status
    is main's; output is flushed first. Tests call :func:`main` directly."""
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    entry()
