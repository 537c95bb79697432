"""The shape check as a plain scan, character by character (what cosim.data.shape did
before its scan was made of regular expressions): the tests compare the two on many texts."""

from __future__ import annotations

import re

from cosim.data.shape import MAX_DEPTH, MAX_KEY_PARTS, MAX_KEYS

_DOTTED = re.compile(r"(?:[A-Za-z0-9_-]+[ \t]*\.[ \t]*){" + str(MAX_KEY_PARTS) + ",}")


def scan_shape(text: str, toml: bool = True) -> None:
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
