"""``cosim export-ssp SCENARIO OUT.ssp``: a scenario as an SSP 1.0 package."""

from __future__ import annotations

import argparse

from cosim.cli.options import (
    CAR_SCENARIOS_NOTE,
    add_scenario,
    add_system,
    car_contents,
    fmus_of,
    scenario_or_car_of,
)

HELP = "write a scenario as an SSP 1.0 package (.ssp) for other co-simulation masters"
DESCRIPTION = """\
Build whatever is stale, design the observer for the scenario, and write an SSP 1.0 package:
SystemStructure.ssd (the four FMU instances, their connectors and connections, every
parameter value as an inline parameter binding, the default experiment with the
communication step in an annotation) and resources/*.fmu. SCENARIO is a shipped name (test1
... test6) or a TOML file.
""" + CAR_SCENARIOS_NOTE


def arguments(p: argparse.ArgumentParser) -> None:
    """The scenario, the package to write, the parameter file and the FMUs."""
    add_scenario(p)
    p.add_argument("out", metavar="OUT.ssp", help="the SSP package to write")
    add_system(p)


def run(args: argparse.Namespace) -> int:
    """Write the package (a quarter car's four FMUs, or a four-corner scenario's)."""
    from cosim.fullcar.scenario import CarScenario

    sc = scenario_or_car_of(args)
    if isinstance(sc, CarScenario):
        from cosim.fullcar.export import export_car_ssp

        path = export_car_ssp(sc, args.out, fmus_of(args))
        contents = car_contents(sc, "{n} FMU instances")
    else:
        from cosim.experiments.export import export_scenario

        path = export_scenario(sc, args.out, fmus_of(args))
        contents = "4 FMUs"
    print(f"{sc.name}: wrote {path} ({sc.duration:g} s at {sc.step:g} s, {contents})")
    return 0
