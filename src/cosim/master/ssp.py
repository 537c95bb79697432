"""SSP 1.0 export of a co-simulation :class:`~cosim.master.System`: ``SystemStructure.ssd``
plus ``resources/*.fmu`` in one zip.

The package is what other masters (libcosim, fmpy's SSP runner, SSP-aware tools) load to run
the same system as this package's master. For an experiment
(:mod:`cosim.experiments.export`, ``cosim export-ssp``):

- one ``ssd:Component`` per FMU instance (road, pwm, plant, observer), ``source`` =
  ``resources/<modelIdentifier>.fmu``, type ``application/x-fmu-sharedlibrary``;
- ``ssd:Connectors`` (``ssc:Real``) for every connected variable (kind input or output) and
  for every recorded output, so that runners which only report connectors (fmpy) report them;
- ``ssd:Connections`` exactly :data:`cosim.experiments.experiment.CONNECTIONS`;
- one inline ``ssd:ParameterBinding`` per component carrying every parameter value that
  :func:`cosim.experiments.experiment.scenario_system` passes (``ssv:Real`` / ``ssv:Integer`` /
  ``ssv:Boolean`` by the FMU variable's type), the observer gain ``L_ij`` included;
- ``ssd:DefaultExperiment`` with startTime and stopTime. SSP 1.0 has no standard attribute for
  the communication step, so it travels in two annotations of the DefaultExperiment: the OSP
  one that libcosim reads (``com.opensimulationplatform``: ``osp:FixedStepAlgorithm
  baseStepSize``) and this package's own (``cosim.experiment``: ``cosim:FixedStep stepSize``).
- on the ``ssd:System``, the annotation OMSimulator's loader needs to make a system of it
  (``org.openmodelica``: ``oms:FixedStepMaster`` "oms-ma", the weakly coupled co-simulation
  master, at the same step; without it OMSimulator's command line stops with
  ``[NewSystem] internal error``). The format is the one OMSimulator writes and its
  maintainers give for imported packages (OpenModelica/OMSimulator issues 1094 and 1318).
"""

from __future__ import annotations

import math
import zipfile
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from fmpy import read_model_description

from cosim import __version__
from cosim.data.output import atomic_write
from cosim.errors import CosimUserError
from cosim.master.fmi_versions import array_elements
from cosim.master.system import Component, System

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "cosim": "urn:cosim:ssp:1",
    "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
}
SSD_NAME = "SystemStructure.ssd"
FMU_TYPE = "application/x-fmu-sharedlibrary"
STEP_ANNOTATION = "cosim.experiment"  # our annotation type: <cosim:FixedStep stepSize=...>
OSP_ANNOTATION = "com.opensimulationplatform"  # libcosim's: <osp:FixedStepAlgorithm ...>
OMS_ANNOTATION = "org.openmodelica"  # OMSimulator's, on the system: <oms:FixedStepMaster ...>
#: OMSimulator's default tolerances, written as it writes them (unused by a fixed-step master
#: of co-simulation FMUs, which only steps them).
OMS_TOLERANCE = "0.0001"
#: SSP 1.0 parameter types of the FMI 2.0 and FMI 3.0 variable types the master sets.
_SSV_TYPES = {"Real": "Real", "Float64": "Real", "Integer": "Integer", "Int32": "Integer",
              "Enumeration": "Integer", "Boolean": "Boolean"}

for _prefix, _uri in NS.items():  # libcosim matches the literal prefixes ssd:, ssc:, ssv:, osp:
    ET.register_namespace(_prefix, _uri)


class SspExportError(CosimUserError):
    """The SSP package cannot be written (bad output path, unreadable FMU, bad parameter)."""


def export_ssp(system: System, out: str | Path, *, name: str, description: str = "",
               worker_threads: int | None = None) -> Path:
    """Write ``system`` as an SSP 1.0 package at ``out``; return the path.

    ``worker_threads`` sets libcosim's ``numWorkerThreads`` (0: step the FMUs inline, on the
    calling thread; None: libcosim's default pool). libcosim reads it only when the package
    is loaded without an explicit step size.
    """
    out = Path(out)
    infos = _fmu_infos(system)
    xml = ssd_xml(system, infos, name=name, description=description,
                  worker_threads=worker_threads)
    files = {info["source"]: Path(c.path) for c, info in
             ((c, infos[c.name]) for c in system.components)}  # instances may share a file
    def package(fh: Any) -> None:
        with zipfile.ZipFile(fh, "w") as zf:
            zf.writestr(SSD_NAME, xml, compress_type=zipfile.ZIP_DEFLATED)
            for resource, path in files.items():
                try:
                    zf.write(path, resource, compress_type=zipfile.ZIP_STORED)
                except OSError as exc:
                    raise SspExportError(f"{path}: cannot read FMU ({exc})") from None

    return atomic_write(out, package, binary=True, what="SSP package")


def ssd_xml(system: System, infos: Mapping[str, dict[str, Any]], *, name: str,
            description: str = "", worker_threads: int | None = None) -> bytes:
    """The ``SystemStructure.ssd`` document of ``system`` (UTF-8 bytes)."""
    root = ET.Element(_q("ssd", "SystemStructureDescription"), {
        "version": "1.0", "name": name, "generationTool": f"cosim {__version__}",
        "generationDateAndTime": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")})
    sys_el = ET.SubElement(root, _q("ssd", "System"), {"name": name})
    if description:
        sys_el.set("description", description)
    elements = ET.SubElement(sys_el, _q("ssd", "Elements"))
    connectors = _connectors(system)
    for comp in system.components:
        _component(elements, comp, infos[comp.name], connectors[comp.name])
    if system.connections:  # the schema wants at least one Connection in Connections
        conns = ET.SubElement(sys_el, _q("ssd", "Connections"))
        for c in system.connections:
            ET.SubElement(conns, _q("ssd", "Connection"), {
                "startElement": c.src, "startConnector": c.src_var,
                "endElement": c.dst, "endConnector": c.dst_var})
    _oms_annotation(sys_el, system)
    _default_experiment(root, system, worker_threads)
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _fmu_infos(system: System) -> dict[str, dict[str, Any]]:
    """{instance: resource name and variable types}; one resource per distinct FMU file."""
    infos: dict[str, dict[str, Any]] = {}
    taken: dict[str, Path] = {}  # resource -> file
    for comp in system.components:
        info = _fmu_info(comp)
        path = Path(comp.path).resolve()
        stem, n = info["source"][: -len(".fmu")], 1
        while taken.setdefault(info["source"], path) != path:  # same identifier, other file
            n += 1
            info["source"] = f"{stem}_{n}.fmu"
        infos[comp.name] = info
    return infos


def _fmu_info(comp: Component) -> dict[str, Any]:
    """Resource name and variable types of a component's FMU."""
    try:
        md = read_model_description(str(comp.path), validate=False)
    except Exception as exc:  # fmpy raises bare Exceptions for bad archives
        raise SspExportError(f"instance {comp.name}: cannot read FMU {comp.path}: {exc}") from None
    if md.coSimulation is None:
        raise SspExportError(f"instance {comp.name}: {comp.path} is not a co-simulation FMU")
    types = {v.name: v.type for v in md.modelVariables}
    # SSP 1.0 values are scalars: an FMI 3.0 array's elements keep their FMI 2.0 names
    try:
        elements = array_elements(md, comp.path)
    except (OSError, ValueError, ET.ParseError, zipfile.BadZipFile) as exc:
        raise SspExportError(f"instance {comp.name}: cannot read FMU {comp.path}: {exc}") from None
    types.update((name, array.type) for name, (array, _) in elements.items())
    return {"source": f"resources/{md.coSimulation.modelIdentifier}.fmu", "types": types}


def _connectors(system: System) -> dict[str, dict[str, str]]:
    """{instance: {variable: kind}}: connected inputs/outputs, then recorded outputs."""
    out: dict[str, dict[str, str]] = {c.name: {} for c in system.components}
    for c in system.connections:
        out[c.src].setdefault(c.src_var, "output")
        out[c.dst][c.dst_var] = "input"
    for rec in system.record:
        inst, _, var = rec.partition(".")
        if inst in out:
            out[inst].setdefault(var, "output")
    return out


def _component(parent: ET.Element, comp: Component, info: dict[str, Any],
               connectors: Mapping[str, str]) -> None:
    el = ET.SubElement(parent, _q("ssd", "Component"), {
        "name": comp.name, "type": FMU_TYPE, "source": info["source"]})
    if connectors:
        cons = ET.SubElement(el, _q("ssd", "Connectors"))
        for var, kind in connectors.items():
            con = ET.SubElement(cons, _q("ssd", "Connector"), {"name": var, "kind": kind})
            ET.SubElement(con, _q("ssc", "Real"))
    if comp.parameters:
        _parameter_binding(el, comp, info["types"])


def _parameter_binding(parent: ET.Element, comp: Component, types: Mapping[str, str]) -> None:
    bindings = ET.SubElement(parent, _q("ssd", "ParameterBindings"))
    binding = ET.SubElement(bindings, _q("ssd", "ParameterBinding"))
    values = ET.SubElement(binding, _q("ssd", "ParameterValues"))
    pset = ET.SubElement(values, _q("ssv", "ParameterSet"), {"version": "1.0", "name": comp.name})
    params = ET.SubElement(pset, _q("ssv", "Parameters"))
    for var, value in comp.parameters.items():
        kind = _SSV_TYPES.get(types.get(var, ""))
        if kind is None:
            raise SspExportError(f"instance {comp.name}: parameter {var!r} is not a Real, "
                                 f"Integer or Boolean variable of {comp.path.name}")
        p = ET.SubElement(params, _q("ssv", "Parameter"), {"name": var})
        ET.SubElement(p, _q("ssv", kind), {"value": _literal(comp.name, var, kind, value)})


def _literal(inst: str, var: str, kind: str, value: float | int | bool) -> str:
    """The exact XML literal: shortest round-trip repr for Real, integers as integers."""
    if kind == "Boolean":
        return "true" if value else "false"
    if kind == "Integer":
        if float(value) != int(value):
            raise SspExportError(f"{inst}.{var} is an Integer parameter, got {value!r}")
        return str(int(value))
    x = float(value)
    if not math.isfinite(x):
        raise SspExportError(f"{inst}.{var}: parameter value {value!r} is not finite")
    return repr(x)


def _oms_annotation(sys_el: ET.Element, system: System) -> None:
    """The system's annotation for OMSimulator: its fixed-step master at the system's step
    (the last child of ssd:System, where the SSP 1.0 schema puts its Annotations)."""
    anns = ET.SubElement(sys_el, _q("ssd", "Annotations"))
    ann = ET.SubElement(anns, _q("ssc", "Annotation"), {"type": OMS_ANNOTATION})
    info = ET.SubElement(ET.SubElement(ann, _q("oms", "Annotations")),
                         _q("oms", "SimulationInformation"))
    ET.SubElement(info, _q("oms", "FixedStepMaster"), {
        "description": "oms-ma", "stepSize": repr(system.step),
        "absoluteTolerance": OMS_TOLERANCE, "relativeTolerance": OMS_TOLERANCE})


def _default_experiment(root: ET.Element, system: System, worker_threads: int | None) -> None:
    de = ET.SubElement(root, _q("ssd", "DefaultExperiment"), {
        "startTime": repr(system.start), "stopTime": repr(system.stop)})
    anns = ET.SubElement(de, _q("ssd", "Annotations"))
    osp = ET.SubElement(anns, _q("ssc", "Annotation"), {"type": OSP_ANNOTATION})
    alg = ET.SubElement(osp, _q("osp", "Algorithm"))
    fixed = {"baseStepSize": repr(system.step)}
    if worker_threads is not None:
        if worker_threads < 0:
            raise SspExportError(f"worker_threads must be >= 0, got {worker_threads}")
        fixed["numWorkerThreads"] = str(int(worker_threads))
    ET.SubElement(alg, _q("osp", "FixedStepAlgorithm"), fixed)
    own = ET.SubElement(anns, _q("ssc", "Annotation"), {"type": STEP_ANNOTATION})
    ET.SubElement(own, _q("cosim", "FixedStep"), {"stepSize": repr(system.step), "unit": "s"})


def read_step(ssp: str | Path) -> float:
    """The communication step stored in an exported package's ``cosim.experiment`` annotation."""
    with zipfile.ZipFile(ssp) as zf:
        root = ET.fromstring(zf.read(SSD_NAME))
    el = root.find(f"ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation[@type="
                   f"'{STEP_ANNOTATION}']/cosim:FixedStep", NS)
    if el is None:
        raise SspExportError(f"{ssp}: no {STEP_ANNOTATION} step annotation in {SSD_NAME}")
    return float(el.get("stepSize", "nan"))


def fmpy_parameter_set(system: System) -> Any:
    """The system's parameter values as an fmpy ``ParameterSet`` for ``simulate_ssp``.

    fmpy's SSP runner ignores SSD parameter bindings; it applies a ParameterSet whose names
    are ``instance.variable`` (after fmi2SetupExperiment, before initialisation).
    """
    from fmpy.ssp.ssd import Parameter, ParameterSet

    params = [Parameter(name=f"{c.name}.{var}", value=value)
              for c in system.components for var, value in c.parameters.items()]
    return ParameterSet(name="cosim", parameters=params)
