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

import argparse
import contextlib
import json
import math
import os
import platform
import sys
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim import __version__
from cosim.data.output import folder_lock, write_text
from cosim.errors import Interrupted, UsageError
from cosim.experiments.options import add_fmu_dir, add_no_figures
from cosim.sweep.executors import CONNECT_TIMEOUT, Outcome, dask_cluster, local_pool, serial
from cosim.sweep.spec import SweepSpec, Task, expand, load_spec
from cosim.sweep.table import Record, ResultTable, columns, summary_markdown

__all__ = ["SweepResult", "load_spec", "register_cli", "run_sweep"]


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


def default_workers() -> int:
    """Cores available to this process."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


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


# --------------------------------------------------------------------------- CLI


def register_cli(sub: argparse._SubParsersAction) -> None:
    """Add the ``sweep`` subcommand."""
    p = sub.add_parser(
        "sweep",
        help="parameter sweeps and Monte Carlo runs: one tidy table, plots, resumable",
        description="Run every row of a sweep spec (base scenarios x grid x seeded random "
        "draws) and write sweep.csv (and sweep.parquet with pyarrow), one row per run "
        "with the varied values, ESR, NRMSE, status, error and wall time; sweep.md; "
        "ESR plots. Rows are written as they finish: after Ctrl-C, --resume runs only "
        "the missing rows. Results are identical bit for bit whatever the executor.",
    )
    p.add_argument("spec", metavar="SPEC",
                   help="a shipped sweep spec by name (robustness_tau, design_alpha, "
                   "design_outputs) or a spec TOML file")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help=f"local worker processes (default: the cores, {default_workers()}; "
                   "1 runs in this process)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", default=None,
                   help="run on this existing Dask distributed cluster instead (FMU files "
                   "are shipped to the workers; they need cosim-er-observer installed)")
    p.add_argument("--connect-timeout", type=float, default=CONNECT_TIMEOUT, metavar="S",
                   help=f"give up on a --scheduler that does not answer within S seconds "
                   f"(default {CONNECT_TIMEOUT:g})")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="output folder (default: results/sweeps/SPEC)")
    add_fmu_dir(p)
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted sweep: skip rows already in DIR/sweep.csv")
    p.add_argument("--overwrite", action="store_true",
                   help="discard an existing DIR/sweep.csv and start again")
    add_no_figures(p, "--no-plots")
    p.add_argument("--dry-run", action="store_true",
                   help="validate the spec and print the number of runs, run nothing")
    p.set_defaults(handler=_run_cli)


def _run_cli(args: argparse.Namespace) -> int:
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers: expected an integer >= 1, got {args.workers}")
    if args.workers is not None and args.scheduler:
        raise UsageError("--workers and --scheduler exclude each other (the cluster's "
                             "workers run the tasks)")
    if args.resume and args.overwrite:
        raise UsageError("--resume and --overwrite exclude each other")
    if not (math.isfinite(args.connect_timeout) and args.connect_timeout > 0):
        raise UsageError(f"--connect-timeout: expected a number > 0, got "
                             f"{args.connect_timeout!r}")
    spec = load_spec(args.spec)
    out = Path(args.out) if args.out else Path("results") / "sweeps" / spec.name
    if args.dry_run:
        varied = ", ".join(a.name for a in spec.axes) or "nothing"
        print(f"{spec.path}: {spec.n_rows} runs ({len(spec.scenarios)} scenarios x "
              f"{spec.n_rows // len(spec.scenarios)} points); varies {varied}")
        return 0
    fmus = None
    if args.fmu_dir:
        from cosim.experiments.options import fmus_of

        fmus = fmus_of(args)
    try:
        res = run_sweep(spec, out, workers=args.workers, scheduler=args.scheduler,
                        resume=args.resume, overwrite=args.overwrite, fmus=fmus,
                        plots=args.figures, connect_timeout=args.connect_timeout)
    except KeyboardInterrupt:
        raise Interrupted(f"finished rows are in {out / 'sweep.csv'} (continue with "
                          "--resume)") from None
    print((out / "sweep.md").read_text(encoding="utf-8"))
    print(f"{res.computed} runs now ({res.executor}), {res.skipped} resumed, {res.failed} "
          f"failed, {res.elapsed:.1f} s")
    for path in res.files:
        print(f"  wrote {path}")
    return 0
