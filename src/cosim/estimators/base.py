"""What an estimator is, and the one table of the kinds a suite spec names.

An estimator maps the samples (time, acc_s, acc_us, u) to F_D_hat at the same instants
(``run``); its ``name`` labels it in reports. A kind is either the package's observer FMU
with a design (tuned by the design's weights) or a filter class built from a parameter set,
its noise settings and the sample time (tuned by those noise settings). A new filter is its
class and one line of :data:`KINDS`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from cosim.estimators.kalman import ExtendedKalmanFilter, KalmanFilter, NoiseSettings, Samples
from cosim.vehicle.params import Parameters


class Estimator(Protocol):
    """F_D_hat at every sample (index 0: the initial estimate)."""

    name: str

    def run(self, s: Samples) -> np.ndarray: ...


class Filter(Protocol):
    """A filter class: built from a parameter set, its noise settings and the sample time."""

    def __call__(self, p: Parameters, noise: NoiseSettings, sample_time: float,
                 x0: np.ndarray | None = None) -> Estimator: ...


@dataclass(frozen=True)
class Kind:
    """One kind of estimator: ``filter`` None for the observer FMU with a design."""

    name: str
    filter: Filter | None = None

    @property
    def designed(self) -> bool:
        """True for the observer FMU with a design (tuned by its weights, not by noise)."""
        return self.filter is None


#: The kinds a suite spec's ``kind`` names: the observer with a design, and the baselines.
KINDS = {k.name: k for k in (Kind("design"), Kind("kalman", KalmanFilter),
                             Kind("ekf", ExtendedKalmanFilter))}
