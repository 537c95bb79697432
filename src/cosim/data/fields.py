"""Typed fields of a parsed TOML table, each error one line naming the file and the field.

Every file format of the package (parameter files, scenarios, four-corner scenarios, sweep
specs, the robustness suite) reads its tables with a :class:`FieldReader`: sections and
nested tables, required and optional fields, numbers with their bounds (> or >= a minimum,
a plausibility maximum, integers inside the format's integer range), choices, booleans,
strings, lists of numbers and unknown keys. The predicates :func:`is_number`,
:func:`is_finite` and :func:`is_whole` say what a TOML number is (a boolean is none). What
a format checks across its fields stays in the format's module.

A format words its errors one of two ways (:data:`EXPECTED`, :data:`MUST_BE`); each keeps
its own, so a message never changes with the reader behind it.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Collection, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

from cosim.data.tomlfile import INT64

#: The default of a field that has none: it is required.
REQUIRED: Any = ...


@dataclass(frozen=True)
class Phrasing:
    """How a format words an error after ``<file>: `` (``str.format`` templates)."""

    fail: str  # {field}, {expected}
    missing: str  # {field}, {expected}
    unknown: str  # {field}, {what}, {known}
    section: str  # {name}


#: "field x: expected a number, got 'a'" (scenarios, sweep specs, the robustness suite).
EXPECTED = Phrasing(fail="field {field}: expected {expected}",
                    missing="field {field}: expected {expected} (field is missing)",
                    unknown="field {field}: expected {what} {known}",
                    section="field {name}: expected a [{name}] table")
#: "field x must be a number, got 'a'" (parameter files).
MUST_BE = Phrasing(fail="field {field} must be {expected}", missing="field {field} is missing",
                   unknown="field {field} is unknown; known: {known}",
                   section="section [{name}] is missing")


def is_number(value: Any) -> bool:
    """True for a TOML integer or float (a boolean is not a number)."""
    return isinstance(value, int | float) and not isinstance(value, bool)


def is_finite(value: Any) -> bool:
    """True for a finite TOML number (an integer beyond the floats' range is none: nothing
    can compute with it; only the API, never a TOML file, gives one)."""
    try:
        return is_number(value) and math.isfinite(value)
    except OverflowError:
        return False


def is_whole(value: Any, minimum: int | None = None) -> bool:
    """True for a TOML integer (a boolean is not one), at least ``minimum`` when given."""
    return (isinstance(value, int) and not isinstance(value, bool)
            and (minimum is None or value >= minimum))


def shown(value: Any) -> str:
    """``value`` as an error shows it: its repr, or for an integer too long to print
    (``sys.get_int_max_str_digits``, only the API can give one) its length."""
    try:
        return repr(value)
    except ValueError:
        return f"an integer of more than {sys.get_int_max_str_digits()} digits"


def dotted(where: str, key: str) -> str:
    """The field ``key`` of table ``where`` by its dotted name (``where`` "": the key)."""
    return f"{where}.{key}" if where else key


class FieldReader:
    """Reads the fields of one parsed file; every error names the file and the field.

    ``error`` is the format's error class, ``words`` its :class:`Phrasing`; ``integers``
    the range of its integers and why (a scenario's: an FMI Integer's 32 bits).
    """

    def __init__(self, path: Path | str, raw: dict[str, Any], error: Callable[[str], Exception],
                 words: Phrasing = EXPECTED,
                 integers: tuple[tuple[int, int], str] = (INT64, "a TOML integer has 64 bits"),
                 ) -> None:
        self.path = path
        self.raw = raw
        self.error = error
        self.words = words
        self.int_range, self.int_why = integers

    def say(self, text: str) -> NoReturn:
        """Raise the format's error: ``<file>: text``."""
        raise self.error(f"{self.path}: {text}") from None

    def fail(self, field_: str, expected: str, got: Any = ...) -> NoReturn:
        """Raise the error naming the field, what was expected and (if given) what came."""
        tail = "" if got is ... else f", got {shown(got)}"
        self.say(self.words.fail.format(field=field_, expected=expected) + tail)

    def missing(self, field_: str, expected: str = "a value") -> NoReturn:
        """Raise the error of a required field that is absent."""
        self.say(self.words.missing.format(field=field_, expected=expected))

    def sections(self, known: Collection[str]) -> None:
        """Every top-level key a known section; the error lists them in ``known``'s order."""
        for key in self.raw:
            if key not in known:
                self.fail(key, f"a known section ({', '.join(known)})")

    def unknown(self, keys: Iterable[str], where: str, allowed: Collection[str],
                what: str = "one of the known fields") -> None:
        """Every key of a table (``keys``, in the order to check) one of ``allowed``."""
        for key in keys:
            if key not in allowed:
                self.say(self.words.unknown.format(field=dotted(where, key), what=what,
                                                   known=sorted(allowed)))

    def table(self, value: Any, field_: str, expected: str | None = None) -> dict[str, Any]:
        """``value`` as the table ``field_``: else the format's section error ("a [field_]
        table", "section [field_] is missing"), or ``expected`` with the value that came."""
        if not isinstance(value, dict):
            if expected is None:
                self.say(self.words.section.format(name=field_))
            self.fail(field_, expected, value)
        return value

    def listed(self, value: Any, field_: str, expected: str) -> list[Any]:
        """``value`` as the list ``field_``, checked before it is iterated (a number is not
        iterable, a string's letters and a table's keys are no entries); else the error
        says ``expected``."""
        if not isinstance(value, list):
            self.fail(field_, expected, value)
        return value

    def section(self, name: str, required: bool = True) -> dict[str, Any]:
        """The top-level table [name]; an absent optional one is empty."""
        sec = self.raw.get(name)
        if sec is None and not required:
            return {}
        return self.table(sec, name)

    def take(self, sec: dict[str, Any], where: str, key: str, default: Any = REQUIRED,
             pop: bool = False, expected: str = "a value") -> Any:
        """The value of ``where.key``, else ``default``; a required one absent fails."""
        if key not in sec:
            if default is REQUIRED:
                self.missing(dotted(where, key), expected)
            return default
        return sec.pop(key) if pop else sec[key]

    def checked(self, sec: dict[str, Any], where: str, key: str, ok: Callable[[Any], bool],
                expected: str, default: Any = REQUIRED, pop: bool = False) -> Any:
        """The value of ``where.key`` (or ``default``, checked as well) that passes ``ok``;
        else the error says ``expected``."""
        value = self.take(sec, where, key, default, pop)
        if not ok(value):
            self.fail(dotted(where, key), expected, value)
        return value

    def positive(self, sec: dict[str, Any], where: str, key: str, default: Any = REQUIRED,
                 pop: bool = False) -> float:
        """``where.key`` as a finite number > 0 (one message for every way it is not)."""
        return float(self.checked(sec, where, key, lambda v: is_finite(v) and v > 0,
                                  "a finite number > 0", default, pop))

    def number(self, sec: dict[str, Any], where: str, key: str, *,
               minimum: float | None = None, strict: bool = False, default: Any = REQUIRED,
               integer: bool = False, maximum: float | None = None) -> Any:
        """``where.key`` as a finite float (an int with ``integer``) >= ``minimum`` (>
        with ``strict``) and <= ``maximum``; ``default`` (as it is) when absent."""
        if key not in sec:
            return self.take(sec, where, key, default)
        field_, value = dotted(where, key), sec[key]
        kind = "an integer" if integer else "a number"
        if not is_number(value) or (integer and not isinstance(value, int)):
            self.fail(field_, kind, value)
        if not (integer or is_finite(value)):  # an integer's bounds say why it is too big
            self.fail(field_, "a finite number", value)
        if minimum is not None and (value <= minimum if strict else value < minimum):
            self.fail(field_, f"{kind} {'>' if strict else '>='} {minimum:g}", value)
        if integer:
            self._integer_bounds(field_, value, minimum is None, maximum)
        elif maximum is not None and value > maximum:
            self.fail(field_, f"{kind} <= {maximum:g} (plausibility limit)", value)
        return int(value) if integer else float(value)

    def _integer_bounds(self, field_: str, value: int, low: bool,
                       maximum: float | None = None) -> None:
        """``value`` <= ``maximum`` (default: the format's largest integer), and with
        ``low`` >= the format's smallest; the error says why the bound is there."""
        lo, hi = self.int_range
        if low and value < lo:
            self.fail(field_, f"an integer >= {lo} ({self.int_why})", value)
        top = hi if maximum is None else maximum
        if value > top:
            self.fail(field_, f"an integer <= {top} ({self.int_why})", value)

    def numbers(self, sec: dict[str, Any], where: str, key: str, count: int, expected: str,
                default: Any = None, **bounds: Any) -> list[Any]:
        """``where.key`` as a list of ``count`` numbers, each checked as :meth:`number`
        checks (its errors name ``where.key``)."""
        value = sec.get(key, default)
        if not isinstance(value, list) or len(value) != count:
            self.fail(dotted(where, key), expected, value)
        return [self.number({key: x}, where, key, **bounds) for x in value]

    def choice(self, sec: dict[str, Any], where: str, key: str, allowed: Collection[str],
               default: Any = REQUIRED, pop: bool = False) -> str:
        """``where.key`` (or ``default``, checked as well) as one of the strings
        ``allowed``; any other value, of any type, fails naming the field."""
        choices = list(allowed)  # a string's: its letters, never its substrings
        value = self.take(sec, where, key, default, pop, f"one of {choices}")
        if not isinstance(value, str) or value not in choices:  # a list is unhashable
            self.fail(dotted(where, key), f"one of {choices}", value)
        return value

    def boolean(self, sec: Mapping[str, Any], where: str, key: str, default: Any) -> bool:
        """``where.key`` (or ``default``, checked as well) as true or false."""
        value = sec.get(key, default)
        if not isinstance(value, bool):
            self.fail(dotted(where, key), "true or false", value)
        return value

    def text(self, sec: dict[str, Any], where: str, key: str, default: Any = None, *,
             empty: bool = False, pop: bool = False) -> str:
        """``where.key`` (or ``default``, checked as well) as a string, not blank unless
        ``empty``."""
        value = sec.pop(key, default) if pop else sec.get(key, default)
        if not isinstance(value, str) or not (empty or value.strip()):
            self.fail(dotted(where, key), "a string" if empty else "a non-empty string", value)
        return value
