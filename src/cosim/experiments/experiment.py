"""One experiment: a scenario wired into the road, PWM, plant and observer FMUs, run, scored.

This module is where the suspension meets the generic master: it builds (or reuses) the
FMUs, designs the observer for the scenario's settings, maps everything to FMU parameters,
runs the master and computes ESR (eq 20) and NRMSE (eq 21) over the metric window.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from cosim.design import ObserverDesign, design_observer
from cosim.errors import CosimUserError
from cosim.experiments.designs import cached_design
from cosim.experiments.metrics import esr, nrmse, window
from cosim.experiments.scenario import Scenario
from cosim.fmu import IDENTIFIERS, build_fmus, gain_starts
from cosim.master import Component, CoSimulation, System
from cosim.master.results import SimulationResult
from cosim.vehicle.params import DesignSettings, Parameters, load_parameter_file

#: How the four instances are wired (DESIGN.md architecture). The plant integrates its road
#: from the road velocity (QoVPlant road_input = 1): a held displacement would be a staircase.
CONNECTIONS = (
    "road.z_r -> plant.z_r",
    "road.dz_r -> plant.dz_r",
    "pwm.u -> plant.u",
    "pwm.u -> observer.u",
    "plant.acc_s -> observer.acc_s",
    "plant.acc_us -> observer.acc_us",
)
#: Recorded columns of every experiment.
RECORD = (
    "road.z_r", "road.dz_r", "pwm.u",
    "plant.F_D", "plant.F_ER", "plant.z_def", "plant.dz_def",
    "plant.acc_s", "plant.acc_us", "plant.acc_s_clean", "plant.acc_us_clean",
    "observer.F_D_hat", "observer.xhat_F_ER", "observer.acc_s_hat", "observer.acc_us_hat",
)
FORCE, FORCE_HAT = "plant.F_D", "observer.F_D_hat"


class ScoreError(CosimUserError):
    """A run finished but its ESR or NRMSE cannot be computed; ``result`` holds the run, so
    that what was computed is not lost."""

    def __init__(self, message: str, result: SimulationResult) -> None:
        super().__init__(message)
        self.result = result


@dataclass(frozen=True)
class ExperimentResult:
    """A scenario's run: the recorded result, the design used and the two indices."""

    scenario: Scenario
    design: ObserverDesign
    result: SimulationResult
    esr: float  # eq (20) over the metric window
    nrmse: float  # eq (21) over the metric window, fraction (x100 for %)


def default_design(params_file: str | Path | None = None) -> ObserverDesign:
    """The design `cosim design` prints: the parameter file's [design] defaults."""
    pf = load_parameter_file(params_file)
    return design_for(pf.params, pf.design)


def design_for(params: Parameters, settings: DesignSettings) -> ObserverDesign:
    """Design the observer for a parameter set and design settings (verified; solved once
    per user and kept, see :mod:`cosim.experiments.designs`)."""
    return cached_design(params, settings, lambda: design_observer(
        params, alpha=settings.alpha, radius=settings.radius,
        formulation=settings.formulation, performance=settings.performance))


def ensure_fmus(out_dir: str | Path | None = None,
                design: ObserverDesign | None = None) -> dict[str, Path]:
    """Build whatever is stale; the observer's gain start values come from ``design``."""
    d = design if design is not None else default_design()
    return build_fmus(Path(out_dir) if out_dir else None, observer_starts=gain_starts(d.L))


def scenario_system(scenario: Scenario, design: ObserverDesign, fmus: dict[str, Path],
                    algorithm: str = "gauss-seidel") -> System:
    """The co-simulation of a scenario with a given design (gain set as FMU parameters).

    Under Gauss-Seidel the observer steps after the plant, so it gets the sample at the end
    of each step and interpolates between samples (HinfObserver input_hold = 1); under
    Jacobi it gets the sample at the start and holds it (input_hold = 0).
    """
    observer = {**observer_parameters(design, algorithm), **scenario.observer}
    return System.build(
        [
            Component("road", fmus["road"], scenario.road),
            Component("pwm", fmus["pwm"], scenario.pwm),
            Component("plant", fmus["qov"], scenario.plant),
            Component("observer", fmus["observer"], observer),
        ],
        CONNECTIONS, RECORD, start=0.0, stop=scenario.duration, step=scenario.step)


def observer_parameters(design: ObserverDesign, algorithm: str = "gauss-seidel"
                        ) -> dict[str, float | int]:
    """HinfObserver parameters of a design: its model (Table 1), its gain and the input hold.

    ``algorithm`` "gauss-seidel" (or a rig: each sample arrives before its step) takes the
    first-order hold (input_hold = 1); "jacobi" holds each sample over its step (0).
    """
    return {**design.params.model_values(), **gain_starts(design.L),
            "input_hold": 1 if algorithm == "gauss-seidel" else 0}


def fmus_in(fmu_dir: str | Path | None, models: Iterable[str] = tuple(IDENTIFIERS)
            ) -> dict[str, Path]:
    """The FMUs of ``models``: from a folder of built FMUs as they are, else the (cached)
    default build. Raises :class:`CosimUserError` naming a missing file and how to build it.
    """
    if fmu_dir is None:
        return {k: v for k, v in ensure_fmus().items() if k in models}
    paths = {k: Path(fmu_dir) / f"{IDENTIFIERS[k]}.fmu" for k in models}
    for path in paths.values():
        if not path.is_file():
            raise CosimUserError(f"--fmu-dir: {path} not found (run `cosim build --out "
                                 f"{fmu_dir}`)")
    return paths


def run_experiment(scenario: Scenario, *, design: ObserverDesign | None = None,
                   fmus: dict[str, Path] | None = None, algorithm: str = "gauss-seidel",
                   progress: bool | None = None) -> ExperimentResult:
    """Run one scenario (designing the observer from its settings unless ``design``)."""
    d = design if design is not None else design_for(scenario.params, scenario.design)
    paths = fmus if fmus is not None else ensure_fmus()
    with CoSimulation(scenario_system(scenario, d, paths, algorithm), algorithm) as cosim:
        result = cosim.run(progress=progress)
    return score(scenario, d, result)


def score(scenario: Scenario, design: ObserverDesign, result: SimulationResult
          ) -> ExperimentResult:
    """ESR and NRMSE of a run over the scenario's metric window; :class:`ScoreError`
    (carrying the result) when they cannot be computed."""
    mask = window(result["time"], scenario.metric_start)
    est, act = result[FORCE_HAT][mask], result[FORCE][mask]
    try:
        indices = esr(est, act), nrmse(est, act)
    except CosimUserError as exc:
        raise ScoreError(f"{scenario.name}: {exc}", result) from None
    return ExperimentResult(scenario=scenario, design=design, result=result,
                            esr=indices[0], nrmse=indices[1])

