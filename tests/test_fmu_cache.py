"""The FMU cache: a per-user folder (never the package or the checkout), one folder per set of
builds, cheap repeats, and a one-line error when it cannot be written."""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from importlib.resources import files
from pathlib import Path

import pytest

from cosim.data.cache import ENV_VAR, cache_dir
from cosim.errors import EXIT_BAD_INPUT
from cosim.fmu import build, build_fmus, keys
from cosim.fmu.cache import fmu_cache_dir


def test_cache_folder_of_each_platform(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "mine"))
    assert cache_dir() == tmp_path / "mine"
    monkeypatch.delenv(ENV_VAR)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "cosim-er-observer"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/is/ignored")
    assert cache_dir() == tmp_path / "home" / ".cache" / "cosim-er-observer"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert cache_dir() == tmp_path / "home" / ".cache" / "cosim-er-observer"
    monkeypatch.setattr(sys, "platform", "darwin")
    assert cache_dir() == tmp_path / "home" / "Library" / "Caches" / "cosim-er-observer"
    monkeypatch.setattr(sys, "platform", "win32")
    monkeypatch.setenv("LOCALAPPDATA", str(tmp_path / "local"))
    assert cache_dir() == tmp_path / "local" / "cosim-er-observer" / "Cache"
    assert fmu_cache_dir() == cache_dir() / "fmus"


def test_the_suite_has_its_own_cache(fmu_cache: Path,
                                     tmp_path_factory: pytest.TempPathFactory) -> None:
    assert cache_dir() == fmu_cache
    assert fmu_cache.is_relative_to(tmp_path_factory.getbasetemp())


def test_default_builds_go_to_the_cache_one_folder_per_set(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "cache"))
    first = build_fmus(models=["pwm", "observer"])
    folder = first["pwm"].parent
    assert folder.parent == tmp_path / "cache" / "fmus" and len(folder.name) == 16
    assert first["observer"].parent == folder
    mtimes = {k: os.stat(v).st_mtime_ns for k, v in first.items()}
    again = build_fmus(models=["pwm", "observer"])  # a repeat costs no build
    assert again == first and {k: os.stat(v).st_mtime_ns for k, v in again.items()} == mtimes
    with monkeypatch.context() as m:  # nor reading the default designs back
        m.setattr(build, "default_starts", _refused)
        assert build_fmus(models=["pwm", "observer"]) == first
    other = build_fmus(observer_starts={"L_11": 0.01}, models=["pwm", "observer"])
    assert other["observer"].parent != folder  # another design: another folder
    assert {k: os.stat(v).st_mtime_ns for k, v in first.items()} == mtimes  # untouched
    package = Path(str(files("cosim")))
    assert not list(package.rglob("*.fmu"))
    assert not list(Path(str(files("cosim.data.models"))).rglob("*.fmu"))


def _refused(*args: object, **kw: object) -> None:
    raise AssertionError("the default designs were read")


def test_the_quick_key_of_default_starts_is_what_the_designs_are_made_of(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Starts left to the default designs are keyed by the design code (and the parameter
    file and parameters, in every key): another design code is another quick key for the
    observers, not for a model without gains, nor for gains given in full."""
    given = {f"L_{i}{j}": 0.5 for i in range(1, 6) for j in range(1, 3)}
    before = build._quick_keys(("pwm", "observer", "carobserver"), None, None, None,
                               ("linux64",))
    full = build._quick_keys(("observer",), given, None, None, ("linux64",))
    partial = build._quick_keys(("observer",), {"L_11": 0.5}, None, None, ("linux64",))
    monkeypatch.setattr(keys, "default_designs_digest", lambda: b"other design code")
    after = build._quick_keys(("pwm", "observer", "carobserver"), None, None, None,
                              ("linux64",))
    assert before and after and after["pwm"] == before["pwm"]
    assert after["observer"] != before["observer"]
    assert after["carobserver"] != before["carobserver"]
    assert build._quick_keys(("observer",), given, None, None, ("linux64",)) == full
    assert build._quick_keys(("observer",), {"L_11": 0.5}, None, None, ("linux64",)) != partial


def _build(cache: Path, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, ENV_VAR: str(cache)}
    return subprocess.run([sys.executable, "-m", "cosim.cli", "build"], capture_output=True,
                          text=True, timeout=300, env=env, cwd=cwd)


def _one_line_naming(res: subprocess.CompletedProcess[str], path: Path) -> None:
    assert res.returncode == EXIT_BAD_INPUT, res.stderr
    assert res.stderr.startswith("cosim: error: ") and res.stderr.count("\n") == 1
    assert "Traceback" not in res.stderr and str(path) in res.stderr
    assert "cannot write FMUs" in res.stderr


def test_a_cache_that_is_a_file_is_one_line(tmp_path: Path) -> None:
    cache = tmp_path / "not-a-folder"
    cache.write_text("")
    _one_line_naming(_build(cache, tmp_path), cache)


@contextmanager
def _read_only(folder: Path) -> Iterator[None]:
    """``folder`` read-only even for root (chattr +i), else by its mode bits."""
    if os.geteuid() == 0:
        chattr = shutil.which("chattr")
        if chattr is None or subprocess.run([chattr, "+i", str(folder)],
                                            capture_output=True).returncode != 0:
            pytest.skip("root, and chattr +i does not work here: no read-only folder")
        try:
            yield
        finally:
            subprocess.run([chattr, "-i", str(folder)], check=True)
    else:
        folder.chmod(0o555)
        try:
            yield
        finally:
            folder.chmod(0o755)


def test_a_read_only_cache_folder_is_one_line(tmp_path: Path) -> None:
    cache = tmp_path / "read-only"
    cache.mkdir()
    with _read_only(cache):
        with pytest.raises(OSError):
            (cache / "probe").write_text("")
        res = _build(cache, tmp_path)
    _one_line_naming(res, cache)


def test_an_altered_or_truncated_cached_fmu_is_built_again(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """A tampered FMU in the cache was used (ESR 85.8, exit 0), and a truncated one failed
    with exit 3 on every run, never rebuilt: each FMU's SHA-256 is kept with its build key
    and checked before the FMU is used again."""
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "cache"))
    first = build_fmus(models=["pwm", "observer"])
    good = {k: v.read_bytes() for k, v in first.items()}
    capsys.readouterr()
    first["observer"].write_bytes(good["observer"][:1000])  # truncated
    data = bytearray(good["pwm"])
    data[len(data) // 2] ^= 0xFF  # one byte altered
    first["pwm"].write_bytes(bytes(data))
    again = build_fmus(models=["pwm", "observer"])
    assert again == first
    assert {k: v.read_bytes() for k, v in again.items()} == good  # the builds, reproduced
    err = capsys.readouterr().err
    assert err.count("is not the FMU built there") == 2, err
    assert build_fmus(models=["pwm", "observer"]) == first  # and then trusted again
    assert capsys.readouterr().err == ""


def test_a_set_with_every_start_given_is_found_without_resolving_it(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """A built set is found again from its inputs as given (the quick key), without reading
    and resolving its declarations, which was most of a warm run's FMU cost; a changed start,
    parameter, source or FMU file is not found that way but built or checked in full."""
    from cosim.design.cache import default_design
    from cosim.fmu import build, declaration
    from cosim.vehicle.params import load_parameters

    starts = default_design().fmu_parameters()  # (kept in the session's cache)
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "cache"))
    first = build_fmus(observer_starts=starts, models=["pwm", "observer"])
    original = build.load_declaration

    def refused(*args: object, **kw: object) -> None:
        raise AssertionError("declarations resolved")

    monkeypatch.setattr(build, "load_declaration", refused)
    assert build_fmus(observer_starts=starts, models=["pwm", "observer"]) == first
    assert build_fmus(first["pwm"].parent, observer_starts=starts,
                      models=["pwm", "observer"]) == first  # the folder given: the same
    resolved: list[str] = []

    def counted(model: Path, *args: object, **kw: object) -> object:
        resolved.append(Path(model).name)
        return original(model, *args, **kw)

    monkeypatch.setattr(build, "load_declaration", counted)
    data = bytearray(first["pwm"].read_bytes())
    data[len(data) // 2] ^= 0xFF
    first["pwm"].write_bytes(bytes(data))
    assert build_fmus(observer_starts=starts, models=["pwm", "observer"]) == first
    assert resolved  # the altered FMU: checked and built again in full
    # another start or parameter set is another quick key (so it is resolved in full)
    keys = build._quick_keys(("pwm", "observer"), starts, None, None, ("linux64",))
    changed = {**starts, "L_11": starts["L_11"] * 1.01}
    stiffer = dataclasses.replace(load_parameters(), k_s=load_parameters().k_s * 1.1)
    assert keys is not None
    assert build._quick_keys(("pwm", "observer"), changed, None, None, ("linux64",)) != keys
    assert build._quick_keys(("pwm", "observer"), starts, stiffer, None,
                             ("linux64",)) != keys
    key = build._quick_keys(("pwm",), None, None, None, ("linux64",))
    source = tmp_path / "src"
    shutil.copytree(declaration.FMU_SRC, source)
    assert build._quick_keys(("pwm",), None, None, None, ("linux64",)) == key
    (source / "pwm" / "model.c").write_text((source / "pwm" / "model.c").read_text() + "\n")
    monkeypatch.setattr(build, "FMU_SRC", source)
    monkeypatch.setattr(declaration, "FMU_SRC", source)
    assert build._quick_keys(("pwm",), None, None, None, ("linux64",)) != key
    (source / "shared" / "model.h").write_text("/* changed */\n")
    assert build._quick_keys(("pwm",), None, None, None, ("linux64",)) != key
