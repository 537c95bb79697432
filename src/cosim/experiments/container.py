"""A whole experiment as one FMI 2.0 co-simulation FMU (``cosim export-container``).

The scenario's road, PWM, plant and observer (and sensor chains, for a rig-like scenario)
are embedded in one FMU by fmu-manipulation-toolbox's FMU Container (its own C runtime,
shipped in that package for linux64, win64 and darwin64), wired as
:func:`~cosim.experiments.experiment.scenario_system` wires them for Jacobi, each instance's
parameters (the scenario's and the design's, the ten ``L_ij`` gains among them) set as start
values. The container steps every embedded FMU at the scenario's step with the outputs of
the step before, as the Jacobi master does: ``fmpy.simulate_fmu`` on it gives the Jacobi
master's result bit for bit (``tests/test_container.py``).

The container's variables are the recorded columns of ``cosim run`` under the same names
(``plant.F_D``, ``observer.F_D_hat``, ...): the wired ones are locals, the others outputs.
A tool user who wants other gains exports again (``--design``): the gains are start values
inside the container, not parameters of it.
"""

from __future__ import annotations

import logging
import re
import shutil
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosim.errors import FmuError, UsageError

if TYPE_CHECKING:
    from cosim.design import ObserverDesign
    from cosim.experiments.scenario import Scenario
    from cosim.master import System

#: Versions of fmu-manipulation-toolbox whose container runtime logs "Solver configure...." as
#: an error on every instantiation (an unconditional LOGGER_ERROR in solver_new, its
#: container/solver.c): a debugging line, not a failure.
NOISY_RUNTIMES = ("2.0",)
FALSE_ERROR = "[ERROR] Solver configure...."

#: FMI 2.0 section 2.1.2: the modelIdentifier names the binary, so a C identifier.
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def _start_value(value: float | int | bool) -> str:
    """A start value as the container's description holds it (floats in full precision)."""
    if isinstance(value, bool):
        return "1" if value else "0"
    return repr(value)


def _start_values(comp: Any) -> list[tuple[str, str]]:
    """(variable, start value) of a component's parameters; an FMI 3.0 FMU's array once,
    with the values of all its elements (the ones not given at their starts)."""
    from fmpy import read_model_description

    from cosim.master.fmi_versions import array_elements, parameter_sets

    md = read_model_description(str(comp.path), validate=False)
    elements = array_elements(md, comp.path)
    if not elements:
        return [(name, _start_value(value)) for name, value in comp.parameters.items()]
    variables = {v.name: v for v in md.modelVariables}
    unknown = [n for n in comp.parameters if n not in variables and n not in elements]
    if unknown:  # the toolbox names the port it does not find
        return [(name, _start_value(value)) for name, value in comp.parameters.items()]
    sets = parameter_sets(variables, elements, comp.parameters, lambda v, x, n: x)
    return [(v.name, " ".join(_start_value(x) for x in values)) for v, values, _ in sets]


def container_node(system: System, identifier: str) -> object:
    """The fmu-manipulation-toolbox assembly node of ``system``: one embedded FMU per
    instance (``<instance>.fmu``), its links, start values and exposed outputs."""
    try:
        from fmu_manipulation_toolbox.assembly import AssemblyNode
    except ImportError:  # a dependency of the package: only a broken install lacks it
        raise FmuError("export-container needs fmu-manipulation-toolbox (pip install "
                       "'fmu-manipulation-toolbox>=2.0')") from None

    node = AssemblyNode(f"{identifier}.fmu", step_size=system.step, auto_link=False,
                        auto_input=False, auto_output=False, auto_parameter=False)
    for comp in system.components:
        node.add_fmu(f"{comp.name}.fmu")
        for name, value in _start_values(comp):
            node.add_start_value(f"{comp.name}.fmu", name, value)
    for c in system.connections:
        node.add_link(f"{c.src}.fmu", c.src_var, f"{c.dst}.fmu", c.dst_var)
    # a wired output is a local of the container named <instance>.<variable>: expose the
    # others under the same kind of name
    wired = {f"{c.src}.{c.src_var}" for c in system.connections}
    for column in system.record:
        if column not in wired:
            instance, var = column.split(".", 1)
            node.add_output(f"{instance}.fmu", var, column)
    return node


def export_container(scenario: Scenario, out: str | Path, *,
                     design: ObserverDesign | None = None,
                     fmus: dict[str, Path] | None = None) -> Path:
    """Write ``scenario`` (with ``design``, default: the scenario's own) as one FMU at
    ``out``; its modelIdentifier is the file's stem. Returns the path written."""
    from cosim.experiments.experiment import ensure_fmus, scenario_design, scenario_system

    check_name(out)
    d = design if design is not None else scenario_design(scenario)
    system = scenario_system(scenario, d, fmus if fmus is not None else ensure_fmus(),
                             algorithm="jacobi")
    return write_container(system, out)


def check_name(out: str | Path) -> None:
    """The container's file must be IDENTIFIER.fmu: its stem is the modelIdentifier."""
    out = Path(out)
    if out.suffix != ".fmu" or not _IDENTIFIER.fullmatch(out.stem):
        raise UsageError(f"{out}: the container's file name must be IDENTIFIER.fmu (letters, "
                         "digits and _, not starting with a digit): the stem is its "
                         "modelIdentifier, the name of its binary")


def write_container(system: System, out: str | Path) -> Path:
    """Write ``system`` (wired for Jacobi) as one container FMU at ``out``."""
    from cosim.data.output import atomic_write

    out = Path(out)
    check_name(out)
    node = container_node(system, out.stem)
    with tempfile.TemporaryDirectory(prefix="cosim-container-") as tmp:
        folder = Path(tmp)
        for comp in system.components:
            shutil.copyfile(comp.path, folder / f"{comp.name}.fmu")
        toolbox = logging.getLogger("fmu_manipulation_toolbox")
        level = toolbox.level
        toolbox.setLevel(logging.ERROR)  # "output ... is not connected", for every unwired one
        try:
            node.make_fmu(folder)  # type: ignore[attr-defined]
        except Exception as exc:  # the toolbox raises its own errors and bare ones
            raise FmuError(f"{out.name}: fmu-manipulation-toolbox could not build the "
                           f"container ({type(exc).__name__}: {exc})") from None
        finally:
            toolbox.setLevel(level)
        built = folder / f"{out.stem}.fmu"
        data = built.read_bytes()
    return atomic_write(out, lambda fh: fh.write(data), binary=True, what="container FMU")


def runtime_note() -> str | None:
    """What to make of the container runtime's own false error line, if this toolbox's has it."""
    from importlib.metadata import version

    ver = version("fmu-manipulation-toolbox")
    if ver not in NOISY_RUNTIMES:
        return None
    return (f"each instance of it logs '{FALSE_ERROR}' as an error when it starts: an "
            f"unconditional debugging line of fmu-manipulation-toolbox {ver}'s container "
            "runtime (solver_new in its container/solver.c), not a failure; the run is fine")
