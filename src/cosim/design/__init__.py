"""The observer design: LMIs solved by cvxpy, verified independently of the solver.

- :mod:`cosim.design.record` — the immutable, verified :class:`ObserverDesign` and its JSON;
- :mod:`cosim.design.lmi` — continuous time: LMI (19) with a pole disk;
- :mod:`cosim.design.discrete` — discrete time at the sample time: H-infinity, H2 or mixed;
- :mod:`cosim.design.verify` — :func:`design` (either kind from the settings) and
  :func:`verify`;
- :mod:`cosim.design.report` — the terminal report.

It takes a parameter set and design settings (:mod:`cosim.vehicle`); the FMU build and the
experiments take the gain from the record.
"""

from cosim.design.lmi import (
    DEFAULT_ALPHA,
    DEFAULT_RADIUS,
    VERIFY_RTOL,
    design_continuous,
    design_observer,
    error_system,
    hinf_norm,
    solve_gamma,
)
from cosim.design.record import ObserverDesign
from cosim.design.report import format_design
from cosim.design.verify import design, verify

__all__ = [
    "DEFAULT_ALPHA",
    "DEFAULT_RADIUS",
    "VERIFY_RTOL",
    "ObserverDesign",
    "design",
    "design_continuous",
    "design_observer",
    "error_system",
    "format_design",
    "hinf_norm",
    "solve_gamma",
    "verify",
]
