"""The one TOML field reader (cosim.data.fields): every error one line naming file and field."""

from __future__ import annotations

import math
import sys
from typing import Any

import pytest

from cosim.data.fields import (
    EXPECTED,
    MUST_BE,
    FieldReader,
    dotted,
    is_finite,
    is_number,
    is_whole,
)


class _Bad(ValueError):
    pass


def _reader(raw: dict[str, Any] | None = None, **kw: Any) -> FieldReader:
    return FieldReader("f.toml", raw if raw is not None else {}, _Bad, **kw)


def _message(call: Any) -> str:
    with pytest.raises(_Bad) as exc:
        call()
    return str(exc.value)


def test_a_toml_number_is_never_a_boolean() -> None:
    assert is_number(1) and is_number(2.5) and not is_number(True) and not is_number("1")
    assert is_finite(1e300) and not is_finite(math.inf) and not is_finite(math.nan)
    assert not is_finite(False)
    assert is_whole(3) and is_whole(3, 3) and not is_whole(2, 3) and not is_whole(3.0)
    assert not is_whole(True, 0)
    assert dotted("a.b", "c") == "a.b.c" and dotted("", "c") == "c"


def test_the_two_phrasings_name_the_file_and_field() -> None:
    assert _message(lambda: _reader().fail("a.b", "a number", "x")) == (
        "f.toml: field a.b: expected a number, got 'x'")
    assert _message(lambda: _reader(words=MUST_BE).fail("a.b", "a number", "x")) == (
        "f.toml: field a.b must be a number, got 'x'")
    assert _message(lambda: _reader().fail("a", "a table")) == "f.toml: field a: expected a table"
    assert _message(lambda: _reader(words=MUST_BE).missing("a.b")) == "f.toml: field a.b is missing"
    assert _message(lambda: _reader(words=EXPECTED).missing("a.b")) == (
        "f.toml: field a.b: expected a value (field is missing)")


def test_sections_and_unknown_keys_are_refused_by_name() -> None:
    r = _reader({"road": {}, "roads": {}})
    assert _message(lambda: r.sections(["road", "pwm"])) == (
        "f.toml: field roads: expected a known section (road, pwm)")
    r.unknown({"x": 1}, "t", {"x", "y"})  # all known: no error
    assert _message(lambda: r.unknown({"x": 1, "z": 2}, "t", {"y", "x"})) == (
        "f.toml: field t.z: expected one of the known fields ['x', 'y']")
    assert _message(lambda: r.unknown(["z"], "", {"y"}, what="one of")) == (
        "f.toml: field z: expected one of ['y']")
    assert _message(lambda: _reader(words=MUST_BE).unknown(["z"], "design", {"y"})) == (
        "f.toml: field design.z is unknown; known: ['y']")


def test_tables_required_optional_and_taken_out() -> None:
    r = _reader({"a": {"k": 1}, "b": 3})
    assert r.section("a") == {"k": 1}
    assert r.section("missing", required=False) == {}
    assert _message(lambda: r.section("missing")) == (
        "f.toml: field missing: expected a [missing] table")
    assert _message(lambda: r.section("b", required=False)) == (
        "f.toml: field b: expected a [b] table")
    assert _message(lambda: r.table(3, "b.c", "a table")) == (
        "f.toml: field b.c: expected a table, got 3")
    assert _message(lambda: _reader({"d": 1}, words=MUST_BE).section("d")) == (
        "f.toml: section [d] is missing")


def test_numbers_with_their_bounds() -> None:
    r = _reader()
    sec = {"x": 2, "s": "a", "b": True, "inf": math.inf, "f": 1.5}
    assert r.number(sec, "t", "x", minimum=0.0) == 2.0 and isinstance(
        r.number(sec, "t", "x"), float)
    assert r.number(sec, "t", "gone", default=7) == 7  # a default as it is
    cases = {
        "gone": ({}, "expected a value (field is missing)"),
        "s": ({}, "expected a number, got 'a'"),
        "b": ({}, "expected a number, got True"),
        "inf": ({}, "expected a finite number, got inf"),
        "x": ({"minimum": 2.0, "strict": True}, "expected a number > 2, got 2"),
        "f": ({"minimum": 2.0}, "expected a number >= 2, got 1.5"),
    }
    for key, (kw, tail) in cases.items():
        assert _message(lambda k=key, kw=kw: r.number(sec, "t", k, **kw)) == (
            f"f.toml: field t.{key}: {tail}")
    assert _message(lambda: r.number(sec, "t", "x", maximum=1.5)) == (
        "f.toml: field t.x: expected a number <= 1.5 (plausibility limit), got 2")


def test_integers_inside_the_formats_range() -> None:
    r = _reader(integers=((-5, 10), "a small integer"))
    assert r.number({"n": 4}, "t", "n", integer=True) == 4
    assert _message(lambda: r.number({"n": 4.0}, "t", "n", integer=True)) == (
        "f.toml: field t.n: expected an integer, got 4.0")
    assert _message(lambda: r.number({"n": 11}, "t", "n", integer=True)) == (
        "f.toml: field t.n: expected an integer <= 10 (a small integer), got 11")
    assert _message(lambda: r.number({"n": -6}, "t", "n", integer=True)) == (
        "f.toml: field t.n: expected an integer >= -5 (a small integer), got -6")
    assert _message(lambda: r.number({"n": 4}, "t", "n", integer=True, maximum=3)) == (
        "f.toml: field t.n: expected an integer <= 3 (a small integer), got 4")
    big = 2**63
    assert _message(lambda: _reader().number({"n": big}, "t", "n", integer=True, minimum=0)) == (
        f"f.toml: field t.n: expected an integer <= {big - 1} (a TOML integer has 64 bits), "
        f"got {big}")


def test_lists_choices_booleans_strings_and_positive_numbers() -> None:
    r = _reader()
    assert r.numbers({"v": [1, 2]}, "t", "v", 2, "two") == [1.0, 2.0]
    assert r.numbers({}, "t", "v", 1, "one", default=[3]) == [3.0]
    assert _message(lambda: r.numbers({"v": [1]}, "t", "v", 2, "two numbers")) == (
        "f.toml: field t.v: expected two numbers, got [1]")
    assert _message(lambda: r.numbers({"v": [1, -1]}, "t", "v", 2, "two", minimum=0.0)) == (
        "f.toml: field t.v: expected a number >= 0, got -1")
    assert r.choice({"c": "a"}, "t", "c", ("a", "b")) == "a"
    assert r.choice({}, "t", "c", ("a", "b"), default="b") == "b"
    assert _message(lambda: r.choice({}, "t", "c", ("a", "b"))) == (
        "f.toml: field t.c: expected one of ['a', 'b'] (field is missing)")
    assert _message(lambda: r.choice({"c": "z"}, "t", "c", {"a": 1})) == (
        "f.toml: field t.c: expected one of ['a'], got 'z'")
    assert r.boolean({}, "t", "b", False) is False
    assert _message(lambda: r.boolean({"b": 1}, "t", "b", False)) == (
        "f.toml: field t.b: expected true or false, got 1")
    assert r.text({"s": "x"}, "t", "s") == "x" and r.text({}, "t", "s", "", empty=True) == ""
    assert _message(lambda: r.text({"s": " "}, "t", "s")) == (
        "f.toml: field t.s: expected a non-empty string, got ' '")
    sec: dict[str, Any] = {"p": 2, "q": 0}
    assert r.positive(sec, "t", "p", pop=True) == 2.0 and "p" not in sec
    assert _message(lambda: r.positive(sec, "t", "q")) == (
        "f.toml: field t.q: expected a finite number > 0, got 0")
    assert _message(lambda: r.positive(sec, "t", "gone")) == (
        "f.toml: field t.gone: expected a value (field is missing)")
    assert _message(lambda: r.positive(sec, "t", "gone", default=None)) == (
        "f.toml: field t.gone: expected a finite number > 0, got None")


@pytest.mark.parametrize("value", [[], {}, ["a"], 1, True, None, "", "ab"])
def test_a_choice_of_any_other_type_or_a_substring_is_named(value: Any) -> None:
    """A list or table raised TypeError (unhashable); a substring of a string's choices
    ("" of "ABCDEFGH") was taken for one."""
    r = _reader()
    for allowed in ("ab", ("a", "b"), {"a": 1, "b": 2}):
        assert _message(lambda a=allowed: r.choice({"c": value}, "t", "c", a)) == (
            f"f.toml: field t.c: expected one of ['a', 'b'], got {value!r}")


def test_a_list_is_checked_before_it_is_iterated() -> None:
    r = _reader()
    assert r.listed([1], "case", "a list") == [1]
    for value in (5, "ab", {"a": 1}):
        assert _message(lambda v=value: r.listed(v, "case", "a list of [[case]] tables")) == (
            f"f.toml: field case: expected a list of [[case]] tables, got {value!r}")


def test_integers_beyond_the_floats_are_named_never_overflow() -> None:
    """10**400 (only the API gives one) crashed math.isfinite; 10**5000 the message's repr."""
    assert is_finite(2**1023) and not is_finite(10**400) and not is_finite(-(10**400))
    r = _reader({"x": 10**400})
    assert _message(lambda: r.number(r.raw, "t", "x")) == (
        f"f.toml: field t.x: expected a finite number, got {10**400!r}")
    assert _message(lambda: r.number(r.raw, "t", "x", integer=True)).startswith(
        "f.toml: field t.x: expected an integer <= 9223372036854775807")
    assert _message(lambda: r.fail("t.x", "a number", 10**5000)) == (
        "f.toml: field t.x: expected a number, got an integer of more than "
        f"{sys.get_int_max_str_digits()} digits")
