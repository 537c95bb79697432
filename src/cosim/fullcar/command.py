"""``cosim fullcar``, and four-corner scenarios in ``cosim run`` and ``cosim export-ssp``.

``cosim fullcar`` runs the shipped four-corner scenarios (or those given) and writes the
per-corner table. ``cosim run`` and ``cosim export-ssp`` take a four-corner scenario as they
take a quarter-car one: :func:`register_cli` wraps their handlers so that a file with
``[scenario] kind = "four-corners"`` comes here and any other goes on to theirs.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosim.errors import CosimUserError, UsageError
from cosim.experiments.options import add_fmu_dir, add_no_figures, fmus_of
from cosim.fullcar.scenario import CarScenario, is_car_scenario, load_car_scenario

if TYPE_CHECKING:
    from cosim.design import ObserverDesign

Handler = Callable[[argparse.Namespace], int]


def register_cli(sub: argparse._SubParsersAction) -> None:
    """Add ``fullcar``; let ``run`` and ``export-ssp`` (when registered) take four-corner
    scenarios."""
    p = sub.add_parser(
        "fullcar",
        help="four QoV observers and the full-vehicle observer on the car beside the quarter "
        "cars: the per-corner table",
        description="Run each four-corner scenario (default: every shipped car_* scenario "
        "but the rig-like ones): the FullVehiclePlant with a road and a PWM per corner, four "
        "HinfObserver instances, each the QoV design of its corner, and the "
        "FullVehicleObserver, one design for the coupled car; then each corner's matching "
        "quarter car (QoVPlant with the corner's road, duty and noise, the same QoV "
        "observer). Print ESR (eq 20) and NRMSE (eq 21) per corner and scenario, and the "
        "body's RMS heave, pitch and roll; write fullcar.md, fullcar.csv and a force figure "
        "per scenario. --rig: the rig-like cars' robustness table instead.",
    )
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
    p.set_defaults(handler=_run_table)
    for name, handler in (("run", _run_car), ("export-ssp", _export_car),
                          ("export-container", _container_car)):
        parser = sub.choices.get(name)
        if parser is not None:
            parser.set_defaults(handler=_dispatch(handler, parser.get_default("handler")))
            parser.description = (parser.description or "") + (
                " A four-corner scenario (car_*, [scenario] kind = \"four-corners\") runs the "
                "FullVehiclePlant with an observer per corner instead (see `cosim fullcar`).")


def _dispatch(car: Handler, other: Handler | None) -> Handler:
    def handler(args: argparse.Namespace) -> int:
        if is_car_scenario(args.scenario):
            return car(args)
        if other is None:  # pragma: no cover - every wrapped parser has a handler
            raise CosimUserError(f"{args.scenario}: not a four-corner scenario")
        return other(args)

    return handler


def _run_table(args: argparse.Namespace) -> int:
    from cosim.fullcar.table import force_figure, format_table, run_table, write_table

    def progress(msg: str) -> None:
        print(f"  running {msg}", file=sys.stderr, flush=True)

    if args.rig:
        return _run_rig(args, progress)
    runs = run_table(args.scenarios or None, algorithm=args.algorithm, progress=progress,
                     fmus=fmus_of(args))
    out = Path(args.out)
    md, csv_path = write_table(runs, out)
    print(format_table(runs))
    written = [md, csv_path]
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


def _designs(args: argparse.Namespace) -> dict[str, ObserverDesign] | None:
    """--design JSON: the one design every corner's observer takes."""
    from cosim.design import ObserverDesign
    from cosim.fullcar.experiment import OBSERVERS

    if not args.design:
        return None
    return dict.fromkeys(OBSERVERS, ObserverDesign.from_json(args.design))


def _no_params(args: argparse.Namespace) -> None:
    """--params replaces a quarter-car scenario's Table 1 file; a four-corner scenario's
    corners come from its own [vehicle] table, so the option would be ignored: refuse it."""
    if getattr(args, "params", None):
        raise UsageError(f"--params applies to quarter-car scenarios; {args.scenario} is a "
                         "four-corner one, whose corners its [vehicle] table sets")


def _run_car(args: argparse.Namespace) -> int:
    from cosim.fullcar.table import force_figure, run_scenario
    from cosim.master import CosimError

    if args.realtime is not None:
        raise UsageError(f"{args.scenario}: --realtime paces quarter-car scenarios only; "
                         "a four-corner run is offline")
    _no_params(args)
    sc = load_car_scenario(args.scenario)
    out = Path(args.out) if args.out else Path("results") / sc.name
    fmus = fmus_of(args)
    designs = _designs(args)
    try:
        run = run_scenario(sc, fmus, args.algorithm, designs)
    except CosimError as exc:
        if exc.result is not None and len(exc.result.data):
            path = exc.result.to_csv(out / f"{sc.name}_partial.csv")
            print(f"partial results ({exc.result.steps} steps) written to {path}",
                  file=sys.stderr)
        raise
    car = run.car
    written = [car.result.to_csv(out / f"{sc.name}.csv")]
    if args.figures:
        from cosim.experiments.plots import save_figure

        written.append(save_figure(force_figure(car), out / f"{sc.name}_force.png"))
    labels = {d.label() for d in car.designs.values()}
    n = _instances(sc)
    print(f"{sc.name}: {sc.description}")
    print(f"  design      {' / '.join(sorted(labels))} (each corner's quarter car); the "
          f"full-vehicle observer's: {_car_label(car.car_design)}")
    print(f"  run         {car.result.steps} steps of {sc.step:g} s, {args.algorithm}, "
          f"{car.result.wall_time:.2f} s wall, {n} FMU instances")
    print(f"  corner  ESR full-vehicle  ESR per-corner  ESR quarter car   NRMSE full-vehicle  "
          f"NRMSE per-corner  NRMSE quarter car   (eqs 20, 21, t >= {sc.metric_start:g} s)")
    for r in run.rows:
        q = "—" if r.esr_quarter != r.esr_quarter else f"{r.esr_quarter:.4f}"
        qn = "—" if r.nrmse_quarter != r.nrmse_quarter else f"{100 * r.nrmse_quarter:.2f} %"
        print(f"  {r.corner:<6}  {r.esr_full:<14.4f}  {r.esr_car:<14.4f}  {q:<16}  "
              f"{100 * r.nrmse_full:5.2f} %             {100 * r.nrmse_car:5.2f} %           {qn}")
    b = run.body
    print(f"  body        RMS heave {1e3 * b['z_b']:.3f} mm, pitch {1e3 * b['theta']:.3f} mrad, "
          f"roll {1e3 * b['phi']:.3f} mrad")
    for path in written:
        print(f"  wrote       {path}")
    return 0


def export_car_ssp(scenario: CarScenario, out: str | Path,
                   fmus: dict[str, Path] | None = None) -> Path:
    """The four-corner scenario as an SSP 1.0 package, wired for Jacobi (SSP runners are
    Jacobi masters: the observers hold their samples, input_hold 0)."""
    from cosim.master.ssp import export_ssp

    return export_ssp(_jacobi_system(scenario, fmus), out, name=scenario.name,
                      description=scenario.description)


def _jacobi_system(scenario: CarScenario, fmus: dict[str, Path] | None) -> Any:
    """The car with its four corners' designs, wired for a Jacobi master (SSP, container)."""
    from cosim.experiments.experiment import ensure_fmus
    from cosim.fullcar.experiment import car_designs, car_system, scenario_car_design

    return car_system(scenario, car_designs(scenario),
                      fmus if fmus is not None else ensure_fmus(), algorithm="jacobi",
                      car_design=scenario_car_design(scenario))


def export_car_container(scenario: CarScenario, out: str | Path,
                         fmus: dict[str, Path] | None = None) -> Path:
    """The four-corner scenario as one container FMU, wired for Jacobi as for SSP."""
    from cosim.experiments.container import check_name, write_container

    check_name(out)
    return write_container(_jacobi_system(scenario, fmus), out)


def _container_car(args: argparse.Namespace) -> int:
    _no_params(args)
    sc = load_car_scenario(args.scenario)
    if args.design:
        raise UsageError(f"--design applies to quarter-car scenarios in export-container; "
                         f"{args.scenario}'s corners each take their own design")
    path = export_car_container(sc, args.out, fmus_of(args))
    print(f"{sc.name}: wrote {path} ({sc.duration:g} s at {sc.step:g} s, one FMU of "
          f"{_instances(sc)} instances: 4 roads, 4 PWM, the car, {_sensors(sc)}4 QoV observers, "
          "the full-vehicle observer)")
    return 0


def _car_label(d: Any) -> str:
    if d is None:
        return "none"
    s = d.settings
    return (f"discrete {s.method} at {1e3 * s.sample_time:g} ms, {d.model().n} states, "
            f"{len(d.sensors.measurements())} measurements")


def _instances(sc: CarScenario) -> int:
    return 14 + (8 if sc.base.sensors is not None else 0)


def _sensors(sc: CarScenario) -> str:
    return "8 sensor chains, " if sc.base.sensors is not None else ""


def _export_car(args: argparse.Namespace) -> int:
    _no_params(args)
    sc = load_car_scenario(args.scenario)
    path = export_car_ssp(sc, args.out, fmus_of(args))
    print(f"{sc.name}: wrote {path} ({sc.duration:g} s at {sc.step:g} s, {_instances(sc)} FMU "
          f"instances: 4 roads, 4 PWM, the car, {_sensors(sc)}4 QoV observers, the "
          "full-vehicle observer)")
    return 0
