"""A parameter file's design defaults: its ``[design]`` table read as design settings.

The vehicle reads the file (:func:`cosim.vehicle.params.read_parameter_file`): it checks the
physical parameters and keeps the ``[design]`` table as written. What that table means is the
design's: :func:`file_settings` checks each setting's unit and value (the settings every file
must give, and no unknown one) and :func:`load_parameter_file` gives both. An error is a
:class:`~cosim.errors.ParameterError` naming the file and the field (``design.<name>``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cosim.design.settings import FIELDS, DesignSettings, settings_from
from cosim.vehicle.params import ParameterData, Parameters, field_entry, read_parameter_file, reader

#: [design] settings every parameter file must give; the others default (DesignSettings).
REQUIRED_DESIGN = ("alpha", "radius", "formulation", "performance")


@dataclass(frozen=True)
class ParameterFile:
    """A loaded parameter file: the physical parameters and the design defaults."""

    path: Path
    params: Parameters
    design: DesignSettings


def load_parameter_file(path: str | Path | None = None) -> ParameterFile:
    """Load and validate a parameter TOML file (default: the shipped Table 1 file)."""
    data = read_parameter_file(path)
    return ParameterFile(path=data.path, params=data.params, design=file_settings(data))


def load_parameters(path: str | Path | None = None) -> Parameters:
    """The physical parameters of a parameter file, the whole file checked (its ``[design]``
    table too: a bad setting is an error here, not a default used silently later)."""
    return load_parameter_file(path).params


def file_settings(data: ParameterData) -> DesignSettings:
    """The design settings of a read parameter file's ``[design]`` table, checked."""
    src = str(data.path)
    raw: dict[str, Any] = {} if data.design_table is None else {"design": data.design_table}
    fields_ = reader(src, raw)
    table = fields_.section("design")
    fields_.unknown(table, "design", FIELDS)
    values = {}
    for name, f in FIELDS.items():
        if name in table or name in REQUIRED_DESIGN:
            values[name] = field_entry(raw, src, "design", name, f.unit)

    def fail(name: str, expected: str, got: Any) -> None:
        fields_.fail(f"design.{name}", expected, got)

    return settings_from(values, fail=fail)
