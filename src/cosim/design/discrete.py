"""Discrete-time a posteriori observer design at the sample time, by LMIs.

A rig samples its sensors every Ts (5 ms on the INOVE rig) and wants the force at the sample
it has just read. The filter of :mod:`cosim.design.record`'s discrete designs is

    x^-_k = Ad x^_(k-1) + Bd F_NL(x^_(k-1)) u',   x^_k = x^-_k + K (y_k - C x^-_k),

with Ad = e^(A Ts), Bd = int_0^Ts e^(A s) ds B, on the observer's model (eq 7 or a structure
of :mod:`cosim.design.observer_model`). Its error e_k = x_k - x^_k obeys

    e_(k+1) = (I - K C) Ad e_k + (I - K C) Bw w_k - K Dv v_(k+1),   z_k = c_F e_k,

where Bw Bw^T is the covariance of the process disturbances over one sample (road velocity,
F_ER model error, sensor offsets as white noise of the given intensities, integrated exactly:
Van Loan 1978) and Dv = diag(dC) the sensor noise. With a slack G and Y = G K every
condition is an LMI (the extended conditions of de Oliveira, Bernussou and Geromel 1999, each
with a Lyapunov matrix of its own): the discrete bounded-real lemma for the H-infinity norm
of w -> z, the observability-Gramian bound for its H2 norm (the RMS force error: what ESR
measures), and the disk |lambda| < e^(-decay Ts) for the decay (decay = 0: stability only,
which the H2 and H-infinity conditions already imply at the nominal model). ``method`` "h2"
minimises the H2 norm (for these weights that is the steady-state Kalman gain), "hinf" the
H-infinity norm, "mixed" the H2 norm under an H-infinity bound of ``mixed_bound`` times the
best one (when the H2 optimum meets the bound, it is the mixed optimum).

``robust_duty`` > 0 also asks for the decay at the vertex where the damper's slope is largest:
the error dynamics carry F_NL(x) u' - F_NL(x^) u' = rho J e with rho between 0 and f_c u'
(the tanh's slope times the duty), so the same gain makes the error decay at both ends of the
slope's range.

``predict_substep`` > 0 splits the prediction into M = ceil(Ts / predict_substep) sub-steps
of d = Ts / M, the nonlinear force evaluated anew at each (x <- e^(A d) x + Bd F_NL(x) u'), as
the HinfObserver FMU computes it; the error dynamics at slope rho are then
M(rho)^M with M(rho) = e^(A d) + rho Bd J. Held over a whole sample (M = 1) the damper's
slope at full duty (f_c a_vel = 880 N s/m on a 0.25 kg wheel) is integrated explicitly far
beyond its stability limit at 5 ms; sub-steps of 0.5 ms keep it inside.

``schedule_points`` N >= 2 makes a duty schedule: a gain at each duty u_k of N equally spaced
points over [0, 1], interpolated linearly on the duty u' in between. The gain of point k is
made for every slope the damper can have at that duty: its H2 / H-infinity conditions hold,
each with a Lyapunov matrix of its own, at the slopes 0 and f_c u_k, and the worst of them is
minimised. The verification checks the decay at eleven slopes over [0, f_c u] at every point
and at the midpoints between points (with the interpolated gain), and the norms at every
point's two slopes.

The LMIs are solved in coordinates where the Kalman filter's prior covariance is the identity
(a similarity by its Cholesky factor, which changes no norm or eigenvalue). A solution is
returned only after checks
independent of the solver: the eigenvalues of (I - K C) e^(A_v Ts) at every vertex, the
H-infinity norm of the error system with python-control (discrete, slycot), and its H2 norm
from a discrete Lyapunov equation.

This module makes the design (:func:`design_discrete`); the error system it is made on is
:mod:`cosim.design.discrete_system`'s, the LMIs :mod:`cosim.design.discrete_lmi`'s, the
checks :mod:`cosim.design.discrete_verify`'s. Their public names are importable from here.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from cosim.design.discrete_lmi import MARGIN, RETRIES, SCALING_MODEL_ERROR, design_gain
from cosim.design.discrete_system import (
    Vertex,
    closed_loop,
    disturbance_weights,
    error_system,
    expm_step,
    noise_std,
    point_vertices,
    prediction_map,
    process_input,
)
from cosim.design.discrete_verify import VERIFY_RTOL, VERIFY_SLOPES, norms, verify_discrete
from cosim.design.observer_model import ObserverModel, observer_model
from cosim.design.prediction import MAX_SUBSTEPS, schedule_duties, vertex_matrix
from cosim.design.record import ObserverDesign, solved_design
from cosim.design.settings import DesignSettings
from cosim.errors import DesignError
from cosim.vehicle.params import Parameters

__all__ = [
    "MARGIN",
    "MAX_SAMPLE_TIME",
    "MAX_SUBSTEPS",
    "RETRIES",
    "SCALING_MODEL_ERROR",
    "VERIFY_RTOL",
    "VERIFY_SLOPES",
    "ObserverDesign",
    "Vertex",
    "closed_loop",
    "design_discrete",
    "design_gain",
    "disturbance_weights",
    "error_system",
    "noise_std",
    "norms",
    "point_vertices",
    "prediction_map",
    "process_input",
    "schedule_duties",
    "verify_discrete",
    "vertex_matrix",
]

#: e^(A ts) on the balanced matrix, as the FMU computes it (the name the tests use).
_expm = expm_step
#: Largest sample time a design accepts, s.
MAX_SAMPLE_TIME = 0.1


def design_discrete(params: Parameters, settings: DesignSettings,
                    solver: str = "CLARABEL") -> ObserverDesign:
    """The discrete a posteriori design of ``settings`` (time = "discrete"), verified.

    Raises :class:`DesignError` with a one-line reason when the request is invalid or
    infeasible, the solver fails, or the solution fails verification.
    """
    s = replace(settings, time="discrete")
    _check_request(s)
    ts = s.sample_time
    model = observer_model(params, s.structure)
    start = time.perf_counter()
    duties = schedule_duties(s.schedule_points)
    gains, values, lyapunov, status = _solve_points(model, params, s, duties, solver)
    solve_time = time.perf_counter() - start
    poles = np.linalg.eigvals(closed_loop(model, ts * gains[0], ts, substep=s.predict_substep))
    gamma = float(max(values)) if s.method != "h2" else math.nan
    design = solved_design(gains[0], lyapunov[0],  # the first point's P (each has its own)
                           gamma, poles, solver, status, solve_time, params, s,
                           **_schedule(model, s, duties, gains, values))
    hinf, h2 = verify_discrete(design)
    return replace(design, hinf_norm=hinf, hinf_force=hinf, h2_force=h2)


def _check_request(s: DesignSettings) -> None:
    ts = s.sample_time
    if not (0.0 < ts <= MAX_SAMPLE_TIME):
        raise DesignError(f"sample_time must be in (0, {MAX_SAMPLE_TIME:g}] s for a discrete "
                          f"design, got {ts!r}")
    if s.predict_substep > 0.0 and ts / s.predict_substep > MAX_SUBSTEPS:
        raise DesignError(f"predict_substep = {s.predict_substep:g} s is below sample_time / "
                          f"{MAX_SUBSTEPS} (the FMU's most sub-steps)")


def _solve_points(model: ObserverModel, params: Parameters, s: DesignSettings,
                  duties: np.ndarray, solver: str
                  ) -> tuple[list[np.ndarray], list[float], list[np.ndarray], str]:
    """(gains L, values, P, the last solver status) of every schedule point's gain."""
    dv = noise_std(params)
    gains, values, lyapunov, status = [], [], [], "optimal"
    for u in duties:
        try:
            K, value, status, P = design_gain(model, dv, s, point_vertices(s, params, u),
                                              solver)
        except DesignError as exc:
            if len(duties) == 1:
                raise
            raise DesignError(f"duty schedule point u = {u:g}: {exc}") from None
        gains.append(K / s.sample_time)
        values.append(value)
        lyapunov.append(P)
    return gains, values, lyapunov, status


def _schedule(model: ObserverModel, s: DesignSettings, duties: np.ndarray,
              gains: list[np.ndarray], values: list[float]) -> dict[str, np.ndarray]:
    """The record's schedule fields: every point's duty, gain and gamma; empty for one gain."""
    if len(duties) < 2:
        return {"schedule_duty": np.zeros(0), "schedule_L": np.zeros((0, model.n, 2)),
                "schedule_gamma": np.zeros(0)}
    return {"schedule_duty": duties, "schedule_L": np.array(gains),
            "schedule_gamma": np.array(values) if s.method != "h2" else np.zeros(0)}
