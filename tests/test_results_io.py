"""Results files (Parquet default, CSV on request), the output interval, and the real-time
mode of the master (issue 12, items 3-5).

The files must give back exactly what the run recorded (both formats, every dtype and
special value), a failed write must leave no file, the rows at the output interval must
be the every-step run's rows, the metrics must not depend on the interval (they use every
step), and ``realtime`` must not let the chain run ahead of the wall clock.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from cueing.cli import main
from cueing.cosim import CosimError, CoSimulation
from cueing.fileio import ResultsError, read_results, write_results
from cueing.runner import run_scenario
from cueing.scenario import load_scenario


def _table(n: int = 257) -> np.ndarray:
    rng = np.random.default_rng(12)
    r = np.zeros(n, dtype=[("time", "f8"), ("x", "f8"), ("y", "f8"), ("k", "i4"), ("b", "i4")])
    r["time"] = np.arange(n) * 1e-3
    r["x"] = rng.normal(size=n) * 10.0 ** rng.integers(-300, 300, n)
    r["x"][:5] = [np.nan, np.inf, -np.inf, -0.0, 5e-324]
    r["y"] = np.cumsum(rng.normal(size=n))
    r["k"] = rng.integers(-(2**31), 2**31 - 1, n)
    r["b"] = rng.integers(0, 2, n)
    return r


@pytest.mark.parametrize("fmt", ["parquet", "csv"])
def test_results_round_trip_exactly(tmp_path: Path, fmt: str) -> None:
    r = _table()
    path = write_results(tmp_path / f"results.{fmt}", r, {"cueing.scenario": "t"})
    back = read_results(path)
    assert back.dtype.names == r.dtype.names
    for name in r.dtype.names:
        np.testing.assert_array_equal(back[name], r[name], err_msg=name)
        # -0.0 keeps its sign (the shortest round-trip form, and Parquet's raw doubles)
        assert np.array_equal(np.signbit(back[name]), np.signbit(r[name]))
    if fmt == "parquet":
        assert back.dtype["k"] == np.int32 and back.dtype["x"] == np.float64
        import pyarrow.parquet as pq

        assert pq.read_schema(path).metadata[b"cueing.scenario"] == b"t"
    else:  # CSV has no types: float64, as fmpy reads it; fmpy's reader agrees
        from fmpy.util import read_csv

        assert all(back.dtype[n] == np.float64 for n in r.dtype.names)
        fm = read_csv(str(path))
        np.testing.assert_array_equal(fm["y"], r["y"])


def test_read_results_of_a_folder_and_its_errors(tmp_path: Path) -> None:
    with pytest.raises(ResultsError, match=r"no results\.parquet or results\.csv"):
        read_results(tmp_path)
    with pytest.raises(ResultsError, match="not found"):
        read_results(tmp_path / "results.parquet")
    r = _table(10)
    write_results(tmp_path / "results.csv", r)
    np.testing.assert_array_equal(read_results(tmp_path)["y"], r["y"])
    r2 = r.copy()
    r2["y"] += 1.0
    write_results(tmp_path / "results.parquet", r2)  # preferred when both are there
    np.testing.assert_array_equal(read_results(tmp_path)["y"], r2["y"])
    (tmp_path / "broken.parquet").write_bytes(b"PAR1 not really")
    with pytest.raises(ResultsError, match=r"broken\.parquet: cannot read results"):
        read_results(tmp_path / "broken.parquet")
    with pytest.raises(ValueError, match=r"suffix '\.txt'"):
        write_results(tmp_path / "results.txt", r)


@pytest.mark.parametrize("fmt", ["parquet", "csv"])
def test_a_failed_write_leaves_no_file(tmp_path: Path, monkeypatch, fmt: str) -> None:
    """The writer fails after writing part of the file: no results file, no temporary
    file, and an earlier file of that name is left as it was."""
    import pyarrow.parquet as pq

    target = tmp_path / f"results.{fmt}"

    class WriteFailedError(RuntimeError):
        pass

    r = _table(50)
    if fmt == "parquet":

        def fail(table, where, **kw):
            where.write(b"PAR1" + b"\0" * 1000)
            raise WriteFailedError

        monkeypatch.setattr(pq, "write_table", fail)
    else:
        r = r.astype([(n, "O") for n in r.dtype.names])  # object rows: repr of each cell

        class Unprintable:
            def __repr__(self) -> str:
                raise WriteFailedError

        r["y"][30] = Unprintable()
    with pytest.raises(WriteFailedError):
        write_results(target, r)
    assert list(tmp_path.iterdir()) == []
    target.write_text("earlier")
    with pytest.raises(WriteFailedError):
        write_results(target, r)
    assert target.read_text() == "earlier"
    assert sorted(os.listdir(tmp_path)) == [target.name]


def test_master_output_interval_rows_are_the_every_step_rows(fmus) -> None:
    """1070 steps (the Cueing FMU entering its fault mode at ~1.06 s, so that Integer and
    Boolean outputs change) at 4-step intervals: rows k = 0, 4, ..., 1068 and the final
    1070, equal to the every-step run's rows; ``every_step`` keeps the named outputs at
    every step, in the order named (Real, Integer and Boolean mixed), or all of them."""
    params = {"Cueing": {"fault.max_specific_force": 19.6133}}

    def sim() -> CoSimulation:
        return CoSimulation(fmus, params, stop_time=1.07, continue_on_discard=True)

    full = sim().run()
    assert full["fault.code"][-1] == 2 and full["fault.active"][-1] == 1  # they did change
    s1 = sim()
    named = ["fault.active", "platform.pose.surge", "fault.code", "safety.fault", "phase"]
    rows = s1.run(output_interval=0.004, every_step=named)
    k = [*range(0, 1069, 4), 1070]
    assert s1.recorded_steps(0.004).tolist() == k
    assert rows.dtype == full.dtype
    for name in full.dtype.names:
        np.testing.assert_array_equal(rows[name], full[name][k], err_msg=name)
    every = s1.every_step_result
    assert every is not None and every.dtype.names == ("time", *named)
    for name in every.dtype.names:
        np.testing.assert_array_equal(every[name], full[name], err_msg=name)
    s2 = sim()
    s2.run(output_interval=0.05, every_step=list(reversed(s2.output_names())))
    assert s2.every_step_result is not None
    assert s2.every_step_result.dtype.names == ("time", *reversed(s2.output_names()[1:]))
    for name in full.dtype.names:
        np.testing.assert_array_equal(s2.every_step_result[name], full[name], err_msg=name)
    assert s1.timing["n_steps"] == 1070 and not s1.timing["realtime"]
    # the Cueing fault is an fmi2Warning (issue 15), recorded with status 1
    assert [(d.instance, d.status) for d in s1.discards] == [("Cueing", 1)]
    with pytest.raises(CosimError, match=r"output_interval: got 0\.0015 s, expected a whole"):
        CoSimulation(fmus, stop_time=0.05).run(output_interval=0.0015)
    with pytest.raises(CosimError, match=r"every_step: unknown output\(s\) \['nope'\]"):
        CoSimulation(fmus, stop_time=0.05).run(every_step=["nope"])


def _scenario(tmp_path: Path, stop: float) -> Path:
    path = tmp_path / "short.toml"
    path.write_text(f"[scenario]\nname='short'\nstop_time={stop}\n")
    return path


def test_metrics_use_every_step_whatever_the_output_interval(fmu_dir: Path, tmp_path) -> None:
    """The same 1.5 s braking run written as Parquet at 10 ms and as CSV at every step:
    identical metrics (limit checks, RMS, correlation, delay, peaks), and the Parquet rows
    are every 10th row of the CSV, to the bit."""
    scenario = load_scenario(_scenario(tmp_path, 1.5))
    a = run_scenario(scenario, tmp_path / "a", fmu_dir=fmu_dir, progress=False, plot=False)
    b = run_scenario(
        scenario,
        tmp_path / "b",
        fmu_dir=fmu_dir,
        progress=False,
        plot=False,
        output_interval=None,
        results_format="csv",
    )
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["metrics.json", "results.parquet"]
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == ["metrics.json", "results.csv"]
    ma, mb = (json.loads((tmp_path / d / "metrics.json").read_text()) for d in "ab")
    for m in (ma, mb):
        del m["timing"], m["scenario"]["wall_time_s"]
    assert ma["scenario"].pop("output_interval") == pytest.approx(0.01)
    assert mb["scenario"].pop("output_interval") == pytest.approx(1e-3)
    assert (ma["scenario"].pop("results_format"), mb["scenario"].pop("results_format")) == (
        "parquet",
        "csv",
    )
    assert ma == mb
    ra, rb = read_results(tmp_path / "a"), read_results(tmp_path / "b")
    assert rb.size == 1501 and ra.size == 151
    for name in ra.dtype.names:
        np.testing.assert_array_equal(ra[name], rb[name][::10], err_msg=name)
    assert a.result.size == b.result.size == 1501  # in memory: every step, both runs


def test_realtime_does_not_run_ahead_of_the_clock(fmus) -> None:
    """The Vehicle FMU alone steps far faster than 1 ms; paced, 200 steps cannot end
    before 199 ms of wall time (step k starts >= k h after the first). The figures are
    consistent: a miss is a step that ended after its deadline."""
    sim = CoSimulation({"Vehicle": fmus["Vehicle"]}, stop_time=0.2)
    sim.run(realtime=True)
    t = sim.timing
    assert t["realtime"] and t["n_steps"] == 200
    assert sim.wall_time >= 0.199
    st = t["step_time_s"]
    assert 0.0 < st["median"] <= st["p99"] <= st["max"]
    assert 0 <= t["deadline_misses"] <= 200
    assert (t["deadline_misses"] > 0) == (t["lateness_s"]["max"] > 0.0)
    assert t["real_time_factor"] == pytest.approx(0.2 / sim.wall_time)
    assert t["real_time_factor"] <= 0.2 / 0.199  # the last step starts at 199 ms


def test_cli_run_realtime_csv_and_interval(fmu_dir: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "o"
    code = main(
        [
            "run",
            str(_scenario(tmp_path, 0.2)),
            "--out",
            str(out),
            "--fmu-dir",
            str(fmu_dir),
            "--quiet",
            "--realtime",
            "--format",
            "csv",
            "--output-interval",
            "0.0025",  # rounded up to 3 steps
        ]
    )
    text = capsys.readouterr().out
    assert code == 0, text
    assert "deadlines missed" in text and (out / "results.csv").is_file()
    assert not (out / "results.parquet").exists()
    m = json.loads((out / "metrics.json").read_text())
    assert m["scenario"]["output_interval"] == pytest.approx(3e-3)
    assert m["timing"]["realtime"] and m["timing"]["n_steps"] == 200
    assert {"median", "p99", "max"} <= set(m["timing"]["step_time_s"])
    r = read_results(out)
    np.testing.assert_allclose(r["time"], [*np.arange(0, 200, 3) * 1e-3, 0.2], atol=1e-12)
    assert math.isclose(m["scenario"]["stop_time"], 0.2)


def test_cli_run_rejects_a_bad_interval(tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit):
        main(["run", "--output-interval", "-1"])
    assert "--output-interval: got '-1', expected a time >= 0" in capsys.readouterr().err
