"""Result files under interrupts and races: written to a per-process temporary file and renamed,
sets of files written under a folder lock; concurrent builds into one folder never mix."""

from __future__ import annotations

import itertools
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import cosim.master.results as results
from cosim.data.output import OutputError, folder_lock
from cosim.errors import EXIT_BAD_INPUT
from cosim.master.results import read_csv, write_csv


def _table(n: int, value: float) -> np.ndarray:
    data = np.zeros(n, dtype=[("time", "f8"), ("x", "f8")])
    data["time"] = np.arange(n) * 1e-3
    data["x"] = value
    return data


class _SlowFile:
    """The file a result is written through, stalling half way into its first large write
    until ``go`` is set (a slow disk), or raising KeyboardInterrupt there (a Ctrl-C arriving
    mid-write) when ``interrupt``: whatever formats the rows, half of them are on disk."""

    def __init__(self, fh: object, go: threading.Event, interrupt: bool) -> None:
        self.fh, self.go, self.interrupt, self.stalled = fh, go, interrupt, False

    def write(self, text: str) -> int:
        if self.stalled or len(text) < 1000:
            return self.fh.write(text)  # type: ignore[attr-defined]
        self.stalled = True
        half = len(text) // 2
        self.fh.write(text[:half])  # type: ignore[attr-defined]
        self.fh.flush()  # type: ignore[attr-defined]
        if self.interrupt:
            raise KeyboardInterrupt
        self.go.wait(10)
        return half + self.fh.write(text[half:])  # type: ignore[attr-defined]


def _slow_writes(monkeypatch: pytest.MonkeyPatch, go: threading.Event, *,
                 interrupt: bool = False, thread: str | None = None) -> None:
    """write_csv through a :class:`_SlowFile` (in the thread named ``thread`` only)."""
    real = results.atomic_write

    def atomic_write(path: object, write: Any, **kw: Any) -> Path:
        if thread is not None and threading.current_thread().name != thread:
            return real(path, write, **kw)
        return real(path, lambda fh: write(_SlowFile(fh, go, interrupt)), **kw)

    monkeypatch.setattr(results, "atomic_write", atomic_write)


def test_an_interrupted_write_keeps_the_previous_complete_result(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Ctrl-C while `cosim run` wrote its CSV truncated the previous complete result into
    one that looked like a shorter valid run."""
    path = tmp_path / "run.csv"
    write_csv(_table(1000, 1.0), path)
    before = path.read_bytes()
    _slow_writes(monkeypatch, threading.Event(), interrupt=True)
    with pytest.raises(KeyboardInterrupt):
        write_csv(_table(1000, 2.0), path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["run.csv"]  # no temporary file left


def test_two_writers_of_one_file_never_mix(tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """Two `cosim run` into the same --out mixed both runs (3 of 16 races): here one writer
    stops half way while the other writes the whole file."""
    path = tmp_path / "run.csv"
    go = threading.Event()
    _slow_writes(monkeypatch, go, thread="slow")
    first = threading.Thread(target=write_csv, args=(_table(4000, 1.0), path), name="slow")
    first.start()
    time.sleep(0.2)
    write_csv(_table(3000, 2.0), path)  # the fast one finishes first ...
    go.set()
    first.join()  # ... and the slow one lands last, whole
    data = read_csv(path)
    assert len(data) == 4000 and set(data["x"]) == {1.0}


def test_a_folder_lock_excludes_other_processes(tmp_path: Path) -> None:
    with folder_lock(tmp_path), pytest.raises(OutputError, match="another cosim process"):
        with folder_lock(tmp_path, wait=False):
            pass
    with folder_lock(tmp_path, wait=False):  # released
        pass


def test_cosim_run_writes_its_files_under_the_folder_lock(
        tmp_path: Path, fmus: dict[str, Path], monkeypatch: pytest.MonkeyPatch) -> None:
    """The CSV and the figures of one run are written as a set: never half of each of two.
    (The figures are rendered by worker processes; the run holds the lock until they are.)"""
    import cosim.experiments.plots as plots
    from cosim.cli import main
    from cosim.data import scenario_dir

    held = []
    real = plots.FigureWriter.close

    def close(self: plots.FigureWriter) -> list[Path]:
        try:
            with folder_lock(out, wait=False):
                held.append(False)
        except OutputError:
            held.append(True)
        return real(self)

    monkeypatch.setattr(plots.FigureWriter, "close", close)
    sc = tmp_path / "short.toml"
    sc.write_text((scenario_dir() / "test2.toml").read_text().replace("duration = 20.0",
                                                                      "duration = 1.5"))
    out = tmp_path / "out"
    assert main(["run", str(sc), "--out", str(out)]) == 0
    assert held == [True]
    assert (out / "short_force.png").exists() and (out / "short.csv").exists()


def test_concurrent_builds_into_one_folder_take_turns(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    """Concurrent `cosim build` into one folder: each build (read the cache record, build,
    write FMU and record) runs alone, so the record always describes the FMUs on disk."""
    import cosim.fmu.build as build

    spans: list[tuple[float, float]] = []

    def slow_build(decl: object, guid: str, fmu: Path, platforms: object) -> None:
        t0 = time.monotonic()
        time.sleep(0.3)
        fmu.write_bytes(guid.encode())
        spans.append((t0, time.monotonic()))

    monkeypatch.setattr(build, "_build_one", slow_build)
    errors: list[BaseException] = []

    def one(k: int) -> None:
        try:
            build.build_fmus(tmp_path, models=["pwm"], force=True)
        except BaseException as exc:  # reported below
            errors.append(exc)

    threads = [threading.Thread(target=one, args=(k,)) for k in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == [] and len(spans) == 3
    spans.sort()
    assert all(a[1] <= b[0] for a, b in itertools.pairwise(spans)), spans


def test_build_folder_errors_are_one_line(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    from cosim.cli import main

    afile = tmp_path / "afile"
    afile.write_text("x")
    assert main(["build", "--out", str(afile)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "is a file, not a folder" in err and err.count("\n") == 1


def test_a_run_whose_indices_fail_keeps_its_results(tmp_path: Path, fmus: dict[str, Path],
                                                    capsys: pytest.CaptureFixture[str],
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """Nothing computed is lost: the CSV of the run is written, the error says where."""
    import cosim.experiments.experiment as experiment
    from cosim.cli import main
    from cosim.data import scenario_dir
    from cosim.errors import CosimUserError

    def overflow(_est: np.ndarray, _act: np.ndarray) -> float:
        raise CosimUserError("ESR is not finite (inf)")

    monkeypatch.setattr(experiment, "esr", overflow)
    sc = tmp_path / "short.toml"
    sc.write_text((scenario_dir() / "test2.toml").read_text().replace("duration = 20.0",
                                                                      "duration = 1.5"))
    assert main(["run", str(sc), "--out", str(tmp_path / "out")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "ESR is not finite" in err
    csv = tmp_path / "out" / "short.csv"
    assert csv.exists() and str(csv) in err
    assert csv.read_text().count("\n") == 1502


def test_a_device_as_output_is_written_in_place(capsys: pytest.CaptureFixture[str]) -> None:
    """Renaming a temporary file over /dev/null would replace the device with a file."""
    import stat

    from cosim.cli import main

    assert main(["design", "--json", "/dev/null"]) == 0
    assert stat.S_ISCHR(Path("/dev/null").stat().st_mode)
    capsys.readouterr()


def test_an_fmu_path_that_is_a_folder_is_named(tmp_path: Path) -> None:
    from cosim.fmu import BuildError, build_fmus

    (tmp_path / "PwmSignal.fmu").mkdir()
    with pytest.raises(BuildError, match=r"PwmSignal\.fmu: cannot write \(Is a directory\)"):
        build_fmus(tmp_path, models=["pwm"])


def test_figure_workers_stopped_mid_render_leave_no_partial_file(tmp_path: Path) -> None:
    """After a Ctrl-C, `cosim table2` (and `run`) stop their figure workers at once; a
    worker killed while it rendered left its `.NAME.png.*.tmp` in the output folder."""
    from cosim.experiments.plots import FigureWriter

    t = np.arange(0.0, 20.0, 1e-3)
    names = ("time", "plant.F_D", "observer.F_D_hat", "plant.acc_s", "plant.acc_us",
             "observer.acc_s_hat", "observer.acc_us_hat")
    data = np.zeros(len(t), dtype=[(n, "f8") for n in names])
    data["time"] = t
    for k, n in enumerate(names[1:]):
        data[n] = np.sin((k + 3) * t) + 0.1 * np.random.default_rng(k).standard_normal(len(t))
    writer = FigureWriter(workers=2)
    for k in range(6):
        writer.submit(data, tmp_path, f"run{k}", title="t", metric_start=1.0, esr=0.1,
                      nrmse=0.1)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not list(tmp_path.glob(".*.tmp")):
        time.sleep(0.002)
    assert list(tmp_path.glob(".*.tmp")), "no figure was being written"
    writer.abandon()
    assert list(tmp_path.glob(".*.tmp")) == []
    assert all(p.suffix == ".png" for p in tmp_path.iterdir())
