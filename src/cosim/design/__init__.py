"""The H-infinity observer design: LMI (19) with a pole disk, verified independently of the
solver (:mod:`cosim.design.lmi`), and its terminal report (:mod:`cosim.design.report`).

It takes a parameter set (:mod:`cosim.vehicle`) and returns an immutable
:class:`ObserverDesign`; the FMU build and the experiments take the gain from there.
"""

from cosim.design.lmi import (
    DEFAULT_ALPHA,
    DEFAULT_RADIUS,
    VERIFY_RTOL,
    ObserverDesign,
    design_observer,
    error_system,
    hinf_norm,
    solve_gamma,
    verify,
)
from cosim.design.report import format_design

__all__ = [
    "DEFAULT_ALPHA",
    "DEFAULT_RADIUS",
    "VERIFY_RTOL",
    "ObserverDesign",
    "design_observer",
    "error_system",
    "format_design",
    "hinf_norm",
    "solve_gamma",
    "verify",
]
