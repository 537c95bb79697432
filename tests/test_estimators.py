"""The Kalman baselines and the FMU estimator behind one interface."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim.design import design
from cosim.design.settings import DesignSettings
from cosim.estimators import (
    ExtendedKalmanFilter,
    FmuObserver,
    KalmanFilter,
    NoiseSettings,
    Samples,
)
from cosim.experiments.experiment import FORCE, run_physics, samples
from cosim.experiments.metrics import esr, window
from cosim.experiments.scenario import load_scenario
from cosim.vehicle.params import load_parameters

P = load_parameters()
Run = tuple[Samples, np.ndarray, np.ndarray]


@pytest.fixture(scope="module")
def paper_run(fmus: dict[str, Path]) -> Run:
    """5 s of test 2 (the exact paper plant) at 1 ms: samples, truth, metric mask."""
    sc = load_scenario("test2", {"scenario.duration": 5.0})
    rows = samples(sc, run_physics(sc, fmus, progress=False))
    s = Samples(time=rows["time"], acc_s=rows["plant.acc_s"], acc_us=rows["plant.acc_us"],
                u=rows["pwm.u"])
    return s, rows[FORCE], window(s.time, 1.0)


@pytest.mark.parametrize("cls", [KalmanFilter, ExtendedKalmanFilter])
def test_kalman_baselines_estimate_the_paper_plant(paper_run: Run, cls: type) -> None:
    s, force, mask = paper_run
    est = cls(P, NoiseSettings(road=2e-5, model_error=10.0), 0.001).run(s)
    assert est.shape == force.shape
    assert esr(est[mask], force[mask]) < 0.02


def test_kalman_gain_is_the_discrete_h2_design() -> None:
    """Two independent routes to one gain: scipy's Riccati solution and the H2 LMIs."""
    kf = KalmanFilter(P, NoiseSettings(road=2e-4, model_error=300.0), 0.005)
    d = design(P, DesignSettings(time="discrete", sample_time=0.005, method="h2",
                                 road_weight=2e-4, model_error_weight=300.0))
    np.testing.assert_allclose(0.005 * np.asarray(d.L), kf.K, rtol=2e-3,
                               atol=2e-3 * np.abs(kf.K).max())


def test_fmu_estimator_runs_a_design_on_samples(paper_run: Run, fmus: dict[str, Path]) -> None:
    s, force, mask = paper_run
    d = design(P, DesignSettings(time="discrete", sample_time=0.001, method="h2",
                                 road_weight=2e-5, model_error_weight=10.0))
    est = FmuObserver(d, fmus["observer"]).run(s)
    kf = KalmanFilter(P, NoiseSettings(road=2e-5, model_error=10.0), 0.001).run(s)
    # the same filter: the FMU's discrete step and the Kalman filter's, the same gain
    assert np.max(np.abs(est[mask] - kf[mask])) < 1e-3 * np.max(np.abs(force))
    assert esr(est[mask], force[mask]) < 0.02


def test_samples_are_checked() -> None:
    with pytest.raises(ValueError, match="at least 2 rows"):
        Samples(time=np.zeros(3), acc_s=np.zeros(3), acc_us=np.zeros(2), u=np.zeros(3))
