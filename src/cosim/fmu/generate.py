"""Generate modelDescription.xml, the C variable header/table and the HTML documentation.

Everything here is derived from one :class:`~cosim.fmu.declaration.ModelDeclaration`.
"""

from __future__ import annotations

import html
import math
from xml.sax.saxutils import quoteattr

from cosim import __version__
from cosim.fmu.declaration import UNITS, ModelDeclaration, Variable

#: Log categories, in the order of the LOG_* enum of fmu_src/shared/fmi2_layer.c.
LOG_CATEGORIES: tuple[tuple[str, str], ...] = (
    ("logEvents", "Initialization, parameter checks and other events"),
    ("logStatusWarning", "Messages with status fmi2Warning (e.g. a saturated input)"),
    ("logStatusDiscard", "Messages with status fmi2Discard"),
    ("logStatusError", "Messages with status fmi2Error (always reported)"),
    ("logStatusFatal", "Messages with status fmi2Fatal (always reported)"),
    ("logCalls", "Every call of an FMI function"),
)

def c_sources(decl: ModelDeclaration) -> list[str]:
    """Names of the C files of the FMU's sources/ folder that are compiled (<SourceFiles>)."""
    return ["fmi2_layer.c", "model.c", "variables.c"]


PAPER = (
    "H&#8734; Observer for Damper Force in a Semi-Active Suspension "
    "(INOVE 1:5 scale quarter-of-vehicle with an ER damper)"
)


def _num(x: float | int | bool) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int):
        return str(x)
    return repr(float(x))


def _units(decl: ModelDeclaration) -> list[str]:
    return sorted({v.unit for v in decl.variables if v.unit is not None})


def model_description(decl: ModelDeclaration, guid: str) -> str:
    """The FMI 2.0 co-simulation modelDescription.xml text."""
    out = ['<?xml version="1.0" encoding="UTF-8"?>']
    out.append(
        "<fmiModelDescription"
        ' fmiVersion="2.0"'
        f' modelName="{decl.identifier}"'
        f' guid="{guid}"'
        f" description={quoteattr(decl.description)}"
        f' version="{__version__}"'
        ' generationTool="cosim.fmu"'
        ' variableNamingConvention="flat"'
        ' numberOfEventIndicators="0">'
    )
    out.append(
        "  <CoSimulation"
        f' modelIdentifier="{decl.identifier}"'
        ' needsExecutionTool="false"'
        ' canHandleVariableCommunicationStepSize="true"'
        ' canInterpolateInputs="false"'
        ' maxOutputDerivativeOrder="0"'
        ' canRunAsynchronuously="false"'
        ' canBeInstantiatedOnlyOncePerProcess="false"'
        ' canNotUseMemoryManagementFunctions="false"'
        ' canGetAndSetFMUstate="true"'
        ' canSerializeFMUstate="true"'
        ' providesDirectionalDerivative="false">'
    )
    out.append("    <SourceFiles>")
    for f in c_sources(decl):
        out.append(f'      <File name="{f}"/>')
    out.append("    </SourceFiles>")
    out.append("  </CoSimulation>")
    out.append("  <UnitDefinitions>")
    for u in _units(decl):
        exps = "".join(f' {k}="{e}"' for k, e in sorted(UNITS[u].items()))
        out.append(f'    <Unit name="{u}"><BaseUnit{exps}/></Unit>')
    out.append("  </UnitDefinitions>")
    out.append("  <LogCategories>")
    for name, desc in LOG_CATEGORIES:
        out.append(f'    <Category name="{name}" description={quoteattr(desc)}/>')
    out.append("  </LogCategories>")
    out.append(
        f'  <DefaultExperiment startTime="0.0" stopTime="{_num(decl.stop_time)}"'
        f' stepSize="{_num(decl.step_size)}"/>'
    )
    out.append("  <ModelVariables>")
    index: dict[str, int] = {}
    for k, v in enumerate(decl.variables, start=1):
        index[v.name] = k
        out.append(f"    <!-- index {k} -->")
        out.append(_scalar(v))
    out.append("  </ModelVariables>")
    out.append("  <ModelStructure>")
    outputs = decl.of("output")
    out.append("    <Outputs>")
    for v in outputs:
        out.append(f"      {_unknown(v, index)}")
    out.append("    </Outputs>")
    out.append("    <InitialUnknowns>")
    for v in outputs:  # initial values depend on parameters and inputs: no dependency list
        out.append(f'      <Unknown index="{index[v.name]}"/>')
    out.append("    </InitialUnknowns>")
    out.append("  </ModelStructure>")
    out.append("</fmiModelDescription>")
    return "\n".join(out) + "\n"


def _scalar(v: Variable) -> str:
    attrs = [
        f'name="{v.name}"',
        f'valueReference="{v.vr}"',
        f"description={quoteattr(v.description)}",
        f'causality="{v.causality}"',
        f'variability="{v.variability}"',
    ]
    if v.initial is not None:
        attrs.append(f'initial="{v.initial}"')
    typ = [] if v.unit is None else [f'unit="{v.unit}"']
    if v.min is not None:
        typ.append(f'min="{_num(v.min)}"')
    if v.max is not None:
        typ.append(f'max="{_num(v.max)}"')
    if v.start is not None:
        typ.append(f'start="{_num(v.start)}"')
    inner = f"<{v.type}{''.join(' ' + a for a in typ)}/>"
    return f"    <ScalarVariable {' '.join(attrs)}>{inner}</ScalarVariable>"


def _unknown(v: Variable, index: dict[str, int]) -> str:
    if v.depends is None:
        return f'<Unknown index="{index[v.name]}"/>'
    deps = " ".join(str(index[d]) for d in sorted(v.depends, key=lambda n: index[n]))
    return f'<Unknown index="{index[v.name]}" dependencies="{deps}"/>'


_C_TYPE = {"Real": "VT_REAL", "Integer": "VT_INTEGER", "Boolean": "VT_BOOLEAN"}
_C_CAUS = {"parameter": "CA_PARAMETER", "input": "CA_INPUT", "output": "CA_OUTPUT",
           "local": "CA_LOCAL"}
_C_VAR = {"fixed": "VA_FIXED", "tunable": "VA_TUNABLE", "discrete": "VA_DISCRETE",
          "continuous": "VA_CONTINUOUS"}
_PREFIX = {"Real": "R_", "Integer": "I_", "Boolean": "B_"}


def _indices(decl: ModelDeclaration) -> dict[str, int]:
    count = {t: 0 for t in _PREFIX}
    idx: dict[str, int] = {}
    for v in decl.variables:
        idx[v.name] = count[v.type]
        count[v.type] += 1
    return idx


def variables_h(decl: ModelDeclaration, guid: str) -> str:
    """The generated C header: identifier, GUID, counts, value references and array indices."""
    idx = _indices(decl)
    n = {t: sum(1 for v in decl.variables if v.type == t) for t in _PREFIX}
    lines = [
        f"/* GENERATED by cosim.fmu from {decl.name}/variables.toml -- do not edit. */",
        "#ifndef COSIM_VARIABLES_H",
        "#define COSIM_VARIABLES_H",
        "",
        f'#define MODEL_IDENTIFIER "{decl.identifier}"',
        f'#define MODEL_GUID "{guid}"',
        f"#define N_VARS {len(decl.variables)}",
        f"#define N_REAL {n['Real']}",
        f"#define N_INTEGER {n['Integer']}",
        f"#define N_BOOLEAN {n['Boolean']}",
        f"#define N_WORK_REAL {decl.n_work_real}",
        f"#define N_WORK_INTEGER {decl.n_work_integer}",
        "",
        "/* value references */",
    ]
    for v in decl.variables:
        lines.append(f"#define VR_{v.name} {v.vr}u")
    lines.append("")
    lines.append("/* indices into ModelData.r / .i / .b */")
    for v in decl.variables:
        lines.append(f"#define {_PREFIX[v.type]}{v.name} {idx[v.name]}")
    lines += ["", "#endif", ""]
    return "\n".join(lines)


def _c_double(x: float | int | bool | None) -> str:
    if x is None:
        return "0.0"
    if isinstance(x, bool):
        return "1.0" if x else "0.0"
    x = float(x)
    if math.isinf(x):
        return "HUGE_VAL" if x > 0 else "-HUGE_VAL"
    return repr(x)


def _c_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def variables_c(decl: ModelDeclaration) -> str:
    """The generated C variable table and value-reference lookup (one switch per type)."""
    idx = _indices(decl)
    rows = []
    for v in decl.variables:
        lo = -math.inf if v.min is None else v.min
        hi = math.inf if v.max is None else v.max
        rows.append(
            f"        {{{_c_string(v.name)}, {v.vr}u, {_C_TYPE[v.type]}, {idx[v.name]}, "
            f"{_C_CAUS[v.causality]}, {_C_VAR[v.variability]}, {int(v.start is not None)}, "
            f"{_c_double(v.start)}, {int(v.saturate)}, {_c_double(lo)}, {_c_double(hi)}}},"
        )
    out = [
        f"/* GENERATED by cosim.fmu from {decl.name}/variables.toml -- do not edit. */",
        "#include <math.h>",
        "#include <stddef.h>",
        '#include "model.h"',
        "",
        "const VarInfo *model_variable(int k)",
        "{",
        "    static const VarInfo vars[N_VARS] = {",
        *rows,
        "    };",
        "    if (k < 0 || k >= N_VARS) return NULL;",
        "    return &vars[k];",
        "}",
        "",
        "int model_lookup(int type, unsigned int vr)",
        "{",
        "    switch (type) {",
    ]
    for t in ("Real", "Integer", "Boolean"):
        out.append(f"    case {_C_TYPE[t]}:")
        out.append("        switch (vr) {")
        for k, v in enumerate(decl.variables):
            if v.type == t:
                out.append(f"        case {v.vr}u: return {k}; /* {v.name} */")
        out.append("        default: return -1;")
        out.append("        }")
    out += ["    default: return -1;", "    }", "}", ""]
    return "\n".join(out)


#: The project's reading of the paper, which the declarations cite as "decision N".
DECISIONS_HTML = """<h2>Decisions on the paper</h2>
<ol>
<li>State vector x = [z_def, dz_s, t_def, dz_us, F_ER] with dz_us the absolute unsprung velocity,
t_def = z_us - z_r the tire deflection and the road input w1 = dz_r (road velocity), so that
dB = [0 0 -1 0 0]^T: the only reading under which the paper's matrix A makes sense.</li>
<li>F_NL = f_c tanh(a_vel dz_def + a_disp z_def): Table 1 gives a1 = 21 as the velocity
coefficient and a2 = 13 1/m as the displacement coefficient; eq (3) prints them swapped.</li>
<li>The observer omits the term dB w1 of eq (8): the road is unknown. F_NL is evaluated at the
estimate.</li>
<li>U is a PWM duty cycle in [0, 1] (Table 1's 10 % is 0.10).</li>
<li>Sensor noise y = C x + dC w2, dC = [0.1, 0.005] m/s2, w2 unit-variance white noise at the
sample rate, independent per sensor, seeded.</li>
<li>Minimising gamma in LMI (19) alone drives L to infinity; the design adds the disk
|lambda| &lt; radius to the half plane Re lambda &lt; -alpha and verifies every design.</li>
<li>Disturbance channels: the paper's lumped scalar w, or road and sensor noise separately
(the default).</li>
<li>Performance output: the damper-force error (the default) or the paper's whole error
vector (I_n).</li>
</ol>"""


def documentation_html(decl: ModelDeclaration) -> str:
    """documentation/index.html: the model, its variables (from the declaration), the paper."""
    rows = []
    for v in decl.variables:
        start = "" if v.start is None else _num(v.start)
        rng = ""
        if v.min is not None or v.max is not None:
            lo = "" if v.min is None else _num(v.min)
            hi = "" if v.max is None else _num(v.max)
            rng = f"[{lo}, {hi}]"
        rows.append(
            "<tr>"
            + "".join(
                f"<td>{html.escape(str(c))}</td>"
                for c in (v.name, v.vr, v.type, v.causality, v.variability, v.unit or "",
                          start, rng, v.description)
            )
            + "</tr>"
        )
    return f"""<!DOCTYPE html>
<html lang="en">
<head><meta charset="utf-8"><title>{decl.identifier}</title>
<style>body{{font-family:sans-serif;max-width:60em;margin:2em auto}}
table{{border-collapse:collapse}}td,th{{border:1px solid #999;padding:2px 6px;font-size:90%}}
</style></head>
<body>
<h1>{decl.identifier}</h1>
<p>{html.escape(decl.description)}</p>
{decl.documentation}
<h2>Interface</h2>
<p>FMI 2.0 co-simulation, variable communication step size (every step integrates exactly
over the given communicationStepSize), get/set and serialize FMU state (a pointer-free,
versioned, checksummed byte image, re-validated when it is set or deserialized), many instances
per process. Non-finite inputs or parameters and unknown value references return fmi2Error with a
log message naming the variable. An input outside its range (the range column below, its
plausibility limits) returns fmi2Error, unless it is saturated (then one warning). Invalid
parameters, a parameter outside its range included, are reported by fmi2ExitInitializationMode
(or the first fmi2GetReal of Initialization Mode). Every value fmi2GetReal returns is finite.
Log categories:
{", ".join(n for n, _ in LOG_CATEGORIES)}.</p>
<h2>Variables</h2>
<table>
<tr><th>name</th><th>vr</th><th>type</th><th>causality</th><th>variability</th><th>unit</th>
<th>start</th><th>range</th><th>description</th></tr>
{chr(10).join(rows)}
</table>
<h2>Reference</h2>
<p>Paper: {PAPER}. Equation and table numbers above are the paper's; "decision N" refers to
the cosim project's reading of the paper, listed below. A reference result of a short run is in
<code>extra/org.fmi-standard.fmi-ls-ref/</code>.</p>
{DECISIONS_HTML}
<p>Generated by cosim {__version__} from <code>fmu_src/{decl.name}/variables.toml</code>.</p>
</body>
</html>
"""
