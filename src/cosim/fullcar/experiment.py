"""The four-corner experiment: FullVehiclePlant, a road and a PWM per corner, four
HinfObserver instances, each the QoV design of its corner, and the FullVehicleObserver, one
design for the coupled car, coupled by the package's master; beside it, each corner's
matching quarter car (QoVPlant with the corner's road, duty and noise, and the same QoV
observer).

Instances: ``road_fl`` ... ``road_rr`` (RoadProfile), ``pwm_fl`` ... (PwmSignal), ``plant``
(FullVehiclePlant), with ``[sensors]`` a SensorChain per accelerometer (``sensor_s_fl``,
``sensor_us_fl``, ...), ``observer_fl`` ... (HinfObserver) and ``car_observer``
(FullVehicleObserver). Corner c's observer reads the corner's measured accelerations (the
plant's noisy ``acc_s_c``, ``acc_us_c``, or the chains' samples) and ``pwm_c.u``, and
estimates ``plant.F_D_c``; the car observer reads all eight and the four duties, and the
plant's deflections and body rates (ideal sensors, read when its design has them). A scenario
whose observers sample more slowly than the step runs them on their own clock (``sampling =
1``), scored at their samples.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.design import ObserverDesign
from cosim.design.cache import car_observer_design
from cosim.design.car_record import CarObserverDesign
from cosim.experiments.experiment import (
    ExperimentResult,
    ensure_fmus,
    run_experiment,
    scenario_design,
)
from cosim.experiments.metrics import esr, nrmse, window
from cosim.experiments.sampled import observer_parameters
from cosim.experiments.scenario import Scenario
from cosim.fullcar.modes import modal_split
from cosim.fullcar.scenario import CarScenario
from cosim.master import Component, CoSimulation, System, SystemDefinitionError
from cosim.master.results import SimulationResult
from cosim.vehicle.car import CORNERS

#: The plant's instance name.
PLANT = "plant"
#: The full-vehicle observer's instance name.
CAR_OBSERVER = "car_observer"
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


def car_force_hat(corner: str) -> str:
    """The recorded column of the full-vehicle observer's estimate of a corner's force."""
    return f"{CAR_OBSERVER}.F_D_hat_{corner}"


def measured(scenario: CarScenario, corner: str) -> tuple[str, str]:
    """The columns corner's observers read as (acc_s, acc_us): the plant's noisy outputs,
    or with [sensors] the sensor chains' samples."""
    if scenario.base.sensors is None:
        return f"{PLANT}.acc_s_{corner}", f"{PLANT}.acc_us_{corner}"
    return f"sensor_s_{corner}.y", f"sensor_us_{corner}.y"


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
    car_design: CarObserverDesign | None = None  # the full-vehicle observer's, if run
    car_esr: dict[str, float] = field(default_factory=dict)  # corner -> its ESR
    car_nrmse: dict[str, float] = field(default_factory=dict)
    #: other full-vehicle estimators run beside (instance -> corner -> ESR / NRMSE)
    extra_esr: dict[str, dict[str, float]] = field(default_factory=dict)
    extra_nrmse: dict[str, dict[str, float]] = field(default_factory=dict)
    #: each estimator's error and true force split into the car's modes (RMS, N;
    #: :func:`cosim.fullcar.modes.modal_split`): "per-corner" when the QoV observers
    #: observe all four corners, "full-vehicle", and each extra instance
    modes: dict[str, dict[str, tuple[float, float]]] = field(default_factory=dict)


def check_wiring(observers: Mapping[str, str]) -> dict[str, str]:
    """The observer wiring {instance: corner}, checked: known corners, each corner read by
    one observer at most, names that are not the car's own instances."""
    taken = {PLANT, CAR_OBSERVER, *(f"{kind}_{c}" for kind in ("road", "pwm", "sensor_s",
                                                                "sensor_us") for c in CORNERS)}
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
        if corner.sensors is not None:  # the corner's accelerometers through their chains
            for ch, out in (("s", "acc_s_clean"), ("us", "acc_us_clean")):
                comps.append(Component(f"sensor_{ch}_{c}", fmus["sensor"],
                                       corner.sensors[f"sensor_{ch}"]))
                wires.append(f"{PLANT}.{out}_{c} -> sensor_{ch}_{c}.a")
                record.append(f"sensor_{ch}_{c}.y")
    return comps, wires, record


def car_system(scenario: CarScenario, designs: Mapping[str, ObserverDesign],
               fmus: Mapping[str, Path], algorithm: str = "gauss-seidel",
               observers: Mapping[str, str] = OBSERVERS,
               car_design: CarObserverDesign | None = None,
               extra: Mapping[str, Mapping[str, float | int]] | None = None) -> System:
    """The co-simulation of the car with an observer per entry of ``observers`` ({instance:
    corner}; :func:`check_wiring`), each with its design's gain as FMU parameters, and with
    ``car_design`` the full-vehicle observer, and a FullVehicleObserver per entry of
    ``extra`` ({instance: the parameters of its gain}, e.g. a Kalman baseline); the input
    hold follows ``algorithm`` as in :func:`cosim.experiments.experiment.scenario_system`."""
    wiring = check_wiring(observers)
    comps, wires, record = physics(scenario, fmus)
    xhat0 = scenario.base.observer
    clock = {"sampling": 1} if scenario.sampled else {}
    for inst, c in wiring.items():
        if inst not in designs:
            raise SystemDefinitionError(f"observer instance {inst}: no design given")
        params = {**observer_parameters(designs[inst], algorithm), **xhat0, **clock}
        comps.append(Component(inst, fmus["observer"], params))
        acc_s, acc_us = measured(scenario, c)
        wires += [f"pwm_{c}.u -> {inst}.u", f"{acc_s} -> {inst}.acc_s",
                  f"{acc_us} -> {inst}.acc_us"]
        record.append(force_hat(inst))
    full = {} if car_design is None else {CAR_OBSERVER: car_design.fmu_parameters()}
    for inst, params in {**full, **(extra or {})}.items():
        if inst in wiring or inst in {c.name for c in comps}:
            raise SystemDefinitionError(f"full-vehicle observer instance {inst}: the name is "
                                        "taken")
        comps.append(Component(inst, fmus["carobserver"],
                               car_observer_parameters(scenario, params, algorithm)))
        for c in CORNERS:
            acc_s, acc_us = measured(scenario, c)
            wires += [f"pwm_{c}.u -> {inst}.u_{c}", f"{acc_s} -> {inst}.acc_s_{c}",
                      f"{acc_us} -> {inst}.acc_us_{c}",
                      f"{PLANT}.z_def_{c} -> {inst}.z_def_{c}"]  # read with deflection = 1
            record.append(f"{inst}.F_D_hat_{c}")
        # an IMU's rates, read with imu = 1: the plant's (ideal sensors, as the deflections)
        wires += [f"{PLANT}.dtheta -> {inst}.rate_pitch", f"{PLANT}.dphi -> {inst}.rate_roll"]
    return System.build(comps, wires, record, start=0.0, stop=scenario.duration,
                        step=scenario.step)


def car_observer_parameters(scenario: CarScenario, gain: Mapping[str, float | int],
                            algorithm: str = "gauss-seidel") -> dict[str, float | int]:
    """FullVehicleObserver parameters of a gain (a design's ``fmu_parameters()``) in a
    scenario: the gain's, the input hold of ``algorithm``, the own clock of a sampled
    scenario, and the scenario's initial estimate (the QoV observers' deflection, body
    velocity and ER force at every corner)."""
    x0 = scenario.base.observer
    return {**gain,
            "input_hold": 1 if algorithm == "gauss-seidel" else 0,
            "sampling": 1 if scenario.sampled else 0,
            "xhat0_z_def": float(x0.get("xhat0_z_def", 0.0)),
            "xhat0_dz_b": float(x0.get("xhat0_dz_s", 0.0)),
            "xhat0_F_ER": float(x0.get("xhat0_F_ER", 0.0))}


def scenario_car_design(scenario: CarScenario) -> CarObserverDesign:
    """The full-vehicle observer of a scenario: its nominal car, its design settings at its
    sample time (the anti-alias filter of [sensors] modelled), the production sensors."""
    return car_observer_design(scenario.observer_vehicle, scenario.base.design)


def run_car(scenario: CarScenario, *, designs: Mapping[str, ObserverDesign] | None = None,
            fmus: Mapping[str, Path] | None = None, algorithm: str = "gauss-seidel",
            observers: Mapping[str, str] = OBSERVERS, progress: bool | None = None,
            car_design: CarObserverDesign | bool | None = True,
            extra: Mapping[str, Mapping[str, float | int]] | None = None) -> CarResult:
    """Run the car with its observers and score each observed corner; ``car_design`` is
    the full-vehicle observer's (True: the scenario's, :func:`scenario_car_design`; None or
    False: none); ``extra`` more full-vehicle estimators (:func:`car_system`)."""
    wiring = check_wiring(observers)
    d = dict(designs) if designs is not None else car_designs(scenario, wiring)
    cd = scenario_car_design(scenario) if car_design is True else (car_design or None)
    paths = fmus if fmus is not None else ensure_fmus()
    system = car_system(scenario, d, paths, algorithm, wiring, cd, extra)
    with CoSimulation(system, algorithm) as cosim:
        result = cosim.run(progress=progress)
    mask = score_mask(scenario, result["time"])
    scores = {c: (result[force_hat(inst)][mask], result[force(c)][mask])
              for inst, c in wiring.items()}
    car = {} if cd is None else {c: (result[car_force_hat(c)][mask], result[force(c)][mask])
                                 for c in CORNERS}
    more = {inst: {c: (result[f"{inst}.F_D_hat_{c}"][mask], result[force(c)][mask])
                   for c in CORNERS} for inst in (extra or {})}
    modes = {name: _split(pairs) for name, pairs in
             (("per-corner", scores), ("full-vehicle", car), *more.items())
             if set(pairs) == set(CORNERS)}
    return CarResult(scenario=scenario, designs=d, observers=wiring, result=result,
                     esr={c: esr(e, a) for c, (e, a) in scores.items()},
                     nrmse={c: nrmse(e, a) for c, (e, a) in scores.items()},
                     car_design=cd, car_esr={c: esr(e, a) for c, (e, a) in car.items()},
                     car_nrmse={c: nrmse(e, a) for c, (e, a) in car.items()},
                     extra_esr={i: {c: esr(e, a) for c, (e, a) in v.items()}
                                for i, v in more.items()},
                     extra_nrmse={i: {c: nrmse(e, a) for c, (e, a) in v.items()}
                                  for i, v in more.items()},
                     modes=modes)


def _split(pairs: Mapping[str, tuple[np.ndarray, np.ndarray]]
          ) -> dict[str, tuple[float, float]]:
    """The modal split of {corner: (estimate, true force)}."""
    return modal_split({c: e for c, (e, _) in pairs.items()},
                       {c: a for c, (_, a) in pairs.items()})


def score_mask(scenario: CarScenario, time: np.ndarray) -> np.ndarray:
    """The rows scored: t >= metric_start, and with a slower observer clock its samples
    only (the estimate is held between them)."""
    mask = window(time, scenario.metric_start)
    if scenario.sampled:
        k = time / scenario.sample_time
        mask &= np.abs(k - np.round(k)) < 1e-6
    return mask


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

