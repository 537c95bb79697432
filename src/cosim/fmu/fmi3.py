"""The FMI 3.0 co-simulation descriptions of a declaration: ``modelDescription.xml`` (the same
variables, names, starts, limits and units as the FMI 2.0 one) and
``sources/buildDescription.xml``.
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

from cosim import __version__
from cosim.fmu.declaration import UNITS, ModelDeclaration, Variable
from cosim.fmu.generate import LOG_CATEGORIES, c_sources, number_text, units_of

#: FMI 3.0 value references are unique across types: a Real keeps its FMI 2.0 one, an Integer
#: or a Boolean gets this added (fmu_src/shared/fmi3_layer.c VR3_INTEGER, VR3_BOOLEAN).
FMI3_VR_OFFSET = {"Real": 0, "Integer": 1_000_000_000, "Boolean": 2_000_000_000}
#: The independent variable FMI 3.0 requires (fmi3_layer.c VR3_TIME): read-only time.
FMI3_TIME_VR = 0
FMI3_TIME = "time"
#: The FMI 3.0 type of each declared type.
FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


def fmi3_vr(v: Variable) -> int:
    """The FMI 3.0 value reference of ``v``."""
    return v.vr + FMI3_VR_OFFSET[v.type]


def _check_fmi3(decl: ModelDeclaration) -> None:
    """The declaration's variables fit FMI 3.0's value references and the time variable."""
    for v in decl.variables:
        if v.name == FMI3_TIME or fmi3_vr(v) == FMI3_TIME_VR:
            raise ValueError(f"{decl.name}: {v.name} (vr {v.vr}) collides with the FMI 3.0 "
                             f"independent variable {FMI3_TIME} (vr {FMI3_TIME_VR})")
        if v.type != "Real" and not 0 <= v.vr < FMI3_VR_OFFSET["Integer"]:
            raise ValueError(f"{decl.name}: {v.name}: vr {v.vr} does not fit FMI 3.0's "
                             f"{FMI3_TYPE[v.type]} value references")


def _cosimulation3(decl: ModelDeclaration) -> str:
    """The <CoSimulation> element: no event mode, no early return, no intermediate update."""
    flags = (
        ("needsExecutionTool", "false"), ("canBeInstantiatedOnlyOncePerProcess", "false"),
        ("canGetAndSetFMUState", "true"), ("canSerializeFMUState", "true"),
        ("providesDirectionalDerivatives", "false"), ("providesAdjointDerivatives", "false"),
        ("providesPerElementDependencies", "false"),
        ("canHandleVariableCommunicationStepSize", "true"), ("maxOutputDerivativeOrder", "0"),
        ("providesIntermediateUpdate", "false"), ("mightReturnEarlyFromDoStep", "false"),
        ("canReturnEarlyAfterIntermediateUpdate", "false"), ("hasEventMode", "false"),
        ("providesEvaluateDiscreteStates", "false"),
    )
    attrs = "".join(f' {k}="{v}"' for k, v in flags)
    return f'  <CoSimulation modelIdentifier="{decl.identifier}"{attrs}/>'


def model_description3(decl: ModelDeclaration, guid: str) -> str:
    """The FMI 3.0 co-simulation modelDescription.xml text: the same variables, names,
    starts, limits and units as :func:`model_description`, the GUID as instantiationToken."""
    _check_fmi3(decl)
    out = ['<?xml version="1.0" encoding="UTF-8"?>']
    out.append(
        "<fmiModelDescription"
        ' fmiVersion="3.0"'
        f' modelName="{decl.identifier}"'
        f' instantiationToken="{guid}"'
        f" description={quoteattr(decl.description)}"
        f' version="{__version__}"'
        ' generationTool="cosim.fmu"'
        ' variableNamingConvention="flat">'
    )
    out.append(_cosimulation3(decl))
    out += _header_elements(decl)
    out.append("  <ModelVariables>")
    out.append(f'    <Float64 name="{FMI3_TIME}" valueReference="{FMI3_TIME_VR}"'
               ' description="Simulation time" causality="independent"'
               ' variability="continuous" unit="s"/>')
    out += [_variable3(v) for v in decl.variables]
    out.append("  </ModelVariables>")
    out += _model_structure3(decl)
    out.append("</fmiModelDescription>")
    return "\n".join(out) + "\n"


def _header_elements(decl: ModelDeclaration) -> list[str]:
    """<UnitDefinitions>, <LogCategories> and <DefaultExperiment> (FMI 3.0; s for time)."""
    out = ["  <UnitDefinitions>"]
    for u in sorted({*units_of(decl), "s"}):
        exps = "".join(f' {k}="{e}"' for k, e in sorted(UNITS[u].items()))
        out.append(f'    <Unit name="{u}"><BaseUnit{exps}/></Unit>')
    out.append("  </UnitDefinitions>")
    out.append("  <LogCategories>")
    for name, desc in LOG_CATEGORIES:
        desc3 = desc.replace("fmi2", "fmi3")
        out.append(f'    <Category name="{name}" description={quoteattr(desc3)}/>')
    out.append("  </LogCategories>")
    out.append(
        f'  <DefaultExperiment startTime="0.0" stopTime="{number_text(decl.stop_time)}"'
        f' stepSize="{number_text(decl.step_size)}"/>'
    )
    return out


def _variable3(v: Variable) -> str:
    attrs = [
        f'name="{v.name}"',
        f'valueReference="{fmi3_vr(v)}"',
        f"description={quoteattr(v.description)}",
        f'causality="{v.causality}"',
        f'variability="{v.variability}"',
    ]
    if v.initial is not None:
        attrs.append(f'initial="{v.initial}"')
    if v.unit is not None and v.type == "Real":
        attrs.append(f'unit="{v.unit}"')
    for key, x in (("min", v.min), ("max", v.max), ("start", v.start)):
        if x is not None:
            attrs.append(f'{key}="{_number3(v, x)}"')
    return f"    <{FMI3_TYPE[v.type]} {' '.join(attrs)}/>"


def _number3(v: Variable, x: float | int | bool) -> str:
    """A start or bound of ``v`` in its FMI 3.0 type (an Int32's limits as integers)."""
    if v.type == "Integer" and not isinstance(x, bool) and float(x).is_integer():
        return str(int(x))
    return number_text(x)


def _model_structure3(decl: ModelDeclaration) -> list[str]:
    """<ModelStructure>: the outputs (with their dependencies, by value reference) and the
    initial unknowns (the outputs: their initial values depend on parameters and inputs)."""
    by_name = {v.name: v for v in decl.variables}
    out = ["  <ModelStructure>"]
    for v in decl.of("output"):
        deps = ""
        if v.depends is not None:
            refs = sorted(fmi3_vr(by_name[d]) for d in v.depends)
            deps = f' dependencies="{" ".join(map(str, refs))}"'
        out.append(f'    <Output valueReference="{fmi3_vr(v)}"{deps}/>')
    for v in decl.of("output"):
        out.append(f'    <InitialUnknown valueReference="{fmi3_vr(v)}"/>')
    out.append("  </ModelStructure>")
    return out


def build_description(decl: ModelDeclaration) -> str:
    """sources/buildDescription.xml (FMI 3.0 section 2.5.2): the C files to compile, all in
    sources/ (the include directory), as C99, linked with libm."""
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           '<fmiBuildDescription fmiVersion="3.0">',
           f'  <BuildConfiguration modelIdentifier="{decl.identifier}"'
           ' description="Every platform: C99, the headers beside the sources">',
           '    <SourceFileSet language="C99">']
    out += [f'      <SourceFile name="{f}"/>' for f in c_sources(decl, 3)]
    out += ['      <IncludeDirectory name="."/>',
            "    </SourceFileSet>",
            '    <Library name="m" external="true"'
            ' description="libm, where the C library keeps it apart (Linux)"/>',
            "  </BuildConfiguration>",
            "</fmiBuildDescription>"]
    return "\n".join(out) + "\n"
