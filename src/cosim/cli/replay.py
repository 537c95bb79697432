"""``cosim replay DATA``: the observer FMU on a recorded CSV of accelerations and PWM."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cosim.cli.options import (
    DEFAULT_DESIGN_PARAMS_HELP,
    RECORD_DESIGN_HELP,
    add_design,
    add_fmu_dir,
    add_no_figures,
    add_params,
    design_of,
)

if TYPE_CHECKING:
    from cosim.hil.replay import ReplayResult

HELP = "run the observer FMU on recorded accelerations and PWM (CSV)"
DESCRIPTION = """\
Step the observer FMU through a recording, sample by sample with each sample's own time
difference (non-uniform sampling is fine), write the estimate as CSV and, when a measured
force column exists, print ESR (eq 20) and NRMSE (eq 21) and write the force figure. Bad
cells, missing columns and non-increasing time are errors naming the row (the file's line
number) and the column.
"""


def arguments(p: argparse.ArgumentParser) -> None:
    """The recording, its columns, the design, bad rows, the transient and the outputs."""
    p.add_argument("data", metavar="DATA",
                   help="recording CSV with a header row, or a shipped one by name "
                   "(example_recording)")
    p.add_argument("--columns", metavar="MAP", default=None,
                   help="FIELD=COLUMN pairs, comma separated, for fields whose column has "
                   "another name: time, acc_s, acc_us, u (required) and F_D (measured force, "
                   "optional), e.g. time=t,acc_s=az_body,F_D=load_cell")
    add_design(p, RECORD_DESIGN_HELP)
    p.add_argument("--skip-bad-rows", action="store_true",
                   help="skip and count rows with bad cells or non-increasing time")
    p.add_argument("--transient", type=float, default=1.0, metavar="S",
                   help="seconds after the first sample left out of ESR/NRMSE (default 1)")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="output folder (default: results/replay/<DATA name>)")
    add_params(p, DEFAULT_DESIGN_PARAMS_HELP)
    add_fmu_dir(p)
    add_no_figures(p)


def run(args: argparse.Namespace) -> int:
    """Step the observer through the recording, write the estimate, score it if it can."""
    from cosim.data.output import output_folder
    from cosim.experiments.plots import force_figure, save_figure
    from cosim.hil.protocol import check_positive
    from cosim.hil.replay import (
        ReplayError,
        figure_data,
        load_recording,
        observer_fmu,
        parse_columns,
        replay,
    )
    from cosim.master.results import write_csv

    check_positive(args.transient, "--transient", zero=True)
    rec = load_recording(args.data, parse_columns(args.columns),
                         skip_bad_rows=args.skip_bad_rows)
    design = design_of(args.design, args.params)
    out = output_folder(Path(args.out) if args.out else Path("results") / "replay" /
                        rec.path.stem)
    try:
        res = replay(rec, design, observer_fmu(args.fmu_dir), transient=args.transient)
    except ReplayError as exc:
        if exc.data is None:
            raise
        path = write_csv(exc.data, out / f"{rec.path.stem}_estimate.csv")
        raise ReplayError(f"{exc}; the estimate is in {path}") from None
    written = [write_csv(res.data, out / f"{rec.path.stem}_estimate.csv")]
    _print_replay(res)
    if res.esr is not None and args.figures:
        fig = force_figure(figure_data(res.data), title=f"replay of {rec.path.name}",
                           metric_start=res.metric_start, esr=res.esr, nrmse=res.nrmse,
                           design=design.label())
        written.append(save_figure(fig, out / f"{rec.path.stem}_force.png"))
    for p in written:
        print(f"  wrote       {p}")
    return 0


def _print_replay(res: ReplayResult) -> None:
    rec = res.recording
    dt = np.diff(rec.time)
    print(f"replay of {rec.path}")
    print(f"  samples     {len(rec.time)} over {rec.time[-1] - rec.time[0]:.3f} s, dt "
          f"{dt.min() * 1e3:.3g} ... {dt.max() * 1e3:.3g} ms")
    if rec.skipped:
        print(f"  skipped     {rec.skipped} bad rows; first: {rec.reasons[0]}")
    if res.esr is None:
        print("  ESR/NRMSE   not computed: the recording has no measured force column (F_D)")
        return
    print(f"  ESR         {res.esr:.4f}      (eq 20, t >= {res.metric_start:g} s)")
    print(f"  NRMSE       {100 * res.nrmse:.2f} %    (eq 21)")
