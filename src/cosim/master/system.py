"""What a co-simulation is: instances (:class:`Component`), connections by variable name
(:class:`Connection`), the variables to record and the time grid (:class:`System`), the
errors of a run and of a definition, and the FMI 2.0 value rules (an Integer is 32 bits)."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.errors import CosimUserError, FmuError
from cosim.master.results import SimulationResult

ALGORITHMS = ("gauss-seidel", "jacobi")


class CosimError(FmuError):
    """A co-simulation failed. Carries the instance, function, time, log and partial results."""

    def __init__(
        self,
        message: str,
        *,
        instance: str = "",
        function: str = "",
        time: float = math.nan,
        log: Sequence[str] = (),
        result: SimulationResult | None = None,
        interrupted: bool = False,
    ) -> None:
        super().__init__(message)
        self.interrupted = interrupted  # stopped by Ctrl-C, not by an FMU
        self.instance = instance
        self.function = function
        self.time = time
        self.log = list(log)
        self.result = result


class SystemDefinitionError(CosimUserError):
    """The system description is invalid (unknown instance, variable, cycle, ...)."""


@dataclass(frozen=True)
class Component:
    """One FMU instance: a name, the FMU file, and parameter start values by variable name."""

    name: str
    path: Path
    parameters: Mapping[str, float | int | bool] = field(default_factory=dict)


@dataclass(frozen=True)
class Connection:
    """``src.var -> dst.var``: an output of one instance feeds an input of another."""

    src: str
    src_var: str
    dst: str
    dst_var: str

    @classmethod
    def parse(cls, text: str) -> Connection:
        try:
            left, right = (s.strip() for s in text.split("->"))
            src, src_var = left.split(".", 1)
            dst, dst_var = right.split(".", 1)
        except ValueError:
            raise SystemDefinitionError(
                f"connection {text!r} is not 'instance.var -> instance.var'"
            ) from None
        return cls(src.strip(), src_var.strip(), dst.strip(), dst_var.strip())

    def __str__(self) -> str:
        return f"{self.src}.{self.src_var} -> {self.dst}.{self.dst_var}"


@dataclass(frozen=True)
class System:
    """A co-simulation: instances, connections, recorded variables and the time grid."""

    components: tuple[Component, ...]
    connections: tuple[Connection, ...]
    record: tuple[str, ...]
    start: float
    stop: float
    step: float

    @classmethod
    def build(
        cls,
        components: Iterable[Component],
        connections: Iterable[str | Connection],
        record: Iterable[str],
        *,
        start: float = 0.0,
        stop: float,
        step: float,
    ) -> System:
        conns = tuple(c if isinstance(c, Connection) else Connection.parse(c) for c in connections)
        return cls(tuple(components), conns, tuple(record), float(start), float(stop), float(step))

    @property
    def n_steps(self) -> int:
        n = (self.stop - self.start) / self.step
        return round(n) if abs(n - round(n)) < 1e-9 * max(1.0, n) else math.floor(n)


def check_grid(system: System) -> None:
    s = system
    if not all(math.isfinite(x) for x in (s.start, s.stop, s.step)):
        raise SystemDefinitionError("start, stop and step must be finite")
    if s.step <= 0 or s.stop <= s.start:
        raise SystemDefinitionError(
            f"need step > 0 and stop > start, got start={s.start:g}, "
            f"stop={s.stop:g}, step={s.step:g}"
        )
    if not s.components:
        raise SystemDefinitionError("the system has no instances")


#: An FMI 2.0 Integer is a C int: 32 bits.
FMI_INTEGER = (-(2**31), 2**31 - 1)


def fmi_integer(value: Any, what: str) -> int:
    """``value`` as an FMI Integer; refused (never wrapped by ctypes) unless it is a whole
    number in the 32-bit range. ``what`` names the variable in the error."""
    if isinstance(value, bool) or not isinstance(value, int | float) or (
            isinstance(value, float) and not (math.isfinite(value) and value == int(value))):
        raise SystemDefinitionError(f"{what} is an Integer, got {value!r}")
    if not FMI_INTEGER[0] <= int(value) <= FMI_INTEGER[1]:
        raise SystemDefinitionError(f"{what} = {int(value)} does not fit an FMI Integer "
                                    f"({FMI_INTEGER[0]} ... {FMI_INTEGER[1]})")
    return int(value)


def fmi_real(value: Any, what: str) -> float:
    """``value`` as an FMI Real (an integer too large for a double is refused)."""
    try:
        return float(value)
    except (OverflowError, TypeError, ValueError):
        raise SystemDefinitionError(f"{what} is a Real, got {value!r:.60}") from None
