"""ESR (eq 20) and NRMSE (eq 21) exactly as defined."""

import numpy as np
import pytest

from cosim.errors import CosimUserError
from cosim.experiments.metrics import esr, nrmse, window


def test_esr_by_hand() -> None:
    actual = np.array([0.0, 2.0, 4.0, 6.0])  # variance 5
    estimate = actual + np.array([1.0, -1.0, 1.0, -1.0])  # error variance 1
    assert esr(estimate, actual) == pytest.approx(0.2, rel=1e-15)
    assert esr(actual, actual) == 0.0
    # predicting the mean only gives ESR = 1 (the paper's upper reference)
    assert esr(np.full(4, actual.mean()), actual) == pytest.approx(1.0)


def test_nrmse_is_normalised_by_the_range_of_the_estimate() -> None:
    actual = np.array([0.0, 1.0, 2.0, 3.0])
    estimate = np.array([0.0, 1.0, 2.0, 5.0])  # error [0, 0, 0, 2]: RMSE 1, range 5
    assert nrmse(estimate, actual) == pytest.approx(1.0 / 5.0, rel=1e-15)
    assert nrmse(actual, estimate) == pytest.approx(1.0 / 3.0, rel=1e-15)


def test_window_and_bad_input() -> None:
    t = np.arange(0.0, 2.0001, 0.5)
    np.testing.assert_array_equal(window(t, 1.0), [False, False, True, True, True])
    np.testing.assert_array_equal(window(t, 0.5, 1.0), [False, True, True, False, False])
    with pytest.raises(CosimUserError, match="zero variance"):
        esr(np.ones(3), np.ones(3))
    with pytest.raises(CosimUserError, match="NaN"):
        esr(np.array([1.0, np.nan]), np.array([1.0, 2.0]))
    with pytest.raises(CosimUserError, match="equal length"):
        nrmse(np.ones(3), np.ones(4))
