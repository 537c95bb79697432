"""A bank of designs for several sample times in one HinfObserver FMU.

A tool steps the observer at its own step, which the FMU's builder does not know; a discrete
gain is optimal at one sample time only. The FMU therefore carries up to four designs of one
observer model, each for another sample time (``bank_size``, the ``b<b>_`` parameters), and
each step takes the design of its own step (within 0.1 %), else the nearest, warned once. The
designs share the FMU's model: the parameter set, the structure and the prediction's sub-step.
"""

from __future__ import annotations

from collections.abc import Sequence

from cosim.design.observer_model import all_gain_names
from cosim.design.record import ObserverDesign
from cosim.design.settings import MAX_SCHEDULE_POINTS
from cosim.errors import DesignError

#: Most designs one FMU carries (its declaration's b2 ... b4).
MAX_BANK = 4
#: The sample times of the default FMUs' bank, s: the step of the shipped scenarios, the
#: rates of data loggers and of the INOVE rig (5 ms), and 10 ms.
DEFAULT_BANK_STEPS = (0.001, 0.002, 0.005, 0.01)


def bank_parameters(designs: Sequence[ObserverDesign]) -> dict[str, float | int]:
    """The HinfObserver parameters of a bank: the first design as design_step's, the others
    as designs 2 ... N. Raises :class:`DesignError` when they cannot share one FMU."""
    if not 1 <= len(designs) <= MAX_BANK:
        raise DesignError(f"a bank holds 1 to {MAX_BANK} designs, got {len(designs)}")
    first = designs[0]
    out = {**first.fmu_parameters(), "bank_size": len(designs)}
    if len(designs) == 1:
        return out
    steps = []
    for b, d in enumerate(designs, start=1):
        if not d.discrete:
            raise DesignError(f"design {b} of the bank is continuous: a bank holds discrete "
                              "designs, one per sample time")
        if d.params != first.params or d.settings.structure != first.settings.structure:
            raise DesignError(f"design {b} of the bank has another model (parameters or "
                              "structure) than the first: one FMU has one model")
        if d.settings.predict_substep != first.settings.predict_substep:
            raise DesignError(f"design {b} of the bank has another predict_substep than the "
                              "first: the FMU has one")
        if any(abs(d.sample_time - s) <= 1e-3 * s for s in steps):
            raise DesignError(f"design {b} of the bank repeats the sample time "
                              f"{d.sample_time:g} s")
        steps.append(d.sample_time)
        if b > 1:
            out.update(_entry(d, b))
    return out


def _entry(d: ObserverDesign, b: int) -> dict[str, float | int]:
    """The b<b>_ parameters of design ``d`` (absent rows and points 0)."""
    from cosim.design.observer_model import gain_names

    names = gain_names(d.settings.structure)
    out: dict[str, float | int] = {f"b{b}_L{k}_{n[2:]}": 0.0
                                   for k in range(1, MAX_SCHEDULE_POINTS + 1)
                                   for n in all_gain_names()}
    gains = d.gains()
    for k, g in enumerate(gains, start=1):
        out.update({f"b{b}_L{k}_{n[2:]}": v
                    for n, v in zip(names, g.ravel().tolist(), strict=True)})
    duties = [0.0] * MAX_SCHEDULE_POINTS
    if d.scheduled:
        duties[:len(d.schedule_duty)] = d.schedule_duty.tolist()
    out.update({f"b{b}_schedule_u{k}": u for k, u in enumerate(duties, start=1)})
    out[f"b{b}_design_step"] = float(d.sample_time)
    out[f"b{b}_schedule_points"] = len(gains) if d.scheduled else 1
    return out
