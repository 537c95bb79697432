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

    def to_npz(self, path: str | Path) -> Path:
        """Write the result as ``.npz``: one float64 array per column, exact (write_npz)."""
        return write_npz(self.data, path)


#: Rows formatted per write (bounds the text held in memory at once).
_CHUNK = 4096


def write_csv(data: np.ndarray, path: str | Path) -> Path:
    """Write a structured array as CSV with a header row; values in repr precision.

    Atomically (:mod:`cosim.data.output`): an interrupt mid-write leaves the previous file."""

    names = data.dtype.names or ()
    numeric = all(data.dtype[n].kind in "biuf" for n in names)

    def rows(fh: Any) -> None:
        writer = csv.writer(fh)
        writer.writerow(names)
        if not numeric:  # text columns may need the csv module's quoting
            writer.writerows(data.tolist())
            return
        # the csv module's output to the byte (str of a float is its repr, CRLF rows), in
        # 0.17 s instead of 0.25 s for a 20 s run: no field of a number needs quoting
        for start in range(0, len(data), _CHUNK):
            fh.write("".join([",".join(map(str, row)) + "\r\n"
                              for row in data[start:start + _CHUNK].tolist()]))

    return atomic_write(path, rows, what="CSV")


def write_npz(data: np.ndarray, path: str | Path) -> Path:
    """Write a structured array as an uncompressed ``.npz`` (numpy's zip of ``.npy``), one
    float64 array per column named as the CSV header: the exact values, about 50 times
    faster to write and read than CSV (``numpy.load(path)[name]``).

    Atomically, as :func:`write_csv`."""

    def arrays(fh: Any) -> None:
        np.savez(fh, **{n: np.ascontiguousarray(data[n]) for n in data.dtype.names or ()})

    return atomic_write(path, arrays, what="npz", binary=True)


def read_csv(path: str | Path) -> np.ndarray:
    """Read a CSV written by :func:`write_csv` back into a structured array."""
    path = Path(path)
    try:
        return np.genfromtxt(path, delimiter=",", names=True, dtype=float,
                             deletechars="", replace_space=" ")
    except (OSError, ValueError) as exc:
        raise CosimUserError(f"{path}: cannot read CSV ({exc})") from None
