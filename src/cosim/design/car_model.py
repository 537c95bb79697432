"""The full-vehicle observer's model: the 7-DOF car with four ER dampers, as one linear system
with four nonlinear inputs F_NL,c(x) u'_c (the :class:`~cosim.design.observer_model.
ObserverModel` of a car).

State vector (n = 19, then the options):

- ``z_def_<c>`` (4): the suspension deflections, m;
- ``dz_b``, ``dtheta``, ``dphi``: the body's heave rate at the centre of gravity (m/s) and its
  pitch and roll rates (rad/s; theta positive nose down, phi right side down, ISO 8855 axes
  as FullVehiclePlant);
- ``t_def_<c>`` (4): the tyre deflections z_us - z_r, m;
- ``dz_us_<c>`` (4): the wheels' velocities, m/s;
- ``F_ER_<c>`` (4): the ER forces, N, each lagging F_NL u' by tau (eq 4), or by the short
  force lag when tau lags the field (``damper_lag = "field"``);
- with the anti-alias filter: two states per accelerometer (``f_<meas>``, ``df_<meas>``);
- with sensor offsets: one random-walk state per accelerometer (``b_<meas>``).

Only deflections and rates are states, as in the quarter car: the car's absolute heave and
angles do not enter its forces. The body point above corner c at (x_c, y_c) from the centre
of gravity moves at dz_b - x_c dtheta + y_c dphi; the suspension force on the body there is
-(k_s + k_0) z_def - c_0 dz_def - F_ER (eq 2 and the spring).

Measurements (:class:`CarSensors`): the production layout of four body-corner and four wheel
accelerometers (always), optionally an IMU's pitch and roll rates and four deflection
sensors. Without deflection sensors one *warp* mode is unobservable from any motion sensor:
deflections in the pattern (+, -, -, +) at rest, the body's forces cancelling, the wheels at
rest on their tyres (every acceleration and rate is zero). The model then carries the prior
that the road's warp is zero on average, as a pseudo-measurement ``warp`` = 0 of
(z_def_fl - z_def_fr - z_def_rl + z_def_rr) / 4 with std ``warp_std``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from cosim.design.observer_model import ObserverModel
from cosim.design.structure import ObserverStructure
from cosim.errors import ParameterError
from cosim.vehicle.car import CORNERS, Vehicle

#: Default std of the IMU's rate channels, rad/s (chosen: a MEMS gyro's noise density of
#: 0.01 deg/s/sqrt(Hz) at 1 kHz, about 5e-3 rad/s, rounded up).
DEFAULT_RATE_STD = 0.01
#: Default std of a deflection sensor, m (chosen: a linear potentiometer's 0.01 mm).
DEFAULT_DEFLECTION_STD = 1e-5
#: Default std of the warp pseudo-measurement, m (chosen: a road warp of 10 mm, ten times the
#: deflections' RMS on the shipped roads: the prior pins the static warp, nothing faster).
DEFAULT_WARP_STD = 0.01
#: The warp pattern of the deflections (fl, fr, rl, rr), over 4.
WARP = (0.25, -0.25, -0.25, 0.25)
BODY_STATES = ("dz_b", "dtheta", "dphi")


@dataclass(frozen=True)
class CarSensors:
    """The full-vehicle observer's measurements beyond the four body and four wheel
    accelerometers (whose noise std is Table 1's dC, eq 7)."""

    imu: bool = False  # pitch and roll rates, rad/s
    deflection: bool = False  # four suspension-deflection sensors, m
    rate_std: float = DEFAULT_RATE_STD  # rad/s
    deflection_std: float = DEFAULT_DEFLECTION_STD  # m
    warp_std: float = DEFAULT_WARP_STD  # m, 0: no warp prior (without deflection sensors)
    acc_s: tuple[bool, bool, bool, bool] = (True, True, True, True)  # fitted body sensors
    acc_us: tuple[bool, bool, bool, bool] = (True, True, True, True)  # fitted wheel sensors

    def __post_init__(self) -> None:
        for name in ("rate_std", "deflection_std"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0.0):
                raise ParameterError(f"{name} must be a finite number > 0, got {v!r}")
        w = self.warp_std
        if not (isinstance(w, int | float) and math.isfinite(w) and w >= 0.0):
            raise ParameterError(f"warp_std must be a finite number >= 0 (0: no warp prior), "
                                 f"got {w!r}")
        for name in ("acc_s", "acc_us"):
            v = getattr(self, name)
            if len(v) != 4 or not all(isinstance(b, bool) for b in v):
                raise ParameterError(f"{name} must be 4 booleans (fl, fr, rl, rr), got {v!r}")

    @property
    def warp(self) -> bool:
        """True when the model carries the warp pseudo-measurement."""
        return not self.deflection and self.warp_std > 0.0

    def measurements(self) -> tuple[str, ...]:
        """The measurement channels, in the order of C's rows."""
        names = [f"acc_s_{c}" for c, on in zip(CORNERS, self.acc_s, strict=True) if on]
        names += [f"acc_us_{c}" for c, on in zip(CORNERS, self.acc_us, strict=True) if on]
        if self.imu:
            names += ["rate_pitch", "rate_roll"]
        if self.deflection:
            names += [f"z_def_{c}" for c in CORNERS]
        if self.warp:
            names.append("warp")
        return tuple(names)

    def accelerometers(self) -> tuple[str, ...]:
        """The channels read through the anti-alias filter and offset by a bias."""
        return tuple(m for m in self.measurements() if m.startswith("acc_"))

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["acc_s"], d["acc_us"] = list(self.acc_s), list(self.acc_us)
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CarSensors:
        return cls(**{**data, "acc_s": tuple(data["acc_s"]), "acc_us": tuple(data["acc_us"])})


@dataclass(frozen=True)
class CarObserverModel:
    """The car's :class:`ObserverModel` (B, cF and J with a column / row per corner), its
    measurement channels and their noise std."""

    model: ObserverModel
    measurements: tuple[str, ...]
    noise: np.ndarray  # std of each measurement (m/s2, rad/s, m)

    @property
    def n(self) -> int:
        return self.model.n


def state_names(s: ObserverStructure, sensors: CarSensors) -> tuple[str, ...]:
    """The car observer's states for structure ``s`` and ``sensors``, in order."""
    names = [f"z_def_{c}" for c in CORNERS] + list(BODY_STATES)
    names += [f"t_def_{c}" for c in CORNERS] + [f"dz_us_{c}" for c in CORNERS]
    names += [f"F_ER_{c}" for c in CORNERS]
    acc = sensors.accelerometers()
    if s.filter:
        names += [f"{p}_{m}" for m in acc for p in ("f", "df")]
    if s.bias_states:
        names += [f"b_{m}" for m in acc]
    return tuple(names)


def car_observer_model(vehicle: Vehicle, s: ObserverStructure | None = None,
                       sensors: CarSensors | None = None) -> CarObserverModel:
    """The car observer's model of ``vehicle`` (its nominal Table 1 and geometry)."""
    s = s or ObserverStructure()
    sensors = sensors or CarSensors()
    p = vehicle.params
    names = state_names(s, sensors)
    n, n0 = len(names), 19
    iz, ib, it, iu, ie = 0, 4, 7, 11, 15
    x, y = vehicle.positions()
    ks0 = p.k_s + p.k_0
    unit = np.eye(n)

    def dz_s(c: int) -> np.ndarray:  # velocity of the body point above corner c
        return unit[ib] - x[c] * unit[ib + 1] + y[c] * unit[ib + 2]

    def dz_def(c: int) -> np.ndarray:
        return dz_s(c) - unit[iu + c]

    def strut(c: int) -> np.ndarray:  # the suspension's force on the wheel, up (N)
        return ks0 * unit[iz + c] + p.c_0 * dz_def(c) + unit[ie + c]

    tau_f = s.force_lag if s.damper_lag == "field" else p.tau
    A = np.zeros((n, n))
    on_body = [-strut(c) for c in range(4)]
    A[ib] = sum(on_body) / vehicle.mass
    A[ib + 1] = -sum(x[c] * on_body[c] for c in range(4)) / vehicle.I_yy
    A[ib + 2] = sum(y[c] * on_body[c] for c in range(4)) / vehicle.I_xx
    for c in range(4):
        A[iz + c] = dz_def(c)
        A[it + c, iu + c] = 1.0
        A[iu + c] = (strut(c) - p.k_t * unit[it + c]) / vehicle.m_us[c]
        A[ie + c, ie + c] = -1.0 / tau_f
    rows = {f"acc_s_{c}": A[ib] - x[k] * A[ib + 1] + y[k] * A[ib + 2]
            for k, c in enumerate(CORNERS)}
    rows.update({f"acc_us_{c}": A[iu + k].copy() for k, c in enumerate(CORNERS)})
    rows.update(rate_pitch=unit[ib + 1], rate_roll=unit[ib + 2],
                warp=np.asarray(WARP) @ unit[iz:iz + 4])
    rows.update({f"z_def_{c}": unit[iz + k] for k, c in enumerate(CORNERS)})
    noise = {"rate_pitch": sensors.rate_std, "rate_roll": sensors.rate_std,
             "warp": sensors.warp_std,
             **{f"z_def_{c}": sensors.deflection_std for c in CORNERS},
             **{f"acc_s_{c}": p.dC[0] for c in CORNERS},
             **{f"acc_us_{c}": p.dC[1] for c in CORNERS}}
    meas = sensors.measurements()
    C = np.zeros((len(meas), n))
    index = {name: k for k, name in enumerate(names)}
    w = 2.0 * math.pi * s.filter_cutoff
    for k, m in enumerate(meas):
        if s.filter and m.startswith("acc_"):
            f = index[f"f_{m}"]
            A[f, f + 1] = 1.0
            A[f + 1, :n0] = w * w * rows[m][:n0]
            A[f + 1, f] = -w * w
            A[f + 1, f + 1] = -2.0 * s.filter_damping * w
            C[k, f] = 1.0
        else:
            C[k] = rows[m]
        if s.bias_states and m.startswith("acc_"):
            C[k, index[f"b_{m}"]] = 1.0
    B = np.zeros((n, 4))
    cF = np.zeros((4, n))
    J = np.zeros((4, n))
    for c in range(4):
        B[ie + c, c] = 1.0 / tau_f
        cF[c] = p.k_0 * unit[iz + c] + p.c_0 * dz_def(c) + unit[ie + c]
        J[c] = p.a_disp * unit[iz + c] + p.a_vel * dz_def(c)
    dist = [f"road_{c}" for c in CORNERS] + [f"model_error_{c}" for c in CORNERS]
    cols = [-unit[it + c] for c in range(4)] + [unit[ie + c] for c in range(4)]
    if s.bias_states:
        acc = sensors.accelerometers()
        dist += [f"bias_{m}" for m in acc]
        cols += [unit[index[f"b_{m}"]] for m in acc]
    G = np.column_stack(cols)
    model = ObserverModel(A=A, B=B, G=G, C=C, cF=cF, J=J, states=names,
                          disturbances=tuple(dist), tau_f=tau_f)
    return CarObserverModel(model=model, measurements=meas,
                            noise=np.array([noise[m] for m in meas]))


#: Relative singular value below which a mode counts as unobservable (the PBH test on the
#: scaled model): the production layout's is about 1e-5, an unobservable mode's about 1e-16;
#: with two or three accelerometers some ER-force combinations fall to 1e-9, a gain that
#: observes them would amplify the noise by as much.
OBSERVABLE_RTOL = 1e-8


def scaled(cm: CarObserverModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, C, cF) in states scaled to a common size (m = 1 mm, m/s and rad/s = 10 mm/s,
    N = 1 N: the magnitudes on the shipped roads), each row of C of unit norm (the
    FullVehicleObserver FMU's test scales the same way)."""
    size = {"z": 1e-3, "t": 1e-3, "d": 1e-2, "F": 1.0, "f": 1.0, "b": 1.0}
    d = np.array([size.get(name[0], 1.0) for name in cm.model.states])
    A = cm.model.A * d[None, :] / d[:, None]
    C = cm.model.C * d[None, :]
    C = C / np.linalg.norm(C, axis=1, keepdims=True)
    return A, C, cm.model.cF * d[None, :]


def unobservable_forces(vehicle: Vehicle, s: ObserverStructure | None = None,
                        sensors: CarSensors | None = None) -> list[str]:
    """The damper forces F_D_<c> an unobservable mode moves (the PBH test at every
    eigenvalue of A): [] when the sensors observe every force.

    The test runs on the model without its anti-alias filters and offsets: a filter without
    zeros in series keeps every mode of the car observable, and an offset is told apart from
    the car, whose accelerations vanish at rest; the filters' fast modes would only blur the
    rank decisions. The unobservable modes found in practice are the warp at rest
    (eigenvalue 0, without deflection sensors or the warp prior) and, with few sensors,
    combinations of the ER forces (eigenvalue -1 / tau_f)."""
    s = s or ObserverStructure()
    base = ObserverStructure(damper_lag=s.damper_lag, force_lag=s.force_lag)
    cm = car_observer_model(vehicle, base, sensors)
    A, C, cF = scaled(cm)
    n = A.shape[0]
    hit: set[int] = set()
    for lam in np.linalg.eigvals(A):
        M = np.vstack([A - lam * np.eye(n), C])
        _, sv, vh = np.linalg.svd(M)
        scale = np.linalg.norm(M, 2)
        for k in np.flatnonzero(sv < OBSERVABLE_RTOL * scale):
            f = np.abs(cF @ vh[k].conj())
            hit.update(int(c) for c in np.flatnonzero(f > 1e-6 * np.linalg.norm(cF, axis=1)))
    return [f"F_D_{CORNERS[c]}" for c in sorted(hit)]


def all_state_names() -> tuple[str, ...]:
    """Every state the FullVehicleObserver FMU declares a gain row for (filter and offset
    states of every accelerometer), in the order of :func:`state_names`."""
    return state_names(ObserverStructure(filter_cutoff=1.0, bias_states=True), CarSensors())


def all_measurement_names() -> tuple[str, ...]:
    """Every measurement the FMU declares a gain column for, in the order of
    :meth:`CarSensors.measurements` (deflections and the warp prior are alternatives)."""
    return (*CarSensors(imu=True, deflection=True).measurements(), "warp")


def gain_name(state: str, measurement: str) -> str:
    """The FMU parameter of the gain from ``measurement`` to ``state``."""
    return f"K_{state}_{measurement}"
