"""One entry for any design: make it (:func:`design`) or check it again (:func:`verify`),
continuous (:mod:`cosim.design.lmi`) or discrete (:mod:`cosim.design.discrete`)."""

from __future__ import annotations

from cosim.design.record import ObserverDesign
from cosim.design.settings import DesignSettings
from cosim.vehicle.params import Parameters


def verify(design: ObserverDesign) -> tuple[float, float]:
    """Check ``design`` independently of the solver; returns (hinf_norm, hinf_force).

    Raises :class:`~cosim.errors.DesignError` naming what failed.
    """
    if design.discrete:
        from cosim.design.discrete import verify_discrete

        hinf, _ = verify_discrete(design)
        return hinf, hinf
    from cosim.design.lmi import verify_continuous

    return verify_continuous(design)


def design(params: Parameters, settings: DesignSettings, solver: str = "CLARABEL"
           ) -> ObserverDesign:
    """The verified design of ``settings`` for ``params`` (continuous or discrete)."""
    if settings.time == "discrete":
        from cosim.design.discrete import design_discrete

        return design_discrete(params, settings, solver)
    from cosim.design.lmi import design_continuous

    return design_continuous(params, settings, solver)
