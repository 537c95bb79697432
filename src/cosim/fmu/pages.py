"""The tool users' reference: one Markdown page per FMU (``docs/fmus/<Identifier>.md``),
generated from the same declarations as its modelDescription.xml and documentation/index.html.

The pages list the declarations' start values; the gains' (``L_*``, ``b<b>_*``, ``K_*``) are
those of the design a build is given, so their declared placeholder is not listed. A test
compares the checked-in pages with :func:`reference_pages`; ``make docs`` writes them again.
"""

from __future__ import annotations

import re
from pathlib import Path

from cosim.fmu.declaration import ModelDeclaration, Variable, load_declaration
from cosim.fmu.generate import LOG_CATEGORIES, PAPER, number_text

#: Start values a build takes from the design, not from the declaration.
DESIGN_STARTS = re.compile(r"^(L\d*_|b\d+_|K_)")

INTERFACE = """FMI 2.0 co-simulation, variable communication step size (every step integrates
exactly over the given communicationStepSize), get/set and serialize FMU state, many instances
per process. Non-finite inputs or parameters and unknown value references return fmi2Error
with a log message naming the variable. An input outside its range (the range column below,
its plausibility limits) returns fmi2Error, unless it is saturated (then one warning).
Invalid parameters, a parameter outside its range included, are reported by
fmi2ExitInitializationMode. Every value fmi2GetReal returns is finite."""


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _row(v: Variable) -> str:
    if v.start is None:
        start = ""
    elif v.causality == "parameter" and DESIGN_STARTS.match(v.name):
        start = "(design)"
    else:
        start = number_text(v.start)
    rng = ""
    if v.min is not None or v.max is not None:
        rng = (f"[{'' if v.min is None else number_text(v.min)}, "
               f"{'' if v.max is None else number_text(v.max)}]")
    cells = (f"`{v.name}`", str(v.vr), v.type, v.causality, v.variability, v.unit or "",
             start, rng, v.description)
    return "| " + " | ".join(_cell(c) for c in cells) + " |"


def page(decl: ModelDeclaration) -> str:
    """The Markdown reference page of one FMU."""
    rows = "\n".join(_row(v) for v in decl.variables)
    return f"""# {decl.identifier}

{decl.description}

<!-- generated from fmu_src/{decl.name}/variables.toml by cosim.fmu.pages: edit the
declaration, then `make docs` -->

{decl.documentation.strip()}

## Interface

{INTERFACE}
Log categories: {", ".join(f"`{n}`" for n, _ in LOG_CATEGORIES)}.

How to step it in another tool (gains, sample time, `input_hold`, platforms): [using the FMUs
in another tool](../fmus.md#using-the-fmus-in-another-tool).

## Variables

`(design)`: the start value is the design's that `cosim build` was given.

| name | vr | type | causality | variability | unit | start | range | description |
|---|---|---|---|---|---|---|---|---|
{rows}

## Reference

Paper: {PAPER}.
"""


def reference_pages() -> dict[str, str]:
    """{file name: page} of every FMU, from its declaration and the shipped Table 1."""
    from cosim.fmu.build import MODELS

    out = {}
    for model in MODELS:
        decl = load_declaration(model)
        out[f"{decl.identifier}.md"] = page(decl)
    return out


def write_pages(folder: str | Path) -> list[Path]:
    """Write :func:`reference_pages` into ``folder``; the paths written."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in reference_pages().items():
        (out / name).write_text(text, encoding="utf-8")
        written.append(out / name)
    return written
