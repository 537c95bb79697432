"""The ``cosim closedloop`` command."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cosim.experiments.options import add_fmu_dir, add_no_figures, add_params

#: The scenarios run without arguments: rough roads and bumps, the paper's plant and the
#: rig-like one.
DEFAULT_SCENARIOS = ("loop_rough", "loop_bumps", "loop_rig_rough", "loop_rig_bumps")


def register_cli(sub: argparse._SubParsersAction) -> None:
    """Add the ``closedloop`` subcommand."""
    p = sub.add_parser(
        "closedloop",
        help="semi-active control laws fed the true or the estimated damper force",
        description="Run each semi-active law (skyhook, groundhook, force tracking) of the "
        "SemiActiveController FMU on the plant's true damper force and on the observer's "
        "estimate, beside fixed duties of 0, 0.35 and 1, in one co-simulation each; write "
        "closedloop.md, closedloop.csv (scenario, controller, force_source, rms_acc_s, "
        "rms_tyre_load, rms_z_def, esr, ...) and the PSD figures, and check the loop's "
        "stability with the observer in it. SCENARIO is a quarter-car scenario with a "
        "[controller] section (shipped: " + ", ".join(DEFAULT_SCENARIOS) + ").",
    )
    p.add_argument("scenarios", metavar="SCENARIO", nargs="*",
                   help="scenarios (default: " + " ".join(DEFAULT_SCENARIOS) + ")")
    p.add_argument("--out", metavar="DIR", default="results/closedloop",
                   help="output folder (default: results/closedloop)")
    add_no_figures(p)
    add_params(p)
    add_fmu_dir(p)
    p.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from cosim.closedloop.report import format_report, write_report
    from cosim.closedloop.run import ClosedLoopError, run_scenario
    from cosim.experiments.experiment import scenario_design
    from cosim.experiments.options import fmus_of, scenario_of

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
