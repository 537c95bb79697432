"""The observer's model: eq (7), optionally extended with what a rig adds.

The paper's observer carries eq (7): the quarter-of-vehicle, the ER force F_ER lagging
F_NL U by tau (eq 4), and the accelerations measured directly. A rig differs in ways the
observer can model when told (:class:`ObserverStructure`):

- ``damper_lag = "field"``: the time constant tau lags the field, that is the duty
  (u' = (u - u')/tau), and the ER force follows F_NL u' with the short ``force_lag``; MR/ER
  literature models the damper this way (the force follows the motion at once);
- ``filter_cutoff > 0``: each accelerometer is read through a 2nd-order anti-alias filter
  f'' = w^2 (C_i x - f) - 2 zeta w f' (two states per channel);
- ``bias_states``: a constant offset per accelerometer, one random-walk state each.

State vector: [z_def, dz_s, t_def, dz_us, F_ER, (f_s, df_s, f_us, df_us), (b_s, b_us)].
The HinfObserver FMU builds the same matrices in C (fmu_src/observer/model.c); the tests
check the two against each other.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from cosim.errors import ParameterError
from cosim.vehicle.model import STATE_NAMES, force_row, state_space
from cosim.vehicle.params import Parameters

DAMPER_LAGS = ("force", "field")
#: Default lag of the ER force behind F_NL u' with the lag on the field, s (chosen: a response
#: ten times faster than Table 1's tau = 50 ms).
DEFAULT_FORCE_LAG = 0.005
#: Butterworth damping of a 2nd-order anti-alias filter.
BUTTERWORTH = 1.0 / math.sqrt(2.0)
#: Names of the filter and bias states (the FMU's gains L_<name>_1, L_<name>_2).
FILTER_STATES = ("fs", "dfs", "fus", "dfus")
BIAS_STATES = ("bs", "bus")


@dataclass(frozen=True)
class ObserverStructure:
    """What the observer's model contains beyond eq (7) (all off: the paper's model)."""

    damper_lag: str = "force"  # "force": eq 4; "field": tau lags the duty
    force_lag: float = DEFAULT_FORCE_LAG  # s, lag of F_ER with damper_lag = "field"
    filter_cutoff: float = 0.0  # Hz, modelled anti-alias filter; 0: none
    filter_damping: float = BUTTERWORTH  # 1, its damping ratio
    bias_states: bool = False  # one offset state per accelerometer

    def __post_init__(self) -> None:
        if self.damper_lag not in DAMPER_LAGS:
            raise ParameterError(f"damper_lag must be one of {list(DAMPER_LAGS)}, got "
                                 f"{self.damper_lag!r}")
        for name, minimum in (("force_lag", 0.0), ("filter_damping", 0.0)):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > minimum):
                raise ParameterError(f"{name} must be a finite number > 0, got {v!r}")
        fc = self.filter_cutoff
        if not (isinstance(fc, int | float) and math.isfinite(fc) and fc >= 0.0):
            raise ParameterError(f"filter_cutoff must be a finite number >= 0 (0: no filter), "
                                 f"got {fc!r}")

    @property
    def filter(self) -> bool:
        return self.filter_cutoff > 0.0

    @property
    def is_paper(self) -> bool:
        """True for the paper's model, eq (7) alone."""
        return self.damper_lag == "force" and not self.filter and not self.bias_states

    def state_names(self) -> tuple[str, ...]:
        return (STATE_NAMES + (FILTER_STATES if self.filter else ())
                + (BIAS_STATES if self.bias_states else ()))

    def fmu_parameters(self) -> dict[str, float | int]:
        """The HinfObserver parameters that select this structure."""
        return {
            "damper_lag": DAMPER_LAGS.index(self.damper_lag),
            "force_lag": float(self.force_lag),
            "sensor_filter": int(self.filter),
            "filter_cutoff": float(self.filter_cutoff) if self.filter else 200.0,
            "filter_damping": float(self.filter_damping),
            "bias_states": int(self.bias_states),
        }

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ObserverStructure:
        return cls(**{k: data[k] for k in ("damper_lag", "force_lag", "filter_cutoff",
                                           "filter_damping", "bias_states")})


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
