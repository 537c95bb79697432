"""The 1:5 car of the FullVehiclePlant FMU: four corners, each the paper's quarter car.

The default values are the shipped parameter file's ``[car]`` (:mod:`cosim.vehicle.carfile`,
where each names its source; the FMUs' parameter defaults are the same): Table 1 for every
corner, a wheelbase, track and inertias chosen for a 1:5 passenger car. Corners are named
``fl``, ``fr``, ``rl``, ``rr``; axes follow ISO 8855 (x forward, y left, z up).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from cosim.errors import CosimUserError
from cosim.vehicle.params import PLAUSIBLE, Parameters

#: The corners in the FMU's order: front left, front right, rear left, rear right.
CORNERS = ("fl", "fr", "rl", "rr")
#: Geometry parameters of the FMU (m, m, kg m^2, kg m^2).
GEOMETRY = ("wheelbase", "track", "I_xx", "I_yy")
#: Plausible geometry (chosen: a 1:100 model to a long truck; inertias over the same span),
#: SI units; the corner masses take Table 1's plausibility (cosim.vehicle.params.PLAUSIBLE).
GEOMETRY_PLAUSIBLE = {"wheelbase": (0.01, 100.0), "track": (0.01, 100.0),
                      "I_xx": (1e-6, 1e7), "I_yy": (1e-6, 1e7)}
#: Table 1 values every corner shares in the FMU (one parameter each).
SHARED = ("k_s", "k_t", "k_0", "c_0", "a_vel", "a_disp", "f_c", "tau")


class VehicleError(CosimUserError, ValueError):
    """The car's parameters are inconsistent; the message names the parameter."""


@dataclass(frozen=True)
class Vehicle:
    """The car: Table 1's shared values, per-corner masses, geometry (SI units)."""

    params: Parameters  # Table 1: k_s, k_t and the damper of every corner (m_s, m_us unused)
    m_s: tuple[float, float, float, float]  # kg, static load over g of each corner
    m_us: tuple[float, float, float, float]  # kg, unsprung mass of each corner
    wheelbase: float  # m
    track: float  # m
    I_xx: float  # kg m^2, roll inertia about the centre of gravity
    I_yy: float  # kg m^2, pitch inertia about the centre of gravity

    def __post_init__(self) -> None:
        for name, values in (("m_s", self.m_s), ("m_us", self.m_us)):
            for c, v in zip(CORNERS, values, strict=True):
                if not (math.isfinite(v) and v > 0.0):
                    raise VehicleError(f"{name}_{c} = {v!r}: a corner mass must be > 0")
                _plausible(f"{name}_{c}", v, PLAUSIBLE[name], "kg")
        for name in GEOMETRY:
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                what = "an inertia" if name.startswith("I_") else "a length"
                raise VehicleError(f"{name} = {v!r}: {what} must be > 0")
            _plausible(name, v, GEOMETRY_PLAUSIBLE[name],
                       "kg m2" if name.startswith("I_") else "m")

    @property
    def mass(self) -> float:
        """kg, the body's mass (the sum of the corner loads)."""
        return float(sum(self.m_s))

    def corner_params(self, corner: int | str) -> Parameters:
        """The quarter car of one corner: Table 1 with that corner's masses (what its QoV
        observer is designed for)."""
        c = CORNERS.index(corner) if isinstance(corner, str) else corner
        return replace(self.params, m_s=self.m_s[c], m_us=self.m_us[c])

    def positions(self) -> tuple[np.ndarray, np.ndarray]:
        """(x, y) of the four damper points from the centre of gravity, m: x forward, y left.

        The static corner loads place the centre of gravity (the FMU's rule): a = wheelbase
        (m_rl + m_rr) / M behind the front axle, (track / 2) (m_fl + m_rl - m_fr - m_rr) / M
        left of the centreline.
        """
        m = self.m_s
        a = self.wheelbase * (m[2] + m[3]) / self.mass
        ycg = 0.5 * self.track * (m[0] + m[2] - m[1] - m[3]) / self.mass
        x = np.array([a, a, a - self.wheelbase, a - self.wheelbase])
        y = np.array([0.5, -0.5, 0.5, -0.5]) * self.track - ycg
        return x, y

    def fmu_parameters(self) -> dict[str, float]:
        """FullVehiclePlant's parameters of this car."""
        out: dict[str, float] = {name: getattr(self.params, name) for name in SHARED}
        for c, corner in enumerate(CORNERS):
            out[f"m_s_{corner}"] = self.m_s[c]
            out[f"m_us_{corner}"] = self.m_us[c]
        out.update({name: getattr(self, name) for name in GEOMETRY})
        return out

    def mobility(self) -> np.ndarray:
        """G with acc_s = G F: the body's acceleration at each damper point per unit upward
        force at each (1/kg), G_ij = 1/M + x_i x_j / I_yy + y_i y_j / I_xx. A quarter car of
        corner i has 1 / m_s,i on the diagonal and nothing off it."""
        x, y = self.positions()
        return 1.0 / self.mass + np.outer(x, x) / self.I_yy + np.outer(y, y) / self.I_xx


def _plausible(name: str, value: float, limits: tuple[float, float], unit: str) -> None:
    lo, hi = limits
    if not lo <= value <= hi:
        raise VehicleError(f"{name} = {value:g} is implausible: outside [{lo:g}, {hi:g}] {unit}")


def default_vehicle(params: Parameters | None = None, **changes: Any) -> Vehicle:
    """The shipped parameter file's car ([car], the FMUs' defaults) on Table 1 ``params``
    (the shipped set by default), with ``changes`` (``wheelbase=0.6``, ``m_s=(...)``, ...)."""
    from cosim.vehicle.carfile import load_car

    car = load_car()
    values: dict[str, Any] = {
        "params": params if params is not None else car.params,
        "m_s": car.m_s, "m_us": car.m_us, **{name: getattr(car, name) for name in GEOMETRY},
    }
    unknown = set(changes) - set(values)
    if unknown:
        raise VehicleError(f"unknown vehicle parameters {sorted(unknown)}; known: "
                           f"{sorted(values)}")
    values.update(changes)
    return Vehicle(**values)
