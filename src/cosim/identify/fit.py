"""Output-error identification of the damper (and optionally the vehicle) from a recording.

The quarter car is simulated as the rig moved it (:mod:`cosim.identify.plant`: the QoVPlant
FMU driven by the recorded road and duty) and its outputs are compared with the measured
ones: the damper force (a load cell, ``F_D``), the deflection (an LVDT, ``z_def``) and the
two accelerations. Each channel's residual is divided by its noise level, so the channels
weigh by what they tell; the levels are the residuals' RMS of a first fit in which every
channel counts by its own spread, and the fit is repeated with the levels of the one before
until they settle (within :data:`WEIGHT_TOLERANCE`). scipy's
``least_squares`` (trust-region reflective) adjusts the logarithms of the parameters, which
keeps them positive and the steps relative, each within a factor :data:`BOUND_FACTOR` of its
--params value (the box's centre; ``start`` may begin the search elsewhere in it); what ends
on a bound is held there while the rest is fitted on (:func:`cosim.identify.search.solve`:
trf alone crawls along the bounds). With them, linearly, the nuisances a real recording has:
when the duty acts after its sample (:data:`DUTY_DELAY`) and the plant's state at the first
sample (:data:`INITIAL_STATE`: a recording starts in motion).

The fit sees the first part of the recording, after an optional transient; the last part,
the validation part, is simulated on from there and scored only (NRMSE of eq 21, ESR of eq
20, simulated against measured).

Standard errors come from the Jacobian J of the weighted residuals at the optimum: the
autocorrelation-consistent sandwich (J^T J)^-1 S (J^T J)^-1 (:mod:`cosim.identify.uncertainty`;
for white residuals the classical (J^T J)^-1 s^2, also reported), mapped from the logarithms to the
values (sigma_p = p sigma_log p); the correlations from the same matrix. A
parameter whose relative standard error is large, a pair whose correlation is near +-1 and a
direction of (numerically) zero sensitivity are reported as not determined by the data.

This module fits and ranks; the recording's checks and split are
:mod:`cosim.identify.recording`'s, the nuisances :mod:`cosim.identify.nuisances`', a
candidate's coordinates and residual :mod:`cosim.identify.search`'s, the warnings
:mod:`cosim.identify.identifiability`'s. Their public names are importable from here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from cosim.errors import CosimUserError, UsageError
from cosim.experiments.metrics import esr, nrmse
from cosim.identify.identifiability import (
    MAX_CORRELATION,
    MAX_RELATIVE_ERROR,
    bound_warnings,
    parameter_warnings,
    whiteness_warnings,
)
from cosim.identify.models import CANDIDATES, RANKING_DIFF_STEP, RANKING_TOLERANCE, Candidate
from cosim.identify.nuisances import (
    DUTY_DELAY,
    INITIAL_STATE,
    MAX_DUTY_DELAY,
    MAX_DUTY_LEAD,
    NUISANCE,
    duty_lead,
)
from cosim.identify.plant import PlantSimulator, SimulationError
from cosim.identify.recording import (
    CHANNELS,
    DAMPER_CHANNELS,
    FIELDS,
    MAX_SPACING,
    MIN_FIT_SECONDS,
    MIN_SAMPLES,
    MIN_VALIDATION_SECONDS,
    UNITS,
    Data,
    IdentificationError,
    initial_bounds,
    prepare,
)
from cosim.identify.search import BOUND_FACTOR, Residual, Search, Solved, solve
from cosim.identify.uncertainty import covariance, profile_intervals
from cosim.vehicle.params import Parameters

__all__ = [
    "BOUND_FACTOR",
    "CHANNELS",
    "DAMPER_CHANNELS",
    "DIFF_STEP",
    "DUTY_DELAY",
    "EXACT_COST",
    "FIELDS",
    "INITIAL_STATE",
    "MAX_CORRELATION",
    "MAX_DUTY_DELAY",
    "MAX_DUTY_LEAD",
    "MAX_EVALUATIONS",
    "MAX_RELATIVE_ERROR",
    "MAX_REWEIGHTS",
    "MAX_SPACING",
    "MIN_FIT_SECONDS",
    "MIN_SAMPLES",
    "MIN_VALIDATION_SECONDS",
    "NUISANCE",
    "RANKING_EVALUATIONS",
    "RANKING_SECONDS",
    "TOLERANCE",
    "UNITS",
    "WEIGHT_TOLERANCE",
    "Data",
    "Fit",
    "Identification",
    "IdentificationError",
    "duty_lead",
    "fit_candidate",
    "identify",
    "initial_bounds",
    "prepare",
]

#: Least squares: evaluations of a pass before "did not converge" (chosen: a tanh fit of the
#: shipped example converges in under 20), tolerances, finite-difference step.
MAX_EVALUATIONS = 100
#: The hysteretic (ranking) fits: seconds of the fit part they see, evaluations they get.
RANKING_SECONDS = 3.0
RANKING_EVALUATIONS = 25
TOLERANCE = 1e-10
#: Half the mean square of the weighted residual below which a pass that ran out of
#: evaluations is exact (chosen: residuals 1.4e-6 of the noise levels they are weighted by).
EXACT_COST = 1e-12
DIFF_STEP = 1e-6
#: Reweighted passes after the first (at most), and the relative change of every channel's
#: noise level that ends them (chosen: the standard errors scale with the weights, 5 % is
#: below what a few seeds can tell).
MAX_REWEIGHTS = 4
WEIGHT_TOLERANCE = 0.05


@dataclass(frozen=True)
class Fit:
    """One candidate's fit: the values, their standard errors and correlations, the scores."""

    candidate: Candidate
    names: tuple[str, ...]  # fitted parameters, FMU names
    start: dict[str, float]  # start values
    values: dict[str, float]  # fitted values
    std_errors: dict[str, float]  # standard errors (inf: not determined), autocorrelation-
    # consistent (cosim.identify.uncertainty.covariance)
    white_std_errors: dict[str, float]  # the classical ones, right only for white residuals
    intervals: dict[str, tuple[float, float]]  # 2-sigma profile intervals (profile_intervals)
    correlation: np.ndarray  # correlations of the fitted parameters, in ``names`` order
    condition: float  # condition number of the weighted Jacobian (log parameters)
    sigma: dict[str, float]  # channel -> its noise level: the residual RMS at the optimum
    # (the levels given, with ``noise``)
    fit_nrmse: dict[str, float]  # channel -> NRMSE on the fit part (after the transient)
    validation_nrmse: dict[str, float]  # channel -> NRMSE on the validation part
    validation_esr: dict[str, float]  # channel -> ESR on the validation part
    simulated: np.ndarray  # plant OUTPUTS over the whole recording, fitted values
    plant: dict[str, float | int]  # every plant parameter of the fitted model
    u_delay: float  # s, when the duty acts after its sample (fitted or given)
    evaluations: int
    warnings: list[str] = field(default_factory=list)
    cost: float = math.nan  # half the sum of squares of the weighted residual at the optimum
    # channel -> the level its residual was weighted by in the last pass: the values are the
    # optimum of that cost, and the standard errors are its (``sigma`` differs from it by
    # less than WEIGHT_TOLERANCE)
    weights: dict[str, float] = field(default_factory=dict)

    def score(self, channel: str) -> float:
        return self.validation_nrmse[channel]


@dataclass(frozen=True)
class Identification:
    """Every candidate's fit, ranked by the validation NRMSE of the primary channel."""

    data: Data
    base: Parameters
    fits: list[Fit]  # best first
    fit_vehicle: bool
    left_out: list[str] = field(default_factory=list)  # candidates whose fit failed, and why

    @property
    def best(self) -> Fit:
        """The best fit the observer can carry (a tanh damper)."""
        return next(f for f in self.fits if f.candidate.observer)

    def parameters(self) -> Parameters:
        """The base parameter set with the best observer fit's values."""
        v = self.best.values
        from dataclasses import replace

        return replace(self.base, **{k: v[k] for k in v if k not in NUISANCE})



def identify(data: Data, base: Parameters, fmu: str | Path, *,
             models: Sequence[str] = tuple(CANDIDATES), fit_vehicle: bool = False,
             progress: Callable[[str], None] | None = None,
             max_evaluations: int = MAX_EVALUATIONS,
             noise: dict[str, float] | None = None,
             start: Mapping[str, float] | None = None) -> Identification:
    """Fit every candidate of ``models`` to ``data``, starting from ``base``; rank them.

    The tanh candidates (the observer's) come first, each to convergence; the hysteretic
    ones after them, weighted by the noise levels the first tanh fit found (see
    :func:`fit_candidate`); a later candidate starts its nuisances at the first fit's, and
    one whose fit fails is left out of the ranking with the reason (``left_out``). Raises
    :class:`~cosim.errors.UsageError` for an unknown model or no tanh candidate,
    :class:`IdentificationError` when the first tanh candidate's fit does not converge
    within ``max_evaluations`` per pass. ``noise`` gives every channel's noise level when it
    is known ({channel: level} in the channel's unit): the tanh candidates are then weighted
    by it in one pass instead of by their residuals (see :func:`fit_candidate`). ``start``
    ({fitted quantity: value}) starts every candidate that fits a quantity there instead of
    at ``base``'s value, which still centres the search box (see
    :class:`~cosim.identify.search.Search`).
    """
    if max_evaluations < 1:
        raise UsageError(f"--max-evaluations: a count >= 1, got {max_evaluations!r}")
    for m in models:
        if m not in CANDIDATES:
            raise UsageError(f"--model: unknown damper model {m!r} (models: "
                                      f"{', '.join(CANDIDATES)}, or all)")
    if not any(CANDIDATES[m].observer for m in models):
        raise UsageError("--model: name tanh or tanh-field too: the observer, and so "
                                  "the parameter file, carries the tanh damper")
    order = sorted(dict.fromkeys(models), key=lambda m: not CANDIDATES[m].observer)
    fits: list[Fit] = []
    left_out: list[str] = []
    with PlantSimulator(fmu) as sim:
        for m in order:
            if progress:
                progress(m)
            sigma = fits[0].sigma if fits else None
            # the hysteretic ones take the first tanh fit's timing and initial state; a
            # tanh form fits its own
            ranking = bool(fits) and not CANDIDATES[m].observer
            delay = fits[0].u_delay if ranking else None
            initial = ({n: fits[0].values.get(n, 0.0) for n in INITIAL_STATE} if ranking
                       else None)
            begin = {n: v for n, v in fits[0].values.items() if n in NUISANCE} if fits else None
            try:
                fits.append(fit_candidate(sim, data, base, CANDIDATES[m], fit_vehicle, sigma,
                                          max_evaluations, delay, initial, begin, noise,
                                          start))
            except IdentificationError as exc:
                if not fits:  # the first tanh form must converge: it makes the file
                    raise
                left_out.append(f"{m}: left out of the ranking: {exc}")
    fits.sort(key=lambda f: (not math.isfinite(f.score(data.primary)), f.score(data.primary)))
    return Identification(data, base, fits, fit_vehicle, left_out)



def fit_candidate(sim: PlantSimulator, data: Data, base: Parameters, cand: Candidate,
                  fit_vehicle: bool = False, sigma: dict[str, float] | None = None,
                  max_evaluations: int = MAX_EVALUATIONS, u_delay: float | None = None,
                  initial: dict[str, float] | None = None,
                  begin: dict[str, float] | None = None,
                  noise: dict[str, float] | None = None,
                  start: Mapping[str, float] | None = None) -> Fit:
    """The output-error fit of one candidate.

    A tanh candidate (the observer's) is fitted to :data:`TOLERANCE` with each channel
    weighted by its spread, then again by the residual RMS of the fit before, until those
    settle (at most :data:`MAX_REWEIGHTS` times); every pass must converge. A
    hysteretic one, which only ranks, is fitted once with ``sigma`` (the noise levels of the
    tanh fit), on at most :data:`RANKING_SECONDS` of the fit part, to
    :data:`~cosim.identify.models.RANKING_TOLERANCE` and within :data:`RANKING_EVALUATIONS`;
    one that stops there is kept with a warning that says so (its validation error is then
    what it reached, an upper bound of what the structure can do). ``u_delay`` and
    ``initial`` fix the nuisances (else they are fitted), ``begin`` gives their start.
    ``noise``, the channels' known noise levels, weighs a tanh candidate in one pass (the
    expected cost of a noisy recording is then the noise-free one's plus a constant, so the
    noise-free recording fitted with the noisy fit's levels gives the values that fit tends
    to: its pseudo-true values where the structure is wrong). ``start`` gives the values the
    search begins at (by default ``base``'s and ``begin``'s, which centre its box).
    """
    from scipy.optimize import least_squares

    search = Search(data, base, cand, fit_vehicle, u_delay, initial, begin, start)
    residual = Residual(sim, data, search, RANKING_SECONDS)
    if cand.observer and noise is not None:
        passes = [(_known_levels(noise, residual), TOLERANCE, DIFF_STEP, max_evaluations)]
    elif cand.observer:
        passes = [(residual.spread, TOLERANCE, DIFF_STEP, max_evaluations)]
        passes += [(None, TOLERANCE, DIFF_STEP, max_evaluations)] * MAX_REWEIGHTS
    else:
        passes = [(sigma or residual.spread, RANKING_TOLERANCE, RANKING_DIFF_STEP,
                   RANKING_EVALUATIONS)]
    end = _run_passes(least_squares, residual, cand, passes)
    if cand.observer and noise is not None:  # the levels given, not its own
        end = end._replace(levels=end.weights)
    x = end.x
    values = search.values_of(x)
    spread = _spread(residual, x, end)
    intervals: dict[str, tuple[float, float]] = {}
    if cand.observer:  # the ranking fits report no intervals
        which = [i for i, n in enumerate(search.names) if n not in NUISANCE
                 and not spread.dead[i]]
        ends = profile_intervals(lambda z: residual(z, end.weights), x, spread.fun,
                                 spread.jac, spread.cov, spread.white, which,
                                 (search.lower, search.upper), search.at_bound(x) != 0)
        intervals = {search.names[i]: (search.value_at(i, lo), search.value_at(i, hi))
                     for i, (lo, hi) in ends.items()}
    full = sim.run(search.plant(x), data.time, data.z_r, data.u, road=data.road,
                   u_delay=search.delay_of(x))
    fit_nrmse, val_nrmse, val_esr = _scores(data, residual.cols, full)
    names = search.names
    values_d = dict(zip(names, values.tolist(), strict=True))
    se_d = dict(zip(names, spread.se.tolist(), strict=True))
    warnings = end.warnings + bound_warnings(search, x, values_d)
    warnings += parameter_warnings(names, values_d, se_d, spread.corr, spread.dead, spread.cov)
    warnings += whiteness_warnings(cand.name, end.out, residual.cols, residual.meas,
                                   residual.spread)
    se_w = dict(zip(names, spread.se_white.tolist(), strict=True))
    return Fit(cand, names, search.start, values_d, se_d, se_w, intervals, spread.corr,
               spread.cond, end.levels, fit_nrmse, val_nrmse, val_esr, full, search.plant(x),
               search.delay_of(x), end.evaluations, warnings,
               0.5 * float(spread.fun @ spread.fun), end.weights)


def _known_levels(noise: dict[str, float], residual: Residual) -> dict[str, float]:
    """The given noise level of each channel the fit compares, checked: each named, > 0."""
    levels = {}
    for c in residual.meas:
        level = noise.get(c)
        if not (isinstance(level, (int, float)) and math.isfinite(level) and level > 0):
            raise UsageError(f"noise: channel {c}: a level > 0 in its unit, got {level!r}")
        levels[c] = float(level)
    return levels


class _End(NamedTuple):
    """Where the passes of a fit ended: x, its fitted outputs, the noise levels the last pass
    was weighted by (x is that cost's optimum), the levels its residuals give (their RMS),
    the last pass's finite-difference step, the evaluations and the passes' warnings."""

    x: np.ndarray
    out: np.ndarray
    weights: dict[str, float]
    levels: dict[str, float]
    step: float
    evaluations: int
    warnings: list[str]


_Pass = tuple[dict[str, float] | None, float, float, int]


def _run_passes(least_squares: Callable[..., Any], residual: Residual, cand: Candidate,
                passes: list[_Pass]) -> _End:
    """The least-squares passes, each weighted by the given noise levels (None: the residual
    RMS of the pass before), until the levels settle."""
    search, data = residual.search, residual.data
    x = search.x0()
    evaluations = 0
    warnings: list[str] = []
    res = None
    held = None
    weights = residual.spread
    for given, tol, step, budget in passes:
        used = weights = given if given is not None else weights
        try:
            solved = solve(least_squares, partial(residual, sigma=weights), x, search.lower,
                           search.upper, search.at_bound, budget, step, held, method="trf",
                           ftol=tol, xtol=tol, gtol=tol)
        except SimulationError as exc:
            raise IdentificationError(f"{data.path}: the {cand.name} fit failed: {exc}") from None
        res, held = solved.res, solved.held
        evaluations += solved.evaluations
        warnings += _pass_warnings(solved, cand, data, evaluations)
        x = solved.x
        out = residual.fitted(x)
        rms = residual.rms(out)
        spread = residual.spread
        # floor: a noise-free channel weighs as if its noise were 1e-9 of its spread
        weights = {c: max(rms[c], 1e-9 * spread[c]) for c in residual.meas}
        if given is None and all(abs(weights[c] / used[c] - 1) < WEIGHT_TOLERANCE
                                 for c in residual.meas):
            break  # the noise levels the fit was weighted by are the residuals' own
    assert res is not None
    # the weights of the last pass, not the levels its residuals give: where the structure
    # is wrong the channels pull the values apart and their balance moves with the weights
    # (seed 212's tanh fit to a Bouc-Wen damper: weighted by its residual RMS, 1-3 % off the
    # levels it was fitted with, the optimum's c_0 is 25.1 instead of 32.1, 3.8 of its
    # standard errors), so x is the optimum of the cost weighted by them only
    return _End(x, out, used, weights, step, evaluations, warnings)


def _pass_warnings(solved: Solved, cand: Candidate, data: Data, evaluations: int
                   ) -> list[str]:
    """Raises for a tanh candidate's pass that did not converge; a warning for a ranking
    candidate's that stopped."""
    # a residual at rounding level has nothing left to gain: the fit is exact (a
    # noise-free recording), whatever the tolerances' test made of its last digits
    res = solved.res
    exact = not solved.converged and res.cost <= EXACT_COST * len(res.fun)
    if not np.all(np.isfinite(solved.x)) or (not solved.converged and not exact
                                              and cand.observer):
        raise IdentificationError(
            f"{data.path}: the {cand.name} fit did not converge in {evaluations} "
            f"evaluations (cost {res.cost:.4g}): the recording may not excite the damper "
            f"enough, or the start values (--params) are too far off (allow more with "
            f"--max-evaluations, or leave the model out with --model)")
    if not solved.converged and not exact:
        return [f"the fit stopped after {evaluations} evaluations without "
                "converging: its scores are what it reached, not the best the "
                f"{cand.name} structure can do"]
    return []


class _Spread(NamedTuple):
    """The standard errors and correlations at the optimum, with what they come from."""

    fun: np.ndarray
    jac: np.ndarray
    cov: np.ndarray
    white: np.ndarray
    cond: float
    dead: np.ndarray
    se: np.ndarray
    se_white: np.ndarray
    corr: np.ndarray


def _spread(residual: Residual, x: np.ndarray, end: _End) -> _Spread:
    search = residual.search
    values = search.values_of(x)
    # the Jacobian anew at the optimum, by central differences: least_squares' own res.jac
    # can be one from an earlier iterate (a fit started at the optimum reported standard
    # errors up to 8x too small)
    h = end.step
    weights = end.weights
    fun = residual.scaled(end.out, weights)  # residual(x, weights), from the last simulation
    jac = np.empty((len(fun), len(x)))
    for j in range(len(x)):
        e = np.zeros(len(x))
        e[j] = h
        jac[:, j] = (residual(x + e, weights) - residual(x - e, weights)) / (2 * h)
    cov, white, cond, dead = covariance(jac, fun, len(search.names), len(residual.meas))
    linear, p0 = search.linear, search.p0
    se_log = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    se = np.where(linear, p0, values) * se_log
    se[dead] = math.inf
    se_white = np.where(linear, p0, values) * np.sqrt(np.clip(np.diag(white), 0.0, None))
    se_white[dead] = math.inf
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se_log, se_log)
    corr[dead, :] = np.nan
    corr[:, dead] = np.nan
    np.fill_diagonal(corr, 1.0)
    return _Spread(fun, jac, cov, white, cond, dead, se, se_white, corr)


def _scores(data: Data, cols: dict[str, int], full: np.ndarray
            ) -> tuple[dict[str, float], dict[str, float], dict[str, float]]:
    """Each channel's NRMSE on the fit part, NRMSE and ESR on the validation part."""
    fit_nrmse, val_nrmse, val_esr = {}, {}, {}
    first, n_fit = data.first, data.n_fit
    for c, col in cols.items():
        m = data.measured[c]
        fit_nrmse[c] = _safe(nrmse, full[first:n_fit, col], m[first:n_fit])
        val_nrmse[c] = _safe(nrmse, full[n_fit:, col], m[n_fit:])
        val_esr[c] = _safe(esr, full[n_fit:, col], m[n_fit:])
    return fit_nrmse, val_nrmse, val_esr


def _safe(metric: Callable[[np.ndarray, np.ndarray], float], est: np.ndarray,
          act: np.ndarray) -> float:
    try:
        return metric(est, act)
    except CosimUserError:  # a constant channel (e.g. no motion in the validation part)
        return math.nan

