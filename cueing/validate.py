"""Validation of FMU outputs for users' CI, in the layout of the FMI cross-check rules.

For every FMU ``<Model>.fmu`` a folder ``<Model>/`` holds

* ``<Model>.fmu``      the FMU,
* ``<Model>_in.csv``   its inputs over time (omitted for an FMU without inputs),
* ``<Model>_ref.csv``  the reference outputs,
* ``<Model>_ref.opt``  ``StartTime``, ``StopTime``, ``StepSize``, ``RelTol`` of the experiment.

:func:`write_references` generates them (``python build_fmu.py --references``): the four FMUs
are first run as a chain on their default experiment (the default braking manoeuvre) by our
master, which gives every FMU's input history; then each FMU is simulated *alone* with
``fmpy.simulate_fmu`` driven by its ``_in.csv``, and that result is the reference. So a
reference is reproducible by any fmpy installation from the files in the folder alone.

:func:`validate_folder` re-simulates each FMU the same way and compares every reference
signal with fmpy's tolerance bands (:func:`fmpy.util.validate_signal` on the reference's
own time grid, band half-width ``RelTol`` times the signal's range, 20 samples wide): a
signal passes when no sample leaves its band. ``cueing validate`` prints one verdict per
variable and exits 1 on any failure.
"""

from __future__ import annotations

import shutil
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .fileio import atomic_write

__all__ = [
    "SignalVerdict",
    "ValidationError",
    "read_options",
    "simulate_alone",
    "validate_fmu_folder",
    "validate_folder",
    "write_references",
]

#: Default band half-width as a fraction of each signal's range.
DEFAULT_REL_TOL = 1e-3


class ValidationError(RuntimeError):
    """A validation folder is incomplete or unreadable (names the file)."""


@dataclass(frozen=True)
class SignalVerdict:
    model: str
    variable: str
    passed: bool
    outside_fraction: float  # fraction of samples outside the band
    max_abs_error: float


def _write_csv(path: Path, data: NDArray[np.void]) -> None:
    names = data.dtype.names or ()
    with atomic_write(path, "w", newline="", encoding="utf-8") as f:
        f.write(",".join(f'"{n}"' for n in names) + "\n")
        cols = [np.asarray(data[n], dtype=float) for n in names]
        for row in zip(*cols, strict=True):
            f.write(",".join(repr(float(v)) for v in row) + "\n")


def _write_options(path: Path, start: float, stop: float, step: float, rel_tol: float) -> None:
    with atomic_write(path, "w", encoding="utf-8") as f:
        f.write(f"StartTime, {start!r}\nStopTime, {stop!r}\nStepSize, {step!r}\n")
        f.write(f"RelTol, {rel_tol!r}\n")


def read_options(path: Path) -> dict[str, float]:
    """Read a ``_ref.opt`` file (``Key, value`` lines)."""
    if not path.is_file():
        raise ValidationError(f"{path}: missing")
    opts: dict[str, float] = {}
    for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip():
            continue
        key, sep, value = line.partition(",")
        try:
            opts[key.strip()] = float(value)
        except ValueError:
            raise ValidationError(
                f"{path}: line {i}: expected 'Key, number', got {line!r}"
            ) from None
        if not sep:
            raise ValidationError(f"{path}: line {i}: expected 'Key, number', got {line!r}")
    for key in ("StartTime", "StopTime", "StepSize"):
        if key not in opts:
            raise ValidationError(f"{path}: missing {key}")
    return opts


def simulate_alone(
    fmu: Path,
    inputs: NDArray[np.void] | None,
    start: float,
    stop: float,
    step: float,
    start_values: Mapping[str, Any] | None = None,
) -> NDArray[np.void]:
    """Simulate one FMU with fmpy, its inputs from ``inputs`` (time + input columns)."""
    from fmpy import read_model_description, simulate_fmu

    md = read_model_description(str(fmu))
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    result = simulate_fmu(
        str(fmu),
        start_time=start,
        stop_time=stop,
        step_size=step,
        output_interval=step,
        input=inputs,
        output=outputs,
        start_values=dict(start_values or {}),
        validate=False,
    )
    return np.asarray(result)


def write_references(
    fmus: Mapping[str, Path],
    out_dir: Path,
    stop_time: float | None = None,
    rel_tol: float = DEFAULT_REL_TOL,
    step_size: float = 1e-3,
) -> dict[str, Path]:
    """Write a cross-check folder per FMU into ``out_dir`` (see the module docstring)."""
    from fmpy import read_model_description

    from .cosim import CoSimulation

    if stop_time is None:
        de = read_model_description(str(fmus["Vehicle"])).defaultExperiment
        stop_time = float(de.stopTime)
    chain = CoSimulation(fmus, step_size=step_size, stop_time=stop_time).run()
    folders: dict[str, Path] = {}
    for model, fmu in fmus.items():
        folder = Path(out_dir) / model
        folder.mkdir(parents=True, exist_ok=True)
        md = read_model_description(str(fmu))
        in_names = [v.name for v in md.modelVariables if v.causality == "input"]
        inputs = None
        if in_names:
            inputs = np.empty(chain.size, dtype=[("time", "f8")] + [(n, "f8") for n in in_names])
            inputs["time"] = chain["time"]
            for n in in_names:
                inputs[n] = chain[n]
            _write_csv(folder / f"{model}_in.csv", inputs)
        else:
            (folder / f"{model}_in.csv").unlink(missing_ok=True)
        ref = simulate_alone(fmu, inputs, 0.0, stop_time, step_size)
        _write_csv(folder / f"{model}_ref.csv", ref)
        _write_options(folder / f"{model}_ref.opt", 0.0, stop_time, step_size, rel_tol)
        if fmu.resolve() != (folder / fmu.name).resolve():
            shutil.copy2(fmu, folder / fmu.name)
        folders[model] = folder
    return folders


def validate_fmu_folder(
    folder: Path, start_values: Mapping[str, Any] | None = None
) -> list[SignalVerdict]:
    """Re-simulate the FMU of one cross-check folder and compare with its reference."""
    from fmpy.util import validate_signal

    from .fileio import ResultsError, read_results

    folder = Path(folder)
    fmus = sorted(folder.glob("*.fmu"))
    if len(fmus) != 1:
        raise ValidationError(f"{folder}: expected exactly one .fmu, found {len(fmus)}")
    fmu = fmus[0]
    model = fmu.stem
    opts = read_options(folder / f"{model}_ref.opt")
    ref_path = folder / f"{model}_ref.csv"
    if not ref_path.is_file():
        raise ValidationError(f"{ref_path}: missing")
    in_path = folder / f"{model}_in.csv"
    try:
        reference = read_results(ref_path)
        inputs = read_results(in_path) if in_path.is_file() else None
    except ResultsError as exc:
        raise ValidationError(str(exc)) from exc
    result = simulate_alone(
        fmu, inputs, opts["StartTime"], opts["StopTime"], opts["StepSize"], start_values
    )
    rel_tol = opts.get("RelTol", DEFAULT_REL_TOL)
    verdicts = []
    t_ref = np.array(reference["time"], dtype=float)
    for name in (reference.dtype.names or ())[1:]:
        if name not in (result.dtype.names or ()):
            verdicts.append(SignalVerdict(model, name, False, 1.0, float("inf")))
            continue
        y = np.asarray(result[name], dtype=float)
        y_ref = np.asarray(reference[name], dtype=float)
        _, _, _, outside = validate_signal(
            t=np.asarray(result["time"], dtype=float),
            y=y,
            t_ref=t_ref.copy(),
            y_ref=y_ref,
            num=t_ref.size,  # the band on the reference's own grid: no resampling error
            dy=rel_tol,
        )
        n = min(y.size, y_ref.size)
        err = float(np.max(np.abs(y[:n] - y_ref[:n]))) if n else float("inf")
        frac = float(np.count_nonzero(outside)) / max(outside.size, 1)
        verdicts.append(SignalVerdict(model, name, frac == 0.0, frac, err))
    return verdicts


def validate_folder(
    path: Path, start_values: Mapping[str, Any] | None = None
) -> list[SignalVerdict]:
    """Validate one cross-check folder, or every ``<Model>/`` folder below ``path``, or the
    folder of a given ``.fmu`` file."""
    path = Path(path)
    if path.suffix == ".fmu":
        return validate_fmu_folder(path.parent, start_values)
    if any(path.glob("*.fmu")):
        return validate_fmu_folder(path, start_values)
    folders = sorted(p for p in path.iterdir() if p.is_dir() and any(p.glob("*.fmu")))
    if not folders:
        raise ValidationError(f"{path}: no FMU folder with a reference found")
    out: list[SignalVerdict] = []
    for folder in folders:
        out += validate_fmu_folder(folder, start_values)
    return out
