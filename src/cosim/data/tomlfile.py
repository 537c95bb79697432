"""Reading the project's TOML files (parameters, scenarios, sweep specs) with one-line errors."""

from __future__ import annotations

import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cosim.data.output import read_text
from cosim.data.shape import check_shape
from cosim.errors import CosimUserError

#: TOML integers are 64-bit (TOML 1.0: "an integer that cannot be represented losslessly
#: must be an error"); Python's reader accepts any size.
INT64 = (-(2**63), 2**63 - 1)


def read_toml(path: Path, noun: str, error: type[CosimUserError],
              not_found_hint: Callable[[], str] | None = None) -> dict[str, Any]:
    """The parsed TOML at ``path``; ``error`` names the file and what went wrong.

    ``noun`` says what the file is ("parameter file"); ``not_found_hint`` adds to the
    not-found message (e.g. the shipped names). A UTF-8 byte-order mark is allowed; an
    integer outside the 64-bit range is an error naming its field.
    """
    try:
        text = read_text(path)
        check_shape(text)
        data = tomllib.loads(text)
    except FileNotFoundError:
        hint = not_found_hint() if not_found_hint else ""
        raise error(f"{path}: {noun} not found{hint}") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML ({exc})") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise error(f"{path}: cannot read {noun} ({exc})") from None
    bad = _big_integer(data, "")
    if bad is not None:
        field, value = bad
        raise error(f"{path}: field {field}: an integer of {len(str(abs(value)))} digits is "
                    "outside the 64-bit range of TOML integers")
    return data


def _big_integer(value: Any, where: str) -> tuple[str, int] | None:
    """(dotted field, value) of the first integer outside the 64-bit range, if any."""
    if isinstance(value, dict):
        for key, item in value.items():
            found = _big_integer(item, f"{where}.{key}" if where else str(key))
            if found:
                return found
    elif isinstance(value, list):
        for k, item in enumerate(value):
            found = _big_integer(item, f"{where}[{k}]")
            if found:
                return found
    elif isinstance(value, int) and not isinstance(value, bool) and not (
            INT64[0] <= value <= INT64[1]):
        return where, value
    return None
