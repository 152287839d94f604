"""The fmpy co-simulation master: load FMUs, connect them by variable name, step, record.

It knows nothing of any cueing algorithm: it sees FMUs, variables and connections.

Connection semantics (documented because results depend on them): an input is connected
to the unique output of another FMU that has the same name. FMUs are stepped in the
topological order of their connections (Gauss-Seidel): at communication point ``t_k`` the
master sets each FMU's inputs from the outputs already computed for ``t_k`` and then calls
``doStep(t_k, h)``; outputs are read after the step, so a chain vehicle -> cueing -> hexapod
-> platform has no communication delay. Communication points are ``t_k = start + k*h``.

Two other masters' semantics can be selected to compare results with them
(``coupling=``, see ``tests/test_ssp.py``): ``"jacobi"`` is libcosim's fixed-step
algorithm: connected inputs are not set during initialisation (an FMU leaves
initialisation with its inputs' start values), then every FMU steps from the outputs of
``t_k`` and they are transferred after all steps (one step of delay per connection);
``"jacobi-zero-start"`` is fmpy's SSP runner (``fmpy.ssp.simulation.simulate_ssp``): the
same, but every connection starts at 0.0, so connected inputs are 0.0 in the first step.

Per step and FMU the master makes one ``fmi2SetReal`` (connected Real inputs), the
``fmi2DoStep`` and one ``fmi2GetReal`` (and ``fmi2GetInteger``/``fmi2GetBoolean`` for an
FMU with such outputs), calling the C functions with ctypes arguments made once (value
references, buffers): outputs land in the master's row in place, inputs come from it
(``docs/realtime.md`` has the measured cost). :meth:`CoSimulation.run` records the rows at
an output interval, optionally every step of chosen outputs (for metrics), and can pace
the steps to the wall clock (``realtime``).

Every FMI status above ``fmi2Warning`` raises :class:`CosimError`, which names the FMU, the
call and the messages the FMU logged; all instances are freed in ``finally``. One
exception, on request (``continue_on_discard=True``): an ``fmi2Discard`` from ``doStep``
is recorded in :attr:`CoSimulation.discards` (time, FMU, the messages it logged in that
call) and the run goes on. That is only right for FMUs whose Discard means "computed to
the end of the step, but something is wrong", not for FMUs that stop short of the step end.
An ``fmi2Warning`` of ``doStep`` or ``exitInitializationMode`` (our FMUs' status for the
call that enters a fault mode, docs/safety.md) never stops the run; it is recorded in
:attr:`CoSimulation.discards` too, with ``status`` 1.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import re
import time as _time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["COUPLINGS", "CoSimulation", "Connection", "CosimError", "Discard", "LogMessage"]

#: Coupling semantics of :class:`CoSimulation` (see the module docstring).
COUPLINGS = ("gauss-seidel", "jacobi", "jacobi-zero-start")


class CosimError(RuntimeError):
    """A co-simulation failed: bad connection, bad parameter or an FMI call error.

    For a failed FMI call, ``instance`` names the FMU and ``fmu_log`` holds the
    (category, message) pairs it logged during that call (:mod:`cueing.fmu_messages`
    turns a parameter error among them into the scenario file's words)."""

    def __init__(
        self, message: str, instance: str | None = None, fmu_log: tuple[tuple[str, str], ...] = ()
    ) -> None:
        super().__init__(message)
        self.instance = instance
        self.fmu_log = fmu_log


@dataclass(frozen=True)
class LogMessage:
    instance: str
    status: int
    category: str
    message: str


@dataclass(frozen=True)
class Discard:
    """An ``fmi2Discard`` (status 2) or ``fmi2Warning`` (status 1) of ``doStep`` (or a
    Warning of ``exitInitializationMode``) that the master went on from."""

    time: float  # start of the step [s]
    instance: str
    message: str  # what the FMU logged during the call
    status: int = 2


@dataclass(frozen=True)
class Connection:
    source: str  # FMU instance name of the output
    target: str  # FMU instance name of the input
    variable: str


@dataclass
class _Instance:
    name: str
    path: Path
    model_description: Any
    fmu: Any = None
    inputs: dict[str, Any] = field(default_factory=dict)
    outputs: dict[str, Any] = field(default_factory=dict)
    parameters: dict[str, Any] = field(default_factory=dict)


class _StepPlan:
    """One FMU's per-step FMI calls: the C functions called directly with arguments made
    once (ctypes objects: no per-call conversion, none of fmpy's Python wrappers).

    Outputs are read by ``fmi2GetReal``/``fmi2GetInteger``/``fmi2GetBoolean`` straight
    into the master's rows (contiguous blocks of them, :meth:`CoSimulation._layout`);
    connected Real inputs are
    passed straight from the source row when their source columns are adjacent (sorted by
    column; the order of value references in an ``fmi2SetReal`` is free), else gathered
    into a preallocated buffer. The functions are fresh handles of the FMU's library
    without ``argtypes`` (``dll[name]``), so fmpy's own handles are left as they are.
    """

    def __init__(
        self,
        sim: CoSimulation,
        inst: _Instance,
        real_in: list[tuple[int, int]],
        blocks: list[list[tuple[int, int]]],
        rows: tuple[ctypes.Array, ctypes.Array, ctypes.Array],
        time_c: ctypes.c_double,
        step_c: ctypes.c_double,
    ) -> None:
        c_int, c_uint, c_double = ctypes.c_int, ctypes.c_uint, ctypes.c_double
        p_double = ctypes.POINTER(c_double)
        dll = inst.fmu.dll

        def function(name: str) -> Any:
            fn = dll[name]  # a new function object: argtypes None, restype c_int
            fn.restype = c_int
            return fn

        def at(array: ctypes.Array, col: int, kind: Any = c_double) -> Any:
            address = ctypes.addressof(array) + ctypes.sizeof(kind) * col
            return ctypes.cast(address, ctypes.POINTER(kind))

        def vrs(pairs: list[tuple[int, int]]) -> ctypes.Array:
            return (c_uint * len(pairs))(*(vr for _, vr in pairs))

        self.sim = sim
        self.inst = inst
        row_c, irow_c, prev_c = rows
        self._keep = rows  # the pointers below point into these
        component = ctypes.c_void_p(inst.fmu.component)
        self.do_step = function("fmi2DoStep")
        self.step_args = (component, time_c, step_c, c_int(1))
        # inputs
        self.set_real = function("fmi2SetReal")
        n_in = len(real_in)
        cols = np.array([c for c, _ in real_in], dtype=np.intp)
        self.gather: tuple[NDArray[np.float64], NDArray[np.intp], NDArray[np.float64]] | None
        self.gather = None
        if n_in and np.all(np.diff(cols) == 1):
            ptr = at(prev_c, int(cols[0]))
        else:
            buf = (c_double * max(n_in, 1))()
            ptr = ctypes.cast(buf, p_double)
            self.gather = (np.ctypeslib.as_array(prev_c), cols, np.ctypeslib.as_array(buf)[:n_in])
            self._keep_in = buf
        self.set_args = (component, vrs(real_in), ctypes.c_size_t(n_in), ptr) if n_in else None
        # outputs: straight into the rows
        real, ints, bools = blocks
        self.get_real = function("fmi2GetReal")
        self.get_args = (
            (component, vrs(real), ctypes.c_size_t(len(real)), at(row_c, real[0][0]))
            if real
            else None
        )
        self.int_parts: list[tuple[Any, tuple[Any, ...]]] = [
            (
                function(name),
                (
                    component,
                    vrs(pairs),
                    ctypes.c_size_t(len(pairs)),
                    at(irow_c, pairs[0][0], c_int),
                ),
            )
            for pairs, name in ((ints, "fmi2GetInteger"), (bools, "fmi2GetBoolean"))
            if pairs
        ]

    def set_inputs(self) -> None:
        if self.set_args is None:
            return
        if self.gather is not None:
            src, cols, values = self.gather
            np.take(src, cols, out=values)
        status = self.set_real(*self.set_args)
        if status > 1:
            self.sim._raise_status(self.inst, "setReal(inputs)", "fmi2SetReal", status)

    def get_outputs(self) -> None:
        if self.get_args is not None:
            status = self.get_real(*self.get_args)
            if status > 1:
                self.sim._raise_status(self.inst, "getReal(outputs)", "fmi2GetReal", status)
        for fn, args in self.int_parts:
            status = fn(*args)
            if status > 1:
                self.sim._raise_status(self.inst, "get outputs", "fmi2GetInteger/Boolean", status)


def _timing(
    step_times: NDArray[np.float64],
    lateness: NDArray[np.float64] | None,
    step_size: float,
    wall_time: float,
    cpu_time: float,
) -> dict[str, Any]:
    """Wall-clock figures of a run's step loop (:attr:`CoSimulation.timing`): its wall and
    process CPU time, the real-time factors (simulated time over each; > 1: faster than
    real time), the distribution of the steps' wall times, and in real-time mode the
    deadline misses (steps that ended after ``(k + 1) h``) and the lateness of the steps."""
    n = step_times.size
    out: dict[str, Any] = {
        "n_steps": int(n),
        "wall_time_s": float(wall_time),
        "cpu_time_s": float(cpu_time),
        "real_time_factor": float(n * step_size / wall_time) if wall_time > 0 else None,
        "real_time_factor_cpu": float(n * step_size / cpu_time) if cpu_time > 0 else None,
        "step_time_s": _distribution(step_times),
        "realtime": lateness is not None,
    }
    if lateness is not None:
        missed = lateness > 0.0
        out["deadline_misses"] = int(np.count_nonzero(missed))
        out["deadline_miss_fraction"] = float(np.mean(missed)) if n else 0.0
        out["lateness_s"] = _distribution(np.maximum(lateness, 0.0))
    return out


def _distribution(x: NDArray[np.float64]) -> dict[str, float | None]:
    if x.size == 0:
        return {"median": None, "p99": None, "max": None, "mean": None}
    return {
        "median": float(np.median(x)),
        "p99": float(np.percentile(x, 99)),
        "max": float(np.max(x)),
        "mean": float(np.mean(x)),
    }


def _guid(model_description: Path) -> str | None:
    """The ``guid`` attribute of a modelDescription.xml (its root element opens the file)."""
    with model_description.open("rb") as fh:
        m = re.search(rb'\sguid="([^"]*)"', fh.read(8192))
    return m.group(1).decode() if m else None


class CoSimulation:
    """A fixed-step co-simulation of FMI 2.0 co-simulation FMUs connected by name.

    Parameters
    ----------
    fmus
        Instance name -> path of the ``.fmu`` file.
    parameters
        Instance name -> {parameter name: value}; names are checked against the
        modelDescription and a wrong one is reported with the allowed names.
    step_size
        Communication step ``h`` [s].
    stop_time
        End time [s]; the run has ``round((stop - start) / h)`` steps.
    start_time
        Start time [s].
    coupling
        One of :data:`COUPLINGS`; the default ``"gauss-seidel"`` is our master's.
    continue_on_discard
        Go on after an ``fmi2Discard`` of ``doStep`` (recorded in :attr:`discards`) instead
        of raising :class:`CosimError` (module docstring).
    unzip_dirs
        Instance name -> a folder holding that FMU already extracted (:func:`fmpy.extract`
        of the same file), used as it is and kept after the run. Others are extracted per
        :meth:`run` into a temporary folder, removed after it. Reusing one folder per FMU
        (as a sweep's worker does) saves the extraction and loads the FMU's binary once
        per process instead of once per run.
    """

    def __init__(
        self,
        fmus: Mapping[str, Path],
        parameters: Mapping[str, Mapping[str, Any]] | None = None,
        step_size: float = 1e-3,
        stop_time: float = 1.0,
        start_time: float = 0.0,
        coupling: str = "gauss-seidel",
        continue_on_discard: bool = False,
        unzip_dirs: Mapping[str, str | Path] | None = None,
    ) -> None:
        from fmpy import read_model_description

        self.continue_on_discard = bool(continue_on_discard)
        self.unzip_dirs = {k: str(v) for k, v in (unzip_dirs or {}).items()}
        for name, folder in self.unzip_dirs.items():
            if name not in fmus:
                raise CosimError(f"unzip_dirs: {name!r} is not an FMU of {sorted(fmus)}")
            if not (Path(folder) / "modelDescription.xml").is_file():
                raise CosimError(
                    f"unzip_dirs: {name}: {folder} holds no extracted FMU (no modelDescription.xml)"
                )
        self.discards: list[Discard] = []
        #: Set by :meth:`run`: every step's outputs named in ``every_step``, the wall time
        #: of each step [s], the step loop's wall and CPU time [s] and their figures.
        self.every_step_result: NDArray[np.void] | None = None
        self.step_wall_times: NDArray[np.float64] = np.zeros(0)
        self.wall_time = 0.0
        self.cpu_time = 0.0
        self.timing: dict[str, Any] = {}

        if coupling not in COUPLINGS:
            raise CosimError(f"coupling: got {coupling!r}, expected one of {list(COUPLINGS)}")
        self.coupling = coupling
        if not (math.isfinite(step_size) and step_size > 0):
            raise CosimError(f"step_size: got {step_size!r}, expected a finite value > 0 s")
        if not (math.isfinite(stop_time) and stop_time > start_time):
            raise CosimError(f"stop_time: got {stop_time!r}, expected > start_time={start_time!r}")
        self.step_size = float(step_size)
        self.start_time = float(start_time)
        self.n_steps = round((stop_time - start_time) / step_size)
        self.stop_time = self.start_time + self.n_steps * self.step_size
        self.log: list[LogMessage] = []
        self.instances: dict[str, _Instance] = {}
        for name, path in fmus.items():
            path = Path(path)
            if not path.is_file():
                raise CosimError(f"FMU {name}: file {path} not found")
            md = read_model_description(str(path))
            if md.coSimulation is None:
                raise CosimError(f"FMU {name}: {path} has no co-simulation interface")
            unzipped = self.unzip_dirs.get(name)
            if unzipped is not None:
                guid = _guid(Path(unzipped) / "modelDescription.xml")
                if guid != md.guid:
                    raise CosimError(
                        f"unzip_dirs: {name}: {unzipped} holds another FMU than {path} "
                        f"(guid {guid} != {md.guid})"
                    )
            inst = _Instance(name, path, md)
            for v in md.modelVariables:
                if v.causality == "input":
                    inst.inputs[v.name] = v
                elif v.causality == "output":
                    inst.outputs[v.name] = v
                elif v.causality == "parameter":
                    inst.parameters[v.name] = v
            self.instances[name] = inst
        self.parameters = {k: dict(v) for k, v in (parameters or {}).items()}
        for name, values in self.parameters.items():
            if name not in self.instances:
                raise CosimError(
                    f"parameters given for unknown FMU {name!r}; FMUs: {sorted(self.instances)}"
                )
            inst = self.instances[name]
            for pname in values:
                if pname not in inst.parameters:
                    from .fmu_messages import closest

                    near = closest(pname, inst.parameters)
                    hint = f"did you mean {' or '.join(map(repr, near))}" if near else "none close"
                    raise CosimError(
                        f"FMU {name}: unknown parameter {pname!r}; {hint} "
                        f"({len(inst.parameters)} parameters in its modelDescription)"
                    )
        self.connections = self._connect()
        self.order = self._topological_order()

    # ------------------------------------------------------------------ structure
    def _connect(self) -> list[Connection]:
        producers: dict[str, str] = {}
        for inst in self.instances.values():
            for out in inst.outputs:
                if out in producers:
                    raise CosimError(
                        f"output {out!r} is produced by both {producers[out]} and {inst.name}"
                    )
                producers[out] = inst.name
        connections = []
        for inst in self.instances.values():
            for name, var in inst.inputs.items():
                src = producers.get(name)
                if src is None or src == inst.name:
                    continue
                if var.type != self.instances[src].outputs[name].type:
                    raise CosimError(f"connection {src}.{name} -> {inst.name}: type mismatch")
                connections.append(Connection(src, inst.name, name))
        return connections

    def unconnected_inputs(self) -> dict[str, list[str]]:
        """Inputs that no output feeds (they keep their start values)."""
        fed = {(c.target, c.variable) for c in self.connections}
        return {
            i.name: [n for n in i.inputs if (i.name, n) not in fed] for i in self.instances.values()
        }

    def _topological_order(self) -> list[str]:
        deps = {n: {c.source for c in self.connections if c.target == n} for n in self.instances}
        order: list[str] = []
        while deps:
            ready = sorted(n for n, d in deps.items() if not d - set(order))
            if not ready:
                raise CosimError(f"algebraic loop between FMUs {sorted(deps)}: not supported")
            for n in ready:
                order.append(n)
                del deps[n]
        return order

    def output_names(self) -> list[str]:
        """Names of all recorded variables, in recording order (``time`` first)."""
        names = ["time"]
        for n in self.order:
            names += list(self.instances[n].outputs)
        return names

    # ------------------------------------------------------------------ running
    def _logger(self) -> Callable[..., None]:
        def log(env: Any, instance: bytes, status: int, category: bytes, message: bytes) -> None:
            self.log.append(
                LogMessage(
                    instance.decode(errors="replace") if instance else "",
                    int(status),
                    category.decode(errors="replace") if category else "",
                    message.decode(errors="replace") if message else "",
                )
            )

        return log

    def _messages(self, instance: str) -> str:
        msgs = [m.message for m in self.log if m.instance == instance and m.status >= 2]
        return ("; FMU log: " + " | ".join(msgs)) if msgs else ""

    def _call(self, inst: _Instance, what: str, fn: Callable[..., Any], *args: Any) -> Any:
        """The choke point for the set-up and tear-down FMI calls (through fmpy): any
        status above Warning raises CosimError naming the FMU, the call and what it logged.
        The per-step calls check their status in :class:`_StepPlan` and
        :meth:`_step_status` (the one place of the Discard handling)."""
        from fmpy.fmi1 import FMICallException

        n_log = len(self.log)
        try:
            return fn(*args)
        except FMICallException as exc:
            raise self._error(inst, what, exc, n_log) from exc

    def _error(self, inst: _Instance, what: str, exc: Exception, n_log: int) -> CosimError:
        """The CosimError of a failed call of ``inst`` (``n_log``: :attr:`log`'s length
        before the call)."""
        logged = tuple((m.category, m.message) for m in self.log[n_log:] if m.instance == inst.name)
        return CosimError(
            f"FMU {inst.name}: {what} failed: {exc}{self._messages(inst.name)}",
            instance=inst.name,
            fmu_log=logged,
        )

    def run(
        self,
        progress: Callable[[int, int], None] | None = None,
        output_interval: float | None = None,
        every_step: Sequence[str] | None = None,
        realtime: bool = False,
    ) -> NDArray[np.void]:
        """Run the co-simulation and return a structured array (``time`` + all outputs).

        ``output_interval`` [s]: rows only at the communication points ``t_k`` whose ``k``
        is a multiple of ``output_interval / step_size`` (which must be a whole number),
        and at the stop time; ``None`` (default): every communication point.
        ``every_step``: output names recorded at every communication point as well, into
        :attr:`every_step_result` (``time`` first; ``None``: nothing extra); that is how a
        caller computes its metrics from every sample while keeping the returned record
        short. ``realtime``: pace the steps to the wall clock (step ``k`` starts no earlier
        than ``k * step_size`` after the first; a late step is not skipped, the next ones
        follow at once until the chain is back on the clock) and count the steps that end
        after their deadline; see :attr:`timing`.
        ``progress(k, n)`` is called every 100 steps and at the end.

        Per step and FMU the master makes one ``fmi2SetReal`` (connected Real inputs),
        ``fmi2DoStep`` and one ``fmi2GetReal`` (and ``fmi2GetInteger``/``fmi2GetBoolean``
        for an FMU with such outputs) through preallocated ctypes buffers with value
        references resolved once: an FMU's outputs are read straight into the record row,
        and its inputs are passed straight from it when their sources are adjacent there.
        :attr:`step_wall_times` holds every step's wall time [s] (all FMUs and the master).
        """
        self.discards = []
        self.every_step_result = None
        from fmpy import extract
        from fmpy.fmi2 import (
            FMU2Slave,
            calloc,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
            free,
        )

        self._stride(output_interval)  # checked before any FMU is loaded
        names = self.output_names()
        kept: list[str] | None = None
        if every_step is not None:
            unknown = [n for n in every_step if n not in names]
            if unknown:
                raise CosimError(f"every_step: unknown output(s) {unknown}")
            kept = ["time", *dict.fromkeys(n for n in every_step if n != "time")]

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(self._logger())
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(callbacks))
        except Exception:  # pragma: no cover - fmpy without its logger proxy
            pass

        # The master's rows (:meth:`_layout`): time and the Real outputs of the FMUs in
        # stepping order, and their Integer/Boolean outputs, read by fmi2Get* in place.
        layout, ilayout = self._layout()
        row_c = (ctypes.c_double * len(layout))()
        irow_c = (ctypes.c_int * max(len(ilayout), 1))()
        row = np.ctypeslib.as_array(row_c)
        irow = np.ctypeslib.as_array(irow_c)[: len(ilayout)]
        jacobi = self.coupling != "gauss-seidel"
        zero_start = self.coupling == "jacobi-zero-start"
        prev_c = (ctypes.c_double * len(layout))() if jacobi else row_c
        prev = np.ctypeslib.as_array(prev_c)
        n_steps = self.n_steps
        rec_k = self.recorded_steps(output_interval).tolist()
        data = np.zeros((len(rec_k), len(layout)))
        idata = np.zeros((len(rec_k), len(ilayout)), dtype=np.int32)
        full = ifull = None
        if kept is not None:
            # every output: the rows as they are; else the named columns, in kept order
            whole = set(kept) == {*layout, *ilayout}
            cols = layout if whole else [n for n in kept if n in layout]
            icols = ilayout if whole else [n for n in kept if n in ilayout]
            keep = [layout.index(n) for n in cols]
            ikeep = [ilayout.index(n) for n in icols]
            full = np.zeros((n_steps + 1, len(layout) if whole else len(keep)))
            ifull = np.zeros((n_steps + 1, irow.size if whole else len(ikeep)), dtype=np.int32)
            keep_r = slice(None) if whole else np.array(keep, dtype=np.intp)
            keep_i = slice(None) if whole else np.array(ikeep, dtype=np.intp)
        step_times = np.zeros(n_steps)
        lateness = np.zeros(n_steps) if realtime else None

        instantiated: list[_Instance] = []
        unzipdirs: list[str] = []
        try:
            for name in self.order:
                inst = self.instances[name]
                unzipdir = self.unzip_dirs.get(name)
                if unzipdir is None:
                    unzipdir = extract(str(inst.path))
                    unzipdirs.append(unzipdir)  # ours: removed after the run
                md = inst.model_description
                inst.fmu = FMU2Slave(
                    guid=md.guid,
                    unzipDirectory=unzipdir,
                    modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=name,
                )
                self._call(inst, "instantiate", inst.fmu.instantiate, False, callbacks, True)
                instantiated.append(inst)
                self._set_parameters(inst)
                self._call(inst, "setupExperiment", inst.fmu.setupExperiment, None, self.start_time)
                self._call(inst, "enterInitializationMode", inst.fmu.enterInitializationMode)
            time_c = ctypes.c_double(self.start_time)
            step_c = ctypes.c_double(self.step_size)
            plans = [
                self._plan(
                    self.instances[n], layout, ilayout, (row_c, irow_c, prev_c), time_c, step_c
                )
                for n in self.order
            ]
            # Initialisation: propagate inputs in order, then leave initialisation mode.
            for p in plans:
                if not jacobi:
                    p.set_inputs()
                n_log = len(self.log)
                status = self._call(
                    p.inst,
                    "exitInitializationMode",
                    p.inst.fmu.fmi2ExitInitializationMode,  # returns the status (Warning)
                    p.inst.fmu.component,
                )
                if status == 1:  # fmi2Warning: recorded, the run goes on
                    new = [m.message for m in self.log[n_log:] if m.instance == p.inst.name]
                    self.discards.append(Discard(self.start_time, p.inst.name, " | ".join(new), 1))
                p.get_outputs()
            row[0] = self.start_time
            data[0] = row
            idata[0] = irow
            if full is not None and ifull is not None:
                full[0] = row[keep_r]
                ifull[0] = irow[keep_i]
            h = self.step_size
            t0 = self.start_time
            j = 1
            next_rec = rec_k[1] if len(rec_k) > 1 else -1
            clock = _time.perf_counter
            sleep = _time.sleep
            cpu0 = _time.process_time()
            wall0 = clock()
            begin = wall0
            for k in range(n_steps):
                t = t0 + k * h
                if realtime:
                    release = wall0 + k * h
                    wait = release - clock()
                    if wait > 0.0:
                        sleep(wait)
                    begin = clock()
                if jacobi:
                    if zero_start and k == 0:
                        prev[:] = 0.0
                    else:
                        prev[:] = row
                n_log = len(self.log)
                time_c.value = t
                for p in plans:
                    p.set_inputs()
                    status = p.do_step(*p.step_args)
                    if status:
                        self._step_status(p.inst, status, t, n_log)
                    p.get_outputs()
                row[0] = t0 + (k + 1) * h
                if full is not None and ifull is not None:
                    full[k + 1] = row[keep_r]
                    ifull[k + 1] = irow[keep_i]
                if k + 1 == next_rec:
                    data[j] = row
                    idata[j] = irow
                    j += 1
                    next_rec = rec_k[j] if j < len(rec_k) else -1
                end = clock()
                step_times[k] = end - begin
                if lateness is not None:
                    lateness[k] = end - (wall0 + (k + 1) * h)
                begin = end
                if progress is not None and ((k + 1) % 100 == 0 or k + 1 == n_steps):
                    progress(k + 1, n_steps)
            self.wall_time = clock() - wall0
            self.cpu_time = _time.process_time() - cpu0
            for inst in instantiated:
                self._call(inst, "terminate", inst.fmu.terminate)
        finally:
            for inst in instantiated:
                # fmi2FreeInstance only, no dlclose: unloading a pythonfmu binary runs its
                # library destructor (which tears down its interpreter state) while this
                # interpreter lives on, and corrupts the heap (seen as "corrupted
                # double-linked list" at exit). The library stays loaded until exit.
                with contextlib.suppress(Exception):
                    inst.fmu.fmi2FreeInstance(inst.fmu.component)
            import shutil

            for d in unzipdirs:
                shutil.rmtree(d, ignore_errors=True)

        self.step_wall_times = step_times
        self.timing = _timing(step_times, lateness, self.step_size, self.wall_time, self.cpu_time)
        if full is not None and ifull is not None and kept is not None:
            self.every_step_result = self._structured(kept, cols, full, icols, ifull)
        return self._structured(names, layout, data, ilayout, idata)

    def recorded_steps(self, output_interval: float | None = None) -> NDArray[np.intp]:
        """Step indices ``k`` of the rows :meth:`run` returns for ``output_interval``."""
        stride = self._stride(output_interval)
        k = list(range(0, self.n_steps + 1, stride))
        if k[-1] != self.n_steps:
            k.append(self.n_steps)
        return np.array(k, dtype=np.intp)

    def _stride(self, output_interval: float | None) -> int:
        """Steps per recorded row for ``output_interval`` (checked)."""
        if output_interval is None:
            return 1
        ratio = float(output_interval) / self.step_size
        stride = round(ratio) if math.isfinite(ratio) else 0
        if stride < 1 or not math.isclose(stride, ratio, rel_tol=1e-9, abs_tol=1e-9):
            raise CosimError(
                f"output_interval: got {output_interval!r} s, expected a whole multiple "
                f"(>= 1) of the step size {self.step_size!r} s"
            )
        return stride

    def _structured(
        self,
        names: list[str],
        cols: list[str],
        data: NDArray[np.float64],
        icols: list[str],
        idata: NDArray[np.int32],
    ) -> NDArray[np.void]:
        """``names`` (in this order) from the Real block ``data`` (columns ``cols``) and
        the Integer/Boolean block ``idata`` (``icols``) as a structured array."""
        kinds = {"Real": "f8", "Integer": "i4", "Boolean": "i4"}  # Booleans as 0/1 (CSV-safe)
        kind_of = {
            n: kinds.get(v.type, "f8")
            for inst in self.instances.values()
            for n, v in inst.outputs.items()
        }
        where: dict[str, tuple[NDArray[Any], int]] = {n: (data, i) for i, n in enumerate(cols)}
        where.update({n: (idata, i) for i, n in enumerate(icols)})
        result = np.empty(data.shape[0], dtype=[(n, kind_of.get(n, "f8")) for n in names])
        for n in names:
            block, i = where[n]
            result[n] = block[:, i]
        return result

    def _step_status(self, inst: _Instance, status: int, t: float, n_log: int) -> None:
        """A non-OK status of the ``doStep`` at ``t`` (the per-step path calls the C
        function itself; ``n_log``: length of :attr:`log` before the step): a Warning, and
        a Discard with ``continue_on_discard``, are recorded in :attr:`discards` (with what
        the FMU logged in the step) and the run goes on; anything else raises
        :class:`CosimError`."""
        if status == 1 or (status == 2 and self.continue_on_discard):
            new = [m.message for m in self.log[n_log:] if m.instance == inst.name]
            self.discards.append(Discard(t, inst.name, " | ".join(new), status))
            return
        self._raise_status(inst, f"doStep(t={t:.6g})", "fmi2DoStep", status, n_log)

    def _raise_status(
        self, inst: _Instance, what: str, function: str, status: int, n_log: int = -1
    ) -> None:
        """Raise the CosimError of ``function`` returning ``status`` (``n_log``: the
        length of :attr:`log` before the call; -1: its last message only)."""
        from fmpy.fmi1 import FMICallException

        exc = FMICallException(function=function, status=status)
        raise self._error(inst, what, exc, n_log if n_log >= 0 else max(len(self.log) - 1, 0))

    def _set_parameters(self, inst: _Instance) -> None:
        for pname, value in self.parameters.get(inst.name, {}).items():
            var = inst.parameters[pname]
            vr = [var.valueReference]
            try:
                if var.type == "Real":
                    self._call(inst, f"setReal({pname})", inst.fmu.setReal, vr, [float(value)])
                elif var.type in ("Integer", "Enumeration"):
                    if isinstance(value, bool) or int(value) != value:
                        raise ValueError(value)
                    self._call(inst, f"setInteger({pname})", inst.fmu.setInteger, vr, [int(value)])
                elif var.type == "Boolean":
                    if not isinstance(value, bool):
                        raise ValueError(value)
                    self._call(inst, f"setBoolean({pname})", inst.fmu.setBoolean, vr, [value])
                elif var.type == "String":
                    if not isinstance(value, str):
                        raise ValueError(value)
                    self._call(inst, f"setString({pname})", inst.fmu.setString, vr, [value])
            except (TypeError, ValueError) as exc:
                raise CosimError(
                    f"FMU {inst.name}: parameter {pname}: got {value!r}, expected a {var.type}"
                ) from exc

    def _layout(self) -> tuple[list[str], list[str]]:
        """Column names of the master's two rows: ``time`` and the Real outputs, and the
        Integer and Boolean outputs; per FMU in stepping order, each FMU's outputs of one
        kind a contiguous block."""
        layout, ilayout = ["time"], []
        for n in self.order:
            outs = self.instances[n].outputs
            layout += [name for name, v in outs.items() if v.type == "Real"]
            for kind in ("Integer", "Boolean"):
                ilayout += [name for name, v in outs.items() if v.type == kind]
        return layout, ilayout

    def _plan(
        self,
        inst: _Instance,
        layout: list[str],
        ilayout: list[str],
        rows: tuple[ctypes.Array, ctypes.Array, ctypes.Array],
        time_c: ctypes.c_double,
        step_c: ctypes.c_double,
    ) -> _StepPlan:
        """The per-step calls of ``inst``: value references resolved once, buffers
        preallocated, outputs read into the rows ``rows[:2]`` in place; connected Real
        inputs taken from ``rows[2]`` (Jacobi) or ``rows[0]`` (Gauss-Seidel: the same)."""
        fed = {(c.target, c.variable) for c in self.connections}
        col = {n: i for i, n in enumerate(layout)}
        icol = {n: i for i, n in enumerate(ilayout)}
        real_in = sorted(
            (col[n], v.valueReference)
            for n, v in inst.inputs.items()
            if (inst.name, n) in fed and v.type == "Real"
        )
        blocks = [
            [(col[n], v.valueReference) for n, v in inst.outputs.items() if v.type == "Real"],
            [(icol[n], v.valueReference) for n, v in inst.outputs.items() if v.type == "Integer"],
            [(icol[n], v.valueReference) for n, v in inst.outputs.items() if v.type == "Boolean"],
        ]
        return _StepPlan(self, inst, real_in, blocks, rows, time_c, step_c)
