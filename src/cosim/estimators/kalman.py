"""Kalman-filter baselines on the paper's model, discrete at the sample time.

Both filters carry eq (7) with the paper's damper (the ER force lagging f_c tanh(a_vel dz_def +
a_disp z_def) U by tau, eqs 3-6), the road velocity and an F_ER model error as white process
noise of intensities ``road`` (m^2/s) and ``model_error`` (N^2/s), and the sensor noise of
dC (std at the sample rate) as measurement noise. They predict over each sample interval and
correct with the sample at its end (a posteriori, Simon 2006, Optimal State Estimation, ch. 5
and 13):

- :class:`KalmanFilter`: the steady-state gain of the discrete Riccati equation of the linear
  part (scipy's solve_discrete_are), the nonlinear input F_NL(x^) u held over the interval;
- :class:`ExtendedKalmanFilter`: the mean propagated through the nonlinear model (RK4
  sub-steps), the covariance through the Jacobian, which includes the tanh's slope.

The process noise over one interval is the exact integral of the white noise (Van Loan 1978).
These are the baselines of the robustness suite: what a user would pick instead of the
H-infinity observer, tuned once on the suite's tuning case and frozen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm, solve_discrete_are

from cosim.vehicle.model import force_row, state_space
from cosim.vehicle.params import Parameters


@dataclass(frozen=True)
class NoiseSettings:
    """Process noise intensities of a Kalman filter (white, continuous time)."""

    road: float  # m^2/s, road velocity w1 of eq (7)
    model_error: float  # N^2/s, additive on the F_ER equation (eq 6)


@dataclass(frozen=True)
class Samples:
    """Measurements at the sample instants (as a rig records them)."""

    time: np.ndarray  # s
    acc_s: np.ndarray  # m/s^2
    acc_us: np.ndarray  # m/s^2
    u: np.ndarray  # 1, duty

    def __post_init__(self) -> None:
        n = len(self.time)
        if n < 2 or any(len(a) != n for a in (self.acc_s, self.acc_us, self.u)):
            raise ValueError("samples need at least 2 rows of equal length")


def discrete_noise(A: np.ndarray, G: np.ndarray, Qc: np.ndarray, h: float) -> np.ndarray:
    """Covariance over an interval h of white noise of intensity Qc through G (Van Loan)."""
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A * h
    M[:n, n:] = G @ Qc @ G.T * h
    M[n:, n:] = A.T * h
    E = expm(M)
    Qd = E[n:, n:].T @ E[:n, n:]
    return 0.5 * (Qd + Qd.T)


class _PaperModel:
    """eq (7) with the process noise inputs of the baselines."""

    def __init__(self, p: Parameters, noise: NoiseSettings) -> None:
        ss = state_space(p)
        self.p = p
        self.A, self.B, self.C = ss.A, ss.B[:, 0], ss.C
        self.G = np.hstack([ss.dB, np.eye(5)[:, [4]]])  # road velocity, F_ER model error
        self.Qc = np.diag([noise.road, noise.model_error])
        self.R = np.diag(np.square(p.dC))
        self.cF = force_row(p)[0]

    def f_nl(self, x: np.ndarray) -> float:
        p = self.p
        return p.f_c * math.tanh(p.a_vel * (x[1] - x[3]) + p.a_disp * x[0])

    def rates(self, x: np.ndarray, u: float) -> np.ndarray:
        return self.A @ x + self.B * self.f_nl(x) * u

    def jacobian(self, x: np.ndarray, u: float) -> np.ndarray:
        p = self.p
        arg = p.a_vel * (x[1] - x[3]) + p.a_disp * x[0]
        slope = p.f_c * (1.0 - math.tanh(arg) ** 2) * u / p.tau
        J = self.A.copy()
        J[4, 0] += slope * p.a_disp
        J[4, 1] += slope * p.a_vel
        J[4, 3] -= slope * p.a_vel
        return J


class KalmanFilter:
    """Steady-state Kalman filter on eq (7), a posteriori, for samples of a fixed interval."""

    name = "Kalman filter (eq 7)"

    def __init__(self, p: Parameters, noise: NoiseSettings, sample_time: float,
                 x0: np.ndarray | None = None) -> None:
        self.m = _PaperModel(p, noise)
        self.h = sample_time
        m, h = self.m, sample_time
        big = np.zeros((6, 6))
        big[:5, :5] = m.A * h
        big[:5, 5] = m.B * h
        e = expm(big)
        self.Ad, self.Bd = e[:5, :5], e[:5, 5]
        Qd = discrete_noise(m.A, m.G, m.Qc, h) + 1e-18 * np.eye(5)
        Pm = solve_discrete_are(self.Ad.T, m.C.T, Qd, m.R)
        self.K = Pm @ m.C.T @ np.linalg.inv(m.C @ Pm @ m.C.T + m.R)
        self.x0 = np.zeros(5) if x0 is None else np.asarray(x0, dtype=float)

    def run(self, s: Samples) -> np.ndarray:
        """F_D_hat at every sample (index 0: the initial estimate; then predict over each
        interval with the duty of its end, correct with the sample of its end)."""
        m, K, Ad, Bd = self.m, self.K, self.Ad, self.Bd
        y = np.column_stack([s.acc_s, s.acc_us])
        u = np.clip(s.u, 0.0, 1.0)
        x = self.x0.copy()
        out = np.empty(len(s.time))
        out[0] = m.cF @ x
        for k in range(1, len(s.time)):
            x = Ad @ x + Bd * (m.f_nl(x) * u[k])
            x = x + K @ (y[k] - m.C @ x)
            out[k] = m.cF @ x
        return out


class ExtendedKalmanFilter:
    """Extended Kalman filter on the nonlinear model of eqs (2)-(7), a posteriori."""

    name = "extended Kalman filter (eqs 2-7)"
    max_substep = 1e-3  # s, RK4 sub-step of the mean's propagation

    def __init__(self, p: Parameters, noise: NoiseSettings, sample_time: float,
                 x0: np.ndarray | None = None) -> None:
        self.m = _PaperModel(p, noise)
        self.h = sample_time
        self.Qd = discrete_noise(self.m.A, self.m.G, self.m.Qc, sample_time)
        self.x0 = np.zeros(5) if x0 is None else np.asarray(x0, dtype=float)
        self.P0 = np.diag([1e-6, 1e-3, 1e-8, 1e-3, 1.0])  # chosen: a few mm, cm/s and N

    def _propagate(self, x: np.ndarray, u: float) -> np.ndarray:
        n = max(1, math.ceil(self.h / self.max_substep - 1e-9))
        dt = self.h / n
        f = self.m.rates
        for _ in range(n):
            k1 = f(x, u)
            k2 = f(x + 0.5 * dt * k1, u)
            k3 = f(x + 0.5 * dt * k2, u)
            k4 = f(x + dt * k3, u)
            x = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return x

    def run(self, s: Samples) -> np.ndarray:
        """F_D_hat at every sample (index 0: the initial estimate; then predict over each
        interval with the duty of its end, correct with the sample of its end)."""
        m = self.m
        y = np.column_stack([s.acc_s, s.acc_us])
        u = np.clip(s.u, 0.0, 1.0)
        x, P = self.x0.copy(), self.P0.copy()
        eye = np.eye(5)
        out = np.empty(len(s.time))
        out[0] = m.cF @ x
        for k in range(1, len(s.time)):
            F = expm(m.jacobian(x, u[k]) * self.h)
            x = self._propagate(x, u[k])
            P = F @ P @ F.T + self.Qd
            S = m.C @ P @ m.C.T + m.R
            K = np.linalg.solve(S, m.C @ P).T
            x = x + K @ (y[k] - m.C @ x)
            IKC = eye - K @ m.C
            P = IKC @ P @ IKC.T + K @ m.R @ K.T  # Joseph form
            out[k] = m.cF @ x
        return out
