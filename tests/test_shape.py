"""The shape check before a TOML or JSON text is parsed (cosim.data.shape) counts what the
plain character scan of tests/oracles/shape_scan.py counts: the same outcome on the
package's own files and on random texts made of the characters that matter (quotes,
escapes, brackets, comments, keys, line ends), with the package's bounds and small ones."""

from __future__ import annotations

import random

import pytest

from cosim.data import shape
from cosim.data.shape import check_shape
from oracles import shape_scan
from oracles.shape_scan import scan_shape

ALPHABET = "[]{}\"'\\#=:.\n ab1\t"


def _outcome(check, text: str, toml: bool) -> str | None:
    try:
        check(text, toml)
    except ValueError as exc:
        return str(exc)
    return None


def _texts(seed: int, count: int) -> list[tuple[str, bool]]:
    rng = random.Random(seed)
    return [("".join(rng.choice(ALPHABET) for _ in range(rng.randint(0, 60))),
             rng.random() < 0.5) for _ in range(count)]


def test_the_package_files_pass_as_before() -> None:
    from cosim.data import fmu_src_dir, robustness_dir, scenario_dir, sweep_dir

    texts = [(p.read_text(encoding="utf-8"), True)
             for d in (fmu_src_dir(), scenario_dir(), sweep_dir(), robustness_dir())
             for p in d.rglob("*.toml")]
    assert len(texts) > 20
    for text, toml in texts:
        assert _outcome(check_shape, text, toml) is None is _outcome(scan_shape, text, toml)


def test_random_texts_have_the_scans_outcome() -> None:
    for text, toml in _texts(1, 20_000):
        assert _outcome(check_shape, text, toml) == _outcome(scan_shape, text, toml), (
            text, toml)


@pytest.mark.parametrize(("depth", "keys"), [(3, 5), (1, 2), (0, 0)])
def test_with_small_bounds_the_same_texts_are_refused(
        depth: int, keys: int, monkeypatch: pytest.MonkeyPatch) -> None:
    for module in (shape, shape_scan):
        monkeypatch.setattr(module, "MAX_DEPTH", depth)
        monkeypatch.setattr(module, "MAX_KEYS", keys)
    for text, toml in _texts(2, 5_000):
        refused = _outcome(check_shape, text, toml) is not None
        assert refused == (_outcome(scan_shape, text, toml) is not None), (text, toml)
