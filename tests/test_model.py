"""cosim.vehicle.model against hand-computed entries from Table 1."""

import numpy as np
import pytest

from cosim.vehicle.model import damper_force, derivatives, f_nl, force_row, state_space
from cosim.vehicle.params import load_parameters

P = load_parameters()


def test_a_matrix_entries_by_hand() -> None:
    A = state_space(P).A
    # (k_s + k_0) / m_s = (1396 + 186) / 2.27 = 696.9163...
    assert A[1, 0] == pytest.approx(-1582 / 2.27, rel=1e-15)
    assert A[1, 0] == pytest.approx(-696.91629955947, rel=1e-12)
    assert A[1, 1] == pytest.approx(-23 / 2.27)  # -c_0 / m_s = -10.1322
    assert A[1, 3] == pytest.approx(23 / 2.27)
    assert A[1, 4] == pytest.approx(-1 / 2.27)
    assert A[3, 0] == pytest.approx(1582 / 0.25)  # 6328
    assert A[3, 2] == pytest.approx(-12270 / 0.25)  # -k_t / m_us = -49080
    assert A[3, 4] == pytest.approx(4.0)  # 1 / m_us
    assert A[4, 4] == pytest.approx(-20.0)  # -1 / tau, tau = 50 ms
    np.testing.assert_array_equal(A[0], [0, 1, 0, -1, 0])
    np.testing.assert_array_equal(A[2], [0, 0, 0, 1, 0])  # d t_def = dz_us - dz_r (w1 = dz_r)


def test_input_and_output_matrices() -> None:
    ss = state_space(P)
    np.testing.assert_array_equal(ss.dB.ravel(), [0, 0, -1, 0, 0])
    np.testing.assert_allclose(ss.B.ravel(), [0, 0, 0, 0, 20.0])
    np.testing.assert_array_equal(ss.C[0], ss.A[1])  # y1 = acc_s is row 2 of A
    np.testing.assert_array_equal(ss.C[1], ss.A[3])
    assert ss.C[1, 2] == pytest.approx(-49080.0)
    np.testing.assert_array_equal(ss.dC.ravel(), [0.1, 0.005])
    np.testing.assert_array_equal(force_row(P).ravel(), [186, 23, 0, -23, 1])


def test_f_nl_and_damper_force_by_hand() -> None:
    # F_NL = 42 tanh(21 * 0.1 + 13 * 0.01) = 42 tanh(2.23)
    assert f_nl(P, 0.01, 0.1) == pytest.approx(42 * np.tanh(2.23), rel=1e-15)
    assert f_nl(P, 0.01, 0.1) == pytest.approx(41.03986, abs=1e-5)
    assert f_nl(P, 0.0, 0.0) == 0.0
    assert f_nl(P, -0.01, -0.1) == pytest.approx(-f_nl(P, 0.01, 0.1))
    # F_D = 186 * 0.01 + 23 * 0.1 + 5 = 9.16 N
    assert damper_force(P, 0.01, 0.1, 5.0) == pytest.approx(9.16, rel=1e-14)


def test_nonlinear_dynamics_match_linear_model_where_f_nl_is_off() -> None:
    ss = state_space(P)
    x = np.array([0.002, 0.1, -0.001, -0.05, 3.0])
    lin = ss.A @ x + ss.dB.ravel() * 0.2
    np.testing.assert_allclose(derivatives(P, x, 0.2, 0.0), lin, rtol=1e-13)
    with_u = derivatives(P, x, 0.2, 0.3)
    assert with_u[4] == pytest.approx(lin[4] + f_nl(P, x[0], x[1] - x[3]) * 0.3 / P.tau)
