"""The damper models an identification can fit: the structures the QoVPlant FMU simulates.

Each candidate is one of the plant's damper forms with the parameters the fit adjusts:

- ``tanh``: the paper's damper, eqs (2)-(6): tau lags the controllable force (the observer's
  ``damper_lag = "force"``);
- ``tanh-field``: the same tanh, with tau on the field (the duty), the force following the
  motion at once (the observer's ``damper_lag = "field"``);
- ``bouc-wen``: Bouc-Wen hysteresis, tau on the field (Spencer et al. 1997, eqs 1-2);
- ``spencer``: Spencer's modified Bouc-Wen, tau on the field (eqs 3-6 there).

The observer carries the tanh damper, so only the first two can become a parameter file; the
hysteretic ones tell the user whether their damper follows another structure, and by how much.
The hysteresis loop's shape is fitted through one number: beta (gamma follows it in its
shipped ratio to beta, which sets how the loop's branches differ), so the saturation
deflection z_max = sqrt(A / (beta + gamma)) is free while A stays at its shipped value:
scaling the hysteretic variable by lambda scales A by lambda and alpha, beta, gamma by
1/lambda, so A and the others cannot all be determined. Spencer's field-dependent c1 and
zero-field alpha stay too (a rig's ER fluid has no yield stress without field; c1's field
slope is below what a force record resolves).

The hysteretic models are stiff and the plant sizes its sub-steps by their rates, so their
outputs are not smooth in the parameters at the last digits: they are fitted to a relative
tolerance of :data:`RANKING_TOLERANCE` with a coarser difference step, enough to rank them.
"""

from __future__ import annotations

from dataclasses import dataclass

from cosim.vehicle.dampers import plant_defaults
from cosim.vehicle.params import Parameters

#: Table 1's damper parameters (the tanh's), fitted by default.
TANH_PARAMETERS = ("f_c", "a_vel", "a_disp", "tau", "k_0", "c_0")
#: Table 1's masses and stiffnesses, fitted with ``fit_vehicle``.
VEHICLE_PARAMETERS = ("m_s", "m_us", "k_s", "k_t")


@dataclass(frozen=True)
class Candidate:
    """One damper structure: the plant's settings for it and the parameters fitted."""

    name: str
    description: str
    damper_model: int  # QoVPlant damper_model
    damper_lag: str  # "force" or "field" (QoVPlant damper_lag 0 / 1; the observer's setting)
    free: tuple[str, ...]  # damper parameters fitted, as the FMU names them
    tied: tuple[tuple[str, str], ...] = ()  # (parameter, source): kept in its start ratio

    @property
    def observer(self) -> bool:
        """True when the observer (and a parameter file) can carry this structure."""
        return self.damper_model == 0

    def plant_values(self, p: Parameters) -> dict[str, float | int]:
        """Every QoVPlant parameter of this structure for parameter set ``p`` (Table 1's
        values, the hysteretic ones rescaled to p's damper as the shipped plant does)."""
        out: dict[str, float | int] = {**p.model_values(), "damper_model": self.damper_model,
                                       "damper_lag": int(self.damper_lag == "field"),
                                       "noise_std_s": 0.0, "noise_std_us": 0.0}
        if not self.observer:
            out.update(plant_defaults(p))
        return out


#: Relative tolerance and difference step of the hysteretic fits (the tanh's: 1e-10, 1e-6).
RANKING_TOLERANCE = 1e-4
RANKING_DIFF_STEP = 1e-4

CANDIDATES = {c.name: c for c in (
    Candidate("tanh", "the paper's tanh damper, tau on the force (eqs 2-6)", 0, "force",
              TANH_PARAMETERS),
    Candidate("tanh-field", "the tanh damper, tau on the field (the duty)", 0, "field",
              TANH_PARAMETERS),
    Candidate("bouc-wen", "Bouc-Wen hysteresis, tau on the field (Spencer et al. 1997, "
              "eqs 1-2)", 1, "field", ("bw_alpha", "bw_beta", "tau", "k_0", "c_0"),
              (("bw_gamma", "bw_beta"),)),
    Candidate("spencer", "Spencer's modified Bouc-Wen, tau on the field (Spencer et al. 1997, "
              "eqs 3-6)", 2, "field", ("sp_alpha_b", "sp_c0a", "sp_c0b", "sp_c1a", "sp_k0",
                                       "sp_k1", "sp_beta", "tau"), (("sp_gamma", "sp_beta"),)),
)}
