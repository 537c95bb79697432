"""The one cache of verified designs (cosim.design.cache): its memo is bounded, and a caller's
Refusals make a refused design be solved and refused once."""

from __future__ import annotations

from typing import Any

import pytest

import cosim.design.cache as cache
from cosim.design.cache import Refusals, cached_record
from cosim.errors import DesignError


class _Record:
    def __init__(self, n: int) -> None:
        self.n = n

    def to_dict(self) -> dict[str, Any]:
        return {"n": self.n}


def _parse(record: dict[str, Any], source: str) -> _Record:
    return _Record(record["n"])


def test_a_refusal_is_remembered_by_its_caller_only() -> None:
    solves = []

    def refuse() -> _Record:
        solves.append(1)
        raise DesignError("infeasible: no gain meets the bound")

    mine = Refusals()
    for _ in range(3):
        with pytest.raises(DesignError, match=r"^infeasible: no gain meets the bound$"):
            cached_record("test-refused\0a", refuse, _parse, refusals=mine)
    assert len(solves) == 1 and len(mine) == 1
    with pytest.raises(DesignError):  # another caller (or none) solves it again
        cached_record("test-refused\0a", refuse, _parse)
    assert len(solves) == 2


def test_refusals_keep_the_last_ones_asked_for() -> None:
    refusals = Refusals(limit=2)
    for key in ("a", "b", "c"):
        refusals.remember(key, DesignError(key))
    assert len(refusals) == 2
    refusals.check("a")  # forgotten: no error
    with pytest.raises(DesignError, match=r"^c$"):
        refusals.check("c")


def test_the_memo_keeps_the_designs_asked_for_last(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cache, "MAX_MEMO", 2)
    monkeypatch.setattr(cache, "_MEMO", type(cache._MEMO)())
    first = cached_record("test-memo\0a", lambda: _Record(1), _parse)
    assert cached_record("test-memo\0a", lambda: _Record(9), _parse) is first
    for n, key in enumerate(("b", "c"), start=2):
        cached_record(f"test-memo\0{key}", lambda n=n: _Record(n), _parse)
    assert len(cache._MEMO) == 2
    again = cached_record("test-memo\0a", lambda: _Record(9), _parse)
    assert again is not first and again.n == 1  # forgotten here, read back from the folder
