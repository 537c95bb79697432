"""Sweeps against broken surroundings: a Dask scheduler that does not answer, a value parquet
cannot hold, two sweeps into one folder."""

from __future__ import annotations

import math
import socket
import threading
import time
from pathlib import Path

import pytest

from cosim.data.output import OutputError, folder_lock
from cosim.errors import CosimUserError
from cosim.sweep import run_sweep
from cosim.sweep.spec import load_spec
from cosim.sweep.table import write_parquet

SPEC = '[sweep]\nscenarios = ["test2"]\nduration = 2.0\n'


def _spec(tmp_path: Path) -> object:
    path = tmp_path / "spec.toml"
    path.write_text(SPEC)
    return load_spec(path)


def test_a_silent_dask_scheduler_fails_within_the_connect_timeout(
        tmp_path: Path, fmus: dict[str, Path]) -> None:
    """A scheduler that did not answer took 20 s to fail; one that accepts and stays silent
    made Dask's Client wait forever."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(4)
    accepted: list[socket.socket] = []
    threading.Thread(target=lambda: accepted.append(server.accept()[0]), daemon=True).start()
    address = f"tcp://127.0.0.1:{server.getsockname()[1]}"
    outcome: list[BaseException | None] = []

    def sweep() -> None:
        try:
            run_sweep(_spec(tmp_path), tmp_path / "out", scheduler=address, fmus=fmus,
                      progress=False, plots=False, connect_timeout=0.5)
            outcome.append(None)
        except BaseException as exc:  # checked below
            outcome.append(exc)

    t0 = time.monotonic()
    worker = threading.Thread(target=sweep, daemon=True)
    worker.start()
    worker.join(20.0)
    server.close()
    assert outcome, "the sweep was still waiting for the scheduler after 20 s"
    assert isinstance(outcome[0], CosimUserError)
    assert "does not answer within 0.5 s" in str(outcome[0])
    assert time.monotonic() - t0 < 5.0


def test_a_value_parquet_cannot_hold_skips_parquet_not_the_sweep(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A sweep with noise_seed = 1e300 crashed the parquet writer, and --resume the same way:
    it could never finish. The spec reader refuses such a seed now; an old sweep.csv that
    holds one still finishes, with the CSV as the record."""
    rows = [{"row": 0, "seed": 10**300, "esr": 0.1}, {"row": 1, "seed": 3, "esr": math.nan}]
    path = tmp_path / "sweep.parquet"
    assert write_parquet(rows, {"row": "int", "seed": "int", "esr": "float"}, path) is None
    assert "sweep.csv holds every row" in capsys.readouterr().err
    assert not path.exists()
    assert write_parquet(rows[1:], {"row": "int", "seed": "int", "esr": "float"}, path) == path


def test_one_sweep_at_a_time_writes_into_a_folder(tmp_path: Path,
                                                  fmus: dict[str, Path]) -> None:
    out = tmp_path / "out"
    with folder_lock(out), pytest.raises(OutputError, match="running a sweep there"):
        run_sweep(_spec(tmp_path), out, workers=1, fmus=fmus, progress=False, plots=False)
