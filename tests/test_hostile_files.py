"""Bad input from a hostile user, round two: files nested too deep, special files (a FIFO), files
too large, numbers beyond their plausible range, control characters and unwritable outputs;
each refused with a one-line error naming what the user gave (the rules of
tests/test_hostile_input.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from cosim.cli import main
from cosim.errors import EXIT_BAD_INPUT, EXIT_USAGE
from hostile import PARAMS, _file, _scenario

# ------------------------------------------- round two: nested files, special files, caches

DEEP_TOML = "a = " + "[" * 1000 + "]" * 1000 + "\n"  # 2 kB, depth 1000
LONG_KEY = ".".join(["k"] * 100_000) + " = 1\n"  # 200 kB: 6 GiB in tomllib
DEEP_JSON = "[" * 1000 + "]" * 1000


@pytest.mark.parametrize(("argv", "text", "reason"), [
    (["run", "{f}"], DEEP_TOML, "nested more than 64 levels deep"),
    (["run", "{f}"], LONG_KEY, "a dotted key of more than 64 parts"),
    (["design", "--params", "{f}"], DEEP_TOML, "nested more than 64 levels deep"),
    (["sweep", "{f}", "--dry-run"], DEEP_TOML, "nested more than 64 levels deep"),
    (["robustness", "--suite", "{f}"], LONG_KEY, "a dotted key of more than 64 parts"),
    (["build", "--design", "{f}", "--out", "{o}"], DEEP_JSON, "nested more than 64 levels deep"),
])
def test_nested_files_are_refused_before_parsing(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str],
                                                 monkeypatch: pytest.MonkeyPatch,
                                                 argv: list[str], text: str, reason: str
                                                 ) -> None:
    """Every reader gave a RecursionError traceback on a file of depth 1000; a 100 000-part
    dotted key took 6 GiB in 24 s. The text is refused before any parser sees it."""
    import json
    import tomllib

    path = _file(tmp_path, "deep.json" if text is DEEP_JSON else "deep.toml", text)
    parsed: list[str] = []

    def watched(parse: Any, name: str) -> Any:
        def loads(s: Any, *args: Any, **kw: Any) -> Any:
            if isinstance(s, str | bytes) and text in (s if isinstance(s, str) else s.decode(
                    "utf-8", "replace")):
                parsed.append(name)
            return parse(s, *args, **kw)
        return loads

    monkeypatch.setattr(tomllib, "loads", watched(tomllib.loads, "tomllib"))
    monkeypatch.setattr(json, "loads", watched(json.loads, "json"))
    args = [a.format(f=path, o=tmp_path / "out") for a in argv]
    assert main(args) == EXIT_BAD_INPUT, args
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"cosim: error: {path}: ") and reason in err and "\n" not in err, err
    assert parsed == []


@pytest.mark.parametrize("argv", [["run", "{f}"], ["replay", "{f}"], ["design", "--params", "{f}"],
                                  ["identify", "{f}", "--out", "{o}"]])
def test_a_fifo_given_as_input_is_refused_by_type(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str],
                                                  argv: list[str]) -> None:
    """Opening a FIFO blocks until something writes to it: the commands hung for ever."""
    import os

    fifo = tmp_path / "input.csv"
    os.mkfifo(fifo)
    args = [a.format(f=fifo, o=tmp_path / "id.toml") for a in argv]
    assert main(args) == EXIT_BAD_INPUT, args
    err = capsys.readouterr().err.strip()
    assert str(fifo) in err and "a FIFO" in err, err


def test_the_shape_bounds_leave_the_shipped_files_alone() -> None:
    from cosim.data import models_dir
    from cosim.data.shape import check_shape

    files = sorted(models_dir().rglob("*.toml"))
    assert len(files) > 30
    for path in files:
        check_shape(path.read_text(encoding="utf-8"))  # raises on a bound


def test_a_regular_file_too_large_is_refused_by_size(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * (17 * 2**20) + "\n")
    assert main(["run", str(big)]) == EXIT_BAD_INPUT
    assert "larger than 16 MiB" in capsys.readouterr().err


@pytest.mark.parametrize(("option", "value", "expected"), [
    ("--road-weight", "1e300", "a number in [1e-09, 1]"),
    ("--model-error-weight", "1e300", "a number in [0, 1e+06]"),
    ("--bias-weight", "1e-300", "a number in [1e-12, 1]"),
    ("--robust-duty", "2", "a number in [0, 1]"),
])
def test_design_numbers_beyond_their_plausible_range_are_refused(
        capsys: pytest.CaptureFixture[str], option: str, value: str, expected: str) -> None:
    """--road-weight 1e300 gave a numpy LinAlgError traceback; --robust-duty 2 was taken."""
    argv = ["design", "--time", "discrete", "--schedule-points", "1", option, value]
    assert main(argv) == EXIT_USAGE
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"cosim: error: {option}: expected {expected}") and "\n" not in err


def test_a_parameter_file_weight_beyond_its_range_names_the_field(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import re

    text, n = re.subn(r"^road_weight(\s*)= \{ value = [^,]+,", r"road_weight\1= { value = 1e300,",
                      PARAMS, flags=re.M)
    assert n == 1
    path = _file(tmp_path, "p.toml", text)
    assert main(["design", "--params", path]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert path in err and "road_weight" in err and "1e-09, 1]" in err, err


def test_a_control_character_in_a_description_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A NUL in a scenario's description printed four matplotlib glyph warnings."""
    path = _scenario(tmp_path, 'description = "Rough road with fixed 35 % PWM input"',
                     'description = "Rough road\\u0000 with a NUL"')
    assert main(["run", path]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert path in err and "scenario.description" in err and "control characters" in err


def test_output_errors_name_what_the_user_gave(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    """identify --out /proc/id.toml named its probe file (.write-test-XXXX); hil --record
    under a file said "(File exists)"."""
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    assert main(["hil", "--record", str(blocker / "rec.csv"), "--duration", "0.1"]) != 0
    err = capsys.readouterr().err.strip()
    assert f"{blocker} is a file, not a folder" in err and "File exists" not in err, err
    assert main(["identify", "example_recording", "--out", str(blocker / "id.toml")]) != 0
    err = capsys.readouterr().err.strip()
    assert ".write-test" not in err and str(blocker) in err and "cannot write" in err, err
