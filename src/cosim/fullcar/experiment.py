"""The four-corner experiment: FullVehiclePlant, a road and a PWM per corner, and four
HinfObserver instances, each the QoV design of its corner, coupled by the package's master;
beside it, each corner's matching quarter car (QoVPlant with the corner's road, duty and
noise, and the same observer).

Instances: ``road_fl`` ... ``road_rr`` (RoadProfile), ``pwm_fl`` ... (PwmSignal), ``plant``
(FullVehiclePlant) and ``observer_fl`` ... (HinfObserver); corner c's observer reads
``plant.acc_s_c``, ``plant.acc_us_c`` and ``pwm_c.u``, and estimates ``plant.F_D_c``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.design import ObserverDesign
from cosim.experiments.experiment import (
    ExperimentResult,
    ensure_fmus,
    run_experiment,
    scenario_design,
)
from cosim.experiments.metrics import esr, nrmse, window
from cosim.experiments.sampled import observer_parameters
from cosim.experiments.scenario import Scenario
from cosim.fullcar.scenario import CarScenario
from cosim.fullcar.vehicle import CORNERS
from cosim.master import Component, CoSimulation, System, SystemDefinitionError
from cosim.master.results import SimulationResult

#: The plant's instance name.
PLANT = "plant"
#: Each corner's own observer instance (the default wiring).
OBSERVERS = {f"observer_{c}": c for c in CORNERS}
#: Recorded body columns.
BODY_RECORD = ("plant.z_b", "plant.theta", "plant.phi")


def force(corner: str) -> str:
    """The recorded column of corner's true damper force."""
    return f"{PLANT}.F_D_{corner}"


def force_hat(observer: str) -> str:
    """The recorded column of an observer instance's estimate."""
    return f"{observer}.F_D_hat"


@dataclass(frozen=True)
class CarResult:
    """A four-corner run: the recorded result, the observers' designs and wiring, and ESR
    (eq 20) and NRMSE (eq 21) of each observed corner over the metric window."""

    scenario: CarScenario
    designs: dict[str, ObserverDesign]  # observer instance -> its design
    observers: dict[str, str]  # observer instance -> corner
    result: SimulationResult
    esr: dict[str, float]  # corner -> ESR
    nrmse: dict[str, float]  # corner -> NRMSE (fraction)


def check_wiring(observers: Mapping[str, str]) -> dict[str, str]:
    """The observer wiring {instance: corner}, checked: known corners, each corner read by
    one observer at most, names that are not the car's own instances."""
    taken = {PLANT, *(f"{kind}_{c}" for kind in ("road", "pwm") for c in CORNERS)}
    seen: dict[str, str] = {}
    for inst, corner in observers.items():
        if inst in taken or "." in inst or not inst:
            raise SystemDefinitionError(
                f"observer instance {inst!r}: the name is taken by the car or not a name")
        if corner not in CORNERS:
            raise SystemDefinitionError(
                f"observer instance {inst}: unknown corner {corner!r}; corners: "
                f"{', '.join(CORNERS)}")
        if corner in seen:
            raise SystemDefinitionError(
                f"corner {corner} is wired twice: {seen[corner]} and {inst} would both read "
                f"{PLANT}.acc_s_{corner} and {PLANT}.acc_us_{corner}")
        seen[corner] = inst
    return dict(observers)


def car_designs(scenario: CarScenario, observers: Mapping[str, str] = OBSERVERS
                ) -> dict[str, ObserverDesign]:
    """Each observer's design: the QoV design of its corner (the corner's Table 1 masses,
    the scenario's settings at its step; solved once per distinct corner and kept)."""
    by_corner: dict[str, ObserverDesign] = {}
    for c, corner in zip(CORNERS, scenario.corners, strict=True):
        by_corner[c] = scenario_design(corner)
    return {inst: by_corner[c] for inst, c in observers.items()}


def physics(scenario: CarScenario, fmus: Mapping[str, Path]
            ) -> tuple[list[Component], list[str], list[str]]:
    """The car's components, wires and recorded columns without observers."""
    comps = [Component(PLANT, fmus["fullcar"], scenario.plant_parameters())]
    wires: list[str] = []
    record: list[str] = list(BODY_RECORD)
    for c, corner in zip(CORNERS, scenario.corners, strict=True):
        comps += [Component(f"road_{c}", fmus["road"], corner.road),
                  Component(f"pwm_{c}", fmus["pwm"], corner.pwm)]
        wires += [f"road_{c}.z_r -> {PLANT}.z_r_{c}", f"road_{c}.dz_r -> {PLANT}.dz_r_{c}",
                  f"pwm_{c}.u -> {PLANT}.u_{c}"]
        record += [f"road_{c}.z_r", f"pwm_{c}.u", force(c), f"{PLANT}.F_ER_{c}",
                   f"{PLANT}.z_def_{c}", f"{PLANT}.acc_s_{c}", f"{PLANT}.acc_us_{c}"]
    return comps, wires, record


def car_system(scenario: CarScenario, designs: Mapping[str, ObserverDesign],
               fmus: Mapping[str, Path], algorithm: str = "gauss-seidel",
               observers: Mapping[str, str] = OBSERVERS) -> System:
    """The co-simulation of the car with an observer per entry of ``observers`` ({instance:
    corner}; :func:`check_wiring`), each with its design's gain as FMU parameters; the input
    hold follows ``algorithm`` as in :func:`cosim.experiments.experiment.scenario_system`."""
    wiring = check_wiring(observers)
    comps, wires, record = physics(scenario, fmus)
    xhat0 = scenario.base.observer
    for inst, c in wiring.items():
        if inst not in designs:
            raise SystemDefinitionError(f"observer instance {inst}: no design given")
        params = {**observer_parameters(designs[inst], algorithm), **xhat0}
        comps.append(Component(inst, fmus["observer"], params))
        wires += [f"pwm_{c}.u -> {inst}.u", f"{PLANT}.acc_s_{c} -> {inst}.acc_s",
                  f"{PLANT}.acc_us_{c} -> {inst}.acc_us"]
        record.append(force_hat(inst))
    return System.build(comps, wires, record, start=0.0, stop=scenario.duration,
                        step=scenario.step)


def run_car(scenario: CarScenario, *, designs: Mapping[str, ObserverDesign] | None = None,
            fmus: Mapping[str, Path] | None = None, algorithm: str = "gauss-seidel",
            observers: Mapping[str, str] = OBSERVERS, progress: bool | None = None
            ) -> CarResult:
    """Run the car with its observers and score each observed corner."""
    wiring = check_wiring(observers)
    d = dict(designs) if designs is not None else car_designs(scenario, wiring)
    paths = fmus if fmus is not None else ensure_fmus()
    with CoSimulation(car_system(scenario, d, paths, algorithm, wiring), algorithm) as cosim:
        result = cosim.run(progress=progress)
    mask = window(result["time"], scenario.metric_start)
    scores = {c: (result[force_hat(inst)][mask], result[force(c)][mask])
              for inst, c in wiring.items()}
    return CarResult(scenario=scenario, designs=d, observers=wiring, result=result,
                     esr={c: esr(e, a) for c, (e, a) in scores.items()},
                     nrmse={c: nrmse(e, a) for c, (e, a) in scores.items()})


def level(corner: Scenario) -> bool:
    """True when a corner's wheel rolls on a level road (one-sided bumps on the other side):
    its quarter car does not move, so it has no ESR."""
    return corner.road_profile in ("bumps", "potholes") and int(corner.road["bump_count"]) == 0


def run_quarter_cars(scenario: CarScenario, designs: Mapping[str, ObserverDesign],
                     fmus: Mapping[str, Path], algorithm: str = "gauss-seidel",
                     observers: Mapping[str, str] = OBSERVERS
                     ) -> dict[str, ExperimentResult | None]:
    """Each observed corner's matching quarter car: QoVPlant with the corner's road, duty,
    noise and masses, the same observer design and initial state ({corner: result}; None
    for a corner on a level road, whose quarter car stands still)."""
    out: dict[str, ExperimentResult | None] = {}
    for inst, c in check_wiring(observers).items():
        corner = scenario.corners[CORNERS.index(c)]
        out[c] = None if level(corner) else run_experiment(
            corner, design=designs[inst], fmus=dict(fmus), algorithm=algorithm,
            progress=False)
    return out


def body_motion(result: SimulationResult, metric_start: float) -> dict[str, float]:
    """RMS body heave (m), pitch and roll (rad) over the metric window."""
    mask = window(result["time"], metric_start)
    return {k: float(np.sqrt(np.mean(result[f"plant.{k}"][mask] ** 2)))
            for k in ("z_b", "theta", "phi")}
