"""The FMI 3.0 co-simulation descriptions of a declaration: ``modelDescription.xml`` (the
variables of the FMI 2.0 one, with its starts, limits and units, each declared array as one
variable), ``sources/variables3.h`` (the FMI 3.0 variables over the FMI 2.0 table, for
fmi3_layer.c) and ``sources/buildDescription.xml``.
"""

from __future__ import annotations

from dataclasses import dataclass

from cosim import __version__
from cosim.fmu.declaration import UNITS, ModelDeclaration, Variable
from cosim.fmu.generate import (
    C_TYPE,
    LOG_CATEGORIES,
    c_sources,
    common_attributes,
    number_text,
    quoteattr,
    units_of,
)

#: FMI 3.0 value references are unique across types: a Real keeps its FMI 2.0 one, an Integer
#: or a Boolean gets this added (fmu_src/shared/fmi3_layer.c VR3_INTEGER, VR3_BOOLEAN).
FMI3_VR_OFFSET = {"Real": 0, "Integer": 1_000_000_000, "Boolean": 2_000_000_000}
#: The independent variable FMI 3.0 requires (fmi3_layer.c VR3_TIME): read-only time.
FMI3_TIME_VR = 0
FMI3_TIME = "time"
#: The FMI 3.0 type of each declared type.
FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


#: The annotation of an array variable that names its elements (the FMI 2.0 scalars),
#: row-major, separated by spaces: how a master addressing the FMI 2.0 names finds them.
ELEMENTS_ANNOTATION = "org.cosim.elements"


def fmi3_vr(v: Variable) -> int:
    """The FMI 3.0 value reference of ``v`` (of an array's first element: the array's)."""
    return v.vr + FMI3_VR_OFFSET[v.type]


@dataclass(frozen=True)
class Variable3:
    """One variable of the FMI 3.0 model description: a declared scalar (shape ``()``) or a
    declared array of scalars (``elements``, row-major)."""

    name: str
    description: str
    shape: tuple[int, ...]
    elements: tuple[Variable, ...]

    @property
    def first(self) -> Variable:
        return self.elements[0]

    @property
    def vr(self) -> int:
        return fmi3_vr(self.first)


def fmi3_variables(decl: ModelDeclaration) -> list[Variable3]:
    """The FMI 3.0 variables, in declaration order (an array where its first element is)."""
    by_name = {v.name: v for v in decl.variables}
    first = {a.elements[0]: a for a in decl.arrays}
    inside = {n for a in decl.arrays for n in a.elements}
    out = []
    for v in decl.variables:
        if v.name in first:
            a = first[v.name]
            out.append(Variable3(a.name, a.description, a.shape,
                                 tuple(by_name[n] for n in a.elements)))
        elif v.name not in inside:
            out.append(Variable3(v.name, v.description, (), (v,)))
    return out


def _check_fmi3(decl: ModelDeclaration) -> None:
    """The declaration's variables fit FMI 3.0's value references and the time variable."""
    if any(a.name == FMI3_TIME for a in decl.arrays):
        raise ValueError(f"{decl.name}: array {FMI3_TIME} collides with the FMI 3.0 "
                         "independent variable")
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
    variables = fmi3_variables(decl)
    out += [_variable3(v) for v in variables]
    out.append("  </ModelVariables>")
    out += _model_structure3(decl, variables)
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


def _variable3(v3: Variable3) -> str:
    """A <Float64>, <Int32> or <Boolean> element; an array's with the unit, min and max its
    elements share (none where they differ: each element keeps its own, fmi3_layer.c checks
    them), the starts of all, the element names (:data:`ELEMENTS_ANNOTATION`) and its
    <Dimension>s."""
    v, elems = v3.first, v3.elements
    attrs = common_attributes(v, v3.name, v3.vr, v3.description)

    def shared(key: str) -> float | int | bool | str | None:
        values = {getattr(e, key) for e in elems}
        return values.pop() if len(values) == 1 else None

    unit = shared("unit")
    if unit is not None and v.type == "Real":
        attrs.append(f'unit="{unit}"')
    for key in ("min", "max"):
        x = shared(key)
        if x is not None:
            attrs.append(f'{key}="{_number3(v, x)}"')  # type: ignore[arg-type]
    if v.start is not None:
        attrs.append(f'start="{" ".join(_number3(e, e.start) for e in elems)}"')  # type: ignore[arg-type]
    head = f"    <{FMI3_TYPE[v.type]} {' '.join(attrs)}"
    if not v3.shape:
        return head + "/>"
    names = " ".join(e.name for e in elems)
    inner = [f'      <Annotations><Annotation type="{ELEMENTS_ANNOTATION}">{names}'
             "</Annotation></Annotations>"]
    inner += [f'      <Dimension start="{n}"/>' for n in v3.shape]
    return "\n".join([head + ">", *inner, f"    </{FMI3_TYPE[v.type]}>"])


def _number3(v: Variable, x: float | int | bool) -> str:
    """A start or bound of ``v`` in its FMI 3.0 type (an Int32's limits as integers)."""
    if v.type == "Integer" and not isinstance(x, bool) and float(x).is_integer():
        return str(int(x))
    return number_text(x)


def _model_structure3(decl: ModelDeclaration, variables: list[Variable3]) -> list[str]:
    """<ModelStructure>: the outputs (with their dependencies, by value reference: an array's
    once) and the initial unknowns (the outputs: their initial values depend on parameters
    and inputs)."""
    vr3 = {e.name: v3.vr for v3 in variables for e in v3.elements}
    outputs = [v3 for v3 in variables if v3.first.causality == "output"]
    out = ["  <ModelStructure>"]
    for v3 in outputs:
        deps = ""
        depends = [d for e in v3.elements for d in (e.depends or ())]
        if any(e.depends is not None for e in v3.elements):
            refs = sorted({vr3[d] for d in depends})
            deps = f' dependencies="{" ".join(map(str, refs))}"'
        out.append(f'    <Output valueReference="{v3.vr}"{deps}/>')
    for v3 in outputs:
        out.append(f'    <InitialUnknown valueReference="{v3.vr}"/>')
    out.append("  </ModelStructure>")
    return out


def variables3_h(decl: ModelDeclaration) -> str:
    """sources/variables3.h, included by fmi3_layer.c only: the FMI 3.0 variables that are
    arrays, over the FMI 2.0 table of variables.c. ``var3_kind(type, vr, &array)`` tells
    whether the FMI 2.0 value reference vr of that type is an array's (its first element's:
    1, *array set), another element of an array (-1: not an FMI 3.0 value reference) or a
    scalar's (0)."""
    arrays = [v3 for v3 in fmi3_variables(decl) if v3.shape]
    pool: list[str] = []
    rows = []
    for v3 in arrays:
        rows.append(f'        {{"{v3.name}", {len(v3.elements)}u, VR2S + {len(pool)}}},')
        pool += [f"{e.vr}u" for e in v3.elements]
    lines = [f"/* GENERATED by cosim.fmu from {decl.name}/variables.toml -- do not edit. */",
             "#ifndef COSIM_VARIABLES3_H", "#define COSIM_VARIABLES3_H", "",
             "/* An FMI 3.0 array: its name, its number of elements and their FMI 2.0 value",
             " * references, row-major. */",
             "typedef struct {", "    const char *name;", "    unsigned int size;",
             "    const unsigned int *vr2;", "} Var3;", "",
             "static int var3_kind(int type, unsigned int vr, const Var3 **array)", "{",
             "    (void)vr;"]
    if arrays:
        lines.append("    static const unsigned int VR2S[] = {")
        lines += ["        " + ", ".join(pool[i:i + 12]) + ","
                  for i in range(0, len(pool), 12)]
        lines += ["    };", f"    static const Var3 ARRAYS[{len(arrays)}] = {{", *rows,
                  "    };"]
    lines.append("    switch (type) {")
    for t in ("Real", "Integer", "Boolean"):
        mine = [(k, v3) for k, v3 in enumerate(arrays) if v3.first.type == t]
        if not mine:
            continue
        lines += [f"    case {C_TYPE[t]}:", "        switch (vr) {"]
        for k, v3 in mine:
            lines.append(f"        case {v3.first.vr}u: *array = &ARRAYS[{k}]; return 1;"
                         f" /* {v3.name} */")
        others = [f"case {e.vr}u:" for _, v3 in mine for e in v3.elements[1:]]
        for i in range(0, len(others), 8):
            lines.append("        " + " ".join(others[i:i + 8]))
        lines += ["            return -1;", "        default: return 0;", "        }"]
    lines += ["    default: (void)array; return 0;", "    }", "}", "", "#endif", ""]
    return "\n".join(lines)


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
