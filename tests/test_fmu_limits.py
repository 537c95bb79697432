"""The declared limits a scenario is checked against, kept per user (cosim.fmu.limits): the
same as the declaration's, read back without parsing it, and read again when the
declaration, or the kept file, is not the one they were kept from."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import pytest

from cosim.fmu import limits as limits_module
from cosim.fmu.declaration import FMU_SRC, MODELS, load_declaration
from cosim.fmu.limits import declared_limits


def _expected(model: str) -> dict:
    return {v.name: (-math.inf if v.min is None else v.min, math.inf if v.max is None
                     else v.max) for v in load_declaration(model).variables}


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path))
    return tmp_path / "limits"


def _no_parse(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(model: str) -> None:
        raise AssertionError(f"{model}'s declaration parsed again")

    monkeypatch.setattr(limits_module, "_resolved", refuse)


@pytest.mark.parametrize("model", MODELS)
def test_the_kept_limits_are_the_declarations_to_the_type(
        model: str, cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    first = declared_limits(model)
    assert first == _expected(model)
    assert len(list(cache.glob(f"{model}-*.json"))) == 1
    _no_parse(monkeypatch)
    again = declared_limits(model)
    assert again == first
    # an Integer's limits stay ints (a message quotes them as declared)
    assert all(type(a) is type(b) for n in first for a, b in zip(again[n], first[n],
                                                                 strict=True))


def test_a_damaged_kept_file_is_read_again_and_replaced(cache: Path) -> None:
    declared_limits("qov")
    (kept,) = cache.glob("qov-*.json")
    for damage in ("{not json", '{"format": "cosim-limits-1", "limits": {"z_r": [1, true]}}',
                   '{"format": "other", "limits": {}}', "[]"):
        kept.write_text(damage, encoding="utf-8")
        assert declared_limits("qov") == _expected("qov")
        assert kept.read_text(encoding="utf-8") != damage


def test_a_changed_declaration_is_not_served_from_the_old_file(
        tmp_path: Path, cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    declared_limits("controller")
    src = tmp_path / "fmu_src"
    shutil.copytree(FMU_SRC / "controller", src / "controller")
    toml = src / "controller" / "variables.toml"
    text = toml.read_text(encoding="utf-8")
    assert "max = 1.0" in text
    toml.write_text(text.replace("max = 1.0", "max = 0.5", 1), encoding="utf-8")
    monkeypatch.setattr(limits_module, "FMU_SRC", src)
    monkeypatch.setattr(limits_module, "load_declaration",
                        lambda model: load_declaration(src / model))
    changed = declared_limits("controller")
    assert changed != _expected("controller") and 0.5 in {hi for _, hi in changed.values()}
    assert len(list(cache.glob("controller-*.json"))) == 2


def test_a_cache_that_cannot_be_written_costs_only_the_parse(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    blocked = tmp_path / "file"
    blocked.write_text("not a folder", encoding="utf-8")
    monkeypatch.setenv("COSIM_CACHE_DIR", str(blocked))
    assert declared_limits("observer") == _expected("observer")
