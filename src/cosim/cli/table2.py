"""``cosim table2``: the paper's Table 2, six experiments and three designs."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cosim.cli.options import add_fmu_dir, add_no_figures, add_params, fmus_of

HELP = "reproduce the paper's Table 2: six experiments, three designs"
DESCRIPTION = """\
Run test1 ... test6 with three designs: the default, the continuous LMI (19) with separate
channels, and the literal paper design (lumped w, I_n output, alpha = 10, default pole
disk); print ESR and NRMSE beside the paper's simulation column, and write table2.md,
table2.csv and one force and one acceleration figure per test.
"""


def arguments(p: argparse.ArgumentParser) -> None:
    """The output folder, the parameter file, the FMUs and the figures."""
    p.add_argument("--out", metavar="DIR", default="results/table2",
                   help="output folder (default: results/table2)")
    add_params(p, "Table 1 parameter file (TOML) for all six tests (default: the shipped "
               "inove_1to5.toml)")
    add_fmu_dir(p)
    add_no_figures(p)


def run(args: argparse.Namespace) -> int:
    """Run the eighteen experiments, print the table and write its files."""
    from cosim.experiments.table2 import format_table2, run_table2

    def progress(msg: str) -> None:
        print(f"  running {msg}", file=sys.stderr, flush=True)

    rows, refused = run_table2(Path(args.out), progress=progress, figures=args.figures,
                               fmus=fmus_of(args), params=args.params)
    print(format_table2(rows, refused))
    print(f"\nwrote {Path(args.out) / 'table2.md'}, table2.csv"
          + (" and figures" if args.figures else ""))
    return 0
