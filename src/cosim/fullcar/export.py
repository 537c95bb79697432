"""A four-corner scenario for other masters: an SSP 1.0 package, or one container FMU.

Both are wired for Jacobi, the scheme of SSP runners and of the FMU Container: the observers
hold their samples (``input_hold`` 0).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from cosim.fullcar.scenario import CarScenario


def export_car_ssp(scenario: CarScenario, out: str | Path,
                   fmus: dict[str, Path] | None = None) -> Path:
    """The four-corner scenario as an SSP 1.0 package, wired for Jacobi (SSP runners are
    Jacobi masters: the observers hold their samples, input_hold 0)."""
    from cosim.master.ssp import export_ssp

    return export_ssp(_jacobi_system(scenario, fmus), out, name=scenario.name,
                      description=scenario.description)


def _jacobi_system(scenario: CarScenario, fmus: dict[str, Path] | None) -> Any:
    """The car with its four corners' designs, wired for a Jacobi master (SSP, container)."""
    from cosim.experiments.experiment import ensure_fmus
    from cosim.fullcar.experiment import car_designs, car_system, scenario_car_design

    return car_system(scenario, car_designs(scenario),
                      fmus if fmus is not None else ensure_fmus(), algorithm="jacobi",
                      car_design=scenario_car_design(scenario))


def export_car_container(scenario: CarScenario, out: str | Path,
                         fmus: dict[str, Path] | None = None) -> Path:
    """The four-corner scenario as one container FMU, wired for Jacobi as for SSP."""
    from cosim.experiments.container import check_name, write_container

    check_name(out)
    return write_container(_jacobi_system(scenario, fmus), out)
