"""Performance indices of the force estimate: ESR (eq 20) and NRMSE (eq 21)."""

from __future__ import annotations

import numpy as np

from cosim.errors import CosimUserError


def esr(estimate: np.ndarray, actual: np.ndarray) -> float:
    """Error to Signal Ratio, eq (20): Var(F_hat - F) / Var(F)."""
    est, act = _pair(estimate, actual)
    with np.errstate(over="ignore", invalid="ignore"):
        var = float(np.var(act))
        if var == 0.0:
            raise CosimUserError("ESR undefined: the actual force has zero variance in the "
                                 "window")
        return _finite("ESR", float(np.var(est - act)) / var)


def nrmse(estimate: np.ndarray, actual: np.ndarray) -> float:
    """Normalised RMSE, eq (21): sqrt(MSE(F_hat, F)) / (max(F_hat) - min(F_hat)).

    As printed in the paper, the range is that of the *estimate*. Returned as a fraction
    (multiply by 100 for %).
    """
    est, act = _pair(estimate, actual)
    with np.errstate(over="ignore", invalid="ignore"):
        span = float(est.max() - est.min())
        if span == 0.0:
            raise CosimUserError("NRMSE undefined: the estimate is constant in the window")
        return _finite("NRMSE", float(np.sqrt(np.mean((est - act) ** 2))) / span)


def _finite(name: str, value: float) -> float:
    """An index that overflowed (an estimate or a force of absurd size) is an error, never an
    ``inf`` reported as a result."""
    if not np.isfinite(value):
        raise CosimUserError(f"{name} is not finite ({value}): the estimate or the force is "
                             "too large to score in the metric window (diverged?)")
    return value


def window(time: np.ndarray, start: float, stop: float | None = None) -> np.ndarray:
    """Boolean mask of the samples with start <= t <= stop (the metric window)."""
    t = np.asarray(time)
    mask = t >= start - 1e-12
    if stop is not None:
        mask &= t <= stop + 1e-12
    return mask


def _pair(estimate: np.ndarray, actual: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    est = np.asarray(estimate, dtype=float)
    act = np.asarray(actual, dtype=float)
    if est.shape != act.shape or est.ndim != 1:
        raise CosimUserError(f"estimate and actual must be 1-D of equal length, got "
                             f"{est.shape} and {act.shape}")
    if est.size < 2:
        raise CosimUserError("metric window holds fewer than 2 samples")
    if not (np.all(np.isfinite(est)) and np.all(np.isfinite(act))):
        raise CosimUserError("estimate or actual force holds NaN or Inf in the metric window")
    return est, act
