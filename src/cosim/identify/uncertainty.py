"""How well a fit's data determine its parameters: standard errors that hold when the residuals
are coloured, profile-likelihood intervals, and the combination a confounded pair fixes.

- :func:`covariance`: the sandwich (J^T J)^-1 S (J^T J)^-1 with S the Newey-West long-run
  covariance of the per-sample scores (Bartlett weights, Andrews' 1991 AR(1) bandwidth), and
  the classical (J^T J)^-1 s^2 beside it;
- :func:`profile_intervals`: 2-sigma intervals where the cost, the others re-fitted, has
  risen by the likelihood-ratio bound, scaled by the same autocorrelation factor;
- :func:`confounded`: the warning for a pair the data cannot separate.

They work in the fit's coordinates (logarithms, and the linear nuisance parameters) and know
nothing of the plant: a residual function, its Jacobian and the optimum.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np


def covariance(jac: np.ndarray, fun: np.ndarray, n: int, channels: int
                ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """(cov of the log parameters, the same under white residuals, condition number, mask
    of undetermined parameters) from the Jacobian and residual of ``channels`` stacked
    channels.

    The covariance is the sandwich B S B, B = (J^T J)^-1, with S the long-run covariance of
    the per-sample scores g_t = sum over channels of J_t^T r_t: Newey-West (Bartlett weights)
    with Andrews' (1991) AR(1) plug-in bandwidth, so that residuals correlated from sample to
    sample widen the standard errors by what their correlation hides. White residuals give
    S = s^2 J^T J, and it is the classical (J^T J)^-1 s^2.
    """
    dof = max(len(fun) - n, 1)
    s2 = float(fun @ fun) / dof
    _, sv, vt = np.linalg.svd(jac, full_matrices=False)
    tol = sv[0] * max(jac.shape) * np.finfo(float).eps if sv.size and sv[0] > 0 else 0.0
    keep = sv > tol
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
    inv = (vt[keep].T / sv[keep] ** 2) @ vt[keep]
    # a parameter is undetermined when it has a component along a null direction
    dead = np.zeros(n, dtype=bool)
    if not keep.all():
        dead = np.any(np.abs(vt[~keep]) > 1e-3, axis=0)
    scores = (jac * fun[:, None]).reshape(channels, -1, n).sum(axis=0)
    meat = long_run(scores) * len(fun) / dof
    return inv @ meat @ inv, inv * s2, cond, dead


def long_run(g: np.ndarray) -> np.ndarray:
    """Newey-West long-run covariance sum over |l| <= L of w_l sum_t g_t g_(t-l)^T of the
    rows of g (Bartlett weights w_l = 1 - l / (L + 1); L from Andrews' AR(1) rule)."""
    lag = bandwidth(g)
    size = 1 << math.ceil(math.log2(2 * len(g)))
    spec = np.fft.rfft(g, size, axis=0)
    # cross-covariances of every pair at every lag, by FFT: c[l, a, b] = sum g[t, a] g[t-l, b]
    cross = np.fft.irfft(spec[:, :, None] * np.conj(spec[:, None, :]), size, axis=0)
    w = 1.0 - np.arange(1, lag + 1) / (lag + 1.0)
    lags = cross[1:lag + 1]
    return cross[0] + np.einsum("l,lab->ab", w, lags + np.transpose(lags, (0, 2, 1)))


def bandwidth(g: np.ndarray) -> int:
    """Andrews' (1991) AR(1) plug-in lag for the Bartlett kernel, 1.1447 (alpha T)^(1/3),
    from each column's lag-1 autocorrelation (at most T / 4)."""
    t = len(g)
    if t < 3:
        return 0
    a, b = g[1:], g[:-1]
    rho = np.clip(np.sum(a * b, axis=0) / np.maximum(np.sum(b * b, axis=0), 1e-300),
                  -0.99, 0.99)
    sig2 = np.mean((a - rho * b) ** 2, axis=0)
    num = np.sum(4 * rho**2 * sig2**2 / ((1 - rho) ** 6 * (1 + rho) ** 2))
    den = np.sum(sig2**2 / (1 - rho) ** 4)
    alpha = num / den if den > 0 else 0.0
    return int(min(1.1447 * (alpha * t) ** (1.0 / 3.0), t // 4))


def confounded(names: Sequence[str], values: dict[str, float], cov: np.ndarray, i: int,
               j: int, r: float, delay: str = "u_delay") -> str:
    """The warning for a confounded pair: the combination p_i p_j^b the data fix (the
    regression of log p_i on log p_j, b = -cov_ij / cov_jj), its value and relative
    standard error (a pair with ``delay``, a linear parameter: only the correlation)."""
    a, b = names[i], names[j]
    head = f"{a} and {b}: confounded (correlation {r:+.3f}): the data fix a combination"
    if delay in (a, b):
        return head + " of the two, not each (see their profile intervals)"
    beta = -cov[i, j] / cov[j, j]
    rel = math.sqrt(max(cov[i, i] - cov[i, j] ** 2 / cov[j, j], 0.0))
    return (head + f", {a} * {b}^{beta:.3g} = {_power_product(values[a], values[b], beta)}"
            f" +- {100 * rel:.2g} %, not each (each alone: its profile interval)")


def _power_product(x: float, y: float, beta: float) -> str:
    """x * y^beta as text, in logs where it would overflow a double (a nearly exact pair of
    a noise-free recording can have |beta| in the hundreds): exp(...) then."""
    if x > 0.0 and y > 0.0:
        log_value = math.log(x) + beta * math.log(y)
        if abs(log_value) > 700.0:  # e^709 is the largest double
            return f"exp({log_value:.6g})"
        return f"{math.exp(log_value):.6g}"
    with np.errstate(over="ignore", invalid="ignore"):
        return f"{float(x * np.float64(y) ** beta):.6g}"


#: Profile intervals: the relative match of the likelihood ratio at an end, and the
#: corrections of an end at most (chosen: a quadratic cost meets it at once).
PROFILE_MATCH = 0.05
PROFILE_ITERATIONS = 3


def profile_intervals(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, fun: np.ndarray,
                      jac: np.ndarray, cov: np.ndarray, white: np.ndarray,
                      which: Sequence[int], bounds: tuple[np.ndarray, np.ndarray],
                      fixed: np.ndarray | None = None) -> dict[int, tuple[float, float]]:
    """2-sigma profile-likelihood intervals, in the fit's coordinates, of the parameters
    ``which`` of the optimum ``x`` of the weighted residual ``f`` (``fun`` = f(x), ``jac``
    its Jacobian there).

    An end lies where the cost, the others re-fitted, has risen by the likelihood-ratio
    bound 2 s^2 (2 sigma of one parameter), scaled by the autocorrelation-consistent
    variance over the white one (coloured residuals carry less information than their
    count). The others follow the parameter along the linearised profile path and take one
    Gauss-Newton step at the end; the distance is corrected from the cost's rise (at most
    :data:`PROFILE_ITERATIONS` times), so a cost that is not quadratic gives an interval
    that is not symmetric. An end at the search's bound is the bound.

    ``fixed`` (a mask) keeps quantities where they are, those on a bound of the search that
    the cost pushes outward: the profile re-fits the others within the box, and these stay
    on their bound (followed along the unbounded path, a poorly determined one such as a
    misspecified fit's a_disp, standard error 70 times its value, left the box at once, and
    seed 212's c_0 got an interval of +-0.04 % against a standard error of 6 %).
    """
    n = len(x)
    fixed = np.zeros(n, dtype=bool) if fixed is None else np.asarray(fixed, dtype=bool)
    s2 = float(fun @ fun) / max(len(fun) - n, 1)
    base = 0.5 * float(fun @ fun)
    out: dict[int, tuple[float, float]] = {}
    for i in which:
        if not (white[i, i] > 0 and cov[i, i] > 0):
            continue
        others = (np.arange(n) != i) & ~fixed
        solve = np.linalg.pinv(jac[:, others])
        if fixed.any():  # the others' regression on it, the fixed ones apart
            path = np.zeros(n)
            path[i] = 1.0
            path[others] = -solve @ jac[:, i]
        else:
            path = white[:, i] / white[i, i]
        target = 2.0 * s2 * cov[i, i] / white[i, i]
        ends = []
        for side in (-1.0, 1.0):
            reach = 2.0 * math.sqrt(cov[i, i])
            for _ in range(PROFILE_ITERATIONS):
                end = np.clip(x + side * reach * path, *bounds)
                end[others] = np.clip(end[others] - solve @ f(end), bounds[0][others],
                                      bounds[1][others])
                rise = 0.5 * float(np.sum(f(end) ** 2)) - base
                if rise <= 0:
                    reach *= 2.0
                    continue
                if abs(rise / target - 1) < PROFILE_MATCH:
                    break
                reach *= math.sqrt(target / rise)
            ends.append(float(np.clip(x[i] + side * reach, bounds[0][i], bounds[1][i])))
        out[i] = (ends[0], ends[1])
    return out
