"""``cosim export-ssp``: an experiment written as an SSP 1.0 package for other masters.

The scenario's four FMU instances, wired and parameterised for Jacobi by
:func:`~cosim.experiments.experiment.scenario_system`, written by
:func:`~cosim.master.ssp.export_ssp`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from cosim.experiments.options import add_fmu_dir, add_params, fmus_of, scenario_of
from cosim.experiments.scenario import Scenario
from cosim.master.ssp import export_ssp


def export_scenario(scenario: Scenario, out: str | Path,
                    fmus: dict[str, Path] | None = None) -> Path:
    """The scenario with its own design and the built FMUs.

    SSP runners (libcosim, fmpy's simulate_ssp) are Jacobi masters: each input over a step is
    the source's output at its start, so the system is wired for Jacobi (the observer holds
    its samples, HinfObserver input_hold = 0).
    """
    from cosim.experiments.experiment import ensure_fmus, scenario_design, scenario_system

    design = scenario_design(scenario)
    system = scenario_system(scenario, design, fmus if fmus is not None else ensure_fmus(),
                             algorithm="jacobi")
    return export_ssp(system, out, name=scenario.name, description=scenario.description)


def register_cli(subparsers: argparse._SubParsersAction) -> None:
    """Add ``cosim export-ssp SCENARIO OUT.ssp``."""
    p = subparsers.add_parser(
        "export-ssp",
        help="write a scenario as an SSP 1.0 package (.ssp) for other co-simulation masters",
        description="Build whatever is stale, design the observer for the scenario, and write "
        "an SSP 1.0 package: SystemStructure.ssd (the four FMU instances, their connectors "
        "and connections, every parameter value as an inline parameter binding, the default "
        "experiment with the communication step in an annotation) and resources/*.fmu. "
        "SCENARIO is a shipped name (test1 ... test6) or a TOML file.",
    )
    p.add_argument("scenario", metavar="SCENARIO", help="test1 ... test6, or a scenario file")
    p.add_argument("out", metavar="OUT.ssp", help="the SSP package to write")
    add_params(p)
    add_fmu_dir(p)
    p.set_defaults(handler=_run_export)


def _run_export(args: argparse.Namespace) -> int:
    sc = scenario_of(args.scenario, args.params)
    path = export_scenario(sc, args.out, fmus_of(args))
    print(f"{sc.name}: wrote {path} ({sc.duration:g} s at {sc.step:g} s, 4 FMUs)")
    return 0
