"""An experiment written as an SSP 1.0 package for other masters (``cosim export-ssp``).

The scenario's four FMU instances, wired and parameterised for Jacobi by
:func:`~cosim.experiments.experiment.scenario_system`, written by
:func:`~cosim.master.ssp.export_ssp`.
"""

from __future__ import annotations

from pathlib import Path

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
