"""Simulation results: a numpy structured array (time + ``instance.variable``), CSV I/O."""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import orjson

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
#: Below this magnitude orjson spells a number unlike repr (0.00001, 1e-7 for 1e-05, 1e-07).
_REPR_BELOW = 1e-4


def write_csv(data: np.ndarray, path: str | Path) -> Path:
    """Write a structured array as CSV with a header row; each value as its repr (the
    shortest text that reads back to the same double), CRLF rows: the csv module's output to
    the byte.

    Atomically (:mod:`cosim.data.output`): an interrupt mid-write leaves the previous file."""

    names = data.dtype.names or ()
    table = _float_table(data)

    def rows(fh: Any) -> None:
        header = io.StringIO(newline="")
        csv.writer(header).writerow(names)
        fh.write(header.getvalue().encode())
        if table is None:  # text or integer columns: the csv module's quoting and spelling
            text = io.StringIO(newline="")
            csv.writer(text).writerows(data.tolist())
            fh.write(text.getvalue().encode())
            return
        for start in range(0, len(table), _CHUNK):
            fh.write(_csv_rows(table[start:start + _CHUNK]))

    return atomic_write(path, rows, what="CSV", binary=True)


def _float_table(data: np.ndarray) -> np.ndarray | None:
    """The columns as one C-contiguous float64 table, or None if one is not float64."""
    names = data.dtype.names or ()
    if not names or any(data.dtype[n] != np.float64 for n in names):
        return None
    return np.ascontiguousarray(np.column_stack([data[n] for n in names])
                                if len(data) else np.empty((0, len(names))))


def _csv_rows(block: np.ndarray) -> bytes:
    """CSV rows of a float64 table, each value spelled as repr spells it, in bulk rather than
    one repr per value: orjson formats the numbers (the same shortest round-trip digits as
    repr; tested against it), except those it spells otherwise (below 1e-4, not finite),
    which it writes as ``null`` and repr fills in, row by row (a few rows in a hundred)."""
    if not len(block):
        return b""
    odd = ~np.isfinite(block) | ((np.abs(block) < _REPR_BELOW) & (block != 0.0))
    text = orjson.dumps(np.where(odd, np.nan, block), option=orjson.OPT_SERIALIZE_NUMPY)
    rows = text[2:-2].split(b"],[")
    if odd.any():
        spelled = iter([repr(v).encode() for v in block[odd].tolist()])  # row-major order
        for r in np.flatnonzero(odd.any(axis=1)).tolist():
            pieces = rows[r].split(b"null")
            out = [pieces[0]]
            for piece in pieces[1:]:
                out += (next(spelled), piece)
            rows[r] = b"".join(out)
    rows.append(b"")
    return b"\r\n".join(rows)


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
