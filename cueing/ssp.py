"""The FMU chain of a scenario as an SSP 1.0 archive (``.ssp``) for other masters.

:func:`write_ssp` packs the four FMUs under ``resources/`` and writes a
``SystemStructure.ssd`` (validated against the SSP 1.0 schema) with

* one ``Component`` per FMU, in our master's order (Vehicle, Cueing, Hexapod, Platform),
  with a typed ``Connector`` for every output, every *connected* input and every bound
  parameter;
* every ``Connection`` of our master's connection list (:attr:`CoSimulation.connections`:
  an input is fed by the same-named output of another FMU), each with ``startElement``,
  ``startConnector``, ``endElement`` and ``endConnector`` (libcosim requires the element
  attributes, it has no system-level connectors);
* the scenario's FMU parameters twice, with identical values:

  - **inline** on each component (``ParameterBinding/ParameterValues/ssv:ParameterSet``,
    names relative to the component). libcosim applies the *first* parameter set of a
    component, so this is the one it uses;
  - **external**, ``resources/<scenario>.ssv``, bound on the system
    (``ParameterBinding source=...``) with hierarchical names (``Vehicle.source``). fmpy's
    SSP runner applies neither binding by itself: ``fmpy.ssp.simulation.simulate_ssp``
    only applies the ``parameter_set`` argument, whose names must be exactly these
    hierarchical ones; :func:`fmpy_parameter_set` builds it from what fmpy's own reader
    parses from the external file;

* a ``DefaultExperiment`` (start and stop time) with the OSP annotation
  ``osp:FixedStepAlgorithm baseStepSize`` that libcosim reads for the communication step.

Parameter values are written with ``repr`` (shortest round-trip decimal), so every reader
that parses doubles correctly rounded gets the bit-identical value.

The archive is reproducible: entries are written in a fixed order with a fixed timestamp.
Files the scenario refers to by path (``telemetry_file``, ``noc.trajectory_file``) are
bound by their absolute path, as in our runner; such an ``.ssp`` only runs where that path
exists.
"""

from __future__ import annotations

import io
import math
import os
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .cosim import CosimError, CoSimulation
from .scenario import Scenario

__all__ = [
    "SSPError",
    "SSPExperiment",
    "fmpy_parameter_set",
    "read_default_experiment",
    "simulate_ssp_fmpy",
    "system_structure",
    "write_ssp",
]

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)

_ZIP_TIME = (1980, 1, 1, 0, 0, 0)
_TYPES = ("Real", "Integer", "Boolean", "String")


class SSPError(ValueError):
    """An ``.ssp`` that cannot be written or run; the message names the item."""


@dataclass(frozen=True)
class SSPExperiment:
    """The ``DefaultExperiment`` of an ``.ssp``."""

    start_time: float
    stop_time: float
    step_size: float


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _sub(parent: ET.Element, prefix: str, tag: str, **attrib: str) -> ET.Element:
    return ET.SubElement(parent, _q(prefix, tag), attrib)


def _xml_value(where: str, vtype: str, value: Any) -> str:
    """A parameter value as the text of an ssv ``value`` attribute, checked against the type."""
    if vtype == "Real":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SSPError(f"{where}: got {value!r}, expected a number (Real)")
        if not math.isfinite(float(value)):
            raise SSPError(f"{where}: got {value!r}, expected a finite number (Real)")
        return repr(float(value))
    if vtype in ("Integer", "Enumeration"):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or int(value) != value:
            raise SSPError(f"{where}: got {value!r}, expected an integer")
        if not -(2**31) <= int(value) < 2**31:
            raise SSPError(f"{where}: got {value!r}, expected a 32-bit integer")
        return str(int(value))
    if vtype == "Boolean":
        if not isinstance(value, bool):
            raise SSPError(f"{where}: got {value!r}, expected true or false (Boolean)")
        return "true" if value else "false"
    if vtype == "String":
        if not isinstance(value, str):
            raise SSPError(f"{where}: got {value!r}, expected a string")
        return value
    raise SSPError(f"{where}: variable type {vtype} is not supported in an .ssp")


def _parameter_set(
    name: str, values: Mapping[str, tuple[str, str]], parent: ET.Element | None = None
) -> ET.Element:
    """``ssv:ParameterSet`` of ``{parameter name: (type, value text)}`` (under ``parent``)."""
    attrib = {"version": "1.0", "name": name}
    tag = _q("ssv", "ParameterSet")
    pset = ET.Element(tag, attrib) if parent is None else ET.SubElement(parent, tag, attrib)
    params = _sub(pset, "ssv", "Parameters")
    for pname, (vtype, text) in values.items():
        p = _sub(params, "ssv", "Parameter", name=pname)
        _sub(p, "ssv", "Integer" if vtype == "Enumeration" else vtype, value=text)
    return pset


def _xml_bytes(root: ET.Element) -> bytes:
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def _stop_time(scenario: Scenario, fmus: Mapping[str, Path]) -> float:
    """The runner's rule: the scenario's stop time, else the telemetry's duration, else the
    Vehicle FMU's DefaultExperiment stop time."""
    if scenario.stop_time is not None:
        return scenario.stop_time
    if scenario.telemetry_file is not None:
        from .vehicle import load_telemetry_csv

        return float(load_telemetry_csv(scenario.telemetry_file).time[-1])
    from fmpy import read_model_description

    de = read_model_description(str(fmus["Vehicle"])).defaultExperiment
    if de is None or de.stopTime is None:
        raise SSPError(f"{scenario.path}: [scenario] stop_time missing and no default")
    return float(de.stopTime)


def system_structure(
    scenario: Scenario,
    fmus: Mapping[str, Path],
    stop_time: float | None = None,
) -> tuple[bytes, bytes, CoSimulation]:
    """``SystemStructure.ssd`` and the external ``.ssv`` (bytes) for ``scenario``.

    The third item is the (not yet run) :class:`CoSimulation` whose connections, order and
    parameter checks the SSD reproduces.
    """
    stop = _stop_time(scenario, fmus) if stop_time is None else float(stop_time)
    parameters = {k: v for k, v in scenario.parameters.items() if v}
    sim = CoSimulation(
        fmus,
        parameters,
        step_size=scenario.step_size,
        stop_time=stop,
        start_time=scenario.start_time,
    )
    ssv_name = scenario.name

    # parameter values (type, text), per component, checked against the modelDescriptions
    bound: dict[str, dict[str, tuple[str, str]]] = {}
    for comp in sim.order:
        inst = sim.instances[comp]
        bound[comp] = {}
        for pname, value in sim.parameters.get(comp, {}).items():
            vtype = inst.parameters[pname].type
            bound[comp][pname] = (vtype, _xml_value(f"{comp}.{pname}", vtype, value))

    root = ET.Element(
        _q("ssd", "SystemStructureDescription"),
        {"version": "1.0", "name": scenario.name, "generationTool": "cueing.ssp"},
    )
    system = _sub(root, "ssd", "System", name=scenario.name)
    if scenario.description:
        system.set("description", scenario.description)
    bindings = _sub(system, "ssd", "ParameterBindings")
    _sub(bindings, "ssd", "ParameterBinding", source=f"resources/{ssv_name}.ssv")

    fed = {(c.target, c.variable) for c in sim.connections}
    elements = _sub(system, "ssd", "Elements")
    for comp in sim.order:
        inst = sim.instances[comp]
        component = _sub(
            elements,
            "ssd",
            "Component",
            name=comp,
            source=f"resources/{comp}.fmu",
            type="application/x-fmu-sharedlibrary",
            implementation="CoSimulation",
        )
        connectors = _sub(component, "ssd", "Connectors")
        declared: list[tuple[str, str, str]] = []
        # Only connected inputs: an SSD connector of kind input must be fed (fmpy's reader
        # pairs every input connector with a connection); unconnected FMU inputs keep
        # their start values in every master.
        declared += [(n, "input", v.type) for n, v in inst.inputs.items() if (comp, n) in fed]
        declared += [(n, "output", v.type) for n, v in inst.outputs.items()]
        declared += [(n, "parameter", t) for n, (t, _) in bound[comp].items()]
        for name, kind, vtype in declared:
            if vtype not in _TYPES:
                raise SSPError(f"{comp}.{name}: variable type {vtype} not supported in an .ssp")
            connector = _sub(connectors, "ssd", "Connector", name=name, kind=kind)
            _sub(connector, "ssc", vtype)
        if bound[comp]:
            pb = _sub(_sub(component, "ssd", "ParameterBindings"), "ssd", "ParameterBinding")
            _parameter_set(ssv_name, bound[comp], _sub(pb, "ssd", "ParameterValues"))

    connections = _sub(system, "ssd", "Connections")
    for c in sim.connections:
        _sub(
            connections,
            "ssd",
            "Connection",
            startElement=c.source,
            startConnector=c.variable,
            endElement=c.target,
            endConnector=c.variable,
        )

    de = _sub(
        root,
        "ssd",
        "DefaultExperiment",
        startTime=repr(sim.start_time),
        stopTime=repr(sim.stop_time),
    )
    annotations = _sub(de, "ssd", "Annotations")
    ann = _sub(annotations, "ssc", "Annotation", type="com.opensimulationplatform")
    _sub(
        _sub(ann, "osp", "Algorithm"),
        "osp",
        "FixedStepAlgorithm",
        baseStepSize=repr(sim.step_size),
    )

    hierarchical = {f"{c}.{p}": tv for c in sim.order for p, tv in bound[c].items()}
    ssv = _parameter_set(ssv_name, hierarchical)
    return _xml_bytes(root), _xml_bytes(ssv), sim


def write_ssp(
    scenario: Scenario,
    fmus: Mapping[str, Path],
    out: str | Path,
    stop_time: float | None = None,
) -> Path:
    """Write the ``.ssp`` of ``scenario`` run on ``fmus`` (instance name -> ``.fmu``).

    ``stop_time`` overrides the scenario's (default: the runner's rule). The file is written
    atomically. Raises :class:`SSPError` (bad value or type) or
    :class:`cueing.cosim.CosimError` (unknown FMU or parameter name).
    """
    ssd, ssv, sim = system_structure(scenario, fmus, stop_time)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.partial-{os.getpid()}")
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:

            def add(name: str, data: bytes, compress: int = zipfile.ZIP_DEFLATED) -> None:
                info = zipfile.ZipInfo(name, date_time=_ZIP_TIME)
                info.compress_type = compress
                info.external_attr = 0o644 << 16
                zf.writestr(info, data)

            add("SystemStructure.ssd", ssd)
            add(f"resources/{scenario.name}.ssv", ssv)
            for comp in sim.order:
                # an FMU is already a zip archive: store it, do not compress it again
                add(f"resources/{comp}.fmu", Path(fmus[comp]).read_bytes(), zipfile.ZIP_STORED)
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return out


def read_default_experiment(ssp: str | Path) -> SSPExperiment:
    """Start, stop and step of an ``.ssp`` written by :func:`write_ssp`.

    fmpy's SSD reader does not parse ``DefaultExperiment``, hence this small reader.
    """
    with zipfile.ZipFile(ssp) as zf:
        root = ET.fromstring(zf.read("SystemStructure.ssd"))
    de = root.find("ssd:DefaultExperiment", NS)
    if de is None:
        raise SSPError(f"{ssp}: SystemStructure.ssd has no DefaultExperiment")
    algo = de.find("ssd:Annotations/ssc:Annotation/osp:Algorithm/osp:FixedStepAlgorithm", NS)
    if algo is None or de.get("stopTime") is None:
        raise SSPError(
            f"{ssp}: DefaultExperiment needs stopTime and an osp:FixedStepAlgorithm baseStepSize"
        )
    return SSPExperiment(
        float(de.get("startTime", "0")),
        float(de.get("stopTime", "")),
        float(algo.get("baseStepSize", "")),
    )


def fmpy_parameter_set(ssp: str | Path) -> Any:
    """The ``parameter_set`` for ``fmpy.ssp.simulation.simulate_ssp``, from the system-level
    parameter bindings as fmpy's own reader (``fmpy.ssp.ssd.read_ssd``) parses them.

    Two limits of fmpy's ``set_value`` (fmpy 0.3) are handled here:

    * it compares a Boolean value with ``0.0``, so the text ``"false"`` would set ``True``:
      Boolean values are passed as ``1.0``/``0.0``;
    * it cannot set String variables at all: a String parameter is left out when it equals
      the FMU's start value (the FMU then has that value anyway) and is an
      :class:`SSPError` otherwise.
    """
    from fmpy import read_model_description
    from fmpy.ssp.ssd import Parameter, ParameterSet, find_components, read_ssd

    ssd = read_ssd(str(ssp))
    starts: dict[str, dict[str, Any]] = {}
    with zipfile.ZipFile(ssp) as zf:
        for comp in find_components(ssd.system):
            md = read_model_description(io.BytesIO(zf.read(comp.source)))
            starts[comp.name] = {v.name: v.start for v in md.modelVariables}
    out = ParameterSet(name="fmpy")
    for binding in ssd.system.parameterBindings:
        for pset in binding.parameterValues:
            for p in pset.parameters:
                comp, _, var = p.name.partition(".")
                if comp not in starts or var not in starts[comp]:
                    raise SSPError(f"{ssp}: parameter {p.name!r} names no FMU variable")
                value = p.value
                if p.type == "Boolean":
                    value = 1.0 if value in ("true", "1") else 0.0
                elif p.type == "String":
                    if value != (starts[comp][var] or ""):
                        raise SSPError(
                            f"{ssp}: parameter {p.name} = {value!r}: fmpy's SSP runner cannot "
                            f"set String variables (FMU start value {starts[comp][var]!r})"
                        )
                    continue
                out.parameters.append(Parameter(name=p.name, type=p.type, value=value))
    return out


def simulate_ssp_fmpy(ssp: str | Path, stop_time: float | None = None) -> Any:
    """Run an ``.ssp`` with fmpy's SSP runner at its DefaultExperiment step.

    fmpy's loop is ``while time < stop_time: ...; time += step_size``; the accumulated time
    can fall short of the stop time by rounding and add one step, so the stop time passed
    is half a step early, which gives exactly ``round((stop - start) / step)`` steps.
    Returns fmpy's structured array (see docs/fmus.md, "The chain as an SSP archive", for
    its time labelling).
    """
    from fmpy.ssp.simulation import simulate_ssp

    exp = read_default_experiment(ssp)
    stop = exp.stop_time if stop_time is None else float(stop_time)
    if not stop > exp.start_time:
        raise CosimError(f"stop_time: got {stop!r}, expected > start_time={exp.start_time!r}")
    n = round((stop - exp.start_time) / exp.step_size)
    return simulate_ssp(
        str(ssp),
        start_time=exp.start_time,
        stop_time=exp.start_time + (n - 0.5) * exp.step_size,
        step_size=exp.step_size,
        parameter_set=fmpy_parameter_set(ssp),
    )
