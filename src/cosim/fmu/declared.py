"""What a loaded FMU declaration is (:mod:`cosim.fmu.declaration` reads and checks one):
its scalar variables, its FMI 3.0 arrays and the model's record, and the error naming the file
and the variable."""

from __future__ import annotations

import json
from dataclasses import dataclass, fields
from pathlib import Path

from cosim.errors import FmuError


class DeclarationError(FmuError, ValueError):
    """A variables.toml is invalid; the message names the file and the variable."""


@dataclass(frozen=True)
class Variable:
    """One scalar variable of an FMU."""

    name: str
    vr: int
    type: str
    causality: str
    variability: str
    description: str
    unit: str | None = None
    start: float | int | bool | None = None
    min: float | None = None
    max: float | None = None
    saturate: bool = False
    depends: tuple[str, ...] | None = None
    param: str | None = None

    @property
    def initial(self) -> str | None:
        """The FMI 2.0 ``initial`` attribute written to the XML (None: not written)."""
        if self.causality == "output":
            return "calculated"
        if self.causality == "parameter":
            return "exact"
        return None


@dataclass(frozen=True)
class ArrayDeclaration:
    """One FMI 3.0 array variable: its name, description, shape and elements (the names of
    the scalar variables it is made of, row-major)."""

    name: str
    description: str
    shape: tuple[int, ...]
    elements: tuple[str, ...]


@dataclass(frozen=True)
class ModelDeclaration:
    """A model's declaration: identifier, documentation, variables, reference-run settings."""

    folder: Path
    identifier: str
    description: str
    documentation: str
    n_work_real: int
    n_work_integer: int
    n_cache_real: int
    variables: tuple[Variable, ...]
    stop_time: float
    step_size: float
    stimuli: dict[str, list[tuple[float, float]]]
    #: the FMI 3.0 arrays (not part of :meth:`canonical`: the FMI 2.0 FMU does not know them)
    arrays: tuple[ArrayDeclaration, ...] = ()

    @property
    def name(self) -> str:
        """The model folder name (``observer``, ``qov``, ``road``, ``pwm``)."""
        return self.folder.name

    def variable(self, name: str) -> Variable:
        """The variable called ``name`` (KeyError if absent)."""
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(name)

    def of(self, causality: str) -> list[Variable]:
        """Variables of one causality, in declaration order."""
        return [v for v in self.variables if v.causality == causality]

    def canonical(self) -> str:
        """A canonical JSON text of the resolved declaration (hashed into the GUID)."""
        data = {
            "identifier": self.identifier,
            "description": self.description,
            "documentation": self.documentation,
            "n_work": [self.n_work_real, self.n_work_integer, self.n_cache_real],
            "experiment": [self.stop_time, self.step_size, self.stimuli],
            "variables": [{k: getattr(v, k) for k in _VARIABLE_FIELDS} for v in self.variables],
        }
        return json.dumps(data, sort_keys=True, default=str)

    def canonical_arrays(self) -> str:
        """A canonical JSON text of the FMI 3.0 arrays (hashed into the FMI 3.0 build key)."""
        return json.dumps([[a.name, a.description, a.shape, a.elements] for a in self.arrays])


_VARIABLE_FIELDS = tuple(f.name for f in fields(Variable))  # canonical(): asdict, 10x faster
