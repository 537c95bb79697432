"""``cosim sweep SPEC``: parameter sweeps and Monte Carlo runs, one tidy table, resumable."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from cosim.cli.options import add_fmu_dir, add_no_figures, fmus_of
from cosim.data.processes import default_workers
from cosim.errors import Interrupted, UsageError
from cosim.sweep import CONNECT_TIMEOUT

HELP = "parameter sweeps and Monte Carlo runs: one tidy table, plots, resumable"
DESCRIPTION = """\
Run every row of a sweep spec (base scenarios x grid x seeded random draws) and write
sweep.csv (and sweep.parquet with pyarrow), one row per run with the varied values, ESR,
NRMSE, status, error and wall time; sweep.md; ESR plots. Rows are written as they finish:
after Ctrl-C, --resume runs only the missing rows. Results are identical bit for bit
whatever the executor.
"""


def arguments(p: argparse.ArgumentParser) -> None:
    """The spec, the executor (workers or a Dask scheduler), the output and resumption."""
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


def run(args: argparse.Namespace) -> int:
    """Check the options, then run the spec's rows (or count them, --dry-run)."""
    from cosim.sweep.run import run_sweep
    from cosim.sweep.spec import load_spec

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
