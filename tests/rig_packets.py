"""What the bridge tests share: the datagrams a rig sends for given samples (their input), and
a ``cosim hil`` bridge started in its own process (tests/test_hil.py, tests/test_hil_hostile.py)."""

from __future__ import annotations

import re
import select
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pytest

from cosim.hil.protocol import Sample, encode_sample


def packets(samples: np.ndarray, stream: int) -> list[bytes]:
    """One datagram per sample row, the first one marking the start of the stream."""
    return [encode_sample(Sample(k, *map(float, row), start=k == 0, stream=stream))
            for k, row in enumerate(samples.tolist())]


def start_bridge(tmp_path: Path, reply_port: int, fmu_dir: Path, djson: Path,
                 env: Mapping[str, str] | None = None) -> tuple[subprocess.Popen[str], int]:
    """``cosim hil`` on a free port of 127.0.0.1, answering to ``reply_port`` with the design
    ``djson``, recording to tmp_path/rec.csv for at most 90 s: the process and its port (the
    test fails when the bridge has not said where it listens within 60 s)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "cosim.cli", "hil", "--listen", "127.0.0.1:0", "--reply",
         f"127.0.0.1:{reply_port}", "--design", str(djson), "--fmu-dir", str(fmu_dir),
         "--record", str(tmp_path / "rec.csv"), "--duration", "90"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ready, _, _ = select.select([proc.stdout], [], [], 60)
    line = proc.stdout.readline() if ready else ""
    match = re.search(r"listening on 127\.0\.0\.1:(\d+)", line)
    if not match:
        proc.kill()
        pytest.fail(f"bridge did not start: {line!r} {proc.stderr.read()}")
    return proc, int(match.group(1))
