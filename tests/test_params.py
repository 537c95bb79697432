"""Loading and validation of the parameter file."""

from pathlib import Path

import pytest

from cosim.design.parameter_file import load_parameter_file
from cosim.errors import ParameterError
from cosim.vehicle.params import DEFAULT_PARAMS_FILE, Parameters

BASE = DEFAULT_PARAMS_FILE.read_text(encoding="utf-8")


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_default_file_holds_table_1() -> None:
    pf = load_parameter_file()
    p = pf.params
    assert (p.m_s, p.m_us, p.k_s, p.k_t) == (2.27, 0.25, 1396, 12270)
    assert (p.k_0, p.c_0, p.a_vel, p.a_disp, p.f_c, p.tau, p.u) == (
        186, 23, 21, 13, 42, 0.05, 0.10)
    assert p.dC == (0.1, 0.005)
    assert pf.design.alpha == 10.0
    assert pf.design.formulation == "separate" and pf.design.performance == "force"


@pytest.mark.parametrize(
    ("old", "new", "field", "why"),
    [
        ('m_s  = { value = 2.27,', 'm_s  = { value = -2.27,', "vehicle.m_s", "> 0"),
        ('m_s  = { value = 2.27,', 'm_s  = { value = nan,', "vehicle.m_s", "finite"),
        ('m_s  = { value = 2.27,', 'm_s  = { value = "x",', "vehicle.m_s", "number"),
        ('value = 0.050, unit = "s"', 'value = 0.050, unit = "ms"', "damper.tau", "unit"),
        ('value = 0.050, unit = "s"', 'value = 0.0, unit = "s"', "damper.tau", "> 0"),
        ('value = 0.10,  unit = "1"', 'value = 10,  unit = "1"', "damper.u", "[0, 1]"),
        ('value = [0.1, 0.005]', 'value = [0.1]', "sensors.dC", "2 numbers"),
        ('value = "separate"', 'value = "lumped"', "design.formulation", "one of"),
    ],
)
def test_bad_field_names_file_and_field(tmp_path: Path, old: str, new: str, field: str,
                                        why: str) -> None:
    assert old in BASE
    path = _write(tmp_path, BASE.replace(old, new, 1))
    with pytest.raises(ParameterError) as err:
        load_parameter_file(path)
    msg = str(err.value)
    assert str(path) in msg and field in msg and why in msg


def test_missing_field_and_section(tmp_path: Path) -> None:
    text = "\n".join(line for line in BASE.splitlines() if not line.startswith("k_t"))
    with pytest.raises(ParameterError, match=r"vehicle\.k_t is missing"):
        load_parameter_file(_write(tmp_path, text))
    with pytest.raises(ParameterError, match=r"section \[sensors\] is missing"):
        load_parameter_file(_write(tmp_path, BASE.replace("[sensors]", "[sensorz]")))


def test_unreadable_and_invalid_toml(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="not found"):
        load_parameter_file(tmp_path / "nope.toml")
    with pytest.raises(ParameterError, match="not valid TOML"):
        load_parameter_file(_write(tmp_path, "[vehicle\n"))


def test_parameters_dict_round_trip_and_validation() -> None:
    p = load_parameter_file().params
    assert Parameters.from_dict(p.to_dict()) == p
    bad = p.to_dict() | {"m_us": 0.0}
    with pytest.raises(ParameterError, match="m_us"):
        Parameters.from_dict(bad, "x.json")


def test_an_integer_too_long_to_print_is_named_by_its_length() -> None:
    """from_dict (the API) with an integer of over 4300 digits: str() raised ValueError while
    the error was worded."""
    import sys

    p = load_parameter_file().params
    for big, digits in ((10**400, "401"), (10**5000, f"more than {sys.get_int_max_str_digits()}")):
        with pytest.raises(ParameterError, match=f"x.json: field m_s must be finite, got an "
                           f"integer of {digits} digits"):
            Parameters.from_dict(p.to_dict() | {"m_s": big}, "x.json")


def test_the_public_loader_checks_the_whole_file(tmp_path: Path) -> None:
    """cosim.load_parameters reads a file a user gives: a bad [design] setting is refused
    there, naming it, even though only the physical parameters are returned."""
    import cosim

    text = DEFAULT_PARAMS_FILE.read_text(encoding="utf-8")
    assert "[design]" in text
    bad = tmp_path / "bad_design.toml"
    bad.write_text(text.replace("[design]", "[design]\nno_such_setting = { value = 1, unit = "
                                "\"1\", description = \"x\" }", 1), encoding="utf-8")
    with pytest.raises(ParameterError, match=r"design\.no_such_setting"):
        cosim.load_parameters(bad)
    assert cosim.load_parameters(DEFAULT_PARAMS_FILE) == cosim.load_parameters()
