#!/usr/bin/env python
"""Same-run A/B of the coupled MPC's solve time: another version of
``cueing/algorithms/mpc/coupled.py`` against the working tree's, in one process.

Usage::

    git show REV:cueing/algorithms/mpc/coupled.py > /tmp/coupled_old.py
    python benchmarks/mpc_solve_ab.py /tmp/coupled_old.py [--rounds 2] [--segments monza ...]

The old file is loaded as ``cueing.algorithms.mpc.coupled_old`` (its relative imports
resolve to this tree's package: only the formulation module differs), and both run
:data:`cueing.algorithms.mpc.LAP_TUNING` (this tree's) on the lap segments of
:data:`cueing.compare.LAP_SEGMENTS` without and with the lap preview, interleaved segment by
segment (old first in even rounds, new first in odd ones), so that the machine's speed
drift moves both alike. Prints the process CPU time of the 1 kHz steps that solve (median,
p99 [ms]) for each and the ratios new / old, the mean CPU time of the other steps [us]
and the relaxed retries.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from mpc_solve_time import _lap_segment_motion

import cueing.algorithms.mpc.coupled as new
from cueing.algorithms.mpc import LAP_TUNING, MPCParameters
from cueing.compare import LAP_SEGMENTS


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", type=Path, help="the other coupled.py")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--segments", nargs="+", default=list(LAP_SEGMENTS))
    args = ap.parse_args()
    spec = importlib.util.spec_from_file_location("cueing.algorithms.mpc.coupled_old", args.old)
    if spec is None or spec.loader is None:
        raise SystemExit(f"{args.old}: not a Python file")
    old = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = old
    spec.loader.exec_module(old)
    motions = {s: _lap_segment_motion(s) for s in args.segments}
    cpu = time.process_time
    res: dict[tuple[str, str], dict[str, list[float]]] = {}
    load0 = os.getloadavg()
    for r in range(args.rounds):
        for mode in ("none", "preview"):
            for (f, w, d), ex in motions.values():
                order = [("old", old), ("new", new)]
                for name, mod in order if r % 2 == 0 else order[::-1]:
                    prev = mode == "preview"
                    p = MPCParameters(
                        **LAP_TUNING, **(ex if prev else {}), preview="lap" if prev else "none"
                    )
                    alg = mod.MPCCueing(0.001, p)
                    c = np.empty(f.shape[0])
                    for k in range(f.shape[0]):
                        c0 = cpu()
                        if prev:
                            alg.set_lap_distance(d[k])
                        alg.step(f[k], w[k])
                        c[k] = cpu() - c0
                    out = res.setdefault((name, mode), {"solve": [], "other": [], "relaxed": []})
                    out["solve"] += list(c[:: alg.n_substeps] * 1e3)
                    out["other"] += list(np.delete(c, np.s_[:: alg.n_substeps]) * 1e6)
                    out["relaxed"].append(alg.relaxed_solves)
    print(f"load average {load0[0]:.1f} at the start, {os.getloadavg()[0]:.1f} at the end")
    for mode in ("none", "preview"):
        o, n = res[("old", mode)], res[("new", mode)]
        mo, po = np.median(o["solve"]), np.percentile(o["solve"], 99)
        mn, pn = np.median(n["solve"]), np.percentile(n["solve"], 99)
        print(
            f"{mode:8s} steps with a solve, CPU [ms]: old median {mo:.3f} p99 {po:.3f}, new "
            f"median {mn:.3f} p99 {pn:.3f}; new/old median {mn / mo:.3f}, p99 {pn / po:.3f}; "
            f"other steps mean old {np.mean(o['other']):.1f} us, new {np.mean(n['other']):.1f}"
            f" us; relaxed retries old {sum(o['relaxed'])}, new {sum(n['relaxed'])}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
