"""The identification's least squares in a box (:func:`cosim.identify.search.solve`): what ends on
a bound pushed outward is held there exactly, what the cost pulls inward is let go, and a fit
inside the box is plain trf's."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares

from cosim.identify import search
from cosim.identify.search import ROUND, solve

LOWER, UPPER = np.array([-2.0, -2.0, -2.0]), np.array([0.5, 2.0, 2.0])
OPTIONS = {"method": "trf", "ftol": 1e-12, "xtol": 1e-12, "gtol": 1e-12}


def _at_bound(x: np.ndarray) -> np.ndarray:
    near = 1e-3 * (UPPER - LOWER)
    return np.where(x - LOWER < near, -1, np.where(UPPER - x < near, 1, 0))


def _rosenbrock(centre: float):
    """A curved valley to (centre, centre^2, 1), the first coordinate's optimum at centre."""
    def fun(x: np.ndarray) -> np.ndarray:
        return np.array([10 * (x[1] - x[0] ** 2), centre - x[0], 3 * (x[2] - 1.0)])
    return fun


def test_an_optimum_beyond_a_bound_is_held_on_it(monkeypatch: pytest.MonkeyPatch) -> None:
    """Rounds too short to converge in (4 evaluations): the first coordinate, pushed out of
    the box, ends exactly on its bound and held; the others converge from there."""
    monkeypatch.setattr(search, "ROUND", 4)
    fun = _rosenbrock(1.0)  # x0 wants 1, the box stops it at 0.5
    s = solve(least_squares, fun, np.array([-1.0, 1.0, 0.0]), LOWER, UPPER, _at_bound, 400,
              1e-8, **OPTIONS)
    assert s.converged and s.x[0] == UPPER[0] and list(s.held) == [True, False, False]
    assert np.allclose(s.x[1:], [0.25, 1.0], atol=1e-9)


def test_a_held_quantity_the_cost_pulls_inward_is_let_go() -> None:
    fun = _rosenbrock(0.2)  # inside the box
    held = np.array([True, False, False])
    s = solve(least_squares, fun, np.array([0.5, 1.0, 0.0]), LOWER, UPPER, _at_bound, 400,
              1e-8, held, **OPTIONS)
    assert s.converged and not s.held.any()
    assert np.allclose(s.x, [0.2, 0.04, 1.0], atol=1e-8)


def test_a_fit_inside_the_box_is_plain_trfs() -> None:
    fun = _rosenbrock(0.2)
    x0 = np.array([-1.0, 1.0, 0.0])
    s = solve(least_squares, fun, x0, LOWER, UPPER, _at_bound, 400, 1e-8, **OPTIONS)
    plain = least_squares(fun, x0, bounds=(LOWER, UPPER), diff_step=1e-8, **OPTIONS)
    assert plain.nfev <= ROUND and s.evaluations == plain.nfev
    assert np.array_equal(s.x, plain.x) and s.converged and not s.held.any()
