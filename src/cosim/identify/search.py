"""One candidate's least-squares problem: the coordinates it is searched in (the logarithms of
the parameters, each within a factor :data:`BOUND_FACTOR` of its --params value; the
nuisances linearly, in their scale), its weighted residual over the fit part, and the search
of the box that holds what ends on a bound there (:func:`solve`).

scipy's trust-region reflective method (``least_squares(method="trf")``) keeps its iterates
strictly inside the box. Where the optimum has a parameter on a bound (a wrong damper
structure does: the tanh fitted to a Bouc-Wen damper drives tau to its lower bound with a
gradient 400 times the others' and a_disp, which the data hardly determine, down to its
own), the parameter is approached but never reached: a step with an outward part in it is
cut where it meets the bound (or reflected), so the steps of all the others shrink with it,
and the fit crawls along the bounds (400 evaluations from 1141.26 to 1141.19, 800 to 1141.15)
while the values still move by several of their standard errors. Its Jacobian is right
(central differences of 1e-7 to 1e-4 agree to 1e-4), rescaling by it (``x_scale="jac"``)
crawls alike, and the active-set ``dogbox`` falls into another minimum (cost 1150).

So :func:`solve` runs in rounds (:data:`ROUND` evaluations): after a round that did not
converge, a quantity on its bound (:meth:`Search.at_bound`, the bound warning's rule) whose
cost falls outward is set on the bound and held, and the others are fitted on from there; a
held one whose cost falls inward is let go. The fit has converged when a round converges and
every held one stays. A fit that converges in its first round is what it was without them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import numpy as np

from cosim.errors import UsageError
from cosim.identify.models import CANDIDATES, VEHICLE_PARAMETERS, Candidate
from cosim.identify.nuisances import (
    DUTY_DELAY,
    INITIAL_STATE,
    MAX_DUTY_DELAY,
    NUISANCE,
    duty_lead,
)
from cosim.identify.plant import OUTPUTS, PlantSimulator, SimulationError
from cosim.identify.recording import CHANNELS, Data, IdentificationError, initial_bounds
from cosim.vehicle.params import Parameters

#: Each parameter is searched within [start / BOUND_FACTOR, start * BOUND_FACTOR] (chosen: an
#: order of magnitude either way; unbounded, a wrong structure drives a_vel to 1e40, where the
#: tanh is a sign function and the plant's sub-steps take minutes a simulation). A value
#: that ends on a bound is reported.
BOUND_FACTOR = 10.0


class Search:
    """The fitted quantities of one candidate, their start values and the search's
    coordinates x: a parameter p = p0 e^x, a nuisance p = p0 x (p0 its scale).

    ``base`` (and ``begin``, the nuisances') centres the search box and fixes what is not
    fitted; ``start`` (fitted quantity -> value) is where the search begins inside that box,
    by default its centre. A name of ``start`` this candidate does not fit is left alone (the
    other candidates of an identification may); a start outside the box is refused."""

    def __init__(self, data: Data, base: Parameters, cand: Candidate, fit_vehicle: bool,
                 u_delay: float | None, initial: dict[str, float] | None,
                 begin: dict[str, float] | None,
                 start: Mapping[str, float] | None = None) -> None:
        self.cand = cand
        self.fixed = {**cand.plant_values(base), **(initial or {})}
        fixed = self.fixed
        self.delay = delay = data.u_delay if u_delay is None else u_delay
        self.names = names = (cand.free + (VEHICLE_PARAMETERS if fit_vehicle else ())
                              + ((DUTY_DELAY,) if delay is None else ())
                              + (tuple(INITIAL_STATE) if initial is None and cand.observer
                                 and data.first == 0 else ()))
        self.centre = centre = {n: (begin or {}).get(n, 0.0) if n in NUISANCE
                                else float(fixed[n]) for n in names}
        for n, v in centre.items():
            if n not in NUISANCE and not v > 0:
                raise IdentificationError(f"--params: the start value of {n} is {v!r}; the "
                                          "fit needs positive start values")
        # log parameters, except the nuisance ones: linear, in their scale (the delay's:
        # samples)
        self.linear = np.array([n in NUISANCE for n in names])
        dt = data.spacing
        self.scale = scale = {DUTY_DELAY: dt, **{n: v[0] for n, v in INITIAL_STATE.items()}}
        reach = {DUTY_DELAY: (-duty_lead(dt), MAX_DUTY_DELAY),
                 **{n: (-b, b) for n, b in initial_bounds(data).items()}}
        self.p0 = np.array([scale[n] if n in NUISANCE else centre[n] for n in names])
        self.bound = bound = math.log(BOUND_FACTOR)
        self.lower = np.array([reach[n][0] / scale[n] if n in NUISANCE else -bound
                               for n in names])
        self.upper = np.array([reach[n][1] / scale[n] if n in NUISANCE else bound
                               for n in names])
        self.start = {**centre, **_checked_start(start or {}, names)}
        self._check_inside()

    def _check_inside(self) -> None:
        """Refuses a start outside the search box, naming the quantity and the box."""
        for i, (n, xi) in enumerate(zip(self.names, self.x0(), strict=True)):
            if not self.lower[i] <= xi <= self.upper[i]:
                lo, hi = self.value_at(i, self.lower[i]), self.value_at(i, self.upper[i])
                raise UsageError(f"start: {n} = {self.start[n]!r} is outside the search box "
                                 f"[{lo:.6g}, {hi:.6g}] (centred on the --params value; start "
                                 "inside it, or centre the box elsewhere with --params)")

    def at_bound(self, x: np.ndarray) -> np.ndarray:
        """Per fitted quantity, -1 / +1 where x is on its lower / upper bound (a parameter
        within 0.1 % of the log-range's half, the duty's delay within 0.1 % of its range), 0
        elsewhere and for the initial state (its bounds only keep the search sane)."""
        lower, upper = self.lower, self.upper
        side = np.where(x - lower < upper - x, -1, 1)
        near = np.where(self.linear, np.minimum(x - lower, upper - x) < 1e-3 * (upper - lower),
                        np.abs(x) > 0.999 * self.bound)
        near &= np.array([not self.linear[i] or n == DUTY_DELAY
                          for i, n in enumerate(self.names)], dtype=bool)
        return np.where(near, side, 0)

    def x0(self) -> np.ndarray:
        """The start values' coordinates."""
        return np.array([self.start[n] / self.scale[n] if n in NUISANCE
                         else math.log(self.start[n] / self.centre[n]) for n in self.names])

    def values_of(self, x: np.ndarray) -> np.ndarray:
        linear, p0 = self.linear, self.p0
        return np.where(linear, p0 * x, p0 * np.exp(np.where(linear, 0.0, x)))

    def value_at(self, i: int, xi: float) -> float:
        return float(self.p0[i] * xi) if self.linear[i] else float(self.p0[i] * math.exp(xi))

    def plant(self, x: np.ndarray) -> dict[str, float | int]:
        """Every plant parameter at x."""
        fixed = self.fixed
        v = dict(zip(self.names, self.values_of(x).tolist(), strict=True))
        v.pop(DUTY_DELAY, None)  # a timing, not a plant parameter
        out = {**fixed, **v}
        for name, src in self.cand.tied:
            # the ratio first: 1.0 keeps the two equal to the last bit (the plant refuses
            # |gamma| > beta)
            out[name] = out[src] * (float(fixed[name]) / float(fixed[src]))
        return out

    def delay_of(self, x: np.ndarray) -> float:
        """s, when the duty acts after its sample at x (fitted or given)."""
        if self.delay is None:
            return float(self.values_of(x)[self.names.index(DUTY_DELAY)])
        return self.delay


def fittable() -> frozenset[str]:
    """Every quantity some candidate can fit (a start may name any of them)."""
    free = {n for c in CANDIDATES.values() for n in c.free}
    return frozenset(free | set(VEHICLE_PARAMETERS) | set(NUISANCE))


def _checked_start(start: Mapping[str, float], names: tuple[str, ...]) -> dict[str, float]:
    """The start values of ``names`` in ``start``, checked: every name one a fit knows, every
    value a finite number (a parameter's > 0)."""
    known = fittable()
    for n, v in start.items():
        if n not in known:
            raise UsageError(f"start: {n!r} is not a quantity a fit adjusts (one of "
                             f"{', '.join(sorted(known))})")
        ok = isinstance(v, (int, float)) and math.isfinite(v) and (n in NUISANCE or v > 0)
        if not ok:
            raise UsageError(f"start: {n} needs a finite number"
                             + ("" if n in NUISANCE else " > 0") + f", got {v!r}")
    return {n: float(start[n]) for n in names if n in start}


class Residual:
    """The weighted residual of a search over the fit part (a ranking fit's: at most
    ``ranking_seconds`` of it), from its first fitted sample."""

    def __init__(self, sim: PlantSimulator, data: Data, search: Search,
                 ranking_seconds: float) -> None:
        self.sim, self.data, self.search = sim, data, search
        first = self.first = data.first
        nf = data.n_fit
        if not search.cand.observer:
            nf = min(nf, int(np.searchsorted(data.time, data.time[first] + ranking_seconds)))
        self.nf = nf
        self.cols = {c: OUTPUTS.index(CHANNELS[c]) for c in data.measured}
        self.meas = {c: v[first:nf] for c, v in data.measured.items()}
        self.part = slice(0, nf)
        self.spread = {c: max(float(np.std(v)), 1e-300) for c, v in self.meas.items()}

    def simulate(self, x: np.ndarray, part: slice) -> np.ndarray:
        """The plant's outputs at x over ``part`` of the recording."""
        data, search = self.data, self.search
        return self.sim.run(search.plant(x), data.time[part], data.z_r[part], data.u[part],
                            road=data.road, u_delay=search.delay_of(x))

    def fitted(self, x: np.ndarray) -> np.ndarray:
        """The outputs at x that the residual compares (from the first fitted sample)."""
        return self.simulate(x, self.part)[self.first:]

    def scaled(self, out: np.ndarray, sigma: dict[str, float]) -> np.ndarray:
        """The weighted residual of simulated outputs (from the first fitted sample)."""
        meas, cols = self.meas, self.cols
        r = np.concatenate([(out[:, cols[c]] - meas[c]) / sigma[c] for c in meas])
        return r if np.all(np.isfinite(r)) else np.full(r.shape, 1e10)

    def __call__(self, x: np.ndarray, sigma: dict[str, float]) -> np.ndarray:
        try:
            out = self.fitted(x)
        except SimulationError:
            out = np.full((self.nf - self.first, len(OUTPUTS)), np.nan)
        return self.scaled(out, sigma)

    def rms(self, out: np.ndarray) -> dict[str, float]:
        """Each channel's RMS residual of ``out``."""
        return {c: float(np.sqrt(np.mean((out[:, self.cols[c]] - self.meas[c]) ** 2)))
                for c in self.meas}


#: Evaluations of one round of :func:`solve` before the bounds are checked (chosen: the tanh
#: fits of the benchmark's chain converge within it, so they are unchanged; seed 206's
#: Bouc-Wen fit reaches its bounds within the first).
ROUND = 50

Fun = Callable[[np.ndarray], np.ndarray]


class Solved(NamedTuple):
    """Where the rounds ended: x, the last round's result (its cost and residual), the
    evaluations of all rounds, whether the fit converged, the quantities held."""

    x: np.ndarray
    res: Any
    evaluations: int
    converged: bool
    held: np.ndarray


def solve(least_squares: Callable[..., Any], fun: Fun, x: np.ndarray, lower: np.ndarray,
          upper: np.ndarray, at_bound: Callable[[np.ndarray], np.ndarray], budget: int,
          step: float, held: np.ndarray | None = None, **options: Any) -> Solved:
    """``least_squares`` (trf, ``options``) of ``fun`` from ``x`` within [lower, upper], in
    rounds that hold what ends on a bound (``at_bound``: -1, +1 or 0 per quantity) pushed
    outward, within ``budget`` evaluations; ``held`` starts with some held."""
    held = np.zeros(len(x), dtype=bool) if held is None else held.copy()
    used = 0
    while True:
        free = ~held
        res = least_squares(_on(fun, x, free), x[free], diff_step=step,
                            bounds=(lower[free], upper[free]),
                            max_nfev=min(ROUND, budget - used), **options)
        used += res.nfev
        x = x.copy()
        x[free] = res.x
        side = at_bound(x)
        pushed = _pushed_out(fun, x, res, free, side, step)
        if res.status > 0 and np.array_equal(pushed & held, held):
            return Solved(x, res, used, True, held)  # converged, and the held stay held
        if used >= budget:
            return Solved(x, res, used, False, held)
        # a round that converged lets go what falls inward and holds nothing new: a free
        # quantity it left on a bound is where the cost is least
        held = pushed & held if res.status > 0 else pushed
        x = np.where(held, np.where(side < 0, lower, upper), x)


def _on(fun: Fun, x: np.ndarray, free: np.ndarray) -> Fun:
    """``fun`` of the free quantities, the held ones kept at x's values."""
    def sub(z: np.ndarray) -> np.ndarray:
        y = x.copy()
        y[free] = z
        return fun(y)
    return sub


def _pushed_out(fun: Fun, x: np.ndarray, res: Any, free: np.ndarray, side: np.ndarray,
                step: float) -> np.ndarray:
    """The quantities on a bound whose cost falls outward: a free one by the round's
    gradient, a held one by a difference step inward (one evaluation each)."""
    grad = np.zeros(len(x))
    grad[free] = res.grad
    for j in np.flatnonzero(~free & (side != 0)):
        inward = -side[j] * step * max(1.0, abs(x[j]))
        y = x.copy()
        y[j] += inward
        r = fun(y)
        grad[j] = (0.5 * float(r @ r) - res.cost) / inward
    return (side != 0) & (side * grad < 0)
