"""``cosim closedloop``: semi-active control laws fed the true or the estimated force."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cosim.cli.options import add_fmu_dir, add_no_figures, add_params, fmus_of, scenario_of
from cosim.closedloop import DEFAULT_SCENARIOS

HELP = "semi-active control laws fed the true or the estimated damper force"
DESCRIPTION = (
    "Run each semi-active law (skyhook, groundhook, force tracking) of the "
    "SemiActiveController FMU on the plant's true damper force and on the observer's "
    "estimate, beside fixed duties of 0, 0.35 and 1, in one co-simulation each; write "
    "closedloop.md, closedloop.csv (scenario, controller, force_source, rms_acc_s, "
    "rms_tyre_load, rms_z_def, esr, ...) and the PSD figures, and check the loop's "
    "stability with the observer in it. SCENARIO is a quarter-car scenario with a "
    "[controller] section (shipped: " + ", ".join(DEFAULT_SCENARIOS) + ").")


def arguments(p: argparse.ArgumentParser) -> None:
    """The scenarios, the output folder, the figures, the parameter file and the FMUs."""
    p.add_argument("scenarios", metavar="SCENARIO", nargs="*",
                   help="scenarios (default: " + " ".join(DEFAULT_SCENARIOS) + ")")
    p.add_argument("--out", metavar="DIR", default="results/closedloop",
                   help="output folder (default: results/closedloop)")
    add_no_figures(p)
    add_params(p)
    add_fmu_dir(p)


def run(args: argparse.Namespace) -> int:
    """Run every law and fixed duty on each scenario, print and write the report."""
    from cosim.closedloop.report import format_report, write_report
    from cosim.closedloop.run import ClosedLoopError, run_scenario
    from cosim.experiments.experiment import scenario_design

    names = args.scenarios or list(DEFAULT_SCENARIOS)
    scenarios = []
    for name in names:
        if Path(name).name.startswith("car_") or name.startswith("car_"):
            raise ClosedLoopError(f"{name}: a four-corner scenario has no quarter-car observer "
                                  "to feed back; cosim closedloop runs quarter-car scenarios "
                                  "with a [controller] (" + ", ".join(DEFAULT_SCENARIOS) + ")")
        scenarios.append(scenario_of(name, args.params))
    fmus = fmus_of(args)
    runs = []
    for sc in scenarios:
        def progress(msg: str) -> None:
            print(f"  running {msg}", file=sys.stderr, flush=True)

        runs += run_scenario(sc, scenario_design(sc), fmus, progress)
    written = write_report(runs, Path(args.out), figures=args.figures)
    print(format_report([r.row for r in runs]))
    for path in written:
        print(f"  wrote {path}")
    return 0
