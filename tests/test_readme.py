"""The README's Python example runs as printed."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def _block(after: str) -> str:
    text = README.read_text(encoding="utf-8")
    return re.search(r"```python\n(.*?)```", text[text.index(after):], re.S).group(1)


def test_the_master_example_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    scope: dict[str, object] = {}
    exec(_block("## The co-simulation master"), scope)  # the README's own code
    result = scope["result"]
    assert result.complete and len(result["plant.F_D"]) == 2001
    assert (tmp_path / "run.csv").is_file()


def test_the_python_api_example_runs(capsys: pytest.CaptureFixture[str]) -> None:
    exec(_block("## From Python"), {})  # the README's own code
    out = capsys.readouterr().out
    assert re.fullmatch(r"ESR 0\.00\d\d, NRMSE 0\.\d\d%\n", out), out
