"""The full-vehicle observer's design: one discrete a posteriori gain for the coupled car.

The LMIs are the quarter car's (:func:`cosim.design.discrete.design_gain`: hinf, h2 or mixed
at the sample time, the prediction in sub-steps with each damper's force evaluated anew) on
the car's model (:mod:`cosim.design.car_model`), whose four dampers each have a slope
rho_c of F_NL u' in [0, f_c u_max]. The car has no duty schedule: its one gain holds over
the whole box of slopes the quarter car's settings cover, up to u_max = 1 when they schedule
the quarter car over the duty (``schedule_points`` >= 2) or up to ``robust_duty`` (0: the
nominal model alone). The norms are asked at the nominal model (every slope 0, where the
damper's tanh saturates on a moving road); the decay at each corner of the box where the gain
of the previous solve fails, the worst first, in turn (constraint generation: one solve when
the nominal gain holds over the box, a few instead of one with 16 vertices otherwise).

The design is verified independently of the solver, and refused otherwise: every eigenvalue
of the error dynamics in |z| <= e^(-decay Ts) at the 16 corners of the box and at
VERIFY_SLOPES equal slopes along its diagonal, and the H-infinity norm within the LMIs'
gamma. A sensor set that leaves a force unobservable is refused first, with the reason.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import replace

import numpy as np

from cosim.design.car_model import (
    CarObserverModel,
    CarSensors,
    car_observer_model,
    unobservable_forces,
)
from cosim.design.car_record import CarObserverDesign
from cosim.design.discrete import (
    MAX_SAMPLE_TIME,
    MAX_SUBSTEPS,
    VERIFY_RTOL,
    VERIFY_SLOPES,
    Vertex,
    closed_loop,
    design_gain,
    norms,
    prediction_map,
    process_input,
)
from cosim.design.settings import DesignSettings
from cosim.errors import DesignError
from cosim.vehicle.car import Vehicle

#: Most solves of the decay's constraint generation (one per corner of the slope box).
MAX_ROUNDS = 16


def kalman_gain(cm: CarObserverModel, s: DesignSettings) -> np.ndarray:
    """The steady-state Kalman gain of the model at the sample time (the DARE, slopes 0,
    the settings' disturbance intensities): a baseline."""
    from scipy.linalg import solve_discrete_are

    ts = s.sample_time
    Ad = prediction_map(cm.model, ts)
    Bw = process_input(cm.model, s, ts)
    R = np.diag(cm.noise**2)
    P = solve_discrete_are(Ad.T, cm.model.C.T, Bw @ Bw.T + 1e-18 * np.eye(cm.n), R)
    C = cm.model.C
    return P @ C.T @ np.linalg.inv(C @ P @ C.T + R)


def duty_range(s: DesignSettings) -> float:
    """u_max of the slopes' box: 1 when the settings schedule the quarter car's gain over the
    duty, else robust_duty."""
    return 1.0 if s.schedule_points >= 2 else float(s.robust_duty)


def box_corners(f_c: float, u_max: float) -> list[tuple[float, ...]]:
    """The 16 corners of the slopes' box [0, f_c u_max]^4 (the nominal one first)."""
    return [tuple(b * f_c * u_max for b in bits)
            for bits in itertools.product((0, 1), repeat=4)]


def check_settings(s: DesignSettings) -> None:
    if s.time != "discrete":
        raise DesignError("the full-vehicle observer is a discrete design: time must be "
                          f"'discrete', got {s.time!r}")
    if not 0.0 < s.sample_time <= MAX_SAMPLE_TIME:
        raise DesignError(f"sample_time must be in (0, {MAX_SAMPLE_TIME:g}] s, got "
                          f"{s.sample_time!r}")
    if s.predict_substep > 0.0 and s.sample_time / s.predict_substep > MAX_SUBSTEPS:
        raise DesignError(f"predict_substep = {s.predict_substep:g} s is below sample_time / "
                          f"{MAX_SUBSTEPS} (the FMU's most sub-steps)")


def check_observable(vehicle: Vehicle, s: DesignSettings, sensors: CarSensors) -> None:
    """DesignError naming the forces a sensor set cannot observe, and why."""
    lost = unobservable_forces(vehicle, s.structure, sensors)
    if not lost:
        return
    why = ("the road's warp at rest moves no accelerometer or rate sensor: fit deflection "
           "sensors or keep the warp prior (warp_std > 0)") if not sensors.deflection \
        and not sensors.warp else "fit more accelerometers"
    raise DesignError(f"the sensors {', '.join(sensors.measurements())} leave "
                      f"{', '.join(lost)} unobservable ({why})")


def design_car_observer(vehicle: Vehicle, settings: DesignSettings,
                        sensors: CarSensors | None = None, solver: str = "CLARABEL"
                        ) -> CarObserverDesign:
    """The verified full-vehicle observer of ``vehicle`` for ``settings`` (discrete, the
    sample time resolved) and ``sensors`` (default: the four body and four wheel
    accelerometers with the warp prior), with the car's own weights where ``settings``
    give them (:meth:`DesignSettings.for_car`). Raises :class:`DesignError` with the
    reason."""
    sensors = sensors or CarSensors()
    s = settings.for_car()
    check_settings(s)
    check_observable(vehicle, s, sensors)
    cm = car_observer_model(vehicle, s.structure, sensors)
    u_max = duty_range(s)
    corners = box_corners(vehicle.params.f_c, u_max)
    vertices = [Vertex(corners[0], True)]
    start = time.perf_counter()
    for _ in range(MAX_ROUNDS):
        # an inaccurate optimum is taken to the verification (the car's LMIs are large:
        # each retry costs a full solve)
        K, value, status, _ = design_gain(cm.model, cm.noise, s, vertices, solver, retry=False)
        radii = {c: _radius(cm, K, s, c) for c in corners}
        worst = max(radii, key=lambda c: radii[c])
        if radii[worst] <= math.exp(-s.decay * s.sample_time) * (1.0 - 1e-9) or any(
                v.rho == worst for v in vertices):
            break
        vertices.append(Vertex(worst, False))
    design = CarObserverDesign(
        vehicle=vehicle, settings=s, sensors=sensors, K=np.asarray(K, dtype=float),
        gamma=float(value) if s.method != "h2" else math.nan, hinf_force=math.nan,
        h2_force=math.nan, radius=math.nan, u_max=u_max, solver=solver, solver_status=status,
        solve_time=time.perf_counter() - start)
    hinf, h2, radius = verify_car_design(design)
    return replace(design, hinf_force=hinf, h2_force=h2, radius=radius)


def _radius(cm: CarObserverModel, K: np.ndarray, s: DesignSettings,
            rho: tuple[float, ...]) -> float:
    A = closed_loop(cm.model, K, s.sample_time, substep=s.predict_substep, rho=rho)
    return float(np.abs(np.linalg.eigvals(A)).max())


def verify_car_design(design: CarObserverDesign) -> tuple[float, float, float]:
    """Check a design independently of the solver; return (hinf_force, h2_force, the
    largest |z|). Raises :class:`DesignError` naming what failed."""
    s = design.settings
    check_settings(s)
    check_observable(design.vehicle, s, design.sensors)
    cm = design.model()
    K = np.asarray(design.K, dtype=float)
    if K.shape != (cm.n, len(cm.measurements)) or not np.all(np.isfinite(K)):
        raise DesignError(f"design verification failed: K is not a finite "
                          f"{cm.n}x{len(cm.measurements)} matrix")
    r = math.exp(-s.decay * s.sample_time)
    top = design.vehicle.params.f_c * design.u_max
    slopes = box_corners(design.vehicle.params.f_c, design.u_max) + [
        (float(rho),) * 4 for rho in np.linspace(0.0, top, VERIFY_SLOPES)[1:-1]]
    worst = 0.0
    for rho in slopes:
        z = _radius(cm, K, s, rho)
        if z > r * (1.0 + VERIFY_RTOL):
            raise DesignError(
                f"design verification failed: eigenvalue with |z| = {z:.6g} > e^(-decay Ts) "
                f"= {r:.6g} at the slopes {', '.join(f'{x:.4g}' for x in rho)} N "
                f"(solver status {design.solver_status})")
        worst = max(worst, z)
    hinf, h2 = norms(cm.model, K, s, cm.noise, [Vertex((0.0,) * 4, True)])
    if s.method != "h2" and not hinf <= design.gamma * (1.0 + VERIFY_RTOL) + 1e-12:
        raise DesignError(f"design verification failed: H-infinity norm {hinf:.6g} > gamma "
                          f"= {design.gamma:.6g} (solver status {design.solver_status})")
    return hinf, h2, worst
