"""Sweeps on Dask (cueing.sweep): a 2 x 2 x 2 sweep of short lap segments on a LocalCluster
(one row per case with its overrides and metrics, CSV = Parquet, the summary figure), a
failed case recorded beside the others, resuming, and the sweep file's errors."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from cueing.io import track_data_dir
from cueing.sweep import SweepError, case_id, load_sweep, run_case, run_sweep

ROOT = Path(__file__).resolve().parent.parent
DATA = track_data_dir()
ELLIPSE = Path(__file__).resolve().parent / "data" / "Ellipse_centreline.csv"


@pytest.fixture(scope="module")
def cluster():
    """One LocalCluster for the module: two worker processes, one thread each."""
    from dask.distributed import LocalCluster

    c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    yield c
    c.close()


def _write(tmp: Path, body: str) -> Path:
    (tmp / "base.toml").write_text(
        '[scenario]\nname = "seg"\nstop_time = 0.3\n[vehicle]\nsource = "lap"\n'
        'lap.car = "f1_2024"\n[cueing]\nalgorithm = "classical"\n'
    )
    p = tmp / "sweep.toml"
    p.write_text('[sweep]\nname = "t"\nscenario = "base.toml"\n' + body)
    return p


def test_2x2x2_sweep_on_a_local_cluster_and_resume(tmp_path, cluster, fmu_dir) -> None:
    """8 cases (surge gain x surge high-pass frequency x circuit: the shared Monza racing
    line, or the synthetic ellipse when the shared folder is absent, and the built-in track
    file... as two track files), 0.3 s each. Every row has its overrides and metrics; the
    surge gain changes the surge error (the metric is the run's, not a constant); CSV and
    Parquet agree; a rerun runs nothing; a removed row and a row marked failed are rerun."""
    first = f"{DATA}/Monza_raceline.csv" if DATA is not None else str(ELLIPSE)
    p = _write(
        tmp_path,
        'mode = "product"\n[parameters]\n'
        '"cueing.classical.surge_gain" = [0.1, 0.3]\n'
        '"cueing.classical.surge_omega_n" = [3.0, 5.0]\n'
        f'"vehicle.lap.track_file" = ["{first}", "{ELLIPSE}"]\n',
    )
    sweep = load_sweep(p)
    assert len(sweep.cases) == 8
    out = tmp_path / "out"
    res = run_sweep(sweep, out, scheduler=cluster.scheduler_address, fmu_dir=fmu_dir,
                    progress=False)  # fmt: skip
    assert res.n_run == 8 and res.n_failed == 0, [r["error"] for r in res.rows]
    wall = sorted(r["wall_time"] for r in res.rows)
    cpu = sorted(r["cpu_time"] for r in res.rows)
    print(f"2x2x2 sweep wall time {res.wall_time:.1f} s; per case wall {wall[0]:.2f}-"
          f"{wall[-1]:.2f} s (median {np.median(wall):.2f}), CPU {cpu[0]:.2f}-{cpu[-1]:.2f} s "
          f"(median {np.median(cpu):.2f})")  # fmt: skip
    assert all(0.0 < c <= w + 1.0 for c, w in zip(cpu, wall, strict=True))
    assert (out / "report.html").is_file() and res.files["report"] == out / "report.html"
    assert not list(out.glob(".fmus*"))  # the FMUs extracted once for the sweep: removed
    import pyarrow.parquet as pq

    table = pq.read_table(out / "sweep.parquet").to_pydict()
    with (out / "sweep.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 8 and len(table["case"]) == 8
    metric = "perceived_specific_force.x.rms_error"
    np.testing.assert_allclose([float(r[metric]) for r in rows], table[metric], rtol=1e-15)
    assert [r["case"] for r in rows] == [sweep.case_id(c) for c in sweep.cases]
    by = {(r["cueing.classical.surge_gain"], r["cueing.classical.surge_omega_n"],
           Path(r["vehicle.lap.track_file"]).name): float(r[metric]) for r in rows}  # fmt: skip
    assert by[("0.1", "3.0", ELLIPSE.name)] != by[("0.3", "3.0", ELLIPSE.name)]
    assert (out / "sweep.png").is_file()
    assert all(r["status"] == "ok" and r["error"] == "" for r in rows)

    assert case_id(sweep.cases[0]) != sweep.case_id(sweep.cases[0])  # the base is hashed
    again = run_sweep(sweep, out, scheduler=cluster.scheduler_address, fmu_dir=fmu_dir,
                      progress=False)  # fmt: skip
    assert again.n_run == 0 and again.n_skipped == 8

    # lose one row, mark another failed: exactly those two run again
    rows[1]["status"] = "failed"
    with (out / "sweep.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows([r for i, r in enumerate(rows) if i != 5])
    third = run_sweep(sweep, out, scheduler=cluster.scheduler_address, fmu_dir=fmu_dir,
                      progress=False)  # fmt: skip
    assert third.n_run == 2 and third.n_skipped == 6 and third.n_failed == 0
    assert [r["case"] for r in third.rows] == [sweep.case_id(c) for c in sweep.cases]


def test_a_failed_case_is_recorded_and_the_others_kept(tmp_path, cluster, fmu_dir) -> None:
    p = _write(
        tmp_path,
        'mode = "list"\n[[case]]\n"cueing.classical.surge_gain" = 0.2\n'
        '[[case]]\n"cueing.classical.surge_gain" = -1.0\n'
        f'[[case]]\n"vehicle.lap.track_file" = "{tmp_path / "missing.csv"}"\n',
    )
    res = run_sweep(load_sweep(p), tmp_path / "out", scheduler=cluster.scheduler_address,
                    fmu_dir=fmu_dir, progress=False)  # fmt: skip
    status = [r["status"] for r in res.rows]
    assert status == ["ok", "failed", "failed"]
    assert "surge_gain" in res.rows[1]["error"]
    assert "lap.track_file" in res.rows[2]["error"] and "not found" in res.rows[2]["error"]
    assert res.rows[0]["perceived_specific_force.x.rms_error"] > 0.0


def test_unzip_dirs_are_checked(tmp_path, fmus) -> None:
    """CoSimulation's reused extraction folders: a folder without an FMU, or with another
    FMU than the file, is refused before anything runs."""
    from fmpy import extract

    from cueing.cosim import CosimError, CoSimulation

    with pytest.raises(CosimError, match="holds no extracted FMU"):
        CoSimulation(fmus, unzip_dirs={"Vehicle": tmp_path})
    other = extract(str(fmus["Hexapod"]), unzipdir=str(tmp_path / "hexapod"))
    with pytest.raises(CosimError, match="holds another FMU"):
        CoSimulation(fmus, unzip_dirs={"Vehicle": other})
    with pytest.raises(CosimError, match="not an FMU of"):
        CoSimulation(fmus, unzip_dirs={"Car": other})


def test_run_case_never_raises(tmp_path) -> None:
    row = run_case(str(tmp_path / "none.toml"), {"cueing.algorithm": "x"}, str(tmp_path), "")
    assert row["status"] == "failed" and "scenario file not found" in row["error"]


@pytest.mark.parametrize(
    ("body", "match"),
    [
        ('mode = "grid"\n', r"\[sweep\] mode: got 'grid'"),
        ('[parameters]\n"cueing.algorithm" = "classical"\n', "expected a non-empty list"),
        ('[parameters]\n"algorithm" = ["classical"]\n', "expected 'table.key'"),
        ('mode = "list"\n', r"\[\[case\]\]: missing"),
        ('[parameters]\n"cueing.algorithm" = ["a", "a"]\n', "same overrides"),
        ('figure = {parameter = "x.y"}\n[parameters]\n"cueing.algorithm" = ["a"]\n',
         "not a swept key"),
    ],
)  # fmt: skip
def test_sweep_file_errors_name_the_key(tmp_path, body, match) -> None:
    p = _write(tmp_path, body)
    with pytest.raises(SweepError, match=match):
        load_sweep(p)


def test_shipped_sweep_file_loads() -> None:
    if DATA is None:
        pytest.skip("shared/data/tracks not found")
    sweep = load_sweep(ROOT / "scenarios" / "sweep.toml")
    assert len(sweep.cases) == 8
    assert all(Path(c["vehicle.lap.track_file"]).is_file() for c in sweep.cases)
