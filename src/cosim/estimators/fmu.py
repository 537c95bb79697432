"""The HinfObserver FMU with a design, behind the estimators' interface."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cosim.design import ObserverDesign
from cosim.estimators.kalman import Samples
from cosim.experiments.sampled import ObserverStepper, estimate


class FmuObserver:
    """The observer FMU ``fmu`` with ``design``, stepped through the samples."""

    def __init__(self, design: ObserverDesign, fmu: str | Path, name: str | None = None,
                 x0: tuple[float, ...] | None = None, input_hold: int = 1) -> None:
        self.design = design
        self.fmu = Path(fmu)
        self.name = name or f"H-inf observer ({design.label()})"
        self.x0 = x0
        self.input_hold = input_hold

    def run(self, s: Samples) -> np.ndarray:
        """F_D_hat at every sample (index 0: the initial estimate)."""
        with ObserverStepper(self.fmu, self.design, self.x0, self.input_hold) as stepper:
            return estimate(stepper, s.time, s.acc_s, s.acc_us, s.u)
