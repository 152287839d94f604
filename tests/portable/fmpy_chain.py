"""Vehicle -> Cueing -> Hexapod -> Platform, each FMU run by ``fmpy.simulate_fmu`` alone
with the previous FMU's outputs as its inputs (names match along the chain); writes every
result to an ``.npz``. Needs only fmpy and numpy (run by the build environment and by an
environment prepared from the FMUs' requirements, tests/test_portable_fmus.py).

Usage: python fmpy_chain.py VEHICLE CUEING HEXAPOD PLATFORM OUT.npz STOP_TIME"""

import sys

import numpy as np
from fmpy import read_model_description, simulate_fmu


def main() -> None:
    *fmus, out, stop = sys.argv[1:]
    results = {}
    previous = None
    for path in fmus:
        md = read_model_description(path)
        names = [v.name for v in md.modelVariables if v.causality == "input"]
        signals = None
        if previous is not None:
            fed = [n for n in names if n in previous.dtype.names]
            dtype = [("time", np.float64)] + [(n, np.float64) for n in fed]
            signals = np.zeros(previous.shape, dtype=dtype)
            for n in ("time", *fed):
                signals[n] = previous[n]
        res = simulate_fmu(path, stop_time=float(stop), step_size=1e-3, output_interval=1e-3,
                           input=signals, fmi_call_logger=None)  # fmt: skip
        results[md.modelName] = res
        previous = res
    np.savez(out, **{f"{m}.{n}": r[n] for m, r in results.items() for n in r.dtype.names})


if __name__ == "__main__":
    main()
