"""The discrete error system of an a posteriori observer at a slope vertex: the prediction
map, the process input (Van Loan), the closed loop (I - K C) Phi and its state-space matrices.

What the discrete design (:mod:`cosim.design.discrete_lmi`) is made on and its verification
(:mod:`cosim.design.discrete_verify`) checks; the vertices (:class:`Vertex`) are the damper
slopes a gain is made for.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from scipy.linalg import expm, matrix_balance

from cosim.design import prediction
from cosim.design.observer_model import ObserverModel, observer_model
from cosim.design.prediction import slopes as _slopes
from cosim.design.prediction import vertex_matrix
from cosim.design.record import ObserverDesign
from cosim.design.settings import DesignSettings
from cosim.vehicle.params import Parameters

if TYPE_CHECKING:
    import control


class Vertex(NamedTuple):
    """The damper slopes at which a gain is designed: rho (N, the slope of F_NL u' in J x;
    one per damper, or one for all), and whether its H2 / H-infinity conditions are asked
    there (else decay only)."""

    rho: float | tuple[float, ...]
    performance: bool


def noise_std(params: Parameters) -> np.ndarray:
    """The sensor noise std of a quarter car's two accelerometers (eq 7 dC), m/s^2."""
    return np.asarray(params.dC, dtype=float)


def point_vertices(s: DesignSettings, params: Parameters, u: float) -> list[Vertex]:
    """The slopes a gain is designed at: one gain, the nominal model (performance) and the
    steepest slope up to robust_duty (decay); a schedule point at duty u, both ends of the
    slope's range at that duty (performance at both)."""
    if s.schedule_points < 2:
        out = [Vertex(0.0, True)]
        if s.robust_duty > 0.0:
            out.append(Vertex(s.robust_duty * params.f_c, False))
        return out
    return [Vertex(0.0, True)] + ([Vertex(u * params.f_c, True)] if u > 0.0 else [])


def prediction_map(model: ObserverModel, ts: float, substep: float = 0.0,
                   rho: float | tuple[float, ...] = 0.0) -> np.ndarray:
    """The prediction's linearised transition over ts where the dampers' slopes are rho
    (:func:`cosim.design.prediction.prediction_map`, scipy's exponential, balanced)."""
    return prediction.prediction_map(model, ts, substep, rho, expm_balanced)


def closed_loop(model: ObserverModel, K: np.ndarray, ts: float, A: np.ndarray | None = None,
                *, substep: float = 0.0, rho: float | tuple[float, ...] | None = None
                ) -> np.ndarray:
    """(I - K C) Phi: the error dynamics of the a posteriori filter; Phi is e^(A Ts) of the
    given A (default the model's), or the prediction map at slope rho."""
    if rho is not None:
        Phi = prediction_map(model, ts, substep, rho)
    elif A is None:
        Phi = prediction_map(model, ts, substep)
    else:
        Phi = expm_step(A, ts)
    return (np.eye(model.n) - K @ model.C) @ Phi


def error_system(design: ObserverDesign) -> control.StateSpace:
    """The discrete error system w -> F_D_hat - F_D, inputs [process (scaled), sensor noise]."""
    import control

    m = error_matrices(design)
    return control.ss(m.A, m.B, m.C, m.D, design.sample_time)


class ErrorMatrices(NamedTuple):
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray


def error_matrices(design: ObserverDesign) -> ErrorMatrices:
    model = observer_model(design.params, design.settings.structure)
    return closed_loop_matrices(model, design.sample_time * np.asarray(design.L),
                                 design.settings, noise_std(design.params))


def closed_loop_matrices(model: ObserverModel, K: np.ndarray, s: DesignSettings,
                          dv: np.ndarray, rho: float | tuple[float, ...] = 0.0) -> ErrorMatrices:
    ts = s.sample_time
    Bw = process_input(model, s, ts, rho)
    ImKC = np.eye(model.n) - K @ model.C
    Dv = np.diag(dv)
    B = np.hstack([ImKC @ Bw, -K @ Dv])
    A = closed_loop(model, K, ts, substep=s.predict_substep, rho=rho)
    return ErrorMatrices(A, B, model.cF, np.zeros((model.cF.shape[0], B.shape[1])))


def disturbance_weights(model: ObserverModel, s: DesignSettings) -> list[float]:
    """The intensity of each disturbance of ``model`` (its names: road..., model_error...,
    bias...): road_weight, model_error_weight, bias_weight."""
    def weight(name: str) -> float:
        if name.startswith("road"):
            return s.road_weight
        if name.startswith("model_error"):
            return s.model_error_weight
        return s.bias_weight

    return [weight(n) for n in model.disturbances]


def process_input(model: ObserverModel, s: DesignSettings, ts: float,
                  rho: float | tuple[float, ...] = 0.0) -> np.ndarray:
    """Bw with Bw Bw^T the covariance over one sample of the white process disturbances of
    intensities road_weight, model_error_weight and bias_weight (Van Loan 1978), through the
    dynamics linearised where the dampers' slopes are rho."""
    q = disturbance_weights(model, s)
    n = model.n
    A = model.A if not np.any(_slopes(model, rho)) else vertex_matrix(model, rho)
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A * ts
    M[:n, n:] = model.G @ np.diag(q) @ model.G.T * ts
    M[n:, n:] = A.T * ts
    E = expm(M)
    Qd = E[n:, n:].T @ E[:n, n:]
    Qd = 0.5 * (Qd + Qd.T)
    # factor the equilibrated D^-1 Qd D^-1: the states' scales differ by ten decades (a
    # filter rate in m/s^3 beside an offset in m/s^2), so a threshold on the raw eigenvalues
    # would drop the small ones
    d = np.sqrt(np.diag(Qd))
    d = np.where(d > 0.0, d, 1.0)
    w, V = np.linalg.eigh(Qd / np.outer(d, d))
    keep = w > max(float(w.max()), 0.0) * 1e-13
    return (V[:, keep] * np.sqrt(w[keep])) * d[:, None]


def expm_step(A: np.ndarray, ts: float) -> np.ndarray:
    """e^(A ts) on the balanced matrix (as the FMU computes it)."""
    return expm_balanced(A * ts)


def expm_balanced(M: np.ndarray) -> np.ndarray:
    """e^M on the balanced matrix."""
    b, (scale, _) = matrix_balance(M, permute=False, separate=True)
    return expm(b) * scale[:, None] / scale[None, :]
