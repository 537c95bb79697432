"""Design the observer, build the FMUs, run a scenario and score it, through the public API.

    python examples/design_build_run.py [SCENARIO] [--duration S] [--out DIR]

SCENARIO is a shipped name (test1 ... test6, default test2) or a scenario file. The run
prints the design's H-infinity bound and the run's ESR (eq 20) and NRMSE (eq 21), and writes
the force figure (truth, estimate and the error) to DIR (default: the current folder).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cosim
from cosim.experiments.plots import force_figure, save_figure


def main() -> None:
    cli = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    cli.add_argument("scenario", nargs="?", default="test2")
    cli.add_argument("--duration", type=float, default=None,
                     help="run only the first S seconds (default: the scenario's duration)")
    cli.add_argument("--out", default=".", help="folder for the force figure")
    args = cli.parse_args()

    # the scenario, optionally shortened (any field can be overridden by its dotted name)
    overrides = {"scenario.duration": args.duration} if args.duration else None
    scenario = cosim.load_scenario(args.scenario, overrides)
    # its design: the LMI design of the scenario's settings at its sample time, verified
    # (raises cosim.DesignError with the reason when the LMI is infeasible)
    design = cosim.design_for(scenario.params, scenario.design, scenario.sample_time)
    print(f"design: {design.label()}, gamma = {design.gamma:.4g}")
    # the five FMUs with this design's gains as start values (cached per user)
    fmus = cosim.build_fmus(observer_starts=design.fmu_parameters())
    run = cosim.run_experiment(scenario, design=design, fmus=fmus)
    print(f"{scenario.name}: ESR {run.esr:.4f}, NRMSE {100 * run.nrmse:.2f} %")
    # the same indices from the recorded columns, with the public metric functions
    data = run.result.data
    keep = data["time"] >= scenario.metric_start - 1e-9  # the metric window (section 4.4)
    esr = cosim.esr(data["observer.F_D_hat"][keep], data["plant.F_D"][keep])
    print(f"ESR recomputed from the CSV columns: {esr:.4f}")
    fig = force_figure(data, title=f"{scenario.name}: {scenario.description}",
                       metric_start=scenario.metric_start, esr=run.esr, nrmse=run.nrmse)
    print(f"wrote {save_figure(fig, Path(args.out) / f'{scenario.name}_force.png')}")


if __name__ == "__main__":
    main()
