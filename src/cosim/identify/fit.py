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
start value. With them, linearly, the nuisances a real recording has: when the duty acts
after its sample (:data:`DUTY_DELAY`) and the plant's state at the first sample
(:data:`INITIAL_STATE`: a recording starts in motion).

The fit sees the first part of the recording, after an optional transient; the last part,
the validation part, is simulated on from there and scored only (NRMSE of eq 21, ESR of eq
20, simulated against measured).

Standard errors come from the Jacobian J of the weighted residuals at the optimum: the
autocorrelation-consistent sandwich (J^T J)^-1 S (J^T J)^-1 (:mod:`cosim.identify.uncertainty`;
for white residuals the classical (J^T J)^-1 s^2, also reported), mapped from the logarithms to the
values (sigma_p = p sigma_log p); the correlations from the same matrix. A
parameter whose relative standard error is large, a pair whose correlation is near +-1 and a
direction of (numerically) zero sensitivity are reported as not determined by the data.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.errors import CosimUserError, UsageError
from cosim.experiments.metrics import esr, nrmse
from cosim.hil.replay import Recording
from cosim.identify.models import (
    CANDIDATES,
    RANKING_DIFF_STEP,
    RANKING_TOLERANCE,
    VEHICLE_PARAMETERS,
    Candidate,
)
from cosim.identify.plant import OUTPUTS, ROADS, PlantSimulator, SimulationError
from cosim.identify.uncertainty import confounded, covariance, profile_intervals
from cosim.vehicle.params import Parameters

#: The logical fields of an identification recording (``--columns`` maps them): replay's,
#: plus the road displacement under the wheel (required) and the LVDT's deflection.
FIELDS = ("time", "acc_s", "acc_us", "u", "F_D", "z_r", "z_def")
#: Measured channels that can enter the residual, and the plant output each is compared with.
CHANNELS = {"F_D": "F_D", "z_def": "z_def", "acc_s": "acc_s_clean", "acc_us": "acc_us_clean"}
#: Channels that measure the damper: a recording needs one of them.
DAMPER_CHANNELS = ("F_D", "z_def")
UNITS = {"F_D": "N", "z_def": "m", "acc_s": "m/s2", "acc_us": "m/s2"}

#: Least lengths: the fit part after the transient, and the validation part, s.
MIN_FIT_SECONDS = 1.0
MIN_VALIDATION_SECONDS = 0.5
MIN_SAMPLES = 200
#: A relative standard error above this, or a correlation above this in magnitude, is reported.
MAX_RELATIVE_ERROR = 0.5
MAX_CORRELATION = 0.98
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
#: Each parameter is searched within [start / BOUND_FACTOR, start * BOUND_FACTOR] (chosen: an
#: order of magnitude either way; unbounded, a wrong structure drives a_vel to 1e40, where the
#: tanh is a sign function and the plant's sub-steps take minutes a simulation). A value
#: that ends on a bound is reported.
BOUND_FACTOR = 10.0
#: The duty's delay, fitted by default: the name it has among the fitted values, and its
#: search range, s (chosen: from two samples before its sample at 1 kHz, the package's own
#: Gauss-Seidel order being one, to 20 ms of amplifier latency) and its start (0: a
#: zero-order hold from the sample, as a DAQ's command acts).
DUTY_DELAY = "u_delay"
MAX_DUTY_LEAD = 0.002
MAX_DUTY_DELAY = 0.02
#: The plant's state at the first sample (QoVPlant's x0 parameters), fitted with a tanh
#: candidate when the fit starts there (no --transient): a recording starts in motion, and
#: the body mode's transient outlasts any one would leave out (at 1 s, 0.6 % of a_disp on a
#: noise-free recording; after a transient, the start's fast parts are undetermined). Each:
#: (scale the search steps in, bound of the search), SI units (chosen: a rig's motions).
INITIAL_STATE = {"x0_z_def": (1e-3, 0.05), "x0_dz_s": (0.1, 1.0), "x0_t_def": (1e-4, 0.01),
                 "x0_dz_us": (0.1, 1.0), "x0_F_ER": (1.0, 1000.0)}
#: Fitted quantities that are not parameters of the damper or the vehicle.
NUISANCE = (DUTY_DELAY, *INITIAL_STATE)


class IdentificationError(CosimUserError, ValueError):
    """A recording cannot be identified from, or a fit failed; the message names the file."""


@dataclass(frozen=True)
class Data:
    """A recording checked for identification, split into its fit and validation parts."""

    path: Path
    time: np.ndarray
    z_r: np.ndarray
    u: np.ndarray
    measured: dict[str, np.ndarray]  # channel -> samples, the channels of the residual
    n_fit: int  # samples [0, n_fit) are the fit part, [n_fit, n) the validation part
    first: int  # first sample of the fit part's residual (after the transient)
    road: str = "spline"  # how the road is taken between samples (cosim.identify.plant)
    u_delay: float | None = None  # s, when the duty acts after its sample; None: fitted

    @property
    def spacing(self) -> float:
        """The median sample spacing, s."""
        return float(np.median(np.diff(self.time)))

    @property
    def primary(self) -> str:
        """The channel the candidates are ranked by: the force when measured, else the
        deflection."""
        return next(c for c in DAMPER_CHANNELS if c in self.measured)

    @property
    def validation_start(self) -> float:
        return float(self.time[self.n_fit])


#: s, the widest median sample spacing a fit takes (chosen: 50 Hz, five samples per period
#: of a 1:5 rig's 10 Hz wheel-hop mode; a time column in ms reads 1 000 times wider).
MAX_SPACING = 0.02


def prepare(rec: Recording, *, validation: float = 0.3, transient: float = 0.0,
            outputs: Sequence[str] | None = None, road: str = "spline",
            u_delay: float | None = None) -> Data:
    """Check a recording (loaded with :data:`FIELDS`) for identification and split it.

    ``road`` and ``u_delay`` say how the road and the duty are taken between samples
    (:mod:`cosim.identify.plant`); ``u_delay`` None fits the duty's delay.

    Raises :class:`IdentificationError` naming the file for: no road column, neither force nor
    deflection, too short a recording, a duty or a road that never varies in the fit part.
    """
    if road not in ROADS:
        raise UsageError(f"--road: one of {', '.join(ROADS)}, got {road!r}")
    src = rec.path
    z_r = rec.column("z_r")
    if z_r is None:
        raise IdentificationError(f"{src}: missing column for z_r, the road displacement "
                                  "under the wheel (the rig actuator's position), which drives "
                                  "the simulated quarter car (map it with --columns z_r=NAME)")
    if not 0.05 <= validation <= 0.8:
        raise UsageError(f"--validation: a fraction in [0.05, 0.8], got {validation!r}")
    if not 0 <= transient < math.inf:
        raise UsageError(f"--transient: a time >= 0 s, got {transient!r}")
    present = [c for c in CHANNELS if rec.column(c) is not None]
    chosen = list(outputs) if outputs else present
    for c in chosen:
        if c not in CHANNELS:
            raise UsageError(f"--outputs: unknown channel {c!r} (channels: "
                                      f"{', '.join(CHANNELS)})")
        if c not in present:
            raise IdentificationError(f"{src}: --outputs names {c}, which the recording has "
                                      "no column for")
    if not any(c in chosen for c in DAMPER_CHANNELS):
        raise IdentificationError(f"{src}: no measured damper force (F_D, a load cell) or "
                                  "deflection (z_def, an LVDT) to fit the damper to (map the "
                                  "columns with --columns F_D=NAME,z_def=NAME)")
    t = rec.time
    spacing = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    if spacing > MAX_SPACING:
        raise IdentificationError(
            f"{src}: the samples are {spacing:g} s apart (the median spacing of the time "
            f"column): the fit needs at least {1 / MAX_SPACING:g} samples per second. Is the "
            "time in milliseconds? cosim reads seconds: convert the column")
    lead = duty_lead(spacing)
    if u_delay is not None and not -lead <= u_delay <= MAX_DUTY_DELAY:
        raise UsageError(f"--duty-delay: fit, or a time in [{-lead:g}, {MAX_DUTY_DELAY:g}] s "
                         f"(at this recording's {spacing:g} s spacing), got {u_delay!r}")
    duration = float(t[-1] - t[0])
    t_val = float(t[0]) + (1.0 - validation) * duration
    n_fit = int(np.searchsorted(t, t_val))
    first = int(np.searchsorted(t, t[0] + transient - 1e-12))
    need = (transient + MIN_FIT_SECONDS) / (1.0 - validation)
    need = max(need, MIN_VALIDATION_SECONDS / validation)
    if (duration < need - 1e-9 or n_fit - first < MIN_SAMPLES
            or len(t) - n_fit < MIN_SAMPLES // 2):
        raise IdentificationError(
            f"{src}: too short to identify from: {duration:.3g} s in {len(t)} samples; needs at "
            f"least {need:.3g} s ({transient:g} s transient and {MIN_FIT_SECONDS:g} s to fit, "
            f"{validation:.0%} of it kept for validation, >= {MIN_VALIDATION_SECONDS:g} s) and "
            f"{MIN_SAMPLES} samples to fit")
    u_fit = rec.u[:n_fit]
    if float(np.ptp(u_fit)) < 1e-6:
        raise IdentificationError(
            f"{src}: the duty u never varies in the fit part (always {u_fit[0]:g}): the "
            "yield force f_c and the damper's lag cannot be told apart from the motion alone; "
            "record with a varying duty (e.g. the random PWM of section 4.1)")
    if float(np.ptp(z_r[:n_fit])) == 0.0:
        raise IdentificationError(f"{src}: the road z_r never moves in the fit part: nothing "
                                  "excites the damper")
    measured = {c: np.asarray(rec.column(c), dtype=float) for c in CHANNELS if c in chosen}
    for c, values in measured.items():  # a flat channel has no scale to weigh its residual by
        if float(np.ptp(values[first:n_fit])) == 0.0:
            others = ",".join(k for k in measured if k != c)
            raise IdentificationError(
                f"{src}: column {c} is constant in the fit part (always {values[first]:g}): "
                "is the sensor unplugged? Leave it out"
                + (f" with --outputs {others}" if others else "") + " or fix the recording")
    return Data(src, t, np.asarray(z_r, dtype=float), rec.u, measured, n_fit, first, road,
                u_delay)


def duty_lead(spacing: float) -> float:
    """s, how far before its sample a duty may act in the search: MAX_DUTY_LEAD, or two
    samples of a slower recording."""
    return max(MAX_DUTY_LEAD, 2.0 * spacing)


def initial_bounds(data: Data) -> dict[str, float]:
    """The search bound of each initial state: :data:`INITIAL_STATE`'s, narrowed to twice
    what the recording shows where it measures the quantity (the deflection by the LVDT,
    the ER force by the load cell's whole force): a wrong damper structure otherwise buys a
    better fit of its first second with a start no rig had."""
    out = {n: v[1] for n, v in INITIAL_STATE.items()}
    for name, channel in (("x0_z_def", "z_def"), ("x0_F_ER", "F_D")):
        if channel in data.measured:
            seen = 2.0 * float(np.max(np.abs(data.measured[channel][:data.n_fit])))
            out[name] = min(out[name], max(seen, 10 * INITIAL_STATE[name][0]))
    return out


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
    sigma: dict[str, float]  # channel -> noise level the residual was weighted by
    fit_nrmse: dict[str, float]  # channel -> NRMSE on the fit part (after the transient)
    validation_nrmse: dict[str, float]  # channel -> NRMSE on the validation part
    validation_esr: dict[str, float]  # channel -> ESR on the validation part
    simulated: np.ndarray  # plant OUTPUTS over the whole recording, fitted values
    plant: dict[str, float | int]  # every plant parameter of the fitted model
    u_delay: float  # s, when the duty acts after its sample (fitted or given)
    evaluations: int
    warnings: list[str] = field(default_factory=list)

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
             max_evaluations: int = MAX_EVALUATIONS) -> Identification:
    """Fit every candidate of ``models`` to ``data``, starting from ``base``; rank them.

    The tanh candidates (the observer's) come first, each to convergence; the hysteretic
    ones after them, weighted by the noise levels the first tanh fit found (see
    :func:`fit_candidate`); a later candidate starts its nuisances at the first fit's, and
    one whose fit fails is left out of the ranking with the reason (``left_out``). Raises
    :class:`~cosim.errors.UsageError` for an unknown model or no tanh candidate,
    :class:`IdentificationError` when the first tanh candidate's fit does not converge
    within ``max_evaluations`` per pass.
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
                                          max_evaluations, delay, initial, begin))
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
                  begin: dict[str, float] | None = None) -> Fit:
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
    """
    from scipy.optimize import least_squares

    fixed = {**cand.plant_values(base), **(initial or {})}
    delay = data.u_delay if u_delay is None else u_delay
    names = (cand.free + (VEHICLE_PARAMETERS if fit_vehicle else ())
             + ((DUTY_DELAY,) if delay is None else ())
             + (tuple(INITIAL_STATE) if initial is None and cand.observer
                and data.first == 0 else ()))
    start = {n: (begin or {}).get(n, 0.0) if n in NUISANCE else float(fixed[n])
             for n in names}
    for n, v in start.items():
        if n not in NUISANCE and not v > 0:
            raise IdentificationError(f"--params: the start value of {n} is {v!r}; the fit "
                                      "needs positive start values")
    # log parameters, except the nuisance ones: linear, in their scale (the delay's: samples)
    linear = np.array([n in NUISANCE for n in names])
    dt = data.spacing
    scale = {DUTY_DELAY: dt, **{n: v[0] for n, v in INITIAL_STATE.items()}}
    reach = {DUTY_DELAY: (-duty_lead(dt), MAX_DUTY_DELAY),
             **{n: (-b, b) for n, b in initial_bounds(data).items()}}
    p0 = np.array([scale[n] if n in NUISANCE else start[n] for n in names])
    bound = math.log(BOUND_FACTOR)
    lower = np.array([reach[n][0] / scale[n] if n in NUISANCE else -bound for n in names])
    upper = np.array([reach[n][1] / scale[n] if n in NUISANCE else bound for n in names])
    first = data.first
    nf = data.n_fit
    if not cand.observer:
        nf = min(nf, int(np.searchsorted(data.time, data.time[first] + RANKING_SECONDS)))
    cols = {c: OUTPUTS.index(CHANNELS[c]) for c in data.measured}
    meas = {c: v[first:nf] for c, v in data.measured.items()}
    sl = slice(0, nf)

    def values_of(x: np.ndarray) -> np.ndarray:
        return np.where(linear, p0 * x, p0 * np.exp(np.where(linear, 0.0, x)))

    def value_at(i: int, xi: float) -> float:
        return float(p0[i] * xi) if linear[i] else float(p0[i] * math.exp(xi))

    def plant(x: np.ndarray) -> dict[str, float | int]:
        v = dict(zip(names, values_of(x).tolist(), strict=True))
        v.pop(DUTY_DELAY, None)  # a timing, not a plant parameter
        out = {**fixed, **v}
        for name, src in cand.tied:
            # the ratio first: 1.0 keeps the two equal to the last bit (the plant refuses
            # |gamma| > beta)
            out[name] = out[src] * (float(fixed[name]) / float(fixed[src]))
        return out

    def delay_of(x: np.ndarray) -> float:
        return float(values_of(x)[names.index(DUTY_DELAY)]) if delay is None else delay

    def simulate(x: np.ndarray, part: slice) -> np.ndarray:
        return sim.run(plant(x), data.time[part], data.z_r[part], data.u[part],
                       road=data.road, u_delay=delay_of(x))

    def scaled(out: np.ndarray, sigma: dict[str, float]) -> np.ndarray:
        """The weighted residual of simulated outputs (from the first fitted sample)."""
        r = np.concatenate([(out[:, cols[c]] - meas[c]) / sigma[c] for c in meas])
        return r if np.all(np.isfinite(r)) else np.full(r.shape, 1e10)

    def residual(x: np.ndarray, sigma: dict[str, float]) -> np.ndarray:
        try:
            out = simulate(x, sl)[first:]
        except SimulationError:
            out = np.full((nf - first, len(OUTPUTS)), np.nan)
        return scaled(out, sigma)

    spread = {c: max(float(np.std(v)), 1e-300) for c, v in meas.items()}
    x = np.array([start[n] / scale[n] if n in NUISANCE else 0.0 for n in names])
    evaluations = 0
    warnings: list[str] = []
    if cand.observer:
        passes = [(spread, TOLERANCE, DIFF_STEP, max_evaluations)]
        passes += [(None, TOLERANCE, DIFF_STEP, max_evaluations)] * MAX_REWEIGHTS
    else:
        passes = [(sigma or spread, RANKING_TOLERANCE, RANKING_DIFF_STEP, RANKING_EVALUATIONS)]
    res = None
    weights = spread
    for given, tol, step, budget in passes:
        used = weights = given if given is not None else weights
        try:
            res = least_squares(residual, x, args=(weights,), method="trf", diff_step=step,
                                ftol=tol, xtol=tol, gtol=tol, max_nfev=budget,
                                bounds=(lower, upper))
        except SimulationError as exc:
            raise IdentificationError(f"{data.path}: the {cand.name} fit failed: {exc}") from None
        evaluations += res.nfev
        # a residual at rounding level has nothing left to gain: the fit is exact (a
        # noise-free recording), whatever the tolerances' test made of its last digits
        exact = res.status == 0 and res.cost <= EXACT_COST * len(res.fun)
        if not np.all(np.isfinite(res.x)) or (res.status <= 0 and not exact
                                                and cand.observer):
            raise IdentificationError(
                f"{data.path}: the {cand.name} fit did not converge in {evaluations} "
                f"evaluations (cost {res.cost:.4g}): the recording may not excite the damper "
                f"enough, or the start values (--params) are too far off (allow more with "
                f"--max-evaluations, or leave the model out with --model)")
        if res.status <= 0 and not exact:
            warnings.append(f"the fit stopped after {evaluations} evaluations without "
                            "converging: its scores are what it reached, not the best the "
                            f"{cand.name} structure can do")
        x = res.x
        out = simulate(x, sl)[first:]
        rms = {c: float(np.sqrt(np.mean((out[:, cols[c]] - meas[c]) ** 2))) for c in meas}
        # floor: a noise-free channel weighs as if its noise were 1e-9 of its spread
        weights = {c: max(rms[c], 1e-9 * spread[c]) for c in meas}
        if given is None and all(abs(weights[c] / used[c] - 1) < WEIGHT_TOLERANCE
                                 for c in meas):
            break  # the noise levels the fit was weighted by are the residuals' own
    assert res is not None
    values = values_of(x)
    # the Jacobian anew at the optimum, by central differences: least_squares' own res.jac
    # can be one from an earlier iterate (a fit started at the optimum reported standard
    # errors up to 8x too small)
    h = step
    fun = scaled(out, weights)  # residual(x, weights), from the last pass's simulation of x
    jac = np.empty((len(fun), len(x)))
    for j in range(len(x)):
        e = np.zeros(len(x))
        e[j] = h
        jac[:, j] = (residual(x + e, weights) - residual(x - e, weights)) / (2 * h)
    cov, white, cond, dead = covariance(jac, fun, len(names), len(meas))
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
    intervals: dict[str, tuple[float, float]] = {}
    if cand.observer:  # the ranking fits report no intervals
        which = [i for i, n in enumerate(names) if n not in NUISANCE and not dead[i]]
        ends = profile_intervals(lambda z: residual(z, weights), x, fun, jac, cov, white,
                                 which, (lower, upper))
        intervals = {names[i]: (value_at(i, lo), value_at(i, hi)) for i, (lo, hi) in ends.items()}
    full = sim.run(plant(x), data.time, data.z_r, data.u, road=data.road,
                   u_delay=delay_of(x))
    fit_nrmse, val_nrmse, val_esr = {}, {}, {}
    n_fit = data.n_fit
    for c, col in cols.items():
        m = data.measured[c]
        fit_nrmse[c] = _safe(nrmse, full[first:n_fit, col], m[first:n_fit])
        val_nrmse[c] = _safe(nrmse, full[n_fit:, col], m[n_fit:])
        val_esr[c] = _safe(esr, full[n_fit:, col], m[n_fit:])
    values_d = dict(zip(names, values.tolist(), strict=True))
    se_d = dict(zip(names, se.tolist(), strict=True))
    warnings += [f"{n}: at the bound of the search ({values_d[n]:.6g}, {BOUND_FACTOR:g} times "
                 f"or 1/{BOUND_FACTOR:g} of its start {start[n]:g}): the data want a value "
                 "further off, or this structure does not fit them (start elsewhere with "
                 "--params)" for i, n in enumerate(names)
                 if not linear[i] and abs(x[i]) > 0.999 * bound]
    warnings += [f"{n}: at the bound of the search ({values_d[n]:.6g} s): the duty acts "
                 "further off its sample than the search allows; check the u column's timing"
                 for i, n in enumerate(names) if n == DUTY_DELAY
                 and min(x[i] - lower[i], upper[i] - x[i]) < 1e-3 * (upper[i] - lower[i])]
    warnings += _warnings(names, values_d, se_d, corr, dead, cov)
    warnings += _whiteness(cand.name, out, cols, meas, spread)
    se_w = dict(zip(names, se_white.tolist(), strict=True))
    return Fit(cand, names, start, values_d, se_d, se_w, intervals, corr, cond, weights, fit_nrmse,
               val_nrmse, val_esr, full, plant(x), delay_of(x), evaluations, warnings)


def _safe(metric: Callable[[np.ndarray, np.ndarray], float], est: np.ndarray,
          act: np.ndarray) -> float:
    try:
        return metric(est, act)
    except CosimUserError:  # a constant channel (e.g. no motion in the validation part)
        return math.nan


def _warnings(names: Sequence[str], values: dict[str, float], se: dict[str, float],
              corr: np.ndarray, dead: np.ndarray, cov: np.ndarray) -> list[str]:
    out = []
    for i, n in enumerate(names):
        if n in INITIAL_STATE:
            continue  # a nuisance the fit needs, not a finding
        if dead[i]:
            out.append(f"{n}: not determined by the data (the outputs do not change with it, "
                       "alone or with the others)")
        elif n not in NUISANCE and se[n] > MAX_RELATIVE_ERROR * abs(values[n]):
            out.append(f"{n}: poorly determined (standard error {se[n] / abs(values[n]):.0%} "
                       "of its value)")
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            if names[i] in INITIAL_STATE or names[j] in INITIAL_STATE:
                continue
            r = corr[i, j]
            if np.isfinite(r) and abs(r) > MAX_CORRELATION:
                out.append(confounded(names, values, cov, i, j, r, DUTY_DELAY))
    return out


def _whiteness(model: str, out: np.ndarray, cols: dict[str, int],
               meas: dict[str, np.ndarray], spread: dict[str, float]) -> list[str]:
    """A warning per channel whose residual is far from white: the standard errors assume it."""
    warn = []
    for c, col in cols.items():
        r = out[:, col] - meas[c]
        if float(np.std(r)) < 1e-6 * spread[c]:
            continue  # noise-free: nothing to judge
        r = r - r.mean()
        rho = float(r[1:] @ r[:-1] / (r @ r))
        if rho > 0.5:
            warn.append(f"residual of {c}: correlated from sample to sample (lag-1 "
                        f"autocorrelation {rho:.2f}): the {model} model misses part of what the "
                        "damper does; the standard errors allow for the correlation, not for "
                        "the bias a wrong model gives")
    return warn
