#!/usr/bin/env python
"""The fmpy master's own cost per communication step (``cueing.cosim.CoSimulation``).

Usage::

    python benchmarks/master_overhead.py [--steps 20000] [--repeats 5] [--baseline REV]

The four FMUs of the chain are replaced by *null twins*: C co-simulation FMUs compiled here
(``gcc``, fmpy's FMI 2.0 headers) with the same ``modelDescription.xml`` -- the same
variables, value references, types and so the same connections and calls per step -- whose
``fmi2DoStep`` does nothing and whose get/set calls copy a few values. What a step of the
chain costs with them is what the master itself costs (its Python code, ctypes, the
recording), to within the ~0.1 us of the C calls.

With ``--baseline REV`` the master of git revision ``REV`` (its ``cueing/cosim.py``) runs
on the same twins, the two interleaved (A B A B ...) in this process, so the ratio is
taken within one run on this drifting machine. Each run's steps are timed in blocks of 100
(the master's progress callback, which both revisions call every 100 steps); printed are
the median and p99 over all blocks of the wall and the CPU (process) time per step, and
their ratios. On a loaded machine the CPU time is the steadier figure.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from types import ModuleType

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cueing import cosim  # noqa: E402
from cueing.runner import FMU_NAMES, ensure_fmus  # noqa: E402

NULL_SLAVE_C = r"""
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

#define NV (MAX_VR + 1)
typedef struct { fmi2Real r[NV]; fmi2Integer i[NV]; fmi2Boolean b[NV]; } Null;

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean l, size_t n,
                               const fmi2String x[]) { return fmi2OK; }
fmi2Component fmi2Instantiate(fmi2String n, fmi2Type t, fmi2String g, fmi2String r,
                              const fmi2CallbackFunctions* f, fmi2Boolean v,
                              fmi2Boolean l) { return calloc(1, sizeof(Null)); }
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean a, fmi2Real b, fmi2Real d,
                               fmi2Boolean e, fmi2Real f) { return fmi2OK; }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { return fmi2OK; }
#define GETSET(T, F, A)                                                              \
fmi2Status fmi2Get##F(fmi2Component c, const fmi2ValueReference vr[], size_t n,     \
                      T v[]) {                                                       \
    for (size_t k = 0; k < n; k++) v[k] = ((Null*)c)->A[vr[k] % NV];                \
    return fmi2OK; }                                                                 \
fmi2Status fmi2Set##F(fmi2Component c, const fmi2ValueReference vr[], size_t n,     \
                      const T v[]) {                                                 \
    for (size_t k = 0; k < n; k++) ((Null*)c)->A[vr[k] % NV] = v[k];                \
    return fmi2OK; }
GETSET(fmi2Real, Real, r)
GETSET(fmi2Integer, Integer, i)
GETSET(fmi2Boolean, Boolean, b)
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         fmi2String v[]) { for (size_t k = 0; k < n; k++) v[k] = "";
                                           return fmi2OK; }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String v[]) { return fmi2OK; }
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* s) { return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* s) { return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t* n)
    { return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
    { return fmi2Error; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n,
                                   fmi2FMUstate* s) { return fmi2Error; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference a[],
    size_t na, const fmi2ValueReference b[], size_t nb, const fmi2Real d[], fmi2Real e[])
    { return fmi2Error; }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
    size_t n, const fmi2Integer o[], const fmi2Real v[]) { return fmi2Error; }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
    size_t n, const fmi2Integer o[], fmi2Real v[]) { return fmi2Error; }
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean s)
    { return fmi2OK; }
fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status* v)
    { return fmi2Error; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real* v)
    { return fmi2Error; }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer* v)
    { return fmi2Error; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean* v)
    { return fmi2Error; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String* v)
    { return fmi2Error; }
"""


def null_twin(fmu: Path, out_dir: Path) -> Path:
    """A C FMU with ``fmu``'s modelDescription.xml whose doStep does nothing."""
    import fmpy

    with zipfile.ZipFile(fmu) as z:
        md_xml = z.read("modelDescription.xml")
    root = ET.fromstring(md_xml)
    ident = root.find("CoSimulation").get("modelIdentifier")  # type: ignore[union-attr]
    max_vr = max(int(v.get("valueReference", "0")) for v in root.iter("ScalarVariable"))
    work = out_dir / ident
    work.mkdir(parents=True, exist_ok=True)
    (work / "null.c").write_text(NULL_SLAVE_C)
    so = work / f"{ident}.so"
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(
        ["gcc", "-O2", "-shared", "-fPIC", f"-DMAX_VR={max_vr}", f"-I{headers}",
         "-o", str(so), str(work / "null.c")],
        check=True,
    )  # fmt: skip
    twin = out_dir / f"{ident}.fmu"
    with zipfile.ZipFile(twin, "w") as z:
        z.writestr("modelDescription.xml", md_xml)
        z.write(so, f"binaries/linux64/{ident}.so")
    return twin


def load_master(rev: str) -> ModuleType:
    """``cueing/cosim.py`` of git revision ``rev`` as a module."""
    text = subprocess.run(
        ["git", "-C", str(ROOT), "show", f"{rev}:cueing/cosim.py"],
        check=True, capture_output=True, text=True,
    ).stdout  # fmt: skip
    path = Path(tempfile.mkdtemp()) / "cosim_baseline.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location("cosim_baseline", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def per_step(master: ModuleType, fmus: dict[str, Path], steps: int) -> np.ndarray:
    """Wall and CPU time per step [s] (columns) of each block of 100 steps of one run."""
    stamps: list[tuple[float, float]] = []

    def progress(k: int, n: int) -> None:
        stamps.append((time.perf_counter(), time.process_time()))

    sim = master.CoSimulation(fmus, step_size=1e-3, stop_time=steps * 1e-3)
    sim.run(progress=progress)
    return np.diff(np.array(stamps), axis=0) / 100.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--baseline", metavar="REV", help="git revision of the master to compare")
    args = ap.parse_args()

    real = ensure_fmus(quiet=True)
    tmp = Path(tempfile.mkdtemp(prefix="null-twins-"))
    twins = {n: null_twin(real[n], tmp) for n in FMU_NAMES}
    masters = {"current": cosim}
    if args.baseline:
        masters[f"baseline {args.baseline}"] = load_master(args.baseline)
    blocks: dict[str, list[np.ndarray]] = {k: [] for k in masters}
    for _ in range(args.repeats):
        for label, master in masters.items():
            blocks[label].append(per_step(master, twins, args.steps))
    print(
        f"master cost per 1 ms step, chain of 4 null-twin FMUs ({args.repeats} runs x "
        f"{args.steps} steps, blocks of 100 steps)"
    )
    stats = {}
    for label, b in blocks.items():
        x = np.concatenate(b) * 1e6
        for col, clock in ((0, "wall"), (1, "cpu")):
            med, p99 = float(np.median(x[:, col])), float(np.percentile(x[:, col], 99))
            stats[label, clock] = (med, p99)
            print(f"  {label:<22} {clock:<4} median {med:7.1f} us   p99 {p99:7.1f} us")
    if args.baseline:
        for clock in ("wall", "cpu"):
            cur, base = stats["current", clock], stats[f"baseline {args.baseline}", clock]
            print(
                f"  ratio current / baseline ({clock}): median {cur[0] / base[0]:.3f}, "
                f"p99 {cur[1] / base[1]:.3f}"
            )


if __name__ == "__main__":
    main()
