"""Discrete-time a posteriori observer design at the sample time, by LMIs.

A rig samples its sensors every Ts (5 ms on the INOVE rig) and wants the force at the sample
it has just read. The filter of :mod:`cosim.design.record`'s discrete designs is

    x^-_k = Ad x^_(k-1) + Bd F_NL(x^_(k-1)) u',   x^_k = x^-_k + K (y_k - C x^-_k),

with Ad = e^(A Ts), Bd = int_0^Ts e^(A s) ds B, on the observer's model (eq 7 or a structure
of :mod:`cosim.vehicle.observer_model`). Its error e_k = x_k - x^_k obeys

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
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import replace
from typing import TYPE_CHECKING, NamedTuple, cast

import numpy as np
from scipy.linalg import expm, matrix_balance, solve_discrete_are, solve_discrete_lyapunov

from cosim.design import prediction
from cosim.design.prediction import MAX_SUBSTEPS, schedule_duties, vertex_matrix
from cosim.design.prediction import slopes as _slopes
from cosim.design.record import ObserverDesign
from cosim.errors import DesignError
from cosim.lazy import OnUse
from cosim.vehicle.design_settings import DesignSettings
from cosim.vehicle.observer_model import ObserverModel, observer_model
from cosim.vehicle.params import Parameters

if TYPE_CHECKING:
    import control
    import cvxpy as cp
else:
    cp = OnUse("cvxpy")  # only a design that is solved pays cvxpy's import

#: Strict LMI margin (scaled coordinates).
MARGIN = 1e-8
#: Relative tolerance of the verification.
VERIFY_RTOL = 1e-6
#: F_ER model-error intensity of the scaling only, N^2/s (the default design's).
SCALING_MODEL_ERROR = 10.0
#: Largest sample time a design accepts, s.
MAX_SAMPLE_TIME = 0.1
#: Slopes per point (and per midpoint) at which a schedule's decay is verified.
VERIFY_SLOPES = 11


class Vertex(NamedTuple):
    """The damper slopes at which a gain is designed: rho (N, the slope of F_NL u' in J x;
    one per damper, or one for all), and whether its H2 / H-infinity conditions are asked
    there (else decay only)."""

    rho: float | tuple[float, ...]
    performance: bool


def noise_std(params: Parameters) -> np.ndarray:
    """The sensor noise std of a quarter car's two accelerometers (eq 7 dC), m/s^2."""
    return np.asarray(params.dC, dtype=float)


def design_discrete(params: Parameters, settings: DesignSettings,
                    solver: str = "CLARABEL") -> ObserverDesign:
    """The discrete a posteriori design of ``settings`` (time = "discrete"), verified.

    Raises :class:`DesignError` with a one-line reason when the request is invalid or
    infeasible, the solver fails, or the solution fails verification.
    """
    s = replace(settings, time="discrete")
    ts = s.sample_time
    if not (0.0 < ts <= MAX_SAMPLE_TIME):
        raise DesignError(f"sample_time must be in (0, {MAX_SAMPLE_TIME:g}] s for a discrete "
                          f"design, got {ts!r}")
    if s.predict_substep > 0.0 and ts / s.predict_substep > MAX_SUBSTEPS:
        raise DesignError(f"predict_substep = {s.predict_substep:g} s is below sample_time / "
                          f"{MAX_SUBSTEPS} (the FMU's most sub-steps)")
    model = observer_model(params, s.structure)
    dv = noise_std(params)
    start = time.perf_counter()
    duties = schedule_duties(s.schedule_points)
    gains, values, lyapunov, status = [], [], [], "optimal"
    for u in duties:
        try:
            K, value, status, P = design_gain(model, dv, s, point_vertices(s, params, u),
                                              solver)
        except DesignError as exc:
            if len(duties) == 1:
                raise
            raise DesignError(f"duty schedule point u = {u:g}: {exc}") from None
        gains.append(K / ts)
        values.append(value)
        lyapunov.append(P)
    solve_time = time.perf_counter() - start
    K = ts * gains[0]
    design = ObserverDesign(
        L=gains[0],
        P=lyapunov[0],  # the first point's (each point has its own)
        gamma=float(max(values)) if s.method != "h2" else math.nan,
        poles=np.linalg.eigvals(closed_loop(model, K, ts, substep=s.predict_substep)),
        hinf_norm=math.nan,
        hinf_force=math.nan,
        solver=solver,
        solver_status=status,
        solve_time=solve_time,
        params=params,
        settings=s,
        schedule_duty=duties if len(duties) > 1 else np.zeros(0),
        schedule_L=np.array(gains) if len(duties) > 1 else np.zeros((0, model.n, 2)),
        schedule_gamma=(np.array(values) if len(duties) > 1 and s.method != "h2"
                        else np.zeros(0)),
    )
    hinf, h2 = verify_discrete(design)
    return replace(design, hinf_norm=hinf, hinf_force=hinf, h2_force=h2)


def point_vertices(s: DesignSettings, params: Parameters, u: float) -> list[Vertex]:
    """The slopes a gain is designed at: one gain, the nominal model (performance) and the
    steepest slope up to robust_duty (decay); a schedule point at duty u, both ends of the
    slope's range at that duty (performance at both)."""
    if s.schedule_points < 2:
        out = [Vertex(0.0, True)]
        if s.robust_duty > 0.0:
            out.append(Vertex(s.robust_duty * params.f_c, False))
        return out
    return [Vertex(0.0, True)] + ([Vertex(u * params.f_c, True)] if u > 0.0 else [])


def design_gain(model: ObserverModel, dv: np.ndarray, s: DesignSettings,
                vertices: list[Vertex], solver: str, retry: bool = True
                ) -> tuple[np.ndarray, float, str, np.ndarray]:
    """(K, value, solver status, P) of one gain at the vertices: value is the H-infinity
    norm's bound (hinf, mixed) or the H2 objective (h2) of the LMIs; P is the symmetric part
    of the slack G, in physical coordinates. The LMIs are scaled at the nominal model; when the
    solver fails there, at each other vertex in turn. ``retry``: an inaccurate solution is
    solved again with the RETRIES settings (else it is taken as it is, to the verification)."""
    for ref in range(len(vertices)):
        try:
            return _design_scaled(model, dv, s, vertices, solver, ref, retry)
        except DesignError as exc:
            if ref + 1 == len(vertices) or "numerical trouble" not in str(exc):
                raise
    raise AssertionError("unreachable")


def _design_scaled(model: ObserverModel, dv: np.ndarray, s: DesignSettings,
                   vertices: list[Vertex], solver: str, ref: int, retry: bool = True
                   ) -> tuple[np.ndarray, float, str, np.ndarray]:
    plant = _DiscretePlant(model, dv, s, vertices, ref)
    plant.retry = retry
    gamma_bound = None
    if s.method == "mixed":
        gamma_best, _, _ = _solve(plant, "hinf", None, solver)
        gamma_bound = s.mixed_bound * gamma_best
        value, (Gs, Y), status = _solve(plant, "h2", None, solver)
        K = plant.T @ np.linalg.solve(Gs, Y)
        if _worst_hinf(model, K, s, dv, vertices) > gamma_bound * (1.0 - VERIFY_RTOL):
            try:  # the H2 optimum breaks the bound
                value, (Gs, Y), status = _solve(plant, "mixed", gamma_bound, solver)
            except DesignError as exc:
                raise DesignError(
                    f"mixed H2/H-infinity design not found for an H-infinity bound of "
                    f"{s.mixed_bound:g} x the best ({gamma_best:.4g}): the LMIs, which share "
                    f"one slack between both norms, are conservative near the best norm "
                    f"({exc}); raise mixed_bound or use method 'hinf' or 'h2'") from None
    else:
        value, (Gs, Y), status = _solve(plant, s.method, None, solver)
    Ti = np.linalg.inv(plant.T)
    value = value if s.method == "hinf" else (gamma_bound if s.method == "mixed" else value)
    return (plant.T @ np.linalg.solve(Gs, Y), float(cast(float, value)), status,
            Ti.T @ (0.5 * (Gs + Gs.T)) @ Ti)


def prediction_map(model: ObserverModel, ts: float, substep: float = 0.0,
                   rho: float | tuple[float, ...] = 0.0) -> np.ndarray:
    """The prediction's linearised transition over ts where the dampers' slopes are rho
    (:func:`cosim.design.prediction.prediction_map`, scipy's exponential, balanced)."""
    return prediction.prediction_map(model, ts, substep, rho, _expm_plain)


def closed_loop(model: ObserverModel, K: np.ndarray, ts: float, A: np.ndarray | None = None,
                *, substep: float = 0.0, rho: float | tuple[float, ...] | None = None
                ) -> np.ndarray:
    """(I - K C) Phi: the error dynamics of the a posteriori filter; Phi is e^(A Ts) of the
    given A (default the model's), or the prediction map at slope rho."""
    if rho is not None:
        Phi = prediction_map(model, ts, substep, rho)
    elif A is None:
        Phi = prediction_map(model, ts, substep)
    else:
        Phi = _expm(A, ts)
    return (np.eye(model.n) - K @ model.C) @ Phi


def error_system(design: ObserverDesign) -> control.StateSpace:
    """The discrete error system w -> F_D_hat - F_D, inputs [process (scaled), sensor noise]."""
    import control

    m = _error_matrices(design)
    return control.ss(m.A, m.B, m.C, m.D, design.sample_time)


class _Matrices(NamedTuple):
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray


def _error_matrices(design: ObserverDesign) -> _Matrices:
    model = observer_model(design.params, design.settings.structure)
    return _closed_loop_matrices(model, design.sample_time * np.asarray(design.L),
                                 design.settings, noise_std(design.params))


def _closed_loop_matrices(model: ObserverModel, K: np.ndarray, s: DesignSettings,
                          dv: np.ndarray, rho: float | tuple[float, ...] = 0.0) -> _Matrices:
    ts = s.sample_time
    Bw = process_input(model, s, ts, rho)
    ImKC = np.eye(model.n) - K @ model.C
    Dv = np.diag(dv)
    B = np.hstack([ImKC @ Bw, -K @ Dv])
    A = closed_loop(model, K, ts, substep=s.predict_substep, rho=rho)
    return _Matrices(A, B, model.cF, np.zeros((model.cF.shape[0], B.shape[1])))


def _worst_hinf(model: ObserverModel, K: np.ndarray, s: DesignSettings, dv: np.ndarray,
                vertices: list[Vertex]) -> float:
    return max(_hinf(_closed_loop_matrices(model, K, s, dv, v.rho))
               for v in vertices if v.performance)


def norms(model: ObserverModel, K: np.ndarray, s: DesignSettings, dv: np.ndarray,
          vertices: list[Vertex]) -> tuple[float, float]:
    """The worst H-infinity and H2 norms of the force error over the performance vertices."""
    hinf = h2 = 0.0
    for v in vertices:
        if not v.performance:
            continue
        sys_ = _closed_loop_matrices(model, K, s, dv, v.rho)
        hinf = max(hinf, _hinf(sys_))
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


def disturbance_weights(model: ObserverModel, s: DesignSettings) -> list[float]:
    """The intensity of each disturbance of ``model`` (its names: road..., model_error...,
    bias...): road_weight, model_error_weight, bias_weight."""
    def weight(name: str) -> float:
        if name.startswith("road"):
            return s.road_weight
        if name.startswith("model_error"):
            return s.model_error_weight
        return s.bias_weight

    return [weight(n) for n in model.disturbances]


def process_input(model: ObserverModel, s: DesignSettings, ts: float,
                  rho: float | tuple[float, ...] = 0.0) -> np.ndarray:
    """Bw with Bw Bw^T the covariance over one sample of the white process disturbances of
    intensities road_weight, model_error_weight and bias_weight (Van Loan 1978), through the
    dynamics linearised where the dampers' slopes are rho."""
    q = disturbance_weights(model, s)
    n = model.n
    A = model.A if not np.any(_slopes(model, rho)) else vertex_matrix(model, rho)
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A * ts
    M[:n, n:] = model.G @ np.diag(q) @ model.G.T * ts
    M[n:, n:] = A.T * ts
    E = expm(M)
    Qd = E[n:, n:].T @ E[:n, n:]
    Qd = 0.5 * (Qd + Qd.T)
    # factor the equilibrated D^-1 Qd D^-1: the states' scales differ by ten decades (a
    # filter rate in m/s^3 beside an offset in m/s^2), so a threshold on the raw eigenvalues
    # would drop the small ones
    d = np.sqrt(np.diag(Qd))
    d = np.where(d > 0.0, d, 1.0)
    w, V = np.linalg.eigh(Qd / np.outer(d, d))
    keep = w > max(float(w.max()), 0.0) * 1e-13
    return (V[:, keep] * np.sqrt(w[keep])) * d[:, None]


class _DiscretePlant:
    """The design's matrices at its vertices in the scaled coordinates x = T x_s."""

    def __init__(self, model: ObserverModel, dv: np.ndarray, s: DesignSettings,
                 vertices: list[Vertex], ref: int = 0) -> None:
        ts = s.sample_time
        Ad = [prediction_map(model, ts, s.predict_substep, v.rho) for v in vertices]
        Bw = [process_input(model, s, ts, v.rho) for v in vertices]
        Dv = np.diag(dv)
        C = model.C
        # the scaling's covariance gives F_ER a model error even when the design has none:
        # without it F_ER's prior variance is zero, and the coordinates degenerate; scaled at
        # the vertex ref (the nominal model, the first)
        scale = replace(s, model_error_weight=max(s.model_error_weight, SCALING_MODEL_ERROR))
        Pm = _prior_covariance(Ad[ref], C, process_input(model, scale, ts, vertices[ref].rho),
                               Dv)
        # x = T x_s with T T^T = Pm: the Kalman filter's prior covariance is I in x_s
        try:
            self.T = np.linalg.cholesky(0.5 * (Pm + Pm.T))
        except np.linalg.LinAlgError:
            self.T = np.diag(np.sqrt(np.maximum(np.diag(Pm), 1e-300)))
        Ti = np.linalg.inv(self.T)
        self.Ad = [Ti @ a @ self.T for a in Ad]
        self.Bw = [Ti @ b for b in Bw]
        self.perf = [v.performance for v in vertices]
        self.C = C @ self.T
        self.cF = model.cF @ self.T
        self.Dv = Dv
        self.r = math.exp(-s.decay * ts)
        self.n = model.n
        self.retry = True  # an inaccurate solution is solved again (RETRIES)


def _prior_covariance(Ad: np.ndarray, C: np.ndarray, Bw: np.ndarray, Dv: np.ndarray
                      ) -> np.ndarray:
    """The Kalman filter's steady prior covariance (used only to scale the LMIs)."""
    n = Ad.shape[0]
    try:
        with warnings.catch_warnings():  # an ill-conditioned Riccati solve only scales
            warnings.simplefilter("ignore")
            return solve_discrete_are(Ad.T, C.T, Bw @ Bw.T + 1e-18 * np.eye(n), Dv @ Dv)
    except (np.linalg.LinAlgError, ValueError):
        return np.eye(n)


def _solve(plant: _DiscretePlant, method: str, gamma_bound: float | None, solver: str
           ) -> tuple[float, tuple[np.ndarray, np.ndarray], str]:
    """Solve the extended LMIs (de Oliveira, Bernussou and Geromel 1999): a common slack G
    with Y = G K, and a Lyapunov matrix of its own per condition. With G = P they are the
    classical conditions; each P of its own makes the mixed design far less conservative.
    The norm conditions hold at every performance vertex (the worst is minimised); the
    other vertices ask for the decay only."""
    n, m, p = plant.n, plant.C.shape[0], plant.cF.shape[0]
    G = cp.Variable((n, n))
    Y = cp.Variable((n, m))
    cons = []
    g: cp.Variable | float | None = None
    if method == "hinf":
        g = cp.Variable()
    elif method == "mixed":
        g = float(gamma_bound)  # a fixed bound: one variable fewer, better conditioned
    S = G + G.T
    traces = []

    def lyap() -> cp.Variable:
        P = cp.Variable((n, n), symmetric=True)
        cons.append(P >> MARGIN * np.eye(n))
        return P

    for k, (Ad, Bw, perf) in enumerate(zip(plant.Ad, plant.Bw, plant.perf, strict=True)):
        GA = G @ Ad - Y @ plant.C @ Ad  # G (I - K C) Ad
        if not perf or (k == 0 and plant.r < 1.0):  # decay: (GA)^T (G+G^T-P)^-1 GA < r^2 P
            Pd = lyap()
            cons.append(_sym(cp.bmat([[plant.r**2 * Pd, GA.T], [GA, S - Pd]]))
                        >> MARGIN * np.eye(2 * n))
        if not perf:
            continue
        nb = Bw.shape[1] + m
        GB = cp.hstack([G @ Bw - Y @ plant.C @ Bw, -Y @ plant.Dv])
        if isinstance(g, cp.Variable):  # discrete bounded-real lemma, gamma free
            Pi = lyap()
            M = cp.bmat([
                [S - Pi, GA, GB, np.zeros((n, p))],
                [GA.T, Pi, np.zeros((n, nb)), plant.cF.T],
                [GB.T, np.zeros((nb, n)), g * np.eye(nb), np.zeros((nb, p))],
                [np.zeros((p, n)), plant.cF, np.zeros((p, nb)), g * np.eye(p)],
            ])
            cons.append(_sym(M) >> MARGIN * np.eye(M.shape[0]))
        elif g is not None:  # the same for a given gamma, normalised: ||T / gamma|| < 1
            Pi = lyap()
            r = 1.0 / math.sqrt(g)
            M = cp.bmat([
                [S - Pi, GA, r * GB, np.zeros((n, p))],
                [GA.T, Pi, np.zeros((n, nb)), r * plant.cF.T],
                [r * GB.T, np.zeros((nb, n)), np.eye(nb), np.zeros((nb, p))],
                [np.zeros((p, n)), r * plant.cF, np.zeros((p, nb)), np.eye(p)],
            ])
            cons.append(_sym(M) >> MARGIN * np.eye(M.shape[0]))
        if method in ("h2", "mixed"):  # H2: P >= observability Gramian, Z >= Bcl^T P Bcl
            Z = cp.Variable((nb, nb), symmetric=True)
            P2 = lyap()
            cons.append(_sym(cp.bmat([[P2 - plant.cF.T @ plant.cF, GA.T], [GA, S - P2]]))
                        >> MARGIN * np.eye(2 * n))
            cons.append(_sym(cp.bmat([[Z, GB.T], [GB, S - P2]])) >> 0)
            traces.append(cp.trace(Z))
    if method == "hinf":
        objective = g
    elif len(traces) == 1:
        objective = traces[0]
    else:  # the worst H2 norm over the vertices
        t = cp.Variable()
        cons += [z <= t for z in traces]
        objective = t
    problem = cp.Problem(cp.Minimize(objective), cons)
    status = _solve_problem(problem, solver, method, plant.retry)
    if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE) or G.value is None:
        raise DesignError(
            f"discrete {method} LMIs infeasible (status {status}): no gain makes the error "
            f"decay by e^(-decay Ts) per sample" + (" at both slope vertices (lower "
                                                    "robust_duty or decay)" if len(plant.Ad) > 1
                                                    else " (lower decay)"))
    value = float(g.value) if isinstance(g, cp.Variable) else float(problem.value)
    return value, (np.asarray(G.value), np.asarray(Y.value)), status


#: Solver settings tried in turn when the defaults fail: CLARABEL's equilibration iterated
#: longer, then a larger static regularisation (these LMIs mix scales over many decades).
RETRIES: dict[str, tuple[dict[str, object], ...]] = {
    "CLARABEL": ({}, {"equilibrate_max_iter": 50},
                 {"equilibrate_max_iter": 50, "static_regularization_constant": 1e-7}),
}


def _solve_problem(problem: cp.Problem, solver: str, method: str, retry: bool = True) -> str:
    """Solve, retrying with the RETRIES settings while the solver fails (or, with ``retry``,
    is inaccurate)."""
    status = "solver_error"
    for options in RETRIES.get(solver, ({},)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                problem.solve(solver=solver, **options)
            except cp.error.SolverError:
                continue
        status = str(problem.status)
        if status in (cp.OPTIMAL, cp.INFEASIBLE) or (not retry and problem.value is not None
                                                     and math.isfinite(problem.value)):
            return status
    if status == "solver_error":
        raise DesignError(f"solver {solver} failed (numerical trouble) on the discrete "
                          f"{method} LMIs")
    return status


def _hinf(m: _Matrices) -> float:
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


def _expm(A: np.ndarray, ts: float) -> np.ndarray:
    """e^(A ts) on the balanced matrix (as the FMU computes it)."""
    return _expm_plain(A * ts)


def _expm_plain(M: np.ndarray) -> np.ndarray:
    """e^M on the balanced matrix."""
    b, (scale, _) = matrix_balance(M, permute=False, separate=True)
    return expm(b) * scale[:, None] / scale[None, :]


def _sym(expr: cp.Expression) -> cp.Expression:
    return 0.5 * (expr + expr.T)
