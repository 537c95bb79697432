"""The master's model descriptions, read once per user: the same objects as fmpy's parse,
read back without parsing, keyed by the FMU file's content; a kept file that is not one is
parsed again and replaced, and a cache that cannot be written only costs the parse."""

from __future__ import annotations

import shutil
from pathlib import Path

import fmpy
import pytest

from cosim.data.cache import ENV_VAR
from cosim.master import descriptions
from cosim.master.descriptions import model_description


def _summary(md: object) -> list[tuple]:
    return [(v.name, v.valueReference, v.causality, v.variability, v.type, v.start)
            for v in md.modelVariables]  # type: ignore[attr-defined]


def _no_parse(*args: object, **kw: object) -> None:
    raise AssertionError("parsed again")


def test_a_description_is_parsed_once_and_read_back(
        fmus: dict[str, Path], monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "cache"))
    parsed = fmpy.read_model_description(str(fmus["observer"]), validate=False)
    first = model_description(fmus["observer"])
    assert _summary(first) == _summary(parsed)
    assert first.guid == parsed.guid
    assert first.coSimulation.modelIdentifier == "HinfObserver"
    kept = list((tmp_path / "cache" / "model-descriptions").iterdir())
    assert len(kept) == 1 and fmpy.__version__ in kept[0].name
    monkeypatch.setattr(descriptions.fmpy, "read_model_description", _no_parse)
    again = model_description(fmus["observer"])
    assert _summary(again) == _summary(parsed) and again is not first


def test_another_fmu_file_is_another_entry(
        fmus: dict[str, Path], monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """Keyed by content: a rebuilt FMU at the same path is parsed anew."""
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "cache"))
    path = tmp_path / "one.fmu"
    shutil.copy(fmus["pwm"], path)
    assert model_description(path).coSimulation.modelIdentifier == "PwmSignal"
    shutil.copy(fmus["road"], path)
    assert model_description(path).coSimulation.modelIdentifier == "RoadProfile"
    assert len(list((tmp_path / "cache" / "model-descriptions").iterdir())) == 2


@pytest.mark.parametrize("content", [b"", b"not a pickle", b"\x80\x05K\x01."])  # last: an int
def test_a_kept_file_that_is_not_a_description_is_parsed_again(
        fmus: dict[str, Path], monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
        content: bytes) -> None:
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "cache"))
    model_description(fmus["pwm"])
    [kept] = (tmp_path / "cache" / "model-descriptions").iterdir()
    kept.write_bytes(content)
    assert model_description(fmus["pwm"]).coSimulation.modelIdentifier == "PwmSignal"
    assert kept.read_bytes() != content  # replaced


def test_a_cache_that_cannot_be_written_costs_the_parse(
        fmus: dict[str, Path], monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    blocked = tmp_path / "file"
    blocked.write_text("not a folder")
    monkeypatch.setenv(ENV_VAR, str(blocked))
    md = model_description(fmus["pwm"])
    assert md.coSimulation.modelIdentifier == "PwmSignal"
    assert blocked.read_text() == "not a folder"
