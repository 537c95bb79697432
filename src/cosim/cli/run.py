"""``cosim run``: one scenario, its metrics, its table and its figures.

A four-corner scenario (``[scenario] kind = "four-corners"``) runs the FullVehiclePlant with
an observer per corner and the full-vehicle observer instead.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosim.cli.options import (
    CAR_SCENARIOS_NOTE,
    SCENARIO_DESIGN_HELP,
    add_design,
    add_no_figures,
    add_scenario,
    add_system,
    car_instances,
    car_scenario_of,
    fmus_of,
)
from cosim.errors import CosimUserError, UsageError

if TYPE_CHECKING:
    from cosim.design import ObserverDesign

HELP = "run one scenario (e.g. test2) and print ESR and NRMSE"
DESCRIPTION = """\
Build whatever is stale, run the scenario's road, PWM, plant and observer FMUs with the
co-simulation master, print ESR (eq 20) and NRMSE (eq 21) over the metric window, and write
a CSV of the run (or an .npz, --format) and PNG figures of the force and the accelerations.
SCENARIO is a shipped name (test1 ... test6) or a TOML file. --fmi 3 runs the FMI 3.0
variants of the FMUs instead, with the same results.
""" + CAR_SCENARIOS_NOTE


def arguments(p: argparse.ArgumentParser) -> None:
    """The scenario, the output, the scheme, the design, pacing and the table's format."""
    add_scenario(p)
    p.add_argument("--out", metavar="DIR", default=None,
                   help="output folder (default: results/SCENARIO)")
    p.add_argument("--algorithm", choices=("gauss-seidel", "jacobi"), default="gauss-seidel",
                   help="co-simulation scheme (default gauss-seidel; jacobi is libcosim's)")
    add_design(p, SCENARIO_DESIGN_HELP)
    add_system(p)
    p.add_argument("--realtime", type=float, nargs="?", const=1.0, default=None,
                   metavar="FACTOR",
                   help="pace the run to the wall clock: 1.0 (the default of a bare "
                   "--realtime) is real time, 0.5 half speed; prints the lateness statistics "
                   "and writes SCENARIO_lateness.csv")
    p.add_argument("--format", choices=("csv", "npz"), default="csv",
                   help="the run's table: csv (default; repr precision) or npz (numpy's "
                   "binary zip, one float64 array per column named as the CSV header: exact, "
                   "about 50 times faster to write and read for long runs)")
    add_no_figures(p)


def run(args: argparse.Namespace) -> int:
    """Run the scenario (a quarter car's, or a four-corner one's) and write its files."""
    from cosim.fullcar.scenario import is_car_scenario

    if is_car_scenario(args.scenario):
        return _run_car(args)
    return _run_quarter(args)


def _run_quarter(args: argparse.Namespace) -> int:
    from cosim.cli.options import scenario_of
    from cosim.data.output import output_folder
    from cosim.design import ObserverDesign
    from cosim.experiments.experiment import scenario_design

    if args.realtime is not None:
        from cosim.hil.realtime import check_factor

        check_factor(args.realtime)
    # the figure workers start first and warm up while this process reads the scenario, the
    # design and the FMUs and runs (after a paced run only: they would take a core from it)
    figures = [_figure_writer()] if args.figures and args.realtime is None else []
    try:
        sc = scenario_of(args.scenario, args.params)
        out = output_folder(Path(args.out) if args.out else Path("results") / sc.name)
        design = (ObserverDesign.from_json(args.design) if args.design
                  else scenario_design(sc))
        fmus = fmus_of(args)
        return _run_and_write(args, sc, out, design, fmus, figures)
    except BaseException:  # a failure or an interrupt: the figure workers stop at once
        for writer in figures:
            writer.abandon()
        raise


def _run_and_write(args: argparse.Namespace, sc: Any, out: Any, design: Any, fmus: Any,
                   figures: list[Any]) -> int:
    """The run of `cosim run` and its files: what was computed is kept whatever happens.
    ``figures`` holds the figure writer, when one is started (here after a paced run)."""
    from cosim.data.output import folder_lock
    from cosim.experiments.experiment import ScoreError, run_experiment
    from cosim.master import CosimError

    if args.realtime is not None:
        from cosim.hil.realtime import run_paced
    pacer = None
    try:
        if args.realtime is None:
            res = run_experiment(sc, design=design, fmus=fmus, algorithm=args.algorithm)
        else:
            res, pacer = run_paced(sc, design, fmus, args.algorithm, args.realtime,
                                   warn=lambda msg: print(f"cosim: warning: {msg}",
                                                          file=sys.stderr, flush=True))
    except CosimError as exc:  # what was computed is kept, and the error says where
        if exc.result is not None and len(exc.result.data):
            with folder_lock(out):
                path = exc.result.to_csv(out / f"{sc.name}_partial.csv")
            exc.args = (f"{exc}; partial results ({exc.result.steps} steps) written to "
                        f"{path}",)
        raise
    except ScoreError as exc:
        with folder_lock(out):
            path = exc.result.to_csv(out / f"{sc.name}.csv")
        raise CosimUserError(f"{exc}; the run's results are in {path}") from None
    if args.figures and not figures:
        figures.append(_figure_writer())
    with folder_lock(out):  # the CSV and the figures of one run, never of two
        for writer in figures:
            writer.submit(res.result.data, out, sc.name, title=f"{sc.name}: {sc.description}",
                          metric_start=sc.metric_start, esr=res.esr, nrmse=res.nrmse,
                          design=res.design.label())
        csv_path = (res.result.to_npz(out / f"{sc.name}.npz") if args.format == "npz"
                    else res.result.to_csv(out / f"{sc.name}.csv"))
        pngs = figures[0].close() if figures else []
        lateness = None
        if pacer is not None:
            from cosim.master.results import write_csv

            lateness = write_csv(pacer.series(0.0, sc.step), out / f"{sc.name}_lateness.csv")
    print(f"{sc.name}: {sc.description}")
    print(f"  design      {design.label()}")
    print(f"  run         {res.result.steps} steps of {sc.step:g} s, {args.algorithm}, "
          f"{res.result.wall_time:.2f} s wall")
    print(f"  ESR         {res.esr:.4f}      (eq 20, t >= {sc.metric_start:g} s)")
    print(f"  NRMSE       {100 * res.nrmse:.2f} %    (eq 21)")
    written = [csv_path, *pngs]
    if pacer is not None and lateness is not None:
        for line in pacer.stats().summary().splitlines():
            print(f"  {line}")
        written.append(lateness)
    for path in written:
        print(f"  wrote       {path}")
    return 0


def _figure_writer() -> Any:
    from cosim.experiments.plots import FigureWriter

    return FigureWriter()


def _designs(args: argparse.Namespace) -> dict[str, ObserverDesign] | None:
    """--design JSON: the one design every corner's observer takes."""
    from cosim.design import ObserverDesign
    from cosim.fullcar.experiment import OBSERVERS

    if not args.design:
        return None
    return dict.fromkeys(OBSERVERS, ObserverDesign.from_json(args.design))


def _run_car(args: argparse.Namespace) -> int:
    from cosim.fullcar.table import force_figure, run_scenario
    from cosim.master import CosimError

    if args.realtime is not None:
        raise UsageError(f"{args.scenario}: --realtime paces quarter-car scenarios only; "
                         "a four-corner run is offline")
    sc = car_scenario_of(args)
    out = Path(args.out) if args.out else Path("results") / sc.name
    fmus = fmus_of(args)
    designs = _designs(args)
    try:
        done = run_scenario(sc, fmus, args.algorithm, designs)
    except CosimError as exc:
        if exc.result is not None and len(exc.result.data):
            path = exc.result.to_csv(out / f"{sc.name}_partial.csv")
            print(f"partial results ({exc.result.steps} steps) written to {path}",
                  file=sys.stderr)
        raise
    car = done.car
    written = [car.result.to_csv(out / f"{sc.name}.csv")]
    if args.figures:
        from cosim.experiments.plots import save_figure

        written.append(save_figure(force_figure(car), out / f"{sc.name}_force.png"))
    labels = {d.label() for d in car.designs.values()}
    n = car_instances(sc)
    print(f"{sc.name}: {sc.description}")
    print(f"  design      {' / '.join(sorted(labels))} (each corner's quarter car); the "
          f"full-vehicle observer's: {_car_label(car.car_design)}")
    print(f"  run         {car.result.steps} steps of {sc.step:g} s, {args.algorithm}, "
          f"{car.result.wall_time:.2f} s wall, {n} FMU instances")
    print(f"  corner  ESR full-vehicle  ESR per-corner  ESR quarter car   NRMSE full-vehicle  "
          f"NRMSE per-corner  NRMSE quarter car   (eqs 20, 21, t >= {sc.metric_start:g} s)")
    for r in done.rows:
        q = "—" if r.esr_quarter != r.esr_quarter else f"{r.esr_quarter:.4f}"
        qn = "—" if r.nrmse_quarter != r.nrmse_quarter else f"{100 * r.nrmse_quarter:.2f} %"
        print(f"  {r.corner:<6}  {r.esr_full:<14.4f}  {r.esr_car:<14.4f}  {q:<16}  "
              f"{100 * r.nrmse_full:5.2f} %             {100 * r.nrmse_car:5.2f} %           {qn}")
    b = done.body
    print(f"  body        RMS heave {1e3 * b['z_b']:.3f} mm, pitch {1e3 * b['theta']:.3f} mrad, "
          f"roll {1e3 * b['phi']:.3f} mrad")
    for path in written:
        print(f"  wrote       {path}")
    return 0


def _car_label(d: Any) -> str:
    if d is None:
        return "none"
    s = d.settings
    return (f"discrete {s.method} at {1e3 * s.sample_time:g} ms, {d.model().n} states, "
            f"{len(d.sensors.measurements())} measurements")
