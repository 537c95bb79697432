"""The nuisances a fit adjusts beside the parameters, linearly: when the duty acts after its
sample (:data:`DUTY_DELAY`) and the plant's state at the first sample (:data:`INITIAL_STATE`:
a recording starts in motion)."""

from __future__ import annotations

#: The duty's delay, fitted by default: the name it has among the fitted values, and its
#: search range, s (chosen: from two samples before its sample at 1 kHz, the package's own
#: Gauss-Seidel order being one, to 20 ms of amplifier latency) and its start (0: a
#: zero-order hold from the sample, as a DAQ's command acts).
DUTY_DELAY = "u_delay"
MAX_DUTY_LEAD = 0.002
MAX_DUTY_DELAY = 0.02
#: The plant's state at the first sample (QoVPlant's x0 parameters), fitted with a tanh
#: candidate when the fit starts there (no --transient): a recording starts in motion, and
#: the body mode's transient outlasts any one would leave out (at 1 s, 0.6 % of a_disp on a
#: noise-free recording; after a transient, the start's fast parts are undetermined). Each:
#: (scale the search steps in, bound of the search), SI units (chosen: a rig's motions).
INITIAL_STATE = {"x0_z_def": (1e-3, 0.05), "x0_dz_s": (0.1, 1.0), "x0_t_def": (1e-4, 0.01),
                 "x0_dz_us": (0.1, 1.0), "x0_F_ER": (1.0, 1000.0)}
#: Fitted quantities that are not parameters of the damper or the vehicle.
NUISANCE = (DUTY_DELAY, *INITIAL_STATE)


def duty_lead(spacing: float) -> float:
    """s, how far before its sample a duty may act in the search: MAX_DUTY_LEAD, or two
    samples of a slower recording."""
    return max(MAX_DUTY_LEAD, 2.0 * spacing)
