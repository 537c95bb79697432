"""``cosim export-container SCENARIO OUT.fmu``: a scenario's whole loop as one FMU."""

from __future__ import annotations

import argparse

from cosim.cli.options import (
    CAR_SCENARIOS_NOTE,
    SCENARIO_DESIGN_HELP,
    add_design,
    add_scenario,
    add_system,
    car_contents,
    fmus_of,
    scenario_or_car_of,
)
from cosim.errors import UsageError

HELP = "write a scenario's whole loop (road, PWM, plant, observer) as one FMU"
DESCRIPTION = """\
Build whatever is stale, design the observer for the scenario (or take --design), and write
one FMI 2.0 co-simulation FMU holding the scenario's FMUs, wired and stepped as the Jacobi
master steps them, with the scenario's and the design's parameters as start values
(fmu-manipulation-toolbox's FMU Container). Its variables are the columns of `cosim run`
(plant.F_D, observer.F_D_hat, ...). SCENARIO is a shipped name (test1 ... test6) or a TOML
file.
""" + CAR_SCENARIOS_NOTE


def arguments(p: argparse.ArgumentParser) -> None:
    """The scenario, the FMU to write, the design, the parameter file and the FMUs."""
    add_scenario(p)
    p.add_argument("out", metavar="OUT.fmu",
                   help="the FMU to write; its stem is the modelIdentifier")
    add_design(p, SCENARIO_DESIGN_HELP)
    add_system(p)


def run(args: argparse.Namespace) -> int:
    """Write the container (a quarter car's loop, or a four-corner scenario's)."""
    from cosim.experiments.container import export_container, runtime_note
    from cosim.fullcar.scenario import CarScenario

    sc = scenario_or_car_of(args)
    if isinstance(sc, CarScenario):
        from cosim.fullcar.export import export_car_container

        if args.design:
            raise UsageError(f"--design applies to quarter-car scenarios in export-container; "
                             f"{args.scenario}'s corners each take their own design")
        path = export_car_container(sc, args.out, fmus_of(args))
        print(f"{sc.name}: wrote {path} ({sc.duration:g} s at {sc.step:g} s, "
              f"{car_contents(sc, 'one FMU of {n} instances')})")
        return 0
    from cosim.design import ObserverDesign

    design = ObserverDesign.from_json(args.design) if args.design else None
    path = export_container(sc, args.out, design=design, fmus=fmus_of(args))
    print(f"{sc.name}: wrote {path} ({sc.duration:g} s at {sc.step:g} s, one FMU)")
    note = runtime_note()
    if note:
        print(f"  note: {note}")
    return 0
