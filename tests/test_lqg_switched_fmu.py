"""The switched LQG inside the Cueing FMU: its H-infinity designs come from the file that
build_fmu.py stores with the library (no slycot in the FMU); a design the FMU does not hold
is a parameter error naming the parameter. (The phase input is not part of the FMU yet: the
switched LQG runs in ONSET there, i.e. as the baseline LQG.)"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from cueing.cosim import CosimError, CoSimulation


def test_cueing_fmu_ships_the_designs(fmus: dict[str, Path]) -> None:
    with zipfile.ZipFile(fmus["Cueing"]) as z:
        names = [n for n in z.namelist() if n.endswith("algorithms/bumpless_designs.npz")]
    assert len(names) == 1


def test_switched_lqg_initialises_in_the_fmu_and_equals_baseline_in_onset(fmus) -> None:
    out = {}
    for strategy in ("baseline", "switched"):
        params = {"algorithm": "lqg", "lqg.strategy": strategy}
        r = CoSimulation(fmus, parameters={"Cueing": params}, stop_time=1.5).run()
        out[strategy] = np.asarray(r["demand.acceleration.surge"], dtype=float)
    assert np.ptp(out["baseline"]) > 1.0  # the braking onset is in the window
    np.testing.assert_allclose(out["switched"], out["baseline"], rtol=0, atol=1e-9)


def test_non_default_design_is_a_named_parameter_error(fmus) -> None:
    params = {"algorithm": "lqg", "lqg.strategy": "switched", "lqg.bumpless_lambda": 2.0}
    with pytest.raises(CosimError) as err:
        CoSimulation(fmus, parameters={"Cueing": params}, stop_time=0.01).run()
    assert "parameter lqg.bumpless_lambda" in str(err.value)
