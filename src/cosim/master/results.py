"""Simulation results: a numpy structured array (time + ``instance.variable``), CSV I/O."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cosim.data.output import atomic_write
from cosim.errors import CosimUserError


@dataclass
class SimulationResult:
    """Recorded values at every communication point reached.

    ``complete`` is False when the run stopped early (the rows are those computed).
    """

    data: np.ndarray  # structured: "time" then the recorded "instance.variable" columns
    algorithm: str
    wall_time: float  # s
    complete: bool
    steps: int  # macro steps completed

    @property
    def names(self) -> list[str]:
        return list(self.data.dtype.names or ())

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.data[name]
        except (KeyError, ValueError):
            raise KeyError(f"no recorded column {name!r}; have {self.names}") from None

    def to_csv(self, path: str | Path) -> Path:
        """Write the result as CSV (header: column names), full double precision."""
        return write_csv(self.data, path)


def write_csv(data: np.ndarray, path: str | Path) -> Path:
    """Write a structured array as CSV with a header row; values in repr precision.

    Atomically (:mod:`cosim.data.output`): an interrupt mid-write leaves the previous file."""

    def rows(fh: Any) -> None:
        writer = csv.writer(fh)
        writer.writerow(data.dtype.names)
        writer.writerows(data.tolist())

    return atomic_write(path, rows, what="CSV")


def read_csv(path: str | Path) -> np.ndarray:
    """Read a CSV written by :func:`write_csv` back into a structured array."""
    path = Path(path)
    try:
        return np.genfromtxt(path, delimiter=",", names=True, dtype=float,
                             deletechars="", replace_space=" ")
    except (OSError, ValueError) as exc:
        raise CosimUserError(f"{path}: cannot read CSV ({exc})") from None
