"""Cost of reading a saved Cueing state with the restricted unpickler (cueing.state_format)
against the C unpickler (``pickle.loads``), and of the structure check.

Library chains (``SafeCueing``: algorithm + safety layer, default hexapod, 1 ms) after 300
samples of a car input, saved with :func:`cueing.state_format.dump_state`; per chain the
state's size, the number of distinct types in it, the median of ``--repeats`` reads by
:func:`cueing.state_format.load_state` and by ``pickle.loads`` (CPU time of this process,
``time.process_time``: the VM's load changes wall times more than CPU times), their ratio,
and the median time of :func:`cueing.state_format.check_types`. The figures of
docs/fmu-vendor.md ("Saved FMU state is data") are quoted from the JSON this writes::

    python benchmarks/state_restore_cost.py --json benchmarks/results/state_restore_cost.json
"""

from __future__ import annotations

import argparse
import os
import pickle
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from results_json import write_results

from cueing import state_format as sf
from cueing.algorithms import make_algorithm
from cueing.hexapod import default_hexapod
from cueing.safety import SafeCueing, SafetyLayer

DT = 1e-3
CHAINS = {
    "classical": ("classical", {}),
    "lqg": ("lqg", {}),
    "mpc": ("mpc", {}),
    "mpc-six-dof": ("mpc", {"freedoms": "all"}),
}


def _chain(name: str, params: dict[str, Any], n: int) -> SafeCueing:
    alg = make_algorithm(name, DT, params, hexapod=default_hexapod())
    chain = SafeCueing(alg, SafetyLayer(default_hexapod(), DT, initial_pose=alg.initial_pose))
    for k in range(n):
        chain.step(np.array([3.0 * np.sin(0.01 * k), 0.5, 9.81]), np.array([0.0, 0.0, 0.1]))
    return chain


def _types(obj: Any, seen: set[int] | None = None, out: set[type] | None = None) -> set[type]:
    """Distinct types reachable from ``obj`` (attributes, containers)."""
    seen = set() if seen is None else seen
    out = set() if out is None else out
    if id(obj) in seen:
        return out
    seen.add(id(obj))
    out.add(type(obj))
    if isinstance(obj, dict):
        for k, v in obj.items():
            _types(k, seen, out)
            _types(v, seen, out)
    elif isinstance(obj, list | tuple | set | frozenset) or type(obj).__name__ == "deque":
        for v in obj:
            _types(v, seen, out)
    elif hasattr(obj, "__dict__") and not isinstance(obj, type):
        _types(vars(obj), seen, out)
    return out


def _median_cpu(fn: Any, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return float(np.median(times))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=300, help="chain samples before saving")
    ap.add_argument("--repeats", type=int, default=5, help="reads per state (median)")
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    rows: dict[str, dict[str, float | int]] = {}
    for label, (name, params) in CHAINS.items():
        state = {"chain": _chain(name, params, args.samples)}
        blob = sf.dump_state(state)
        restored = sf.load_state(blob)
        schema = sf.schema_of(state)
        ours = _median_cpu(lambda b=blob: sf.load_state(b), args.repeats)
        c = _median_cpu(lambda b=blob: pickle.loads(b), args.repeats)
        check = _median_cpu(
            lambda r=restored, s=state, sc=schema: sf.check_types(r, s, sc), args.repeats
        )
        rows[label] = {
            "size_kB": len(blob) / 1000.0,
            "types": len(_types(state)),
            "restricted_ms": 1e3 * ours,
            "c_pickle_ms": 1e3 * c,
            "ratio": ours / c,
            "check_ms": 1e3 * check,
        }
        print(
            f"{label:12s} {len(blob) / 1000:7.1f} kB {rows[label]['types']:3d} types  "
            f"restricted {1e3 * ours:7.2f} ms  C {1e3 * c:6.3f} ms  ({ours / c:5.0f}x)  "
            f"check {1e3 * check:6.2f} ms"
        )
    ratios = [float(r["ratio"]) for r in rows.values()]
    types = [int(r["types"]) for r in rows.values()]
    out = {
        "samples": args.samples,
        "repeats": args.repeats,
        "ratio_min": min(ratios),
        "ratio_max": max(ratios),
        "types_min": min(types),
        "types_max": max(types),
        "chains": rows,
    }
    if args.json is not None:
        write_results(args.json, out, load_before)
    return 0


if __name__ == "__main__":
    sys.exit(main())
