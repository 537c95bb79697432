"""H-infinity observer design by LMIs (eqs 13-19), with a pole region and independent verification.

The observer of eq (8), dx_hat = A x_hat + L (y - C x_hat) + B F_NL u, has the error dynamics
de = (A - L C) e + Bw w (eq 10). With Y = -P L (eq 15) the bounded-real lemma plus the decay
rate of eq (17) gives LMI (19). Minimising gamma in (19) alone drives L to infinity (solvers
report optimal_inaccurate, gains of 1e6-1e7, even an unstable A - LC), so the design adds the
Chilali-Gahinet disk |lambda| < radius:

    [[-radius P, P A + Y C], [(P A + Y C)^T, -radius P]] < 0.

With the lumped w of eq (19) (``paper``), gamma's infimum is 0, reached by every gain with
L dC = dB (the w channel then vanishes) but by no finite P: minimising gamma stops anywhere on
that flat set. The literal design is therefore the limit taken analytically, the gain of the
analytic centre of the decoupled region LMIs (:func:`_decoupled_limit`), unique and found by
Newton's method to rounding.

Disturbance channels: ``paper`` is the lumped scalar w of eq (19), Bw = dB - L dC;
``separate`` has w = [w1; w2_s; w2_us], Bw = [dB, -L diag(dC)] (independent road velocity and
noise of each sensor). Performance output: ``force`` weights the damper-force
error, z = [k_0, c_0, 0, -c_0, 1] e; ``states`` weights the whole error (the I_n of eq 13).

The observer's model may carry a structure beyond eq (7) (field lag, anti-alias filters, sensor
offsets: :mod:`cosim.design.observer_model`); ``separate`` then also has a channel for the
F_ER model error (weight sqrt(model_error_weight / road_weight) against the road velocity's 1)
and, with offsets, for their random walks.

The LMIs are solved in balanced coordinates x = T x_s (T diagonal, from scipy's matrix_balance),
which leaves every norm and eigenvalue unchanged but conditions the problem for the solver.
A solution is returned only after it passes checks independent of the solver: the eigenvalues
of A - L C, and the H-infinity norm of the error system computed with slycot's ab13dd, called
as python-control calls it.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import replace
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from scipy.linalg import matrix_balance

from cosim.design.decoupled import LimitCone, placed_start
from cosim.design.observer_model import ObserverModel, observer_model
from cosim.design.record import ObserverDesign, solved_design
from cosim.design.settings import FORMULATIONS, PERFORMANCES, DesignSettings
from cosim.errors import DesignError
from cosim.lazy import OnUse
from cosim.vehicle.params import Parameters

if TYPE_CHECKING:
    import control
    import cvxpy as cp
else:
    cp = OnUse("cvxpy")  # only a design that is solved pays cvxpy's import

#: Default decay rate, 1/s: the paper's alpha = 10 (section 4.3).
DEFAULT_ALPHA = 10.0
#: Default disk radius, rad/s. At the 1 ms default step radius*Ts = 0.3: the fastest observer
#: time constant is 3.3 samples, so holding y and F_NL*u over a step (zero-order hold) costs
#: little; at the rig's 5 ms step radius*Ts = 1.5 is still stable and resolved. It lies above
#: the wheel-hop mode (36 Hz = 226 rad/s). In a prototype on bump, ISO and chirp roads, ESR at
#: 300 rad/s was lower than at 1000 and 3000 rad/s on all three; 100 rad/s was similar.
DEFAULT_RADIUS = 300.0
#: Strict LMI margin: every "< 0" is imposed as "<= -MARGIN * I" (balanced coordinates).
MARGIN = 1e-7
#: Relative tolerance of the independent verification (eigenvalues and H-infinity norm).
VERIFY_RTOL = 1e-6
#: Relative tolerance asked of slycot's ab13dd for the H-infinity norm.
HINF_TOL = 1e-12


def design_observer(
    params: Parameters,
    *,
    alpha: float = DEFAULT_ALPHA,
    radius: float = DEFAULT_RADIUS,
    formulation: str = "separate",
    performance: str = "force",
    solver: str = "CLARABEL",
) -> ObserverDesign:
    """The continuous design of eq (7) (the paper's structure) for the given settings."""
    return design_continuous(params, DesignSettings(alpha=alpha, radius=radius,
                                                    formulation=formulation,
                                                    performance=performance), solver)


def design_continuous(params: Parameters, settings: DesignSettings,
                      solver: str = "CLARABEL") -> ObserverDesign:
    """Solve LMI (19) with the disk region, minimising gamma, and verify the result.

    Raises :class:`DesignError` with a one-line reason when the request is invalid or
    infeasible, the solver fails, or the solution fails verification.
    """
    s = replace(settings, time="continuous")
    alpha, radius = s.alpha, s.radius
    _check_request(alpha, radius, s.formulation, s.performance)
    if s.formulation == "paper" and not s.structure.is_paper:
        raise DesignError("formulation 'paper' (the lumped w of eq 19) is for the paper's "
                          "model only: use 'separate' with a field lag, filter or offsets")
    model = observer_model(params, s.structure)
    w_filter = 2.0 * math.pi * s.filter_cutoff
    if s.structure.filter and radius <= w_filter:
        raise DesignError(
            f"infeasible request: the modelled anti-alias filter's poles (about {w_filter:.0f} "
            f"rad/s) lie outside the disk |s| < radius = {radius:g} rad/s; raise radius above "
            "them or use a discrete design at the sample time (time = 'discrete')")
    if s.formulation == "paper":
        start = time.perf_counter()
        limit = _decoupled_limit(params, model, s, solver)
        if limit is not None:  # gamma's infimum 0 is reached: the gain of its limit
            L, P0, how = limit
            design = solved_design(L, P0, 0.0, np.linalg.eigvals(model.A - L @ model.C),
                                   how, "analytic centre", time.perf_counter() - start,
                                   params, s)
            hinf, hinf_f = verify_continuous(design)
            return replace(design, hinf_norm=hinf, hinf_force=hinf_f)
    problem, P, Y, gamma, T = _build_problem(params, model, s)
    start = time.perf_counter()
    status = _solve(problem, solver)
    solve_time = time.perf_counter() - start
    if status in ("solver_error", cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        region = _region_status(model, alpha, radius, solver)
        where = f"alpha={alpha:g} 1/s, radius={radius:g} rad/s"
        if region in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE) or status != "solver_error":
            raise DesignError(
                f"LMI infeasible for {where}: the solver finds no P > 0, Y placing every "
                "observer pole in Re < -alpha and |s| < radius (lower alpha or raise radius)"
            )
        raise DesignError(f"solver {solver} failed (numerical trouble) for {where}; the LMIs "
                          f"are badly conditioned there: the model's modes span "
                          f"{_mode_span(params)} rad/s; check the parameters, or change "
                          "alpha and radius")
    if P.value is None or Y.value is None or gamma.value is None:
        raise DesignError(f"solver {solver} returned no solution (status {status})")
    P_s = 0.5 * (P.value + P.value.T)
    L = T @ (-np.linalg.solve(P_s, Y.value))  # eq (15), back to physical coordinates
    Ti = np.linalg.inv(T)
    design = solved_design(L, Ti.T @ P_s @ Ti, float(gamma.value),
                           np.linalg.eigvals(model.A - L @ model.C), solver, status, solve_time,
                           params, s)
    hinf, hinf_f = verify_continuous(design)
    return replace(design, hinf_norm=hinf, hinf_force=hinf_f)


def solve_gamma(params: Parameters, settings: DesignSettings | None = None,
                solver: str = "CLARABEL") -> tuple[float, str]:
    """Raw gamma and status of LMI (19) + disk from ``solver`` for the paper's structure and
    the continuous ``settings`` (alpha, radius, formulation, performance; default: the
    defaults of :func:`design_observer`): for solver comparisons only.

    Nothing is verified here: use :func:`design_continuous` for a design.
    """
    s = DesignSettings() if settings is None else settings
    _check_request(s.alpha, s.radius, s.formulation, s.performance)
    problem, _, _, gamma, _ = _build_problem(params, observer_model(params), s)
    status = _solve(problem, solver)
    value = gamma.value if gamma.value is not None else math.nan
    return float(value), status


def error_system(design: ObserverDesign, output: str | None = None) -> control.StateSpace:
    """Error system (A - L C, Bw, Cz) of eq (10) to ``output`` ("force" or "states"), as a
    python-control StateSpace.

    ``output`` defaults to the design's own performance output.
    """
    import control

    m = _error_matrices(design, output)
    return control.ss(m.A, m.B, m.C, m.D)


class _Matrices(NamedTuple):
    """A, B, C, D of a continuous state-space system (what :func:`hinf_norm` reads)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray


def _error_matrices(design: ObserverDesign, output: str | None = None) -> _Matrices:
    model = observer_model(design.params, design.settings.structure)
    L = np.asarray(design.L)
    N = model.A - L @ model.C
    Bw = _disturbance_matrix(model, design.params, L, design.settings)
    Cz = _performance_matrix(model, output or design.performance)
    return _Matrices(N, Bw, Cz, np.zeros((Cz.shape[0], Bw.shape[1])))


def verify_continuous(design: ObserverDesign) -> tuple[float, float]:
    """Check a continuous design independently of the solver; return (hinf_norm, hinf_force).

    Every eigenvalue of A - L C must satisfy Re <= -alpha and |lambda| <= radius, and the
    H-infinity norm to the performance output must not exceed gamma (relative tolerance
    VERIFY_RTOL, plus 1e-12 for rounding: the literal design's gamma is 0, its w decoupled,
    L dC = dB, and its norm that of the rounding left in dB - L dC). Raises
    :class:`DesignError` otherwise.
    """
    model = observer_model(design.params, design.settings.structure)
    L = np.asarray(design.L, dtype=float)
    if L.shape != (model.n, 2) or not np.all(np.isfinite(L)):
        raise DesignError(f"design verification failed: L is not a finite {model.n}x2 matrix")
    poles = np.linalg.eigvals(model.A - L @ model.C)
    worst_re = float(poles.real.max())
    if worst_re > -design.alpha * (1.0 - VERIFY_RTOL):
        raise DesignError(
            f"design verification failed: pole with Re = {worst_re:.6g} > -alpha = "
            f"{-design.alpha:g} (solver status {design.solver_status})"
        )
    worst_abs = float(np.abs(poles).max())
    if worst_abs > design.radius * (1.0 + VERIFY_RTOL):
        raise DesignError(
            f"design verification failed: pole with |lambda| = {worst_abs:.6g} > radius = "
            f"{design.radius:g} (solver status {design.solver_status})"
        )
    hinf = hinf_norm(_error_matrices(design))
    hinf_f = hinf if design.performance == "force" else hinf_norm(
        _error_matrices(design, "force"))
    if not hinf <= design.gamma * (1.0 + VERIFY_RTOL) + 1e-12:
        raise DesignError(
            f"design verification failed: H-infinity norm {hinf:.6g} > gamma = "
            f"{design.gamma:.6g} (solver status {design.solver_status})"
        )
    return hinf, hinf_f


def hinf_norm(system: Any) -> float:
    """H-infinity norm of a stable continuous system (a python-control StateSpace, or
    anything with its A, B, C, D), by slycot's ab13dd.

    The call is python-control's own (``system_norm(p="inf")`` -> ``linfnorm``: the same
    arguments, so the same number), made directly: importing python-control costs about a
    second, which every command that designs an observer would pay.
    """
    A, B, C, D = (np.asarray(getattr(system, k), dtype=float) for k in "ABCD")
    if np.any(np.isclose(np.linalg.eigvals(A).real, 0.0)):
        return math.inf  # python-control: poles on the imaginary axis
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:  # python-control's default tolerance can stop ~1e-7 short of the peak
            return _ab13dd(A, B, C, D, HINF_TOL)
        except ArithmeticError:  # slycot: tolerance too small for this system
            return _ab13dd(A, B, C, D, 1e-6)  # system_norm's default


def _ab13dd(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, tol: float) -> float:
    from slycot import ab13dd

    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    jobd = "Z" if all(0 == D.flat) else "D"
    gpeak, _ = ab13dd("C", "I", "S", jobd, n, m, p, A, np.eye(n), B, C, D, tol)
    return float(gpeak)


def _mode_span(params: Parameters) -> str:
    """The range of |eigenvalue| of the model's A (its modes' speeds), as text."""
    speeds = [abs(x) for x in np.linalg.eigvals(observer_model(params).A) if abs(x) > 0.0]
    return f"{min(speeds):.3g} to {max(speeds):.3g}" if speeds else "0"


#: The largest alpha and radius, rad/s: a pole region faster than any sample rate.
MAX_RATE = 1e6


def _check_request(alpha: float, radius: float, formulation: str, performance: str) -> None:
    if not (math.isfinite(alpha) and alpha > 0.0):
        raise DesignError(f"alpha must be a finite number > 0, got {alpha!r}")
    if not (math.isfinite(radius) and radius > 0.0):
        raise DesignError(f"radius must be a finite number > 0, got {radius!r}")
    if not (alpha <= MAX_RATE and radius <= MAX_RATE):
        raise DesignError(f"alpha and radius must be at most {MAX_RATE:g} rad/s (faster "
                          f"than any sample rate), got alpha {alpha!r}, radius {radius!r}")
    if radius <= alpha:
        raise DesignError(
            f"infeasible request: radius {radius:g} rad/s must exceed alpha {alpha:g} 1/s "
            "(the disk |s| < radius has no point with Re < -alpha)"
        )
    if formulation not in FORMULATIONS:
        raise DesignError(f"formulation must be one of {list(FORMULATIONS)}, got {formulation!r}")
    if performance not in PERFORMANCES:
        raise DesignError(f"performance must be one of {list(PERFORMANCES)}, got {performance!r}")


def _build_problem(
    params: Parameters, model: ObserverModel, s: DesignSettings
) -> tuple[cp.Problem, cp.Variable, cp.Variable, cp.Variable, np.ndarray]:
    T, A, C = _balanced(model)
    Ti = np.linalg.inv(T)
    Cz = _performance_matrix(model, s.performance) @ T
    n, nz = A.shape[0], Cz.shape[0]
    P = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((n, C.shape[0]))
    gamma = cp.Variable()
    PA = P @ A + Y @ C
    dC = np.array(params.dC).reshape(2, 1)
    Gw = Ti @ _process_inputs(model, s)
    if s.formulation == "paper":
        PBw = P @ Gw + Y @ dC  # eq (19): P dB + Y dC
    else:
        PBw = cp.hstack([P @ Gw, Y @ np.diag(dC.ravel())])
    alpha, radius = s.alpha, s.radius
    nw = PBw.shape[1]
    brl = cp.bmat([
        [PA + PA.T + 2.0 * alpha * P, PBw, Cz.T],
        [PBw.T, -gamma * np.eye(nw), np.zeros((nw, nz))],
        [Cz, np.zeros((nz, nw)), -gamma * np.eye(nz)],
    ])
    constraints = [
        P >> MARGIN * np.eye(n),
        _sym(brl) << -MARGIN * np.eye(brl.shape[0]),
        _disk(P, PA, radius) << -MARGIN * np.eye(2 * n),
    ]
    return cp.Problem(cp.Minimize(gamma), constraints), P, Y, gamma, T


def _decoupled_limit(params: Parameters, model: ObserverModel, s: DesignSettings,
                     solver: str) -> tuple[np.ndarray, np.ndarray, str] | None:
    """(L, P0, method) of the literal LMI (19) in its limit gamma -> 0, or None when no gain
    that decouples the lumped w fits the pole region (gamma's infimum is then above 0).

    With one lumped w, dB - L dC = 0 is solvable, and any such L whose poles lie in the region
    makes the w channel's H-infinity norm 0: (P, Y) = (P0, Y0) / gamma satisfies (19) for
    every gamma > 0 when He(P0 A + Y0 C) + 2 alpha P0 + Cz^T Cz < 0, P0 dB + Y0 dC = 0 and the
    disk hold. The infimum gamma = 0 is not attained by any finite P, and minimising gamma
    leaves the gain free within the region (a solver stops at P ~ 1e9 on a flat set, its gain
    following its rounding). The limit's constraints are homogeneous in (P0, Y0) (Cz^T Cz only
    scales P0), so the gain taken is the analytic centre of that cone: the unique maximiser of
    log det P0 + log det(-He(P0 A + Y0 C) - 2 alpha P0) + log det(-disk) with P0 dB + Y0 dC = 0
    and trace P0 = 1 in eq (7)'s coordinates (the I_n of eq 13 as the weight). The log det
    terms are invariant under a change of state coordinates, so the centre is; it is found by
    Newton's method (to rounding) from a strictly feasible point, which pole placement gives
    (the solver only where that fails), so no solver tolerance enters the gain.
    """
    T, A, C = _balanced(model)
    Ti = np.linalg.inv(T)
    dB = _process_inputs(model, s)
    Gw = Ti @ dB
    if Gw.shape[1] != 1:  # a model-error channel too: no single L decouples both
        return None
    dC = np.array(params.dC).reshape(C.shape[0], 1)
    W = Ti.T @ Ti  # trace(W P_s) is the trace of P in eq (7)'s coordinates
    cone = LimitCone(A, C, Gw, dC, W, s.alpha, s.radius)
    start = placed_start(A, C, Gw, dC, s.alpha, s.radius)  # no solver
    if start is None or not math.isfinite(cone.barrier(cone.point(*start))):
        # a thin cone (a fast request): rounding may decide this, but not the centre
        start = _deep_point(A, C, Gw, dC, s.alpha, s.radius, solver)
        if start is None or not math.isfinite(cone.barrier(cone.point(*start))):
            return None
    P_s, Y_s = cone.unpack(cone.centre(cone.point(*start)))
    L = T @ (-np.linalg.solve(P_s, Y_s))  # eq (15), back to physical coordinates
    L = L + (dB - L @ dC) @ dC.T / float(np.sum(dC * dC))  # L dC = dB to rounding
    return L, Ti.T @ P_s @ Ti, "newton"  # whichever start: the centre does not depend on it


def _deep_point(A: np.ndarray, C: np.ndarray, Gw: np.ndarray, dC: np.ndarray, alpha: float,
                radius: float, solver: str) -> tuple[np.ndarray, np.ndarray] | None:
    """A strictly feasible (P, Y) of the limit cone from the solver (the deepest point,
    trace P = 1 in balanced coordinates), or None when it finds none."""
    n = A.shape[0]
    P = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((n, C.shape[0]))
    t = cp.Variable()
    PA = P @ A + Y @ C
    constraints = [P @ Gw + Y @ dC == 0, cp.trace(P) == 1, P >> t * np.eye(n),
                   _sym(PA + PA.T + 2.0 * alpha * P) << -t * np.eye(n),
                   _disk(P, PA, radius) << -t * np.eye(2 * n)]
    _solve(cp.Problem(cp.Maximize(t), constraints), solver)
    if P.value is None or Y.value is None or t.value is None or not t.value > 0.0:
        return None  # strict feasibility is checked on the point itself
    return P.value, Y.value


def _process_inputs(model: ObserverModel, s: DesignSettings) -> np.ndarray:
    """The weighted process disturbance inputs: the road velocity (weight 1, eq 7's dB), and
    where weighted, the F_ER model error and the offsets' random walks (weights relative to
    the road's: sqrt(weight / road_weight))."""
    cols = [model.G[:, [0]]]
    if s.model_error_weight > 0.0:
        cols.append(model.G[:, [1]] * math.sqrt(s.model_error_weight / s.road_weight))
    if s.bias_states:
        cols.append(model.G[:, 2:] * math.sqrt(s.bias_weight / s.road_weight))
    return np.hstack(cols)


def _solve(problem: cp.Problem, solver: str) -> str:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the status carries the same information
        try:
            problem.solve(solver=solver, **_solver_options(solver))
        except cp.error.SolverError:
            return "solver_error"
    return str(problem.status)


def _region_status(model: ObserverModel, alpha: float, radius: float, solver: str) -> str:
    """Status of the pole-region LMIs alone (no H-infinity bound): tells infeasible apart."""
    _, A, C = _balanced(model)
    n = A.shape[0]
    P = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((n, C.shape[0]))
    PA = P @ A + Y @ C
    constraints = [
        P >> np.eye(n),
        _sym(PA + PA.T + 2.0 * alpha * P) << 0,
        _disk(P, PA, radius) << 0,
    ]
    return _solve(cp.Problem(cp.Minimize(0), constraints), solver)


def _balanced(model: ObserverModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(T, A, C) in the balanced coordinates x = T x_s."""
    _, (scale, _) = matrix_balance(model.A, permute=False, separate=True)
    T, Ti = np.diag(scale), np.diag(1.0 / scale)
    return T, Ti @ model.A @ T, model.C @ T


def _disk(P: cp.Variable, PA: cp.Expression, radius: float) -> cp.Expression:
    """Chilali-Gahinet disk |lambda| < radius: [[-r P, P A + Y C], [*, -r P]] (symmetrised)."""
    return _sym(cp.bmat([[-radius * P, PA], [PA.T, -radius * P]]))


def _sym(expr: cp.Expression) -> cp.Expression:
    return 0.5 * (expr + expr.T)


def _solver_options(solver: str) -> dict[str, Any]:
    if solver == "SCS":  # first-order solver: tighten so gamma is comparable to CLARABEL's
        return {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 100_000}
    return {}


def _disturbance_matrix(model: ObserverModel, params: Parameters, L: np.ndarray,
                        s: DesignSettings) -> np.ndarray:
    dC = np.array(params.dC).reshape(2, 1)
    G = _process_inputs(model, s)
    if s.formulation == "paper":
        return G - L @ dC
    return np.hstack([G, -L @ np.diag(dC.ravel())])


def _performance_matrix(model: ObserverModel, performance: str) -> np.ndarray:
    if performance == "force":
        return model.cF
    return np.eye(model.n)[:5]  # the I_n of eq (13) on the states of eq (7)
