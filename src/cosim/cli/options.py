"""The command-line options every command that uses FMUs or a parameter set shares.

One meaning each, on every command that has them (``SCENARIO`` and ``--design JSON`` too):

- ``--fmu-dir DIR``: use the FMUs in DIR as they are (the folder ``cosim build --out DIR``
  wrote, e.g. with win64 binaries or another design's gains); a missing one is an error
  naming it. Without it, whatever is stale is built into the per-user FMU cache.
- ``--fmi VERSION``, 2 or 3: the FMI 2.0 FMUs or their FMI 3.0 variants (``cosim build --fmi 3``).
- ``--params FILE``: the Table 1 parameter file (TOML) of the run, in place of the one the
  scenario names (``scenario.params``, by default the shipped ``inove_1to5.toml``): the
  plant's nominal parameters, the observer's model and the default design settings.

And what the commands that take a four-corner scenario as they take a quarter-car one
(``run``, ``export-ssp``, ``export-container``) share.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from cosim.errors import UsageError

if TYPE_CHECKING:
    from cosim.design import ObserverDesign
    from cosim.experiments.scenario import Scenario
    from cosim.fullcar.scenario import CarScenario

FMU_DIR_HELP = ("use the FMUs in this folder as they are (written by `cosim build --out DIR`); "
                "default: build whatever is stale into the per-user FMU cache")
FMI_HELP = ("2 (the default): the FMI 2.0 FMUs; 3: their FMI 3.0 variants, built on demand "
            "as the FMI 2.0 ones are (with --fmu-dir DIR, those in DIR/fmi3/)")
NO_FIGURES_HELP = "write no PNG figures (they take longer than the runs)"
PARAMS_HELP = ("Table 1 parameter file (TOML) to use instead of the scenario's "
               "(default: the shipped inove_1to5.toml)")
#: --params of the commands whose observer takes the default design unless --design names one
DEFAULT_DESIGN_PARAMS_HELP = ("Table 1 parameter file (TOML) whose default design is used when "
                              "no --design is given (default: the shipped inove_1to5.toml)")
SCENARIO_HELP = "test1 ... test6, or a scenario file"
#: --design of the commands that run a scenario (its own design otherwise)
SCENARIO_DESIGN_HELP = "use this design record instead of designing from the scenario"
#: --design of the commands that step an observer on samples (the default design otherwise)
RECORD_DESIGN_HELP = "design record of `cosim design --json` (default: the default design)"


def add_fmu_dir(p: argparse.ArgumentParser) -> None:
    """Add ``--fmu-dir DIR`` (:data:`FMU_DIR_HELP`)."""
    p.add_argument("--fmu-dir", metavar="DIR", default=None, help=FMU_DIR_HELP)


def add_no_figures(p: argparse.ArgumentParser, *aliases: str) -> None:
    """Add ``--no-figures`` (:data:`NO_FIGURES_HELP`), stored as ``args.figures``."""
    p.add_argument("--no-figures", *aliases, dest="figures", action="store_false",
                   help=NO_FIGURES_HELP)


def add_params(p: argparse.ArgumentParser, help: str = PARAMS_HELP) -> None:
    """Add ``--params FILE`` (:data:`PARAMS_HELP`)."""
    p.add_argument("--params", metavar="FILE", default=None, help=help)


def add_scenario(p: argparse.ArgumentParser) -> None:
    """Add the positional ``SCENARIO`` (:data:`SCENARIO_HELP`)."""
    p.add_argument("scenario", metavar="SCENARIO", help=SCENARIO_HELP)


def add_design(p: argparse.ArgumentParser, help: str) -> None:
    """Add ``--design JSON``, a design record (:data:`SCENARIO_DESIGN_HELP` or
    :data:`RECORD_DESIGN_HELP`)."""
    p.add_argument("--design", metavar="JSON", default=None, help=help)


def add_system(p: argparse.ArgumentParser) -> None:
    """Add ``--params``, ``--fmu-dir`` and ``--fmi``: the parameter file and the FMUs of the
    system a scenario runs."""
    add_params(p)
    add_fmu_dir(p)
    add_fmi(p)


def add_fmi(p: argparse.ArgumentParser) -> None:
    """Add ``--fmi VERSION`` (:data:`FMI_HELP`): which FMI version's FMUs the run uses
    (read by :func:`fmi_of`)."""
    p.add_argument("--fmi", metavar="VERSION", default="2", help=FMI_HELP)


def fmi_of(args: argparse.Namespace) -> int:
    """``--fmi``: 2 or 3 (2 without the option); anything else is a :class:`UsageError`."""
    from cosim.fmu.build import parse_fmi_versions

    text = str(getattr(args, "fmi", "2"))
    versions = parse_fmi_versions(text)
    if len(versions) != 1:
        raise UsageError(f"--fmi: one FMI version (2 or 3), got {text!r}")
    return versions[0]


def fmus_of(args: argparse.Namespace) -> dict[str, Path]:
    """The FMUs of ``--fmu-dir`` as they are, else the (cached) default build; those of
    ``--fmi 3`` (the FMI 3.0 set) where the command has that option."""
    from cosim.experiments.experiment import fmus_in

    return fmus_in(getattr(args, "fmu_dir", None), fmi=fmi_of(args))


def scenario_of(name: str | Path, params: str | None) -> Scenario:
    """The scenario ``name``, with ``--params`` (when given) as its parameter file."""
    from cosim.experiments.scenario import load_scenario

    if params is None:
        return load_scenario(name)
    return load_scenario(name, {"scenario.params": str(Path(params).resolve())})


def design_of(design_json: str | None, params: str | None) -> ObserverDesign:
    """``--design JSON`` (re-verified), else the default design of ``--params`` (or of the
    shipped parameter file)."""
    from cosim.design import ObserverDesign
    from cosim.design.cache import default_design

    if design_json:
        return ObserverDesign.from_json(design_json)
    return default_design(params)


#: The sentence the commands that also take four-corner scenarios add to their description.
CAR_SCENARIOS_NOTE = (" A four-corner scenario (car_*, [scenario] kind = \"four-corners\") runs "
                      "the FullVehiclePlant with an observer per corner instead (see `cosim "
                      "fullcar`).")


def no_params(args: argparse.Namespace) -> None:
    """--params replaces a quarter-car scenario's Table 1 file; a four-corner scenario's
    corners come from its own [vehicle] table, so the option would be ignored: refuse it."""
    if getattr(args, "params", None):
        raise UsageError(f"--params applies to quarter-car scenarios; {args.scenario} is a "
                         "four-corner one, whose corners its [vehicle] table sets")


def car_scenario_of(args: argparse.Namespace) -> CarScenario:
    """The four-corner scenario ``args.scenario`` (``--params`` refused: :func:`no_params`)."""
    from cosim.fullcar.scenario import load_car_scenario

    no_params(args)
    return load_car_scenario(args.scenario)


def scenario_or_car_of(args: argparse.Namespace) -> Scenario | CarScenario:
    """The scenario ``args.scenario``: a four-corner one (:func:`car_scenario_of`), else a
    quarter car's, with ``--params`` (:func:`scenario_of`)."""
    from cosim.fullcar.scenario import is_car_scenario

    if is_car_scenario(args.scenario):
        return car_scenario_of(args)
    return scenario_of(args.scenario, args.params)


def car_instances(sc: CarScenario) -> int:
    """The FMU instances of a four-corner scenario's co-simulation."""
    return 14 + (8 if sc.base.sensors is not None else 0)


def car_parts(sc: CarScenario) -> str:
    """Those instances, as the export commands list them."""
    sensors = "8 sensor chains, " if sc.base.sensors is not None else ""
    return f"4 roads, 4 PWM, the car, {sensors}4 QoV observers, the full-vehicle observer"


def car_contents(sc: CarScenario, packaged_as: str) -> str:
    """What an export of a four-corner scenario holds: ``packaged_as`` with its number of
    instances for ``{n}`` ("{n} FMU instances"), then the instances (:func:`car_parts`)."""
    return f"{packaged_as.format(n=car_instances(sc))}: {car_parts(sc)}"
