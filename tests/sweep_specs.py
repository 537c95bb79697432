"""What the sweep and interrupt tests share (tests/test_sweep.py, tests/test_interrupts.py): a
sweep spec long enough to interrupt, and a ``cosim sweep`` started in its own process."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"


def forty_rows(duration: float, *draws: str) -> str:
    """40 quick rows of test2 of ``duration`` s, their noise seeds drawn (seed 3), and the
    further ``draws`` (lines of [random]): a sweep long enough to interrupt."""
    return (f'\n[sweep]\nscenarios = ["test2"]\nduration = {duration}\n\n[random]\nsamples = 40\n'
            'seed = 3\n"plant.noise_seed" = { integers = [0, 1000000] }\n'
            + "".join(f"{line}\n" for line in draws))


def start_sweep(spec: Path, out: Path, fmu_dir: Path, *extra: str) -> subprocess.Popen[str]:
    """``cosim sweep spec`` with 2 workers into ``out`` with the FMUs of ``fmu_dir`` (and the
    ``extra`` options), in its own process: returned once it has written its first rows, or
    has ended, or after 120 s."""
    proc = subprocess.Popen([sys.executable, "-m", "cosim.cli", "sweep", str(spec),
                             "--workers", "2", "--out", str(out), "--fmu-dir", str(fmu_dir),
                             *extra], env={**os.environ, "PYTHONPATH": str(SRC)},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    csv_path = out / "sweep.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if csv_path.exists() and csv_path.read_text().count("\n") >= 3:
            break
        time.sleep(0.01)
    return proc
