"""The discrete design's checks, independent of the solver: the decay at every slope vertex
(or over a duty schedule's slopes), the H-infinity norm of the error system (slycot) within
gamma, and its H2 norm (a discrete Lyapunov equation).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy.linalg import solve_discrete_lyapunov

from cosim.design.discrete_system import (
    ErrorMatrices,
    Vertex,
    closed_loop,
    closed_loop_matrices,
    noise_std,
    point_vertices,
)
from cosim.design.observer_model import ObserverModel, observer_model
from cosim.design.prediction import schedule_duties
from cosim.design.record import ObserverDesign
from cosim.design.settings import DesignSettings
from cosim.errors import DesignError

#: Relative tolerance of the verification.
VERIFY_RTOL = 1e-6
#: Slopes per point (and per midpoint) at which a schedule's decay is verified.
VERIFY_SLOPES = 11


def worst_hinf(model: ObserverModel, K: np.ndarray, s: DesignSettings, dv: np.ndarray,
                vertices: list[Vertex]) -> float:
    return max(discrete_hinf(closed_loop_matrices(model, K, s, dv, v.rho))
               for v in vertices if v.performance)


def norms(model: ObserverModel, K: np.ndarray, s: DesignSettings, dv: np.ndarray,
          vertices: list[Vertex]) -> tuple[float, float]:
    """The worst H-infinity and H2 norms of the force error over the performance vertices."""
    hinf = h2 = 0.0
    for v in vertices:
        if not v.performance:
            continue
        sys_ = closed_loop_matrices(model, K, s, dv, v.rho)
        hinf = max(hinf, discrete_hinf(sys_))
        with warnings.catch_warnings():  # slow offset modes: an ill-conditioned solve
            warnings.simplefilter("ignore")
            Wo = solve_discrete_lyapunov(sys_.A.T, sys_.C.T @ sys_.C)
        h2 = max(h2, float(math.sqrt(max(float(np.trace(sys_.B.T @ Wo @ sys_.B)), 0.0))))
    return hinf, h2


def verify_discrete(design: ObserverDesign) -> tuple[float, float]:
    """Check a discrete design independently of the solver; return (hinf_force, h2_force).

    One gain: every eigenvalue of (I - K C) Phi, at the nominal model and at the slope vertex
    of ``robust_duty``, must lie in |z| <= e^(-decay Ts); for "hinf" and "mixed" the
    H-infinity norm must not exceed gamma (relative tolerance VERIFY_RTOL). A duty schedule:
    the same decay at VERIFY_SLOPES slopes over [0, f_c u] at each point and at each midpoint
    (the interpolated gain), and the norms at every point's vertices within its gamma. Phi is
    the prediction map of the design's sub-steps.
    """
    s = design.settings
    ts = design.sample_time
    model = observer_model(design.params, s.structure)
    L = np.asarray(design.L, dtype=float)
    if L.shape != (model.n, 2) or not np.all(np.isfinite(L)):
        raise DesignError(f"design verification failed: L is not a finite {model.n}x2 matrix")
    if not ts > 0.0:
        raise DesignError("design verification failed: a discrete design needs sample_time > 0")
    r = math.exp(-s.decay * ts)
    if s.schedule_points >= 2:
        return _verify_schedule(design, model, r)
    for v in point_vertices(s, design.params, 0.0):
        _check_decay(design, model, ts * L, v.rho, r, "")
    hinf, h2 = norms(model, ts * L, s, noise_std(design.params), [Vertex(0.0, True)])
    if s.method in ("hinf", "mixed") and not hinf <= design.gamma * (1.0 + VERIFY_RTOL) + 1e-12:
        raise DesignError(
            f"design verification failed: H-infinity norm {hinf:.6g} > gamma = "
            f"{design.gamma:.6g} (solver status {design.solver_status})")
    return hinf, h2


def _check_decay(design: ObserverDesign, model: ObserverModel, K: np.ndarray, rho: float,
                 r: float, where: str) -> None:
    s = design.settings
    A = closed_loop(model, K, s.sample_time, substep=s.predict_substep, rho=rho)
    worst = float(np.abs(np.linalg.eigvals(A)).max())
    if worst > r * (1.0 + VERIFY_RTOL):
        raise DesignError(
            f"design verification failed: eigenvalue with |z| = {worst:.6g} > e^(-decay Ts) "
            f"= {r:.6g}{where} (solver status {design.solver_status})")


def _verify_schedule(design: ObserverDesign, model: ObserverModel, r: float
                     ) -> tuple[float, float]:
    s, p = design.settings, design.params
    ts = s.sample_time
    duties = schedule_duties(s.schedule_points)
    gains = np.asarray(design.schedule_L, dtype=float)
    if (gains.shape != (len(duties), model.n, 2) or not np.all(np.isfinite(gains))
            or not np.array_equal(np.asarray(design.schedule_duty), duties)
            or not np.array_equal(gains[0], np.asarray(design.L))):
        raise DesignError(f"design verification failed: the duty schedule is not "
                          f"{len(duties)} finite {model.n}x2 gains at the duties {list(duties)}")
    gammas = np.asarray(design.schedule_gamma, dtype=float)
    if s.method != "h2" and gammas.shape != duties.shape:
        raise DesignError("design verification failed: the schedule has no gamma per point")
    hinf = h2 = 0.0
    for k, u in enumerate(duties):
        K = ts * gains[k]
        for rho in np.linspace(0.0, u * p.f_c, VERIFY_SLOPES):
            _check_decay(design, model, K, float(rho), r, f" at duty {u:g}, slope {rho:.4g} N")
        if k + 1 < len(duties):  # the interpolated gain halfway to the next point
            um = 0.5 * (u + duties[k + 1])
            Km = 0.5 * ts * (gains[k] + gains[k + 1])
            for rho in np.linspace(0.0, um * p.f_c, VERIFY_SLOPES):
                _check_decay(design, model, Km, float(rho), r,
                             f" at duty {um:g} (interpolated), slope {rho:.4g} N")
        hk, h2k = norms(model, K, s, noise_std(p), point_vertices(s, p, float(u)))
        if s.method != "h2" and not hk <= gammas[k] * (1.0 + VERIFY_RTOL) + 1e-12:
            raise DesignError(
                f"design verification failed: H-infinity norm {hk:.6g} > gamma = "
                f"{gammas[k]:.6g} at duty {u:g} (solver status {design.solver_status})")
        hinf, h2 = max(hinf, hk), max(h2, h2k)
    return hinf, h2


def discrete_hinf(m: ErrorMatrices) -> float:
    """H-infinity norm of a stable discrete system by slycot's ab13dd (as python-control's
    system_norm calls it, without importing python-control)."""
    from slycot import ab13dd

    if np.any(np.abs(np.linalg.eigvals(m.A)) >= 1.0 - 1e-12):
        return math.inf
    n, k, p = m.A.shape[0], m.B.shape[1], m.C.shape[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for tol in (1e-12, 1e-6):
            try:
                gpeak, _ = ab13dd("D", "I", "S", "Z", n, k, p, m.A, np.eye(n), m.B, m.C, m.D,
                                  tol)
                return float(gpeak)
            except ArithmeticError:
                continue
    raise ArithmeticError("ab13dd did not converge")
