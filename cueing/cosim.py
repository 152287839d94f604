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

Every FMI status above ``fmi2Warning`` raises :class:`CosimError`, which names the FMU, the
call and the messages the FMU logged; all instances are freed in ``finally``. One
exception, on request (``continue_on_discard=True``): an ``fmi2Discard`` from ``doStep``
is recorded in :attr:`CoSimulation.discards` (time, FMU, the messages it logged in that
call) and the run goes on. That is only right for FMUs whose Discard means "computed to
the end of the step, but something is wrong" -- ours, which return it on the step that
enters a fault mode (docs/safety.md) -- not for FMUs that stop short of the step end.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["COUPLINGS", "CoSimulation", "Connection", "CosimError", "Discard", "LogMessage"]

#: Coupling semantics of :class:`CoSimulation` (see the module docstring).
COUPLINGS = ("gauss-seidel", "jacobi", "jacobi-zero-start")


class CosimError(RuntimeError):
    """A co-simulation failed: bad connection, bad parameter or an FMI call error."""


@dataclass(frozen=True)
class LogMessage:
    instance: str
    status: int
    category: str
    message: str


@dataclass(frozen=True)
class Discard:
    """An ``fmi2Discard`` of ``doStep`` that the master went on from."""

    time: float  # start of the step [s]
    instance: str
    message: str  # what the FMU logged during the call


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
    # per-step data (value references and source slots), filled by _plan()
    in_real_vr: list[int] = field(default_factory=list)
    in_real_src: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    out_real_vr: list[int] = field(default_factory=list)
    out_real_slot: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    out_int_vr: list[int] = field(default_factory=list)
    out_int_slot: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    out_bool_vr: list[int] = field(default_factory=list)
    out_bool_slot: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, dtype=np.intp))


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
    ) -> None:
        from fmpy import read_model_description

        self.continue_on_discard = bool(continue_on_discard)
        self.discards: list[Discard] = []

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
                    raise CosimError(
                        f"FMU {name}: unknown parameter {pname!r}; "
                        f"parameters: {', '.join(sorted(inst.parameters))}"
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

    def _call(
        self,
        inst: _Instance,
        what: str,
        fn: Callable[..., Any],
        *args: Any,
        discard_time: float | None = None,
    ) -> Any:
        """The one choke point for FMI calls: any status above Warning raises CosimError,
        except an fmi2Discard of a ``doStep`` at ``discard_time`` with
        ``continue_on_discard``: recorded in :attr:`discards` (with what the FMU logged
        during the call), and the run goes on."""
        from fmpy.fmi1 import FMICallException

        n_log = len(self.log)
        try:
            return fn(*args)
        except FMICallException as exc:
            if exc.status == 2 and discard_time is not None and self.continue_on_discard:
                new = [m.message for m in self.log[n_log:] if m.instance == inst.name]
                self.discards.append(Discard(discard_time, inst.name, " | ".join(new)))
                return None
            raise CosimError(
                f"FMU {inst.name}: {what} failed: {exc}{self._messages(inst.name)}"
            ) from exc

    def run(self, progress: Callable[[int, int], None] | None = None) -> NDArray[np.void]:
        """Run the co-simulation and return a structured array (``time`` + all outputs).

        ``progress(k, n)`` is called every 100 steps and at the end.
        """
        self.discards = []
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

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(self._logger())
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(callbacks))
        except Exception:  # pragma: no cover - fmpy without its logger proxy
            pass

        names = self.output_names()
        slot = {n: i for i, n in enumerate(names)}
        n_rec = self.n_steps + 1
        data = np.zeros((n_rec, len(names)))
        row = np.zeros(len(names))

        instantiated: list[_Instance] = []
        unzipdirs: list[str] = []
        try:
            for name in self.order:
                inst = self.instances[name]
                unzipdir = extract(str(inst.path))
                unzipdirs.append(unzipdir)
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
            self._plan(slot)
            # Initialisation: propagate inputs in order, then leave initialisation mode.
            jacobi = self.coupling != "gauss-seidel"
            zero_start = self.coupling == "jacobi-zero-start"
            for name in self.order:
                inst = self.instances[name]
                if not jacobi:
                    self._set_inputs(inst, row)
                self._call(inst, "exitInitializationMode", inst.fmu.exitInitializationMode)
                self._get_outputs(inst, row)
            row[0] = self.start_time
            data[0] = row
            h = self.step_size
            for k in range(self.n_steps):
                t = self.start_time + k * h
                # Jacobi: every FMU's inputs come from the outputs at t_k (or 0.0 at k = 0)
                src = row
                if jacobi:
                    src = np.zeros_like(row) if zero_start and k == 0 else row.copy()
                for name in self.order:
                    inst = self.instances[name]
                    self._set_inputs(inst, src)
                    self._call(inst, f"doStep(t={t:.6g})", inst.fmu.doStep, t, h, discard_time=t)
                    self._get_outputs(inst, row)
                row[0] = self.start_time + (k + 1) * h
                data[k + 1] = row
                if progress is not None and ((k + 1) % 100 == 0 or k + 1 == self.n_steps):
                    progress(k + 1, self.n_steps)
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

        dtype = []
        kinds = {"Real": "f8", "Integer": "i4", "Boolean": "i4"}  # Booleans as 0/1 (CSV-safe)
        for n in names:
            kind = "f8"
            for inst in self.instances.values():
                if n in inst.outputs:
                    kind = kinds.get(inst.outputs[n].type, "f8")
            dtype.append((n, kind))
        result = np.empty(n_rec, dtype=dtype)
        for i, n in enumerate(names):
            result[n] = data[:, i]
        return result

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

    def _plan(self, slot: dict[str, int]) -> None:
        fed = {(c.target, c.variable) for c in self.connections}
        for inst in self.instances.values():
            real_in = [
                (v.valueReference, slot[n])
                for n, v in inst.inputs.items()
                if (inst.name, n) in fed and v.type == "Real"
            ]
            inst.in_real_vr = [vr for vr, _ in real_in]
            inst.in_real_src = np.array([s for _, s in real_in], dtype=np.intp)
            for kind, attr in (("Real", "real"), ("Integer", "int"), ("Boolean", "bool")):
                outs = [
                    (v.valueReference, slot[n]) for n, v in inst.outputs.items() if v.type == kind
                ]
                setattr(inst, f"out_{attr}_vr", [vr for vr, _ in outs])
                setattr(inst, f"out_{attr}_slot", np.array([s for _, s in outs], dtype=np.intp))

    def _set_inputs(self, inst: _Instance, row: NDArray[np.float64]) -> None:
        if inst.in_real_vr:
            inst.fmu.setReal(inst.in_real_vr, row[inst.in_real_src].tolist())

    def _get_outputs(self, inst: _Instance, row: NDArray[np.float64]) -> None:
        if inst.out_real_vr:
            row[inst.out_real_slot] = inst.fmu.getReal(inst.out_real_vr)
        if inst.out_int_vr:
            row[inst.out_int_slot] = inst.fmu.getInteger(inst.out_int_vr)
        if inst.out_bool_vr:
            row[inst.out_bool_slot] = inst.fmu.getBoolean(inst.out_bool_vr)
