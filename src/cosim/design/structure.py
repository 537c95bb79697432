"""What the observer's model contains beyond eq (7): :class:`ObserverStructure`.

The paper's observer carries eq (7). A rig differs in ways the observer can model when told:

- ``damper_lag = "field"``: the time constant tau lags the field, that is the duty
  (u' = (u - u')/tau), and the ER force follows F_NL u' with the short ``force_lag``; MR/ER
  literature models the damper this way (the force follows the motion at once);
- ``filter_cutoff > 0``: each accelerometer is read through a 2nd-order anti-alias filter
  (two states per channel);
- ``bias_states``: a constant offset per accelerometer, one random-walk state each.

The matrices are built by :mod:`cosim.design.observer_model`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from cosim.errors import ParameterError
from cosim.vehicle.model import STATE_NAMES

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
