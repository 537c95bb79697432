"""The observer's prediction over one sample, linearised where the dampers' slopes are rho:
the map that the discrete designs are made for and verified on, and that a kept design's
cheap check (:mod:`cosim.design.cache`) recomputes. numpy only: the matrix exponential
is given, scipy's for the design and :func:`taylor_expm` for the check (whose import a kept
design spares a command)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from cosim.design.observer_model import ObserverModel

#: The most prediction sub-steps of one sample (the observer FMU's limit).
MAX_SUBSTEPS = 10000


def substeps(ts: float, substep: float) -> int:
    """Prediction sub-steps over ts (the FMU's rule): ceil(ts / substep), 1 for substep 0."""
    if not substep > 0.0:
        return 1
    need = ts / substep
    if not need < MAX_SUBSTEPS:
        return MAX_SUBSTEPS
    return math.ceil(need - 1e-9) if need > 1.0 else 1


def slopes(model: ObserverModel, rho: float | tuple[float, ...]) -> np.ndarray:
    """rho as one slope per damper (a scalar: the same for every damper)."""
    k = model.B.shape[1]
    r = np.asarray(rho, dtype=float).reshape(-1)
    return np.full(k, float(r[0])) if r.size == 1 else r


def vertex_matrix(model: ObserverModel, rho: float | tuple[float, ...]) -> np.ndarray:
    """A + B diag(rho) J: the error dynamics linearised where the dampers' slopes are rho."""
    return model.A + model.B @ np.diag(slopes(model, rho)) @ model.J


def prediction_map(model: ObserverModel, ts: float, substep: float,
                   rho: float | tuple[float, ...],
                   expm: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """(e^(A d) + Bd diag(rho) J)^M over M sub-steps of d = ts / M (M = 1: the held-input
    counterpart of e^((A + B rho J) ts); rho = 0: e^(A ts)), ``expm`` the exponential."""
    m = substeps(ts, substep)
    r = slopes(model, rho)
    if m == 1 and not np.any(r):
        return expm(model.A * ts)
    n, k = model.n, model.B.shape[1]
    h = ts / m
    big = np.zeros((n + k, n + k))
    big[:n, :n] = model.A * h
    big[:n, n:] = model.B * h
    e = expm(big)
    step = e[:n, :n] + sum(r[j] * np.outer(e[:n, n + j], model.J[j]) for j in range(k))
    return np.linalg.matrix_power(step, m)


def schedule_duties(points: int) -> np.ndarray:
    """The duties of a duty schedule's points: [0] for one gain, else ``points`` equally
    spaced over [0, 1]."""
    return np.zeros(1) if points < 2 else np.linspace(0.0, 1.0, points)


def taylor_expm(M: np.ndarray) -> np.ndarray:
    """e^M by scaling and squaring a Taylor series. Relative error about 1e-13, for checks
    at 1e-6 (scipy's expm, balanced, is the design's)."""
    norm = float(np.linalg.norm(M, 1))
    squarings = max(0, int(np.ceil(np.log2(norm / 0.25)))) if norm > 0.25 else 0
    X = M / 2.0**squarings
    term = out = np.eye(M.shape[0])
    for k in range(1, 19):  # 0.25^19 / 19! < 1e-27
        term = term @ X / k
        out = out + term
    for _ in range(squarings):
        out = out @ out
    return out
