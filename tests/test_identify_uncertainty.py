"""``cosim identify``'s uncertainty (cosim.identify.uncertainty) on fits small enough to check
by hand: profile intervals against a brute-force profile, the confounded pair's combination,
and standard errors under coloured residuals."""

from __future__ import annotations

import math

import numpy as np
import pytest


def test_profile_intervals_match_a_brute_force_profile() -> None:
    """On a curve fit whose cost is not quadratic (y = a e^(-b t), few noisy points), the
    intervals are those of re-fitting the other parameter at every value: the cost's rise
    is the likelihood-ratio bound at both ends, and they are not symmetric."""
    from scipy.optimize import least_squares

    from cosim.identify.uncertainty import covariance, profile_intervals

    t = np.linspace(0.0, 3.0, 12)
    rng = np.random.default_rng(3)
    y = 2.0 * np.exp(-1.3 * t) + 0.15 * rng.standard_normal(len(t))

    def f(x: np.ndarray) -> np.ndarray:  # x: log a, log b; unit noise weights
        return (np.exp(x[0]) * np.exp(-np.exp(x[1]) * t) - y) / 0.15

    bounds = (np.full(2, -5.0), np.full(2, 5.0))
    fit = least_squares(f, np.zeros(2), method="trf", xtol=1e-14, ftol=1e-14, gtol=1e-14)
    x, fun = fit.x, fit.fun
    jac = least_squares(f, x, max_nfev=1).jac  # the Jacobian at the optimum
    _, white, _, _ = covariance(jac, fun, 2, 1)
    ends = profile_intervals(f, x, fun, jac, white, white, [1], bounds)
    s2 = float(fun @ fun) / (len(t) - 2)
    base = 0.5 * float(fun @ fun)
    for end in ends[1]:
        # brute force: the best a for this b; its cost rose by the 2-sigma bound, 2 s^2
        best = least_squares(lambda z, e=end: f(np.array([z[0], e])), [x[0]])
        assert 0.5 * float(best.fun @ best.fun) - base == pytest.approx(2.0 * s2, rel=0.1)
    lo, hi = ends[1]
    assert abs((hi - x[1]) / (x[1] - lo) - 1) > 0.02  # a cost that is not quadratic


def test_a_quantity_held_on_a_bound_stays_there_in_the_profile() -> None:
    """A fit with c held on its bound (y = a + b t + c t^2, c correlated with a): a's profile
    re-fits b alone, its ends where the cost with c on the bound has risen by 2 s^2. Moved
    along the unbounded path instead, c leaves its bound on one side, and that end is off by
    half the interval (narrower: seed 212's Bouc-Wen c_0 had +-0.04 % so)."""
    from scipy.optimize import least_squares

    from cosim.identify.uncertainty import covariance, profile_intervals

    t = np.linspace(0.0, 1.0, 40)
    rng = np.random.default_rng(5)
    y = 1.0 + 0.5 * t + 0.8 * t**2 + 0.1 * rng.standard_normal(len(t))
    c_bound = 0.3  # the box stops c at 0.3, the data want about 0.8: pushed outward

    def f(x: np.ndarray) -> np.ndarray:
        return (x[0] + x[1] * t + x[2] * t**2 - y) / 0.1

    bounds = (np.full(3, -5.0), np.array([5.0, 5.0, c_bound]))
    fit = least_squares(lambda z: f(np.array([z[0], z[1], c_bound])), np.zeros(2))
    x = np.array([*fit.x, c_bound])
    fun = f(x)
    jac = np.column_stack([np.ones_like(t), t, t**2]) / 0.1
    _, white, _, _ = covariance(jac, fun, 3, 1)
    fixed = np.array([False, False, True])
    ends = profile_intervals(f, x, fun, jac, white, white, [0], bounds, fixed)[0]
    s2 = float(fun @ fun) / (len(t) - 3)
    base = 0.5 * float(fun @ fun)
    for end in ends:  # brute force: the best b for this a, c on its bound
        best = least_squares(lambda z, e=end: f(np.array([e, z[0], c_bound])), [x[1]])
        assert 0.5 * float(best.fun @ best.fun) - base == pytest.approx(2.0 * s2, rel=0.1)
    free = profile_intervals(f, x, fun, jac, white, white, [0], bounds)[0]
    assert abs(free[1] - ends[1]) > 0.3 * (ends[1] - ends[0])


def test_a_confounded_pair_names_the_combination_the_data_fix() -> None:
    from cosim.identify.uncertainty import confounded

    cov = np.array([[1.0, 0.99], [0.99, 1.0]]) * 1e-4  # log a_disp, log k_0
    text = confounded(("a_disp", "k_0"), {"a_disp": 10.0, "k_0": 170.0}, cov, 0, 1, 0.99)
    # the regression of log a_disp on log k_0: b = -0.99, and what is left of the variance
    value = 10.0 * 170.0 ** -0.99
    assert f"a_disp * k_0^-0.99 = {value:.6g} +- 0.14 %" in text


def test_a_nearly_exact_pair_gives_its_combination_in_logs_without_a_warning() -> None:
    """A noise-free fit can make the regression's exponent huge: k_0^1000 overflows a
    double, and the report says exp(...) instead of inf, with no numpy warning."""
    import warnings

    from cosim.identify.uncertainty import confounded

    cov = np.array([[1.0, -1.0], [-1.0, 1e-3]])  # b = 1000
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        text = confounded(("a_disp", "k_0"), {"a_disp": 10.0, "k_0": 170.0}, cov, 0, 1, 0.99)
    log_value = math.log(10.0) + 1000.0 * math.log(170.0)
    assert f"a_disp * k_0^1e+03 = exp({log_value:.6g})" in text and "inf" not in text


def test_coloured_residuals_widen_the_standard_errors_to_the_scatter() -> None:
    """A straight-line fit to AR(1) noise (rho 0.8) over 400 draws: the classical standard
    error of the slope is far below its scatter, the autocorrelation-consistent one holds it
    (within 20 %); on white noise the two agree."""
    from cosim.identify.uncertainty import covariance

    t = np.linspace(0.0, 1.0, 2000)
    jac = np.column_stack([np.ones_like(t), t])
    rng = np.random.default_rng(11)
    for rho in (0.8, 0.0):
        slopes, hac, white = [], [], []
        for _ in range(400):
            e = rng.standard_normal(len(t))
            for k in range(1, len(t)):
                e[k] += rho * e[k - 1] if rho else 0.0
            coef, *_ = np.linalg.lstsq(jac, e, rcond=None)
            fun = jac @ coef - e
            cov, cov_white, _, _ = covariance(jac, fun, 2, 1)
            slopes.append(coef[1])
            hac.append(math.sqrt(cov[1, 1]))
            white.append(math.sqrt(cov_white[1, 1]))
        scatter = float(np.std(slopes))
        assert np.median(hac) == pytest.approx(scatter, rel=0.2), rho
        if rho:
            assert np.median(white) < 0.5 * scatter
        else:
            assert np.median(white) == pytest.approx(np.median(hac), rel=0.1)
