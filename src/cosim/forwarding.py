"""Read-only attributes that stand for an attribute of a part: ``design.alpha`` reads
``design.settings.alpha``, a car scenario's ``duration`` its first corner's."""

from __future__ import annotations

from operator import attrgetter
from typing import Any


def forwarded(path: str, doc: str | None = None) -> Any:
    """A read-only property whose value is ``self.<path>`` (a dotted path), read on each use."""
    return property(attrgetter(path), doc=doc)
