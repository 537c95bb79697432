"""``cosim fullcar``: the four-corner scenarios' per-corner table, or the rig-like cars'."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

from cosim.cli.options import add_fmu_dir, add_no_figures, fmus_of
from cosim.errors import UsageError

HELP = ("four QoV observers and the full-vehicle observer on the car beside the quarter "
        "cars: the per-corner table")
DESCRIPTION = """\
Run each four-corner scenario (default: every shipped car_* scenario but the rig-like ones):
the FullVehiclePlant with a road and a PWM per corner, four HinfObserver instances, each the
QoV design of its corner, and the FullVehicleObserver, one design for the coupled car; then
each corner's matching quarter car (QoVPlant with the corner's road, duty and noise, the
same QoV observer). Print ESR (eq 20) and NRMSE (eq 21) per corner and scenario, and the
body's RMS heave, pitch and roll; write fullcar.md, fullcar.csv and a force figure per
scenario. --rig: the rig-like cars' robustness table instead.
"""


def arguments(p: argparse.ArgumentParser) -> None:
    """The scenarios, the output folder, the scheme, the figures, --rig and the FMUs."""
    p.add_argument("scenarios", metavar="SCENARIO", nargs="*",
                   help="four-corner scenarios (shipped names or files; default: all car_*)")
    p.add_argument("--out", metavar="DIR", default="results/fullcar",
                   help="output folder (default: results/fullcar)")
    p.add_argument("--algorithm", choices=("gauss-seidel", "jacobi"), default="gauss-seidel",
                   help="co-simulation scheme (default gauss-seidel)")
    add_no_figures(p)
    p.add_argument("--rig", action="store_true",
                   help="the rig-like cars instead (default: every shipped car_rig_*): every "
                   "estimator (per-corner, full-vehicle, full-vehicle with deflection "
                   "sensors, a Kalman filter on the car's model) on the same samples; write "
                   "fullcar_rig.md and fullcar_rig.csv")
    add_fmu_dir(p)


def run(args: argparse.Namespace) -> int:
    """Run the four-corner scenarios (or the rig-like cars) and write the table."""
    from cosim.fullcar.table import force_figure, format_table, run_table, write_table

    def progress(msg: str) -> None:
        print(f"  running {msg}", file=sys.stderr, flush=True)

    if args.rig:
        return _run_rig(args, progress)
    runs = run_table(args.scenarios or None, algorithm=args.algorithm, progress=progress,
                     fmus=fmus_of(args))
    out = Path(args.out)
    written = list(write_table(runs, out))
    print(format_table(runs))
    if args.figures:
        from cosim.experiments.plots import save_figure

        written += [save_figure(force_figure(r.car), out / f"{r.scenario.name}_force.png")
                    for r in runs]
    print()
    for path in written:
        print(f"wrote {path}")
    return 0


def _run_rig(args: argparse.Namespace, progress: Callable[[str], None]) -> int:
    from cosim.fullcar.rig import format_rig, run_rig, write_rig

    if args.algorithm != "gauss-seidel":
        raise UsageError("--rig runs the rig-like cars as a rig samples them (Gauss-Seidel: "
                         "each sample before its step); --algorithm does not apply")
    runs = run_rig(args.scenarios or None, fmus_of(args), progress)
    written = write_rig(runs, Path(args.out))
    print(format_rig(runs))
    print()
    for path in written:
        print(f"wrote {path}")
    return 0
