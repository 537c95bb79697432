"""Least squares in a box, with the quantities that end on its bounds held there.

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

So the search runs in rounds (:data:`ROUND` evaluations): after a round that did not
converge, a quantity on its bound (the rule of :meth:`cosim.identify.search.Search.at_bound`,
the warning's) whose cost falls outward is set on the bound and held, and the others are
fitted on from there; a held one whose cost falls inward is let go. The fit has converged
when a round converges and every held one stays. A fit that converges in its first round is
what it was without the rounds.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

#: Evaluations of one round before the bounds are checked (chosen: the tanh fits of the
#: benchmark's chain converge within it, so they are unchanged; seed 206's Bouc-Wen fit
#: reaches its bounds within the first).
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
