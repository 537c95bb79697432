"""Interrupts: one Ctrl-C or SIGTERM stops a command and its workers cleanly, a second one
never hangs it, and every interrupt exits with 130 (the CLI's EXIT_INTERRUPTED)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cosim.cli import EXIT_INTERRUPTED
from cosim.data import scenario_dir
from sweep_specs import forty_rows, start_sweep

SRC = Path(__file__).resolve().parents[1] / "src"
SPEC = forty_rows(6.0)


def _children(pid: int) -> list[int]:
    """Live (not zombie) processes whose parent is ``pid``."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            fields = stat.rsplit(")", 1)[1].split()
            if int(fields[1]) == pid and fields[0] != "Z":
                found.append(int(entry.name))
    return found


def _alive(pids: list[int]) -> list[int]:
    live = []
    for p in pids:
        try:
            state = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            live.append(p)
    return live


def _sweep(tmp_path: Path, fmus: dict[str, Path]) -> tuple[subprocess.Popen[str], list[int]]:
    """A 2-worker sweep, started and running its first rows; returns it and its workers."""
    import shutil

    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    fmu_dir = shutil.copytree(fmus["qov"].parent, tmp_path / "fmus")
    proc = start_sweep(spec, tmp_path / "out", fmu_dir, "--no-plots")
    workers = _children(proc.pid)
    assert proc.poll() is None and len(workers) == 2, workers
    return proc, workers


def _gone(workers: list[int], within: float = 10.0) -> list[int]:
    deadline = time.monotonic() + within
    while _alive(workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    return _alive(workers)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_two_signals_50_ms_apart_stop_a_sweep_without_hanging(
        tmp_path: Path, fmus: dict[str, Path], sig: signal.Signals) -> None:
    """Two SIGINTs 50 ms apart hung `cosim sweep` forever (waitpid on its workers)."""
    proc, workers = _sweep(tmp_path, fmus)
    proc.send_signal(sig)
    time.sleep(0.05)
    proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail("the sweep hung after two signals")
    assert proc.returncode == EXIT_INTERRUPTED, err
    assert "Traceback" not in err and "--resume" in err
    assert _gone(workers) == []


def test_a_killed_sweep_leaves_no_worker_behind(tmp_path: Path, fmus: dict[str, Path]) -> None:
    """SIGKILL of the parent left the workers alive with PPID 1, holding stdout/stderr open."""
    proc, workers = _sweep(tmp_path, fmus)
    proc.kill()
    proc.wait(timeout=30)
    assert _gone(workers) == []
    proc.communicate(timeout=30)  # nobody holds the pipes any more


def test_ctrl_c_mid_simulation_exits_130_and_keeps_the_partial_run(tmp_path: Path,
                                                                   fmus: dict[str, Path]
                                                                   ) -> None:
    """Ctrl-C mid-simulation exited 2, as if the input had been bad."""
    from cosim.cli import main

    sc = tmp_path / "slow.toml"
    sc.write_text((scenario_dir() / "test2.toml").read_text().replace("duration = 20.0",
                                                                      "duration = 2.0"))
    # the designs kept and the FMUs built as `cosim run` builds them (the bank of four
    # designs), as a second command finds them: it then starts in about 1 s, not after the
    # solves and the build (alone, this test ran 0.4 of its 5 s)
    assert main(["run", str(sc), "--no-figures", "--out", str(tmp_path / "warm")]) == 0
    # paced at a fifth of real time: 10 s of run after a start-up of about 1 s
    proc = subprocess.Popen([sys.executable, "-m", "cosim.cli", "run", str(sc), "--realtime",
                             "0.2", "--out", str(tmp_path / "out")],
                            env={**os.environ, "PYTHONPATH": str(SRC)},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(5.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == EXIT_INTERRUPTED, err
    lines = [line for line in err.splitlines() if line.startswith("cosim:")]
    assert lines[-1].startswith("cosim: interrupted: ") and "partial results" in lines[-1], err
    partial = tmp_path / "out" / "slow_partial.csv"
    assert partial.exists() and partial.read_text().count("\n") > 100
    assert "Traceback" not in err


class _Interrupted:
    """A figure job whose wait is interrupted (Ctrl-C inside Future.result)."""

    def result(self) -> Path:
        raise KeyboardInterrupt


def test_an_interrupt_while_the_figures_are_awaited_stops_the_workers_cleanly() -> None:
    """Ctrl-C inside FigureWriter.close() used to shut the pool down (its _processes became
    None) and then crash stop_workers with an AttributeError traceback."""
    from cosim.data.processes import stop_workers
    from cosim.experiments.plots import FigureWriter

    writer = FigureWriter(workers=1)
    procs = list(writer._pool._processes.values())
    writer._jobs = [_Interrupted()]  # type: ignore[list-item]
    with pytest.raises(KeyboardInterrupt):
        writer.close()
    assert _gone([p.pid for p in procs]) == []  # stopped (within 10 s on a loaded machine)
    writer.abandon()  # again, as __exit__ does after the interrupt: no error
    stop_workers(writer._pool)  # a pool already shut down


CONSOLE = "from cosim.console import main; raise SystemExit(main())"  # the console script


@pytest.mark.parametrize(("sig", "delay"), [(signal.SIGINT, 0.06), (signal.SIGTERM, 0.06),
                                            (signal.SIGINT, 0.15), (signal.SIGTERM, 0.25)])
def test_a_signal_while_the_package_imports_exits_130_without_a_traceback(
        tmp_path: Path, fmus: dict[str, Path], sig: int, delay: float) -> None:
    """A signal before the command line had been read gave a KeyboardInterrupt traceback
    from inside an import (SIGINT) or the default death, 143 (SIGTERM)."""
    proc = subprocess.Popen([sys.executable, "-c", CONSOLE, "run", "test2", "--no-figures",
                             "--out", str(tmp_path / "out"), "--fmu-dir",
                             str(fmus["observer"].parent)],
                            env={**os.environ, "PYTHONPATH": str(SRC)},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # the delays count from the console's first line, not from the process's start: Python's
    # own start (cosim.console's docstring: it cannot be covered) took more than 60 ms on a
    # loaded machine, and the signal then came before any handler of the package existed
    time.sleep(max(0.0, delay - 0.05) if _console_started(proc.pid) else delay)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode in (EXIT_INTERRUPTED, 0), (proc.returncode, err)
    assert "Traceback" not in err, err


def _console_started(pid: int, within: float = 30.0) -> bool:
    """Wait until process ``pid`` catches SIGTERM (cosim.console installs its handler as its
    first act; Python alone leaves SIGTERM at the default). False where /proc cannot say."""
    status = Path(f"/proc/{pid}/status")
    bit = 1 << (signal.SIGTERM - 1)
    deadline = time.monotonic() + within
    while time.monotonic() < deadline:
        try:
            caught = next(line for line in status.read_text().splitlines()
                          if line.startswith("SigCgt:"))
        except (OSError, StopIteration):
            return False
        if int(caught.split()[1], 16) & bit:
            return True
        time.sleep(0.001)
    return False


def test_signals_after_the_command_are_ignored_while_python_exits() -> None:
    """The console script ignores SIGINT and SIGTERM once its command is done (a late one
    gave 143, or a traceback from an atexit hook): the command's status stands."""
    code = ("import os, signal, sys\n"
            "from cosim.console import main\n"
            "sys.argv = ['cosim', '--version']\n"
            "try:\n    main()\nexcept SystemExit:\n    pass\n"
            "print(signal.getsignal(signal.SIGINT) is signal.SIG_IGN,\n"
            "      signal.getsignal(signal.SIGTERM) is signal.SIG_IGN)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, env={**os.environ, "PYTHONPATH": str(SRC)}).stdout
    assert out.split()[-2:] == ["True", "True"], out


def test_an_interrupt_as_the_temporary_file_is_created_leaves_none(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Ctrl-C inside mkstemp, after the file was made and before its name was returned, left
    a .NAME.*.tmp beside the result (sweep.json, 1 of 50 signalled sweeps)."""
    from cosim.data.output import atomic_write

    real_open = os.open

    def open_then_interrupted(path: str, flags: int, mode: int = 0o777) -> int:
        os.close(real_open(path, flags, mode))  # the file exists ...
        raise KeyboardInterrupt  # ... and the signal lands before its fd is returned

    monkeypatch.setattr(os, "open", open_then_interrupted)
    with pytest.raises(KeyboardInterrupt):
        atomic_write(tmp_path / "sweep.json", lambda fh: fh.write("{}"))
    monkeypatch.undo()
    assert list(tmp_path.iterdir()) == []


def test_an_interrupt_while_an_fmu_is_extracted_leaves_no_folder(
        tmp_path: Path, fmus: dict[str, Path]) -> None:
    """A SIGTERM mid-extraction left the FMU's unzip folder in TMPDIR (fullcar, 1 of 50)."""
    code = ("import fmpy, cosim.master.instance as c\n"
            "from pathlib import Path\n"
            "def interrupted(path, unzipdir=None, include=None):\n"
            "    (Path(unzipdir) / 'modelDescription.xml').write_text('partial')\n"
            "    raise KeyboardInterrupt\n"
            "c.extract = interrupted\n"
            f"c._extracted(Path({str(fmus['pwm'])!r}), 'pwm')\n")
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60, env={**os.environ, "PYTHONPATH": str(SRC),
                                           "TMPDIR": str(tmp)})
    assert "KeyboardInterrupt" in proc.stderr
    assert list(tmp.iterdir()) == []


@pytest.mark.skipif(not hasattr(os, "fork"), reason="fork: POSIX only")
def test_a_forked_worker_never_runs_the_commands_code() -> None:
    """A worker forked by a command inherits its signal handler until the worker's own
    initializer runs; a SIGTERM in that window raised KeyboardInterrupt in the worker, which
    then ran the command's code on (a traceback after a failed `cosim run`; under pytest, a
    second test session printing into the first)."""
    from cosim.cli import _interrupts

    with _interrupts():
        pid = os.fork()
        if pid == 0:  # the worker, with the command's handler still in place
            try:
                time.sleep(30)
            except BaseException:
                os._exit(99)  # raised into the code the worker inherited
            os._exit(98)
        time.sleep(0.2)
        os.kill(pid, signal.SIGINT)  # ignored, as init_worker ignores it
        time.sleep(0.2)
        os.kill(pid, signal.SIGTERM)
        _, status = os.waitpid(pid, 0)
    assert os.WIFEXITED(status) and os.WEXITSTATUS(status) == 128 + signal.SIGTERM, status
