"""``cosim identify``: a recording in, an identified parameter file (and its report) out."""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosim.cli.options import add_fmu_dir, add_params
from cosim.identify.models import CANDIDATES

if TYPE_CHECKING:
    from cosim.hil.replay import Recording
    from cosim.identify.fit import Identification

#: The candidates fitted without ``--model``: the observer's two structures. ``all`` adds the
#: hysteretic ones (stiff: minutes instead of seconds on the shipped example).
DEFAULT_MODELS = ("tanh", "tanh-field")

HELP = "identify the damper (and vehicle) parameters from a rig recording"
DESCRIPTION = """\
Fit the damper's parameters to a recording by least squares on the simulated model output:
the package's quarter car (the QoVPlant FMU) is driven by the recorded road displacement and
duty, and its damper force, deflection and accelerations are compared with the measured
ones. Each damper model of --model is fitted and ranked by its error on the validation part
(the end of the recording, which the fit does not see). Writes a parameter file for `cosim
design --params` with the best tanh fit's values, their standard errors and correlations, a
report, a residual figure and the validation part as a recording for `cosim replay`. Bad
recordings and failed fits are errors naming the file (and row and column).
"""


def arguments(p: argparse.ArgumentParser) -> None:
    """The recording, the output, the models, the columns and the fit's options."""
    p.add_argument("data", metavar="RECORDING",
                   help="recording CSV with a header row (or a shipped one by name: "
                   "identify_example)")
    p.add_argument("--out", metavar="ID.toml", required=True,
                   help="the parameter file to write; the report, figure and validation part "
                   "go beside it as ID_report.md, ID_residuals.png and ID_validation.csv")
    add_params(p, "parameter file of the start values, of what is not fitted and of the "
               "[design] table (default: the shipped Table 1 file)")
    p.add_argument("--model", metavar="M[,M...]", default=",".join(DEFAULT_MODELS),
                   help=f"damper models to fit and rank: {', '.join(CANDIDATES)}, or all "
                   f"(default: {','.join(DEFAULT_MODELS)}, the observer's two structures)")
    p.add_argument("--fit-vehicle", action="store_true",
                   help="fit the masses and stiffnesses m_s, m_us, k_s, k_t too")
    p.add_argument("--columns", metavar="MAP", default=None,
                   help="FIELD=COLUMN pairs, comma separated, for fields whose column has "
                   "another name: time, acc_s, acc_us, u, z_r (the road displacement under the "
                   "wheel, the rig actuator's position; required), F_D (load cell) and z_def "
                   "(LVDT; one of the two required), e.g. z_r=actuator,F_D=load_cell")
    p.add_argument("--outputs", metavar="CH[,CH...]", default=None,
                   help="measured channels the fit compares: F_D, z_def, acc_s, acc_us "
                   "(default: all the recording has)")
    p.add_argument("--validation", type=float, default=0.3, metavar="FRACTION",
                   help="fraction of the recording at its end kept for validation (default 0.3)")
    p.add_argument("--transient", type=float, default=0.0, metavar="S",
                   help="seconds at the start left out of the fit (default 0: the plant's "
                   "state at the first sample is fitted with the tanh models)")
    p.add_argument("--road", default="spline", metavar="spline|linear",
                   help="how the road moves between samples: spline (a spline of degree 7 "
                   "through them, the continuous motion a rig's actuator makes; default) or "
                   "linear (straight "
                   "from sample to sample, as the package's own co-simulation steps it)")
    p.add_argument("--duty-delay", default="fit", metavar="fit|S",
                   help="when the duty acts after its sample, s: fit (default: estimated, "
                   "reported as u_delay), or a given time (0: held from its sample on, a "
                   "zero-order hold; -0.001: over the 1 ms step that ends at it)")
    p.add_argument("--max-evaluations", type=int, default=None, metavar="N",
                   help="model evaluations per least-squares pass before a tanh fit counts as "
                   "not converged (default 100)")
    p.add_argument("--skip-bad-rows", action="store_true",
                   help="skip and count rows with bad cells or non-increasing time")
    add_fmu_dir(p)
    p.add_argument("--no-figure", dest="figure", action="store_false",
                   help="write no residual figure")


def _models(text: str) -> tuple[str, ...]:
    names = tuple(m.strip() for m in text.split(",") if m.strip())
    return tuple(CANDIDATES) if names == ("all",) else names


def _delay(text: str) -> float | None:
    from cosim.errors import UsageError

    if text.strip() == "fit":
        return None
    try:
        value = float(text)
    except ValueError:
        raise UsageError(f"--duty-delay: 'fit' or a time in s, got {text!r}") from None
    if not math.isfinite(value):
        raise UsageError(f"--duty-delay: a finite time in s, got {text!r}")
    return value


def run(args: argparse.Namespace) -> int:
    """Fit the recording, then write the parameter file, the report and the rest."""
    from cosim.data.output import output_folder
    from cosim.data.tomlfile import read_toml
    from cosim.errors import ParameterError, UsageError
    from cosim.experiments.experiment import fmus_in
    from cosim.hil.replay import load_recording, parse_columns, recording_path
    from cosim.identify.fit import (
        FIELDS,
        MAX_EVALUATIONS,
        identify,
        prepare,
    )
    from cosim.vehicle.params import load_parameter_file

    out = Path(args.out)
    if out.suffix != ".toml":
        raise UsageError(f"--out: {out} is not a .toml file name")
    if out.is_dir():
        raise UsageError(f"--out: {out} is a folder, not a .toml file name")
    output_folder(out.parent, "the identification")  # a bad --out fails before the work
    base = load_parameter_file(args.params)
    base_path = base.path
    base_raw = read_toml(base_path, "parameter file", ParameterError)
    path = recording_path(args.data)
    rec = load_recording(path, parse_columns(args.columns, FIELDS),
                         skip_bad_rows=args.skip_bad_rows, required=("z_r",))
    data = prepare(rec, validation=args.validation, transient=args.transient,
                   outputs=args.outputs.split(",") if args.outputs else None, road=args.road,
                   u_delay=_delay(args.duty_delay))
    fmu = fmus_in(args.fmu_dir, ("qov",))["qov"]

    def progress(model: str) -> None:
        print(f"  fitting {model}", file=sys.stderr, flush=True)

    ident = identify(data, base.params, fmu, models=_models(args.model),
                     fit_vehicle=args.fit_vehicle, progress=progress,
                     max_evaluations=(MAX_EVALUATIONS if args.max_evaluations is None
                                      else args.max_evaluations))
    _write(ident, rec, out, base_raw, base_path, path, args.figure)
    return 0


def _write(ident: Identification, rec: Recording, out: Path, base_raw: dict[str, Any],
           base_path: Path, path: Path, figure: bool) -> None:
    """Write the parameter file, the report, the validation part and the figure. Everything
    is made in a temporary folder beside ``out`` and checked first (the parameter file must
    load); only then are the files moved into place, under the folder's lock."""
    from cosim.data.output import folder_lock
    from cosim.identify.report import format_report

    stem = out.with_suffix("")
    targets = {"toml": out, "report": Path(f"{stem}_report.md"),
               "validation": Path(f"{stem}_validation.csv")}
    if figure:
        targets["figure"] = Path(f"{stem}_residuals.png")
    report = format_report(ident, path)
    with folder_lock(out.parent):  # the files of one identification, never of two
        _move_into_place(ident, rec, out, targets, report, base_raw, base_path, path)
    print(report)
    print("")
    for p in targets.values():
        print(f"  wrote       {p}")
    design = Path(f"{stem}_design.json")
    fmus = Path(f"{stem}_fmus")
    print("\nnext: design, build and validate the observer on the validation part:")
    print(f"  cosim design --params {out} --json {design}")
    print(f"  cosim build --design {design} --out {fmus}")
    print(f"  cosim replay {targets['validation']} --design {design} --fmu-dir {fmus}")


def _move_into_place(ident: Identification, rec: Recording, out: Path,
                     targets: dict[str, Path], report: str, base_raw: dict[str, Any],
                     base_path: Path, path: Path) -> None:
    from cosim.errors import CosimUserError, ParameterError
    from cosim.identify.report import parameter_file_text, residual_figure, validation_rows
    from cosim.master.results import write_csv
    from cosim.vehicle.params import load_parameter_file

    try:
        tmp = Path(tempfile.mkdtemp(prefix=".identify-", dir=out.parent))
    except OSError as exc:
        raise CosimUserError(f"--out: cannot write into {out.parent} ({exc})") from None
    try:
        made = {k: tmp / p.name for k, p in targets.items()}
        made["toml"].write_text(parameter_file_text(ident, base_raw, base_path, path),
                                encoding="utf-8")
        try:
            load_parameter_file(made["toml"])
        except ParameterError as exc:  # a bug, never the user's: say so, write nothing
            raise CosimUserError(f"{out}: the identified parameter file does not load "
                                 f"({exc}); nothing written") from None
        made["report"].write_text(f"# Identification from {path.name}\n\n```\n{report}\n```\n",
                                  encoding="utf-8")
        write_csv(validation_rows(ident, rec), made["validation"])
        if "figure" in made:
            from cosim.experiments.plots import save_figure

            save_figure(residual_figure(ident, f"identification from {path.name}"),
                        made["figure"])
        for k, p in made.items():
            os.replace(p, targets[k])
    except OSError as exc:
        raise CosimUserError(f"{out}: cannot write the identification ({exc})") from None
    finally:
        for p in tmp.iterdir():
            p.unlink()
        tmp.rmdir()
