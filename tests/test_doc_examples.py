"""The docs' Python examples run as printed."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _block(page: str, after: str) -> str:
    text = (DOCS / page).read_text(encoding="utf-8")
    return re.search(r"```python\n(.*?)```", text[text.index(after):], re.S).group(1)


def test_the_master_example_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    scope: dict[str, object] = {}
    exec(_block("master.md", "# The co-simulation master"), scope)  # the page's own code
    result = scope["result"]
    assert result.complete and len(result["plant.F_D"]) == 2001
    assert (tmp_path / "run.csv").is_file()


def test_the_python_api_example_runs(capsys: pytest.CaptureFixture[str]) -> None:
    exec(_block("usage.md", "## From Python"), {})  # the page's own code
    out = capsys.readouterr().out
    assert re.fullmatch(r"ESR 0\.00\d\d, NRMSE 0\.\d\d%\n", out), out
