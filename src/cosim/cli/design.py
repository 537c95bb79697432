"""``cosim design``: design and verify the observer gain, or the full-vehicle observer's."""

from __future__ import annotations

import argparse
from typing import Any

from cosim.cli.options import add_params
from cosim.design.settings import FIELDS, ONLY_FOR
from cosim.errors import UsageError

#: The weights --car gives the full-vehicle observer (its car_road_weight, ...).
CAR_WEIGHTS = ("road_weight", "model_error_weight")

HELP = ("design and verify the observer gain (continuous LMI 19, or discrete at a sample "
        "time)")
DESCRIPTION = """\
Design the observer gain by LMIs and verify it independently of the solver; print the gain,
the norms, the poles and the verdict. A continuous design solves LMI (19) with the decay
rate alpha and the disk |s| < radius; a discrete design (--time discrete) is an a posteriori
filter at --sample-time minimising the H2 norm, the H-infinity norm or H2 under an
H-infinity bound (--method). Options not given take the [design] defaults of the parameter
file.
"""


def arguments(p: argparse.ArgumentParser) -> None:
    """The design settings' options (one per field of the parameter file's [design])."""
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


def run(args: argparse.Namespace) -> int:
    """Solve and verify the design (or read it back, kept), print it; write its record with
    ``--json``."""
    from cosim.design.cache import design_for
    from cosim.design.parameter_file import load_parameter_file
    from cosim.design.report import format_design
    from cosim.design.settings import settings_from

    pfile = load_parameter_file(args.params)
    given = {k: getattr(args, k) for k in FIELDS if getattr(args, k) is not None}

    def fail(name: str, expected: str, got: object) -> None:
        raise UsageError(f"--{name.replace('_', '-')}: expected {expected}, got {got!r}")

    if args.car:  # a weight given for the car is the car's
        given |= {f"car_{k}": given[k] for k in CAR_WEIGHTS if k in given
                  and f"car_{k}" not in given}
    settings = settings_from(given, base=pfile.design, fail=fail)
    _check_applies(given, settings)
    if args.car:
        return _run_car_design(args, pfile.path, settings)
    if args.imu or args.deflection:
        raise UsageError("--imu and --deflection apply to the full-vehicle observer: add --car")
    car_only = [k for k in given if k.startswith("car_")]
    if car_only:
        raise UsageError(f"--{car_only[0].replace('_', '-')} applies to the full-vehicle "
                         "observer: add --car")
    result = design_for(pfile.params, settings)  # kept per user, as every command's
    print(format_design(result, source=str(pfile.path)))
    if args.json:
        result.to_json(args.json)  # an unwritable path: OutputError, naming it
        print(f"design record written to {args.json}")
    return 0


def _check_applies(given: dict[str, Any], settings: Any) -> None:
    """An option the design would ignore is a mistake."""
    for kind, names in ONLY_FOR.items():
        ignored = [n for n in names if n in given and settings.time != kind]
        if ignored:
            flag = "--" + ignored[0].replace("_", "-")
            raise UsageError(f"{flag} applies to {kind} designs only, and this one is "
                             f"{settings.time} (add --time {kind})")
    if "robust_duty" in given and settings.schedule_points >= 2:
        raise UsageError("--robust-duty applies to designs with one gain, and this one is "
                         f"scheduled on {settings.schedule_points} duties, each made for "
                         "every slope at its duty (add --schedule-points 1)")


def _run_car_design(args: argparse.Namespace, params_file: Any, settings: Any) -> int:
    from cosim.design.cache import car_observer_design
    from cosim.design.car_model import CarSensors
    from cosim.vehicle.carfile import load_car

    car = load_car(params_file)
    sensors = CarSensors(imu=args.imu, deflection=args.deflection)
    d = car_observer_design(car, settings, sensors)
    cm = d.model()
    s = d.settings
    print(f"full-vehicle observer of {params_file} ([car]): discrete {s.method} at "
          f"{1e3 * s.sample_time:g} ms, {cm.n} states, measurements "
          f"{', '.join(cm.measurements)}")
    print(f"  weights     road {s.road_weight:g} m2/s, model error {s.model_error_weight:g} "
          f"N2/s, offsets {s.bias_weight:g} m2/s5, per corner (the car's own: "
          "car_road_weight, car_model_error_weight)")
    print(f"  solved      {d.solver} ({d.solver_status}) in {d.solve_time:.2f} s; the gain "
          f"holds over the dampers' slopes up to duty {d.u_max:g}")
    print(f"  verified    every error eigenvalue |z| <= {d.radius:.6f} over the slope box; "
          f"H2 of the four force errors {d.h2_force:.4g} N, H-inf {d.hinf_force:.4g}"
          + ("" if s.method == "h2" else f" (gamma {d.gamma:.4g})"))
    if args.json:
        d.to_json(args.json)
        print(f"design record written to {args.json} (cosim build --car-design {args.json})")
    return 0
