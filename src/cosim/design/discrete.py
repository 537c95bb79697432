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
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from scipy.linalg import expm, matrix_balance, solve_discrete_are, solve_discrete_lyapunov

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
    model = observer_model(params, s.structure)
    plant = _DiscretePlant(model, params, s)
    start = time.perf_counter()
    gamma_bound = None
    if s.method == "mixed":
        gamma_best, _, _ = _solve(plant, "hinf", None, solver)
        gamma_bound = s.mixed_bound * gamma_best
        value, (Gs, Y), status = _solve(plant, "h2", None, solver)
        if _hinf(_closed_loop_matrices(model, plant.T @ np.linalg.solve(Gs, Y), s, params)) > (
                gamma_bound * (1.0 - VERIFY_RTOL)):  # the H2 optimum breaks the bound
            try:
                value, (Gs, Y), status = _solve(plant, "mixed", gamma_bound, solver)
            except DesignError as exc:
                raise DesignError(
                    f"mixed H2/H-infinity design not found for an H-infinity bound of "
                    f"{s.mixed_bound:g} x the best ({gamma_best:.4g}): the LMIs, which share "
                    f"one slack between both norms, are conservative near the best norm "
                    f"({exc}); raise mixed_bound or use method 'hinf' or 'h2'") from None
    else:
        value, (Gs, Y), status = _solve(plant, s.method, None, solver)
    solve_time = time.perf_counter() - start
    K = plant.T @ np.linalg.solve(Gs, Y)
    Ti = np.linalg.inv(plant.T)
    P = 0.5 * (Gs + Gs.T)  # the slack G in place of the Lyapunov matrix of the record
    design = ObserverDesign(
        L=K / ts,
        P=Ti.T @ P @ Ti,
        gamma=float(value if s.method == "hinf" else (gamma_bound or math.nan)),
        poles=np.linalg.eigvals(closed_loop(model, K, ts)),
        hinf_norm=math.nan,
        hinf_force=math.nan,
        solver=solver,
        solver_status=status,
        solve_time=solve_time,
        params=params,
        settings=s,
    )
    hinf, h2 = verify_discrete(design)
    return replace(design, hinf_norm=hinf, hinf_force=hinf, h2_force=h2)


def closed_loop(model: ObserverModel, K: np.ndarray, ts: float,
                A: np.ndarray | None = None) -> np.ndarray:
    """(I - K C) e^(A Ts): the error dynamics of the a posteriori filter."""
    return (np.eye(model.n) - K @ model.C) @ _expm(model.A if A is None else A, ts)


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
                                 design.settings, design.params)


def _closed_loop_matrices(model: ObserverModel, K: np.ndarray, s: DesignSettings,
                          params: Parameters) -> _Matrices:
    ts = s.sample_time
    Bw = process_input(model, s, ts)
    ImKC = np.eye(model.n) - K @ model.C
    Dv = np.diag(params.dC)
    B = np.hstack([ImKC @ Bw, -K @ Dv])
    return _Matrices(closed_loop(model, K, ts), B, model.cF, np.zeros((1, B.shape[1])))


def verify_discrete(design: ObserverDesign) -> tuple[float, float]:
    """Check a discrete design independently of the solver; return (hinf_force, h2_force).

    Every eigenvalue of (I - K C) e^(A Ts), at the nominal model and at the slope vertex of
    ``robust_duty``, must lie in |z| <= e^(-decay Ts); for "hinf" and "mixed" the H-infinity
    norm must not exceed gamma (relative tolerance VERIFY_RTOL).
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
    for A in _vertices(model, design.params, s):
        worst = float(np.abs(np.linalg.eigvals(closed_loop(model, ts * L, ts, A))).max())
        if worst > r * (1.0 + VERIFY_RTOL):
            raise DesignError(
                f"design verification failed: eigenvalue with |z| = {worst:.6g} > "
                f"e^(-decay Ts) = {r:.6g} (solver status {design.solver_status})")
    sys_ = _error_matrices(design)
    hinf = _hinf(sys_)
    Wo = solve_discrete_lyapunov(sys_.A.T, sys_.C.T @ sys_.C)
    h2 = float(math.sqrt(max(float(np.trace(sys_.B.T @ Wo @ sys_.B)), 0.0)))
    if s.method in ("hinf", "mixed") and not hinf <= design.gamma * (1.0 + VERIFY_RTOL) + 1e-12:
        raise DesignError(
            f"design verification failed: H-infinity norm {hinf:.6g} > gamma = "
            f"{design.gamma:.6g} (solver status {design.solver_status})")
    return hinf, h2


def process_input(model: ObserverModel, s: DesignSettings, ts: float) -> np.ndarray:
    """Bw with Bw Bw^T the covariance over one sample of the white process disturbances of
    intensities road_weight, model_error_weight and bias_weight (Van Loan 1978)."""
    q = [s.road_weight, s.model_error_weight] + [s.bias_weight] * (model.G.shape[1] - 2)
    n = model.n
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -model.A * ts
    M[:n, n:] = model.G @ np.diag(q) @ model.G.T * ts
    M[n:, n:] = model.A.T * ts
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
    """The design's matrices in the scaled coordinates x = T x_s."""

    def __init__(self, model: ObserverModel, params: Parameters, s: DesignSettings) -> None:
        ts = s.sample_time
        Ad = [_expm(A, ts) for A in _vertices(model, params, s)]
        Bw = process_input(model, s, ts)
        Dv = np.diag(params.dC)
        C = model.C
        # the scaling's covariance gives F_ER a model error even when the design has none:
        # without it F_ER's prior variance is zero, and the coordinates degenerate
        scale = replace(s, model_error_weight=max(s.model_error_weight, SCALING_MODEL_ERROR))
        Pm = _prior_covariance(Ad[0], C, process_input(model, scale, ts), Dv)
        # x = T x_s with T T^T = Pm: the Kalman filter's prior covariance is I in x_s
        try:
            self.T = np.linalg.cholesky(0.5 * (Pm + Pm.T))
        except np.linalg.LinAlgError:
            self.T = np.diag(np.sqrt(np.maximum(np.diag(Pm), 1e-300)))
        Ti = np.linalg.inv(self.T)
        self.Ad = [Ti @ a @ self.T for a in Ad]
        self.C = C @ self.T
        self.cF = model.cF @ self.T
        self.Bw = Ti @ Bw
        self.Dv = Dv
        self.r = math.exp(-s.decay * ts)
        self.n = model.n


def _prior_covariance(Ad: np.ndarray, C: np.ndarray, Bw: np.ndarray, Dv: np.ndarray
                      ) -> np.ndarray:
    """The Kalman filter's steady prior covariance (used only to scale the LMIs)."""
    n = Ad.shape[0]
    try:
        return solve_discrete_are(Ad.T, C.T, Bw @ Bw.T + 1e-18 * np.eye(n), Dv @ Dv)
    except (np.linalg.LinAlgError, ValueError):
        return np.eye(n)


def _solve(plant: _DiscretePlant, method: str, gamma_bound: float | None, solver: str
           ) -> tuple[float, tuple[np.ndarray, np.ndarray], str]:
    """Solve the extended LMIs (de Oliveira, Bernussou and Geromel 1999): a common slack G
    with Y = G K, and a Lyapunov matrix of its own per condition. With G = P they are the
    classical conditions; each P of its own makes the mixed design far less conservative."""
    n = plant.n
    G = cp.Variable((n, n))
    Y = cp.Variable((n, 2))
    nb = plant.Bw.shape[1] + 2
    cons = []
    g: cp.Variable | float | None = None
    if method == "hinf":
        g = cp.Variable()
    elif method == "mixed":
        g = float(gamma_bound)  # a fixed bound: one variable fewer, better conditioned
    Z = cp.Variable((nb, nb), symmetric=True) if method in ("h2", "mixed") else None
    S = G + G.T

    def lyap() -> cp.Variable:
        P = cp.Variable((n, n), symmetric=True)
        cons.append(P >> MARGIN * np.eye(n))
        return P

    for k, Ad in enumerate(plant.Ad):
        GA = G @ Ad - Y @ plant.C @ Ad  # G (I - K C) Ad
        if k > 0 or plant.r < 1.0:  # decay: (GA)^T (G + G^T - P)^-1 GA < r^2 P
            Pd = lyap()
            cons.append(_sym(cp.bmat([[plant.r**2 * Pd, GA.T], [GA, S - Pd]]))
                        >> MARGIN * np.eye(2 * n))
        if k > 0:  # the slope vertex: decay only
            continue
        GB = cp.hstack([G @ plant.Bw - Y @ plant.C @ plant.Bw, -Y @ plant.Dv])
        if isinstance(g, cp.Variable):  # discrete bounded-real lemma, gamma free
            Pi = lyap()
            M = cp.bmat([
                [S - Pi, GA, GB, np.zeros((n, 1))],
                [GA.T, Pi, np.zeros((n, nb)), plant.cF.T],
                [GB.T, np.zeros((nb, n)), g * np.eye(nb), np.zeros((nb, 1))],
                [np.zeros((1, n)), plant.cF, np.zeros((1, nb)), g * np.eye(1)],
            ])
            cons.append(_sym(M) >> MARGIN * np.eye(M.shape[0]))
        elif g is not None:  # the same for a given gamma, normalised: ||T / gamma|| < 1
            Pi = lyap()
            r = 1.0 / math.sqrt(g)
            M = cp.bmat([
                [S - Pi, GA, r * GB, np.zeros((n, 1))],
                [GA.T, Pi, np.zeros((n, nb)), r * plant.cF.T],
                [r * GB.T, np.zeros((nb, n)), np.eye(nb), np.zeros((nb, 1))],
                [np.zeros((1, n)), r * plant.cF, np.zeros((1, nb)), np.eye(1)],
            ])
            cons.append(_sym(M) >> MARGIN * np.eye(M.shape[0]))
        if Z is not None:  # H2: P >= observability Gramian, Z >= Bcl^T P Bcl
            P2 = lyap()
            cons.append(_sym(cp.bmat([[P2 - plant.cF.T @ plant.cF, GA.T], [GA, S - P2]]))
                        >> MARGIN * np.eye(2 * n))
            cons.append(_sym(cp.bmat([[Z, GB.T], [GB, S - P2]])) >> 0)
    objective = g if method == "hinf" else cp.trace(Z)
    problem = cp.Problem(cp.Minimize(objective), cons)
    status = _solve_problem(problem, solver, method)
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


def _solve_problem(problem: cp.Problem, solver: str, method: str) -> str:
    """Solve, retrying with the RETRIES settings while the solver fails or is inaccurate."""
    status = "solver_error"
    for options in RETRIES.get(solver, ({},)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                problem.solve(solver=solver, **options)
            except cp.error.SolverError:
                continue
        status = str(problem.status)
        if status in (cp.OPTIMAL, cp.INFEASIBLE):
            return status
    if status == "solver_error":
        raise DesignError(f"solver {solver} failed (numerical trouble) on the discrete "
                          f"{method} LMIs")
    return status


def _vertices(model: ObserverModel, params: Parameters, s: DesignSettings) -> list[np.ndarray]:
    verts = [model.A]
    if s.robust_duty > 0.0:
        verts.append(model.slope_vertex(s.robust_duty * params.f_c))
    return verts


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
    b, (scale, _) = matrix_balance(A * ts, permute=False, separate=True)
    return expm(b) * scale[:, None] / scale[None, :]


def _sym(expr: cp.Expression) -> cp.Expression:
    return 0.5 * (expr + expr.T)
