"""Bounds on a structured text (TOML, JSON) checked before it is parsed.

Python's readers recurse once per level of nesting and build a table per part of a dotted
key, so a 3.7 kB file of depth 1000 ends in a RecursionError and a 200 kB key of 100 000
parts takes gigabytes. No file of the package comes near these bounds: the deepest
(a sweep spec) nests 4 levels, the longest key has 3 parts.
"""

from __future__ import annotations

import json
import re
from itertools import accumulate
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
# A string from its opening quote to its closing one: a basic one (") with its backslash
# escapes, a literal one (') without. A one-line string ends at its line's end at the
# latest, a multi-line one (TOML's triple quotes) at the end of the text: the parser then
# names the error.
_BASIC = r'"(?:[^"\\\n]|\\[\s\S]?)*(?:"|(?=\n)|\Z)'
_LITERAL = r"'[^'\n]*(?:'|(?=\n)|\Z)"
_MULTI_BASIC = r'"""(?:[^"\\]|\\[\s\S]?|"(?!""))*(?:"""|\Z)'
_MULTI_LITERAL = r"'''[\s\S]*?(?:'''|\Z)"
_TOML_SKIP = re.compile("|".join((_MULTI_BASIC, _MULTI_LITERAL, _BASIC, _LITERAL, "#[^\n]*")))
_JSON_SKIP = re.compile(_BASIC + "|" + _LITERAL)
_STEP = {"[": 1, "{": 1, "]": -1, "}": -1}
_NOT_BRACKET = re.compile(r"[^\[\]{}]+")


def check_shape(text: str, toml: bool = True) -> None:
    """Raise ValueError naming the bound ``text`` exceeds (nesting depth, dotted-key length,
    number of keys), counted outside its strings (and TOML comments). One regular expression
    blanks the strings and drops the comments, and the brackets are counted on what is
    left: a kept design's 30 kB of JSON took 4 ms character by character in Python."""
    plain = (_TOML_SKIP if toml else _JSON_SKIP).sub(_blank, text)
    steps = map(_STEP.__getitem__, _NOT_BRACKET.sub("", plain))
    if max(accumulate(steps), default=0) > MAX_DEPTH:
        raise ValueError(f"nested more than {MAX_DEPTH} levels deep")
    if plain.count("=" if toml else ":") > MAX_KEYS:
        raise ValueError(f"more than {MAX_KEYS} keys")
    if toml and _DOTTED.search(plain):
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



def _blank(match: re.Match[str]) -> str:
    """A string counts as one blank (the key check sees a gap), a comment as nothing."""
    return "" if match.group().startswith("#") else " "
