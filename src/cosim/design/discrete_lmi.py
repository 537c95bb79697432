"""The discrete LMIs of one gain at its vertices, scaled and solved by cvxpy: the extended
conditions (a slack G with Y = G K, a Lyapunov matrix per condition) for the decay, the
H-infinity norm (bounded-real lemma) and the H2 norm, with the solver's retries.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import replace
from typing import TYPE_CHECKING, cast

import numpy as np
from scipy.linalg import solve_discrete_are

from cosim.design.discrete_system import Vertex, prediction_map, process_input
from cosim.design.discrete_verify import VERIFY_RTOL, worst_hinf
from cosim.design.observer_model import ObserverModel
from cosim.design.settings import DesignSettings
from cosim.errors import DesignError
from cosim.lazy import OnUse

if TYPE_CHECKING:
    import cvxpy as cp
else:
    cp = OnUse("cvxpy")  # only a design that is solved pays cvxpy's import

#: Strict LMI margin (scaled coordinates).
MARGIN = 1e-8
#: F_ER model-error intensity of the scaling only, N^2/s (the default design's).
SCALING_MODEL_ERROR = 10.0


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
        if worst_hinf(model, K, s, dv, vertices) > gamma_bound * (1.0 - VERIFY_RTOL):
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
    n, m = plant.n, plant.C.shape[0]
    G = cp.Variable((n, n))
    Y = cp.Variable((n, m))
    lmis = _Lmis(n)
    g: cp.Variable | float | None = None
    if method == "hinf":
        g = cp.Variable()
    elif method == "mixed":
        g = float(gamma_bound)  # a fixed bound: one variable fewer, better conditioned
    S = G + G.T
    traces = []
    for k, (Ad, Bw, perf) in enumerate(zip(plant.Ad, plant.Bw, plant.perf, strict=True)):
        GA = G @ Ad - Y @ plant.C @ Ad  # G (I - K C) Ad
        if not perf or (k == 0 and plant.r < 1.0):
            _decay(lmis, plant, GA, S)
        if not perf:
            continue
        GB = cp.hstack([G @ Bw - Y @ plant.C @ Bw, -Y @ plant.Dv])
        if g is not None:
            _bounded_real(lmis, plant, GA, GB, S, g)
        if method in ("h2", "mixed"):
            traces.append(_h2(lmis, plant, GA, GB, S))
    problem = cp.Problem(cp.Minimize(_objective(lmis, g if method == "hinf" else None, traces)),
                         lmis.cons)
    status = _solve_problem(problem, solver, method, plant.retry)
    if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE) or G.value is None:
        raise DesignError(
            f"discrete {method} LMIs infeasible (status {status}): no gain makes the error "
            f"decay by e^(-decay Ts) per sample" + (" at both slope vertices (lower "
                                                    "robust_duty or decay)" if len(plant.Ad) > 1
                                                    else " (lower decay)"))
    value = float(g.value) if isinstance(g, cp.Variable) else float(problem.value)
    return value, (np.asarray(G.value), np.asarray(Y.value)), status


class _Lmis:
    """The constraints of one problem, in the order they are made."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.cons: list[cp.Constraint] = []

    def lyapunov(self) -> cp.Variable:
        """A Lyapunov matrix of its own for one condition, P > 0."""
        P = cp.Variable((self.n, self.n), symmetric=True)
        self.cons.append(P >> MARGIN * np.eye(self.n))
        return P


def _decay(lmis: _Lmis, plant: _DiscretePlant, GA: cp.Expression, S: cp.Expression) -> None:
    """The decay by r per sample: (GA)^T (G+G^T-P)^-1 GA < r^2 P."""
    n = plant.n
    Pd = lmis.lyapunov()
    lmis.cons.append(_sym(cp.bmat([[plant.r**2 * Pd, GA.T], [GA, S - Pd]]))
                     >> MARGIN * np.eye(2 * n))


def _bounded_real(lmis: _Lmis, plant: _DiscretePlant, GA: cp.Expression, GB: cp.Expression,
                  S: cp.Expression, g: cp.Variable | float) -> None:
    """The discrete bounded-real lemma: gamma ``g`` free (a variable), or given and the
    condition normalised (||T / gamma|| < 1)."""
    n, nb, p = plant.n, GB.shape[1], plant.cF.shape[0]
    Pi = lmis.lyapunov()
    if isinstance(g, cp.Variable):
        M = cp.bmat([
            [S - Pi, GA, GB, np.zeros((n, p))],
            [GA.T, Pi, np.zeros((n, nb)), plant.cF.T],
            [GB.T, np.zeros((nb, n)), g * np.eye(nb), np.zeros((nb, p))],
            [np.zeros((p, n)), plant.cF, np.zeros((p, nb)), g * np.eye(p)],
        ])
    else:
        r = 1.0 / math.sqrt(g)
        M = cp.bmat([
            [S - Pi, GA, r * GB, np.zeros((n, p))],
            [GA.T, Pi, np.zeros((n, nb)), r * plant.cF.T],
            [r * GB.T, np.zeros((nb, n)), np.eye(nb), np.zeros((nb, p))],
            [np.zeros((p, n)), r * plant.cF, np.zeros((p, nb)), np.eye(p)],
        ])
    lmis.cons.append(_sym(M) >> MARGIN * np.eye(M.shape[0]))


def _h2(lmis: _Lmis, plant: _DiscretePlant, GA: cp.Expression, GB: cp.Expression,
        S: cp.Expression) -> cp.Expression:
    """The H2 conditions, P >= the observability Gramian and Z >= Bcl^T P Bcl; returns
    trace(Z), the bound of the squared norm."""
    n, nb = plant.n, GB.shape[1]
    Z = cp.Variable((nb, nb), symmetric=True)
    P2 = lmis.lyapunov()
    lmis.cons.append(_sym(cp.bmat([[P2 - plant.cF.T @ plant.cF, GA.T], [GA, S - P2]]))
                     >> MARGIN * np.eye(2 * n))
    lmis.cons.append(_sym(cp.bmat([[Z, GB.T], [GB, S - P2]])) >> 0)
    return cp.trace(Z)


def _objective(lmis: _Lmis, gamma: cp.Variable | None, traces: list[cp.Expression]
               ) -> cp.Expression:
    """What is minimised: gamma (hinf), else the worst H2 bound over the vertices."""
    if gamma is not None:
        return gamma
    if len(traces) == 1:
        return traces[0]
    t = cp.Variable()
    lmis.cons += [z <= t for z in traces]
    return t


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


def _sym(expr: cp.Expression) -> cp.Expression:
    return 0.5 * (expr + expr.T)
