"""The observer FMU alone on recorded samples (``cosim replay``).

- The per-sample stepping (:class:`~cosim.experiments.sampled.ObserverStepper`, shared with
  the UDP bridge and the sampled experiments) lives in :mod:`cosim.experiments.sampled`.
- :func:`load_recording` reads a CSV (header row, ``#`` comment lines allowed, a UTF-8
  byte-order mark too) and checks every cell: a number, finite, time increasing, and the
  observer's inputs inside the FMU's declared limits (its plausibility limits: accelerations
  within +-2000 m/s2, the duty u in [0, 1]); an error names the file, the row (the file's
  line number, header included) and the column. ``skip_bad_rows`` skips and counts bad rows
  instead. An FMU failure during the replay names the row too.
- :func:`make_example_recording` regenerates the shipped ``example_recording.csv`` (in a
  checkout, ``models/example_recording.csv``) from our own plant, road and PWM FMUs (sensor
  noise on).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cosim.data import recording_dir
from cosim.data.output import special_file
from cosim.errors import CosimUserError, UsageError
from cosim.experiments.sampled import ObserverStepper, estimate, input_limits

if TYPE_CHECKING:
    from cosim.design import ObserverDesign

#: Logical fields of a recording; F_D (the measured force, a load cell) is optional.
FIELDS = ("time", "acc_s", "acc_us", "u", "F_D")
REQUIRED = FIELDS[:4]
#: The shipped example recording (``cosim replay example_recording``).
EXAMPLE = recording_dir() / "example_recording.csv"
_MAX_REASONS = 5


class ReplayError(CosimUserError, ValueError):
    """A recording or a column mapping is invalid; the message names file, row and column.

    ``data`` holds the estimate when it was computed but could not be scored."""

    def __init__(self, message: str, data: np.ndarray | None = None) -> None:
        super().__init__(message)
        self.data = data


# --------------------------------------------------------------------------- recordings


@dataclass(frozen=True)
class Recording:
    """Checked samples of a CSV; ``force`` is None without a measured-force column."""

    path: Path
    time: np.ndarray
    acc_s: np.ndarray
    acc_us: np.ndarray
    u: np.ndarray
    force: np.ndarray | None
    skipped: int = 0
    reasons: list[str] = field(default_factory=list)  # the first few skip reasons
    lines: np.ndarray | None = None  # the file's line number of each sample
    extra: dict[str, np.ndarray] = field(default_factory=dict)  # fields beyond FIELDS

    def row(self, k: int) -> str:
        """Where sample k is: the file and its row (line number)."""
        line = int(self.lines[k]) if self.lines is not None else k + 2
        return f"{self.path}: row {line}"

    def column(self, name: str) -> np.ndarray | None:
        """A logical field's samples (``F_D`` is :attr:`force`), None when not recorded."""
        if name == "F_D":
            return self.force
        if name in FIELDS:
            return getattr(self, name)
        return self.extra.get(name)


def parse_columns(text: str | None, fields: tuple[str, ...] = FIELDS) -> dict[str, str]:
    """``time=t,acc_s=a1,...`` -> {field: CSV column}; fields not given keep their names.
    ``fields``: the logical fields a command reads (replay's :data:`FIELDS` by default)."""
    mapping = {f: f for f in fields}
    if not text:
        return mapping
    for item in text.split(","):
        key, sep, value = (s.strip() for s in item.partition("="))
        if not sep or not key or not value:
            raise UsageError(f"--columns: {item.strip()!r} is not FIELD=COLUMN "
                             f"(fields: {', '.join(fields)})")
        if key not in fields:
            raise UsageError(f"--columns: unknown field {key!r} (fields: {', '.join(fields)})")
        mapping[key] = value
    return mapping


def recording_path(name_or_path: str | Path) -> Path:
    """A shipped recording by name (``example_recording``) or any path to a CSV file."""
    p = Path(name_or_path)
    if p.suffix or p.exists():
        return p
    return recording_dir() / f"{name_or_path}.csv"


def load_recording(path: str | Path, columns: Mapping[str, str] | None = None, *,
                   skip_bad_rows: bool = False, force_required: bool | None = None,
                   limits: Mapping[str, tuple[float, float]] | None = None,
                   required: tuple[str, ...] = ()) -> Recording:
    """Read and check a recording (a file, or a shipped one by name); see the module
    docstring for the rules. ``limits`` ({field: (min, max)}) default to the observer FMU's
    declared input limits (:func:`input_limits`).

    ``columns`` maps each logical field to its CSV column (:func:`parse_columns`); fields
    beyond :data:`FIELDS` land in :attr:`Recording.extra` when their column exists. The
    fields of :data:`REQUIRED` and ``required`` must exist; so must F_D when
    ``force_required`` (default: when its column was mapped to another name) and any other
    field mapped to another name.
    """
    path = recording_path(path)
    mapping = dict(columns) if columns is not None else parse_columns(None)
    want_force = force_required if force_required is not None else mapping["F_D"] != "F_D"
    must = {*REQUIRED, *required, *(f for f, c in mapping.items() if f != c and f != "F_D")}
    if want_force:
        must.add("F_D")
    bounds = dict(limits) if limits is not None else input_limits()
    try:
        kind = special_file(path)
        if kind:
            raise ReplayError(f"{path}: not a recording ({kind}, not a file)")
        with path.open(newline="", encoding="utf-8-sig") as fh:
            return _Reader(path, mapping, skip_bad_rows, must, bounds).read(fh)
    except FileNotFoundError:
        raise ReplayError(f"{path}: recording not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ReplayError(f"{path}: cannot read recording ({exc})") from None


class _BadRow(Exception):
    pass


class _Reader:
    def __init__(self, path: Path, mapping: dict[str, str], skip: bool, must: set[str],
                 limits: dict[str, tuple[float, float]]) -> None:
        self.path, self.mapping, self.skip, self.must = path, mapping, skip, must
        self.limits = limits
        self.rows: list[list[float]] = []
        self.lines: list[int] = []
        self.skipped = 0
        self.reasons: list[str] = []

    def read(self, fh: Any) -> Recording:
        reader = csv.reader(fh)
        try:
            return self._read(reader)
        except csv.Error as exc:  # a NUL byte, a cell beyond the csv module's field limit
            raise ReplayError(f"{self.path}: row {reader.line_num}: not CSV ({exc})") from None

    def _read(self, reader: Any) -> Recording:
        header = self._header(reader)
        index = self._indices(header, reader.line_num)
        for cells in reader:
            if not cells or cells[0].lstrip().startswith("#") or not "".join(cells).strip():
                continue
            try:
                self.rows.append(self._row(cells, index, reader.line_num))
                self.lines.append(reader.line_num)
            except _BadRow as exc:
                if not self.skip:
                    raise ReplayError(str(exc)) from None
                self.skipped += 1
                if len(self.reasons) < _MAX_REASONS:
                    self.reasons.append(str(exc))
        return self._recording(index)

    def _header(self, reader: Any) -> list[str]:
        for cells in reader:
            if cells and not cells[0].lstrip().startswith("#") and "".join(cells).strip():
                return [c.strip() for c in cells]
        raise ReplayError(f"{self.path}: no header row (the first line names the columns)")

    def _indices(self, header: list[str], line: int) -> dict[str, int]:
        index = {}
        for f in self.mapping:
            name = self.mapping[f]
            if name in header:
                index[f] = header.index(name)
            elif f in self.must:
                raise ReplayError(f"{self.path}: row {line}: missing column {name!r} for {f} "
                                  f"(header has: {', '.join(header)}; map it with --columns "
                                  f"{f}=NAME)")
        return index

    def _row(self, cells: list[str], index: dict[str, int], line: int) -> list[float]:
        values = []
        for f, i in index.items():
            name = self.mapping[f]
            where = f"{self.path}: row {line}, column {name!r}"
            if i >= len(cells) or not cells[i].strip():
                raise _BadRow(f"{where}: empty cell")
            try:
                v = float(cells[i])
            except ValueError:
                raise _BadRow(f"{where}: not a number ({cells[i].strip()!r})") from None
            if not math.isfinite(v):
                raise _BadRow(f"{where}: {cells[i].strip()} is not a finite number")
            lo, hi = self.limits.get(f, (-math.inf, math.inf))
            if not lo <= v <= hi:
                raise _BadRow(f"{where}: {cells[i].strip()} is outside [{lo:g}, {hi:g}], the "
                              f"observer FMU's limits of {f}" + (" (a duty cycle; in %?)"
                                                                  if f == "u" else ""))
            values.append(v)
        if self.rows and values[0] <= self.rows[-1][0]:
            raise _BadRow(f"{self.path}: row {line}, column {self.mapping['time']!r}: time "
                          f"{values[0]!r} does not increase (previous sample at "
                          f"{self.rows[-1][0]!r})")
        return values

    def _recording(self, index: dict[str, int]) -> Recording:
        if len(self.rows) < 2:
            raise ReplayError(f"{self.path}: needs at least 2 valid samples, has {len(self.rows)}"
                              + (f" ({self.skipped} bad rows skipped)" if self.skipped else ""))
        data = np.array(self.rows)
        col = {f: data[:, j] for j, f in enumerate(index)}
        return Recording(self.path, col["time"], col["acc_s"], col["acc_us"], col["u"],
                         col.get("F_D"), self.skipped, self.reasons, np.array(self.lines),
                         {f: v for f, v in col.items() if f not in FIELDS})


# --------------------------------------------------------------------------- replay


@dataclass(frozen=True)
class ReplayResult:
    """Estimate of a replay; ESR/NRMSE over t >= metric_start when a force was measured."""

    recording: Recording
    data: np.ndarray  # time, acc_s, acc_us, u, [F_D], F_D_hat
    metric_start: float
    esr: float | None
    nrmse: float | None


def replay(rec: Recording, design: ObserverDesign, fmu: str | Path, transient: float = 1.0,
           xhat0: tuple[float, ...] | None = None) -> ReplayResult:
    """Run the observer FMU over a recording; score it when a measured force exists."""
    from cosim.experiments.metrics import esr, nrmse, window

    with ObserverStepper(fmu, design, xhat0) as stepper:
        f_hat = estimate(stepper, rec.time, rec.acc_s, rec.acc_us, rec.u, rec.row)
    names = ["time", "acc_s", "acc_us", "u"] + (["F_D"] if rec.force is not None else [])
    data = np.zeros(len(rec.time), dtype=[(n, "f8") for n in [*names, "F_D_hat"]])
    for n in names:
        data[n] = rec.force if n == "F_D" else getattr(rec, n)
    data["F_D_hat"] = f_hat
    start = float(rec.time[0]) + transient
    if rec.force is None:
        return ReplayResult(rec, data, start, None, None)
    mask = window(rec.time, start)
    if np.count_nonzero(mask) < 2:
        raise ReplayError(f"{rec.path}: fewer than 2 samples after the {transient:g} s "
                          "transient (use a shorter --transient)", data)
    try:
        indices = esr(f_hat[mask], rec.force[mask]), nrmse(f_hat[mask], rec.force[mask])
    except CosimUserError as exc:
        raise ReplayError(f"{rec.path}: {exc}", data) from None
    return ReplayResult(rec, data, start, *indices)


def figure_data(data: np.ndarray) -> np.ndarray:
    """The replay's columns under the names the force figure plots."""
    out = np.zeros(len(data), dtype=[("time", "f8"), ("plant.F_D", "f8"),
                                     ("observer.F_D_hat", "f8")])
    out["time"], out["plant.F_D"], out["observer.F_D_hat"] = (
        data["time"], data["F_D"], data["F_D_hat"])
    return out


def observer_fmu(fmu_dir: str | Path | None) -> Path:
    """The observer FMU: from a folder of built FMUs as is, else the (cached) default build."""
    from cosim.experiments.experiment import fmus_in

    return fmus_in(fmu_dir, ("observer",))["observer"]


# --------------------------------------------------------------------------- example data


def make_example_recording(path: str | Path, *, scenario: str = "test5",
                           duration: float = 3.0, keep: float = 0.6, seed: int = 2026,
                           fmus: dict[str, Path] | None = None) -> Path:
    """Write an example recording like the shipped one (:data:`EXAMPLE`): our plant FMU,
    with sensor noise, sampled unevenly. To regenerate the shipped file, run it in a checkout
    with ``path="models/example_recording.csv"``.

    The scenario's road, PWM and QoVPlant FMUs run for ``duration`` s at the scenario's 1 ms
    step (the plant's sensor noise on, eq 7 dC). Each sample after the first is kept with
    probability ``keep`` (seeded), so the time steps are 1, 2, 3 ... ms as from a logger that
    drops samples. Columns: time, acc_s, acc_us (noisy, m/s2), u (duty), F_D (the plant's
    true damper force, standing in for a load cell), 9 significant digits.
    """
    from cosim.experiments.experiment import ensure_fmus
    from cosim.experiments.scenario import load_scenario
    from cosim.hil.rig_emulator import rig_samples

    sc = replace(load_scenario(scenario), duration=duration)
    data = rig_samples(sc, fmus if fmus is not None else ensure_fmus())
    rng = np.random.default_rng(seed)
    mask = rng.random(len(data)) < keep
    mask[0] = True
    rows = data[mask]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as fh:
        fh.write(f"# made by cosim.hil.replay.make_example_recording(scenario={scenario!r}, "
                 f"duration={duration:g}, keep={keep:g}, seed={seed}): QoVPlant + RoadProfile +"
                 f" PwmSignal FMUs of {sc.name} ({sc.description}), sensor noise on, 1 ms"
                 f" step, samples dropped at random (uneven dt); F_D = plant's true force\n")
        w = csv.writer(fh)
        w.writerow(FIELDS)
        w.writerows([[f"{v:.9g}" for v in row] for row in rows.tolist()])
    return path
