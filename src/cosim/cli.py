"""The ``cosim`` command line. Each subcommand is a thin layer over the package's API.

User errors print one line ``cosim: error: ...`` on stderr, and no traceback reaches the user.
The exit code says what kind of error it was (:mod:`cosim.errors`): 2 a bad command line, 3 a
bad input, 4 a refused design, 5 an FMU failure, 130 an interrupt.

Interrupts: Ctrl-C (SIGINT) and SIGTERM stop any command the same way, cleanly, and it exits
with 130. A second signal while it is stopping changes nothing (it is reported, never raised
into the cleanup, so it cannot leave it half done or hanging); a third one exits at once.
Once the command has stopped, further signals are ignored until the process has exited.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from cosim import __version__
from cosim.errors import (
    EXIT_BAD_INPUT,
    EXIT_CODES,
    EXIT_DESIGN,
    EXIT_FMU,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    CosimUserError,
    UsageError,
)
from cosim.experiments.options import add_fmu_dir, add_no_figures, add_params
from cosim.vehicle.design_settings import FIELDS, ONLY_FOR

__all__ = ["EXIT_BAD_INPUT", "EXIT_DESIGN", "EXIT_FMU", "EXIT_INTERRUPTED", "EXIT_OK",
           "EXIT_USAGE", "main"]


def main(argv: Sequence[str] | None = None, *, console: bool = False) -> int:
    """Run a command line (default: ``sys.argv``); returns the exit code. ``console``: the
    process is the command's (:mod:`cosim.console`), so signals are ignored once it is done,
    not handed back to whoever handled them before."""
    parser = _parser()
    args = parser.parse_args(argv)
    if not hasattr(args, "handler"):
        parser.print_help()
        return EXIT_USAGE
    handler: Callable[[argparse.Namespace], int] = args.handler
    with _interrupts(ignore_after=console):
        try:
            return handler(args)
        except CosimUserError as exc:
            if getattr(exc, "interrupted", False):  # the master stopped by Ctrl-C
                print(f"cosim: interrupted: {exc}", file=sys.stderr)
                return EXIT_INTERRUPTED
            print(f"cosim: error: {exc}", file=sys.stderr)
            return exc.exit_code
        except KeyboardInterrupt:
            print("cosim: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED


@contextlib.contextmanager
def _interrupts(ignore_after: bool = False) -> Iterator[None]:
    """SIGINT and SIGTERM raise KeyboardInterrupt once; later ones never raise again. After
    a signal, or with ``ignore_after``, they are ignored when the block is left."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    count = [0]

    def on_signal(signum: int, _frame: Any) -> None:
        count[0] += 1
        if count[0] == 1:
            raise KeyboardInterrupt
        if count[0] == 2:  # not raised: the cleanup of the first one goes on
            os.write(2, b"cosim: already stopping (one more signal exits at once)\n")
        else:
            os._exit(EXIT_INTERRUPTED)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in old.items():
            # After a signal the process is on its way out, with 130: a late one must not kill
            # it in the interpreter's exit (which restores the default handlers, not SIG_IGN).
            signal.signal(sig, signal.SIG_IGN if count[0] or ignore_after else handler)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cosim",
        description="H-infinity observer of the force of a semi-active ER damper: LMI design, "
        "FMI 2.0 co-simulation FMUs and the experiments of the source paper.",
        epilog="exit codes: " + "; ".join(f"{code} {what}" for code, what in EXIT_CODES.items()),
    )
    parser.add_argument("--version", action="version", version=f"cosim {__version__}")
    sub = parser.add_subparsers(title="commands", metavar="COMMAND")
    _add_design(sub)
    _add_build(sub)
    _add_run(sub)
    _add_table2(sub)
    for module in FEATURE_MODULES:
        importlib.import_module(module).register_cli(sub)
    return parser


#: Modules that add their own subcommands through ``register_cli(subparsers)``.
FEATURE_MODULES = ("cosim.experiments.export", "cosim.experiments.container",
                   "cosim.hil.bridge", "cosim.hil.rig_emulator",
                   "cosim.hil.replay", "cosim.sweep.run", "cosim.robustness.command",
                   "cosim.identify.command", "cosim.closedloop.command",
                   "cosim.fullcar.command")  # last: it lets run and export-ssp take car_*


def _add_design(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "design",
        help="design and verify the observer gain (continuous LMI 19, or discrete at a sample "
        "time)",
        description="Design the observer gain by LMIs and verify it independently of the "
        "solver; print the gain, the norms, the poles and the verdict. A continuous design "
        "solves LMI (19) with the decay rate alpha and the disk |s| < radius; a discrete "
        "design (--time discrete) is an a posteriori filter at --sample-time minimising the "
        "H2 norm, the H-infinity norm or H2 under an H-infinity bound (--method). Options "
        "not given take the [design] defaults of the parameter file.",
    )
    add_params(p, "Table 1 parameter file (TOML) to design for, whose [design] gives the "
               "defaults (default: the shipped inove_1to5.toml)")
    for name, f in FIELDS.items():
        flag = "--" + name.replace("_", "-")
        unit = f" [{f.unit}]" if f.unit and f.unit != "1" else ""
        if f.rule == "bool":
            p.add_argument(flag, dest=name, action=argparse.BooleanOptionalAction,
                           default=None, help=f.help)
        elif f.rule == "choice":
            p.add_argument(flag, dest=name, choices=f.choices, default=None, help=f.help)
        else:
            p.add_argument(flag, dest=name, type=float, default=None,
                           metavar=name.upper(), help=f.help + unit)
    p.add_argument("--json", metavar="OUT", default=None,
                   help="write the verified design record to this JSON file")
    p.add_argument("--car", action="store_true",
                   help="design the full-vehicle observer of the parameter file's [car] "
                   "instead (FullVehicleObserver: four body and four wheel accelerometers; "
                   "a discrete design)")
    p.add_argument("--imu", action="store_true",
                   help="--car: the pitch and roll rates are measured too")
    p.add_argument("--deflection", action="store_true",
                   help="--car: the four deflections are measured too (then no warp prior)")
    p.set_defaults(handler=_run_design)


def _run_design(args: argparse.Namespace) -> int:
    from cosim.design import design
    from cosim.design.report import format_design
    from cosim.experiments.experiment import DEFAULT_SAMPLE_TIME
    from cosim.vehicle.design_settings import settings_from
    from cosim.vehicle.params import load_parameter_file

    pfile = load_parameter_file(args.params)
    given = {k: getattr(args, k) for k in FIELDS if getattr(args, k) is not None}

    def fail(name: str, expected: str, got: object) -> None:
        raise UsageError(f"--{name.replace('_', '-')}: expected {expected}, got {got!r}")

    settings = settings_from(given, base=pfile.design, fail=fail)
    for kind, names in ONLY_FOR.items():  # an option the design would ignore is a mistake
        ignored = [n for n in names if n in given and settings.time != kind]
        if ignored:
            flag = "--" + ignored[0].replace("_", "-")
            raise UsageError(f"{flag} applies to {kind} designs only, and this one is "
                                 f"{settings.time} (add --time {kind})")
    if "robust_duty" in given and settings.schedule_points >= 2:
        raise UsageError("--robust-duty applies to designs with one gain, and this one is "
                         f"scheduled on {settings.schedule_points} duties, each made for "
                         "every slope at its duty (add --schedule-points 1)")
    if args.car:
        return _run_car_design(args, pfile.path, settings.for_step(DEFAULT_SAMPLE_TIME))
    if args.imu or args.deflection:
        raise UsageError("--imu and --deflection apply to the full-vehicle observer: add --car")
    result = design(pfile.params, settings.for_step(DEFAULT_SAMPLE_TIME))
    print(format_design(result, source=str(pfile.path)))
    if args.json:
        result.to_json(args.json)  # an unwritable path: OutputError, naming it
        print(f"design record written to {args.json}")
    return 0


def _run_car_design(args: argparse.Namespace, params_file: Any, settings: Any) -> int:
    from cosim.design.car import design_car_observer
    from cosim.vehicle.car_observer_model import CarSensors
    from cosim.vehicle.carfile import load_car

    car = load_car(params_file)
    sensors = CarSensors(imu=args.imu, deflection=args.deflection)
    d = design_car_observer(car, settings, sensors)
    cm = d.model()
    s = d.settings
    print(f"full-vehicle observer of {params_file} ([car]): discrete {s.method} at "
          f"{1e3 * s.sample_time:g} ms, {cm.n} states, measurements "
          f"{', '.join(cm.measurements)}")
    print(f"  solved      {d.solver} ({d.solver_status}) in {d.solve_time:.2f} s; the gain "
          f"holds over the dampers' slopes up to duty {d.u_max:g}")
    print(f"  verified    every error eigenvalue |z| <= {d.radius:.6f} over the slope box; "
          f"H2 of the four force errors {d.h2_force:.4g} N, H-inf {d.hinf_force:.4g}"
          + ("" if s.method == "h2" else f" (gamma {d.gamma:.4g})"))
    if args.json:
        d.to_json(args.json)
        print(f"design record written to {args.json} (cosim build --car-design {args.json})")
    return 0


def _add_build(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "build",
        help="build the eight FMI 2.0 co-simulation FMUs",
        description="Compile and package HinfObserver, QoVPlant, RoadProfile, PwmSignal, "
        "SensorChain, FullVehiclePlant, SemiActiveController and FullVehicleObserver "
        "(.fmu with linux64 binary, sources/, documentation and a reference result). The "
        "observer's gain start values come from --design, else from the default design "
        "(the one `cosim design` prints) at each of 1, 2, 5 and 10 ms: the FMU takes the "
        "design of the step it is stepped at. The full-vehicle observer's come from "
        "--car-design, else from the default car design at 1 ms. Cached: only stale FMUs "
        "are rebuilt.",
    )
    p.add_argument("--design", metavar="JSON", default=None, action="append",
                   help="design record written by `cosim design --json` (re-verified); give "
                   "it up to four times, for designs of other sample times, and the FMU "
                   "takes the one of the step it is stepped at")
    p.add_argument("--car-design", metavar="JSON", default=None,
                   help="full-vehicle observer design record (cosim.design.car_record, "
                   "re-verified) for FullVehicleObserver's start values")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="output folder (default: the per-user FMU cache, $COSIM_CACHE_DIR or e.g. "
                   "~/.cache/cosim-er-observer)")
    p.add_argument("--force", action="store_true", help="rebuild even if up to date")
    add_params(p, "Table 1 parameter file (TOML) whose values become the plant's and the "
               "observer's start values and whose [design] gives the default design "
               "(default: the shipped inove_1to5.toml)")
    p.add_argument("--platform", metavar="LIST", default="linux64",
                   help="binaries to put in each FMU, comma-separated: linux64 (always, "
                   "the host's gcc), win64 (cross-compiled with mingw-w64); default linux64. "
                   "A platform whose compiler is missing is reported after the others are "
                   "built")
    p.set_defaults(handler=_run_build)


def _run_build(args: argparse.Namespace) -> int:
    from pathlib import Path

    from cosim.data.cache import ENV_VAR
    from cosim.design import ObserverDesign
    from cosim.design.bank import bank_parameters
    from cosim.design.car_record import CarObserverDesign
    from cosim.experiments.designs import default_car_design
    from cosim.experiments.experiment import default_bank
    from cosim.fmu import build_fmus
    from cosim.fmu.build import (
        PlatformUnavailable,
        parse_platforms,
        unavailable,
        unavailable_message,
    )
    from cosim.fmu.cache import fmu_cache_dir, writable_dir
    from cosim.vehicle.params import load_parameter_file

    platforms = parse_platforms(args.platform)
    missing = unavailable(platforms)
    if "linux64" in missing:  # every FMU needs it (the build's reference run): nothing to build
        raise PlatformUnavailable(unavailable_message(missing))
    # where the FMUs go is checked before any design is solved (a cache that cannot be
    # written was reported only after the default designs' 10-15 s of solving)
    if args.out:
        writable_dir(Path(args.out))
    else:
        writable_dir(fmu_cache_dir(), f"set {ENV_VAR} to a writable folder")
    designs = ([ObserverDesign.from_json(j) for j in args.design] if args.design
               else default_bank(args.params))
    starts = bank_parameters(designs)
    params = load_parameter_file(args.params).params if args.params else None
    car = (CarObserverDesign.from_json(args.car_design) if args.car_design
           else default_car_design(args.params))
    fmus = build_fmus(Path(args.out) if args.out else None, params=params,
                      observer_starts=starts, force=args.force,
                      platforms=[p for p in platforms if p not in missing],
                      car_starts=car.fmu_parameters())
    for name, path in fmus.items():
        print(f"{name:<10} {path}")
    if missing:  # the others are built: say what is missing, and fail
        built = ", ".join(p for p in platforms if p not in missing)
        raise PlatformUnavailable(f"{unavailable_message(missing)} (the FMUs above hold "
                                  f"{built} only)")
    return 0


def _add_run(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run one scenario (e.g. test2) and print ESR and NRMSE",
        description="Build whatever is stale, run the scenario's road, PWM, plant and observer "
        "FMUs with the co-simulation master, print ESR (eq 20) and NRMSE (eq 21) over the "
        "metric window, and write a CSV of the run (or an .npz, --format) and PNG figures of "
        "the force and the accelerations. SCENARIO is a shipped name (test1 ... test6) or a "
        "TOML file.",
    )
    p.add_argument("scenario", metavar="SCENARIO", help="test1 ... test6, or a scenario file")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="output folder (default: results/SCENARIO)")
    p.add_argument("--algorithm", choices=("gauss-seidel", "jacobi"), default="gauss-seidel",
                   help="co-simulation scheme (default gauss-seidel; jacobi is libcosim's)")
    p.add_argument("--design", metavar="JSON", default=None,
                   help="use this design record instead of designing from the scenario")
    add_params(p)
    add_fmu_dir(p)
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
    p.set_defaults(handler=_run_run)


def _run_run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from cosim.data.output import output_folder
    from cosim.design import ObserverDesign
    from cosim.experiments.experiment import scenario_design
    from cosim.experiments.options import fmus_of, scenario_of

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


def _add_table2(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "table2",
        help="reproduce the paper's Table 2: six experiments, three designs",
        description="Run test1 ... test6 with three designs: the default, the continuous "
        "LMI (19) with separate channels, and the literal paper design (lumped w, I_n output, "
        "alpha = 10, default pole disk); print ESR and NRMSE "
        "beside the paper's simulation column, and write table2.md, table2.csv and one "
        "force and one acceleration figure per test.",
    )
    p.add_argument("--out", metavar="DIR", default="results/table2",
                   help="output folder (default: results/table2)")
    add_params(p, "Table 1 parameter file (TOML) for all six tests (default: the shipped "
               "inove_1to5.toml)")
    add_fmu_dir(p)
    add_no_figures(p)
    p.set_defaults(handler=_run_table2)


def _run_table2(args: argparse.Namespace) -> int:
    from pathlib import Path

    from cosim.experiments.options import fmus_of
    from cosim.experiments.table2 import format_table2, run_table2

    def progress(msg: str) -> None:
        print(f"  running {msg}", file=sys.stderr, flush=True)

    rows, refused = run_table2(Path(args.out), progress=progress, figures=args.figures,
                               fmus=fmus_of(args), params=args.params)
    print(format_table2(rows, refused))
    print(f"\nwrote {Path(args.out) / 'table2.md'}, table2.csv"
          + (" and figures" if args.figures else ""))
    return 0


if __name__ == "__main__":  # pragma: no cover (python -m cosim.cli: the console script's rules)
    sys.exit(main(console=True))
