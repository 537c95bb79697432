"""Bounds on a structured text (TOML, JSON) checked before it is parsed.

Python's readers recurse once per level of nesting and build a table per part of a dotted
key, so a 3.7 kB file of depth 1000 ends in a RecursionError and a 200 kB key of 100 000
parts takes gigabytes. No file of the package comes near these bounds: the deepest
(a sweep spec) nests 4 levels, the longest key has 3 parts.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from cosim.data.output import read_text

#: Most levels of [ and { (arrays, inline tables, JSON objects) one within another.
MAX_DEPTH = 64
#: Most parts of one dotted TOML key (``a.b.c`` has 3).
MAX_KEY_PARTS = 64
#: Most keys (TOML ``key =``, JSON ``"key":``) in one file.
MAX_KEYS = 200_000

_DOTTED = re.compile(r"(?:[A-Za-z0-9_-]+[ \t]*\.[ \t]*){" + str(MAX_KEY_PARTS) + ",}")


def check_shape(text: str, toml: bool = True) -> None:
    """Raise ValueError naming the bound ``text`` exceeds (nesting depth, dotted-key length,
    number of keys), scanning it once outside its strings (and TOML comments)."""
    depth = deepest = keys = 0
    plain: list[str] = []  # the text with strings and comments blanked, for the key check
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c in "\"'":
            end = _string_end(text, i, toml)
            plain.append(" ")
            i = end
            continue
        if toml and c == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        if c in "[{":
            depth += 1
            deepest = max(deepest, depth)
            if deepest > MAX_DEPTH:
                raise ValueError(f"nested more than {MAX_DEPTH} levels deep")
        elif c in "]}":
            depth -= 1
        elif c == ("=" if toml else ":"):
            keys += 1
            if keys > MAX_KEYS:
                raise ValueError(f"more than {MAX_KEYS} keys")
        plain.append(c)
        i += 1
    if toml and _DOTTED.search("".join(plain)):
        raise ValueError(f"a dotted key of more than {MAX_KEY_PARTS} parts")


def read_json(path: str | Path, what: str, error: type[Exception]) -> Any:
    """The JSON document at ``path`` (size and shape bounded); ``error`` names the file and
    ``what`` it is when it cannot be read or parsed."""
    try:
        return json.loads(checked_json(read_text(path)))
    except (OSError, UnicodeDecodeError, ValueError) as exc:  # JSONDecodeError too
        raise error(f"{path}: cannot read {what} ({exc})") from None


def checked_json(text: str) -> str:
    """``text`` after :func:`check_shape` as JSON (for ``json.loads(checked_json(...))``)."""
    check_shape(text, toml=False)
    return text


def _string_end(text: str, start: int, toml: bool) -> int:
    """The index just past the string that opens at ``start`` (its end of text if open)."""
    quote = text[start]
    triple = toml and text.startswith(quote * 3, start)
    close = quote * 3 if triple else quote
    i = start + len(close)
    while i < len(text):
        if text.startswith(close, i):
            return i + len(close)
        if text[i] == "\\" and quote == '"':
            i += 2
            continue
        if text[i] == "\n" and not triple:
            return i  # an unterminated one-line string: the parser will say so
        i += 1
    return len(text)
