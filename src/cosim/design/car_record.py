"""The verified full-vehicle observer design record and its exact JSON round trip.

A design is made by :mod:`cosim.design.car`: the car (its Table 1 and
geometry), the design settings, the sensors and the discrete gain K, with the norms and the
largest error eigenvalue its verification found. The record gives the FullVehicleObserver
FMU's parameters; one read back is verified again, and refused if it fails.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cosim.design.car_model import (
    CarObserverModel,
    CarSensors,
    all_measurement_names,
    all_state_names,
    car_observer_model,
    gain_name,
)
from cosim.design.record import JsonRecord
from cosim.design.settings import DesignSettings, settings_from
from cosim.errors import RecordError
from cosim.vehicle.car import CORNERS, GEOMETRY, Vehicle
from cosim.vehicle.params import Parameters

#: The record's format name and version.
RECORD_FORMAT = "cosim-car-observer-design"
RECORD_VERSION = 1


@dataclass(frozen=True)
class CarObserverDesign(JsonRecord):
    """A verified full-vehicle observer design."""

    WHAT = "car observer design record"

    vehicle: Vehicle  # the car the gain is made for (its nominal Table 1 and geometry)
    settings: DesignSettings  # discrete, sample_time resolved
    sensors: CarSensors
    K: np.ndarray  # n x m discrete gain, x^ += K (y - C x^-)
    gamma: float  # H-infinity bound of the LMIs (nan for h2)
    hinf_force: float  # H-infinity norm from the disturbances to the four force errors
    h2_force: float  # N, RMS of the four force errors together for the design's noise model
    radius: float  # largest |z| of the error dynamics over the verified slopes
    u_max: float  # the duty up to which the slopes' box reaches
    solver: str
    solver_status: str
    solve_time: float  # s
    verified: bool = field(default=True)

    def __post_init__(self) -> None:
        self.K.setflags(write=False)

    @property
    def sample_time(self) -> float:
        return self.settings.sample_time

    def model(self) -> CarObserverModel:
        """The observer's model of this design."""
        return car_observer_model(self.vehicle, self.settings.structure, self.sensors)

    def gains(self) -> dict[str, float]:
        """The FMU's K_<state>_<measurement> parameters (every declared one: 0 where this
        design has no such state or measurement)."""
        return gain_parameters(self.model(), self.K)

    def fmu_parameters(self) -> dict[str, float | int]:
        """The FullVehicleObserver's parameters of this design."""
        return fmu_parameters(self.vehicle, self.settings, self.sensors, self.K)

    def to_dict(self) -> dict[str, Any]:
        cm = self.model()
        return {
            "format": RECORD_FORMAT, "version": RECORD_VERSION,
            "vehicle": vehicle_to_dict(self.vehicle),
            "settings": self.settings.to_dict(),
            "sensors": self.sensors.to_dict(),
            "states": list(cm.model.states), "measurements": list(cm.measurements),
            "K": self.K.tolist(),
            "gamma": None if math.isnan(self.gamma) else self.gamma,
            "hinf_force": self.hinf_force, "h2_force": self.h2_force, "radius": self.radius,
            "u_max": self.u_max, "solver": self.solver, "solver_status": self.solver_status,
            "solve_time": self.solve_time, "verified": self.verified,
        }

    @classmethod
    def _read(cls, data: Any, source: str) -> CarObserverDesign:
        return _parse(data, source)

    def _check(self) -> None:
        from cosim.design.car import verify_car_design

        verify_car_design(self)


def gain_parameters(cm: CarObserverModel, K: np.ndarray) -> dict[str, float]:
    """Every K_<state>_<measurement> the FMU declares: K's entries, 0 for the others."""
    out = {gain_name(s, m): 0.0 for s in all_state_names() for m in all_measurement_names()}
    for i, s in enumerate(cm.model.states):
        for j, m in enumerate(cm.measurements):
            out[gain_name(s, m)] = float(K[i, j])
    return out


def fmu_parameters(v: Vehicle, s: DesignSettings, se: CarSensors, K: np.ndarray
                   ) -> dict[str, float | int]:
    """The FullVehicleObserver's parameters of the gain K for car ``v``, settings ``s``
    (sample time resolved) and sensors ``se``."""
    p = v.params
    x, y = v.positions()
    cm = car_observer_model(v, s.structure, se)
    return {
        **{k: float(getattr(p, k)) for k in ("k_s", "k_t", "k_0", "c_0", "a_vel", "a_disp",
                                              "f_c", "tau")},
        **{k: float(getattr(v, k)) for k in GEOMETRY},
        **{f"m_s_{c}": float(v.m_s[k]) for k, c in enumerate(CORNERS)},
        **{f"m_us_{c}": float(v.m_us[k]) for k, c in enumerate(CORNERS)},
        **{f"x_{c}": float(x[k]) for k, c in enumerate(CORNERS)},
        **{f"y_{c}": float(y[k]) for k, c in enumerate(CORNERS)},
        **s.structure.fmu_parameters(),
        "imu": int(se.imu), "deflection": int(se.deflection), "warp_prior": int(se.warp),
        **{f"acc_s_fitted_{c}": int(se.acc_s[k]) for k, c in enumerate(CORNERS)},
        **{f"acc_us_fitted_{c}": int(se.acc_us[k]) for k, c in enumerate(CORNERS)},
        "design_step": float(s.sample_time),
        "predict_substep": float(s.predict_substep),
        **gain_parameters(cm, K),
    }


def vehicle_to_dict(v: Vehicle) -> dict[str, Any]:
    return {"params": v.params.to_dict(), "m_s": list(v.m_s), "m_us": list(v.m_us),
            **{k: getattr(v, k) for k in GEOMETRY}}


def vehicle_from_dict(d: dict[str, Any], source: str) -> Vehicle:
    return Vehicle(params=Parameters.from_dict(d["params"], source),
                   m_s=tuple(float(x) for x in d["m_s"]),  # type: ignore[arg-type]
                   m_us=tuple(float(x) for x in d["m_us"]),  # type: ignore[arg-type]
                   **{k: float(d[k]) for k in GEOMETRY})


def _parse(data: Any, source: str) -> CarObserverDesign:
    if not isinstance(data, dict) or data.get("format") != RECORD_FORMAT:
        raise RecordError(f"{source}: not a car observer design record (field format is not "
                          f"{RECORD_FORMAT!r})")
    if data.get("version") != RECORD_VERSION:
        raise RecordError(f"{source}: unsupported car observer design record version "
                          f"{data.get('version')!r}")
    try:
        design = CarObserverDesign(
            vehicle=vehicle_from_dict(data["vehicle"], source),
            settings=settings_from(dict(data["settings"])),
            sensors=CarSensors.from_dict(dict(data["sensors"])),
            K=np.array(data["K"], dtype=float),
            gamma=math.nan if data["gamma"] is None else float(data["gamma"]),
            hinf_force=float(data["hinf_force"]), h2_force=float(data["h2_force"]),
            radius=float(data["radius"]), u_max=float(data["u_max"]),
            solver=str(data["solver"]), solver_status=str(data["solver_status"]),
            solve_time=float(data["solve_time"]), verified=bool(data["verified"]))
    except KeyError as exc:
        raise RecordError(f"{source}: car observer design record has no field {exc}") from None
    except (TypeError, ValueError, AttributeError, OverflowError) as exc:
        raise RecordError(f"{source}: malformed car observer design record ({exc})") from None
    cm = design.model()
    if (list(data.get("states", [])) != list(cm.model.states)
            or list(data.get("measurements", [])) != list(cm.measurements)):
        raise RecordError(f"{source}: the record's states or measurements are not those of "
                          "its settings and sensors")
    if design.K.shape != (cm.n, len(cm.measurements)) or not np.all(np.isfinite(design.K)):
        raise RecordError(f"{source}: field K must be a finite {cm.n}x{len(cm.measurements)} "
                          "matrix")
    return design
