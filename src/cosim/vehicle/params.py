"""Vehicle and damper parameters (Table 1), loaded from TOML.

Every field of the parameter file is a table ``{value, unit, description}``. Loading checks
that each physical field is present, has the expected unit, is finite and, where physical,
positive. Any problem raises :class:`ParameterError` naming the file and the field.

The file's ``[design]`` table is kept as written (:attr:`ParameterData.design_table`): what
it means is the design's, and :func:`cosim.design.parameter_file.load_parameter_file` reads
it into the design settings (data flows from the vehicle to the design, never back).
"""

from __future__ import annotations

import math
import sys
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

from cosim.data import params_file
from cosim.data.fields import MUST_BE, FieldReader, is_number
from cosim.data.tomlfile import read_toml
from cosim.errors import ParameterError

#: The parameter set shipped with the package (Table 1 of the paper).
DEFAULT_PARAMS_FILE = params_file()


# (section, name, unit, positive?) for every numeric physical field.
_PHYSICAL: tuple[tuple[str, str, str, bool], ...] = (
    ("vehicle", "m_s", "kg", True),
    ("vehicle", "m_us", "kg", True),
    ("vehicle", "k_s", "N/m", True),
    ("vehicle", "k_t", "N/m", True),
    ("damper", "k_0", "N/m", False),
    ("damper", "c_0", "N.s/m", False),
    ("damper", "a_vel", "s/m", False),
    ("damper", "a_disp", "1/m", False),
    ("damper", "f_c", "N", False),
    ("damper", "tau", "s", True),
    ("damper", "u", "1", False),
)

#: The Table 1 values that the FMUs take as parameters (all but the nominal duty u).
MODEL_PARAMETERS = tuple(name for _, name, _, _ in _PHYSICAL if name != "u")
#: The Table 1 values that must be > 0 (the others >= 0): masses, stiffnesses, the lag tau.
POSITIVE = frozenset(name for _, name, _, positive in _PHYSICAL if positive)

#: Plausibility limits (SI units) of the physical fields, from a 1:10 model to a heavy
#: truck's quarter: a value outside is refused as absurd, naming the field, before any design
#: or simulation would fail on it with a numerical error.
PLAUSIBLE: dict[str, tuple[float, float]] = {
    "m_s": (0.01, 1e4), "m_us": (1e-3, 2e3), "k_s": (1.0, 1e7), "k_t": (10.0, 1e8),
    "k_0": (0.0, 1e7), "c_0": (0.0, 1e6), "a_vel": (0.0, 1e4), "a_disp": (0.0, 1e5),
    "f_c": (0.0, 1e6), "tau": (1e-5, 10.0), "u": (0.0, 1.0), "dC": (0.0, 100.0),
}


@dataclass(frozen=True)
class Parameters:
    """Quarter-of-vehicle and ER damper parameters, SI units (Table 1)."""

    m_s: float  # kg, sprung mass (Table 1)
    m_us: float  # kg, unsprung mass (Table 1)
    k_s: float  # N/m, spring stiffness (Table 1)
    k_t: float  # N/m, tire stiffness (Table 1)
    k_0: float  # N/m, damper gas stiffness (Table 1, eq 2)
    c_0: float  # N s/m, viscous damping (Table 1, eq 2)
    a_vel: float  # s/m, tanh coefficient of dz_def (Table 1 a1)
    a_disp: float  # 1/m, tanh coefficient of z_def (Table 1 a2)
    f_c: float  # N, ER yield force (Table 1, eq 3)
    tau: float  # s, damper time constant (Table 1, eq 4)
    u: float  # 1, nominal PWM duty (Table 1's 10 % is 0.10)
    dC: tuple[float, float]  # m/s^2, sensor noise std of acc_s, acc_us (eq 7 dC)

    def model_values(self) -> dict[str, float]:
        """{name: value} of MODEL_PARAMETERS: the FMU parameter values of this set."""
        return {name: getattr(self, name) for name in MODEL_PARAMETERS}

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["dC"] = list(self.dC)
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<dict>") -> Parameters:
        names = {f.name for f in fields(cls)}
        missing = names - set(data)
        extra = set(data) - names
        if missing or extra:
            what = f"missing {sorted(missing)}" if missing else f"unknown {sorted(extra)}"
            reader(source).say(f"parameter set has {what} fields")
        values = dict(data)
        values["dC"] = _noise_pair(data["dC"], source, "dC")
        for _, name, _, positive in _PHYSICAL:
            values[name] = field_number(data[name], source, name, positive)
        _check_duty(values["u"], source, "u")
        for name in PLAUSIBLE:
            check_plausible(values[name], source, name, name)
        return cls(**values)


@dataclass(frozen=True)
class ParameterData:
    """A parameter file as the vehicle reads it: the physical parameters, checked, and the
    ``[design]`` table as written (None: absent), which :mod:`cosim.design.parameter_file`
    reads."""

    path: Path
    params: Parameters
    design_table: Any


#: The parameter files read in this process, by path and content: a run reads the same
#: file in several places (plant, observer, car, FMU build), and parsing is its cost.
_LOADED: dict[tuple[str, bytes], ParameterData] = {}
_MEMO_BYTES = 2**16  # a parameter file is about 4 kB


def read_parameter_file(path: str | Path | None = None) -> ParameterData:
    """Read a parameter TOML file (default: the shipped Table 1 file), its physical
    parameters validated and its ``[design]`` table kept as written."""
    path = Path(path) if path is not None else DEFAULT_PARAMS_FILE
    try:  # read_toml names what is wrong (missing, too large, not a file)
        small = path.is_file() and path.stat().st_size <= _MEMO_BYTES
        key = (str(path), path.read_bytes() if small else b"")
    except OSError:
        key = ("", b"")
    if key[1] and key in _LOADED:
        return _LOADED[key]
    loaded = _read_parameter_file(path)
    if key[1] and len(_LOADED) < 64:
        _LOADED[key] = loaded
    return loaded


def _read_parameter_file(path: Path) -> ParameterData:
    raw = read_toml(path, "parameter file", ParameterError)
    src = str(path)
    values: dict[str, Any] = {}
    for section, name, unit, positive in _PHYSICAL:
        entry = field_entry(raw, src, section, name, unit)
        values[name] = field_number(entry, src, f"{section}.{name}", positive)
    _check_duty(values["u"], src, "damper.u")
    values["dC"] = _noise_pair(field_entry(raw, src, "sensors", "dC", "m/s2"), src, "sensors.dC")
    for section, name, _, _ in (*_PHYSICAL, ("sensors", "dC", "", True)):
        check_plausible(values[name], src, f"{section}.{name}", name)
    return ParameterData(path=path, params=Parameters(**values),
                         design_table=raw.get("design"))


def load_parameters(path: str | Path | None = None) -> Parameters:
    """Load only the physical parameters of a parameter file."""
    return read_parameter_file(path).params


def reader(src: str, raw: dict[str, Any] | None = None) -> FieldReader:
    """The field reader of parameter file ``src`` (its errors: "field x must be ...")."""
    return FieldReader(src, raw if raw is not None else {}, ParameterError, MUST_BE)


def field_entry(raw: dict[str, Any], src: str, section: str, name: str, unit: str) -> Any:
    """The value of a parameter-file entry ``{ value, unit, description }`` of [section],
    its unit and description checked; :class:`ParameterError` names the file and field."""
    field = f"{section}.{name}"
    fields_ = reader(src, raw)
    entry = fields_.take(fields_.section(section), section, name)
    if not isinstance(entry, dict) or "value" not in entry:
        fields_.fail(field, f"a table {{ value = ..., unit = \"{unit}\", description = ... }}")
    got = entry.get("unit")
    if got != unit:
        raise ParameterError(f"{src}: field {field} has unit {got!r}, expected {unit!r}")
    if not isinstance(entry.get("description"), str) or not entry["description"].strip():
        raise ParameterError(f"{src}: field {field} has no description")
    return entry["value"]


def field_number(value: Any, src: str, field: str, positive: bool) -> float:
    """``value`` as a finite float, > 0 (``positive``) or >= 0; else :class:`ParameterError`
    naming the file and field."""
    fields_ = reader(src)
    if not is_number(value):
        fields_.fail(field, "a number", value)
    try:
        value = float(value)
    except OverflowError:  # an integer beyond the floats (a JSON record may hold one)
        fields_.say(f"field {field} must be finite, got an integer of {_digits(value)} "
                    "digits")
    if not math.isfinite(value):
        fields_.fail(field, "finite", value)
    if positive and value <= 0.0:
        fields_.fail(field, "> 0", value)
    if not positive and value < 0.0:
        fields_.fail(field, ">= 0", value)
    return value


def _digits(value: int) -> str:
    """How many digits ``value`` has; beyond what Python prints (int_max_str_digits, which
    str() refuses with ValueError), more than that."""
    try:
        return str(len(str(value)))
    except ValueError:
        return f"more than {sys.get_int_max_str_digits()}"


def check_plausible(value: float | tuple[float, ...], src: str, field: str, name: str) -> None:
    """``value`` (or each of a pair) inside ``PLAUSIBLE[name]``; else :class:`ParameterError`
    naming the source and the field."""
    lo, hi = PLAUSIBLE[name]
    for v in value if isinstance(value, tuple) else (value,):
        if not lo <= v <= hi:
            raise ParameterError(f"{src}: field {field} = {v:g} is implausible: outside "
                                 f"[{lo:g}, {hi:g}] (SI units)")


def _check_duty(value: float, src: str, field: str) -> None:
    if value > 1.0:
        raise ParameterError(f"{src}: field {field} is a duty cycle in [0, 1], got {value!r}")


def _noise_pair(value: Any, src: str, field: str) -> tuple[float, float]:
    if not isinstance(value, list | tuple) or len(value) != 2:
        reader(src).fail(field, "a list of 2 numbers", value)
    a, b = (field_number(v, src, field, True) for v in value)
    return (a, b)
