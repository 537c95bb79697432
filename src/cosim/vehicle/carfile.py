"""The car of a parameter file: its ``[car]`` section beside Table 1.

The same file gives the quarter car (Table 1) and the car whose four corners it is: the
geometry (``wheelbase``, ``track``, ``I_xx``, ``I_yy``) and per corner the static load
``m_s`` and the unsprung mass ``m_us``, each ``{ value, unit, description }`` as every
parameter-file entry, the per-corner values a table ``{ fl = ..., fr = ..., rl = ..., rr =
... }``. Units are checked and values validated as the plant's (> 0, plausible); an error
names the file, the field and the corner. A parameter file without ``[car]`` (a quarter car's
own file) takes the shipped file's car with its own Table 1.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from cosim.data.tomlfile import read_toml
from cosim.errors import ParameterError
from cosim.vehicle.car import CORNERS, GEOMETRY, Vehicle, VehicleError
from cosim.vehicle.params import (
    DEFAULT_PARAMS_FILE,
    field_entry,
    field_number,
    read_parameter_file,
    reader,
)

#: The unit of each [car] entry.
UNITS = {"wheelbase": "m", "track": "m", "I_xx": "kg.m2", "I_yy": "kg.m2", "m_s": "kg",
         "m_us": "kg"}
CORNER_NAMES = {"fl": "front left", "fr": "front right", "rl": "rear left", "rr": "rear right"}


def load_car(path: str | Path | None = None) -> Vehicle:
    """The car of parameter file ``path`` (default: the shipped one): its Table 1 and its
    [car] section (the shipped file's when it has none); :class:`ParameterError` naming the
    file, the field and the corner."""
    pf = read_parameter_file(path)
    raw = read_toml(pf.path, "parameter file", ParameterError)
    if "car" not in raw:
        src_path = DEFAULT_PARAMS_FILE
        raw = read_toml(src_path, "parameter file", ParameterError)
    else:
        src_path = pf.path
    return car_from_table(raw, str(src_path), pf.params)


def car_from_table(raw: dict[str, Any], src: str, params: Any) -> Vehicle:
    """The [car] section of a parsed parameter file ``src`` on Table 1 ``params``."""
    table = raw.get("car")
    if not isinstance(table, dict):
        raise ParameterError(f"{src}: section [car] must be a table")
    reader(src).unknown(sorted(table), "car", UNITS)  # the first unknown in name order
    values: dict[str, Any] = {"params": params}
    for name in GEOMETRY:
        values[name] = field_number(field_entry(raw, src, "car", name, UNITS[name]), src,
                                    f"car.{name}", True)
    for name in ("m_s", "m_us"):
        values[name] = _corners(field_entry(raw, src, "car", name, UNITS[name]), src, name)
    try:
        return Vehicle(**values)
    except VehicleError as exc:
        raise ParameterError(f"{src}: [car] {exc}") from None


def _corners(value: Any, src: str, name: str) -> tuple[float, float, float, float]:
    if not isinstance(value, dict):
        raise ParameterError(f"{src}: field car.{name} must have a value per corner, "
                             f"{{ fl = ..., fr = ..., rl = ..., rr = ... }}, got {value!r}")
    extra = sorted(set(value) - set(CORNERS))
    if extra:
        raise ParameterError(f"{src}: field car.{name}.{extra[0]} is not a corner; corners: "
                             f"{', '.join(CORNERS)}")
    out = []
    for c in CORNERS:
        if c not in value:
            raise ParameterError(f"{src}: field car.{name}.{c} is missing (the "
                                 f"{CORNER_NAMES[c]} corner's {name})")
        out.append(field_number(value[c], src, f"car.{name}.{c}", True))
    return out[0], out[1], out[2], out[3]
