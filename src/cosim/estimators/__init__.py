"""Force estimators to compare on the same samples: the baselines a user would pick instead
of the H-infinity observer, and the observer FMU itself behind the same interface.

- :mod:`cosim.estimators.kalman` — a steady-state Kalman filter on eq (7) and an extended
  Kalman filter on the nonlinear damper model (eqs 2-6), both discrete at the sample time;
- :mod:`cosim.estimators.fmu` — the HinfObserver FMU with a design, stepped on the samples;
- :mod:`cosim.estimators.base` — the estimator interface and the one table of kinds that the
  robustness suite's spec, run and tuning read.

Every estimator maps sampled measurements (time, acc_s, acc_us, u) to F_D_hat at the same
instants; the samples are given before the step that ends at their time, as a rig gives them.
"""

from cosim.estimators.base import KINDS, Estimator, Kind
from cosim.estimators.fmu import FmuObserver
from cosim.estimators.kalman import (
    ExtendedKalmanFilter,
    KalmanFilter,
    NoiseSettings,
    Samples,
)

__all__ = ["KINDS", "Estimator", "ExtendedKalmanFilter", "FmuObserver", "KalmanFilter", "Kind",
           "NoiseSettings", "Samples"]
