"""The six-DOF lap findings of the README (issue 11, item 6): the lap comparison of every
segment of ``cueing.compare.LAP_SEGMENTS`` (the built-in lap's sweeper and chicane, the
first corners of Monza, Catalunya and Suzuka with the 2024 F1 car) through the FMU chain,
into ``OUT/<segment>/``, then the README block written from them::

    python benchmarks/lap_findings.py OUT [--segments sweeper monza ...] [--no-update]

Not a timed benchmark: a segment takes about 2-5 min of CPU (the six-DOF NOC is most of it).
The same segments and assertions are tests/test_compare_lap.py (the sweeper in CI, the
others marked slow).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from cueing.compare import LAP_SEGMENTS, SEGMENT_NOC, run_comparison
from cueing.doctext import main as doctext_main
from cueing.scenario import load_scenario


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--segments", nargs="*", default=list(LAP_SEGMENTS))
    parser.add_argument("--no-update", action="store_true", help="do not rewrite the README")
    args = parser.parse_args()
    for name in args.segments:
        seg = LAP_SEGMENTS[name]
        d = args.out / name
        d.mkdir(parents=True, exist_ok=True)
        path = d / f"{name}.toml"
        path.write_text(seg.scenario_text(f"lap-{name}", SEGMENT_NOC))
        c0, w0 = time.process_time(), time.perf_counter()
        run_comparison(load_scenario(path), d, progress=False, log=print)
        print(
            f"{name}: {time.perf_counter() - w0:.1f} s wall, "
            f"{time.process_time() - c0:.1f} s CPU (this process)",
            flush=True,
        )
    if args.no_update or set(args.segments) != set(LAP_SEGMENTS):
        return 0
    return doctext_main(["--laps", str(args.out)])


if __name__ == "__main__":
    sys.exit(main())
