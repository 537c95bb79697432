"""The four corners' forces and errors split into the car's modes: heave, pitch, roll, warp.

Four corner forces (fl, fr, rl, rr) are projected on the orthonormal patterns ½(+, +, +, +)
heave, ½(+, +, −, −) pitch, ½(+, −, +, −) roll and ½(+, −, −, +) warp: a component m puts
±m/2 at each corner, and the mean squares of the four components add up to the sum of the
four corners' mean squares.
The warp pattern loads no motion of the body, whatever the centre of gravity (its vertical
forces and its pitch and roll moments sum to zero for equal front and rear tracks): with
accelerometers alone its forces are seen by the wheels only (docs/full-vehicle-observer.md,
"The warp prior"). An estimator's error split this way shows which part of the forces it
misses.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import IO

import numpy as np

from cosim.data.output import atomic_write
from cosim.vehicle.car import CORNERS

#: Each mode's signs at the corners fl, fr, rl, rr.
MODES: dict[str, tuple[int, int, int, int]] = {
    "heave": (1, 1, 1, 1),
    "pitch": (1, 1, -1, -1),
    "roll": (1, -1, 1, -1),
    "warp": (1, -1, -1, 1),
}


def modal_rms(signals: Mapping[str, np.ndarray]) -> dict[str, float]:
    """The RMS of each mode's component of four corner signals ({corner: samples}, every
    corner of :data:`CORNERS`, the same length): sum over corners of sign * signal / 2."""
    missing = [c for c in CORNERS if c not in signals]
    if missing:
        raise ValueError(f"modal_rms: no samples for the corners {', '.join(missing)}")
    stack = np.vstack([np.asarray(signals[c], dtype=float) for c in CORNERS])
    out = {}
    for mode, signs in MODES.items():
        part = np.asarray(signs, dtype=float) @ stack / 2.0
        out[mode] = math.sqrt(float(np.mean(part**2))) if part.size else math.nan
    return out


def modal_split(estimate: Mapping[str, np.ndarray], actual: Mapping[str, np.ndarray]
                ) -> dict[str, tuple[float, float]]:
    """{mode: (RMS of the estimate's error, RMS of the true force)} of an estimator's four
    corner forces, in N."""
    err = modal_rms({c: np.asarray(estimate[c], dtype=float) - np.asarray(actual[c], dtype=float)
                     for c in CORNERS})
    true = modal_rms(actual)
    return {m: (err[m], true[m]) for m in MODES}


#: One row of a modal report: (case, estimator, its split).
ModeRow = tuple[str, str, Mapping[str, tuple[float, float]]]


def format_modes(rows: Sequence[ModeRow]) -> str:
    """The Markdown table: per case and estimator, each mode's RMS error / RMS true force."""
    lines = ["| case | estimator | " + " | ".join(f"{m}: RMS error / force [N]" for m in MODES)
             + " |", "|---|---|" + "---|" * len(MODES)]
    for case, estimator, split in rows:
        lines.append(f"| {case} | {estimator} | "
                     + " | ".join(f"{split[m][0]:.3f} / {split[m][1]:.3f}" for m in MODES)
                     + " |")
    return "\n".join(lines)


MODES_CSV_COLUMNS = ("case", "estimator", "mode", "rms_error_N", "rms_force_N")


def write_modes(rows: Sequence[ModeRow], path: str | Path, what: str) -> Path:
    """Write the modal report as CSV (one row per case, estimator and mode), atomically."""

    def table(fh: IO[str]) -> None:
        w = csv.writer(fh)
        w.writerow(MODES_CSV_COLUMNS)
        for case, estimator, split in rows:
            for m in MODES:
                w.writerow([case, estimator, m, split[m][0], split[m][1]])

    return atomic_write(Path(path), table, what=what)
