"""Four-corner scenario files: a quarter-car scenario's sections plus the car and its roads.

A four-corner file (``[scenario] kind = "four-corners"``) holds what a scenario of
:mod:`cosim.experiments.scenario` holds (duration, step, metric window, road, PWM, plant
options and noise, observer initial state, design settings), validated by the same rules,
and what only a car has:

- ``[vehicle]``: changes to the car of the parameter file's ``[car]`` (its geometry and
  corner masses: ``wheelbase``, ``track``, ``I_xx``, ``I_yy``, ``m_s`` and ``m_us`` as four
  values fl, fr, rl, rr; :mod:`cosim.vehicle.carfile`);
- ``[road]``: ``speed`` (m/s; with an ISO road its own ``speed``), from which the rear wheels
  see the front tracks wheelbase / speed later, or for bumps and potholes ``rear_delay``
  (s) instead (0: a four-post rig moving every wheel at once); ``sides`` of bumps and
  potholes (``both``, ``left`` or ``right``: the wheels of the other side roll on a level
  road); ``coherence_decay`` of the ISO road's right track (RoadProfile's).

``[plant.vehicle]`` (the [vehicle] fields) makes the plant's car differ from the observers'
(a rig-like car: inertias and corner loads off). A ``[sensors]`` section gives every
accelerometer a SensorChain (as a rig-like quarter car's:
filter, noise, offsets, ADC), and ``[scenario] sample_time`` a slower observer clock (the
observers sample every sample_time on their own clock inside the car's co-simulation).

From these it makes the four corner scenarios: corner c's road (its track and delay), its
PWM (a random or on/off sequence seeded ``pwm.seed + c``), its plant noise (seeded
``noise_seed + c``, which is the FullVehiclePlant's noise of that corner), its sensor chains
(seeds moved by 2 c) and its quarter car (Table 1 with the corner's masses). Each is a plain
:class:`~cosim.experiments.scenario.Scenario`: the matching quarter car of the corner, which
:func:`cosim.experiments.experiment.run_experiment` runs as it is. Errors name the file and
the field.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from cosim.data.fields import FieldReader, is_finite
from cosim.data.tomlfile import read_toml
from cosim.experiments.scenario import (
    SCENARIO_DIR,
    Scenario,
    ScenarioError,
    apply_overrides,
    scenario_from_table,
    scenario_path,
)
from cosim.forwarding import forwarded
from cosim.vehicle.car import CORNERS, GEOMETRY, Vehicle, VehicleError
from cosim.vehicle.carfile import load_car

#: The value of ``[scenario] kind`` that marks a four-corner file.
KIND = "four-corners"
SIDES = ("both", "left", "right")
#: The plant parameters of a quarter-car scenario that FullVehiclePlant has too (the rest,
#: the initial state and the corner masses, it has per corner or not at all).
_PLANT_SHARED = ("noise_std_s", "noise_std_us", "noise_seed", "noise_dt", "n_substeps",
                 "max_substep", "road_input", "damper_model", "damper_lag", "tyre_liftoff",
                 "k_s", "k_t", "k_0", "c_0", "a_vel", "a_disp", "f_c", "tau")


@dataclass(frozen=True)
class CarScenario:
    """A validated four-corner experiment: the car, and each corner as a quarter-car
    scenario (its road, PWM, noise, plant and the observer's model)."""

    name: str
    path: Path
    description: str
    vehicle: Vehicle  # the plant's car (the observers' models are corners[c].params)
    corners: tuple[Scenario, Scenario, Scenario, Scenario]  # fl, fr, rl, rr
    speed: float  # m/s (nan for bumps given by their rear delay alone)
    sides: str  # bumps and potholes: "both", "left" or "right"
    delay: float  # s, how much later the rear wheels meet the front tracks
    nominal: Vehicle | None = None  # the observers' car (the parameter file's, nominal)

    @property
    def base(self) -> Scenario:
        """Corner fl: duration, step, metric window, design settings of every corner."""
        return self.corners[0]

    duration = forwarded("base.duration")
    step = forwarded("base.step")
    metric_start = forwarded("base.metric_start")
    sample_time = forwarded("base.sample_time", "s, the observers' sample time (the step, or a "
                            "multiple of it: a rig's)")
    sampled = forwarded("base.sampled", "True when the observers sample more slowly than the step.")

    @property
    def observer_vehicle(self) -> Vehicle:
        """The car the full-vehicle observer is designed for (nominal Table 1)."""
        return self.nominal if self.nominal is not None else self.vehicle

    def plant_parameters(self) -> dict[str, float | int]:
        """FullVehiclePlant's parameters: the car, and the plant options every corner's
        quarter car has (noise, damper model, lag, lift-off, Table 1 deviations)."""
        plant = self.base.plant
        out: dict[str, float | int] = {k: plant[k] for k in _PLANT_SHARED if k in plant}
        out.update({k: v for k, v in plant.items() if k.startswith(("bw_", "sp_"))})
        out.update(self.vehicle.fmu_parameters())
        return out


def is_car_scenario(name_or_path: str | Path) -> bool:
    """True when the scenario (a shipped name or a file) is a four-corner file. A file that
    cannot be read is not one (the quarter-car loader then says what is wrong)."""
    path = scenario_path(name_or_path)
    try:
        raw = read_toml(path, "scenario file", ScenarioError)
    except ScenarioError:
        return False
    sec = raw.get("scenario")
    return isinstance(sec, dict) and sec.get("kind") == KIND


#: The shipped four-corner scenarios, in the table's order: the control case (heave only),
#: bumps across the road (pitch), the rough road, then one-sided bumps and potholes.
SHIPPED = ("car_heave", "car_pitch", "car_rough", "car_rough_random", "car_bumps_left",
           "car_potholes_right")


def shipped_car_scenarios() -> list[Path]:
    """The shipped four-corner scenarios (``car_*.toml``), in the table's order."""
    return [SCENARIO_DIR / f"{name}.toml" for name in SHIPPED]


def load_car_scenario(name_or_path: str | Path,
                      overrides: Mapping[str, Any] | None = None) -> CarScenario:
    """Load and validate a four-corner scenario; raises :class:`ScenarioError` naming the
    file and the field. ``overrides`` sets fields first, by dotted name, as for
    :func:`~cosim.experiments.scenario.load_scenario`."""
    path = scenario_path(name_or_path)
    raw = read_toml(path, "scenario file", ScenarioError, lambda: " (shipped four-corner: "
                    + ", ".join(p.stem for p in shipped_car_scenarios()) + ")")
    apply_overrides(raw, overrides, path)
    return _CarReader(path, raw).scenario()


class _CarReader(FieldReader):
    """Reads the car's part of a four-corner file; the rest goes to the quarter car's rules."""

    path: Path

    def __init__(self, path: Path, raw: dict[str, Any]) -> None:
        super().__init__(path, {k: (dict(v) if isinstance(v, dict) else v)
                                for k, v in raw.items()}, ScenarioError)

    def scenario(self) -> CarScenario:
        raw = self.raw
        sc = raw.get("scenario")
        if not isinstance(sc, dict) or sc.pop("kind", None) != KIND:
            self.fail("scenario.kind", f"{KIND!r} (a four-corner scenario)")
        vehicle_sec = self.table(raw.pop("vehicle", {}), "vehicle")
        road = self.section("road")
        sides = self.choice(road, "road", "sides", SIDES, default="both", pop=True)
        decay = road.pop("coherence_decay", None)
        profile = road.get("profile")
        speed, rear_delay = None, None
        if profile == "iso":
            if sides != "both":
                self.fail("road.sides", "'both' with an ISO road (two tracks, one per side)",
                          sides)
        else:
            if decay is not None:
                self.fail("road.coherence_decay", "no value: only an ISO road has two "
                          "coherent tracks", decay)
            if ("speed" in road) == ("rear_delay" in road):
                self.fail("road.speed", "either road.speed (the rear wheels follow wheelbase "
                          "/ speed later) or road.rear_delay (s; 0: a four-post rig moving "
                          "every wheel at once)")
            if "speed" in road:
                speed = self.positive(road, "road", "speed", pop=True)
            else:
                rear_delay = float(self.checked(road, "road", "rear_delay",
                                                lambda v: is_finite(v) and v >= 0,
                                                "a delay >= 0 in s", pop=True))
        plant = self.table(raw.setdefault("plant", {}), "plant")
        x0 = plant.setdefault("x0", [0.0] * 5)
        if isinstance(x0, list) and any(x != 0 for x in x0):
            self.fail("plant.x0", "[0, 0, 0, 0, 0]: the car starts at rest on its roads", x0)
        plant_vehicle = self.table(plant.pop("vehicle", {}), "plant.vehicle")
        params = plant.get("params")  # not a table: the quarter-car rules name it
        masses_in_plant = [k for k in ("m_s", "m_us") if isinstance(params, dict) and k in params]
        base = scenario_from_table(self.path, raw)  # every quarter-car rule, this file named
        if speed is None and rear_delay is None:  # an ISO road: its own speed, validated
            speed = float(base.road["speed"])
        if decay is not None and not (is_finite(decay) and decay >= 0):
            self.fail("road.coherence_decay", "a finite number >= 0", decay)
        nominal, plant_car = self.vehicles(vehicle_sec, base, masses_in_plant)
        if plant_vehicle:  # the plant's car differs from the observers' (a rig-like car)
            changes = self.changes(plant_vehicle, "plant.vehicle", masses_in_plant)
            try:
                plant_car = replace(plant_car, **changes)
            except VehicleError as exc:
                raise ScenarioError(f"{self.path}: [plant.vehicle] {exc}") from None
        delay = rear_delay if speed is None else plant_car.wheelbase / speed
        corners = tuple(self.corner(base, nominal, plant_car, c, float(delay), sides, decay)
                        for c in range(4))
        return CarScenario(name=self.path.stem, path=self.path, description=base.description,
                           vehicle=plant_car, corners=corners,  # type: ignore[arg-type]
                           speed=math.nan if speed is None else float(speed), sides=sides,
                           delay=float(delay), nominal=nominal)

    def vehicles(self, sec: dict[str, Any], base: Scenario, masses_in_plant: list[str]
                 ) -> tuple[Vehicle, Vehicle]:
        """(the observers' car, the plant's car): the [vehicle] values on the nominal Table 1
        and on the plant's (scenario deviations)."""
        changes = self.changes(sec, "vehicle", masses_in_plant)
        car = load_car(base.params_file)  # the parameter file's [car]
        try:
            nominal = replace(car, params=base.params, **changes)
            plant = replace(car, params=base.plant_params, **changes)
            if masses_in_plant:  # every corner of the plant takes the deviated mass
                plant = replace(plant, **{k: (getattr(base.plant_params, k),) * 4
                                          for k in masses_in_plant})
        except VehicleError as exc:
            raise ScenarioError(f"{self.path}: [vehicle] {exc}") from None
        return nominal, plant

    def changes(self, sec: dict[str, Any], where: str, masses_in_plant: list[str]
                ) -> dict[str, Any]:
        """The car fields of a [vehicle] or [plant.vehicle] table, checked."""
        known = {*GEOMETRY, "m_s", "m_us"}
        changes: dict[str, Any] = {}
        for key, value in sec.items():
            self.unknown([key], where, known)  # key by key: the first bad field fails
            if key in ("m_s", "m_us"):
                if key in masses_in_plant:
                    self.fail(f"{where}.{key}", f"no value beside plant.params.{key} (give "
                              "the corner masses in one place)", value)
                if not isinstance(value, list) or len(value) != 4:
                    self.fail(f"{where}.{key}", "a list of 4 masses [fl, fr, rl, rr] in kg",
                              value)
                changes[key] = tuple(self.mass(f"{where}.{key}", x) for x in value)
            else:
                changes[key] = self.mass(f"{where}.{key}", value)
        return changes

    def mass(self, fld: str, value: Any) -> float:
        if not is_finite(value):
            self.fail(fld, "a finite number", value)
        if value <= 0:
            what = "an inertia" if ".I_" in fld else "a mass" if ".m_" in fld else "a length"
            self.fail(fld, f"{what} > 0", value)
        return float(value)

    def corner(self, base: Scenario, nominal: Vehicle, plant: Vehicle, c: int, delay: float,
               sides: str, decay: float | None) -> Scenario:
        """Corner c as a quarter-car scenario: its road, PWM, noise and quarter cars."""
        name = CORNERS[c]
        left, rear = c % 2 == 0, c >= 2
        road: dict[str, float | int] = {**base.road, "delay": delay if rear else 0.0}
        if base.road_profile == "iso":
            road.update(track=0 if left else 1, track_width=plant.track)
            if decay is not None:
                road["coherence_decay"] = float(decay)
        elif sides != "both" and (sides == "left") != left:
            road["bump_count"] = 0  # this side's wheels roll on a level road
        pwm = dict(base.pwm)
        if pwm["mode"] in (1, 2):  # random and on/off: a sequence of the corner's own
            pwm["seed"] = int(pwm["seed"]) + c
        seed = int(base.plant["noise_seed"]) + c  # FullVehiclePlant's noise of corner c
        plant_params = plant.corner_params(c)
        # corner c's sensor chains: the quarter car's seeds 2 s + k moved by 2 c
        sensors = None if base.sensors is None else {
            name_: {**p, "noise_seed": int(p["noise_seed"]) + 2 * c}
            for name_, p in base.sensors.items()}
        return replace(
            base, name=f"{base.name}_{name}",
            description=f"{base.description} (the {name} corner as a quarter car)",
            road=road, pwm=pwm, sensors=sensors,
            plant={**base.plant, "noise_seed": seed, "m_s": plant_params.m_s,
                   "m_us": plant_params.m_us},
            params=nominal.corner_params(c), plant_params=plant_params)
