"""Reading the project's TOML files (parameters, scenarios, sweep specs) with one-line errors."""

from __future__ import annotations

import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cosim.errors import CosimUserError


def read_toml(path: Path, noun: str, error: type[CosimUserError],
              not_found_hint: Callable[[], str] | None = None) -> dict[str, Any]:
    """The parsed TOML at ``path``; ``error`` names the file and what went wrong.

    ``noun`` says what the file is ("parameter file"); ``not_found_hint`` adds to the
    not-found message (e.g. the shipped names).
    """
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        hint = not_found_hint() if not_found_hint else ""
        raise error(f"{path}: {noun} not found{hint}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{path}: cannot read {noun} ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML ({exc})") from None
