"""The observer's model: eq (7), optionally extended by an :class:`ObserverStructure`.

The paper's observer carries eq (7): the quarter-of-vehicle, the ER force F_ER lagging
F_NL U by tau (eq 4), and the accelerations measured directly. The structure adds the field
lag, the anti-alias filters f'' = w^2 (C_i x - f) - 2 zeta w f' and the sensor offsets.

State vector: [z_def, dz_s, t_def, dz_us, F_ER, (f_s, df_s, f_us, df_us), (b_s, b_us)].
The HinfObserver FMU builds the same matrices in C (fmu_src/observer/model.c); the tests
check the two against each other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cosim.design.structure import ObserverStructure
from cosim.vehicle.model import force_row, state_space
from cosim.vehicle.params import Parameters


@dataclass(frozen=True)
class ObserverModel:
    """dx = A x + B F_NL(x) u' + G w,  y = C x + diag(dC) v,  F_D = cF x.

    ``G`` columns are the disturbances ``disturbances`` (road velocity m/s, model error of
    the F_ER equation N/s, the bias random walks m/s^3); ``J`` is the row with
    a_vel dz_def + a_disp z_def = J x, the argument of the tanh of eq (5).
    """

    A: np.ndarray
    B: np.ndarray  # n x 1
    G: np.ndarray
    C: np.ndarray  # 2 x n
    cF: np.ndarray  # 1 x n
    J: np.ndarray  # 1 x n
    states: tuple[str, ...]
    disturbances: tuple[str, ...]
    tau_f: float  # s, the F_ER time constant of A

    @property
    def n(self) -> int:
        return self.A.shape[0]

    def slope_vertex(self, rho: float) -> np.ndarray:
        """A + B rho J: the linearised error dynamics where the slope of F_NL u' is rho (N)."""
        return self.A + rho * (self.B @ self.J)


def observer_model(p: Parameters, s: ObserverStructure | None = None) -> ObserverModel:
    """The observer's model for parameter set ``p`` and structure ``s`` (default: eq 7)."""
    s = s or ObserverStructure()
    ss = state_space(p)
    names = s.state_names()
    n = len(names)
    tau_f = s.force_lag if s.damper_lag == "field" else p.tau
    A = np.zeros((n, n))
    A[:5, :5] = ss.A
    A[4, 4] = -1.0 / tau_f
    B = np.zeros((n, 1))
    B[4, 0] = 1.0 / tau_f
    C = np.zeros((2, n))
    dist = ["road", "model_error"]
    G = np.zeros((n, 2))
    G[:5, 0] = ss.dB[:, 0]
    G[4, 1] = 1.0
    w = 2.0 * math.pi * s.filter_cutoff
    for ch in range(2):
        if s.filter:
            f = 5 + 2 * ch
            A[f, f + 1] = 1.0
            A[f + 1, :5] = w * w * ss.C[ch]
            A[f + 1, f] = -w * w
            A[f + 1, f + 1] = -2.0 * s.filter_damping * w
            C[ch, f] = 1.0
        else:
            C[ch, :5] = ss.C[ch]
    if s.bias_states:
        b0 = 5 + 4 * s.filter
        C[0, b0] = C[1, b0 + 1] = 1.0
        Gb = np.zeros((n, 2))
        Gb[b0, 0] = Gb[b0 + 1, 1] = 1.0
        G = np.hstack([G, Gb])
        dist += ["bias_s", "bias_us"]
    cF = np.zeros((1, n))
    cF[0, :5] = force_row(p)[0]
    J = np.zeros((1, n))
    J[0, 0], J[0, 1], J[0, 3] = p.a_disp, p.a_vel, -p.a_vel
    return ObserverModel(A=A, B=B, G=G, C=C, cF=cF, J=J, states=names,
                         disturbances=tuple(dist), tau_f=tau_f)


def gain_names(s: ObserverStructure | None = None) -> list[str]:
    """The FMU's gain parameters of the structure's states, row by row: L_11 ... L_52 for the
    five states of eq (7), then L_<state>_1, L_<state>_2 for the filter and bias states."""
    s = s or ObserverStructure()
    names = [f"L_{i}{j}" for i in range(1, 6) for j in (1, 2)]
    return names + [f"L_{st}_{j}" for st in s.state_names()[5:] for j in (1, 2)]


def all_gain_names() -> list[str]:
    """Every gain parameter the FMU declares (filter and bias rows included)."""
    return gain_names(ObserverStructure(filter_cutoff=1.0, bias_states=True))


def point_gain_names(names: list[str], k: int) -> list[str]:
    """The FMU's names of the gains ``names`` (of point 1) at point k >= 2 of the duty
    schedule: L_11 -> L<k>_11, L_fs_1 -> L<k>_fs_1."""
    return [f"L{k}_{n[2:]}" for n in names]


def schedule_gain_names() -> list[str]:
    """Every gain parameter of the schedule's points 2 ... 9 the FMU declares."""
    from cosim.design.settings import MAX_SCHEDULE_POINTS

    return [n for k in range(2, MAX_SCHEDULE_POINTS + 1)
            for n in point_gain_names(all_gain_names(), k)]
