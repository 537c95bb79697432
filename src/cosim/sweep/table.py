"""The tidy results table of a sweep: CSV appended row by row, resume, parquet, summary.

One row per run: ``row``, ``scenario``, ``sample`` (with random parameters), every varied
value, ``status`` (``ok`` / ``failed``), ``esr``, ``nrmse``, ``error``, ``wall_time_s``,
``worker`` and ``key`` (the digest of everything that determines the row, used by resume).
Floats are written in repr precision, so the CSV round-trips bit for bit.
"""

from __future__ import annotations

import csv
import math
import statistics
import sys
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

from cosim.data.output import atomic_write
from cosim.errors import CosimUserError
from cosim.sweep.spec import SweepSpec

Record = dict[str, Any]
TAIL = ("status", "esr", "nrmse", "error", "wall_time_s", "worker", "key")
_KINDS = {"row": "int", "scenario": "str", "sample": "int", "status": "str", "esr": "float",
          "nrmse": "float", "error": "str", "wall_time_s": "float", "worker": "str",
          "key": "str"}


class ResultsError(CosimUserError):
    """An existing results table cannot be resumed or written."""


def columns(spec: SweepSpec) -> dict[str, str]:
    """Column name -> kind ("int", "float", "str") of a spec's results table."""
    cols = {"row": "int", "scenario": "str"}
    if spec.random:
        cols["sample"] = "int"
    cols.update({a.name: a.kind for a in spec.axes})
    cols.update({c: _KINDS[c] for c in TAIL})
    return cols


class ResultTable:
    """sweep.csv of a sweep, appended and flushed after every finished row."""

    def __init__(self, path: Path, kinds: Mapping[str, str]) -> None:
        self.path = path
        self.kinds = dict(kinds)
        self._fh: TextIO | None = None
        self._writer: Any = None

    def open(self, *, resume: bool, overwrite: bool, keys: set[str]) -> dict[str, Record]:
        """Start or continue the table; return the finished rows already in it, by key."""
        done: dict[str, Record] = {}
        exists = _has_rows(self.path)
        if exists and not (resume or overwrite):
            raise ResultsError(f"{self.path}: results exist; pass --resume to continue the "
                               "sweep or --overwrite to start again")
        if exists and resume:
            done = self._read_existing(keys)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = self.path.open("a" if done or (exists and resume) else "w", newline="",
                                      encoding="utf-8")
        except OSError as exc:
            raise ResultsError(f"{self.path}: cannot write results ({exc})") from None
        self._writer = csv.writer(self._fh, lineterminator="\n")
        if not (exists and resume):
            self._writer.writerow(list(self.kinds))
            self._fh.flush()
        return done

    def append(self, record: Record) -> None:
        """Write one finished row and flush it to the OS (a crash loses no finished row)."""
        assert self._writer is not None and self._fh is not None
        self._writer.writerow(self._cells(record))
        self._fh.flush()

    def _cells(self, record: Record) -> list[str]:
        return [_fmt(record[c]) for c in self.kinds]

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def finish(self, records: Iterable[Record], parquet: bool = True) -> list[Path]:
        """Rewrite the CSV sorted by row (atomically) and write the parquet file if possible."""
        self.close()
        rows = sorted(records, key=lambda r: r["row"])

        def table(fh: Any) -> None:
            writer = csv.writer(fh, lineterminator="\n")
            writer.writerow(list(self.kinds))
            writer.writerows(self._cells(r) for r in rows)

        atomic_write(self.path, table, what="results")
        written = [self.path]
        if parquet:
            pq = write_parquet(rows, self.kinds, self.path.with_suffix(".parquet"))
            written += [pq] if pq else []
        return written

    def _read_existing(self, keys: set[str]) -> dict[str, Record]:
        self._drop_partial_line()
        try:
            with self.path.open(newline="", encoding="utf-8") as fh:
                reader = csv.reader(fh)
                header = next(reader, [])
                if header != list(self.kinds):
                    raise ResultsError(
                        f"{self.path}: columns {header} differ from this spec's "
                        f"{list(self.kinds)}; use another --out or --overwrite")
                return self._parse_rows(reader, keys)
        except (OSError, UnicodeDecodeError) as exc:
            raise ResultsError(f"{self.path}: cannot read results ({exc})") from None

    def _parse_rows(self, reader: Iterable[list[str]], keys: set[str]) -> dict[str, Record]:
        done: dict[str, Record] = {}
        for line, cells in enumerate(reader, start=2):
            if len(cells) != len(self.kinds):
                raise ResultsError(f"{self.path}: line {line}: {len(cells)} fields, expected "
                                   f"{len(self.kinds)}; use another --out or --overwrite")
            rec = {c: _parse(v, k, self.path, line, c)
                   for (c, k), v in zip(self.kinds.items(), cells, strict=True)}
            if rec["key"] not in keys:
                raise ResultsError(f"{self.path}: line {line}: row {rec['row']} is not a row of "
                                   "this spec (was the spec changed?); use another --out")
            done.setdefault(rec["key"], rec)
        return done

    def _drop_partial_line(self) -> None:
        """A process killed mid-write leaves a last line without newline: drop it."""
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            with self.path.open("r+b") as fh:
                fh.truncate(data.rfind(b"\n") + 1)


def _has_rows(path: Path) -> bool:
    """True when the file holds at least one row besides the header."""
    try:
        with path.open("rb") as fh:
            fh.readline()
            return bool(fh.readline().strip())
    except OSError:
        return False


def write_parquet(rows: Sequence[Record], kinds: Mapping[str, str], path: Path) -> Path | None:
    """The same table as parquet, when pyarrow is installed (NaN indices become nulls).

    Written atomically. A value parquet cannot hold (an integer beyond 64 bits in an old
    sweep.csv) skips the parquet file with a warning: sweep.csv holds every row anyway.
    """
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    types = {"int": pa.int64(), "float": pa.float64(), "str": pa.string(), "bool": pa.bool_()}
    arrays = {}
    try:
        for col, kind in kinds.items():
            vals = [r[col] for r in rows]
            if kind == "float":
                vals = [None if isinstance(v, float) and math.isnan(v) else v for v in vals]
            arrays[col] = pa.array(vals, type=types[kind])
        table = pa.table(arrays)
    except (pa.ArrowException, OverflowError, TypeError, ValueError) as exc:
        print(f"cosim: warning: {path} not written ({type(exc).__name__}: {exc}); "
              f"{path.with_suffix('.csv').name} holds every row", file=sys.stderr)
        return None
    return atomic_write(path, lambda fh: pq.write_table(table, fh), binary=True,
                        what="parquet table")


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    return str(v)


def _parse(text: str, kind: str, path: Path, line: int, col: str) -> Any:
    try:
        if kind == "int":
            return int(text)
        if kind == "float":
            return math.nan if text == "" else float(text)
        if kind == "bool":
            return {"True": True, "False": False}[text]  # as _fmt writes them
    except (ValueError, KeyError):
        wanted = "True or False" if kind == "bool" else "a number"
        raise ResultsError(f"{path}: line {line}: field {col}: expected {wanted}, got "
                           f"{text!r}") from None
    return text


# --------------------------------------------------------------------------- summary


def summary_markdown(spec: SweepSpec, rows: Sequence[Record]) -> str:
    """ESR and NRMSE tables: one line per grid point, one column per scenario."""
    parts = [f"# Sweep {spec.name}", ""]
    if spec.description:
        parts += [spec.description, ""]
    ok = sum(r["status"] == "ok" for r in rows)
    parts += [f"{len(rows)} runs, {ok} ok, {len(rows) - ok} failed.", ""]
    if spec.random:
        names = ", ".join(f"{a.name} ~ {a.dist[0]}({a.dist[1]:g}, {a.dist[2]:g})"
                          for a in spec.random if a.dist)
        parts += [f"Cells: median [min, max] over {spec.samples} draws of {names}.", ""]
    for title, col, scale, fmt in (("ESR (eq 20)", "esr", 1.0, ".4g"),
                                   ("NRMSE (eq 21), %", "nrmse", 100.0, ".3g")):
        parts += [f"## {title}", "", *_pivot(spec, rows, col, scale, fmt), ""]
    failures = [r for r in rows if r["status"] != "ok"]
    if failures:
        parts += ["## Failed runs", ""]
        parts += [f"- row {r['row']} ({_describe(spec, r)}): {r['error']}" for r in failures[:20]]
        if len(failures) > 20:
            parts.append(f"- ... and {len(failures) - 20} more (see sweep.csv)")
    return "\n".join(parts).rstrip() + "\n"


def _pivot(spec: SweepSpec, rows: Sequence[Record], col: str, scale: float, fmt: str
           ) -> list[str]:
    names = [a.name for a in spec.grid]
    scen = [sc.name for sc in spec.scenarios]
    cells: dict[tuple[Any, ...], dict[str, list[Record]]] = {}
    for r in rows:
        point = tuple(r[n] for n in names)
        cells.setdefault(point, {}).setdefault(r["scenario"], []).append(r)
    head = names or ["runs"]
    lines = ["| " + " | ".join(head + scen) + " |", "|" + "---|" * (len(head) + len(scen))]
    for point, by_sc in sorted(cells.items(), key=lambda kv: _sortable(kv[0])):
        label = [_fmt_value(v) for v in point] or ["all"]
        lines.append("| " + " | ".join(label + [_cell(by_sc.get(s, []), col, scale, fmt)
                                                for s in scen]) + " |")
    return lines


def _cell(rows: Sequence[Record], col: str, scale: float, fmt: str) -> str:
    vals = [scale * r[col] for r in rows if r["status"] == "ok"]
    n_failed = len(rows) - len(vals)
    if not vals:
        return "failed" if rows else ""
    text = format(vals[0], fmt) if len(vals) == 1 and len(rows) == 1 else (
        f"{statistics.median(vals):{fmt}} [{min(vals):{fmt}}, {max(vals):{fmt}}]")
    return text + (f" ({n_failed} failed)" if n_failed else "")


def _describe(spec: SweepSpec, r: Record) -> str:
    vals = [f"{a.name}={_fmt_value(r[a.name])}" for a in spec.axes]
    return ", ".join([r["scenario"], *vals])


def _fmt_value(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _sortable(point: tuple[Any, ...]) -> tuple[Any, ...]:
    return tuple((0, v, "") if isinstance(v, int | float) else (1, 0, str(v)) for v in point)
