"""The six-DOF comparison on a lap segment (issue 11, item 5): ``cueing compare`` on a
``source = "lap"`` scenario runs classical (tilt), LQG (six DOF), MPC with and without the
lap preview (six DOF) and the six-DOF NOC through the FMU chain."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from cueing.compare import LAP_CHANNELS, LAP_RUNS, run_comparison
from cueing.scenario import load_scenario

# Slow (the six-DOF NOC of the segment alone took > 10 min on the loaded development
# machine): outside the README's test command, run by `pytest -m slow` (benchmarks/).
pytestmark = pytest.mark.slow

# 0-13 s of the built-in lap: acceleration, a 5.5 g braking at 9 s, turn-in of a 1.7 g
# left-hand corner at about 11.8 s
SEGMENT = """[scenario]
name = "lap-segment"
step_size = 0.001
stop_time = 13.0
[vehicle]
source = "lap"
lap.count = 1
[cueing]
[hexapod]
[platform]
"""


@pytest.fixture(scope="module")
def study(tmp_path_factory, fmu_dir):
    d = tmp_path_factory.mktemp("lapcmp")
    path = d / "seg.toml"
    path.write_text(SEGMENT)
    cmp = run_comparison(load_scenario(path), d / "out", fmu_dir=fmu_dir, progress=False)
    return cmp, d / "out"


def test_lap_table_columns_finite(study) -> None:
    _cmp, out = study
    with open(out / "comparison.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["algorithm"] for r in rows] == list(LAP_RUNS)
    for r in rows:
        for ch in LAP_CHANNELS:
            for k in ("rms_perceived_error", "peak_false_cue"):
                assert math.isfinite(float(r[f"{k}_{ch}"])), (r["algorithm"], k, ch)
        for ch in ("x", "y", "yaw"):  # roll/pitch: the lap car does not roll or pitch
            assert math.isfinite(float(r[f"correlation_{ch}"])), (r["algorithm"], ch)
        assert math.isfinite(float(r["noc_cost"]))
        assert int(r["n_limit_violations"]) == 0, r["algorithm"]
        assert int(r["end_stop_hits"]) == 0, r["algorithm"]
    assert Path(out / "comparison.md").exists()
