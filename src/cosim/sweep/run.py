"""Parameter sweeps and Monte Carlo robustness studies: ``cosim sweep SPEC.toml``.

The spec (:mod:`cosim.sweep.spec`) names base scenarios and the parameters to vary; it is
expanded into rows, each fully determined by its values. The rows run serially, in a local
process pool (default: one worker per core) or on a Dask distributed cluster
(:mod:`cosim.sweep.executors`); each finished row is appended to ``sweep.csv`` at once
(:mod:`cosim.sweep.table`), so an interrupted sweep loses no finished row and ``--resume``
computes only the missing ones. At the end the table is sorted by row and written as parquet
too (with pyarrow), with ``sweep.md``, ``sweep.json`` and the figures
(:mod:`cosim.sweep.plots`).
"""

from __future__ import annotations

import contextlib
import json
import platform
import sys
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim import __version__
from cosim.data.output import folder_lock, write_text
from cosim.data.processes import default_workers
from cosim.sweep import CONNECT_TIMEOUT
from cosim.sweep.executors import Outcome, dask_cluster, local_pool, serial
from cosim.sweep.spec import SweepSpec, Task, expand, load_spec
from cosim.sweep.table import Record, ResultTable, columns, summary_markdown

__all__ = ["SweepResult", "default_workers", "load_spec", "run_sweep"]


@dataclass
class SweepResult:
    """A finished (or resumed) sweep: its rows and what was written."""

    spec: SweepSpec
    out_dir: Path
    rows: list[Record]  # every row of the spec, sorted by row
    computed: int  # rows run by this call
    skipped: int  # rows found already finished (resume)
    executor: str
    elapsed: float  # s, wall time of this call's runs
    files: list[Path] = field(default_factory=list)

    @property
    def failed(self) -> int:
        return sum(r["status"] != "ok" for r in self.rows)


def run_sweep(spec: SweepSpec, out_dir: str | Path, *, workers: int | None = None,
              scheduler: str | None = None, resume: bool = False, overwrite: bool = False,
              fmus: Mapping[str, Path] | None = None, progress: bool | None = None,
              plots: bool = True, connect_timeout: float = CONNECT_TIMEOUT) -> SweepResult:
    """Run every row of ``spec`` not already in ``out_dir/sweep.csv``.

    ``workers`` 1 runs serially in this process, N > 1 in a pool of N processes (default:
    the cores); ``scheduler`` (``tcp://host:port``) runs on that Dask cluster instead,
    reached within ``connect_timeout`` seconds. One sweep at a time writes into a folder.
    """
    out = Path(out_dir)
    with folder_lock(out, wait=False, what="running a sweep"):
        return _run_sweep(spec, out, workers, scheduler, resume, overwrite, fmus, progress,
                          plots, connect_timeout)


def _run_sweep(spec: SweepSpec, out: Path, workers: int | None, scheduler: str | None,
               resume: bool, overwrite: bool, fmus: Mapping[str, Path] | None,
               progress: bool | None, plots: bool, connect_timeout: float) -> SweepResult:
    tasks = expand(spec)
    table = ResultTable(out / "sweep.csv", columns(spec))
    done = table.open(resume=resume, overwrite=overwrite, keys={t.key for t in tasks})
    try:
        todo = [t for t in tasks if t.key not in done]
        n_workers = min(workers if workers is not None else default_workers(), len(todo))
        executor = _executor_name(scheduler, n_workers)
        records = dict(done)
        t0 = time.perf_counter()
        stream = _outcomes(todo, fmus, n_workers, scheduler, connect_timeout)
        with _Progress(len(tasks), len(done), progress) as bar, contextlib.closing(stream):
            for outcome, task in stream:  # closed on any exit: the workers stop at once
                rec = record(spec, task, outcome)
                table.append(rec)
                records[task.key] = rec
                bar.update(outcome)
        elapsed = time.perf_counter() - t0
    finally:
        table.close()
    rows = sorted(records.values(), key=lambda r: r["row"])
    result = SweepResult(spec, out, rows, len(todo), len(done), executor, elapsed)
    result.files = table.finish(rows) + _reports(result, plots)
    return result


def _executor_name(scheduler: str | None, workers: int) -> str:
    if scheduler:
        return f"dask {scheduler}"
    return "serial" if workers <= 1 else f"local pool, {workers} workers"


def _outcomes(todo: list[Task], fmus: Mapping[str, Path] | None, workers: int,
              scheduler: str | None, connect_timeout: float = CONNECT_TIMEOUT
              ) -> Iterator[tuple[Outcome, Task]]:
    if not todo:
        return
    if fmus is None:
        from cosim.experiments.experiment import ensure_fmus

        fmus = ensure_fmus()
    by_row = {t.row: t for t in todo}
    if scheduler:
        stream = dask_cluster(todo, fmus, scheduler, connect_timeout)
    elif workers <= 1:
        stream = serial(todo, fmus)
    else:
        stream = local_pool(todo, fmus, workers)
    for outcome in stream:
        yield outcome, by_row[outcome.row]


def record(spec: SweepSpec, task: Task, outcome: Outcome) -> Record:
    """The table row of a finished task."""
    rec: Record = {"row": task.row, "scenario": task.scenario.name}
    if spec.random:
        rec["sample"] = task.sample
    rec.update({a.name: task.values[a.name] for a in spec.axes})
    rec.update(status=outcome.status, esr=outcome.esr, nrmse=outcome.nrmse,
               error=outcome.error, wall_time_s=outcome.wall_time, worker=outcome.worker,
               key=task.key)
    return rec


def _reports(res: SweepResult, plots: bool) -> list[Path]:
    out = res.out_dir
    files = []
    summary = out / "sweep.md"
    write_text(summary, summary_markdown(res.spec, res.rows), what="sweep summary")
    files.append(summary)
    meta = out / "sweep.json"
    write_text(meta, json.dumps(_metadata(res), indent=2) + "\n", what="sweep record")
    files.append(meta)
    if plots and res.rows:
        from cosim.sweep.plots import sweep_figures

        files += sweep_figures(res.spec, res.rows, out)
    return files


def _metadata(res: SweepResult) -> dict[str, Any]:
    import numpy as np

    spec = res.spec
    return {
        "spec": str(spec.path), "description": spec.description,
        "scenarios": [sc.name for sc in spec.scenarios], "duration": spec.duration,
        "algorithm": spec.algorithm, "set": dict(spec.fixed),
        "grid": {a.name: list(a.values) for a in spec.grid},
        "random": {a.name: list(a.dist or ()) for a in spec.random},
        "samples": spec.samples, "seed": spec.seed, "rows": len(res.rows),
        "failed": res.failed, "computed_now": res.computed, "resumed": res.skipped,
        "executor": res.executor, "elapsed_s": round(res.elapsed, 3),
        "cosim": __version__, "python": platform.python_version(), "numpy": np.__version__,
    }


class _Progress:
    """A tqdm bar on a terminal; otherwise a line about every 5 % or 10 s."""

    def __init__(self, total: int, done: int, enabled: bool | None) -> None:
        self.total, self.done, self.failed = total, done, 0
        self.enabled = enabled is not False
        self.tty = sys.stderr.isatty()
        self._bar: Any = None
        self._t0 = time.perf_counter()
        self._last = 0.0
        self._start_done = done

    def __enter__(self) -> _Progress:
        if self.enabled and self.tty:
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, initial=self.done, unit="run", file=sys.stderr,
                             desc="sweep", dynamic_ncols=True)
        return self

    def update(self, outcome: Outcome) -> None:
        self.done += 1
        self.failed += outcome.status != "ok"
        if self._bar is not None:
            self._bar.set_postfix(failed=self.failed, refresh=False)
            self._bar.update(1)
        elif self.enabled:
            now = time.perf_counter() - self._t0
            step = max(1, self.total // 20)
            if self.done == self.total or self.done % step == 0 or now - self._last > 10:
                self._last = now
                print(f"sweep: {self.done}/{self.total} runs, {self.failed} failed, "
                      f"{now:.1f} s{self._eta(now)}", file=sys.stderr, flush=True)

    def _eta(self, now: float) -> str:
        ran = self.done - self._start_done
        left = self.total - self.done
        return f", ETA {now / ran * left:.0f} s" if ran and left else ""

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.close()
