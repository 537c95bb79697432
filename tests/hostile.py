"""What the hostile-input tests share: the shipped files they spoil and the one-line error check
(tests/test_hostile_input.py, tests/test_hostile_files.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from cosim.cli import main
from cosim.data import params_file, scenario_dir
from cosim.errors import EXIT_BAD_INPUT, EXIT_DESIGN, EXIT_FMU, EXIT_USAGE

BASE = (scenario_dir() / "test2.toml").read_text(encoding="utf-8").replace(
    "duration = 20.0", "duration = 2.0")
BUMPS = (scenario_dir() / "test1.toml").read_text(encoding="utf-8")
PARAMS = params_file().read_text(encoding="utf-8")
SPEC = '[sweep]\nscenarios = ["test2"]\nduration = 2.0\n'


def _file(tmp_path: Path, name: str, text: str) -> str:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return str(path)


def _scenario(tmp_path: Path, old: str, new: str, base: str = BASE) -> str:
    assert old in base
    return _file(tmp_path, "bad.toml", base.replace(old, new, 1))


def _one_line(capsys: pytest.CaptureFixture[str], argv: list[str], *needles: str) -> str:
    code = main(argv)
    err = capsys.readouterr().err
    # an error, never a crash or an interrupt (the battery below checks which code)
    assert code in (EXIT_USAGE, EXIT_BAD_INPUT, EXIT_DESIGN, EXIT_FMU), (code, err)
    assert err.startswith("cosim: error: ") and err.count("\n") == 1, err
    for needle in needles:
        assert needle in err, (needle, err)
    return err
