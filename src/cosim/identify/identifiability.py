"""What a fit's numbers say about themselves, as warnings: a value at the search's bounds, a
parameter the data do not determine (a large relative standard error, a dead direction), a
pair confounded (a correlation near +-1), and a residual far from white.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cosim.identify.nuisances import DUTY_DELAY, INITIAL_STATE, NUISANCE
from cosim.identify.search import BOUND_FACTOR, Search
from cosim.identify.uncertainty import confounded

#: A relative standard error above this, or a correlation above this in magnitude, is reported.
MAX_RELATIVE_ERROR = 0.5
MAX_CORRELATION = 0.98


def bound_warnings(search: Search, x: np.ndarray, values: dict[str, float]) -> list[str]:
    """A warning per fitted quantity that ends on a bound of its search."""
    names, centre = search.names, search.centre
    on = search.at_bound(x)
    warnings = [f"{n}: at the bound of the search ({values[n]:.6g}, {BOUND_FACTOR:g} times "
                f"or 1/{BOUND_FACTOR:g} of its --params value {centre[n]:g}): the data want "
                "a value further off, or this structure does not fit them (start elsewhere "
                "with --params)" for i, n in enumerate(names) if on[i] and n != DUTY_DELAY]
    warnings += [f"{n}: at the bound of the search ({values[n]:.6g} s): the duty acts "
                 "further off its sample than the search allows; check the u column's timing"
                 for i, n in enumerate(names) if on[i] and n == DUTY_DELAY]
    return warnings


def parameter_warnings(names: Sequence[str], values: dict[str, float],
                       se: dict[str, float], corr: np.ndarray, dead: np.ndarray,
                       cov: np.ndarray) -> list[str]:
    """A warning per parameter not determined by the data, and per pair confounded."""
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


def whiteness_warnings(model: str, out: np.ndarray, cols: dict[str, int],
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
